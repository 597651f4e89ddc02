/*
** test_engine.c -- the modelling language's named signals and energy-form storage, the solver
** options for stiff models, and the checks on line ends, numbers and moduli, through include/bg.h.
**
** Independent answers: the closed form of a damped oscillator (its damping force a signal used
** in a subsystem that does not declare it); a Duffing oscillator written as a stored energy
** against the same oscillator written as a force law (the same equations), against an RK4
** solution of m q'' = -(k q + a q^3) written here, its energy k q^2/2 + a q^4/4 + p^2/(2m)
** evaluated here, its equilibrium under a force found by bisection here and its modes from the
** characteristic polynomial; the bump stop of a suspension against its force law; a C-field
** given by its energy against the same field given by its matrix; an RC circuit with a negative
** resistance against its growing exponential; a harmonic oscillator's closed form under every
** solver option.  Each tolerance is stated and justified where it is used.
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

#define PI 3.14159265358979323846

/* ---- helpers ------------------------------------------------------------------------------ */

static bg_model *compile_text(const char *name, const char *text) {
  bg_model *m = bg_model_new();
  assert_non_null(m);
  int rc = bg_model_load_string(m, name, text, 1);
  if (rc == BG_OK) rc = bg_model_compile(m);
  if (rc != BG_OK) fail_msg("%s: %s", name, bg_model_errmsg(m));
  return m;
}

/* The status of loading and compiling text; the message into msg. */
static int try_compile(const char *text, char *msg, size_t n) {
  bg_model *m = bg_model_new();
  assert_non_null(m);
  int rc = bg_model_load_string(m, "t.bg", text, 1);
  if (rc == BG_OK) rc = bg_model_compile(m);
  snprintf(msg, n, "%s", bg_model_errmsg(m));
  bg_model_free(&m);
  return rc;
}

static int idx(int i, const char *what) {
  if (i < 0) fail_msg("no '%s' in the model", what);
  return i;
}

static void assert_close(double got, double want, double tol, const char *what) {
  if (!(fabs(got - want) <= tol)) fail_msg("%s: got %.15g, want %.15g (tolerance %g)", what, got, want, tol);
}

/* The text bg_model_print_equations writes, in a malloc'd string. */
static char *equations_text(bg_model *m) {
  FILE *f = tmpfile();
  assert_non_null(f);
  assert_int_equal(bg_model_print_equations(m, f, BG_PRINT_TEXT), BG_OK);
  long n = ftell(f);
  rewind(f);
  char *s = calloc(1, (size_t)n + 1);
  assert_non_null(s);
  assert_int_equal(fread(s, 1, (size_t)n, f), (size_t)n);
  fclose(f);
  return s;
}

/* Outputs at every output time. */
typedef struct {
  int nx, ny, n;
  double t[512], x[512][8], y[512][8];
} trace;

static int trace_fn(double t, const double *x, const double *y, void *ud) {
  trace *r = ud;
  if (r->n >= 512) return 1;
  r->t[r->n] = t;
  for (int i = 0; i < r->nx && i < 8; i++) r->x[r->n][i] = x[i];
  for (int i = 0; i < r->ny && i < 8; i++) r->y[r->n][i] = y[i];
  r->n++;
  return 0;
}

/* ---- signals ------------------------------------------------------------------------------ */

/* A mass on a spring with a damper whose force is a signal: the damping force b v is the
** signal F (v itself a signal of the junction's flow), applied by an effort source inside a
** subsystem that uses F2 = F without declaring it (so it is found in the instantiating scope).
** m q'' + b q' + k q = 0 with q(0) = 0, q'(0) = v0: q = v0/wd exp(-zeta wn t) sin(wd t). */
static const char *damped_signal_bg =
    "param k = 100\nparam m = 2\nparam b = 3\n"
    "signal v = flow(jm)\n"
    "signal F = b*v\n"
    "subsystem damper\n  MSE d e = -F2\n  port P = d\nend\n"
    "signal F2 = F\n"
    "I mass m = m\nC spring k = k\n1 jm\n"
    "use damper D\n"
    "bond jm -> mass\nbond jm -> spring\nbond D.P -> jm\n"
    "init mass = 1\n"
    "output force = F\noutput velocity = v\n";

