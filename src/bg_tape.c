/*
** bg_tape.c -- the DAG's back ends: the tape (compiled once, evaluated many times without
** allocation, but for its one translation to native code) and straight-line C (see bg_expr.h).
**
** A tape is a list of batches over one register file: parameters, states, inputs, time,
** constants, the roots, then work registers.  A batch is one opcode applied to n independent
** entries, each naming its destination and up to four operands by register number.  It has two
** evaluators.  The portable one copies the leaves into the register file, runs one switch per
** batch and a tight loop over its entries (two at a time), and copies the roots out.  On
** x86-64 Linux a tape evaluated often is also translated into machine code ("native code"), which
** reads the leaves in place and writes the roots straight into out[]; the two give the same bits.
**
** Compiling: the reachable non-leaf nodes become entries; a product used once by a sum or
** difference is fused into it (MULADD, and MUL2ADD when both sides are such products), x^2
** becomes SQR.  Every entry has an earliest level (1 + the highest level of its operands; leaves
** are level 0) and a latest one (one less than its earliest reader's latest).  Levels are then
** filled in order: an op runs at a level when one of its ready entries can wait no longer, and
** every ready entry of that op runs with it, so the entries of one level never depend on each
** other and batches are long (the 37-state vehicle is 214 entries in 49 batches); a batch may run
** on from one level into the next, which is why entries are evaluated in order.  Work registers are
** reused as soon as their last reader has run (linear scan, LIFO free list).  Roots that are
** leaves, constants or repeats of an earlier root are copied into out[] at the end.
**
** The opcodes are one table (TAPE_OPS): name, the DAG op it implements (-1 for fused forms),
** a synopsis in which A, B, C, E are the operands and D the destination, and the C expression
** the evaluators run.  The dispatch switch, the native code's helper functions, the op names
** and bg_tape_explain's listing all come from that table.
*/
#define _DEFAULT_SOURCE   /* MAP_ANONYMOUS */
#include "bg_expr.h"
#include "bg_mem.h"

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#if defined(__x86_64__) && defined(__linux__) && !defined(BG_NO_NATIVE)
#include <sys/mman.h>
#include <unistd.h>
#endif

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
  X(MIN, BG_OP_MIN, "D = fmin(A, B)", bg_fmin(TA, TB))                            \
  X(MAX, BG_OP_MAX, "D = fmax(A, B)", bg_fmax(TA, TB))                            \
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

enum { FIX_P, FIX_X, FIX_U, FIX_T, FIX_K, FIX_OUT };

/* Register file, in this order: parameters, states, inputs, time, constants, roots, work. */
typedef struct {
  uint32_t d, a, b, c, e;   /* register numbers; unused operands 0 */
} entry;

typedef struct {
  uint8_t op;
  int32_t n;                /* entries */
} batch;

struct bg_tape {
  int nroots, ninstr, nconst, nbatch, nfix;
  int np, nx, nu;           /* leaf regions: one register per index up to the highest read */
  int r_x, r_u, r_t, r_k, r_o, r_w, nreg;   /* region starts (parameters start at 0), size */
  batch *bat;
  entry *ent;               /* ninstr, in batch order */
  double *kval;             /* constants */
  int32_t *fixroot, *fixreg;  /* out[fixroot[i]] = R[fixreg[i]]: roots no entry writes */
  uint8_t *fixsrc;          /* the same register as an array (FIX_P ...) and an index in it */
  int32_t *fixidx;
  double *zeros;            /* read in place of a NULL x, p or u by native code */
  void *code;               /* native code, or NULL: see below */
  long evals;               /* interpreted evaluations, counted until the translation */
  int tried;                /* translation attempted */
  int reads_time;
  size_t code_size, code_len; /* mapping, bytes of code */
};

static int load_kind(bg_op op) {
  return op == BG_OP_STATE ? 0 : op == BG_OP_PARAM ? 1 : op == BG_OP_INPUT ? 2 : -1;
}

static void native_free(bg_tape *t);
static void native_compile(bg_tape *t);

/* BG_TAPE_NATIVE: 0 never translate, 1 translate every tape when it is compiled, unset or
** anything else: translate a tape at its NATIVE_AFTER-th evaluation (compiling stays cheap, and
** tapes evaluated only a few times never pay for the translation). */
#define NATIVE_AFTER 200
static int native_mode(void) {
  const char *env = getenv("BG_TAPE_NATIVE");
  return env && strcmp(env, "0") == 0 ? 0 : env && strcmp(env, "1") == 0 ? 1 : 2;
}

void bg_tape_free(bg_tape *t) {
  if (!t) return;
  bg_free(t->bat);
  bg_free(t->ent);
  bg_free(t->kval);
  bg_free(t->fixroot);
  bg_free(t->fixreg);
  bg_free(t->fixsrc);
  bg_free(t->fixidx);
  bg_free(t->zeros);
  native_free(t);
  bg_free(t);
}

int bg_tape_nroots(const bg_tape *t) { return t ? t->nroots : 0; }
int bg_tape_ninstr(const bg_tape *t) { return t ? t->ninstr : 0; }
size_t bg_tape_work_size(const bg_tape *t) { return t ? (size_t)t->nreg : 0; }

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

