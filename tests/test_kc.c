/*
** test_kc.c -- the K&C rig tests (app/ctba_kc.c) against answers worked out by hand.
**
** Closed forms are derived in docs/kc.md from the rig's elements (springs k_sr, twist torsion
** k_trb, primary / secondary beam bending EI_p / EI_s on L_b, bushings k_tx / k_ty, spring
** offset L_0, arm angle theta_0) and evaluated here from the parameter values only; the
** program's own output is never the reference.  Further checks: rigid bushings and beam give
** no compliance steer, metrics do not depend on the number of steps or the load range where
** the model is linear, the two brake tests mirror each other, the default vehicle lands in
** the typical K&C ranges of vehicle-data.md, and measured-data files are refused with a
** located message and no output.  Tolerances are given at each check with their reason.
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
#include <sys/stat.h>
#include <unistd.h>

#define DEG (180.0 / 3.14159265358979323846)

static ctba_ctx make_ctx(const char *const *sets) {
  ctba_ctx ctx;
  memset(&ctx, 0, sizeof ctx);
  ctx.params = ctba_params_new();
  assert_non_null(ctx.params);
  for (int i = 0; sets && sets[i]; i++) {
    int rc = ctba_params_set_string(ctx.params, sets[i]);
    if (rc) fprintf(stderr, "%s\n", ctba_params_errmsg(ctx.params));
    assert_int_equal(rc, 0);
  }
  assert_int_equal(ctba_params_validate(ctx.params), 0);
  return ctx;
}

static double P(const ctba_ctx *ctx, const char *name) {
  double v;
  assert_int_equal(ctba_params_get_by_name(ctx->params, name, &v), 0);
  return v;
}

/* A parameter of the rig composition that is not in the parameter set (theta_0). */
static double rig_param(const ctba_ctx *ctx, const char *name) {
  bg_model *m = NULL;
  char err[512];
  assert_int_equal(ctba_build(ctx, "rig.bg", &m, err, sizeof err), 0);
  int i = bg_model_param_index(m, name);
  double v = i >= 0 ? bg_model_param_value(m, i) : NAN;
  bg_model_free(&m);
  assert_true(isfinite(v));
  return v;
}

static void run_all(const ctba_ctx *ctx, int steps, double scale, ctba_kc_result *res) {
  static const ctba_kc_test all[] = {CTBA_KC_BUMP, CTBA_KC_ROLL, CTBA_KC_LATERAL,
                                     CTBA_KC_BRAKE_LEFT, CTBA_KC_BRAKE_RIGHT};
  char err[1024] = "";
  int rc = ctba_kc_run_tests(ctx, all, CTBA_KC_NTESTS, steps, scale, res, err, sizeof err);
  if (rc) fprintf(stderr, "%s\n", err);
  assert_int_equal(rc, 0);
}

static void free_all(ctba_kc_result *res) {
  for (int t = 0; t < CTBA_KC_NTESTS; t++) ctba_kc_result_free(&res[t]);
}

static void assert_rel(double got, double want, double rtol, const char *what) {
  if (!(fabs(got - want) <= rtol * fabs(want))) {
    fprintf(stderr, "%s: got %.10g, want %.10g (rel. tol. %g)\n", what, got, want, rtol);
    fail();
  }
}

static double M(const ctba_kc_result *r, const char *key) {
  double v = ctba_kc_metric(r, key);
  if (!isfinite(v)) fprintf(stderr, "metric %s missing\n", key);
  assert_true(isfinite(v));
  return v;
}

/* ---- closed forms (docs/kc.md, "Closed forms") ----------------------------------------- */

typedef struct {
  double k_sr, k_trb, EI_p, EI_s, L_b, k_tx, k_ty, L_T, L_1, L_0, w2, theta_0;
} geom;

static geom geom_of(const ctba_ctx *ctx) {
  geom g = {P(ctx, "k_sr"), P(ctx, "k_trb"), P(ctx, "EI_p"), P(ctx, "EI_s"), P(ctx, "L_b"),
            P(ctx, "k_tx"), P(ctx, "k_ty"), P(ctx, "L_T"), P(ctx, "L_1"), P(ctx, "L_0"),
            P(ctx, "w2"), rig_param(ctx, "theta_0")};
  return g;
}

