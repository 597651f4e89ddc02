/*
** test_inputs.c -- inputs that change between output times, through include/bg.h only.
**
** The answer of bg_model_simulate must not depend on the output grid: rectangular pulses from
** 1/1000 to 1/10 of the run, into a capacitor and through a resistor into a capacitor, are
** compared with their closed forms at grids of 10 to 10 000 points; the quarter car of
** examples/quarter_car.bg over its road bump (an input with no breakpoint, only a time scale)
** and over a kerb given as a C function with its breakpoints are compared with an independent
** solution: the hand-written equations of the quarter car integrated here by classical RK4 with
** a fixed step that stops at every breakpoint.  Also: function inputs' breakpoints through the
** API, models with no states, fields' initial states and symmetry, the file named in errors and
** the ports in the causality report.  Tolerances are stated and justified next to each check.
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

#define EX(file) SOURCE_DIR "/examples/" file

static const int grids[] = {10, 100, 1000, 10000};   /* output points over the run */
#define NGRIDS (int)(sizeof grids / sizeof grids[0])

/* ---- helpers ------------------------------------------------------------------------------ */

static bg_model *compile_text(const char *name, const char *text) {
  bg_model *m = bg_model_new();
  assert_non_null(m);
  int rc = bg_model_load_string(m, name, text, 1);
  if (rc == BG_OK) rc = bg_model_compile(m);
  if (rc != BG_OK) fail_msg("%s: %s", name, bg_model_errmsg(m));
  return m;
}

static bg_model *load(const char *path) {
  bg_model *m = bg_model_new();
  assert_non_null(m);
  int rc = bg_model_load_file(m, path);
  if (rc == BG_OK) rc = bg_model_compile(m);
  if (rc != BG_OK) fail_msg("%s: %s", path, bg_model_errmsg(m));
  return m;
}

static int idx(int i, const char *what) {
  if (i < 0) fail_msg("no '%s' in the model", what);
  return i;
}

/* Everything the simulator reports: t, x and y at each output time. */
typedef struct {
  int nx, ny, n, cap;
  double *t, *x, *y;
} trace;

static int trace_fn(double t, const double *x, const double *y, void *ud) {
  trace *r = ud;
  if (r->n == r->cap) {
    r->cap = r->cap ? 2 * r->cap : 1024;
    r->t = realloc(r->t, (size_t)r->cap * sizeof *r->t);
    r->x = realloc(r->x, (size_t)r->cap * (size_t)(r->nx + 1) * sizeof *r->x);
    r->y = realloc(r->y, (size_t)r->cap * (size_t)(r->ny + 1) * sizeof *r->y);
    assert_true(r->t && r->x && r->y);
  }
  r->t[r->n] = t;
  memcpy(r->x + (size_t)r->n * (size_t)r->nx, x, (size_t)r->nx * sizeof *x);
  memcpy(r->y + (size_t)r->n * (size_t)r->ny, y, (size_t)r->ny * sizeof *y);
  r->n++;
  return 0;
}

static void trace_free(trace *r) {
  free(r->t);
  free(r->x);
  free(r->y);
  memset(r, 0, sizeof *r);
}

/* Simulate from the initial state over [0, t_end] with npts output intervals. */
static trace simulate(bg_model *m, double rtol, double atol, double t_end, int npts) {
  trace r = {bg_model_nstates(m), bg_model_noutputs(m), 0, 0, NULL, NULL, NULL};
  double x[16];
  bg_sim_opts o;
  memset(&o, 0, sizeof o);
  o.rtol = rtol;
  o.atol = atol;
  assert_true(r.nx <= 16);
  assert_int_equal(bg_model_initial_state(m, x), BG_OK);
  int rc = bg_model_simulate(m, &o, 0.0, x, t_end, t_end / npts, trace_fn, &r, NULL);
  if (rc != BG_OK) fail_msg("simulate (%d points): %s", npts, bg_model_errmsg(m));
  assert_int_equal(r.n, npts + 1);
  return r;
}

/* ---- rectangular pulses ----------------------------------------------------------------------- */

