/*
** ctba_serve_json.c -- the JSON of `ctba serve`: requests read with jansson, answers written
** through the project's JSON layer (bg_json), the parameter catalogue the page is built from.
**
** A request body is parsed whole (json_loadb, duplicate keys refused) and checked member by
** member; every refusal names the member at fault ("params.k_ty", "analyses[1]",
** "options.step-steer.speed_kph").  A parameter override becomes the one-line text
** "NAME=VALUE" read by the parameter set's own reader, as --set is: a JSON number is the SI
** value, a string is "VALUE [UNIT]" ("39 kN m^2").  Answers carry, per analysis, the members of
** the matching --json output (the K&C writer and ctba_step_json / ctba_modes_json write them,
** so what those gain the page gains), the curves (every column of the result's table, column by
** column), and "metric_list": each metric with its label, unit, value and typical range, read
** from the result itself.  Warnings: what the results say (a step steer that did not settle)
** and every metric outside its typical twist-beam range.
**
** The parameter catalogue (GET /api/params) is the parameter table (ctba_params.h) plus, for
** the parameters an engineer tunes, a display unit and the span of the page's slider
** (SERVE_TUNE_LIST below).  A span is where the slider goes, not a validity limit: the number
** field beside it takes any value the parameter set accepts.
*/
#include "ctba_kc.h"
#include "ctba_serve.h"

#include <errno.h>
#include <jansson.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

/* Tuned parameters: name, display unit, slider span in that unit, logarithmic slider.  The
** spans bracket the default vehicle (docs/parameters.md) by the class's spread: bushing rates a
** decade either way (no public numbers, vehicle-data.md), beam bending 5 - 200 kN m^2, springs
** and tyres from soft to sporty C-segment values, geometry within what the parameter set can
** build (L_1 < L_T, L_0 < w2, L_b < 2 w2). */
#define SERVE_TUNE_LIST(X)                                                                       \
  X("k_tx", "N m/deg", 150, 15000, 1) X("k_ty", "N m/deg", 150, 15000, 1)                        \
  X("b_tx", "N m s/rad", 0, 2000, 0) X("b_ty", "N m s/rad", 0, 2000, 0)                          \
  X("k_trb", "N m/rad", 100, 10000, 1) X("EI_p", "kN m^2", 5, 200, 1) X("EI_s", "kN m^2", 5, 200, 1) \
  X("k_sf", "N/mm", 10, 60, 0) X("k_sr", "N/mm", 10, 60, 0) X("b_sf", "N s/m", 200, 5000, 0)      \
  X("b_sr", "N s/m", 200, 5000, 0) X("k_trbf", "kN m/rad", 0, 50, 0)                             \
  X("L_T", "mm", 350, 600, 0) X("L_1", "mm", 80, 300, 0) X("L_0", "mm", 20, 250, 0)               \
  X("theta_0", "deg", -5, 20, 0) X("L_b", "m", 1.0, 1.5, 0) X("w2", "m", 0.65, 0.9, 0)             \
  X("C_alpha_f", "kN/rad", 25, 120, 0) X("C_alpha_r", "kN/rad", 25, 120, 0)                      \
  X("k_t", "kN/m", 100, 400, 0) X("mu", "1", 5, 40, 0)                                           \
  X("m_t", "kg", 1000, 2200, 0) X("m_us", "kg", 15, 60, 0) X("J_x", "kg m^2", 250, 800, 0)        \
  X("J_z", "kg m^2", 1500, 4500, 0) X("a", "m", 0.8, 1.6, 0) X("b", "m", 0.8, 1.6, 0)             \
  X("h_g", "m", 0.1, 0.45, 0)

typedef struct {
  const char *name, *unit;
  double lo, hi;
  int log;
} serve_tune;
static const serve_tune tunes[] = {
#define X(n, u, lo, hi, lg) {n, u, lo, hi, lg},
    SERVE_TUNE_LIST(X)
#undef X
};
#define NTUNES ((int)(sizeof tunes / sizeof tunes[0]))

/* Server limits on one request, so that no request holds a thread for long. */
#define MAX_KC_STEPS 1000
#define MAX_T_END 60.0
#define MAX_VALUE_LEN 256

struct ctba_serve_run {
  ctba_eval_req req;
  char *set_text[CTBA_EVAL_MAX_SETS], *set_field[CTBA_EVAL_MAX_SETS];
  char *file_text, *file_name;
  char *meas_text, *meas_name;
  int curves;                     /* 0: none, 1: every column, 2: the abscissa and those named */
  json_t *curve_names;            /* for 2: an array of strings */
};

