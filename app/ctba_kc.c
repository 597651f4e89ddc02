/*
** ctba_kc.c -- kinematics & compliance (K&C) tests of the twist-beam rear axle on the rig.
**
** The rig composition (model/rig.bg: body clamped, force pads under the rear tyres, contact-
** patch force inputs, wheel spins locked) is compiled once into a ctba_kc_rig; every load step
** of every test only sets the six pad inputs and solves the quasi-static equilibrium x' = 0,
** starting from the previous step's state, then samples the outputs.  Inputs and outputs are
** looked up by name, never by position, so the composition's states may change freely.
** A test is a table row (kc_specs[]) that says how one scalar load parameter a [N] drives the
** pads and which measured quantity becomes the curve's abscissa; bump and roll are run as the
** rig runs them in displacement control: one probe solve scales the pad force so the travel
** (or roll angle) spans the nominal range.  Each test yields a ctba_table with one row per load
** step (abscissa, toe, camber to body and to ground, wheel-centre displacements, pad forces)
** and its metrics, slopes fitted by least squares over the whole load range (angle slopes that
** are zero to round-off are reported as 0, see ZERO_SLOPE).  ctba_kc_write
** checks an optional measured-data CSV completely before it writes anything, then writes the
** curves, the Figure-8 style plots (with measured markers), a JSON summary and a text table.
** Definitions of every metric and of the CSV format: docs/kc.md.
*/
#include "ctba.h"
#include "ctba_out.h"


#include <ctype.h>
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define RAD2DEG (180.0 / 3.14159265358979323846)

/* ---- the rig ---------------------------------------------------------------------------- */

/* Pad inputs, in this order. */
enum { IN_FZ_L, IN_FZ_R, IN_FY_L, IN_FY_R, IN_FX_L, IN_FX_R, NIN };
static const char *const in_names[NIN] = {"F_pad_z_l", "F_pad_z_r", "F_pad_y_l",
                                          "F_pad_y_r", "F_pad_x_l", "F_pad_x_r"};

/* Outputs sampled at each step, in this order. */
#define KC_OUTPUT_LIST(X)                                                                   \
  X(TOE_L, "toe_rl") X(TOE_R, "toe_rr") X(CAM_L, "camber_rl") X(CAM_R, "camber_rr")         \
  X(WCX_L, "wc_x_l") X(WCX_R, "wc_x_r") X(WCY_L, "wc_y_l") X(WCY_R, "wc_y_r")               \
  X(WCZ_L, "wc_z_l") X(WCZ_R, "wc_z_r") X(ZP_L, "z_pad_l") X(ZP_R, "z_pad_r")               \
  X(FZ_L, "F_pad_z_tot_l") X(FZ_R, "F_pad_z_tot_r") X(FY_L, "F_y_l") X(FY_R, "F_y_r")       \
  X(FX_L, "F_x_l") X(FX_R, "F_x_r")

enum {
#define X(id, name) OUT_##id,
  KC_OUTPUT_LIST(X)
#undef X
  NOUT
};
static const char *const out_names[NOUT] = {
#define X(id, name) name,
    KC_OUTPUT_LIST(X)
#undef X
};

struct ctba_kc_rig {
  bg_model *m;
  int n, ny;
  double *x, *xs, *y;      /* state, static state, all outputs */
  int in[NIN], out[NOUT];
  double w2;               /* half track: roll angle from the relative wheel-centre travel */
};

/* ---- the tests -------------------------------------------------------------------------- */

/* How the load parameter a [N] drives the pads (value per unit a). */
typedef struct {
  const char *name, *key;
  const char *xname, *xunit, *xlabel;  /* abscissa column and plot label */
  double lo, hi;           /* nominal range of the abscissa, swept from lo to hi */
  int displacement;        /* 1: lo/hi are a displacement (scaled by a probe); 0: a [kN] */
  double pad[NIN];         /* pad input = pad[k] * a */
} kc_spec;

static const kc_spec kc_specs[CTBA_KC_NTESTS] = {
    {"bump", "bump", "travel", "mm", "wheel-centre travel (mean L/R, up +) [mm]", -50, 50, 1,
     {1, 1, 0, 0, 0, 0}},
    {"roll", "roll", "roll", "deg", "body roll angle (left side up +) [deg]", -3, 3, 1,
     {-1, 1, 0, 0, 0, 0}},
    {"lateral", "lateral", "F_y_total", "kN", "total lateral force at the patches (+y left) [kN]",
     -3, 3, 0, {0, 0, 0.5, 0.5, 0, 0}},
    {"brake-left", "brake_left", "F_x_left", "kN", "longitudinal force, left patch (+x fwd) [kN]", 0,
     -3, 0, {0, 0, 0, 0, 1, 0}},
    {"brake-right", "brake_right", "F_x_right", "kN", "longitudinal force, right patch (+x fwd) [kN]",
     0, -3, 0, {0, 0, 0, 0, 0, 1}},
};

const char *ctba_kc_test_name(ctba_kc_test t) {
  return (unsigned)t < CTBA_KC_NTESTS ? kc_specs[t].name : "?";
}

const char *ctba_kc_test_key(ctba_kc_test t) {
  return (unsigned)t < CTBA_KC_NTESTS ? kc_specs[t].key : "?";
}

static int kc_test_lookup(const char *name) {
  for (int t = 0; t < CTBA_KC_NTESTS; t++)
    if (!strcmp(name, kc_specs[t].name) || !strcmp(name, kc_specs[t].key)) return t;
  return -1;
}

/* Curve columns: the abscissa first, then these. */
#define KC_COLUMN_LIST(X)                                                                   \
  X(TOE_L, "toe_l", "deg") X(TOE_R, "toe_r", "deg") X(CAM_L, "camber_l", "deg")             \
  X(CAM_R, "camber_r", "deg") X(CAMG_L, "camber_ground_l", "deg")                           \
  X(CAMG_R, "camber_ground_r", "deg") X(ROLL, "roll_angle", "deg")                          \
  X(WCX_L, "wc_x_l", "mm") X(WCX_R, "wc_x_r", "mm") X(WCY_L, "wc_y_l", "mm")                \
  X(WCY_R, "wc_y_r", "mm") X(WCZ_L, "wc_z_l", "mm") X(WCZ_R, "wc_z_r", "mm")                \
  X(ZP_L, "z_pad_l", "mm") X(ZP_R, "z_pad_r", "mm") X(FZ_L, "F_pad_z_l", "N")               \
  X(FZ_R, "F_pad_z_r", "N") X(FY_L, "F_y_l", "N") X(FY_R, "F_y_r", "N") X(FX_L, "F_x_l", "N") \
  X(FX_R, "F_x_r", "N") X(MROLL, "roll_moment", "N m")

enum {
  COL_X,
#define X(id, name, unit) COL_##id,
  KC_COLUMN_LIST(X)
#undef X
  NCOL
};
static const char *const col_names[NCOL] = {
    "",
#define X(id, name, unit) name,
    KC_COLUMN_LIST(X)
#undef X
};
static const char *const col_units[NCOL] = {
    "",
#define X(id, name, unit) unit,
    KC_COLUMN_LIST(X)
#undef X
};

