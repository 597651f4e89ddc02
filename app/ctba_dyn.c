/*
** ctba_dyn.c -- handling simulations of the vehicle composition: the ISO 7401 step steer and
** scenario files.
**
** Both run vehicle.bg from the straight-running equilibrium at the test speed (U0 set, inputs
** zero, bg_model_equilibrium) with the forward speed held by the bond graph's proportional
** speed controller (param speed_gain), then integrate with every input replaced by a closure of
** time (bg_model_set_input_fn).  An input channel is a list of terms summed at each call: ramps
** and steps, half-cosine bumps and potholes turned into road vertical velocity at the speed,
** and CSV series interpolated linearly; the terms live in a dyn_chan the caller owns for the
** run.  Integration is split at input breakpoints that fall on the output grid, so a step is
** met at a segment boundary rather than by step-size rejection.  The samples go into a
** ctba_table (one column per quantity, display units) that the writers turn into CSV, .mat,
** JSON and figures.  ISO 7401 metrics come from ctba_response_analyse on a 1 ms grid.
*/
#include "ctba.h"
#include "ctba_out.h"


#include <ctype.h>
#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#define DEG (180.0 / 3.14159265358979323846)
#define PI 3.14159265358979323846
#define KPH 3.6
#define FINE_DT 0.001          /* analysis grid of the step steer, s */
#define SS_WINDOW 0.5          /* steady state: mean over the last 0.5 s */
#define DEFAULT_GAIN 1500.0    /* N m s/m, see docs/dynamics.md */

/* ---- input signals ---------------------------------------------------------------------- */

typedef enum { TERM_RAMP, TERM_BUMP, TERM_SERIES } term_kind;

typedef struct {
  size_t n;
  double *t, *v;               /* v: value (SI) at t, t increasing */
} dyn_series;

typedef struct {
  term_kind kind;
  double at;                   /* start time (s), delay included */
  double amp;                  /* RAMP: final value; BUMP: height (m, negative: pothole) */
  double dur;                  /* RAMP: ramp time (0 = step); BUMP: time to cross it (s) */
  const dyn_series *ser;       /* SERIES: values, shifted by at */
  int deriv;                   /* SERIES: feed d(value)/dt (a height profile) */
} dyn_term;

typedef struct {
  dyn_term *terms;
  int nterms, cap;
} dyn_chan;

static double series_at(const dyn_series *s, double t, int deriv) {
  if (s->n == 0) return 0;
  if (t <= s->t[0] || t >= s->t[s->n - 1]) return deriv ? 0 : s->v[t <= s->t[0] ? 0 : s->n - 1];
  size_t lo = 0, hi = s->n - 1;
  while (hi - lo > 1) {
    size_t mid = (lo + hi) / 2;
    if (s->t[mid] <= t) lo = mid;
    else hi = mid;
  }
  double dt = s->t[hi] - s->t[lo];
  double slope = dt > 0 ? (s->v[hi] - s->v[lo]) / dt : 0;
  return deriv ? slope : s->v[lo] + slope * (t - s->t[lo]);
}

static double term_at(const dyn_term *k, double t) {
  double tau = t - k->at;
  switch (k->kind) {
  case TERM_RAMP:
    if (tau < 0) return 0;
    if (k->dur <= 0 || tau >= k->dur) return k->amp;
    return k->amp * tau / k->dur;
  case TERM_BUMP:
    /* h = H/2 (1 - cos(2 pi tau/T)) over the crossing time T: v = H pi/T sin(2 pi tau/T) */
    if (tau < 0 || tau > k->dur) return 0;
    return k->amp * PI / k->dur * sin(2 * PI * tau / k->dur);
  case TERM_SERIES:
    return series_at(k->ser, tau, k->deriv);
  }
  return 0;
}

static double chan_value(double t, void *ud) {
  const dyn_chan *c = ud;
  double v = 0;
  for (int i = 0; i < c->nterms; i++) v += term_at(&c->terms[i], t);
  return v;
}

static int chan_add(dyn_chan *c, const dyn_term *k) {
  if (c->nterms == c->cap) {
    int cap = c->cap ? 2 * c->cap : 4;
    dyn_term *p = bg_realloc(c->terms, (size_t)cap * sizeof *p);
    if (!p) return BG_ENOMEM;
    c->terms = p;
    c->cap = cap;
  }
  c->terms[c->nterms++] = *k;
  return 0;
}

/* Times where a term's value or slope jumps. */
static int term_breaks(const dyn_term *k, double *b) {
  switch (k->kind) {
  case TERM_RAMP:
    b[0] = k->at;
    b[1] = k->at + k->dur;
    return k->dur > 0 ? 2 : 1;
  case TERM_BUMP:
    b[0] = k->at;
    b[1] = k->at + k->dur;
    return 2;
  case TERM_SERIES:
    b[0] = k->at + (k->ser->n ? k->ser->t[0] : 0);
    b[1] = k->at + (k->ser->n ? k->ser->t[k->ser->n - 1] : 0);
    return 2;
  }
  return 0;
}

/* ---- the run: equilibrium, inputs, segmented integration ------------------------------- */

enum { IN_VFL, IN_VFR, IN_VRL, IN_VRR, IN_DELTA, IN_TAURL, IN_TAURR, NIN };
static const char *const in_names[NIN] = {"v_fl", "v_fr", "v_rl", "v_rr", "delta", "tau_rl", "tau_rr"};

/* Recorded columns: name, unit, model output (NULL: computed), scale to the display unit. */
#define HIST_LIST(X)                                         \
  X(T, "t", "s", NULL, 1)                                    \
  X(DELTA, "delta", "deg", NULL, DEG)                        \
  X(YAW, "yaw_rate", "deg/s", "yaw_rate", DEG)               \
  X(AY, "lat_accel", "m/s^2", "lat_accel", 1)                \
  X(BETA, "sideslip", "deg", "sideslip", DEG)                \
  X(ROLL, "roll", "deg", "roll", DEG)                        \
  X(SPEED, "speed", "km/h", "U", KPH)                        \
  X(TOE_RL, "toe_rl", "deg", "toe_rl", DEG)                  \
  X(TOE_RR, "toe_rr", "deg", "toe_rr", DEG)                  \
  X(CAM_RL, "camber_rl", "deg", "camber_rl", DEG)            \
  X(CAM_RR, "camber_rr", "deg", "camber_rr", DEG)            \
  X(FY_F, "Fy_f", "N", "Fy_f", 1)                            \
  X(FY_RL, "Fy_rl", "N", "Fy_rl", 1)                         \
  X(FY_RR, "Fy_rr", "N", "Fy_rr", 1)                         \
  X(FX_RL, "Fx_rl", "N", "Fx_rl", 1)                         \
  X(FX_RR, "Fx_rr", "N", "Fx_rr", 1)                         \
  X(N_FL, "N_fl", "N", "N_fl", 1)                            \
  X(N_FR, "N_fr", "N", "N_fr", 1)                            \
  X(N_RL, "N_rl", "N", "N_rl", 1)                            \
  X(N_RR, "N_rr", "N", "N_rr", 1)                            \
  X(TQ_RL, "drive_torque_rl", "N m", NULL, 1)                \
  X(TQ_RR, "drive_torque_rr", "N m", NULL, 1)                \
  X(V_FL, "v_road_fl", "m/s", NULL, 1)                       \
  X(V_FR, "v_road_fr", "m/s", NULL, 1)                       \
  X(V_RL, "v_road_rl", "m/s", NULL, 1)                       \
  X(V_RR, "v_road_rr", "m/s", NULL, 1)

enum {
#define X(id, name, unit, out, scale) H_##id,
  HIST_LIST(X)
#undef X
  NHIST
};
static const struct {
  const char *name, *unit, *out;
  double scale;
} hist_cols[NHIST] = {
#define X(id, name, unit, out, scale) {name, unit, out, scale},
    HIST_LIST(X)
#undef X
};

typedef struct {
  bg_model *m;
  dyn_chan chan[NIN];
  int in_idx[NIN];
  int out_idx[NHIST];
  int ip_u0, ip_gain;
  double u0, gain;
  double t_end, dt;            /* run length, sample interval */
  int keep_every;              /* rows kept in the table: every k-th sample */
  long nsample;                /* samples seen (skips segment starts after the first) */
  int skip_first;
  ctba_table *tab;
  /* optional fine-grid copies for the analysis */
  double *ft, *fyaw, *fay;
  size_t fn, fcap;
  ctba_progress prog;
  int progress;
  int fail;                    /* a status from inside the callback */
} dyn_run;

