/*
** bg_time.c -- where a function of time stops being smooth (see bg_time.h).
**
** An abstract evaluation over the reachable subgraph, in post-order with an explicit stack:
** each node becomes a number (CONST), an affine function c0 + c1 t with c1 != 0 (AFFINE), some
** other function of t alone (TIME) or something that also depends on the states or on an
** input the DAG cannot see (OTHER).  Besides the kind, a node carries the shortest time scale
** of the affine arguments below it (1/|c1|), which is what a smooth op that is not a polynomial
** (sin, exp, a division by a function of t) makes of them.  Nothing is added to the DAG: the
** walk reads it through bg_dag_node and bg_dag_leaves, and keeps its own memo (calloc'd, so a
** walk touches the pages of the nodes it visits only).
*/
#include "bg_time.h"

#include "bg_mem.h"

#include <math.h>
#include <string.h>

#define FRAME(node, k) ((node) << 2 | (k))

enum { TV_CONST, TV_AFFINE, TV_TIME, TV_OTHER };

typedef struct {
  int kind;
  double c0, c1;   /* CONST: c0; AFFINE: c0 + c1 t */
  double scale;    /* shortest time scale below the node, HUGE_VAL if none */
} tval;

typedef struct {
  const bg_time_view *v;
  double *br;
  int nbr, cap;
  double scale;    /* the answer's time scale */
  int oom;
} tscan;

static tval tv_const(double c) { return (tval){TV_CONST, c, 0, HUGE_VAL}; }

static tval tv_affine(double c0, double c1) {
  if (c1 == 0 || !isfinite(c1)) return isfinite(c1) ? tv_const(c0) : (tval){TV_OTHER, 0, 0, HUGE_VAL};
  return (tval){TV_AFFINE, c0, c1, 1 / fabs(c1)};
}

static int time_dependent(const tval *a) { return a->kind == TV_AFFINE || a->kind == TV_TIME || a->kind == TV_OTHER; }

/* A smooth, non-polynomial op of a, b: its time scale is the answer's too. */
static void ts_shape(tscan *s, const tval *a, const tval *b) {
  if (time_dependent(a)) s->scale = fmin(s->scale, a->scale);
  if (b && time_dependent(b)) s->scale = fmin(s->scale, b->scale);
}

/* Where the switching argument g changes sign: a breakpoint when g is affine; a time scale to
** bound the step by when g is some other function of t alone. */
static void ts_switch(tscan *s, tval g) {
  if (g.kind == TV_TIME) s->scale = fmin(s->scale, g.scale);
  if (g.kind != TV_AFFINE) return;
  double tb = -g.c0 / g.c1;
  if (!(tb > s->v->t0 && tb < s->v->t1)) return;
  if (s->nbr == s->cap) {
    int ncap = s->cap ? 2 * s->cap : 16;
    double *nb = bg_realloc(s->br, (size_t)ncap * sizeof *nb);
    if (!nb) {
      s->oom = 1;
      return;
    }
    s->br = nb;
    s->cap = ncap;
  }
  s->br[s->nbr++] = tb;
}

static tval tv_diff(const tval *a, const tval *b) {
  if (a->kind <= TV_AFFINE && b->kind <= TV_AFFINE) return tv_affine(a->c0 - b->c0, a->c1 - b->c1);
  return (tval){a->kind > b->kind ? a->kind : b->kind, 0, 0, fmin(a->scale, b->scale)};
}

/* The kind of a result that is some function of a and b (not affine). */
static tval tv_mixed(const tval *a, const tval *b, double scale) {
  int k = a->kind == TV_OTHER || (b && b->kind == TV_OTHER) ? TV_OTHER : TV_TIME;
  return (tval){k, 0, 0, scale};
}