/* Metrics: test, JSON key, label, unit, typical range (vehicle-data.md; "" if none). */
#define KC_METRIC_LIST(X)                                                                         \
  X(BUMP, "wheel_rate_N_per_mm", "wheel rate", "N/mm", "")                                        \
  X(BUMP, "bump_steer_deg_per_m", "bump steer (toe-in +)", "deg/m", "-2 .. +2")                   \
  X(BUMP, "bump_camber_deg_per_m", "bump camber (top-out +)", "deg/m", "")                        \
  X(ROLL, "roll_stiffness_Nm_per_deg", "roll stiffness", "N m/deg", "")                           \
  X(ROLL, "roll_steer_deg_per_deg", "roll steer (bumped wheel toe-in +)", "deg/deg", "+0.03 .. +0.10") \
  X(ROLL, "roll_camber_deg_per_deg", "roll camber to ground", "deg/deg", "0.5 .. 0.85")           \
  X(LATERAL, "lateral_stiffness_N_per_mm", "lateral stiffness", "N/mm", "")                       \
  X(LATERAL, "compliance_steer_deg_per_kN", "lateral compliance steer", "deg/kN", "-0.15 .. -0.05") \
  X(LATERAL, "camber_compliance_deg_per_kN", "lateral camber compliance", "deg/kN", "0.1 .. 0.3") \
  X(BRAKE_LEFT, "longitudinal_stiffness_N_per_mm", "longitudinal stiffness", "N/mm", "")          \
  X(BRAKE_LEFT, "compliance_steer_deg_per_kN.left", "brake steer, left wheel", "deg/kN", "-0.08 .. -0.02") \
  X(BRAKE_LEFT, "compliance_steer_deg_per_kN.right", "brake steer, right wheel", "deg/kN", "")    \
  X(BRAKE_RIGHT, "longitudinal_stiffness_N_per_mm", "longitudinal stiffness", "N/mm", "")         \
  X(BRAKE_RIGHT, "compliance_steer_deg_per_kN.left", "brake steer, left wheel", "deg/kN", "")     \
  X(BRAKE_RIGHT, "compliance_steer_deg_per_kN.right", "brake steer, right wheel", "deg/kN", "-0.08 .. -0.02")

static const struct {
  ctba_kc_test test;
  const char *name, *label, *unit, *typical;
} kc_metrics[] = {
#define X(t, name, label, unit, typ) {CTBA_KC_##t, name, label, unit, typ},
    KC_METRIC_LIST(X)
#undef X
};
#define NMETRICS ((int)(sizeof kc_metrics / sizeof kc_metrics[0]))

/* ---- small numerics --------------------------------------------------------------------- */

/* Least-squares slope of y over x (non-finite pairs skipped); NaN with fewer than 2 points or
** no spread in x. */
static double lsq_slope(const double *x, const double *y, size_t n) {
  double sx = 0, sy = 0, sxx = 0, sxy = 0;
  size_t k = 0;
  for (size_t i = 0; i < n; i++)
    if (isfinite(x[i]) && isfinite(y[i])) sx += x[i], sy += y[i], k++;
  if (k < 2) return NAN;
  double mx = sx / (double)k, my = sy / (double)k;
  for (size_t i = 0; i < n; i++)
    if (isfinite(x[i]) && isfinite(y[i])) {
      sxx += (x[i] - mx) * (x[i] - mx);
      sxy += (x[i] - mx) * (y[i] - my);
    }
  return sxx > 0 ? sxy / sxx : NAN;
}

/* Round-off floor of the angle slopes.  A curve that is zero by symmetry (the toe in parallel
** bump: both beam ends move alike) still comes out of the equilibrium solves with a residue of
** order 1e-15 deg, and its fitted slope (5e-14 deg/m) would be printed as if it meant
** something.  The natural scale of an angle slope in one test is the largest toe or camber on
** its curves over the span of the fit's abscissa; a slope below ZERO_SLOPE times that scale is
** far below the solver's tolerance (1e-9) and is reported as exactly 0. */
#define ZERO_SLOPE 1e-9

/* Largest |toe| or |camber| (to body or ground) of the curves over the span of x[] (the fit's
** abscissa, n points); 0 when there is no spread. */
static double angle_slope_scale(const double *const *c, const double *x, size_t n) {
  double amax = 0, lo = HUGE_VAL, hi = -HUGE_VAL;
  for (size_t i = 0; i < n; i++) {
    if (isfinite(x[i])) lo = fmin(lo, x[i]), hi = fmax(hi, x[i]);
    for (int k = COL_TOE_L; k <= COL_CAMG_R; k++)
      if (isfinite(c[k][i])) amax = fmax(amax, fabs(c[k][i]));
  }
  return hi > lo ? amax / (hi - lo) : 0;
}

/* v, or 0 when it is zero to round-off at the given scale (also turns -0 into 0). */
static double snap_zero(double v, double scale) {
  return isfinite(v) && fabs(v) <= ZERO_SLOPE * scale ? 0.0 : v;
}

/* Linear interpolation of the curve (x[], y[]) at xq; NaN outside it.  x may run either way. */
static double interp(const double *x, const double *y, size_t n, double xq) {
  for (size_t i = 0; i + 1 < n; i++) {
    double a = x[i], b = x[i + 1];
    if ((xq >= fmin(a, b) && xq <= fmax(a, b))) {
      if (a == b) return y[i];
      return y[i] + (y[i + 1] - y[i]) * (xq - a) / (b - a);
    }
  }
  return n == 1 && xq == x[0] ? y[0] : NAN;
}

/* ---- rig -------------------------------------------------------------------------------- */

void ctba_kc_rig_free(ctba_kc_rig **rig) {
  if (!rig || !*rig) return;
  bg_model_free(&(*rig)->m);
  bg_free((*rig)->x);
  bg_free((*rig)->xs);
  bg_free((*rig)->y);
  bg_free(*rig);
  *rig = NULL;
}

/* Set every pad input to c[k] * a. */
static int rig_load(ctba_kc_rig *r, const double *c, double a) {
  for (int k = 0; k < NIN; k++) {
    int rc = bg_model_set_input_value(r->m, r->in[k], c ? c[k] * a : 0.0);
    if (rc) return rc;
  }
  return 0;
}

/* Equilibrium at the current inputs from r->x; outputs into r->y. */
static int rig_solve(ctba_kc_rig *r, char *err, size_t errlen) {
  int rc = bg_model_equilibrium(r->m, 0.0, r->x);
  if (!rc) rc = bg_model_outputs(r->m, 0.0, r->x, r->y);
  if (rc) snprintf(err, errlen, "K&C rig: %s", bg_model_errmsg(r->m));
  return rc;
}

