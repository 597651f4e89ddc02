/*
** ctba_params.c -- the vehicle parameter set: table, reader, derivation rules, writer.
**
** The static table ctba_param_table[] is generated from CTBA_PARAM_LIST (ctba_params.h).  A set
** is a ctba_pstate (value, explicit/derived flags and source location per parameter) plus the
** file names those locations point into.  Reading parses line by line into a copy of the
** state and commits only when the whole text is good, so a failed read changes nothing.  Each
** line is `name = number [unit]`, read by the shared assignment parser (bg_assign_parse): the
** name is looked up (closest-name suggestion on a miss), the unit is converted to the
** parameter's SI unit with bg_units_to_si, and the sign rule of
** the table is checked at the value.  Derivations (m_t, k_trb, EI_p, EI_s) are recomputed
** after every change; ctba_params_validate then checks consistency and geometry and reports
** at the most recent assignment involved, so the message points at what the user changed.
*/
#include "ctba_params.h"
#include "bg_cli.h"

#include <ctype.h>
#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define CTBA_ERRLEN 1024
#define CTBA_REL_TOL 1e-9

/* ---- the table ---- */

static const char *const kind_names[] = {
#define X(id, name, unit) name,
  CTBA_PARAM_KIND_LIST(X)
#undef X
};
static const char *const kind_units[] = {
#define X(id, name, unit) unit,
  CTBA_PARAM_KIND_LIST(X)
#undef X
};
static const char *const section_titles[] = {
#define X(id, title) title,
  CTBA_PARAM_SECTION_LIST(X)
#undef X
};

static const ctba_param_info ctba_param_table[CTBA_NPARAMS] = {
#define X(id, name, latex, uni, kind, sec, flags, def, meaning, source)                       \
  {name, latex, uni, NULL, CTBA_KIND_##kind, CTBA_SEC_##sec, (flags),                        \
   ((flags) & CTBA_PF_OPTIONAL) ? NAN : (def), meaning, source},
  CTBA_PARAM_LIST(X)
#undef X
};

/* The unit field comes from the kind; filled into a copy on first use. */
static ctba_param_info param_info[CTBA_NPARAMS];
static int param_info_ready = 0;

static const ctba_param_info *info_table(void) {
  if (!param_info_ready) {
    int i;
    for (i = 0; i < CTBA_NPARAMS; i++) {
      param_info[i] = ctba_param_table[i];
      param_info[i].unit = kind_units[param_info[i].kind];
    }
    param_info_ready = 1;
  }
  return param_info;
}

const ctba_param_info *ctba_param_info_get(int id) {
  if (id < 0 || id >= CTBA_NPARAMS) return NULL;
  return &info_table()[id];
}

int ctba_param_lookup(const char *name) {
  int i;
  if (!name) return -1;
  for (i = 0; i < CTBA_NPARAMS; i++)
    if (strcmp(ctba_param_table[i].name, name) == 0) return i;
  return -1;
}

const char *ctba_param_kind_name(ctba_param_kind kind) {
  return (unsigned)kind < CTBA_NKINDS ? kind_names[kind] : "?";
}

const char *ctba_param_section_title(ctba_param_section section) {
  return (unsigned)section < CTBA_NSECTIONS ? section_titles[section] : "?";
}

/* ---- the set ---- */

typedef struct {
  const char *file;   /* NULL: not from text (default or ctba_params_set) */
  int line, col;      /* of the value token */
  long seq;           /* order of assignment, 0 for defaults */
} ctba_loc;

typedef struct {
  double v[CTBA_NPARAMS];
  unsigned char expl[CTBA_NPARAMS];
  unsigned char derived[CTBA_NPARAMS];
  ctba_loc loc[CTBA_NPARAMS];
} ctba_pstate;

struct ctba_params {
  bg_units *units;    /* for the units of files and --set, and shared with the models built */
  ctba_pstate st;
  long seq;
  char **files;       /* names that locations point into, owned */
  int nfiles;
  char errmsg[CTBA_ERRLEN];
};

static void set_err(ctba_params *p, const char *file, int line, int col, const char *fmt, ...) {
  va_list ap;
  va_start(ap, fmt);
  bg_cli_verr_at(p->errmsg, sizeof p->errmsg, 0, file, line, col, fmt, ap);
  va_end(ap);
}