const ctba_eval_req *ctba_serve_run_req(const ctba_serve_run *r) { return r ? &r->req : NULL; }

void ctba_serve_run_free(ctba_serve_run **rp) {
  if (!rp || !*rp) return;
  ctba_serve_run *r = *rp;
  for (int i = 0; i < r->req.nsets; i++) {
    bg_free(r->set_text[i]);
    bg_free(r->set_field[i]);
  }
  bg_free(r->file_text);
  bg_free(r->file_name);
  bg_free(r->meas_text);
  bg_free(r->meas_name);
  json_decref(r->curve_names);
  bg_free(r);
  *rp = NULL;
}

/* ---- reading a request ------------------------------------------------------------------------- */

typedef struct {
  char *err, *field;
  size_t errlen, fieldlen;
} rd;

static int bad(rd *d, const char *field, const char *fmt, ...) BG_CLI_PRINTF(3, 4);
static int bad(rd *d, const char *field, const char *fmt, ...) {
  char msg[512];
  va_list ap;
  va_start(ap, fmt);
  vsnprintf(msg, sizeof msg, fmt, ap);
  va_end(ap);
  if (field && *field) snprintf(d->err, d->errlen, "%s: %s", field, msg);
  else snprintf(d->err, d->errlen, "%s", msg);
  snprintf(d->field, d->fieldlen, "%s", field ? field : "");
  return BG_EARG;
}

static char *dup_str(const char *s, size_t n) { return bg_strndup(s, n); }

/* A string of at most max bytes without control characters (one line of text). */
static int one_line(rd *d, const char *field, json_t *v, size_t max, const char **s) {
  if (!json_is_string(v)) return bad(d, field, "expected a string");
  *s = json_string_value(v);
  size_t n = json_string_length(v);
  if (n > max) return bad(d, field, "longer than %zu characters", max);
  for (size_t i = 0; i < n; i++)
    if ((unsigned char)(*s)[i] < 0x20 || (*s)[i] == 0x7f) return bad(d, field, "control character at position %zu", i + 1);
  return 0;
}

/* params: {NAME: number | "VALUE [UNIT]"} -> "NAME=VALUE" texts named "params.NAME". */
static int read_params(rd *d, json_t *params, ctba_serve_run *r) {
  if (!json_is_object(params)) return bad(d, "params", "expected an object of NAME: value");
  const char *key;
  json_t *v;
  json_object_foreach(params, key, v) {
    char field[96], text[MAX_VALUE_LEN + 96];
    snprintf(field, sizeof field, "params.%.80s", key);
    size_t kl = strlen(key);
    int ident = kl > 0 && kl < 64 && (key[0] == '_' || ((key[0] | 32) >= 'a' && (key[0] | 32) <= 'z'));
    for (size_t i = 1; ident && i < kl; i++)
      ident = key[i] == '_' || (key[i] >= '0' && key[i] <= '9') || ((key[i] | 32) >= 'a' && (key[i] | 32) <= 'z');
    if (!ident) return bad(d, "params", "'%.80s' is not a parameter name", key);
    if (r->req.nsets == CTBA_EVAL_MAX_SETS) return bad(d, "params", "more than %d parameters", CTBA_EVAL_MAX_SETS);
    if (json_is_integer(v)) {
      snprintf(text, sizeof text, "%s=%lld", key, (long long)json_integer_value(v));
    } else if (json_is_real(v)) {
      snprintf(text, sizeof text, "%s=%.17g", key, json_real_value(v));
    } else if (json_is_string(v)) {
      const char *s;
      int rc = one_line(d, field, v, MAX_VALUE_LEN, &s);
      if (rc) return rc;
      if (!s[strspn(s, " \t")]) return bad(d, field, "empty value (expected a number, with a unit or not)");
      snprintf(text, sizeof text, "%s=%s", key, s);
    } else {
      return bad(d, field, "expected a number (SI) or a string \"VALUE UNIT\"");
    }
    int i = r->req.nsets;
    if (!(r->set_text[i] = bg_strdup(text)) || !(r->set_field[i] = bg_strdup(field))) {
      bg_free(r->set_text[i]);
      return bad(d, "", "out of memory");
    }
    r->req.sets[i] = r->set_text[i];
    r->req.set_names[i] = r->set_field[i];
    r->req.nsets++;
  }
  return 0;
}

