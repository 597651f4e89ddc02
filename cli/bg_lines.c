/*
** bg_lines.c -- text read line by line, lines of any length, and CSV cells (see bg_cli.h).
**
** The reader owns one growable buffer: getline(3) grows it to the longest line so far through the
** C library, and the line is copied into a buffer of our own (through bg_realloc, so the
** failure hook reaches it) before the end of line is cut.  A NUL byte inside a line is an error,
** not a silent end of the line.
*/
#ifndef _POSIX_C_SOURCE
#define _POSIX_C_SOURCE 200809L
#endif

#include "bg_cli.h"

#include <ctype.h>
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

struct bg_lines {
  FILE *f;
  char *path;
  char *raw;          /* getline's buffer (the C library's) */
  size_t rawcap;
  char *line;         /* the current line (ours) */
  size_t cap;
  int lineno;
};

int bg_lines_open(bg_lines **out, const char *path, char *err, size_t errlen) {
  bg_lines *r;
  *out = NULL;
  r = bg_calloc(1, sizeof *r);
  if (!r || !(r->path = bg_strdup(path))) {
    bg_free(r);
    return bg_cli_err(err, errlen, BG_ENOMEM, "out of memory");
  }
  r->f = fopen(path, "r");
  if (!r->f) {
    int e = errno;
    bg_lines_close(&r);
    errno = e;   /* for a caller that words its own message */
    return bg_cli_err(err, errlen, BG_EIO, "%s: error: cannot open: %s", path, strerror(e));
  }
  *out = r;
  return 0;
}

int bg_lines_next(bg_lines *r, const char **line, size_t *len, char *err, size_t errlen) {
  ssize_t n;
  errno = 0;
  n = getline(&r->raw, &r->rawcap, r->f);
  if (n < 0) {
    if (ferror(r->f) || errno == ENOMEM)
      return bg_cli_err(err, errlen, errno == ENOMEM ? BG_ENOMEM : BG_EIO, "%s: error: read error", r->path);
    return 0;
  }
  r->lineno++;
  size_t k = (size_t)n;
  if (k && r->raw[k - 1] == '\n') k--;
  if (k && r->raw[k - 1] == '\r') k--;
  if (memchr(r->raw, 0, k))
    return bg_cli_err_at(err, errlen, BG_ESYNTAX, r->path, r->lineno,
                         (int)((char *)memchr(r->raw, 0, k) - r->raw) + 1, "NUL character in the text");
  if (k + 1 > r->cap) {
    char *nb = bg_realloc(r->line, k + 1);
    if (!nb) return bg_cli_err(err, errlen, BG_ENOMEM, "out of memory");
    r->line = nb;
    r->cap = k + 1;
  }
  memcpy(r->line, r->raw, k);
  r->line[k] = 0;
  *line = r->line;
  if (len) *len = k;
  return 1;
}

int bg_lines_number(const bg_lines *r) { return r ? r->lineno : 0; }

void bg_lines_close(bg_lines **rp) {
  bg_lines *r;
  if (!rp || !*rp) return;
  r = *rp;
  if (r->f) fclose(r->f);
  free(r->raw);
  bg_free(r->line);
  bg_free(r->path);
  bg_free(r);
  *rp = NULL;
}

int bg_csv_split(const char *line, char sep, int maxc, const char **beg, const char **end) {
  int k = 0;
  const char *p = line;
  for (;;) {
    const char *e = strchr(p, sep);
    if (!e) e = p + strlen(p);
    if (k < maxc) {
      const char *b = p, *q = e;
      while (b < q && isspace((unsigned char)*b)) b++;
      while (q > b && isspace((unsigned char)q[-1])) q--;
      beg[k] = b;
      end[k] = q;
    }
    k++;
    if (!*e) break;
    p = e + 1;
  }
  return k;
}
