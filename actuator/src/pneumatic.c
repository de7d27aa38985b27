/* orthosim.pneumatic: a double-acting pneumatic cylinder with two proportional valves, as a MuJoCo
 * actuator plugin (MuJoCo 4.0.1, C11).
 *
 * The model is docs/pneumatic.md, implemented literally; equation numbers are those of Taheri, Case &
 * Richer, CDC 2012. One plugin instance backs two actuators on the same tendon: the first in model order
 * is chamber a (cap side, pushes), the second chamber b (rod side, pulls). Each has actdim 3:
 *   act[0] chamber gauge pressure p = P - Patm (Pa)
 *   act[1] spool position z (-1..1)
 *   act[2] net air mass drawn from the supply through this chamber's valve (kg)
 * and, with a pneumatic line between valve and chamber (line_length > 0, actdim 3 + 2N), per segment k
 * of the line (k = 0 at the valve):
 *   act[3 + 2k] gauge pressure of segment k's volume (Pa)
 *   act[4 + 2k] mass flow from segment k towards the chamber (kg/s)
 * All time-varying state lives in act; the instance's plugin_state holds its runtime fault inputs
 * (FAULT_INPUTS, per simulation, zero after a reset); plugin_data holds only the validated
 * configuration and constants derived from it and from the model, so it can be shared between
 * simulations. It is built
 * from the model the data was made with, and rebuilt from another model the data is stepped with (e.g.
 * one model per simulation of a mujoco.batch.Batch, set_models) on that model's first call.
 * SI units throughout.
 */

#include <ctype.h>
#include <errno.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <mujoco/mujoco.h>

#define PLUGIN_NAME "orthosim.pneumatic"

/* ---------------------------------------------------------------------------------------------- */
/* configuration attributes: exactly the keys of docs/pneumatic.md                                  */

static const char kBore[] = "bore";
static const char kRod[] = "rod";
static const char kStroke[] = "stroke";
static const char kDeadVolumeA[] = "dead_volume_a";
static const char kDeadVolumeB[] = "dead_volume_b";
static const char kSupplyPressure[] = "supply_pressure";
static const char kAtmPressure[] = "atm_pressure";
static const char kTemperature[] = "temperature";
static const char kGasConstant[] = "gas_constant";
static const char kGamma[] = "gamma";
static const char kAlphaIn[] = "alpha_in";
static const char kAlphaOut[] = "alpha_out";
static const char kAlphaVolume[] = "alpha_volume";
static const char kDischargeCoeff[] = "discharge_coeff";
static const char kCriticalRatio[] = "critical_ratio";
static const char kValveTau[] = "valve_tau";
static const char kValveArea[] = "valve_area";
static const char kActIntegrator[] = "act_integrator";
static const char kActSubsteps[] = "act_substeps";
static const char kActTolerance[] = "act_tolerance";
static const char kLineLength[] = "line_length";
static const char kLineDiameter[] = "line_diameter";
static const char kValveLeakArea[] = "valve_leak_area";
static const char kValveHysteresis[] = "valve_hysteresis";

static const char* const kAttributes[] = {
  kBore, kRod, kStroke, kDeadVolumeA, kDeadVolumeB, kSupplyPressure, kAtmPressure, kTemperature,
  kGasConstant, kGamma, kAlphaIn, kAlphaOut, kAlphaVolume, kDischargeCoeff, kCriticalRatio,
  kValveTau, kValveArea, kActIntegrator, kActSubsteps, kActTolerance, kLineLength, kLineDiameter,
  kValveLeakArea, kValveHysteresis,
};
#define NATTRIBUTE ((int)(sizeof(kAttributes) / sizeof(kAttributes[0])))

#define NVALVE_AREA 7         /* a b c d f (m^2), g h (-) of eq. 15 */
#define VALVE_AREA_CHECKS 1000  /* intervals on 0 <= |z| <= 1 where the unsigned area is checked,
                                   the same 1001 points as the Python reference (params.py) */

static const double kDefaultValveArea[NVALVE_AREA] = {0, 0, 5.94e-6, -4.26e-6, 3.2e-7, -40, 3.6};

/* upper end of the subsonic branch; above it the flow function is the regularised band */
static const double kBandRatio = 0.99;

/* act_substeps: default and upper bound (also the finest sub-step, h / 1000); act_tolerance default (Pa) */
static const double kDefaultActSubsteps = 2;
static const int kMaxActSubsteps = 1000;
static const double kDefaultActTolerance = 10;

/* pneumatic line: most segments (actdim 3 + 2N); pressure-flow states per chamber (segments' pressure
 * and flow, then the chamber's pressure); lowest mean absolute pressure its friction is evaluated at (Pa);
 * Sutherland's law for the viscosity of air; Blasius' smooth-pipe friction factor 0.3164 Re^-1/4 (used
 * from the Reynolds number where it meets the laminar 64/Re) */
#define MAX_LINE_SEGMENTS 32
#define MAX_LINE_STATES (2 * MAX_LINE_SEGMENTS + 1)
static const double kLineMinPressure = 1e3;
static const double kSutherlandMu0 = 1.716e-5, kSutherlandT0 = 273.15, kSutherlandS = 110.4;
static const double kBlasius = 0.3164;

/* relative tolerance of the tendon range width against the stroke */
static const double kStrokeRelTol = 1e-9;

/* ---------------------------------------------------------------------------------------------- */
/* per-instance configuration and precomputed constants                                            */

/* a port a valve or leak opens to: its absolute pressure (Pa) and the inverse */
typedef struct {
  double pa, inv_pa;
} Port;

typedef struct {
  /* configuration, SI */
  double bore_m, rod_m, stroke_m;
  double dead_volume_a_m3, dead_volume_b_m3;
  double supply_pressure_pa, atm_pressure_pa;   /* absolute */
  double temperature_k, gas_constant_j_kgk, gamma;
  double alpha_in, alpha_out, alpha_volume;
  double discharge_coeff, critical_ratio, valve_tau_s;
  double valve_area[NVALVE_AREA];
  int rosenbrock;                                /* act_integrator: 0 = mujoco, 1 = rosenbrock */
  int act_substeps;                              /* ROS2 sub-steps per MuJoCo step, at least */
  double act_tolerance_pa;                       /* ROS2 local pressure error per sub-step, at most */
  double line_length_m, line_diameter_m;         /* pneumatic line between each valve and its chamber */
  double valve_leak_area_m2;                     /* null leakage: supply and exhaust ports, always open */
  double valve_hysteresis;                       /* spool backlash width (units of z) */

  /* derived from the configuration */
  double area_a_m2, area_rod_m2, area_b_m2;      /* Aa, Ar, Ab */
  double half_stroke_m;                          /* L/2 */
  double inv_gamma, k_exp;                       /* 1/gamma, k = (gamma-1)/gamma */
  double c2;                                     /* C2 = sqrt(2 gamma / (R (gamma-1))) */
  double flow_coeff;                             /* K = Cf C2 / sqrt(T) (eq. 14) */
  double phi_sonic;                              /* psi(Pcr): the sonic branch */
  double band_a, band_b;                         /* regularised band coefficients */
  double rt;                                     /* R T */
  Port atm;                                      /* the exhaust: the atmosphere */
  Port supply;                                   /* the supply, without a fault input */
  int line_segments;                             /* N = (actdim - 3) / 2; 0 = no line */
  double line_node_rate;                         /* gamma R T / V_segment (Pa/kg) */
  double line_flow_gain;                         /* A / l_segment (m) */
  double line_friction;                          /* R T l_segment / (2 D A^2): the friction drop
                                                    times P is this f mdot |mdot| (segment_friction) */
  double line_reynolds;                          /* Re / |mdot| = 4 / (pi D mu) (s/kg) */
  double line_turbulent_re;                      /* Re above which Blasius applies */

  /* derived from the model */
  int actuator[2];                               /* actuator ids of chambers a and b */
  int state_adr;                                 /* the instance's first plugin_state slot */
  int tendon;                                    /* tendon id */
  double range_centre_m;                         /* (range0 + range1) / 2 */
  const mjModel* model;                          /* the model all of the above was read from */
} Pneumatic;

