/*
** test_solve.c -- the solver stage against closed forms and reference values.
**
** Integration: exponential decay, harmonic and damped oscillators (closed form), a stiff
** linear system (closed form, and a bound on the step count that only an implicit method
** meets), Robertson's kinetics (reference values), a 10 ms force pulse met exactly at its
** breakpoints, a long run to the static deflection.  Failure paths: fatal and NaN right-hand
** sides, bad arguments, out of memory.  Equilibria: nonlinear, singular (a free mass), none.
** Eigenvalues: a companion matrix with known roots, the quarter car, eigenvector residuals.
*/
#include <stdarg.h>
#include <stddef.h>
#include <setjmp.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bg.h"
#include "bg_mem.h"
#include "bg_equil.h"
#include "bg_solve.h"

#define PI 3.14159265358979323846

static void assert_close(double got, double want, double tol, const char *what) {
  if (!(fabs(got - want) <= tol)) {
    print_error("%s: got %.12g, want %.12g (tol %g)\n", what, got, want, tol);
    fail();
  }
}

/* ---- systems ------------------------------------------------------------------------- */

static int decay_rhs(double t, const double *x, double *f, void *ud) {
  (void)t, (void)ud;
  f[0] = -0.7 * x[0];
  return 0;
}

/* q' = p, p' = -w^2 q */
static int sho_rhs(double t, const double *x, double *f, void *ud) {
  double w = *(const double *)ud;
  (void)t;
  f[0] = x[1];
  f[1] = -w * w * x[0];
  return 0;
}

/* Damped oscillator, x = (p, q): p' = F - (b/m) p - k q, q' = p/m. */
static const double DM = 1, DK = 4, DB = 0.5, DF = 1;
static int damped_rhs(double t, const double *x, double *f, void *ud) {
  (void)t, (void)ud;
  f[0] = DF - (DB / DM) * x[0] - DK * x[1];
  f[1] = x[0] / DM;
  return 0;
}
static int damped_jac(double t, const double *x, double *J, void *ud) {
  (void)t, (void)x, (void)ud;
  J[0 + 0 * 2] = -DB / DM;
  J[0 + 1 * 2] = -DK;
  J[1 + 0 * 2] = 1 / DM;
  J[1 + 1 * 2] = 0;
  return 0;
}

/* Stiff: x1' = -x1 + x2, x2' = -1e6 x2 (eigenvalues -1, -1e6). */
static int stiff_rhs(double t, const double *x, double *f, void *ud) {
  (void)t, (void)ud;
  f[0] = -x[0] + x[1];
  f[1] = -1e6 * x[1];
  return 0;
}
static int stiff_jac(double t, const double *x, double *J, void *ud) {
  (void)t, (void)x, (void)ud;
  J[0] = -1;
  J[1] = 0;
  J[2] = 1;
  J[3] = -1e6;
  return 0;
}

static int rober_rhs(double t, const double *y, double *f, void *ud) {
  (void)t, (void)ud;
  f[0] = -0.04 * y[0] + 1e4 * y[1] * y[2];
  f[2] = 3e7 * y[1] * y[1];
  f[1] = -f[0] - f[2];
  return 0;
}
static int rober_jac(double t, const double *y, double *J, void *ud) {
  (void)t, (void)ud;
  J[0 + 0 * 3] = -0.04;
  J[0 + 1 * 3] = 1e4 * y[2];
  J[0 + 2 * 3] = 1e4 * y[1];
  J[2 + 0 * 3] = 0;
  J[2 + 1 * 3] = 6e7 * y[1];
  J[2 + 2 * 3] = 0;
  for (int j = 0; j < 3; j++) J[1 + j * 3] = -J[0 + j * 3] - J[2 + j * 3];
  return 0;
}

/* Chain of N masses between springs and dampers to ground at both ends, a step force on
** the first: x = (p_1, q_1, ..., p_M, q_M, q_{M+1}) with q_i the spring i deflection. */
#define CHAIN_M 17
#define CHAIN_N (2 * CHAIN_M)
static int chain_rhs(double t, const double *x, double *f, void *ud) {
  const double m = 1.0, k = 100.0, b = 0.3;
  (void)t, (void)ud;
  for (int i = 0; i < CHAIN_M; i++) {
    double v = x[2 * i] / m;
    double left = x[2 * i + 1];
    double right = i + 1 < CHAIN_M ? x[2 * i + 3] : 0.0;
    double vl = i > 0 ? x[2 * i - 2] / m : 0.0;
    f[2 * i] = (i == 0 ? 1.0 : 0.0) - k * left + k * right - b * v;
    f[2 * i + 1] = v - vl;   /* spring i joins mass i-1 (or ground) and mass i */
  }
  return 0;
}
static int chain_jac(double t, const double *x, double *J, void *ud) {
  const double m = 1.0, k = 100.0, b = 0.3;
  const int n = CHAIN_N;
  (void)t, (void)x, (void)ud;
  memset(J, 0, sizeof(double) * (size_t)(n * n));
  for (int i = 0; i < CHAIN_M; i++) {
    int p = 2 * i, q = 2 * i + 1;
    J[p + q * n] = -k;
    if (i + 1 < CHAIN_M) J[p + (2 * i + 3) * n] = k;
    J[p + p * n] = -b / m;
    J[q + p * n] = 1 / m;
    if (i > 0) J[q + (2 * i - 2) * n] = -1 / m;
  }
  return 0;
}

