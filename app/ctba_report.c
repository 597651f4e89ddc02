/*
** ctba_report.c -- `ctba report`: the K&C suite, the step steer and the modes in one folder.
**
** Everything is computed first (five K&C tests on the rig, the ISO 7401 step steer on the road,
** the modes at the step-steer speed); only when all of it succeeded is the folder created and
** written, so a failed run leaves nothing behind.  The folder holds index.html (ctba_report
** builder: metric tables, figures by relative path, links to the data files), report.json (all
** metrics), and per test a CSV, a .mat and a figure.  Two kinds of reference stand next to the
** results: the typical twist-beam K&C ranges of shared/reference/vehicle-data.md (KC_RANGES,
** matched by "test.metric" patterns so the K&C module may name its metrics freely) with a flag
** when a value lies outside, and the linear single-track model computed here from the parameter
** set (wheelbase a + b + L_T, since b is CG to the trailing-arm bushing): K_us, r/delta, a_y,
** omega_n, zeta, and its ISO 7401 times from a small RK4 run of the same steering ramp.  The
** page opens with a provenance line (command line, given parameters, date) and marks with a
** footnote the values that need one: a negative longitudinal stiffness, a yaw-rate peak time
** when the overshoot is below 1 % (the JSON keeps every number as computed).
*/
#include "ctba.h"
#include "ctba_out.h"

#include <ctype.h>
#include <fnmatch.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#define PI 3.14159265358979323846
#define EMPTY_CELL "\xe2\x80\x93"   /* en dash: no value, no typical range */
#define PEAK_OVERSHOOT_MIN 1.0       /* % overshoot below which the peak time is ill-defined */

/* Typical twist-beam K&C values (vehicle-data.md): "test.metric" pattern, unit the range is in,
** lower and upper bound, note. */
static const struct {
  const char *pattern, *unit;
  double lo, hi;
  const char *note;
} KC_RANGES[] = {
    {"roll.*roll_steer*", "deg/deg", 0.03, 0.10, "understeer; bumped wheel toes in"},
    {"roll.*roll_camber*", "deg/deg", 0.5, 0.85, "to ground; 1.0 trailing arm, 0 rigid axle"},
    {"bump.*bump_steer*", "deg/m", -2.0, 2.0, "parallel bump, about 0"},
    {"lateral.*camber*", "deg/kN", 0.1, 0.3, "lateral-force camber compliance"},
    {"lateral.*steer*", "deg/kN", -0.15, -0.05, "oversteer; 0 to +0.03 with toe-correcting bushings"},
    /* the range is for the braked wheel; the other wheel's (cross) steer has none */
    {"brake_left.*steer*.left", "deg/kN", -0.08, -0.02, "toe-out under braking"},
    {"brake_right.*steer*.right", "deg/kN", -0.08, -0.02, "toe-out under braking"},
};
#define NRANGES (sizeof KC_RANGES / sizeof KC_RANGES[0])

static int find_range(const char *test_key, const char *metric) {
  char key[160];
  snprintf(key, sizeof key, "%s.%s", test_key, metric);
  for (size_t k = 0; k < NRANGES; k++)
    if (fnmatch(KC_RANGES[k].pattern, key, 0) == 0) return (int)k;
  return -1;
}

/* ---- the single-track reference ---------------------------------------------------------------- */

typedef struct {
  double L, K_us, K_us_deg_per_g, v_char_kph, r_gain, ay_gain, r_ss, ay_ss, wn, zeta;
  double resp_time, peak_time, overshoot_pct;
  bg_units *units;           /* the parameter set's, for the display units of the metrics */
} bicycle_ref;

static double P(const ctba_params *p, int id) { return ctba_params_get(p, id); }

