/*
** bg_load.c -- model texts (see bg_load.h).  A source is a node of a singly linked list in load
** order, holding its name, its folder, its text and its parsed top-level statements; locations
** in the statements point at the source's name, so sources live as long as the model.  An import
** names a registered text or a file relative to the importing file; the same file under another
** spelling ("t.bg", "./t.bg") is recognised by its real path and read once.
*/
#define _XOPEN_SOURCE 700   /* realpath */
#include "bg_load.h"

#include "bg_mem.h"

#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

int bg_load_read(const char *path, const bg_loc *loc, char **out, bg_err *err) {
  struct stat st;
  *out = NULL;
  if (stat(path, &st) != 0) return bg_err_set(err, BG_EIO, loc, "cannot open '%s'", path);
  if (!S_ISREG(st.st_mode)) return bg_err_set(err, BG_EIO, loc, "'%s' is not a regular file", path);
  if (st.st_size > 64L * 1024 * 1024) return bg_err_set(err, BG_EIO, loc, "'%s' is too large for a model file", path);
  FILE *f = fopen(path, "rb");
  if (!f) return bg_err_set(err, BG_EIO, loc, "cannot open '%s'", path);
  size_t cap = (size_t)st.st_size + 2, n = 0;
  char *buf = bg_malloc(cap);
  while (buf) {
    size_t r = fread(buf + n, 1, cap - n - 1, f);
    n += r;
    if (n + 1 < cap) break;
    cap *= 2;   /* the file grew while being read */
    char *nb = bg_realloc(buf, cap);
    if (!nb) {
      bg_free(buf);
      buf = NULL;
      break;
    }
    buf = nb;
  }
  int bad = ferror(f);
  fclose(f);
  if (!buf) return bg_err_oom(err);
  buf[n] = 0;
  if (bad) {
    bg_free(buf);
    return bg_err_set(err, BG_EIO, loc, "cannot read '%s'", path);
  }
  if (memchr(buf, 0, n)) {
    bg_free(buf);
    return bg_err_set(err, BG_ESYNTAX, loc, "'%s' is not a text file (it contains NUL bytes)", path);
  }
  *out = buf;
  return 0;
}

void bg_load_dir(const char *path, char *dir, size_t n) {
  snprintf(dir, n, "%s", path);
  char *slash = strrchr(dir, '/');
  if (slash) *slash = 0;
  else snprintf(dir, n, ".");
}

static int add_source(bg_sources *S, const char *name, const char *dir, char *text, bg_source **out, bg_err *err) {
  bg_source *s = bg_calloc(1, sizeof *s);
  if (!s) {
    bg_free(text);
    return bg_err_oom(err);
  }
  s->name = bg_strdup(name);
  s->dir = bg_strdup(dir ? dir : "");
  s->text = text;
  if (!s->name || !s->dir) {
    bg_free(s->name);
    bg_free(s->dir);
    bg_free(text);
    bg_free(s);
    return bg_err_oom(err);
  }
  /* append, so the first loaded stays first */
  bg_source **pp = &S->sources;
  while (*pp) pp = &(*pp)->next;
  *pp = s;
  *out = s;
  return 0;
}

static int parse(bg_sources *S, bg_source *s, bg_err *err) {
  return bg_parse(s->name, s->text, &S->subs, &s->stmts, &s->nstmts, err);
}

int bg_load_text(bg_sources *S, const char *name, const char *dir, char *text, int top, bg_err *err) {
  bg_source *s = NULL;
  int rc = add_source(S, name, dir, text, &s, err);
  if (rc) return rc;
  if (top) {
    if (S->top) return bg_err_set(err, BG_ESTATE, NULL, "a top-level model is already loaded ('%s')", S->top->name);
    S->top = s;
    err->file = s->name;
  }
  return parse(S, s, err);
}

static bg_source *find_source(const bg_sources *S, const char *name) {
  for (bg_source *s = S->sources; s; s = s->next)
    if (strcmp(s->name, name) == 0) return s;
  return NULL;
}

static int imports_of(bg_sources *S, bg_source *src, bg_err *err);

/* import := 'import' STRING: a registered name first, then a file relative to the importing file */
static int import_one(bg_sources *S, bg_source *from, const bg_stmt *st, bg_err *err) {
  if (find_source(S, st->name)) return 0;
  char path[4096];
  if (from->dir[0] && st->name[0] != '/') snprintf(path, sizeof path, "%s/%s", from->dir, st->name);
  else snprintf(path, sizeof path, "%s", st->name);
  if (find_source(S, path)) return 0;
  /* the same file under another spelling ("t.bg", "./t.bg"): already loaded */
  char want[PATH_MAX], have[PATH_MAX];
  if (realpath(path, want))
    for (bg_source *s = S->sources; s; s = s->next)
      if (s->dir[0] && realpath(s->name, have) && strcmp(want, have) == 0) return 0;
  char *text;
  if (access(path, F_OK) != 0)
    return bg_err_set(err, BG_EIO, &st->name_loc, "cannot import \"%s\": no such file or registered model", st->name);
  int rc = bg_load_read(path, &st->name_loc, &text, err);
  if (rc) return rc;
  char dir[4096];
  bg_load_dir(path, dir, sizeof dir);
  bg_source *s = NULL;
  if ((rc = add_source(S, path, dir, text, &s, err)) || (rc = parse(S, s, err))) return rc;
  return imports_of(S, s, err);
}

static int imports_of(bg_sources *S, bg_source *src, bg_err *err) {
  for (int i = 0; i < src->nstmts; i++) {
    if (src->stmts[i].kind != BG_ST_IMPORT) continue;
    int rc = import_one(S, src, &src->stmts[i], err);
    if (rc) return rc;
  }
  return 0;
}

int bg_load_imports(bg_sources *S, bg_err *err) {
  for (bg_source *s = S->sources; s; s = s->next) {
    int rc = imports_of(S, s, err);
    if (rc) return rc;
  }
  return 0;
}

void bg_load_release(bg_sources *S) {
  for (bg_source *s = S->sources; s; s = s->next) bg_parse_stmts_release(&s->stmts, &s->nstmts);
  for (int i = 0; i < S->subs.n; i++) bg_parse_stmts_release(&S->subs.v[i]->stmts, &S->subs.v[i]->nstmts);
}

void bg_load_free(bg_sources *S) {
  for (bg_source *s = S->sources, *n; s; s = n) {
    n = s->next;
    bg_parse_stmts_free(s->stmts);
    bg_free(s->name);
    bg_free(s->dir);
    bg_free(s->text);
    bg_free(s);
  }
  bg_parse_free_subsys(&S->subs);
  S->sources = S->top = NULL;
}
