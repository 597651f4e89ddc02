/*
** bg_tape.c -- the DAG's back ends: the tape (compiled once, evaluated many times without
** allocation) and straight-line C (see bg_expr.h).
**
** A tape is a list of batches.  A batch is one opcode applied to n independent entries, each
** entry naming its destination and up to four operands by index; the batch also fixes, for
** each operand, the array the index points into: the work array, out[], x[], p[], u[], the
** tape's constants, or t.  Leaves are therefore read in place (no gather, no copy) and roots
** are written straight into out[].  Evaluation is one switch per batch and a tight loop over
** its entries, two at a time, so the dispatch cost is paid per batch, not per instruction.
**
** Compiling: the reachable non-leaf nodes become entries; a product used once by a sum or
** difference is fused into it (MULADD, and MUL2ADD when both sides are such products), x^2
** becomes SQR.  Entries are scheduled by level (1 + the highest level of their operands; leaves
** are level 0), so entries of one level never depend on each other; within a level they are
** grouped by opcode and operand arrays, which makes batches long (a 17-mass chain is four
** batches).  Work slots are reused as soon as their last reader has run (linear scan over the
** schedule, LIFO free list).  Roots that are leaves, constants or repeats of an earlier root
** are copied into out[] at the end.
**
** The opcodes are one table (TAPE_OPS): name, the DAG op it implements (-1 for fused forms),
** a synopsis in which A, B, C, E are the operands and D the destination, and the C expression
** the evaluator runs.  The dispatch switch, the op names and bg_tape_explain's listing all come
** from that table.
*/
#include "bg_expr.h"
#include "bg_mem.h"

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

static inline double t_sign(double a) { return a > 0 ? 1.0 : a < 0 ? -1.0 : a; }

/* name, DAG op, synopsis, evaluation (TA, TB, TC, TE: operand values) */
#define TAPE_OPS(X)                                                              \
  X(ADD, BG_OP_ADD, "D = A + B", TA + TB)                                        \
  X(SUB, BG_OP_SUB, "D = A - B", TA - TB)                                        \
  X(MUL, BG_OP_MUL, "D = A * B", TA * TB)                                        \
  X(DIV, BG_OP_DIV, "D = A / B", TA / TB)                                        \
  X(MULADD, -1, "D = A * B + C", TA * TB + TC)                                   \
  X(MULSUB, -1, "D = A * B - C", TA * TB - TC)                                   \
  X(NMULADD, -1, "D = C - A * B", TC - TA * TB)                                  \
  X(MUL2ADD, -1, "D = A * B + C * E", TA * TB + TC * TE)                         \
  X(MUL2SUB, -1, "D = A * B - C * E", TA * TB - TC * TE)                         \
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
  T__COUNT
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

/* The arrays an operand index can point into.  Destinations are A_WORK or A_OUT. */
enum { A_WORK, A_OUT, A_X, A_P, A_U, A_CONST, A_TIME, A__COUNT };

typedef struct {
  int32_t d, a, b, c, e;   /* indices into the batch's arrays; unused operands 0 */
} entry;

typedef struct {
  uint8_t op;
  uint8_t arr[5];           /* array of d, a, b, c, e */
  int32_t n;                /* entries */
} batch;

typedef struct {
  uint8_t arr;
  int32_t index;            /* out[root] = arr[index] */
  int32_t root;
} fixup;

struct bg_tape {
  int nroots, ninstr, nconst, nwork, nbatch, nfix;
  batch *bat;
  entry *ent;               /* ninstr, in batch order */
  double *kval;             /* constants */
  double *zeros;            /* read in place of a NULL x, p or u */
  fixup *fix;
};

static int leaf_arr(bg_op op) {
  return op == BG_OP_STATE ? A_X : op == BG_OP_PARAM ? A_P : op == BG_OP_INPUT ? A_U : -1;
}