/* Closed forms of vehicle-data.md, and the yaw-rate ISO times from an RK4 run of the linear
** model through the same steering ramp as the step steer. */
static void bicycle_reference(const ctba_params *p, const ctba_step_opts *o, bicycle_ref *r) {
  double m = P(p, CTBA_P_M_T), J = P(p, CTBA_P_J_Z), a = P(p, CTBA_P_A);
  double L = a + P(p, CTBA_P_B) + P(p, CTBA_P_L_T), b = L - a, g = P(p, CTBA_P_G);
  double Cf = 2 * P(p, CTBA_P_C_ALPHA_F), Cr = 2 * P(p, CTBA_P_C_ALPHA_R), u = o->speed_kph / 3.6;
  double d = o->steer_deg * PI / 180;
  memset(r, 0, sizeof *r);
  r->units = ctba_params_units(p);
  r->L = L;
  r->K_us = m / L * (b / Cf - a / Cr);
  r->K_us_deg_per_g = r->K_us * g * 180 / PI;
  r->v_char_kph = r->K_us > 0 ? sqrt(L / r->K_us) * 3.6 : NAN;
  r->r_gain = u / (L + r->K_us * u * u);
  r->ay_gain = u * r->r_gain;
  r->r_ss = r->r_gain * d;
  r->ay_ss = r->ay_gain * d;
  double wn2 = Cf * Cr * L * L / (m * J * u * u) + (b * Cr - a * Cf) / J;
  double twozw = (Cf + Cr) / (m * u) + (a * a * Cf + b * b * Cr) / (J * u);
  r->wn = wn2 > 0 ? sqrt(wn2) : NAN;
  r->zeta = wn2 > 0 ? twozw / (2 * r->wn) : NAN;
  r->resp_time = r->peak_time = r->overshoot_pct = NAN;
  if (!(u > 0)) return;
  const double h = 1e-3;
  size_t n = (size_t)(o->t_end_s / h) + 1;
  double *t = bg_malloc(2 * n * sizeof *t);
  if (!t) return;
  double *yr = t + n, v = 0, w = 0;
  for (size_t i = 0; i < n; i++) {
    double ti = (double)i * h;
    t[i] = ti;
    yr[i] = w;
    double s[2] = {v, w}, k[4][2];
    for (int st = 0; st < 4; st++) {
      double tt = ti + (st == 0 ? 0 : st == 3 ? h : h / 2);
      double frac = o->ramp_s > 0 ? (tt - o->t_step_s) / o->ramp_s : (tt >= o->t_step_s);
      double dl = d * fmin(fmax(frac, 0), 1);
      double vv = v, ww = w;
      if (st > 0) {
        double c = st == 3 ? h : h / 2;
        vv = s[0] + c * k[st - 1][0];
        ww = s[1] + c * k[st - 1][1];
      }
      double Fyf = Cf * (dl - (vv + a * ww) / u), Fyr = -Cr * (vv - b * ww) / u;
      k[st][0] = (Fyf + Fyr) / m - u * ww;
      k[st][1] = (a * Fyf - b * Fyr) / J;
    }
    v += h / 6 * (k[0][0] + 2 * k[1][0] + 2 * k[2][0] + k[3][0]);
    w += h / 6 * (k[0][1] + 2 * k[1][1] + 2 * k[2][1] + k[3][1]);
  }
  ctba_response resp;
  if (ctba_response_analyse(t, yr, n, o->t_step_s + o->ramp_s / 2, &resp) == 0) {
    r->resp_time = resp.response_time;
    r->peak_time = resp.peak_time;
    r->overshoot_pct = resp.overshoot_pct;
  }
  bg_free(t);
}

/* Reference value for a step-steer metric, in the metric's own display unit (NaN if none). */
static double step_reference(const bicycle_ref *r, const ctba_metric *mt) {
  static const struct {
    const char *pattern;
    int field;
    const char *si;
  } map[] = {
      {"*yaw*gain*", 0, "1/s"},          {"*lat*gain*", 1, "m/s^2"},
      {"*yaw*response_time*", 2, "s"},  {"*yaw*peak_time*", 3, "s"},
      {"*yaw*overshoot*", 4, "1"},      {"*yaw_rate*steady*", 5, "rad/s"},
      {"*steady*yaw*", 5, "rad/s"},     {"*yaw_rate_ss*", 5, "rad/s"},
      {"*lat_accel_ss*", 6, "m/s^2"},     {"*lat*accel*steady*", 6, "m/s^2"},
      {"*steady*lat*", 6, "m/s^2"},
  };
  for (size_t k = 0; k < sizeof map / sizeof map[0]; k++) {
    if (fnmatch(map[k].pattern, mt->name, 0)) continue;
    double v = NAN;
    switch (map[k].field) {
    case 0: v = r->r_gain; break;
    case 1: v = r->ay_gain; break;
    case 2: v = r->resp_time; break;
    case 3: v = r->peak_time; break;
    case 4: v = r->overshoot_pct; break;
    case 5: v = r->r_ss; break;
    default: v = r->ay_ss; break;
    }
    if (map[k].field == 4) return strstr(mt->unit, "%") || strstr(mt->name, "pct") ? v : v / 100;
    /* gains: per rad in SI; the unit says per deg or per rad */
    char unit[64];
    snprintf(unit, sizeof unit, "%s", mt->unit);
    double per = 1;
    if (map[k].field <= 1) {
      char *slash = strrchr(unit, '/');
      if (slash && !strcmp(slash, "/deg")) per = PI / 180, *slash = 0;
      else if (slash && !strcmp(slash, "/rad")) *slash = 0;
      if (!unit[0] || !strcmp(unit, "1/s") || !strcmp(unit, "deg/s")) {
        if (!strcmp(unit, "deg/s")) return v * per * 180 / PI;
        return v * per;
      }
    }
    double out;
    char err[128];
    if (bg_units_from_si(r->units, v * per, unit, &out, err, sizeof err) == 0) return out;
    return NAN;
  }
  return NAN;
}