/* {"name": "...", "text": "..."}: a file given by its content. */
static int read_file_member(rd *d, const char *field, json_t *v, const char *def_name, char **name, char **text) {
  if (!json_is_object(v)) return bad(d, field, "expected {\"name\": ..., \"text\": ...}");
  char f[64];
  const char *key;
  json_t *m;
  json_object_foreach(v, key, m) if (strcmp(key, "name") && strcmp(key, "text"))
    return snprintf(f, sizeof f, "%s.%.40s", field, key), bad(d, f, "unknown member (expected name, text)");
  json_t *t = json_object_get(v, "text"), *n = json_object_get(v, "name");
  snprintf(f, sizeof f, "%s.text", field);
  if (!json_is_string(t)) return bad(d, f, "expected the file's text as a string");
  if (memchr(json_string_value(t), 0, json_string_length(t))) return bad(d, f, "NUL character in the text");
  /* the name is used in messages and as a file name: a plain base name */
  char clean[65];
  const char *s = def_name;
  if (n) {
    snprintf(f, sizeof f, "%s.name", field);
    int rc = one_line(d, f, n, 200, &s);
    if (rc) return rc;
    const char *slash = strrchr(s, '/');
    if (slash) s = slash + 1;
  }
  size_t k = 0;
  for (; *s && k < 64; s++) {
    char c = *s;
    clean[k++] = (c >= '0' && c <= '9') || ((c | 32) >= 'a' && (c | 32) <= 'z') || c == '.' || c == '-' || c == '_' ? c : '_';
  }
  clean[k] = 0;
  if (!k || clean[0] == '.') snprintf(clean, sizeof clean, "%s", def_name);
  if (!(*name = bg_strdup(clean)) || !(*text = dup_str(json_string_value(t), json_string_length(t))))
    return bad(d, "", "out of memory");
  return 0;
}

static int read_analyses(rd *d, json_t *a, ctba_serve_run *r) {
  if (!json_is_array(a)) return bad(d, "analyses", "expected an array of names (kc, step-steer, modes)");
  size_t i;
  json_t *v;
  json_array_foreach(a, i, v) {
    char f[32];
    snprintf(f, sizeof f, "analyses[%zu]", i);
    if (!json_is_string(v)) return bad(d, f, "expected a string (kc, step-steer, modes)");
    int b;
    for (b = 0; b < CTBA_EVAL_NANALYSES; b++)
      if (!strcmp(json_string_value(v), ctba_eval_analysis_name(b))) break;
    if (b == CTBA_EVAL_NANALYSES) {
      const char *names[CTBA_EVAL_NANALYSES];
      for (int k = 0; k < CTBA_EVAL_NANALYSES; k++) names[k] = ctba_eval_analysis_name(k);
      const char *near = bg_cli_closest(json_string_value(v), names, CTBA_EVAL_NANALYSES);
      return bad(d, f, "unknown analysis '%.60s'%s%s%s (expected kc, step-steer, modes)", json_string_value(v),
                 near ? " (did you mean '" : "", near ? near : "", near ? "'?)" : "");
    }
    r->req.analyses |= 1u << b;
  }
  return 0;
}

/* A number member within [lo, hi] (inclusive), or absent. */
static int opt_num(rd *d, json_t *o, const char *prefix, const char *key, double lo, double hi, double *dst) {
  json_t *v = json_object_get(o, key);
  char f[96];
  snprintf(f, sizeof f, "%s.%s", prefix, key);
  if (!v) return 0;
  if (!json_is_number(v)) return bad(d, f, "expected a number");
  double x = json_number_value(v);
  if (!(x >= lo && x <= hi)) return bad(d, f, "%g is outside [%g, %g]", x, lo, hi);
  *dst = x;
  return 0;
}

static int only_keys(rd *d, json_t *o, const char *prefix, const char *const *keys) {
  const char *key;
  json_t *v;
  json_object_foreach(o, key, v) {
    int k = 0;
    while (keys[k] && strcmp(keys[k], key)) k++;
    if (!keys[k]) {
      char f[96], list[256] = "";
      size_t n = 0;
      for (k = 0; keys[k]; k++) n += (size_t)snprintf(list + n, sizeof list - n, "%s%s", k ? ", " : "", keys[k]);
      snprintf(f, sizeof f, "%s%s%.40s", prefix, *prefix ? "." : "", key);
      const char *near = bg_cli_closest(key, keys, k);
      return bad(d, f, "unknown member%s%s%s (expected %s)", near ? " (did you mean '" : "", near ? near : "",
                 near ? "'?)" : "", list);
    }
  }
  return 0;
}