/* 0, 1, 2 for x, p, u leaves; -1 otherwise */
static int load_kind(bg_op op) {
  int a = leaf_arr(op);
  return a < 0 ? -1 : a - A_X;
}

void bg_tape_free(bg_tape *t) {
  if (!t) return;
  bg_free(t->bat);
  bg_free(t->ent);
  bg_free(t->kval);
  bg_free(t->zeros);
  bg_free(t->fix);
  bg_free(t);
}

int bg_tape_nroots(const bg_tape *t) { return t ? t->nroots : 0; }
int bg_tape_ninstr(const bg_tape *t) { return t ? t->ninstr : 0; }
size_t bg_tape_work_size(const bg_tape *t) { return t ? (size_t)t->nwork : 0; }

/* ---- compiling ------------------------------------------------------------------------- */

enum { F_REACH = 1, F_ROOT = 2, F_FUSED = 4 };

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

/* Per node while compiling: where its value lives, and for entries their shape. */
typedef struct {
  int32_t arr, index;       /* operand reference; A_WORK index assigned by the allocator */
  int32_t level;
  int32_t last;             /* schedule position of the last reader (A_WORK values) */
} noderef;

typedef struct {
  int32_t node, op, key, level;
  int32_t opnd[4];          /* operand node ids, -1 unused */
} pending;

/* A product that a sum may absorb: used once, not a root. */
static int fusable(const bg_dag *d, const unsigned char *fl, const int *uses, bg_ex e) {
  return bg_dag_node(d, e)->op == BG_OP_MUL && uses[e] == 1 && !(fl[e] & F_ROOT);
}