#define T_RUN 1.0
#define T_PULSE 0.31415926   /* on no output grid */
static const double widths[] = {1e-3, 1e-2, 1e-1};   /* of the run */

/* Tolerance: with error control at rtol, atol the local error of each step is below
** rtol |x| + atol; over the few hundred steps of a run, and the restarts at each breakpoint,
** the global error of BDF stays within a few tens of that.  100 (rtol x_max + atol) leaves
** room for that and is still 1e-6 of the answer, while a pulse stepped over is an error of
** the whole answer. */
static double pulse_tol(double rtol, double atol, double xmax) { return 100 * (rtol * xmax + atol); }

/* A current pulse of amplitude A and width w into a capacitor: q(t) = A clamp(t - t1, 0, w). */
static void test_pulse_into_capacitor(void **st) {
  (void)st;
  const double A = 2, rtol = 1e-8, atol = 1e-12;
  for (size_t k = 0; k < sizeof widths / sizeof widths[0]; k++) {
    char text[512];
    double w = widths[k] * T_RUN;
    snprintf(text, sizeof text,
             "param A = %.17g\nparam t1 = %.17g\nparam w = %.17g\n"
             "input i = A*step(t - t1)*step(t1 + w - t)\nSF src f = i\nC cap c = 0.5\nbond src -> cap\n"
             "output v = effort(cap)\n",
             A, T_PULSE, w);
    bg_model *m = compile_text("pulse_c.bg", text);
    int iq = idx(bg_model_state_index(m, "q_cap"), "q_cap"), iv = idx(bg_model_output_index(m, "v"), "v");
    for (int g = 0; g < NGRIDS; g++) {
      trace r = simulate(m, rtol, atol, T_RUN, grids[g]);
      double tol = pulse_tol(rtol, atol, A * w);
      for (int j = 0; j < r.n; j++) {
        double t = r.t[j], q = A * fmin(fmax(t - T_PULSE, 0), w);
        double got = r.x[(size_t)j * (size_t)r.nx + (size_t)iq];
        if (!(fabs(got - q) <= tol))
          fail_msg("pulse %g of the run, %d points: q(%g) = %.12g, want %.12g (tol %g)", widths[k], grids[g], t, got, q, tol);
        double v = r.y[(size_t)j * (size_t)r.ny + (size_t)iv];
        if (!(fabs(v - got / 0.5) <= 1e-15 * fabs(v) + 1e-300)) fail_msg("v = q/c: %.17g vs %.17g", v, got / 0.5);
      }
      trace_free(&r);
    }
    bg_model_free(&m);
  }
}

/* A voltage pulse V through R into C: q = C V (1 - exp(-(t - t1)/RC)) during the pulse, then
** q(t1 + w) exp(-(t - t1 - w)/RC). */
static double rc_pulse(double t, double V, double R, double C, double w) {
  double tau = R * C;
  if (t <= T_PULSE) return 0;
  if (t <= T_PULSE + w) return C * V * -expm1(-(t - T_PULSE) / tau);
  return C * V * -expm1(-w / tau) * exp(-(t - T_PULSE - w) / tau);
}

static void test_pulse_through_resistor(void **st) {
  (void)st;
  const double V = 1, R = 2, C = 0.025, rtol = 1e-8, atol = 1e-12;   /* RC = 0.05 s */
  for (size_t k = 0; k < sizeof widths / sizeof widths[0]; k++) {
    char text[600];
    double w = widths[k] * T_RUN;
    snprintf(text, sizeof text,
             "param V = %.17g\nparam R = %.17g\nparam C = %.17g\nparam t1 = %.17g\nparam w = %.17g\n"
             "input u = V*step(t - t1)*step(t1 + w - t)\nSE src e = u\nR res r = R\nC cap c = C\n1 j\n"
             "bond src -> j\nbond j -> res\nbond j -> cap\n",
             V, R, C, T_PULSE, w);
    bg_model *m = compile_text("pulse_rc.bg", text);
    int iq = idx(bg_model_state_index(m, "q_cap"), "q_cap");
    double qmax = rc_pulse(T_PULSE + w, V, R, C, w);
    for (int g = 0; g < NGRIDS; g++) {
      trace r = simulate(m, rtol, atol, T_RUN, grids[g]);
      double tol = pulse_tol(rtol, atol, qmax);
      for (int j = 0; j < r.n; j++) {
        double t = r.t[j], q = rc_pulse(t, V, R, C, w), got = r.x[(size_t)j * (size_t)r.nx + (size_t)iq];
        if (!(fabs(got - q) <= tol))
          fail_msg("RC pulse %g of the run, %d points: q(%g) = %.12g, want %.12g (tol %g)", widths[k], grids[g], t, got, q,
                   tol);
      }
      trace_free(&r);
    }
    bg_model_free(&m);
  }
}

