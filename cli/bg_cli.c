/*
** bg_cli.c -- the command-line support layer's small parts (see bg_cli.h): messages, the
** closest-name suggestion, paths, mkdir -p, the version and NAME = VALUE [UNIT] assignments.
**
** An assignment is scanned left to right on the caller's line: name, '=', number, unit, comment,
** with a column kept for each so that a message points at the token at fault.  The number is
** scanned by hand (sign, digits, point, exponent) before strtod sees it, so that strtod's hex,
** "inf" and "nan" are refused; the unit is handed to the engine's udunits2 layer unparsed.
*/
#ifndef _POSIX_C_SOURCE
#define _POSIX_C_SOURCE 200809L
#endif

#include "bg_cli.h"

#include <ctype.h>
#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/types.h>
#include <unistd.h>

#ifndef BG_VERSION
#define BG_VERSION "0"
#endif

const char *bg_cli_version(void) { return BG_VERSION; }

/* ---- messages ------------------------------------------------------------------------------ */

int bg_cli_err(char *err, size_t errlen, int status, const char *fmt, ...) {
  if (err && errlen) {
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(err, errlen, fmt, ap);
    va_end(ap);
  }
  return status;
}

int bg_cli_verr_at(char *err, size_t errlen, int status, const char *file, int line, int col,
                   const char *fmt, va_list ap) {
  int n;
  if (!err || !errlen) return status;
  if (!file)
    n = snprintf(err, errlen, "error: ");
  else if (line <= 0)
    n = snprintf(err, errlen, "%s: error: ", file);
  else
    n = snprintf(err, errlen, "%s:%d:%d: error: ", file, line, col);
  if (n >= 0 && (size_t)n < errlen) vsnprintf(err + n, errlen - (size_t)n, fmt, ap);
  return status;
}

int bg_cli_err_at(char *err, size_t errlen, int status, const char *file, int line, int col,
                  const char *fmt, ...) {
  va_list ap;
  va_start(ap, fmt);
  bg_cli_verr_at(err, errlen, status, file, line, col, fmt, ap);
  va_end(ap);
  return status;
}

static int lower(int c) { return tolower((unsigned char)c); }

/* Case-insensitive edit distance (words are short; longer ones are cut at 63 characters). */
static int edit_distance(const char *a, const char *b) {
  int row[64], la = (int)strlen(a), lb = (int)strlen(b);
  if (la > 63) la = 63;
  if (lb > 63) lb = 63;
  for (int j = 0; j <= lb; j++) row[j] = j;
  for (int i = 1; i <= la; i++) {
    int diag = row[0];
    row[0] = i;
    for (int j = 1; j <= lb; j++) {
      int up = row[j];
      int best = diag + (lower(a[i - 1]) != lower(b[j - 1]));
      if (row[j] + 1 < best) best = row[j] + 1;
      if (row[j - 1] + 1 < best) best = row[j - 1] + 1;
      row[j] = best;
      diag = up;
    }
  }
  return row[lb];
}

const char *bg_cli_closest(const char *word, const char *const *candidates, int n) {
  int best = -1, bestd = 1 << 30, len;
  if (!word || !candidates) return NULL;
  len = (int)strlen(word);
  for (int i = 0; i < n; i++) {
    int d = edit_distance(word, candidates[i]);
    if (d < bestd) {
      bestd = d;
      best = i;
    }
  }
  if (best < 0 || bestd > (len < 6 ? 2 : len / 2)) return NULL;
  return candidates[best];
}

/* ---- paths ----------------------------------------------------------------------------------- */

size_t bg_cli_dirlen(const char *path) {
  const char *slash = path ? strrchr(path, '/') : NULL;
  return slash ? (size_t)(slash - path) + 1 : 0;
}

int bg_cli_path_beside(char *out, size_t n, const char *base, const char *name) {
  size_t dl = name[0] == '/' ? 0 : bg_cli_dirlen(base);
  int w = snprintf(out, n, "%.*s%s", (int)dl, base, name);
  return w < 0 || (size_t)w >= n ? BG_EARG : 0;
}

int bg_cli_have_program(const char *name) {
  const char *path = getenv("PATH");
  char buf[4096];
  if (!name || !*name) return 0;
  if (strchr(name, '/')) return access(name, X_OK) == 0;
  for (const char *p = path ? path : "/usr/bin:/bin"; *p;) {
    size_t n = strcspn(p, ":");
    int w = snprintf(buf, sizeof buf, "%.*s/%s", n ? (int)n : 1, n ? p : ".", name);
    if (w > 0 && (size_t)w < sizeof buf && access(buf, X_OK) == 0) return 1;
    p += n;
    if (*p == ':') p++;
  }
  return 0;
}

