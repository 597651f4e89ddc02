/*
** bg_parse.c -- the parser: tokens -> statements (bg_stmt) and subsystem definitions.
**
** Recursive descent, one function per grammar rule (each opens with its rule).  A source's
** top-level statements are kept on the source; `subsystem ... end` blocks are registered on
** the model by name.  Expressions become small trees (bg_ax) that the elaborator resolves in
** their scope later.  The first error stops the parse with "file:line:col: error: ...".
**
** Memory: each statement list (a source's top level, a subsystem's body) is one array behind a
** small header that owns an arena; every name, expression node and endpoint/argument/matrix
** array of that list's statements comes from the arena, so a list is two frees however large
** (bg_parse_stmts_free).  The top-level array is sized once from the line count.  Once the graph
** is built the arrays themselves are released (bg_parse_stmts_release); the arenas stay, since
** the graph points into them.
*/
#include "bg_parse.h"

#include "bg_lex.h"
#include "bg_mem.h"

#include <errno.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef struct {
  bg_err *err;
  bg_subsys_table *subs;
  bg_lexer lx;
  int status;
  bg_arena **ar;   /* arena of the statement list being parsed */
  int nest;        /* depth of the expression rules' recursion */
} bg_parser;

/* Limits that keep every later recursion (conversion, evaluation) within the C stack. */
#define BG_MAX_NEST 200      /* parentheses and unary signs */
#define BG_MAX_DEPTH 2000    /* height of an expression tree (a sum of 2000 terms) */

#define TOK (P->lx.tok)

static int perr(bg_parser *P, const bg_loc *loc, const char *fmt, ...) BG_PRINTF(3, 4);

/* The first error of the parse is kept. */
static int perr(bg_parser *P, const bg_loc *loc, const char *fmt, ...) {
  char buf[700];
  va_list ap;
  va_start(ap, fmt);
  vsnprintf(buf, sizeof buf, fmt, ap);
  va_end(ap);
  if (P->status == 0) P->status = bg_err_set(P->err, BG_ESYNTAX, loc, "%s", buf);
  return P->status;
}

static int poom(bg_parser *P) {
  if (P->status == 0) P->status = bg_err_oom(P->err);
  return P->status;
}

/* "near 'token'" text of the current token */
static const char *near(bg_parser *P, char *buf, size_t n) {
  switch (TOK.kind) {
    case TK_EOF: snprintf(buf, n, "end of file"); break;
    case TK_NEWLINE: snprintf(buf, n, "end of line"); break;
    default: snprintf(buf, n, "'%.*s'", TOK.len > 40 ? 40 : TOK.len, TOK.start); break;
  }
  return buf;
}

static int is_op(bg_parser *P, int c) { return TOK.kind == TK_OP && TOK.op == c; }

static int expect_op(bg_parser *P, int c, const char *what) {
  char nb[64];
  if (!is_op(P, c)) return perr(P, &TOK.loc, "expected '%c' %s near %s", c, what, near(P, nb, sizeof nb));
  bg_lex_next(&P->lx);
  return 0;
}

static char *tok_str(bg_parser *P) {
  char *s = bg_arena_strndup(P->ar, TOK.start, (size_t)TOK.len);
  if (!s && P->status == 0) P->status = bg_err_oom(P->err);
  return s;
}

static int need_name(bg_parser *P, const char *what, char **out, bg_loc *loc) {
  char nb[64];
  if (TOK.kind != TK_NAME) return perr(P, &TOK.loc, "expected %s near %s", what, near(P, nb, sizeof nb));
  if (loc) *loc = TOK.loc;
  *out = tok_str(P);
  if (!*out) return P->status;
  bg_lex_next(&P->lx);
  return 0;
}

static int end_of_stmt(bg_parser *P) {
  char nb[64];
  if (TOK.kind == TK_NEWLINE) {
    bg_lex_next(&P->lx);
    return 0;
  }
  if (TOK.kind == TK_EOF) return 0;
  return perr(P, &TOK.loc, "unexpected %s at the end of the statement", near(P, nb, sizeof nb));
}

/* ---- expressions ------------------------------------------------------------------------- */

