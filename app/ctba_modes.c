/*
** ctba_modes.c -- natural modes of the vehicle at speed, each named by its dominant motion.
**
** The vehicle (vehicle.bg) is put in straight running at the requested speed (parameter U0,
** steer input held at zero), its equilibrium is solved from the model's initial state, and the
** Jacobian there is decomposed by the engine (bg_model_modes: eigenvalues and LAPACK-packed
** right eigenvectors).  A mode is named by where its energy sits: each state's share is
** |v_i|^2 w_i (w = bg_model_energy_weights, the stored-energy Hessian diagonal; for a complex
** pair |v_i|^2 = re^2 + im^2 over the two packed columns).  States are grouped into motions by
** a table of element-name patterns (MOTIONS below, fnmatch syntax on the state name without its
** p_/q_ prefix), so a restructured model file only needs a new row, not new code.  The name
** comes from the kinetic (momentum) shares, which say which mass moves; the displacement rows
** of the table (springs, placed with the masses they connect) are used only when a mode has
** almost no kinetic energy.  Each conjugate pair is listed once (positive imaginary part);
** real eigenvalues are "... (overdamped)", and |lambda| below a small threshold is a static
** mode: a free speed (rigid longitudinal motion) or a redundant displacement.  Wheel-hop and
** arm modes get ", in phase" or ", anti-phase" from the relative phase of the left and right
** momenta (HOP_PAIRS), which is what separates modes of the same energy split.
**
** Units: re, im in 1/s; freq_hz = |lambda|/(2 pi) (undamped natural frequency) for a pair, 0
** for a real eigenvalue; damping ratio = -re/|lambda|.  The array returned by ctba_modes_run
** is allocated with bg_malloc and freed by the caller with bg_free.
*/
#include "ctba.h"
#include "ctba_out.h"

#include <fnmatch.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* Motions a mode can be named after: id, display name. */
#define CTBA_MOTION_LIST(X)                        \
  X(BOUNCE, "body bounce")                         \
  X(ROLL, "roll")                                  \
  X(YAW, "yaw/sideslip")                           \
  X(SPEED, "longitudinal (speed)")                 \
  X(HOP_F, "wheel hop front")                      \
  X(HOP_R, "wheel hop rear")                       \
  X(CAMBER, "arm camber rotation")                 \
  X(TOE, "arm toe rotation")                       \
  X(SPIN, "wheel spin")                            \
  X(BEAM, "twist-beam deflection")                 \
  X(OTHER, "other")

typedef enum {
#define X(id, name) MOT_##id,
  CTBA_MOTION_LIST(X)
#undef X
  MOT_N
} motion;

static const char *const motion_name[] = {
#define X(id, name) name,
    CTBA_MOTION_LIST(X)
#undef X
};

/* Element-name patterns -> motion; first match wins.  Momentum rows name the moving mass;
** displacement rows put each compliance with the mass it carries (tyres with the wheel, arm
** bushings with the arm rotation they resist, springs with the unsprung side). */
static const struct {
  const char *pattern;
  motion mot;
} MOTIONS[] = {
    /* sprung mass */
    {"body.I_W", MOT_BOUNCE},
    {"body.I_wx", MOT_ROLL},
    {"body.I_V", MOT_YAW},
    {"body.I_wz", MOT_YAW},
    {"body.I_U", MOT_SPEED},
    /* front corners: unsprung mass, tyre, spring / bar */
    {"front.us_*", MOT_HOP_F},
    {"front.t_*", MOT_HOP_F},
    {"front.s_*", MOT_HOP_F},
    {"front.susp*", MOT_HOP_F},
    {"front.trb*", MOT_ROLL},
    /* rear axle: wheel centres, tyres, arms, spin, beam and bushings */
    {"rear.us_*", MOT_HOP_R},
    {"rear.t_*", MOT_HOP_R},
    {"rear.s_*", MOT_HOP_R},
    {"rear.wx_*", MOT_CAMBER},
    {"rear.tx_*", MOT_CAMBER},
    {"rear.wy_*", MOT_TOE},
    {"rear.wz_*", MOT_TOE},
    {"rear.tz_*", MOT_TOE},
    {"rear.beam_s*", MOT_TOE},
    {"rear.w_*", MOT_SPIN},
    {"rear.trb*", MOT_BEAM},
    {"rear.beam*", MOT_BEAM},
    {"rear.z_*", MOT_BEAM},
    {"rear.x_*", MOT_BEAM},
};

