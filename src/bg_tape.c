/*
** bg_tape.c -- the tape: the DAG compiled once into instructions, evaluated many times without
** allocation (see bg_tape.h).
**
** A tape is a list of batches over one register file: parameters, states, inputs, time,
** constants, the roots, then work registers.  A batch is one opcode applied to n independent
** entries, each naming its destination and up to four operands by register number.  The
** evaluator copies the leaves into the register file, runs one switch per batch and a tight loop
** over its entries (two at a time), and copies the roots out.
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
** the evaluator runs.  The dispatch switch, the op names and the listing (bg_tape_code, read
** by the printers) all come from that table.
*/
#include "bg_tape.h"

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
  double *zeros;            /* read in place of a NULL x, p or u by the fixed roots */
  int reads_time;
};

static int load_kind(bg_op op) {
  return op == BG_OP_STATE ? 0 : op == BG_OP_PARAM ? 1 : op == BG_OP_INPUT ? 2 : -1;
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
  bg_free(t);
}

int bg_tape_nroots(const bg_tape *t) { return t ? t->nroots : 0; }
int bg_tape_ninstr(const bg_tape *t) { return t ? t->ninstr : 0; }
size_t bg_tape_work_size(const bg_tape *t) { return t ? (size_t)t->nreg : 0; }

/* ---- compiling ------------------------------------------------------------------------- */

enum { F_REACH = BG_REACH, F_ROOT = BG_ROOT, F_FUSED = 4 };   /* per DAG node, after bg_dag_reach */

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

/* The compiler's working arrays, per DAG node (fl, uses, reg, pix) or per entry (the rest). */
typedef struct {
  int n, ninstr, nlevel;
  unsigned char *fl;
  int *uses;
  int32_t *reg, *pix, *last, *freel, *order, *rd, *rdstart;
  pending *pd;
  int dag2tape[BG_OP__COUNT];
} tcomp;

static void tc_free(tcomp *c) {
  bg_free(c->fl);
  bg_free(c->uses);
  bg_free(c->reg);
  bg_free(c->pix);
  bg_free(c->pd);
  bg_free(c->order);
  bg_free(c->freel);
  bg_free(c->last);
  bg_free(c->rd);
  bg_free(c->rdstart);
}

/* Fuse single-use products into the sums and differences that read them, count the entries
** and constants, lay out the register regions and allocate.  0, or -1. */
static int tc_layout(bg_tape *t, tcomp *c, const bg_dag *d, int nroots) {
  int nconst = 0, ninstr = 0, maxi[3] = {-1, -1, -1}, n = c->n;
  unsigned char *fl = c->fl;
  for (int id = 0; id < n; id++) {
    if (!(fl[id] & F_REACH)) continue;
    const bg_node *nd = bg_dag_node(d, id);
    if (nd->op == BG_OP_UNKNOWN) return -1;
    if (nd->op == BG_OP_CONST) nconst++;
    int k = load_kind(nd->op);
    if (k >= 0 && nd->index > maxi[k]) maxi[k] = nd->index;
    if (bg_op_arity(nd->op) == 0) continue;
    if (nd->op == BG_OP_ADD || nd->op == BG_OP_SUB) {
      if (fusable(d, fl, c->uses, nd->a)) fl[nd->a] |= F_FUSED;
      if (fusable(d, fl, c->uses, nd->b)) fl[nd->b] |= F_FUSED;
    }
  }
  for (int id = 0; id < n; id++)
    if ((fl[id] & F_REACH) && !(fl[id] & F_FUSED) && bg_op_arity(bg_dag_node(d, id)->op) > 0) ninstr++;
  c->ninstr = t->ninstr = ninstr;
  t->nx = maxi[0] + 1;
  t->np = maxi[1] + 1;
  t->nu = maxi[2] + 1;
  t->r_x = t->np;
  t->r_u = t->r_x + t->nx;
  t->r_t = t->r_u + t->nu;
  t->r_k = t->r_t + 1;
  t->r_o = t->r_k + nconst;
  t->r_w = t->r_o + nroots;
  size_t ni = (size_t)(ninstr ? ninstr : 1), nn = (size_t)(n ? n : 1), nr = (size_t)(nroots ? nroots : 1);
  t->ent = bg_malloc(ni * sizeof *t->ent);
  t->bat = bg_malloc(ni * sizeof *t->bat);
  t->kval = bg_malloc((size_t)(nconst ? nconst : 1) * sizeof *t->kval);
  t->fixroot = bg_malloc(nr * sizeof *t->fixroot);
  t->fixreg = bg_malloc(nr * sizeof *t->fixreg);
  t->fixsrc = bg_malloc(nr * sizeof *t->fixsrc);
  t->fixidx = bg_malloc(nr * sizeof *t->fixidx);
  c->reg = bg_malloc(nn * sizeof *c->reg);
  c->pix = bg_malloc(nn * sizeof *c->pix);
  c->pd = bg_malloc(ni * sizeof *c->pd);
  c->order = bg_malloc(ni * sizeof *c->order);
  c->freel = bg_malloc(ni * sizeof *c->freel);
  c->last = bg_malloc(ni * sizeof *c->last);
  c->rdstart = bg_calloc(ni + 1, sizeof *c->rdstart);
  c->rd = bg_malloc(4 * ni * sizeof *c->rd);
  return t->ent && t->bat && t->kval && t->fixroot && t->fixreg && t->fixsrc && t->fixidx && c->reg && c->pix &&
                 c->pd && c->order && c->freel && c->last && c->rdstart && c->rd
             ? 0
             : -1;
}

