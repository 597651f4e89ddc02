/*
** ctba_out.c -- the output layer (see ctba_out.h): atomic files, column tables and their CSV
** and MAT writers, a streaming JSON writer, PLplot figures and an HTML report.
**
** Everything that ends up in a file is produced either into a growable string buffer (sbuf:
** JSON, HTML body) or straight into the stream of a ctba_afile, whose temporary lives in the
** destination directory so that the final rename(2) is atomic.  Libraries that insist on
** opening the file by name (matio, PLplot's cairo drivers) are given the temporary's name
** after its stream is closed.  A ctba_table keeps one contiguous array per column (what the
** MAT writer and the plots want); rows grow by doubling.  A figure is a plain description
** (panels of copied series) rendered on demand into a fresh PLplot stream created with
** plmkstrm and ended with plend1, so any number of figures can be written in one process.
** Text sizes are set in pixels of the page whatever its size; an axis that is zero to round-off
** is drawn over a fixed -1 .. 1, and "^2" in a label becomes a superscript.
*/
#ifndef _POSIX_C_SOURCE
#define _POSIX_C_SOURCE 200809L
#endif

#include "ctba_out.h"

#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/types.h>
#include <unistd.h>

#include <matio.h>
#include <plplot/plplot.h>

#include "bg_mem.h"

/* ---- small helpers ------------------------------------------------------------------------ */

static void set_err(char *err, size_t errlen, const char *fmt, ...) {
  va_list ap;
  if (!err || errlen == 0) return;
  va_start(ap, fmt);
  vsnprintf(err, errlen, fmt, ap);
  va_end(ap);
}

/* Format a double as %.<prec>g, with NaN, Inf and -Inf spelled out. */
static void fmt_double(char *buf, size_t n, double v, int prec) {
  if (isnan(v))
    snprintf(buf, n, "NaN");
  else if (isinf(v))
    snprintf(buf, n, v > 0 ? "Inf" : "-Inf");
  else
    snprintf(buf, n, "%.*g", prec, v);
}

/* Growable string buffer; oom is sticky and every append after it is a no-op. */
typedef struct sbuf {
  char *p;
  size_t len, cap;
  int oom;
} sbuf;

static int sb_reserve(sbuf *b, size_t extra) {
  size_t need, cap;
  char *np;
  if (b->oom) return BG_ENOMEM;
  need = b->len + extra + 1;
  if (need <= b->cap) return BG_OK;
  cap = b->cap ? b->cap : 256;
  while (cap < need) cap *= 2;
  np = bg_realloc(b->p, cap);
  if (!np) {
    b->oom = 1;
    return BG_ENOMEM;
  }
  b->p = np;
  b->cap = cap;
  return BG_OK;
}

static void sb_add(sbuf *b, const char *s, size_t n) {
  if (sb_reserve(b, n)) return;
  memcpy(b->p + b->len, s, n);
  b->len += n;
  b->p[b->len] = 0;
}

static void sb_puts(sbuf *b, const char *s) { sb_add(b, s, strlen(s)); }

static void sb_printf(sbuf *b, const char *fmt, ...) {
  va_list ap;
  int n;
  char small[256];
  va_start(ap, fmt);
  n = vsnprintf(small, sizeof small, fmt, ap);
  va_end(ap);
  if (n < 0) return;
  if ((size_t)n < sizeof small) {
    sb_add(b, small, (size_t)n);
    return;
  }
  if (sb_reserve(b, (size_t)n)) return;
  va_start(ap, fmt);
  vsnprintf(b->p + b->len, (size_t)n + 1, fmt, ap);
  va_end(ap);
  b->len += (size_t)n;
}

static void sb_free(sbuf *b) {
  bg_free(b->p);
  b->p = NULL;
  b->len = b->cap = 0;
  b->oom = 0;
}

/* ---- files -------------------------------------------------------------------------------- */

int ctba_mkdir_p(const char *dir, char *err, size_t errlen) {
  char *p, *s;
  struct stat st;
  int rc = BG_OK;
  if (!dir || !*dir) {
    set_err(err, errlen, "empty output directory name");
    return BG_EARG;
  }
  p = bg_strdup(dir);
  if (!p) {
    set_err(err, errlen, "out of memory");
    return BG_ENOMEM;
  }
  for (s = p + 1;; s++) {
    int last = (*s == 0);
    if (*s != '/' && !last) continue;
    *s = 0;
    if (mkdir(p, 0777) != 0) {
      int e = errno;
      if (e != EEXIST) {
        set_err(err, errlen, "cannot create directory '%s': %s", p, strerror(e));
        rc = BG_EIO;
        break;
      }
      if (stat(p, &st) != 0 || !S_ISDIR(st.st_mode)) {
        set_err(err, errlen, "'%s' exists and is not a directory", p);
        rc = BG_EIO;
        break;
      }
    }
    if (last) break;
    *s = '/';
    while (s[1] == '/') s++;
    if (s[1] == 0) break;
  }
  bg_free(p);
  return rc;
}

struct ctba_afile {
  char *path;   /* final name */
  char *tmp;    /* temporary in the same directory */
  FILE *f;      /* NULL once closed (or when a library writes by name) */
};

static void afile_destroy(ctba_afile *af) {
  if (!af) return;
  if (af->f) fclose(af->f);
  bg_free(af->path);
  bg_free(af->tmp);
  bg_free(af);
}

int ctba_afile_open(ctba_afile **out, const char *path, char *err, size_t errlen) {
  ctba_afile *af;
  const char *slash, *base;
  size_t dirlen, n;
  int fd;
  mode_t mask;
  if (!out) return BG_EARG;
  *out = NULL;
  if (!path || !*path) {
    set_err(err, errlen, "empty output file name");
    return BG_EARG;
  }
  slash = strrchr(path, '/');
  base = slash ? slash + 1 : path;
  if (!*base) {
    set_err(err, errlen, "output path '%s' names a directory", path);
    return BG_EARG;
  }
  dirlen = slash ? (size_t)(slash - path) + 1 : 0; /* includes the '/' */
  af = bg_calloc(1, sizeof *af);
  if (!af) goto oom;
  af->path = bg_strdup(path);
  n = dirlen + 1 + strlen(base) + 8 + 1;           /* dir "." base ".XXXXXX" NUL */
  af->tmp = bg_malloc(n);
  if (!af->path || !af->tmp) goto oom;
  snprintf(af->tmp, n, "%.*s.%s.XXXXXX", (int)dirlen, path, base);
  fd = mkstemp(af->tmp);
  if (fd < 0) {
    set_err(err, errlen, "cannot create '%s': %s", path, strerror(errno));
    afile_destroy(af);
    return BG_EIO;
  }
  mask = umask(0);
  umask(mask);
  if (fchmod(fd, 0666 & ~mask) != 0 || !(af->f = fdopen(fd, "wb"))) {
    set_err(err, errlen, "cannot write '%s': %s", path, strerror(errno));
    close(fd);
    unlink(af->tmp);
    afile_destroy(af);
    return BG_EIO;
  }
  *out = af;
  return BG_OK;
oom:
  afile_destroy(af);
  set_err(err, errlen, "out of memory");
  return BG_ENOMEM;
}

FILE *ctba_afile_stream(ctba_afile *af) { return af ? af->f : NULL; }

void ctba_afile_abort(ctba_afile **af) {
  if (!af || !*af) return;
  if ((*af)->f) fclose((*af)->f);
  (*af)->f = NULL;
  unlink((*af)->tmp);
  afile_destroy(*af);
  *af = NULL;
}

