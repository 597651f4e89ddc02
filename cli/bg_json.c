/*
** bg_json.c -- JSON documents built in order and written by jansson (see bg_cli.h).
**
** The commands produce their JSON as a stream of calls (begin an object, a key, a number, ...);
** this file keeps a stack of the open jansson containers and the key waiting for its value,
** checks that every call keeps the document valid, and hands the finished tree to jansson's
** encoder (2-space indent, insertion order, 17 significant digits for reals).  jansson allocates
** through the engine's allocator, so the out-of-memory tests reach it too.  Whole numbers are
** made jansson integers, so that "65" stays "65" rather than "65.0".
*/
#include "bg_cli.h"

#include <jansson.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#define JSON_FLAGS (JSON_INDENT(2) | JSON_PRESERVE_ORDER | JSON_REAL_PRECISION(17) | JSON_ENCODE_ANY)

typedef struct {
  json_t *c;       /* the open object or array */
  char *key;       /* object: the key waiting for its value (ours), or NULL */
} jframe;

struct bg_json {
  FILE *out;       /* NULL: keep the text */
  json_t *root;
  jframe *stack;
  size_t depth, cap;
  int finished;
  int status;      /* sticky error */
  char *text;      /* the finished document (buffer writers) */
  size_t len;
  char errmsg[160];
};

static bg_json *json_make(FILE *out) {
  static int alloc_set;
  if (!alloc_set) {
    json_set_alloc_funcs(bg_malloc, bg_free);
    alloc_set = 1;
  }
  bg_json *j = bg_calloc(1, sizeof *j);
  if (j) j->out = out;
  return j;
}

bg_json *bg_json_new(void) { return json_make(NULL); }
bg_json *bg_json_new_stream(FILE *out) { return out ? json_make(out) : NULL; }

void bg_json_free(bg_json **jp) {
  bg_json *j;
  if (!jp || !*jp) return;
  j = *jp;
  for (size_t i = 0; i < j->depth; i++) {
    bg_free(j->stack[i].key);
    json_decref(j->stack[i].c);
  }
  json_decref(j->root);
  bg_free(j->stack);
  bg_free(j->text);
  bg_free(j);
  *jp = NULL;
}

const char *bg_json_errmsg(const bg_json *j) { return j ? j->errmsg : ""; }

static int json_fail(bg_json *j, int status, const char *msg) {
  if (!j->status) {
    j->status = status;
    snprintf(j->errmsg, sizeof j->errmsg, "json: %s", msg);
  }
  return j->status;
}

/* Attach v (a new reference, consumed) where the document expects the next value. */
static int jadd(bg_json *j, json_t *v) {
  if (j->status) {
    json_decref(v);
    return j->status;
  }
  if (!v) return json_fail(j, BG_ENOMEM, "out of memory");
  if (j->finished) {
    json_decref(v);
    return json_fail(j, BG_ESTATE, "value after the document was finished");
  }
  if (j->depth == 0) {
    if (j->root) {
      json_decref(v);
      return json_fail(j, BG_ESTATE, "a second top-level value");
    }
    j->root = v;
    return BG_OK;
  }
  jframe *fr = &j->stack[j->depth - 1];
  int rc;
  if (json_is_object(fr->c)) {
    if (!fr->key) {
      json_decref(v);
      return json_fail(j, BG_ESTATE, "value in an object without a key");
    }
    rc = json_object_set_new(fr->c, fr->key, v);
    bg_free(fr->key);
    fr->key = NULL;
  } else {
    rc = json_array_append_new(fr->c, v);
  }
  return rc ? json_fail(j, BG_ENOMEM, "out of memory") : BG_OK;
}

static int jbegin(bg_json *j, json_t *c) {
  int rc;
  if (!j) {
    json_decref(c);
    return BG_EARG;
  }
  if (c) json_incref(c);   /* one reference for the parent, one for the stack */
  if ((rc = jadd(j, c))) {
    json_decref(c);
    return rc;
  }
  if (j->depth == j->cap) {
    size_t cap = j->cap ? 2 * j->cap : 8;
    jframe *ns = bg_realloc(j->stack, cap * sizeof *ns);
    if (!ns) {
      json_decref(c);
      return json_fail(j, BG_ENOMEM, "out of memory");
    }
    j->stack = ns;
    j->cap = cap;
  }
  j->stack[j->depth].c = c;
  j->stack[j->depth].key = NULL;
  j->depth++;
  return BG_OK;
}

static int jend(bg_json *j, int object) {
  jframe *fr;
  if (!j) return BG_EARG;
  if (j->status) return j->status;
  if (j->depth == 0 || json_is_object(j->stack[j->depth - 1].c) != object)
    return json_fail(j, BG_ESTATE, object ? "end of an object that is not open" : "end of an array that is not open");
  fr = &j->stack[j->depth - 1];
  if (fr->key) return json_fail(j, BG_ESTATE, "key without a value");
  json_decref(fr->c);
  j->depth--;
  return BG_OK;
}

int bg_json_begin_object(bg_json *j) { return jbegin(j, json_object()); }
int bg_json_end_object(bg_json *j) { return jend(j, 1); }
int bg_json_begin_array(bg_json *j) { return jbegin(j, json_array()); }
int bg_json_end_array(bg_json *j) { return jend(j, 0); }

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
  if ((len == 3 && cp < 0x800) || (len == 4 && (cp < 0x10000 || cp > 0x10FFFF)) || (cp >= 0xD800 && cp <= 0xDFFF))
    return 0;
  return len;
}