/* ---------------------------------------------------------------------------------------------- */
/* equations                                                                                        */

/* the per-sub-step functions are inlined into the step (the step's cost is mostly calls otherwise) */
#if defined(__GNUC__) || defined(__clang__)
#define INLINE static inline __attribute__((always_inline))
#else
#define INLINE static inline
#endif

/* fmin / fmax for a bound b that is never NaN (a NaN a gives b, as fmin and fmax do), inlined */
INLINE double min_b(double a, double b) { return a < b ? a : b; }
INLINE double max_b(double a, double b) { return a > b ? a : b; }

/* eq. 14, subsonic shape: psi(r) = r^(1/gamma) sqrt(1 - r^k) */
static double psi(const Pneumatic* c, double r) {
  return pow(r, c->inv_gamma) * sqrt(1 - pow(r, c->k_exp));
}

/* psi(r) and *slope = psi'(r) = r^(1/gamma - 1) (s/gamma - k r^k / (2 s)), s = sqrt(1 - r^k), from the
 * same two powers */
static double psi_and_slope(const Pneumatic* c, double r, double* slope) {
  double r_inv_gamma = pow(r, c->inv_gamma), rk = pow(r, c->k_exp), s = sqrt(1 - rk);
  *slope = r_inv_gamma / r * (s / c->gamma - c->k_exp * rk / (2 * s));
  return r_inv_gamma * s;
}

/* eq. 14 with the regularised band: phi(r), r = Pd/Pu in [0, 1]; *slope (if not NULL) = phi'(r) */
INLINE double phi(const Pneumatic* c, double r, double* slope) {
  if (r <= c->critical_ratio) {
    if (slope) *slope = 0;
    return c->phi_sonic;                         /* sonic, eq. 14 first branch */
  }
  if (r <= kBandRatio) {                         /* subsonic, eq. 14 second branch */
    return slope ? psi_and_slope(c, r, slope) : psi(c, r);
  }
  double delta = 1 - r;                          /* regularised band */
  if (slope) *slope = -(c->band_a + 2 * c->band_b * delta);
  return c->band_a * delta + c->band_b * delta * delta;
}

/* eq. 15: unsigned valve area F(s) = (a + b s + c s^2 + d s^3 + f s^4) (1 - tanh(g s + h)) / 2, the gate
 * written (1 - tanh(x)) / 2 = 1 / (1 + exp(2x)) (one exp instead of tanh, and no cancellation where the
 * gate is nearly closed) */
static double unsigned_valve_area(const double* va, double s) {
  double poly = va[0] + va[1] * s + va[2] * s * s + va[3] * s * s * s + va[4] * s * s * s * s;
  return poly / (1 + exp(2 * (va[5] * s + va[6])));
}

/* eq. 15: signed valve area Av(z) = sgn(z) F(min(|z|, 1)) (m^2) */
INLINE double valve_area(const Pneumatic* c, double z) {
  if (z == 0) {
    return 0;
  }
  double sign = z > 0 ? 1.0 : -1.0;
  return sign * unsigned_valve_area(c->valve_area, min_b(fabs(z), 1));
}

/* eq. 13-14 through an opening of area A (m^2) between the chamber at absolute pressure P and a port at
 * absolute pressure port->pa (> 0): mass flow into the chamber (kg/s), following the pressure difference.
 * *dmdot_dp (if not NULL) = its derivative with respect to P (kg/(s Pa)), <= 0. */
INLINE double orifice_mass_flow(const Pneumatic* c, double area_m2, double pressure_pa, const Port* port,
                                double* dmdot_dp) {
  double port_pa = port->pa;
  double p_plus_pa = max_b(pressure_pa, 0);     /* P+ = max(P, 0) */
  double ka = area_m2 * c->flow_coeff;
  double slope;
  if (port_pa >= p_plus_pa) {                   /* into the chamber: A K Pport phi(P+/Pport) */
    double r = p_plus_pa * port->inv_pa;
    double mdot_kg_s = ka * port_pa * phi(c, r, dmdot_dp ? &slope : NULL);
    if (dmdot_dp) *dmdot_dp = pressure_pa > 0 ? ka * slope : 0;
    return mdot_kg_s;
  }
  double r = port_pa / p_plus_pa;               /* out of the chamber: -A K P+ phi(Pport/P+) */
  double value = phi(c, r, dmdot_dp ? &slope : NULL);
  if (dmdot_dp) *dmdot_dp = -ka * (value - r * slope);
  return -(ka * p_plus_pa * value);
}

/* eq. 13: mass flow into the line or chamber at absolute pressure P (kg/s) through a valve at spool
 * position z whose open area is area_m2 = |Av(z)|; the port is the supply (at supply_pa) for z > 0 and
 * the exhaust (atmosphere) for z < 0. With a null leakage area (valve_leak_area > 0) both ports also
 * stay open by that area at every z. *supply_draw = the part drawn from the supply (kg/s). *dmdot_dp as
 * for orifice_mass_flow. */
INLINE double valve_mass_flow(const Pneumatic* c, double z, double area_m2, double pressure_pa,
                              const Port* supply, double* supply_draw, double* dmdot_dp) {
  double mdot_kg_s = 0;
  if (dmdot_dp) *dmdot_dp = 0;
  if (z != 0) {
    mdot_kg_s = orifice_mass_flow(c, area_m2, pressure_pa, z > 0 ? supply : &c->atm, dmdot_dp);
  }
  *supply_draw = z > 0 ? mdot_kg_s : 0;
  if (c->valve_leak_area_m2 > 0) {
    double d_supply = 0, d_exhaust = 0;
    double *ds = dmdot_dp ? &d_supply : NULL, *de = dmdot_dp ? &d_exhaust : NULL;
    double leak_supply = orifice_mass_flow(c, c->valve_leak_area_m2, pressure_pa, supply, ds);
    double leak_exhaust = orifice_mass_flow(c, c->valve_leak_area_m2, pressure_pa, &c->atm, de);
    mdot_kg_s += leak_supply + leak_exhaust;
    *supply_draw += leak_supply;
    if (dmdot_dp) *dmdot_dp += d_supply + d_exhaust;
  }
  return mdot_kg_s;
}

/* eq. 12 with the command held: the spool's target. With a backlash of width b (valve_hysteresis) the
 * spool moves only while the command is more than b/2 from it, towards the near edge of the band. */