int ctba_afile_commit(ctba_afile **afp, char *err, size_t errlen) {
  ctba_afile *af;
  int e = 0;
  if (!afp || !*afp) return BG_EARG;
  af = *afp;
  if (af->f) {
    if (fflush(af->f) != 0 || ferror(af->f)) e = errno ? errno : EIO;
    if (!e && fsync(fileno(af->f)) != 0 && errno != EINVAL && errno != EROFS) e = errno;
    if (fclose(af->f) != 0 && !e) e = errno ? errno : EIO;
    af->f = NULL;
  }
  if (!e && rename(af->tmp, af->path) != 0) e = errno;
  if (e) {
    set_err(err, errlen, "cannot write '%s': %s", af->path, strerror(e));
    ctba_afile_abort(afp);
    return BG_EIO;
  }
  afile_destroy(af);
  *afp = NULL;
  return BG_OK;
}

/* An afile whose temporary is to be written by a library that opens it by name. */
static int afile_open_named(ctba_afile **af, const char *path, char *err, size_t errlen) {
  int rc = ctba_afile_open(af, path, err, errlen);
  if (rc) return rc;
  fclose((*af)->f);
  (*af)->f = NULL;
  return BG_OK;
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
      fmt_double(num, sizeof num, t->cols[j][i], 9);
      if (j) fputc(',', out);
      fputs(num, out);
    }
    fputc('\n', out);
  }
  return ferror(out) ? BG_EIO : BG_OK;
}

int ctba_table_write_csv(const ctba_table *t, const char *path, char *err, size_t errlen) {
  ctba_afile *af;
  int rc;
  if (!t) return BG_EARG;
  rc = ctba_afile_open(&af, path, err, errlen);
  if (rc) return rc;
  rc = ctba_table_print_csv(t, ctba_afile_stream(af));
  if (rc) {
    set_err(err, errlen, rc == BG_ENOMEM ? "out of memory" : "cannot write '%s'", path);
    ctba_afile_abort(&af);
    return rc;
  }
  return ctba_afile_commit(&af, err, errlen);
}

/* ---- MAT files ------------------------------------------------------------------------------- */

#define MAT_NAME_MAX 63   /* MATLAB's namelengthmax */

void ctba_mat_identifier(const char *name, char *out, size_t outlen) {
  size_t k = 0, lim;
  const unsigned char *s = (const unsigned char *)(name ? name : "");
  if (!out || outlen == 0) return;
  lim = outlen - 1 < MAT_NAME_MAX ? outlen - 1 : MAT_NAME_MAX;
  if (!((*s >= 'A' && *s <= 'Z') || (*s >= 'a' && *s <= 'z')) && k < lim) out[k++] = 'x';
  for (; *s && k < lim; s++) {
    int ok = (*s >= 'A' && *s <= 'Z') || (*s >= 'a' && *s <= 'z') || (*s >= '0' && *s <= '9') ||
             *s == '_';
    out[k++] = ok ? (char)*s : '_';
  }
  out[k] = 0;
}

typedef char mat_name[MAT_NAME_MAX + 1];

/* Sanitized, distinct variable names for the columns; "units" is taken by the units struct. */
static void mat_names(const ctba_table *t, mat_name *names) {
  size_t j, i;
  for (j = 0; j < t->ncols; j++) {
    mat_name base;
    int k = 1;
    ctba_mat_identifier(t->names[j], base, sizeof base);
    strcpy(names[j], base);
    for (;;) {
      int clash = strcmp(names[j], "units") == 0;
      for (i = 0; i < j && !clash; i++) clash = strcmp(names[i], names[j]) == 0;
      if (!clash) break;
      k++;
      {
        char suffix[24];
        int sl = snprintf(suffix, sizeof suffix, "_%d", k);
        size_t keep = strlen(base);
        if (keep + (size_t)sl > MAT_NAME_MAX) keep = MAT_NAME_MAX - (size_t)sl;
        snprintf(names[j], sizeof names[j], "%.*s%s", (int)keep, base, suffix);
      }
    }
  }
}

int ctba_table_write_mat(const ctba_table *t, const char *path, char *err, size_t errlen) {
  static char empty[1] = "";
  ctba_afile *af = NULL;
  mat_t *mat = NULL;
  mat_name *names = NULL;
  const char **fields = NULL;
  matvar_t *v, *units = NULL;
  size_t j, dims[2];
  int rc;
  if (!t) return BG_EARG;
  names = bg_malloc((t->ncols ? t->ncols : 1) * sizeof *names);
  fields = bg_malloc((t->ncols ? t->ncols : 1) * sizeof *fields);
  if (!names || !fields) {
    rc = BG_ENOMEM;
    set_err(err, errlen, "out of memory");
    goto done;
  }
  mat_names(t, names);
  for (j = 0; j < t->ncols; j++) fields[j] = names[j];
  rc = afile_open_named(&af, path, err, errlen);
  if (rc) goto done;
  rc = BG_EIO;
  mat = Mat_CreateVer(af->tmp, NULL, MAT_FT_MAT5);
  if (!mat) {
    set_err(err, errlen, "cannot write MAT file '%s'", path);
    goto done;
  }
  for (j = 0; j < t->ncols; j++) {
    dims[0] = t->nrows;
    dims[1] = 1;
    v = Mat_VarCreate(names[j], MAT_C_DOUBLE, MAT_T_DOUBLE, 2, dims,
                      t->cols[j] ? (void *)t->cols[j] : (void *)empty, MAT_F_DONT_COPY_DATA);
    if (!v || Mat_VarWrite(mat, v, MAT_COMPRESSION_NONE) != 0) {
      Mat_VarFree(v);
      set_err(err, errlen, "cannot write variable '%s' to '%s'", names[j], path);
      goto done;
    }
    Mat_VarFree(v);
  }
  dims[0] = dims[1] = 1;
  units = Mat_VarCreateStruct("units", 2, dims, fields, (unsigned)t->ncols);
  if (!units) {
    set_err(err, errlen, "cannot write the units of '%s'", path);
    goto done;
  }
  for (j = 0; j < t->ncols; j++) {
    size_t len = strlen(t->units[j]);
    dims[0] = len ? 1 : 0;
    dims[1] = len;
    v = Mat_VarCreate(NULL, MAT_C_CHAR, MAT_T_UINT8, 2, dims, len ? t->units[j] : empty,
                      MAT_F_DONT_COPY_DATA);
    if (!v) {
      set_err(err, errlen, "cannot write the units of '%s'", path);
      goto done;
    }
    Mat_VarSetStructFieldByName(units, names[j], 0, v);
  }
  if (Mat_VarWrite(mat, units, MAT_COMPRESSION_NONE) != 0) {
    set_err(err, errlen, "cannot write the units of '%s'", path);
    goto done;
  }
  rc = BG_OK;
done:
  Mat_VarFree(units);
  if (mat && Mat_Close(mat) != 0 && rc == BG_OK) {
    set_err(err, errlen, "cannot write MAT file '%s'", path);
    rc = BG_EIO;
  }
  if (af) {
    if (rc == BG_OK)
      rc = ctba_afile_commit(&af, err, errlen);
    else
      ctba_afile_abort(&af);
  }
  bg_free(names);
  bg_free(fields);
  return rc;
}

/* ---- JSON ------------------------------------------------------------------------------------ */

typedef struct jframe {
  char kind;       /* '{' or '[' */
  char have_key;   /* object: a key was written and awaits its value */
  size_t count;    /* members or elements so far */
} jframe;