int ctba_kc_rig_new(const ctba_ctx *ctx, ctba_kc_rig **out, char *err, size_t errlen) {
  *out = NULL;
  ctba_kc_rig *r = bg_calloc(1, sizeof *r);
  if (!r) {
    snprintf(err, errlen, "out of memory");
    return BG_ENOMEM;
  }
  int rc = ctba_build(ctx, "rig.bg", &r->m, err, errlen);
  if (rc) {
    bg_free(r);
    return rc;
  }
  r->n = bg_model_nstates(r->m);
  r->ny = bg_model_noutputs(r->m);
  for (int k = 0; k < NIN; k++)
    if ((r->in[k] = ctba_in_index(r->m, in_names[k], err, errlen)) < 0) {
      ctba_kc_rig_free(&r);
      return BG_ENAME;
    }
  for (int k = 0; k < NOUT; k++)
    if ((r->out[k] = ctba_out_index(r->m, out_names[k], err, errlen)) < 0) {
      ctba_kc_rig_free(&r);
      return BG_ENAME;
    }
  int iw = bg_model_param_index(r->m, "w2");
  r->w2 = iw >= 0 ? bg_model_param_value(r->m, iw) : NAN;
  if (!(r->w2 > 0)) {
    snprintf(err, errlen, "K&C rig: the model has no positive parameter 'w2' (half track)");
    ctba_kc_rig_free(&r);
    return BG_ENAME;
  }
  size_t nx = (size_t)(r->n > 0 ? r->n : 1);
  r->x = bg_calloc(nx, sizeof *r->x);
  r->xs = bg_calloc(nx, sizeof *r->xs);
  r->y = bg_calloc((size_t)(r->ny > 0 ? r->ny : 1), sizeof *r->y);
  if (!r->x || !r->xs || !r->y) {
    snprintf(err, errlen, "out of memory");
    ctba_kc_rig_free(&r);
    return BG_ENOMEM;
  }
  /* static equilibrium with every pad force at zero: the start of every test */
  if ((rc = bg_model_initial_state(r->m, r->x)) || (rc = rig_load(r, NULL, 0)) ||
      (rc = rig_solve(r, err, errlen))) {
    if (rc && !err[0]) snprintf(err, errlen, "K&C rig: %s", bg_model_errmsg(r->m));
    ctba_kc_rig_free(&r);
    return rc;
  }
  memcpy(r->xs, r->x, nx * sizeof *r->x);
  *out = r;
  return 0;
}

/* The abscissa of test t at the current outputs (in the test's unit). */
static double rig_abscissa(const ctba_kc_rig *r, ctba_kc_test t) {
  const double *y = r->y;
  const int *o = r->out;
  switch (t) {
    case CTBA_KC_BUMP: return 0.5 * (y[o[OUT_WCZ_L]] + y[o[OUT_WCZ_R]]) * 1e3;
    case CTBA_KC_ROLL: return (y[o[OUT_WCZ_R]] - y[o[OUT_WCZ_L]]) / (2 * r->w2) * RAD2DEG;
    case CTBA_KC_LATERAL: return (y[o[OUT_FY_L]] + y[o[OUT_FY_R]]) * 1e-3;
    case CTBA_KC_BRAKE_LEFT: return y[o[OUT_FX_L]] * 1e-3;
    case CTBA_KC_BRAKE_RIGHT: return y[o[OUT_FX_R]] * 1e-3;
    default: return NAN;
  }
}

/* One table row from the current outputs. */
static void rig_row(const ctba_kc_rig *r, ctba_kc_test t, double *row) {
  const double *y = r->y;
  const int *o = r->out;
  double phi = (y[o[OUT_WCZ_R]] - y[o[OUT_WCZ_L]]) / (2 * r->w2);  /* body roll to the pads */
  row[COL_X] = rig_abscissa(r, t);
  row[COL_TOE_L] = y[o[OUT_TOE_L]] * RAD2DEG;
  row[COL_TOE_R] = y[o[OUT_TOE_R]] * RAD2DEG;
  row[COL_CAM_L] = y[o[OUT_CAM_L]] * RAD2DEG;
  row[COL_CAM_R] = y[o[OUT_CAM_R]] * RAD2DEG;
  row[COL_CAMG_L] = (y[o[OUT_CAM_L]] - phi) * RAD2DEG;
  row[COL_CAMG_R] = (y[o[OUT_CAM_R]] + phi) * RAD2DEG;
  row[COL_ROLL] = phi * RAD2DEG;
  static const int mm[] = {OUT_WCX_L, OUT_WCX_R, OUT_WCY_L, OUT_WCY_R,
                           OUT_WCZ_L, OUT_WCZ_R, OUT_ZP_L, OUT_ZP_R};
  for (int k = 0; k < 8; k++) row[COL_WCX_L + k] = y[o[mm[k]]] * 1e3;
  static const int nn[] = {OUT_FZ_L, OUT_FZ_R, OUT_FY_L, OUT_FY_R, OUT_FX_L, OUT_FX_R};
  for (int k = 0; k < 6; k++) row[COL_FZ_L + k] = y[o[nn[k]]];
  row[COL_MROLL] = r->w2 * (y[o[OUT_FZ_R]] - y[o[OUT_FZ_L]]);
}

static void set_metric(ctba_kc_result *res, const char *name, double v) {
  for (int i = 0; i < NMETRICS; i++) {
    if (kc_metrics[i].test != res->test || strcmp(kc_metrics[i].name, name)) continue;
    if (res->nmetrics >= CTBA_MAX_METRICS) return;
    ctba_metric *m = &res->metrics[res->nmetrics++];
    snprintf(m->name, sizeof m->name, "%s", kc_metrics[i].name);
    snprintf(m->label, sizeof m->label, "%s", kc_metrics[i].label);
    snprintf(m->unit, sizeof m->unit, "%s", kc_metrics[i].unit);
    m->value = v;
    return;
  }
}