bg_tape *bg_tape_compile(const bg_dag *d, const bg_ex *roots, int nroots) {
  if (!d || nroots < 0 || (nroots > 0 && !roots) || bg_dag_failed(d)) return NULL;
  bg_tape *t = bg_calloc(1, sizeof *t);
  unsigned char *fl = NULL;
  int *uses = NULL;
  noderef *ref = NULL;
  pending *pd = NULL;
  int32_t *cnt = NULL, *freel = NULL, *order = NULL;
  if (!t) return NULL;
  t->nroots = nroots;
  int n = mark_reachable(d, roots, nroots, &fl, &uses);
  if (n < 0) goto fail;
  int dag2tape[BG_OP__COUNT];
  for (int op = 0; op < BG_OP__COUNT; op++) dag2tape[op] = -1;
  for (int op = 0; op < T__COUNT; op++)
    if (tape_dag_op[op] >= 0) dag2tape[tape_dag_op[op]] = op;

  /* fuse single-use products into the sums and differences that read them; count */
  int nconst = 0, ninstr = 0, maxidx = -1;
  for (int id = 0; id < n; id++) {
    if (!(fl[id] & F_REACH)) continue;
    const bg_node *nd = bg_dag_node(d, id);
    if (nd->op == BG_OP_UNKNOWN) goto fail;
    if (nd->op == BG_OP_CONST) nconst++;
    if (leaf_arr(nd->op) >= 0 && nd->index > maxidx) maxidx = nd->index;
    if (bg_op_arity(nd->op) == 0) continue;
    if (nd->op == BG_OP_ADD || nd->op == BG_OP_SUB) {
      if (fusable(d, fl, uses, nd->a)) fl[nd->a] |= F_FUSED;
      if (fusable(d, fl, uses, nd->b)) fl[nd->b] |= F_FUSED;
    }
  }
  for (int id = 0; id < n; id++)
    if ((fl[id] & F_REACH) && !(fl[id] & F_FUSED) && bg_op_arity(bg_dag_node(d, id)->op) > 0) ninstr++;
  t->ninstr = ninstr;
  t->ent = bg_malloc((size_t)(ninstr ? ninstr : 1) * sizeof *t->ent);
  t->bat = bg_malloc((size_t)(ninstr ? ninstr : 1) * sizeof *t->bat);
  t->kval = bg_malloc((size_t)(nconst ? nconst : 1) * sizeof *t->kval);
  t->zeros = bg_calloc((size_t)(maxidx + 1 > 0 ? maxidx + 1 : 1), sizeof *t->zeros);
  t->fix = bg_malloc((size_t)(nroots ? nroots : 1) * sizeof *t->fix);
  ref = bg_malloc((size_t)(n ? n : 1) * sizeof *ref);
  pd = bg_malloc((size_t)(ninstr ? ninstr : 1) * sizeof *pd);
  order = bg_malloc((size_t)(ninstr ? ninstr : 1) * sizeof *order);
  freel = bg_malloc((size_t)(ninstr ? ninstr : 1) * sizeof *freel);
  if (!t->ent || !t->bat || !t->kval || !t->zeros || !t->fix || !ref || !pd || !order || !freel)
    goto fail;

  /* where each value lives: roots computed by an entry go to out[first position] */
  for (int id = 0; id < n; id++) {
    ref[id].arr = A_WORK;
    ref[id].index = -1;
    ref[id].level = 0;
    ref[id].last = -1;
  }
  for (int k = nroots - 1; k >= 0; k--)
    if (bg_op_arity(bg_dag_node(d, roots[k])->op) > 0) {
      ref[roots[k]].arr = A_OUT;
      ref[roots[k]].index = k;
    }

  /* entries in id order (a topological order) with their levels and group keys */
  int ip = 0, nlevel = 1, nkey = 0, keys[64];
  for (int id = 0; id < n; id++) {
    if (!(fl[id] & F_REACH)) continue;
    const bg_node *nd = bg_dag_node(d, id);
    int la = leaf_arr(nd->op);
    if (nd->op == BG_OP_CONST) {
      ref[id].arr = A_CONST;
      ref[id].index = t->nconst;
      t->kval[t->nconst++] = nd->value;
      continue;
    }
    if (la >= 0 || nd->op == BG_OP_TIME) {
      ref[id].arr = la >= 0 ? la : A_TIME;
      ref[id].index = la >= 0 ? nd->index : 0;
      continue;
    }
    pending p = {id, dag2tape[nd->op], 0, 0, {nd->a, nd->b, nd->c, -1}};
    if (bg_op_arity(nd->op) < 3) p.opnd[2] = -1;
    if (bg_op_arity(nd->op) < 2) p.opnd[1] = -1;
    double e2;
    if (nd->op == BG_OP_POW && bg_dag_is_const(d, nd->b, &e2) && e2 == 2.0) {
      p.op = T_SQR;
      p.opnd[1] = -1;
    }
    if (nd->op == BG_OP_ADD || nd->op == BG_OP_SUB) {
      int fa = (fl[nd->a] & F_FUSED) != 0, fb = (fl[nd->b] & F_FUSED) != 0;
      const bg_node *ma = bg_dag_node(d, nd->a), *mb = bg_dag_node(d, nd->b);
      if (fa && fb) {
        p.op = nd->op == BG_OP_ADD ? T_MUL2ADD : T_MUL2SUB;
        p.opnd[0] = ma->a;
        p.opnd[1] = ma->b;
        p.opnd[2] = mb->a;
        p.opnd[3] = mb->b;
      } else if (fa) {
        p.op = nd->op == BG_OP_ADD ? T_MULADD : T_MULSUB;
        p.opnd[0] = ma->a;
        p.opnd[1] = ma->b;
        p.opnd[2] = nd->b;
      } else if (fb) {
        p.op = nd->op == BG_OP_ADD ? T_MULADD : T_NMULADD;
        p.opnd[0] = mb->a;
        p.opnd[1] = mb->b;
        p.opnd[2] = nd->a;
      }
    }
    if (fl[id] & F_FUSED) { /* inlined into its reader: only its level matters */
      ref[id].level = ref[nd->a].level > ref[nd->b].level ? ref[nd->a].level : ref[nd->b].level;
      continue;
    }
    int lv = 0, key = p.op * 2 + (ref[id].arr == A_OUT);
    for (int j = 0; j < 4; j++) {
      int o = p.opnd[j];
      key = key * A__COUNT + (o >= 0 ? ref[o].arr : 0);
      if (o >= 0 && ref[o].level > lv) lv = ref[o].level;
    }
    ref[id].level = p.level = lv + 1;
    if (lv + 2 > nlevel) nlevel = lv + 2;
    int kid = 0;
    while (kid < nkey && keys[kid] != key) kid++;
    if (kid == nkey) {
      if (nkey < 64) keys[nkey++] = key;
      else kid = 63; /* rare: lump the overflow into one group (batches split below) */
    }
    p.key = kid;
    pd[ip++] = p;
  }

  /* schedule: stable counting sort by group, then by level -> order = (level, group, id) */
  int nb = nlevel > nkey ? nlevel : nkey;
  int32_t *by_key = freel; /* free list unused until the allocator runs */
  cnt = bg_calloc((size_t)nb + 1, sizeof *cnt);
  if (!cnt) goto fail;
  for (int i = 0; i < ninstr; i++) cnt[pd[i].key + 1]++;
  for (int b = 0; b < nb; b++) cnt[b + 1] += cnt[b];
  for (int i = 0; i < ninstr; i++) by_key[cnt[pd[i].key]++] = i;
  memset(cnt, 0, ((size_t)nb + 1) * sizeof *cnt);
  for (int i = 0; i < ninstr; i++) cnt[pd[i].level + 1]++;
  for (int b = 0; b < nb; b++) cnt[b + 1] += cnt[b];
  for (int i = 0; i < ninstr; i++) order[cnt[pd[by_key[i]].level]++] = by_key[i];

  /* register allocation: operands dying here free their slots before the result takes one */
  for (int i = 0; i < ninstr; i++)
    for (int j = 0; j < 4; j++)
      if (pd[order[i]].opnd[j] >= 0) ref[pd[order[i]].opnd[j]].last = i;
  int nfree = 0, nw = 0;
  for (int i = 0; i < ninstr; i++) {
    pending *p = &pd[order[i]];
    int32_t ix[5] = {0, 0, 0, 0, 0};
    uint8_t ar[5] = {0, 0, 0, 0, 0};
    for (int j = 0; j < 4; j++) {
      int o = p->opnd[j];
      if (o < 0) continue;
      ar[j + 1] = (uint8_t)ref[o].arr;
      ix[j + 1] = ref[o].index;
      if (ref[o].arr == A_WORK && ref[o].last == i) {
        freel[nfree++] = ref[o].index;
        ref[o].last = -1; /* freed once even if read twice */
      }
    }
    noderef *r = &ref[p->node];
    if (r->arr == A_WORK) r->index = nfree > 0 ? freel[--nfree] : nw++;
    ar[0] = (uint8_t)r->arr;
    ix[0] = r->index;
    entry en = {ix[0], ix[1], ix[2], ix[3], ix[4]};
    t->ent[i] = en;
    batch *b = t->nbatch ? &t->bat[t->nbatch - 1] : NULL;
    if (!b || b->op != p->op || memcmp(b->arr, ar, sizeof ar) != 0) {
      b = &t->bat[t->nbatch++];
      b->op = (uint8_t)p->op;
      memcpy(b->arr, ar, sizeof ar);
      b->n = 0;
    }
    b->n++;
  }
  t->nwork = nw;
  for (int k = 0; k < nroots; k++) {
    const noderef *r = &ref[roots[k]];
    if (r->arr == A_OUT && r->index == k) continue;
    t->fix[t->nfix].arr = (uint8_t)r->arr;
    t->fix[t->nfix].index = r->index;
    t->fix[t->nfix].root = k;
    t->nfix++;
  }
  bg_free(fl);
  bg_free(uses);
  bg_free(ref);
  bg_free(pd);
  bg_free(order);
  bg_free(cnt);
  bg_free(freel);
  return t;
fail:
  bg_free(fl);
  bg_free(uses);
  bg_free(ref);
  bg_free(pd);
  bg_free(order);
  bg_free(cnt);
  bg_free(freel);
  bg_tape_free(t);
  return NULL;
}

