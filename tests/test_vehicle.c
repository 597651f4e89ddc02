/*
** test_vehicle.c -- physics tests of the vehicle model (the model files compiled by the engine).
**
** Each test compares the model with an answer that does not come from the model: the static
** tyre loads with the weight and the CG position; a left bump with the mirror image of a right
** bump; the stored energy of the undamped, tyre-force-free vehicle with its initial value; the
** bounce, roll and wheel-hop modes with their closed forms; and the generated state equations
** with the terms of the paper's Appendix.  The vehicle is built with ctba_build from the
** embedded model files and the default parameter set.
*/
#define _XOPEN_SOURCE 700

#include <stdarg.h>
#include <stddef.h>
#include <setjmp.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bg_mem.h"
#include "ctba.h"

#define PI 3.14159265358979323846

static ctba_ctx ctx;

static int setup(void **state) {
  memset(&ctx, 0, sizeof ctx);
  ctx.params = ctba_params_new();
  ctx.quiet = 1;
  return ctx.params && ctba_params_validate(ctx.params) == 0 ? 0 : -1;
}

static int teardown(void **state) {
  ctba_params_free(&ctx.params);
  return 0;
}

static double P(int id) { return ctba_params_get(ctx.params, id); }

static bg_model *build(void) {
  bg_model *m = NULL;
  char err[1024];
  int rc = ctba_build(&ctx, "vehicle.bg", &m, err, sizeof err);
  if (rc) fprintf(stderr, "build: %s\n", err);
  assert_int_equal(rc, 0);
  return m;
}

static double out(bg_model *m, const double *y, const char *name) {
  int i = bg_model_output_index(m, name);
  if (i < 0) fprintf(stderr, "no output %s\n", name);
  assert_true(i >= 0);
  return y[i];
}

/* Tyre loads at rest: they carry the whole weight, and the axles share it as the CG position
** says.  b is CG to the trailing-arm bushing, so the rear wheel centres are b + L_T behind the
** CG: front share of the sprung weight (b + L_T)/(a + b + L_T), plus two unsprung weights. */
static void test_static_loads(void **state) {
  bg_model *m = build();
  int n = bg_model_nstates(m), ny = bg_model_noutputs(m);
  double *x = bg_calloc((size_t)n, sizeof *x), *y = bg_calloc((size_t)ny, sizeof *y);
  char err[1024];
  assert_int_equal(ctba_static_equilibrium(m, x, err, sizeof err), 0);
  assert_int_equal(bg_model_outputs(m, 0, x, y), 0);
  double g = P(CTBA_P_G), ms = P(CTBA_P_M_S), mus = P(CTBA_P_M_US), mt = P(CTBA_P_M_T);
  double a = P(CTBA_P_A), b = P(CTBA_P_B), LT = P(CTBA_P_L_T);
  double Nfl = out(m, y, "N_fl"), Nfr = out(m, y, "N_fr"), Nrl = out(m, y, "N_rl"), Nrr = out(m, y, "N_rr");
  double W = mt * g, front = ms * g * (b + LT) / (a + b + LT) + 2 * mus * g;
  /* exact statics: only the equilibrium solver's tolerance (1e-9) remains */
  assert_true(fabs(Nfl + Nfr + Nrl + Nrr - W) < 1e-6 * W);
  if (fabs(Nfl + Nfr - front) > 1e-6 * W)
    fprintf(stderr, "front axle load %.3f N, expected %.3f N from the CG position\n", Nfl + Nfr, front);
  assert_true(fabs(Nfl + Nfr - front) < 1e-6 * W);
  assert_true(fabs(Nfl - Nfr) < 1e-9 * W);
  assert_true(fabs(Nrl - Nrr) < 1e-9 * W);
  bg_free(x);
  bg_free(y);
  bg_model_free(&m);
}

/* ---- mirror symmetry ------------------------------------------------------------------------- */

/* Road bump: vertical road velocity of a 20 mm (1 - cos) bump over 0.1 s starting at 0.2 s. */
static double bump_velocity(double t, void *ud) {
  (void)ud;
  const double h = 0.02, T = 0.1, t0 = 0.2;
  if (t < t0 || t > t0 + T) return 0;
  return h / 2 * (2 * PI / T) * sin(2 * PI * (t - t0) / T);
}

