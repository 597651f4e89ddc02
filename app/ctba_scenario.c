/*
** ctba_scenario.c -- scenario files (docs/dynamics.md): a line-based language of speed, road,
** steer and wheel-torque inputs, parsed into terms per input channel and run on the vehicle.
**
** A line is split into words; the first names the directive (duration, output, speed, road,
** steer, torque) and each directive has a parser that checks its words and reports
** "FILE:LINE:COL: error: ..." at the word at fault.  Road terms keep their geometry (length in m)
** until the run, when the speed turns them into times and the rear wheels of a 'left', 'right'
** or 'all' line are delayed by the wheelbase.  CSV series are read beside the scenario file,
** lines of any length.  The run itself is the step steer's (ctba_dyn.c).
*/
#include "ctba_dyn.h"

#include <ctype.h>
#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

/* A parsed scenario: run settings and input terms per channel, with the road terms' geometry
** kept (length in m) until the speed is known. */
typedef struct {
  int chan;                    /* IN_* */
  term_kind kind;
  double at, amp, len_or_dur;  /* BUMP: length (m); RAMP: ramp (s) */
  int series;                  /* index into the series list, or -1 */
  int deriv;
  int delayed;                 /* rear wheel of a 'left/right/all' road line: at + L/U */
} scn_term;

struct ctba_scenario {
  char *path;
  double duration, dt, speed;  /* s, s, m/s */
  int hold;
  scn_term *terms;
  int nterms, cap;
  dyn_series *series;
  int nseries, scap;
};

void ctba_scenario_free(ctba_scenario **sp) {
  if (!sp || !*sp) return;
  ctba_scenario *s = *sp;
  for (int i = 0; i < s->nseries; i++) {
    bg_free(s->series[i].t);
    bg_free(s->series[i].v);
  }
  bg_free(s->series);
  bg_free(s->terms);
  bg_free(s->path);
  bg_free(s);
  *sp = NULL;
}

typedef struct {
  const char *file;
  int line;
  char *err;
  size_t errlen;
  bg_units *units;             /* for the units of the file, made for the load */
} scn_loc;

typedef struct {
  char text[512];
  int col;
} scn_tok;

static int scn_error(const scn_loc *L, int col, int rc, const char *fmt, ...) {
  va_list ap;
  va_start(ap, fmt);
  bg_cli_verr_at(L->err, L->errlen, rc, L->file, L->line, col, fmt, ap);
  va_end(ap);
  return rc;
}

/* "30mm", "2deg", "-300" + separate unit token, "1.0s" -> SI value of the given dimension. */
static int scn_quantity(const scn_loc *L, const scn_tok *tok, const scn_tok *unit_tok, const char *si_unit,
                        const char *what, double *v) {
  const char *s = tok->text;
  const char *eq = strchr(s, '=');
  if (eq) s = eq + 1;
  char *end;
  errno = 0;
  double x = strtod(s, &end);
  if (end == s || errno || !isfinite(x) || memchr(s, 'x', (size_t)(end - s)) || memchr(s, 'X', (size_t)(end - s)))
    return scn_error(L, tok->col + (int)(s - tok->text), BG_ESYNTAX, "%s: expected a number near '%s'", what, s);
  const char *unit = *end ? end : unit_tok ? unit_tok->text : NULL;
  if (!unit || !*unit) {
    if (strcmp(si_unit, "1"))
      return scn_error(L, tok->col + (int)(end - tok->text), BG_EUNIT, "%s: '%s' needs a unit (%s)", what, tok->text,
                       si_unit);
    *v = x;
    return 0;
  }
  char uerr[256];
  if (bg_units_to_si(L->units, x, unit, si_unit, v, uerr, sizeof uerr))
    return scn_error(L, *end ? tok->col + (int)(end - tok->text) : unit_tok->col, BG_EUNIT, "%s: bad unit '%s': %s", what,
                     unit, uerr);
  return 0;
}

static int is_key(const scn_tok *t, const char *key) {
  size_t n = strlen(key);
  return !strncmp(t->text, key, n) && t->text[n] == '=';
}

/* Does this token look like a bare unit (follows a number: "s", "km/h", "N.m")? */
static int is_unit_word(const char *s) {
  return *s && !strchr(s, '=') && strcmp(s, "hold") && strcmp(s, "free") && strcmp(s, "at") &&
         (isalpha((unsigned char)s[0]) || s[0] == '%');
}