/* The same current pulse given as a C function with its two breakpoints: the library user's
** way to the same answer. */
typedef struct {
  double A, t1, w;
} pulse_fn_data;

static double pulse_fn(double t, void *ud) {
  const pulse_fn_data *p = ud;
  return t >= p->t1 && t <= p->t1 + p->w ? p->A : 0;
}

static void test_pulse_function_input(void **st) {
  (void)st;
  const double rtol = 1e-8, atol = 1e-12;
  bg_model *m = compile_text("pulse_fn.bg", "input i = 0\nSF src f = i\nC cap c = 0.5\nbond src -> cap\n");
  int iu = idx(bg_model_input_index(m, "i"), "i"), iq = idx(bg_model_state_index(m, "q_cap"), "q_cap");
  for (size_t k = 0; k < sizeof widths / sizeof widths[0]; k++) {
    pulse_fn_data p = {3, T_PULSE, widths[k] * T_RUN};
    double br[2] = {p.t1 + p.w, p.t1};   /* any order */
    assert_int_equal(bg_model_set_input_fn(m, iu, pulse_fn, &p), BG_OK);
    assert_int_equal(bg_model_set_input_breaks(m, iu, br, 2), BG_OK);
    for (int g = 0; g < NGRIDS; g++) {
      trace r = simulate(m, rtol, atol, T_RUN, grids[g]);
      double tol = pulse_tol(rtol, atol, p.A * p.w);
      for (int j = 0; j < r.n; j++) {
        double t = r.t[j], q = p.A * fmin(fmax(t - p.t1, 0), p.w), got = r.x[(size_t)j * (size_t)r.nx + (size_t)iq];
        if (!(fabs(got - q) <= tol))
          fail_msg("function pulse %g of the run, %d points: q(%g) = %.12g, want %.12g", widths[k], grids[g], t, got, q);
      }
      trace_free(&r);
    }
  }
  bg_model_free(&m);
}

/* ---- the quarter car against RK4 ---------------------------------------------------------------- */

/* Case 4's state equations written by hand, x = (q_t, p_u, q_s, p_s), road velocity vr. */
static void qc_rhs(double vr, const double *x, double *dx) {
  const double ms = 250, mu = 35, ks = 16000, bs = 1000, kt = 160000;
  double vrel = x[1] / mu - x[3] / ms;
  dx[0] = vr - x[1] / mu;
  dx[1] = kt * x[0] - ks * x[2] - bs * vrel;
  dx[2] = vrel;
  dx[3] = ks * x[2] + bs * vrel;
}

typedef double (*road_fn)(double t, void *ud);