struct ctba_json {
  sbuf buf;
  FILE *out;       /* NULL: write into buf */
  jframe *stack;
  size_t depth, cap;
  int have_top;    /* the top-level value has been started */
  int finished;
  int status;      /* sticky error */
  char errmsg[160];
};

static ctba_json *json_new(FILE *out) {
  ctba_json *j = bg_calloc(1, sizeof *j);
  if (j) j->out = out;
  return j;
}

ctba_json *ctba_json_new(void) { return json_new(NULL); }
ctba_json *ctba_json_new_stream(FILE *out) { return out ? json_new(out) : NULL; }

void ctba_json_free(ctba_json **jp) {
  if (!jp || !*jp) return;
  sb_free(&(*jp)->buf);
  bg_free((*jp)->stack);
  bg_free(*jp);
  *jp = NULL;
}

const char *ctba_json_errmsg(const ctba_json *j) { return j ? j->errmsg : ""; }

static int json_fail(ctba_json *j, int status, const char *msg) {
  if (!j->status) {
    j->status = status;
    snprintf(j->errmsg, sizeof j->errmsg, "json: %s", msg);
  }
  return j->status;
}

static void jput(ctba_json *j, const char *s, size_t n) {
  if (j->out)
    fwrite(s, 1, n, j->out);
  else
    sb_add(&j->buf, s, n);
}

static void jputs(ctba_json *j, const char *s) { jput(j, s, strlen(s)); }

static void jnewline(ctba_json *j, size_t depth) {
  static const char spaces[] = "                                ";
  size_t n = 2 * depth;
  jput(j, "\n", 1);
  while (n > 0) {
    size_t k = n < sizeof spaces - 1 ? n : sizeof spaces - 1;
    jput(j, spaces, k);
    n -= k;
  }
}

static int jcheck_io(ctba_json *j) {
  if (j->buf.oom) return json_fail(j, BG_ENOMEM, "out of memory");
  if (j->out && ferror(j->out)) return json_fail(j, BG_EIO, "write error");
  return j->status;
}

/* Decode one UTF-8 sequence at s (n bytes left); returns its length, 0 if invalid. */
static size_t utf8_len(const unsigned char *s, size_t n) {
  uint32_t cp;
  size_t len, k;
  if (s[0] < 0x80) return 1;
  if (s[0] >= 0xC2 && s[0] <= 0xDF) len = 2, cp = s[0] & 0x1Fu;
  else if (s[0] >= 0xE0 && s[0] <= 0xEF) len = 3, cp = s[0] & 0x0Fu;
  else if (s[0] >= 0xF0 && s[0] <= 0xF4) len = 4, cp = s[0] & 0x07u;
  else return 0;
  if (len > n) return 0;
  for (k = 1; k < len; k++) {
    if ((s[k] & 0xC0) != 0x80) return 0;
    cp = (cp << 6) | (s[k] & 0x3Fu);
  }
  if ((len == 3 && cp < 0x800) || (len == 4 && (cp < 0x10000 || cp > 0x10FFFF)) ||
      (cp >= 0xD800 && cp <= 0xDFFF))
    return 0;
  return len;
}

static void jstring(ctba_json *j, const char *str) {
  const unsigned char *s = (const unsigned char *)str;
  size_t n = strlen(str);
  jput(j, "\"", 1);
  while (n > 0) {
    const unsigned char c = *s;
    size_t run = 0;
    char esc[8];
    while (run < n && s[run] >= 0x20 && s[run] < 0x80 && s[run] != '"' && s[run] != '\\') run++;
    if (run) {
      jput(j, (const char *)s, run);
      s += run;
      n -= run;
      continue;
    }
    if (c >= 0x80) {
      size_t len = utf8_len(s, n);
      if (len) {
        jput(j, (const char *)s, len);
      } else {
        len = 1;
        jputs(j, "\\ufffd");
      }
      s += len;
      n -= len;
      continue;
    }
    switch (c) {
    case '"': jputs(j, "\\\""); break;
    case '\\': jputs(j, "\\\\"); break;
    case '\b': jputs(j, "\\b"); break;
    case '\f': jputs(j, "\\f"); break;
    case '\n': jputs(j, "\\n"); break;
    case '\r': jputs(j, "\\r"); break;
    case '\t': jputs(j, "\\t"); break;
    default:
      snprintf(esc, sizeof esc, "\\u%04x", c);
      jputs(j, esc);
    }
    s++;
    n--;
  }
  jput(j, "\"", 1);
}

/* Position for a value: the comma and line break inside an array, the key check inside an
** object, the single top-level value otherwise. */
static int jvalue(ctba_json *j) {
  jframe *fr;
  if (j->status) return j->status;
  if (j->finished) return json_fail(j, BG_ESTATE, "value after the document was finished");
  if (j->depth == 0) {
    if (j->have_top) return json_fail(j, BG_ESTATE, "a second top-level value");
    j->have_top = 1;
    return BG_OK;
  }
  fr = &j->stack[j->depth - 1];
  if (fr->kind == '{') {
    if (!fr->have_key) return json_fail(j, BG_ESTATE, "value in an object without a key");
    fr->have_key = 0;
    return BG_OK;
  }
  if (fr->count++) jput(j, ",", 1);
  jnewline(j, j->depth);
  return BG_OK;
}

static int jbegin(ctba_json *j, char kind) {
  int rc;
  if (!j) return BG_EARG;
  if ((rc = jvalue(j))) return rc;
  if (j->depth == j->cap) {
    size_t cap = j->cap ? 2 * j->cap : 8;
    jframe *ns = bg_realloc(j->stack, cap * sizeof *ns);
    if (!ns) return json_fail(j, BG_ENOMEM, "out of memory");
    j->stack = ns;
    j->cap = cap;
  }
  j->stack[j->depth].kind = kind;
  j->stack[j->depth].have_key = 0;
  j->stack[j->depth].count = 0;
  j->depth++;
  jput(j, kind == '{' ? "{" : "[", 1);
  return jcheck_io(j);
}

static int jend(ctba_json *j, char kind) {
  jframe *fr;
  if (!j) return BG_EARG;
  if (j->status) return j->status;
  if (j->depth == 0 || j->stack[j->depth - 1].kind != kind)
    return json_fail(j, BG_ESTATE, kind == '{' ? "end of an object that is not open"
                                               : "end of an array that is not open");
  fr = &j->stack[j->depth - 1];
  if (fr->have_key) return json_fail(j, BG_ESTATE, "key without a value");
  j->depth--;
  if (fr->count) jnewline(j, j->depth);
  jput(j, kind == '{' ? "}" : "]", 1);
  return jcheck_io(j);
}

int ctba_json_begin_object(ctba_json *j) { return jbegin(j, '{'); }
int ctba_json_end_object(ctba_json *j) { return jend(j, '{'); }
int ctba_json_begin_array(ctba_json *j) { return jbegin(j, '['); }
int ctba_json_end_array(ctba_json *j) { return jend(j, '['); }

int ctba_json_key(ctba_json *j, const char *key) {
  jframe *fr;
  if (!j) return BG_EARG;
  if (j->status) return j->status;
  if (!key) return json_fail(j, BG_EARG, "NULL key");
  if (j->depth == 0 || j->stack[j->depth - 1].kind != '{')
    return json_fail(j, BG_ESTATE, "key outside an object");
  fr = &j->stack[j->depth - 1];
  if (fr->have_key) return json_fail(j, BG_ESTATE, "two keys in a row");
  if (fr->count++) jput(j, ",", 1);
  jnewline(j, j->depth);
  jstring(j, key);
  jput(j, ": ", 2);
  fr->have_key = 1;
  return jcheck_io(j);
}