static void derive(ctba_pstate *s);

ctba_params *ctba_params_new(void) {
  ctba_params *p = bg_calloc(1, sizeof *p);
  int i;
  if (!p) return NULL;
  if (bg_units_new(&p->units, NULL, 0)) {
    bg_free(p);
    return NULL;
  }
  for (i = 0; i < CTBA_NPARAMS; i++) p->st.v[i] = ctba_param_table[i].def;
  derive(&p->st);
  return p;
}

void ctba_params_free(ctba_params **pp) {
  ctba_params *p;
  int i;
  if (!pp || !*pp) return;
  p = *pp;
  for (i = 0; i < p->nfiles; i++) bg_free(p->files[i]);
  bg_free(p->files);
  bg_units_free(&p->units);
  bg_free(p);
  *pp = NULL;
}

const char *ctba_params_errmsg(const ctba_params *p) { return p ? p->errmsg : ""; }

int ctba_params_copy(ctba_params *dst, const ctba_params *src) {
  char **files;
  int i, k;
  if (!dst || !src) return BG_EARG;
  if (dst == src) return BG_OK;
  files = bg_calloc((size_t)(src->nfiles > 0 ? src->nfiles : 1), sizeof *files);
  for (i = 0; files && i < src->nfiles; i++)
    if (!(files[i] = bg_strdup(src->files[i]))) {
      while (i > 0) bg_free(files[--i]);
      bg_free(files);
      files = NULL;
    }
  if (!files) {
    set_err(dst, NULL, 0, 0, "out of memory");
    return BG_ENOMEM;
  }
  for (i = 0; i < dst->nfiles; i++) bg_free(dst->files[i]);
  bg_free(dst->files);
  dst->files = files;
  dst->nfiles = src->nfiles;
  dst->st = src->st;
  for (i = 0; i < CTBA_NPARAMS; i++)   /* locations point into the set's own copies of the names */
    for (k = 0; dst->st.loc[i].file && k < src->nfiles; k++)
      if (src->st.loc[i].file == src->files[k]) dst->st.loc[i].file = files[k];
  dst->seq = src->seq;
  dst->errmsg[0] = '\0';
  return BG_OK;
}

/* Keep a copy of a file name for locations; returns it, NULL when out of memory. */
static const char *intern_file(ctba_params *p, const char *name) {
  char **nf;
  char *copy;
  int i;
  for (i = 0; i < p->nfiles; i++)
    if (strcmp(p->files[i], name) == 0) return p->files[i];
  copy = bg_strdup(name);
  if (!copy) return NULL;
  nf = bg_realloc(p->files, (size_t)(p->nfiles + 1) * sizeof *nf);
  if (!nf) {
    bg_free(copy);
    return NULL;
  }
  p->files = nf;
  p->files[p->nfiles++] = copy;
  return copy;
}

/* ---- derivation rules ---- */

static int is_set(const ctba_pstate *s, int id) { return !isnan(s->v[id]); }

/* Recompute every derived value from the explicit and default ones (never fails). */
static void derive(ctba_pstate *s) {
  memset(s->derived, 0, sizeof s->derived);
  if (s->expl[CTBA_P_M_T] && !s->expl[CTBA_P_M_S]) {
    s->v[CTBA_P_M_S] = s->v[CTBA_P_M_T] - 4.0 * s->v[CTBA_P_M_US];
    s->derived[CTBA_P_M_S] = 1;
  } else if (!s->expl[CTBA_P_M_T]) {
    s->v[CTBA_P_M_T] = s->v[CTBA_P_M_S] + 4.0 * s->v[CTBA_P_M_US];
    s->derived[CTBA_P_M_T] = 1;
  }
  if (is_set(s, CTBA_P_BEAM_J) && !s->expl[CTBA_P_K_TRB]) {
    s->v[CTBA_P_K_TRB] = s->v[CTBA_P_BEAM_G] * s->v[CTBA_P_BEAM_J] / s->v[CTBA_P_L_B];
    s->derived[CTBA_P_K_TRB] = 1;
  }
  if (is_set(s, CTBA_P_BEAM_I_P) && !s->expl[CTBA_P_EI_P]) {
    s->v[CTBA_P_EI_P] = s->v[CTBA_P_BEAM_E] * s->v[CTBA_P_BEAM_I_P];
    s->derived[CTBA_P_EI_P] = 1;
  }
  if (is_set(s, CTBA_P_BEAM_I_S) && !s->expl[CTBA_P_EI_S]) {
    s->v[CTBA_P_EI_S] = s->v[CTBA_P_BEAM_E] * s->v[CTBA_P_BEAM_I_S];
    s->derived[CTBA_P_EI_S] = 1;
  }
}