/* Parallel bump: the spring in series with the camber rotation it drives through L_0. */
static double cf_wheel_rate(const geom *g) {
  double kpsi = g->k_tx + 2 * g->EI_p / g->L_b;
  return 1.0 / (1.0 / g->k_sr + g->L_0 * g->L_0 / kpsi);
}

static double cf_bump_camber_deg_per_m(const geom *g) {
  return -g->L_0 * cf_wheel_rate(g) / (g->k_tx + 2 * g->EI_p / g->L_b) * DEG;
}

/* Roll (antisymmetric): energy alpha A^2 + 2 beta A P + gamma P^2 in the swing A and camber
** rotation P, wheel-centre travel Z = A + L_0 P. */
typedef struct {
  double k_a, dP_dZ, dA_dZ, toe_per_A;
} roll_cf;

static roll_cf cf_roll(const geom *g) {
  double L = g->L_b, c = g->L_1 / g->L_T;
  double kp1 = 12 * g->EI_p / (L * L * L), kp2 = 6 * g->EI_p / (L * L);
  double kp3 = 4 * g->EI_p / L, kp4 = 2 * g->EI_p / L;
  double ks1 = 12 * g->EI_s / (L * L * L), ks2 = 6 * g->EI_s / (L * L);
  double ks34 = 6 * g->EI_s / L + g->k_ty;
  double k_xx = 2 * ks1 - 4 * ks2 * ks2 / ks34;
  double alpha = g->k_sr + 2 * g->k_trb / (g->L_T * g->L_T) + 2 * kp1 * c * c +
                 k_xx * c * c * g->theta_0 * g->theta_0;
  double beta = -2 * kp2 * c, gamma = kp3 + kp4 + g->k_tx;
  double D = alpha * g->L_0 * g->L_0 - 2 * beta * g->L_0 + gamma;
  roll_cf r;
  r.k_a = alpha - (beta - alpha * g->L_0) * (beta - alpha * g->L_0) / D;
  r.dP_dZ = -(beta - alpha * g->L_0) / D;
  r.dA_dZ = 1 - g->L_0 * r.dP_dZ;
  r.toe_per_A = -2 * ks2 * c * g->theta_0 / ks34;   /* q_tz per left swing A */
  return r;
}

/* Equal lateral forces F (+y) at both contact patches, body clamped, vertical pad forces held.
** Lever arms (ctba_rear.bg, contact-patch junction cy: v_y = ... + R_wh w_xa - L_T w_za): F puts
** R_wh F on the arm about x and -L_T F about z; it has no lever about y and meets no other
** element (F_x = 0, wheel spin free against the lock, wheel-centre vertical force unchanged).
** By mirror symmetry the response is q_tx_l = q_tx_r = P, q_tz_l = q_tz_r = S and an
** antisymmetric swing q_s_l = -q_s_r = A, which no force drives (the wheel centre is free
** vertically) but which the beam ties to P and S: the primary ports are (c A, -c A, P, P), the
** secondary ones (c theta_0 A, -c theta_0 A, S, S), c = L_1/L_T.  With the beam ends free
** fore-aft (A unresisted) both fields would move rigidly (their null spaces) and add nothing;
** held at A = 0 they would add 6 EI/L each.  The energy of the 4x4 fields, the springs, the
** torsion k_trb (q_trb = -2A/L_T) and the bushings, halved (per side), is
**   a A^2 + g P^2 + h S^2 + 2 beta A P + 2 delta A S,
**   a = k_sr + 2 k_trb/L_T^2 + 2 c^2 12EI_p/L^3 + 2 c^2 theta_0^2 12EI_s/L^3,
**   g = 6EI_p/L + k_tx, h = 6EI_s/L + k_ty, beta = -2 c 6EI_p/L^2, delta = 2 c theta_0 6EI_s/L^2,
** and the work per side is F (R_wh P - L_T S).  Stationarity: a A + beta P + delta S = 0,
** beta A + g P = R_wh F, delta A + h S = -L_T F.  Eliminating the unloaded A leaves the
** bushings in parallel with the fields' effective rotational stiffnesses (g - beta^2/a - k_tx,
** h - delta^2/a - k_ty) and a camber-toe coupling x = -beta delta/a through the swing, which
** is kept (it changes P by about 10 % with the defaults, so it cannot be neglected). */
typedef struct {
  double camber, toe;   /* P/F, S/F [rad/N] */
} lateral_cf;

