/*
** test_reference.c -- the engine against independent answers, through include/bg.h only.
**
** Each test loads a model from examples/, compiles it and compares what the engine computes
** with something the engine did not compute: the reference values of
** shared/reference/bondgraph-cases.md (cases 1-5), closed forms (RC step response, DC motor
** steady state and eigenvalues, equivalent inertia / capacitance / damper), hand-derived
** state equations and Jacobian (quarter car), and conservation of energy.  States and outputs
** are looked up by name, never by position.  Tolerances are stated next to each comparison.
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
#define PI 3.14159265358979323846

/* ---- helpers -------------------------------------------------------------------------- */

/* Load and compile an example; fails the test with the engine's message on error. */
static bg_model *load(const char *path) {
  bg_model *m = bg_model_new();
  assert_non_null(m);
  int rc = bg_model_load_file(m, path);
  if (rc == BG_OK) rc = bg_model_compile(m);
  if (rc != BG_OK) fail_msg("%s: status %d (%s): %s", path, rc, bg_status_string(rc),
                            bg_model_errmsg(m));
  return m;
}

static int state(const bg_model *m, const char *name) {
  int i = bg_model_state_index(m, name);
  if (i < 0) fail_msg("no state named '%s'", name);
  return i;
}

static int output(const bg_model *m, const char *name) {
  int i = bg_model_output_index(m, name);
  if (i < 0) fail_msg("no output named '%s'", name);
  return i;
}

static int param(const bg_model *m, const char *name) {
  int i = bg_model_param_index(m, name);
  if (i < 0) fail_msg("no parameter named '%s'", name);
  return i;
}

static double pval(const bg_model *m, const char *name) {
  return bg_model_param_value(m, param(m, name));
}

/* |got - want| <= tol, with a message naming the quantity. */
static void near(const char *what, double got, double want, double tol) {
  if (!(fabs(got - want) <= tol))
    fail_msg("%s = %.12g, expected %.12g (tolerance %.3g, error %.3g)", what, got, want, tol,
             fabs(got - want));
}

/* Relative comparison with a floor for values near zero. */
static void near_rel(const char *what, double got, double want, double rtol, double floor) {
  near(what, got, want, rtol * fmax(fabs(want), floor));
}

static bg_sim_opts opts(double rtol, double atol) {
  bg_sim_opts o;
  memset(&o, 0, sizeof o);
  o.rtol = rtol;
  o.atol = atol;
  return o;
}

/* Simulate from the model's initial state to t_end; x (n doubles) receives x(t_end). */
static void run(bg_model *m, double rtol, double atol, double t_end, double *x) {
  bg_sim_opts o = opts(rtol, atol);
  assert_int_equal(bg_model_initial_state(m, x), BG_OK);
  /* outputs every t_end/1000, as `bg simulate` does by default (the grid does not bound the step:
  ** the engine finds the inputs' breakpoints and time scales, tests/test_inputs.c) */
  int rc = bg_model_simulate(m, &o, 0.0, x, t_end, t_end / 1000, NULL, NULL, NULL);
  if (rc != BG_OK) fail_msg("simulate: %d: %s", rc, bg_model_errmsg(m));
}

/* Output recorder: keeps (t, x, y) at every output time. */
#define REC_MAX 2048
typedef struct {
  int n, ny, count;
  double t[REC_MAX];
  double *x, *y;   /* REC_MAX * n, REC_MAX * ny */
} recorder;

static recorder *rec_new(const bg_model *m) {
  recorder *r = calloc(1, sizeof *r);
  assert_non_null(r);
  r->n = bg_model_nstates(m);
  r->ny = bg_model_noutputs(m);
  r->x = calloc((size_t)REC_MAX * (size_t)(r->n > 0 ? r->n : 1), sizeof(double));
  r->y = calloc((size_t)REC_MAX * (size_t)(r->ny > 0 ? r->ny : 1), sizeof(double));
  assert_non_null(r->x);
  assert_non_null(r->y);
  return r;
}

static void rec_free(recorder *r) {
  if (!r) return;
  free(r->x);
  free(r->y);
  free(r);
}

static int rec_fn(double t, const double *x, const double *y, void *ud) {
  recorder *r = ud;
  if (r->count >= REC_MAX) return 1;
  r->t[r->count] = t;
  memcpy(r->x + (size_t)r->count * (size_t)r->n, x, (size_t)r->n * sizeof(double));
  if (r->ny > 0) memcpy(r->y + (size_t)r->count * (size_t)r->ny, y, (size_t)r->ny * sizeof(double));
  r->count++;
  return 0;
}

static recorder *run_rec(bg_model *m, double rtol, double atol, double t_end, double dt) {
  recorder *r = rec_new(m);
  double *x = calloc((size_t)(r->n > 0 ? r->n : 1), sizeof(double));
  assert_non_null(x);
  bg_sim_opts o = opts(rtol, atol);
  assert_int_equal(bg_model_initial_state(m, x), BG_OK);
  int rc = bg_model_simulate(m, &o, 0.0, x, t_end, dt, rec_fn, r, NULL);
  free(x);
  if (rc != BG_OK) fail_msg("simulate: %d: %s", rc, bg_model_errmsg(m));
  return r;
}

/* Read everything a printer wrote into a NUL-terminated heap string. */
static char *capture(int (*print)(const bg_model *, FILE *), const bg_model *m) {
  FILE *f = tmpfile();
  assert_non_null(f);
  assert_int_equal(print(m, f), BG_OK);
  long len = ftell(f);
  assert_true(len >= 0);
  rewind(f);
  char *s = malloc((size_t)len + 1);
  assert_non_null(s);
  size_t got = fread(s, 1, (size_t)len, f);
  s[got] = 0;
  fclose(f);
  return s;
}

static int print_eq_text(const bg_model *m, FILE *f) {
  return bg_model_print_equations(m, f, BG_PRINT_TEXT);
}

/* Deterministic pseudo-random numbers in [lo, hi) (xorshift), so failures reproduce. */
static uint64_t rng_state = 0x9e3779b97f4a7c15u;
static double urand(double lo, double hi) {
  rng_state ^= rng_state << 13;
  rng_state ^= rng_state >> 7;
  rng_state ^= rng_state << 17;
  return lo + (hi - lo) * (double)(rng_state >> 11) / 9007199254740992.0;
}

/* ---- case 1: RC step response vs closed form ------------------------------------------- */