/* Sign rule of one parameter; returns NULL or the relation that fails. */
static const char *sign_violation(int id, double v) {
  unsigned f = ctba_param_table[id].flags;
  if (isnan(v)) return (f & CTBA_PF_OPTIONAL) ? NULL : "a value";
  if (!isfinite(v)) return "a finite value";
  if ((f & CTBA_PF_POS) && !(v > 0)) return "positive";
  if ((f & CTBA_PF_NONNEG) && !(v >= 0)) return "zero or positive";
  return NULL;
}

/* ---- number formatting: the shortest %.Ng that reads back to the same double ---- */

static void fmt_double(char *buf, size_t n, double v) {
  int prec;
  for (prec = 6; prec <= 17; prec++) {
    snprintf(buf, n, "%.*g", prec, v);
    if (strtod(buf, NULL) == v) return;
  }
}

/* Numbers in messages: short, but enough digits to tell close values apart. */
static void fmt_msg(char *buf, size_t n, double v) { snprintf(buf, n, "%.10g", v); }

/* ---- validation ---- */

/* Location of the latest explicit assignment among ids (terminated by -1); NULL file if none. */
static const ctba_loc *latest_loc(const ctba_pstate *s, const int *ids) {
  static const ctba_loc none = {NULL, 0, 0, 0};
  const ctba_loc *best = &none;
  for (; *ids >= 0; ids++)
    if (s->expl[*ids] && s->loc[*ids].seq >= best->seq) best = &s->loc[*ids];
  return best;
}

#define LOC_ERR(p, L, ...) set_err((p), (L)->file, (L)->line, (L)->col, __VA_ARGS__)

static int check_same(ctba_params *p, int id, double derived_value, const char *rule,
                      const char *advice, const int *ids) {
  const ctba_pstate *s = &p->st;
  double given = s->v[id];
  if (fabs(given - derived_value) > CTBA_REL_TOL * fabs(given)) {
    const ctba_loc *L = latest_loc(s, ids);
    char a[32], b[32];
    fmt_msg(a, sizeof a, given);
    fmt_msg(b, sizeof b, derived_value);
    LOC_ERR(p, L, "inconsistent %s: %s = %s %s is given, but %s gives %s %s; %s",
            ctba_param_table[id].name, ctba_param_table[id].name, a, info_table()[id].unit, rule,
            b, info_table()[id].unit, advice);
    return BG_EVALUE;
  }
  return BG_OK;
}

/* A strict relation sum(lhs) < rhs_k * rhs between parameters, with the reason it must hold. */
typedef struct {
  int lhs[3];            /* ids summed on the left, -1 terminated */
  int rhs_id;
  double rhs_k;
  const char *text;      /* "L_1 < L_T" */
  const char *why;
} ctba_relation;

static const ctba_relation relations[] = {
  {{CTBA_P_L_1, -1, -1}, CTBA_P_L_T, 1.0, "L_1 < L_T",
   "the twist beam must join the trailing arm between the bushing and the wheel centre"},
  {{CTBA_P_L_0, -1, -1}, CTBA_P_W2, 1.0, "L_0 < w2",
   "the trailing arm must lie inboard of the wheel centre"},
  {{CTBA_P_L_B, -1, -1}, CTBA_P_W2, 2.0, "L_b < 2 w2",
   "the twist beam must fit between the wheels"},
};