/* Which left / right momenta to compare for in-phase / anti-phase.  "In phase" is the
** mirror-symmetric motion (both wheels up, both cambers top-out, both toe-in), "anti-phase"
** the antisymmetric one.  mirror is the sign the right-hand state takes in a mirror-symmetric
** motion: +1 for the vertical wheel-centre momenta, -1 for the arm rotations about body x
** (camber) and about the toe axis, whose body-frame senses are opposite for a mirrored motion.
** The arm rows are what tell the two arm camber modes apart: both hold about three times as
** much camber (p_rear.wx_*) as toe (p_rear.wy_*) kinetic energy, so the energy split alone
** names them alike; one is the symmetric, the other the antisymmetric arm motion. */
static const struct {
  motion mot;
  const char *left, *right;
  int mirror;
} HOP_PAIRS[] = {
    {MOT_HOP_F, "front.us_l", "front.us_r", 1},
    {MOT_HOP_R, "rear.us_l", "rear.us_r", 1},
    {MOT_CAMBER, "rear.wx_l", "rear.wx_r", -1},
    {MOT_TOE, "rear.wy_l", "rear.wy_r", -1},
};

#define STATIC_ABS 1e-6      /* |lambda| [1/s] below this is a static mode */
#define STATIC_REL 1e-9      /* ... or below this times the largest |lambda| */
#define KINETIC_MIN 0.05     /* kinetic share below this: name from all the energy */
#define SECOND_SHARE 0.30    /* a second motion above this share is named too */

static motion motion_of(const char *state) {
  const char *elem = state;
  if ((state[0] == 'p' || state[0] == 'q') && state[1] == '_') elem = state + 2;
  for (size_t k = 0; k < sizeof MOTIONS / sizeof MOTIONS[0]; k++)
    if (fnmatch(MOTIONS[k].pattern, elem, 0) == 0) return MOTIONS[k].mot;
  return MOT_OTHER;
}

static int is_momentum(const char *state) { return state[0] == 'p' && state[1] == '_'; }

/* Relative phase of two eigenvector components: +1 in phase, -1 anti-phase, 0 unknown. */
static int phase_sign(const double *vr, int n, int col, int paired, int i, int j) {
  double ar = vr[i + (size_t)col * n], br = vr[j + (size_t)col * n];
  double ai = paired ? vr[i + (size_t)(col + 1) * n] : 0, bi = paired ? vr[j + (size_t)(col + 1) * n] : 0;
  double dot = ar * br + ai * bi;   /* Re(a conj(b)) */
  double mag = hypot(ar, ai) * hypot(br, bi);
  if (!(mag > 0)) return 0;
  return dot > 0.5 * mag ? 1 : dot < -0.5 * mag ? -1 : 0;
}

/* Fraction of the vector's norm in the forward-speed and wheel-spin momenta. */
static double speed_fraction(const bg_model *m, const double *vr, const motion *mot, int n, int col, int paired) {
  double sp = 0, all = 0;
  for (int i = 0; i < n; i++) {
    double re = vr[i + (size_t)col * n], im = paired ? vr[i + (size_t)(col + 1) * n] : 0, e = re * re + im * im;
    all += e;
    if (is_momentum(bg_model_state_name(m, i)) && (mot[i] == MOT_SPEED || mot[i] == MOT_SPIN)) sp += e;
  }
  return all > 0 ? sp / all : 0;
}

/* Name the mode in column col (paired: col, col+1 hold re, im) from its energy shares. */
static void name_mode(const bg_model *m, const double *vr, const double *w, const motion *mot, int n, int col,
                      int paired, int is_static, char *out, size_t outlen) {
  double kin[MOT_N] = {0}, all[MOT_N] = {0}, ktot = 0, atot = 0;
  for (int i = 0; i < n; i++) {
    double re = vr[i + (size_t)col * n], im = paired ? vr[i + (size_t)(col + 1) * n] : 0;
    double e = (re * re + im * im) * fabs(w[i]);
    all[mot[i]] += e;
    atot += e;
    if (is_momentum(bg_model_state_name(m, i))) {
      kin[mot[i]] += e;
      ktot += e;
    }
  }
  const double *share = (ktot > KINETIC_MIN * atot && ktot > 0) ? kin : all;
  double tot = share == kin ? ktot : atot;
  if (is_static) {
    snprintf(out, outlen, "static: redundant displacement");
    return;
  }
  int best = MOT_OTHER, second = -1;
  for (int k = 0; k < MOT_N; k++)
    if (share[k] > share[best] || (best == MOT_OTHER && share[k] >= share[best] && k != MOT_OTHER)) best = k;
  for (int k = 0; k < MOT_N; k++)
    if (k != best && (second < 0 || share[k] > share[second])) second = k;
  char buf[64];
  snprintf(buf, sizeof buf, "%s", motion_name[best]);
  for (size_t h = 0; h < sizeof HOP_PAIRS / sizeof HOP_PAIRS[0]; h++) {
    if (HOP_PAIRS[h].mot != (motion)best) continue;
    char nl[80], nr[80];
    snprintf(nl, sizeof nl, "p_%s", HOP_PAIRS[h].left);
    snprintf(nr, sizeof nr, "p_%s", HOP_PAIRS[h].right);
    int il = bg_model_state_index(m, nl);
    int ir = bg_model_state_index(m, nr);
    if (il < 0 || ir < 0) break;
    int s = HOP_PAIRS[h].mirror * phase_sign(vr, n, col, paired, il, ir);
    if (s) {
      size_t len = strlen(buf);
      snprintf(buf + len, sizeof buf - len, s > 0 ? ", in phase" : ", anti-phase");
    }
  }
  if (second >= 0 && tot > 0 && share[second] > SECOND_SHARE * tot && second != MOT_OTHER) {
    size_t len = strlen(buf);
    snprintf(buf + len, sizeof buf - len, " + %s", motion_name[second]);
  }
  if (!paired) {
    size_t len = strlen(buf);
    snprintf(buf + len, sizeof buf - len, " (overdamped)");
  }
  snprintf(out, outlen, "%s", buf);
}