/* Nodes live in the arena of their statement list: an error path simply drops them. */
static bg_ax *ax_new(bg_parser *P, bg_ax_kind k, bg_loc loc, int nargs) {
  bg_ax *e = bg_arena_alloc(P->ar, sizeof *e + (size_t)nargs * sizeof *e->args);
  if (!e) goto oom;
  memset(e, 0, sizeof *e);
  e->kind = (unsigned char)k;
  e->loc = loc;
  e->nargs = (unsigned char)nargs;
  for (int i = 0; i < nargs; i++) e->args[i] = NULL;
  return e;
oom:
  if (P->status == 0) P->status = bg_err_oom(P->err);
  return NULL;
}

static bg_ax *expr(bg_parser *P);

/* primary := NUMBER | NAME | NAME '(' [expr {',' expr}] ')' | '(' expr ')' */
static bg_ax *primary(bg_parser *P) {
  char nb[64];
  bg_loc loc = TOK.loc;
  if (TOK.kind == TK_NUMBER) {
    bg_ax *e = ax_new(P, AX_NUM, loc, 0);
    if (e) e->num = TOK.num;
    bg_lex_next(&P->lx);
    return e;
  }
  if (TOK.kind == TK_NAME) {
    char *name = tok_str(P);
    if (!name) return NULL;
    bg_lex_next(&P->lx);
    if (!is_op(P, '(')) {
      bg_ax *e = ax_new(P, AX_NAME, loc, 0);
      if (!e) return NULL;
      e->name = name;
      return e;
    }
    bg_lex_next(&P->lx);
    bg_ax *args[8];
    int n = 0;
    if (!is_op(P, ')')) {
      for (;;) {
        if (n == 8) {
          perr(P, &TOK.loc, "too many arguments to '%s'", name);
          break;
        }
        args[n] = expr(P);
        if (!args[n]) break;
        n++;
        if (is_op(P, ',')) { bg_lex_next(&P->lx); continue; }
        break;
      }
    }
    bg_ax *e = NULL;
    if (P->status == 0 && TOK.kind == TK_EOF) perr(P, &loc, "unterminated '(' of '%s': expected ')'", name);
    if (P->status == 0 && expect_op(P, ')', "to close the argument list") == 0) e = ax_new(P, AX_CALL, loc, n);
    if (!e) return NULL;
    e->name = name;
    memcpy(e->args, args, (size_t)n * sizeof *args);
    for (int i = 0; i < n; i++)   /* at most BG_MAX_DEPTH + BG_MAX_NEST: fits the field */
      if (args[i]->depth + 1 > e->depth) e->depth = (unsigned short)(args[i]->depth + 1);
    return e;
  }
  if (is_op(P, '(')) {
    bg_lex_next(&P->lx);
    bg_ax *e = expr(P);
    if (!e) return NULL;
    if (TOK.kind == TK_EOF) {
      perr(P, &loc, "unterminated '(': expected ')'");
      return NULL;
    }
    if (expect_op(P, ')', "to close '('")) return NULL;
    return e;
  }
  if (TOK.kind == TK_ERROR && TOK.why) perr(P, &loc, "malformed number %s: %s", near(P, nb, sizeof nb), TOK.why);
  else if (TOK.kind == TK_ERROR) perr(P, &loc, "malformed token %s", near(P, nb, sizeof nb));
  else perr(P, &loc, "expected an expression near %s", near(P, nb, sizeof nb));
  return NULL;
}

static bg_ax *binary(bg_parser *P, int op, bg_loc loc, bg_ax *a, bg_ax *b) {
  if (!a || !b) return NULL;
  int depth = (a->depth > b->depth ? a->depth : b->depth) + 1;
  if (depth > BG_MAX_DEPTH) {
    perr(P, &loc, "expression too long: more than %d operations deep (split it with parameters or outputs)",
         BG_MAX_DEPTH);
    return NULL;
  }
  bg_ax *e = ax_new(P, AX_BIN, loc, 2);
  if (!e) return NULL;
  e->op = (unsigned char)op;
  e->args[0] = a;
  e->args[1] = b;
  e->depth = (unsigned short)depth;
  return e;
}

static bg_ax *unary(bg_parser *P);

/* power := primary ['^' unary]     (right associative, binds tighter than unary minus) */
static bg_ax *power(bg_parser *P) {
  bg_ax *a = primary(P);
  if (a && is_op(P, '^')) {
    bg_loc loc = TOK.loc;
    bg_lex_next(&P->lx);
    return binary(P, '^', loc, a, unary(P));
  }
  return a;
}