int ctba_params_validate(ctba_params *p) {
  ctba_pstate *s;
  int i, rc;
  if (!p) return BG_EARG;
  s = &p->st;
  p->errmsg[0] = '\0';
  derive(s);

  /* masses */
  if (s->expl[CTBA_P_M_T] && s->expl[CTBA_P_M_S]) {
    static const int ids[] = {CTBA_P_M_T, CTBA_P_M_S, CTBA_P_M_US, -1};
    char rule[160], ms[32], mus[32];
    fmt_msg(ms, sizeof ms, s->v[CTBA_P_M_S]);
    fmt_msg(mus, sizeof mus, s->v[CTBA_P_M_US]);
    snprintf(rule, sizeof rule, "the rule m_t = m_s + 4 m_us with m_s = %s kg, m_us = %s kg", ms, mus);
    rc = check_same(p, CTBA_P_M_T, s->v[CTBA_P_M_S] + 4.0 * s->v[CTBA_P_M_US], rule,
                    "give only two of m_t, m_s, m_us", ids);
    if (rc) return rc;
  }
  if (s->derived[CTBA_P_M_S] && !(s->v[CTBA_P_M_S] > 0)) {
    static const int ids[] = {CTBA_P_M_T, CTBA_P_M_US, -1};
    const ctba_loc *L = latest_loc(s, ids);
    char mt[32], mus[32], ms[32];
    fmt_msg(mt, sizeof mt, s->v[CTBA_P_M_T]);
    fmt_msg(mus, sizeof mus, s->v[CTBA_P_M_US]);
    fmt_msg(ms, sizeof ms, s->v[CTBA_P_M_S]);
    LOC_ERR(p, L, "m_t = %s kg leaves no sprung mass: m_s = m_t - 4 m_us = %s kg with m_us = %s kg "
            "(m_t must exceed 4 m_us)", mt, ms, mus);
    return BG_EVALUE;
  }

  /* twist beam: section against direct values */
  if (is_set(s, CTBA_P_BEAM_J) && s->expl[CTBA_P_K_TRB]) {
    static const int ids[] = {CTBA_P_K_TRB, CTBA_P_BEAM_G, CTBA_P_BEAM_J, CTBA_P_L_B, -1};
    rc = check_same(p, CTBA_P_K_TRB, s->v[CTBA_P_BEAM_G] * s->v[CTBA_P_BEAM_J] / s->v[CTBA_P_L_B],
                    "the section (beam_G beam_J / L_b)", "give k_trb or beam_J, not both", ids);
    if (rc) return rc;
  }
  if (is_set(s, CTBA_P_BEAM_I_P) && s->expl[CTBA_P_EI_P]) {
    static const int ids[] = {CTBA_P_EI_P, CTBA_P_BEAM_E, CTBA_P_BEAM_I_P, -1};
    rc = check_same(p, CTBA_P_EI_P, s->v[CTBA_P_BEAM_E] * s->v[CTBA_P_BEAM_I_P],
                    "the section (beam_E beam_I_p)", "give EI_p or beam_I_p, not both", ids);
    if (rc) return rc;
  }
  if (is_set(s, CTBA_P_BEAM_I_S) && s->expl[CTBA_P_EI_S]) {
    static const int ids[] = {CTBA_P_EI_S, CTBA_P_BEAM_E, CTBA_P_BEAM_I_S, -1};
    rc = check_same(p, CTBA_P_EI_S, s->v[CTBA_P_BEAM_E] * s->v[CTBA_P_BEAM_I_S],
                    "the section (beam_E beam_I_s)", "give EI_s or beam_I_s, not both", ids);
    if (rc) return rc;
  }

  /* signs (values set through ctba_params_set or derived) */
  for (i = 0; i < CTBA_NPARAMS; i++) {
    const char *need = sign_violation(i, s->v[i]);
    if (need) {
      int ids[2];
      const ctba_loc *L;
      char v[32];
      ids[0] = i;
      ids[1] = -1;
      L = latest_loc(s, ids);
      fmt_msg(v, sizeof v, s->v[i]);
      LOC_ERR(p, L, "%s must be %s (got %s %s%s)", ctba_param_table[i].name, need, v,
              info_table()[i].unit, s->derived[i] ? ", derived" : "");
      return BG_EVALUE;
    }
  }

  /* geometry */
  if (!(s->v[CTBA_P_A] + s->v[CTBA_P_B] > 0)) {
    static const int ids[] = {CTBA_P_A, CTBA_P_B, -1};
    LOC_ERR(p, latest_loc(s, ids), "the geometry cannot be built: a + b > 0 fails (wheelbase)");
    return BG_EVALUE;
  }
  for (i = 0; i < (int)(sizeof relations / sizeof relations[0]); i++) {
    const ctba_relation *r = &relations[i];
    double lhs = 0, rhs;
    int ids[5], n = 0, j;
    for (j = 0; j < 3 && r->lhs[j] >= 0; j++) {
      lhs += s->v[r->lhs[j]];
      ids[n++] = r->lhs[j];
    }
    rhs = r->rhs_k * s->v[r->rhs_id];
    ids[n++] = r->rhs_id;
    ids[n] = -1;
    if (!(lhs < rhs)) {
      char detail[256];
      size_t len = 0;
      detail[0] = '\0';
      for (j = 0; j < n; j++) {
        char v[32];
        fmt_msg(v, sizeof v, s->v[ids[j]]);
        len += (size_t)snprintf(detail + len, sizeof detail - len, "%s%s = %s %s",
                                j ? ", " : "", ctba_param_table[ids[j]].name, v,
                                info_table()[ids[j]].unit);
        if (len >= sizeof detail) break;
      }
      LOC_ERR(p, latest_loc(s, ids), "the geometry cannot be built: %s fails (%s): %s", r->text,
              r->why, detail);
      return BG_EVALUE;
    }
  }
  return BG_OK;
}