/* The metrics of docs/kc.md from the curves (all slopes over the whole load range). */
static int kc_metrics_compute(ctba_kc_result *res, char *err, size_t errlen) {
  const ctba_table *tb = res->curves;
  size_t n = ctba_table_nrows(tb);
  const double *c[NCOL];
  for (int k = 0; k < NCOL; k++) c[k] = ctba_table_column(tb, (size_t)k);
  double *u = bg_malloc(4 * (n ? n : 1) * sizeof *u);
  if (!u) {
    snprintf(err, errlen, "out of memory");
    return BG_ENOMEM;
  }
  double *v = u + n, *w = v + n, *z = w + n, sc;
  switch (res->test) {
    case CTBA_KC_BUMP:
      for (size_t i = 0; i < n; i++) {
        u[i] = c[COL_X][i] * 1e-3;                            /* travel [m] */
        v[i] = 0.5 * (c[COL_FZ_L][i] + c[COL_FZ_R][i]);       /* pad force per wheel [N] */
        w[i] = 0.5 * (c[COL_TOE_L][i] + c[COL_TOE_R][i]);
        z[i] = 0.5 * (c[COL_CAM_L][i] + c[COL_CAM_R][i]);
      }
      set_metric(res, "wheel_rate_N_per_mm", lsq_slope(c[COL_X], v, n));
      sc = angle_slope_scale(c, u, n);
      set_metric(res, "bump_steer_deg_per_m", snap_zero(lsq_slope(u, w, n), sc));
      set_metric(res, "bump_camber_deg_per_m", snap_zero(lsq_slope(u, z, n), sc));
      break;
    case CTBA_KC_ROLL: {
      const double *phi = c[COL_X];
      sc = angle_slope_scale(c, phi, n);
      set_metric(res, "roll_stiffness_Nm_per_deg", lsq_slope(phi, c[COL_MROLL], n));
      set_metric(res, "roll_steer_deg_per_deg", snap_zero(0.5 * (lsq_slope(phi, c[COL_TOE_R], n) -
                                                                 lsq_slope(phi, c[COL_TOE_L], n)), sc));
      set_metric(res, "roll_camber_deg_per_deg", snap_zero(0.5 * (lsq_slope(phi, c[COL_CAMG_R], n) -
                                                                  lsq_slope(phi, c[COL_CAMG_L], n)), sc));
      break;
    }
    case CTBA_KC_LATERAL:
      for (size_t i = 0; i < n; i++) {
        u[i] = 0.5 * c[COL_X][i];                             /* force per wheel [kN] */
        v[i] = 1e3 * c[COL_X][i];                             /* total force [N] */
        w[i] = 0.5 * (c[COL_WCY_L][i] + c[COL_WCY_R][i]);     /* lateral travel [mm] */
      }
      sc = angle_slope_scale(c, u, n);
      set_metric(res, "lateral_stiffness_N_per_mm", lsq_slope(w, v, n));
      set_metric(res, "compliance_steer_deg_per_kN", snap_zero(0.5 * (lsq_slope(u, c[COL_TOE_R], n) -
                                                                      lsq_slope(u, c[COL_TOE_L], n)), sc));
      set_metric(res, "camber_compliance_deg_per_kN", snap_zero(0.5 * (lsq_slope(u, c[COL_CAM_R], n) -
                                                                       lsq_slope(u, c[COL_CAM_L], n)), sc));
      break;
    case CTBA_KC_BRAKE_LEFT:
    case CTBA_KC_BRAKE_RIGHT: {
      int left = res->test == CTBA_KC_BRAKE_LEFT;
      for (size_t i = 0; i < n; i++) u[i] = -c[COL_X][i];      /* braking force [kN] */
      sc = angle_slope_scale(c, u, n);
      set_metric(res, "longitudinal_stiffness_N_per_mm",
                 lsq_slope(c[left ? COL_WCX_L : COL_WCX_R], c[left ? COL_FX_L : COL_FX_R], n));
      set_metric(res, "compliance_steer_deg_per_kN.left", snap_zero(lsq_slope(u, c[COL_TOE_L], n), sc));
      set_metric(res, "compliance_steer_deg_per_kN.right", snap_zero(lsq_slope(u, c[COL_TOE_R], n), sc));
      break;
    }
    default: break;
  }
  bg_free(u);
  return 0;
}

int ctba_kc_rig_run(ctba_kc_rig *r, ctba_kc_test test, int steps, double range_scale,
                    ctba_kc_result *res, char *err, size_t errlen) {
  if (err && errlen) err[0] = 0;
  memset(res, 0, sizeof *res);
  res->test = test;
  if (!r || (unsigned)test >= CTBA_KC_NTESTS) {
    snprintf(err, errlen, "invalid K&C test");
    return BG_EARG;
  }
  if (steps <= 0) steps = 50;
  if (!(range_scale > 0) || !isfinite(range_scale)) range_scale = 1;
  const kc_spec *s = &kc_specs[test];
  size_t nx = (size_t)(r->n > 0 ? r->n : 1);
  int rc;

  /* the load parameter range [a_lo, a_hi] in N */
  double a_lo = s->lo * 1e3 * range_scale, a_hi = s->hi * 1e3 * range_scale;
  memcpy(r->x, r->xs, nx * sizeof *r->x);
  if (s->displacement) {
    const double a_probe = 100.0;
    if ((rc = rig_load(r, s->pad, a_probe)) || (rc = rig_solve(r, err, errlen))) goto fail;
    double d = rig_abscissa(r, test);
    if (!(fabs(d) > 0) || !isfinite(d)) {
      snprintf(err, errlen, "K&C rig: %s test: a probe load of %g N gives no %s", s->name,
               a_probe, s->xname);
      rc = BG_ESOLVER;
      goto fail;
    }
    a_lo = s->lo * range_scale * a_probe / d;
    a_hi = s->hi * range_scale * a_probe / d;
    memcpy(r->x, r->xs, nx * sizeof *r->x);
  }
  /* from the unloaded rig to the start of the sweep in steps of the sweep's size, as a rig
  ** ramps, so every solve starts close to its answer (the equilibrium keeps the model's
  ** invariants relative to its initial guess) */
  int nramp = (int)ceil(fabs(a_lo) / (fabs(a_hi - a_lo) / steps) - 1e-9);
  for (int i = 1; i < nramp; i++)
    if ((rc = rig_load(r, s->pad, a_lo * (double)i / nramp)) || (rc = rig_solve(r, err, errlen)))
      goto fail;

  res->curves = ctba_table_new();
  if (!res->curves) {
    rc = BG_ENOMEM;
    snprintf(err, errlen, "out of memory");
    goto fail;
  }
  for (int k = 0; k < NCOL; k++) {
    rc = ctba_table_add_column(res->curves, k == COL_X ? s->xname : col_names[k],
                               k == COL_X ? s->xunit : col_units[k]);
    if (rc) {
      snprintf(err, errlen, "K&C %s: cannot make the curve table", s->name);
      goto fail;
    }
  }
  for (int i = 0; i <= steps; i++) {
    double a = a_lo + (a_hi - a_lo) * (double)i / (double)steps, row[NCOL];
    if ((rc = rig_load(r, s->pad, a)) || (rc = rig_solve(r, err, errlen))) {
      if (err && errlen) {
        char tmp[512];
        snprintf(tmp, sizeof tmp, "%s", err);
        snprintf(err, errlen, "%s test, step %d of %d: %s", s->name, i, steps, tmp);
      }
      goto fail;
    }
    rig_row(r, test, row);
    if ((rc = ctba_table_append_row(res->curves, row))) {
      snprintf(err, errlen, "out of memory");
      goto fail;
    }
  }
  rig_load(r, NULL, 0);
  if ((rc = kc_metrics_compute(res, err, errlen))) goto fail;
  return 0;
fail:
  rig_load(r, NULL, 0);
  ctba_kc_result_free(res);
  res->test = test;
  if (err && errlen && !err[0]) snprintf(err, errlen, "%s", bg_status_string(rc));
  return rc;
}

int ctba_kc_run_tests(const ctba_ctx *ctx, const ctba_kc_test *tests, int ntests, int steps,
                      double range_scale, ctba_kc_result *res, char *err, size_t errlen) {
  ctba_kc_rig *r = NULL;
  for (int i = 0; i < ntests; i++) memset(&res[i], 0, sizeof res[i]);
  int rc = ctba_kc_rig_new(ctx, &r, err, errlen);
  for (int i = 0; !rc && i < ntests; i++) rc = ctba_kc_rig_run(r, tests[i], steps, range_scale, &res[i], err, errlen);
  ctba_kc_rig_free(&r);
  if (rc)
    for (int i = 0; i < ntests; i++) ctba_kc_result_free(&res[i]);
  return rc;
}

int ctba_kc_run(const ctba_ctx *ctx, ctba_kc_test test, int steps, ctba_kc_result *res, char *err,
                size_t errlen) {
  return ctba_kc_run_tests(ctx, &test, 1, steps, 1.0, res, err, errlen);
}