/* unary := ['-' | '+'] unary | power */
static bg_ax *unary_rule(bg_parser *P);

/* unary, with the recursion depth of the expression rules bounded (every cycle through
** parentheses, calls and signs passes here) */
static bg_ax *unary(bg_parser *P) {
  if (++P->nest > BG_MAX_NEST) {
    perr(P, &TOK.loc, "expression nested too deeply (more than %d levels of parentheses or signs)", BG_MAX_NEST);
    P->nest--;
    return NULL;
  }
  bg_ax *e = unary_rule(P);
  P->nest--;
  return e;
}

static bg_ax *unary_rule(bg_parser *P) {
  if (is_op(P, '-') || is_op(P, '+')) {
    int neg = TOK.op == '-';
    bg_loc loc = TOK.loc;
    bg_lex_next(&P->lx);
    bg_ax *a = unary(P);
    if (!a || !neg) return a;
    bg_ax *e = ax_new(P, AX_NEG, loc, 1);
    if (!e) return NULL;
    e->args[0] = a;
    e->depth = (unsigned short)(a->depth + 1);
    return e;
  }
  return power(P);
}

/* term := unary {('*' | '/') unary} */
static bg_ax *term(bg_parser *P) {
  bg_ax *a = unary(P);
  while (a && (is_op(P, '*') || is_op(P, '/'))) {
    int op = TOK.op;
    bg_loc loc = TOK.loc;
    bg_lex_next(&P->lx);
    a = binary(P, op, loc, a, unary(P));
  }
  return a;
}

/* sum := term {('+' | '-') term} */
static bg_ax *sum(bg_parser *P) {
  bg_ax *a = term(P);
  while (a && (is_op(P, '+') || is_op(P, '-'))) {
    int op = TOK.op;
    bg_loc loc = TOK.loc;
    bg_lex_next(&P->lx);
    a = binary(P, op, loc, a, term(P));
  }
  return a;
}

/* expr := sum [('<' | '<=' | '>' | '>=') sum] */
static bg_ax *expr(bg_parser *P) {
  bg_ax *a = sum(P);
  if (a && (is_op(P, '<') || is_op(P, '>') || is_op(P, 'l') || is_op(P, 'g'))) {
    int op = TOK.op;
    bg_loc loc = TOK.loc;
    bg_lex_next(&P->lx);
    a = binary(P, op, loc, a, sum(P));
  }
  return a;
}

/* ---- statements --------------------------------------------------------------------------- */

/* The header in front of a statement array; it owns the arena of the list's contents. */
typedef union {
  bg_arena *arena;
  max_align_t align;
} list_hdr;

typedef struct {
  bg_stmt *v;          /* just after its list_hdr */
  int n, cap;
  bg_arena *arena;     /* moved into the header by vec_finish */
} stmt_vec;

static int vec_reserve(stmt_vec *sv, int need) {
  if (need <= sv->cap) return 0;
  int nc = sv->cap ? sv->cap * 2 : 8;
  while (nc < need) nc *= 2;
  list_hdr *h = sv->v ? (list_hdr *)sv->v - 1 : NULL;
  list_hdr *nh = bg_realloc(h, sizeof *nh + (size_t)nc * sizeof *sv->v);
  if (!nh) return -1;
  nh->arena = NULL;
  sv->v = (bg_stmt *)(nh + 1);
  sv->cap = nc;
  return 0;
}

/* Hand the arena to the array's header; afterwards bg_parse_stmts_free(sv->v) frees all. */
static void vec_finish(stmt_vec *sv) {
  if (!sv->v && sv->arena && vec_reserve(sv, 1)) {
    bg_arena_free(sv->arena); /* nothing refers to it: no statement was stored */
    sv->arena = NULL;
    return;
  }
  if (sv->v) ((list_hdr *)sv->v - 1)->arena = sv->arena;
  sv->arena = NULL;
}

/* Grow an arena array *arr (of *cap elements of size elem) to hold need elements. */
static int arena_grow(bg_parser *P, void **arr, int *cap, int need, size_t elem) {
  if (need <= *cap) return 0;
  int nc = *cap ? *cap * 2 : 4;
  while (nc < need) nc *= 2;
  void *p = bg_arena_alloc(P->ar, (size_t)nc * elem);
  if (!p) return -1;
  if (*arr) memcpy(p, *arr, (size_t)*cap * elem);
  *arr = p;
  *cap = nc;
  return 0;
}