INLINE double spool_target(const Pneumatic* c, double u, double z) {
  double half = 0.5 * c->valve_hysteresis;
  if (!(half > 0)) {
    return u;
  }
  if (u - z > half) return u - half;
  if (z - u > half) return u + half;
  return z;
}

/* what eq. 1 needs of a chamber's volume: its inverse (1/m^3) and its rate (m^3/s) */
typedef struct {
  double inv_m3, rate_m3_s;
} Volume;

/* eq. 2-3: chamber j's (0 = a, 1 = b) volume with the piston at xp moving at xp_dot; the position is
 * clipped to the stroke and the rate is 0 while pressed into an end-stop */
INLINE Volume chamber_volume(const Pneumatic* c, int j, double xp_m, double xp_dot_m_s) {
  double half_l = c->half_stroke_m;
  double x_hat_m = min_b(max_b(xp_m, -half_l), half_l);
  double x_dot_m_s = xp_dot_m_s;
  if ((xp_m >= half_l && xp_dot_m_s > 0) || (xp_m <= -half_l && xp_dot_m_s < 0)) {
    x_dot_m_s = 0;
  }
  Volume v;
  if (j == 0) {
    v.inv_m3 = 1 / (c->dead_volume_a_m3 + c->area_a_m2 * (half_l + x_hat_m));
    v.rate_m3_s = c->area_a_m2 * x_dot_m_s;
  } else {
    v.inv_m3 = 1 / (c->dead_volume_b_m3 + c->area_b_m2 * (half_l - x_hat_m));
    v.rate_m3_s = -(c->area_b_m2 * x_dot_m_s);
  }
  return v;
}

/* what a chamber's rates depend on besides its state and volume; constant over a MuJoCo step */
typedef struct {
  double u;                  /* valve command, clipped to ctrlrange and [-1, 1] */
  Port supply;               /* this chamber's supply port */
  double leak_m2;            /* leak area to the atmosphere; 0 = none */
} ChamberInput;

/* friction of one line segment carrying mdot (kg/s) at mean absolute pressure p_mean_pa: the pressure
 * drop (Pa), Darcy-Weisbach dP = f(Re) (l/D) mdot|mdot| / (2 rho A^2), rho = P/(R T), with
 * f = max(64/Re, 0.3164 Re^-1/4) (Hagen-Poiseuille, Blasius); *ddrop = d dP / d mdot (>= 0) */
INLINE double segment_friction(const Pneumatic* c, double mdot_kg_s, double p_mean_pa, double* ddrop) {
  double p_pa = max_b(p_mean_pa, kLineMinPressure);
  double re = fabs(mdot_kg_s) * c->line_reynolds;
  if (re <= c->line_turbulent_re) {              /* laminar: f Re = 64 */
    double k = c->line_friction * 64 / (c->line_reynolds * p_pa);
    *ddrop = k;
    return k * mdot_kg_s;
  }
  double drop_pa = c->line_friction * kBlasius * pow(re, -0.25) * mdot_kg_s * fabs(mdot_kg_s) / p_pa;
  *ddrop = 1.75 * drop_pa / mdot_kg_s;
  return drop_pa;
}

/* the chamber's pressure-flow states in solve order, x = (p_0, mdot_0, ..., p_{N-1}, mdot_{N-1}, p),
 * from its act (p, z, supply air, p_0, mdot_0, ...), and back */
INLINE void gather_states(int nseg, const double* act, double* x) {
  int n = 2 * nseg;
  for (int i = 0; i < n; i++) x[i] = act[3 + i];
  x[n] = act[0];
}

INLINE void scatter_states(int nseg, const double* x, double* act) {
  int n = 2 * nseg;
  for (int i = 0; i < n; i++) act[3 + i] = x[i];
  act[0] = x[n];
}

/* a tridiagonal matrix: row i is lo[i] x[i-1] + di[i] x[i] + up[i] x[i+1] */
typedef struct {
  double lo[MAX_LINE_STATES], di[MAX_LINE_STATES], up[MAX_LINE_STATES];
} Tridiagonal;

/* docs/pneumatic.md "Pneumatic lines" (a lumped line after Richer & Hurmuzlu 2000, part I): the rates of
 * a chamber's pressure-flow states x (solve order, gather_states; nseg = line_segments,
 * passed so that the case without a line compiles to scalar code) at spool position z with
 * open valve area area_m2: fx = dx/dt (eq. 1 in the chamber with separate exponents, eq. 13-15 through
 * the valve; in the line each segment's volume at gamma, each segment's flow pushed by the pressure
 * difference against segment_friction), *supply_draw (kg/s). jac (if not NULL) = d fx / dx, tridiagonal
 * in this order (friction's dependence on the density left out). Without a line x = (p) and this is
 * eq. 1 with the valve on the chamber. */
INLINE void chamber_rates(const Pneumatic* restrict c, int nseg, const ChamberInput* restrict in,
                          double z, double area_m2, const Volume* restrict v,
                          const double* restrict x, double* restrict fx,
                          double* restrict supply_draw, Tridiagonal* restrict jac) {
  int n = 2 * nseg;
  double patm = c->atm_pressure_pa;
  double valve_pa = x[0] + patm;                  /* absolute, where the valve's outlet is */
  double dvalve = 0, dleak = 0;
  double *dvalve_p = jac ? &dvalve : NULL, *dleak_p = jac ? &dleak : NULL;
  double mdot_valve_kg_s = valve_mass_flow(c, z, area_m2, valve_pa, &in->supply, supply_draw,
                                           dvalve_p);
  double mdot_in_kg_s = mdot_valve_kg_s;         /* into the segment or chamber after */
  for (int k = 0; k < nseg; k++) {               /* the line: segment k's volume, then its flow */
    double mdot_kg_s = x[2 * k + 1];
    double p_pa = x[2 * k] + patm, p_next_pa = x[2 * k + 2] + patm;
    double ddrop;
    double drop_pa = segment_friction(c, mdot_kg_s, 0.5 * (p_pa + p_next_pa), &ddrop);
    fx[2 * k] = c->line_node_rate * (mdot_in_kg_s - mdot_kg_s);
    fx[2 * k + 1] = c->line_flow_gain * (p_pa - p_next_pa - drop_pa);
    if (jac) {
      jac->di[2 * k] = k == 0 ? c->line_node_rate * dvalve : 0;
      jac->up[2 * k] = -c->line_node_rate;
      jac->lo[2 * k] = c->line_node_rate;        /* d/d mdot_{k-1}; unused for k = 0 */
      jac->lo[2 * k + 1] = c->line_flow_gain;
      jac->di[2 * k + 1] = -c->line_flow_gain * ddrop;
      jac->up[2 * k + 1] = -c->line_flow_gain;
    }
    mdot_in_kg_s = mdot_kg_s;
  }
  double pressure_pa = x[n] + patm;              /* the chamber, absolute */
  double mdot_kg_s = mdot_in_kg_s;
  if (in->leak_m2 > 0) {
    mdot_kg_s += orifice_mass_flow(c, in->leak_m2, pressure_pa, &c->atm, dleak_p);
  }
  double p_plus_pa = max_b(pressure_pa, 0);
  double alpha = mdot_kg_s >= 0 ? c->alpha_in : c->alpha_out;
  double rt_v = c->rt * v->inv_m3;
  fx[n] = rt_v * alpha * mdot_kg_s - c->alpha_volume * (p_plus_pa * v->inv_m3) * v->rate_m3_s;  /* eq. 1 */
  if (jac) {
    double dmdot_dp = nseg > 0 ? dleak : dvalve + dleak;
    jac->di[n] = rt_v * alpha * dmdot_dp
                 - (pressure_pa > 0 ? c->alpha_volume * v->rate_m3_s * v->inv_m3 : 0);
    jac->lo[n] = rt_v * alpha;      /* d/d mdot_{N-1}; unused without a line */
  }
}