typedef struct {
  double *y;
  int ny, nt, cap;
} history;

static int record(double t, const double *x, const double *y, void *ud) {
  history *h = ud;
  (void)t;
  (void)x;
  if (h->nt == h->cap) return 1;
  memcpy(h->y + (size_t)h->nt * h->ny, y, (size_t)h->ny * sizeof *y);
  h->nt++;
  return 0;
}

/* Straight running at 65 km/h with a bump under one front wheel (side: "fl" or "fr"). */
static void run_bump(bg_model *m, const char *input, history *h) {
  int n = bg_model_nstates(m);
  double *x = bg_calloc((size_t)n, sizeof *x);
  assert_int_equal(bg_model_set_param(m, bg_model_param_index(m, "U0"), 65 / 3.6), 0);
  static const char *roads[] = {"v_fl", "v_fr", "v_rl", "v_rr", "delta", "tau_rl", "tau_rr"};
  for (size_t k = 0; k < sizeof roads / sizeof roads[0]; k++) {
    int i = bg_model_input_index(m, roads[k]);
    if (i >= 0) bg_model_set_input_value(m, i, 0.0);
  }
  assert_int_equal(bg_model_initial_state(m, x), 0);
  assert_int_equal(bg_model_equilibrium(m, 0, x), 0);
  assert_int_equal(bg_model_set_input_fn(m, bg_model_input_index(m, input), bump_velocity, NULL), 0);
  bg_sim_opts o = {1e-9, 1e-11, 0, 0};
  h->nt = 0;
  assert_int_equal(bg_model_simulate(m, &o, 0, x, 1.5, 0.01, record, h, NULL), 0);
  bg_model_set_input_value(m, bg_model_input_index(m, input), 0.0);
  bg_free(x);
}

/* The mirror image of output name: the other side's output and the sign it takes.  Corner
** suffixes swap; lateral and yaw/roll quantities change sign (y -> -y). */
static int mirror(const char *name, char *other, size_t len) {
  static const char *neg[] = {"V", "wx", "wz", "yaw_rate", "Fy_f", "lat_accel", "sideslip", "roll"};
  size_t n = strlen(name);
  snprintf(other, len, "%s", name);
  if (n >= 2 && name[n - 2] == '_' && (name[n - 1] == 'l' || name[n - 1] == 'r')) other[n - 1] = name[n - 1] == 'l' ? 'r' : 'l';
  else if (n >= 3 && name[n - 3] == '_' && (name[n - 1] == 'l' || name[n - 1] == 'r'))
    other[n - 1] = name[n - 1] == 'l' ? 'r' : 'l';
  int sign = 1;
  for (size_t k = 0; k < sizeof neg / sizeof neg[0]; k++)
    if (!strcmp(name, neg[k])) sign = -1;
  if (!strncmp(name, "Fy_", 3)) sign = -1;
  return sign;
}

static void test_mirror(void **state) {
  bg_model *m = build();
  int ny = bg_model_noutputs(m);
  history L = {bg_calloc(200 * (size_t)ny, sizeof(double)), ny, 0, 200};
  history R = {bg_calloc(200 * (size_t)ny, sizeof(double)), ny, 0, 200};
  run_bump(m, "v_fl", &L);
  run_bump(m, "v_fr", &R);
  assert_int_equal(L.nt, R.nt);
  assert_true(L.nt > 100);
  int checked = 0;
  for (int i = 0; i < ny; i++) {
    char other[128];
    const char *name = bg_model_output_name(m, i);
    int sign = mirror(name, other, sizeof other);
    int j = bg_model_output_index(m, other);
    if (j < 0) continue;
    double peak = 0, dev = 0;
    for (int k = 0; k < L.nt; k++) {
      double yl = L.y[(size_t)k * ny + i], yr = R.y[(size_t)k * ny + j];
      peak = fmax(peak, fabs(yl));
      dev = fmax(dev, fabs(yl - sign * yr));
    }
    /* two integrations of mirror-image problems: equal to the integrator tolerance */
    if (dev > 1e-6 * peak + 1e-9) fprintf(stderr, "mirror: %s vs %s%s: deviation %g (peak %g)\n", name, sign < 0 ? "-" : "", other, dev, peak);
    assert_true(dev <= 1e-6 * peak + 1e-9);
    checked++;
  }
  assert_true(checked >= 10);
  bg_free(L.y);
  bg_free(R.y);
  bg_model_free(&m);
}

