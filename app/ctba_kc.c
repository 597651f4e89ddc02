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
#include "ctba_kc.h"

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

const kc_spec kc_specs[CTBA_KC_NTESTS] = {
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

int kc_test_lookup(const char *name) {
  for (int t = 0; t < CTBA_KC_NTESTS; t++)
    if (!strcmp(name, kc_specs[t].name) || !strcmp(name, kc_specs[t].key)) return t;
  return -1;
}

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


const kc_metric_def kc_metrics[] = {
#define X(t, name, label, unit, typ) {CTBA_KC_##t, name, label, unit, typ},
    KC_METRIC_LIST(X)
#undef X
};
const int kc_nmetrics = (int)(sizeof kc_metrics / sizeof kc_metrics[0]);

/* ---- small numerics --------------------------------------------------------------------- */

/* Least-squares slope of y over x (non-finite pairs skipped); NaN with fewer than 2 points or
** no spread in x. */
double kc_lsq_slope(const double *x, const double *y, size_t n) {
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

/* Largest |toe| or |camber| (to body or ground) of the curves over the span of x[] (the fit's
** abscissa, n points); 0 when there is no spread. */
double kc_angle_slope_scale(const double *const *c, const double *x, size_t n) {
  double amax = 0, lo = HUGE_VAL, hi = -HUGE_VAL;
  for (size_t i = 0; i < n; i++) {
    if (isfinite(x[i])) lo = fmin(lo, x[i]), hi = fmax(hi, x[i]);
    for (int k = COL_TOE_L; k <= COL_CAMG_R; k++)
      if (isfinite(c[k][i])) amax = fmax(amax, fabs(c[k][i]));
  }
  return hi > lo ? amax / (hi - lo) : 0;
}

/* v, or 0 when it is zero to round-off at the given scale (also turns -0 into 0). */
double kc_snap_zero(double v, double scale) {
  return isfinite(v) && fabs(v) <= ZERO_SLOPE * scale ? 0.0 : v;
}

/* Linear interpolation of the curve (x[], y[]) at xq; NaN outside it.  x may run either way. */
double kc_interp(const double *x, const double *y, size_t n, double xq) {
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

/* The half track and the static equilibrium with every pad force at zero (the start of every
** test), from the model's initial state, for the parameters in the model now. */
static int rig_static(ctba_kc_rig *r, char *err, size_t errlen) {
  int iw = bg_model_param_index(r->m, "w2"), rc;
  r->w2 = iw >= 0 ? bg_model_param_value(r->m, iw) : NAN;
  if (!(r->w2 > 0)) {
    snprintf(err, errlen, "K&C rig: the model has no positive parameter 'w2' (half track)");
    return BG_ENAME;
  }
  if ((rc = bg_model_initial_state(r->m, r->x)) || (rc = rig_load(r, NULL, 0)) ||
      (rc = rig_solve(r, err, errlen))) {
    if (rc && !err[0]) snprintf(err, errlen, "K&C rig: %s", bg_model_errmsg(r->m));
    return rc;
  }
  memcpy(r->xs, r->x, (size_t)(r->n > 0 ? r->n : 1) * sizeof *r->x);
  return 0;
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
  size_t nx = (size_t)(r->n > 0 ? r->n : 1);
  r->x = bg_calloc(nx, sizeof *r->x);
  r->xs = bg_calloc(nx, sizeof *r->xs);
  r->y = bg_calloc((size_t)(r->ny > 0 ? r->ny : 1), sizeof *r->y);
  if (!r->x || !r->xs || !r->y) {
    snprintf(err, errlen, "out of memory");
    ctba_kc_rig_free(&r);
    return BG_ENOMEM;
  }
  if ((rc = rig_static(r, err, errlen))) {
    ctba_kc_rig_free(&r);
    return rc;
  }
  *out = r;
  return 0;
}

int ctba_kc_rig_update(ctba_kc_rig *r, const ctba_params *p, char *err, size_t errlen) {
  if (err && errlen) err[0] = 0;
  if (!r || !p) return bg_cli_err(err, errlen, BG_EARG, "no rig or parameter set");
  int rc = ctba_push_params(p, r->m, err, errlen);
  return rc ? rc : rig_static(r, err, errlen);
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
  for (int i = 0; i < kc_nmetrics; i++) {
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
      set_metric(res, "wheel_rate_N_per_mm", kc_lsq_slope(c[COL_X], v, n));
      sc = kc_angle_slope_scale(c, u, n);
      set_metric(res, "bump_steer_deg_per_m", kc_snap_zero(kc_lsq_slope(u, w, n), sc));
      set_metric(res, "bump_camber_deg_per_m", kc_snap_zero(kc_lsq_slope(u, z, n), sc));
      break;
    case CTBA_KC_ROLL: {
      const double *phi = c[COL_X];
      sc = kc_angle_slope_scale(c, phi, n);
      set_metric(res, "roll_stiffness_Nm_per_deg", kc_lsq_slope(phi, c[COL_MROLL], n));
      set_metric(res, "roll_steer_deg_per_deg", kc_snap_zero(0.5 * (kc_lsq_slope(phi, c[COL_TOE_R], n) -
                                                                 kc_lsq_slope(phi, c[COL_TOE_L], n)), sc));
      set_metric(res, "roll_camber_deg_per_deg", kc_snap_zero(0.5 * (kc_lsq_slope(phi, c[COL_CAMG_R], n) -
                                                                  kc_lsq_slope(phi, c[COL_CAMG_L], n)), sc));
      break;
    }
    case CTBA_KC_LATERAL:
      for (size_t i = 0; i < n; i++) {
        u[i] = 0.5 * c[COL_X][i];                             /* force per wheel [kN] */
        v[i] = 1e3 * c[COL_X][i];                             /* total force [N] */
        w[i] = 0.5 * (c[COL_WCY_L][i] + c[COL_WCY_R][i]);     /* lateral travel [mm] */
      }
      sc = kc_angle_slope_scale(c, u, n);
      set_metric(res, "lateral_stiffness_N_per_mm", kc_lsq_slope(w, v, n));
      set_metric(res, "compliance_steer_deg_per_kN", kc_snap_zero(0.5 * (kc_lsq_slope(u, c[COL_TOE_R], n) -
                                                                      kc_lsq_slope(u, c[COL_TOE_L], n)), sc));
      set_metric(res, "camber_compliance_deg_per_kN", kc_snap_zero(0.5 * (kc_lsq_slope(u, c[COL_CAM_R], n) -
                                                                       kc_lsq_slope(u, c[COL_CAM_L], n)), sc));
      break;
    case CTBA_KC_BRAKE_LEFT:
    case CTBA_KC_BRAKE_RIGHT: {
      int left = res->test == CTBA_KC_BRAKE_LEFT;
      for (size_t i = 0; i < n; i++) u[i] = -c[COL_X][i];      /* braking force [kN] */
      sc = kc_angle_slope_scale(c, u, n);
      set_metric(res, "longitudinal_stiffness_N_per_mm",
                 kc_lsq_slope(c[left ? COL_WCX_L : COL_WCX_R], c[left ? COL_FX_L : COL_FX_R], n));
      set_metric(res, "compliance_steer_deg_per_kN.left", kc_snap_zero(kc_lsq_slope(u, c[COL_TOE_L], n), sc));
      set_metric(res, "compliance_steer_deg_per_kN.right", kc_snap_zero(kc_lsq_slope(u, c[COL_TOE_R], n), sc));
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