static bg_stmt *push_stmt(bg_parser *P, stmt_vec *sv) {
  if (vec_reserve(sv, sv->n + 1)) {
    if (P->status == 0) P->status = bg_err_oom(P->err);
    return NULL;
  }
  bg_stmt *s = &sv->v[sv->n++];
  memset(s, 0, sizeof *s);
  return s;
}

void bg_parse_stmts_free(bg_stmt *s) {
  if (!s) return;   /* everything the statements point to is in the list's arena */
  list_hdr *h = (list_hdr *)s - 1;
  bg_arena_free(h->arena);
  bg_free(h);
}

void bg_parse_stmts_release(bg_stmt **s, int *n) {
  if (!*s) return;
  list_hdr *h = (list_hdr *)*s - 1;
  list_hdr *nh = bg_malloc(sizeof *nh);
  if (!nh) return;   /* the statements stay: they are freed with the model */
  nh->arena = h->arena;
  bg_free(h);
  *s = (bg_stmt *)(nh + 1);
  *n = 0;
}

/* valued := NAME '=' expr [UNIT...]      (param, input, output; init and signal without a unit) */
static int stmt_valued(bg_parser *P, bg_stmt *s, int with_unit) {
  if (need_name(P, "a name", &s->name, &s->name_loc)) return P->status;
  if (expect_op(P, '=', "after the name")) return P->status;
  s->expr = expr(P);
  if (!s->expr) return P->status;
  if (with_unit) {
    s->unit_loc = TOK.loc;
    size_t len;
    const char *u = bg_lex_rest_of_line(&P->lx, &len);
    s->unit = len ? bg_arena_strndup(P->ar, u, len) : "";
    if (!s->unit) return poom(P);
  }
  return end_of_stmt(P);
}

/* matrix := '[' expr {',' expr} {(';' | NEWLINE) expr {',' expr}} ']' */
static int matrix(bg_parser *P, bg_stmt *s, const bg_loc *law_loc) {
  bg_loc open = TOK.loc;
  bg_lex_next(&P->lx);   /* '[' */
  int cap = 0, n = 0, rows = 0, cols = -1, in_row = 0;
  for (;;) {
    while (TOK.kind == TK_NEWLINE || is_op(P, ';')) {
      if (in_row) {
        if (cols < 0) cols = in_row;
        else if (in_row != cols) return perr(P, &TOK.loc, "row %d of the matrix of %s '%s' has %d entries, expected %d", rows + 1,
                      bg_ekind_synopsis(s->ekind), s->name, in_row, cols);
        rows++;
        in_row = 0;
      }
      bg_lex_next(&P->lx);
    }
    if (is_op(P, ']')) break;
    if (TOK.kind == TK_EOF) return perr(P, &open, "unterminated '[': expected ']'");
    bg_ax *e = expr(P);
    if (!e) return P->status;
    if (arena_grow(P, (void **)&s->matrix, &cap, n + 1, sizeof *s->matrix)) return poom(P);
    s->matrix[n++] = e;
    in_row++;
    if (is_op(P, ',')) bg_lex_next(&P->lx);
  }
  if (in_row) {
    if (cols < 0) cols = in_row;
    else if (in_row != cols) return perr(P, &TOK.loc, "row %d of the matrix of %s '%s' has %d entries, expected %d", rows + 1,
                      bg_ekind_synopsis(s->ekind), s->name, in_row, cols);
    rows++;
  }
  bg_lex_next(&P->lx);   /* ']' */
  if (cols < 0) cols = 0;
  if (rows * cols != n) return perr(P, &open, "malformed matrix");
  if (rows != cols || rows == 0)
    return perr(P, law_loc, "matrix of %s '%s' must be square, got %d x %d", bg_ekind_synopsis(s->ekind), s->name,
                rows, cols);
  s->n = rows;
  return 0;
}

static const struct {
  const char *text;
  int len, ports;
  const char *syn;
} kinds[] = {
#define X(id, text, ports, syn) {text, (int)sizeof text - 1, ports, syn},
    BG_ELEM_KINDS(X)
#undef X
};

const char *bg_ekind_text(bg_ekind k) { return kinds[k].text; }
const char *bg_ekind_synopsis(bg_ekind k) { return kinds[k].syn; }
int bg_ekind_ports(bg_ekind k) { return kinds[k].ports; }