static void test_signal_damper(void **state) {
  (void)state;
  bg_model *m = compile_text("signal.bg", damped_signal_bg);
  int iq = idx(bg_model_state_index(m, "q_spring"), "q_spring");
  int iF = idx(bg_model_output_index(m, "force"), "force"), iv = idx(bg_model_output_index(m, "velocity"), "velocity");
  double x[2];
  assert_int_equal(bg_model_initial_state(m, x), BG_OK);
  trace r = {2, 2, 0, {0}, {{0}}, {{0}}};
  bg_sim_opts o = {1e-11, 1e-13, 0, 0};   /* the old positional form: the new options stay 0 */
  assert_int_equal(bg_model_simulate(m, &o, 0, x, 2.0, 0.01, trace_fn, &r, NULL), BG_OK);
  assert_int_equal(r.n, 201);
  const double M = 2, K = 100, B = 3, v0 = 1 / M;
  const double wn = sqrt(K / M), zeta = B / (2 * sqrt(K * M)), wd = wn * sqrt(1 - zeta * zeta);
  for (int i = 0; i < r.n; i++) {
    double t = r.t[i], e = exp(-zeta * wn * t);
    double q = v0 / wd * e * sin(wd * t);
    double v = v0 * e * (cos(wd * t) - zeta * wn / wd * sin(wd * t));
    /* rtol 1e-11 over 2 s of a 1.1 Hz oscillation: global error well below 1e-8 of the
    ** amplitude (0.07 m, 0.5 m/s) */
    assert_close(r.x[i][iq], q, 1e-9, "q_spring against the closed form");
    assert_close(r.y[i][iv], v, 1e-8, "the signal v in an output");
    assert_close(r.y[i][iF], B * v, 3e-8, "the signal F = b v in an output");
  }
  bg_model_free(&m);
}

/* A signal is resolved where it is declared; a subsystem that uses it without declaring it
** sees the instantiating scope's, and INST.NAME reaches one inside an instance. */
static void test_signal_scope(void **state) {
  (void)state;
  const char *txt =
      "param g = 9.81\nparam mass = 3\n"
      "signal weight = mass*g\n"
      "subsystem load\n"
      "  param g = 1\n"
      "  signal twice_g = 2*g\n"
      "  SE w e = weight\n"
      "  R r r = 1\n"
      "  bond w -> r\n"
      "end\n"
      "use load L\n"
      "use load L5 (g = 5)\n"
      "output w = effort(L.w)\n"
      "output g1 = L.twice_g\n"
      "output g5 = L5.twice_g\n";
  bg_model *m = compile_text("scope.bg", txt);
  double y[3];
  assert_int_equal(bg_model_noutputs(m), 3);
  assert_int_equal(bg_model_outputs(m, 0, NULL, y), BG_OK);
  /* exact: products of parameters, each evaluated once */
  assert_true(y[idx(bg_model_output_index(m, "w"), "w")] == 3 * 9.81);   /* the top's g, not L's */
  assert_true(y[idx(bg_model_output_index(m, "g1"), "g1")] == 2.0);
  assert_true(y[idx(bg_model_output_index(m, "g5"), "g5")] == 10.0);
  /* a parameter change reaches the signal without recompiling */
  assert_int_equal(bg_model_set(m, "mass", 4), BG_OK);
  assert_int_equal(bg_model_outputs(m, 0, NULL, y), BG_OK);
  assert_true(y[idx(bg_model_output_index(m, "w"), "w")] == 4 * 9.81);
  bg_model_free(&m);
}


/* ---- energy-form storage ------------------------------------------------------------------ */

#define DUFF_M 2.0
#define DUFF_K 100.0
#define DUFF_A 1e6

static const char *duffing_E =
    "param k = 100\nparam a = 1e6\nparam m = 2\n"
    "I mass m = m\nC spring E = k*q^2/2 + a*q^4/4\n1 jm\n"
    "bond jm -> mass\nbond jm -> spring\ninit mass = 1\n";
static const char *duffing_e =
    "param k = 100\nparam a = 1e6\nparam m = 2\n"
    "I mass m = m\nC spring e = k*q + a*q^3\n1 jm\n"
    "bond jm -> mass\nbond jm -> spring\ninit mass = 1\n";

static void duffing_f(const double *y, double *f) {   /* y = (q, v) */
  f[0] = y[1];
  f[1] = -(DUFF_K * y[0] + DUFF_A * y[0] * y[0] * y[0]) / DUFF_M;
}

/* Classical RK4 from (q, v) over t with n steps. */
static void duffing_rk4(double *y, double t, int n) {
  double h = t / n, k1[2], k2[2], k3[2], k4[2], z[2];
  for (int s = 0; s < n; s++) {
    duffing_f(y, k1);
    for (int i = 0; i < 2; i++) z[i] = y[i] + h / 2 * k1[i];
    duffing_f(z, k2);
    for (int i = 0; i < 2; i++) z[i] = y[i] + h / 2 * k2[i];
    duffing_f(z, k3);
    for (int i = 0; i < 2; i++) z[i] = y[i] + h * k3[i];
    duffing_f(z, k4);
    for (int i = 0; i < 2; i++) y[i] += h / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
  }
}