/* ---- computation ------------------------------------------------------------------------------- */

typedef struct {
  ctba_kc_result kc[CTBA_KC_NTESTS];
  int nkc;
  ctba_step_opts so;
  ctba_step_result step;
  int have_step;
  ctba_mode *modes;
  int nmodes;
  bicycle_ref ref;
} report_data;

static void data_free(report_data *d) {
  for (int i = 0; i < d->nkc; i++) ctba_kc_result_free(&d->kc[i]);
  d->nkc = 0;
  if (d->have_step) ctba_step_result_free(&d->step);
  d->have_step = 0;
  bg_free(d->modes);
  d->modes = NULL;
}

static int compute(const ctba_ctx *ctx, report_data *d, ctba_progress *pr, char *err, size_t errlen) {
  memset(d, 0, sizeof *d);
  ctba_kc_test tests[CTBA_KC_NTESTS];
  for (int t = 0; t < CTBA_KC_NTESTS; t++) tests[t] = (ctba_kc_test)t;
  int rc = ctba_kc_run_tests(ctx, tests, CTBA_KC_NTESTS, 0, 1.0, d->kc, err, errlen);
  if (rc) return rc;
  d->nkc = CTBA_KC_NTESTS;
  if (pr) ctba_progress_update(pr, 0.4);
  ctba_step_opts_default(&d->so);
  memset(&d->step, 0, sizeof d->step);
  if ((rc = ctba_step_steer_run(ctx, &d->so, &d->step, err, errlen))) return rc;
  d->have_step = 1;
  if (pr) ctba_progress_update(pr, 0.9);
  if ((rc = ctba_modes_run(ctx, d->so.speed_kph, &d->modes, &d->nmodes, err, errlen))) return rc;
  bicycle_reference(ctx->params, &d->so, &d->ref);
  if (pr) ctba_progress_update(pr, 1.0);
  return 0;
}

/* ---- writing ----------------------------------------------------------------------------------- */

static const char *path_in(const char *dir, const char *name) {
  static char buf[4][4200];
  static int k;
  k = (k + 1) % 4;
  snprintf(buf[k], sizeof buf[k], "%s/%s", dir, name);
  return buf[k];
}

/* The .mat of one K&C test (CSV and figures come from ctba_kc_write). */
static int write_kc_mat(const ctba_kc_result *r, const char *dir, char *err, size_t errlen) {
  char name[128];
  snprintf(name, sizeof name, "kc_%s.mat", ctba_kc_test_key(r->test));
  return ctba_table_write_mat(r->curves, path_in(dir, name), err, errlen);
}

static int write_modes_csv(const report_data *d, const char *dir, char *err, size_t errlen) {
  ctba_table *t = ctba_table_new();
  if (!t) return BG_ENOMEM;
  static const char *cols[][2] = {{"re", "1/s"}, {"im", "1/s"}, {"freq", "Hz"}, {"damping_ratio", ""}};
  int rc = 0;
  for (size_t c = 0; c < 4 && !rc; c++) rc = ctba_table_add_column(t, cols[c][0], cols[c][1]);
  for (int k = 0; k < d->nmodes && !rc; k++) {
    double row[4] = {d->modes[k].re, d->modes[k].im, d->modes[k].freq_hz, d->modes[k].zeta};
    rc = ctba_table_append_row(t, row);
  }
  if (!rc) rc = ctba_table_write_csv(t, path_in(dir, "modes.csv"), err, errlen);
  ctba_table_free(&t);
  return rc;
}