/* Classical RK4 from a to b in equal steps of at most h, stopping at every breakpoint in (a, b). */
static void rk4_span(road_fn vr, void *ud, double *x, double a, double b, double h, const double *br, int nbr) {
  while (a < b) {
    double e = b;
    for (int k = 0; k < nbr; k++)
      if (br[k] > a && br[k] < e) e = br[k];
    int n = (int)ceil((e - a) / h - 1e-9);
    double s = (e - a) / n;
    for (int i = 0; i < n; i++) {
      double t = a + i * s, k1[4], k2[4], k3[4], k4[4], y[4];
      qc_rhs(vr(t, ud), x, k1);
      for (int j = 0; j < 4; j++) y[j] = x[j] + 0.5 * s * k1[j];
      qc_rhs(vr(t + 0.5 * s, ud), y, k2);
      for (int j = 0; j < 4; j++) y[j] = x[j] + 0.5 * s * k2[j];
      qc_rhs(vr(t + 0.5 * s, ud), y, k3);
      for (int j = 0; j < 4; j++) y[j] = x[j] + s * k3[j];
      /* the last stage of a segment reads the input's value just before the breakpoint */
      qc_rhs(vr(i == n - 1 && e < b ? nextafter(e, a) : t + s, ud), y, k4);
      for (int j = 0; j < 4; j++) x[j] += s / 6 * (k1[j] + 2 * k2[j] + 2 * k3[j] + k4[j]);
    }
    a = e;
  }
}

static double bump_road(double t, void *ud) {   /* examples/quarter_car.bg's v_r */
  (void)ud;
  double a = (t - 0.5) / 0.05;
  return 0.1 * exp(-a * a);
}

/* Compare a run of the engine with RK4 at every output time.  RK4 with h = 2.5e-5 s on this
** system (fastest mode 11 Hz, |lambda| h < 2e-3) has a global error far below 1e-10 of the
** states' size (halving h changes the 12th digit).  The engine's global error is not bounded by
** its tolerances: error control keeps each step's local error below rtol |x| + atol, and on
** this lightly damped oscillator (some 20 periods of wheel hop after the bump) the errors
** accumulate to a few hundred times that.  Agreement to 1000 (rtol x_max + atol) for each
** state, x_max its largest magnitude in the run, is asked: 1e-5 relative at the library's
** default tolerances (rtol 1e-8, atol 1e-10: what a user gets), 1e-7 at rtol 1e-10, atol 1e-14;
** a bump or kerb stepped over is an error of order one. */
static void qc_compare(bg_model *m, road_fn vr, void *ud, const double *br, int nbr, double rtol, double atol) {
  const int iq[4] = {idx(bg_model_state_index(m, "q_tyre"), "q_tyre"), idx(bg_model_state_index(m, "p_mu"), "p_mu"),
                     idx(bg_model_state_index(m, "q_spring"), "q_spring"), idx(bg_model_state_index(m, "p_ms"), "p_ms")};
  const double t_end = 2.0;
  for (int g = 0; g < NGRIDS; g++) {
    trace r = simulate(m, rtol, atol, t_end, grids[g]);
    double (*ref)[4] = calloc((size_t)r.n, sizeof *ref), x[4] = {0, 0, 0, 0}, big[4] = {0, 0, 0, 0};
    assert_non_null(ref);
    for (int j = 0; j < r.n; j++) {
      if (j > 0) rk4_span(vr, ud, x, r.t[j - 1], r.t[j], 2.5e-5, br, nbr);
      memcpy(ref[j], x, sizeof x);
      for (int s = 0; s < 4; s++) big[s] = fmax(big[s], fabs(x[s]));
    }
    for (int j = 0; j < r.n; j++)
      for (int s = 0; s < 4; s++) {
        double got = r.x[(size_t)j * (size_t)r.nx + (size_t)iq[s]], tol = 1000 * (rtol * big[s] + atol);
        if (!(fabs(got - ref[j][s]) <= tol))
          fail_msg("rtol %g, %d points: %s(%g) = %.12g, RK4 %.12g (tol %.3g)", rtol, grids[g], bg_model_state_name(m, iq[s]),
                   r.t[j], got, ref[j][s], tol);
      }
    free(ref);
    trace_free(&r);
  }
}

/* The bump has no breakpoint: the step bound from its time scale (0.05 s) keeps it seen. */
static void test_quarter_car_bump_every_grid(void **st) {
  (void)st;
  bg_model *m = load(EX("quarter_car.bg"));
  qc_compare(m, bump_road, NULL, NULL, 0, 1e-8, 1e-10);
  qc_compare(m, bump_road, NULL, NULL, 0, 1e-10, 1e-14);
  bg_model_free(&m);
}