/* ---- energy ------------------------------------------------------------------------------------ */

/* Dampers off and every tyre force law off (C_alpha = mu = 0): the model is a network of
** masses, springs, power-conserving junctions, transformers and gyrators, plus constant
** sources in balance at the static state.  From a disturbed start at rest (body heave and roll
** velocity) the stored energy must stay constant over 3 s; the tolerance 1e-6 relative is the
** integrator's (rtol 1e-10). */
static void test_energy_conserved(void **state) {
  bg_model *m = build();
  static const char *off[] = {"b_sf", "b_sr", "b_tx", "b_ty", "C_alpha_f", "C_alpha_r", "mu", "U0"};
  for (size_t k = 0; k < sizeof off / sizeof off[0]; k++) assert_int_equal(bg_model_set(m, off[k], 0.0), 0);
  int n = bg_model_nstates(m);
  double *x = bg_calloc((size_t)n, sizeof *x);
  char err[1024];
  assert_int_equal(ctba_static_equilibrium(m, x, err, sizeof err), 0);
  int iw = bg_model_state_index(m, "p_body.I_W"), ir = bg_model_state_index(m, "p_body.I_wx");
  assert_true(iw >= 0 && ir >= 0);
  x[iw] += P(CTBA_P_M_S) * 0.2;      /* 0.2 m/s heave */
  x[ir] += P(CTBA_P_J_X) * 0.1;      /* 0.1 rad/s roll */
  double e0, pd, ps;
  assert_int_equal(bg_model_energy(m, 0, x, &e0, &pd, &ps), 0);
  assert_true(e0 > 1.0);
  bg_sim_opts o = {1e-10, 1e-12, 0, 0};
  double worst = 0;
  for (int k = 0; k < 60; k++) {
    double t0 = 0.05 * k;
    assert_int_equal(bg_model_simulate(m, &o, t0, x, t0 + 0.05, 0.05, NULL, NULL, NULL), 0);
    double e;
    assert_int_equal(bg_model_energy(m, t0 + 0.05, x, &e, &pd, &ps), 0);
    worst = fmax(worst, fabs(e - e0));
    assert_true(fabs(pd) < 1e-9 * e0);  /* nothing dissipates */
  }
  if (worst > 1e-6 * e0) fprintf(stderr, "energy drift %g J of %g J\n", worst, e0);
  assert_true(worst <= 1e-6 * e0);
  bg_free(x);
  bg_model_free(&m);
}

/* ---- modes ------------------------------------------------------------------------------------- */

static const ctba_mode *find_mode(const ctba_mode *md, int n, const char *prefix) {
  const ctba_mode *best = NULL;
  for (int k = 0; k < n; k++)
    if (md[k].im > 0 && !strncmp(md[k].name, prefix, strlen(prefix)) && (!best || md[k].freq_hz < best->freq_hz))
      best = &md[k];
  if (!best) fprintf(stderr, "no mode named '%s...'\n", prefix);
  assert_non_null(best);
  return best;
}