int bg_cli_mkdir_p(const char *dir, char *err, size_t errlen) {
  char *p, *s;
  struct stat st;
  int rc = BG_OK;
  if (!dir || !*dir) return bg_cli_err(err, errlen, BG_EARG, "empty output directory name");
  p = bg_strdup(dir);
  if (!p) return bg_cli_err(err, errlen, BG_ENOMEM, "out of memory");
  for (s = p + 1;; s++) {
    int last = (*s == 0);
    if (*s != '/' && !last) continue;
    *s = 0;
    if (mkdir(p, 0777) != 0) {
      int e = errno;
      if (e != EEXIST) {
        rc = bg_cli_err(err, errlen, BG_EIO, "cannot create directory '%s': %s", p, strerror(e));
        break;
      }
      if (stat(p, &st) != 0 || !S_ISDIR(st.st_mode)) {
        rc = bg_cli_err(err, errlen, BG_EIO, "'%s' exists and is not a directory", p);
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

/* ---- assignments ------------------------------------------------------------------------------ */

static int is_name_start(int c) { return isalpha((unsigned char)c) || c == '_'; }
static int is_name_char(int c) { return isalnum((unsigned char)c) || c == '_'; }

/* Length of a decimal number at s (sign, digits, point, exponent), 0 if none. */
static size_t scan_number(const char *s) {
  size_t i = 0, digits = 0;
  if (s[i] == '+' || s[i] == '-') i++;
  while (isdigit((unsigned char)s[i])) i++, digits++;
  if (s[i] == '.') {
    i++;
    while (isdigit((unsigned char)s[i])) i++, digits++;
  }
  if (!digits) return 0;
  if (s[i] == 'e' || s[i] == 'E') {
    size_t k = i + 1;
    if (s[k] == '+' || s[k] == '-') k++;
    if (isdigit((unsigned char)s[k])) {
      while (isdigit((unsigned char)s[k])) k++;
      i = k;
    }
  }
  return i;
}

/* value = number [unit]: the number must end at a blank, a comment, the end or a unit. */
static int assign_value(const char *line, const char *c, const char *file, int lineno, bg_assign *a,
                        char *err, size_t errlen) {
#define COL(ptr) ((int)((ptr) - line) + 1)
  size_t n = scan_number(c);
  const char *end = c + n;
  char numbuf[64];
  a->value_col = COL(c);
  if (n == 0 || (c[n - 1] == '0' && (*end == 'x' || *end == 'X')) ||
      !(*end == '\0' || *end == ' ' || *end == '\t' || *end == '#' || *end == '%' ||
        isalpha((unsigned char)*end) || (unsigned char)*end >= 0x80)) {
    const char *t = c;
    while (*t && *t != ' ' && *t != '\t' && *t != '#') t++;
    if (t == c)
      return bg_cli_err_at(err, errlen, BG_ESYNTAX, file, lineno, COL(c),
                           "expected a number after '=' for '%s'", a->name);
    int tl = (int)(t - c);
    return bg_cli_err_at(err, errlen, BG_ESYNTAX, file, lineno, COL(c), "bad number '%.*s' for '%s'",
                         tl > 40 ? 40 : tl, c, a->name);
  }
  if (n >= sizeof numbuf)
    return bg_cli_err_at(err, errlen, BG_ESYNTAX, file, lineno, COL(c), "bad number for '%s': too long",
                         a->name);
  memcpy(numbuf, c, n);
  numbuf[n] = '\0';
  errno = 0;
  a->value = strtod(numbuf, NULL);
  if (errno == ERANGE && (a->value == HUGE_VAL || a->value == -HUGE_VAL))
    return bg_cli_err_at(err, errlen, BG_ESYNTAX, file, lineno, COL(c),
                         "bad number '%s' for '%s': out of range", numbuf, a->name);
  c = end;
  while (*c == ' ' || *c == '\t') c++;
  a->unit_col = COL(c);
  end = c;
  while (*end && *end != '#') end++;
  while (end > c && (end[-1] == ' ' || end[-1] == '\t')) end--;
  n = (size_t)(end - c);
  if (n >= sizeof a->unit)
    return bg_cli_err_at(err, errlen, BG_EUNIT, file, lineno, COL(c), "unit of '%s' too long", a->name);
  memcpy(a->unit, c, n);
  a->unit[n] = '\0';
  return 1;
#undef COL
}

int bg_assign_parse(const char *line, const char *file, int lineno, bg_assign *a,
                    int (*check_name)(void *ud, const bg_assign *a, char *err, size_t errlen),
                    void *ud, char *err, size_t errlen) {
#define COL(ptr) ((int)((ptr) - line) + 1)
  const char *c = line, *name0;
  size_t nl;
  memset(a, 0, sizeof *a);
  while (*c == ' ' || *c == '\t') c++;
  if (*c == '\0' || *c == '#') return 0;
  if (!is_name_start(*c))
    return bg_cli_err_at(err, errlen, BG_ESYNTAX, file, lineno, COL(c),
                         "expected a parameter name near '%c'", *c);
  name0 = c;
  while (is_name_char(*c)) c++;
  nl = (size_t)(c - name0);
  if (nl >= sizeof a->name) nl = sizeof a->name - 1;
  memcpy(a->name, name0, nl);
  a->name[nl] = '\0';
  a->name_col = COL(name0);
  if (check_name) {
    int rc = check_name(ud, a, err, errlen);
    if (rc) return rc;
  }
  while (*c == ' ' || *c == '\t') c++;
  if (*c != '=') {
    if (*c == '\0' || *c == '#')
      return bg_cli_err_at(err, errlen, BG_ESYNTAX, file, lineno, COL(c), "missing '=' after '%s'", a->name);
    return bg_cli_err_at(err, errlen, BG_ESYNTAX, file, lineno, COL(c), "missing '=' after '%s' near '%c'",
                         a->name, *c);
  }
  c++;
  while (*c == ' ' || *c == '\t') c++;
  return assign_value(line, c, file, lineno, a, err, errlen);
#undef COL
}

int bg_assign_si(bg_units *u, const bg_assign *a, const char *declared, double *si, char *uerr, size_t uerrlen) {
  double check;
  if (!a->unit[0]) {
    *si = a->value;
    return 0;
  }
  if (declared && *declared && bg_units_to_si(u, a->value, a->unit, declared, &check, uerr, uerrlen))
    return BG_EUNIT;
  return bg_units_to_si(u, a->value, a->unit, NULL, si, uerr, uerrlen) ? BG_EUNIT : 0;
}