static void run_free(dyn_run *r) {
  for (int i = 0; i < NIN; i++) bg_free(r->chan[i].terms);
  bg_free(r->ft);
  bg_free(r->fyaw);
  bg_free(r->fay);
  ctba_table_free(&r->tab);
}

static int set_err(char *err, size_t errlen, int rc, const char *fmt, ...) {
  if (err && errlen) {
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(err, errlen, fmt, ap);
    va_end(ap);
  }
  return rc;
}

/* Look up everything by name; missing speed_gain is allowed (speed then free, flagged). */
static int run_bind(dyn_run *r, bg_model *m, char *err, size_t errlen) {
  r->m = m;
  for (int i = 0; i < NIN; i++)
    if ((r->in_idx[i] = ctba_in_index(m, in_names[i], err, errlen)) < 0) return BG_ENAME;
  for (int i = 0; i < NHIST; i++) {
    r->out_idx[i] = -1;
    if (hist_cols[i].out && (r->out_idx[i] = ctba_out_index(m, hist_cols[i].out, err, errlen)) < 0)
      return BG_ENAME;
  }
  r->ip_u0 = bg_model_param_index(m, "U0");
  if (r->ip_u0 < 0) return set_err(err, errlen, BG_ENAME, "the model has no parameter 'U0'");
  r->ip_gain = bg_model_param_index(m, "speed_gain");
  r->tab = ctba_table_new();
  if (!r->tab) return set_err(err, errlen, BG_ENOMEM, "out of memory");
  for (int i = 0; i < NHIST; i++)
    if (ctba_table_add_column(r->tab, hist_cols[i].name, hist_cols[i].unit))
      return set_err(err, errlen, BG_ENOMEM, "out of memory");
  return 0;
}

static int fine_push(dyn_run *r, double t, double yaw, double ay) {
  if (r->fn == r->fcap) {
    size_t cap = r->fcap ? 2 * r->fcap : 4096;
    double *a = bg_realloc(r->ft, cap * sizeof *a);
    if (!a) return BG_ENOMEM;
    r->ft = a;
    if (!(a = bg_realloc(r->fyaw, cap * sizeof *a))) return BG_ENOMEM;
    r->fyaw = a;
    if (!(a = bg_realloc(r->fay, cap * sizeof *a))) return BG_ENOMEM;
    r->fay = a;
    r->fcap = cap;
  }
  r->ft[r->fn] = t;
  r->fyaw[r->fn] = yaw;
  r->fay[r->fn] = ay;
  r->fn++;
  return 0;
}

static int on_sample(double t, const double *x, const double *y, void *ud) {
  dyn_run *r = ud;
  (void)x;
  if (r->skip_first) {
    r->skip_first = 0;
    return 0;
  }
  long k = r->nsample++;
  double U = y[r->out_idx[H_SPEED]];
  double row[NHIST];
  for (int i = 0; i < NHIST; i++)
    row[i] = r->out_idx[i] >= 0 ? y[r->out_idx[i]] * hist_cols[i].scale : 0;
  row[H_T] = t;
  row[H_DELTA] = chan_value(t, &r->chan[IN_DELTA]) * DEG;
  double hold = r->ip_gain >= 0 ? r->gain * (r->u0 - U) / 2 : 0;
  row[H_TQ_RL] = chan_value(t, &r->chan[IN_TAURL]) + hold;
  row[H_TQ_RR] = chan_value(t, &r->chan[IN_TAURR]) + hold;
  for (int c = 0; c < 4; c++) row[H_V_FL + c] = chan_value(t, &r->chan[IN_VFL + c]);
  if (r->ft && fine_push(r, t, row[H_YAW], row[H_AY])) {
    r->fail = BG_ENOMEM;
    return 1;
  }
  if (k % r->keep_every == 0 || t >= r->t_end - 1e-9) {
    if (ctba_table_append_row(r->tab, row)) {
      r->fail = BG_ENOMEM;
      return 1;
    }
  }
  if (r->progress) ctba_progress_update(&r->prog, t / r->t_end);
  return 0;
}

static int cmp_double(const void *a, const void *b) {
  double x = *(const double *)a, y = *(const double *)b;
  return x < y ? -1 : x > y;
}

/* Equilibrium at U0 with zero inputs, then the closures in, then the integration. */
static int run_sim(dyn_run *r, const bg_sim_opts *so, char *err, size_t errlen) {
  bg_model *m = r->m;
  int n = bg_model_nstates(m), rc;
  if (bg_model_set_param(m, r->ip_u0, r->u0))
    return set_err(err, errlen, BG_EVALUE, "U0: %s", bg_model_errmsg(m));
  if (r->ip_gain >= 0 && bg_model_set_param(m, r->ip_gain, r->gain))
    return set_err(err, errlen, BG_EVALUE, "speed_gain: %s", bg_model_errmsg(m));
  double *x = bg_calloc((size_t)n + 1, sizeof *x);
  double *yv = bg_calloc((size_t)bg_model_noutputs(m) + 1, sizeof *yv);
  if (!x || !yv) {
    bg_free(x);
    bg_free(yv);
    return set_err(err, errlen, BG_ENOMEM, "out of memory");
  }
  for (int i = 0; i < NIN; i++) bg_model_set_input_value(m, r->in_idx[i], 0.0);
  bg_model_initial_state(m, x);
  rc = bg_model_equilibrium(m, 0.0, x);
  if (!rc) rc = bg_model_outputs(m, 0.0, x, yv);
  if (rc) {
    set_err(err, errlen, rc, "straight-running equilibrium at %.1f km/h: %s", r->u0 * KPH, bg_model_errmsg(m));
    goto done;
  }
  if (fabs(yv[r->out_idx[H_SPEED]] - r->u0) > 1e-3 * fmax(1, r->u0)) {
    rc = set_err(err, errlen, BG_ESOLVER, "straight-running equilibrium: speed %.3f km/h, not %.3f",
                 yv[r->out_idx[H_SPEED]] * KPH, r->u0 * KPH);
    goto done;
  }
  for (int i = 0; i < NIN; i++) bg_model_set_input_fn(m, r->in_idx[i], chan_value, &r->chan[i]);

  /* segment ends: breakpoints on the output grid (others are left to error control) */
  int nb = 0, cap = 2;
  for (int i = 0; i < NIN; i++) cap += 2 * r->chan[i].nterms;
  double *br = bg_malloc((size_t)cap * sizeof *br);
  if (!br) {
    rc = set_err(err, errlen, BG_ENOMEM, "out of memory");
    goto done;
  }
  for (int i = 0; i < NIN; i++)
    for (int k = 0; k < r->chan[i].nterms; k++) {
      double b[2];
      int nk = term_breaks(&r->chan[i].terms[k], b);
      for (int j = 0; j < nk; j++) {
        double g = floor(b[j] / r->dt + 0.5);
        if (b[j] > 0 && b[j] < r->t_end && fabs(b[j] - g * r->dt) < 1e-9) br[nb++] = g * r->dt;
      }
    }
  br[nb++] = r->t_end;
  qsort(br, (size_t)nb, sizeof *br, cmp_double);
  double t = 0;
  r->skip_first = 0;
  for (int i = 0; i < nb && !rc; i++) {
    if (br[i] <= t + 0.5 * r->dt) continue;
    rc = bg_model_simulate(m, so, t, x, br[i], r->dt, on_sample, r, NULL);
    if (r->fail) rc = set_err(err, errlen, r->fail, "out of memory");
    else if (rc) set_err(err, errlen, rc, "simulation from t = %g s: %s", t, bg_model_errmsg(m));
    t = br[i];
    r->skip_first = 1;
  }
  bg_free(br);
done:
  for (int i = 0; i < NIN; i++) bg_model_set_input_fn(m, r->in_idx[i], NULL, NULL);
  bg_free(x);
  bg_free(yv);
  return rc;
}

/* ---- ISO 7401 analysis ------------------------------------------------------------------ */

