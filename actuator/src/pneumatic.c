/* orthosim.pneumatic: a double-acting pneumatic cylinder with two proportional valves, as a MuJoCo
 * actuator plugin (MuJoCo 4.0.1, C11).
 *
 * The model is docs/pneumatic.md, implemented literally; equation numbers are those of Taheri, Case &
 * Richer, CDC 2012. One plugin instance backs two actuators on the same tendon: the first in model order
 * is chamber a (cap side, pushes), the second chamber b (rod side, pulls). Each has actdim 3:
 *   act[0] chamber gauge pressure p = P - Patm (Pa)
 *   act[1] spool position z (-1..1)
 *   act[2] net air mass drawn from the supply through this chamber's valve (kg)
 * All time-varying state lives in act; plugin_data holds only the validated configuration and
 * constants derived from it and from the model, so it can be shared between simulations.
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

static const char* const kAttributes[] = {
  kBore, kRod, kStroke, kDeadVolumeA, kDeadVolumeB, kSupplyPressure, kAtmPressure, kTemperature,
  kGasConstant, kGamma, kAlphaIn, kAlphaOut, kAlphaVolume, kDischargeCoeff, kCriticalRatio,
  kValveTau, kValveArea, kActIntegrator, kActSubsteps, kActTolerance,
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

/* relative tolerance of the tendon range width against the stroke */
static const double kStrokeRelTol = 1e-9;

/* ---------------------------------------------------------------------------------------------- */
/* per-instance configuration and precomputed constants                                            */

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

  /* derived from the configuration */
  double area_a_m2, area_rod_m2, area_b_m2;      /* Aa, Ar, Ab */
  double half_stroke_m;                          /* L/2 */
  double inv_gamma, k_exp;                       /* 1/gamma, k = (gamma-1)/gamma */
  double c2;                                     /* C2 = sqrt(2 gamma / (R (gamma-1))) */
  double flow_coeff;                             /* K = Cf C2 / sqrt(T) (eq. 14) */
  double phi_sonic;                              /* psi(Pcr): the sonic branch */
  double band_a, band_b;                         /* regularised band coefficients */
  double rt;                                     /* R T */

  /* derived from the model */
  int actuator[2];                               /* actuator ids of chambers a and b */
  int tendon;                                    /* tendon id */
  double range_centre_m;                         /* (range0 + range1) / 2 */
} Pneumatic;