static tval tv_node(tscan *s, const bg_node *n, const tval *A, const tval *B, const tval *C) {
  bg_op op = n->op;
  int ar = bg_op_arity(op);
  if (op == BG_OP_IF && A->kind == TV_CONST) return A->c0 != 0 ? *B : *C;
  if (A->kind == TV_CONST && (ar < 2 || B->kind == TV_CONST) && (ar < 3 || C->kind == TV_CONST))
    return tv_const(bg_dag_apply(op, A->c0, ar > 1 ? B->c0 : 0, ar > 2 ? C->c0 : 0));
  double sab = ar > 1 ? fmin(A->scale, B->scale) : A->scale;
  switch (op) {
  case BG_OP_ADD:
  case BG_OP_SUB: {
    double k = op == BG_OP_ADD ? 1 : -1;
    if (A->kind <= TV_AFFINE && B->kind <= TV_AFFINE) return tv_affine(A->c0 + k * B->c0, A->c1 + k * B->c1);
    return tv_mixed(A, B, sab);
  }
  case BG_OP_NEG:
    return A->kind == TV_AFFINE ? tv_affine(-A->c0, -A->c1) : *A;
  case BG_OP_MUL:
    if (A->kind == TV_CONST && B->kind == TV_AFFINE) return tv_affine(A->c0 * B->c0, A->c0 * B->c1);
    if (B->kind == TV_CONST && A->kind == TV_AFFINE) return tv_affine(B->c0 * A->c0, B->c0 * A->c1);
    if ((A->kind == TV_CONST && A->c0 == 0) || (B->kind == TV_CONST && B->c0 == 0)) return tv_const(0);
    return tv_mixed(A, B, sab);
  case BG_OP_DIV:
    if (B->kind == TV_CONST) {
      if (A->kind == TV_AFFINE && B->c0 != 0) return tv_affine(A->c0 / B->c0, A->c1 / B->c0);
      return tv_mixed(A, NULL, A->scale);
    }
    ts_shape(s, A, B);
    return tv_mixed(A, B, sab);
  case BG_OP_POW:
    if (B->kind == TV_CONST && B->c0 >= 0 && B->c0 == floor(B->c0)) {   /* a polynomial */
      if (B->c0 == 0) return tv_const(1);
      if (B->c0 == 1) return *A;
      return tv_mixed(A, NULL, A->scale);
    }
    if (B->kind == TV_CONST && B->c0 > 0) ts_switch(s, *A);   /* a fractional power: a kink at 0 */
    ts_shape(s, A, B);
    return tv_mixed(A, B, sab);
  case BG_OP_SQRT:
    ts_switch(s, *A);
    ts_shape(s, A, NULL);
    return tv_mixed(A, NULL, sab);
  case BG_OP_STEP:
  case BG_OP_SIGN:
    ts_switch(s, *A);
    return tv_mixed(A, NULL, HUGE_VAL);   /* piecewise constant */
  case BG_OP_ABS:
    ts_switch(s, *A);
    return tv_mixed(A, NULL, sab);
  case BG_OP_MIN:
  case BG_OP_MAX:
    ts_switch(s, tv_diff(A, B));
    return tv_mixed(A, B, sab);
  case BG_OP_LT:
  case BG_OP_LE:
  case BG_OP_GT:
  case BG_OP_GE:
    ts_switch(s, tv_diff(A, B));
    return tv_mixed(A, B, HUGE_VAL);
  case BG_OP_IF: {
    ts_switch(s, *A);
    tval r = tv_mixed(B, C, fmin(B->scale, C->scale));
    if (A->kind == TV_OTHER) r.kind = TV_OTHER;
    return r;
  }
  default:   /* sin, exp, atan2, ...: smooth, not polynomials */
    ts_shape(s, A, ar > 1 ? B : NULL);
    return tv_mixed(A, ar > 1 ? B : NULL, sab);
  }
}

/* The value of a leaf; an input with an expression is resolved by the caller. */
static tval tv_leaf(const tscan *s, const bg_node *n) {
  const bg_time_view *v = s->v;
  switch (n->op) {
  case BG_OP_CONST: return tv_const(n->value);
  case BG_OP_PARAM: return tv_const(v->p ? v->p[n->index] : 0);
  case BG_OP_TIME: return tv_affine(0, 1);
  case BG_OP_INPUT:
    if (n->index < v->nu && v->u_val && !isnan(v->u_val[n->index])) return tv_const(v->u_val[n->index]);
    return (tval){TV_OTHER, 0, 0, HUGE_VAL};
  default: return (tval){TV_OTHER, 0, 0, HUGE_VAL};
  }
}

