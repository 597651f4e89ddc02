/*
** bg_emit.c -- expressions and tapes as text (see bg_emit.h): the infix printer (plain, LaTeX,
** C), straight-line C functions, and tape listings.
**
** The infix printer expands the DAG as a tree with an explicit stack of pending text and nodes
** (no recursion on the C stack), parenthesizing a child only where its precedence level is
** below what its position needs; a cut function lets a caller print chosen nodes as names (the
** C emitter's locals, the equations' d(q)/dt).  The C emitter gives every shared node, every
** root and every deep single-use chain a local, and prints the rest inline.  The tape listing
** numbers registers as: work registers r0.., then the roots' registers, then each leaf read as a
** further register bound by a LOAD line.
*/
#include "bg_emit.h"

#include "bg_mem.h"

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

static int load_kind(bg_op op) {
  return op == BG_OP_STATE ? 0 : op == BG_OP_PARAM ? 1 : op == BG_OP_INPUT ? 2 : -1;
}

/* ---- printing -------------------------------------------------------------------------- */

/* Precedence of what a node prints as: a child is parenthesized when its level is below the
** level its position requires. */
enum { P_CMP = 0, P_ADD = 1, P_MUL = 2, P_POW = 4, P_ATOM = 9 };

/* Constants: the shortest of %.15g, %.16g, %.17g that reads back exactly. */
static void fmt_number(double v, char *buf, size_t n) {
  for (int prec = 15; prec <= 17; prec++) {
    snprintf(buf, n, "%.*g", prec, v);
    if (strtod(buf, NULL) == v) return;
  }
}

static void fmt_const(double v, bg_print_style style, char *buf, size_t n) {
  if (isnan(v)) {
    snprintf(buf, n, "%s", style == BG_STYLE_C ? "NAN" : style == BG_STYLE_LATEX ? "\\mathrm{NaN}" : "nan");
    return;
  }
  if (isinf(v)) {
    const char *s = style == BG_STYLE_C ? "INFINITY" : style == BG_STYLE_LATEX ? "\\infty" : "inf";
    snprintf(buf, n, "%s%s", v < 0 ? "-" : "", s);
    return;
  }
  char num[40];
  fmt_number(v, num, sizeof num);
  char *ex = strchr(num, 'e');
  if (style == BG_STYLE_C) {
    if (!ex && !strchr(num, '.'))
      snprintf(buf, n, "%s.0", num);
    else
      snprintf(buf, n, "%s", num);
  } else if (style == BG_STYLE_LATEX && ex) {
    *ex = 0;
    int p10 = atoi(ex + 1);
    if (strcmp(num, "1") == 0)
      snprintf(buf, n, "10^{%d}", p10);
    else if (strcmp(num, "-1") == 0)
      snprintf(buf, n, "-10^{%d}", p10);
    else
      snprintf(buf, n, "%s \\cdot 10^{%d}", num, p10);
  } else {
    snprintf(buf, n, "%s", num);
  }
}

static const char *default_leaf_name(bg_op op, int index, bg_print_style style, char *buf,
                                     size_t n) {
  const char *k = op == BG_OP_STATE ? "x" : op == BG_OP_PARAM ? "p" : op == BG_OP_INPUT ? "u" : "z";
  if (op == BG_OP_TIME) return "t";
  if (style == BG_STYLE_LATEX)
    snprintf(buf, n, "%s_{%d}", k, index);
  else
    snprintf(buf, n, "%s[%d]", k, index);
  return buf;
}

/* Spelling of each op per style: function name (prefix) or infix operator. */
typedef struct {
  const char *plain, *latex, *c;
} spelling;