/* ---- integration against closed forms ------------------------------------------------ */

static void test_decay(void **state) {
  bg_ode ode = {1, decay_rhs, NULL, NULL, NULL};
  bg_solver_opts o = {1e-10, 1e-14, 0, 0, 0, NULL, 0};
  double x = 2.0;
  char err[256];
  bg_solver_stats st;
  (void)state;
  assert_int_equal(bg_ode_simulate(&ode, &o, 0, &x, 5, 0, NULL, NULL, &st, err, sizeof err), 0);
  assert_close(x, 2.0 * exp(-3.5), 2e-8 * 2.0 * exp(-3.5), "decay");
  assert_true(st.steps > 0 && st.rhs_evals >= st.steps);
}

typedef struct {
  double w, maxdev;
  int calls;
} sho_check;

static int sho_out(double t, const double *x, void *ud) {
  sho_check *c = ud;
  double dq = fabs(x[0] - cos(c->w * t)), dp = fabs(x[1] + c->w * sin(c->w * t));
  c->calls++;
  if (dq > c->maxdev) c->maxdev = dq;
  if (dp / c->w > c->maxdev) c->maxdev = dp / c->w;
  return 0;
}

static void test_harmonic_many_periods(void **state) {
  double w = 2.0 * PI * 1.5;
  bg_ode ode = {2, sho_rhs, NULL, &w, NULL};
  bg_solver_opts o = {1e-11, 1e-13, 0, 0, 0, NULL, 0};
  double x[2] = {1, 0}, t_end = 20.0 / 1.5;  /* 20 periods */
  sho_check c = {w, 0, 0};
  char err[256];
  (void)state;
  assert_int_equal(bg_ode_simulate(&ode, &o, 0, x, t_end, 0.05, sho_out, &c, NULL, err,
                                   sizeof err), 0);
  assert_true(c.maxdev < 1e-6);
  assert_close(x[0], 1.0, 1e-6, "q after 20 periods");
  assert_close(x[1], 0.0, 1e-6 * w, "p after 20 periods");
  assert_int_equal(c.calls, (int)floor(t_end / 0.05 + 1e-9) + 2);
}

static void damped_case(int with_jac) {
  bg_ode ode = {2, damped_rhs, with_jac ? damped_jac : NULL, NULL, NULL};
  bg_solver_opts o = {1e-10, 1e-12, 0, 0, 0, NULL, 0};
  double x[2] = {0, 0};
  char err[256];
  bg_solver_stats st;
  assert_int_equal(bg_ode_simulate(&ode, &o, 0, x, 10, 0.01, NULL, NULL, &st, err, sizeof err),
                   0);
  assert_close(x[0], 0.034664857, 1e-6, "p(10)");
  assert_close(x[1], 0.236635118, 1e-6, "q(10)");
  if (with_jac)
    assert_true(st.jac_evals > 0);
}

static void test_damped_jac(void **state) {
  (void)state;
  damped_case(1);
}

static void test_damped_dq(void **state) {
  (void)state;
  damped_case(0);
}

static void test_stiff(void **state) {
  bg_ode ode = {2, stiff_rhs, stiff_jac, NULL, NULL};
  bg_solver_opts o = {1e-10, 1e-14, 0, 0, 0, NULL, 0}, o8 = {1e-8, 1e-12, 0, 0, 0, NULL, 0};
  double x[2] = {1, 1}, t = 1, want;
  char err[256];
  bg_solver_stats st;
  (void)state;
  /* x1 = e^-t + (e^-t - e^-1e6 t) / (1e6 - 1): the transient's share (3.7e-7) is resolved */
  assert_int_equal(bg_ode_simulate(&ode, &o, 0, x, t, 0, NULL, NULL, &st, err, sizeof err), 0);
  want = exp(-t) + (exp(-t) - exp(-1e6 * t)) / (1e6 - 1);
  assert_close(x[0], want, 1e-8, "stiff x1");
  assert_close(x[1], 0.0, 1e-10, "stiff x2");
  /* An explicit method would need ~ 1e7 steps to t = 10 (stability limit 2e-6 s). */
  x[0] = x[1] = 1;
  assert_int_equal(bg_ode_simulate(&ode, &o8, 0, x, 10, 0, NULL, NULL, &st, err, sizeof err), 0);
  assert_true(st.steps < 1000);
  assert_true(st.jac_evals > 0 && st.jac_evals < 200);
}

static void test_robertson(void **state) {
  bg_ode ode = {3, rober_rhs, rober_jac, NULL, NULL};
  bg_solver_opts o = {1e-8, 1e-14, 0, 0, 0, NULL, 0};
  double y[3] = {1, 0, 0};
  char err[256];
  (void)state;
  assert_int_equal(bg_ode_simulate(&ode, &o, 0, y, 40, 0, NULL, NULL, NULL, err, sizeof err), 0);
  /* Reference: CVODE's cvRoberts_dns at t = 40. */
  assert_close(y[0], 0.7158271, 2e-6, "y1(40)");
  assert_close(y[1], 9.185535e-6, 2e-10, "y2(40)");
  assert_close(y[2], 0.2841637, 2e-6, "y3(40)");
  assert_close(y[0] + y[1] + y[2], 1.0, 1e-9, "mass conservation");
}