static void test_rc_step(void **st) {
  (void)st;
  bg_model *m = load(EX("rc.bg"));
  assert_int_equal(bg_model_nstates(m), 1);
  (void)state(m, "q_cap");
  int iy = output(m, "y");
  double r = pval(m, "r"), c = pval(m, "c");
  near("r", r, 2.0, 0.0);
  near("c", c, 0.25, 0.0);
  /* rtol 1e-10: the closed form is matched to 1e-8 absolute on a response of size 1. */
  recorder *rec = run_rec(m, 1e-10, 1e-12, 3.0, 0.05);
  assert_true(rec->count >= 61);
  for (int k = 0; k < rec->count; k++) {
    double t = rec->t[k];
    char what[64];
    snprintf(what, sizeof what, "y(%.2f)", t);
    near(what, rec->y[(size_t)k * (size_t)rec->ny + (size_t)iy], 1.0 - exp(-t / (r * c)), 1e-8);
  }
  rec_free(rec);
  bg_model_free(&m);
  assert_null(m);
}

/* ---- case 2: parallel RLC -------------------------------------------------------------- */

static void test_rlc_parallel(void **st) {
  (void)st;
  bg_model *m = load(EX("rlc_parallel.bg"));
  assert_int_equal(bg_model_nstates(m), 2);
  int ip = state(m, "p_L1"), iq = state(m, "q_C1");
  double x[2];
  assert_int_equal(bg_model_initial_state(m, x), BG_OK);
  near("p_L1(0)", x[ip], 1.0, 0.0);
  near("q_C1(0)", x[iq], 1.0, 0.0);
  run(m, 1e-11, 1e-14, 10.0, x);
  /* Reference given to 9 decimals: accept one unit in the last place. */
  near("p_L1(10)", x[ip], 0.003215364, 1e-9);
  near("q_C1(10)", x[iq], -0.012941078, 1e-9);
  bg_model_free(&m);
}

/* ---- case 3: mass-spring-damper -------------------------------------------------------- */

static void test_msd(void **st) {
  (void)st;
  bg_model *m = load(EX("msd.bg"));
  assert_int_equal(bg_model_nstates(m), 2);
  int ip = state(m, "p_mass"), iq = state(m, "q_spring");
  double x[2];
  run(m, 1e-11, 1e-14, 10.0, x);
  near("p_mass(10)", x[ip], 0.034664857, 1e-9);
  near("q_spring(10)", x[iq], 0.236635118, 1e-9);
  /* Equilibrium from a poor guess: q_ss = F/k = 0.25, p_ss = 0. */
  x[ip] = 0.3;
  x[iq] = -1.0;
  int rc = bg_model_equilibrium(m, 0.0, x);
  if (rc != BG_OK) fail_msg("equilibrium: %s", bg_model_errmsg(m));
  near("q_ss", x[iq], 0.25, 1e-10);
  near("p_ss", x[ip], 0.0, 1e-10);
  bg_model_free(&m);
}

/* ---- case 4: quarter car --------------------------------------------------------------- */

typedef struct { int qt, pu, qs, ps; } qc_index;

static qc_index qc_states(const bg_model *m) {
  qc_index q;
  q.qt = state(m, "q_tyre");
  q.pu = state(m, "p_mu");
  q.qs = state(m, "q_spring");
  q.ps = state(m, "p_ms");
  return q;
}

static void test_quarter_car_modes(void **st) {
  (void)st;
  bg_model *m = load(EX("quarter_car.bg"));
  assert_int_equal(bg_model_nstates(m), 4);
  (void)qc_states(m);
  double x[4] = {0, 0, 0, 0}, re[4], im[4];
  assert_int_equal(bg_model_modes(m, 0.0, x, re, im, NULL), BG_OK);
  /* Sorted by |lambda|, conjugate pairs adjacent, positive imaginary part first (bg.h).
  ** Reference to 4 decimals: tolerance 1e-4. */
  const double want_re[4] = {-1.6771, -1.6771, -14.6086, -14.6086};
  const double want_im[4] = {7.5146, -7.5146, 68.7159, -68.7159};
  const double want_hz[2] = {1.2254, 11.1809}, want_zeta[2] = {0.2178, 0.2079};
  for (int i = 0; i < 4; i++) {
    char what[32];
    snprintf(what, sizeof what, "re[%d]", i);
    near(what, re[i], want_re[i], 1e-4);
    snprintf(what, sizeof what, "|im[%d]|", i);
    near(what, fabs(im[i]), fabs(want_im[i]), 1e-4);
  }
  assert_true(im[0] > 0 && im[1] < 0 && im[2] > 0 && im[3] < 0);
  for (int k = 0; k < 2; k++) {
    double mag = hypot(re[2 * k], im[2 * k]);
    near("freq_hz", mag / (2.0 * PI), want_hz[k], 1e-4);
    near("zeta", -re[2 * k] / mag, want_zeta[k], 1e-4);
  }
  bg_model_free(&m);
}

/* ---- independent solutions: classical RK4 on hand-written equations ------------------ */

typedef void (*hand_rhs)(double t, const double *x, double *dx, void *ud);

static void rk4(hand_rhs f, void *ud, int n, double *x, double t_end, int steps) {
  double k1[64], k2[64], k3[64], k4[64], y[64], h = t_end / steps;
  for (int s = 0; s < steps; s++) {
    double t = s * h;
    f(t, x, k1, ud);
    for (int i = 0; i < n; i++) y[i] = x[i] + 0.5 * h * k1[i];
    f(t + 0.5 * h, y, k2, ud);
    for (int i = 0; i < n; i++) y[i] = x[i] + 0.5 * h * k2[i];
    f(t + 0.5 * h, y, k3, ud);
    for (int i = 0; i < n; i++) y[i] = x[i] + h * k3[i];
    f(t + h, y, k4, ud);
    for (int i = 0; i < n; i++) x[i] += h / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
  }
}

static void qc_hand_rhs(const double P[5], double vr, double qt, double pu, double qs, double ps,
                        double out[4], double scale[4]);

/* Case 4 with its road bump, x = (q_t, p_u, q_s, p_s). */
static void qc_rk4_rhs(double t, const double *x, double *dx, void *ud) {
  (void)ud;
  const double P[5] = {250, 35, 16000, 1000, 160000};
  double sc[4], a = (t - 0.5) / 0.05;
  qc_hand_rhs(P, 0.1 * exp(-a * a), x[0], x[1], x[2], x[3], dx, sc);
}