/* options: {"kc": {"steps"}, "step-steer": {...}, "modes": {"speed_kph"}} */
static int read_options(rd *d, json_t *o, ctba_serve_run *r) {
  static const char *const top[] = {"kc", "step-steer", "modes", NULL};
  static const char *const kc[] = {"steps", NULL};
  static const char *const st[] = {"speed_kph", "steer_deg", "ramp_s", "t_step_s", "t_end_s", "speed_gain", "dt_s", NULL};
  static const char *const md[] = {"speed_kph", NULL};
  if (!json_is_object(o)) return bad(d, "options", "expected an object");
  int rc = only_keys(d, o, "options", top);
  json_t *v;
  if (!rc && (v = json_object_get(o, "kc"))) {
    if (!json_is_object(v)) return bad(d, "options.kc", "expected an object");
    if ((rc = only_keys(d, v, "options.kc", kc))) return rc;
    json_t *s = json_object_get(v, "steps");
    if (s && (!json_is_integer(s) || json_integer_value(s) < 2 || json_integer_value(s) > MAX_KC_STEPS))
      return bad(d, "options.kc.steps", "expected an integer from 2 to %d", MAX_KC_STEPS);
    if (s) r->req.kc_steps = (int)json_integer_value(s);
  }
  if (!rc && (v = json_object_get(o, "step-steer"))) {
    const char *p = "options.step-steer";
    ctba_step_opts *so = &r->req.step;
    if (!json_is_object(v)) return bad(d, p, "expected an object");
    if ((rc = only_keys(d, v, p, st)) || (rc = opt_num(d, v, p, "speed_kph", 1, 300, &so->speed_kph)) ||
        (rc = opt_num(d, v, p, "steer_deg", -30, 30, &so->steer_deg)) || (rc = opt_num(d, v, p, "ramp_s", 0, 5, &so->ramp_s)) ||
        (rc = opt_num(d, v, p, "t_step_s", 0, 10, &so->t_step_s)) ||
        (rc = opt_num(d, v, p, "t_end_s", 0, MAX_T_END, &so->t_end_s)) ||
        (rc = opt_num(d, v, p, "speed_gain", 0, 1e6, &so->speed_gain)) || (rc = opt_num(d, v, p, "dt_s", 0.001, 1, &so->dt_out_s)))
      return rc;
    if (so->steer_deg == 0) return bad(d, "options.step-steer.steer_deg", "the steer must not be 0");
    if (!(so->t_end_s > so->t_step_s + so->ramp_s + 0.5))
      return bad(d, "options.step-steer.t_end_s", "the run must end more than 0.5 s after the ramp (t_end_s > t_step_s + ramp_s + 0.5)");
  }
  if (!rc && (v = json_object_get(o, "modes"))) {
    if (!json_is_object(v)) return bad(d, "options.modes", "expected an object");
    if ((rc = only_keys(d, v, "options.modes", md)) || (rc = opt_num(d, v, "options.modes", "speed_kph", 1, 300, &r->req.modes_speed_kph)))
      return rc;
  }
  return rc;
}

ctba_serve_run *ctba_serve_run_parse(const char *body, size_t len, const char *kind, char *err, size_t errlen,
                                     char *field, size_t fieldlen) {
  static const char *const run_keys[] = {"params", "file", "analyses", "options", "curves", "measured", NULL};
  static const char *const design_keys[] = {"params", "file", NULL};
  rd d = {err, field, errlen, fieldlen};
  int run = !strcmp(kind, "run");
  json_error_t je;
  json_t *root = json_loadb(body, len, JSON_REJECT_DUPLICATES, &je);
  if (!root) {
    bad(&d, "", "malformed JSON at line %d, column %d: %s", je.line, je.column, je.text);
    return NULL;
  }
  ctba_serve_run *r = bg_calloc(1, sizeof *r);
  int rc = 0;
  if (!r) rc = bad(&d, "", "out of memory");
  if (!rc && !json_is_object(root)) rc = bad(&d, "", "expected a JSON object");
  if (!rc) {
    ctba_eval_req_init(&r->req);
    r->curves = 1;
    rc = only_keys(&d, root, "", run ? run_keys : design_keys);
  }
  json_t *v;
  if (!rc && (v = json_object_get(root, "params"))) rc = read_params(&d, v, r);
  if (!rc && (v = json_object_get(root, "file"))) {
    rc = read_file_member(&d, "file", v, "params.txt", &r->file_name, &r->file_text);
    r->req.text = r->file_text;
    r->req.text_name = r->file_name;
  }
  if (!rc && run) {
    if (!(v = json_object_get(root, "analyses"))) rc = bad(&d, "analyses", "missing (an array of kc, step-steer, modes)");
    else rc = read_analyses(&d, v, r);
  }
  if (!rc && (v = json_object_get(root, "options"))) rc = read_options(&d, v, r);
  if (!rc && (v = json_object_get(root, "curves"))) {
    size_t i;
    json_t *c;
    if (json_is_boolean(v)) r->curves = json_is_true(v);
    else if (!json_is_array(v)) rc = bad(&d, "curves", "expected true, false or an array of column names");
    json_array_foreach(v, i, c) if (!rc && !json_is_string(c)) {
      char f[32];
      snprintf(f, sizeof f, "curves[%zu]", i);
      rc = bad(&d, f, "expected a column name");
    }
    if (!rc && json_is_array(v)) r->curves = 2, r->curve_names = json_incref(v);
  }
  if (!rc && (v = json_object_get(root, "measured"))) {
    rc = read_file_member(&d, "measured", v, "measured.csv", &r->meas_name, &r->meas_text);
    if (!rc && !(r->req.analyses & CTBA_EVAL_KC)) rc = bad(&d, "measured", "measured K&C data needs the analysis kc");
  }
  json_decref(root);
  if (rc) ctba_serve_run_free(&r);
  return r;
}