/* ---- outputs and reuse ---------------------------------------------------------------- */

typedef struct {
  double t[64];
  int n, stop_at;
} out_log;

static int log_out(double t, const double *x, void *ud) {
  out_log *l = ud;
  (void)x;
  if (l->n < 64) l->t[l->n] = t;
  l->n++;
  return (l->stop_at && l->n == l->stop_at) ? 7 : 0;
}

static void test_output_times(void **state) {
  bg_ode ode = {2, damped_rhs, damped_jac, NULL, NULL};
  double x[2] = {0, 0};
  char err[256];
  out_log l;
  (void)state;
  /* t_end a multiple of dt_out: k*dt_out carries rounding near t_end. */
  memset(&l, 0, sizeof l);
  assert_int_equal(bg_ode_simulate(&ode, NULL, 0, x, 1.0, 0.1, log_out, &l, NULL, err, sizeof err),
                   0);
  assert_int_equal(l.n, 11);
  for (int k = 0; k < 10; k++) assert_close(l.t[k], 0.1 * k, 1e-15, "output time");
  assert_true(l.t[10] == 1.0);
  /* not a multiple */
  memset(&l, 0, sizeof l);
  x[0] = x[1] = 0;
  assert_int_equal(bg_ode_simulate(&ode, NULL, 0.5, x, 1.55, 0.1, log_out, &l, NULL, err,
                                   sizeof err), 0);
  assert_int_equal(l.n, 12);              /* 0.5, 0.6, ..., 1.5, 1.55 */
  assert_true(l.t[0] == 0.5);
  assert_close(l.t[10], 1.5, 1e-14, "last regular output");
  assert_true(l.t[11] == 1.55);
  /* dt_out <= 0: t0 and t_end only */
  memset(&l, 0, sizeof l);
  assert_int_equal(bg_ode_simulate(&ode, NULL, 0, x, 2, 0, log_out, &l, NULL, err, sizeof err), 0);
  assert_int_equal(l.n, 2);
  assert_true(l.t[1] == 2.0);
  /* a nonzero return stops the run and is returned */
  memset(&l, 0, sizeof l);
  l.stop_at = 4;
  assert_int_equal(bg_ode_simulate(&ode, NULL, 0, x, 2, 0.1, log_out, &l, NULL, err, sizeof err),
                   7);
  assert_int_equal(l.n, 4);
  /* t_end == t0: one output */
  memset(&l, 0, sizeof l);
  assert_int_equal(bg_ode_simulate(&ode, NULL, 1, x, 1, 0.1, log_out, &l, NULL, err, sizeof err),
                   0);
  assert_int_equal(l.n, 1);
}

static void test_reuse(void **state) {
  bg_ode ode = {CHAIN_N, chain_rhs, chain_jac, NULL, NULL};
  bg_integrator *it = bg_integrator_new(&ode, NULL);
  double x1[CHAIN_N] = {0}, x2[CHAIN_N] = {0}, x3[CHAIN_N];
  bg_solver_stats s1, s2;
  char err[256];
  (void)state;
  assert_non_null(it);
  assert_int_equal(bg_integrator_run(it, 0, x1, 3, 0.01, NULL, NULL, &s1, err, sizeof err), 0);
  for (int i = 0; i < CHAIN_N; i++) x3[i] = 0.01 * i;
  assert_int_equal(bg_integrator_run(it, 1, x3, 2, 0.1, NULL, NULL, NULL, err, sizeof err), 0);
  assert_int_equal(bg_integrator_run(it, 0, x2, 3, 0.01, NULL, NULL, &s2, err, sizeof err), 0);
  assert_memory_equal(x1, x2, sizeof x1);
  assert_int_equal(s1.steps, s2.steps);
  assert_int_equal(s1.rhs_evals, s2.rhs_evals);
  assert_int_equal(s1.jac_evals, s2.jac_evals);
  /* the same as a one-shot simulation */
  memset(x3, 0, sizeof x3);
  assert_int_equal(bg_ode_simulate(&ode, NULL, 0, x3, 3, 0.01, NULL, NULL, NULL, err, sizeof err),
                   0);
  assert_memory_equal(x1, x3, sizeof x1);
  bg_integrator_free(&it);
  assert_null(it);
  bg_integrator_free(&it);
  bg_integrator_free(NULL);
}

/* A long run of the chain against its static deflection: the unit force on the first mass is
** carried by the spring to ground alone (q_1 = 1/k, every other spring and momentum 0).  Every
** mode decays at b / 2m = 0.15 1/s, so after 200 s the transient (momenta of 0.2 at most) is
** below 0.2 e^-30 = 2e-14; what is left is the integration error at the default tolerances,
** whose absolute part (atol 1e-10) rules states near zero: 1e-8 = 100 atol is asked.  (The
** run's speed is measured in bench/, not here.) */
static void test_chain_long_run(void **state) {
  bg_ode ode = {CHAIN_N, chain_rhs, chain_jac, NULL, NULL};
  bg_integrator *it = bg_integrator_new(&ode, NULL);
  double x[CHAIN_N];
  bg_solver_stats st;
  char err[256];
  (void)state;
  assert_non_null(it);
  memset(x, 0, sizeof x);
  assert_int_equal(bg_integrator_run(it, 0, x, 200, 0.01, NULL, NULL, &st, err, sizeof err), 0);
  assert_true(st.steps > 0);
  for (int i = 0; i < CHAIN_N; i++) assert_close(x[i], i == 1 ? 1.0 / 100.0 : 0.0, 1e-8, "chain at rest");
  bg_integrator_free(&it);
}