static int scn_add_term(ctba_scenario *s, const scn_term *t) {
  if (s->nterms == s->cap) {
    int cap = s->cap ? 2 * s->cap : 8;
    scn_term *p = bg_realloc(s->terms, (size_t)cap * sizeof *p);
    if (!p) return BG_ENOMEM;
    s->terms = p;
    s->cap = cap;
  }
  s->terms[s->nterms++] = *t;
  return 0;
}

/* Append (tv, vv) to a series; 0 or BG_ENOMEM. */
static int series_push(dyn_series *ser, size_t *cap, double tv, double vv) {
  if (ser->n == *cap) {
    size_t nc = *cap ? 2 * *cap : 256;
    double *a = bg_realloc(ser->t, nc * sizeof *a), *b;
    if (a) ser->t = a;
    b = a ? bg_realloc(ser->v, nc * sizeof *b) : NULL;
    if (!b) return BG_ENOMEM;
    ser->v = b;
    *cap = nc;
  }
  ser->t[ser->n] = tv;
  ser->v[ser->n] = vv;
  ser->n++;
  return 0;
}

/* One row "time, value" (separated by blanks, ',' or ';') of a series file. */
static int series_row(dyn_series *ser, size_t *cap, const char *path, int ln, const char *line, double scale,
                      char *err, size_t errlen) {
  const char *p = line;
  while (isspace((unsigned char)*p)) p++;
  if (!*p || *p == '#') return 0;
  char *end;
  double tv = strtod(p, &end);
  if (end == p) {
    if (ser->n == 0 && ln <= 1) return 0;   /* header */
    return bg_cli_err_at(err, errlen, BG_ESYNTAX, path, ln, 1, "expected 'time, value' numbers");
  }
  p = end;
  while (isspace((unsigned char)*p) || *p == ',' || *p == ';') p++;
  double vv = strtod(p, &end);
  if (end == p || !isfinite(tv) || !isfinite(vv) || memchr(line, 'x', (size_t)(end - line)) ||
      memchr(line, 'X', (size_t)(end - line)))   /* decimal numbers only, no hex */
    return bg_cli_err_at(err, errlen, BG_ESYNTAX, path, ln, (int)(p - line) + 1, "expected a value after the time");
  if (ser->n && !(tv > ser->t[ser->n - 1]))
    return bg_cli_err_at(err, errlen, BG_EVALUE, path, ln, 1, "times must increase (%g after %g)", tv,
                         ser->t[ser->n - 1]);
  return series_push(ser, cap, tv, vv * scale) ? bg_cli_err(err, errlen, BG_ENOMEM, "out of memory") : 0;
}

/* Read a CSV of (time, value) rows, lines of any length; a first row that is not numeric is a
** header.  scale turns the value into SI.  The file is found beside the scenario. */
static int scn_read_csv(ctba_scenario *s, const scn_loc *L, const scn_tok *tok, const char *name, double scale,
                        int *index) {
  char path[4200];
  if (bg_cli_path_beside(path, sizeof path, s->path, name))
    return scn_error(L, tok->col, BG_EARG, "file name too long: '%s'", name);
  if (s->nseries == s->scap) {
    int cap = s->scap ? 2 * s->scap : 4;
    dyn_series *p = bg_realloc(s->series, (size_t)cap * sizeof *p);
    if (!p) return scn_error(L, tok->col, BG_ENOMEM, "out of memory");
    s->series = p;
    s->scap = cap;
  }
  bg_lines *lr;
  char oerr[256];
  if (bg_lines_open(&lr, path, oerr, sizeof oerr)) {
    if (errno == ENOMEM) return scn_error(L, tok->col, BG_ENOMEM, "out of memory");
    return scn_error(L, tok->col, BG_EIO, "cannot open '%s': %s", path, strerror(errno));
  }
  dyn_series *ser = &s->series[s->nseries];
  memset(ser, 0, sizeof *ser);
  size_t cap = 0;
  const char *line;
  int rc = 0, got;
  while (!rc && (got = bg_lines_next(lr, &line, NULL, L->err, L->errlen)) > 0)
    rc = series_row(ser, &cap, path, bg_lines_number(lr), line, scale, L->err, L->errlen);
  if (!rc && got < 0) rc = got;
  bg_lines_close(&lr);
  if (!rc && ser->n < 2) rc = bg_cli_err(L->err, L->errlen, BG_EVALUE, "%s: error: needs at least two rows", path);
  if (rc) {
    bg_free(ser->t);
    bg_free(ser->v);
    return rc;
  }
  *index = s->nseries++;
  return 0;
}

