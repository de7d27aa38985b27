<!-- The forearm orthosis with floor, light and cameras, for viewing. -->
<mujoco model="orthosim forearm orthosis scene">
  <include file="forearm_orthosis.xml"/>

  <statistic center="0.2 0 0.75" extent="0.45"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global azimuth="-120" elevation="-20"/>
  </visual>

  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.3 0.5 0.7" rgb2="0 0 0" width="512" height="3072"/>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4"
             rgb2="0.1 0.2 0.3" markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5"
              reflectance="0.2"/>
  </asset>

  <worldbody>
    <light pos="0.2 -0.3 2.0" dir="0 0.15 -1" directional="true"/>
    <geom name="floor" size="0 0 0.05" type="plane" material="groundplane"/>
    <!-- Side view of the plane of motion (x–z), from the arm's left: whole arm, and the wrist close up. -->
    <camera name="side" pos="0.2 -1.1 0.75" xyaxes="1 0 0 0 0 1"/>
    <camera name="wrist" pos="0.27 -0.42 0.82" xyaxes="1 0 0 0 0.2 1"/>
  </worldbody>
</mujoco>