int ctba_response_analyse(const double *t, const double *y, size_t n, double t0, ctba_response *r) {
  memset(r, 0, sizeof *r);
  r->response_time = r->peak_time = r->peak = NAN;
  if (!t || !y || n < 3) return BG_EARG;
  double tend = t[n - 1], sum = 0;
  size_t cnt = 0, w0 = n;
  for (size_t i = 0; i < n; i++)
    if (t[i] >= tend - SS_WINDOW - 1e-12) {
      if (w0 == n) w0 = i;
      sum += y[i];
      cnt++;
    }
  if (cnt == 0) return BG_EARG;
  double ss = sum / (double)cnt, s = ss < 0 ? -1 : 1, dev = 0;
  r->steady = ss;
  for (size_t i = w0; i < n; i++) dev = fmax(dev, fabs(y[i] - ss));
  r->settled = ss != 0 && dev <= 0.02 * fabs(ss);
  if (ss == 0) return 0;
  /* first 90 % crossing after t0 */
  double lvl = 0.9 * fabs(ss);
  size_t i90 = n;
  for (size_t i = 1; i < n; i++) {
    if (t[i] < t0) continue;
    if (s * y[i] >= lvl) {
      double ya = s * y[i - 1], yb = s * y[i];
      double ta = t[i - 1], tb = t[i];
      double tc = yb > ya && ya < lvl ? ta + (lvl - ya) / (yb - ya) * (tb - ta) : tb;
      r->response_time = fmax(tc, t0) - t0;
      i90 = i;
      break;
    }
  }
  /* first local maximum after the 90 % crossing */
  r->overshoot_pct = 0;
  for (size_t i = i90 == n ? n : (i90 ? i90 : 1); i + 1 < n; i++) {
    double a = s * y[i - 1], b = s * y[i], c = s * y[i + 1];
    if (b >= a && b > c) {
      double den = a - 2 * b + c, off = den != 0 ? 0.5 * (a - c) / den : 0;
      double h = t[i + 1] - t[i];
      r->peak_time = t[i] + off * h - t0;
      r->peak = s * (b - 0.25 * (a - c) * off);
      r->overshoot_pct = 100 * (r->peak - ss) / ss;
      break;
    }
  }
  return 0;
}

/* ---- step steer ------------------------------------------------------------------------- */

void ctba_step_opts_default(ctba_step_opts *o) {
  o->speed_kph = 65;
  o->steer_deg = 3;
  o->ramp_s = 0.1;
  o->t_step_s = 0.5;
  o->t_end_s = 4;
  o->speed_gain = DEFAULT_GAIN;
  o->dt_out_s = 0.005;
  o->rtol = 1e-5;
  o->atol = 1e-7;
}

void ctba_step_result_free(ctba_step_result *r) {
  if (!r) return;
  ctba_table_free(&r->hist);
  r->nmetrics = 0;
}

double ctba_step_metric(const ctba_step_result *r, const char *key) {
  for (int i = 0; r && i < r->nmetrics; i++)
    if (!strcmp(r->metrics[i].name, key)) return r->metrics[i].value;
  return NAN;
}

static void metric(ctba_step_result *r, const char *name, const char *label, const char *unit, double v) {
  if (r->nmetrics >= CTBA_MAX_METRICS) return;
  ctba_metric *k = &r->metrics[r->nmetrics++];
  snprintf(k->name, sizeof k->name, "%s", name);
  snprintf(k->label, sizeof k->label, "%s", label);
  snprintf(k->unit, sizeof k->unit, "%s", unit);
  k->value = v;
}

static double tail_mean(const ctba_table *t, int col, double t_from) {
  const double *tt = ctba_table_column(t, H_T), *v = ctba_table_column(t, (size_t)col);
  size_t n = ctba_table_nrows(t), c = 0;
  double s = 0;
  for (size_t i = 0; i < n; i++)
    if (tt[i] >= t_from - 1e-12) {
      s += v[i];
      c++;
    }
  return c ? s / (double)c : NAN;
}

int ctba_step_steer_sim(bg_model *m, const ctba_step_opts *o, ctba_step_result *res, char *err, size_t errlen) {
  memset(res, 0, sizeof *res);
  if (!m || !o) return set_err(err, errlen, BG_EARG, "no model or options");
  if (!(o->speed_kph > 0) || !(o->t_end_s > o->t_step_s + o->ramp_s + SS_WINDOW) || !(o->ramp_s >= 0) ||
      !(o->t_step_s >= 0) || !(o->dt_out_s > 0) || !isfinite(o->steer_deg) || o->steer_deg == 0 || o->speed_gain < 0)
    return set_err(err, errlen, BG_EARG,
                   "need speed > 0, steer != 0, ramp >= 0, gain >= 0 and t_end > t_step + ramp + %.1f s",
                   SS_WINDOW);
  dyn_run r;
  memset(&r, 0, sizeof r);
  int rc = run_bind(&r, m, err, errlen);
  if (rc) {
    run_free(&r);
    return rc;
  }
  r.u0 = o->speed_kph / KPH;
  r.gain = o->speed_gain;
  r.t_end = o->t_end_s;
  r.dt = FINE_DT;
  r.keep_every = (int)fmax(1, floor(o->dt_out_s / FINE_DT + 0.5));
  dyn_term step = {TERM_RAMP, o->t_step_s, o->steer_deg / DEG, o->ramp_s, NULL, 0};
  if (chan_add(&r.chan[IN_DELTA], &step) || fine_push(&r, 0, 0, 0)) {
    run_free(&r);
    return set_err(err, errlen, BG_ENOMEM, "out of memory");
  }
  r.fn = 0;
  bg_sim_opts so = {o->rtol > 0 ? o->rtol : 1e-5, o->atol > 0 ? o->atol : 1e-7, 0, 0};
  rc = run_sim(&r, &so, err, errlen);
  if (rc) {
    run_free(&r);
    return rc;
  }
  double t0 = o->t_step_s + 0.5 * o->ramp_s, dr = o->steer_deg / DEG;
  ctba_response yaw, ay;
  ctba_response_analyse(r.ft, r.fyaw, r.fn, t0, &yaw);
  ctba_response_analyse(r.ft, r.fay, r.fn, t0, &ay);
  res->settled = yaw.settled && ay.settled;
  double tfrom = o->t_end_s - SS_WINDOW;
  metric(res, "yaw_rate_ss_deg_s", "steady yaw rate", "deg/s", yaw.steady);
  metric(res, "lat_accel_ss_m_s2", "steady lateral acceleration", "m/s^2", ay.steady);
  metric(res, "yaw_rate_gain_1_s", "yaw-rate gain (yaw rate / steer)", "1/s", yaw.steady / DEG / dr);
  metric(res, "yaw_rate_response_time_s", "yaw-rate response time (90 %)", "s", yaw.response_time);
  metric(res, "yaw_rate_peak_time_s", "yaw-rate peak response time", "s", yaw.peak_time);
  metric(res, "yaw_rate_overshoot_pct", "yaw-rate overshoot", "%", yaw.overshoot_pct);
  metric(res, "lat_accel_response_time_s", "lateral-acceleration response time (90 %)", "s", ay.response_time);
  metric(res, "roll_angle_ss_deg", "steady roll angle", "deg", tail_mean(r.tab, H_ROLL, tfrom));
  metric(res, "sideslip_ss_deg", "steady sideslip angle", "deg", tail_mean(r.tab, H_BETA, tfrom));
  const double *sp = ctba_table_column(r.tab, H_SPEED), *tq = ctba_table_column(r.tab, H_TQ_RL);
  size_t nr = ctba_table_nrows(r.tab);
  for (size_t i = 0; i < nr; i++) {
    res->speed_dev_max_kph = fmax(res->speed_dev_max_kph, fabs(sp[i] - o->speed_kph));
    res->drive_torque_max_Nm = fmax(res->drive_torque_max_Nm, fabs(tq[i]));
  }
  res->drive_torque_ss_Nm = tail_mean(r.tab, H_TQ_RL, tfrom);
  if (r.ip_gain < 0 && o->speed_gain > 0)
    fprintf(stderr, "ctba: warning: the model has no parameter 'speed_gain': the forward speed is not held\n");
  res->hist = r.tab;
  r.tab = NULL;
  run_free(&r);
  return 0;
}

int ctba_step_steer_run(const ctba_ctx *ctx, const ctba_step_opts *o, ctba_step_result *res, char *err,
                        size_t errlen) {
  bg_model *m;
  memset(res, 0, sizeof *res);
  int rc = ctba_build(ctx, "vehicle.bg", &m, err, errlen);
  if (rc) return rc;
  rc = ctba_step_steer_sim(m, o, res, err, errlen);
  bg_model_free(&m);
  return rc;
}

/* ---- writing ---------------------------------------------------------------------------- */