/* Roll of the body on the two axles, by hand from the model's elements (docs/model.md,
** docs/kc.md), with the body roll phi measured to the ground.
** Stiffness: each axle in series with its tyres (k_t at the wheel's track, 2 k_t w^2; the
** pad/tyre force is the wheel-centre force, so the series connection is exact in statics):
**   front: springs 2 k_sf t_f^2 + bar k_trbf (N m per rad of relative roll);
**   rear: 2 k_a w2^2 of the rig's closed form (tests/test_kc.c, cf_roll; docs/kc.md "Roll"):
**     springs, torsion, primary bending of the L_0-offset beam, secondary bending through the
**     beam-end fore-aft motion theta_0, bushings k_tx / k_ty, the arm camber rotation P
**     eliminated.  The vehicle's MTFs theta_0 + q_s/L_T linearise to theta_0 at the design
**     state, which is what the rig uses.
** Gravity and the preloads are fixed in body axes in this model (no orientation states), so
** there is no pendulum term m g h phi.
** Inertia (roll axis): at low speed (here 1 km/h; the tyre laws divide by max(|U|, 1) = 1 m/s)
** the tyres are lateral dampers of C_alpha N s/m each, far stiffer than the body's inertia
** at the roll frequency (m_t omega / sum c ~ 0.06), so the contact patches are pinned
** laterally.  Front patch (v_yf = V + a wz + H wx, H = h_g + R_wh): the front roll centre is
** at the ground.  Rear patch (v_y = V - (b + L_T) wz + H wx + R_wh q_tx' - L_T q_tz', the arm
** rotates relative to the body in roll): with q_tx = kx phi, q_tz = kz phi (the rig's roll
** camber and roll steer, scaled by the axle's share of the rear roll, K_tr/(K_ra + K_tr)) the
** body yaws, wz = eps wx with eps = (R_wh kx - L_T kz)/(a + b + L_T), and the CG moves
** laterally by V = -(H + a eps) wx (m_t there, the unsprung masses lumped in it).  Kinetic
** energy per wx^2/2:
**   J = J_x + m_t (H + a eps)^2 + J_z eps^2 + unsprung vertical 2 m_us ((t_f r_f)^2 + (w2 r_r)^2)
**       (r = the tyres' share of the roll) + arms 2 J_wd ((1 + kx)^2 + (eps + kz)^2).
** With the roll centres at the ground and no eps (or J_x alone, the former closed form) the
** frequency would be 3 % low (or 37 % high).  Undamped frequency f = sqrt(K/J)/(2 pi) against
** |lambda|/(2 pi) of the model.  Neglected, each bounded: the rear lateral compliance
** (camber and toe under the pinning force; it gives the 9 Hz lateral/yaw mode, so about
** (1.56/9.1)^2 x 0.2 of the inertia, 0.3 % in f), the finite tyre damping ((m_t omega / c)^2
** ~ 0.4 % of the inertia, 0.2 %), the non-proportional suspension damping (zeta 0.15 of the
** roll mode against the lateral damping: up to 0.5 % in |lambda|), the dynamic (not static)
** deflection of the wheel-hop masses ((1.6/12.6)^2 of their 0.3 % share) and the wheel spin
** (0.02 %): together 1.1 %, so rel. 1.5 %.
** At 65 km/h the tyre damping C_alpha/U is finite and the roll mode couples with yaw and
** sideslip; its frequency lies between the pinned one above and that of a body without
** lateral forces (V = 0: roll about the CG, J = J_x + the unsprung and arm terms). */
typedef struct {
  double f_pinned, f_free;   /* Hz */
} roll_freq_cf;