static int kind_of(const char *w, int len) {
  for (int k = 0; k < BG_E__COUNT; k++)
    if (kinds[k].len == len && kinds[k].text[0] == w[0] && memcmp(kinds[k].text, w, (size_t)len) == 0) return k;
  return -1;
}

/* Law keys allowed for each kind. */
static const char *law_keys(bg_ekind k) {
  switch (k) {
    case BG_E_SE: case BG_E_MSE: return "e";
    case BG_E_SF: case BG_E_MSF: return "f";
    case BG_E_I: return "mfE";
    case BG_E_C: return "kceE";
    case BG_E_R: return "re";
    case BG_E_TF: case BG_E_MTF: return "m";
    case BG_E_GY: case BG_E_MGY: return "r";
    case BG_E_CF: return "KE";
    case BG_E_IF: return "M";
    case BG_E_RF: return "R";
    default: return "";
  }
}

/* The highest k of the names q.k in expression a (0 if none); -1 for a k out of range. */
static int highest_port(const bg_ax *a) {
  if (a->kind == AX_NAME) {
    const char *n = a->name;
    if (n[0] != 'q' || n[1] != '.' || n[2] < '1' || n[2] > '9' || strspn(n + 2, "0123456789") != strlen(n + 2)) return 0;
    if (strlen(n + 2) > 6) return -1;
    return atoi(n + 2);
  }
  int k = 0;
  for (int i = 0; i < a->nargs; i++) {
    int ki = highest_port(a->args[i]);   /* the parser bounds the depth of a tree */
    if (ki < 0) return -1;
    if (ki > k) k = ki;
  }
  return k;
}

/* A C-field given by its energy has as many ports as the highest q.k its energy names. */
static int field_ports(bg_parser *P, bg_stmt *s, const bg_loc *law_loc) {
  int n = highest_port(s->expr);
  if (n < 0 || n > 100000) return perr(P, law_loc, "C-field '%s': a port number above 100 000 in its energy", s->name);
  if (n == 0)
    return perr(P, law_loc, "C-field '%s': its energy E names no port displacement; write it in q.1, q.2, ... "
                "(one per port)", s->name);
  s->n = n;
  return 0;
}

/* element := KIND NAME [LAWKEY '=' (expr | matrix)] */
static int stmt_element(bg_parser *P, bg_stmt *s, int kind) {
  char nb[64];
  s->kind = BG_ST_ELEM;
  s->ekind = (unsigned char)kind;
  bg_lex_next(&P->lx);
  if (need_name(P, "an element name", &s->name, &s->name_loc)) return P->status;
  const char *keys = law_keys(s->ekind);
  if (TOK.kind == TK_NEWLINE || TOK.kind == TK_EOF) {
    if (*keys) return perr(P, &TOK.loc, "%s '%s' needs a law, e.g. '%c = ...'",
                           bg_ekind_synopsis(s->ekind), s->name, keys[0]);
    return end_of_stmt(P);
  }
  if (!*keys) return perr(P, &TOK.loc, "a %s takes no law, near %s", bg_ekind_synopsis(s->ekind), near(P, nb, sizeof nb));
  if (TOK.kind != TK_NAME || TOK.len != 1 || !strchr(keys, TOK.start[0])) {
    char allowed[32];
    int k = 0;
    for (const char *c = keys; *c && k < 24; c++) {
      if (c != keys) { allowed[k++] = ','; allowed[k++] = ' '; }
      allowed[k++] = '\'';
      allowed[k++] = *c;
      allowed[k++] = '\'';
    }
    allowed[k] = 0;
    return perr(P, &TOK.loc, "law of %s '%s' must be %s = ..., near %s", bg_ekind_synopsis(s->ekind), s->name,
                allowed, near(P, nb, sizeof nb));
  }
  s->law = TOK.start[0];
  bg_loc law_loc = TOK.loc;
  bg_lex_next(&P->lx);
  if (expect_op(P, '=', "after the law keyword")) return P->status;
  if (s->law == 'K' || s->law == 'M' || s->law == 'R') {
    if (!is_op(P, '[')) return perr(P, &TOK.loc, "expected a matrix '[...]' for %s '%s' near %s",
                                    bg_ekind_synopsis(s->ekind), s->name, near(P, nb, sizeof nb));
    if (matrix(P, s, &law_loc)) return P->status;
  } else {
    s->expr = expr(P);
    if (!s->expr) return P->status;
    if (s->ekind == BG_E_CF && field_ports(P, s, &law_loc)) return P->status;
  }
  return end_of_stmt(P);
}