static lateral_cf cf_lateral(const geom *g, double R_wh) {
  double L = g->L_b, c = g->L_1 / g->L_T, th = g->theta_0;
  double a = g->k_sr + 2 * g->k_trb / (g->L_T * g->L_T) + 2 * c * c * 12 * g->EI_p / (L * L * L) +
             2 * c * c * th * th * 12 * g->EI_s / (L * L * L);
  double gP = 6 * g->EI_p / L + g->k_tx, hS = 6 * g->EI_s / L + g->k_ty;
  double beta = -2 * c * 6 * g->EI_p / (L * L), delta = 2 * c * th * 6 * g->EI_s / (L * L);
  double g2 = gP - beta * beta / a, h2 = hS - delta * delta / a, x = -beta * delta / a;
  double det = g2 * h2 - x * x;
  lateral_cf r = {(R_wh * h2 + x * g->L_T) / det, (-g->L_T * g2 - x * R_wh) / det};
  return r;
}

/* ---- tests ------------------------------------------------------------------------------- */

static void test_names(void **state) {
  (void)state;
  assert_string_equal(ctba_kc_test_name(CTBA_KC_BRAKE_LEFT), "brake-left");
  assert_string_equal(ctba_kc_test_key(CTBA_KC_BRAKE_RIGHT), "brake_right");
  assert_string_equal(ctba_kc_test_key(CTBA_KC_BUMP), "bump");
  ctba_kc_result_free(NULL);
  ctba_kc_rig_free(NULL);
}

/* Wheel rate and bump camber.  The bump model is linear, so the fit over +-50 mm equals the
** closed form to solver accuracy: rel. 1e-6 (equilibrium residual 1e-9 on forces ~1e3 N). */
static void test_bump_closed_form(void **state) {
  (void)state;
  ctba_ctx ctx = make_ctx(NULL);
  geom g = geom_of(&ctx);
  ctba_kc_result r;
  char err[1024];
  assert_int_equal(ctba_kc_run(&ctx, CTBA_KC_BUMP, 50, &r, err, sizeof err), 0);
  assert_rel(M(&r, "wheel_rate_N_per_mm"), cf_wheel_rate(&g) * 1e-3, 1e-6, "wheel rate");
  assert_rel(M(&r, "bump_camber_deg_per_m"), cf_bump_camber_deg_per_m(&g), 1e-6, "bump camber");
  /* parallel bump moves both beam ends alike: no toe at all (round-off only) */
  assert_true(fabs(M(&r, "bump_steer_deg_per_m")) < 1e-9);
  /* ... and a slope that is zero to round-off is reported as exactly 0, not as 5e-14 */
  assert_true(M(&r, "bump_steer_deg_per_m") == 0.0);
  /* the abscissa spans the nominal +-50 mm (probe scaling of a linear model) */
  const double *x = ctba_table_column(r.curves, 0);
  assert_int_equal(ctba_table_nrows(r.curves), 51);
  assert_true(fabs(x[0] + 50) < 1e-6 && fabs(x[50] - 50) < 1e-6);
  ctba_kc_result_free(&r);
  ctba_ctx_free(&ctx);

  /* no spring offset: the wheel rate is the spring rate itself */
  const char *sets[] = {"L_0=0", NULL};
  ctx = make_ctx(sets);
  assert_int_equal(ctba_kc_run(&ctx, CTBA_KC_BUMP, 10, &r, err, sizeof err), 0);
  assert_rel(M(&r, "wheel_rate_N_per_mm"), P(&ctx, "k_sr") * 1e-3, 1e-6, "wheel rate, L_0 = 0");
  assert_true(fabs(M(&r, "bump_camber_deg_per_m")) < 1e-9);
  ctba_kc_result_free(&r);
  ctba_ctx_free(&ctx);
}