/* The stored energy of a Duffing spring: exact with the energy form, NaN with the force law
** (the engine cannot integrate a law symbolically); the equations are the same. */
static void test_energy_duffing(void **state) {
  (void)state;
  bg_model *mE = compile_text("duffE.bg", duffing_E), *me = compile_text("duffe.bg", duffing_e);
  int ip = idx(bg_model_state_index(mE, "p_mass"), "p_mass"), iq = idx(bg_model_state_index(mE, "q_spring"), "q_spring");
  assert_int_equal(bg_model_state_index(me, "q_spring"), iq);
  /* the same right-hand side: the derivative of the energy is the law */
  for (int s = 0; s < 50; s++) {
    double x[2], fE[2], fe[2];
    x[ip] = sin(0.7 * s) * 3;
    x[iq] = cos(1.3 * s) * 0.02;
    assert_int_equal(bg_model_rhs(mE, 0, x, fE), BG_OK);
    assert_int_equal(bg_model_rhs(me, 0, x, fe), BG_OK);
    for (int i = 0; i < 2; i++)   /* 4 roundings apart at most */
      assert_close(fE[i], fe[i], 1e-14 * (1 + fabs(fe[i])), "rhs of the energy form against the force law");
    double stored, pd, ps, q = x[iq], p = x[ip];
    assert_int_equal(bg_model_energy(mE, 0, x, &stored, &pd, &ps), BG_OK);
    double want = DUFF_K * q * q / 2 + DUFF_A * q * q * q * q / 4 + p * p / (2 * DUFF_M);
    assert_close(stored, want, 1e-14 * want, "stored energy k q^2/2 + a q^4/4 + p^2/2m");
    assert_true(pd == 0 && ps == 0);
    assert_int_equal(bg_model_energy(me, 0, x, &stored, NULL, NULL), BG_OK);
    assert_true(isnan(stored));
  }
  /* energy weights: d2E/dx^2 at 0, 1/m and k */
  double w[2];
  assert_int_equal(bg_model_energy_weights(mE, w), BG_OK);
  assert_close(w[ip], 1 / DUFF_M, 1e-15, "weight of p");
  assert_close(w[iq], DUFF_K, 1e-12, "weight of q");
  /* the lossless oscillator conserves its energy and follows RK4 of m q'' = -(k q + a q^3); the
  ** balance residual is the integration error alone: it shrinks with the tolerance (a term
  ** missing from the stored energy would leave a residual the tolerance does not touch) */
  double x[2], en[3], coarse = 0;
  for (int pass = 0; pass < 2; pass++) {
    assert_int_equal(bg_model_initial_state(mE, x), BG_OK);
    bg_sim_opts o = {pass ? 1e-11 : 1e-8, pass ? 1e-13 : 1e-10, 0, 0};
    assert_int_equal(bg_model_simulate(mE, &o, 0, x, 1.0, 0, NULL, NULL, en), BG_OK);
    if (!pass) coarse = fabs(en[2]);
  }
  double E0 = 1.0 / (2 * DUFF_M);
  /* rtol 1e-11 over 40 periods: the energy drifts by some 1e-8 of E0 */
  assert_close(en[2], 0, 2e-8 * E0, "energy balance residual of the lossless Duffing oscillator");
  if (!(fabs(en[2]) < coarse / 100)) fail_msg("residual %g at rtol 1e-11, %g at 1e-8: not integration error", en[2], coarse);
  assert_true(en[0] == 0 && en[1] == 0);
  double y[2] = {0, 1 / DUFF_M};
  duffing_rk4(y, 1.0, 200000);   /* h = 5 us against a 40 Hz oscillation: RK4 error ~1e-13 */
  /* the phase error of rtol 1e-11 over 4 periods: 1e-7 of the amplitudes 0.02 m, 0.5 m/s */
  assert_close(x[iq], y[0], 1e-7 * 0.02, "q(1 s) against RK4");
  assert_close(x[ip] / DUFF_M, y[1], 1e-7 * 0.5, "v(1 s) against RK4");
  bg_model_free(&mE);
  bg_model_free(&me);
}

/* Under a constant force F0 with a damper: the equilibrium solves k q + a q^3 = F0 and the modes
** solve m s^2 + b s + (k + 3 a q^2) = 0, for the energy form as for the force law. */
static void test_energy_equilibrium_modes(void **state) {
  (void)state;
  const double F0 = 5000, B = 20;
  double lo = 0, hi = 1;   /* bisection on the monotone k q + a q^3 - F0 */
  for (int i = 0; i < 200; i++) {
    double mid = (lo + hi) / 2;
    if (DUFF_K * mid + DUFF_A * mid * mid * mid < F0) lo = mid;
    else hi = mid;
  }
  double qs = (lo + hi) / 2, kt = DUFF_K + 3 * DUFF_A * qs * qs;
  double re = -B / (2 * DUFF_M), im = sqrt(kt / DUFF_M - re * re);
  for (int form = 0; form < 2; form++) {
    char txt[600];
    snprintf(txt, sizeof txt,
             "param k = 100\nparam a = 1e6\nparam m = 2\nparam F0 = 5000\nparam b = 20\n"
             "I mass m = m\nC spring %s\nR damper r = b\nSE push e = F0\n1 jm\n"
             "bond jm -> mass\nbond jm -> spring\nbond jm -> damper\nbond push -> jm\n",
             form ? "E = k*q^2/2 + a*q^4/4" : "e = k*q + a*q^3");
    bg_model *m = compile_text(form ? "eqE.bg" : "eqe.bg", txt);
    int iq = idx(bg_model_state_index(m, "q_spring"), "q_spring"), ip = idx(bg_model_state_index(m, "p_mass"), "p_mass");
    double x[2] = {0, 0}, er[2], ei[2];
    assert_int_equal(bg_model_equilibrium(m, 0, x), BG_OK);
    /* the solver stops at a residual of 1e-9 N; the slope there is kt = 3e4 N/m */
    assert_close(x[iq], qs, 1e-12, "equilibrium deflection");
    assert_close(x[ip], 0, 1e-12, "equilibrium momentum");
    assert_int_equal(bg_model_modes(m, 0, x, er, ei, NULL), BG_OK);
    /* eigenvalues of a 2 x 2 Jacobian: LAPACK's rounding, 1e-12 relative */
    assert_close(er[0], re, 1e-10 * fabs(im), "real part of the mode");
    assert_close(fabs(ei[0]), im, 1e-10 * im, "imaginary part of the mode");
    bg_model_free(&m);
  }
}