/* endpoint := NAME        (a trailing '.DIGITS' selects a port) */
static int endpoint(bg_parser *P, bg_endpoint *ep) {
  char *name;
  if (need_name(P, "a node name", &name, &ep->loc)) return P->status;
  ep->port = 0;
  char *dot = strrchr(name, '.');
  if (dot && dot[1]) {
    int all = 1;
    for (char *c = dot + 1; *c; c++)
      if (*c < '0' || *c > '9') all = 0;
    if (all) {
      errno = 0;
      long pv = strtol(dot + 1, NULL, 10);
      if (errno || pv > 100000) {
        perr(P, &ep->loc, "port number %s of '%.*s' is out of range", dot + 1, (int)(dot - name), name);
        return P->status;
      }
      ep->port = (int)pv;
      *dot = 0;
      if (ep->port <= 0) return perr(P, &ep->loc, "port numbers start at 1");
    }
  }
  ep->ref = name;
  return 0;
}

/* bond := 'bond' [LABEL ':'] endpoint '->' endpoint {'->' endpoint} */
static int stmt_bond(bg_parser *P, bg_stmt *s) {
  char nb[64];
  s->kind = BG_ST_BOND;
  bg_lex_next(&P->lx);
  bg_endpoint buf[8], *ends = buf;   /* collected here, stored at their exact count */
  int cap = 8, n = 0;
  for (;;) {
    if (n == cap) {
      bg_endpoint *more = bg_arena_alloc(P->ar, 2 * (size_t)cap * sizeof *more);
      if (!more) return poom(P);
      memcpy(more, ends, (size_t)n * sizeof *ends);
      ends = more;
      cap *= 2;
    }
    bg_endpoint *ep = &ends[n];
    memset(ep, 0, sizeof *ep);
    if (endpoint(P, ep)) return P->status;
    n++;
    if (n == 1 && is_op(P, ':') && !s->label) {
      if (ep->port) return perr(P, &ep->loc, "a bond label cannot contain a port number");
      s->label = ep->ref;
      s->name_loc = ep->loc;
      n = 0;
      bg_lex_next(&P->lx);
      continue;
    }
    if (TOK.kind == TK_ARROW) {
      bg_lex_next(&P->lx);
      continue;
    }
    break;
  }
  if (n < 2) return perr(P, &TOK.loc, "expected '->' in the bond near %s", near(P, nb, sizeof nb));
  if (s->label && n > 2) return perr(P, &s->name_loc, "a labelled bond joins exactly two nodes");
  if (ends == buf) {
    ends = bg_arena_alloc(P->ar, (size_t)n * sizeof *ends);
    if (!ends) return poom(P);
    memcpy(ends, buf, (size_t)n * sizeof *ends);
  }
  s->ends = ends;
  s->n = n;
  return end_of_stmt(P);
}

/* use := 'use' SUBSYSTEM INSTANCE ['(' NAME '=' expr {',' NAME '=' expr} ')'] */
static int stmt_use(bg_parser *P, bg_stmt *s) {
  s->kind = BG_ST_USE;
  bg_lex_next(&P->lx);
  if (need_name(P, "a subsystem name", &s->target, &s->target_loc)) return P->status;
  if (need_name(P, "an instance name", &s->name, &s->name_loc)) return P->status;
  if (strchr(s->name, '.')) return perr(P, &s->name_loc, "instance name '%s' cannot contain '.'", s->name);
  if (is_op(P, '(')) {
    bg_lex_next(&P->lx);
    int cap = 0;
    while (!is_op(P, ')')) {
      if (arena_grow(P, (void **)&s->args, &cap, s->n + 1, sizeof *s->args)) return poom(P);
      bg_arg *a = &s->args[s->n];
      memset(a, 0, sizeof *a);
      if (need_name(P, "a parameter name", &a->name, &a->loc)) return P->status;
      s->n++;
      if (expect_op(P, '=', "after the parameter name")) return P->status;
      a->value = expr(P);
      if (!a->value) return P->status;
      if (is_op(P, ',')) bg_lex_next(&P->lx);
      else if (!is_op(P, ')')) return expect_op(P, ')', "to close the argument list");
    }
    bg_lex_next(&P->lx);
  }
  return end_of_stmt(P);
}