static void jnum(ctba_json *j, double v) {
  char num[40];
  if (!isfinite(v)) {
    jputs(j, "null");
    return;
  }
  snprintf(num, sizeof num, "%.10g", v);
  jputs(j, num);
}

int ctba_json_number(ctba_json *j, double v) {
  int rc;
  if (!j) return BG_EARG;
  if ((rc = jvalue(j))) return rc;
  jnum(j, v);
  return jcheck_io(j);
}

int ctba_json_integer(ctba_json *j, long long v) {
  char num[32];
  int rc;
  if (!j) return BG_EARG;
  if ((rc = jvalue(j))) return rc;
  snprintf(num, sizeof num, "%lld", v);
  jputs(j, num);
  return jcheck_io(j);
}

int ctba_json_string(ctba_json *j, const char *s) {
  int rc;
  if (!j) return BG_EARG;
  if ((rc = jvalue(j))) return rc;
  if (s)
    jstring(j, s);
  else
    jputs(j, "null");
  return jcheck_io(j);
}

int ctba_json_bool(ctba_json *j, int v) {
  int rc;
  if (!j) return BG_EARG;
  if ((rc = jvalue(j))) return rc;
  jputs(j, v ? "true" : "false");
  return jcheck_io(j);
}

int ctba_json_null(ctba_json *j) {
  int rc;
  if (!j) return BG_EARG;
  if ((rc = jvalue(j))) return rc;
  jputs(j, "null");
  return jcheck_io(j);
}

int ctba_json_number_array(ctba_json *j, const double *v, size_t n) {
  size_t i;
  int rc;
  if (!j) return BG_EARG;
  if (!v && n) return json_fail(j, BG_EARG, "NULL array");
  if ((rc = jvalue(j))) return rc;
  jput(j, "[", 1);
  for (i = 0; i < n; i++) {
    if (i) jput(j, ", ", 2);
    jnum(j, v[i]);
  }
  jput(j, "]", 1);
  return jcheck_io(j);
}

int ctba_json_finish(ctba_json *j) {
  if (!j) return BG_EARG;
  if (j->status) return j->status;
  if (j->finished) return json_fail(j, BG_ESTATE, "document finished twice");
  if (j->depth) return json_fail(j, BG_ESTATE, "document ends inside an object or array");
  if (!j->have_top) return json_fail(j, BG_ESTATE, "empty document");
  jput(j, "\n", 1);
  j->finished = 1;
  if (j->out && fflush(j->out) != 0) return json_fail(j, BG_EIO, "write error");
  return jcheck_io(j);
}

const char *ctba_json_text(const ctba_json *j, size_t *len) {
  if (len) *len = j && j->buf.p ? j->buf.len : 0;
  return j && j->buf.p ? j->buf.p : "";
}

int ctba_json_write_file(ctba_json *j, const char *path, char *err, size_t errlen) {
  ctba_afile *af;
  int rc;
  if (!j || j->out) {
    set_err(err, errlen, "json: only a buffer writer can be written to a file");
    return BG_EARG;
  }
  if (!j->finished && ctba_json_finish(j) != BG_OK) {
    set_err(err, errlen, "%s", j->errmsg);
    return j->status;
  }
  if (j->status) {
    set_err(err, errlen, "%s", j->errmsg);
    return j->status;
  }
  rc = ctba_afile_open(&af, path, err, errlen);
  if (rc) return rc;
  fwrite(j->buf.p, 1, j->buf.len, ctba_afile_stream(af));
  return ctba_afile_commit(&af, err, errlen);
}

/* ---- plots ----------------------------------------------------------------------------------- */

/* Colour map 0: 0 background, 1 axes and text, 2 grid, then the series palette. */
#define COL_BG 0
#define COL_FG 1
#define COL_GRID 2
#define COL_FIRST 3
static const unsigned char palette[][3] = {
    {255, 255, 255}, {0, 0, 0}, {215, 215, 215},
    {31, 119, 180}, {214, 39, 40}, {44, 160, 44}, {255, 127, 14},
    {148, 103, 189}, {140, 86, 75}, {227, 119, 194}, {23, 190, 207},
    {0, 0, 0}};
#define NPALETTE ((int)(sizeof palette / sizeof palette[0]))
#define NLINE_COLOURS 8                     /* palette[COL_FIRST .. COL_FIRST+7] */
#define COL_MARK0 (NPALETTE - 1)            /* first marker series is black */

static const int line_styles[] = {1, 4, 2, 3};   /* solid, long-short dash, short, long */
static const char *const marker_glyphs[] = {"\xe2\x97\x8b", "\xe2\x96\xa0", "\xe2\x96\xb3",
                                            "\xe2\x97\x86", "\xc3\x97"};  /* o, square, ^, <>, x */
static const int marker_colours[] = {COL_MARK0, COL_FIRST + 1, COL_FIRST + 2, COL_FIRST + 4,
                                     COL_FIRST + 3};
#define NMARKERS ((int)(sizeof marker_glyphs / sizeof marker_glyphs[0]))

typedef struct series {
  int markers;
  char *label;   /* NULL: not in the legend */
  double *x, *y;
  size_t n;
  int colour, style;
  const char *glyph;
} series;

typedef struct panel {
  char *title, *xlabel, *ylabel;
  series *s;
  size_t ns, cap;
  int nlines, nmarks;
} panel;

struct ctba_figure {
  int nrows, ncols;
  char *title;
  int width, height;
  panel *panels;
};

/* Number of characters (not bytes) in a UTF-8 string. */
static size_t utf8_chars(const char *s) {
  size_t n = 0;
  for (; *s; s++) n += ((unsigned char)*s & 0xC0) != 0x80;
  return n;
}

/* Length of a unit exponent at s ("2", "-1"): digits after an optional minus; 0 if none. */
static size_t exponent_len(const char *s) {
  size_t k = (*s == '-') ? 1 : 0, d = k;
  while (s[d] >= '0' && s[d] <= '9') d++;
  return d > k ? d : 0;
}

/* A copy of s for PLplot, or NULL: '#' doubled (PLplot's text escape), and a unit exponent
** written "^2" or "^-1" ("m/s^2", "kg m^2") raised as a superscript (#u2#d). */
static char *pl_text(const char *s) {
  size_t n = 0, e;
  const char *p;
  char *d, *q;
  if (!s) return NULL;
  for (p = s; *p; p++) n += (*p == '#') ? 2 : (*p == '^' && exponent_len(p + 1)) ? 4 : 1;
  d = bg_malloc(n + 1);
  if (!d) return NULL;
  for (p = s, q = d; *p; p++) {
    if (*p == '^' && (e = exponent_len(p + 1)) > 0) {
      *q++ = '#';
      *q++ = 'u';
      memcpy(q, p + 1, e);
      q += e;
      p += e;
      *q++ = '#';
      *q++ = 'd';
      continue;
    }
    *q++ = *p;
    if (*p == '#') *q++ = '#';
  }
  *q = 0;
  return d;
}

/* Replace *dst with an escaped copy of src (NULL clears it). */
static int set_pl_text(char **dst, const char *src) {
  char *c = NULL;
  if (src && !(c = pl_text(src))) return BG_ENOMEM;
  bg_free(*dst);
  *dst = c;
  return BG_OK;
}