/* A bump stop (C^1 at contact): with m = max(q - g_b, 0), n = max(-q - g_r, 0) its force is
** e = k (m^2/(m + d) - n^2/(n + d)); the energy whose derivative that is,
** E = k (m^2/2 - d m + d^2 log(1 + m/d) + n^2/2 - d n + d^2 log(1 + n/d)), is the element's law. */
static const char *stop_bg =
    "param k_stop = 5e5\nparam d = 0.01\nparam g_b = 0.07\nparam g_r = 0.08\nparam M = 40\n"
    "C stop E = k_stop*(max(q - g_b, 0)^2/2 - d*max(q - g_b, 0) + d^2*log(1 + max(q - g_b, 0)/d)"
    " + max(-q - g_r, 0)^2/2 - d*max(-q - g_r, 0) + d^2*log(1 + max(-q - g_r, 0)/d))\n"
    "I mass m = M\n1 j\nbond j -> stop\nbond j -> mass\n"
    "init mass = 400\n"   /* 10 m/s: the mass reaches both stops */
    "output F = effort(stop)\n";

static double stop_force(double q) {
  const double k = 5e5, d = 0.01, gb = 0.07, gr = 0.08;
  double m = q - gb > 0 ? q - gb : 0, n = -q - gr > 0 ? -q - gr : 0;
  return k * (m * m / (m + d) - n * n / (n + d));
}

static void test_energy_stop(void **state) {
  (void)state;
  bg_model *m = compile_text("stop.bg", stop_bg);
  int iq = idx(bg_model_state_index(m, "q_stop"), "q_stop"), iF = idx(bg_model_output_index(m, "F"), "F");
  double x[2] = {0, 0}, y[1];
  for (int s = -300; s <= 300; s++) {
    x[iq] = s * 0.0005;   /* -0.15 .. 0.15 m: rebound stop, gap, bump stop */
    assert_int_equal(bg_model_outputs(m, 0, x, y), BG_OK);
    double want = stop_force(x[iq]);
    /* the derivative's terms round differently from the closed form: 1e-12 of the force, and
    ** a few ulps of k d in the cancellation m - d + d^2/(m + d) near contact */
    assert_close(y[iF], want, 1e-12 * fabs(want) + 1e-9, "stop force against its law");
    if (x[iq] >= -0.08 && x[iq] <= 0.07) assert_true(y[iF] == 0.0);   /* exactly no force in the gap */
  }
  /* C^1 at contact: the stiffness dF/dq (the output Jacobian) is 0 at the gap's edge and grows
  ** from there, 2 k m / d to first order */
  double C[2];
  for (int side = 0; side < 2; side++) {
    for (int e = 0; e < 3; e++) {
      double eps = pow(10, -4 - e);
      x[iq] = side ? 0.07 + eps : -0.08 - eps;
      assert_int_equal(bg_model_output_jacobian(m, 0, x, C, NULL), BG_OK);
      /* m = eps: d/dm [m^2/(m + d)] = m (m + 2d)/(m + d)^2 */
      double want = 5e5 * eps * (eps + 0.02) / ((eps + 0.01) * (eps + 0.01));
      assert_close(C[iq], want, 1e-9 * want, "stop stiffness near contact");
    }
    x[iq] = side ? 0.07 : -0.08;
    assert_int_equal(bg_model_output_jacobian(m, 0, x, C, NULL), BG_OK);
    assert_true(C[iq] == 0.0);
  }
  /* a mass bouncing between the stops: the energy balance holds exactly through every contact */
  double en[3];
  assert_int_equal(bg_model_initial_state(m, x), BG_OK);
  bg_sim_opts o = {1e-10, 1e-12, 0, 0};
  assert_int_equal(bg_model_simulate(m, &o, 0, x, 0.2, 0, NULL, NULL, en), BG_OK);
  double E0 = 400.0 * 400.0 / (2 * 40);   /* 2000 J */
  double stored;
  assert_int_equal(bg_model_energy(m, 0.2, x, &stored, NULL, NULL), BG_OK);
  assert_true(fabs(x[iq]) > 0.07);   /* in contact: the travel at 10 m/s is far beyond the gaps */
  /* rtol 1e-10 over several contacts: 1e-7 of E0 */
  assert_close(en[2], 0, 1e-7 * E0, "energy balance residual through the stops");
  assert_close(stored, E0, 1e-7 * E0, "stored energy after the contacts");
  bg_model_free(&m);
}

