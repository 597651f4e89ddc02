/*
** test_dyn.c -- the step steer and scenarios (app/ctba_dyn.c) against independent answers.
**
** The ISO 7401 analysis is checked on responses with closed forms (first-order lag to a step
** and to a ramp, an underdamped second-order system); the full vehicle is checked against the
** linear single-track model in the limit of a rigid twist-beam axle and a small steer angle,
** for mirror symmetry, and for holding its speed; scenario files are checked for what they feed
** the model (bump velocity profile) and for their error messages.
*/
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include "ctba.h"
#include "ctba_out.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#define DEG (180.0 / 3.14159265358979323846)

static void check_close(double got, double want, double tol, const char *what) {
  if (!(fabs(got - want) <= tol)) {
    print_error("%s: got %.9g, want %.9g (tolerance %.3g)\n", what, got, want, tol);
    fail();
  }
}

/* ---- metrics against closed forms ----------------------------------------------------- */

static void metrics_first_order_step(void **state) {
  (void)state;
  const double T = 0.15, t0 = 0.5, dt = 0.001;
  size_t n = 4001;
  double *t = malloc(n * sizeof *t), *y = malloc(n * sizeof *y);
  for (size_t i = 0; i < n; i++) {
    t[i] = (double)i * dt;
    y[i] = t[i] < t0 ? 0 : 2.0 * (1 - exp(-(t[i] - t0) / T));
  }
  ctba_response r;
  assert_int_equal(ctba_response_analyse(t, y, n, t0, &r), 0);
  check_close(r.steady, 2.0, 1e-6, "steady");
  /* linear interpolation of a convex curve over 1 ms: error < dt^2/(8T) relative slope */
  check_close(r.response_time, T * log(10), 2e-5, "first-order response time T ln 10");
  assert_true(isnan(r.peak_time));
  check_close(r.overshoot_pct, 0, 0, "no overshoot");
  assert_true(r.settled);
  /* a negative response gives the same times */
  for (size_t i = 0; i < n; i++) y[i] = -y[i];
  ctba_response rn;
  ctba_response_analyse(t, y, n, t0, &rn);
  check_close(rn.steady, -2.0, 1e-6, "negative steady");
  check_close(rn.response_time, r.response_time, 1e-12, "negative response time");
  free(t);
  free(y);
}

/* First-order lag to a ramp of duration tr from ts: the 90 % time from t0 = ts + tr/2 solves
** 1 - (T/tr)(e^(tr/T) - 1) e^(-(t - ts)/T) = 0.9 (after the ramp) in closed form. */
static void metrics_first_order_ramp(void **state) {
  (void)state;
  const double T = 0.12, ts = 0.5, tr = 0.1, dt = 0.001;
  size_t n = 3001;
  double *t = malloc(n * sizeof *t), *y = malloc(n * sizeof *y);
  for (size_t i = 0; i < n; i++) {
    double s = (t[i] = (double)i * dt) - ts;
    if (s <= 0) y[i] = 0;
    else if (s <= tr) y[i] = (s - T * (1 - exp(-s / T))) / tr;
    else y[i] = 1 - (T / tr) * (exp(tr / T) - 1) * exp(-s / T);
  }
  double t90 = ts + T * log(10 * (T / tr) * (exp(tr / T) - 1));
  ctba_response r;
  ctba_response_analyse(t, y, n, ts + tr / 2, &r);
  check_close(r.response_time, t90 - (ts + tr / 2), 2e-5, "ramp response time");
  free(t);
  free(y);
}

/* Underdamped second order: peak at pi/omega_d, overshoot exp(-pi zeta / sqrt(1 - zeta^2)). */
static void metrics_second_order(void **state) {
  (void)state;
  const double zeta = 0.5, wn = 2 * 3.14159265358979323846 * 1.2, t0 = 0.3, dt = 0.001;
  const double wd = wn * sqrt(1 - zeta * zeta), phi = acos(zeta);
  size_t n = 5001;
  double *t = malloc(n * sizeof *t), *y = malloc(n * sizeof *y);
  for (size_t i = 0; i < n; i++) {
    double s = (t[i] = (double)i * dt) - t0;
    y[i] = s <= 0 ? 0 : 1 - exp(-zeta * wn * s) * sin(wd * s + phi) / sqrt(1 - zeta * zeta);
  }
  ctba_response r;
  ctba_response_analyse(t, y, n, t0, &r);
  check_close(r.peak_time, 3.14159265358979323846 / wd, 1e-5, "peak time pi/omega_d");
  check_close(r.overshoot_pct, 100 * exp(-3.14159265358979323846 * zeta / sqrt(1 - zeta * zeta)), 1e-3,
              "overshoot");
  /* 90 % crossing: solve the closed form by bisection */
  double lo = 0, hi = 3.14159265358979323846 / wd;
  for (int k = 0; k < 200; k++) {
    double mid = 0.5 * (lo + hi);
    double v = 1 - exp(-zeta * wn * mid) * sin(wd * mid + phi) / sqrt(1 - zeta * zeta);
    if (v < 0.9) lo = mid;
    else hi = mid;
  }
  check_close(r.response_time, lo, 1e-4, "second-order response time");
  free(t);
  free(y);
}

