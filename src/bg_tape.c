/*
** bg_tape.c -- the DAG's back ends: the tape (compiled once, evaluated many times without
** allocation) and straight-line C (see bg_expr.h).
**
** A tape is a flat array of three-address instructions over one work array of doubles, laid
** out as [constants | leaves | registers].  Evaluation copies the constants (kept in the tape)
** and gathers the leaves x[i], p[i], u[i], t into their slots with plain loops, then runs the
** instructions through one switch, then gathers the roots into out[].  Instructions are the
** reachable non-leaf nodes in id order (a topological order); a product used once by a sum or
** difference is fused into it (MULADD and friends), and x^2 becomes SQR.  Slots are reused as
** soon as their last reader has run (linear scan over the instruction order, LIFO free list),
** so the work array stays small and hot in cache; roots stay live to the end.
**
** The opcodes are one table (TAPE_OPS): name, the DAG op it implements (-1 for fused forms),
** a synopsis in which A, B, C are the operands and D the destination, and the C expression the
** evaluator runs.  The dispatch switch, the op names and bg_tape_explain's listing all come from
** that table.
*/
#include "bg_expr.h"
#include "bg_mem.h"

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

/* Threaded dispatch (labels as values) where the compiler has it, a switch elsewhere. */
#if !defined(BG_TAPE_THREADED)
#if defined(__GNUC__)
#define BG_TAPE_THREADED 1
#else
#define BG_TAPE_THREADED 0
#endif
#endif
static inline double t_sign(double a) { return a > 0 ? 1.0 : a < 0 ? -1.0 : a; }

/* name, DAG op, synopsis, evaluation (TA, TB, TC: operand values) */
#define TAPE_OPS(X)                                                              \
  X(ADD, BG_OP_ADD, "D = A + B", TA + TB)                                        \
  X(SUB, BG_OP_SUB, "D = A - B", TA - TB)                                        \
  X(MUL, BG_OP_MUL, "D = A * B", TA * TB)                                        \
  X(DIV, BG_OP_DIV, "D = A / B", TA / TB)                                        \
  X(MULADD, -1, "D = A * B + C", TA * TB + TC)                                   \
  X(MULSUB, -1, "D = A * B - C", TA * TB - TC)                                   \
  X(NMULADD, -1, "D = C - A * B", TC - TA * TB)                                  \
  X(SQR, -1, "D = A * A", TA * TA)                                               \
  X(POW, BG_OP_POW, "D = pow(A, B)", pow(TA, TB))                                \
  X(NEG, BG_OP_NEG, "D = -A", -TA)                                               \
  X(SIN, BG_OP_SIN, "D = sin(A)", sin(TA))                                       \
  X(COS, BG_OP_COS, "D = cos(A)", cos(TA))                                       \
  X(TAN, BG_OP_TAN, "D = tan(A)", tan(TA))                                       \
  X(ASIN, BG_OP_ASIN, "D = asin(A)", asin(TA))                                   \
  X(ACOS, BG_OP_ACOS, "D = acos(A)", acos(TA))                                   \
  X(ATAN, BG_OP_ATAN, "D = atan(A)", atan(TA))                                   \
  X(ATAN2, BG_OP_ATAN2, "D = atan2(A, B)", atan2(TA, TB))                        \
  X(SINH, BG_OP_SINH, "D = sinh(A)", sinh(TA))                                   \
  X(COSH, BG_OP_COSH, "D = cosh(A)", cosh(TA))                                   \
  X(TANH, BG_OP_TANH, "D = tanh(A)", tanh(TA))                                   \
  X(EXP, BG_OP_EXP, "D = exp(A)", exp(TA))                                       \
  X(LOG, BG_OP_LOG, "D = log(A)", log(TA))                                       \
  X(SQRT, BG_OP_SQRT, "D = sqrt(A)", sqrt(TA))                                   \
  X(ABS, BG_OP_ABS, "D = fabs(A)", fabs(TA))                                     \
  X(SIGN, BG_OP_SIGN, "D = sign(A)", t_sign(TA))                                 \
  X(STEP, BG_OP_STEP, "D = A >= 0 ? 1 : 0", TA >= 0 ? 1.0 : 0.0)                 \
  X(MIN, BG_OP_MIN, "D = fmin(A, B)", fmin(TA, TB))                              \
  X(MAX, BG_OP_MAX, "D = fmax(A, B)", fmax(TA, TB))                              \
  X(LT, BG_OP_LT, "D = A < B ? 1 : 0", TA < TB ? 1.0 : 0.0)                      \
  X(LE, BG_OP_LE, "D = A <= B ? 1 : 0", TA <= TB ? 1.0 : 0.0)                    \
  X(GT, BG_OP_GT, "D = A > B ? 1 : 0", TA > TB ? 1.0 : 0.0)                      \
  X(GE, BG_OP_GE, "D = A >= B ? 1 : 0", TA >= TB ? 1.0 : 0.0)                    \
  X(IF, BG_OP_IF, "D = A != 0 ? B : C", TA != 0 ? TB : TC)