static int add_lines(ctba_figure *f, const ctba_table *t, int panel, const char *title, const char *ylabel,
                     const int *cols, const char *const *labels, int ncols) {
  const double *tt = ctba_table_column(t, H_T);
  size_t n = ctba_table_nrows(t);
  int rc = ctba_figure_panel(f, panel, title, "time [s]", ylabel);
  for (int i = 0; i < ncols && !rc; i++)
    rc = ctba_figure_line(f, panel, labels ? labels[i] : NULL, tt, ctba_table_column(t, (size_t)cols[i]), n);
  return rc;
}

static int write_fig(const ctba_figure *f, const char *dir, const char *base, char *err, size_t errlen) {
  char path[4200];
  static const char *const ext[] = {"png", "svg"};
  for (int e = 0; e < 2; e++) {
    snprintf(path, sizeof path, "%s/%s.%s", dir, base, ext[e]);
    int rc = ctba_figure_write(f, path, err, errlen);
    if (rc) return rc;
  }
  return 0;
}

/* The paper's Fig. 9 channels and more: the steering input, the response (yaw rate, lateral
** acceleration, sideslip and roll each on its own axis: a sideslip of 0.04 deg next to a roll of
** 2.5 deg would be a flat line), rear-axle kinematics, speed; and the tyre forces.  In the tyre
** figure each wheel keeps one colour and line style in both panels: the normal loads are added
** fl, fr, rl, rr, the lateral forces leave the fl and fr slots empty (zero-point series) so that
** rl and rr line up, and the front axle (one force for both front tyres) comes fifth. */
static int plot_hist(const ctba_table *t, const char *dir, const char *base, const char *title, char *err,
                     size_t errlen) {
  static const char *const lr[] = {"left (rl)", "right (rr)"};
  static const char *const corners[] = {"fl", "fr", "rl", "rr"};
  ctba_figure *f = ctba_figure_new(4, 2, title);
  if (!f) return set_err(err, errlen, BG_ENOMEM, "out of memory");
  ctba_figure_set_size(f, 1100, 1200);
  int c_d[] = {H_DELTA}, c_yaw[] = {H_YAW}, c_ay[] = {H_AY}, c_b[] = {H_BETA}, c_r[] = {H_ROLL}, c_sp[] = {H_SPEED};
  int c_toe[] = {H_TOE_RL, H_TOE_RR}, c_cam[] = {H_CAM_RL, H_CAM_RR};
  int rc = add_lines(f, t, 0, "steering input (front road-wheel angle, left +)", "delta [deg]", c_d, NULL, 1);
  if (!rc) rc = add_lines(f, t, 1, "yaw rate (left +)", "yaw rate [deg/s]", c_yaw, NULL, 1);
  if (!rc) rc = add_lines(f, t, 2, "lateral acceleration (left +)", "a_y [m/s^2]", c_ay, NULL, 1);
  if (!rc) rc = add_lines(f, t, 3, "forward speed", "speed [km/h]", c_sp, NULL, 1);
  if (!rc) rc = add_lines(f, t, 4, "sideslip angle at the CG", "sideslip [deg]", c_b, NULL, 1);
  if (!rc) rc = add_lines(f, t, 5, "body roll angle", "roll [deg]", c_r, NULL, 1);
  if (!rc) rc = add_lines(f, t, 6, "rear toe (toe-in +)", "toe [deg]", c_toe, lr, 2);
  if (!rc) rc = add_lines(f, t, 7, "rear camber (top-out +, to body)", "camber [deg]", c_cam, lr, 2);
  if (!rc) rc = write_fig(f, dir, base, err, errlen);
  else set_err(err, errlen, rc, "cannot build the figure");
  ctba_figure_free(&f);
  if (rc) return rc;
  char b2[256];
  snprintf(b2, sizeof b2, "%s_tyres", base);
  f = ctba_figure_new(1, 2, title);
  if (!f) return set_err(err, errlen, BG_ENOMEM, "out of memory");
  ctba_figure_set_size(f, 1100, 450);
  const double *tt = ctba_table_column(t, H_T);
  size_t n = ctba_table_nrows(t);
  int c_n[] = {H_N_FL, H_N_FR, H_N_RL, H_N_RR};
  rc = ctba_figure_panel(f, 0, "tyre lateral forces (left +)", "time [s]", "F_y [N]");
  for (int k = 0; k < 2 && !rc; k++) rc = ctba_figure_line(f, 0, NULL, tt, tt, 0);   /* fl, fr slots */
  if (!rc) rc = ctba_figure_line(f, 0, "rl", tt, ctba_table_column(t, H_FY_RL), n);
  if (!rc) rc = ctba_figure_line(f, 0, "rr", tt, ctba_table_column(t, H_FY_RR), n);
  if (!rc) rc = ctba_figure_line(f, 0, "front axle (fl + fr)", tt, ctba_table_column(t, H_FY_F), n);
  if (!rc) rc = add_lines(f, t, 1, "tyre normal loads", "N [N]", c_n, corners, 4);
  if (!rc) rc = write_fig(f, dir, b2, err, errlen);
  else set_err(err, errlen, rc, "cannot build the figure");
  ctba_figure_free(&f);
  return rc;
}

static int write_tables(const ctba_table *t, const char *dir, const char *base, char *err, size_t errlen) {
  char path[4200];
  int rc = bg_cli_mkdir_p(dir, err, errlen);
  if (rc) return rc;
  snprintf(path, sizeof path, "%s/%s.csv", dir, base);
  if ((rc = ctba_table_write_csv(t, path, err, errlen))) return rc;
  snprintf(path, sizeof path, "%s/%s.mat", dir, base);
  return ctba_table_write_mat(t, path, err, errlen);
}

static void json_files(bg_json *j, const char *base, int tyres) {
  static const char *const ext[] = {"csv", "mat", "png", "svg"};
  char name[300];
  bg_json_key(j, "files");
  bg_json_begin_array(j);
  for (int i = 0; i < 4; i++) {
    snprintf(name, sizeof name, "%s.%s", base, ext[i]);
    bg_json_string(j, name);
  }
  for (int i = 2; tyres && i < 4; i++) {
    snprintf(name, sizeof name, "%s_tyres.%s", base, ext[i]);
    bg_json_string(j, name);
  }
  bg_json_end_array(j);
}

int ctba_step_write(const ctba_step_result *r, const char *dir, bg_json *json, char *err, size_t errlen) {
  if (!r || !r->hist || !dir) return set_err(err, errlen, BG_EARG, "no step-steer result to write");
  int rc = write_tables(r->hist, dir, "step_steer", err, errlen);
  if (!rc) {
    /* the conditions from the histories: the final steer and the initial speed */
    const double *d = ctba_table_column(r->hist, H_DELTA), *u = ctba_table_column(r->hist, H_SPEED);
    size_t n = ctba_table_nrows(r->hist);
    char title[128];
    if (n && d && u)
      snprintf(title, sizeof title, "step steer %.3g deg, %.3g km/h", d[n - 1], u[0]);
    else
      snprintf(title, sizeof title, "step steer");
    rc = plot_hist(r->hist, dir, "step_steer", title, err, errlen);
  }
  if (rc || !json) return rc;
  bg_json_key(json, "metrics");
  bg_json_begin_object(json);
  for (int i = 0; i < r->nmetrics; i++) {
    bg_json_key(json, r->metrics[i].name);
    bg_json_number(json, r->metrics[i].value);
  }
  bg_json_end_object(json);
  bg_json_key(json, "run");
  bg_json_begin_object(json);
  bg_json_key(json, "settled");
  bg_json_bool(json, r->settled);
  bg_json_key(json, "speed_dev_max_kph");
  bg_json_number(json, r->speed_dev_max_kph);
  bg_json_key(json, "drive_torque_ss_N_m");
  bg_json_number(json, r->drive_torque_ss_Nm);
  bg_json_key(json, "drive_torque_max_N_m");
  bg_json_number(json, r->drive_torque_max_Nm);
  bg_json_end_object(json);
  json_files(json, "step_steer", 1);
  return 0;
}

/* ---- command-line helpers --------------------------------------------------------------- */

static int parse_num_opt(const char *opt, const char *s, double *v) {
  char *end;
  errno = 0;
  *v = strtod(s, &end);
  if (end == s || *end || errno || !isfinite(*v)) {
    fprintf(stderr, "ctba: error: option %s: '%s' is not a number\n", opt, s);
    return 2;
  }
  return 0;
}