ctba_figure *ctba_figure_new(int nrows, int ncols, const char *title) {
  ctba_figure *f;
  if (nrows < 1 || ncols < 1 || nrows > 16 || ncols > 16) return NULL;
  f = bg_calloc(1, sizeof *f);
  if (!f) return NULL;
  f->nrows = nrows;
  f->ncols = ncols;
  f->width = 900;
  f->height = 600;
  f->panels = bg_calloc((size_t)(nrows * ncols), sizeof *f->panels);
  if (!f->panels || set_pl_text(&f->title, title)) {
    ctba_figure_free(&f);
    return NULL;
  }
  return f;
}

void ctba_figure_free(ctba_figure **fp) {
  ctba_figure *f;
  int k;
  size_t i;
  if (!fp || !*fp) return;
  f = *fp;
  if (f->panels) {
    for (k = 0; k < f->nrows * f->ncols; k++) {
      panel *p = &f->panels[k];
      for (i = 0; i < p->ns; i++) {
        bg_free(p->s[i].label);
        bg_free(p->s[i].x);
        bg_free(p->s[i].y);
      }
      bg_free(p->s);
      bg_free(p->title);
      bg_free(p->xlabel);
      bg_free(p->ylabel);
    }
  }
  bg_free(f->panels);
  bg_free(f->title);
  bg_free(f);
  *fp = NULL;
}

int ctba_figure_set_size(ctba_figure *f, int width_px, int height_px) {
  if (!f || width_px < 100 || height_px < 100 || width_px > 10000 || height_px > 10000)
    return BG_EARG;
  f->width = width_px;
  f->height = height_px;
  return BG_OK;
}

static panel *get_panel(ctba_figure *f, int k) {
  return f && k >= 0 && k < f->nrows * f->ncols ? &f->panels[k] : NULL;
}

int ctba_figure_panel(ctba_figure *f, int k, const char *title, const char *xlabel,
                      const char *ylabel) {
  panel *p = get_panel(f, k);
  if (!p) return BG_EARG;
  if (set_pl_text(&p->title, title) || set_pl_text(&p->xlabel, xlabel) ||
      set_pl_text(&p->ylabel, ylabel))
    return BG_ENOMEM;
  return BG_OK;
}

static int add_series(ctba_figure *f, int k, int markers, const char *label, const double *x,
                      const double *y, size_t n) {
  panel *p = get_panel(f, k);
  series s;
  if (!p || (n && (!x || !y))) return BG_EARG;
  memset(&s, 0, sizeof s);
  if (p->ns == p->cap) {
    size_t cap = p->cap ? 2 * p->cap : 4;
    series *ns = bg_realloc(p->s, cap * sizeof *ns);
    if (!ns) return BG_ENOMEM;
    p->s = ns;
    p->cap = cap;
  }
  s.markers = markers;
  s.n = n;
  s.x = bg_malloc((n ? n : 1) * sizeof(double));
  s.y = bg_malloc((n ? n : 1) * sizeof(double));
  if (!s.x || !s.y || (label && !(s.label = pl_text(label)))) {
    bg_free(s.x);
    bg_free(s.y);
    bg_free(s.label);
    return BG_ENOMEM;
  }
  if (n) {
    memcpy(s.x, x, n * sizeof(double));
    memcpy(s.y, y, n * sizeof(double));
  }
  if (markers) {
    s.colour = marker_colours[p->nmarks % NMARKERS];
    s.glyph = marker_glyphs[p->nmarks % NMARKERS];
    p->nmarks++;
  } else {
    s.colour = COL_FIRST + p->nlines % NLINE_COLOURS;
    s.style = line_styles[p->nlines % (int)(sizeof line_styles / sizeof line_styles[0])];
    p->nlines++;
  }
  p->s[p->ns++] = s;
  return BG_OK;
}

int ctba_figure_line(ctba_figure *f, int panel_index, const char *label, const double *x,
                     const double *y, size_t n) {
  return add_series(f, panel_index, 0, label, x, y, n);
}

int ctba_figure_markers(ctba_figure *f, int panel_index, const char *label, const double *x,
                        const double *y, size_t n) {
  return add_series(f, panel_index, 1, label, x, y, n);
}

/* A "nice" tick spacing (1, 2 or 5 times a power of ten) giving about five intervals. */
static double nice_tick(double span) {
  if (!(span > 0) || !isfinite(span)) return 1.0;
  double raw = span / 5, p = pow(10, floor(log10(raw))), f = raw / p;
  return (f < 1.5 ? 1 : f < 3.5 ? 2 : f < 7.5 ? 5 : 10) * p;
}

/* Decimals needed to print multiples of tick distinctly. */
static int tick_decimals(double tick) {
  int d = (int)ceil(-log10(tick) - 1e-9);
  return d < 0 ? 0 : d > 8 ? 8 : d;
}

/* Below this magnitude every value of an axis counts as zero (round-off of a quantity that is
** zero by symmetry, such as the toe in parallel bump: 1e-15 deg). */
#define ZERO_AXIS 1e-9      /* in the plotted unit (deg, mm, kN, ...) */
/* A span below this fraction of the values' magnitude is flat (65 km/h held to 1e-13). */
#define FLAT_AXIS 1e-9

/* Data range of a panel over finite points, widened by a margin.  An axis whose values are all
** zero to round-off gets the fixed range -1 .. 1, so a zero curve is a flat line at 0 with
** short tick labels instead of an auto-ranged plot of the noise; a flat nonzero axis gets a
** band of 10 % around its value; an empty one 0 .. 1. */
static void panel_range(const panel *p, double r[4]) {
  double lo[2] = {HUGE_VAL, HUGE_VAL}, hi[2] = {-HUGE_VAL, -HUGE_VAL};
  static const double margin[2] = {0.02, 0.06};
  size_t i, k;
  int a;
  for (k = 0; k < p->ns; k++)
    for (i = 0; i < p->s[k].n; i++) {
      double v[2];
      v[0] = p->s[k].x[i];
      v[1] = p->s[k].y[i];
      if (!isfinite(v[0]) || !isfinite(v[1])) continue;
      for (a = 0; a < 2; a++) {
        if (v[a] < lo[a]) lo[a] = v[a];
        if (v[a] > hi[a]) hi[a] = v[a];
      }
    }
  for (a = 0; a < 2; a++) {
    double span, big = fmax(fabs(lo[a]), fabs(hi[a]));
    if (lo[a] > hi[a]) {
      lo[a] = 0.0;
      hi[a] = 1.0;
    } else if (big < ZERO_AXIS) {
      lo[a] = -1.0;
      hi[a] = 1.0;
    } else if (hi[a] - lo[a] <= FLAT_AXIS * big) {
      double band = 0.1 * big;
      lo[a] -= band;
      hi[a] += band;
    } else {
      span = hi[a] - lo[a];
      lo[a] -= margin[a] * span;
      hi[a] += margin[a] * span;
    }
    r[2 * a] = lo[a];
    r[2 * a + 1] = hi[a];
  }
}

