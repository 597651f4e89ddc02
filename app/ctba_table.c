/*
** ctba_table.c -- column tables and their CSV form (see ctba_out.h).
**
** A ctba_table keeps one contiguous array per column (what the MAT writer and the plots want);
** rows grow by doubling, every column at once.  CSV goes through a bg_afile, so a failed write
** leaves no file under the final name.
*/
#ifndef _POSIX_C_SOURCE
#define _POSIX_C_SOURCE 200809L
#endif

#include "ctba_out.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

/* Format a double as %.<prec>g, with NaN, Inf and -Inf spelled out. */
void ctba_fmt_double(char *buf, size_t n, double v, int prec) {
  if (isnan(v))
    snprintf(buf, n, "NaN");
  else if (isinf(v))
    snprintf(buf, n, v > 0 ? "Inf" : "-Inf");
  else
    snprintf(buf, n, "%.*g", prec, v);
}

/* ---- column tables ------------------------------------------------------------------------ */

struct ctba_table {
  size_t ncols, cap_cols;
  size_t nrows, cap_rows;
  char **names;
  char **units;
  double **cols;   /* cols[j][i]: row i of column j */
};

ctba_table *ctba_table_new(void) { return bg_calloc(1, sizeof(ctba_table)); }

void ctba_table_free(ctba_table **tp) {
  ctba_table *t;
  size_t j;
  if (!tp || !*tp) return;
  t = *tp;
  for (j = 0; j < t->ncols; j++) {
    bg_free(t->names[j]);
    bg_free(t->units[j]);
    bg_free(t->cols[j]);
  }
  bg_free(t->names);
  bg_free(t->units);
  bg_free(t->cols);
  bg_free(t);
  *tp = NULL;
}

int ctba_table_find(const ctba_table *t, const char *name) {
  size_t j;
  if (!t || !name) return -1;
  for (j = 0; j < t->ncols; j++)
    if (strcmp(t->names[j], name) == 0) return (int)j;
  return -1;
}

int ctba_table_add_column(ctba_table *t, const char *name, const char *unit) {
  char *n, *u;
  if (!t || !name) return BG_EARG;
  if (t->nrows > 0) return BG_ESTATE;
  if (!*name || ctba_table_find(t, name) >= 0) return BG_ENAME;
  if (t->ncols == t->cap_cols) {
    size_t cap = t->cap_cols ? 2 * t->cap_cols : 8;
    char **nn, **nu;
    double **nc;
    nn = bg_realloc(t->names, cap * sizeof *nn);
    if (!nn) return BG_ENOMEM;
    t->names = nn;
    nu = bg_realloc(t->units, cap * sizeof *nu);
    if (!nu) return BG_ENOMEM;
    t->units = nu;
    nc = bg_realloc(t->cols, cap * sizeof *nc);
    if (!nc) return BG_ENOMEM;
    t->cols = nc;
    t->cap_cols = cap;
  }
  n = bg_strdup(name);
  u = bg_strdup(unit ? unit : "");
  if (!n || !u) {
    bg_free(n);
    bg_free(u);
    return BG_ENOMEM;
  }
  t->names[t->ncols] = n;
  t->units[t->ncols] = u;
  t->cols[t->ncols] = NULL;
  t->ncols++;
  return BG_OK;
}

int ctba_table_append_row(ctba_table *t, const double *values) {
  size_t j;
  if (!t || !values) return BG_EARG;
  if (t->ncols == 0) return BG_ESTATE;
  if (t->nrows == t->cap_rows) {
    size_t cap = t->cap_rows ? 2 * t->cap_rows : 64;
    /* Columns that grew before a failure keep their larger block; cap_rows only moves once
    ** every column has room. */
    for (j = 0; j < t->ncols; j++) {
      double *c = bg_realloc(t->cols[j], cap * sizeof *c);
      if (!c) return BG_ENOMEM;
      t->cols[j] = c;
    }
    t->cap_rows = cap;
  }
  for (j = 0; j < t->ncols; j++) t->cols[j][t->nrows] = values[j];
  t->nrows++;
  return BG_OK;
}

size_t ctba_table_ncols(const ctba_table *t) { return t ? t->ncols : 0; }
size_t ctba_table_nrows(const ctba_table *t) { return t ? t->nrows : 0; }

const char *ctba_table_name(const ctba_table *t, size_t col) {
  return t && col < t->ncols ? t->names[col] : NULL;
}

const char *ctba_table_unit(const ctba_table *t, size_t col) {
  return t && col < t->ncols ? t->units[col] : NULL;
}

const double *ctba_table_column(const ctba_table *t, size_t col) {
  return t && col < t->ncols ? t->cols[col] : NULL;
}

/* One CSV field, quoted when it holds a separator, a quote or a line break. */
static void csv_field(FILE *out, const char *s) {
  if (!strpbrk(s, ",\"\r\n")) {
    fputs(s, out);
    return;
  }
  fputc('"', out);
  for (; *s; s++) {
    if (*s == '"') fputc('"', out);
    fputc(*s, out);
  }
  fputc('"', out);
}

int ctba_table_print_csv(const ctba_table *t, FILE *out) {
  size_t i, j;
  char num[40];
  if (!t || !out) return BG_EARG;
  for (j = 0; j < t->ncols; j++) {
    size_t n = strlen(t->names[j]) + strlen(t->units[j]) + 4;
    char *h = bg_malloc(n);
    if (!h) return BG_ENOMEM;
    if (*t->units[j])
      snprintf(h, n, "%s [%s]", t->names[j], t->units[j]);
    else
      snprintf(h, n, "%s", t->names[j]);
    if (j) fputc(',', out);
    csv_field(out, h);
    bg_free(h);
  }
  fputc('\n', out);
  for (i = 0; i < t->nrows; i++) {
    for (j = 0; j < t->ncols; j++) {
      ctba_fmt_double(num, sizeof num, t->cols[j][i], 9);
      if (j) fputc(',', out);
      fputs(num, out);
    }
    fputc('\n', out);
  }
  return ferror(out) ? BG_EIO : BG_OK;
}

int ctba_table_write_csv(const ctba_table *t, const char *path, char *err, size_t errlen) {
  bg_afile *af;
  int rc;
  if (!t) return BG_EARG;
  rc = bg_afile_open(&af, path, err, errlen);
  if (rc) return rc;
  rc = ctba_table_print_csv(t, bg_afile_stream(af));
  if (rc) {
    if (rc == BG_ENOMEM) bg_cli_err(err, errlen, rc, "out of memory");
    else bg_cli_err(err, errlen, rc, "cannot write '%s'", path);
    bg_afile_abort(&af);
    return rc;
  }
  return bg_afile_commit(&af, err, errlen);
}