static spelling fn_spelling(bg_op op) {
  switch (op) {
  case BG_OP_SIN: return (spelling){"sin", "\\sin", "sin"};
  case BG_OP_COS: return (spelling){"cos", "\\cos", "cos"};
  case BG_OP_TAN: return (spelling){"tan", "\\tan", "tan"};
  case BG_OP_ASIN: return (spelling){"asin", "\\arcsin", "asin"};
  case BG_OP_ACOS: return (spelling){"acos", "\\arccos", "acos"};
  case BG_OP_ATAN: return (spelling){"atan", "\\arctan", "atan"};
  case BG_OP_ATAN2: return (spelling){"atan2", "\\operatorname{atan2}", "atan2"};
  case BG_OP_SINH: return (spelling){"sinh", "\\sinh", "sinh"};
  case BG_OP_COSH: return (spelling){"cosh", "\\cosh", "cosh"};
  case BG_OP_TANH: return (spelling){"tanh", "\\tanh", "tanh"};
  case BG_OP_EXP: return (spelling){"exp", "\\exp", "exp"};
  case BG_OP_LOG: return (spelling){"log", "\\ln", "log"};
  case BG_OP_SQRT: return (spelling){"sqrt", "\\sqrt", "sqrt"};
  case BG_OP_ABS: return (spelling){"abs", "", "fabs"};
  case BG_OP_SIGN: return (spelling){"sign", "\\operatorname{sign}", ""};
  case BG_OP_STEP: return (spelling){"step", "\\operatorname{step}", ""};
  case BG_OP_MIN: return (spelling){"min", "\\min", "bg_fmin"};
  case BG_OP_MAX: return (spelling){"max", "\\max", "bg_fmax"};
  case BG_OP_POW: return (spelling){"^", "^", "pow"};
  case BG_OP_LT: return (spelling){" < ", " < ", " < "};
  case BG_OP_LE: return (spelling){" <= ", " \\le ", " <= "};
  case BG_OP_GT: return (spelling){" > ", " > ", " > "};
  case BG_OP_GE: return (spelling){" >= ", " \\ge ", " >= "};
  case BG_OP_IF: return (spelling){"if", "\\operatorname{if}", ""};
  default: return (spelling){"?", "?", "?"};
  }
}

static const char *spell(spelling s, bg_print_style st) {
  return st == BG_STYLE_LATEX ? s.latex : st == BG_STYLE_C ? s.c : s.plain;
}

typedef struct {
  const bg_dag *d;
  FILE *out;
  bg_print_style style;
  bg_leaf_namer namer;
  void *ud;
  bg_node_cut cut;
  void *cut_ud;
  bg_ex root;
  int count, err;
  /* pending work, popped from the end: text (e < 0) or a node at a required level */
  struct item {
    const char *text;
    bg_ex e;
    int level;
  } *st;
  int sp, cap;
} printer;

static void put(printer *pr, const char *s) {
  if (fputs(s, pr->out) < 0) pr->err = 1;
  pr->count += (int)strlen(s);
}

static void push(printer *pr, const char *text, bg_ex e, int level) {
  if (pr->sp == pr->cap) {
    int ncap = pr->cap ? 2 * pr->cap : 64;
    struct item *ns = bg_realloc(pr->st, (size_t)ncap * sizeof *ns);
    if (!ns) {
      pr->err = 1;
      return;
    }
    pr->st = ns;
    pr->cap = ncap;
  }
  pr->st[pr->sp].text = text;
  pr->st[pr->sp].e = e;
  pr->st[pr->sp].level = level;
  pr->sp++;
}

static void push_text(printer *pr, const char *s) { push(pr, s, BG_EX_NONE, 0); }

static const char *cut_name(const printer *pr, bg_ex e) {
  if (!pr->cut || e == pr->root) return NULL;
  return pr->cut(pr->cut_ud, e);
}

/* Does e, as printed, begin with a minus sign? (follows the left spine of products) */
static int leads_minus(const printer *pr, bg_ex e) {
  const bg_dag *d = pr->d;
  for (;;) {
    if (cut_name(pr, e)) return 0;
    const bg_node *n = bg_dag_node(d, e);
    if (n->op == BG_OP_CONST) return signbit(n->value) && !isnan(n->value);
    if (n->op == BG_OP_NEG) return 1;
    if (n->op == BG_OP_MUL || (n->op == BG_OP_DIV && pr->style != BG_STYLE_LATEX) ||
        n->op == BG_OP_ADD || n->op == BG_OP_SUB)
      e = n->a;
    else
      return 0;
  }
}