/* An entry while compiling. */
typedef struct {
  int32_t node, op;
  int32_t opnd[4];          /* operand node ids, -1 unused */
  int32_t asap, alap;       /* earliest and latest level */
  int32_t wait;             /* operands not yet scheduled */
  int32_t next;             /* ready list link */
} pending;

/* A product that a sum may absorb: used once, not a root. */
static int fusable(const bg_dag *d, const unsigned char *fl, const int *uses, bg_ex e) {
  return bg_dag_node(d, e)->op == BG_OP_MUL && uses[e] == 1 && !(fl[e] & F_ROOT);
}

/* The entry for node id: its tape op and operand nodes, with fused products inlined. */
static pending make_entry(const bg_dag *d, const unsigned char *fl, const int *dag2tape, int id) {
  const bg_node *nd = bg_dag_node(d, id);
  pending p;
  memset(&p, 0, sizeof p);
  p.node = id;
  p.op = dag2tape[nd->op];
  p.opnd[0] = nd->a;
  p.opnd[1] = bg_op_arity(nd->op) >= 2 ? nd->b : -1;
  p.opnd[2] = bg_op_arity(nd->op) >= 3 ? nd->c : -1;
  p.opnd[3] = -1;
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
  return p;
}

bg_tape *bg_tape_compile(const bg_dag *d, const bg_ex *roots, int nroots) {
  if (!d || nroots < 0 || (nroots > 0 && !roots) || bg_dag_failed(d)) return NULL;
  bg_tape *t = bg_calloc(1, sizeof *t);
  unsigned char *fl = NULL;
  int *uses = NULL;
  int32_t *reg = NULL, *pix = NULL, *last = NULL, *freel = NULL, *order = NULL, *rd = NULL,
          *rdstart = NULL;
  pending *pd = NULL;
  if (!t) return NULL;
  t->nroots = nroots;
  int n = mark_reachable(d, roots, nroots, &fl, &uses);
  if (n < 0) goto fail;
  int dag2tape[BG_OP__COUNT];
  for (int op = 0; op < BG_OP__COUNT; op++) dag2tape[op] = -1;
  for (int op = 0; op < T__COUNT; op++)
    if (tape_dag_op[op] >= 0) dag2tape[tape_dag_op[op]] = op;

  /* fuse single-use products into the sums and differences that read them; count; size the
  ** leaf regions */
  int nconst = 0, ninstr = 0, maxi[3] = {-1, -1, -1};
  for (int id = 0; id < n; id++) {
    if (!(fl[id] & F_REACH)) continue;
    const bg_node *nd = bg_dag_node(d, id);
    if (nd->op == BG_OP_UNKNOWN) goto fail;
    if (nd->op == BG_OP_CONST) nconst++;
    int k = load_kind(nd->op);
    if (k >= 0 && nd->index > maxi[k]) maxi[k] = nd->index;
    if (bg_op_arity(nd->op) == 0) continue;
    if (nd->op == BG_OP_ADD || nd->op == BG_OP_SUB) {
      if (fusable(d, fl, uses, nd->a)) fl[nd->a] |= F_FUSED;
      if (fusable(d, fl, uses, nd->b)) fl[nd->b] |= F_FUSED;
    }
  }
  for (int id = 0; id < n; id++)
    if ((fl[id] & F_REACH) && !(fl[id] & F_FUSED) && bg_op_arity(bg_dag_node(d, id)->op) > 0) ninstr++;
  t->ninstr = ninstr;
  t->nx = maxi[0] + 1;
  t->np = maxi[1] + 1;
  t->nu = maxi[2] + 1;
  t->r_x = t->np;
  t->r_u = t->r_x + t->nx;
  t->r_t = t->r_u + t->nu;
  t->r_k = t->r_t + 1;
  t->r_o = t->r_k + nconst;
  t->r_w = t->r_o + nroots;
  size_t ni = (size_t)(ninstr ? ninstr : 1), nn = (size_t)(n ? n : 1);
  t->ent = bg_malloc(ni * sizeof *t->ent);
  t->bat = bg_malloc(ni * sizeof *t->bat);
  t->kval = bg_malloc((size_t)(nconst ? nconst : 1) * sizeof *t->kval);
  t->fixroot = bg_malloc((size_t)(nroots ? nroots : 1) * sizeof *t->fixroot);
  t->fixreg = bg_malloc((size_t)(nroots ? nroots : 1) * sizeof *t->fixreg);
  t->fixsrc = bg_malloc((size_t)(nroots ? nroots : 1) * sizeof *t->fixsrc);
  t->fixidx = bg_malloc((size_t)(nroots ? nroots : 1) * sizeof *t->fixidx);
  reg = bg_malloc(nn * sizeof *reg);
  pix = bg_malloc(nn * sizeof *pix);
  pd = bg_malloc(ni * sizeof *pd);
  order = bg_malloc(ni * sizeof *order);
  freel = bg_malloc(ni * sizeof *freel);
  last = bg_malloc(ni * sizeof *last);
  rdstart = bg_calloc(ni + 1, sizeof *rdstart);
  rd = bg_malloc(4 * ni * sizeof *rd);
  if (!t->ent || !t->bat || !t->kval || !t->fixroot || !t->fixreg || !t->fixsrc || !t->fixidx || !reg || !pix || !pd ||
      !order || !freel || !last || !rdstart || !rd)
    goto fail;

  /* leaves get their region's register; entries are listed in id order (topological) with
  ** their earliest level: 1 + the highest level of their operands (leaves are level 0) */
  int ip = 0, nlevel = 0;
  for (int id = 0; id < n; id++) {
    reg[id] = -1;
    pix[id] = -1;
    if (!(fl[id] & F_REACH)) continue;
    const bg_node *nd = bg_dag_node(d, id);
    int k = load_kind(nd->op);
    if (nd->op == BG_OP_CONST) {
      reg[id] = t->r_k + t->nconst;
      t->kval[t->nconst++] = nd->value;
    } else if (k >= 0) {
      reg[id] = (k == 0 ? t->r_x : k == 1 ? 0 : t->r_u) + nd->index;
    } else if (nd->op == BG_OP_TIME) {
      reg[id] = t->r_t;
    } else if (fl[id] & F_FUSED) {
      /* inlined into its reader, which lists this node's operands as its own */
    } else {
      pending p = make_entry(d, fl, dag2tape, id);
      p.asap = 1;
      for (int j = 0; j < 4; j++) {
        int o = p.opnd[j];
        if (o >= 0 && pix[o] >= 0 && pd[pix[o]].asap + 1 > p.asap) p.asap = pd[pix[o]].asap + 1;
      }
      if (p.asap > nlevel) nlevel = p.asap;
      pix[id] = ip;
      pd[ip++] = p;
    }
  }

  /* readers of each entry (CSR); latest level: one below the earliest reader's latest */
  for (int i = 0; i < ninstr; i++) {
    pd[i].alap = nlevel;
    pd[i].wait = 0;
    for (int j = 0; j < 4; j++) {
      int o = pd[i].opnd[j];
      if (o >= 0 && pix[o] >= 0) {
        rdstart[pix[o] + 1]++;
        pd[i].wait++;
      }
    }
  }
  for (int i = 0; i < ninstr; i++) rdstart[i + 1] += rdstart[i];
  for (int i = 0; i < ninstr; i++) last[i] = rdstart[i];
  for (int i = 0; i < ninstr; i++)
    for (int j = 0; j < 4; j++) {
      int o = pd[i].opnd[j];
      if (o >= 0 && pix[o] >= 0) rd[last[pix[o]]++] = i;
    }
  for (int i = ninstr - 1; i >= 0; i--)
    for (int j = 0; j < 4; j++) {
      int o = pd[i].opnd[j];
      if (o >= 0 && pix[o] >= 0 && pd[pix[o]].alap > pd[i].alap - 1) pd[pix[o]].alap = pd[i].alap - 1;
    }

  /* schedule level by level: an op runs at a level when one of its ready entries can wait no
  ** longer, and then every ready entry of that op runs with it, so same-op work from several
  ** earliest levels lands in one batch */
  int head[T__COUNT], minlate[T__COUNT], nord = 0, fresh = -1;
  for (int op = 0; op < T__COUNT; op++) {
    head[op] = -1;
    minlate[op] = INT32_MAX;
  }
  for (int i = ninstr - 1; i >= 0; i--)
    if (pd[i].wait == 0) {
      pd[i].next = head[pd[i].op];
      head[pd[i].op] = i;
      if (pd[i].alap < minlate[pd[i].op]) minlate[pd[i].op] = pd[i].alap;
    }
  for (int lv = 1; nord < ninstr; lv++) {
    int prev_op = nord ? pd[order[nord - 1]].op : -1;
    for (int k = -1; k < T__COUNT; k++) {
      int op = k < 0 ? prev_op : k; /* the last op of the previous level first: it may continue its batch */
      if (op < 0 || (k >= 0 && op == prev_op) || minlate[op] > lv) continue;
      int first = nord;
      for (int i = head[op]; i >= 0; i = pd[i].next) order[nord++] = i;
      head[op] = -1;
      minlate[op] = INT32_MAX;
      for (int s = first; s < nord; s++) {
        int i = order[s];
        for (int r = rdstart[i]; r < rdstart[i + 1]; r++)
          if (--pd[rd[r]].wait == 0) {
            pd[rd[r]].next = fresh;
            fresh = rd[r];
          }
      }
    }
    while (fresh >= 0) { /* ready from the next level on */
      int i = fresh, op = pd[i].op;
      fresh = pd[i].next;
      pd[i].next = head[op];
      head[op] = i;
      if (pd[i].alap < minlate[op]) minlate[op] = pd[i].alap;
    }
    if (lv > ninstr + 1) goto fail; /* cannot happen: every level runs the entries due there */
  }

  /* registers: roots an entry computes go to the root region at their first position; work
  ** registers are reused once their last reader has run (operands dying at an entry free
  ** their register before its result takes one) */
  for (int k = nroots - 1; k >= 0; k--)
    if (pix[roots[k]] >= 0) reg[roots[k]] = t->r_o + k;
  for (int i = 0; i < ninstr; i++) last[i] = -1;
  for (int s = 0; s < ninstr; s++)
    for (int j = 0; j < 4; j++) {
      int o = pd[order[s]].opnd[j];
      if (o >= 0 && pix[o] >= 0) last[pix[o]] = s;
    }
  int nfree = 0, nw = 0;
  for (int s = 0; s < ninstr; s++) {
    pending *p = &pd[order[s]];
    uint32_t ix[5] = {0, 0, 0, 0, 0};
    for (int j = 0; j < 4; j++) {
      int o = p->opnd[j];
      if (o < 0) continue;
      ix[j + 1] = (uint32_t)reg[o];
      if (reg[o] == t->r_t) t->reads_time = 1;
      if (pix[o] >= 0 && last[pix[o]] == s && reg[o] >= t->r_w) {
        freel[nfree++] = reg[o];
        last[pix[o]] = -1; /* freed once even if read twice */
      }
    }
    if (reg[p->node] < 0) reg[p->node] = nfree > 0 ? freel[--nfree] : t->r_w + nw++;
    ix[0] = (uint32_t)reg[p->node];
    entry en = {ix[0], ix[1], ix[2], ix[3], ix[4]};
    t->ent[s] = en;
    batch *b = t->nbatch ? &t->bat[t->nbatch - 1] : NULL;
    if (!b || b->op != p->op) {
      b = &t->bat[t->nbatch++];
      b->op = (uint8_t)p->op;
      b->n = 0;
    }
    b->n++;
  }
  t->nreg = t->r_w + nw;
  int nz = t->np > t->nx ? t->np : t->nx;
  t->zeros = bg_calloc((size_t)(nz > t->nu ? nz : t->nu) + 1, sizeof *t->zeros);
  if (!t->zeros) goto fail;
  for (int k = 0; k < nroots; k++)
    if (reg[roots[k]] != t->r_o + k) {
      t->fixroot[t->nfix] = k;
      int r = reg[roots[k]];
      t->fixreg[t->nfix] = r;
      t->fixsrc[t->nfix] = (uint8_t)(r < t->r_x ? FIX_P : r < t->r_u ? FIX_X : r < t->r_t ? FIX_U :
                                     r == t->r_t ? FIX_T : r < t->r_o ? FIX_K : FIX_OUT);
      if (r == t->r_t) t->reads_time = 1;
      t->fixidx[t->nfix] = r < t->r_x ? r : r < t->r_u ? r - t->r_x : r < t->r_t ? r - t->r_u :
                           r == t->r_t ? 0 : r < t->r_o ? r - t->r_k : r - t->r_o;
      t->nfix++;
    }
  bg_free(fl);
  bg_free(uses);
  bg_free(reg);
  bg_free(pix);
  bg_free(pd);
  bg_free(order);
  bg_free(freel);
  bg_free(last);
  bg_free(rd);
  bg_free(rdstart);
  if (native_mode() == 1) native_compile(t);
  return t;
fail:
  bg_free(fl);
  bg_free(uses);
  bg_free(reg);
  bg_free(pix);
  bg_free(pd);
  bg_free(order);
  bg_free(freel);
  bg_free(last);
  bg_free(rd);
  bg_free(rdstart);
  bg_tape_free(t);
  return NULL;
}

