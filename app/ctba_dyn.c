/*
** ctba_dyn.c -- handling simulations of the vehicle composition: the run that the ISO 7401
** step steer and scenario files (ctba_scenario.c) share, the ISO 7401 analysis, the step steer.
**
** Both run vehicle.bg from the straight-running equilibrium at the test speed (U0 set, inputs
** zero, bg_model_equilibrium) with the forward speed held by the bond graph's proportional
** speed controller (param speed_gain), then integrate with every input replaced by a closure of
** time (bg_model_set_input_fn).  An input channel is a list of terms summed at each call: ramps
** and steps, half-cosine bumps and potholes turned into road vertical velocity at the speed,
** and CSV series interpolated linearly; the terms live in a dyn_chan the caller owns for the
** run.  Each channel hands its terms' breakpoints to the simulator (bg_model_set_input_breaks),
** which stops and restarts the integration at every one.  The samples go into a
** ctba_table (one column per quantity, display units) that the writers (ctba_dyn_write.c)
** turn into CSV, .mat, JSON and figures.  ISO 7401 metrics come from ctba_response_analyse on a 1 ms grid.
*/
#include "ctba_dyn.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define FINE_DT 0.001          /* analysis grid of the step steer, s */

/* ---- input signals ---------------------------------------------------------------------- */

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

int chan_add(dyn_chan *c, const dyn_term *k) {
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

/* Times where a term's value or slope jumps (a series: at each of its knots). */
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
    for (size_t j = 0; j < k->ser->n; j++) b[j] = k->at + k->ser->t[j];
    return (int)k->ser->n;
  }
  return 0;
}

/* ---- the run: equilibrium, inputs, segmented integration ------------------------------- */

static const char *const in_names[NIN] = {"v_fl", "v_fr", "v_rl", "v_rr", "delta", "tau_rl", "tau_rr"};

const dyn_hist_col hist_cols[NHIST] = {
#define X(id, name, unit, out, scale) {name, unit, out, scale},
    HIST_LIST(X)
#undef X
};

void run_free(dyn_run *r) {
  for (int i = 0; i < NIN; i++) bg_free(r->chan[i].terms);
  bg_free(r->ft);
  bg_free(r->fyaw);
  bg_free(r->fay);
  ctba_table_free(&r->tab);
}

/* Look up everything by name; missing speed_gain is allowed (speed then free, flagged). */
int run_bind(dyn_run *r, bg_model *m, char *err, size_t errlen) {
  r->m = m;
  for (int i = 0; i < NIN; i++)
    if ((r->in_idx[i] = ctba_in_index(m, in_names[i], err, errlen)) < 0) return BG_ENAME;
  for (int i = 0; i < NHIST; i++) {
    r->out_idx[i] = -1;
    if (hist_cols[i].out && (r->out_idx[i] = ctba_out_index(m, hist_cols[i].out, err, errlen)) < 0)
      return BG_ENAME;
  }
  r->ip_u0 = bg_model_param_index(m, "U0");
  if (r->ip_u0 < 0) return bg_cli_err(err, errlen, BG_ENAME, "the model has no parameter 'U0'");
  r->ip_gain = bg_model_param_index(m, "speed_gain");
  r->tab = ctba_table_new();
  if (!r->tab) return bg_cli_err(err, errlen, BG_ENOMEM, "out of memory");
  for (int i = 0; i < NHIST; i++)
    if (ctba_table_add_column(r->tab, hist_cols[i].name, hist_cols[i].unit))
      return bg_cli_err(err, errlen, BG_ENOMEM, "out of memory");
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

/* Equilibrium at U0 with zero inputs, then the closures in, then the integration. */
int run_sim(dyn_run *r, const bg_sim_opts *so, char *err, size_t errlen) {
  bg_model *m = r->m;
  int n = bg_model_nstates(m), rc;
  if (bg_model_set_param(m, r->ip_u0, r->u0))
    return bg_cli_err(err, errlen, BG_EVALUE, "U0: %s", bg_model_errmsg(m));
  if (r->ip_gain >= 0 && bg_model_set_param(m, r->ip_gain, r->gain))
    return bg_cli_err(err, errlen, BG_EVALUE, "speed_gain: %s", bg_model_errmsg(m));
  double *x = bg_calloc((size_t)n + 1, sizeof *x);
  double *yv = bg_calloc((size_t)bg_model_noutputs(m) + 1, sizeof *yv);
  if (!x || !yv) {
    bg_free(x);
    bg_free(yv);
    return bg_cli_err(err, errlen, BG_ENOMEM, "out of memory");
  }
  rc = 0;
  for (int i = 0; i < NIN && !rc; i++) rc = bg_model_set_input_value(m, r->in_idx[i], 0.0);
  if (!rc) rc = bg_model_initial_state(m, x);
  if (!rc) rc = bg_model_equilibrium(m, 0.0, x);
  if (!rc) rc = bg_model_outputs(m, 0.0, x, yv);
  if (rc) {
    bg_cli_err(err, errlen, rc, "straight-running equilibrium at %.1f km/h: %s", r->u0 * KPH, bg_model_errmsg(m));
    goto done;
  }
  if (fabs(yv[r->out_idx[H_SPEED]] - r->u0) > 1e-3 * fmax(1, r->u0)) {
    rc = bg_cli_err(err, errlen, BG_ESOLVER, "straight-running equilibrium: speed %.3f km/h, not %.3f",
                 yv[r->out_idx[H_SPEED]] * KPH, r->u0 * KPH);
    goto done;
  }
  for (int i = 0; i < NIN && !rc; i++)
    if ((rc = bg_model_set_input_fn(m, r->in_idx[i], chan_value, &r->chan[i])))
      bg_cli_err(err, errlen, rc, "input %s: %s", in_names[i], bg_model_errmsg(m));
  if (rc) goto done;

  /* every term's breakpoints go to the simulator, which stops and restarts at each */
  for (int i = 0; i < NIN && !rc; i++) {
    size_t cap = 1;
    for (int k = 0; k < r->chan[i].nterms; k++)
      cap += r->chan[i].terms[k].kind == TERM_SERIES ? r->chan[i].terms[k].ser->n : 2;
    double *br = bg_malloc(cap * sizeof *br);
    int nb = 0;
    if (!br) {
      rc = bg_cli_err(err, errlen, BG_ENOMEM, "out of memory");
      break;
    }
    for (int k = 0; k < r->chan[i].nterms; k++) nb += term_breaks(&r->chan[i].terms[k], br + nb);
    if ((rc = bg_model_set_input_breaks(m, r->in_idx[i], br, nb))) bg_cli_err(err, errlen, rc, "%s", bg_model_errmsg(m));
    bg_free(br);
  }
  if (!rc) {
    rc = bg_model_simulate(m, so, 0, x, r->t_end, r->dt, on_sample, r, NULL);
    if (r->fail) rc = bg_cli_err(err, errlen, r->fail, "out of memory");
    else if (rc) bg_cli_err(err, errlen, rc, "simulation: %s", bg_model_errmsg(m));
  }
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
  if (!m || !o) return bg_cli_err(err, errlen, BG_EARG, "no model or options");
  if (!(o->speed_kph > 0) || !(o->t_end_s > o->t_step_s + o->ramp_s + SS_WINDOW) || !(o->ramp_s >= 0) ||
      !(o->t_step_s >= 0) || !(o->dt_out_s > 0) || !isfinite(o->steer_deg) || o->steer_deg == 0 || o->speed_gain < 0)
    return bg_cli_err(err, errlen, BG_EARG,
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
    return bg_cli_err(err, errlen, BG_ENOMEM, "out of memory");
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