/* ---- evaluating ------------------------------------------------------------------------ */

int bg_tape_eval(const bg_tape *t, double time, const double *x, const double *p, const double *u,
                 double *work, double *out) {
  const double *src[A__COUNT] = {work, out, x ? x : t->zeros, p ? p : t->zeros, u ? u : t->zeros,
                                 t->kval, &time};
  double *dst[2] = {work, out};
  const entry *e = t->ent;
  for (const batch *b = t->bat, *end = t->bat + t->nbatch; b < end; b++) {
    double *D = dst[b->arr[0]];
    const double *A = src[b->arr[1]], *B = src[b->arr[2]], *C = src[b->arr[3]], *E = src[b->arr[4]];
    int n = b->n;
    /* two entries a step (in order: a batch may run on into the next level, whose entries
    ** read what the earlier ones wrote) */
#define TA A[q->a]
#define TB B[q->b]
#define TC C[q->c]
#define TE E[q->e]
    switch (b->op) {
#define X(name, dop, syn, expr)                     \
  case T_##name: {                                  \
    const entry *q = e, *last = e + (n & ~1);       \
    for (; q < last; q++) {                         \
      D[q->d] = (expr);                             \
      q++;                                          \
      D[q->d] = (expr);                             \
    }                                               \
    if (n & 1) D[q->d] = (expr);                    \
    break;                                          \
  }
      TAPE_OPS(X)
#undef X
    default: break;
    }
#undef TA
#undef TB
#undef TC
#undef TE
    e += n;
  }
  for (int i = 0; i < t->nfix; i++) out[t->fix[i].root] = src[t->fix[i].arr][t->fix[i].index];
  return 0;
}