enum {
#define X(name, dop, syn, expr) T_##name,
  TAPE_OPS(X)
#undef X
  T_HALT   /* ends every tape; not a listed op */
};

static const int tape_dag_op[] = {
#define X(name, dop, syn, expr) dop,
  TAPE_OPS(X)
#undef X
};

static const char *const tape_name[] = {
#define X(name, dop, syn, expr) #name,
  TAPE_OPS(X)
#undef X
};

static const char *const tape_syn[] = {
#define X(name, dop, syn, expr) syn,
  TAPE_OPS(X)
#undef X
};

typedef struct {
  int32_t op, d, a, b, c;   /* work slots; unused operands 0 */
} instr;

typedef struct {
  int32_t slot, index;
} load;

struct bg_tape {
  int nroots, ninstr, nconst, nwork;
  instr *code;
  double *kval;             /* constants, copied to work[0 .. nconst) */
  load *ld[3];              /* STATE, PARAM, INPUT leaves used, with their slots */
  int nld[3];
  int blk_base[3], blk_n[3];  /* dense kinds: work[base + i] = src[i] for i < n (one memcpy) */
  int tslot;                /* slot of t, or -1 */
  int32_t *rootslot;
  int rbase;                /* roots computed by instructions land in work[rbase + k] */
  load *fix;                /* the other roots: out[index] = work[slot] */
  int nfix;
};

static int load_kind(bg_op op) {
  return op == BG_OP_STATE ? 0 : op == BG_OP_PARAM ? 1 : op == BG_OP_INPUT ? 2 : -1;
}

void bg_tape_free(bg_tape *t) {
  if (!t) return;
  bg_free(t->code);
  bg_free(t->kval);
  for (int k = 0; k < 3; k++) bg_free(t->ld[k]);
  bg_free(t->rootslot);
  bg_free(t->fix);
  bg_free(t);
}

int bg_tape_nroots(const bg_tape *t) { return t ? t->nroots : 0; }
int bg_tape_ninstr(const bg_tape *t) { return t ? t->ninstr : 0; }
size_t bg_tape_work_size(const bg_tape *t) { return t ? (size_t)t->nwork : 0; }

/* ---- compiling ------------------------------------------------------------------------- */

enum { F_REACH = 1, F_ROOT = 2, F_FUSED = 4 };
#define LIVE_FOREVER INT32_MAX

/* Mark the nodes reachable from roots and count operand uses.  Returns max id + 1, or -1. */
static int mark_reachable(const bg_dag *d, const bg_ex *roots, int nroots, unsigned char **flagsp,
                          int **usesp) {
  int n = 0;
  for (int k = 0; k < nroots; k++) {
    if (!bg_dag_node(d, roots[k])) return -1;
    if (roots[k] + 1 > n) n = roots[k] + 1;
  }
  unsigned char *fl = bg_calloc((size_t)(n ? n : 1), 1);
  int *uses = bg_calloc((size_t)(n ? n : 1), sizeof *uses);
  if (!fl || !uses) {
    bg_free(fl);
    bg_free(uses);
    return -1;
  }
  for (int k = 0; k < nroots; k++) fl[roots[k]] |= F_REACH | F_ROOT;
  for (int id = n - 1; id >= 0; id--) {
    if (!(fl[id] & F_REACH)) continue;
    const bg_node *nd = bg_dag_node(d, id);
    bg_ex ops[3] = {nd->a, nd->b, nd->c};
    for (int i = 0; i < bg_op_arity(nd->op); i++) {
      fl[ops[i]] |= F_REACH;
      uses[ops[i]]++;
    }
  }
  *flagsp = fl;
  *usesp = uses;
  return n;
}