/* Data points of a panel inside the legend box at corner c (0 top-right, 1 top-left,
** 2 bottom-right, 3 bottom-left) of size bw x bh (viewport fractions) for range r.  Line
** segments are sampled so that a steep, sparsely sampled line still counts. */
static size_t legend_hits(const panel *p, const double r[4], int c, double bw, double bh) {
  size_t cnt = 0, k, i;
  int q, nsub;
  for (k = 0; k < p->ns; k++) {
    const series *s = &p->s[k];
    nsub = s->markers ? 1 : 8;
    for (i = 0; i < s->n; i++)
      for (q = 0; q < nsub; q++) {
        double x = s->x[i], y = s->y[i], u, v;
        int in_x, in_y;
        if (q > 0) {
          if (i + 1 >= s->n) break;
          x += (s->x[i + 1] - x) * q / nsub;
          y += (s->y[i + 1] - y) * q / nsub;
        }
        u = (x - r[0]) / (r[1] - r[0]);
        v = (y - r[2]) / (r[3] - r[2]);
        in_x = (c == 0 || c == 2) ? u > 1 - bw : u < bw;
        in_y = (c < 2) ? v > 1 - bh : v < bh;
        if (isfinite(u) && isfinite(v) && in_x && in_y) cnt++;
      }
  }
  return cnt;
}

/* Choose the legend corner: one that covers no data if there is one, else raise the top of
** the y range until the top band of the legend's height is free of data. */
static PLINT legend_place(const panel *p, double r[4], int nentries, size_t maxlabel) {
  static const PLINT corners[4] = {
      PL_POSITION_TOP | PL_POSITION_RIGHT, PL_POSITION_TOP | PL_POSITION_LEFT,
      PL_POSITION_BOTTOM | PL_POSITION_RIGHT, PL_POSITION_BOTTOM | PL_POSITION_LEFT};
  PLFLT def_ht, ht, sx0, sx1, sy0, sy1, vx0, vx1, vy0, vy1;
  double w_mm, h_mm, bw, bh;
  size_t hits[4];
  int c, best = 0;
  plgchr(&def_ht, &ht);
  plgspa(&sx0, &sx1, &sy0, &sy1);
  plgvpd(&vx0, &vx1, &vy0, &vy1);
  w_mm = (vx1 - vx0) * (sx1 - sx0);
  h_mm = (vy1 - vy0) * (sy1 - sy0);
  bw = 0.12 + ((double)maxlabel * 0.62 + 2.5) * ht / w_mm;
  bh = 0.05 + ((double)nentries + 1.0) * 1.7 * ht / h_mm;
  if (bw > 0.95) bw = 0.95;
  if (bh > 0.6) bh = 0.6;
  for (c = 0; c < 4; c++) {
    hits[c] = legend_hits(p, r, c, bw, bh);
    if (hits[c] < hits[best]) best = c;
  }
  if (hits[best] == 0) return corners[best];
  r[3] = r[2] + (r[3] - r[2]) / (1.0 - bh);
  return corners[legend_hits(p, r, 1, bw, bh) < legend_hits(p, r, 0, bw, bh) ? 1 : 0];
}

static void draw_series(const series *s) {
  size_t i = 0;
  plcol0(s->colour);
  if (s->markers) {
    PLFLT *xs = bg_malloc((s->n ? s->n : 1) * sizeof *xs);
    PLFLT *ys = bg_malloc((s->n ? s->n : 1) * sizeof *ys);
    PLINT m = 0;
    if (xs && ys) {
      for (i = 0; i < s->n; i++)
        if (isfinite(s->x[i]) && isfinite(s->y[i])) {
          xs[m] = s->x[i];
          ys[m] = s->y[i];
          m++;
        }
      if (m) plstring(m, xs, ys, s->glyph);
    }
    bg_free(xs);
    bg_free(ys);
    return;
  }
  pllsty(s->style);
  plwidth(2.0);
  while (i < s->n) {     /* one plline per run of finite points */
    size_t j;
    while (i < s->n && !(isfinite(s->x[i]) && isfinite(s->y[i]))) i++;
    j = i;
    while (j < s->n && isfinite(s->x[j]) && isfinite(s->y[j])) j++;
    if (j - i >= 2)
      plline((PLINT)(j - i), s->x + i, s->y + i);
    else if (j - i == 1)
      plstring(1, s->x + i, s->y + i, "\xe2\x80\xa2");
    i = j;
  }
  pllsty(1);
  plwidth(1.0);
}

/* text_scale: the panel's character scale, which the legend entries use too. */
static void draw_legend(const panel *p, PLINT position, double text_scale) {
  PLINT opt[64], tcol[64], bcol[64], bpat[64], lcol[64], lsty[64], scol[64], snum[64];
  PLFLT bscale[64], bwidth[64], lwidth[64], sscale[64];
  const char *text[64], *sym[64];
  PLFLT lw, lh;
  int n = 0;
  size_t k;
  for (k = 0; k < p->ns && n < 64; k++) {
    const series *s = &p->s[k];
    if (!s->label) continue;
    opt[n] = s->markers ? PL_LEGEND_SYMBOL : PL_LEGEND_LINE;
    tcol[n] = COL_FG;
    text[n] = s->label;
    bcol[n] = COL_BG;
    bpat[n] = 0;
    bscale[n] = 1.0;
    bwidth[n] = 1.0;
    lcol[n] = s->colour;
    lsty[n] = s->markers ? 1 : s->style;
    lwidth[n] = 2.0;
    scol[n] = s->colour;
    sscale[n] = 1.0;
    snum[n] = 1;
    sym[n] = s->markers ? s->glyph : "";
    n++;
  }
  if (n == 0) return;
  pllegend(&lw, &lh, PL_LEGEND_BACKGROUND | PL_LEGEND_BOUNDING_BOX,
           PL_POSITION_INSIDE | position, 0.02, 0.03, 0.08, COL_BG, COL_GRID, 1,
           n, 1, n, opt, 0.5, text_scale, 1.8, 0.0, tcol, text, bcol, bpat, bscale, bwidth, lcol, lsty,
           lwidth, scol, sscale, snum, sym);
}