void ctba_kc_result_free(ctba_kc_result *r) {
  if (!r) return;
  ctba_table_free(&r->curves);
  r->nmetrics = 0;
}

double ctba_kc_metric(const ctba_kc_result *r, const char *key) {
  for (int i = 0; r && i < r->nmetrics; i++)
    if (!strcmp(r->metrics[i].name, key)) return r->metrics[i].value;
  return NAN;
}

/* ---- measured data ---------------------------------------------------------------------- */

static const char *const meas_cols[] = {"test", "input", "toe_l_deg", "toe_r_deg",
                                        "camber_l_deg", "camber_r_deg"};
#define NMEAS_COLS 6
/* curve column of the simulated table for each measured channel */
static const int meas_sim_col[4] = {COL_TOE_L, COL_TOE_R, COL_CAM_L, COL_CAM_R};
static const char *const meas_curve[4] = {"toe_l", "toe_r", "camber_l", "camber_r"};

typedef struct {
  size_t n, cap;
  double *v;               /* n rows of 5: input, toe_l, toe_r, camber_l, camber_r (NaN: empty) */
  int first_line;
} meas_set;

typedef struct {
  meas_set t[CTBA_KC_NTESTS];
} kc_measured;

static void meas_free(kc_measured *m) {
  for (int t = 0; t < CTBA_KC_NTESTS; t++) bg_free(m->t[t].v);
  memset(m, 0, sizeof *m);
}

static int meas_push(meas_set *s, const double *row) {
  if (s->n == s->cap) {
    size_t cap = s->cap ? 2 * s->cap : 32;
    double *v = bg_realloc(s->v, cap * 5 * sizeof *v);
    if (!v) return BG_ENOMEM;
    s->v = v;
    s->cap = cap;
  }
  memcpy(s->v + 5 * s->n++, row, 5 * sizeof *row);
  return 0;
}

#define MEAS_HEADER "test,input,toe_l_deg,toe_r_deg,camber_l_deg,camber_r_deg"

/* The header line: the six column names in order. */
static int meas_header(const char *path, int ln, const char *line, const char **beg, const char **end, int nc,
                       char *err, size_t errlen) {
  for (int k = 0; k < NMEAS_COLS && k < nc; k++) {
    size_t l = (size_t)(end[k] - beg[k]);
    if (l != strlen(meas_cols[k]) || strncmp(beg[k], meas_cols[k], l))
      return bg_cli_err_at(err, errlen, BG_ESYNTAX, path, ln, (int)(beg[k] - line) + 1,
                           "header column %d is '%.*s', expected '%s' (header: %s)", k + 1, (int)l, beg[k],
                           meas_cols[k], MEAS_HEADER);
  }
  if (nc != NMEAS_COLS)
    return bg_cli_err_at(err, errlen, BG_ESYNTAX, path, ln,
                         nc > NMEAS_COLS ? (int)(beg[NMEAS_COLS] - line) + 1 : (int)strlen(line) + 1,
                         "the header has %d columns, expected %d (%s)", nc, NMEAS_COLS, MEAS_HEADER);
  return 0;
}

/* One data row: a test name, then input and four values (empty: not measured), the input within
** the simulated range of that test (tests not run are only syntax-checked). */
static int meas_row(const char *path, int ln, const char *line, const char **beg, const char **end, int nc,
                    const ctba_kc_result *res, int nres, kc_measured *m, char *err, size_t errlen) {
#define MERR(col, ...) return bg_cli_err_at(err, errlen, BG_ESYNTAX, path, ln, (int)(col), __VA_ARGS__)
  if (nc != NMEAS_COLS)
    MERR(nc > NMEAS_COLS ? beg[NMEAS_COLS] - line + 1 : (long)strlen(line) + 1, "%d columns, expected %d (%s)", nc,
         NMEAS_COLS, MEAS_HEADER);
  char name[64];
  size_t l = (size_t)(end[0] - beg[0]);
  snprintf(name, sizeof name, "%.*s", (int)(l < 63 ? l : 63), beg[0]);
  int t = l < 63 ? kc_test_lookup(name) : -1;
  if (t < 0)
    MERR(beg[0] - line + 1, "unknown test '%.*s' (expected bump, roll, lateral, brake-left or brake-right)", (int)l,
         beg[0]);
  double row[5];
  for (int k = 1; k < NMEAS_COLS; k++) {
    char cell[128];
    size_t cl = (size_t)(end[k] - beg[k]);
    if (cl == 0) {
      if (k == 1) MERR(beg[k] - line + 1, "column 'input' is empty");
      row[k - 1] = NAN;
      continue;
    }
    if (cl >= sizeof cell) MERR(beg[k] - line + 1, "column '%s': the cell is too long to be a number", meas_cols[k]);
    memcpy(cell, beg[k], cl);
    cell[cl] = 0;
    char *ep;
    errno = 0;
    double v = strtod(cell, &ep);
    if (ep == cell || *ep || !isfinite(v) || errno == ERANGE || strpbrk(cell, "xX"))   /* decimal only */
      MERR(beg[k] - line + 1, "column '%s': '%s' is not a finite number", meas_cols[k], cell);
    row[k - 1] = v;
  }
  if (!(isfinite(row[1]) || isfinite(row[2]) || isfinite(row[3]) || isfinite(row[4])))
    MERR(beg[2] - line + 1, "the row has an input but no measured value");
  for (int i = 0; i < nres; i++) {
    if (res[i].test != (ctba_kc_test)t || !res[i].curves) continue;
    const double *x = ctba_table_column(res[i].curves, COL_X);
    size_t n = ctba_table_nrows(res[i].curves);
    double lo = INFINITY, hi = -INFINITY;
    for (size_t j = 0; j < n; j++) lo = fmin(lo, x[j]), hi = fmax(hi, x[j]);
    double tol = 1e-6 * (hi - lo);
    if (!(row[0] >= lo - tol && row[0] <= hi + tol))
      MERR(beg[1] - line + 1, "input %g %s is outside the simulated %s range [%g, %g] %s", row[0], kc_specs[t].xunit,
           kc_specs[t].name, lo, hi, kc_specs[t].xunit);
  }
#undef MERR
  if (!m->t[t].n) m->t[t].first_line = ln;
  return meas_push(&m->t[t], row) ? bg_cli_err(err, errlen, BG_ENOMEM, "out of memory") : 0;
}