int bg_time_breaks(const bg_dag *d, const bg_ex *roots, int nroots, const bg_time_view *v, double **br, int *nbr,
                   double *scale, unsigned char *used) {
  tscan s = {v, NULL, 0, 0, HUGE_VAL, 0};
  *br = NULL;
  *nbr = 0;
  *scale = HUGE_VAL;
  int size = bg_dag_size(d);
  if (!d || nroots <= 0 || size == 0) return 0;
  tval *val = NULL;         /* per visited node, found through memo[] */
  int nval = 0, capval = 0, capst = 64;
  int *memo = bg_calloc((size_t)size, sizeof *memo);   /* index into val + 1, 0 unvisited */
  int *stack = bg_malloc((size_t)capst * sizeof *stack);
  if (!memo || !stack) s.oom = 1;
  const unsigned keep = 1u << BG_OP_TIME | 1u << BG_OP_INPUT;
  for (int r = 0; r < nroots && !s.oom; r++) {
    if (!bg_dag_node(d, roots[r]) || memo[roots[r]]) continue;
    int sp = 0;
    stack[sp++] = FRAME(roots[r], 0);
    while (sp > 0 && !s.oom) {
      int f = stack[sp - 1], id = f >> 2, k = f & 3;
      const bg_node *n = bg_dag_node(d, id);
      /* an input that stands for an expression has that expression as its one operand */
      bg_ex via = n->op == BG_OP_INPUT && n->index < v->nu && v->u_ex ? v->u_ex[n->index] : BG_EX_NONE;
      if (!bg_dag_node(d, via)) via = BG_EX_NONE;
      int ar = via != BG_EX_NONE ? 1 : bg_op_arity(n->op);
      /* a subgraph of states and parameters, with no time or input in it, needs no visit */
      unsigned mask = bg_dag_leaves(d, id);
      int other = !(mask & keep) && (mask & (1u << BG_OP_STATE | 1u << BG_OP_UNKNOWN));
      if (k < ar && !other) {
        stack[sp - 1] = f + 1;
        bg_ex ch = via != BG_EX_NONE ? via : k == 0 ? n->a : k == 1 ? n->b : n->c;
        if (memo[ch]) continue;
        if (sp == capst) {
          int *ns = bg_realloc(stack, 2 * (size_t)capst * sizeof *ns);
          if (!ns) {
            s.oom = 1;
            break;
          }
          stack = ns;
          capst *= 2;
        }
        stack[sp++] = FRAME(ch, 0);
        continue;
      }
      tval t;
      if (via != BG_EX_NONE) t = val[memo[via] - 1];
      else if (ar == 0) t = tv_leaf(&s, n);
      else if (other) t = (tval){TV_OTHER, 0, 0, HUGE_VAL};
      else
        t = tv_node(&s, n, &val[memo[n->a] - 1], ar > 1 ? &val[memo[n->b] - 1] : NULL,
                    ar > 2 ? &val[memo[n->c] - 1] : NULL);
      if (n->op == BG_OP_INPUT && used && n->index < v->nu) used[n->index] = 1;
      if (nval == capval) {
        int ncap = capval ? 2 * capval : 64;
        tval *nv = bg_realloc(val, (size_t)ncap * sizeof *nv);
        if (!nv) {
          s.oom = 1;
          break;
        }
        val = nv;
        capval = ncap;
      }
      val[nval++] = t;
      memo[id] = nval;
      sp--;
    }
  }
  bg_free(val);
  bg_free(memo);
  bg_free(stack);
  if (s.oom) {
    bg_free(s.br);
    return -1;
  }
  *br = s.br;
  *nbr = s.nbr;
  *scale = s.scale;
  return 0;
}