int ctba_modes_run(const ctba_ctx *ctx, double speed_kph, ctba_mode **modes, int *nmodes, char *err, size_t errlen) {
  *modes = NULL;
  *nmodes = 0;
  if (!(speed_kph > 0) || !isfinite(speed_kph)) {   /* the tyre laws need forward speed */
    snprintf(err, errlen, "the speed must be a positive number of km/h (got %g): the linear tyre laws need forward speed", speed_kph);
    return BG_EARG;
  }
  bg_model *m;
  int rc = ctba_build(ctx, "vehicle.bg", &m, err, errlen);
  if (rc) return rc;
  rc = ctba_modes_run_model(m, speed_kph, modes, nmodes, err, errlen);
  bg_model_free(&m);
  return rc;
}

int ctba_modes_run_model(bg_model *m, double speed_kph, ctba_mode **modes, int *nmodes, char *err, size_t errlen) {
  *modes = NULL;
  *nmodes = 0;
  if (!(speed_kph > 0) || !isfinite(speed_kph)) {
    snprintf(err, errlen, "the speed must be a positive number of km/h (got %g): the linear tyre laws need forward speed", speed_kph);
    return BG_EARG;
  }
  int rc, n = bg_model_nstates(m);
  size_t nn = (size_t)n;
  double *x = bg_calloc(nn * (nn + 5) + 1, sizeof(double));
  motion *mot = bg_calloc(nn + 1, sizeof *mot);
  ctba_mode *out = bg_calloc(nn + 1, sizeof *out);
  if (!x || !mot || !out) {
    snprintf(err, errlen, "out of memory");
    rc = BG_ENOMEM;
    goto done;
  }
  double *re = x + nn, *im = re + nn, *w = im + nn, *vr = w + nn;
  int iu = bg_model_param_index(m, "U0");
  if (iu < 0) {
    snprintf(err, errlen, "the vehicle model has no parameter 'U0' (initial forward speed)");
    rc = BG_ENAME;
    goto done;
  }
  if ((rc = bg_model_set_param(m, iu, speed_kph / 3.6))) goto engine_error;
  int id = ctba_in_index(m, "delta", err, errlen);
  if (id < 0) {
    rc = BG_ENAME;
    goto done;
  }
  if ((rc = bg_model_set_input_value(m, id, 0.0))) goto engine_error;
  if ((rc = bg_model_initial_state(m, x))) goto engine_error;
  if ((rc = bg_model_equilibrium(m, 0.0, x))) {
    snprintf(err, errlen, "no straight-running equilibrium at %g km/h: %s", speed_kph, bg_model_errmsg(m));
    goto done;
  }
  if ((rc = bg_model_modes(m, 0.0, x, re, im, vr))) goto engine_error;
  if ((rc = bg_model_energy_weights(m, w))) goto engine_error;
  for (int i = 0; i < n; i++) mot[i] = motion_of(bg_model_state_name(m, i));
  double lmax = 0;
  for (int j = 0; j < n; j++) lmax = fmax(lmax, hypot(re[j], im[j]));
  int k = 0, ispeed = -1;
  double best_speed = 0;
  for (int j = 0; j < n; j++) {
    int paired = im[j] != 0 && j + 1 < n;
    double mag = hypot(re[j], im[j]);
    int is_static = mag < STATIC_ABS || mag < STATIC_REL * lmax;
    ctba_mode *md = &out[k++];
    md->re = re[j];
    md->im = paired && !is_static ? fabs(im[j]) : 0;
    md->freq_hz = paired && !is_static ? mag / (2 * 3.14159265358979323846) : 0;
    md->zeta = is_static ? NAN : mag > 0 ? -re[j] / mag : 0;
    name_mode(m, vr, w, mot, n, j, paired, is_static, md->name, sizeof md->name);
    if (is_static) {
      /* the null space is degenerate: the one vector most aligned with forward motion is the
      ** free speed, the others are redundant displacements */
      double f = speed_fraction(m, vr, mot, n, j, paired);
      if (f > 0.5 && f > best_speed) best_speed = f, ispeed = k - 1;
    }
    if (paired) j++;
  }
  if (ispeed >= 0) snprintf(out[ispeed].name, sizeof out[ispeed].name, "static: free speed");
  *modes = out;
  *nmodes = k;
  out = NULL;
  rc = 0;
  goto done;
engine_error:
  snprintf(err, errlen, "%s", bg_model_errmsg(m));
done:
  bg_free(out);
  bg_free(mot);
  bg_free(x);
  return rc;
}