/* ---- reading ---- */

static const char *closest_name(const char *name) {
  static const char *names[CTBA_NPARAMS];
  for (int i = 0; i < CTBA_NPARAMS; i++) names[i] = ctba_param_table[i].name;
  return bg_cli_closest(name, names, CTBA_NPARAMS);
}

/* The name of an assignment: a parameter of the table, assigned once per text. */
typedef struct {
  const char *file;
  int lineno;
  int *seen;
  int id;
} name_check;

static int check_name(void *ud, const bg_assign *a, char *err, size_t errlen) {
  name_check *nc = ud;
  nc->id = ctba_param_lookup(a->name);
  if (nc->id < 0) {
    const char *sug = closest_name(a->name);
    if (sug)
      return bg_cli_err_at(err, errlen, BG_ENAME, nc->file, nc->lineno, a->name_col,
                           "unknown parameter '%s' (did you mean '%s'?)", a->name, sug);
    return bg_cli_err_at(err, errlen, BG_ENAME, nc->file, nc->lineno, a->name_col, "unknown parameter '%s'", a->name);
  }
  if (nc->seen && nc->seen[nc->id])
    return bg_cli_err_at(err, errlen, BG_ENAME, nc->file, nc->lineno, a->name_col,
                         "duplicate assignment to '%s' (first set at %s:%d)", a->name, nc->file, nc->seen[nc->id]);
  return 0;
}

/* Parse one line `name = value [unit] [# comment]` (no newline) into s.  seen[] holds the line
** of the first assignment of each parameter in this text (0: none yet), for duplicates. */
static int parse_line(ctba_params *p, ctba_pstate *s, const char *file, int lineno,
                      const char *line, int *seen) {
  name_check nc = {file, lineno, seen, -1};
  bg_assign a;
  char uerr[512];
  double si;
  int rc = bg_assign_parse(line, file, lineno, &a, check_name, &nc, p->errmsg, sizeof p->errmsg);
  if (rc <= 0) return rc;
  int id = nc.id;
  if (!a.unit[0]) {
    si = a.value;
  } else if (bg_units_to_si(p->units, a.value, a.unit, info_table()[id].unit, &si, uerr, sizeof uerr)) {
    set_err(p, file, lineno, a.unit_col, "parameter '%s' (%s, %s): %s", a.name,
            ctba_param_kind_name(ctba_param_table[id].kind), info_table()[id].unit, uerr);
    return BG_EUNIT;
  }
  const char *bad = sign_violation(id, si);
  if (bad) {
    char vb[32];
    fmt_msg(vb, sizeof vb, si);
    set_err(p, file, lineno, a.value_col, "%s must be %s (got %s %s)", a.name, bad, vb, info_table()[id].unit);
    return BG_EVALUE;
  }
  if (seen) seen[id] = lineno;
  s->v[id] = si;
  s->expl[id] = 1;
  s->loc[id].file = file;
  s->loc[id].line = lineno;
  s->loc[id].col = a.value_col;
  s->loc[id].seq = ++p->seq;
  return BG_OK;
}