/* ---- the vehicle ------------------------------------------------------------------------ */

static ctba_ctx make_ctx(void) {
  ctba_ctx c;
  memset(&c, 0, sizeof c);
  c.params = ctba_params_new();
  assert_non_null(c.params);
  return c;
}

/* Rigid axle: bushings and beam bending 1e4 times stiffer, small steer.  Expected: the linear
** single-track model with C_f = 2 C_alpha_f, C_r = 2 C_alpha_r, L = a + b + L_T. */
static void linear_limit(void **state) {
  (void)state;
  ctba_ctx c = make_ctx();
  static const int stiff[] = {CTBA_P_K_TX, CTBA_P_K_TY, CTBA_P_EI_P, CTBA_P_EI_S};
  for (size_t i = 0; i < 4; i++)
    assert_int_equal(ctba_params_set(c.params, stiff[i], 1e4 * ctba_params_get(c.params, stiff[i])), 0);
  assert_int_equal(ctba_params_validate(c.params), 0);
  const ctba_params *p = c.params;
  double m = ctba_params_get(p, CTBA_P_M_T), a = ctba_params_get(p, CTBA_P_A);
  double br = ctba_params_get(p, CTBA_P_B) + ctba_params_get(p, CTBA_P_L_T);
  double L = a + br, Cf = 2 * ctba_params_get(p, CTBA_P_C_ALPHA_F), Cr = 2 * ctba_params_get(p, CTBA_P_C_ALPHA_R);
  ctba_step_opts o;
  ctba_step_opts_default(&o);
  o.steer_deg = 0.5;
  o.t_end_s = 5;
  double u = o.speed_kph / 3.6;
  double Kus = m / L * (br / Cf - a / Cr);
  double gain = u / (L + Kus * u * u);
  double ay = u * gain * o.steer_deg / DEG;
  /* sideslip at the CG: beta = r (b_r/u - m a u/(C_r L)) */
  double beta = gain * (o.steer_deg / DEG) * (br / u - m * a * u / (Cr * L)) * DEG;
  ctba_step_result r;
  char err[1024];
  int rc = ctba_step_steer_run(&c, &o, &r, err, sizeof err);
  if (rc) print_error("%s\n", err);
  assert_int_equal(rc, 0);
  print_message("linear limit: gain %.5f (single track %.5f), a_y %.5f (%.5f), sideslip %.5f (%.5f) deg\n",
                ctba_step_metric(&r, "yaw_rate_gain_1_s"), gain, ctba_step_metric(&r, "lat_accel_ss_m_s2"), ay,
                ctba_step_metric(&r, "sideslip_ss_deg"), beta);
  assert_true(r.settled);
  /* Residuals: the front force's cos(delta) (4e-5 at 0.5 deg), the speed controller's speed
  ** error against the steer drag F_f sin(delta) (1e-4), the rear slip angles taken at each
  ** wheel's own speed U -+ w2 r (relative (w2 r/U)^2, 1e-8), the toe left by the finite
  ** stiffnesses (1e-4 of the default), and the mean over the last 0.5 s of a settled response.
  ** Roll and lateral load transfer do not enter: the tyres are linear.  0.5 % covers them. */
  check_close(ctba_step_metric(&r, "yaw_rate_gain_1_s"), gain, 5e-3 * gain, "yaw-rate gain vs single track");
  check_close(ctba_step_metric(&r, "lat_accel_ss_m_s2"), ay, 5e-3 * ay, "lateral acceleration vs u r");
  check_close(ctba_step_metric(&r, "sideslip_ss_deg"), beta, 0.02 * fabs(beta) + 2e-4, "sideslip vs single track");
  /* rear toe must vanish with the compliances */
  const ctba_table *h = r.hist;
  const double *toe = ctba_table_column(h, (size_t)ctba_table_find(h, "toe_rl"));
  check_close(toe[ctba_table_nrows(h) - 1], 0, 1e-4 * o.steer_deg, "rigid-axle toe");
  ctba_step_result_free(&r);
  ctba_ctx_free(&c);
}