/* An inertia given by its energy (a stiffening momentum law, f = p/m + c p^3) on a spring. */
static void test_energy_inertia(void **state) {
  (void)state;
  bg_model *m = compile_text("inertia.bg", "param m = 2\nparam c = 0.5\nparam k = 50\n"
                                           "I w E = p^2/(2*m) + c*p^4/4\nC s k = k\n1 j\n"
                                           "bond j -> w\nbond j -> s\ninit w = 3\noutput v = flow(w)\n");
  int ip = idx(bg_model_state_index(m, "p_w"), "p_w"), iq = idx(bg_model_state_index(m, "q_s"), "q_s");
  double x[2], y[1];
  for (int s = -10; s <= 10; s++) {
    x[ip] = 0.37 * s;
    x[iq] = 0;
    assert_int_equal(bg_model_outputs(m, 0, x, y), BG_OK);
    double p = x[ip];
    assert_close(y[0], p / 2 + 0.5 * p * p * p, 1e-14 * (1 + fabs(y[0])), "flow = dE/dp");
  }
  double en[3];
  assert_int_equal(bg_model_initial_state(m, x), BG_OK);
  bg_sim_opts o = {1e-11, 1e-13, 0, 0};
  assert_int_equal(bg_model_simulate(m, &o, 0, x, 3.0, 0, NULL, NULL, en), BG_OK);
  double E0 = 9.0 / 4 + 0.5 * 81 / 4;
  /* rtol 1e-11 over 3 s of a stiffening oscillation (about 25 periods): 1e-7 of E0 */
  assert_close(en[2], 0, 1e-7 * E0, "energy balance of the nonlinear inertia");
  bg_model_free(&m);
}

/* A C-field given by its energy: the linear one equals the matrix field of the same stiffness,
** a nonlinear one has the gradient of its energy as efforts and a symmetric stiffness. */
static void test_cfield_energy(void **state) {
  (void)state;
  const char *head = "param k1 = 100\nparam k2 = 50\nparam m = 1\nI m1 m = m\nI m2 m = m\n";
  const char *tail = "1 j1\n1 j2\nbond j1 -> m1\nbond j2 -> m2\nbond j1 -> f\nbond j2 -> f\ninit m1 = 1\n"
                     "output e1 = effort(f.1)\noutput e2 = effort(f.2)\n";
  char tE[600], tK[600], tN[600];
  snprintf(tE, sizeof tE, "%sCF f E = k1*q.1^2/2 + k2*(q.2 - q.1)^2/2\n%s", head, tail);
  snprintf(tK, sizeof tK, "%sCF f K = [k1 + k2, -k2; -k2, k2]\n%s", head, tail);
  snprintf(tN, sizeof tN, "%sparam c = 1e5\nCF f E = k1*q.1^2/2 + k2*(q.2 - q.1)^2/2 + c*q.1^2*q.2^2\n%s", head, tail);
  bg_model *mE = compile_text("cfE.bg", tE), *mK = compile_text("cfK.bg", tK), *mN = compile_text("cfN.bg", tN);
  assert_int_equal(bg_model_nstates(mE), 4);
  int q1 = idx(bg_model_state_index(mE, "q_f.1"), "q_f.1"), q2 = idx(bg_model_state_index(mE, "q_f.2"), "q_f.2");
  int p1 = idx(bg_model_state_index(mE, "p_m1"), "p_m1"), p2 = idx(bg_model_state_index(mE, "p_m2"), "p_m2");
  for (int s = 0; s < 30; s++) {
    double x[4], fE[4], fK[4], y[2];
    x[p1] = sin(s);
    x[p2] = cos(2.1 * s);
    x[q1] = 0.1 * sin(0.3 * s + 1);
    x[q2] = 0.1 * cos(0.7 * s);
    assert_int_equal(bg_model_rhs(mE, 0, x, fE), BG_OK);
    assert_int_equal(bg_model_rhs(mK, 0, x, fK), BG_OK);
    for (int i = 0; i < 4; i++) assert_close(fE[i], fK[i], 1e-13 * (1 + fabs(fK[i])), "energy field against matrix field");
    /* the nonlinear field's efforts: the gradient of its energy, evaluated here */
    assert_int_equal(bg_model_outputs(mN, 0, x, y), BG_OK);
    double a = x[q1], b = x[q2];
    double g1 = 100 * a - 50 * (b - a) + 2e5 * a * b * b, g2 = 50 * (b - a) + 2e5 * a * a * b;
    assert_close(y[0], g1, 1e-12 * (1 + fabs(g1)), "effort of port 1 = dE/dq.1");
    assert_close(y[1], g2, 1e-12 * (1 + fabs(g2)), "effort of port 2 = dE/dq.2");
    /* stiffness from the Jacobian: d(p_i')/d(q_j) = -d2E/dq_i dq_j, symmetric */
    double J[16];
    assert_int_equal(bg_model_jacobian(mN, 0, x, J), BG_OK);
    assert_close(J[p1 + 4 * q2], J[p2 + 4 * q1], 1e-12 * (1 + fabs(J[p1 + 4 * q2])), "symmetric stiffness");
    assert_close(-J[p1 + 4 * q2], -50 + 4e5 * a * b, 1e-9 * (1 + fabs(4e5 * a * b)), "cross stiffness");
  }
  /* the same modes as the matrix field */
  double x[4] = {0, 0, 0, 0}, rE[4], iE[4], rK[4], iK[4];
  assert_int_equal(bg_model_modes(mE, 0, x, rE, iE, NULL), BG_OK);
  assert_int_equal(bg_model_modes(mK, 0, x, rK, iK, NULL), BG_OK);
  for (int i = 0; i < 4; i++) assert_close(fabs(iE[i]), fabs(iK[i]), 1e-12 * 20, "modes of the energy field");
  /* the nonlinear field conserves energy */
  double en[3];
  assert_int_equal(bg_model_initial_state(mN, x), BG_OK);
  bg_sim_opts o = {1e-11, 1e-13, 0, 0};
  assert_int_equal(bg_model_simulate(mN, &o, 0, x, 2.0, 0, NULL, NULL, en), BG_OK);
  assert_close(en[2], 0, 1e-9 * 0.5, "energy balance of the nonlinear field");   /* E0 = 0.5 J, rtol 1e-11 */
  bg_model_free(&mE);
  bg_model_free(&mK);
  bg_model_free(&mN);
}