/* Case 5, N = 17, k = m = F = 1, b = 0.1, x = (p_1, q_1, p_2, q_2, ...). */
static void chain_rk4_rhs(double t, const double *x, double *dx, void *ud) {
  (void)t, (void)ud;
  enum { N = 17 };
  double v[N + 1], F[N + 2];
  v[0] = 0;
  for (int i = 1; i <= N; i++) v[i] = x[2 * (i - 1)];
  for (int i = 1; i <= N; i++) F[i] = x[2 * (i - 1) + 1] + 0.1 * (v[i] - v[i - 1]);
  F[N + 1] = 1;   /* the applied force on the last mass */
  for (int i = 1; i <= N; i++) {
    dx[2 * (i - 1)] = -F[i] + F[i + 1];
    dx[2 * (i - 1) + 1] = v[i] - v[i - 1];
  }
}

static void test_quarter_car_response(void **st) {
  (void)st;
  bg_model *m = load(EX("quarter_car.bg"));
  qc_index q = qc_states(m);
  double x[4];
  run(m, 1e-12, 1e-15, 2.0, x);
  /* The reference is an LSODA solution at rtol 1e-10; its global error is itself about 1e-8
  ** relative (a run here at rtol 1e-13 differs from it by 1.1e-8 in p_u and 1.3e-9 in q_s), so
  ** agreement is asked to 3e-8 relative: 7 to 8 significant digits. */
  near("q_t(2)", x[q.qt], 5.49428989e-5, 3e-8 * 5.49428989e-5);
  near("p_u(2)", x[q.pu], -7.58163598e-3, 3e-8 * 7.58163598e-3);
  near("q_s(2)", x[q.qs], 2.85639731e-4, 3e-8 * 2.85639731e-4);
  near("p_s(2)", x[q.ps], -1.07445450, 3e-8 * 1.07445450);
  /* A second, independent solution: classical RK4 with a fixed step on the hand-derived
  ** equations of case 4 (written in this file, not by the engine); h = 5e-5 puts its own error
  ** far below 1e-10 relative (halving h changes the 12th digit), so agreement is asked to 1e-9. */
  double r[4] = {0, 0, 0, 0};
  rk4(qc_rk4_rhs, NULL, 4, r, 2.0, 40000);
  near("q_t(2) vs RK4", x[q.qt], r[0], 1e-9 * fabs(r[0]));
  near("p_u(2) vs RK4", x[q.pu], r[1], 1e-9 * fabs(r[1]));
  near("q_s(2) vs RK4", x[q.qs], r[2], 1e-9 * fabs(r[2]));
  near("p_s(2) vs RK4", x[q.ps], r[3], 1e-9 * fabs(r[3]));
  bg_model_free(&m);
}

/* Hand-derived right-hand side of case 4 (bondgraph-cases.md). */
static void qc_hand_rhs(const double P[5], double vr, double qt, double pu, double qs, double ps,
                        double out[4], double scale[4]) {
  double ms = P[0], mu = P[1], ks = P[2], bs = P[3], kt = P[4];
  double vrel = pu / mu - ps / ms;
  out[0] = vr - pu / mu;
  out[1] = kt * qt - ks * qs - bs * vrel;
  out[2] = vrel;
  out[3] = ks * qs + bs * vrel;
  scale[0] = fabs(vr) + fabs(pu / mu);
  scale[1] = fabs(kt * qt) + fabs(ks * qs) + fabs(bs * pu / mu) + fabs(bs * ps / ms);
  scale[2] = fabs(pu / mu) + fabs(ps / ms);
  scale[3] = fabs(ks * qs) + fabs(bs * pu / mu) + fabs(bs * ps / ms);
}

static void test_quarter_car_rhs_terms(void **st) {
  (void)st;
  bg_model *m = load(EX("quarter_car.bg"));
  qc_index q = qc_states(m);
  static const char *const names[5] = {"m_s", "m_u", "k_s", "b_s", "k_t"};
  /* The parameter values after unit conversion (kN/m -> N/m etc). */
  const double ref[5] = {250, 35, 16000, 1000, 160000};
  int pi[5];
  for (int k = 0; k < 5; k++) {
    pi[k] = param(m, names[k]);
    near_rel(names[k], bg_model_param_value(m, pi[k]), ref[k], 1e-15, 1.0);
  }
  int iu = bg_model_input_index(m, "v_r");
  assert_true(iu >= 0);
  for (int trial = 0; trial < 20; trial++) {
    double P[5];
    for (int k = 0; k < 5; k++) {
      P[k] = ref[k] * urand(0.3, 3.0);
      assert_int_equal(bg_model_set_param(m, pi[k], P[k]), BG_OK);
    }
    double vr = urand(-1, 1);
    assert_int_equal(bg_model_set_input_value(m, iu, vr), BG_OK);
    double x[4], xd[4], want[4], scale[4];
    x[q.qt] = urand(-0.1, 0.1);
    x[q.pu] = urand(-50, 50);
    x[q.qs] = urand(-0.2, 0.2);
    x[q.ps] = urand(-300, 300);
    assert_int_equal(bg_model_rhs(m, urand(0, 5), x, xd), BG_OK);
    qc_hand_rhs(P, vr, x[q.qt], x[q.pu], x[q.qs], x[q.ps], want, scale);
    const int idx[4] = {q.qt, q.pu, q.qs, q.ps};
    static const char *const what[4] = {"dq_t", "dp_u", "dq_s", "dp_s"};
    /* 1e-12 relative to the sum of |terms|: rounding only, no missing or wrong term. */
    for (int k = 0; k < 4; k++) near(what[k], xd[idx[k]], want[k], 1e-12 * scale[k]);
  }
  bg_model_free(&m);
}