bg_tape *bg_tape_compile(const bg_dag *d, const bg_ex *roots, int nroots) {
  if (!d || nroots < 0 || (nroots > 0 && !roots) || bg_dag_failed(d)) return NULL;
  bg_tape *t = bg_calloc(1, sizeof *t);
  unsigned char *fl = NULL;
  int *uses = NULL;
  int32_t *slot = NULL, *last = NULL, *freel = NULL;
  bg_ex *src = NULL; /* per instruction: its node */
  if (!t) return NULL;
  t->tslot = -1;
  t->nroots = nroots;
  int n = mark_reachable(d, roots, nroots, &fl, &uses);
  if (n < 0) goto fail;

  /* classify: constants, leaves, instructions; fuse single-use products into sums */
  int nconst = 0, nleaf[3] = {0, 0, 0}, maxidx[3] = {-1, -1, -1}, ninstr = 0;
  for (int id = 0; id < n; id++) {
    if (!(fl[id] & F_REACH)) continue;
    const bg_node *nd = bg_dag_node(d, id);
    int k = load_kind(nd->op);
    if (nd->op == BG_OP_UNKNOWN) goto fail;
    if (nd->op == BG_OP_CONST) {
      nconst++;
    } else if (k >= 0) {
      nleaf[k]++;
      if (nd->index > maxidx[k]) maxidx[k] = nd->index;
    } else if (nd->op != BG_OP_TIME) {
      if (nd->op == BG_OP_ADD || nd->op == BG_OP_SUB) {
        bg_ex ops[2] = {nd->a, nd->b};
        for (int i = 0; i < 2; i++) {
          const bg_node *m = bg_dag_node(d, ops[i]);
          if (m->op == BG_OP_MUL && uses[ops[i]] == 1 && !(fl[ops[i]] & F_ROOT)) {
            fl[ops[i]] |= F_FUSED; /* uses == 1: no other sum can claim it */
            ninstr--;
            break;
          }
        }
      }
      ninstr++;
    }
  }
  t->nconst = nconst;
  t->ninstr = ninstr;
  t->code = bg_malloc((size_t)(ninstr + 1) * sizeof *t->code); /* + the HALT */
  t->kval = bg_malloc((size_t)(nconst ? nconst : 1) * sizeof *t->kval);
  t->rootslot = bg_malloc((size_t)(nroots ? nroots : 1) * sizeof *t->rootslot);
  t->fix = bg_malloc((size_t)(nroots ? nroots : 1) * sizeof *t->fix);
  slot = bg_malloc((size_t)(n ? n : 1) * sizeof *slot);
  last = bg_malloc((size_t)(n ? n : 1) * sizeof *last);
  freel = bg_malloc((size_t)(n ? n : 1) * sizeof *freel);
  src = bg_malloc((size_t)(ninstr ? ninstr : 1) * sizeof *src);
  if (!t->code || !t->kval || !t->rootslot || !t->fix || !slot || !last || !freel || !src) goto fail;
  for (int k = 0; k < 3; k++) {
    t->ld[k] = bg_malloc((size_t)(nleaf[k] ? nleaf[k] : 1) * sizeof *t->ld[k]);
    if (!t->ld[k]) goto fail;
  }

  /* slots of constants and leaves; instruction shapes (operands as node ids for now) */
  int nw = 0, ic = 0;
  for (int id = 0; id < n; id++) {
    last[id] = -1;
    slot[id] = -1;
    if (!(fl[id] & F_REACH) || (fl[id] & F_FUSED)) continue;
    const bg_node *nd = bg_dag_node(d, id);
    if (nd->op == BG_OP_CONST) {
      t->kval[nw] = nd->value;
      slot[id] = nw++;
    }
  }
  /* a kind whose used indices fill at least half their range is copied as one block */
  for (int k = 0; k < 3; k++)
    if (nleaf[k] > 0 && 2 * nleaf[k] >= maxidx[k] + 1) {
      t->blk_base[k] = nw;
      t->blk_n[k] = maxidx[k] + 1;
      nw += maxidx[k] + 1;
    }
  for (int id = 0; id < n; id++) {
    if (!(fl[id] & F_REACH)) continue;
    const bg_node *nd = bg_dag_node(d, id);
    int k = load_kind(nd->op);
    if (k >= 0) {
      slot[id] = t->blk_n[k] ? t->blk_base[k] + nd->index : nw++;
      t->ld[k][t->nld[k]].slot = slot[id];
      t->ld[k][t->nld[k]].index = nd->index;
      t->nld[k]++;
    } else if (nd->op == BG_OP_TIME) {
      t->tslot = nw;
      slot[id] = nw++;
    }
  }
  for (int id = 0; id < n; id++) {
    if (!(fl[id] & F_REACH) || (fl[id] & F_FUSED)) continue;
    const bg_node *nd = bg_dag_node(d, id);
    if (bg_op_arity(nd->op) == 0) continue;
    instr in = {0, 0, nd->a, nd->b < 0 ? nd->a : nd->b, nd->c < 0 ? nd->a : nd->c};
    double e2;
    for (int op = 0; op < T_HALT; op++)
      if (tape_dag_op[op] == (int)nd->op) in.op = op;
    if (nd->op == BG_OP_POW && bg_dag_is_const(d, nd->b, &e2) && e2 == 2.0) {
      in.op = T_SQR;
      in.b = nd->a;
    }
    if (nd->op == BG_OP_ADD || nd->op == BG_OP_SUB) {
      bg_ex ops[2] = {nd->a, nd->b};
      for (int i = 0; i < 2; i++) {
        if (!(fl[ops[i]] & F_FUSED)) continue;
        const bg_node *m = bg_dag_node(d, ops[i]);
        in.a = m->a;
        in.b = m->b;
        in.c = ops[1 - i];
        in.op = nd->op == BG_OP_ADD ? T_MULADD : i == 0 ? T_MULSUB : T_NMULADD;
        break;
      }
    }
    src[ic] = id;
    t->code[ic++] = in;
    last[in.a] = ic - 1;
    last[in.b] = ic - 1;
    last[in.c] = ic - 1;
  }
  /* a root computed by an instruction goes to the root block, at its first position */
  t->rbase = nw;
  nw += nroots;
  for (int k = nroots - 1; k >= 0; k--) {
    last[roots[k]] = LIVE_FOREVER;
    if (bg_op_arity(bg_dag_node(d, roots[k])->op) > 0) slot[roots[k]] = -2 - k;
  }

  /* register allocation: operands dying here free their slots before the result takes one */
  int nfree = 0;
  for (int i = 0; i < ninstr; i++) {
    instr *in = &t->code[i];
    int32_t ops[3] = {in->a, in->b, in->c};
    for (int j = 0; j < 3; j++) {
      if (last[ops[j]] == i) {
        freel[nfree++] = slot[ops[j]];
        last[ops[j]] = -1; /* freed once even if read twice */
      }
      ops[j] = slot[ops[j]];
    }
    in->a = ops[0];
    in->b = ops[1];
    in->c = ops[2];
    int32_t dst = slot[src[i]] <= -2 ? t->rbase - 2 - slot[src[i]] : nfree > 0 ? freel[--nfree] : nw++;
    in->d = dst;
    slot[src[i]] = dst;
  }
  for (int k = 0; k < nroots; k++) {
    t->rootslot[k] = slot[roots[k]];
    if (t->rootslot[k] != t->rbase + k) {
      t->fix[t->nfix].slot = t->rootslot[k];
      t->fix[t->nfix].index = k;
      t->nfix++;
    }
  }
  t->code[ninstr].op = T_HALT;
  t->code[ninstr].d = t->code[ninstr].a = t->code[ninstr].b = t->code[ninstr].c = 0;
  t->nwork = nw;
  bg_free(fl);
  bg_free(uses);
  bg_free(slot);
  bg_free(last);
  bg_free(freel);
  bg_free(src);
  return t;
fail:
  bg_free(fl);
  bg_free(uses);
  bg_free(slot);
  bg_free(last);
  bg_free(freel);
  bg_free(src);
  bg_tape_free(t);
  return NULL;
}