static int show_metrics_text(const ctba_step_result *r, const ctba_step_opts *o) {
  printf("step steer: %.1f km/h, %.2f deg %s, ramp %.3f s at %.2f s, %.1f s\n", o->speed_kph, fabs(o->steer_deg),
         o->steer_deg > 0 ? "left" : "right", o->ramp_s, o->t_step_s, o->t_end_s);
  for (int i = 0; i < r->nmetrics; i++)
    printf("  %-44s %10.4g %s\n", r->metrics[i].label, r->metrics[i].value, r->metrics[i].unit);
  printf("  speed held within %.3f km/h; drive torque per rear wheel %.1f N m steady, %.1f N m max\n",
         r->speed_dev_max_kph, r->drive_torque_ss_Nm, r->drive_torque_max_Nm);
  if (!r->settled) printf("  warning: not settled over the last %.1f s: steady values are approximate\n", SS_WINDOW);
  return 0;
}

int ctba_cmd_step_steer(ctba_ctx *ctx, int argc, char **argv) {
  ctba_step_opts o;
  ctba_step_opts_default(&o);
  for (int i = 0; i < argc; i++) {
    static const char *const names[] = {"--speed", "--steer", "--ramp", "--t-end", "--t-step", "--speed-gain", "--dt"};
    double *dst[] = {&o.speed_kph, &o.steer_deg, &o.ramp_s, &o.t_end_s, &o.t_step_s, &o.speed_gain, &o.dt_out_s};
    int k = -1;
    for (int j = 0; j < 7; j++)
      if (!strcmp(argv[i], names[j])) k = j;
    if (k < 0) {
      fprintf(stderr, "ctba: error: step-steer: unknown argument '%s'\n", argv[i]);
      return 2;
    }
    if (i + 1 >= argc) {
      fprintf(stderr, "ctba: error: option %s needs a value\n", argv[i]);
      return 2;
    }
    if (parse_num_opt(argv[i], argv[i + 1], dst[k])) return 2;
    i++;
  }
  char err[1024];
  ctba_step_result r;
  if (ctba_step_steer_run(ctx, &o, &r, err, sizeof err)) {
    fprintf(stderr, "ctba: error: step steer: %s\n", err);
    return 1;
  }
  const char *dir = ctx->out_dir ? ctx->out_dir : "ctba-step-steer";
  bg_json *j = ctx->json ? bg_json_new_stream(stdout) : NULL;
  if (ctx->json && !j) {
    ctba_step_result_free(&r);
    fprintf(stderr, "ctba: error: out of memory\n");
    return 1;
  }
  if (j) {
    bg_json_begin_object(j);
    bg_json_key(j, "test");
    bg_json_string(j, "step_steer");
    bg_json_key(j, "speed_kph");
    bg_json_number(j, o.speed_kph);
    bg_json_key(j, "steer_deg");
    bg_json_number(j, o.steer_deg);
    bg_json_key(j, "ramp_s");
    bg_json_number(j, o.ramp_s);
    bg_json_key(j, "out_dir");
    bg_json_string(j, dir);
    /* the ISO 7401 metrics at the top level as well as under "metrics" (with the run's details) */
    for (int k = 0; k < r.nmetrics; k++) {
      bg_json_key(j, r.metrics[k].name);
      bg_json_number(j, r.metrics[k].value);
    }
  }
  int rc = ctba_step_write(&r, dir, j, err, sizeof err);
  if (rc) {
    fprintf(stderr, "ctba: error: step steer: %s\n", err);
    bg_json_free(&j);
    ctba_step_result_free(&r);
    return 1;
  }
  if (j) {
    bg_json_end_object(j);
    rc = bg_json_finish(j);
    bg_json_free(&j);
  } else if (!ctx->quiet) {
    show_metrics_text(&r, &o);
    printf("  results in %s/ (step_steer.csv .mat .png .svg, step_steer_tyres.png .svg)\n", dir);
  }
  ctba_step_result_free(&r);
  return rc ? 1 : 0;
}

/* ---- scenarios -------------------------------------------------------------------------- */

/* A parsed scenario: run settings and input terms per channel, with the road terms' geometry
** kept (length in m) until the speed is known. */
typedef struct {
  int chan;                    /* IN_* */
  term_kind kind;
  double at, amp, len_or_dur;  /* BUMP: length (m); RAMP: ramp (s) */
  int series;                  /* index into the series list, or -1 */
  int deriv;
  int delayed;                 /* rear wheel of a 'left/right/all' road line: at + L/U */
} scn_term;

struct ctba_scenario {
  char *path;
  double duration, dt, speed;  /* s, s, m/s */
  int hold;
  scn_term *terms;
  int nterms, cap;
  dyn_series *series;
  int nseries, scap;
};

void ctba_scenario_free(ctba_scenario **sp) {
  if (!sp || !*sp) return;
  ctba_scenario *s = *sp;
  for (int i = 0; i < s->nseries; i++) {
    bg_free(s->series[i].t);
    bg_free(s->series[i].v);
  }
  bg_free(s->series);
  bg_free(s->terms);
  bg_free(s->path);
  bg_free(s);
  *sp = NULL;
}

typedef struct {
  const char *file;
  int line;
  char *err;
  size_t errlen;
} scn_loc;

typedef struct {
  char text[512];
  int col;
} scn_tok;

static int scn_error(const scn_loc *L, int col, int rc, const char *fmt, ...) {
  char msg[700];
  va_list ap;
  va_start(ap, fmt);
  vsnprintf(msg, sizeof msg, fmt, ap);
  va_end(ap);
  return set_err(L->err, L->errlen, rc, "%s:%d:%d: error: %s", L->file, L->line, col, msg);
}

/* "30mm", "2deg", "-300" + separate unit token, "1.0s" -> SI value of the given dimension. */
static int scn_quantity(const scn_loc *L, const scn_tok *tok, const scn_tok *unit_tok, const char *si_unit,
                        const char *what, double *v) {
  const char *s = tok->text;
  const char *eq = strchr(s, '=');
  if (eq) s = eq + 1;
  char *end;
  errno = 0;
  double x = strtod(s, &end);
  if (end == s || errno || !isfinite(x) || memchr(s, 'x', (size_t)(end - s)) || memchr(s, 'X', (size_t)(end - s)))
    return scn_error(L, tok->col + (int)(s - tok->text), BG_ESYNTAX, "%s: expected a number near '%s'", what, s);
  const char *unit = *end ? end : unit_tok ? unit_tok->text : NULL;
  if (!unit || !*unit) {
    if (strcmp(si_unit, "1"))
      return scn_error(L, tok->col + (int)(end - tok->text), BG_EUNIT, "%s: '%s' needs a unit (%s)", what, tok->text,
                       si_unit);
    *v = x;
    return 0;
  }
  char uerr[256];
  if (bg_units_to_si(x, unit, si_unit, v, uerr, sizeof uerr))
    return scn_error(L, *end ? tok->col + (int)(end - tok->text) : unit_tok->col, BG_EUNIT, "%s: bad unit '%s': %s", what,
                     unit, uerr);
  return 0;
}

static int is_key(const scn_tok *t, const char *key) {
  size_t n = strlen(key);
  return !strncmp(t->text, key, n) && t->text[n] == '=';
}

/* Does this token look like a bare unit (follows a number: "s", "km/h", "N.m")? */
static int is_unit_word(const char *s) {
  return *s && !strchr(s, '=') && strcmp(s, "hold") && strcmp(s, "free") && strcmp(s, "at") &&
         (isalpha((unsigned char)s[0]) || s[0] == '%');
}

static int scn_add_term(ctba_scenario *s, const scn_term *t) {
  if (s->nterms == s->cap) {
    int cap = s->cap ? 2 * s->cap : 8;
    scn_term *p = bg_realloc(s->terms, (size_t)cap * sizeof *p);
    if (!p) return BG_ENOMEM;
    s->terms = p;
    s->cap = cap;
  }
  s->terms[s->nterms++] = *t;
  return 0;
}