/* ---- answers ----------------------------------------------------------------------------------- */

void ctba_serve_error_json(bg_json *j, const char *msg, const char *field) {
  bg_json_begin_object(j);
  bg_json_key(j, "error");
  bg_json_string(j, msg);
  if (field && *field) {
    bg_json_key(j, "field");
    bg_json_string(j, field);
  }
  bg_json_end_object(j);
}

void ctba_serve_design_json(const ctba_params *p, bg_json *j) {
  for (int given = 0; given < 2; given++) {
    int pos = 0;
    ctba_param_item it;
    bg_json_key(j, given ? "given" : "values");
    bg_json_begin_object(j);
    while (ctba_params_next(p, &pos, &it))
      if (it.set && (!given || it.is_explicit)) {
        bg_json_key(j, it.name);
        bg_json_number(j, it.value);
      }
    bg_json_end_object(j);
  }
}

/* "+0.03 .. +0.10" -> 0.03, 0.10; 0 when there is no range. */
static int typical_range(const char *s, double *lo, double *hi) {
  char *e;
  if (!s || !*s) return 0;
  *lo = strtod(s, &e);
  if (e == s || strncmp(e, " .. ", 4)) return 0;
  const char *t = e + 4;
  *hi = strtod(t, &e);
  return e != t && *lo <= *hi;
}

static const kc_metric_def *kc_def(ctba_kc_test t, const char *name) {
  for (int q = 0; q < kc_nmetrics; q++)
    if (kc_metrics[q].test == t && !strcmp(kc_metrics[q].name, name)) return &kc_metrics[q];
  return NULL;
}

/* One metric of a result list: key, label, unit, value, typical range (or null). */
static void metric_item(bg_json *j, const char *key, const ctba_metric *m, const char *typical) {
  double lo, hi;
  bg_json_begin_object(j);
  bg_json_key(j, "key");
  bg_json_string(j, key);
  bg_json_key(j, "label");
  bg_json_string(j, m->label);
  bg_json_key(j, "unit");
  bg_json_string(j, m->unit);
  bg_json_key(j, "value");
  bg_json_number(j, m->value);
  bg_json_key(j, "typical");
  if (typical_range(typical, &lo, &hi)) {
    double v[2] = {lo, hi};
    bg_json_number_array(j, v, 2);
  } else {
    bg_json_null(j);
  }
  bg_json_end_object(j);
}

/* Whether column c of t is sent: the abscissa always, the others as the request says. */
static int wanted(const ctba_serve_run *r, const ctba_table *t, size_t c) {
  if (c == 0 || r->curves == 1) return 1;
  size_t i;
  json_t *n;
  json_array_foreach(r->curve_names, i, n) if (!strcmp(json_string_value(n), ctba_table_name(t, c))) return 1;
  return 0;
}

/* {"columns": [...], "units": [...], "data": [[column 0], [column 1], ...]} */
static void table_json(const ctba_serve_run *r, bg_json *j, const ctba_table *t) {
  size_t nc = ctba_table_ncols(t), nr = ctba_table_nrows(t);
  bg_json_begin_object(j);
  for (int pass = 0; pass < 2; pass++) {
    bg_json_key(j, pass ? "units" : "columns");
    bg_json_begin_array(j);
    for (size_t c = 0; c < nc; c++)
      if (wanted(r, t, c)) bg_json_string(j, pass ? ctba_table_unit(t, c) : ctba_table_name(t, c));
    bg_json_end_array(j);
  }
  bg_json_key(j, "data");
  bg_json_begin_array(j);
  for (size_t c = 0; c < nc; c++)
    if (wanted(r, t, c)) bg_json_number_array(j, ctba_table_column(t, c), nr);
  bg_json_end_array(j);
  bg_json_end_object(j);
}