/* Does the product/quotient e start (down its left spine) with a negative constant that can be
** printed as a magnitude after a minus sign?  Plain and C styles only (LaTeX fractions differ). */
static int neg_spine(const printer *pr, bg_ex e) {
  const bg_dag *d = pr->d;
  if (pr->style == BG_STYLE_LATEX) return 0;
  for (int first = 1;; first = 0) {
    if (cut_name(pr, e)) return 0;
    const bg_node *n = bg_dag_node(d, e);
    if (n->op == BG_OP_CONST) return !first && signbit(n->value) && !isnan(n->value);
    if (n->op != BG_OP_MUL && n->op != BG_OP_DIV) return 0;
    e = n->a;
  }
}

/* A cut name is an atom, but for one that reads as a quotient ("d(q)/dt", "\frac{..}{..}"). */
static int cut_level(const printer *pr, const char *name) {
  if (pr->style == BG_STYLE_LATEX) return strncmp(name, "\\frac", 5) == 0 ? P_POW + 1 : P_ATOM;
  return strchr(name, '/') ? P_MUL : P_ATOM;
}

static int level_of(const printer *pr, bg_ex e) {
  const char *cn = cut_name(pr, e);
  if (cn) return cut_level(pr, cn);
  const bg_node *n = bg_dag_node(pr->d, e);
  switch (n->op) {
  case BG_OP_CONST: {
    char b[64];
    fmt_const(n->value, pr->style, b, sizeof b);
    if (b[0] == '-') return P_MUL;
    return strchr(b, '\\') ? P_MUL : P_ATOM; /* LaTeX "m \cdot 10^{k}" */
  }
  case BG_OP_ADD:
  case BG_OP_SUB: return P_ADD;
  case BG_OP_MUL:
  case BG_OP_NEG: return P_MUL;
  case BG_OP_DIV: return pr->style == BG_STYLE_LATEX ? P_POW + 1 : P_MUL;
  case BG_OP_POW: return pr->style == BG_STYLE_C ? P_ATOM : P_POW;
  case BG_OP_LT:
  case BG_OP_LE:
  case BG_OP_GT:
  case BG_OP_GE: return pr->style == BG_STYLE_C ? P_ATOM : P_CMP;
  default: return P_ATOM;
  }
}