static int corner_chans(const char *w, int *ch, int *delayed) {
  static const struct {
    const char *name;
    int n, ch[4], del[4];
  } tab[] = {
      {"fl", 1, {IN_VFL}, {0}},
      {"fr", 1, {IN_VFR}, {0}},
      {"rl", 1, {IN_VRL}, {0}},
      {"rr", 1, {IN_VRR}, {0}},
      {"left", 2, {IN_VFL, IN_VRL}, {0, 1}},
      {"right", 2, {IN_VFR, IN_VRR}, {0, 1}},
      {"all", 4, {IN_VFL, IN_VFR, IN_VRL, IN_VRR}, {0, 0, 1, 1}},
  };
  for (size_t i = 0; i < sizeof tab / sizeof tab[0]; i++)
    if (!strcmp(w, tab[i].name)) {
      for (int k = 0; k < tab[i].n; k++) {
        ch[k] = tab[i].ch[k];
        delayed[k] = tab[i].del[k];
      }
      return tab[i].n;
    }
  return 0;
}

/* road WHERE bump|pothole|csv ...   steer step|csv ...   torque WHERE step|csv ... */
/* csv FILE [unit=U] [at=T] [height|velocity]: a series read from FILE. */
static int scn_csv_term(ctba_scenario *s, const scn_loc *L, const scn_tok *tk, int nt, int i, const scn_tok *kind, int is_road,
                        int is_steer, scn_term *t) {
  const char *vunit = is_steer ? "rad" : is_road ? "m" : "N m";
  if (i >= nt) return scn_error(L, kind->col, BG_ESYNTAX, "csv: expected a file name");
  const scn_tok *file = &tk[i++];
  double scale = 1;
  int deriv = 0, iu = -1;
  for (; i < nt; i++) {
    if (is_key(&tk[i], "unit")) iu = i;
    else if (is_road && (!strcmp(tk[i].text, "height") || !strcmp(tk[i].text, "velocity"))) {
      deriv = tk[i].text[0] == 'h';
    } else if (is_key(&tk[i], "at")) {
      if (scn_quantity(L, &tk[i], NULL, "s", "at", &t->at)) return BG_ESYNTAX;
    } else
      return scn_error(L, tk[i].col, BG_ESYNTAX, "csv: unexpected '%s' (%sunit=U, at=T)", tk[i].text,
                       is_road ? "height, velocity, " : "");
  }
  /* values in SI unless unit= says otherwise; steer angles in degrees by default */
  const char *si = is_road ? (deriv ? "m" : "m/s") : vunit;
  if (iu >= 0) {
    const char *u = strchr(tk[iu].text, '=') + 1;
    char uerr[256];
    if (bg_units_to_si(L->units, 1.0, u, si, &scale, uerr, sizeof uerr))
      return scn_error(L, tk[iu].col + (int)(u - tk[iu].text), BG_EUNIT, "bad unit '%s' (want %s): %s", u, si, uerr);
  } else if (is_steer)
    scale = 1 / DEG;
  int rc = scn_read_csv(s, L, file, file->text, scale, &t->series);
  if (rc) return rc;
  t->kind = TERM_SERIES;
  t->deriv = deriv;
  return 0;
}