/* Roll stiffness, roll steer, roll camber at small amplitude (range_scale 0.01: +-0.03 deg).
** The rig is linear (swing = 0), so the fit equals the closed form up to the equilibrium
** solver's tolerance and round-off; rel. 1e-5 leaves room for the fit over 50 steps. */
static void test_roll_closed_form(void **state) {
  (void)state;
  ctba_ctx ctx = make_ctx(NULL);
  geom g = geom_of(&ctx);
  roll_cf cf = cf_roll(&g);
  ctba_kc_rig *rig = NULL;
  ctba_kc_result r;
  char err[1024];
  assert_int_equal(ctba_kc_rig_new(&ctx, &rig, err, sizeof err), 0);
  assert_int_equal(ctba_kc_rig_run(rig, CTBA_KC_ROLL, 20, 0.01, &r, err, sizeof err), 0);
  double K_roll = 2 * cf.k_a * g.w2 * g.w2 / DEG;                 /* N m/deg */
  assert_rel(M(&r, "roll_stiffness_Nm_per_deg"), K_roll, 1e-5, "roll stiffness");
  /* phi = -Z/w2 for the left wheel travel Z; toe_r = q_tz = toe_per_A * A */
  double steer = -cf.toe_per_A * cf.dA_dZ * g.w2;
  assert_rel(M(&r, "roll_steer_deg_per_deg"), steer, 1e-5, "roll steer");
  double camber = 1 - cf.dP_dZ * g.w2;
  assert_rel(M(&r, "roll_camber_deg_per_deg"), camber, 1e-5, "roll camber");
  ctba_kc_result_free(&r);
  ctba_kc_rig_free(&rig);
  assert_null(rig);
  ctba_ctx_free(&ctx);

  /* the textbook limit: no spring offset, a beam without bending stiffness:
  ** K = k_trb (2 w2 / L_T)^2 + 2 k_sr w2^2 exactly (rel. 1e-6) */
  const char *sets[] = {"L_0=0", "EI_p=1e-6", "EI_s=1e-6", NULL};
  ctx = make_ctx(sets);
  g = geom_of(&ctx);
  double k_ref = g.k_trb * pow(2 * g.w2 / g.L_T, 2) + 2 * g.k_sr * g.w2 * g.w2;
  assert_int_equal(ctba_kc_run_tests(&ctx, (ctba_kc_test[]){CTBA_KC_ROLL}, 1, 20, 0.01, &r, err,
                                     sizeof err), 0);
  assert_rel(M(&r, "roll_stiffness_Nm_per_deg"), k_ref / DEG, 1e-6, "roll stiffness, limit");
  assert_true(fabs(M(&r, "roll_steer_deg_per_deg")) < 1e-6);
  assert_rel(M(&r, "roll_camber_deg_per_deg"), 1.0, 1e-6, "roll camber, limit (trailing arm)");
  ctba_kc_result_free(&r);
  ctba_ctx_free(&ctx);
}

/* Lateral-force compliance steer and camber (cf_lateral).  The rig is linear (swing = 0) and
** the closed form is exact, so only the equilibrium solver (residual ~1e-9 on forces ~1e3 N)
** and the round-off of the least-squares fit separate them: rel. 1e-6.  Metrics are per kN at
** each wheel: steer = S, camber = P; lateral stiffness = 2F / mean wc_y, wc_y = -L_T S.
** Checked for the defaults, for a variant with every term changed (theta_0, EI_p != EI_s,
** bushings, R_wh), and in the limit without beam bending, where P = R_wh F / k_tx and
** S = -L_T F / k_ty. */
static void check_lateral(const char *const *sets, int limit) {
  ctba_ctx ctx = make_ctx(sets);
  geom g = geom_of(&ctx);
  double R_wh = P(&ctx, "R_wh");
  lateral_cf cf = cf_lateral(&g, R_wh);
  if (limit) {
    assert_rel(cf.camber, R_wh / g.k_tx, 1e-9, "closed form, camber limit");
    assert_rel(cf.toe, -g.L_T / g.k_ty, 1e-9, "closed form, toe limit");
  }
  ctba_kc_result r;
  char err[1024];
  int rc = ctba_kc_run(&ctx, CTBA_KC_LATERAL, 20, &r, err, sizeof err);
  if (rc) fprintf(stderr, "%s\n", err);
  assert_int_equal(rc, 0);
  assert_rel(M(&r, "compliance_steer_deg_per_kN"), cf.toe * 1e3 * DEG, 1e-6, "compliance steer");
  assert_rel(M(&r, "camber_compliance_deg_per_kN"), cf.camber * 1e3 * DEG, 1e-6, "camber compliance");
  assert_rel(M(&r, "lateral_stiffness_N_per_mm"), 2 / (-g.L_T * cf.toe) * 1e-3, 1e-6,
             "lateral stiffness");
  ctba_kc_result_free(&r);
  ctba_ctx_free(&ctx);
}