/* Parse a whole text; commit to p only if every line is good. */
static int parse_text(ctba_params *p, const char *name, const char *text, size_t len, int dup) {
  ctba_pstate s = p->st;
  int seen[CTBA_NPARAMS];
  const char *file;
  size_t pos = 0;
  int lineno = 0, rc = BG_OK;
  long seq0 = p->seq;
  char *line = NULL;
  size_t cap = 0;

  memset(seen, 0, sizeof seen);
  file = intern_file(p, name);
  if (!file) {
    set_err(p, NULL, 0, 0, "out of memory");
    return BG_ENOMEM;
  }
  while (pos < len && rc == BG_OK) {
    size_t e = pos, n;
    while (e < len && text[e] != '\n') e++;
    n = e - pos;
    if (n > 0 && text[pos + n - 1] == '\r') n--;
    lineno++;
    if (n + 1 > cap) {
      char *nb = bg_realloc(line, n + 1);
      if (!nb) {
        set_err(p, NULL, 0, 0, "out of memory");
        rc = BG_ENOMEM;
        break;
      }
      line = nb;
      cap = n + 1;
    }
    memcpy(line, text + pos, n);
    line[n] = '\0';
    if (strlen(line) != n) {
      set_err(p, file, lineno, (int)strlen(line) + 1, "NUL character in the text");
      rc = BG_ESYNTAX;
      break;
    }
    rc = parse_line(p, &s, file, lineno, line, dup ? seen : NULL);
    pos = e + 1;
  }
  bg_free(line);
  if (rc != BG_OK) {
    p->seq = seq0;
    return rc;
  }
  derive(&s);
  p->st = s;
  p->errmsg[0] = '\0';
  return BG_OK;
}

int ctba_params_read_string(ctba_params *p, const char *name, const char *text) {
  if (!p || !text) return BG_EARG;
  return parse_text(p, name ? name : "(string)", text, strlen(text), 1);
}

int ctba_params_read_file(ctba_params *p, const char *path) {
  FILE *f;
  char *buf = NULL;
  size_t len = 0, cap = 0;
  int rc;
  if (!p || !path) return BG_EARG;
  f = fopen(path, "rb");
  if (!f) {
    set_err(p, NULL, 0, 0, "cannot open parameter file '%s': %s", path, strerror(errno));
    return BG_EIO;
  }
  for (;;) {
    size_t got;
    if (cap - len < 4096) {
      char *nb = bg_realloc(buf, cap + 65536);
      if (!nb) {
        bg_free(buf);
        fclose(f);
        set_err(p, NULL, 0, 0, "out of memory");
        return BG_ENOMEM;
      }
      buf = nb;
      cap += 65536;
    }
    got = fread(buf + len, 1, cap - len, f);
    len += got;
    if (got == 0) break;
  }
  if (ferror(f)) {
    bg_free(buf);
    fclose(f);
    set_err(p, NULL, 0, 0, "cannot read parameter file '%s'", path);
    return BG_EIO;
  }
  fclose(f);
  rc = parse_text(p, path, buf, len, 1);
  bg_free(buf);
  return rc;
}

int ctba_params_set_string(ctba_params *p, const char *assignment) {
  if (!p || !assignment) return BG_EARG;
  if (strchr(assignment, '\n')) {
    set_err(p, "--set", 1, (int)(strchr(assignment, '\n') - assignment) + 1,
            "a --set value must be one line");
    return BG_ESYNTAX;
  }
  if (assignment[strspn(assignment, " \t")] == '\0' || assignment[strspn(assignment, " \t")] == '#') {
    set_err(p, "--set", 1, 1, "expected NAME=VALUE[unit]");
    return BG_ESYNTAX;
  }
  return parse_text(p, "--set", assignment, strlen(assignment), 0);
}

int ctba_params_set(ctba_params *p, int id, double si) {
  const char *bad;
  if (!p) return BG_EARG;
  if (id < 0 || id >= CTBA_NPARAMS) {
    set_err(p, NULL, 0, 0, "no parameter with index %d", id);
    return BG_ENAME;
  }
  bad = sign_violation(id, si);
  if (bad) {
    char vb[32];
    fmt_msg(vb, sizeof vb, si);
    set_err(p, NULL, 0, 0, "%s must be %s (got %s %s)", ctba_param_table[id].name, bad, vb,
            info_table()[id].unit);
    return BG_EVALUE;
  }
  p->st.v[id] = si;
  p->st.expl[id] = 1;
  p->st.loc[id].file = NULL;
  p->st.loc[id].line = p->st.loc[id].col = 0;
  p->st.loc[id].seq = ++p->seq;
  derive(&p->st);
  p->errmsg[0] = '\0';
  return BG_OK;
}

