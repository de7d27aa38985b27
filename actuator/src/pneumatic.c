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

static const char* const kAttributes[] = {
  kBore, kRod, kStroke, kDeadVolumeA, kDeadVolumeB, kSupplyPressure, kAtmPressure, kTemperature,
  kGasConstant, kGamma, kAlphaIn, kAlphaOut, kAlphaVolume, kDischargeCoeff, kCriticalRatio,
  kValveTau, kValveArea,
};
#define NATTRIBUTE ((int)(sizeof(kAttributes) / sizeof(kAttributes[0])))

#define NVALVE_AREA 7         /* a b c d f (m^2), g h (-) of eq. 15 */
#define VALVE_AREA_CHECKS 1000  /* intervals on 0 <= |z| <= 1 where the unsigned area is checked,
                                   the same 1001 points as the Python reference (params.py) */

static const double kDefaultValveArea[NVALVE_AREA] = {0, 0, 5.94e-6, -4.26e-6, 3.2e-7, -40, 3.6};

/* upper end of the subsonic branch; above it the flow function is the regularised band */
static const double kBandRatio = 0.99;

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

/* psi'(r) = r^(1/gamma - 1) (s/gamma - k r^k / (2 s)), s = sqrt(1 - r^k) */
static double psi_slope(const Pneumatic* c, double r) {
  double rk = pow(r, c->k_exp);
  double s = sqrt(1 - rk);
  return pow(r, c->inv_gamma - 1) * (s / c->gamma - c->k_exp * rk / (2 * s));
}

/* eq. 14 with the regularised band: phi(r), r = Pd/Pu in [0, 1] */
static double phi(const Pneumatic* c, double r) {
  if (r <= c->critical_ratio) {
    return c->phi_sonic;                         /* sonic, eq. 14 first branch */
  }
  if (r <= kBandRatio) {
    return psi(c, r);                            /* subsonic, eq. 14 second branch */
  }
  double delta = 1 - r;                          /* regularised band */
  return c->band_a * delta + c->band_b * delta * delta;
}