static void test_lateral_closed_form(void **state) {
  (void)state;
  check_lateral(NULL, 0);
  const char *variant[] = {"theta_0=12deg", "EI_p=5e4", "EI_s=2.5e4", "k_tx=7e4", "k_ty=1.2e5",
                           "R_wh=0.32", "k_trb=1500", NULL};
  check_lateral(variant, 0);
  const char *limit[] = {"EI_p=1e-6", "EI_s=1e-6", NULL};
  check_lateral(limit, 1);
}

/* Lateral and brake steer with rigid bushings and beam (1e8 N m/rad and N m^2, 400x - 2600x
** the defaults): the toe moment L_T F_y on an arm held by k_ty gives at most
** L_T / k_ty = 2.6e-4 deg/kN, so |steer| < 1e-3 deg/kN (1.5 % of the default's) is "zero".
** (At 1e9 the engine's equilibrium fails in the brake test: see docs/kc.md.) */
static void test_rigid_no_compliance_steer(void **state) {
  (void)state;
  const char *sets[] = {"k_ty=1e8", "k_tx=1e8", "EI_p=1e8", "EI_s=1e8", NULL};
  ctba_ctx ctx = make_ctx(sets);
  ctba_kc_result res[CTBA_KC_NTESTS];
  static const ctba_kc_test tests[] = {CTBA_KC_BUMP, CTBA_KC_ROLL, CTBA_KC_LATERAL,
                                       CTBA_KC_BRAKE_LEFT, CTBA_KC_BRAKE_RIGHT};
  char err[1024] = "";
  memset(res, 0, sizeof res);
  /* bump and roll do not load the toe: only the force tests are run (results in res[t]) */
  int rc = ctba_kc_run_tests(&ctx, tests + 2, 3, 10, 1.0, res + 2, err, sizeof err);
  if (rc) fprintf(stderr, "%s\n", err);
  assert_int_equal(rc, 0);
  assert_true(fabs(M(&res[CTBA_KC_LATERAL], "compliance_steer_deg_per_kN")) < 1e-3);
  assert_true(fabs(M(&res[CTBA_KC_LATERAL], "camber_compliance_deg_per_kN")) < 1e-3);
  for (int t = CTBA_KC_BRAKE_LEFT; t <= CTBA_KC_BRAKE_RIGHT; t++) {
    assert_true(fabs(M(&res[t], "compliance_steer_deg_per_kN.left")) < 1e-3);
    assert_true(fabs(M(&res[t], "compliance_steer_deg_per_kN.right")) < 1e-3);
  }
  free_all(res);
  ctba_ctx_free(&ctx);
}

/* Max distance of a curve from its least-squares line, relative to the curve's span (a flat
** curve, such as the toe in parallel bump, is measured against 1e-3 deg). */
static double straightness(const ctba_table *t, int col) {
  size_t n = ctba_table_nrows(t);
  const double *x = ctba_table_column(t, 0), *y = ctba_table_column(t, (size_t)col);
  double sx = 0, sy = 0, sxx = 0, sxy = 0, lo = INFINITY, hi = -INFINITY, dev = 0;
  for (size_t i = 0; i < n; i++) sx += x[i], sy += y[i];
  double mx = sx / (double)n, my = sy / (double)n;
  for (size_t i = 0; i < n; i++) {
    sxx += (x[i] - mx) * (x[i] - mx), sxy += (x[i] - mx) * (y[i] - my);
    lo = fmin(lo, y[i]), hi = fmax(hi, y[i]);
  }
  double b = sxy / sxx;
  for (size_t i = 0; i < n; i++) dev = fmax(dev, fabs(y[i] - my - b * (x[i] - mx)));
  return dev / fmax(hi - lo, 1e-3);   /* spans below 1e-3 deg count as 1e-3 deg */
}