/* The parts of an arithmetic node e (+ - * / unary - ^), pushed in reverse order of printing:
** 1, or 0 when e is not one. */
static int expand_arith(printer *pr, bg_ex e) {
  const bg_dag *d = pr->d;
  const bg_node *n = bg_dag_node(d, e);
  bg_print_style st = pr->style;
  int latex = st == BG_STYLE_LATEX, cst = st == BG_STYLE_C;
  bg_ex a = n->a, b = n->b;
  /* pushed in reverse order of printing */
  switch (n->op) {
  case BG_OP_ADD:
  case BG_OP_SUB: {
    int sub = n->op == BG_OP_SUB;
    const bg_node *nb = bg_dag_node(d, b);
    int cutb = cut_name(pr, b) != NULL;
    if (!cutb && nb->op == BG_OP_NEG) { /* a + -y prints a - y */
      push(pr, NULL, nb->a, P_ADD + 1);
      sub = !sub;
    } else if (!cutb && nb->op == BG_OP_CONST && signbit(nb->value) && !isnan(nb->value)) {
      push(pr, NULL, b, -1); /* level -1: print the constant's magnitude */
      sub = !sub;
    } else if (!cutb && neg_spine(pr, b)) {
      push(pr, NULL, b, -2); /* level -2: a product printed with its constant's magnitude */
      sub = !sub;
    } else {
      push(pr, NULL, b, P_ADD + 1);
    }
    push_text(pr, sub ? " - " : " + ");
    push(pr, NULL, a, P_ADD);
    return 1;
  }
  case BG_OP_MUL: {
    push(pr, NULL, b, P_MUL + 1);
    if (latex) {
      const bg_node *nb = bg_dag_node(d, b);
      int digit = !cut_name(pr, b) && (nb->op == BG_OP_CONST || leads_minus(pr, b));
      push_text(pr, digit ? " \\cdot " : " ");
    } else {
      push_text(pr, "*");
    }
    push(pr, NULL, a, P_MUL);
    return 1;
  }
  case BG_OP_DIV:
    if (latex) {
      push_text(pr, "}");
      push(pr, NULL, b, P_CMP);
      push_text(pr, "}{");
      push(pr, NULL, a, P_CMP);
      push_text(pr, "\\frac{");
    } else {
      push(pr, NULL, b, P_MUL + 1);
      push_text(pr, "/");
      push(pr, NULL, a, P_MUL);
    }
    return 1;
  case BG_OP_NEG:
    push(pr, NULL, a, leads_minus(pr, a) ? P_ATOM : P_MUL);
    push_text(pr, "-");
    return 1;
  case BG_OP_POW:
    if (cst) {
      push_text(pr, ")");
      push(pr, NULL, b, P_CMP);
      push_text(pr, ", ");
      push(pr, NULL, a, P_CMP);
      push_text(pr, "pow(");
    } else if (latex) {
      push_text(pr, "}");
      push(pr, NULL, b, P_CMP);
      push_text(pr, "^{");
      push(pr, NULL, a, P_ATOM);
    } else {
      push(pr, NULL, b, P_ATOM);
      push_text(pr, "^");
      push(pr, NULL, a, P_ATOM);
    }
    return 1;
  default: return 0;
  }
}

/* The parts of the other nodes whose spelling depends on the style (comparisons, if, sign, step,
** abs, sqrt); a function call otherwise. */
static void expand_other(printer *pr, bg_ex e) {
  const bg_dag *d = pr->d;
  const bg_node *n = bg_dag_node(d, e);
  bg_print_style st = pr->style;
  int latex = st == BG_STYLE_LATEX, cst = st == BG_STYLE_C;
  bg_ex a = n->a, b = n->b, c = n->c;
  switch (n->op) {
  case BG_OP_LT:
  case BG_OP_LE:
  case BG_OP_GT:
  case BG_OP_GE:
    if (cst) push_text(pr, " ? 1.0 : 0.0)");
    push(pr, NULL, b, P_ADD);
    push_text(pr, spell(fn_spelling(n->op), st));
    push(pr, NULL, a, P_ADD);
    if (cst) push_text(pr, "(");
    return;
  case BG_OP_IF:
    if (cst) {
      push_text(pr, ")");
      push(pr, NULL, c, P_CMP);
      push_text(pr, " : ");
      push(pr, NULL, b, P_CMP);
      push_text(pr, " != 0 ? ");
      push(pr, NULL, a, P_ADD);
      push_text(pr, "(");
      return;
    }
    break;
  case BG_OP_SIGN:
    if (cst) {
      push_text(pr, ")");
      push(pr, NULL, a, P_ADD);
      push_text(pr, " < 0 ? -1.0 : ");
      push(pr, NULL, a, P_ADD);
      push_text(pr, " > 0 ? 1.0 : ");
      push(pr, NULL, a, P_ADD);
      push_text(pr, "(");
      return;
    }
    break;
  case BG_OP_STEP:
    if (cst) {
      push_text(pr, " >= 0 ? 1.0 : 0.0)");
      push(pr, NULL, a, P_ADD);
      push_text(pr, "(");
      return;
    }
    break;
  case BG_OP_ABS:
    if (latex) {
      push_text(pr, "\\right|");
      push(pr, NULL, a, P_CMP);
      push_text(pr, "\\left|");
      return;
    }
    break;
  case BG_OP_SQRT:
    if (latex) {
      push_text(pr, "}");
      push(pr, NULL, a, P_CMP);
      push_text(pr, "\\sqrt{");
      return;
    }
    break;
  default: break;
  }
  /* function call: name(args) */
  int ar = bg_op_arity(n->op);
  push_text(pr, latex ? "\\right)" : ")");
  bg_ex ops[3] = {a, b, c};
  for (int i = ar - 1; i >= 0; i--) {
    push(pr, NULL, ops[i], P_CMP);
    if (i > 0) push_text(pr, ", ");
  }
  push_text(pr, latex ? "\\left(" : "(");
  push_text(pr, spell(fn_spelling(n->op), st));
}