/* Read and check a measured-data file against the simulated results (docs/kc.md): lines of any
** length, '#' comment lines, a header, then rows; every test given needs two distinct inputs. */
static int meas_read(const char *path, const ctba_kc_result *res, int nres, kc_measured *m, char *err,
                     size_t errlen) {
  memset(m, 0, sizeof *m);
  bg_lines *lr;
  if (bg_lines_open(&lr, path, NULL, 0))
    return errno == ENOMEM ? bg_cli_err(err, errlen, BG_ENOMEM, "out of memory")
                           : bg_cli_err(err, errlen, BG_EIO, "%s: error: cannot open the measured-data file: %s", path,
                                        strerror(errno));
  const char *line, *beg[NMEAS_COLS + 1], *end[NMEAS_COLS + 1];
  int have_header = 0, rc = 0, got;
  while (!rc && (got = bg_lines_next(lr, &line, NULL, err, errlen)) > 0) {
    const char *p = line;
    while (isspace((unsigned char)*p)) p++;
    if (!*p || *p == '#') continue;
    int nc = bg_csv_split(line, ',', NMEAS_COLS + 1, beg, end), ln = bg_lines_number(lr);
    if (have_header) rc = meas_row(path, ln, line, beg, end, nc, res, nres, m, err, errlen);
    else rc = meas_header(path, ln, line, beg, end, nc, err, errlen), have_header = 1;
  }
  if (!rc && got < 0) rc = got;
  int lineno = bg_lines_number(lr);
  bg_lines_close(&lr);
  if (!rc && !have_header)
    rc = bg_cli_err_at(err, errlen, BG_ESYNTAX, path, lineno ? lineno : 1, 1, "no header line (expected %s)", MEAS_HEADER);
  for (int t = 0; t < CTBA_KC_NTESTS && !rc; t++) {
    meas_set *s = &m->t[t];
    if (!s->n) continue;
    int spread = 0;
    for (size_t j = 1; j < s->n; j++) spread |= s->v[5 * j] != s->v[0];
    if (!spread)
      rc = bg_cli_err_at(err, errlen, BG_ESYNTAX, path, s->first_line, 1,
                         "test '%s' has %s: a slope needs at least 2 different inputs", kc_specs[t].name,
                         s->n == 1 ? "a single point" : "one input value only");
  }
  if (rc) meas_free(m);
  return rc;
}

/* One curve compared (slopes per abscissa unit of the test). */
typedef struct {
  ctba_kc_test test;
  int curve;               /* 0..3: toe_l toe_r camber_l camber_r */
  int npoints;
  double sim_slope, meas_slope, ratio, rms_deg;
  int sign_agree;
} kc_cmp;

/* Compare every measured curve of the tests that were run. cmp has room for 4 * nres. */
static int kc_compare(const kc_measured *m, const ctba_kc_result *res, int nres, kc_cmp *cmp) {
  int nc = 0;
  for (int i = 0; i < nres; i++) {
    const meas_set *s = &m->t[res[i].test];
    if (!s->n || !res[i].curves) continue;
    const double *x = ctba_table_column(res[i].curves, COL_X);
    size_t n = ctba_table_nrows(res[i].curves);
    double *mx = bg_malloc(2 * s->n * sizeof *mx);
    if (!mx) return -1;
    double *my = mx + s->n;
    for (int c = 0; c < 4; c++) {
      const double *ys = ctba_table_column(res[i].curves, (size_t)meas_sim_col[c]);
      size_t k = 0;
      double ss = 0;
      for (size_t j = 0; j < s->n; j++) {
        double v = s->v[5 * j + 1 + c];
        if (!isfinite(v)) continue;
        mx[k] = s->v[5 * j];
        my[k] = v;
        double d = interp(x, ys, n, mx[k]) - v;
        ss += d * d;
        k++;
      }
      if (!k) continue;
      kc_cmp *o = &cmp[nc++];
      o->test = res[i].test;
      o->curve = c;
      o->npoints = (int)k;
      o->sim_slope = lsq_slope(x, ys, n);
      o->meas_slope = lsq_slope(mx, my, k);
      o->ratio = o->meas_slope != 0 ? o->sim_slope / o->meas_slope : NAN;
      /* slopes below 1e-9 deg per unit count as zero: zero agrees only with zero */
      int ss_ = fabs(o->sim_slope) < 1e-9 ? 0 : o->sim_slope > 0 ? 1 : -1;
      int sm_ = fabs(o->meas_slope) < 1e-9 ? 0 : o->meas_slope > 0 ? 1 : -1;
      o->sign_agree = isfinite(o->sim_slope) && isfinite(o->meas_slope) && ss_ == sm_;
      o->rms_deg = sqrt(ss / (double)k);
    }
    bg_free(mx);
  }
  return nc;
}

/* ---- writers ---------------------------------------------------------------------------- */

/* The metrics of one result as JSON members of the open object; "a.b" names nest. */
static void json_metrics(bg_json *j, const ctba_kc_result *r) {
  char open[64] = "";
  for (int i = 0; i < r->nmetrics; i++) {
    const char *name = r->metrics[i].name, *dot = strchr(name, '.');
    size_t pl = dot ? (size_t)(dot - name) : 0;
    if (open[0] && (!dot || strlen(open) != pl || strncmp(open, name, pl))) {
      bg_json_end_object(j);
      open[0] = 0;
    }
    if (dot && !open[0]) {
      snprintf(open, sizeof open, "%.*s", (int)pl, name);
      bg_json_key(j, open);
      bg_json_begin_object(j);
    }
    bg_json_key(j, dot ? dot + 1 : name);
    bg_json_number(j, r->metrics[i].value);
  }
  if (open[0]) bg_json_end_object(j);
}

static void json_all(bg_json *j, const ctba_kc_result *res, int nres, int steps,
                     const char *measured, const kc_cmp *cmp, int ncmp) {
  for (int i = 0; i < nres; i++) {
    bg_json_key(j, ctba_kc_test_key(res[i].test));
    bg_json_begin_object(j);
    json_metrics(j, &res[i]);
    bg_json_end_object(j);
  }
  bg_json_key(j, "fit_ranges");
  bg_json_begin_object(j);
  for (int i = 0; i < nres; i++) {
    const kc_spec *s = &kc_specs[res[i].test];
    const double *x = res[i].curves ? ctba_table_column(res[i].curves, COL_X) : NULL;
    size_t n = res[i].curves ? ctba_table_nrows(res[i].curves) : 0;
    bg_json_key(j, s->key);
    bg_json_begin_object(j);
    bg_json_key(j, "input");
    bg_json_string(j, s->xname);
    bg_json_key(j, "unit");
    bg_json_string(j, s->xunit);
    bg_json_key(j, "from");
    bg_json_number(j, n ? x[0] : NAN);
    bg_json_key(j, "to");
    bg_json_number(j, n ? x[n - 1] : NAN);
    bg_json_key(j, "steps");
    bg_json_integer(j, n ? (long long)n - 1 : steps);
    bg_json_end_object(j);
  }
  bg_json_end_object(j);
  if (!measured) return;
  bg_json_key(j, "comparison");
  bg_json_begin_object(j);
  bg_json_key(j, "file");
  bg_json_string(j, measured);
  for (int i = 0; i < ncmp;) {
    ctba_kc_test t = cmp[i].test;
    bg_json_key(j, ctba_kc_test_key(t));
    bg_json_begin_object(j);
    for (; i < ncmp && cmp[i].test == t; i++) {
      char unit[32];
      snprintf(unit, sizeof unit, "deg/%s", kc_specs[t].xunit);
      bg_json_key(j, meas_curve[cmp[i].curve]);
      bg_json_begin_object(j);
      bg_json_key(j, "points");
      bg_json_integer(j, cmp[i].npoints);
      bg_json_key(j, "slope_unit");
      bg_json_string(j, unit);
      bg_json_key(j, "sim_slope");
      bg_json_number(j, cmp[i].sim_slope);
      bg_json_key(j, "measured_slope");
      bg_json_number(j, cmp[i].meas_slope);
      bg_json_key(j, "ratio");
      bg_json_number(j, cmp[i].ratio);
      bg_json_key(j, "sign_agree");
      bg_json_bool(j, cmp[i].sign_agree);
      bg_json_key(j, "rms_deg");
      bg_json_number(j, cmp[i].rms_deg);
      bg_json_end_object(j);
    }
    bg_json_end_object(j);
  }
  bg_json_end_object(j);
}