static int write_json(const ctba_ctx *ctx, const report_data *d, const char *dir, char *err, size_t errlen) {
  bg_json *j = bg_json_new();
  if (!j) return BG_ENOMEM;
  bg_json_begin_object(j);
  bg_json_key(j, "kc");
  bg_json_begin_object(j);
  int rc = ctba_kc_write(ctx, d->kc, d->nkc, dir, NULL, j, NULL, err, errlen);
  bg_json_end_object(j);
  bg_json_key(j, "step_steer");
  bg_json_begin_object(j);
  if (!rc) rc = ctba_step_write(&d->step, dir, j, err, errlen);
  bg_json_end_object(j);
  if (rc) {
    bg_json_free(&j);
    return rc;
  }
  bg_json_key(j, "single_track_reference");
  bg_json_begin_object(j);
  const struct { const char *k; double v; } ref[] = {
      {"wheelbase_m", d->ref.L},          {"K_us_deg_per_g", d->ref.K_us_deg_per_g},
      {"characteristic_speed_kph", d->ref.v_char_kph}, {"yaw_rate_gain_per_s", d->ref.r_gain},
      {"yaw_rate_ss_deg_per_s", d->ref.r_ss * 180 / PI}, {"lat_accel_ss_m_per_s2", d->ref.ay_ss},
      {"omega_n_hz", d->ref.wn / (2 * PI)}, {"zeta", d->ref.zeta},
      {"yaw_response_time_s", d->ref.resp_time}, {"yaw_peak_time_s", d->ref.peak_time},
      {"yaw_overshoot_pct", d->ref.overshoot_pct},
  };
  for (size_t i = 0; i < sizeof ref / sizeof ref[0]; i++) {
    bg_json_key(j, ref[i].k);
    bg_json_number(j, ref[i].v);
  }
  bg_json_end_object(j);
  bg_json_key(j, "modes");
  bg_json_begin_array(j);
  for (int k = 0; k < d->nmodes; k++) {
    const ctba_mode *md = &d->modes[k];
    bg_json_begin_object(j);
    bg_json_key(j, "name");
    bg_json_string(j, md->name);
    bg_json_key(j, "re");
    bg_json_number(j, md->re);
    bg_json_key(j, "im");
    bg_json_number(j, md->im);
    bg_json_key(j, "freq_hz");
    bg_json_number(j, md->freq_hz);
    bg_json_key(j, "damping_ratio");
    bg_json_number(j, md->zeta);
    bg_json_end_object(j);
  }
  bg_json_end_array(j);
  bg_json_key(j, "params");
  bg_json_begin_object(j);
  int pos = 0;
  ctba_param_item it;
  while (ctba_params_next(ctx->params, &pos, &it)) {
    if (!it.set) continue;
    bg_json_key(j, it.name);
    bg_json_number(j, it.value);
  }
  bg_json_end_object(j);
  bg_json_end_object(j);
  rc = bg_json_write_file(j, path_in(dir, "report.json"), err, errlen);
  if (rc && err && !err[0]) snprintf(err, errlen, "report.json: %s", bg_json_errmsg(j));
  bg_json_free(&j);
  return rc;
}

static void fmt(char *buf, size_t n, double v) {
  if (isnan(v)) snprintf(buf, n, EMPTY_CELL);
  else snprintf(buf, n, "%.4g", v);
}

/* The command line of this process (/proc/self/cmdline, arguments joined by spaces, the
** program by its base name), or "ctba report" where the system does not provide it. */
static void command_line(char *buf, size_t n) {
  snprintf(buf, n, "ctba report");
  FILE *f = fopen("/proc/self/cmdline", "rb");
  if (!f) return;
  char raw[2048];
  size_t len = fread(raw, 1, sizeof raw - 1, f), pos = 0;
  fclose(f);
  if (!len) return;
  raw[len] = 0;
  buf[0] = 0;
  for (size_t i = 0; i < len && pos + 1 < n; i += strlen(raw + i) + 1) {
    const char *a = raw + i;
    if (i == 0) a += bg_cli_dirlen(a);
    int need_quote = !*a || strpbrk(a, " \t'\"") != NULL;
    int w = snprintf(buf + pos, n - pos, need_quote ? "%s'%s'" : "%s%s", pos ? " " : "", a);
    if (w < 0) break;
    pos += (size_t)w;
  }
  if (pos >= n) pos = n - 1;
  buf[pos] = 0;
}