/* Parallel bump is linear in the model (the arm-angle term theta = theta_0 + q_s/L_T only
** acts through the difference of the beam-end fore-aft motions, zero in parallel bump): the
** metrics do not change with the number of steps or a halved load range (rel. 1e-6) and the
** toe / camber curves are straight (deviation < 1e-6 of their span).  The lateral test drives
** an antisymmetric swing of under 1 mm through primary bending, which meets that
** nonlinearity weakly: rel. 1e-4 and straightness 1e-4. */
static void test_linearity(void **state) {
  (void)state;
  ctba_ctx ctx = make_ctx(NULL);
  ctba_kc_result a[CTBA_KC_NTESTS], b[CTBA_KC_NTESTS];
  run_all(&ctx, 50, 1.0, a);
  run_all(&ctx, 7, 0.5, b);
  static const int lin[] = {CTBA_KC_BUMP, CTBA_KC_LATERAL};
  for (int k = 0; k < 2; k++) {
    int t = lin[k];
    for (int i = 0; i < a[t].nmetrics; i++) {
      double va = a[t].metrics[i].value, vb = ctba_kc_metric(&b[t], a[t].metrics[i].name);
      double tol = t == CTBA_KC_BUMP ? 1e-6 : 1e-4;
      if (fabs(va) < 1e-9) assert_true(fabs(vb) < 1e-9);
      else assert_rel(vb, va, tol, a[t].metrics[i].name);
    }
    for (int c = 1; c <= 4; c++) {
      double s = straightness(a[t].curves, c), tol = t == CTBA_KC_BUMP ? 1e-6 : 1e-4;
      if (!(s < tol)) fprintf(stderr, "%s column %d: deviation %g\n", ctba_kc_test_name(t), c, s);
      assert_true(s < tol);
    }
  }
  free_all(a);
  free_all(b);
  ctba_ctx_free(&ctx);
}

/* The brake tests mirror each other: braked-wheel steer and cross steer swap sides, the
** longitudinal stiffness is the same (rel. 1e-9: the model is mirror-symmetric term by term,
** so only round-off differs). */
static void test_brake_mirror(void **state) {
  (void)state;
  ctba_ctx ctx = make_ctx(NULL);
  ctba_kc_result res[CTBA_KC_NTESTS];
  run_all(&ctx, 50, 1.0, res);
  const ctba_kc_result *L = &res[CTBA_KC_BRAKE_LEFT], *R = &res[CTBA_KC_BRAKE_RIGHT];
  assert_rel(M(L, "compliance_steer_deg_per_kN.left"), M(R, "compliance_steer_deg_per_kN.right"),
             1e-9, "braked wheel");
  assert_rel(M(L, "compliance_steer_deg_per_kN.right"), M(R, "compliance_steer_deg_per_kN.left"),
             1e-9, "cross term");
  assert_rel(M(L, "longitudinal_stiffness_N_per_mm"), M(R, "longitudinal_stiffness_N_per_mm"),
             1e-9, "longitudinal stiffness");
  /* lateral forces: the two wheels mirror each other too */
  const ctba_table *lt = res[CTBA_KC_LATERAL].curves;
  size_t n = ctba_table_nrows(lt);
  const double *tl = ctba_table_column(lt, (size_t)ctba_table_find(lt, "toe_l"));
  const double *tr = ctba_table_column(lt, (size_t)ctba_table_find(lt, "toe_r"));
  /* round-off scale: 1e-9 of the largest toe on the curve (at zero load the toe is itself
  ** round-off, so a pointwise relative bound would be meaningless there) */
  double tmax = 0;
  for (size_t i = 0; i < n; i++) tmax = fmax(tmax, fabs(tl[i]));
  for (size_t i = 0; i < n; i++) assert_true(fabs(tl[i] + tr[i]) <= 1e-9 * tmax);
  free_all(res);
  ctba_ctx_free(&ctx);
}