/* Draw the whole figure on the current (initialised) PLplot stream. */
static void draw_figure(const ctba_figure *f) {
  /* Margins in page fractions, converted from a fixed size in pixels so that text fits at any
  ** figure size. */
  double ml = 96.0 / f->width, mr = 18.0 / f->width;
  double mt = 34.0 / f->height, mb = 60.0 / f->height;
  double top = f->title ? 1.0 - 34.0 / f->height : 1.0;
  double cw = 1.0 / f->ncols, ch = top / f->nrows;
  int row, col;
  /* PLplot's default character height grows with the page (the mean of its width and height);
  ** scaling by 750 px / that mean keeps text the same size in pixels as on the default
  ** 900 x 600 page, so figures of different sizes share one title size.  Panel text shrinks
  ** with the panel: eff is the grid the panels would make on a 900 x 600 page (0.95 of the
  ** default for one panel, 0.78 for two across, 0.66 from three, linear in between). */
  double page = 750.0 / (0.5 * (f->width + f->height));
  double eff = fmax(f->ncols * 900.0 / f->width, f->nrows * 600.0 / f->height);
  double text = (eff <= 1 ? 0.95 : eff <= 2 ? 0.95 - 0.17 * (eff - 1) : eff <= 3 ? 0.78 - 0.12 * (eff - 2) : 0.66) * page;
  pladv(0);
  plschr(0.0, text);
  if (f->title) {
    plvpor(0.0, 1.0, 0.0, 1.0);
    plwind(0.0, 1.0, 0.0, 1.0);
    plcol0(COL_FG);
    plschr(0.0, 1.25 * page);
    plmtex("t", -1.6, 0.5, 0.5, f->title);
    plschr(0.0, text);
  }
  for (row = 0; row < f->nrows; row++)
    for (col = 0; col < f->ncols; col++) {
      const panel *p = &f->panels[row * f->ncols + col];
      double r[4];
      size_t k;
      double x0 = col * cw, y1 = top - row * ch;
      PLINT position = 0;
      int nlegend = 0;
      size_t maxlabel = 0;
      plvpor(x0 + ml, x0 + cw - mr, y1 - ch + mb, y1 - mt);
      panel_range(p, r);
      for (k = 0; k < p->ns; k++)
        if (p->s[k].label) {
          size_t len = utf8_chars(p->s[k].label);
          nlegend++;
          if (len > maxlabel) maxlabel = len;
        }
      if (nlegend) position = legend_place(p, r, nlegend, maxlabel);
      plwind(r[0], r[1], r[2], r[3]);
      plcol0(COL_GRID);
      plwidth(0.6);
      plbox("g", 0.0, 0, "g", 0.0, 0);
      for (k = 0; k < p->ns; k++) draw_series(&p->s[k]);
      plcol0(COL_FG);
      plwidth(1.0);
      {
        /* explicit tick spacing and label decimals per axis, so a narrow range (a speed held
        ** at 65 km/h within 0.1 km/h) gets distinct tick labels */
        double tx = nice_tick(r[1] - r[0]), ty = nice_tick(r[3] - r[2]);
        plsxax(8, 0);
        plsyax(8, 0);
        plprec(1, tick_decimals(tx));
        plbox("bcnst", tx, 0, "", 0.0, 0);
        plprec(1, tick_decimals(ty));
        plbox("", 0.0, 0, "bcnstv", ty, 0);
        plprec(0, 0);
      }
      if (p->title) plmtex("t", 0.9, 0.5, 0.5, p->title);
      if (p->xlabel) plmtex("b", 3.2, 0.5, 0.5, p->xlabel);
      if (p->ylabel) {
        /* clear the widest tick label: sign, integer digits, point and decimals */
        double big = fmax(fabs(r[2]), fabs(r[3]));
        int dec = tick_decimals(nice_tick(r[3] - r[2]));
        int chars = (big >= 1 ? (int)floor(log10(big)) + 1 : 1) + (dec ? dec + 1 : 0) + (r[2] < 0 ? 1 : 0);
        double disp = 2.2 + 0.75 * chars;
        plmtex("l", disp < 3.2 ? 3.2 : disp, 0.5, 0.5, p->ylabel);
      }
      if (nlegend) draw_legend(p, position, text);
    }
}

/* Is a PLplot device of this name installed?  (Asked first: PLplot would prompt for another
** device, or exit, if plinit were given an unknown one.) */
static int have_device(const char *dev) {
  const char *menu[128], *names[128];
  const char **pm = menu, **pn = names;
  int n = 128, i;
  plgDevs(&pm, &pn, &n);
  for (i = 0; i < n; i++)
    if (names[i] && strcmp(names[i], dev) == 0) return 1;
  return 0;
}

int ctba_figure_write(const ctba_figure *f, const char *path, char *err, size_t errlen) {
  const char *ext, *dev = NULL;
  ctba_afile *af = NULL;
  PLINT old = 0, strm = -1;
  struct stat st;
  int rc;
  if (!f || !path) return BG_EARG;
  ext = strrchr(path, '.');
  if (ext && strcmp(ext, ".png") == 0)
    dev = have_device("pngcairo") ? "pngcairo" : NULL;
  else if (ext && strcmp(ext, ".svg") == 0)
    dev = have_device("svgcairo") ? "svgcairo" : have_device("svg") ? "svg" : NULL;
  else {
    set_err(err, errlen, "'%s': plots are written as .png or .svg", path);
    return BG_EARG;
  }
  if (!dev) {
    set_err(err, errlen, "'%s': no PLplot device for %s is installed", path, ext);
    return BG_EIO;
  }
  rc = afile_open_named(&af, path, err, errlen);
  if (rc) return rc;
  {
    PLINT r[NPALETTE], g[NPALETTE], b[NPALETTE];
    int i;
    char geometry[32];
    for (i = 0; i < NPALETTE; i++) {
      r[i] = palette[i][0];
      g[i] = palette[i][1];
      b[i] = palette[i][2];
    }
    plgstrm(&old);
    plmkstrm(&strm);
    if (strm < 0) {
      set_err(err, errlen, "'%s': cannot create a PLplot stream", path);
      ctba_afile_abort(&af);
      return BG_EIO;
    }
    plsdev(dev);
    plsfnam(af->tmp);
    snprintf(geometry, sizeof geometry, "%dx%d", f->width, f->height);
    plsetopt("geometry", geometry);
    plspage(0.0, 0.0, f->width, f->height, 0, 0);
    plscmap0n(NPALETTE);
    plscmap0(r, g, b, NPALETTE);
    plscolbg(255, 255, 255);
    plinit();
    draw_figure(f);
    plend1();
    plsstrm(old);
  }
  if (stat(af->tmp, &st) != 0 || st.st_size == 0) {
    set_err(err, errlen, "'%s': the plot driver wrote nothing", path);
    ctba_afile_abort(&af);
    return BG_EIO;
  }
  return ctba_afile_commit(&af, err, errlen);
}

/* ---- HTML report ----------------------------------------------------------------------------- */

struct ctba_report {
  char *title;
  sbuf body;
  int in_list;      /* inside the <ul> of file links */
  size_t tcols;     /* columns of the open table, 0 when none */
};

static void html_text(sbuf *b, const char *s) {
  for (; s && *s; s++) {
    switch (*s) {
    case '&': sb_puts(b, "&amp;"); break;
    case '<': sb_puts(b, "&lt;"); break;
    case '>': sb_puts(b, "&gt;"); break;
    case '"': sb_puts(b, "&quot;"); break;
    case '\'': sb_puts(b, "&#39;"); break;
    default: sb_add(b, s, 1);
    }
  }
}