/* Breakpoints: a force that switches on at t = 1.2345 and off at 1.2445 (a 10 ms pulse in a 10 s
** run, on no output time) on a damped mass, x = (v, position): v' = F(t) - v.  Given to the
** integrator, the impulse 0.01 is delivered exactly: v(t) = 0.01 e^-(t - 1.2445) (1 - e^-0.01)/0.01
** after the pulse, to 100 rtol of the impulse (rtol 1e-10: 1e-10 absolute, the global error of a
** few hundred error-controlled steps); without them, with outputs only every 2 s, the pulse is
** stepped over. */
static int pulse_rhs(double t, const double *x, double *f, void *ud) {
  (void)ud;
  f[0] = (t >= 1.2345 && t < 1.2445 ? 1.0 : 0.0) - x[0];
  f[1] = x[0];
  return 0;
}

static void test_breaks(void **state) {
  bg_ode ode = {2, pulse_rhs, NULL, NULL, NULL};
  const double br[3] = {1.2445, 1.2345, 99};   /* any order; outside the run ignored */
  bg_solver_opts o = {1e-10, 1e-14, 0, 0, 0, br, 3};
  bg_solver_stats st;
  char err[256];
  double x[2] = {0, 0};
  (void)state;
  assert_int_equal(bg_ode_simulate(&ode, &o, 0, x, 10, 2, NULL, NULL, &st, err, sizeof err), 0);
  double v = 0.01 * exp(-(10 - 1.2445)) * -expm1(-0.01) / 0.01;
  assert_close(x[0], v, 100 * 1e-10 * 0.01, "v(10) after the pulse");
  /* the position: int v dt = int F dt - v(10), from v' = F - v */
  assert_close(x[1], 0.01 - v, 100 * 1e-10 * 0.01, "position(10)");
  assert_true(st.steps > 10);   /* counts add up over the three segments */
  memset(x, 0, sizeof x);
  o.nbreaks = 0;
  assert_int_equal(bg_ode_simulate(&ode, &o, 0, x, 10, 2, NULL, NULL, NULL, err, sizeof err), 0);
  assert_true(fabs(x[1]) < 1e-3);   /* stepped over */
}

/* ---- failures ------------------------------------------------------------------------ */

static int fatal_after_1(double t, const double *x, double *f, void *ud) {
  (void)ud;
  if (t > 1) return -1;
  f[0] = x[1];
  f[1] = -x[0];
  return 0;
}

static int nan_after_1(double t, const double *x, double *f, void *ud) {
  (void)ud;
  f[0] = x[1];
  f[1] = t > 1 ? NAN : -x[0];
  return 0;
}

static int nan_always(double t, const double *x, double *f, void *ud) {
  (void)t, (void)x, (void)ud;
  f[0] = 0;
  f[1] = NAN;
  return 0;
}

static double msg_time(const char *err) {
  const char *p = strstr(err, "solver failed at t = ");
  assert_non_null(p);
  return strtod(p + strlen("solver failed at t = "), NULL);
}

static void test_fatal_rhs(void **state) {
  static const char *const names[] = {"q_spring", "p_mass"};
  bg_ode ode = {2, fatal_after_1, NULL, NULL, names};
  double x[2] = {1, 0}, t;
  char err[512];
  out_log l;
  (void)state;
  memset(&l, 0, sizeof l);
  assert_true(bg_ode_simulate(&ode, NULL, 0, x, 3, 0.25, log_out, &l, NULL, err, sizeof err) < 0);
  t = msg_time(err);
  assert_true(t > 1 && t < 1.5);
  assert_non_null(strstr(err, "unrecoverable"));
  assert_non_null(strstr(err, "returned -1"));
  assert_null(strchr(err, '\n'));
  /* t = 0, 0.25, 0.5, 0.75: reaching 1 needs a step beyond it */
  assert_int_equal(l.n, 4);
  /* x: the state at the last good step, on the circle q^2 + p^2 = 1 */
  assert_close(x[0] * x[0] + x[1] * x[1], 1.0, 1e-6, "state at the last good step");
}

static void test_nan_rhs(void **state) {
  static const char *const names[] = {"q_spring", "p_mass"};
  bg_ode ode = {2, nan_after_1, NULL, NULL, names};
  double x[2] = {1, 0}, t;
  char err[512];
  (void)state;
  assert_true(bg_ode_simulate(&ode, NULL, 0, x, 3, 0.1, NULL, NULL, NULL, err, sizeof err) < 0);
  t = msg_time(err);
  assert_true(t >= 1 && t < 1.5);
  assert_non_null(strstr(err, "p_mass is not finite"));
  assert_non_null(strstr(err, "largest local error in states"));
  assert_true(isfinite(x[0]) && isfinite(x[1]));

  ode.rhs = nan_always;
  ode.state_names = NULL;
  x[0] = 1, x[1] = 0;
  assert_true(bg_ode_simulate(&ode, NULL, 0, x, 3, 0.1, NULL, NULL, NULL, err, sizeof err) < 0);
  assert_non_null(strstr(err, "solver failed at t = 0"));
  assert_non_null(strstr(err, "x[1] is not finite"));
}