/* ---- native code ----------------------------------------------------------------------- */

/* On x86-64 with mmap, the batches are also translated, entry by entry and in the same order,
** into straight-line SSE2 code: each operand is one memory operand [base + 8 * index], the base
** register chosen by the operand's region (work, x, p, u, constants, out), so nothing is copied
** in or out; each entry is loads, the same arithmetic the interpreter does in the same order
** (results are bit-identical), and one store.  A value read again within REUSE_WINDOW entries
** is kept in one of xmm2..xmm15 (below), so it is loaded once.  Ops other than the
** sum-and-product family call the interpreter's own expression through a small C function.  The code is written to an
** anonymous mapping that is then made read+execute; if any step fails the tape keeps only the
** interpreter.  A tape is translated at its NATIVE_AFTER-th evaluation (see native_mode()), so
** compiling a model stays as cheap as before and only the tapes a solver runs many times are
** translated; the first ones run in the interpreter. */
#if defined(__x86_64__) && defined(__linux__) && !defined(BG_NO_NATIVE)
#define BG_HAVE_NATIVE 1

/* one C function per op, for the ones the translator does not inline */
#define X(name, dop, syn, expr)                                             \
  static double tape_fn_##name(double ta, double tb, double tc, double te) { \
    (void)ta; (void)tb; (void)tc; (void)te;                                 \
    return (expr);                                                          \
  }