/* ---- evaluating ------------------------------------------------------------------------ */

/* Short copies inline (most blocks are tens of doubles), long ones through memcpy. */
static inline void copy(double *restrict dst, const double *restrict src, int n) {
  if (n > 64) {
    memcpy(dst, src, (size_t)n * sizeof *dst);
    return;
  }
  for (int i = 0; i < n; i++) dst[i] = src[i];
}

#if BG_TAPE_THREADED
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wpedantic" /* labels as values */
#endif
int bg_tape_eval(const bg_tape *t, double time, const double *x, const double *p, const double *u,
                 double *work, double *out) {
  double *restrict w = work;
  copy(w, t->kval, t->nconst);
  const double *srcs[3] = {x, p, u};
  for (int k = 0; k < 3; k++) {
    const load *ld = t->ld[k];
    const double *s = srcs[k];
    int nl = t->nld[k];
    if (t->blk_n[k]) {
      double *b = w + t->blk_base[k];
      if (s)
        copy(b, s, t->blk_n[k]);
      else
        for (int i = 0; i < t->blk_n[k]; i++) b[i] = 0.0;
    } else if (s)
      for (int i = 0; i < nl; i++) w[ld[i].slot] = s[ld[i].index];
    else
      for (int i = 0; i < nl; i++) w[ld[i].slot] = 0.0;
  }
  if (t->tslot >= 0) w[t->tslot] = time;
  const instr *ip = t->code;
#define TA w[ip->a]
#define TB w[ip->b]
#define TC w[ip->c]
#if BG_TAPE_THREADED
  /* one indirect jump per handler, so the branch predictor sees each op's successor */
  static const void *const handler[] = {
#define X(name, dop, syn, expr) &&L_##name,
    TAPE_OPS(X)
#undef X
    &&L_HALT,
  };
  goto *handler[ip->op];
#define X(name, dop, syn, expr) \
  L_##name:                     \
  w[ip->d] = (expr);            \
  ip++;                         \
  goto *handler[ip->op];
  TAPE_OPS(X)
#undef X
L_HALT:
#else
  for (;; ip++) {
    switch (ip->op) {
#define X(name, dop, syn, expr) \
  case T_##name: w[ip->d] = (expr); continue;
      TAPE_OPS(X)
#undef X
    default: break;
    }
    break; /* T_HALT */
  }
#endif
#undef TA
#undef TB
#undef TC
  copy(out, w + t->rbase, t->nroots);
  for (int i = 0; i < t->nfix; i++) out[t->fix[i].index] = w[t->fix[i].slot];
  return 0;
}
#if BG_TAPE_THREADED
#pragma GCC diagnostic pop
#endif