/* A relative URL from a file path: bytes outside a safe set are percent-encoded. */
static void html_url(sbuf *b, const char *s) {
  static const char safe[] = "/._-~+,=:@";
  for (; s && *s; s++) {
    unsigned char c = (unsigned char)*s;
    if ((c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') ||
        strchr(safe, c))
      sb_add(b, s, 1);
    else
      sb_printf(b, "%%%02X", c);
  }
}

/* Close whatever open construct the next block must not be nested in. */
static void report_close(ctba_report *r) {
  if (r->in_list) sb_puts(&r->body, "</ul>\n");
  if (r->tcols) sb_puts(&r->body, "</tbody></table>\n");
  r->in_list = 0;
  r->tcols = 0;
}

static int report_status(const ctba_report *r) { return r->body.oom ? BG_ENOMEM : BG_OK; }

ctba_report *ctba_report_new(const char *title) {
  ctba_report *r = bg_calloc(1, sizeof *r);
  if (!r) return NULL;
  r->title = bg_strdup(title ? title : "ctba report");
  if (!r->title) ctba_report_free(&r);
  return r;
}

void ctba_report_free(ctba_report **rp) {
  if (!rp || !*rp) return;
  bg_free((*rp)->title);
  sb_free(&(*rp)->body);
  bg_free(*rp);
  *rp = NULL;
}

int ctba_report_section(ctba_report *r, const char *heading) {
  if (!r || !heading) return BG_EARG;
  report_close(r);
  sb_puts(&r->body, "<h2>");
  html_text(&r->body, heading);
  sb_puts(&r->body, "</h2>\n");
  return report_status(r);
}

int ctba_report_paragraph(ctba_report *r, const char *text) {
  if (!r || !text) return BG_EARG;
  report_close(r);
  sb_puts(&r->body, "<p>");
  html_text(&r->body, text);
  sb_puts(&r->body, "</p>\n");
  return report_status(r);
}

int ctba_report_table_begin(ctba_report *r, const char *caption, size_t ncols,
                            const char *const *header) {
  size_t j;
  if (!r || ncols == 0 || !header) return BG_EARG;
  report_close(r);
  sb_puts(&r->body, "<table>\n");
  if (caption) {
    sb_puts(&r->body, "<caption>");
    html_text(&r->body, caption);
    sb_puts(&r->body, "</caption>\n");
  }
  sb_puts(&r->body, "<thead><tr>");
  for (j = 0; j < ncols; j++) {
    sb_puts(&r->body, "<th>");
    html_text(&r->body, header[j]);
    sb_puts(&r->body, "</th>");
  }
  sb_puts(&r->body, "</tr></thead>\n<tbody>\n");
  r->tcols = ncols;
  return report_status(r);
}

int ctba_report_table_row(ctba_report *r, const char *const *cells) {
  size_t j;
  if (!r || !cells) return BG_EARG;
  if (!r->tcols) return BG_ESTATE;
  sb_puts(&r->body, "<tr>");
  for (j = 0; j < r->tcols; j++) {
    sb_puts(&r->body, "<td>");
    html_text(&r->body, cells[j]);
    sb_puts(&r->body, "</td>");
  }
  sb_puts(&r->body, "</tr>\n");
  return report_status(r);
}

int ctba_report_table_row_values(ctba_report *r, const char *label, const double *values) {
  size_t j;
  char num[40];
  if (!r || (!values && r->tcols > 1)) return BG_EARG;
  if (!r->tcols) return BG_ESTATE;
  sb_puts(&r->body, "<tr><td>");
  html_text(&r->body, label);
  sb_puts(&r->body, "</td>");
  for (j = 1; j < r->tcols; j++) {
    fmt_double(num, sizeof num, values[j - 1], 6);
    sb_printf(&r->body, "<td class=\"num\">%s</td>", num);
  }
  sb_puts(&r->body, "</tr>\n");
  return report_status(r);
}

int ctba_report_table_end(ctba_report *r) {
  if (!r) return BG_EARG;
  if (!r->tcols) return BG_ESTATE;
  report_close(r);
  return report_status(r);
}

int ctba_report_image(ctba_report *r, const char *relpath, const char *caption) {
  if (!r || !relpath) return BG_EARG;
  report_close(r);
  sb_puts(&r->body, "<figure><img src=\"");
  html_url(&r->body, relpath);
  sb_puts(&r->body, "\" alt=\"");
  html_text(&r->body, caption ? caption : relpath);
  sb_puts(&r->body, "\">");
  if (caption) {
    sb_puts(&r->body, "<figcaption>");
    html_text(&r->body, caption);
    sb_puts(&r->body, "</figcaption>");
  }
  sb_puts(&r->body, "</figure>\n");
  return report_status(r);
}

int ctba_report_link(ctba_report *r, const char *relpath, const char *text) {
  if (!r || !relpath) return BG_EARG;
  if (r->tcols) report_close(r);
  if (!r->in_list) sb_puts(&r->body, "<ul class=\"files\">\n");
  r->in_list = 1;
  sb_puts(&r->body, "<li><a href=\"");
  html_url(&r->body, relpath);
  sb_puts(&r->body, "\">");
  html_text(&r->body, text ? text : relpath);
  sb_puts(&r->body, "</a></li>\n");
  return report_status(r);
}

static const char report_css[] =
    "body{font-family:-apple-system,'Segoe UI',Helvetica,Arial,sans-serif;color:#222;"
    "max-width:980px;margin:2em auto;padding:0 1em;line-height:1.45}\n"
    "h1{font-size:1.6em;border-bottom:2px solid #1f77b4;padding-bottom:.3em}\n"
    "h2{font-size:1.25em;margin-top:1.8em;color:#1f4e79}\n"
    "table{border-collapse:collapse;margin:1em 0;font-size:.95em}\n"
    "caption{text-align:left;font-weight:600;padding-bottom:.4em}\n"
    "th,td{border:1px solid #ccc;padding:.3em .7em}\n"
    "th{background:#f0f4f8;text-align:left}\n"
    "td.num{text-align:right;font-variant-numeric:tabular-nums}\n"
    "tbody tr:nth-child(even){background:#fafafa}\n"
    "figure{margin:1.2em 0}\nimg{max-width:100%;height:auto;border:1px solid #ddd}\n"
    "figcaption{font-size:.9em;color:#555;margin-top:.3em}\n"
    "ul.files{padding-left:1.2em}\na{color:#1f77b4}\n";

int ctba_report_write(ctba_report *r, const char *path, char *err, size_t errlen) {
  ctba_afile *af;
  FILE *out;
  int rc;
  if (!r) return BG_EARG;
  report_close(r);
  if (r->body.oom) {
    set_err(err, errlen, "out of memory");
    return BG_ENOMEM;
  }
  {
    sbuf head = {0};
    sb_puts(&head, "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
                   "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n"
                   "<title>");
    html_text(&head, r->title);
    sb_puts(&head, "</title>\n<style>\n");
    sb_puts(&head, report_css);
    sb_puts(&head, "</style>\n</head>\n<body>\n<h1>");
    html_text(&head, r->title);
    sb_puts(&head, "</h1>\n");
    if (head.oom) {
      sb_free(&head);
      set_err(err, errlen, "out of memory");
      return BG_ENOMEM;
    }
    rc = ctba_afile_open(&af, path, err, errlen);
    if (rc) {
      sb_free(&head);
      return rc;
    }
    out = ctba_afile_stream(af);
    fwrite(head.p, 1, head.len, out);
    sb_free(&head);
  }
  if (r->body.len) fwrite(r->body.p, 1, r->body.len, out);
  fputs("</body>\n</html>\n", out);
  return ctba_afile_commit(&af, err, errlen);
}

/* ---- progress -------------------------------------------------------------------------------- */

#define PROGRESS_WIDTH 20

void ctba_progress_begin(ctba_progress *p, FILE *stream, const char *label) {
  if (!p) return;
  p->out = stream;
  p->label = label ? label : "";
  p->active = stream && isatty(fileno(stream));
  p->last_pct = -1;
  ctba_progress_update(p, 0.0);
}

void ctba_progress_update(ctba_progress *p, double fraction) {
  char bar[PROGRESS_WIDTH + 1];
  int pct, fill, i;
  if (!p || !p->active) return;
  if (!(fraction >= 0.0)) fraction = 0.0;   /* also NaN */
  if (fraction > 1.0) fraction = 1.0;
  pct = (int)(fraction * 100.0 + 1e-9);
  if (pct == p->last_pct) return;
  p->last_pct = pct;
  fill = pct * PROGRESS_WIDTH / 100;
  for (i = 0; i < PROGRESS_WIDTH; i++) bar[i] = i < fill ? '#' : '.';
  bar[PROGRESS_WIDTH] = 0;
  fprintf(p->out, "\r[%s] %3d%% %s", bar, pct, p->label);
  fflush(p->out);
}

void ctba_progress_end(ctba_progress *p) {
  if (!p || !p->active) return;
  ctba_progress_update(p, 1.0);
  fputc('\n', p->out);
  fflush(p->out);
  p->active = 0;
}