/* ---- moduli, line ends, numbers ------------------------------------------------------------ */

/* A negative mass, stiffness or compliance is refused when the model is compiled and whenever a
** parameter change makes one negative (the old value is kept); zero stiffness, a free
** integrator, is legal; a negative resistance is allowed (an active element), and its circuit
** grows as its closed form says. */
static void test_negative_moduli(void **state) {
  (void)state;
  bg_model *m = compile_text("moduli.bg", "param k = 10\nparam mass = 2\nparam c = 0.5\nSE f e = 1\n"
                                          "I body m = mass\nC spring k = k\nC soft c = c\n1 j\n"
                                          "bond f -> j\nbond j -> body\nbond j -> spring\nbond j -> soft\n");
  int ik = idx(bg_model_param_index(m, "k"), "k"), im = idx(bg_model_param_index(m, "mass"), "mass");
  int ic = idx(bg_model_param_index(m, "c"), "c");
  assert_int_equal(bg_model_set_param(m, ik, -1), BG_EVALUE);
  assert_non_null(strstr(bg_model_errmsg(m), "moduli.bg:6:3: error: compliance 'spring' has a negative stiffness k = -1"));
  assert_true(bg_model_param_value(m, ik) == 10);   /* refused: the old value stays */
  assert_int_equal(bg_model_set_param(m, ik, 0), BG_OK);
  assert_int_equal(bg_model_set_param(m, im, -2), BG_EVALUE);
  assert_non_null(strstr(bg_model_errmsg(m), "moduli.bg:5:3: error: inertia 'body' has a negative mass m = -2"));
  assert_true(bg_model_param_value(m, im) == 2);
  assert_int_equal(bg_model_set_param(m, ic, -0.5), BG_EVALUE);
  assert_non_null(strstr(bg_model_errmsg(m), "compliance 'soft' has a negative compliance c = -0.5"));
  /* the refused change left the model usable: p' = 1 - k q - q/c with k = 0 */
  double x[3] = {0, 0, 0}, f[3];
  x[idx(bg_model_state_index(m, "q_soft"), "q_soft")] = 1;
  assert_int_equal(bg_model_rhs(m, 0, x, f), BG_OK);
  assert_true(f[idx(bg_model_state_index(m, "p_body"), "p_body")] == 1 - 1 / 0.5);
  bg_model_free(&m);
  /* before compiling, through bg_model_set: refused by the compile */
  m = bg_model_new();
  assert_int_equal(bg_model_load_string(m, "moduli.bg", "param k = 10\nSE f e = 1\nC spring k = k\n0 j\n"
                                                        "bond f -> j\nbond j -> spring\n", 1), BG_OK);
  assert_int_equal(bg_model_set(m, "k", -3), BG_OK);
  assert_int_equal(bg_model_compile(m), BG_EVALUE);
  assert_non_null(strstr(bg_model_errmsg(m), "moduli.bg:3:3: error: compliance 'spring' has a negative stiffness"));
  bg_model_free(&m);
  /* a negative resistance discharges "backwards": q' = -q/(R C) with R = -2, C = 0.5: e^{t} */
  m = compile_text("negr.bg", "C cap c = 0.5\nR r r = -2\n0 j\nbond j -> cap\nbond j -> r\ninit cap = 1\n");
  double q[1];
  assert_int_equal(bg_model_initial_state(m, q), BG_OK);
  bg_sim_opts o = {1e-11, 1e-13, 0, 0};
  assert_int_equal(bg_model_simulate(m, &o, 0, q, 2.0, 0, NULL, NULL, NULL), BG_OK);
  assert_close(q[0], exp(2.0), 1e-8 * exp(2.0), "q(2) of the negative-resistance circuit");   /* rtol 1e-11 */
  bg_model_free(&m);
}