/* Leaves get their region's register; entries are listed in id order (topological) with their
** earliest level: 1 + the highest level of their operands (leaves are level 0). */
static void tc_entries(bg_tape *t, tcomp *c, const bg_dag *d) {
  int ip = 0;
  c->nlevel = 0;
  for (int id = 0; id < c->n; id++) {
    c->reg[id] = -1;
    c->pix[id] = -1;
    if (!(c->fl[id] & F_REACH)) continue;
    const bg_node *nd = bg_dag_node(d, id);
    int k = load_kind(nd->op);
    if (nd->op == BG_OP_CONST) {
      c->reg[id] = t->r_k + t->nconst;
      t->kval[t->nconst++] = nd->value;
    } else if (k >= 0) {
      c->reg[id] = (k == 0 ? t->r_x : k == 1 ? 0 : t->r_u) + nd->index;
    } else if (nd->op == BG_OP_TIME) {
      c->reg[id] = t->r_t;
    } else if (c->fl[id] & F_FUSED) {
      /* inlined into its reader, which lists this node's operands as its own */
    } else {
      pending p = make_entry(d, c->fl, c->dag2tape, id);
      p.asap = 1;
      for (int j = 0; j < 4; j++) {
        int o = p.opnd[j];
        if (o >= 0 && c->pix[o] >= 0 && c->pd[c->pix[o]].asap + 1 > p.asap) p.asap = c->pd[c->pix[o]].asap + 1;
      }
      if (p.asap > c->nlevel) c->nlevel = p.asap;
      c->pix[id] = ip;
      c->pd[ip++] = p;
    }
  }
}

/* Readers of each entry (CSR in rdstart, rd); latest level: one below the earliest reader's. */
static void tc_readers(tcomp *c) {
  int ninstr = c->ninstr;
  pending *pd = c->pd;
  const int32_t *pix = c->pix;
  for (int i = 0; i < ninstr; i++) {
    pd[i].alap = c->nlevel;
    pd[i].wait = 0;
    for (int j = 0; j < 4; j++) {
      int o = pd[i].opnd[j];
      if (o >= 0 && pix[o] >= 0) {
        c->rdstart[pix[o] + 1]++;
        pd[i].wait++;
      }
    }
  }
  for (int i = 0; i < ninstr; i++) c->rdstart[i + 1] += c->rdstart[i];
  for (int i = 0; i < ninstr; i++) c->last[i] = c->rdstart[i];
  for (int i = 0; i < ninstr; i++)
    for (int j = 0; j < 4; j++) {
      int o = pd[i].opnd[j];
      if (o >= 0 && pix[o] >= 0) c->rd[c->last[pix[o]]++] = i;
    }
  for (int i = ninstr - 1; i >= 0; i--)
    for (int j = 0; j < 4; j++) {
      int o = pd[i].opnd[j];
      if (o >= 0 && pix[o] >= 0 && pd[pix[o]].alap > pd[i].alap - 1) pd[pix[o]].alap = pd[i].alap - 1;
    }
}