/* The run's provenance: command, where the parameters came from, date (UTC; SOURCE_DATE_EPOCH
** when set, for reproducible reports). */
static void provenance(const ctba_ctx *ctx, char *buf, size_t n) {
  char cmd[1024], when[64] = "unknown date", given[1024] = "";
  command_line(cmd, sizeof cmd);
  time_t now = time(NULL);
  const char *sde = getenv("SOURCE_DATE_EPOCH");
  if (sde && *sde) {
    char *end;
    long long v = strtoll(sde, &end, 10);
    if (!*end && v >= 0) now = (time_t)v;
  }
  struct tm *tm = gmtime(&now);
  if (tm) strftime(when, sizeof when, "%Y-%m-%d %H:%M UTC", tm);
  int pos = 0, ngiven = 0;
  ctba_param_item it;
  size_t gl = 0;
  while (ctba_params_next(ctx->params, &pos, &it)) {
    if (!it.set || !it.is_explicit) continue;
    int w = snprintf(given + gl, sizeof given - gl, "%s%s = %.6g %s", ngiven ? ", " : "", it.name, it.value, it.unit);
    ngiven++;
    if (w < 0 || (size_t)w >= sizeof given - gl) {
      snprintf(given + (sizeof given > 5 ? sizeof given - 5 : 0), 5, "...");
      gl = sizeof given - 1;
      break;
    }
    gl += (size_t)w;
  }
  if (!ngiven)
    snprintf(buf, n, "Produced by \"%s\" on %s. Parameters: the built-in defaults (no --params file, no --set).",
             cmd, when);
  else
    snprintf(buf, n, "Produced by \"%s\" on %s. Parameters: the built-in defaults with %d value%s given by --params "
             "or --set (SI): %s.", cmd, when, ngiven, ngiven > 1 ? "s" : "", given);
}

/* Caption of the figure of a K&C test. */
static const char *kc_caption(ctba_kc_test t) {
  switch (t) {
    case CTBA_KC_BUMP: return "Bump test: rear toe and camber (to the body) vs wheel-centre travel, both wheels together";
    case CTBA_KC_ROLL: return "Roll test: rear toe, camber to the body and camber to ground vs body roll angle";
    case CTBA_KC_LATERAL: return "Lateral test: rear toe and camber vs total lateral force at the contact patches";
    case CTBA_KC_BRAKE_LEFT: return "Brake test, left wheel: rear toe and camber vs braking force B = -F_x at the left patch";
    case CTBA_KC_BRAKE_RIGHT: return "Brake test, right wheel: rear toe and camber vs braking force B = -F_x at the right patch";
    default: return "K&C test";
  }
}

/* The K&C section's tables, figures and links, one test after another. */
static void html_kc(ctba_report *r, const report_data *d) {
  char a[64], b[64], buf[2048];
  int long_note = 0;
  for (int t = 0; t < d->nkc; t++) {
    const ctba_kc_result *k = &d->kc[t];
    const char *hdr[] = {"metric", "value", "unit", "typical twist beam", "check"};
    int brake = k->test == CTBA_KC_BRAKE_LEFT || k->test == CTBA_KC_BRAKE_RIGHT, noted = 0;
    snprintf(buf, sizeof buf, "%s test", ctba_kc_test_name(k->test));
    ctba_report_table_begin(r, buf, 5, hdr);
    for (int i = 0; i < k->nmetrics; i++) {
      const ctba_metric *mt = &k->metrics[i];
      int q = find_range(ctba_kc_test_key(k->test), mt->name);
      fmt(a, sizeof a, mt->value);
      if (brake && !strcmp(mt->name, "longitudinal_stiffness_N_per_mm") && mt->value < 0) {
        size_t len = strlen(a);
        snprintf(a + len, sizeof a - len, " \xe2\x80\xa0");   /* dagger: see the note below */
        noted = 1;
      }
      const char *flag = EMPTY_CELL;
      snprintf(b, sizeof b, EMPTY_CELL);
      if (q >= 0) {
        snprintf(b, sizeof b, "%g to %g %s", KC_RANGES[q].lo, KC_RANGES[q].hi, KC_RANGES[q].unit);
        if (strcmp(mt->unit, KC_RANGES[q].unit)) flag = "unit differs";
        else flag = (mt->value < KC_RANGES[q].lo || mt->value > KC_RANGES[q].hi) ? "OUTSIDE" : "ok";
      }
      const char *cells[] = {mt->label[0] ? mt->label : mt->name, a, mt->unit, b, flag};
      ctba_report_table_row(r, cells);
    }
    ctba_report_table_end(r);
    if (noted && !long_note) {
      ctba_report_paragraph(r, "\xe2\x80\xa0 Negative longitudinal stiffness: under a braking force the wheel "
                               "centre moves forward, not back. The trailing arm turns about its bushing and the "
                               "wheel centre follows the arm's arc, which at the design position runs forward; the "
                               "model's bushings have no fore-aft compliance (as in the paper), so this arc motion "
                               "is the wheel centre's only fore-aft motion. On a real axle the bushings' fore-aft "
                               "compliance adds a rearward motion that this model does not have.");
      long_note = 1;
    }
    snprintf(buf, sizeof buf, "kc_%s.png", ctba_kc_test_key(k->test));
    ctba_report_image(r, buf, kc_caption(k->test));
    for (int x = 0; x < 3; x++) {
      static const char *const ext[] = {"csv", "mat", "svg"};
      snprintf(buf, sizeof buf, "kc_%s.%s", ctba_kc_test_key(k->test), ext[x]);
      ctba_report_link(r, buf, NULL);
    }
  }
}