/* Left and right steer mirror each other: yaw rate, a_y, sideslip, roll change sign; the left
** and right rear toe and camber swap. */
static void mirror_symmetry(void **state) {
  (void)state;
  ctba_ctx c = make_ctx();
  ctba_step_opts o;
  ctba_step_opts_default(&o);
  ctba_step_result L, R;
  char err[1024];
  assert_int_equal(ctba_step_steer_run(&c, &o, &L, err, sizeof err), 0);
  o.steer_deg = -o.steer_deg;
  assert_int_equal(ctba_step_steer_run(&c, &o, &R, err, sizeof err), 0);
  size_t n = ctba_table_nrows(L.hist);
  assert_int_equal(n, ctba_table_nrows(R.hist));
  static const char *const odd[] = {"yaw_rate", "lat_accel", "sideslip", "roll", "Fy_f"};
  for (size_t k = 0; k < 5; k++) {
    const double *a = ctba_table_column(L.hist, (size_t)ctba_table_find(L.hist, odd[k]));
    const double *b = ctba_table_column(R.hist, (size_t)ctba_table_find(R.hist, odd[k]));
    double peak = 0, d = 0;
    for (size_t i = 0; i < n; i++) peak = fmax(peak, fabs(a[i])), d = fmax(d, fabs(a[i] + b[i]));
    check_close(d, 0, 1e-5 * peak, odd[k]);
  }
  static const char *const swap[][2] = {{"toe_rl", "toe_rr"}, {"camber_rl", "camber_rr"}, {"N_fl", "N_fr"}};
  for (size_t k = 0; k < 3; k++) {
    const double *a = ctba_table_column(L.hist, (size_t)ctba_table_find(L.hist, swap[k][0]));
    const double *b = ctba_table_column(R.hist, (size_t)ctba_table_find(R.hist, swap[k][1]));
    double peak = 0, d = 0;
    for (size_t i = 0; i < n; i++) peak = fmax(peak, fabs(a[i])), d = fmax(d, fabs(a[i] - b[i]));
    check_close(d, 0, 1e-5 * peak + 1e-9, swap[k][0]);
  }
  check_close(ctba_step_metric(&L, "yaw_rate_gain_1_s"), ctba_step_metric(&R, "yaw_rate_gain_1_s"), 1e-6,
              "gain left vs right");
  check_close(ctba_step_metric(&L, "yaw_rate_response_time_s"), ctba_step_metric(&R, "yaw_rate_response_time_s"),
              1e-6, "response time left vs right");
  ctba_step_result_free(&L);
  ctba_step_result_free(&R);
  ctba_ctx_free(&c);
}