static void test_bad_args(void **state) {
  bg_ode ode = {2, damped_rhs, NULL, NULL, NULL};
  bg_ode bad = {0, damped_rhs, NULL, NULL, NULL};
  double x[2] = {0, NAN};
  char err[256];
  (void)state;
  assert_int_equal(bg_ode_simulate(&bad, NULL, 0, x, 1, 0, NULL, NULL, NULL, err, sizeof err),
                   BG_EARG);
  assert_null(bg_integrator_new(&bad, NULL));
  assert_int_equal(bg_ode_simulate(&ode, NULL, 0, x, 1, 0, NULL, NULL, NULL, err, sizeof err),
                   BG_EARG);
  assert_non_null(strstr(err, "x[1]"));
  x[1] = 0;
  assert_int_equal(bg_ode_simulate(&ode, NULL, 1, x, 0, 0, NULL, NULL, NULL, err, sizeof err),
                   BG_EARG);
  assert_int_equal(bg_ode_simulate(&ode, NULL, 0, NULL, 1, 0, NULL, NULL, NULL, NULL, 0), BG_EARG);
}

static void test_max_steps(void **state) {
  bg_ode ode = {2, damped_rhs, damped_jac, NULL, NULL};
  bg_solver_opts o = {1e-10, 1e-12, 0, 20, 0, NULL, 0};
  double x[2] = {0, 0};
  char err[256];
  (void)state;
  assert_int_equal(bg_ode_simulate(&ode, &o, 0, x, 10, 0, NULL, NULL, NULL, err, sizeof err),
                   BG_ESOLVER);
  assert_non_null(strstr(err, "mxstep steps taken"));
  /* h_max bounds the step: 10 s with h <= 0.01 takes at least 1000 steps */
  {
    bg_solver_opts o2 = {1e-6, 1e-8, 0.01, 0, 2, NULL, 0};
    bg_solver_stats st;
    x[0] = x[1] = 0;
    assert_int_equal(bg_ode_simulate(&ode, &o2, 0, x, 10, 0, NULL, NULL, &st, err, sizeof err), 0);
    assert_true(st.steps >= 1000);
  }
}

/* A slow mass (100 kg on 1e4 N/m) carrying, through a stiff and very lightly damped bushing
** (1.26e7 N/m, 10 N s/m: 800 Hz, damping ratio 0.002), a small mass (0.5 kg) that a force
** drives; x = (p_big, q_spring, p_small, q_bushing). */
static int bushing_rhs(double t, const double *x, double *f, void *ud) {
  (void)ud;
  double v1 = x[0] / 100, v2 = x[2] / 0.5, e0 = 1.26e7 * x[3] + 10 * (v1 - v2);
  f[0] = -1e4 * x[1] - 50 * v1 - e0;
  f[1] = v1;
  f[2] = sin(2 * PI * t) + 0.3 * sin(17 * t) + e0;
  f[3] = v1 - v2;
  return 0;
}

/* Stability-limit detection reaches CVODE: on the lightly damped bushing it lowers the order
** (a count CVODE keeps), and the answer agrees with the run without it. */
static void test_stab_lim_det(void **state) {
  bg_ode ode = {4, bushing_rhs, NULL, NULL, NULL};
  double x[2][4] = {{0}};
  bg_solver_stats st[2];
  char err[256];
  (void)state;
  for (int k = 0; k < 2; k++) {
    bg_solver_opts o = {1e-5, 1e-7, 0, 0, 0, NULL, 0, k};
    assert_int_equal(bg_ode_simulate(&ode, &o, 0, x[k], 4, 0.01, NULL, NULL, &st[k], err, sizeof err), 0);
  }
  assert_int_equal(st[0].stab_order_reds, 0);
  assert_true(st[1].stab_order_reds > 0);
  /* the spring's deflection, 2e-5 m, to a few atol (1e-7) */
  assert_close(x[1][1], x[0][1], 1e-6, "deflection with and without stability-limit detection");
}

static void test_oom_simulate(void **state) {
  bg_ode ode = {2, damped_rhs, damped_jac, NULL, NULL};
  char err[256];
  int rc = -1;
  (void)state;
  for (long n = 1; n < 1000; n++) {
    double x[2] = {0, 0};
    bg_mem_fail_after(n);
    rc = bg_ode_simulate(&ode, NULL, 0, x, 1, 0.1, NULL, NULL, NULL, err, sizeof err);
    bg_mem_fail_after(0);
    if (rc == 0) {
      assert_close(x[1], 0.0, 1.0, "finite");
      break;
    }
    assert_int_equal(rc, BG_ENOMEM);
    assert_non_null(strstr(err, "out of memory"));
  }
  assert_int_equal(rc, 0);
}

/* ---- equilibrium --------------------------------------------------------------------- */