/* The default vehicle against the typical twist-beam values (vehicle-data.md). */
static void test_typical_ranges(void **state) {
  (void)state;
  ctba_ctx ctx = make_ctx(NULL);
  ctba_kc_result res[CTBA_KC_NTESTS];
  run_all(&ctx, 50, 1.0, res);
  static const struct {
    int test;
    const char *key;
    double lo, hi;
  } ranges[] = {
      {CTBA_KC_BUMP, "bump_steer_deg_per_m", -2, 2},
      {CTBA_KC_ROLL, "roll_steer_deg_per_deg", 0.03, 0.10},
      {CTBA_KC_ROLL, "roll_camber_deg_per_deg", 0.5, 0.85},
      {CTBA_KC_LATERAL, "compliance_steer_deg_per_kN", -0.15, -0.05},
      {CTBA_KC_LATERAL, "camber_compliance_deg_per_kN", 0.1, 0.3},
      {CTBA_KC_BRAKE_LEFT, "compliance_steer_deg_per_kN.left", -0.08, -0.02},
      {CTBA_KC_BRAKE_RIGHT, "compliance_steer_deg_per_kN.right", -0.08, -0.02},
  };
  int bad = 0;
  for (size_t i = 0; i < sizeof ranges / sizeof ranges[0]; i++) {
    double v = M(&res[ranges[i].test], ranges[i].key);
    if (!(v >= ranges[i].lo && v <= ranges[i].hi)) {
      fprintf(stderr, "default vehicle: %s.%s = %.4g, typical %g .. %g\n",
              ctba_kc_test_key(ranges[i].test), ranges[i].key, v, ranges[i].lo, ranges[i].hi);
      bad++;
    }
  }
  free_all(res);
  ctba_ctx_free(&ctx);
  assert_int_equal(bad, 0);
}

/* ---- writing and measured data ------------------------------------------------------------ */

static char tmpdir[256];

static int setup_tmp(void **state) {
  (void)state;
  snprintf(tmpdir, sizeof tmpdir, "/tmp/test_kc.XXXXXX");
  return mkdtemp(tmpdir) ? 0 : -1;
}

static int teardown_tmp(void **state) {
  (void)state;
  char cmd[300];
  snprintf(cmd, sizeof cmd, "rm -rf '%s'", tmpdir);
  return system(cmd) == 0 ? 0 : -1;
}

static void write_text(const char *path, const char *text) {
  FILE *f = fopen(path, "w");
  assert_non_null(f);
  fputs(text, f);
  fclose(f);
}

static int exists(const char *path) {
  struct stat st;
  return stat(path, &st) == 0;
}