/* step VALUE [UNIT] at=T [ramp=T]: a ramp to VALUE (a step when ramp is 0). */
static int scn_step_term(ctba_scenario *s, const scn_loc *L, const scn_tok *tk, int nt, int i, const scn_tok *kind, int is_road,
                        int is_steer, scn_term *t) {
  int have_at = 0;
  (void)s;
  if (i >= nt) return scn_error(L, kind->col, BG_ESYNTAX, "step: expected a value");
  const scn_tok *val = &tk[i++];
  const scn_tok *ut = i < nt && is_unit_word(tk[i].text) ? &tk[i++] : NULL;
  int rc = scn_quantity(L, val, ut, is_steer ? "rad" : "N m", is_steer ? "steer angle" : "torque", &t->amp);
  if (rc) return rc;
  /* the tyres are linear in slip angle: a road-wheel angle beyond 30 deg is outside the model */
  if (is_steer && fabs(t->amp) > 30 / DEG)
    return scn_error(L, val->col, BG_EVALUE, "steer angle %.4g deg is outside the linear tyre model (|steer| <= 30 deg)",
                     t->amp * DEG);
  for (; i < nt; i++) {
    if (is_key(&tk[i], "at")) {
      if ((rc = scn_quantity(L, &tk[i], NULL, "s", "at", &t->at))) return rc;
      have_at = 1;
    } else if (is_key(&tk[i], "ramp")) {
      if ((rc = scn_quantity(L, &tk[i], NULL, "s", "ramp", &t->len_or_dur))) return rc;
      if (t->len_or_dur < 0) return scn_error(L, tk[i].col, BG_EVALUE, "ramp must not be negative");
    } else
      return scn_error(L, tk[i].col, BG_ESYNTAX, "step: unexpected '%s' (at=T, ramp=T)", tk[i].text);
  }
  if (!have_at) return scn_error(L, kind->col, BG_ESYNTAX, "step: missing 'at=TIME'");
  t->kind = TERM_RAMP;
  return 0;
}

/* bump|pothole height|depth=H length=L at=T: a half-cosine road profile. */
static int scn_bump_term(ctba_scenario *s, const scn_loc *L, const scn_tok *tk, int nt, int i, const scn_tok *kind, int is_road,
                        int is_steer, scn_term *t) {
  int have_at = 0, have_amp = 0, have_len = 0;
  (void)s, (void)is_steer;
  int pot = kind->text[0] == 'p';
  const char *hk = pot ? "depth" : "height";
  for (; i < nt; i++) {
    int rc;
    if (is_key(&tk[i], hk)) {
      if ((rc = scn_quantity(L, &tk[i], NULL, "m", hk, &t->amp))) return rc;
      if (!(t->amp > 0)) return scn_error(L, tk[i].col, BG_EVALUE, "%s must be positive", hk);
      have_amp = 1;
    } else if (is_key(&tk[i], "length")) {
      if ((rc = scn_quantity(L, &tk[i], NULL, "m", "length", &t->len_or_dur))) return rc;
      if (!(t->len_or_dur > 0)) return scn_error(L, tk[i].col, BG_EVALUE, "length must be positive");
      have_len = 1;
    } else if (is_key(&tk[i], "at")) {
      if ((rc = scn_quantity(L, &tk[i], NULL, "s", "at", &t->at))) return rc;
      have_at = 1;
    } else
      return scn_error(L, tk[i].col, BG_ESYNTAX, "%s: unexpected '%s' (%s=H, length=L, at=T)", kind->text,
                       tk[i].text, hk);
  }
  if (!have_amp || !have_len || !have_at)
    return scn_error(L, kind->col, BG_ESYNTAX, "%s: needs %s=, length= and at=", kind->text, hk);
  if (pot) t->amp = -t->amp;
  t->kind = TERM_BUMP;
  return 0;
}