/* ---- the `ctba modes` command -------------------------------------------------------------- */

/* The static modes (zero eigenvalues: redundant displacements and the free speed) are one
** summary row; re, im and f_n with 4 significant digits, zeta with 3 decimals (it lies in 0 .. 1). */
static void print_table(FILE *f, double speed_kph, const ctba_mode *md, int nm) {
  int nstatic = 0;
  for (int k = 0; k < nm; k++) nstatic += !strncmp(md[k].name, "static:", 7);
  fprintf(f, "modes of the vehicle in straight running at %g km/h (each conjugate pair once)\n", speed_kph);
  fprintf(f, "  %-46s %12s %12s %10s %8s\n", "mode", "re [1/s]", "im [1/s]", "f_n [Hz]", "zeta");
  if (nstatic) {
    char l[96];
    snprintf(l, sizeof l, "%d zero eigenvalues: redundant displacements and the free speed", nstatic);
    fprintf(f, "  %s\n", l);
  }
  for (int k = 0; k < nm; k++) {
    if (!strncmp(md[k].name, "static:", 7)) continue;
    if (md[k].im > 0 && isfinite(md[k].zeta))
      fprintf(f, "  %-46s %#12.4g %#12.4g %#10.4g %8.3f\n", md[k].name, md[k].re, md[k].im, md[k].freq_hz, md[k].zeta);
    else
      fprintf(f, "  %-46s %#12.4g %12s %10s %8s\n", md[k].name, md[k].re, "-", "-", "-");
  }
}

/* JSON for one mode list (shared with the report through the same field names). */
void ctba_modes_json(bg_json *j, const ctba_mode *md, int nm) {
  bg_json_begin_array(j);
  for (int k = 0; k < nm; k++) {
    bg_json_begin_object(j);
    bg_json_key(j, "name");
    bg_json_string(j, md[k].name);
    bg_json_key(j, "re");
    bg_json_number(j, md[k].re);
    bg_json_key(j, "im");
    bg_json_number(j, md[k].im);
    bg_json_key(j, "freq_hz");
    bg_json_number(j, md[k].freq_hz);
    bg_json_key(j, "damping_ratio");
    bg_json_number(j, md[k].zeta);
    bg_json_end_object(j);
  }
  bg_json_end_array(j);
}

int ctba_cmd_modes(ctba_ctx *ctx, const ctba_args *a) {
  double speed = 65.0;
  for (int i = 0; i < a->nopt; i++) {
    char *end;
    speed = strtod(a->opt[i].arg, &end);
    if (end == a->opt[i].arg || *end || !(speed > 0)) {
      fprintf(stderr, "ctba: error: --speed needs a positive number of km/h, not '%s'\n", a->opt[i].arg);
      return 2;
    }
  }
  ctba_mode *md;
  int nm;
  char err[1024];
  if (ctba_modes_run(ctx, speed, &md, &nm, err, sizeof err)) {
    fprintf(stderr, "ctba: error: %s\n", err);
    return 1;
  }
  int rc = 0;
  if (ctx->json) {
    bg_json *j = bg_json_new_stream(stdout);
    if (!j) rc = 1;
    else {
      bg_json_begin_object(j);
      bg_json_key(j, "speed_kph");
      bg_json_number(j, speed);
      bg_json_key(j, "modes");
      ctba_modes_json(j, md, nm);
      bg_json_end_object(j);
      if (bg_json_finish(j)) {
        fprintf(stderr, "ctba: error: %s\n", bg_json_errmsg(j));
        rc = 1;
      }
      bg_json_free(&j);
    }
  } else {
    print_table(stdout, speed, md, nm);
  }
  bg_free(md);
  return rc;
}