/* Read a CSV of (time, value) rows; a first row that is not numeric is a header.  scale turns
** the value into SI. */
static int scn_read_csv(ctba_scenario *s, const scn_loc *L, const scn_tok *tok, const char *name, double scale,
                        int *index) {
  char path[4200];
  if (name[0] == '/') snprintf(path, sizeof path, "%s", name);
  else {
    const char *slash = strrchr(s->path, '/');
    snprintf(path, sizeof path, "%.*s%s", slash ? (int)(slash - s->path + 1) : 0, s->path, name);
  }
  FILE *f = fopen(path, "r");
  if (!f) return scn_error(L, tok->col, BG_EIO, "cannot open '%s': %s", path, strerror(errno));
  if (s->nseries == s->scap) {
    int cap = s->scap ? 2 * s->scap : 4;
    dyn_series *p = bg_realloc(s->series, (size_t)cap * sizeof *p);
    if (!p) {
      fclose(f);
      return scn_error(L, tok->col, BG_ENOMEM, "out of memory");
    }
    s->series = p;
    s->scap = cap;
  }
  dyn_series *ser = &s->series[s->nseries];
  memset(ser, 0, sizeof *ser);
  size_t cap = 0;
  char line[1024];
  int ln = 0, rc = 0;
  while (!rc && fgets(line, sizeof line, f)) {
    ln++;
    char *p = line;
    while (isspace((unsigned char)*p)) p++;
    if (!*p || *p == '#') continue;
    char *end;
    double tv = strtod(p, &end);
    if (end == p) {
      if (ser->n == 0 && ln <= 1) continue;   /* header */
      rc = set_err(L->err, L->errlen, BG_ESYNTAX, "%s:%d:1: error: expected 'time, value' numbers", path, ln);
      break;
    }
    p = end;
    while (isspace((unsigned char)*p) || *p == ',' || *p == ';') p++;
    double vv = strtod(p, &end);
    if (end == p || !isfinite(tv) || !isfinite(vv) || memchr(line, 'x', (size_t)(end - line)) ||
        memchr(line, 'X', (size_t)(end - line))) {   /* decimal numbers only, no hex */
      rc = set_err(L->err, L->errlen, BG_ESYNTAX, "%s:%d:%d: error: expected a value after the time", path, ln,
                   (int)(p - line) + 1);
      break;
    }
    if (ser->n && !(tv > ser->t[ser->n - 1])) {
      rc = set_err(L->err, L->errlen, BG_EVALUE, "%s:%d:1: error: times must increase (%g after %g)", path, ln, tv,
                   ser->t[ser->n - 1]);
      break;
    }
    if (ser->n == cap) {
      cap = cap ? 2 * cap : 256;
      double *a = bg_realloc(ser->t, cap * sizeof *a), *b;
      if (a) ser->t = a;
      b = a ? bg_realloc(ser->v, cap * sizeof *b) : NULL;
      if (!b) {
        rc = scn_error(L, tok->col, BG_ENOMEM, "out of memory");
        break;
      }
      ser->v = b;
    }
    ser->t[ser->n] = tv;
    ser->v[ser->n] = vv * scale;
    ser->n++;
  }
  fclose(f);
  if (!rc && ser->n < 2) rc = set_err(L->err, L->errlen, BG_EVALUE, "%s: error: needs at least two rows", path);
  if (rc) {
    bg_free(ser->t);
    bg_free(ser->v);
    return rc;
  }
  *index = s->nseries++;
  return 0;
}

static int corner_chans(const char *w, int *ch, int *delayed) {
  static const struct {
    const char *name;
    int n, ch[4], del[4];
  } tab[] = {
      {"fl", 1, {IN_VFL}, {0}},
      {"fr", 1, {IN_VFR}, {0}},
      {"rl", 1, {IN_VRL}, {0}},
      {"rr", 1, {IN_VRR}, {0}},
      {"left", 2, {IN_VFL, IN_VRL}, {0, 1}},
      {"right", 2, {IN_VFR, IN_VRR}, {0, 1}},
      {"all", 4, {IN_VFL, IN_VFR, IN_VRL, IN_VRR}, {0, 0, 1, 1}},
  };
  for (size_t i = 0; i < sizeof tab / sizeof tab[0]; i++)
    if (!strcmp(w, tab[i].name)) {
      for (int k = 0; k < tab[i].n; k++) {
        ch[k] = tab[i].ch[k];
        delayed[k] = tab[i].del[k];
      }
      return tab[i].n;
    }
  return 0;
}

/* road WHERE bump|pothole|csv ...   steer step|csv ...   torque WHERE step|csv ... */
static int scn_input_line(ctba_scenario *s, const scn_loc *L, scn_tok *tk, int nt) {
  const char *kw = tk[0].text;
  int ch[4], del[4] = {0}, nch = 0, i = 1;
  if (!strcmp(kw, "road")) {
    if (nt < 3) return scn_error(L, tk[0].col, BG_ESYNTAX, "road: expected 'road WHERE bump|pothole|csv ...'");
    if (!strcmp(tk[1].text, "axle")) {
      if (nt < 4 || (strcmp(tk[2].text, "front") && strcmp(tk[2].text, "rear")))
        return scn_error(L, nt > 2 ? tk[2].col : tk[1].col, BG_ESYNTAX, "road axle: expected 'front' or 'rear'");
      nch = 2;
      ch[0] = tk[2].text[0] == 'f' ? IN_VFL : IN_VRL;
      ch[1] = ch[0] + 1;
      i = 3;
    } else {
      nch = corner_chans(tk[1].text, ch, del);
      if (!nch)
        return scn_error(L, tk[1].col, BG_ENAME,
                         "unknown road position '%s' (fl, fr, rl, rr, left, right, all, axle front|rear)", tk[1].text);
      i = 2;
    }
  } else if (!strcmp(kw, "steer")) {
    nch = 1;
    ch[0] = IN_DELTA;
  } else {
    if (nt < 2) return scn_error(L, tk[0].col, BG_ESYNTAX, "torque: expected 'torque rl|rr|rear step|csv ...'");
    if (!strcmp(tk[1].text, "rl")) ch[nch++] = IN_TAURL;
    else if (!strcmp(tk[1].text, "rr")) ch[nch++] = IN_TAURR;
    else if (!strcmp(tk[1].text, "rear")) {
      ch[nch++] = IN_TAURL;
      ch[nch++] = IN_TAURR;
    } else
      return scn_error(L, tk[1].col, BG_ENAME, "unknown wheel '%s' for torque (rl, rr, rear)", tk[1].text);
    i = 2;
  }
  if (i >= nt) return scn_error(L, tk[nt - 1].col, BG_ESYNTAX, "%s: expected an input kind after '%s'", kw, tk[nt - 1].text);
  const scn_tok *kind = &tk[i++];
  int is_road = !strcmp(kw, "road"), is_steer = !strcmp(kw, "steer");
  const char *vunit = is_steer ? "rad" : is_road ? "m" : "N m";
  scn_term t = {0, TERM_RAMP, 0, 0, 0, -1, 0, 0};
  int have_at = 0, have_amp = 0, have_len = 0;
  if (!strcmp(kind->text, "csv")) {
    if (i >= nt) return scn_error(L, kind->col, BG_ESYNTAX, "csv: expected a file name");
    const scn_tok *file = &tk[i++];
    double scale = 1;
    int deriv = 0, iu = -1;
    for (; i < nt; i++) {
      if (is_key(&tk[i], "unit")) iu = i;
      else if (is_road && (!strcmp(tk[i].text, "height") || !strcmp(tk[i].text, "velocity"))) {
        deriv = tk[i].text[0] == 'h';
      } else if (is_key(&tk[i], "at")) {
        if (scn_quantity(L, &tk[i], NULL, "s", "at", &t.at)) return BG_ESYNTAX;
      } else
        return scn_error(L, tk[i].col, BG_ESYNTAX, "csv: unexpected '%s' (%sunit=U, at=T)", tk[i].text,
                         is_road ? "height, velocity, " : "");
    }
    /* values in SI unless unit= says otherwise; steer angles in degrees by default */
    const char *si = is_road ? (deriv ? "m" : "m/s") : vunit;
    if (iu >= 0) {
      const char *u = strchr(tk[iu].text, '=') + 1;
      char uerr[256];
      if (bg_units_to_si(1.0, u, si, &scale, uerr, sizeof uerr))
        return scn_error(L, tk[iu].col + (int)(u - tk[iu].text), BG_EUNIT, "bad unit '%s' (want %s): %s", u, si, uerr);
    } else if (is_steer)
      scale = 1 / DEG;
    int rc = scn_read_csv(s, L, file, file->text, scale, &t.series);
    if (rc) return rc;
    t.kind = TERM_SERIES;
    t.deriv = deriv;
  } else if (!strcmp(kind->text, "step") && !is_road) {
    if (i >= nt) return scn_error(L, kind->col, BG_ESYNTAX, "step: expected a value");
    const scn_tok *val = &tk[i++];
    const scn_tok *ut = i < nt && is_unit_word(tk[i].text) ? &tk[i++] : NULL;
    int rc = scn_quantity(L, val, ut, is_steer ? "rad" : "N m", is_steer ? "steer angle" : "torque", &t.amp);
    if (rc) return rc;
    /* the tyres are linear in slip angle: a road-wheel angle beyond 30 deg is outside the model */
    if (is_steer && fabs(t.amp) > 30 / DEG)
      return scn_error(L, val->col, BG_EVALUE, "steer angle %.4g deg is outside the linear tyre model (|steer| <= 30 deg)",
                       t.amp * DEG);
    for (; i < nt; i++) {
      if (is_key(&tk[i], "at")) {
        if ((rc = scn_quantity(L, &tk[i], NULL, "s", "at", &t.at))) return rc;
        have_at = 1;
      } else if (is_key(&tk[i], "ramp")) {
        if ((rc = scn_quantity(L, &tk[i], NULL, "s", "ramp", &t.len_or_dur))) return rc;
        if (t.len_or_dur < 0) return scn_error(L, tk[i].col, BG_EVALUE, "ramp must not be negative");
      } else
        return scn_error(L, tk[i].col, BG_ESYNTAX, "step: unexpected '%s' (at=T, ramp=T)", tk[i].text);
    }
    if (!have_at) return scn_error(L, kind->col, BG_ESYNTAX, "step: missing 'at=TIME'");
    t.kind = TERM_RAMP;
  } else if (is_road && (!strcmp(kind->text, "bump") || !strcmp(kind->text, "pothole"))) {
    int pot = kind->text[0] == 'p';
    const char *hk = pot ? "depth" : "height";
    for (; i < nt; i++) {
      int rc;
      if (is_key(&tk[i], hk)) {
        if ((rc = scn_quantity(L, &tk[i], NULL, "m", hk, &t.amp))) return rc;
        if (!(t.amp > 0)) return scn_error(L, tk[i].col, BG_EVALUE, "%s must be positive", hk);
        have_amp = 1;
      } else if (is_key(&tk[i], "length")) {
        if ((rc = scn_quantity(L, &tk[i], NULL, "m", "length", &t.len_or_dur))) return rc;
        if (!(t.len_or_dur > 0)) return scn_error(L, tk[i].col, BG_EVALUE, "length must be positive");
        have_len = 1;
      } else if (is_key(&tk[i], "at")) {
        if ((rc = scn_quantity(L, &tk[i], NULL, "s", "at", &t.at))) return rc;
        have_at = 1;
      } else
        return scn_error(L, tk[i].col, BG_ESYNTAX, "%s: unexpected '%s' (%s=H, length=L, at=T)", kind->text,
                         tk[i].text, hk);
    }
    if (!have_amp || !have_len || !have_at)
      return scn_error(L, kind->col, BG_ESYNTAX, "%s: needs %s=, length= and at=", kind->text, hk);
    if (pot) t.amp = -t.amp;
    t.kind = TERM_BUMP;
  } else {
    return scn_error(L, kind->col, BG_ESYNTAX, "%s: unknown input kind '%s' (%s)", kw, kind->text,
                     is_road ? "bump, pothole, csv" : "step, csv");
  }
  if (t.at < 0) return scn_error(L, tk[0].col, BG_EVALUE, "the start time must not be negative");
  for (int k = 0; k < nch; k++) {
    t.chan = ch[k];
    t.delayed = del[k];
    if (scn_add_term(s, &t)) return scn_error(L, tk[0].col, BG_ENOMEM, "out of memory");
  }
  return 0;
}