/* The ISO 7401 metrics beside the single-track reference, and the reference's own figures. */
static void html_step_tables(ctba_report *r, const report_data *d) {
  char a[64], b[64], buf[2048];
  /* the peak response time means little when the response barely overshoots: marked, not
  ** dropped (the JSON keeps the number) */
  double os = ctba_step_metric(&d->step, "yaw_rate_overshoot_pct");
  int flat = !(os >= PEAK_OVERSHOOT_MIN), flat_ref = !(d->ref.overshoot_pct >= PEAK_OVERSHOOT_MIN);
  const char *hdr[] = {"metric", "value", "unit", "single-track reference"};
  ctba_report_table_begin(r, "ISO 7401 metrics", 4, hdr);
  for (int i = 0; i < d->step.nmetrics; i++) {
    const ctba_metric *mt = &d->step.metrics[i];
    int peak = !strcmp(mt->name, "yaw_rate_peak_time_s");
    fmt(a, sizeof a, mt->value);
    fmt(b, sizeof b, step_reference(&d->ref, mt));
    if (peak && flat && isfinite(mt->value)) strncat(a, " *", sizeof a - strlen(a) - 1);
    if (peak && flat_ref && isfinite(step_reference(&d->ref, mt))) strncat(b, " *", sizeof b - strlen(b) - 1);
    const char *cells[] = {mt->label[0] ? mt->label : mt->name, a, mt->unit, b};
    ctba_report_table_row(r, cells);
  }
  ctba_report_table_end(r);
  if (flat || flat_ref) {
    char which[128];
    if (flat && flat_ref)
      snprintf(which, sizeof which, "vehicle %.2g %%, single-track reference %.2g %%", os, d->ref.overshoot_pct);
    else if (flat)
      snprintf(which, sizeof which, "vehicle %.2g %%", os);
    else
      snprintf(which, sizeof which, "single-track reference %.2g %%", d->ref.overshoot_pct);
    snprintf(buf, sizeof buf, "* The yaw-rate overshoot is below %g %% (%s): the response approaches its steady "
             "value almost monotonically, the peak is flat and its time is ill-defined (a small change of the "
             "run moves it a long way). The number is kept in report.json.", PEAK_OVERSHOOT_MIN, which);
    ctba_report_paragraph(r, buf);
  }
  const char *h2[] = {"single-track quantity", "value", "unit"};
  ctba_report_table_begin(r, "single-track model", 3, h2);
  const struct { const char *l; double v; const char *u; } rows[] = {
      {"understeer gradient K_us", d->ref.K_us_deg_per_g, "deg/g"},
      {"characteristic speed", d->ref.v_char_kph, "km/h"},
      {"yaw-rate gain r/delta", d->ref.r_gain, "1/s"},
      {"steady yaw rate", d->ref.r_ss * 180 / PI, "deg/s"},
      {"steady lateral acceleration a_y", d->ref.ay_ss, "m/s^2"},
      {"natural frequency omega_n", d->ref.wn / (2 * PI), "Hz"},
      {"damping ratio zeta", d->ref.zeta, EMPTY_CELL},
      {"yaw-rate response time", d->ref.resp_time, "s"},
      {"yaw-rate peak response time", d->ref.peak_time, "s"},
      {"yaw-rate overshoot", d->ref.overshoot_pct, "%"},
  };
  for (size_t i = 0; i < sizeof rows / sizeof rows[0]; i++) {
    fmt(a, sizeof a, rows[i].v);
    if (i == 8 && flat_ref && isfinite(rows[i].v)) strncat(a, " *", sizeof a - strlen(a) - 1);
    const char *cells[] = {rows[i].l, a, rows[i].u};
    ctba_report_table_row(r, cells);
  }
  ctba_report_table_end(r);
}