static void warning(bg_json *j, const char *analysis, const char *fmt, ...) BG_CLI_PRINTF(3, 4);
static void warning(bg_json *j, const char *analysis, const char *fmt, ...) {
  char msg[512];
  va_list ap;
  va_start(ap, fmt);
  vsnprintf(msg, sizeof msg, fmt, ap);
  va_end(ap);
  bg_json_begin_object(j);
  bg_json_key(j, "analysis");
  bg_json_string(j, analysis);
  bg_json_key(j, "text");
  bg_json_string(j, msg);
  bg_json_end_object(j);
}

static void warnings_json(bg_json *j, const ctba_eval_out *o) {
  bg_json_key(j, "warnings");
  bg_json_begin_array(j);
  for (int i = 0; i < o->nkc; i++)
    for (int k = 0; k < o->kc[i].nmetrics; k++) {
      const ctba_metric *m = &o->kc[i].metrics[k];
      const kc_metric_def *def = kc_def(o->kc[i].test, m->name);
      double lo, hi;
      if (def && typical_range(def->typical, &lo, &hi) && isfinite(m->value) && (m->value < lo || m->value > hi))
        warning(j, "kc", "%s %.4g %s is outside the typical twist-beam range %s %s", m->label, m->value, m->unit,
                def->typical, m->unit);
    }
  if (o->have_step && !o->step.settled)
    warning(j, "step-steer", "not settled over the last %.1f s of the run: the steady values are approximate", 0.5);
  bg_json_end_array(j);
}

static int kc_json(const ctba_serve_run *r, const ctba_eval_out *o, const char *measured, bg_json *j, char *err,
                   size_t errlen) {
  bg_json_key(j, "kc");
  bg_json_begin_object(j);
  int rc = ctba_kc_write(o->ctx, o->kc, o->nkc, NULL, measured, j, NULL, err, errlen);
  if (rc) return rc;
  if (r->curves) {
    bg_json_key(j, "curves");
    bg_json_begin_object(j);
    for (int i = 0; i < o->nkc; i++) {
      bg_json_key(j, ctba_kc_test_key(o->kc[i].test));
      table_json(r, j, o->kc[i].curves);
    }
    bg_json_end_object(j);
  }
  bg_json_key(j, "metric_list");
  bg_json_begin_array(j);
  for (int i = 0; i < o->nkc; i++)
    for (int k = 0; k < o->kc[i].nmetrics; k++) {
      const ctba_metric *m = &o->kc[i].metrics[k];
      const kc_metric_def *def = kc_def(o->kc[i].test, m->name);
      char key[160];
      snprintf(key, sizeof key, "%s.%s", ctba_kc_test_key(o->kc[i].test), m->name);
      metric_item(j, key, m, def ? def->typical : NULL);
    }
  bg_json_end_array(j);
  bg_json_end_object(j);
  return 0;
}

/* The members of `ctba step-steer --json` but its files, and the curves. */
static void step_json(const ctba_serve_run *r, const ctba_eval_out *o, bg_json *j) {
  const ctba_step_opts *so = &r->req.step;
  const ctba_step_result *s = &o->step;
  bg_json_key(j, "step_steer");
  bg_json_begin_object(j);
  bg_json_key(j, "test");
  bg_json_string(j, "step_steer");
  bg_json_key(j, "speed_kph");
  bg_json_number(j, so->speed_kph);
  bg_json_key(j, "steer_deg");
  bg_json_number(j, so->steer_deg);
  bg_json_key(j, "ramp_s");
  bg_json_number(j, so->ramp_s);
  for (int k = 0; k < s->nmetrics; k++) {
    bg_json_key(j, s->metrics[k].name);
    bg_json_number(j, s->metrics[k].value);
  }
  ctba_step_json(s, j);
  if (r->curves) {
    bg_json_key(j, "curves");
    table_json(r, j, s->hist);
  }
  bg_json_key(j, "metric_list");
  bg_json_begin_array(j);
  for (int k = 0; k < s->nmetrics; k++) metric_item(j, s->metrics[k].name, &s->metrics[k], NULL);
  bg_json_end_array(j);
  bg_json_end_object(j);
}

static void modes_json(const ctba_eval_out *o, bg_json *j) {
  bg_json_key(j, "modes");
  bg_json_begin_object(j);
  bg_json_key(j, "speed_kph");
  bg_json_number(j, o->modes_speed_kph);
  bg_json_key(j, "modes");
  ctba_modes_json(j, o->modes, o->nmodes);
  bg_json_end_object(j);
}