/* Push the parts of node e (already decided: no parentheses needed around it). */
static void expand(printer *pr, bg_ex e) {
  if (!expand_arith(pr, e)) expand_other(pr, e);
}

static void print_node(printer *pr, bg_ex e, int level) {
  const bg_node *n = bg_dag_node(pr->d, e);
  char buf[96];
  const char *cn = cut_name(pr, e);
  if (cn) {
    int paren = level > 0 && cut_level(pr, cn) < level, latex = pr->style == BG_STYLE_LATEX;
    if (paren) put(pr, latex ? "\\left(" : "(");
    put(pr, cn);
    if (paren) put(pr, latex ? "\\right)" : ")");
    return;
  }
  if (n->op == BG_OP_CONST) {
    fmt_const(level < 0 ? -n->value : n->value, pr->style, buf, sizeof buf);
    if (level >= 0 && level_of(pr, e) < level) {
      put(pr, pr->style == BG_STYLE_LATEX ? "\\left(" : "(");
      put(pr, buf);
      put(pr, pr->style == BG_STYLE_LATEX ? "\\right)" : ")");
    } else {
      put(pr, buf);
    }
    return;
  }
  if (level == -2 && (n->op == BG_OP_MUL || n->op == BG_OP_DIV)) {   /* a - 2*x, not a + -2*x */
    const bg_node *na = bg_dag_node(pr->d, n->a);
    int mul = n->op == BG_OP_MUL;
    if (mul && na->op == BG_OP_CONST && na->value == -1) {
      push(pr, NULL, n->b, P_MUL);
      return;
    }
    push(pr, NULL, n->b, P_MUL + 1);
    push_text(pr, mul ? (pr->style == BG_STYLE_LATEX ? " \\cdot " : "*") : "/");
    push(pr, NULL, n->a, na->op == BG_OP_CONST ? -1 : -2);
    return;
  }
  if (bg_op_arity(n->op) == 0) {
    const char *name = pr->namer ? pr->namer(pr->ud, n->op, n->index) : NULL;
    if (!name) name = default_leaf_name(n->op, n->index, pr->style, buf, sizeof buf);
    put(pr, name);
    return;
  }
  if (level_of(pr, e) < level) {
    int latex = pr->style == BG_STYLE_LATEX;
    push_text(pr, latex ? "\\right)" : ")");
    expand(pr, e);
    put(pr, latex ? "\\left(" : "(");
  } else {
    expand(pr, e);
  }
}

int bg_emit_expr_cut(const bg_dag *d, bg_ex e, FILE *out, bg_print_style style,
                     bg_leaf_namer namer, void *ud, bg_node_cut cut, void *cut_ud) {
  if (!out) return -1;
  if (!bg_dag_node(d, e)) return fprintf(out, "<none>");
  printer pr;
  memset(&pr, 0, sizeof pr);
  pr.d = d;
  pr.out = out;
  pr.style = style;
  pr.namer = namer;
  pr.ud = ud;
  pr.cut = cut;
  pr.cut_ud = cut_ud;
  pr.root = e;
  push(&pr, NULL, e, P_CMP);
  while (pr.sp > 0 && !pr.err) {
    struct item it = pr.st[--pr.sp];
    if (it.e < 0)
      put(&pr, it.text);
    else
      print_node(&pr, it.e, it.level);
  }
  bg_free(pr.st);
  return pr.err ? -1 : pr.count;
}