static int scn_input_line(ctba_scenario *s, const scn_loc *L, scn_tok *tk, int nt) {
  const char *kw = tk[0].text;
  int ch[4], del[4] = {0}, nch = 0, i = 1;
  if (!strcmp(kw, "road")) {
    if (nt < 3) return scn_error(L, tk[0].col, BG_ESYNTAX, "road: expected 'road WHERE bump|pothole|csv ...'");
    if (!strcmp(tk[1].text, "axle")) {
      if (nt < 4 || (strcmp(tk[2].text, "front") && strcmp(tk[2].text, "rear")))
        return scn_error(L, nt > 2 ? tk[2].col : tk[1].col, BG_ESYNTAX, "road axle: expected 'front' or 'rear'");
      nch = 2;
      ch[0] = tk[2].text[0] == 'f' ? IN_VFL : IN_VRL;
      ch[1] = ch[0] + 1;
      i = 3;
    } else {
      nch = corner_chans(tk[1].text, ch, del);
      if (!nch)
        return scn_error(L, tk[1].col, BG_ENAME,
                         "unknown road position '%s' (fl, fr, rl, rr, left, right, all, axle front|rear)", tk[1].text);
      i = 2;
    }
  } else if (!strcmp(kw, "steer")) {
    nch = 1;
    ch[0] = IN_DELTA;
  } else {
    if (nt < 2) return scn_error(L, tk[0].col, BG_ESYNTAX, "torque: expected 'torque rl|rr|rear step|csv ...'");
    if (!strcmp(tk[1].text, "rl")) ch[nch++] = IN_TAURL;
    else if (!strcmp(tk[1].text, "rr")) ch[nch++] = IN_TAURR;
    else if (!strcmp(tk[1].text, "rear")) {
      ch[nch++] = IN_TAURL;
      ch[nch++] = IN_TAURR;
    } else
      return scn_error(L, tk[1].col, BG_ENAME, "unknown wheel '%s' for torque (rl, rr, rear)", tk[1].text);
    i = 2;
  }
  if (i >= nt) return scn_error(L, tk[nt - 1].col, BG_ESYNTAX, "%s: expected an input kind after '%s'", kw, tk[nt - 1].text);
  const scn_tok *kind = &tk[i++];
  int is_road = !strcmp(kw, "road"), is_steer = !strcmp(kw, "steer");
  scn_term t = {0, TERM_RAMP, 0, 0, 0, -1, 0, 0};
  int rc;
  if (!strcmp(kind->text, "csv"))
    rc = scn_csv_term(s, L, tk, nt, i, kind, is_road, is_steer, &t);
  else if (!strcmp(kind->text, "step") && !is_road)
    rc = scn_step_term(s, L, tk, nt, i, kind, is_road, is_steer, &t);
  else if (is_road && (!strcmp(kind->text, "bump") || !strcmp(kind->text, "pothole")))
    rc = scn_bump_term(s, L, tk, nt, i, kind, is_road, is_steer, &t);
  else
    return scn_error(L, kind->col, BG_ESYNTAX, "%s: unknown input kind '%s' (%s)", kw, kind->text,
                     is_road ? "bump, pothole, csv" : "step, csv");
  if (rc) return rc;
  if (t.at < 0) return scn_error(L, tk[0].col, BG_EVALUE, "the start time must not be negative");
  for (int k = 0; k < nch; k++) {
    t.chan = ch[k];
    t.delayed = del[k];
    if (scn_add_term(s, &t)) return scn_error(L, tk[0].col, BG_ENOMEM, "out of memory");
  }
  return 0;
}

/* Split a line (comment already cut) into at most SCN_MAXTOK words. */
#define SCN_MAXTOK 32
static int scn_tokens(const scn_loc *L, char *line, scn_tok *tk, int *nt) {
  *nt = 0;
  for (char *p = line; *p;) {
    while (*p && isspace((unsigned char)*p)) p++;
    if (!*p) break;
    char *q = p;
    while (*q && !isspace((unsigned char)*q)) q++;
    if (*nt == SCN_MAXTOK || (size_t)(q - p) >= sizeof tk[0].text)
      return scn_error(L, (int)(p - line) + 1, BG_ESYNTAX, *nt == SCN_MAXTOK ? "too many words" : "word too long");
    memcpy(tk[*nt].text, p, (size_t)(q - p));
    tk[*nt].text[q - p] = 0;
    tk[*nt].col = (int)(p - line) + 1;
    (*nt)++;
    p = q;
  }
  return 0;
}

/* duration TIME s | output TIME s */
static int scn_time_line(ctba_scenario *s, const scn_loc *L, const scn_tok *tk, int nt, int *have_dur, int *have_out) {
  const char *kw = tk[0].text;
  int isd = kw[0] == 'd';
  if ((isd && *have_dur) || (!isd && *have_out)) return scn_error(L, tk[0].col, BG_ESYNTAX, "'%s' given twice", kw);
  if (nt < 2 || nt > 3) return scn_error(L, tk[0].col, BG_ESYNTAX, "expected '%s TIME s'", kw);
  double v;
  int rc = scn_quantity(L, &tk[1], nt > 2 ? &tk[2] : NULL, "s", kw, &v);
  if (rc) return rc;
  if (!(v > 0) || (isd && v > 3600) || (!isd && v > 1))
    return scn_error(L, tk[1].col, BG_EVALUE, "%s %g s is out of range (%s)", kw, v,
                     isd ? "0 < duration <= 3600 s" : "0 < output <= 1 s");
  if (isd) s->duration = v, *have_dur = 1;
  else s->dt = v, *have_out = 1;
  return 0;
}