/* The measured data of the request as a file the K&C reader opens: DIR/NAME in a fresh
** temporary folder (the name shows in the reader's messages and in the comparison). */
static int measured_file(const ctba_serve_run *r, char *dir, size_t dirlen, char *path, size_t pathlen, char *err,
                         size_t errlen) {
  const char *tmp = getenv("TMPDIR");
  snprintf(dir, dirlen, "%s/ctba-serve-XXXXXX", tmp && *tmp ? tmp : "/tmp");
  if (!mkdtemp(dir)) return bg_cli_err(err, errlen, BG_EIO, "cannot make a temporary folder: %s", strerror(errno));
  snprintf(path, pathlen, "%s/%s", dir, r->meas_name);
  FILE *f = fopen(path, "wb");
  size_t n = strlen(r->meas_text);
  int ok = f && fwrite(r->meas_text, 1, n, f) == n;
  if (f && fclose(f)) ok = 0;
  if (!ok) {
    remove(path);
    rmdir(dir);
    return bg_cli_err(err, errlen, BG_EIO, "cannot write the measured data to a temporary file");
  }
  return 0;
}

/* s with every occurrence of from replaced by to (a new string, bg_free). */
static char *replace_all(const char *s, const char *from, const char *to) {
  size_t lf = strlen(from), lt = strlen(to), n = 0, cap = strlen(s) + 1;
  for (const char *p = s; (p = strstr(p, from)); p += lf) n++;
  if (lt > lf) cap += n * (lt - lf);
  char *out = bg_malloc(cap), *o = out;
  if (!out) return NULL;
  for (const char *p = s, *q; ; p = q + lf) {
    if (!(q = strstr(p, from))) {
      strcpy(o, p);
      break;
    }
    memcpy(o, p, (size_t)(q - p));
    o += q - p;
    memcpy(o, to, lt);
    o += lt;
  }
  return out;
}

int ctba_serve_run_answer(const ctba_serve_run *r, const ctba_eval_out *o, double elapsed_ms, char **text,
                          char *err, size_t errlen) {
  char dir[4096] = "", path[4200] = "";
  *text = NULL;
  int rc = 0;
  if (r->meas_text && (rc = measured_file(r, dir, sizeof dir, path, sizeof path, err, errlen))) return rc;
  bg_json *j = bg_json_new();
  if (!j) rc = bg_cli_err(err, errlen, BG_ENOMEM, "out of memory");
  if (!rc) {
    bg_json_begin_object(j);
    bg_json_key(j, "design");
    bg_json_begin_object(j);
    ctba_serve_design_json(o->ctx->params, j);
    bg_json_end_object(j);
    if (o->nkc) rc = kc_json(r, o, path[0] ? path : NULL, j, err, errlen);
  }
  if (!rc) {
    if (o->have_step) step_json(r, o, j);
    if (r->req.analyses & CTBA_EVAL_MODES) modes_json(o, j);
    warnings_json(j, o);
    bg_json_key(j, "elapsed_ms");
    bg_json_number(j, elapsed_ms);
    bg_json_end_object(j);
    if (bg_json_finish(j)) rc = bg_cli_err(err, errlen, BG_ESTATE, "JSON: %s", bg_json_errmsg(j));
  }
  if (!rc) {
    /* the temporary file is shown by the name it was given */
    char from[4300], to[100];
    snprintf(from, sizeof from, "\"%s\"", path);
    snprintf(to, sizeof to, "\"%s\"", r->meas_name ? r->meas_name : "");
    *text = path[0] ? replace_all(bg_json_text(j, NULL), from, to) : bg_strdup(bg_json_text(j, NULL));
    if (!*text) rc = bg_cli_err(err, errlen, BG_ENOMEM, "out of memory");
  } else if (path[0] && !strncmp(err, path, strlen(path))) {
    char *m = replace_all(err, path, r->meas_name);
    if (m) snprintf(err, errlen, "%s", m);
    bg_free(m);
    rc = BG_ESYNTAX;   /* a refused measured file is the request's fault */
  }
  bg_json_free(&j);
  if (path[0]) {
    remove(path);
    rmdir(dir);
  }
  return rc;
}

/* ---- the parameter catalogue -------------------------------------------------------------------- */

static const serve_tune *tune_of(const char *name) {
  for (int i = 0; i < NTUNES; i++)
    if (!strcmp(tunes[i].name, name)) return &tunes[i];
  return NULL;
}