int bg_emit_expr(const bg_dag *d, bg_ex e, FILE *out, bg_print_style style, bg_leaf_namer namer,
                 void *ud) {
  return bg_emit_expr_cut(d, e, out, style, namer, ud, NULL, NULL);
}

/* ---- tape listings ---------------------------------------------------------------------- */

typedef struct {
  const bg_tape *t;
  bg_tape_regs L;
  bg_leaf_namer namer;
  void *ud;
  int32_t *leafreg;      /* per register below r_o: listing number + 1, 0 unbound */
  int nleaf;
} explain_ctx;

static void leaf_text(bg_op op, int index, bg_leaf_namer namer, void *ud, char *buf, size_t n) {
  const char *nm = namer ? namer(ud, op, index) : NULL;
  if (nm)
    snprintf(buf, n, "%s", nm);
  else if (op == BG_OP_TIME)
    snprintf(buf, n, "t");
  else
    snprintf(buf, n, "%s[%d]", op == BG_OP_STATE ? "x" : op == BG_OP_PARAM ? "p" : "u", index);
}

/* The leaf a register below r_k holds. */
static bg_op reg_leaf(const bg_tape_regs *L, int r, int *index) {
  if (r < L->r_x) return *index = r, BG_OP_PARAM;
  if (r < L->r_u) return *index = r - L->r_x, BG_OP_STATE;
  if (r < L->r_t) return *index = r - L->r_u, BG_OP_INPUT;
  return *index = 0, BG_OP_TIME;
}

static void operand_text(const explain_ctx *c, int r, char *buf, size_t n) {
  const bg_tape_regs *L = &c->L;
  int nwork = L->nreg - L->r_w, index;
  if (r >= L->r_w)
    snprintf(buf, n, "r%d", r - L->r_w);
  else if (r >= L->r_o)
    snprintf(buf, n, "r%d", nwork + r - L->r_o);
  else if (r >= L->r_k)
    snprintf(buf, n, "%.17g", L->kval[r - L->r_k]);
  else {
    bg_op op = reg_leaf(L, r, &index);
    leaf_text(op, index, c->namer, c->ud, buf, n);
  }
}

/* Print the LOAD line binding a leaf the first time it is read. */
static void bind_leaf(explain_ctx *c, FILE *out, int r) {
  const bg_tape_regs *L = &c->L;
  if (r >= L->r_k || (c->leafreg && c->leafreg[r])) return;
  int index, num = L->nreg - L->r_w + bg_tape_nroots(c->t) + c->nleaf++;
  if (c->leafreg) c->leafreg[r] = num + 1;
  char buf[128];
  bg_op op = reg_leaf(L, r, &index);
  leaf_text(op, index, c->namer, c->ud, buf, sizeof buf);
  if (op == BG_OP_TIME)
    fprintf(out, "%-8s r%-5d = t\n", "LOAD", num);
  else
    fprintf(out, "%-8s r%-5d = %s[%d]  ; %s\n", "LOAD", num,
            op == BG_OP_STATE ? "x" : op == BG_OP_PARAM ? "p" : "u", index, buf);
}