static void test_quarter_car_jacobian(void **st) {
  (void)st;
  bg_model *m = load(EX("quarter_car.bg"));
  qc_index q = qc_states(m);
  const double ms = 250, mu = 35, ks = 16000, bs = 1000, kt = 160000;
  /* Hand A matrix of case 4 in the order (q_t, p_u, q_s, p_s). */
  const double A[4][4] = {
      {0, -1 / mu, 0, 0},
      {kt, -bs / mu, -ks, bs / ms},
      {0, 1 / mu, 0, -1 / ms},
      {0, bs / mu, ks, -bs / ms},
  };
  const int idx[4] = {q.qt, q.pu, q.qs, q.ps};
  double x[4], J[16], B[4];
  for (int trial = 0; trial < 3; trial++) {
    for (int k = 0; k < 4; k++) x[k] = trial == 0 ? 0.0 : urand(-1, 1);
    assert_int_equal(bg_model_jacobian(m, urand(0, 2), x, J), BG_OK);
    for (int i = 0; i < 4; i++)
      for (int j = 0; j < 4; j++) {
        char what[32];
        snprintf(what, sizeof what, "J[%d][%d]", i, j);
        near(what, J[idx[i] + 4 * idx[j]], A[i][j], 1e-12 * fabs(A[i][j]));
      }
  }
  /* B = d x'/d v_r = (1, 0, 0, 0). */
  assert_int_equal(bg_model_ninputs(m), 1);
  assert_int_equal(bg_model_input_jacobian(m, 0.3, x, B), BG_OK);
  near("B[q_t]", B[q.qt], 1.0, 0.0);
  near("B[p_u]", B[q.pu], 0.0, 0.0);
  near("B[q_s]", B[q.qs], 0.0, 0.0);
  near("B[p_s]", B[q.ps], 0.0, 0.0);
  bg_model_free(&m);
}

static int compile_text(const char *name, const char *text, bg_model **out);

/* The line of s that starts with head, spaces removed (static buffer), or NULL. */
static const char *line_of(const char *s, const char *head) {
  static char buf[4096];
  for (const char *p = s; p && *p; p = strchr(p, '\n') ? strchr(p, '\n') + 1 : NULL) {
    if (strncmp(p, head, strlen(head)) != 0) continue;
    size_t n = 0;
    for (; *p && *p != '\n' && n + 1 < sizeof buf; p++)
      if (*p != ' ') buf[n++] = *p;
    buf[n] = 0;
    return buf;
  }
  return NULL;
}

/* Printed equations: a state's rate reads d(x)/dt (not dx/dt, which reads as a quotient by dt),
** and inside another equation it is the quotient it reads as, parenthesized as a factor, a
** divisor or a base.  The expected lines are case 4's hand-derived equations (qc_hand_rhs), in
** the engine's spelling; spaces are ignored, a changed term is not. */
static void test_quarter_car_printed(void **st) {
  (void)st;
  bg_model *m = load(EX("quarter_car.bg"));
  char *s = capture(print_eq_text, m);
  static const char *const want[][2] = {
      {"d(q_tyre)/dt = ", "d(q_tyre)/dt=v_r-p_mu/m_u"},
      {"d(q_spring)/dt = ", "d(q_spring)/dt=p_mu/m_u-p_ms/m_s"},
      {"d(p_ms)/dt = ", "d(p_ms)/dt=k_s*q_spring+b_s*(d(q_spring)/dt)"},
  };
  for (size_t k = 0; k < sizeof want / sizeof want[0]; k++) {
    const char *l = line_of(s, want[k][0]);
    if (!l || strcmp(l, want[k][1]) != 0) fail_msg("want '%s', got '%s' in:\n%s", want[k][1], l ? l : "(none)", s);
  }
  const char *l = line_of(s, "d(p_mu)/dt = ");
  static const char *const terms[] = {"k_t*q_tyre", "k_s*q_spring", "b_s*(d(q_spring)/dt)"};
  for (size_t k = 0; k < 3; k++)
    if (!l || !strstr(l, terms[k])) fail_msg("d(p_mu)/dt lacks '%s':\n%s", terms[k], s);
  if (strstr(s, "dq_") || strstr(s, "dp_")) fail_msg("a rate printed as dq_NAME/dt:\n%s", s);
  free(s);
  /* LaTeX: a fraction on the left and inside */
  FILE *f = tmpfile();
  assert_non_null(f);
  assert_int_equal(bg_model_print_equations(m, f, BG_PRINT_LATEX), BG_OK);
  long len = ftell(f);
  assert_true(len > 0);
  rewind(f);
  char *tex = calloc((size_t)len + 1, 1);
  assert_non_null(tex);
  assert_int_equal(fread(tex, 1, (size_t)len, f), (size_t)len);
  fclose(f);
  if (!strstr(tex, "\\frac{\\mathrm{d}p_{\\mathrm{mu}}}{\\mathrm{d}t} &= ") ||
      !strstr(tex, "b_{\\mathrm{s}} \\frac{\\mathrm{d}q_{\\mathrm{spring}}}{\\mathrm{d}t}") || strstr(tex, "\\dot"))
    fail_msg("LaTeX derivatives:\n%s", tex);
  free(tex);
  bg_model_free(&m);

  /* a nonlinear damper on the spring's rate: its cube is (d(q)/dt)^3, not dq/dt^3 */
  static const char *const cubic =
      "param c3 = 0.5\nSE F e = 1\nI mass m = 2\nC spr k = 3\nR damp e = c3*f^3\n1 jm\n0 js\n1 jrel\n"
      "bond F -> jm\nbond jm -> mass\nbond jm -> js\nbond js -> jrel\nbond jrel -> spr\nbond jrel -> damp\n";
  int rc = compile_text("cubic.bg", cubic, &m);
  if (rc != BG_OK) fail_msg("cubic.bg: %s", bg_model_errmsg(m));
  s = capture(print_eq_text, m);
  l = line_of(s, "d(p_mass)/dt = ");
  if (!l || !strstr(l, "c3*(d(q_spr)/dt)^3")) fail_msg("want c3*(d(q_spr)/dt)^3 in:\n%s", s);
  free(s);
  bg_model_free(&m);
}

/* Energy rate: stored energy is quadratic in x for a linear model, so the central difference
** E(x + h f) - E(x - h f) = 2 h grad(E).f holds to rounding; compare with p_src - p_diss. */
static void test_quarter_car_power(void **st) {
  (void)st;
  bg_model *m = load(EX("quarter_car.bg"));
  int iu = bg_model_input_index(m, "v_r");
  assert_true(iu >= 0);
  for (int trial = 0; trial < 10; trial++) {
    double x[4], f[4], xp[4], xm[4], e, pd, ps, ep, em, dum1, dum2;
    for (int k = 0; k < 4; k++) x[k] = urand(-1, 1);
    assert_int_equal(bg_model_set_input_value(m, iu, urand(-1, 1)), BG_OK);
    assert_int_equal(bg_model_rhs(m, 0.0, x, f), BG_OK);
    assert_int_equal(bg_model_energy(m, 0.0, x, &e, &pd, &ps), BG_OK);
    assert_true(e >= 0 && pd >= 0);
    double h = 1e-6;
    for (int k = 0; k < 4; k++) {
      xp[k] = x[k] + h * f[k];
      xm[k] = x[k] - h * f[k];
    }
    assert_int_equal(bg_model_energy(m, 0.0, xp, &ep, &dum1, &dum2), BG_OK);
    assert_int_equal(bg_model_energy(m, 0.0, xm, &em, &dum1, &dum2), BG_OK);
    double rate = (ep - em) / (2 * h);
    /* Rounding in (ep - em) is about 1e-16 * e / h; allow 1e-7 of the largest power. */
    near("dE/dt", rate, ps - pd, 1e-7 * fmax(fabs(ps) + pd, e));
  }
  bg_model_free(&m);
}