#define TA ta
#define TB tb
#define TC tc
#define TE te
TAPE_OPS(X)
#undef TA
#undef TB
#undef TC
#undef TE
#undef X

typedef double (*tape_fn)(double, double, double, double);
static const tape_fn tape_fns[] = {
#define X(name, dop, syn, expr) tape_fn_##name,
  TAPE_OPS(X)
#undef X
};

/* operands named by the synopsis: A, B, C, E in order */
static int op_arity(int op) { /* SQR's synopsis names A twice: count names, not mentions */
  const char *s = tape_syn[op];
  return (strchr(s, 'A') != NULL) + (strchr(s, 'B') != NULL) + (strchr(s, 'C') != NULL) +
         (strchr(s, 'E') != NULL);
}

enum { RBX = 3, RBP = 5, R12 = 12, R13 = 13, R14 = 14, R15 = 15 };

/* xmm2..xmm15 cache recently used registers of the file (memory stays the reference: every
** result is stored), so an operand read again soon after is not loaded again.  Calls clobber
** every xmm register and empty the cache. */
#define CACHE_LO 2
#define REUSE_WINDOW 32     /* entries ahead within which a second read makes caching pay */

typedef struct {
  unsigned char *p, *end;
  const bg_tape *t;
  int64_t held[16];         /* register each xmm holds, -1 none */
  uint32_t age[16];
  uint32_t clock;
} codebuf;