/* the W-method's matrix W = I - gamma s J, with each diagonal entry of J capped at 0 (so W's diagonal is
 * >= 1), factorised for tridiagonal solves (Thomas; W is diagonally dominant in this structure) */
typedef struct {
  int n;
  double lo[MAX_LINE_STATES], inv_pivot[MAX_LINE_STATES], up[MAX_LINE_STATES];
} Factorised;

INLINE void w_factorise(const Tridiagonal* jac, int n, double gs, Factorised* w) {
  w->n = n;
  w->inv_pivot[0] = 1 / (1 - gs * min_b(jac->di[0], 0));
  for (int i = 1; i < n; i++) {
    w->up[i - 1] = -gs * jac->up[i - 1] * w->inv_pivot[i - 1];
    w->lo[i] = -gs * jac->lo[i];
    w->inv_pivot[i] = 1 / (1 - gs * min_b(jac->di[i], 0) - w->lo[i] * w->up[i - 1]);
  }
}

/* solve W k = r in place (r becomes k) */
INLINE void w_solve(const Factorised* w, double* r) {
  r[0] *= w->inv_pivot[0];
  for (int i = 1; i < w->n; i++) {
    r[i] = (r[i] - w->lo[i] * r[i - 1]) * w->inv_pivot[i];
  }
  for (int i = w->n - 2; i >= 0; i--) {
    r[i] -= w->up[i] * r[i + 1];
  }
}

/* the spool's decay factor over a sub-step of s seconds, exp(-s / tau), shared by both chambers */
typedef struct {
  double s, factor;
} SpoolDecay;

/* a chamber over one MuJoCo step: the step's inputs, and values the sub-steps reuse exactly (the valve
 * area at the spool position where the last sub-step ended, the volume at its end time, the spool's
 * decay factor over s) */
typedef struct {
  ChamberInput in;
  int j;
  double xp_m, xp_dot_m_s;
  double area_z, area_m2;                        /* |Av(area_z)| */
  double volume_t;                               /* volume = the chamber's at time volume_t */
  Volume volume;
  SpoolDecay* decay;
} ChamberStep;

/* the chamber's volume at time t of the step (the piston at its step-start velocity) */
INLINE const Volume* volume_at(const Pneumatic* c, ChamberStep* st, double t_s) {
  if (!(t_s == st->volume_t)) {
    st->volume_t = t_s;
    st->volume = chamber_volume(c, st->j, st->xp_m + st->xp_dot_m_s * t_s, st->xp_dot_m_s);
  }
  return &st->volume;
}

INLINE double open_area(const Pneumatic* c, ChamberStep* st, double z) {
  if (!(z == st->area_z)) {
    st->area_z = z;
    st->area_m2 = fabs(valve_area(c, z));
  }
  return st->area_m2;
}

INLINE double spool_decay(const Pneumatic* c, ChamberStep* st, double s) {
  SpoolDecay* decay = st->decay;
  if (!(s == decay->s)) {
    decay->s = s;
    decay->factor = exp(-s / c->valve_tau_s);
  }
  return decay->factor;
}

/* one sub-step of s seconds from time t of the step. The spool (eq. 12, linear with the command held)
 * takes its exact solution z(t) = u' + (z0 - u') exp(-t/tau), u' = spool_target; the pressure-flow
 * states x take Verwer's ROS2, the 2nd-order L-stable Rosenbrock W-method (gamma = 1 + 1/sqrt(2)) with
 * z(t) as a known input:
 *   W k1 = f(t, x),   W k2 = f(t + s, x + s k1) - 2 k1,   x_new = x + s (3/2 k1 + 1/2 k2),
 * W = I - gamma s J: exact in the stiff entries (eigenvalue up to ~2e4 1/s at the dead volume; the
 * line's acoustics), the diagonal capped so that W's is >= 1; a W-method's order does not depend on W,
 * and the explicit time dependence (z(t), the volume) stays out of it. The supply air is the trapezoid
 * of the same stages. The piston moves at its step-start velocity (xp(t) = xp + xp_dot t). y is the
 * chamber's act. Returns the local error estimate (Pa), the largest over the pressures of the
 * difference to the embedded first-order solution x + s k1. */
INLINE double ros2_substep(const Pneumatic* restrict c, int nseg, ChamberStep* restrict st, double t_s,
                           double s, const double* restrict y, double* restrict y_new) {
  static const double kGamma = 1.7071067811865475;
  int n = 2 * nseg + 1;
  double draw1, draw2;
  double x[MAX_LINE_STATES], k1[MAX_LINE_STATES], k2[MAX_LINE_STATES], x2[MAX_LINE_STATES];
  Tridiagonal jac;
  Factorised w;
  gather_states(nseg, y, x);
  double z = y[1];
  chamber_rates(c, nseg, &st->in, z, open_area(c, st, z), volume_at(c, st, t_s), x, k1, &draw1, &jac);
  w_factorise(&jac, n, kGamma * s, &w);
  w_solve(&w, k1);
  for (int i = 0; i < n; i++) {
    x2[i] = x[i] + s * k1[i];
  }
  double target = spool_target(c, st->in.u, z);
  double z2 = z == target ? z : target + (z - target) * spool_decay(c, st, s);  /* eq. 12, exact */
  chamber_rates(c, nseg, &st->in, z2, open_area(c, st, z2), volume_at(c, st, t_s + s), x2, k2, &draw2,
                NULL);
  for (int i = 0; i < n; i++) {
    k2[i] -= 2 * k1[i];
  }
  w_solve(&w, k2);
  double err = 0;
  for (int i = 0; i < n; i++) {
    x2[i] = x[i] + s * (1.5 * k1[i] + 0.5 * k2[i]);
    double e = fabs(0.5 * s * (k1[i] + k2[i]));
    if (i % 2 == 0 && (e > err || e != e)) {     /* a pressure; a NaN stays (and is retried) */
      err = e;
    }
  }
  scatter_states(nseg, x2, y_new);
  y_new[1] = z2;
  y_new[2] = y[2] + 0.5 * s * (draw1 + draw2);
  return err;
}

/* act_integrator = rosenbrock: a chamber's act advanced over a MuJoCo step of h seconds in ROS2 sub-steps
 * of at most h / act_substeps, each accepted only if its local pressure error estimate is within
 * act_tolerance (else it is retried shorter), so that fast transients (a fill from sonic flow into the
 * stiff band) cannot step across the equilibrium. Deterministic in the step's inputs. The sub-steps
 * alternate between the two buffers of work; y is the act at time t. */
typedef struct {
  ChamberStep st;
  const double* y;
  double work[2][3 + 2 * MAX_LINE_SEGMENTS];
  int next;
  double t, s;
} ChamberRun;