static void html_step(ctba_report *r, const report_data *d) {
  char buf[2048];
  snprintf(buf, sizeof buf, "%g km/h, %g deg front road-wheel step, ramp %g s starting at %g s. Reference: the "
           "linear single-track model from the same parameters (wheelbase a + b + L_T = %.3f m, axle "
           "cornering stiffnesses 2 C_alpha), which ignores roll, compliance steer and load transfer.",
           d->so.speed_kph, d->so.steer_deg, d->so.ramp_s, d->so.t_step_s, d->ref.L);
  ctba_report_paragraph(r, buf);
  html_step_tables(r, d);
  snprintf(buf, sizeof buf, "Step steer %g deg at %g km/h: steering input, yaw rate, lateral acceleration, forward "
           "speed, sideslip, body roll, rear toe and rear camber vs time", d->so.steer_deg, d->so.speed_kph);
  ctba_report_image(r, "step_steer.png", buf);
  snprintf(buf, sizeof buf, "Step steer %g deg at %g km/h: tyre lateral forces (rear wheels, front axle) and tyre "
           "normal loads of the four wheels vs time", d->so.steer_deg, d->so.speed_kph);
  ctba_report_image(r, "step_steer_tyres.png", buf);
  ctba_report_link(r, "step_steer.csv", NULL);
  ctba_report_link(r, "step_steer.mat", NULL);
  ctba_report_link(r, "step_steer.svg", NULL);
  ctba_report_link(r, "step_steer_tyres.svg", NULL);
}

static void html_modes(ctba_report *r, const report_data *d) {
  char a[64], b[64], c[64], e[64], buf[2048];
  snprintf(buf, sizeof buf, "Eigenvalues of the vehicle linearised in straight running at %g km/h; each conjugate "
           "pair once. A mode is named by the motion that holds most of its kinetic energy; \"in phase\" is the "
           "left/right mirror-symmetric motion (both wheels up, both cambers top-out), \"anti-phase\" the "
           "antisymmetric one. f_n = |lambda|/(2 pi), zeta = -Re(lambda)/|lambda|.", d->so.speed_kph);
  ctba_report_paragraph(r, buf);
  {
    const char *hdr[] = {"mode", "re [1/s]", "im [1/s]", "f_n [Hz]", "zeta"};
    ctba_report_table_begin(r, "modes", 5, hdr);
    int nstatic = 0;
    for (int k = 0; k < d->nmodes; k++) nstatic += !strncmp(d->modes[k].name, "static:", 7);
    if (nstatic) {
      snprintf(buf, sizeof buf, "%d zero eigenvalues: redundant displacements and the free speed", nstatic);
      const char *cells[] = {buf, "0", EMPTY_CELL, EMPTY_CELL, EMPTY_CELL};
      ctba_report_table_row(r, cells);
    }
    for (int k = 0; k < d->nmodes; k++) {
      const ctba_mode *md = &d->modes[k];
      if (!strncmp(md->name, "static:", 7)) continue;
      snprintf(a, sizeof a, "%#.4g", md->re);
      snprintf(b, sizeof b, md->im > 0 ? "%#.4g" : EMPTY_CELL, md->im);
      snprintf(c, sizeof c, md->im > 0 ? "%#.4g" : EMPTY_CELL, md->freq_hz);
      snprintf(e, sizeof e, md->im > 0 ? "%.3f" : EMPTY_CELL, md->zeta);
      const char *cells[] = {md->name, a, b, c, e};
      ctba_report_table_row(r, cells);
    }
    ctba_report_table_end(r);
  }
}

static void html_params(ctba_report *r, const ctba_ctx *ctx) {
  {
    const char *hdr[] = {"name", "value (SI)", "unit", "meaning", "origin"};
    ctba_report_table_begin(r, "parameters", 5, hdr);
    int pos = 0;
    ctba_param_item it;
    while (ctba_params_next(ctx->params, &pos, &it)) {
      if (!it.set) continue;
      char v[96];
      if (!strcmp(it.unit, "rad")) snprintf(v, sizeof v, "%.6g (%.4g deg)", it.value, it.value * 180 / PI);
      else snprintf(v, sizeof v, "%.6g", it.value);
      const char *cells[] = {it.name, v, it.unit[0] && strcmp(it.unit, "1") ? it.unit : EMPTY_CELL, it.meaning,
                             it.derived ? "derived" : it.is_explicit ? "given" : "default"};
      ctba_report_table_row(r, cells);
    }
    ctba_report_table_end(r);
  }
}