static void put(codebuf *c, const unsigned char *b, size_t n) {
  if (c->p + n > c->end) {
    c->p = c->end + 1; /* overflow: noticed by the caller */
    return;
  }
  memcpy(c->p, b, n);
  c->p += n;
}

/* base register and index of register r of the file */
static void where(const bg_tape *t, uint32_t r, int *base, int64_t *index) {
  int64_t i = (int64_t)r;
  if (i < t->r_x) *base = R14, *index = i;
  else if (i < t->r_u) *base = R13, *index = i - t->r_x;
  else if (i < t->r_t) *base = RBP, *index = i - t->r_u;
  else if (i == t->r_t) *base = RBX, *index = i;
  else if (i < t->r_o) *base = R12, *index = i - t->r_k;
  else if (i < t->r_w) *base = R15, *index = i - t->r_o;
  else *base = RBX, *index = i;
}

/* F2 [REX] 0F opc ModRM(10, xmm, base) [SIB] disp32: a scalar-double op on memory */
static void sd_mem(codebuf *c, unsigned char opc, int xmm, uint32_t r) {
  int base;
  int64_t index;
  where(c->t, r, &base, &index);
  unsigned char b[11];
  size_t n = 0;
  b[n++] = 0xF2;
  if (xmm >= 8 || base >= 8) b[n++] = (unsigned char)(0x40 | (xmm >= 8) << 2 | (base >= 8));
  b[n++] = 0x0F;
  b[n++] = opc;
  b[n++] = (unsigned char)(0x80 | (xmm & 7) << 3 | (base & 7));
  if ((base & 7) == 4) b[n++] = 0x24;
  uint32_t d32 = (uint32_t)(int32_t)(8 * index);
  for (int k = 0; k < 4; k++) b[n++] = (unsigned char)(d32 >> (8 * k));
  put(c, b, n);
}

/* pfx [REX] 0F opc ModRM(11, dst, src) */
static void xmm_reg(codebuf *c, unsigned char pfx, unsigned char opc, int dst, int src) {
  unsigned char b[5];
  size_t n = 0;
  b[n++] = pfx;
  if (dst >= 8 || src >= 8) b[n++] = (unsigned char)(0x40 | (dst >= 8) << 2 | (src >= 8));
  b[n++] = 0x0F;
  b[n++] = opc;
  b[n++] = (unsigned char)(0xC0 | (dst & 7) << 3 | (src & 7));
  put(c, b, n);
}

enum { LD = 0x10, ST = 0x11, MOVAPD = 0x28, ADDSD = 0x58, MULSD = 0x59, SUBSD = 0x5C, DIVSD = 0x5E };

static int cache_find(const codebuf *c, uint32_t r) {
  for (int k = CACHE_LO; k < 16; k++)
    if (c->held[k] == (int64_t)r) return k;
  return -1;
}

static int cache_slot(codebuf *c, uint32_t r) { /* a free xmm, else the least recently used */
  int best = CACHE_LO;
  for (int k = CACHE_LO; k < 16; k++) {
    if (c->held[k] < 0) {
      best = k;
      break;
    }
    if (c->age[k] < c->age[best]) best = k;
  }
  c->held[best] = r;
  c->age[best] = ++c->clock;
  return best;
}

static void cache_flush(codebuf *c) {
  for (int k = 0; k < 16; k++) c->held[k] = -1;
}

/* xmm dst = dst opc register r (opc LD: dst = r); keep: r is read again soon, cache it */
static void operand(codebuf *c, unsigned char opc, int dst, uint32_t r, int keep) {
  int k = cache_find(c, r);
  if (k < 0 && keep) {
    k = cache_slot(c, r);
    sd_mem(c, LD, k, r);
  }
  if (k < 0) {
    sd_mem(c, opc, dst, r);
    return;
  }
  c->age[k] = ++c->clock;
  if (opc == LD) xmm_reg(c, 0x66, MOVAPD, dst, k);
  else xmm_reg(c, 0xF2, opc, dst, k);
}

static int is_call(int op) {
  return !(op == T_ADD || op == T_SUB || op == T_MUL || op == T_DIV || op == T_MULADD ||
           op == T_MULSUB || op == T_NMULADD || op == T_MUL2ADD || op == T_MUL2SUB || op == T_SQR);
}