static void print_table(FILE *out, const ctba_kc_result *res, int nres, const char *measured,
                        const kc_cmp *cmp, int ncmp) {
  fprintf(out, "K&C rig (body clamped, slopes fitted over the whole load range)\n");
  fprintf(out, "  %-12s %-36s %12s  %-8s %s\n", "test", "metric", "value", "unit", "typical");
  for (int i = 0; i < nres; i++)
    for (int k = 0; k < res[i].nmetrics; k++) {
      const ctba_metric *m = &res[i].metrics[k];
      const char *typ = "";
      for (int q = 0; q < NMETRICS; q++)
        if (kc_metrics[q].test == res[i].test && !strcmp(kc_metrics[q].name, m->name))
          typ = kc_metrics[q].typical;
      fprintf(out, "  %-12s %-36s %12.5g  %-8s %s\n", k ? "" : ctba_kc_test_name(res[i].test),
              m->label, m->value, m->unit, typ);
    }
  if (!measured) return;
  fprintf(out, "\ncomparison with %s (slopes in deg per input unit)\n", measured);
  fprintf(out, "  %-12s %-9s %6s %12s %12s %9s %5s %10s\n", "test", "curve", "points", "sim slope",
          "meas slope", "ratio", "sign", "RMS [deg]");
  for (int i = 0; i < ncmp; i++)
    fprintf(out, "  %-12s %-9s %6d %12.5g %12.5g %9.4g %5s %10.4g\n",
            ctba_kc_test_name(cmp[i].test), meas_curve[cmp[i].curve], cmp[i].npoints,
            cmp[i].sim_slope, cmp[i].meas_slope, cmp[i].ratio, cmp[i].sign_agree ? "ok" : "DIFF",
            cmp[i].rms_deg);
}

/* Figure 8 style: toe and camber (to the body) vs the load, left and right, measured markers;
** the roll test adds the camber to ground (its checked metric) in a third panel.  The brake
** tests are plotted against the braking force B = -F_x (positive, kN), the abscissa of their
** metrics.  Each legend entry carries the curve's fitted slope, in the unit of the metrics:
** per m of travel, per deg of roll, per kN of force on the wheel (half the total in the lateral
** test), per kN of braking force. */
static int write_figure(const ctba_kc_result *r, const meas_set *ms, const char *dir, char *err,
                        size_t errlen) {
  const kc_spec *s = &kc_specs[r->test];
  char title[128], path[4096], xlabel[128];
  int brake = r->test == CTBA_KC_BRAKE_LEFT || r->test == CTBA_KC_BRAKE_RIGHT;
  int npanel = r->test == CTBA_KC_ROLL ? 3 : 2;
  snprintf(title, sizeof title, "K&C %s test: toe and camber of the rear wheels", s->name);
  ctba_figure *f = ctba_figure_new(1, npanel, title);
  if (!f) {
    snprintf(err, errlen, "out of memory");
    return BG_ENOMEM;
  }
  int rc = ctba_figure_set_size(f, npanel == 3 ? 1400 : 1000, 440);
  const double *x0 = ctba_table_column(r->curves, COL_X);
  size_t n = ctba_table_nrows(r->curves);
  /* plotted abscissa (B for the brake tests) and the fit's abscissa in the metric's unit */
  double *x = bg_malloc(2 * (n ? n : 1) * sizeof *x), *u = x ? x + (n ? n : 1) : NULL;
  double *mx = NULL, *my = NULL;
  if (!x) rc = BG_ENOMEM;
  for (size_t i = 0; x && i < n; i++) {
    x[i] = brake ? -x0[i] : x0[i];
    u[i] = r->test == CTBA_KC_BUMP ? 1e-3 * x[i] : r->test == CTBA_KC_LATERAL ? 0.5 * x[i] : x[i];
  }
  const char *slope_unit = r->test == CTBA_KC_BUMP      ? "deg/m"
                           : r->test == CTBA_KC_ROLL    ? "deg/deg"
                           : r->test == CTBA_KC_LATERAL ? "deg/kN per wheel"
                                                        : "deg/kN";
  if (brake)
    snprintf(xlabel, sizeof xlabel, "braking force B = -F_x, %s patch [kN]", r->test == CTBA_KC_BRAKE_LEFT ? "left" : "right");
  else
    snprintf(xlabel, sizeof xlabel, "%s", s->xlabel);
  if (ms && ms->n && !rc) {
    mx = bg_malloc(2 * ms->n * sizeof *mx);
    if (!mx) rc = BG_ENOMEM;
    my = mx ? mx + ms->n : NULL;
  }
  const double *cc[NCOL];
  for (int k = 0; k < NCOL; k++) cc[k] = ctba_table_column(r->curves, (size_t)k);
  double sc = x ? angle_slope_scale(cc, u, n) : 0;
  static const char *const ptitle[3] = {"toe (toe-in +)", "camber (top-out +, to body)", "camber to ground (top-out +)"};
  static const int pcol[3][2] = {{COL_TOE_L, COL_TOE_R}, {COL_CAM_L, COL_CAM_R}, {COL_CAMG_L, COL_CAMG_R}};
  for (int p = 0; !rc && p < npanel; p++) {
    rc = ctba_figure_panel(f, p, ptitle[p], xlabel, p ? "camber [deg]" : "toe [deg]");
    for (int side = 0; !rc && side < 2; side++) {
      const double *y = cc[pcol[p][side]];
      char label[96];
      snprintf(label, sizeof label, "%s (%.3g %s)", side ? "right" : "left", snap_zero(lsq_slope(u, y, n), sc) + 0.0,
               slope_unit);
      rc = ctba_figure_line(f, p, label, x, y, n);
      if (!rc && mx && p < 2) {
        int c = 2 * p + side;
        size_t k = 0;
        for (size_t j = 0; j < ms->n; j++)
          if (isfinite(ms->v[5 * j + 1 + c]))
            mx[k] = brake ? -ms->v[5 * j] : ms->v[5 * j], my[k++] = ms->v[5 * j + 1 + c];
        if (k) rc = ctba_figure_markers(f, p, side ? "right (measured)" : "left (measured)", mx, my, k);
      }
    }
  }
  if (rc) snprintf(err, errlen, "K&C %s: cannot make the figure: %s", s->name, bg_status_string(rc));
  for (int e = 0; !rc && e < 2; e++) {
    snprintf(path, sizeof path, "%s/kc_%s.%s", dir, s->key, e ? "svg" : "png");
    rc = ctba_figure_write(f, path, err, errlen);
  }
  bg_free(mx);
  bg_free(x);
  ctba_figure_free(&f);
  return rc;
}