static int write_html(const ctba_ctx *ctx, const report_data *d, const char *dir, char *err, size_t errlen) {
  ctba_report *r = ctba_report_new("CTBA vehicle report: K&C, step steer, modes");
  if (!r) return BG_ENOMEM;
  char buf[2048];
  ctba_report_paragraph(r, "K&C suite on the rig (body clamped, quasi-static), ISO 7401 step steer on the road, "
                           "and the natural modes in straight running, for the parameter set listed at the end. "
                           "Sign conventions: toe-in, camber top-out and left turn positive (the model description "
                           "in the ctba documentation, docs/model.md in the source tree).");
  provenance(ctx, buf, sizeof buf);
  ctba_report_paragraph(r, buf);
  ctba_report_section(r, "Kinematics and compliance");
  ctba_report_paragraph(r, "The results are slopes at the design position: the rig linearises the arm kinematics "
                           "(swing = 0), so each curve is a straight line and each metric is its least-squares slope "
                           "over the load range. Slopes that are zero to round-off (below 1e-9 of the test's largest "
                           "toe or camber over the load range) are shown as 0. Metric definitions: the K&C "
                           "description in the ctba documentation (docs/kc.md in the source tree).");
  html_kc(r, d);
  ctba_report_link(r, "kc.json", "kc.json (K&C metrics and fit ranges)");
  ctba_report_section(r, "Step steer (ISO 7401)");
  html_step(r, d);
  ctba_report_section(r, "Modes");
  html_modes(r, d);
  ctba_report_link(r, "modes.csv", "modes.csv (every eigenvalue, zero ones included)");
  ctba_report_section(r, "Parameter set");
  html_params(r, ctx);
  ctba_report_section(r, "Data files");
  ctba_report_link(r, "report.json", "report.json (all metrics)");
  ctba_report_link(r, "kc.json", "kc.json (K&C metrics and fit ranges)");
  int rc = ctba_report_write(r, path_in(dir, "index.html"), err, errlen);
  ctba_report_free(&r);
  return rc;
}

/* A dozen key numbers on stdout. */
static void print_summary(const report_data *d, const char *dir) {
  printf("report written to %s/index.html (data: %s/report.json)\n", dir, dir);
  printf("  %-62s %12s  %s\n", "key result", "value", "unit");
  for (size_t q = 0; q < NRANGES; q++)
    for (int t = 0; t < d->nkc; t++)
      for (int i = 0; i < d->kc[t].nmetrics; i++) {
        const ctba_metric *mt = &d->kc[t].metrics[i];
        if (find_range(ctba_kc_test_key(d->kc[t].test), mt->name) != (int)q) continue;
        char l[192];
        snprintf(l, sizeof l, "%s: %s", ctba_kc_test_name(d->kc[t].test), mt->label[0] ? mt->label : mt->name);
        printf("  %-62.62s %12.4g  %s\n", l, mt->value, mt->unit);
        t = d->nkc - 1;
        break;
      }
  for (int i = 0; i < d->step.nmetrics && i < 4; i++)
    printf("  %-62.62s %12.4g  %s\n", d->step.metrics[i].label[0] ? d->step.metrics[i].label : d->step.metrics[i].name,
           d->step.metrics[i].value, d->step.metrics[i].unit);
  /* the first mode of each kind, under the same full name as in the HTML and `ctba modes` */
  static const char *names[] = {"body bounce", "roll", "yaw/sideslip", "wheel hop front", "wheel hop rear"};
  for (size_t k = 0; k < sizeof names / sizeof names[0]; k++)
    for (int i = 0; i < d->nmodes; i++)
      if (d->modes[i].im > 0 && !strncmp(d->modes[i].name, names[k], strlen(names[k]))) {
        char l[128];
        snprintf(l, sizeof l, "mode: %s (zeta %.2f)", d->modes[i].name, d->modes[i].zeta);
        printf("  %-62s %#12.4g  Hz\n", l, d->modes[i].freq_hz);
        break;
      }
}

int ctba_cmd_report(ctba_ctx *ctx, const ctba_args *a) {
  (void)a;
  const char *dir = ctx->out_dir ? ctx->out_dir : "ctba-report";
  char err[2048] = "";
  report_data d;
  ctba_progress pr;
  ctba_progress_begin(&pr, ctx->quiet ? NULL : stderr, "report");
  int rc = compute(ctx, &d, ctx->quiet ? NULL : &pr, err, sizeof err);
  ctba_progress_end(&pr);
  if (rc) {
    fprintf(stderr, "ctba: error: %s\n", err);
    data_free(&d);
    return 1;
  }
  rc = bg_cli_mkdir_p(dir, err, sizeof err);
  for (int t = 0; t < d.nkc && !rc; t++) rc = write_kc_mat(&d.kc[t], dir, err, sizeof err);
  if (!rc) rc = write_modes_csv(&d, dir, err, sizeof err);
  if (!rc) rc = write_json(ctx, &d, dir, err, sizeof err);
  if (!rc) rc = write_html(ctx, &d, dir, err, sizeof err);
  if (rc) {
    fprintf(stderr, "ctba: error: %s\n", err[0] ? err : bg_status_string(rc));
    data_free(&d);
    return 1;
  }
  print_summary(&d, dir);
  data_free(&d);
  return 0;
}