/* A jansson string of s with every invalid UTF-8 byte replaced by U+FFFD. */
static json_t *jstr(const char *str) {
  const unsigned char *s = (const unsigned char *)str;
  size_t n = strlen(str), bad = 0;
  for (size_t i = 0; i < n;) {
    size_t l = utf8_len(s + i, n - i);
    if (!l) bad++, l = 1;
    i += l;
  }
  if (!bad) return json_stringn(str, n);
  char *t = bg_malloc(n + 2 * bad + 1), *o = t;
  if (!t) return NULL;
  for (size_t i = 0; i < n;) {
    size_t l = utf8_len(s + i, n - i);
    if (l) {
      memcpy(o, s + i, l);
      o += l;
      i += l;
    } else {
      memcpy(o, "\xef\xbf\xbd", 3);
      o += 3;
      i++;
    }
  }
  json_t *v = json_stringn(t, (size_t)(o - t));
  bg_free(t);
  return v;
}

int bg_json_key(bg_json *j, const char *key) {
  jframe *fr;
  if (!j) return BG_EARG;
  if (j->status) return j->status;
  if (!key) return json_fail(j, BG_EARG, "NULL key");
  if (j->depth == 0 || !json_is_object(j->stack[j->depth - 1].c)) return json_fail(j, BG_ESTATE, "key outside an object");
  fr = &j->stack[j->depth - 1];
  if (fr->key) return json_fail(j, BG_ESTATE, "two keys in a row");
  json_t *k = jstr(key);   /* the key as jansson will write it: valid UTF-8 */
  if (!k) return json_fail(j, BG_ENOMEM, "out of memory");
  fr->key = bg_strdup(json_string_value(k));
  json_decref(k);
  return fr->key ? BG_OK : json_fail(j, BG_ENOMEM, "out of memory");
}

static json_t *jnum(double v) {
  if (!isfinite(v)) return json_null();
  if (v == floor(v) && fabs(v) < 1e15) return json_integer((json_int_t)v);
  return json_real(v);
}

int bg_json_number(bg_json *j, double v) { return j ? jadd(j, jnum(v)) : BG_EARG; }
int bg_json_integer(bg_json *j, long long v) { return j ? jadd(j, json_integer((json_int_t)v)) : BG_EARG; }
int bg_json_string(bg_json *j, const char *s) { return j ? jadd(j, s ? jstr(s) : json_null()) : BG_EARG; }
int bg_json_bool(bg_json *j, int v) { return j ? jadd(j, json_boolean(v)) : BG_EARG; }
int bg_json_null(bg_json *j) { return j ? jadd(j, json_null()) : BG_EARG; }

int bg_json_number_array(bg_json *j, const double *v, size_t n) {
  int rc;
  if (!j) return BG_EARG;
  if (!v && n) return json_fail(j, BG_EARG, "NULL array");
  if ((rc = bg_json_begin_array(j))) return rc;
  for (size_t i = 0; i < n && !rc; i++) rc = bg_json_number(j, v[i]);
  return rc ? rc : bg_json_end_array(j);
}

int bg_json_finish(bg_json *j) {
  if (!j) return BG_EARG;
  if (j->status) return j->status;
  if (j->finished) return json_fail(j, BG_ESTATE, "the document was already finished");
  if (!j->root) return json_fail(j, BG_ESTATE, "empty document");
  if (j->depth) return json_fail(j, BG_ESTATE, "unclosed object or array");
  j->finished = 1;
  char *t = json_dumps(j->root, JSON_FLAGS);
  if (!t) return json_fail(j, BG_ENOMEM, "out of memory");
  size_t n = strlen(t);
  if (j->out) {
    int bad = fwrite(t, 1, n, j->out) != n || fputc('\n', j->out) == EOF || fflush(j->out) != 0;
    bg_free(t);
    return bad ? json_fail(j, BG_EIO, "write error") : BG_OK;
  }
  j->text = bg_realloc(t, n + 2);
  if (!j->text) {
    bg_free(t);
    return json_fail(j, BG_ENOMEM, "out of memory");
  }
  j->text[n] = '\n';
  j->text[n + 1] = 0;
  j->len = n + 1;
  return BG_OK;
}

const char *bg_json_text(const bg_json *j, size_t *len) {
  if (len) *len = j && j->text ? j->len : 0;
  return j && j->text ? j->text : "";
}

int bg_json_write_file(bg_json *j, const char *path, char *err, size_t errlen) {
  bg_afile *af;
  int rc;
  if (!j) return BG_EARG;
  if (j->out) return bg_cli_err(err, errlen, BG_EARG, "json: a stream writer has no text to write");
  if (!j->finished && (rc = bg_json_finish(j)))
    return bg_cli_err(err, errlen, rc, "%s", bg_json_errmsg(j));
  if (j->status) return bg_cli_err(err, errlen, j->status, "%s", bg_json_errmsg(j));
  if ((rc = bg_afile_open(&af, path, err, errlen))) return rc;
  fwrite(j->text, 1, j->len, bg_afile_stream(af));
  return bg_afile_commit(&af, err, errlen);
}