/* f = (x0^2 + x1^2 - 4, x0 - x1): root (sqrt 2, sqrt 2) */
static int circle_rhs(double t, const double *x, double *f, void *ud) {
  (void)t, (void)ud;
  f[0] = x[0] * x[0] + x[1] * x[1] - 4;
  f[1] = x[0] - x[1];
  return 0;
}
static int circle_jac(double t, const double *x, double *J, void *ud) {
  (void)t, (void)ud;
  J[0] = 2 * x[0];
  J[1] = 1;
  J[2] = 2 * x[1];
  J[3] = -1;
  return 0;
}

static void test_equilibrium_nonlinear(void **state) {
  bg_ode ode = {2, circle_rhs, circle_jac, NULL, NULL};
  double x[2] = {1, 0.5};
  char err[256];
  (void)state;
  assert_int_equal(bg_ode_equilibrium(&ode, 0, x, 1e-12, err, sizeof err), 0);
  assert_close(x[0], sqrt(2.0), 1e-10, "x0");
  assert_close(x[1], sqrt(2.0), 1e-10, "x1");
  ode.jac = NULL;
  x[0] = 3, x[1] = 0.2;
  assert_int_equal(bg_ode_equilibrium(&ode, 0, x, 1e-10, err, sizeof err), 0);
  assert_close(x[0], sqrt(2.0), 1e-8, "x0 (differences)");
  assert_close(x[1], sqrt(2.0), 1e-8, "x1 (differences)");
}

/* Mass 1 on a spring-damper to ground with force F; mass 2 free, its position tracked:
** x = (p1, q1, p2, s2).  Equilibrium p1 = 0, q1 = F/k, p2 = 0, s2 anything (zero column). */
static const double FK = 250.0, FB = 30.0, FF = 1000.0, FM1 = 20.0, FM2 = 5.0;
static int freemass_rhs(double t, const double *x, double *f, void *ud) {
  double force2 = ud ? *(const double *)ud : 0.0;
  (void)t;
  f[0] = FF - FK * x[1] - FB * x[0] / FM1;
  f[1] = x[0] / FM1;
  f[2] = force2;
  f[3] = x[2] / FM2;
  return 0;
}
static int freemass_jac(double t, const double *x, double *J, void *ud) {
  (void)t, (void)x, (void)ud;
  memset(J, 0, 16 * sizeof *J);
  J[0 + 0 * 4] = -FB / FM1;
  J[0 + 1 * 4] = -FK;
  J[1 + 0 * 4] = 1 / FM1;
  J[3 + 2 * 4] = 1 / FM2;
  return 0;
}

static void test_equilibrium_singular(void **state) {
  static const char *const names[] = {"p_m1", "q_k", "p_m2", "s_m2"};
  bg_ode ode = {4, freemass_rhs, freemass_jac, NULL, names};
  double x[4] = {3, 0, -2, 1.5};
  char err[256];
  (void)state;
  assert_int_equal(bg_ode_equilibrium(&ode, 0, x, 1e-9, err, sizeof err), 0);
  assert_close(x[0], 0, 1e-9, "p1");
  assert_close(x[1], FF / FK, 1e-9, "q1 = F/k");
  assert_close(x[2], 0, 1e-9, "p2");
  assert_close(x[3], 1.5, 1e-12, "free coordinate kept (minimum-norm steps)");
  /* without a Jacobian */
  ode.jac = NULL;
  x[0] = 3, x[1] = 0, x[2] = -2, x[3] = 1.5;
  assert_int_equal(bg_ode_equilibrium(&ode, 0, x, 1e-9, err, sizeof err), 0);
  assert_close(x[1], FF / FK, 1e-8, "q1 = F/k (differences)");
  assert_close(x[3], 1.5, 1e-8, "free coordinate (differences)");
}

static void test_equilibrium_none(void **state) {
  static const char *const names[] = {"p_m1", "q_k", "p_m2", "s_m2"};
  double push = 3.0;  /* a constant force on the free mass: no equilibrium */
  bg_ode ode = {4, freemass_rhs, freemass_jac, &push, names};
  double x[4] = {1, 2, 0, 0}, x0[4];
  char err[512];
  (void)state;
  memcpy(x0, x, sizeof x);
  assert_int_equal(bg_ode_equilibrium(&ode, 0, x, 1e-9, err, sizeof err), BG_ESOLVER);
  assert_non_null(strstr(err, "no equilibrium found"));
  assert_non_null(strstr(err, "largest residual"));
  assert_non_null(strstr(err, "p_m2 (3)"));
  assert_memory_equal(x, x0, sizeof x);  /* the guess is left as it was */
}

static void test_equilibrium_oom(void **state) {
  bg_ode ode = {4, freemass_rhs, freemass_jac, NULL, NULL};
  char err[256];
  int rc = -1;
  (void)state;
  for (long n = 1; n < 1000; n++) {
    double x[4] = {3, 0, -2, 1.5};
    bg_mem_fail_after(n);
    rc = bg_ode_equilibrium(&ode, 0, x, 1e-9, err, sizeof err);
    bg_mem_fail_after(0);
    if (rc == 0) break;
    assert_int_equal(rc, BG_ENOMEM);
  }
  assert_int_equal(rc, 0);
}

/* ---- eigenvalues and linear solves --------------------------------------------------- */