/* A file written with lone CRs (old Mac), CR LF (Windows) or LF reads the same. */
static void test_line_ends(void **state) {
  (void)state;
  const char *text = "# a quarter of a quarter car\nparam k = 16 kN/m   # with a unit and a comment\nparam m = 250\n"
                     "SE g e = -m*\\\n9.81\nI body m = min(m,\n  1e9)\nC spring k = k\nR damp r = 1000\n"
                     "1 j\nbond g -> j\nbond j -> body\nbond j -> spring\n"
                     "bond j -> damp\noutput v = flow(j) km/h\n";
  char *cr = strdup(text), *crlf = malloc(2 * strlen(text) + 1);
  assert_true(cr && crlf);
  size_t n = 0;
  for (size_t i = 0; text[i]; i++) {
    if (text[i] == '\n') {
      cr[i] = '\r';
      crlf[n++] = '\r';
    }
    crlf[n++] = text[i];
  }
  crlf[n] = 0;
  bg_model *a = compile_text("lf.bg", text), *b = compile_text("cr.bg", cr), *c = compile_text("crlf.bg", crlf);
  char *ea = equations_text(a), *eb = equations_text(b), *ec = equations_text(c);
  assert_string_equal(ea, eb);
  assert_string_equal(ea, ec);
  for (bg_model *m = b; m; m = m == b ? c : NULL) {
    assert_int_equal(bg_model_nstates(m), 2);
    assert_true(bg_model_param_value(m, idx(bg_model_param_index(m, "k"), "k")) == 16000);
    assert_string_equal(bg_model_output_unit(m, 0), "km/h");
  }
  free(ea);
  free(eb);
  free(ec);
  free(cr);
  free(crlf);
  bg_model_free(&a);
  bg_model_free(&b);
  bg_model_free(&c);
  /* errors in a CR-only file are placed on the right line */
  char msg[1024];
  assert_int_equal(try_compile("param a = 1\rparam b = \rSE s e = 1\r", msg, sizeof msg), BG_ESYNTAX);
  assert_non_null(strstr(msg, "t.bg:2:11: error:"));
}

/* Numbers are decimal: digits, a point, an exponent (hexadecimal, which strtod also reads, is
** refused: test_diagnostics). */
static void test_decimal_numbers(void **state) {
  (void)state;
  bg_model *m = compile_text("num.bg", "param a = 1e3\nparam b = .5\nparam c = 5.\nparam d = 2.5E-1\nparam e = 7e+2\n"
                                       "SE s e = 1\nR r r = a\nbond s -> r\n");
  static const double want[] = {1000, 0.5, 5, 0.25, 700};
  for (int i = 0; i < 5; i++) assert_true(bg_model_param_value(m, i) == want[i]);
  bg_model_free(&m);
  static const struct { const char *text, *where, *key; } bad[] = {
      {"param a = 1e\n", "t.bg:1:11:", "malformed token '1e'"},
      {"param a = 3.0x2\n", "t.bg:1:11:", "malformed token '3.0x2'"},
  };
  char msg[1024];
  for (size_t k = 0; k < sizeof bad / sizeof bad[0]; k++) {
    int rc = try_compile(bad[k].text, msg, sizeof msg);
    if (rc != BG_ESYNTAX || strncmp(msg, bad[k].where, strlen(bad[k].where)) || !strstr(msg, bad[k].key))
      fail_msg("case %zu: status %d, \"%s\"; expected %s ... %s", k, rc, msg, bad[k].where, bad[k].key);
  }
}

/* ---- solver options -------------------------------------------------------------------------- */

static long rhs_calls;
static double counted_force(double t, void *ud) {
  (void)ud;
  rhs_calls++;
  return sin(2 * PI * t) + 0.3 * sin(17 * t);
}

/* A slow mass on a spring carrying, through a stiff and very lightly damped bushing (800 Hz,
** damping ratio 0.002), a small mass that a force drives. */
static const char *bushing_bg =
    "param M = 100\nparam K = 1e4\nparam mb = 0.5\nparam kb = 1.26e7\nparam bb = 10\ninput F = 0\n"
    "SE f e = F\nI big m = M\nC k1 k = K\nI small m = mb\nC cb k = kb\nR rb r = bb\nR rg r = 50\n"
    "1 j1\n0 j0\n1 j2\n1 jrel\n"
    "bond f -> j2\nbond j1 -> big\nbond j1 -> k1\nbond j1 -> rg\nbond j1 -> j0\nbond j0 -> jrel\n"
    "bond jrel -> cb\nbond jrel -> rb\nbond j0 -> j2\nbond j2 -> small\n";