int ctba_scenario_load(const char *path, ctba_scenario **out, char *err, size_t errlen) {
  *out = NULL;
  FILE *f = fopen(path, "r");
  if (!f) return set_err(err, errlen, BG_EIO, "%s: error: cannot open: %s", path, strerror(errno));
  ctba_scenario *s = bg_calloc(1, sizeof *s);
  if (!s || !(s->path = bg_strdup(path))) {
    bg_free(s);
    fclose(f);
    return set_err(err, errlen, BG_ENOMEM, "out of memory");
  }
  s->duration = 5;
  s->dt = 0.005;
  s->speed = 65 / KPH;
  s->hold = 1;
  scn_loc L = {path, 0, err, errlen};
  char line[2048];
  int rc = 0, have_dur = 0, have_speed = 0, have_out = 0;
  static scn_tok tk[32];
  while (!rc && fgets(line, sizeof line, f)) {
    L.line++;
    if (!strchr(line, '\n') && !feof(f)) {
      rc = scn_error(&L, 1, BG_ESYNTAX, "line too long");
      break;
    }
    char *hash = strchr(line, '#');
    if (hash) *hash = 0;
    int nt = 0;
    for (char *p = line; *p;) {
      while (*p && isspace((unsigned char)*p)) p++;
      if (!*p) break;
      char *q = p;
      while (*q && !isspace((unsigned char)*q)) q++;
      if (nt == 32 || (size_t)(q - p) >= sizeof tk[0].text) {
        rc = scn_error(&L, (int)(p - line) + 1, BG_ESYNTAX, nt == 32 ? "too many words" : "word too long");
        break;
      }
      memcpy(tk[nt].text, p, (size_t)(q - p));
      tk[nt].text[q - p] = 0;
      tk[nt].col = (int)(p - line) + 1;
      nt++;
      p = q;
    }
    if (rc || nt == 0) continue;
    const char *kw = tk[0].text;
    if (!strcmp(kw, "duration") || !strcmp(kw, "output")) {
      int isd = kw[0] == 'd';
      if ((isd && have_dur) || (!isd && have_out)) {
        rc = scn_error(&L, tk[0].col, BG_ESYNTAX, "'%s' given twice", kw);
        break;
      }
      if (nt < 2 || nt > 3) {
        rc = scn_error(&L, tk[0].col, BG_ESYNTAX, "expected '%s TIME s'", kw);
        break;
      }
      double v;
      if ((rc = scn_quantity(&L, &tk[1], nt > 2 ? &tk[2] : NULL, "s", kw, &v))) break;
      if (!(v > 0) || (isd && v > 3600) || (!isd && v > 1)) {
        rc = scn_error(&L, tk[1].col, BG_EVALUE, "%s %g s is out of range (%s)", kw, v,
                       isd ? "0 < duration <= 3600 s" : "0 < output <= 1 s");
        break;
      }
      if (isd) s->duration = v, have_dur = 1;
      else s->dt = v, have_out = 1;
    } else if (!strcmp(kw, "speed")) {
      if (have_speed) {
        rc = scn_error(&L, tk[0].col, BG_ESYNTAX, "'speed' given twice");
        break;
      }
      if (nt < 2) {
        rc = scn_error(&L, tk[0].col, BG_ESYNTAX, "expected 'speed VALUE km/h hold|free'");
        break;
      }
      int i = 2;
      const scn_tok *ut = i < nt && is_unit_word(tk[i].text) ? &tk[i++] : NULL;
      if ((rc = scn_quantity(&L, &tk[1], ut, "m/s", "speed", &s->speed))) break;
      if (!(s->speed > 0.5) || s->speed > 100) {
        rc = scn_error(&L, tk[1].col, BG_EVALUE, "speed %g km/h is out of range (1.8 to 360 km/h)", s->speed * KPH);
        break;
      }
      if (i < nt) {
        if (!strcmp(tk[i].text, "hold")) s->hold = 1;
        else if (!strcmp(tk[i].text, "free")) s->hold = 0;
        else {
          rc = scn_error(&L, tk[i].col, BG_ESYNTAX, "expected 'hold' or 'free' near '%s'", tk[i].text);
          break;
        }
        i++;
      }
      if (i < nt) {
        rc = scn_error(&L, tk[i].col, BG_ESYNTAX, "unexpected '%s'", tk[i].text);
        break;
      }
      have_speed = 1;
    } else if (!strcmp(kw, "road") || !strcmp(kw, "steer") || !strcmp(kw, "torque")) {
      rc = scn_input_line(s, &L, tk, nt);
    } else {
      rc = scn_error(&L, tk[0].col, BG_ESYNTAX,
                     "unknown directive '%s' (duration, output, speed, road, steer, torque)", kw);
    }
  }
  fclose(f);
  if (!rc && s->dt > s->duration) {
    L.line = 0;
    rc = set_err(err, errlen, BG_EVALUE, "%s: error: output interval longer than the duration", path);
  }
  if (rc) {
    ctba_scenario_free(&s);
    return rc;
  }
  *out = s;
  return 0;
}