/* ---- case 5: the 17-mass chain --------------------------------------------------------- */

static void test_chain17(void **st) {
  (void)st;
  bg_model *m = load(EX("chain17.bg"));
  assert_int_equal(bg_model_nstates(m), 34);
  double x[34];
  run(m, 1e-10, 1e-12, 20.0, x);
  /* Reference to 6 decimals: one unit in the last place. */
  near("p_mass1(20)", x[state(m, "p_mass1")], 0.264594, 1e-6);
  near("q_spring1(20)", x[state(m, "q_spring1")], 1.929639, 1e-6);
  near("p_mass2(20)", x[state(m, "p_mass2")], 0.480850, 1e-6);
  near("q_spring2(20)", x[state(m, "q_spring2")], 1.710837, 1e-6);
  /* Independent fixed-step RK4 on the hand-written chain equations of case 5 (h = 1e-3; its
  ** error is below 1e-11 there): 1e-8 absolute. */
  double r[34] = {0};
  rk4(chain_rk4_rhs, NULL, 34, r, 20.0, 20000);
  const char *names[4] = {"p_mass1", "q_spring1", "p_mass2", "q_spring2"};
  for (int k = 0; k < 4; k++) near(names[k], x[state(m, names[k])], r[k], 1e-8);
  /* Static check: at equilibrium every spring carries F, so q_i = F/k = 1 and p_i = 0. */
  assert_int_equal(bg_model_equilibrium(m, 0.0, x), BG_OK);
  for (int i = 1; i <= 17; i++) {
    char name[32];
    snprintf(name, sizeof name, "q_spring%d", i);
    near(name, x[state(m, name)], 1.0, 1e-9);
    snprintf(name, sizeof name, "p_mass%d", i);
    near(name, x[state(m, name)], 0.0, 1e-9);
  }
  bg_model_free(&m);
}

/* ---- gyrator: the DC motor ------------------------------------------------------------- */

static void test_dc_motor(void **st) {
  (void)st;
  bg_model *m = load(EX("dc_motor.bg"));
  assert_int_equal(bg_model_nstates(m), 2);
  int il = state(m, "p_arm_l"), ir = state(m, "p_rotor");
  double V = pval(m, "V"), R = pval(m, "R_a"), L = pval(m, "L_a"), K = pval(m, "K"),
         J = pval(m, "J"), b = pval(m, "b");
  near_rel("K", K, 0.01, 1e-15, 1);
  near_rel("J", J, 0.01, 1e-15, 1);
  double w_ss = K * V / (R * b + K * K), i_ss = b * w_ss / K;
  /* Steady state by integration (20 slow time constants) and by the equilibrium solver. */
  double x[2];
  run(m, 1e-10, 1e-14, 12.0, x);
  near_rel("speed(12)", x[ir] / J, w_ss, 1e-8, 1e-3);
  near_rel("current(12)", x[il] / L, i_ss, 1e-8, 1e-3);
  double y[8];
  assert_true(bg_model_noutputs(m) <= 8);
  assert_int_equal(bg_model_outputs(m, 12.0, x, y), BG_OK);
  near_rel("output speed", y[output(m, "speed")], w_ss, 1e-8, 1e-3);
  x[0] = x[1] = 0;
  assert_int_equal(bg_model_equilibrium(m, 0.0, x), BG_OK);
  near_rel("w_ss", x[ir] / J, w_ss, 1e-10, 1e-3);
  /* Eigenvalues of [-R/L, -K/J; K/L, -b/J] (both real here):
  ** s^2 + (R/L + b/J) s + (R b + K^2)/(L J) = 0. */
  double tr = -(R / L + b / J), det = (R * b + K * K) / (L * J);
  double disc = tr * tr / 4 - det;
  assert_true(disc > 0);
  double l1 = tr / 2 + sqrt(disc), l2 = tr / 2 - sqrt(disc);   /* |l1| < |l2| */
  double re[2], im[2];
  assert_int_equal(bg_model_modes(m, 0.0, x, re, im, NULL), BG_OK);
  near_rel("lambda_mech", re[0], l1, 1e-10, 1);
  near_rel("lambda_elec", re[1], l2, 1e-10, 1);
  near("im", fabs(im[0]) + fabs(im[1]), 0.0, 0.0);
  bg_model_free(&m);
}

/* ---- algebraic loop: two dampers in series vs one equivalent damper ------------------- */

static void test_dampers_series(void **st) {
  (void)st;
  bg_model *a = load(EX("dampers_series.bg"));
  bg_model *e = load(EX("dampers_equiv.bg"));
  assert_int_equal(bg_model_nstates(a), 2);
  assert_int_equal(bg_model_nstates(e), 2);
  int ap = state(a, "p_mass"), aq = state(a, "q_spring");
  int ep = state(e, "p_mass"), eq = state(e, "q_spring");
  /* The loop is linear, so its elimination must give exactly the equivalent Jacobian. */
  double x[2] = {0.3, -0.1}, xe[2], Ja[4], Je[4];
  xe[ep] = x[ap];
  xe[eq] = x[aq];
  assert_int_equal(bg_model_jacobian(a, 0, x, Ja), BG_OK);
  assert_int_equal(bg_model_jacobian(e, 0, xe, Je), BG_OK);
  const int ia[2] = {ap, aq}, ie[2] = {ep, eq};
  for (int i = 0; i < 2; i++)
    for (int j = 0; j < 2; j++)
      near("J", Ja[ia[i] + 2 * ia[j]], Je[ie[i] + 2 * ie[j]], 1e-12 * fabs(Je[ie[i] + 2 * ie[j]]));
  /* Trajectories at rtol 1e-10 agree to 1e-8 (both are solved with the same tolerances). */
  recorder *ra = run_rec(a, 1e-10, 1e-13, 5.0, 0.05);
  recorder *re = run_rec(e, 1e-10, 1e-13, 5.0, 0.05);
  assert_int_equal(ra->count, re->count);
  int ya = output(a, "damper_force"), ye = output(e, "damper_force");
  for (int k = 0; k < ra->count; k++) {
    near("t", ra->t[k], re->t[k], 1e-12);
    near("p_mass", ra->x[(size_t)k * 2 + (size_t)ap], re->x[(size_t)k * 2 + (size_t)ep], 1e-8);
    near("q_spring", ra->x[(size_t)k * 2 + (size_t)aq], re->x[(size_t)k * 2 + (size_t)eq], 1e-8);
    near("damper_force", ra->y[(size_t)k * (size_t)ra->ny + (size_t)ya],
         re->y[(size_t)k * (size_t)re->ny + (size_t)ye], 1e-8);
  }
  rec_free(ra);
  rec_free(re);
  bg_model_free(&a);
  bg_model_free(&e);
}