/* ---------------------------------------------------------------------------------------------- */
/* equations                                                                                        */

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
static double phi(const Pneumatic* c, double r, double* slope) {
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

/* eq. 15: unsigned valve area F(s) = (a + b s + c s^2 + d s^3 + f s^4) (1 - tanh(g s + h)) / 2 */
static double unsigned_valve_area(const double* va, double s) {
  double poly = va[0] + va[1] * s + va[2] * s * s + va[3] * s * s * s + va[4] * s * s * s * s;
  return poly * 0.5 * (1 - tanh(va[5] * s + va[6]));
}

/* eq. 15: signed valve area Av(z) = sgn(z) F(min(|z|, 1)) (m^2) */
static double valve_area(const Pneumatic* c, double z) {
  if (z == 0) {
    return 0;
  }
  double sign = z > 0 ? 1.0 : -1.0;
  return sign * unsigned_valve_area(c->valve_area, fmin(fabs(z), 1));
}

/* eq. 13-14 through an opening of area A (m^2) between the chamber at absolute pressure P and a port at
 * absolute pressure port_pa (> 0): mass flow into the chamber (kg/s), following the pressure difference.
 * *dmdot_dp (if not NULL) = its derivative with respect to P (kg/(s Pa)), <= 0. */
static double orifice_mass_flow(const Pneumatic* c, double area_m2, double pressure_pa, double port_pa,
                                double* dmdot_dp) {
  double p_plus_pa = fmax(pressure_pa, 0);      /* P+ = max(P, 0) */
  double ka = area_m2 * c->flow_coeff;
  double slope;
  if (port_pa >= p_plus_pa) {                   /* into the chamber: A K Pport phi(P+/Pport) */
    double r = p_plus_pa / port_pa;
    double mdot_kg_s = ka * port_pa * phi(c, r, dmdot_dp ? &slope : NULL);
    if (dmdot_dp) *dmdot_dp = pressure_pa > 0 ? ka * slope : 0;
    return mdot_kg_s;
  }
  double r = port_pa / p_plus_pa;               /* out of the chamber: -A K P+ phi(Pport/P+) */
  double value = phi(c, r, dmdot_dp ? &slope : NULL);
  if (dmdot_dp) *dmdot_dp = -ka * (value - r * slope);
  return -(ka * p_plus_pa * value);
}

/* eq. 13: mass flow into the chamber (kg/s) through a valve at spool position z, with the chamber at
 * absolute pressure P; the port is the supply (at supply_pa) for z > 0 and the exhaust (atmosphere)
 * for z < 0. *dmdot_dp as for orifice_mass_flow. */
static double valve_mass_flow(const Pneumatic* c, double z, double pressure_pa, double supply_pa,
                              double* dmdot_dp) {
  if (z == 0) {
    if (dmdot_dp) *dmdot_dp = 0;
    return 0;
  }
  double area_m2 = fabs(valve_area(c, z));
  return orifice_mass_flow(c, area_m2, pressure_pa, z > 0 ? supply_pa : c->atm_pressure_pa,
                           dmdot_dp);
}

/* eq. 2-3: volume (m^3) and volume rate (m^3/s) of chamber j (0 = a, 1 = b) with the piston at xp moving
 * at xp_dot; the position is clipped to the stroke and its rate is 0 while pressed into an end-stop */
static void chamber_volume(const Pneumatic* c, int j, double xp_m, double xp_dot_m_s, double* volume_m3,
                           double* volume_rate_m3_s) {
  double half_l = c->half_stroke_m;
  double x_hat_m = fmin(fmax(xp_m, -half_l), half_l);
  double x_dot_m_s = xp_dot_m_s;
  if ((xp_m >= half_l && xp_dot_m_s > 0) || (xp_m <= -half_l && xp_dot_m_s < 0)) {
    x_dot_m_s = 0;
  }
  if (j == 0) {
    *volume_m3 = c->dead_volume_a_m3 + c->area_a_m2 * (half_l + x_hat_m);
    *volume_rate_m3_s = c->area_a_m2 * x_dot_m_s;
  } else {
    *volume_m3 = c->dead_volume_b_m3 + c->area_b_m2 * (half_l - x_hat_m);
    *volume_rate_m3_s = -(c->area_b_m2 * x_dot_m_s);
  }
}

/* what a chamber's rates depend on besides its state and volume; constant over a MuJoCo step */
typedef struct {
  double u;                  /* valve command, clipped to ctrlrange and [-1, 1] */
  double supply_pa;          /* this chamber's supply port pressure (absolute) */
  double leak_m2;            /* leak area to the atmosphere; 0 = none */
} ChamberInput;

/* the rates of a chamber's act y = (gauge p, z, supply air): f[0] = dp/dt (eq. 1 with separate
 * exponents, eq. 13-15 flow), f[1] = dz/dt (eq. 12), f[2] = supply draw (kg/s). *dpdot_dp (if not NULL)
 * = d f[0] / dp at fixed z and volume (1/s). */
static void chamber_rates(const Pneumatic* c, const ChamberInput* in, double volume_m3,
                          double volume_rate_m3_s, const double* y, double* f, double* dpdot_dp) {
  double pressure_pa = y[0] + c->atm_pressure_pa;                   /* absolute */
  double z = y[1];
  double dvalve = 0, dleak = 0;
  double *dvalve_p = dpdot_dp ? &dvalve : NULL, *dleak_p = dpdot_dp ? &dleak : NULL;
  double mdot_valve_kg_s = valve_mass_flow(c, z, pressure_pa, in->supply_pa, dvalve_p);
  double mdot_kg_s = mdot_valve_kg_s;
  if (in->leak_m2 > 0) {
    mdot_kg_s += orifice_mass_flow(c, in->leak_m2, pressure_pa, c->atm_pressure_pa, dleak_p);
  }
  double p_plus_pa = fmax(pressure_pa, 0);
  double alpha = mdot_kg_s >= 0 ? c->alpha_in : c->alpha_out;
  f[0] = c->rt / volume_m3 * alpha * mdot_kg_s
         - c->alpha_volume * (p_plus_pa / volume_m3) * volume_rate_m3_s;    /* eq. 1 */
  f[1] = (in->u - z) / c->valve_tau_s;                                      /* eq. 12 */
  f[2] = z > 0 ? mdot_valve_kg_s : 0;                                       /* supply draw */
  if (dpdot_dp) {
    *dpdot_dp = c->rt / volume_m3 * alpha * (dvalve + dleak)
                - (pressure_pa > 0 ? c->alpha_volume * volume_rate_m3_s / volume_m3 : 0);
  }
}

/* one sub-step of s seconds from time t of the step. The spool (eq. 12, linear with the command held)
 * takes its exact solution z(t) = u + (z0 - u) exp(-t/tau); the pressure takes Verwer's ROS2, the
 * 2nd-order L-stable Rosenbrock W-method (gamma = 1 + 1/sqrt(2)) with z(t) as a known input:
 *   w k1 = f(t, p),   w k2 = f(t + s, p + s k1) - 2 k1,   p_new = p + s (3/2 k1 + 1/2 k2),
 * w = 1 - gamma s dp'/dp: exact in the stiff entry (eigenvalue up to ~2e4 1/s at the dead volume),
 * capped so that w >= 1; a W-method's order does not depend on w, and the explicit time dependence
 * (z(t), the volume) stays out of it. The supply air is the trapezoid of the same stages. The piston
 * moves at its step-start velocity (xp(t) = xp + xp_dot t). Returns the pressure's local error estimate
 * (Pa): the difference to the embedded first-order solution p + s k1. */
static double ros2_substep(const Pneumatic* c, const ChamberInput* in, int j, double xp_m,
                           double xp_dot_m_s, double t_s, double s, const double* y, double* y_new) {
  static const double kGamma = 1.7071067811865475;
  double volume_m3, volume_rate_m3_s, f1[3], f2[3], dpdot_dp, y2[3];
  chamber_volume(c, j, xp_m + xp_dot_m_s * t_s, xp_dot_m_s, &volume_m3, &volume_rate_m3_s);
  chamber_rates(c, in, volume_m3, volume_rate_m3_s, y, f1, &dpdot_dp);
  double w = 1 - kGamma * s * fmin(dpdot_dp, 0);
  double k1 = f1[0] / w;
  y2[0] = y[0] + s * k1;
  y2[1] = in->u + (y[1] - in->u) * exp(-s / c->valve_tau_s);        /* eq. 12, exact */
  y2[2] = y[2];
  chamber_volume(c, j, xp_m + xp_dot_m_s * (t_s + s), xp_dot_m_s, &volume_m3, &volume_rate_m3_s);
  chamber_rates(c, in, volume_m3, volume_rate_m3_s, y2, f2, NULL);
  double k2 = (f2[0] - 2 * k1) / w;
  y_new[0] = y[0] + s * (1.5 * k1 + 0.5 * k2);
  y_new[1] = y2[1];
  y_new[2] = y[2] + 0.5 * s * (f1[2] + f2[2]);
  return fabs(0.5 * s * (k1 + k2));
}

/* act_integrator = rosenbrock: advance one chamber's act y over a MuJoCo step of h seconds in ROS2
 * sub-steps of at most h / act_substeps, each accepted only if its local pressure error estimate is
 * within act_tolerance (else it is retried shorter), so that fast transients (a fill from sonic flow
 * into the stiff band) cannot step across the equilibrium. Deterministic in the step's inputs. */
static void chamber_step(const Pneumatic* c, const ChamberInput* in, int j, double xp_m,
                         double xp_dot_m_s, double h_s, double* y) {
  double s_max = h_s / c->act_substeps;
  double s_min = h_s / kMaxActSubsteps;
  double s = s_max, t = 0;
  while (t < h_s * (1 - 1e-12)) {
    s = fmin(s, h_s - t);
    double y_new[3];
    double err = ros2_substep(c, in, j, xp_m, xp_dot_m_s, t, s, y, y_new);
    if (err <= c->act_tolerance_pa || s <= s_min) {
      memcpy(y, y_new, sizeof(y_new));
      t += s;
      /* next sub-step: grow towards s_max (error ~ s^2) */
      double grow = err > 0 ? 0.9 * sqrt(c->act_tolerance_pa / err) : 2;
      s = fmin(s_max, s * fmin(2, fmax(grow, 1)));
    } else {
      s = fmax(s_min, s * fmax(0.2, 0.9 * sqrt(c->act_tolerance_pa / err)));
    }
  }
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
}

/* model checks: two actuators, actdim 3, no force limit, same tendon, gear 1, tendon limited,
 * range width = stroke */
static int check_model(const mjModel* m, int instance, Pneumatic* c) {
  const char* name = instance_name(m, instance);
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
    if (m->actuator_actnum[i] != 3) {
      mju_warning(PLUGIN_NAME ": instance '%s', chamber %s (actuator %d): 'actdim' = '%d': expected "
                  "actdim=\"3\" (pressure, spool, supply mass) and no dyntype", name, chamber, i,
                  m->actuator_actnum[i]);
      return 0;
    }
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

static int pneumatic_nstate(const mjModel* m, int instance) {
  (void)m;
  (void)instance;
  return 0;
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
  d->plugin_data[instance] = (uintptr_t)c;
  return 0;
}

static void pneumatic_destroy(mjData* d, int instance) {
  free((void*)d->plugin_data[instance]);
  d->plugin_data[instance] = 0;
}

static void pneumatic_reset(const mjModel* m, mjtNum* plugin_state, void* plugin_data,
                            int instance) {
  (void)m;
  (void)plugin_state;
  (void)plugin_data;
  (void)instance;   /* no plugin state: everything time-varying is in act */
}

/* chamber j's inputs: its clipped valve command and the runtime fault inputs, docs/pneumatic.md "Extras,
 * default off": dynprm[1] = leak area to the atmosphere (m^2; <= 0 or NaN: none), dynprm[2] = change of
 * this chamber's supply pressure (Pa; the supply port stays at or above atmosphere) */
static ChamberInput chamber_input(const Pneumatic* c, const mjModel* m, const mjData* d, int actuator) {
  ChamberInput in;
  double u = d->ctrl[actuator];
  if (m->actuator_ctrllimited[actuator]) {
    u = fmin(fmax(u, m->actuator_ctrlrange[2 * actuator]), m->actuator_ctrlrange[2 * actuator + 1]);
  }
  in.u = fmin(fmax(u, -1.0), 1.0);                                   /* eq. 12 input */
  const mjtNum* fault = m->actuator_dynprm + mjNDYN * actuator;
  in.leak_m2 = fault[1] > 0 ? fault[1] : 0;
  in.supply_pa = c->supply_pressure_pa + fault[2];
  if (!(in.supply_pa > c->atm_pressure_pa)) {
    in.supply_pa = c->atm_pressure_pa;
  }
  return in;
}

static void pneumatic_act_dot(const mjModel* m, mjData* d, int instance) {
  const Pneumatic* c = (const Pneumatic*)d->plugin_data[instance];
  double xp_m = d->ten_length[c->tendon] - c->range_centre_m;
  double xp_dot_m_s = d->ten_velocity[c->tendon];
  int own_step = c->rosenbrock && is_single_stage(m->opt.integrator);
  double h_s = m->opt.timestep;
  for (int j = 0; j < 2; j++) {
    int i = c->actuator[j];
    double* act = d->act + m->actuator_actadr[i];
    double* act_dot = d->act_dot + m->actuator_actadr[i];
    ChamberInput in = chamber_input(c, m, d, i);
    if (own_step) {
      /* the step's mean rate: MuJoCo's update act + h act_dot lands on the ROS2 solution (the pattern
       * of MuJoCo's own mujoco.pid plugin) */
      double y[3] = {act[0], act[1], act[2]};
      chamber_step(c, &in, j, xp_m, xp_dot_m_s, h_s, y);
      for (int k = 0; k < 3; k++) {
        act_dot[k] = (y[k] - act[k]) / h_s;
      }
    } else {
      double volume_m3, volume_rate_m3_s;
      chamber_volume(c, j, xp_m, xp_dot_m_s, &volume_m3, &volume_rate_m3_s);
      chamber_rates(c, &in, volume_m3, volume_rate_m3_s, act, act_dot, NULL);
    }
  }
}

static void pneumatic_compute(const mjModel* m, mjData* d, int instance, int capability_bit) {
  (void)capability_bit;
  const Pneumatic* c = (const Pneumatic*)d->plugin_data[instance];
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