/* || A v - lambda v || for column j (real) or the pair (j, j+1). */
static double eig_residual(int n, const double *A, const double *vr, const double *re,
                           const double *im, int j) {
  double r = 0, nv = 0;
  for (int i = 0; i < n; i++) {
    double avr = 0, avi = 0, vi_i = im[j] != 0 ? vr[i + (j + 1) * n] : 0;
    for (int k = 0; k < n; k++) {
      avr += A[i + k * n] * vr[k + j * n];
      if (im[j] != 0) avi += A[i + k * n] * vr[k + (j + 1) * n];
    }
    /* (re + i im)(vr + i vi) */
    avr -= re[j] * vr[i + j * n] - im[j] * vi_i;
    avi -= re[j] * vi_i + im[j] * vr[i + j * n];
    r += avr * avr + avi * avi;
    nv += vr[i + j * n] * vr[i + j * n] + vi_i * vi_i;
  }
  return sqrt(r / nv);
}

static void test_eigen_companion(void **state) {
  /* (s + 1)(s + 2)(s^2 + 2 s + 5) = s^4 + 5 s^3 + 13 s^2 + 19 s + 10 */
  const double c[4] = {10, 19, 13, 5};
  double A[16] = {0}, re[4], im[4], vr[16];
  char err[256];
  (void)state;
  for (int i = 0; i < 3; i++) A[i + (i + 1) * 4] = 1;
  for (int j = 0; j < 4; j++) A[3 + j * 4] = -c[j];
  assert_int_equal(bg_eigen(4, A, re, im, vr, err, sizeof err), 0);
  assert_close(re[0], -1, 1e-10, "re0");
  assert_close(im[0], 0, 1e-10, "im0");
  assert_close(re[1], -2, 1e-10, "re1");
  assert_close(re[2], -1, 1e-10, "re2");
  assert_close(im[2], 2, 1e-10, "im2 > 0 first");
  assert_close(re[3], -1, 1e-10, "re3");
  assert_close(im[3], -2, 1e-10, "im3");
  for (int j = 0; j < 3; j++) assert_true(eig_residual(4, A, vr, re, im, j) < 1e-10);
  /* without eigenvectors: the same values */
  {
    double re2[4], im2[4];
    assert_int_equal(bg_eigen(4, A, re2, im2, NULL, err, sizeof err), 0);
    assert_memory_equal(re, re2, sizeof re);
    assert_memory_equal(im, im2, sizeof im);
  }
}

static void test_eigen_quarter_car(void **state) {
  const double ms = 250, mu = 35, ks = 16000, bs = 1000, kt = 160000;
  /* x = (q_t, p_u, q_s, p_s) */
  double A[16] = {0}, re[4], im[4], vr[16], f, z;
  char err[256];
  (void)state;
#define AA(i, j) A[(i) + (j) * 4]
  AA(0, 1) = -1 / mu;
  AA(1, 0) = kt;
  AA(1, 2) = -ks;
  AA(1, 1) = -bs / mu;
  AA(1, 3) = bs / ms;
  AA(2, 1) = 1 / mu;
  AA(2, 3) = -1 / ms;
  AA(3, 2) = ks;
  AA(3, 1) = bs / mu;
  AA(3, 3) = -bs / ms;
#undef AA
  assert_int_equal(bg_eigen(4, A, re, im, vr, err, sizeof err), 0);
  assert_close(re[0], -1.6771, 1e-4, "body re");
  assert_close(im[0], 7.5146, 1e-4, "body im");
  assert_close(im[1], -7.5146, 1e-4, "body im conj");
  assert_close(re[2], -14.6086, 1e-4, "wheel hop re");
  assert_close(im[2], 68.7159, 1e-4, "wheel hop im");
  bg_mode_info(re[0], im[0], &f, &z);
  assert_close(f, 1.2254, 1e-4, "body Hz");
  assert_close(z, 0.2178, 1e-4, "body zeta");
  bg_mode_info(re[2], im[2], &f, &z);
  assert_close(f, 11.1809, 1e-4, "wheel hop Hz");
  assert_close(z, 0.2079, 1e-4, "wheel hop zeta");
  assert_true(eig_residual(4, A, vr, re, im, 0) < 1e-8);
  assert_true(eig_residual(4, A, vr, re, im, 2) < 1e-8);
}

static void test_eigen_sorting_real(void **state) {
  /* upper triangular: eigenvalues on the diagonal */
  double A[9] = {3, 0, 0, 1, -0.5, 0, 2, 4, -2}, re[3], im[3], vr[9];
  char err[256];
  (void)state;
  assert_int_equal(bg_eigen(3, A, re, im, vr, err, sizeof err), 0);
  assert_close(re[0], -0.5, 1e-12, "smallest");
  assert_close(re[1], -2, 1e-12, "middle");
  assert_close(re[2], 3, 1e-12, "largest");
  for (int j = 0; j < 3; j++) {
    assert_true(im[j] == 0);
    assert_true(eig_residual(3, A, vr, re, im, j) < 1e-12);
  }
  A[4] = NAN;
  assert_int_equal(bg_eigen(3, A, re, im, NULL, err, sizeof err), BG_EARG);
  assert_non_null(strstr(err, "(1, 1)"));
  assert_int_equal(bg_eigen(0, NULL, NULL, NULL, NULL, err, sizeof err), 0);
}