/* one attempt at a sub-step of the run, accepted or to be retried shorter; returns whether the run has
 * still to reach h */
INLINE int chamber_advance(const Pneumatic* c, ChamberRun* run, double h_s, double s_max, double s_min) {
  double s = min_b(run->s, h_s - run->t);
  double* y_new = run->work[run->next];
  /* a literal 0 without a line: the sub-step compiles to scalar code for that case */
  double err = c->line_segments == 0 ? ros2_substep(c, 0, &run->st, run->t, s, run->y, y_new)
                                     : ros2_substep(c, c->line_segments, &run->st, run->t, s, run->y,
                                                    y_new);
  if (err <= c->act_tolerance_pa || s <= s_min) {
    run->y = y_new;
    run->next = 1 - run->next;
    run->t += s;
    /* next sub-step: grow towards s_max (error ~ s^2); at s_max with grow >= 1 it stays */
    if (!(s == s_max && err <= 0.81 * c->act_tolerance_pa)) {
      double grow = err > 0 ? 0.9 * sqrt(c->act_tolerance_pa / err) : 2;
      s = min_b(s * min_b(max_b(grow, 1), 2), s_max);
    }
  } else {
    s = max_b(s * max_b(0.9 * sqrt(c->act_tolerance_pa / err), 0.2), s_min);
  }
  run->s = s;
  return run->t < h_s * (1 - 1e-12);
}

/* act_integrator = rosenbrock needs an integrator that advances act by one Euler update per step */
static int is_single_stage(int integrator) {
  return integrator == mjINT_EULER || integrator == mjINT_IMPLICIT ||
         integrator == mjINT_IMPLICITFAST;
}

/* ---------------------------------------------------------------------------------------------- */
/* reading and validating the configuration                                                         */

static const char* instance_name(const mjModel* m, int instance) {
  const char* name = m->names + m->name_pluginadr[instance];
  return name[0] ? name : "(unnamed)";
}

static const char* tendon_name(const mjModel* m, int tendon) {
  const char* name = m->names + m->name_tendonadr[tendon];
  return name[0] ? name : "(unnamed)";
}

static int is_blank(const char* s) {
  if (!s) {
    return 1;
  }
  while (*s && isspace((unsigned char)*s)) {
    s++;
  }
  return *s == '\0';
}

/* parse whitespace-separated finite numbers; the whole string must consist of exactly n of them */
static int parse_numbers(const char* s, double* out, int n) {
  const char* p = s;
  for (int i = 0; i < n; i++) {
    char* end = NULL;
    errno = 0;
    double v = strtod(p, &end);
    if (end == p || errno == ERANGE || !isfinite(v)) {
      return 0;
    }
    if (*end && !isspace((unsigned char)*end)) {
      return 0;                                  /* e.g. "1e-3m" or "1,2" */
    }
    out[i] = v;
    p = end;
  }
  return is_blank(p);
}

/* s is one word surrounded by optional whitespace, shorter than n: copy it to out and return 1 */
static int one_word(const char* s, char* out, size_t n) {
  while (*s && isspace((unsigned char)*s)) s++;
  size_t len = 0;
  while (s[len] && !isspace((unsigned char)s[len])) len++;
  if (len == 0 || len >= n || !is_blank(s + len)) {
    return 0;
  }
  memcpy(out, s, len);
  out[len] = '\0';
  return 1;
}

/* one scalar key: returns 1 on success; on failure issues the warning and returns 0 */
static int read_number(const mjModel* m, int instance, const char* key, double fallback,
                       double* out) {
  const char* value = mj_getPluginConfig(m, instance, key);
  if (is_blank(value)) {
    *out = fallback;
    return 1;
  }
  if (!parse_numbers(value, out, 1)) {
    mju_warning(PLUGIN_NAME ": config '%s' = '%.80s': expected one finite number", key, value);
    return 0;
  }
  return 1;
}

/* the value as written in the model, or the default when the key is absent */
static void value_text(const mjModel* m, int instance, const char* key, double value, char* buf,
                       size_t n) {
  const char* text = mj_getPluginConfig(m, instance, key);
  if (is_blank(text)) {
    snprintf(buf, n, "%g (default)", value);
  } else {
    snprintf(buf, n, "%.80s", text);
  }
}

/* a value outside its allowed range: one warning naming key, value and what was expected */
static int fail_range(const mjModel* m, int instance, const char* key, double value,
                      const char* expected) {
  char text[128];
  value_text(m, instance, key, value, text, sizeof(text));
  mju_warning(PLUGIN_NAME ": config '%s' = '%s': expected %s", key, text, expected);
  return 0;
}