/* A kerb 3 cm high climbed in 8 ms at t = 0.7137 s: a rectangular road velocity, given as a C
** function with its breakpoints. */
static double kerb_road(double t, void *ud) {
  const double *k = ud;
  return t >= k[0] && t < k[1] ? 0.03 / (k[1] - k[0]) : 0;
}

static void test_quarter_car_kerb_function(void **st) {
  (void)st;
  bg_model *m = load(EX("quarter_car.bg"));
  double kerb[2] = {0.7137, 0.7137 + 0.008};
  int iu = idx(bg_model_input_index(m, "v_r"), "v_r");
  assert_int_equal(bg_model_set_input_fn(m, iu, kerb_road, kerb), BG_OK);
  assert_int_equal(bg_model_set_input_breaks(m, iu, kerb, 2), BG_OK);
  qc_compare(m, kerb_road, kerb, kerb, 2, 1e-8, 1e-10);
  qc_compare(m, kerb_road, kerb, kerb, 2, 1e-10, 1e-14);
  bg_model_free(&m);
}

/* ---- the breakpoint API -------------------------------------------------------------------------- */

static double zero_fn(double t, void *ud) {
  (void)t, (void)ud;
  return 0;
}

static void test_input_breaks_api(void **st) {
  (void)st;
  bg_model *m = compile_text("api.bg", "input i = 0\nSF src f = i\nC cap c = 1\nbond src -> cap\n");
  double b[2] = {0.5, NAN};
  /* only a function input takes breakpoints */
  assert_int_equal(bg_model_set_input_breaks(m, 0, b, 1), BG_ESTATE);
  assert_non_null(strstr(bg_model_errmsg(m), "'i'"));
  assert_int_equal(bg_model_set_input_fn(m, 0, zero_fn, NULL), BG_OK);
  assert_int_equal(bg_model_set_input_breaks(m, 0, b, 2), BG_EVALUE);
  assert_int_equal(bg_model_set_input_breaks(m, 0, NULL, 1), BG_EARG);
  assert_int_equal(bg_model_set_input_breaks(m, 0, b, -1), BG_EARG);
  assert_int_equal(bg_model_set_input_breaks(m, 1, b, 1), BG_EARG);
  double x[1] = {0};
  assert_int_equal(bg_model_set_input_breaks(m, 0, NULL, 0), BG_OK);   /* smooth everywhere */
  assert_int_equal(bg_model_simulate(m, NULL, 0, x, 1, 0.1, NULL, NULL, NULL), BG_OK);
  assert_int_equal(bg_model_set_input_breaks(m, 0, b, 1), BG_OK);
  /* breakpoints outside the run, at its ends or repeated are harmless */
  double many[6] = {-1, 0, 0.25, 0.25, 1, 7};
  assert_int_equal(bg_model_set_input_breaks(m, 0, many, 6), BG_OK);
  assert_int_equal(bg_model_simulate(m, NULL, 0, x, 1, 0.1, NULL, NULL, NULL), BG_OK);
  assert_true(x[0] == 0);
  /* back to the model's expression: nothing to give */
  assert_int_equal(bg_model_set_input_fn(m, 0, NULL, NULL), BG_OK);
  assert_int_equal(bg_model_set_input_breaks(m, 0, b, 1), BG_ESTATE);
  bg_model_free(&m);
}

/* ---- a model with no states simulates its outputs -------------------------------------------------- */

typedef struct {
  int n;
  double t[64], y[64];
} out_log;

static int log_fn(double t, const double *x, const double *y, void *ud) {
  out_log *l = ud;
  (void)x;
  if (l->n < 64) {
    l->t[l->n] = t;
    l->y[l->n] = y[0];
  }
  l->n++;
  return 0;
}