/* One entry; keep: bit j set if operand j is read again soon, bit 4 if the result is. */
static void emit_entry(codebuf *c, int op, const entry *e, unsigned keep) {
  int k0 = keep & 1, k1 = (keep >> 1) & 1, k2 = (keep >> 2) & 1, k3 = (keep >> 3) & 1;
  switch (op) {
  case T_ADD: case T_SUB: case T_MUL: case T_DIV: {
    unsigned char o = op == T_ADD ? ADDSD : op == T_SUB ? SUBSD : op == T_MUL ? MULSD : DIVSD;
    operand(c, LD, 0, e->a, k0);
    operand(c, o, 0, e->b, k1);
    break;
  }
  case T_MULADD: case T_MULSUB:
    operand(c, LD, 0, e->a, k0);
    operand(c, MULSD, 0, e->b, k1);
    operand(c, op == T_MULADD ? ADDSD : SUBSD, 0, e->c, k2);
    break;
  case T_NMULADD:             /* C - A * B */
    operand(c, LD, 1, e->a, k0);
    operand(c, MULSD, 1, e->b, k1);
    operand(c, LD, 0, e->c, k2);
    xmm_reg(c, 0xF2, SUBSD, 0, 1);
    break;
  case T_MUL2ADD: case T_MUL2SUB:
    operand(c, LD, 0, e->a, k0);
    operand(c, MULSD, 0, e->b, k1);
    operand(c, LD, 1, e->c, k2);
    operand(c, MULSD, 1, e->e, k3);
    xmm_reg(c, 0xF2, op == T_MUL2ADD ? ADDSD : SUBSD, 0, 1);
    break;
  case T_SQR:
    operand(c, LD, 0, e->a, k0);
    xmm_reg(c, 0xF2, MULSD, 0, 0);
    break;
  default: {                  /* xmm0..3 = operands (from memory); rax = the op's function */
    uint32_t opnd[4] = {e->a, e->b, e->c, e->e};
    int na = op_arity(op);
    for (int j = 0; j < na; j++) sd_mem(c, LD, j, opnd[j]);
    tape_fn fn = tape_fns[op];
    uint64_t addr;
    memcpy(&addr, &fn, sizeof addr);
    unsigned char b[12] = {0x48, 0xB8};
    for (int k = 0; k < 8; k++) b[2 + k] = (unsigned char)(addr >> (8 * k));
    b[10] = 0xFF;
    b[11] = 0xD0;
    put(c, b, 12);
    cache_flush(c);
    break;
  }
  }
  sd_mem(c, ST, 0, e->d);
  int k = cache_find(c, e->d);
  if (k >= 0) c->held[k] = -1;   /* it held the old value */
  if (keep & 16) xmm_reg(c, 0x66, MOVAPD, cache_slot(c, e->d), 0);
}

/* void code(double *work, const double *x, const double *p, const double *u, double *out,
**           const double *k) */
static const unsigned char prologue[] = {
  0x53, 0x55, 0x41, 0x54, 0x41, 0x55, 0x41, 0x56, 0x41, 0x57, /* push rbx rbp r12 r13 r14 r15 */
  0x48, 0x83, 0xEC, 0x08,                                     /* sub rsp, 8: align calls */
  0x48, 0x89, 0xFB,                                           /* mov rbx, rdi */
  0x49, 0x89, 0xF5,                                           /* mov r13, rsi */
  0x49, 0x89, 0xD6,                                           /* mov r14, rdx */
  0x48, 0x89, 0xCD,                                           /* mov rbp, rcx */
  0x4D, 0x89, 0xC7,                                           /* mov r15, r8 */
  0x4D, 0x89, 0xCC,                                           /* mov r12, r9 */
};
static const unsigned char epilogue[] = {
  0x48, 0x83, 0xC4, 0x08,                                     /* add rsp, 8 */
  0x41, 0x5F, 0x41, 0x5E, 0x41, 0x5D, 0x41, 0x5C, 0x5D, 0x5B, /* pop r15 r14 r13 r12 rbp rbx */
  0xC3,                                                       /* ret */
};

#define NATIVE_MAX_ENTRIES 4000000   /* beyond this the interpreter runs (code up to 480 MB) */
#define NATIVE_ENTRY_BYTES 120       /* at most 4 cache loads, 4 operands, a call, a store, a move */

static void native_free(bg_tape *t) {
  if (t->code) munmap(t->code, t->code_size);
  t->code = NULL;
  t->code_size = 0;
}