int ctba_scenario_run(const ctba_ctx *ctx, const ctba_scenario *s, int show_progress, ctba_table **hist, char *err,
                      size_t errlen) {
  *hist = NULL;
  bg_model *m;
  int rc = ctba_build(ctx, "vehicle.bg", &m, err, errlen);
  if (rc) return rc;
  dyn_run r;
  memset(&r, 0, sizeof r);
  if ((rc = run_bind(&r, m, err, errlen))) goto out;
  double wb = 0, a = 0, b = 0, lt = 0;
  int ia = bg_model_param_index(m, "a"), ib = bg_model_param_index(m, "b"), il = bg_model_param_index(m, "L_T");
  if (ia < 0 || ib < 0 || il < 0) {
    rc = set_err(err, errlen, BG_ENAME, "the model lacks one of the parameters a, b, L_T");
    goto out;
  }
  a = bg_model_param_value(m, ia);
  b = bg_model_param_value(m, ib);
  lt = bg_model_param_value(m, il);
  wb = a + b + lt;   /* b: CG to trailing-arm bushing (docs/parameters.md) */
  for (int i = 0; i < s->nterms; i++) {
    const scn_term *st = &s->terms[i];
    dyn_term t = {st->kind, st->at, st->amp, st->len_or_dur, NULL, st->deriv};
    if (st->kind == TERM_BUMP) t.dur = st->len_or_dur / s->speed;
    if (st->kind == TERM_SERIES) t.ser = &s->series[st->series];
    if (st->delayed) t.at += wb / s->speed;
    if (chan_add(&r.chan[st->chan], &t)) {
      rc = set_err(err, errlen, BG_ENOMEM, "out of memory");
      goto out;
    }
  }
  r.u0 = s->speed;
  r.gain = s->hold ? DEFAULT_GAIN : 0;
  r.t_end = s->duration;
  r.dt = s->dt;
  r.keep_every = 1;
  r.progress = show_progress;
  if (show_progress) ctba_progress_begin(&r.prog, stderr, "simulate");
  bg_sim_opts so = {1e-5, 1e-7, 0, 0};
  rc = run_sim(&r, &so, err, errlen);
  if (show_progress) ctba_progress_end(&r.prog);
  if (!rc && s->hold && r.ip_gain < 0)
    fprintf(stderr, "ctba: warning: the model has no parameter 'speed_gain': the forward speed is not held\n");
  if (!rc) {
    *hist = r.tab;
    r.tab = NULL;
  }
out:
  run_free(&r);
  bg_model_free(&m);
  return rc;
}

static void json_extremes(bg_json *j, const ctba_table *t) {
  static const int cols[] = {H_YAW, H_AY, H_BETA, H_ROLL, H_SPEED, H_TOE_RL, H_TOE_RR, H_CAM_RL, H_CAM_RR,
                             H_FY_F, H_FY_RL, H_FY_RR, H_N_FL, H_N_FR, H_N_RL, H_N_RR, H_TQ_RL, H_TQ_RR};
  size_t n = ctba_table_nrows(t);
  bg_json_key(j, "extremes");
  bg_json_begin_object(j);
  for (size_t k = 0; k < sizeof cols / sizeof cols[0]; k++) {
    const double *v = ctba_table_column(t, (size_t)cols[k]);
    double lo = INFINITY, hi = -INFINITY;
    for (size_t i = 0; i < n; i++) {
      lo = fmin(lo, v[i]);
      hi = fmax(hi, v[i]);
    }
    char key[96];
    snprintf(key, sizeof key, "%s", hist_cols[cols[k]].name);
    bg_json_key(j, key);
    bg_json_begin_object(j);
    bg_json_key(j, "unit");
    bg_json_string(j, hist_cols[cols[k]].unit);
    bg_json_key(j, "min");
    bg_json_number(j, lo);
    bg_json_key(j, "max");
    bg_json_number(j, hi);
    bg_json_key(j, "final");
    bg_json_number(j, n ? v[n - 1] : NAN);
    bg_json_end_object(j);
  }
  bg_json_end_object(j);
}

/* The linear tyre springs also pull: a normal load below zero means the wheel has lifted off and
** the results past that instant are outside the model.  Say so on stderr (the run still writes). */
static void warn_liftoff(const ctba_table *t) {
  static const char *cols[] = {"N_fl", "N_fr", "N_rl", "N_rr"};
  int it = ctba_table_find(t, "t");
  size_t n = ctba_table_nrows(t);
  for (int k = 0; k < 4; k++) {
    int c = ctba_table_find(t, cols[k]);
    if (c < 0 || it < 0) continue;
    const double *v = ctba_table_column(t, (size_t)c), *tt = ctba_table_column(t, (size_t)it);
    for (size_t i = 0; i < n; i++)
      if (v[i] < 0) {
        fprintf(stderr,
                "ctba: warning: tyre normal load %s is negative from t = %.3f s: the wheel lifts off, which the "
                "linear tyre model does not represent; results after that are not physical\n",
                cols[k], tt[i]);
        break;
      }
  }
}

int ctba_cmd_simulate(ctba_ctx *ctx, int argc, char **argv) {
  if (argc != 1) {
    fprintf(stderr, "ctba: error: usage: ctba simulate SCENARIO [--out DIR] [--json]\n");
    return 2;
  }
  char err[1200];
  ctba_scenario *s;
  if (ctba_scenario_load(argv[0], &s, err, sizeof err)) {
    fprintf(stderr, "%s\n", err);
    return 1;
  }
  ctba_table *t;
  int prog = !ctx->json && !ctx->quiet && isatty(fileno(stderr));
  if (ctba_scenario_run(ctx, s, prog, &t, err, sizeof err)) {
    fprintf(stderr, "ctba: error: %s: %s\n", argv[0], err);
    ctba_scenario_free(&s);
    return 1;
  }
  warn_liftoff(t);
  const char *base = strrchr(argv[0], '/') ? strrchr(argv[0], '/') + 1 : argv[0];
  char stem[256];
  snprintf(stem, sizeof stem, "%s", base);
  char *dot = strrchr(stem, '.');
  if (dot && dot != stem) *dot = 0;
  const char *dir = ctx->out_dir ? ctx->out_dir : "ctba-simulate";
  int rc = write_tables(t, dir, stem, err, sizeof err);
  if (!rc) rc = plot_hist(t, dir, stem, stem, err, sizeof err);
  if (rc) {
    fprintf(stderr, "ctba: error: %s\n", err);
  } else if (ctx->json) {
    bg_json *j = bg_json_new_stream(stdout);
    bg_json_begin_object(j);
    bg_json_key(j, "scenario");
    bg_json_string(j, argv[0]);
    bg_json_key(j, "duration_s");
    bg_json_number(j, s->duration);
    bg_json_key(j, "speed_kph");
    bg_json_number(j, s->speed * KPH);
    bg_json_key(j, "speed_hold");
    bg_json_bool(j, s->hold);
    bg_json_key(j, "samples");
    bg_json_integer(j, (long long)ctba_table_nrows(t));
    bg_json_key(j, "out_dir");
    bg_json_string(j, dir);
    json_extremes(j, t);
    json_files(j, stem, 1);
    bg_json_end_object(j);
    rc = bg_json_finish(j);
    bg_json_free(&j);
  } else if (!ctx->quiet) {
    size_t n = ctba_table_nrows(t);
    printf("%s: %.2f s at %.1f km/h (%s), %zu samples\n", argv[0], s->duration, s->speed * KPH,
           s->hold ? "speed held" : "speed free", n);
    static const int cols[] = {H_YAW, H_AY, H_ROLL, H_SPEED, H_TOE_RL, H_TOE_RR, H_N_FL, H_N_FR, H_N_RL, H_N_RR};
    for (size_t k = 0; k < sizeof cols / sizeof cols[0]; k++) {
      const double *v = ctba_table_column(t, (size_t)cols[k]);
      double lo = INFINITY, hi = -INFINITY;
      for (size_t i = 0; i < n; i++) lo = fmin(lo, v[i]), hi = fmax(hi, v[i]);
      printf("  %-12s min %10.4g  max %10.4g %s\n", hist_cols[cols[k]].name, lo, hi, hist_cols[cols[k]].unit);
    }
    printf("  results in %s/ (%s.csv .mat .png .svg, %s_tyres.png .svg)\n", dir, stem, stem);
  }
  ctba_table_free(&t);
  ctba_scenario_free(&s);
  return rc ? 1 : 0;
}