/* Schedule level by level into order[]: an op runs at a level when one of its ready entries can
** wait no longer, and then every ready entry of that op runs with it, so same-op work from
** several earliest levels lands in one batch.  0, or -1. */
static int tc_schedule(tcomp *c) {
  int ninstr = c->ninstr, head[T__COUNT], minlate[T__COUNT], nord = 0, fresh = -1;
  pending *pd = c->pd;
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
    int prev_op = nord ? pd[c->order[nord - 1]].op : -1;
    for (int k = -1; k < T__COUNT; k++) {
      int op = k < 0 ? prev_op : k; /* the last op of the previous level first: it may continue its batch */
      if (op < 0 || (k >= 0 && op == prev_op) || minlate[op] > lv) continue;
      int first = nord;
      for (int i = head[op]; i >= 0; i = pd[i].next) c->order[nord++] = i;
      head[op] = -1;
      minlate[op] = INT32_MAX;
      for (int s = first; s < nord; s++) {
        int i = c->order[s];
        for (int r = c->rdstart[i]; r < c->rdstart[i + 1]; r++)
          if (--pd[c->rd[r]].wait == 0) {
            pd[c->rd[r]].next = fresh;
            fresh = c->rd[r];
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
    if (lv > ninstr + 1) return -1; /* cannot happen: every level runs the entries due there */
  }
  return 0;
}

/* Registers: roots an entry computes go to the root region at their first position; work
** registers are reused once their last reader has run (operands dying at an entry free their
** register before its result takes one).  Fills the entries and batches in order. */
static void tc_registers(bg_tape *t, tcomp *c, const bg_ex *roots, int nroots) {
  int ninstr = c->ninstr, nfree = 0, nw = 0;
  int32_t *reg = c->reg, *pix = c->pix, *last = c->last;
  for (int k = nroots - 1; k >= 0; k--)
    if (pix[roots[k]] >= 0) reg[roots[k]] = t->r_o + k;
  for (int i = 0; i < ninstr; i++) last[i] = -1;
  for (int s = 0; s < ninstr; s++)
    for (int j = 0; j < 4; j++) {
      int o = c->pd[c->order[s]].opnd[j];
      if (o >= 0 && pix[o] >= 0) last[pix[o]] = s;
    }
  for (int s = 0; s < ninstr; s++) {
    pending *p = &c->pd[c->order[s]];
    uint32_t ix[5] = {0, 0, 0, 0, 0};
    for (int j = 0; j < 4; j++) {
      int o = p->opnd[j];
      if (o < 0) continue;
      ix[j + 1] = (uint32_t)reg[o];
      if (reg[o] == t->r_t) t->reads_time = 1;
      if (pix[o] >= 0 && last[pix[o]] == s && reg[o] >= t->r_w) {
        c->freel[nfree++] = reg[o];
        last[pix[o]] = -1; /* freed once even if read twice */
      }
    }
    if (reg[p->node] < 0) reg[p->node] = nfree > 0 ? c->freel[--nfree] : t->r_w + nw++;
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
}

/* Roots that no entry writes (leaves, constants, repeats) are copied at the end.  0, or -1. */
static int tc_fixed_roots(bg_tape *t, const tcomp *c, const bg_ex *roots, int nroots) {
  int nz = t->np > t->nx ? t->np : t->nx;
  t->zeros = bg_calloc((size_t)(nz > t->nu ? nz : t->nu) + 1, sizeof *t->zeros);
  if (!t->zeros) return -1;
  for (int k = 0; k < nroots; k++)
    if (c->reg[roots[k]] != t->r_o + k) {
      t->fixroot[t->nfix] = k;
      int r = c->reg[roots[k]];
      t->fixreg[t->nfix] = r;
      t->fixsrc[t->nfix] = (uint8_t)(r < t->r_x ? FIX_P : r < t->r_u ? FIX_X : r < t->r_t ? FIX_U :
                                     r == t->r_t ? FIX_T : r < t->r_o ? FIX_K : FIX_OUT);
      if (r == t->r_t) t->reads_time = 1;
      t->fixidx[t->nfix] = r < t->r_x ? r : r < t->r_u ? r - t->r_x : r < t->r_t ? r - t->r_u :
                           r == t->r_t ? 0 : r < t->r_o ? r - t->r_k : r - t->r_o;
      t->nfix++;
    }
  return 0;
}

bg_tape *bg_tape_compile(const bg_dag *d, const bg_ex *roots, int nroots) {
  if (!d || nroots < 0 || (nroots > 0 && !roots) || bg_dag_failed(d)) return NULL;
  bg_tape *t = bg_calloc(1, sizeof *t);
  tcomp c;
  memset(&c, 0, sizeof c);
  if (!t) return NULL;
  t->nroots = nroots;
  c.n = bg_dag_reach(d, roots, nroots, &c.fl, &c.uses);
  for (int op = 0; op < BG_OP__COUNT; op++) c.dag2tape[op] = -1;
  for (int op = 0; op < T__COUNT; op++)
    if (tape_dag_op[op] >= 0) c.dag2tape[tape_dag_op[op]] = op;
  int rc = c.n < 0 ? -1 : tc_layout(t, &c, d, nroots);
  if (!rc) {
    tc_entries(t, &c, d);
    tc_readers(&c);
    rc = tc_schedule(&c);
  }
  if (!rc) {
    tc_registers(t, &c, roots, nroots);
    rc = tc_fixed_roots(t, &c, roots, nroots);
  }
  tc_free(&c);
  if (rc) {
    bg_tape_free(t);
    return NULL;
  }
  return t;
}

int bg_tape_reads_time(const bg_tape *t) { return t && t->reads_time; }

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

/* ---- the code, for listings ------------------------------------------------------------ */

void bg_tape_layout(const bg_tape *t, bg_tape_regs *r) {
  memset(r, 0, sizeof *r);
  if (!t) return;
  r->r_x = t->r_x;
  r->r_u = t->r_u;
  r->r_t = t->r_t;
  r->r_k = t->r_k;
  r->r_o = t->r_o;
  r->r_w = t->r_w;
  r->nreg = t->nreg;
  r->nbatch = t->nbatch;
  r->nconst = t->nconst;
  r->kval = t->kval;
  r->nfix = t->nfix;
  r->fixroot = t->fixroot;
  r->fixreg = t->fixreg;
}

int bg_tape_code(const bg_tape *t, int k, bg_tape_instr *in) {
  if (!t || k < 0 || k >= t->ninstr) return -1;
  int b = 0, first = 0;
  if (in->batch > 0 && in->batch < t->nbatch && in->first <= k) {   /* a walk in order: go on from the last */
    b = in->batch;
    first = in->first;
  }
  while (first + t->bat[b].n <= k) first += t->bat[b++].n;   /* entries are in batch order */
  in->batch = b;
  in->first = first;
  const entry *e = &t->ent[k];
  in->name = tape_name[t->bat[b].op];
  in->syn = tape_syn[t->bat[b].op];
  in->reg[0] = (int)e->d;
  in->reg[1] = (int)e->a;
  in->reg[2] = (int)e->b;
  in->reg[3] = (int)e->c;
  in->reg[4] = (int)e->e;
  return 0;
}