/* speed VALUE km/h [hold|free] */
static int scn_speed_line(ctba_scenario *s, const scn_loc *L, const scn_tok *tk, int nt, int *have_speed) {
  if (*have_speed) return scn_error(L, tk[0].col, BG_ESYNTAX, "'speed' given twice");
  if (nt < 2) return scn_error(L, tk[0].col, BG_ESYNTAX, "expected 'speed VALUE km/h hold|free'");
  int i = 2, rc;
  const scn_tok *ut = i < nt && is_unit_word(tk[i].text) ? &tk[i++] : NULL;
  if ((rc = scn_quantity(L, &tk[1], ut, "m/s", "speed", &s->speed))) return rc;
  if (!(s->speed > 0.5) || s->speed > 100)
    return scn_error(L, tk[1].col, BG_EVALUE, "speed %g km/h is out of range (1.8 to 360 km/h)", s->speed * KPH);
  if (i < nt) {
    if (!strcmp(tk[i].text, "hold")) s->hold = 1;
    else if (!strcmp(tk[i].text, "free")) s->hold = 0;
    else return scn_error(L, tk[i].col, BG_ESYNTAX, "expected 'hold' or 'free' near '%s'", tk[i].text);
    i++;
  }
  if (i < nt) return scn_error(L, tk[i].col, BG_ESYNTAX, "unexpected '%s'", tk[i].text);
  *have_speed = 1;
  return 0;
}

int ctba_scenario_load(const char *path, ctba_scenario **out, char *err, size_t errlen) {
  *out = NULL;
  bg_lines *lr;
  int rc = bg_lines_open(&lr, path, err, errlen);
  if (rc) return rc;
  ctba_scenario *s = bg_calloc(1, sizeof *s);
  scn_tok *tk = bg_malloc(SCN_MAXTOK * sizeof *tk);
  char *line = NULL;
  if (!s || !tk || !(s->path = bg_strdup(path))) {
    bg_free(s);
    bg_free(tk);
    bg_lines_close(&lr);
    return bg_cli_err(err, errlen, BG_ENOMEM, "out of memory");
  }
  s->duration = 5;
  s->dt = 0.005;
  s->speed = 65 / KPH;
  s->hold = 1;
  scn_loc L = {path, 0, err, errlen, NULL};
  if ((rc = bg_units_new(&L.units, err, errlen))) {
    ctba_scenario_free(&s);
    bg_free(tk);
    bg_lines_close(&lr);
    return rc;
  }
  const char *text;
  size_t len;
  int got, have_dur = 0, have_speed = 0, have_out = 0, nt;
  while (!rc && (got = bg_lines_next(lr, &text, &len, err, errlen)) > 0) {
    L.line = bg_lines_number(lr);
    bg_free(line);
    if (!(line = bg_strndup(text, len))) {
      rc = bg_cli_err(err, errlen, BG_ENOMEM, "out of memory");
      break;
    }
    char *hash = strchr(line, '#');
    if (hash) *hash = 0;
    if ((rc = scn_tokens(&L, line, tk, &nt)) || nt == 0) continue;
    const char *kw = tk[0].text;
    if (!strcmp(kw, "duration") || !strcmp(kw, "output"))
      rc = scn_time_line(s, &L, tk, nt, &have_dur, &have_out);
    else if (!strcmp(kw, "speed"))
      rc = scn_speed_line(s, &L, tk, nt, &have_speed);
    else if (!strcmp(kw, "road") || !strcmp(kw, "steer") || !strcmp(kw, "torque"))
      rc = scn_input_line(s, &L, tk, nt);
    else
      rc = scn_error(&L, tk[0].col, BG_ESYNTAX, "unknown directive '%s' (duration, output, speed, road, steer, torque)",
                     kw);
  }
  if (!rc && got < 0) rc = got;
  bg_free(line);
  bg_free(tk);
  bg_lines_close(&lr);
  bg_units_free(&L.units);
  if (!rc && s->dt > s->duration)
    rc = bg_cli_err(err, errlen, BG_EVALUE, "%s: error: output interval longer than the duration", path);
  if (rc) {
    ctba_scenario_free(&s);
    return rc;
  }
  *out = s;
  return 0;
}