/* The default test: speed held within 0.5 km/h; every metric key present and finite; the
** response settles; the metrics are not far from the single-track reference of
** vehicle-data.md (14.7 deg/s, 4.6 m/s^2, 0.20 s; compliance and roll steer shift them). */
static void default_step_steer(void **state) {
  (void)state;
  ctba_ctx c = make_ctx();
  ctba_step_opts o;
  ctba_step_opts_default(&o);
  ctba_step_result r;
  char err[1024];
  assert_int_equal(ctba_step_steer_run(&c, &o, &r, err, sizeof err), 0);
  static const char *const keys[] = {"yaw_rate_ss_deg_s",        "lat_accel_ss_m_s2",     "yaw_rate_gain_1_s",
                                     "yaw_rate_response_time_s", "yaw_rate_peak_time_s",  "yaw_rate_overshoot_pct",
                                     "lat_accel_response_time_s", "roll_angle_ss_deg",    "sideslip_ss_deg"};
  assert_int_equal(r.nmetrics, 9);
  for (size_t k = 0; k < 9; k++) assert_true(isfinite(ctba_step_metric(&r, keys[k])));
  assert_true(r.settled);
  assert_true(r.speed_dev_max_kph < 0.5);
  check_close(ctba_step_metric(&r, "yaw_rate_ss_deg_s"), 14.7, 0.15 * 14.7, "yaw rate near reference");
  check_close(ctba_step_metric(&r, "lat_accel_ss_m_s2"), 4.6, 0.15 * 4.6, "a_y near reference");
  assert_true(ctba_step_metric(&r, "roll_angle_ss_deg") > 0);   /* left turn: body rolls right */
  /* a_y = U r in steady state, U the steady (held) speed */
  const ctba_table *h = r.hist;
  size_t n = ctba_table_nrows(h);
  const double *sp = ctba_table_column(h, (size_t)ctba_table_find(h, "speed"));
  double u = 0;
  for (size_t i = n - 101; i < n; i++) u += sp[i] / 3.6 / 101;
  check_close(ctba_step_metric(&r, "lat_accel_ss_m_s2"), u * ctba_step_metric(&r, "yaw_rate_ss_deg_s") / DEG,
              1e-3 * 4.6, "a_y = U r");
  /* the table: ~0.005 s rows, step at 0.5 s */
  assert_int_equal(n, 801);
  check_close(ctba_table_column(h, 0)[1], 0.005, 1e-12, "sample interval");
  /* a tight-tolerance run agrees with the default tolerances */
  ctba_step_opts ot = o;
  ot.rtol = 1e-9;
  ot.atol = 1e-11;
  ctba_step_result rt;
  assert_int_equal(ctba_step_steer_run(&c, &ot, &rt, err, sizeof err), 0);
  for (size_t k = 0; k < 9; k++) {
    double a = ctba_step_metric(&r, keys[k]), b = ctba_step_metric(&rt, keys[k]);
    check_close(a, b, 2e-3 * fabs(b) + 1e-4, keys[k]);
  }
  ctba_step_result_free(&rt);
  /* writers */
  char dir[] = "/tmp/ctba_dyn_XXXXXX";
  assert_non_null(mkdtemp(dir));
  bg_json *j = bg_json_new();
  bg_json_begin_object(j);
  assert_int_equal(ctba_step_write(&r, dir, j, err, sizeof err), 0);
  bg_json_end_object(j);
  assert_int_equal(bg_json_finish(j), 0);
  const char *txt = bg_json_text(j, NULL);
  for (size_t k = 0; k < 9; k++) assert_non_null(strstr(txt, keys[k]));
  bg_json_free(&j);
  static const char *const files[] = {"step_steer.csv", "step_steer.mat", "step_steer.png", "step_steer.svg",
                                      "step_steer_tyres.png"};
  for (size_t k = 0; k < 5; k++) {
    char path[256];
    snprintf(path, sizeof path, "%s/%s", dir, files[k]);
    assert_int_equal(access(path, R_OK), 0);
    remove(path);
  }
  char path[256];
  snprintf(path, sizeof path, "%s/step_steer_tyres.svg", dir);
  remove(path);
  rmdir(dir);
  ctba_step_result_free(&r);
  ctba_ctx_free(&c);
}

/* ---- scenarios -------------------------------------------------------------------------- */

static void write_file(const char *path, const char *text) {
  FILE *f = fopen(path, "w");
  assert_non_null(f);
  fputs(text, f);
  fclose(f);
}