void bg_emit_tape(const bg_tape *t, FILE *out, bg_leaf_namer namer, void *ud) {
  if (!t || !out) return;
  explain_ctx c = {t, {0}, namer, ud, NULL, 0};
  bg_tape_layout(t, &c.L);
  const bg_tape_regs *L = &c.L;
  int nwork = L->nreg - L->r_w, nroots = bg_tape_nroots(t);
  fprintf(out, "; tape: %d instructions in %d batches, %d work slots, %d constants, %d roots\n",
          bg_tape_ninstr(t), L->nbatch, nwork, L->nconst, nroots);
  fprintf(out, "; registers: %d work, then out[0..%d) from r%d, then the leaves (read in place)\n",
          nwork, nroots, nwork);
  c.leafreg = bg_calloc((size_t)L->r_k + 1, sizeof(int32_t));
  char buf[128];
  bg_tape_instr in;
  memset(&in, 0, sizeof in);
  for (int k = 0; bg_tape_code(t, k, &in) == 0; k++) {
    for (int j = 1; j < 5; j++)
      if (strchr(in.syn, "DABCE"[j])) bind_leaf(&c, out, in.reg[j]);
    fprintf(out, "%-8s ", in.name);
    for (const char *s = in.syn; *s; s++) {
      const char *at = strchr("DABCE", *s);
      if (at) {
        int j = (int)(at - "DABCE");
        operand_text(&c, in.reg[j], buf, sizeof buf);
        fprintf(out, j == 0 ? "%-6s" : "%s", buf);
      } else {
        fputc(*s, out);
      }
    }
    fputc('\n', out);
  }
  for (int i = 0; i < L->nfix; i++) bind_leaf(&c, out, L->fixreg[i]);
  for (int k = 0; k < nroots; k++) {
    int r = L->r_o + k;
    for (int i = 0; i < L->nfix; i++)
      if (L->fixroot[i] == k) r = L->fixreg[i];
    operand_text(&c, r, buf, sizeof buf);
    fprintf(out, "%-8s out[%d] = %s\n", "OUT", k, buf);
  }
  bg_free(c.leafreg);
}

/* ---- straight-line C ------------------------------------------------------------------- */

#define INLINE_DEPTH 12   /* deeper single-use chains get a local, to keep expressions short */

typedef struct {
  const int32_t *local;    /* per node: local number, -1 inline */
  const bg_dag *d;
  char buf[32];
} emit_ctx;

static const char *emit_cut(void *ud, bg_ex e) {
  emit_ctx *c = ud;
  const bg_node *n = bg_dag_node(c->d, e);
  if (n->op == BG_OP_TIME) return "t";
  int k = load_kind(n->op);
  if (k >= 0) {
    snprintf(c->buf, sizeof c->buf, "%s_%d", k == 0 ? "x" : k == 1 ? "p" : "u", n->index);
    return c->buf;
  }
  if (c->local[e] < 0) return NULL;
  snprintf(c->buf, sizeof c->buf, "v%d", (int)c->local[e]);
  return c->buf;
}

/* A comment's text must not close the comment. */
static void put_comment_text(FILE *out, const char *s) {
  for (; *s; s++) {
    fputc(*s, out);
    if (*s == '*' && s[1] == '/') fputc(' ', out);
  }
}