static int statement(bg_parser *P, stmt_vec *sv, int in_sub);

static int subsys_eq(const void *ctx, int val) {
  const struct { const bg_subsys_table *t; const char *name; } *k = ctx;
  return strcmp(k->t->v[val]->name, k->name) == 0;
}

bg_subsys *bg_parse_find_subsys(const bg_subsys_table *t, const char *name) {
  struct { const bg_subsys_table *t; const char *name; } k = {t, name};
  int i = bg_map_find(&t->idx, bg_hash_str(name, strlen(name)), subsys_eq, &k);
  return i < 0 ? NULL : t->v[i];
}

void bg_parse_free_subsys(bg_subsys_table *t) {
  for (int i = 0; i < t->n; i++) {
    bg_parse_stmts_free(t->v[i]->stmts);
    bg_free(t->v[i]->name);
    bg_free(t->v[i]);
  }
  bg_free(t->v);
  bg_map_free(&t->idx);
  memset(t, 0, sizeof *t);
}

static int add_subsys(bg_parser *P, bg_subsys *sub) {
  bg_subsys_table *t = P->subs;
  bg_subsys *old = bg_parse_find_subsys(t, sub->name);
  if (old)
    return perr(P, &sub->loc, "subsystem '%s' is defined twice (first at %s:%d:%d)", sub->name,
                old->loc.file, old->loc.line, old->loc.col);
  if (bg_mem_grow((void **)&t->v, &t->cap, t->n + 1, sizeof *t->v) ||
      bg_map_add(&t->idx, bg_hash_str(sub->name, strlen(sub->name)), t->n))
    return poom(P);
  t->v[t->n++] = sub;
  return 0;
}

/* subsystem := 'subsystem' NAME NEWLINE {statement} 'end' */
static int stmt_subsystem(bg_parser *P) {
  bg_loc loc = TOK.loc;
  bg_lex_next(&P->lx);
  bg_subsys *sub = bg_calloc(1, sizeof *sub);
  if (!sub) return poom(P);
  sub->loc = loc;
  char *name; /* in the enclosing list's arena; the subsystem keeps its own copy */
  if (need_name(P, "a subsystem name", &name, &sub->loc)) {
    bg_free(sub);
    return P->status;
  }
  sub->name = bg_strdup(name);
  if (!sub->name) {
    bg_free(sub);
    return poom(P);
  }
  if (end_of_stmt(P)) {
    bg_free(sub->name);
    bg_free(sub);
    return P->status;
  }
  stmt_vec sv = {0};
  bg_arena **outer = P->ar;
  P->ar = &sv.arena;
  for (;;) {
    while (TOK.kind == TK_NEWLINE) bg_lex_next(&P->lx);
    if (TOK.kind == TK_EOF) {
      perr(P, &loc, "subsystem '%s' has no 'end'", sub->name);
      break;
    }
    if (TOK.kind == TK_NAME && TOK.len == 3 && strncmp(TOK.start, "end", 3) == 0) {
      bg_lex_next(&P->lx);
      end_of_stmt(P);
      break;
    }
    if (statement(P, &sv, 1)) break;
  }
  P->ar = outer;
  vec_finish(&sv);
  sub->stmts = sv.v;
  sub->nstmts = sv.n;
  if (P->status == 0 && add_subsys(P, sub) == 0) return 0;
  bg_parse_stmts_free(sub->stmts);
  bg_free(sub->name);
  bg_free(sub);
  return P->status;
}

static int word_is(bg_parser *P, const char *w) {
  return TOK.kind == TK_NAME && TOK.start[0] == w[0] && strncmp(TOK.start, w, (size_t)TOK.len) == 0 &&
         w[TOK.len] == 0;
}