int ctba_scenario_run(const ctba_ctx *ctx, const ctba_scenario *s, int show_progress, ctba_table **hist, char *err,
                      size_t errlen) {
  *hist = NULL;
  bg_model *m;
  int rc = ctba_build(ctx, "vehicle.bg", &m, err, errlen);
  if (rc) return rc;
  dyn_run r;
  memset(&r, 0, sizeof r);
  if ((rc = run_bind(&r, m, err, errlen))) goto out;
  double wb = 0, a = 0, b = 0, lt = 0;
  int ia = bg_model_param_index(m, "a"), ib = bg_model_param_index(m, "b"), il = bg_model_param_index(m, "L_T");
  if (ia < 0 || ib < 0 || il < 0) {
    rc = bg_cli_err(err, errlen, BG_ENAME, "the model lacks one of the parameters a, b, L_T");
    goto out;
  }
  a = bg_model_param_value(m, ia);
  b = bg_model_param_value(m, ib);
  lt = bg_model_param_value(m, il);
  wb = a + b + lt;   /* b: CG to trailing-arm bushing (docs/parameters.md) */
  for (int i = 0; i < s->nterms; i++) {
    const scn_term *st = &s->terms[i];
    dyn_term t = {st->kind, st->at, st->amp, st->len_or_dur, NULL, st->deriv};
    if (st->kind == TERM_BUMP) t.dur = st->len_or_dur / s->speed;
    if (st->kind == TERM_SERIES) t.ser = &s->series[st->series];
    if (st->delayed) t.at += wb / s->speed;
    if (chan_add(&r.chan[st->chan], &t)) {
      rc = bg_cli_err(err, errlen, BG_ENOMEM, "out of memory");
      goto out;
    }
  }
  r.u0 = s->speed;
  r.gain = s->hold ? DEFAULT_GAIN : 0;
  r.t_end = s->duration;
  r.dt = s->dt;
  r.keep_every = 1;
  r.progress = show_progress;
  if (show_progress) ctba_progress_begin(&r.prog, stderr, "simulate");
  bg_sim_opts so = {1e-5, 1e-7, 0, 0};
  rc = run_sim(&r, &so, err, errlen);
  if (show_progress) ctba_progress_end(&r.prog);
  if (!rc && s->hold && r.ip_gain < 0)
    fprintf(stderr, "ctba: warning: the model has no parameter 'speed_gain': the forward speed is not held\n");
  if (!rc) {
    *hist = r.tab;
    r.tab = NULL;
  }
out:
  run_free(&r);
  bg_model_free(&m);
  return rc;
}

/* ---- the `ctba simulate` command ---------------------------------------------------------- */

static void json_extremes(bg_json *j, const ctba_table *t) {
  static const int cols[] = {H_YAW, H_AY, H_BETA, H_ROLL, H_SPEED, H_TOE_RL, H_TOE_RR, H_CAM_RL, H_CAM_RR,
                             H_FY_F, H_FY_RL, H_FY_RR, H_N_FL, H_N_FR, H_N_RL, H_N_RR, H_TQ_RL, H_TQ_RR};
  size_t n = ctba_table_nrows(t);
  bg_json_key(j, "extremes");
  bg_json_begin_object(j);
  for (size_t k = 0; k < sizeof cols / sizeof cols[0]; k++) {
    const double *v = ctba_table_column(t, (size_t)cols[k]);
    double lo = INFINITY, hi = -INFINITY;
    for (size_t i = 0; i < n; i++) {
      lo = fmin(lo, v[i]);
      hi = fmax(hi, v[i]);
    }
    char key[96];
    snprintf(key, sizeof key, "%s", hist_cols[cols[k]].name);
    bg_json_key(j, key);
    bg_json_begin_object(j);
    bg_json_key(j, "unit");
    bg_json_string(j, hist_cols[cols[k]].unit);
    bg_json_key(j, "min");
    bg_json_number(j, lo);
    bg_json_key(j, "max");
    bg_json_number(j, hi);
    bg_json_key(j, "final");
    bg_json_number(j, n ? v[n - 1] : NAN);
    bg_json_end_object(j);
  }
  bg_json_end_object(j);
}