static int write_comparison_csv(const kc_cmp *cmp, int ncmp, const char *dir, char *err,
                                size_t errlen) {
  char path[4096];
  snprintf(path, sizeof path, "%s/kc_comparison.csv", dir);
  bg_afile *af = NULL;
  int rc = bg_afile_open(&af, path, err, errlen);
  if (rc) return rc;
  FILE *o = bg_afile_stream(af);
  fprintf(o, "test,curve,points,slope_unit,sim_slope,measured_slope,ratio,sign_agree,rms_deg\n");
  for (int i = 0; i < ncmp; i++)
    fprintf(o, "%s,%s,%d,deg/%s,%.9g,%.9g,%.9g,%d,%.9g\n", ctba_kc_test_name(cmp[i].test),
            meas_curve[cmp[i].curve], cmp[i].npoints, kc_specs[cmp[i].test].xunit,
            cmp[i].sim_slope, cmp[i].meas_slope, cmp[i].ratio, cmp[i].sign_agree, cmp[i].rms_deg);
  return bg_afile_commit(&af, err, errlen);
}

int ctba_kc_write(const ctba_ctx *ctx, const ctba_kc_result *res, int nres, const char *dir,
                  const char *measured_csv, bg_json *json, FILE *table, char *err,
                  size_t errlen) {
  (void)ctx;
  kc_measured meas;
  kc_cmp *cmp = NULL;
  int ncmp = 0, rc = 0;
  memset(&meas, 0, sizeof meas);
  if (err && errlen) err[0] = 0;
  for (int i = 0; i < nres; i++)
    if (!res[i].curves || (unsigned)res[i].test >= CTBA_KC_NTESTS) {
      snprintf(err, errlen, "K&C: result %d has no curves", i);
      return BG_EARG;
    }
  /* everything that can be refused is checked before the first file is written */
  if (measured_csv) {
    if ((rc = meas_read(measured_csv, res, nres, &meas, err, errlen))) return rc;
    cmp = bg_calloc((size_t)(4 * (nres > 0 ? nres : 1)), sizeof *cmp);
    if (!cmp || (ncmp = kc_compare(&meas, res, nres, cmp)) < 0) {
      snprintf(err, errlen, "out of memory");
      rc = BG_ENOMEM;
      goto done;
    }
  }
  if (dir) {
    char path[4096];
    if ((rc = bg_cli_mkdir_p(dir, err, errlen))) goto done;
    for (int i = 0; !rc && i < nres; i++) {
      snprintf(path, sizeof path, "%s/kc_%s.csv", dir, ctba_kc_test_key(res[i].test));
      rc = ctba_table_write_csv(res[i].curves, path, err, errlen);
      if (!rc) rc = write_figure(&res[i], measured_csv ? &meas.t[res[i].test] : NULL, dir, err, errlen);
    }
    if (!rc && measured_csv) rc = write_comparison_csv(cmp, ncmp, dir, err, errlen);
    if (!rc) {
      bg_json *j = bg_json_new();
      if (!j) {
        snprintf(err, errlen, "out of memory");
        rc = BG_ENOMEM;
        goto done;
      }
      bg_json_begin_object(j);
      json_all(j, res, nres, 0, measured_csv, cmp, ncmp);
      bg_json_end_object(j);
      snprintf(path, sizeof path, "%s/kc.json", dir);
      rc = bg_json_write_file(j, path, err, errlen);
      bg_json_free(&j);
    }
    if (rc) goto done;
  }
  if (json) {
    json_all(json, res, nres, 0, measured_csv, cmp, ncmp);
    if (bg_json_errmsg(json)[0]) {
      snprintf(err, errlen, "K&C JSON: %s", bg_json_errmsg(json));
      rc = BG_ESTATE;
    }
  }
  if (table) print_table(table, res, nres, measured_csv, cmp, ncmp);
done:
  bg_free(cmp);
  meas_free(&meas);
  return rc;
}

/* ---- command ---------------------------------------------------------------------------- */

int ctba_cmd_kc(ctba_ctx *ctx, int argc, char **argv) {
  ctba_kc_test tests[CTBA_KC_NTESTS];
  int ntests = 0, steps = 50, all = 0;
  const char *measured = NULL;
  for (int i = 0; i < argc; i++) {
    const char *a = argv[i];
    if (!strcmp(a, "--steps") || !strcmp(a, "--measured")) {
      if (i + 1 >= argc) {
        fprintf(stderr, "ctba kc: error: option %s needs a value\n", a);
        return 2;
      }
      const char *v = argv[++i];
      if (!strcmp(a, "--measured")) {
        measured = v;
        continue;
      }
      char *ep;
      errno = 0;
      long s = strtol(v, &ep, 10);
      if (ep == v || *ep || errno || s < 2 || s > 100000) {
        fprintf(stderr, "ctba kc: error: --steps '%s': expected an integer from 2 to 100000\n", v);
        return 2;
      }
      steps = (int)s;
    } else if (!strcmp(a, "all")) {
      all = 1;
    } else if (a[0] != '-' && kc_test_lookup(a) >= 0) {
      ctba_kc_test t = (ctba_kc_test)kc_test_lookup(a);
      int dup = 0;
      for (int k = 0; k < ntests; k++) dup |= tests[k] == t;
      if (!dup) tests[ntests++] = t;
    } else {
      fprintf(stderr, "ctba kc: error: unknown %s '%s' (tests: bump, roll, lateral, brake-left, "
                      "brake-right, all; options: --steps N, --measured FILE.csv)\n",
              a[0] == '-' ? "option" : "test", a);
      return 2;
    }
  }
  if (all || !ntests) {
    ntests = CTBA_KC_NTESTS;
    for (int t = 0; t < CTBA_KC_NTESTS; t++) tests[t] = (ctba_kc_test)t;
  }
  const char *dir = ctx->out_dir ? ctx->out_dir : "ctba-kc";
  char err[1024] = "";
  ctba_kc_result res[CTBA_KC_NTESTS];
  int rc = ctba_kc_run_tests(ctx, tests, ntests, steps, 1.0, res, err, sizeof err);
  if (rc) {
    fprintf(stderr, "ctba kc: error: %s\n", err);
    return 1;
  }
  bg_json *j = NULL;
  if (ctx->json) {
    j = bg_json_new();
    if (!j) {
      fprintf(stderr, "ctba kc: error: out of memory\n");
      rc = 1;
      goto done;
    }
    bg_json_begin_object(j);
  }
  rc = ctba_kc_write(ctx, res, ntests, dir, measured, j, j ? NULL : stdout, err, sizeof err);
  if (rc) {
    /* measured-data errors already read FILE:LINE:COL: error: ... */
    if (measured && !strncmp(err, measured, strlen(measured))) fprintf(stderr, "%s\n", err);
    else fprintf(stderr, "ctba kc: error: %s\n", err);
    rc = 1;
    goto done;
  }
  if (j) {
    bg_json_end_object(j);
    bg_json_finish(j);
    fputs(bg_json_text(j, NULL), stdout);
  } else if (!ctx->quiet) {
    printf("\ncurves and plots in %s/\n", dir);
  }
done:
  bg_json_free(&j);
  for (int i = 0; i < ntests; i++) ctba_kc_result_free(&res[i]);
  return rc;
}