/* eq. 14: mu(Pu, Pd) = K Pu phi(Pd/Pu), Pd clipped at 0; Pu > 0 at every call site */
static double mass_flow_parameter(const Pneumatic* c, double pu_pa, double pd_pa) {
  double r = fmax(pd_pa, 0) / pu_pa;
  return c->flow_coeff * pu_pa * phi(c, r);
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

/* eq. 13 through an opening of area A (m^2) between the chamber at absolute pressure P and a port at
 * absolute pressure port_pa (> 0): mass flow into the chamber (kg/s), following the pressure difference */
static double orifice_mass_flow(const Pneumatic* c, double area_m2, double pressure_pa, double port_pa) {
  double p_plus_pa = fmax(pressure_pa, 0);      /* P+ = max(P, 0) */
  if (port_pa >= p_plus_pa) {
    return area_m2 * mass_flow_parameter(c, port_pa, p_plus_pa);      /* into the chamber */
  }
  return -(area_m2 * mass_flow_parameter(c, p_plus_pa, port_pa));     /* out of the chamber */
}

/* eq. 13: mass flow into the chamber (kg/s) through a valve at spool position z, with the chamber at
 * absolute pressure P; the port is the supply (at supply_pa) for z > 0 and the exhaust (atmosphere)
 * for z < 0 */
static double valve_mass_flow(const Pneumatic* c, double z, double pressure_pa, double supply_pa) {
  if (z == 0) {
    return 0;
  }
  double area_m2 = fabs(valve_area(c, z));
  return orifice_mass_flow(c, area_m2, pressure_pa, z > 0 ? supply_pa : c->atm_pressure_pa);
}

/* eq. 1 with separate exponents: dP/dt (Pa/s) */
static double pressure_rate(const Pneumatic* c, double pressure_pa, double mdot_kg_s,
                            double volume_m3, double volume_rate_m3_s) {
  double p_plus_pa = fmax(pressure_pa, 0);
  return c->rt / volume_m3 * (c->alpha_in * fmax(mdot_kg_s, 0) - c->alpha_out * fmax(-mdot_kg_s, 0))
         - c->alpha_volume * (p_plus_pa / volume_m3) * volume_rate_m3_s;
}

/* eq. 12: dz/dt = (u - z) / tau_v, u clipped to ctrlrange (when ctrllimited) and to [-1, 1] */
static double spool_rate(const Pneumatic* c, const mjModel* m, const mjData* d, int actuator,
                         double z) {
  double u = d->ctrl[actuator];
  if (m->actuator_ctrllimited[actuator]) {
    u = fmin(fmax(u, m->actuator_ctrlrange[2 * actuator]), m->actuator_ctrlrange[2 * actuator + 1]);
  }
  u = fmin(fmax(u, -1.0), 1.0);
  return (u - z) / c->valve_tau_s;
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
  double psi_e = psi(c, kBandRatio);
  double slope_e = psi_slope(c, kBandRatio);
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

static void pneumatic_act_dot(const mjModel* m, mjData* d, int instance) {
  const Pneumatic* c = (const Pneumatic*)d->plugin_data[instance];
  double xp_m = d->ten_length[c->tendon] - c->range_centre_m;
  double xp_dot_m_s = d->ten_velocity[c->tendon];
  double half_l = c->half_stroke_m;
  double x_hat_m = fmin(fmax(xp_m, -half_l), half_l);     /* eq. 2-3: clipped position */
  double x_dot_m_s = xp_dot_m_s;                          /* derivative of the clipped position */
  if ((xp_m >= half_l && xp_dot_m_s > 0) || (xp_m <= -half_l && xp_dot_m_s < 0)) {
    x_dot_m_s = 0;
  }

  /* eq. 3: chamber volumes and their rates */
  double volume_m3[2] = {c->dead_volume_a_m3 + c->area_a_m2 * (half_l + x_hat_m),
                         c->dead_volume_b_m3 + c->area_b_m2 * (half_l - x_hat_m)};
  double volume_rate_m3_s[2] = {c->area_a_m2 * x_dot_m_s, -(c->area_b_m2 * x_dot_m_s)};

  for (int j = 0; j < 2; j++) {
    int i = c->actuator[j];
    int adr = m->actuator_actadr[i];
    double pressure_pa = d->act[adr] + c->atm_pressure_pa;           /* absolute */
    double z = d->act[adr + 1];
    /* runtime fault inputs, docs/pneumatic.md "Extras, default off": dynprm[1] = leak area to the
     * atmosphere (m^2; <= 0 or NaN: none), dynprm[2] = change of this chamber's supply pressure (Pa;
     * the supply port stays at or above atmosphere) */
    const mjtNum* fault = m->actuator_dynprm + mjNDYN * i;
    double leak_m2 = fault[1] > 0 ? fault[1] : 0;
    double supply_pa = c->supply_pressure_pa + fault[2];
    if (!(supply_pa > c->atm_pressure_pa)) {
      supply_pa = c->atm_pressure_pa;
    }
    double mdot_kg_s = valve_mass_flow(c, z, pressure_pa, supply_pa);  /* eq. 13-15 */
    double mdot_in_kg_s = mdot_kg_s;
    if (leak_m2 > 0) {
      mdot_in_kg_s += orifice_mass_flow(c, leak_m2, pressure_pa, c->atm_pressure_pa);
    }
    d->act_dot[adr] = pressure_rate(c, pressure_pa, mdot_in_kg_s, volume_m3[j],
                                    volume_rate_m3_s[j]);            /* eq. 1 */
    d->act_dot[adr + 1] = spool_rate(c, m, d, i, z);                 /* eq. 12 */
    d->act_dot[adr + 2] = z > 0 ? mdot_kg_s : 0;                     /* supply draw */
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