/* ---- explaining ------------------------------------------------------------------------ */

/* What a slot holds while the listing is read: a constant, a leaf, or a register. */
typedef struct {
  int kind;   /* -1 register, 0..2 leaf kind, 3 time, 4 constant */
  int index;  /* leaf index or constant number */
} slot_label;

static const bg_op kind_op[4] = {BG_OP_STATE, BG_OP_PARAM, BG_OP_INPUT, BG_OP_TIME};

static void leaf_text(bg_op op, int index, bg_leaf_namer namer, void *ud, char *buf, size_t n) {
  const char *nm = namer ? namer(ud, op, index) : NULL;
  if (nm)
    snprintf(buf, n, "%s", nm);
  else if (op == BG_OP_TIME)
    snprintf(buf, n, "t");
  else
    snprintf(buf, n, "%s[%d]", op == BG_OP_STATE ? "x" : op == BG_OP_PARAM ? "p" : "u", index);
}

static void operand_text(const bg_tape *t, const slot_label *lab, int s, bg_leaf_namer namer,
                         void *ud, char *buf, size_t n) {
  if (lab && lab[s].kind == 4)
    snprintf(buf, n, "%.17g", t->kval[lab[s].index]);
  else if (lab && lab[s].kind >= 0)
    leaf_text(kind_op[lab[s].kind], lab[s].index, namer, ud, buf, n);
  else
    snprintf(buf, n, "r%d", s);
}