static void test_stateless_outputs(void **st) {
  (void)st;
  bg_model *m = compile_text("stateless.bg", "param R = 4\ninput u = 2*t\nSE src e = u\nR res r = R\nbond src -> res\n"
                                             "output i = flow(res)\n");
  assert_int_equal(bg_model_nstates(m), 0);
  out_log l = {0};
  assert_int_equal(bg_model_simulate(m, NULL, 0, NULL, 1, 0.25, log_fn, &l, NULL), BG_OK);
  assert_int_equal(l.n, 5);
  for (int k = 0; k < l.n; k++) {
    assert_true(fabs(l.t[k] - 0.25 * k) <= 1e-15);
    assert_true(fabs(l.y[k] - 2 * l.t[k] / 4) <= 1e-15);   /* i = u / R, exact but for rounding */
  }
  /* no output grid: the ends */
  l.n = 0;
  assert_int_equal(bg_model_simulate(m, NULL, 0, NULL, 2, 0, log_fn, &l, NULL), BG_OK);
  assert_int_equal(l.n, 2);
  assert_true(l.t[1] == 2 && fabs(l.y[1] - 1) <= 1e-15);
  /* the work: source = dissipated = int u^2/R dt = t^3/3 over [0, 1]; the quadrature runs at the
  ** default rtol 1e-8, so 1e-7 absolute on 1/3 */
  double e[3];
  assert_int_equal(bg_model_simulate(m, NULL, 0, NULL, 1, 0.5, NULL, NULL, e), BG_OK);
  assert_true(fabs(e[0] - 1.0 / 3) <= 1e-7 && fabs(e[1] - 1.0 / 3) <= 1e-7 && fabs(e[2]) <= 1e-7);
  bg_model_free(&m);
}

/* ---- fields ------------------------------------------------------------------------------------- */

/* init F.k gives state k of a field; the energy q^T K q / 2 follows. */
static void test_field_init(void **st) {
  (void)st;
  bg_model *m = compile_text("field_init.bg",
                             "param k12 = 0.5\nCF c K = [2, k12; k12, 3]\nIF w M = [4, 1; 1, 2]\nSF f1 f = 0\nSF f2 f = 0\n"
                             "SE e1 e = 0\nSE e2 e = 0\nbond f1 -> c.1\nbond f2 -> c.2\nbond e1 -> w.1\nbond e2 -> w.2\n"
                             "init c.1 = 0.25\ninit c.2 = -1\ninit w.2 = 3\n");
  double x[4], E;
  assert_int_equal(bg_model_nstates(m), 4);
  assert_int_equal(bg_model_initial_state(m, x), BG_OK);
  assert_true(x[idx(bg_model_state_index(m, "q_c.1"), "q_c.1")] == 0.25);
  assert_true(x[idx(bg_model_state_index(m, "q_c.2"), "q_c.2")] == -1);
  assert_true(x[idx(bg_model_state_index(m, "p_w.1"), "p_w.1")] == 0);
  assert_true(x[idx(bg_model_state_index(m, "p_w.2"), "p_w.2")] == 3);
  assert_int_equal(bg_model_energy(m, 0, x, &E, NULL, NULL), BG_OK);
  /* q^T K q / 2 = (2 0.0625 - 2 0.5 0.25 + 3) / 2 = 1.4375; p^T M^-1 p / 2 with
  ** M^-1 = [2, -1; -1, 4] / 7: 4 9 / 14 = 18/7 */
  assert_true(fabs(E - (1.4375 + 18.0 / 7)) <= 1e-14);
  bg_model_free(&m);
}

/* A field symmetric only for some parameter values is checked again when they change. */
static void test_field_symmetry_by_value(void **st) {
  (void)st;
  bg_model *m = compile_text("field_sym.bg", "param a = 0.5\nparam b = 1/2\nCF c K = [2, a; b, 3]\nSF f1 f = 0\n"
                                             "SF f2 f = 0\nbond f1 -> c.1\nbond f2 -> c.2\n");
  int ia = idx(bg_model_param_index(m, "a"), "a");
  assert_int_equal(bg_model_set_param(m, ia, 0.5 * (1 + 1e-12)), BG_OK);   /* within 1e-9 of 3 */
  assert_int_equal(bg_model_set_param(m, ia, 0.6), BG_EMODEL);
  const char *msg = bg_model_errmsg(m);
  if (!strstr(msg, "field_sym.bg:3:17: error:") || !strstr(msg, "'c'") || !strstr(msg, "symmetric"))
    fail_msg("message: %s", msg);
  assert_true(bg_model_param_value(m, ia) == 0.5 * (1 + 1e-12));   /* refused: the old value stays */
  bg_model_free(&m);
}