/* ---- explaining ------------------------------------------------------------------------ */

/* The listing numbers every operand as a register: work slots r0.., then out[k] as
** r(nwork + k), then each leaf the tape reads as a further register bound by a LOAD line.  The
** leaves are read in place at run time; LOAD only names them. */
typedef struct {
  const bg_tape *t;
  bg_leaf_namer namer;
  void *ud;
  int32_t *leafreg[3];   /* per leaf array and index: register number + 1, 0 unseen */
  int nleafreg, tbound;
} explain_ctx;

static const bg_op arr_op[A__COUNT] = {BG_OP_UNKNOWN, BG_OP_UNKNOWN, BG_OP_STATE, BG_OP_PARAM,
                                        BG_OP_INPUT, BG_OP_CONST, BG_OP_TIME};

static void leaf_text(bg_op op, int index, bg_leaf_namer namer, void *ud, char *buf, size_t n) {
  const char *nm = namer ? namer(ud, op, index) : NULL;
  if (nm)
    snprintf(buf, n, "%s", nm);
  else if (op == BG_OP_TIME)
    snprintf(buf, n, "t");
  else
    snprintf(buf, n, "%s[%d]", op == BG_OP_STATE ? "x" : op == BG_OP_PARAM ? "p" : "u", index);
}

static void operand_text(const explain_ctx *c, int arr, int index, char *buf, size_t n) {
  if (arr == A_WORK)
    snprintf(buf, n, "r%d", index);
  else if (arr == A_OUT)
    snprintf(buf, n, "r%d", c->t->nwork + index);
  else if (arr == A_CONST)
    snprintf(buf, n, "%.17g", c->t->kval[index]);
  else
    leaf_text(arr_op[arr], index, c->namer, c->ud, buf, n);
}