static void native_compile(bg_tape *t) {
  t->tried = 1;
  /* operands are [base + 8 * index] with a 32-bit displacement */
  if (native_mode() == 0 || t->ninstr > NATIVE_MAX_ENTRIES || (int64_t)t->nreg * 8 > INT32_MAX) return;
  long page = sysconf(_SC_PAGESIZE);
  if (page <= 0) return;
  size_t need = sizeof prologue + sizeof epilogue + (size_t)t->ninstr * NATIVE_ENTRY_BYTES;
  size_t size = (need + (size_t)page - 1) / (size_t)page * (size_t)page;
  void *mem = mmap(NULL, size, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
  if (mem == MAP_FAILED) return;
  /* keep flags, backwards: a read is worth caching if the same value is read again within
  ** REUSE_WINDOW entries and before the next call */
  unsigned char *keep = bg_malloc((size_t)(t->ninstr ? t->ninstr : 1));
  unsigned char *ops = bg_malloc((size_t)(t->ninstr ? t->ninstr : 1));
  int32_t *next = bg_malloc(((size_t)t->nreg + 1) * sizeof *next);
  if (!keep || !ops || !next) {
    bg_free(keep);
    bg_free(ops);
    bg_free(next);
    munmap(mem, size);
    return;
  }
  for (int b = 0, s = 0; b < t->nbatch; b++)
    for (int i = 0; i < t->bat[b].n; i++) ops[s++] = t->bat[b].op;
  for (int r = 0; r < t->nreg; r++) next[r] = INT32_MAX;
  int32_t nextcall = INT32_MAX;
  for (int s = t->ninstr - 1; s >= 0; s--) {
    const entry *e = &t->ent[s];
    uint32_t opnd[4] = {e->a, e->b, e->c, e->e};
    int na = op_arity(ops[s]);
    unsigned k = 0;
    if (next[e->d] < nextcall && next[e->d] - s <= REUSE_WINDOW) k |= 16;
    next[e->d] = INT32_MAX;
    for (int j = 0; j < na; j++)
      if (next[opnd[j]] < nextcall && next[opnd[j]] - s <= REUSE_WINDOW) k |= 1u << j;
    for (int j = 0; j < na; j++) next[opnd[j]] = s;
    keep[s] = (unsigned char)k;
    if (is_call(ops[s])) nextcall = s;
  }
  codebuf c;
  memset(&c, 0, sizeof c);
  c.p = mem;
  c.end = (unsigned char *)mem + size;
  c.t = t;
  cache_flush(&c);
  put(&c, prologue, sizeof prologue);
  for (int s = 0; s < t->ninstr; s++) emit_entry(&c, ops[s], &t->ent[s], keep[s]);
  bg_free(keep);
  bg_free(ops);
  bg_free(next);
  put(&c, epilogue, sizeof epilogue);
  if (c.p > c.end || mprotect(mem, size, PROT_READ | PROT_EXEC) != 0) {
    munmap(mem, size);
    return;
  }
  t->code = mem;
  t->code_size = size;
  t->code_len = (size_t)(c.p - (unsigned char *)mem);
}

typedef void (*native_fn)(double *, const double *, const double *, const double *, double *,
                          const double *);

static void native_run(const bg_tape *t, double *work, const double *x, const double *p,
                       const double *u, double *out) {
  native_fn fn;
  void *code = t->code;
  memcpy(&fn, &code, sizeof fn);
  fn(work, x, p, u, out, t->kval);
}
#else
#define BG_HAVE_NATIVE 0
static void native_free(bg_tape *t) { (void)t; }
static void native_compile(bg_tape *t) { t->tried = 1; }
#endif

int bg_tape_is_native(const bg_tape *t) { return t && t->code != NULL; }
int bg_tape_reads_time(const bg_tape *t) { return t && t->reads_time; }

int bg_tape_translate(bg_tape *t) {
  if (!t) return 0;
  if (!t->tried) native_compile(t);
  return t->code != NULL;
}

/* ---- evaluating ------------------------------------------------------------------------ */

static void load_region(double *r, const double *v, int n) {
  if (n <= 0) return;
  if (v) memcpy(r, v, (size_t)n * sizeof *r);
  else memset(r, 0, (size_t)n * sizeof *r);
}

/* Roots that no entry computes: leaves, constants and repeats. */
static void copy_fixed(const bg_tape *t, double time, const double *x, const double *p,
                       const double *u, double *out) {
  const double *src[6] = {p, x, u, &time, t->kval, out};
  for (int i = 0; i < t->nfix; i++) out[t->fixroot[i]] = src[t->fixsrc[i]][t->fixidx[i]];
}

int bg_tape_eval(const bg_tape *t, double time, const double *x, const double *p, const double *u,
                 double *work, double *out) {
#if BG_HAVE_NATIVE
  if (!t->code && !t->tried && ++((bg_tape *)t)->evals >= NATIVE_AFTER) /* a cache: see above */
    native_compile((bg_tape *)t);
  if (t->code) {
    const double *xx = x ? x : t->zeros, *pp = p ? p : t->zeros, *uu = u ? u : t->zeros;
    work[t->r_t] = time;
    if (t->ninstr) native_run(t, work, xx, pp, uu, out);
    copy_fixed(t, time, xx, pp, uu, out);
    return 0;
  }
#endif
  return bg_tape_eval_portable(t, time, x, p, u, work, out);
}

int bg_tape_eval_portable(const bg_tape *t, double time, const double *x, const double *p,
                          const double *u, double *work, double *out) {
  double *R = work;
  load_region(R, p, t->np);
  load_region(R + t->r_x, x, t->nx);
  load_region(R + t->r_u, u, t->nu);
  R[t->r_t] = time;
  if (t->nconst) memcpy(R + t->r_k, t->kval, (size_t)t->nconst * sizeof *R);
  const entry *e = t->ent;
  for (const batch *b = t->bat, *end = t->bat + t->nbatch; b < end; b++) {
    int n = b->n;
    /* two entries a step (in order: a batch may run on into the next level, whose entries
    ** read what the earlier ones wrote) */
#define TA R[q->a]
#define TB R[q->b]
#define TC R[q->c]
#define TE R[q->e]
    switch (b->op) {
#define X(name, dop, syn, expr)                     \
  case T_##name: {                                  \
    const entry *q = e, *last = e + (n & ~1);       \
    for (; q < last; q++) {                         \
      R[q->d] = (expr);                             \
      q++;                                          \
      R[q->d] = (expr);                             \
    }                                               \
    if (n & 1) R[q->d] = (expr);                    \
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
  if (t->nroots) memcpy(out, R + t->r_o, (size_t)t->nroots * sizeof *out);
  copy_fixed(t, time, x ? x : t->zeros, p ? p : t->zeros, u ? u : t->zeros, out);
  return 0;
}

/* ---- explaining ------------------------------------------------------------------------ */

/* The listing numbers registers as: work registers r0.., then the roots' registers (out[k] is
** r(nwork + k)), then each leaf the tape reads as a further register bound by a LOAD line. */
typedef struct {
  const bg_tape *t;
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
static bg_op reg_leaf(const bg_tape *t, int r, int *index) {
  if (r < t->r_x) return *index = r, BG_OP_PARAM;
  if (r < t->r_u) return *index = r - t->r_x, BG_OP_STATE;
  if (r < t->r_t) return *index = r - t->r_u, BG_OP_INPUT;
  return *index = 0, BG_OP_TIME;
}

static void operand_text(const explain_ctx *c, int r, char *buf, size_t n) {
  const bg_tape *t = c->t;
  int nwork = t->nreg - t->r_w, index;
  if (r >= t->r_w)
    snprintf(buf, n, "r%d", r - t->r_w);
  else if (r >= t->r_o)
    snprintf(buf, n, "r%d", nwork + r - t->r_o);
  else if (r >= t->r_k)
    snprintf(buf, n, "%.17g", t->kval[r - t->r_k]);
  else {
    bg_op op = reg_leaf(t, r, &index);
    leaf_text(op, index, c->namer, c->ud, buf, n);
  }
}

/* Print the LOAD line binding a leaf the first time it is read. */
static void bind_leaf(explain_ctx *c, FILE *out, int r) {
  const bg_tape *t = c->t;
  if (r >= t->r_k || (c->leafreg && c->leafreg[r])) return;
  int index, num = t->nreg - t->r_w + t->nroots + c->nleaf++;
  if (c->leafreg) c->leafreg[r] = num + 1;
  char buf[128];
  bg_op op = reg_leaf(t, r, &index);
  leaf_text(op, index, c->namer, c->ud, buf, sizeof buf);
  if (op == BG_OP_TIME)
    fprintf(out, "%-8s r%-5d = t\n", "LOAD", num);
  else
    fprintf(out, "%-8s r%-5d = %s[%d]  ; %s\n", "LOAD", num,
            op == BG_OP_STATE ? "x" : op == BG_OP_PARAM ? "p" : "u", index, buf);
}

void bg_tape_explain(const bg_tape *t, FILE *out, bg_leaf_namer namer, void *ud) {
  if (!t || !out) return;
  int nwork = t->nreg - t->r_w;
  fprintf(out, "; tape: %d instructions in %d batches, %d work slots, %d constants, %d roots\n",
          t->ninstr, t->nbatch, nwork, t->nconst, t->nroots);
  fprintf(out, "; registers: %d work, then out[0..%d) from r%d, then the leaves (read in place)\n",
          nwork, t->nroots, nwork);
  if (t->code)
    fprintf(out, "; evaluated by native x86-64 code (%zu bytes); BG_TAPE_NATIVE=0: the interpreter\n",
            t->code_len);
  else if (BG_HAVE_NATIVE && !t->tried && native_mode() != 0)
    fprintf(out, "; evaluated by the portable interpreter, by native code from evaluation %d on\n",
            NATIVE_AFTER);
  else
    fprintf(out, "; evaluated by the portable interpreter\n");
  explain_ctx c = {t, namer, ud, bg_calloc((size_t)t->r_k + 1, sizeof(int32_t)), 0};
  char buf[128];
  const entry *e = t->ent;
  for (int b = 0; b < t->nbatch; b++) {
    const batch *bt = &t->bat[b];
    for (int i = 0; i < bt->n; i++, e++) {
      uint32_t ix[5] = {e->d, e->a, e->b, e->c, e->e};
      for (int j = 1; j < 5; j++)
        if (strchr(tape_syn[bt->op], "DABCE"[j])) bind_leaf(&c, out, (int)ix[j]);
      fprintf(out, "%-8s ", tape_name[bt->op]);
      for (const char *s = tape_syn[bt->op]; *s; s++) {
        const char *at = strchr("DABCE", *s);
        if (at) {
          int j = (int)(at - "DABCE");
          operand_text(&c, (int)ix[j], buf, sizeof buf);
          fprintf(out, j == 0 ? "%-6s" : "%s", buf);
        } else {
          fputc(*s, out);
        }
      }
      fputc('\n', out);
    }
  }
  for (int i = 0; i < t->nfix; i++) bind_leaf(&c, out, t->fixreg[i]);
  for (int k = 0; k < t->nroots; k++) {
    int r = t->r_o + k;
    for (int i = 0; i < t->nfix; i++)
      if (t->fixroot[i] == k) r = t->fixreg[i];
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

  int minmax = 0;
  for (int id = 0; id < n; id++)
    if ((fl[id] & F_REACH) && (bg_dag_node(d, id)->op == BG_OP_MIN || bg_dag_node(d, id)->op == BG_OP_MAX))
      minmax = 1;
  if (minmax) /* the engine's MIN and MAX (bg_fmin, bg_fmax in bg_expr.c), once per file */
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