/* A 30 mm, 0.5 m bump at the front left at 1 s: the road velocity is the half-cosine profile's
** derivative at the speed (peak H pi U / l, integral H then back to 0); the rear left meets it
** (a + b + L_T)/U later; the tyre load rises. */
static void scenario_bump(void **state) {
  (void)state;
  char dir[] = "/tmp/ctba_scn_XXXXXX";
  assert_non_null(mkdtemp(dir));
  char scn[256], csv[256];
  snprintf(scn, sizeof scn, "%s/bump.scn", dir);
  snprintf(csv, sizeof csv, "%s/steer.csv", dir);
  write_file(csv, "t,delta\n0,0\n1.5,0\n1.6,1\n3,1\n");
  write_file(scn,
             "# test\n"
             "duration 2.5 s\n"
             "output 1 ms\n"
             "speed 60 km/h hold\n"
             "road left bump height=30mm length=0.5m at=1.0s\n"
             "steer csv steer.csv\n"
             "torque rear step -20 N.m at=2s ramp=0.1s\n");
  ctba_scenario *s;
  char err[1024];
  int rc = ctba_scenario_load(scn, &s, err, sizeof err);
  if (rc) print_error("%s\n", err);
  assert_int_equal(rc, 0);
  ctba_ctx c = make_ctx();
  ctba_table *t;
  rc = ctba_scenario_run(&c, s, 0, &t, err, sizeof err);
  if (rc) print_error("%s\n", err);
  assert_int_equal(rc, 0);
  size_t n = ctba_table_nrows(t);
  assert_int_equal(n, 2501);
  const double *tt = ctba_table_column(t, 0), *vfl = ctba_table_column(t, (size_t)ctba_table_find(t, "v_road_fl"));
  const double *vrl = ctba_table_column(t, (size_t)ctba_table_find(t, "v_road_rl"));
  const double *nfl = ctba_table_column(t, (size_t)ctba_table_find(t, "N_fl"));
  const double *del = ctba_table_column(t, (size_t)ctba_table_find(t, "delta"));
  double U = 60 / 3.6, vmax = 0, h = 0, nmax = 0, t_rl = -1;
  for (size_t i = 0; i < n; i++) {
    vmax = fmax(vmax, vfl[i]);
    if (i) h += 0.5 * (vfl[i] + vfl[i - 1]) * (tt[i] - tt[i - 1]);
    nmax = fmax(nmax, nfl[i]);
    if (t_rl < 0 && vrl[i] > 0) t_rl = tt[i];
  }
  check_close(vmax, 0.030 * 3.14159265358979323846 * U / 0.5, 0.01 * vmax, "peak road velocity");
  check_close(h, 0, 1e-4, "bump returns to the road");
  double L = ctba_params_get(c.params, CTBA_P_A) + ctba_params_get(c.params, CTBA_P_B) +
             ctba_params_get(c.params, CTBA_P_L_T);
  check_close(t_rl, 1.0 + L / U, 0.0015, "rear wheel meets the bump a wheelbase later");
  assert_true(nmax > ctba_table_column(t, (size_t)ctba_table_find(t, "N_fl"))[0] + 500);
  check_close(del[n - 1], 1.0, 1e-9, "steer CSV in degrees");
  ctba_table_free(&t);
  ctba_scenario_free(&s);
  ctba_ctx_free(&c);
  remove(scn);
  remove(csv);
  rmdir(dir);
}

/* One scenario run: the table of a short bump (0.1 m at 60 km/h: crossed in 6 ms) at
** t = 1.2345 s, on no output time, sampled every out_ms. */
static ctba_table *short_bump_run(const char *dir, int out_ms) {
  char scn[256], text[512], err[1024];
  snprintf(scn, sizeof scn, "%s/short_bump_%d.scn", dir, out_ms);
  snprintf(text, sizeof text,
           "duration 2 s\noutput %d ms\nspeed 60 km/h hold\nroad left bump height=20mm length=0.1m at=1.2345s\n", out_ms);
  write_file(scn, text);
  ctba_scenario *s;
  int rc = ctba_scenario_load(scn, &s, err, sizeof err);
  if (rc) print_error("%s\n", err);
  assert_int_equal(rc, 0);
  ctba_ctx c = make_ctx();
  ctba_table *t;
  rc = ctba_scenario_run(&c, s, 0, &t, err, sizeof err);
  if (rc) print_error("%s\n", err);
  assert_int_equal(rc, 0);
  ctba_scenario_free(&s);
  ctba_ctx_free(&c);
  remove(scn);
  return t;
}

/* The answer does not depend on the output grid: the bump's breakpoints reach the engine, so a
** run sampled every 100 ms sees the bump a run sampled every 1 ms sees.  The two runs differ
** only in the size of the first step (CVODE looks at the first output time), an error of the
** order of the scenario's tolerance, rtol 1e-5, times the front-left tyre load (3.5 kN): 0.035
** N.  Agreement to 0.5 N is asked at every common sample; the bump's transient is kilonewtons,
** so a bump stepped over, or sampled by a step, is far outside it. */
static void scenario_grid_independent(void **state) {
  (void)state;
  char dir[] = "/tmp/ctba_grid_XXXXXX";
  assert_non_null(mkdtemp(dir));
  ctba_table *coarse = short_bump_run(dir, 100), *fine = short_bump_run(dir, 1);
  size_t nc = ctba_table_nrows(coarse), nf = ctba_table_nrows(fine);
  assert_int_equal(nc, 21);
  assert_int_equal(nf, 2001);
  int jc = ctba_table_find(coarse, "N_fl"), jf = ctba_table_find(fine, "N_fl");
  assert_true(jc >= 0 && jf >= 0);
  const double *tc = ctba_table_column(coarse, 0), *ncl = ctba_table_column(coarse, (size_t)jc);
  const double *tf = ctba_table_column(fine, 0), *nfl = ctba_table_column(fine, (size_t)jf);
  double swing = 0;
  for (size_t i = 0; i < nf; i++) swing = fmax(swing, fabs(nfl[i] - nfl[0]));
  assert_true(swing > 1000);   /* the bump is there in the fine run */
  for (size_t i = 0; i < nc; i++) {
    size_t k = 100 * i;
    check_close(tf[k], tc[i], 1e-9, "common sample time");
    check_close(ncl[i], nfl[k], 0.5, "N_fl on the coarse grid");
  }
  ctba_table_free(&coarse);
  ctba_table_free(&fine);
  rmdir(dir);
}