void bg_tape_explain(const bg_tape *t, FILE *out, bg_leaf_namer namer, void *ud) {
  if (!t || !out) return;
  fprintf(out, "; tape: %d instructions, %d work slots, %d constants, %d roots\n", t->ninstr,
          t->nwork, t->nconst, t->nroots);
  slot_label *lab = bg_malloc((size_t)(t->nwork ? t->nwork : 1) * sizeof *lab);
  char buf[128];
  if (lab)
    for (int s = 0; s < t->nwork; s++) lab[s].kind = -1;
  for (int i = 0; i < t->nconst; i++) {
    fprintf(out, "%-8s r%-5d = %.17g\n", "CONST", i, t->kval[i]);
    if (lab) {
      lab[i].kind = 4;
      lab[i].index = i;
    }
  }
  for (int k = 0; k < 3; k++)
    for (int i = 0; i < t->nld[k]; i++) {
      const load *l = &t->ld[k][i];
      leaf_text(kind_op[k], l->index, namer, ud, buf, sizeof buf);
      fprintf(out, "%-8s r%-5d = %s[%d]  ; %s\n", "LOAD", l->slot, k == 0 ? "x" : k == 1 ? "p" : "u", l->index,
              buf);
      if (lab) {
        lab[l->slot].kind = k;
        lab[l->slot].index = l->index;
      }
    }
  if (t->tslot >= 0) {
    fprintf(out, "%-8s r%-5d = t\n", "LOAD", t->tslot);
    if (lab) lab[t->tslot].kind = 3;
  }
  for (int i = 0; i < t->ninstr; i++) {
    const instr *in = &t->code[i];
    int32_t reg[3] = {in->a, in->b, in->c};
    fprintf(out, "%-8s ", tape_name[in->op]);
    for (const char *s = tape_syn[in->op]; *s; s++) {
      if (*s == 'D') {
        fprintf(out, "r%-5d", in->d);
      } else if (*s >= 'A' && *s <= 'C') {
        operand_text(t, lab, reg[*s - 'A'], namer, ud, buf, sizeof buf);
        fputs(buf, out);
      } else {
        fputc(*s, out);
      }
    }
    fputc('\n', out);
    if (lab) lab[in->d].kind = -1;
  }
  for (int k = 0; k < t->nroots; k++) {
    operand_text(t, lab, t->rootslot[k], namer, ud, buf, sizeof buf);
    fprintf(out, "%-8s out[%d] = %s\n", "OUT", k, buf);
  }
  bg_free(lab);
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
  int n = mark_reachable(d, roots, nroots, &fl, &uses);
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
    if (!(fl[id] & F_REACH)) continue;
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
    if ((fl[id] & F_ROOT) || uses[id] > 1 || h + 1 >= INLINE_DEPTH) local[id] = -2;
  }
  /* SIGN forces its operand after the operand's own decision: renumber in id order */
  for (int id = 0; id < n; id++)
    if (local[id] == -2) local[id] = nlocal++;
  if (rc != 0) goto done;

  fprintf(out, "int %s(double t, const double *x, const double *p, const double *u, double *out)\n{\n",
          func);
  fprintf(out, "  (void)t; (void)x; (void)p; (void)u;\n");
  char name[128];
  for (int id = 0; id < n; id++) {
    if (!(fl[id] & F_REACH)) continue;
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
    if (bg_dag_print_cut(d, id, out, BG_STYLE_C, NULL, NULL, emit_cut, &ctx) < 0) rc = -1;
    fputs(";\n", out);
  }
  for (int k = 0; k < nroots && rc == 0; k++) {
    fprintf(out, "  out[%d] = ", k);
    const bg_node *nd = bg_dag_node(d, roots[k]);
    if (bg_op_arity(nd->op) == 0) {
      if (bg_dag_print_cut(d, roots[k], out, BG_STYLE_C, NULL, NULL, emit_cut, &ctx) < 0) rc = -1;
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