static int read_config(const mjModel* m, int instance, Pneumatic* c) {
  struct { const char* key; double fallback; double* out; } scalars[] = {
    {kBore, 9.3e-3, &c->bore_m},
    {kRod, 3.0e-3, &c->rod_m},
    {kStroke, 50.8e-3, &c->stroke_m},
    {kDeadVolumeA, 0.5e-6, &c->dead_volume_a_m3},
    {kDeadVolumeB, 0.5e-6, &c->dead_volume_b_m3},
    {kSupplyPressure, 6.0e5, &c->supply_pressure_pa},
    {kAtmPressure, 101325, &c->atm_pressure_pa},
    {kTemperature, 293.15, &c->temperature_k},
    {kGasConstant, 287, &c->gas_constant_j_kgk},
    {kGamma, 1.4, &c->gamma},
    {kAlphaIn, 1.4, &c->alpha_in},
    {kAlphaOut, 1.0, &c->alpha_out},
    {kAlphaVolume, 1.2, &c->alpha_volume},
    {kDischargeCoeff, 0.5393, &c->discharge_coeff},
    {kCriticalRatio, 0.528, &c->critical_ratio},
    {kValveTau, 1.5e-3, &c->valve_tau_s},
  };
  for (size_t i = 0; i < sizeof(scalars) / sizeof(scalars[0]); i++) {
    if (!read_number(m, instance, scalars[i].key, scalars[i].fallback, scalars[i].out)) {
      return 0;
    }
  }

  const char* va = mj_getPluginConfig(m, instance, kValveArea);
  if (is_blank(va)) {
    memcpy(c->valve_area, kDefaultValveArea, sizeof(kDefaultValveArea));
  } else if (!parse_numbers(va, c->valve_area, NVALVE_AREA)) {
    mju_warning(PLUGIN_NAME ": config '%s' = '%.200s': expected exactly seven finite numbers "
                "'a b c d f g h' (a..f in m^2, g h dimensionless)", kValveArea, va);
    return 0;
  }

  /* allowed ranges, docs/pneumatic.md "Configuration keys" */
  if (!(c->bore_m > 0)) return fail_range(m, instance, kBore, c->bore_m, "> 0 (m)");
  if (!(c->rod_m >= 0 && c->rod_m < c->bore_m)) {
    char expected[96];
    snprintf(expected, sizeof(expected), ">= 0 and < bore (%.9g m)", c->bore_m);
    return fail_range(m, instance, kRod, c->rod_m, expected);
  }
  if (!(c->stroke_m > 0)) return fail_range(m, instance, kStroke, c->stroke_m, "> 0 (m)");
  if (!(c->dead_volume_a_m3 > 0)) {
    return fail_range(m, instance, kDeadVolumeA, c->dead_volume_a_m3, "> 0 (m^3)");
  }
  if (!(c->dead_volume_b_m3 > 0)) {
    return fail_range(m, instance, kDeadVolumeB, c->dead_volume_b_m3, "> 0 (m^3)");
  }
  if (!(c->atm_pressure_pa > 0)) {
    return fail_range(m, instance, kAtmPressure, c->atm_pressure_pa, "> 0 (Pa, absolute)");
  }
  if (!(c->supply_pressure_pa > c->atm_pressure_pa)) {
    char expected[96];
    snprintf(expected, sizeof(expected), "> atm_pressure (%.9g Pa, absolute)", c->atm_pressure_pa);
    return fail_range(m, instance, kSupplyPressure, c->supply_pressure_pa, expected);
  }
  if (!(c->temperature_k > 0)) {
    return fail_range(m, instance, kTemperature, c->temperature_k, "> 0 (K)");
  }
  if (!(c->gas_constant_j_kgk > 0)) {
    return fail_range(m, instance, kGasConstant, c->gas_constant_j_kgk, "> 0 (J/(kg K))");
  }
  if (!(c->gamma > 1)) return fail_range(m, instance, kGamma, c->gamma, "> 1");
  if (!(c->alpha_in > 0)) return fail_range(m, instance, kAlphaIn, c->alpha_in, "> 0");
  if (!(c->alpha_out > 0)) return fail_range(m, instance, kAlphaOut, c->alpha_out, "> 0");
  if (!(c->alpha_volume > 0)) {
    return fail_range(m, instance, kAlphaVolume, c->alpha_volume, "> 0");
  }
  if (!(c->discharge_coeff > 0 && c->discharge_coeff <= 1)) {
    return fail_range(m, instance, kDischargeCoeff, c->discharge_coeff, "in (0, 1]");
  }
  if (!(c->critical_ratio > 0 && c->critical_ratio < kBandRatio)) {
    return fail_range(m, instance, kCriticalRatio, c->critical_ratio, "in (0, 0.99)");
  }
  if (!(c->valve_tau_s > 0)) return fail_range(m, instance, kValveTau, c->valve_tau_s, "> 0 (s)");

  /* unsigned area >= 0 on 0 <= |z| <= 1 (checked on a grid) and > 0 at |z| = 1 */
  for (int i = 0; i <= VALVE_AREA_CHECKS; i++) {
    double s = (double)i / VALVE_AREA_CHECKS;
    double area_m2 = unsigned_valve_area(c->valve_area, s);
    if (!isfinite(area_m2) || area_m2 < 0 || (i == VALVE_AREA_CHECKS && !(area_m2 > 0))) {
      mju_warning(PLUGIN_NAME ": config '%s' = '%.200s': expected an unsigned valve area >= 0 on "
                  "0 <= |z| <= 1 and > 0 at |z| = 1, but it is %.6g m^2 at |z| = %.4g",
                  kValveArea, va ? va : "", area_m2, s);
      return 0;
    }
  }

  /* how act is integrated: by MuJoCo from the rates (default), or by the plugin (ROS2 sub-steps) */
  const char* integ = mj_getPluginConfig(m, instance, kActIntegrator);
  char integ_word[16] = "mujoco";                /* the default when the key is absent */
  if (!is_blank(integ) && !one_word(integ, integ_word, sizeof(integ_word))) {
    integ_word[0] = '\0';                        /* not one word: refused below */
  }
  if (strcmp(integ_word, "mujoco") == 0) {
    c->rosenbrock = 0;
  } else if (strcmp(integ_word, "rosenbrock") == 0) {
    c->rosenbrock = 1;
  } else {
    mju_warning(PLUGIN_NAME ": config '%s' = '%.80s': expected 'mujoco' (MuJoCo's integrator "
                "integrates the rates) or 'rosenbrock' (the plugin integrates each step)",
                kActIntegrator, integ);
    return 0;
  }
  double substeps;
  if (!read_number(m, instance, kActSubsteps, kDefaultActSubsteps, &substeps)) {
    return 0;
  }
  if (!(substeps >= 1 && substeps <= kMaxActSubsteps && substeps == floor(substeps))) {
    char expected[64];
    snprintf(expected, sizeof(expected), "an integer in [1, %d]", kMaxActSubsteps);
    return fail_range(m, instance, kActSubsteps, substeps, expected);
  }
  c->act_substeps = (int)substeps;
  if (!read_number(m, instance, kActTolerance, kDefaultActTolerance, &c->act_tolerance_pa)) {
    return 0;
  }
  if (!(c->act_tolerance_pa > 0)) {
    return fail_range(m, instance, kActTolerance, c->act_tolerance_pa, "> 0 (Pa)");
  }

  /* plant-side extras, default off: the line between each valve and its chamber, valve imperfections */
  struct { const char* key; double fallback; double* out; } extras[] = {
    {kLineLength, 0, &c->line_length_m},
    {kLineDiameter, 4e-3, &c->line_diameter_m},
    {kValveLeakArea, 0, &c->valve_leak_area_m2},
    {kValveHysteresis, 0, &c->valve_hysteresis},
  };
  for (size_t i = 0; i < sizeof(extras) / sizeof(extras[0]); i++) {
    if (!read_number(m, instance, extras[i].key, extras[i].fallback, extras[i].out)) {
      return 0;
    }
  }
  if (!(c->line_length_m >= 0 && c->line_length_m <= 100)) {
    return fail_range(m, instance, kLineLength, c->line_length_m, "in [0, 100] (m; 0 = no line)");
  }
  if (!(c->line_diameter_m > 0 && c->line_diameter_m <= 0.1)) {
    return fail_range(m, instance, kLineDiameter, c->line_diameter_m, "in (0, 0.1] (m, inner)");
  }
  if (!(c->valve_leak_area_m2 >= 0 && c->valve_leak_area_m2 <= 1e-4)) {
    return fail_range(m, instance, kValveLeakArea, c->valve_leak_area_m2,
                      "in [0, 1e-4] (m^2 per port; 0 = none)");
  }
  if (!(c->valve_hysteresis >= 0 && c->valve_hysteresis < 1)) {
    return fail_range(m, instance, kValveHysteresis, c->valve_hysteresis,
                      "in [0, 1) (spool backlash width, units of z; 0 = none)");
  }
  if (c->rosenbrock && !is_single_stage(m->opt.integrator)) {
    static const char* const names[] = {"Euler", "RK4", "implicit", "implicitfast", "discrete"};
    int k = m->opt.integrator;
    mju_warning(PLUGIN_NAME ": config '%s' = 'rosenbrock': expected the model's integrator to be "
                "Euler, implicit or implicitfast (one act update per step), found '%s'; use "
                "act_integrator 'mujoco' with it", kActIntegrator,
                k >= 0 && k < (int)(sizeof(names) / sizeof(names[0])) ? names[k] : "unknown");
    return 0;
  }
  return 1;
}