int ctba_serve_params_json(const ctba_params *p, bg_units *units, bg_json *j, char *err, size_t errlen) {
  bg_json_begin_object(j);
  bg_json_key(j, "params");
  bg_json_begin_array(j);
  for (int id = 0; id < CTBA_NPARAMS; id++) {
    const ctba_param_info *inf = ctba_param_info_get(id);
    const serve_tune *t = tune_of(inf->name);
    const char *du = t ? t->unit : inf->kind == CTBA_KIND_ANGLE ? "deg" : inf->unit;
    double si_per = 1;
    ctba_eval_units_lock();
    int rc = strcmp(du, inf->unit) ? bg_units_to_si(units, 1.0, du, inf->unit, &si_per, err, errlen) : 0;
    ctba_eval_units_unlock();
    if (rc) return rc;
    bg_json_begin_object(j);
    bg_json_key(j, "name");
    bg_json_string(j, inf->name);
    bg_json_key(j, "symbol");
    bg_json_string(j, inf->symbol);
    bg_json_key(j, "latex");
    bg_json_string(j, inf->latex);
    bg_json_key(j, "meaning");
    bg_json_string(j, inf->meaning);
    bg_json_key(j, "source");
    bg_json_string(j, inf->source);
    bg_json_key(j, "section");
    bg_json_string(j, ctba_param_section_title(inf->section));
    bg_json_key(j, "kind");
    bg_json_string(j, ctba_param_kind_name(inf->kind));
    bg_json_key(j, "unit");
    bg_json_string(j, inf->unit);
    bg_json_key(j, "display_unit");
    bg_json_string(j, du);
    bg_json_key(j, "display_per_si");
    bg_json_number(j, 1 / si_per);
    bg_json_key(j, "default");
    bg_json_number(j, inf->def);
    bg_json_key(j, "value");
    bg_json_number(j, ctba_params_get(p, id));
    bg_json_key(j, "given");
    bg_json_bool(j, ctba_params_is_explicit(p, id));
    bg_json_key(j, "derived");
    bg_json_bool(j, ctba_params_is_derived(p, id));
    bg_json_key(j, "positive");
    bg_json_bool(j, (inf->flags & CTBA_PF_POS) != 0);
    bg_json_key(j, "nonnegative");
    bg_json_bool(j, (inf->flags & CTBA_PF_NONNEG) != 0);
    bg_json_key(j, "optional");
    bg_json_bool(j, (inf->flags & CTBA_PF_OPTIONAL) != 0);
    bg_json_key(j, "model");
    bg_json_bool(j, !(inf->flags & CTBA_PF_AUX));
    bg_json_key(j, "slider");
    if (t) {
      bg_json_begin_object(j);
      bg_json_key(j, "min");
      bg_json_number(j, t->lo);
      bg_json_key(j, "max");
      bg_json_number(j, t->hi);
      bg_json_key(j, "log");
      bg_json_bool(j, t->log);
      bg_json_end_object(j);
    } else {
      bg_json_null(j);
    }
    bg_json_end_object(j);
  }
  bg_json_end_array(j);
  bg_json_key(j, "sections");
  bg_json_begin_array(j);
  for (int s = 0; s < CTBA_NSECTIONS; s++) bg_json_string(j, ctba_param_section_title((ctba_param_section)s));
  bg_json_end_array(j);
  bg_json_key(j, "analyses");
  bg_json_begin_array(j);
  for (int b = 0; b < CTBA_EVAL_NANALYSES; b++) bg_json_string(j, ctba_eval_analysis_name(b));
  bg_json_end_array(j);
  bg_json_key(j, "kc_metrics");
  bg_json_begin_array(j);
  for (int q = 0; q < kc_nmetrics; q++) {
    ctba_metric m;
    char key[160];
    memset(&m, 0, sizeof m);
    snprintf(m.label, sizeof m.label, "%s", kc_metrics[q].label);
    snprintf(m.unit, sizeof m.unit, "%s", kc_metrics[q].unit);
    m.value = NAN;
    snprintf(key, sizeof key, "%s.%s", ctba_kc_test_key(kc_metrics[q].test), kc_metrics[q].name);
    metric_item(j, key, &m, kc_metrics[q].typical);
  }
  bg_json_end_array(j);
  bg_json_key(j, "limits");
  bg_json_begin_object(j);
  bg_json_key(j, "max_body_bytes");
  bg_json_integer(j, CTBA_SERVE_MAX_BODY);
  bg_json_key(j, "max_params");
  bg_json_integer(j, CTBA_EVAL_MAX_SETS);
  bg_json_key(j, "max_kc_steps");
  bg_json_integer(j, MAX_KC_STEPS);
  bg_json_key(j, "max_t_end_s");
  bg_json_number(j, MAX_T_END);
  bg_json_end_object(j);
  bg_json_end_object(j);
  return 0;
}