int bg_emit_c_function(const bg_dag *d, const bg_ex *roots, int nroots, const char *func,
                       FILE *out, bg_leaf_namer namer, void *ud) {
  if (!d || !out || !func || nroots < 0 || (nroots > 0 && !roots) || bg_dag_failed(d)) return -1;
  unsigned char *fl = NULL;
  int *uses = NULL;
  int n = bg_dag_reach(d, roots, nroots, &fl, &uses);
  if (n < 0) return -1;
  int32_t *local = bg_malloc((size_t)(n ? n : 1) * sizeof *local);
  unsigned char *height = bg_malloc((size_t)(n ? n : 1));
  if (!local || !height) {
    bg_free(fl);
    bg_free(uses);
    bg_free(local);
    bg_free(height);
    return -1;
  }
  /* locals: roots, shared nodes, operands of SIGN (printed three times), deep chains */
  int nlocal = 0, rc = 0;
  for (int id = 0; id < n; id++) {
    local[id] = -1;
    height[id] = 0;
    if (!(fl[id] & BG_REACH)) continue;
    const bg_node *nd = bg_dag_node(d, id);
    if (nd->op == BG_OP_UNKNOWN) rc = -1;
    if (bg_op_arity(nd->op) == 0) continue;
    if (nd->op == BG_OP_SIGN && bg_op_arity(bg_dag_node(d, nd->a)->op) > 0 && local[nd->a] < 0)
      local[nd->a] = -2; /* forced; numbered below */
    bg_ex ops[3] = {nd->a, nd->b, nd->c};
    int h = 0;
    for (int i = 0; i < bg_op_arity(nd->op); i++)
      if (local[ops[i]] == -1 && height[ops[i]] > h) h = height[ops[i]];
    height[id] = (unsigned char)(h + 1);
    if ((fl[id] & BG_ROOT) || uses[id] > 1 || h + 1 >= INLINE_DEPTH) local[id] = -2;
  }
  /* SIGN forces its operand after the operand's own decision: renumber in id order */
  for (int id = 0; id < n; id++)
    if (local[id] == -2) local[id] = nlocal++;
  if (rc != 0) goto done;

  int minmax = 0;
  for (int id = 0; id < n; id++)
    if ((fl[id] & BG_REACH) && (bg_dag_node(d, id)->op == BG_OP_MIN || bg_dag_node(d, id)->op == BG_OP_MAX))
      minmax = 1;
  if (minmax) /* the engine's MIN and MAX (bg_fmin, bg_fmax in bg_dag.c), once per file */
    fputs("#ifndef BG_FMIN_DEFINED\n#define BG_FMIN_DEFINED\n"
          "static inline double bg_fmin(double a, double b) {\n"
          "  return isnan(a) ? b : isnan(b) ? a : a < b ? a : b < a ? b : signbit(a) ? a : b;\n}\n"
          "static inline double bg_fmax(double a, double b) {\n"
          "  return isnan(a) ? b : isnan(b) ? a : a > b ? a : b > a ? b : signbit(a) ? b : a;\n}\n"
          "#endif\n",
          out);
  fprintf(out, "int %s(double t, const double *x, const double *p, const double *u, double *out)\n{\n",
          func);
  fprintf(out, "  (void)t; (void)x; (void)p; (void)u;\n");
  char name[128];
  for (int id = 0; id < n; id++) {
    if (!(fl[id] & BG_REACH)) continue;
    const bg_node *nd = bg_dag_node(d, id);
    int k = load_kind(nd->op);
    if (k < 0) continue;
    const char *arr = k == 0 ? "x" : k == 1 ? "p" : "u";
    fprintf(out, "  const double %s_%d = %s[%d];", arr, nd->index, arr, nd->index);
    const char *nm = namer ? namer(ud, nd->op, nd->index) : NULL;
    if (nm) {
      snprintf(name, sizeof name, "%s", nm);
      fputs("  /* ", out);
      put_comment_text(out, name);
      fputs(" */", out);
    }
    fputc('\n', out);
  }
  emit_ctx ctx;
  memset(&ctx, 0, sizeof ctx);
  ctx.local = local;
  ctx.d = d;
  for (int id = 0; id < n && rc == 0; id++) {
    if (local[id] < 0) continue;
    fprintf(out, "  const double v%d = ", (int)local[id]);
    if (bg_emit_expr_cut(d, id, out, BG_STYLE_C, NULL, NULL, emit_cut, &ctx) < 0) rc = -1;
    fputs(";\n", out);
  }
  for (int k = 0; k < nroots && rc == 0; k++) {
    fprintf(out, "  out[%d] = ", k);
    const bg_node *nd = bg_dag_node(d, roots[k]);
    if (bg_op_arity(nd->op) == 0) {
      if (bg_emit_expr_cut(d, roots[k], out, BG_STYLE_C, NULL, NULL, emit_cut, &ctx) < 0) rc = -1;
    } else {
      fprintf(out, "v%d", (int)local[roots[k]]);
    }
    fputs(";\n", out);
  }
  if (rc == 0) fputs("  return 0;\n}\n", out);
  if (ferror(out)) rc = -1;
done:
  bg_free(fl);
  bg_free(uses);
  bg_free(local);
  bg_free(height);
  return rc;
}