/* ---- derivative causality -------------------------------------------------------------- */

/* Compile model text given as a string; returns the status, the model in *out. */
static int compile_text(const char *name, const char *text, bg_model **out) {
  bg_model *m = bg_model_new();
  assert_non_null(m);
  int rc = bg_model_load_string(m, name, text, 1);
  if (rc == BG_OK) rc = bg_model_compile(m);
  *out = m;
  return rc;
}

/* The causality report names the element and says it was reduced. */
static void check_reduced_report(const bg_model *m, const char *elem) {
  char *s = capture(bg_model_print_causality, m);
  char want[128];
  snprintf(want, sizeof want, "'%s' is in derivative causality", elem);
  if (!strstr(s, want) || !strstr(s, "reduced")) fail_msg("causality report lacks the reduction of '%s':\n%s", elem, s);
  free(s);
}

/* A nonlinear law in derivative causality is refused: BG_EDERIV, "NAME:line:col: error:" naming
** the element, and the causality report still lists it. */
static void check_refused(const char *name, const char *text, const char *elem) {
  bg_model *m;
  int rc = compile_text(name, text, &m);
  const char *msg = bg_model_errmsg(m);
  if (rc != BG_EDERIV) fail_msg("%s: expected BG_EDERIV, got %d: %s", name, rc, msg);
  if (strncmp(msg, name, strlen(name)) != 0 || !strstr(msg, ": error: ")) fail_msg("message lacks 'file:line:col: error: ': %s", msg);
  if (!strstr(msg, elem)) fail_msg("message does not name '%s': %s", elem, msg);
  char *s = capture(bg_model_print_causality, m);
  if (!strstr(s, elem)) fail_msg("causality report does not name '%s':\n%s", elem, s);
  free(s);
  bg_model_free(&m);
}

/* Energy bookkeeping: d(stored)/dt = p_source - p_dissipated along the motion, checked with the
** state derivative and a central difference of the stored energy over x +- xdot (the energy is
** quadratic in the states here, so the difference is exact up to round-off in E). */
static void check_power_balance(bg_model *m, double t, const double *x, double tol) {
  int n = bg_model_nstates(m);
  assert_true(n <= 4);
  double xd[4], xp[4], xm[4], ep, em, e, pd, ps;
  assert_int_equal(bg_model_rhs(m, t, x, xd), BG_OK);
  assert_int_equal(bg_model_energy(m, t, x, &e, &pd, &ps), BG_OK);
  double h = 1;
  for (int i = 0; i < n; i++) {
    xp[i] = x[i] + h * xd[i];
    xm[i] = x[i] - h * xd[i];
  }
  double pd2, ps2;
  assert_int_equal(bg_model_energy(m, t, xp, &ep, &pd2, &ps2), BG_OK);
  assert_int_equal(bg_model_energy(m, t, xm, &em, &pd2, &ps2), BG_OK);
  near("dE/dt - (p_source - p_dissipated)", (ep - em) / (2 * h), ps - pd, tol * fmax(fmax(fabs(ep), fabs(em)), 1));
}

/* Two inertias rigidly joined by a transformer (v2 = n v1).  SCAP gives in1 integral causality
** and in2 derivative causality: in2 has no state, p2 = m2 v2 = m2 n v1, and the effort it sets
** on j2 is m2 n v1'.  By hand, with the one state p1 = m1 v1 and M = m1 + n^2 m2:
**   p1' = F - b v1 - n e2 = F - b v1 - n^2 m2 p1'/m1   =>   p1' = (m1 / M) (F - b p1/m1),
** the single inertia M at v1 (M v1' = F - b v1), so J = -b/M and E = M v1^2 / 2. */
static void test_tf_inertias(void **st) {
  (void)st;
  bg_model *m = load(EX("tf_inertias.bg"));
  assert_int_equal(bg_model_nstates(m), 1);
  int ip = state(m, "p_in1");
  assert_int_equal(bg_model_state_index(m, "p_in2"), -1);
  check_reduced_report(m, "in2");
  double m1 = pval(m, "m1"), m2 = pval(m, "m2"), n = pval(m, "n"), b = pval(m, "b"),
         F = pval(m, "F");
  double M = m1 + n * n * m2;
  /* right-hand side, Jacobian, energy at a few states, against the equivalent inertia */
  const double ps_[] = {-3.0, 0.0, 0.7, 12.5};
  for (size_t k = 0; k < sizeof ps_ / sizeof ps_[0]; k++) {
    double x[1] = {0}, xd[1], J[1], e, pd, ps;
    x[ip] = ps_[k];
    double v1 = x[ip] / m1;
    assert_int_equal(bg_model_rhs(m, 0.0, x, xd), BG_OK);
    near_rel("p_in1'", xd[ip], m1 / M * (F - b * v1), 1e-12, 1);
    assert_int_equal(bg_model_jacobian(m, 0.0, x, J), BG_OK);
    near_rel("d p_in1'/d p_in1", J[0], -b / M, 1e-12, 1);
    assert_int_equal(bg_model_energy(m, 0.0, x, &e, &pd, &ps), BG_OK);
    near_rel("stored energy", e, M * v1 * v1 / 2, 1e-12, 1);
    near_rel("p_dissipated", pd, b * v1 * v1, 1e-12, 1);
    near_rel("p_source", ps, F * v1, 1e-12, 1);
    check_power_balance(m, 0.0, x, 1e-12);
  }
  /* the trajectory against the closed form of the equivalent (integration tolerance) */
  int i1 = output(m, "v1"), i2 = output(m, "v2");
  recorder *r = run_rec(m, 1e-10, 1e-13, 5.0, 0.5);
  assert_true(r->count >= 10);
  for (int k = 0; k < r->count; k++) {
    double t = r->t[k], v1 = F / b * (1 - exp(-b * t / M));
    near("v1", r->y[(size_t)k * (size_t)r->ny + (size_t)i1], v1, 1e-8);
    near("v2", r->y[(size_t)k * (size_t)r->ny + (size_t)i2], n * v1, 1e-8);
  }
  rec_free(r);
  /* energy over a run: the work integrals balance the stored energy, in2's included */
  double x[1], en[3], e0, e1, pd, ps;
  assert_int_equal(bg_model_initial_state(m, x), BG_OK);
  assert_int_equal(bg_model_energy(m, 0.0, x, &e0, &pd, &ps), BG_OK);
  bg_sim_opts o = opts(1e-10, 1e-13);
  int rc = bg_model_simulate(m, &o, 0.0, x, 5.0, 0.01, NULL, NULL, en);
  if (rc != BG_OK) fail_msg("simulate: %s", bg_model_errmsg(m));
  assert_int_equal(bg_model_energy(m, 5.0, x, &e1, &pd, &ps), BG_OK);
  double v1 = x[ip] / m1;
  near_rel("E(5)", e1, M * v1 * v1 / 2, 1e-12, 1e-12);
  near_rel("source work - dissipated work", en[0] - en[1], e1 - e0, 1e-7, 1e-3);
  near("residual", en[2], 0.0, 1e-7 * en[0]);
  bg_model_free(&m);
  /* a nonlinear law in derivative causality stays refused */
  check_refused("tf_nonlinear.bg",
                "SE force e = 2\nI in1 m = 1\nI in2 f = p/2 + p^3\nTF gear m = 3\n1 j1\n1 j2\n"
                "bond force -> j1\nbond j1 -> in1\nbond j1 -> gear -> j2\nbond j2 -> in2\n",
                "in2");
}