static void precompute(Pneumatic* c) {
  c->area_a_m2 = mjPI * c->bore_m * c->bore_m / 4;
  c->area_rod_m2 = mjPI * c->rod_m * c->rod_m / 4;
  c->area_b_m2 = c->area_a_m2 - c->area_rod_m2;
  c->half_stroke_m = c->stroke_m / 2;
  c->inv_gamma = 1 / c->gamma;
  c->k_exp = (c->gamma - 1) / c->gamma;
  c->c2 = sqrt(2 * c->gamma / (c->gas_constant_j_kgk * (c->gamma - 1)));
  c->flow_coeff = c->discharge_coeff * c->c2 / sqrt(c->temperature_k);
  c->phi_sonic = psi(c, c->critical_ratio);
  double delta_e = 1 - kBandRatio;
  double slope_e;
  double psi_e = psi_and_slope(c, kBandRatio, &slope_e);
  c->band_a = 2 * psi_e / delta_e + slope_e;
  c->band_b = -(psi_e + slope_e * delta_e) / (delta_e * delta_e);
  c->rt = c->gas_constant_j_kgk * c->temperature_k;
  c->atm.pa = c->atm_pressure_pa;
  c->atm.inv_pa = 1 / c->atm_pressure_pa;
  c->supply.pa = c->supply_pressure_pa;
  c->supply.inv_pa = 1 / c->supply_pressure_pa;
  if (c->line_segments > 0) {
    double area_m2 = mjPI * c->line_diameter_m * c->line_diameter_m / 4;
    double segment_m = c->line_length_m / c->line_segments;
    double t = c->temperature_k;                 /* Sutherland's law */
    double viscosity_pa_s = kSutherlandMu0 * pow(t / kSutherlandT0, 1.5) * (kSutherlandT0 + kSutherlandS)
                            / (t + kSutherlandS);
    c->line_node_rate = c->gamma * c->rt / (area_m2 * segment_m);
    c->line_flow_gain = area_m2 / segment_m;
    c->line_friction = c->rt * segment_m / (2 * c->line_diameter_m * area_m2 * area_m2);
    c->line_reynolds = 4 / (mjPI * c->line_diameter_m * viscosity_pa_s);
    c->line_turbulent_re = pow(64 / kBlasius, 1 / 0.75);
  }
}

/* model checks: two actuators, actdim 3, no force limit, same tendon, gear 1, tendon limited,
 * range width = stroke */
static int check_model(const mjModel* m, int instance, Pneumatic* c) {
  const char* name = instance_name(m, instance);
  c->state_adr = m->plugin_stateadr[instance];
  int n = 0;
  for (int i = 0; i < m->nu; i++) {
    if (m->actuator_plugin[i] == instance) {
      if (n < 2) {
        c->actuator[n] = i;
      }
      n++;
    }
  }
  if (n != 2) {
    mju_warning(PLUGIN_NAME ": instance '%s': expected exactly two actuators (chamber a, chamber b) "
                "referencing it, found %d", name, n);
    return 0;
  }
  for (int j = 0; j < 2; j++) {
    int i = c->actuator[j];
    const char* chamber = j == 0 ? "a" : "b";
    int actnum = m->actuator_actnum[i];
    if (c->line_length_m == 0 && actnum != 3) {
      mju_warning(PLUGIN_NAME ": instance '%s', chamber %s (actuator %d): 'actdim' = '%d': expected "
                  "actdim=\"3\" (pressure, spool, supply mass) and no dyntype (line_length is 0)",
                  name, chamber, i, actnum);
      return 0;
    }
    if (c->line_length_m > 0 &&
        !(actnum >= 5 && actnum <= 3 + 2 * MAX_LINE_SEGMENTS && actnum % 2 == 1)) {
      mju_warning(PLUGIN_NAME ": instance '%s', chamber %s (actuator %d): 'actdim' = '%d': expected "
                  "actdim = 3 + 2N for a line of N segments, N in [1, %d] (line_length = %.9g m), and "
                  "no dyntype", name, chamber, i, actnum, MAX_LINE_SEGMENTS, c->line_length_m);
      return 0;
    }
    if (j == 1 && actnum != m->actuator_actnum[c->actuator[0]]) {
      mju_warning(PLUGIN_NAME ": instance '%s': 'actdim': expected the same actdim = 3 + 2N on both "
                  "chambers (N line segments each), found %d (chamber a) and %d (chamber b)", name,
                  m->actuator_actnum[c->actuator[0]], actnum);
      return 0;
    }
    c->line_segments = (actnum - 3) / 2;
    if (m->actuator_trntype[i] != mjTRN_TENDON) {
      mju_warning(PLUGIN_NAME ": instance '%s', chamber %s (actuator %d): expected a 'tendon' "
                  "transmission (the cylinder's line of action)", name, chamber, i);
      return 0;
    }
    /* a force limit would silently change eq. 5 (act limits need a dyntype, refused above) */
    if (m->actuator_forcelimited[i]) {
      mju_warning(PLUGIN_NAME ": instance '%s', chamber %s (actuator %d): 'forcelimited' = 'true': "
                  "expected no force limit on a pneumatic chamber (its force is eq. 5 of its "
                  "pressure)", name, chamber, i);
      return 0;
    }
    if (m->actuator_gear[6 * i] != 1) {
      mju_warning(PLUGIN_NAME ": instance '%s', chamber %s (actuator %d): 'gear' = '%.9g': "
                  "expected 1", name, chamber, i, m->actuator_gear[6 * i]);
      return 0;
    }
  }
  int ta = m->actuator_trnid[2 * c->actuator[0]];
  int tb = m->actuator_trnid[2 * c->actuator[1]];
  if (ta != tb) {
    mju_warning(PLUGIN_NAME ": instance '%s': 'tendon': expected both actuators on the same tendon, "
                "found '%s' (chamber a) and '%s' (chamber b)", name, tendon_name(m, ta),
                tendon_name(m, tb));
    return 0;
  }
  c->tendon = ta;
  if (!m->tendon_limited[ta]) {
    mju_warning(PLUGIN_NAME ": instance '%s': tendon '%s': 'limited' = 'false': expected a limited "
                "tendon whose range is the stroke", name, tendon_name(m, ta));
    return 0;
  }
  double lo = m->tendon_range[2 * ta], hi = m->tendon_range[2 * ta + 1];
  double width = hi - lo;
  if (!(fabs(width - c->stroke_m) <= kStrokeRelTol * c->stroke_m)) {
    char expected[256];
    snprintf(expected, sizeof(expected), "equal to the width of tendon '%.40s' range (%.9g m, "
             "range %.9g %.9g) to 1e-9 relative (instance '%.40s')", tendon_name(m, ta), width, lo,
             hi, name);
    return fail_range(m, instance, kStroke, c->stroke_m, expected);
  }
  c->range_centre_m = (lo + hi) / 2;
  return 1;
}

/* ---------------------------------------------------------------------------------------------- */
/* callbacks                                                                                        */

/* the runtime fault inputs, docs/pneumatic.md "Extras, default off": plugin_state[2j] = leak area of
 * chamber j (0 = a, 1 = b) to the atmosphere (m^2; <= 0 or NaN: none), plugin_state[2j + 1] = change of
 * chamber j's supply pressure (Pa; the supply port stays at or above atmosphere) */
#define FAULT_INPUTS 4

static int pneumatic_nstate(const mjModel* m, int instance) {
  (void)m;
  (void)instance;
  return FAULT_INPUTS;
}