/* The linear tyre springs also pull: a normal load below zero means the wheel has lifted off and
** the results past that instant are outside the model.  Say so on stderr (the run still writes). */
static void warn_liftoff(const ctba_table *t) {
  static const char *cols[] = {"N_fl", "N_fr", "N_rl", "N_rr"};
  int it = ctba_table_find(t, "t");
  size_t n = ctba_table_nrows(t);
  for (int k = 0; k < 4; k++) {
    int c = ctba_table_find(t, cols[k]);
    if (c < 0 || it < 0) continue;
    const double *v = ctba_table_column(t, (size_t)c), *tt = ctba_table_column(t, (size_t)it);
    for (size_t i = 0; i < n; i++)
      if (v[i] < 0) {
        fprintf(stderr,
                "ctba: warning: tyre normal load %s is negative from t = %.3f s: the wheel lifts off, which the "
                "linear tyre model does not represent; results after that are not physical\n",
                cols[k], tt[i]);
        break;
      }
  }
}

int ctba_cmd_simulate(ctba_ctx *ctx, const ctba_args *a) {
  char **argv = a->pos;
  if (a->npos != 1) {
    fprintf(stderr, "ctba: error: usage: ctba simulate SCENARIO [--out DIR] [--json]\n");
    return 2;
  }
  char err[1200];
  ctba_scenario *s;
  if (ctba_scenario_load(argv[0], &s, err, sizeof err)) {
    fprintf(stderr, "%s\n", err);
    return 1;
  }
  ctba_table *t;
  int prog = !ctx->json && !ctx->quiet && isatty(fileno(stderr));
  if (ctba_scenario_run(ctx, s, prog, &t, err, sizeof err)) {
    fprintf(stderr, "ctba: error: %s: %s\n", argv[0], err);
    ctba_scenario_free(&s);
    return 1;
  }
  warn_liftoff(t);
  const char *base = argv[0] + bg_cli_dirlen(argv[0]);
  char stem[256];
  snprintf(stem, sizeof stem, "%s", base);
  char *dot = strrchr(stem, '.');
  if (dot && dot != stem) *dot = 0;
  const char *dir = ctx->out_dir ? ctx->out_dir : "ctba-simulate";
  int rc = dyn_write_tables(t, dir, stem, err, sizeof err);
  if (!rc) rc = dyn_plot_hist(t, dir, stem, stem, err, sizeof err);
  if (rc) {
    fprintf(stderr, "ctba: error: %s\n", err);
  } else if (ctx->json) {
    bg_json *j = bg_json_new_stream(stdout);
    bg_json_begin_object(j);
    bg_json_key(j, "scenario");
    bg_json_string(j, argv[0]);
    bg_json_key(j, "duration_s");
    bg_json_number(j, s->duration);
    bg_json_key(j, "speed_kph");
    bg_json_number(j, s->speed * KPH);
    bg_json_key(j, "speed_hold");
    bg_json_bool(j, s->hold);
    bg_json_key(j, "samples");
    bg_json_integer(j, (long long)ctba_table_nrows(t));
    bg_json_key(j, "out_dir");
    bg_json_string(j, dir);
    json_extremes(j, t);
    dyn_json_files(j, stem, 1);
    bg_json_end_object(j);
    rc = bg_json_finish(j);
    bg_json_free(&j);
  } else if (!ctx->quiet) {
    size_t n = ctba_table_nrows(t);
    printf("%s: %.2f s at %.1f km/h (%s), %zu samples\n", argv[0], s->duration, s->speed * KPH,
           s->hold ? "speed held" : "speed free", n);
    static const int cols[] = {H_YAW, H_AY, H_ROLL, H_SPEED, H_TOE_RL, H_TOE_RR, H_N_FL, H_N_FR, H_N_RL, H_N_RR};
    for (size_t k = 0; k < sizeof cols / sizeof cols[0]; k++) {
      const double *v = ctba_table_column(t, (size_t)cols[k]);
      double lo = INFINITY, hi = -INFINITY;
      for (size_t i = 0; i < n; i++) lo = fmin(lo, v[i]), hi = fmax(hi, v[i]);
      printf("  %-12s min %10.4g  max %10.4g %s\n", hist_cols[cols[k]].name, lo, hi, hist_cols[cols[k]].unit);
    }
    printf("  results in %s/ (%s.csv .mat .png .svg, %s_tyres.png .svg)\n", dir, stem, stem);
  }
  ctba_table_free(&t);
  ctba_scenario_free(&s);
  return rc ? 1 : 0;
}