/* statement := param | input | output | init | signal | element | bond | use | port | import
**            | subsystem | 'model' NAME */
static int statement(bg_parser *P, stmt_vec *sv, int in_sub) {
  char nb[64];
  int kind = -1;
  if (TOK.kind == TK_NAME || TOK.kind == TK_NUMBER) kind = kind_of(TOK.start, TOK.len);
  if (kind >= 0) {
    bg_stmt *s = push_stmt(P, sv);
    return s ? stmt_element(P, s, kind) : P->status;
  }
  if (TOK.kind != TK_NAME) return perr(P, &TOK.loc, "expected a statement near %s", near(P, nb, sizeof nb));
  if (word_is(P, "subsystem")) {
    if (in_sub) return perr(P, &TOK.loc, "subsystems cannot be nested: 'end' the current one first");
    return stmt_subsystem(P);
  }
  if (word_is(P, "end")) return perr(P, &TOK.loc, "'end' without a subsystem");
  if (word_is(P, "model")) {
    bg_lex_next(&P->lx);
    char *name;
    if (need_name(P, "a model name", &name, NULL)) return P->status;
    return end_of_stmt(P);
  }
  struct { const char *w; bg_st_kind k; int unit; } valued[] = {
    {"param", BG_ST_PARAM, 1}, {"input", BG_ST_INPUT, 1}, {"output", BG_ST_OUTPUT, 1}, {"init", BG_ST_INIT, 0},
    {"signal", BG_ST_SIGNAL, 0}};
  for (size_t i = 0; i < sizeof valued / sizeof valued[0]; i++) {
    if (word_is(P, valued[i].w)) {
      bg_stmt *s = push_stmt(P, sv);
      if (!s) return P->status;
      s->kind = valued[i].k;
      bg_lex_next(&P->lx);
      return stmt_valued(P, s, valued[i].unit);
    }
  }
  if (word_is(P, "bond")) {
    bg_stmt *s = push_stmt(P, sv);
    return s ? stmt_bond(P, s) : P->status;
  }
  if (word_is(P, "use")) {
    bg_stmt *s = push_stmt(P, sv);
    return s ? stmt_use(P, s) : P->status;
  }
  if (word_is(P, "port")) {
    if (!in_sub) return perr(P, &TOK.loc, "'port' is only allowed inside a subsystem");
    bg_stmt *s = push_stmt(P, sv);
    if (!s) return P->status;
    s->kind = BG_ST_PORT;
    bg_lex_next(&P->lx);
    if (need_name(P, "a port name", &s->name, &s->name_loc)) return P->status;
    if (expect_op(P, '=', "after the port name")) return P->status;
    if (need_name(P, "the node the port exposes", &s->target, &s->target_loc)) return P->status;
    return end_of_stmt(P);
  }
  if (word_is(P, "import")) {
    if (in_sub) return perr(P, &TOK.loc, "'import' belongs at the top level of a file, not inside a subsystem");
    bg_stmt *s = push_stmt(P, sv);
    if (!s) return P->status;
    s->kind = BG_ST_IMPORT;
    bg_lex_next(&P->lx);
    if (TOK.kind != TK_STRING) return perr(P, &TOK.loc, "expected a file name in quotes near %s", near(P, nb, sizeof nb));
    s->name = tok_str(P);
    if (!s->name) return P->status;
    s->name_loc = TOK.loc;
    bg_lex_next(&P->lx);
    return end_of_stmt(P);
  }
  return perr(P, &TOK.loc, "unknown statement or element kind %s (elements: SE SF MSE MSF I C R TF MTF GY MGY 0 1 CF IF RF)",
              near(P, nb, sizeof nb));
}

/* file := {statement | NEWLINE} EOF */
int bg_parse(const char *name, const char *text, bg_subsys_table *subs, bg_stmt **stmts, int *nstmts,
             bg_err *err) {
  bg_parser P0, *P = &P0;
  memset(P, 0, sizeof *P);
  P->err = err;
  P->subs = subs;
  *stmts = NULL;
  *nstmts = 0;
  bg_lex_init(&P->lx, name, text);
  /* a statement takes at least one line: reserve once instead of doubling a large array */
  stmt_vec sv = {0};
  int lines = 1;
  for (const char *c = text; (c = strchr(c, '\n')) != NULL; c++) lines++;   /* LF or CR LF; a CR-only file grows it */
  if (vec_reserve(&sv, lines)) return poom(P);
  P->ar = &sv.arena;
  while (P->status == 0) {
    while (TOK.kind == TK_NEWLINE) bg_lex_next(&P->lx);
    if (TOK.kind == TK_EOF) break;
    statement(P, &sv, 0);
  }
  vec_finish(&sv);
  *stmts = sv.v;
  *nstmts = sv.n;
  return P->status;
}