static int pneumatic_init(const mjModel* m, mjData* d, int instance) {
  Pneumatic* c = (Pneumatic*)calloc(1, sizeof(Pneumatic));
  if (!c) {
    mju_warning(PLUGIN_NAME ": instance '%s': out of memory", instance_name(m, instance));
    return -1;
  }
  if (!read_config(m, instance, c) || !check_model(m, instance, c)) {
    free(c);
    return -1;
  }
  precompute(c);
  c->model = m;
  d->plugin_data[instance] = (uintptr_t)c;
  return 0;
}

/* the instance's configuration for model m: plugin_data is read from the model the data was made with;
 * stepped with another model of the same layout, the data gets that model's configuration (read and
 * checked once, on its first call: a model that fails the checks keeps the previous one, with the
 * warning) */
static const Pneumatic* configuration(const mjModel* m, mjData* d, int instance) {
  Pneumatic* c = (Pneumatic*)d->plugin_data[instance];
  if (c->model != m) {
    Pneumatic fresh;
    memset(&fresh, 0, sizeof(fresh));
    if (read_config(m, instance, &fresh) && check_model(m, instance, &fresh)) {
      precompute(&fresh);
      *c = fresh;
    }
    c->model = m;
  }
  return c;
}

static void pneumatic_destroy(mjData* d, int instance) {
  free((void*)d->plugin_data[instance]);
  d->plugin_data[instance] = 0;
}

static void pneumatic_reset(const mjModel* m, mjtNum* plugin_state, void* plugin_data,
                            int instance) {
  (void)m;
  (void)plugin_data;
  (void)instance;
  for (int k = 0; k < FAULT_INPUTS; k++) {
    plugin_state[k] = 0;                         /* no fault */
  }
}

/* chamber j's inputs: its clipped valve command and its runtime fault inputs (FAULT_INPUTS) */
static ChamberInput chamber_input(const Pneumatic* c, const mjModel* m, const mjData* d, int j) {
  ChamberInput in;
  int actuator = c->actuator[j];
  double u = d->ctrl[actuator];
  if (m->actuator_ctrllimited[actuator]) {
    u = min_b(max_b(u, m->actuator_ctrlrange[2 * actuator]), m->actuator_ctrlrange[2 * actuator + 1]);
  }
  in.u = min_b(max_b(u, -1.0), 1.0);                                  /* eq. 12 input */
  const mjtNum* fault = d->plugin_state + c->state_adr + 2 * j;
  in.leak_m2 = fault[0] > 0 ? fault[0] : 0;
  if (fault[1] == 0) {
    in.supply = c->supply;
  } else {
    in.supply.pa = c->supply_pressure_pa + fault[1];
    if (!(in.supply.pa > c->atm_pressure_pa)) {
      in.supply.pa = c->atm_pressure_pa;
    }
    in.supply.inv_pa = 1 / in.supply.pa;
  }
  return in;
}

/* act_integrator = rosenbrock: act_dot is the step's mean rate, so that MuJoCo's update act + h act_dot
 * lands on the ROS2 solution (the pattern of MuJoCo's own mujoco.pid plugin). The two chambers are
 * independent over the step; their sub-steps are taken in turn so that the processor overlaps them. */
static void own_step(const Pneumatic* c, const mjModel* m, mjData* d, double xp_m, double xp_dot_m_s) {
  double h_s = m->opt.timestep, inv_h = 1 / h_s;
  double s_max = h_s / c->act_substeps, s_min = h_s / kMaxActSubsteps;
  int na = 3 + 2 * c->line_segments;
  SpoolDecay decay = {NAN, 0};
  ChamberRun run[2];
  int busy[2];
  for (int j = 0; j < 2; j++) {
    int i = c->actuator[j];
    run[j].st = (ChamberStep){chamber_input(c, m, d, j), j, xp_m, xp_dot_m_s, NAN, 0, NAN, {0, 0},
                              &decay};
    run[j].y = d->act + m->actuator_actadr[i];
    run[j].next = 0;
    run[j].t = 0;
    run[j].s = s_max;
    busy[j] = 1;
  }
  while (busy[0] || busy[1]) {
    for (int j = 0; j < 2; j++) {
      if (busy[j]) busy[j] = chamber_advance(c, &run[j], h_s, s_max, s_min);
    }
  }
  for (int j = 0; j < 2; j++) {
    int adr = m->actuator_actadr[c->actuator[j]];
    for (int k = 0; k < na; k++) {
      d->act_dot[adr + k] = (run[j].y[k] - d->act[adr + k]) * inv_h;
    }
  }
}

static void pneumatic_act_dot(const mjModel* m, mjData* d, int instance) {
  const Pneumatic* c = configuration(m, d, instance);
  double xp_m = d->ten_length[c->tendon] - c->range_centre_m;
  double xp_dot_m_s = d->ten_velocity[c->tendon];
  if (c->rosenbrock && is_single_stage(m->opt.integrator)) {
    own_step(c, m, d, xp_m, xp_dot_m_s);
    return;
  }
  for (int j = 0; j < 2; j++) {                  /* the rates, for MuJoCo's integrator */
    int i = c->actuator[j];
    double* act = d->act + m->actuator_actadr[i];
    double* act_dot = d->act_dot + m->actuator_actadr[i];
    ChamberInput in = chamber_input(c, m, d, j);
    double x[MAX_LINE_STATES], fx[MAX_LINE_STATES];
    double z = act[1];
    Volume v = chamber_volume(c, j, xp_m, xp_dot_m_s);
    gather_states(c->line_segments, act, x);
    chamber_rates(c, c->line_segments, &in, z, fabs(valve_area(c, z)), &v, x, fx, &act_dot[2], NULL);
    scatter_states(c->line_segments, fx, act_dot);
    act_dot[1] = (spool_target(c, in.u, z) - z) / c->valve_tau_s;              /* eq. 12 */
  }
}

static void pneumatic_compute(const mjModel* m, mjData* d, int instance, int capability_bit) {
  (void)capability_bit;
  const Pneumatic* c = configuration(m, d, instance);
  int ia = c->actuator[0], ib = c->actuator[1];
  /* eq. 5 summed on the tendon: F = p_a Aa - p_b Ab (gauge) = Pa Aa - Pb Ab - Patm Ar */
  d->actuator_force[ia] = d->act[m->actuator_actadr[ia]] * c->area_a_m2;
  d->actuator_force[ib] = -(d->act[m->actuator_actadr[ib]] * c->area_b_m2);
}

/* ---------------------------------------------------------------------------------------------- */
/* registration                                                                                     */

mjPLUGIN_LIB_INIT(orthosim_pneumatic) {
  mjpPlugin plugin;
  mjp_defaultPlugin(&plugin);
  plugin.name = PLUGIN_NAME;
  plugin.capabilityflags |= mjPLUGIN_ACTUATOR;
  plugin.nattribute = NATTRIBUTE;
  plugin.attributes = kAttributes;
  plugin.nstate = pneumatic_nstate;
  plugin.init = pneumatic_init;
  plugin.destroy = pneumatic_destroy;
  plugin.reset = pneumatic_reset;
  plugin.compute = pneumatic_compute;
  plugin.actuator_act_dot = pneumatic_act_dot;
  mjp_registerPlugin(&plugin);
}