/* An R-field may be non-symmetric: its antisymmetric part gyrates without loss.  With
** R = [r1, g; -g, r2] between two flow sources the power it dissipates is r1 f1^2 + r2 f2^2,
** and the sources deliver exactly that. */
static void test_rfield_gyrating(void **st) {
  (void)st;
  bg_model *m = compile_text("rf.bg", "param g = 5\nRF r R = [1, g; -g, 2]\nSF f1 f = 3\nSF f2 f = -2\nbond f1 -> r.1\n"
                                      "bond f2 -> r.2\nC dummy k = 1\nSF f3 f = 0\nbond f3 -> dummy\n");
  double x[1] = {0}, E, pd, ps;
  assert_int_equal(bg_model_energy(m, 0, x, &E, &pd, &ps), BG_OK);
  assert_true(fabs(pd - (1 * 9 + 2 * 4)) <= 1e-14 && fabs(ps - pd) <= 1e-14);
  bg_model_free(&m);
}

/* ---- messages and reports ------------------------------------------------------------------------ */

/* An error without a source location still names the model's file. */
static void test_errors_name_the_file(void **st) {
  (void)st;
  bg_model *m = compile_text("blowup.bg", "SE s e = 1\nI mass f = sqrt(p - 10)\nR d r = 1\n1 j\nbond s -> j\n"
                                          "bond j -> mass\nbond j -> d\n");
  double x[1] = {0};
  assert_int_equal(bg_model_simulate(m, NULL, 0, x, 1, 0.1, NULL, NULL, NULL), BG_ESOLVER);
  if (strncmp(bg_model_errmsg(m), "blowup.bg: error: ", 18) != 0) fail_msg("message: %s", bg_model_errmsg(m));
  assert_int_equal(bg_model_set(m, "nothere", 1), BG_ENAME);
  if (strncmp(bg_model_errmsg(m), "blowup.bg: error: ", 18) != 0) fail_msg("message: %s", bg_model_errmsg(m));
  bg_model_free(&m);
}

/* The causality report writes the ports of two-ports and fields, as the text does. */
static void test_report_ports(void **st) {
  (void)st;
  bg_model *m = compile_text("ports.bg", "SE w1 e = 1\nTF gear m = 2\nI load m = 1\n1 a\n1 b\n"
                                         "bond w1 -> a\nbond a -> gear.1\nbond gear.2 -> b\nbond b -> load\n");
  FILE *f = tmpfile();
  assert_non_null(f);
  assert_int_equal(bg_model_print_causality(m, f), BG_OK);
  char buf[4096];
  rewind(f);
  size_t n = fread(buf, 1, sizeof buf - 1, f);
  buf[n] = 0;
  fclose(f);
  if (!strstr(buf, "a -> gear.1") || !strstr(buf, "gear.2 -> b") || !strstr(buf, "w1 -> a ") || strstr(buf, "load.1"))
    fail_msg("report:\n%s", buf);
  bg_model_free(&m);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_pulse_into_capacitor),
      cmocka_unit_test(test_pulse_through_resistor),
      cmocka_unit_test(test_pulse_function_input),
      cmocka_unit_test(test_quarter_car_bump_every_grid),
      cmocka_unit_test(test_quarter_car_kerb_function),
      cmocka_unit_test(test_input_breaks_api),
      cmocka_unit_test(test_stateless_outputs),
      cmocka_unit_test(test_field_init),
      cmocka_unit_test(test_field_symmetry_by_value),
      cmocka_unit_test(test_rfield_gyrating),
      cmocka_unit_test(test_errors_name_the_file),
      cmocka_unit_test(test_report_ports),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