/* ---- access ---- */

bg_units *ctba_params_units(const ctba_params *p) { return p ? p->units : NULL; }

double ctba_params_get(const ctba_params *p, int id) {
  if (!p || id < 0 || id >= CTBA_NPARAMS) return NAN;
  return p->st.v[id];
}

int ctba_params_get_by_name(const ctba_params *p, const char *name, double *si) {
  int id = ctba_param_lookup(name);
  if (!p || !si) return BG_EARG;
  if (id < 0) return BG_ENAME;
  *si = p->st.v[id];
  return BG_OK;
}

int ctba_params_is_explicit(const ctba_params *p, int id) {
  return p && id >= 0 && id < CTBA_NPARAMS && p->st.expl[id];
}

int ctba_params_is_derived(const ctba_params *p, int id) {
  return p && id >= 0 && id < CTBA_NPARAMS && p->st.derived[id];
}

int ctba_params_next(const ctba_params *p, int *pos, ctba_param_item *it) {
  const ctba_param_info *inf;
  int id;
  if (!p || !pos || !it || *pos < 0 || *pos >= CTBA_NPARAMS) return 0;
  id = (*pos)++;
  inf = &info_table()[id];
  it->id = id;
  it->name = inf->name;
  it->unit = inf->unit;
  it->meaning = inf->meaning;
  it->value = p->st.v[id];
  it->set = is_set(&p->st, id);
  it->model = !(inf->flags & CTBA_PF_AUX);
  it->is_explicit = p->st.expl[id];
  it->derived = p->st.derived[id];
  return 1;
}

/* ---- writing ---- */

static const char *derivation_rule(int id) {
  switch (id) {
  case CTBA_P_M_T: return "m_t = m_s + 4 m_us";
  case CTBA_P_M_S: return "m_s = m_t - 4 m_us";
  case CTBA_P_K_TRB: return "k_trb = beam_G beam_J / L_b";
  case CTBA_P_EI_P: return "EI_p = beam_E beam_I_p";
  case CTBA_P_EI_S: return "EI_s = beam_E beam_I_s";
  default: return "";
  }
}

int ctba_params_write(const ctba_params *p, FILE *out) {
  int sec, i;
  if (!p || !out) return BG_EARG;
  fprintf(out, "# ctba vehicle parameters: one `name = value unit` per line, SI when no unit.\n"
               "# Lines starting with '#' are comments; derived and unset values are shown as\n"
               "# comments and follow from the others when this file is read back.\n");
  for (sec = 0; sec < CTBA_NSECTIONS; sec++) {
    fprintf(out, "\n# ---- %s ----\n", section_titles[sec]);
    for (i = 0; i < CTBA_NPARAMS; i++) {
      const ctba_param_info *inf = &info_table()[i];
      char assign[96], num[32];
      if ((int)inf->section != sec) continue;
      if (!is_set(&p->st, i)) {
        snprintf(assign, sizeof assign, "# %-9s = (not set)", inf->name);
        fprintf(out, "%-36s # %s [%s]\n", assign, inf->meaning, inf->symbol);
        continue;
      }
      fmt_double(num, sizeof num, p->st.v[i]);
      snprintf(assign, sizeof assign, "%s%-9s = %s%s%s", p->st.derived[i] ? "# " : "", inf->name,
               num, strcmp(inf->unit, "1") ? " " : "", strcmp(inf->unit, "1") ? inf->unit : "");
      if (p->st.derived[i])
        fprintf(out, "%-36s # derived: %s; %s [%s]\n", assign, derivation_rule(i), inf->meaning,
                inf->symbol);
      else
        fprintf(out, "%-36s # %s [%s]\n", assign, inf->meaning, inf->symbol);
    }
  }
  fflush(out);
  return ferror(out) ? BG_EIO : BG_OK;
}