static void test_write_and_compare(void **state) {
  (void)state;
  ctba_ctx ctx = make_ctx(NULL);
  ctba_kc_result res[CTBA_KC_NTESTS];
  run_all(&ctx, 20, 1.0, res);
  char dir[300], path[400], err[1024];
  snprintf(dir, sizeof dir, "%s/out", tmpdir);
  bg_json *j = bg_json_new();
  bg_json_begin_object(j);
  int rc = ctba_kc_write(&ctx, res, CTBA_KC_NTESTS, dir, SOURCE_DIR "/examples/spmd_measured.csv",
                         j, NULL, err, sizeof err);
  if (rc) fprintf(stderr, "%s\n", err);
  assert_int_equal(rc, 0);
  bg_json_end_object(j);
  assert_int_equal(bg_json_finish(j), 0);
  const char *txt = bg_json_text(j, NULL);
  assert_non_null(strstr(txt, "\"wheel_rate_N_per_mm\""));
  assert_non_null(strstr(txt, "\"brake_left\": {\n    \"longitudinal_stiffness_N_per_mm\""));
  assert_non_null(strstr(txt, "\"compliance_steer_deg_per_kN\": {\n      \"left\""));
  assert_non_null(strstr(txt, "\"comparison\""));
  assert_non_null(strstr(txt, "\"sign_agree\""));
  bg_json_free(&j);
  static const char *files[] = {"kc_bump.csv", "kc_roll.png", "kc_lateral.svg",
                                "kc_brake_left.csv", "kc_brake_right.png", "kc.json",
                                "kc_comparison.csv"};
  for (size_t i = 0; i < sizeof files / sizeof files[0]; i++) {
    snprintf(path, sizeof path, "%s/%s", dir, files[i]);
    if (!exists(path)) fprintf(stderr, "missing %s\n", path);
    assert_true(exists(path));
  }
  snprintf(path, sizeof path, "%s/kc_lateral.csv", dir);
  FILE *f = fopen(path, "r");
  char line[2048];
  assert_non_null(f);
  assert_non_null(fgets(line, sizeof line, f));
  fclose(f);
  assert_non_null(strstr(line, "F_y_total [kN],toe_l [deg],toe_r [deg],camber_l [deg]"));
  assert_non_null(strstr(line, "wc_y_l [mm]"));

  /* bad files: each refused with FILE:LINE:COL, and nothing written */
  static const struct {
    const char *text, *where, *what;
  } bad[] = {
      {"test,input,toe_l_deg,toe_r_deg,camber_l_deg,camber_r_deg\nbounce,1,0,0,0,0\n", ":2:1:",
       "unknown test 'bounce'"},
      {"test,input,toe_l_deg,toe_r_deg,camber_l_deg,camber_r_deg\nlateral,1,x1,0,0,0\n", ":2:11:",
       "'x1' is not a finite number"},
      {"test,input,toe_l_deg,toe_r_deg,camber_l_deg,camber_r_deg\nroll,1,0,0,0\n", ":2:13:",
       "5 columns, expected 6"},
      {"# c\ntest,input,toe_l_deg,toe_r_deg,camber_l_deg,camber_r_deg\nbump,80,0,0,0,0\n", ":3:6:",
       "outside the simulated bump range"},
      {"test,input,toe_l,toe_r_deg,camber_l_deg,camber_r_deg\n", ":1:12:", "expected 'toe_l_deg'"},
      {"test,input,toe_l_deg,toe_r_deg,camber_l_deg,camber_r_deg\nroll,1,0.1,,,\n", ":2:1:",
       "at least 2 different inputs"},
  };
  for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
    char csv[300], odir[300];
    snprintf(csv, sizeof csv, "%s/bad%zu.csv", tmpdir, i);
    snprintf(odir, sizeof odir, "%s/bad_out%zu", tmpdir, i);
    write_text(csv, bad[i].text);
    err[0] = 0;
    rc = ctba_kc_write(&ctx, res, CTBA_KC_NTESTS, odir, csv, NULL, NULL, err, sizeof err);
    char want[400];
    snprintf(want, sizeof want, "%s%s error: ", csv, bad[i].where);
    if (!strstr(err, want) || !strstr(err, bad[i].what))
      fprintf(stderr, "case %zu: got '%s', want '%s...%s'\n", i, err, want, bad[i].what);
    assert_int_not_equal(rc, 0);
    assert_non_null(strstr(err, want));
    assert_non_null(strstr(err, bad[i].what));
    assert_false(exists(odir));
  }
  free_all(res);
  ctba_ctx_free(&ctx);
}

/* The command: table on stdout, JSON with --json, a bad file refused with exit 1 and no
** output folder. */
static void test_command(void **state) {
  (void)state;
  char cmd[4096];
  snprintf(cmd, sizeof cmd,
           "'%s' kc lateral --steps 10 --json --out '%s/cmd' > '%s/cmd.json' && grep -q "
           "'\"compliance_steer_deg_per_kN\"' '%s/cmd.json' && test -f '%s/cmd/kc_lateral.csv'",
           CTBA_EXE, tmpdir, tmpdir, tmpdir, tmpdir);
  if (access(CTBA_EXE, X_OK) != 0) {
    fprintf(stderr, "skipping the command test: %s not built\n", CTBA_EXE);
    return;
  }
  assert_int_equal(system(cmd), 0);
  snprintf(cmd, sizeof cmd, "printf 'test,input,toe_l_deg\\n' > '%s/b.csv'; '%s' kc --measured "
                            "'%s/b.csv' --out '%s/cmd2' 2> '%s/err.txt'; test $? -eq 1 && grep -q "
                            "'b.csv:1:' '%s/err.txt' && test ! -e '%s/cmd2'",
           tmpdir, CTBA_EXE, tmpdir, tmpdir, tmpdir, tmpdir, tmpdir);
  assert_int_equal(system(cmd), 0);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_names),
      cmocka_unit_test(test_bump_closed_form),
      cmocka_unit_test(test_roll_closed_form),
      cmocka_unit_test(test_lateral_closed_form),
      cmocka_unit_test(test_rigid_no_compliance_steer),
      cmocka_unit_test(test_linearity),
      cmocka_unit_test(test_brake_mirror),
      cmocka_unit_test(test_write_and_compare),
      cmocka_unit_test(test_command),
      cmocka_unit_test(test_typical_ranges),
  };
  return cmocka_run_group_tests(tests, setup_tmp, teardown_tmp);
}