static void test_mode_info(void **state) {
  double f, z;
  (void)state;
  bg_mode_info(-1, 1, &f, &z);
  assert_close(f, sqrt(2.0) / (2 * PI), 1e-15, "f");
  assert_close(z, 1 / sqrt(2.0), 1e-15, "zeta");
  bg_mode_info(0, 2 * PI, &f, &z);
  assert_close(f, 1, 1e-15, "undamped f");
  assert_close(z, 0, 0, "undamped zeta");
  bg_mode_info(-3, 0, &f, &z);
  assert_true(f == 0 && z == 1);
  bg_mode_info(2, 0, &f, &z);
  assert_true(f == 0 && z == -1);
  bg_mode_info(0, 0, &f, &z);
  assert_true(f == 0 && z == 0);
  bg_mode_info(1, -1, NULL, &z);
  assert_close(z, -1 / sqrt(2.0), 1e-15, "unstable zeta");
}

static void test_linsolve(void **state) {
  double A[9] = {2, 1, 0, 1, 3, 1, 0, 1, 4}, b[3] = {1, 2, 3}, x[3] = {1, 2, 3};
  double S[4] = {1, 1, 1, 1}, bs[2] = {2, 2};
  int rank = -1;
  char err[256];
  (void)state;
  assert_int_equal(bg_linsolve(3, A, x, &rank, err, sizeof err), 0);
  assert_int_equal(rank, 3);
  for (int i = 0; i < 3; i++) {
    double r = -b[i];
    for (int j = 0; j < 3; j++) r += A[i + 3 * j] * x[j];
    assert_close(r, 0, 1e-14, "residual");
  }
  /* singular, consistent: the minimum-norm solution of x + y = 2 is (1, 1) */
  assert_int_equal(bg_linsolve(2, S, bs, &rank, err, sizeof err), 0);
  assert_int_equal(rank, 1);
  assert_close(bs[0], 1, 1e-14, "min-norm x");
  assert_close(bs[1], 1, 1e-14, "min-norm y");
  /* singular, inconsistent: least squares x + y = 1.5 (mean of 1 and 2) */
  bs[0] = 1, bs[1] = 2;
  assert_int_equal(bg_linsolve(2, S, bs, NULL, err, sizeof err), 0);
  assert_close(bs[0], 0.75, 1e-14, "least squares x");
  assert_close(bs[1], 0.75, 1e-14, "least squares y");
  /* the zero matrix: rank 0, x = 0 */
  {
    double Z[4] = {0}, bz[2] = {5, 6};
    assert_int_equal(bg_linsolve(2, Z, bz, &rank, err, sizeof err), 0);
    assert_int_equal(rank, 0);
    assert_true(bz[0] == 0 && bz[1] == 0);
  }
  assert_int_equal(bg_linsolve(-1, A, x, NULL, err, sizeof err), BG_EARG);
}

static void test_oom_lapack(void **state) {
  double A[9] = {2, 1, 0, 1, 3, 1, 0, 1, 4}, re[3], im[3], vr[9], b[3];
  char err[256];
  int rc = -1;
  (void)state;
  for (long n = 1; n < 100; n++) {
    bg_mem_fail_after(n);
    rc = bg_eigen(3, A, re, im, vr, err, sizeof err);
    bg_mem_fail_after(0);
    if (rc == 0) break;
    assert_int_equal(rc, BG_ENOMEM);
  }
  assert_int_equal(rc, 0);
  for (long n = 1; n < 100; n++) {
    b[0] = 1, b[1] = 2, b[2] = 3;
    bg_mem_fail_after(n);
    rc = bg_linsolve(3, A, b, NULL, err, sizeof err);
    bg_mem_fail_after(0);
    if (rc == 0) break;
    assert_int_equal(rc, BG_ENOMEM);
  }
  assert_int_equal(rc, 0);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_decay),
      cmocka_unit_test(test_harmonic_many_periods),
      cmocka_unit_test(test_damped_jac),
      cmocka_unit_test(test_damped_dq),
      cmocka_unit_test(test_stiff),
      cmocka_unit_test(test_robertson),
      cmocka_unit_test(test_output_times),
      cmocka_unit_test(test_reuse),
      cmocka_unit_test(test_chain_long_run),
      cmocka_unit_test(test_breaks),
      cmocka_unit_test(test_fatal_rhs),
      cmocka_unit_test(test_nan_rhs),
      cmocka_unit_test(test_bad_args),
      cmocka_unit_test(test_max_steps),
      cmocka_unit_test(test_stab_lim_det),
      cmocka_unit_test(test_oom_simulate),
      cmocka_unit_test(test_equilibrium_nonlinear),
      cmocka_unit_test(test_equilibrium_singular),
      cmocka_unit_test(test_equilibrium_none),
      cmocka_unit_test(test_equilibrium_oom),
      cmocka_unit_test(test_eigen_companion),
      cmocka_unit_test(test_eigen_quarter_car),
      cmocka_unit_test(test_eigen_sorting_real),
      cmocka_unit_test(test_mode_info),
      cmocka_unit_test(test_linsolve),
      cmocka_unit_test(test_oom_lapack),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