/* Two capacitors on one 0-junction share the voltage v: cap1 integral, cap2 derivative (no state,
** q2 = c2 v, flow c2 v').  By hand, q1 = c1 v:  q1' = i0 - c2 v' - v/R = i0 - (c2/c1) q1' - v/R
**   =>  q1' = (c1 / (c1 + c2)) (i0 - q1 / (c1 R)),
** the single capacitor c1 + c2: J = -1 / (R (c1 + c2)), E = (c1 + c2) v^2 / 2. */
static void test_two_caps(void **st) {
  (void)st;
  bg_model *m = load(EX("two_caps.bg"));
  assert_int_equal(bg_model_nstates(m), 1);
  int iq = state(m, "q_cap1");
  assert_int_equal(bg_model_state_index(m, "q_cap2"), -1);
  check_reduced_report(m, "cap2");
  double c1 = pval(m, "c1"), c2 = pval(m, "c2"), R = pval(m, "R"), i0 = pval(m, "i0");
  const double qs[] = {-1.5, 0.0, 0.25, 4.0};
  for (size_t k = 0; k < sizeof qs / sizeof qs[0]; k++) {
    double x[1] = {0}, xd[1], J[1], e, pd, ps;
    x[iq] = qs[k];
    double v = x[iq] / c1;
    assert_int_equal(bg_model_rhs(m, 0.0, x, xd), BG_OK);
    near_rel("q_cap1'", xd[iq], c1 / (c1 + c2) * (i0 - v / R), 1e-12, 1);
    assert_int_equal(bg_model_jacobian(m, 0.0, x, J), BG_OK);
    near_rel("d q_cap1'/d q_cap1", J[0], -1 / (R * (c1 + c2)), 1e-12, 1);
    assert_int_equal(bg_model_energy(m, 0.0, x, &e, &pd, &ps), BG_OK);
    near_rel("stored energy", e, (c1 + c2) * v * v / 2, 1e-12, 1);
    near_rel("p_dissipated", pd, v * v / R, 1e-12, 1);
    near_rel("p_source", ps, i0 * v, 1e-12, 1);
    check_power_balance(m, 0.0, x, 1e-12);
  }
  int iv = output(m, "voltage");
  recorder *r = run_rec(m, 1e-10, 1e-13, 5.0, 0.5);
  assert_true(r->count >= 10);
  for (int k = 0; k < r->count; k++) {
    double t = r->t[k], v = i0 * R * (1 - exp(-t / (R * (c1 + c2))));
    near("v", r->y[(size_t)k * (size_t)r->ny + (size_t)iv], v, 1e-8);
  }
  rec_free(r);
  bg_model_free(&m);

  /* A capacitor across a time-varying effort source: no state, its flow is c du/dt, the time
  ** derivative of the input's own expression (u = A sin(w t): c A w cos(w t)).  An R-L branch in
  ** parallel keeps one state, p_ind' = u - R p/L. */
  int rc = compile_text("cap_on_source.bg",
                        "param c = 2\nparam R = 0.5\nparam L = 0.1\nparam A = 3\nparam w = 2\n"
                        "input u = A*sin(w*t)\nMSE src e = u\nC cap c = c\nR res r = R\nI ind m = L\n"
                        "0 v\n1 j\nbond src -> v\nbond v -> cap\nbond v -> j\nbond j -> res\nbond j -> ind\n"
                        "output icap = flow(cap)\noutput isrc = flow(src)\n",
                        &m);
  if (rc != BG_OK) fail_msg("cap_on_source.bg: %d: %s", rc, bg_model_errmsg(m));
  assert_int_equal(bg_model_nstates(m), 1);
  check_reduced_report(m, "cap");
  double c = pval(m, "c"), Rr = pval(m, "R"), L = pval(m, "L"), A = pval(m, "A"), w = pval(m, "w");
  int ic = output(m, "icap"), is = output(m, "isrc");
  const double ts[] = {0.0, 0.3, 1.1, 2.9};
  for (size_t k = 0; k < sizeof ts / sizeof ts[0]; k++) {
    double t = ts[k], x[1] = {0.4 - 0.3 * (double)k}, xd[1], y[2], e, pd, ps;
    double u = A * sin(w * t), du = A * w * cos(w * t), i = x[0] / L;
    assert_int_equal(bg_model_rhs(m, t, x, xd), BG_OK);
    near_rel("p_ind'", xd[0], u - Rr * i, 1e-12, 1);
    assert_int_equal(bg_model_outputs(m, t, x, y), BG_OK);
    near_rel("flow(cap)", y[ic], c * du, 1e-12, 1);
    near_rel("flow(src)", y[is], c * du + i, 1e-12, 1);
    assert_int_equal(bg_model_energy(m, t, x, &e, &pd, &ps), BG_OK);
    near_rel("stored energy", e, x[0] * x[0] / (2 * L) + c * u * u / 2, 1e-12, 1);
    near_rel("p_source", ps, u * (c * du + i), 1e-12, 1);
    near_rel("p_dissipated", pd, Rr * i * i, 1e-12, 1);
  }
  bg_model_free(&m);

  /* a nonlinear law in derivative causality stays refused */
  check_refused("caps_nonlinear.bg",
                "SF source f = 2\nC cap1 c = 1\nC cap2 e = q/3 + q^3\nR leak r = 0.5\n0 v\n"
                "bond source -> v\nbond v -> cap1\nbond v -> cap2\nbond v -> leak\n",
                "cap2");
}