static roll_freq_cf cf_roll_frequency(void) {
  double kt = P(CTBA_P_K_T), ksf = P(CTBA_P_K_SF), ksr = P(CTBA_P_K_SR), tf = P(CTBA_P_T_F);
  double w2 = P(CTBA_P_W2), LT = P(CTBA_P_L_T), L1 = P(CTBA_P_L_1), L0 = P(CTBA_P_L_0);
  double L = P(CTBA_P_L_B), EIp = P(CTBA_P_EI_P), EIs = P(CTBA_P_EI_S), ktx = P(CTBA_P_K_TX);
  double kty = P(CTBA_P_K_TY), ktrb = P(CTBA_P_K_TRB), th = P(CTBA_P_THETA_0);
  double Rw = P(CTBA_P_R_WH), H = P(CTBA_P_H_G) + Rw, a = P(CTBA_P_A), b = P(CTBA_P_B);
  double mt = P(CTBA_P_M_T), mus = P(CTBA_P_M_US), Jwd = P(CTBA_P_J_WD);
  /* rear axle at the wheel centres (docs/kc.md, "Closed forms", Roll) */
  double c = L1 / LT, ks2 = 6 * EIs / (L * L), ks34 = 6 * EIs / L + kty;
  double kxx = 2 * 12 * EIs / (L * L * L) - 4 * ks2 * ks2 / ks34;
  double alpha = ksr + 2 * ktrb / (LT * LT) + 2 * c * c * 12 * EIp / (L * L * L) + kxx * c * c * th * th;
  double beta = -2 * c * 6 * EIp / (L * L), gamma = 6 * EIp / L + ktx;
  double D = alpha * L0 * L0 - 2 * beta * L0 + gamma;
  double ka = alpha - (beta - alpha * L0) * (beta - alpha * L0) / D;
  double dP_dZ = -(beta - alpha * L0) / D, dA_dZ = 1 - L0 * dP_dZ, toe_per_A = -2 * ks2 * c * th / ks34;
  double Kra = 2 * ka * w2 * w2, Ktr = 2 * kt * w2 * w2;
  double Kfa = 2 * ksf * tf * tf + P(CTBA_P_K_TRBF), Ktf = 2 * kt * tf * tf;
  double K = Kfa * Ktf / (Kfa + Ktf) + Kra * Ktr / (Kra + Ktr);
  /* arm rotations per body roll to the ground; left wheel travel Z = -w2 phi_wc */
  double s_r = Ktr / (Kra + Ktr);   /* phi_wc / phi, rear */
  double kx = -dP_dZ * w2 * s_r, kz = -toe_per_A * dA_dZ * w2 * s_r;
  double eps = (Rw * kx - LT * kz) / (a + b + LT);
  double r_f = Kfa / (Kfa + Ktf), r_r = 1 - s_r;
  double J_us = 2 * mus * (tf * r_f * tf * r_f + w2 * r_r * w2 * r_r);
  double J_p = P(CTBA_P_J_X) + mt * (H + a * eps) * (H + a * eps) + P(CTBA_P_J_Z) * eps * eps + J_us +
               2 * Jwd * ((1 + kx) * (1 + kx) + (eps + kz) * (eps + kz));
  double J_f = P(CTBA_P_J_X) + J_us + 2 * Jwd * (1 + kx) * (1 + kx);
  roll_freq_cf r = {sqrt(K / J_p) / (2 * PI), sqrt(K / J_f) / (2 * PI)};
  return r;
}

/* Closed forms for the undamped natural frequencies (f_n = |lambda|/2 pi compares with them):
**   bounce: sqrt(4 k_ride / m_s), k_ride = k_s k_t/(k_s + k_t) per corner (spring in series
**     with the tyre; the unsprung masses are neglected and there is no pitch: 5 %);
**   roll: cf_roll_frequency above (1.5 % at 1 km/h; between its two limits at 65 km/h);
**   wheel hop (in phase, lowest of each axle): sqrt((k_s + k_t)/m_us) with the body fixed (the
**     body moves a little and the dampers shift |lambda| slightly: 5 %). */
static void test_modes_closed_form(void **state) {
  ctba_mode *md;
  int nm;
  char err[1024];
  assert_int_equal(ctba_modes_run(&ctx, 65, &md, &nm, err, sizeof err), 0);
  double ms = P(CTBA_P_M_S), mus = P(CTBA_P_M_US), kt = P(CTBA_P_K_T);
  double ksf = P(CTBA_P_K_SF), ksr = P(CTBA_P_K_SR);
  double krf = ksf * kt / (ksf + kt), krr = ksr * kt / (ksr + kt);
  double f_bounce = sqrt((2 * krf + 2 * krr) / ms) / (2 * PI);
  roll_freq_cf rf = cf_roll_frequency();
  double f_hop_f = sqrt((ksf + kt) / mus) / (2 * PI), f_hop_r = sqrt((ksr + kt) / mus) / (2 * PI);
  const ctba_mode *b = find_mode(md, nm, "body bounce"), *r = find_mode(md, nm, "roll");
  const ctba_mode *hf = find_mode(md, nm, "wheel hop front"), *hr = find_mode(md, nm, "wheel hop rear");
  fprintf(stderr, "bounce %.3f Hz (closed form %.3f), roll %.3f (%.3f .. %.3f), hop front %.3f (%.3f), rear %.3f (%.3f)\n",
          b->freq_hz, f_bounce, r->freq_hz, rf.f_pinned, rf.f_free, hf->freq_hz, f_hop_f, hr->freq_hz, f_hop_r);
  assert_true(fabs(b->freq_hz / f_bounce - 1) < 0.05);
  assert_true(r->freq_hz > rf.f_pinned * (1 - 0.015) && r->freq_hz < rf.f_free);
  assert_true(fabs(hf->freq_hz / f_hop_f - 1) < 0.05);
  assert_true(fabs(hr->freq_hz / f_hop_r - 1) < 0.05);
  /* every mode of a passive, damped vehicle at speed decays or is static */
  for (int k = 0; k < nm; k++) assert_true(md[k].re < 1e-6);
  bg_free(md);

  /* the roll mode at 1 km/h: contact patches pinned laterally */
  assert_int_equal(ctba_modes_run(&ctx, 1, &md, &nm, err, sizeof err), 0);
  r = find_mode(md, nm, "roll");
  double f_n = sqrt(r->re * r->re + r->im * r->im) / (2 * PI);
  fprintf(stderr, "roll at 1 km/h %.5f Hz, closed form %.5f Hz (%+.3f %%)\n", f_n, rf.f_pinned,
          100 * (f_n / rf.f_pinned - 1));
  assert_true(fabs(f_n / rf.f_pinned - 1) < 0.015);
  bg_free(md);
}

