<!-- Test bench for the pneumatic cylinder, after Fig. 6 of Taheri, Case & Richer (CDC 2012).
     The cylinder barrel is fixed to the world; its rod drives a load on a linear guide. A stiff position
     servo (`load_servo`) holds the load at any position or drives it along a trajectory, like the
     paper's motor-driven disk. The cylinder's line of action is the spatial tendon `cylinder`, whose
     range is the stroke. Sources of every number: models/README.md. -->
<mujoco model="orthosim bench">
  <compiler angle="radian" autolimits="true"/>

  <!-- One step per 2 kHz control tick; the plugin integrates the stiff chamber states itself (ROS2
       sub-steps, act_integrator below): docs/pneumatic.md, "Integrator and timestep". -->
  <option timestep="5e-4" integrator="implicitfast">
    <!-- every geom is visual (contype = conaffinity = 0): skip collision detection altogether -->
    <flag contact="disable"/>
  </option>

  <extension>
    <plugin plugin="orthosim.pneumatic">
      <!-- Every key of docs/pneumatic.md may be set here; omitted keys take their defaults. -->
      <instance name="cylinder">
        <config key="act_integrator" value="rosenbrock"/>
      </instance>
    </plugin>
  </extension>

  <default>
    <default class="bench">
      <geom contype="0" conaffinity="0" group="1"/>
    </default>
  </default>

  <asset>
    <material name="barrel" rgba="0.75 0.77 0.8 1"/>
    <material name="rod" rgba="0.9 0.9 0.92 1"/>
    <material name="load" rgba="0.25 0.35 0.6 1"/>
    <material name="rail" rgba="0.3 0.3 0.3 1"/>
  </asset>

  <worldbody>
    <body name="cylinder_body" childclass="bench">
      <!-- Barrel: Airpel E9 class, 50.8 mm stroke. Cap end at x = 0, rod end at x = 0.09. -->
      <geom name="barrel" type="cylinder" size="0.0065 0.045" pos="0.045 0 0" euler="0 1.5708 0"
            material="barrel" mass="0.03"/>
      <site name="cylinder_base" pos="0 0 0" size="0.002"/>
      <geom name="rail" type="box" size="0.08 0.004 0.002" pos="0.15 0 -0.02" material="rail"
            mass="0"/>
    </body>
    <body name="load" pos="0.15 0 0" childclass="bench">
      <!-- Load on a linear guide; qpos 0 is mid-stroke. The guide's range is wider than the stroke:
           the tendon range (the cylinder's end-stops) is what limits the motion. -->
      <joint name="load_slide" type="slide" axis="1 0 0" range="-0.03 0.03" damping="0" stiffness="0"/>
      <geom name="load_mass" type="box" size="0.01 0.015 0.015" material="load" mass="0.1"/>
      <geom name="rod" type="capsule" fromto="-0.075 0 0 -0.01 0 0" size="0.0015" material="rod"
            mass="0.01"/>
      <site name="rod_end" pos="0 0 0" size="0.002"/>
    </body>
  </worldbody>

  <tendon>
    <!-- Line of action: length 0.15 m at mid-stroke; range = 0.15 ∓ stroke/2 (the end-stops).
         Piston friction: Coulomb 0.05 N (frictionloss) and viscous 2 N·s/m (damping). -->
    <spatial name="cylinder" range="0.1246 0.1754" frictionloss="0.05" damping="2">
      <site site="cylinder_base"/>
      <site site="rod_end"/>
    </spatial>
  </tendon>

  <actuator>
    <!-- One plugin instance, two actuators: chamber a (cap side, pushes) first, chamber b second. -->
    <plugin name="chamber_a" instance="cylinder" tendon="cylinder" actdim="3" ctrlrange="-1 1"/>
    <plugin name="chamber_b" instance="cylinder" tendon="cylinder" actdim="3" ctrlrange="-1 1"/>
    <!-- The load servo: 1e5 N/m, critically damped; ctrl is the load position (m). -->
    <position name="load_servo" joint="load_slide" kp="1e5" dampratio="1" ctrlrange="-0.03 0.03"/>
  </actuator>

  <sensor>
    <tendonpos name="piston_length" tendon="cylinder"/>
    <tendonvel name="piston_velocity" tendon="cylinder"/>
    <actuatorfrc name="force_a" actuator="chamber_a"/>
    <actuatorfrc name="force_b" actuator="chamber_b"/>
  </sensor>
</mujoco>