/* Each bad line: the message names FILE:LINE:COL and the thing at fault. */
static void scenario_errors(void **state) {
  (void)state;
  static const struct {
    const char *text, *want;
    int rc;
  } cases[] = {
      {"duration 5 s\nspeed 60 km/h hold\nroad xx bump height=30mm length=0.5m at=1s\n", ":3:6: error: unknown road position 'xx'", BG_ENAME},
      {"duration 5 parsecs\n", ":1:12: error: duration: bad unit 'parsecs'", BG_EUNIT},
      {"speed 60 kg\n", ":1:10: error: speed: bad unit 'kg'", BG_EUNIT},
      {"steer step 2deg ramp=0.1s\n", ":1:7: error: step: missing 'at=TIME'", BG_ESYNTAX},
      {"road fl bump height=30mm at=1s\n", ":1:9: error: bump: needs height=, length= and at=", BG_ESYNTAX},
      {"road fl bump height=-3mm length=1m at=1s\n", ":1:14: error: height must be positive", BG_EVALUE},
      {"torque fl step 10 N.m at=1s\n", ":1:8: error: unknown wheel 'fl'", BG_ENAME},
      {"\n\n  wobble 3\n", ":3:3: error: unknown directive 'wobble'", BG_ESYNTAX},
      {"steer csv missing.csv\n", ":1:11: error: cannot open", BG_EIO},
      {"speed 60 km/h fast\n", ":1:15: error: expected 'hold' or 'free' near 'fast'", BG_ESYNTAX},
      {"road fl bump height=abc length=1m at=1s\n", ":1:21: error: height: expected a number", BG_ESYNTAX},
  };
  char dir[] = "/tmp/ctba_scn_XXXXXX";
  assert_non_null(mkdtemp(dir));
  char path[256];
  snprintf(path, sizeof path, "%s/bad.scn", dir);
  for (size_t k = 0; k < sizeof cases / sizeof cases[0]; k++) {
    write_file(path, cases[k].text);
    ctba_scenario *s = (ctba_scenario *)1;
    char err[1024] = "";
    int rc = ctba_scenario_load(path, &s, err, sizeof err);
    if (rc != cases[k].rc || !strstr(err, cases[k].want) || strncmp(err, path, strlen(path))) {
      print_error("case %zu: rc %d (want %d), message '%s', want '%s'\n", k, rc, cases[k].rc, err, cases[k].want);
      fail();
    }
    assert_null(s);
  }
  remove(path);
  rmdir(dir);
}

/* The shipped examples parse, and the shortest one runs. */
static void scenario_examples(void **state) {
  (void)state;
  static const char *const ex[] = {"bump_left.scn", "brake_in_turn.scn", "lane_change.scn"};
  char err[1024];
  for (size_t k = 0; k < 3; k++) {
    char path[1024];
    snprintf(path, sizeof path, "%s/examples/scenarios/%s", SOURCE_DIR, ex[k]);
    ctba_scenario *s;
    int rc = ctba_scenario_load(path, &s, err, sizeof err);
    if (rc) print_error("%s\n", err);
    assert_int_equal(rc, 0);
    if (k == 0) {
      ctba_ctx c = make_ctx();
      ctba_table *t;
      rc = ctba_scenario_run(&c, s, 0, &t, err, sizeof err);
      if (rc) print_error("%s\n", err);
      assert_int_equal(rc, 0);
      ctba_table_free(&t);
      ctba_ctx_free(&c);
    }
    ctba_scenario_free(&s);
  }
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(metrics_first_order_step), cmocka_unit_test(metrics_first_order_ramp),
      cmocka_unit_test(metrics_second_order),     cmocka_unit_test(linear_limit),
      cmocka_unit_test(mirror_symmetry),          cmocka_unit_test(default_step_steer),
      cmocka_unit_test(scenario_bump),            cmocka_unit_test(scenario_grid_independent),
      cmocka_unit_test(scenario_errors),
      cmocka_unit_test(scenario_examples),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