/* ---- energy ---------------------------------------------------------------------------- */

static void test_energy_lossless(void **st) {
  (void)st;
  bg_model *m = load(EX("lossless.bg"));
  assert_int_equal(bg_model_nstates(m), 4);
  double x[4], e0, e1, pd, ps;
  assert_int_equal(bg_model_initial_state(m, x), BG_OK);
  assert_int_equal(bg_model_energy(m, 0.0, x, &e0, &pd, &ps), BG_OK);
  /* init spring1 = 0.3, mass2 = 0.2 with m = k = 1: E = 0.3^2/2 + 0.2^2/2 = 0.065. */
  near("E(0)", e0, 0.065, 1e-15);
  near("p_dissipated", pd, 0.0, 0.0);
  near("p_source", ps, 0.0, 0.0);
  /* 100 periods of the slow mode, omega = sqrt((3 - sqrt 5)/2). */
  double w = sqrt((3 - sqrt(5.0)) / 2), t_end = 100 * 2 * PI / w;
  /* BDF is not symplectic: its energy error grows with the tolerance; 1e-13 keeps the drift over
  ** 100 periods about an order of magnitude under the 1e-8 bound */
  bg_sim_opts o = opts(1e-13, 1e-15);
  double en[3];
  int rc = bg_model_simulate(m, &o, 0.0, x, t_end, t_end / 100, NULL, NULL, en);
  if (rc != BG_OK) fail_msg("simulate: %s", bg_model_errmsg(m));
  assert_int_equal(bg_model_energy(m, t_end, x, &e1, &pd, &ps), BG_OK);
  near_rel("E(100 periods)", e1, e0, 1e-8, 0);
  near("source work", en[0], 0.0, 0.0);
  near("dissipated work", en[1], 0.0, 0.0);
  near("residual", en[2], e1 - e0, 1e-14);
  bg_model_free(&m);
}

/* Damped model with a constant force: the engine's work integrals against an independent
** answer (source work = F q(t_end) for a constant force from rest) and the power-balance
** residual.  The work integrals are quadratures carried along with the states, so their error
** is of the order of the integration tolerance: rtol 1e-10 over 10 s -> residual below 1e-7
** of the dissipated work (about 0.07 J here). */
static void test_energy_balance_damped(void **st) {
  (void)st;
  bg_model *m = load(EX("msd.bg"));
  int iq = state(m, "q_spring");
  double x[2], en[3], e0, e1, pd, ps;
  assert_int_equal(bg_model_initial_state(m, x), BG_OK);
  assert_int_equal(bg_model_energy(m, 0.0, x, &e0, &pd, &ps), BG_OK);
  bg_sim_opts o = opts(1e-10, 1e-13);
  int rc = bg_model_simulate(m, &o, 0.0, x, 10.0, 0.01, NULL, NULL, en);
  if (rc != BG_OK) fail_msg("simulate: %s", bg_model_errmsg(m));
  assert_int_equal(bg_model_energy(m, 10.0, x, &e1, &pd, &ps), BG_OK);
  double F = pval(m, "F0");
  near_rel("source work", en[0], F * x[iq], 1e-7, 1e-3);
  near_rel("dissipated work", en[1], en[0] - (e1 - e0), 1e-7, 1e-3);
  assert_true(en[1] > 0.01);
  near("residual", en[2], 0.0, 1e-7 * en[1]);
  /* The dissipation rate at the end: b v^2. */
  double b = pval(m, "b"), v = x[state(m, "p_mass")] / pval(m, "m");
  near_rel("p_dissipated", pd, b * v * v, 1e-12, 1e-12);
  near_rel("p_source", ps, F * v, 1e-12, 1e-12);
  bg_model_free(&m);
}

/* ---- parameters: changing one without recompiling -------------------------------------- */

static void test_set_param_no_recompile(void **st) {
  (void)st;
  bg_model *m = load(EX("msd.bg"));
  int iq = state(m, "q_spring"), ik = param(m, "k");
  assert_int_equal(bg_model_set_param(m, ik, 8.0), BG_OK);
  double x[2] = {0, 0};
  assert_int_equal(bg_model_equilibrium(m, 0.0, x), BG_OK);
  near("q_ss(k = 8)", x[iq], 1.0 / 8.0, 1e-10);
  assert_int_equal(bg_model_set(m, "k", 2.0), BG_OK);
  x[0] = x[1] = 0;
  assert_int_equal(bg_model_equilibrium(m, 0.0, x), BG_OK);
  near("q_ss(k = 2)", x[iq], 0.5, 1e-10);
  bg_model_free(&m);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_rc_step),
      cmocka_unit_test(test_rlc_parallel),
      cmocka_unit_test(test_msd),
      cmocka_unit_test(test_quarter_car_modes),
      cmocka_unit_test(test_quarter_car_response),
      cmocka_unit_test(test_quarter_car_rhs_terms),
      cmocka_unit_test(test_quarter_car_jacobian),
      cmocka_unit_test(test_quarter_car_printed),
      cmocka_unit_test(test_quarter_car_power),
      cmocka_unit_test(test_chain17),
      cmocka_unit_test(test_dc_motor),
      cmocka_unit_test(test_dampers_series),
      cmocka_unit_test(test_tf_inertias),
      cmocka_unit_test(test_two_caps),
      cmocka_unit_test(test_energy_lossless),
      cmocka_unit_test(test_energy_balance_damped),
      cmocka_unit_test(test_set_param_no_recompile),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