static void test_solver_options(void **state) {
  (void)state;
  /* every option gives a harmonic oscillator's closed form q = (p0/(m w)) sin(w t) */
  bg_model *m = compile_text("sho.bg", "I mass m = 2\nC spring k = 50\n1 j\nbond j -> mass\nbond j -> spring\n"
                                       "init mass = 1\n");
  int iq = idx(bg_model_state_index(m, "q_spring"), "q_spring");
  for (int order = 0; order <= 5; order++)
    for (int stald = 0; stald <= 1; stald++) {
      double x[2];
      assert_int_equal(bg_model_initial_state(m, x), BG_OK);
      bg_sim_opts o = {1e-9, 1e-11, 0, 1000000, order, stald};
      assert_int_equal(bg_model_simulate(m, &o, 0, x, 3.0, 0.01, NULL, NULL, NULL), BG_OK);
      double w = 5;   /* sqrt(50/2) */
      /* rtol 1e-9 over 2.4 periods; the global error is about the steps taken times the local
      ** error, and a low order takes many steps: of the amplitude 0.1, 1e-3 at order 1
      ** (backward Euler), 2e-5 at orders 2-3, 1e-6 at 4-5 (measured 1e-4, 2e-6, 7e-8) */
      double tol = order == 1 ? 1e-4 : order == 2 || order == 3 ? 2e-6 : 1e-7;
      assert_close(x[iq], 1 / (2 * w) * sin(w * 3.0), tol, "harmonic oscillator under the solver options");
    }
  /* out of range: refused with the reason */
  double x[2] = {0, 0};
  bg_sim_opts bad[] = {{0, 0, 0, 0, 6, 0}, {0, 0, 0, 0, -1, 0}, {0, 0, 0, 0, 0, 2}};
  for (int k = 0; k < 3; k++) {
    assert_int_equal(bg_model_simulate(m, &bad[k], 0, x, 1.0, 0, NULL, NULL, NULL), BG_EARG);
    assert_non_null(strstr(bg_model_errmsg(m), k < 2 ? "max_order must be 1 to 5" : "stab_lim_det must be 0"));
  }
  bg_model_free(&m);
  /* the lightly damped bushing lies outside the stability region of BDF orders 4 and 5 at the
  ** steps the slow motion allows: limited to order 3 the solver needs far fewer evaluations,
  ** and all settings agree with a tight reference run */
  m = compile_text("bushing.bg", bushing_bg);
  int iF = idx(bg_model_input_index(m, "F"), "F");
  assert_int_equal(bg_model_set_input_fn(m, iF, counted_force, NULL), BG_OK);
  assert_int_equal(bg_model_set_input_breaks(m, iF, NULL, 0), BG_OK);
  int ib = idx(bg_model_state_index(m, "q_k1"), "q_k1");
  double ref[8], calls[3];
  bg_sim_opts tight = {1e-10, 1e-12, 0, 0};
  assert_int_equal(bg_model_initial_state(m, ref), BG_OK);
  assert_int_equal(bg_model_simulate(m, &tight, 0, ref, 4.0, 0, NULL, NULL, NULL), BG_OK);
  static const int orders[3] = {0, 3, 2};
  for (int k = 0; k < 3; k++) {
    double y[8];
    assert_int_equal(bg_model_initial_state(m, y), BG_OK);
    bg_sim_opts o = {1e-5, 1e-7, 0, 0, orders[k], 0};
    rhs_calls = 0;
    assert_int_equal(bg_model_simulate(m, &o, 0, y, 4.0, 0.01, NULL, NULL, NULL), BG_OK);
    calls[k] = (double)rhs_calls;
    /* rtol 1e-5 on a deflection of 1e-4 m with atol 1e-7: 1e-2 relative with margin */
    /* atol 1e-7 bounds each step's error in a deflection of 2e-5 m; the global error over 4 s of
    ** forcing is a few atol (measured 1e-11, 1.1e-7, 2.2e-7): 1e-6 */
    assert_close(y[ib], ref[ib], 1e-6, "slow deflection under max_order");
  }
  if (!(calls[1] < 0.5 * calls[0]))
    fail_msg("max_order 3 took %.0f right-hand side evaluations, order 5 %.0f: no effect", calls[1], calls[0]);
  bg_model_free(&m);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_signal_damper),
      cmocka_unit_test(test_signal_scope),
      cmocka_unit_test(test_energy_duffing),
      cmocka_unit_test(test_energy_equilibrium_modes),
      cmocka_unit_test(test_energy_stop),
      cmocka_unit_test(test_energy_inertia),
      cmocka_unit_test(test_cfield_energy),
      cmocka_unit_test(test_negative_moduli),
      cmocka_unit_test(test_line_ends),
      cmocka_unit_test(test_decimal_numbers),
      cmocka_unit_test(test_solver_options),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