/* Print the LOAD line binding a leaf the first time it is read. */
static void bind_leaf(explain_ctx *c, FILE *out, int arr, int index) {
  if (arr < A_X || arr > A_TIME || arr == A_CONST) return;
  char buf[128];
  int k = arr == A_TIME ? -1 : arr - A_X;
  if (k < 0) {
    if (c->tbound++) return;
  } else if (c->leafreg[k]) {
    if (c->leafreg[k][index]) return;
    c->leafreg[k][index] = 1;
  }
  int reg = c->t->nwork + c->t->nroots + c->nleafreg++;
  leaf_text(arr_op[arr], index, c->namer, c->ud, buf, sizeof buf);
  if (arr == A_TIME)
    fprintf(out, "%-8s r%-5d = t\n", "LOAD", reg);
  else
    fprintf(out, "%-8s r%-5d = %s[%d]  ; %s\n", "LOAD", reg, k == 0 ? "x" : k == 1 ? "p" : "u", index, buf);
}

void bg_tape_explain(const bg_tape *t, FILE *out, bg_leaf_namer namer, void *ud) {
  if (!t || !out) return;
  fprintf(out, "; tape: %d instructions in %d batches, %d work slots, %d constants, %d roots\n",
          t->ninstr, t->nbatch, t->nwork, t->nconst, t->nroots);
  fprintf(out, "; registers: %d work, then out[0..%d) from r%d, then the leaves (read in place)\n",
          t->nwork, t->nroots, t->nwork);
  explain_ctx c = {t, namer, ud, {NULL, NULL, NULL}, 0, 0};
  size_t nz = 0;
  const entry *e = t->ent;
  for (int b = 0; b < t->nbatch; b++) /* bound the leaf index tables */
    for (int i = 0; i < t->bat[b].n; i++, e++) {
      int32_t ix[5] = {e->d, e->a, e->b, e->c, e->e};
      for (int j = 1; j < 5; j++)
        if (t->bat[b].arr[j] >= A_X && t->bat[b].arr[j] <= A_U && (size_t)ix[j] + 1 > nz) nz = (size_t)ix[j] + 1;
    }
  for (int i = 0; i < t->nfix; i++)
    if (t->fix[i].arr >= A_X && t->fix[i].arr <= A_U && (size_t)t->fix[i].index + 1 > nz) nz = (size_t)t->fix[i].index + 1;
  for (int k = 0; k < 3; k++) c.leafreg[k] = bg_calloc(nz ? nz : 1, sizeof *c.leafreg[k]);
  char buf[128];
  e = t->ent;
  for (int b = 0; b < t->nbatch; b++) {
    const batch *bt = &t->bat[b];
    for (int i = 0; i < bt->n; i++, e++) {
      int32_t ix[5] = {e->d, e->a, e->b, e->c, e->e};
      for (int j = 1; j < 5; j++)
        if (strchr(tape_syn[bt->op], "DABCE"[j])) bind_leaf(&c, out, bt->arr[j], ix[j]);
      fprintf(out, "%-8s ", tape_name[bt->op]);
      for (const char *s = tape_syn[bt->op]; *s; s++) {
        const char *at = strchr("DABCE", *s);
        if (at) {
          int j = (int)(at - "DABCE");
          operand_text(&c, bt->arr[j], ix[j], buf, sizeof buf);
          fprintf(out, j == 0 ? "%-6s" : "%s", buf);
        } else {
          fputc(*s, out);
        }
      }
      fputc('\n', out);
    }
  }
  for (int i = 0; i < t->nfix; i++) bind_leaf(&c, out, t->fix[i].arr, t->fix[i].index);
  for (int k = 0; k < t->nroots; k++) {
    int arr = A_OUT, index = k;
    for (int i = 0; i < t->nfix; i++)
      if (t->fix[i].root == k) {
        arr = t->fix[i].arr;
        index = t->fix[i].index;
      }
    operand_text(&c, arr, index, buf, sizeof buf);
    fprintf(out, "%-8s out[%d] = %s\n", "OUT", k, buf);
  }
  for (int k = 0; k < 3; k++) bg_free(c.leafreg[k]);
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