/* ---- equations --------------------------------------------------------------------------------- */

/* The line "d(p_NAME)/dt = ..." of the printed equations (static buffer), or NULL. */
static const char *equation(const char *text, const char *state) {
  static char line[16384];
  char head[160];
  snprintf(head, sizeof head, "d(%s)/dt = ", state);
  const char *s = strstr(text, head);
  if (!s || (s != text && s[-1] != '\n')) return NULL;
  const char *e = strchr(s, '\n');
  size_t n = e ? (size_t)(e - s) : strlen(s);
  if (n >= sizeof line) n = sizeof line - 1;
  memcpy(line, s, n);
  line[n] = 0;
  return line;
}

/* Appendix terms: the unsprung front momentum equation has the tyre spring force k_t q_t and
** the weight -m_us g; the body's longitudinal equation has the Eulerian term m_t wz V and its
** lateral one -m_t wz U and m_s wx W (written with the momenta: wz = p_wz/J_z, V = p_V/m_t). */
static void test_equations_terms(void **state) {
  bg_model *m = build();
  char *text = NULL;
  size_t len = 0;
  FILE *f = open_memstream(&text, &len);
  assert_non_null(f);
  assert_int_equal(bg_model_print_equations(m, f, BG_PRINT_TEXT), 0);
  fclose(f);
  const struct {
    const char *state;
    const char *terms[3];
  } want[] = {
      {"p_front.us_l", {"k_t*q_front.t_l", "- m_us*g", NULL}},
      {"p_front.us_r", {"k_t*q_front.t_r", "- m_us*g", NULL}},
      {"p_body.I_U", {"m_t*(p_body.I_wz/J_z)*(p_body.I_V/m_t)", NULL, NULL}},
      {"p_body.I_V", {"- m_t*(p_body.I_wz/J_z)*(p_body.I_U/m_t)", "m_s*(p_body.I_wx/J_x)*(p_body.I_W/m_s)", NULL}},
      {"p_body.I_W", {"m_s*g", "m_s*(p_body.I_wx/J_x)*(p_body.I_V/m_t)", NULL}},
      {"p_rear.w_l", {"tau_rl", "R_wh*", NULL}},
  };
  for (size_t k = 0; k < sizeof want / sizeof want[0]; k++) {
    const char *eq = equation(text, want[k].state);
    if (!eq) fprintf(stderr, "no equation for %s\n", want[k].state);
    assert_non_null(eq);
    for (int t = 0; t < 3 && want[k].terms[t]; t++) {
      if (!strstr(eq, want[k].terms[t])) fprintf(stderr, "%s lacks '%s':\n  %s\n", want[k].state, want[k].terms[t], eq);
      assert_non_null(strstr(eq, want[k].terms[t]));
    }
  }
  free(text);
  bg_model_free(&m);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_static_loads),
      cmocka_unit_test(test_mirror),
      cmocka_unit_test(test_energy_conserved),
      cmocka_unit_test(test_modes_closed_form),
      cmocka_unit_test(test_equations_terms),
  };
  return cmocka_run_group_tests(tests, setup, teardown);
}
