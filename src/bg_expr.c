/*
** bg_expr.c -- the hash-consed expression DAG (see bg_expr.h): construction, derivatives,
** substitution, evaluation and printing.
**
** Data layout.  Nodes live in one growing array of bg_node, indexed by bg_ex; a parallel byte
** array holds each node's leaf-kind mask (bit op set when the node depends on some leaf of kind
** op), which answers "does e depend on any state?" in O(1) and lets derivatives and
** substitutions skip whole subgraphs.  An open-addressing table (linear probing, power-of-two
** size, at most two-thirds full, each slot the node id and its hash) maps (op, a, b, c, value
** bits, index) to the node id; a commutative op hashes its operands in id order, so a op b and
** b op a are found by one probe sequence.  Operands are always created before their users, so
** ids are a topological order.
**
** Traversals (diff, subst, depends, eval) never recurse on the C stack: they walk the reachable
** subgraph with an explicit stack of frames (node, next operand) and memoize per node in scratch
** arrays kept in the DAG and stamped with a generation number, so a call costs time in the size
** of the subgraph it visits, not in the size of the DAG.  The scratch makes the DAG unsafe to
** use from two threads at once, including the const entry points.  Printing expands the DAG as a
** tree, with an explicit stack of pending text and nodes.
*/
#include "bg_expr.h"
#include "bg_mem.h"

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#define MAX_NODES (1 << 28)   /* frames pack (node << 2 | operand) into an int */

/* A table slot keeps the hash beside the id, so a probe compares nodes only on a hash match
** (a node is a cache miss in a large DAG; the slot array is read in order). */
typedef struct {
  int32_t id;
  uint32_t hash;
} bg_slot;

struct bg_dag {
  bg_node *nodes;
  unsigned char *mask;   /* leaf kinds each node depends on: bit (1 << op) */
  int n, cap;
  bg_slot *table;        /* hash slots: node id or -1, and the node's hash */
  int tcap;              /* power of two */
  int failed;
  /* scratch for traversals, sized to scap nodes: one zeroed block */
  void *scratch;
  size_t scratch_bytes;
  double *vmemo;
  unsigned *stamp;       /* stamp[i] == gen: memo[i] / vmemo[i] valid, or visited */
  int *memo;
  int *stack;
  int scap;
  unsigned gen;
};

/* ---- ops ------------------------------------------------------------------------------ */

static const char *const op_names[] = {
#define X(name, arity, syn) #name,
  BG_EXPR_OPS(X)
#undef X
};

static const int op_arities[] = {
#define X(name, arity, syn) arity,
  BG_EXPR_OPS(X)
#undef X
};

const char *bg_op_name(bg_op op) {
  return (op >= 0 && op < BG_OP__COUNT) ? op_names[op] : "?";
}

int bg_op_arity(bg_op op) { return (op >= 0 && op < BG_OP__COUNT) ? op_arities[op] : -1; }

static int is_leaf_op(bg_op op) { return op >= BG_OP_STATE && op <= BG_OP_UNKNOWN; }

static int is_commutative(bg_op op) {
  return op == BG_OP_ADD || op == BG_OP_MUL || op == BG_OP_MIN || op == BG_OP_MAX;
}

static double sign_of(double a) { return a > 0 ? 1.0 : a < 0 ? -1.0 : a; }

/* fmin and fmax with the sign of zero fixed (min(-0, +0) = -0 in either order), so that the
** nodes, which are commutative, have one value, and every evaluator gives the same bits. */
double bg_fmin(double a, double b) {
  return isnan(a) ? b : isnan(b) ? a : a < b ? a : b < a ? b : signbit(a) ? a : b;
}
double bg_fmax(double a, double b) {
  return isnan(a) ? b : isnan(b) ? a : a > b ? a : b > a ? b : signbit(a) ? b : a;
}

/* The value of op applied to numbers: the one definition that folding and eval share (the
** tape and the C emitter implement the same semantics). */
static double apply(bg_op op, double a, double b, double c) {
  switch (op) {
  case BG_OP_ADD: return a + b;
  case BG_OP_SUB: return a - b;
  case BG_OP_MUL: return a * b;
  case BG_OP_DIV: return a / b;
  case BG_OP_POW: return b == 2.0 ? a * a : pow(a, b);   /* as the tape's SQR: the same bits */
  case BG_OP_NEG: return -a;
  case BG_OP_SIN: return sin(a);
  case BG_OP_COS: return cos(a);
  case BG_OP_TAN: return tan(a);
  case BG_OP_ASIN: return asin(a);
  case BG_OP_ACOS: return acos(a);
  case BG_OP_ATAN: return atan(a);
  case BG_OP_ATAN2: return atan2(a, b);
  case BG_OP_SINH: return sinh(a);
  case BG_OP_COSH: return cosh(a);
  case BG_OP_TANH: return tanh(a);
  case BG_OP_EXP: return exp(a);
  case BG_OP_LOG: return log(a);
  case BG_OP_SQRT: return sqrt(a);
  case BG_OP_ABS: return fabs(a);
  case BG_OP_SIGN: return sign_of(a);
  case BG_OP_STEP: return a >= 0 ? 1.0 : 0.0;
  case BG_OP_MIN: return bg_fmin(a, b);
  case BG_OP_MAX: return bg_fmax(a, b);
  case BG_OP_LT: return a < b ? 1.0 : 0.0;
  case BG_OP_LE: return a <= b ? 1.0 : 0.0;
  case BG_OP_GT: return a > b ? 1.0 : 0.0;
  case BG_OP_GE: return a >= b ? 1.0 : 0.0;
  case BG_OP_IF: return a != 0 ? b : c;
  default: return NAN;
  }
}

/* ---- the DAG and its hash table -------------------------------------------------------- */

bg_dag *bg_dag_new(void) {
  bg_dag *d = bg_calloc(1, sizeof *d);
  if (!d) return NULL;
  d->cap = 64;
  d->tcap = 128;
  d->nodes = bg_malloc((size_t)d->cap * sizeof *d->nodes);
  d->mask = bg_malloc((size_t)d->cap);
  d->table = bg_malloc((size_t)d->tcap * sizeof *d->table);
  if (!d->nodes || !d->mask || !d->table) {
    bg_dag_free(d);
    return NULL;
  }
  for (int i = 0; i < d->tcap; i++) d->table[i].id = -1;
  return d;
}

void bg_dag_free(bg_dag *d) {
  if (!d) return;
  bg_free(d->nodes);
  bg_free(d->mask);
  bg_free(d->table);
  bg_free(d->scratch);
  bg_free(d);
}

int bg_dag_failed(const bg_dag *d) { return !d || d->failed; }
int bg_dag_size(const bg_dag *d) { return d ? d->n : 0; }

static int valid(const bg_dag *d, bg_ex e) { return d && e >= 0 && e < d->n; }

const bg_node *bg_dag_node(const bg_dag *d, bg_ex e) { return valid(d, e) ? &d->nodes[e] : NULL; }

int bg_dag_is_const(const bg_dag *d, bg_ex e, double *v) {
  if (!valid(d, e) || d->nodes[e].op != BG_OP_CONST) return 0;
  if (v) *v = d->nodes[e].value;
  return 1;
}

static uint64_t dbits(double v) {
  uint64_t u;
  memcpy(&u, &v, sizeof u);
  return u;
}

/* Three independent multiplies (they run in parallel) and one final mix.  For a commutative op
** the two operands are hashed in order of id, so a op b and b op a share a probe sequence. */
static uint32_t hash_key(bg_op op, bg_ex a, bg_ex b, bg_ex c, double value, int index) {
  if (is_commutative(op) && b < a) {
    bg_ex t = a;
    a = b;
    b = t;
  }
  uint64_t ab = (uint64_t)(uint32_t)a << 32 | (uint32_t)b;
  uint64_t ci = (uint64_t)(uint32_t)c << 32 | (uint32_t)index;
  uint64_t h = ab * 0x9E3779B97F4A7C15u ^ ci * 0xC2B2AE3D27D4EB4Fu ^
               (dbits(value) + (uint64_t)op) * 0x165667B19E3779F9u;
  h ^= h >> 29;
  h *= 0xFF51AFD7ED558CCDu;
  h ^= h >> 32;
  return (uint32_t)h;
}

static int same(const bg_node *n, bg_op op, bg_ex a, bg_ex b, bg_ex c, uint64_t vbits, int index) {
  return n->op == op && n->a == a && n->b == b && n->c == c && n->index == index &&
         dbits(n->value) == vbits;
}

/* Slot of the key in the table: the slot holding it, or the empty slot where it belongs. */
static int find_slot(const bg_dag *d, bg_op op, bg_ex a, bg_ex b, bg_ex c, double value,
                     int index, uint32_t h) {
  uint64_t vb = dbits(value);
  uint32_t m = (uint32_t)d->tcap - 1;
  uint32_t i = h & m;
  for (;;) {
    int id = d->table[i].id;
    if (id < 0 || (d->table[i].hash == h && same(&d->nodes[id], op, a, b, c, vb, index))) return (int)i;
    i = (i + 1) & m;
  }
}

static int fail(bg_dag *d) {
  d->failed = 1;
  return BG_EX_NONE;
}

static int grow_table(bg_dag *d) {
  int ncap = d->tcap * 2;
  bg_slot *nt = bg_malloc((size_t)ncap * sizeof *nt);
  if (!nt) return -1;
  for (int i = 0; i < ncap; i++) nt[i].id = -1;
  uint32_t m = (uint32_t)ncap - 1;
  for (int i = 0; i < d->tcap; i++) { /* the old slots carry the hashes */
    if (d->table[i].id < 0) continue;
    uint32_t k = d->table[i].hash & m;
    while (nt[k].id >= 0) k = (k + 1) & m;
    nt[k] = d->table[i];
  }
  bg_free(d->table);
  d->table = nt;
  d->tcap = ncap;
  return 0;
}

static int grow_nodes(bg_dag *d) {
  if (d->cap >= MAX_NODES) return -1;
  int ncap = d->cap * 2;
  bg_node *nn = bg_realloc(d->nodes, (size_t)ncap * sizeof *nn);
  if (!nn) return -1;
  d->nodes = nn;
  unsigned char *nm = bg_realloc(d->mask, (size_t)ncap);
  if (!nm) return -1;
  d->mask = nm;
  d->cap = ncap;
  return 0;
}

int bg_dag_reserve(bg_dag *d, int n) {
  if (!d || d->failed) return -1;
  if (n > MAX_NODES) n = MAX_NODES;
  while (d->cap < n)
    if (grow_nodes(d) != 0) return -1;
  while (2 * d->tcap < 3 * n)
    if (grow_table(d) != 0) return -1;
  return 0;
}

/* The node (op, a, b, c, value, index), created if new.  No simplification here. */
static bg_ex intern(bg_dag *d, bg_op op, bg_ex a, bg_ex b, bg_ex c, double value, int index) {
  if (d->failed) return BG_EX_NONE;
  uint32_t h = hash_key(op, a, b, c, value, index);
  int s = find_slot(d, op, a, b, c, value, index, h);
  if (d->table[s].id >= 0) return d->table[s].id;
  if (d->n >= d->cap && grow_nodes(d) != 0) return fail(d);
  if (3 * (d->n + 1) > 2 * d->tcap) {
    if (grow_table(d) != 0) return fail(d);
    s = find_slot(d, op, a, b, c, value, index, h);
  }
  int id = d->n++;
  bg_node *n = &d->nodes[id];
  n->op = op;
  n->a = a;
  n->b = b;
  n->c = c;
  n->value = value;
  n->index = index;
  unsigned char m = is_leaf_op(op) ? (unsigned char)(1u << op) : 0;
  if (a >= 0) m |= d->mask[a];
  if (b >= 0) m |= d->mask[b];
  if (c >= 0) m |= d->mask[c];
  d->mask[id] = m;
  d->table[s].id = id;
  d->table[s].hash = h;
  return id;
}

/* Commutative ops: b op a is the same node as a op b; the order first built is kept. */
static bg_ex intern2(bg_dag *d, bg_op op, bg_ex a, bg_ex b) {
  if (is_commutative(op) && a != b && !d->failed) {
    uint32_t h = hash_key(op, a, b, BG_EX_NONE, 0.0, 0), m = (uint32_t)d->tcap - 1;
    for (uint32_t i = h & m; d->table[i].id >= 0; i = (i + 1) & m) {
      const bg_node *n = &d->nodes[d->table[i].id];
      if (d->table[i].hash == h && n->op == op && n->c == BG_EX_NONE &&
          ((n->a == a && n->b == b) || (n->a == b && n->b == a)))
        return d->table[i].id;
    }
  }
  return intern(d, op, a, b, BG_EX_NONE, 0.0, 0);
}

/* ---- constructors ---------------------------------------------------------------------- */

bg_ex bg_dag_const(bg_dag *d, double v) {
  if (!d) return BG_EX_NONE;
  return intern(d, BG_OP_CONST, BG_EX_NONE, BG_EX_NONE, BG_EX_NONE, v, 0);
}

bg_ex bg_dag_leaf(bg_dag *d, bg_op op, int index) {
  if (!d) return BG_EX_NONE;
  if (op == BG_OP_TIME) index = 0;
  if (!is_leaf_op(op) || index < 0) return fail(d);
  return intern(d, op, BG_EX_NONE, BG_EX_NONE, BG_EX_NONE, 0.0, index);
}

static int cval(const bg_dag *d, bg_ex e, double *v) {
  if (d->nodes[e].op != BG_OP_CONST) return 0;
  *v = d->nodes[e].value;
  return 1;
}

static int is_cv(const bg_dag *d, bg_ex e, double v) {
  double x;
  return cval(d, e, &x) && x == v;
}

/* e = c * y with a negative constant c: *pos = the product with -c. */
static int neg_const_product(bg_dag *d, bg_ex e, bg_ex *pos) {
  bg_node n = d->nodes[e];
  double c;
  if (n.op != BG_OP_MUL || !cval(d, n.a, &c) || !(c < 0)) return 0;
  *pos = bg_dag_mul(d, bg_dag_const(d, -c), n.b);
  return 1;
}

bg_ex bg_dag_neg(bg_dag *d, bg_ex a) {
  if (!valid(d, a)) return d && a != BG_EX_NONE ? fail(d) : BG_EX_NONE;
  bg_node n = d->nodes[a];
  double c;
  if (n.op == BG_OP_CONST) return bg_dag_const(d, -n.value);
  if (n.op == BG_OP_NEG) return n.a;
  if ((n.op == BG_OP_MUL || n.op == BG_OP_DIV) && cval(d, n.a, &c))
    return bg_dag_op(d, n.op, bg_dag_const(d, -c), n.b, BG_EX_NONE);
  return intern(d, BG_OP_NEG, a, BG_EX_NONE, BG_EX_NONE, 0.0, 0);
}

static int check2(bg_dag *d, bg_ex a, bg_ex b) {
  if (!d || a == BG_EX_NONE || b == BG_EX_NONE) return 0;
  if (!valid(d, a) || !valid(d, b)) {
    fail(d);
    return 0;
  }
  return !d->failed;
}

bg_ex bg_dag_add(bg_dag *d, bg_ex a, bg_ex b) {
  if (!check2(d, a, b)) return BG_EX_NONE;
  double va, vb;
  int ca = cval(d, a, &va), cb = cval(d, b, &vb);
  bg_ex pos;
  if (ca && cb) return bg_dag_const(d, va + vb);
  if (ca && va == 0) return b;
  if (cb && vb == 0) return a;
  if (ca) { /* constants last: x + 1 */
    bg_ex t = a;
    a = b;
    b = t;
    vb = va;
    cb = 1;
  }
  if (cb && vb < 0) return bg_dag_sub(d, a, bg_dag_const(d, -vb));
  if (d->nodes[b].op == BG_OP_NEG) return bg_dag_sub(d, a, d->nodes[b].a);
  if (d->nodes[a].op == BG_OP_NEG) return bg_dag_sub(d, b, d->nodes[a].a);
  if (neg_const_product(d, b, &pos)) return bg_dag_sub(d, a, pos);
  if (neg_const_product(d, a, &pos)) return bg_dag_sub(d, b, pos);
  return intern2(d, BG_OP_ADD, a, b);
}

bg_ex bg_dag_sub(bg_dag *d, bg_ex a, bg_ex b) {
  if (!check2(d, a, b)) return BG_EX_NONE;
  double va, vb;
  int ca = cval(d, a, &va), cb = cval(d, b, &vb);
  bg_ex pos;
  if (ca && cb) return bg_dag_const(d, va - vb);
  if (cb && vb == 0) return a;
  if (ca && va == 0) return bg_dag_neg(d, b);
  if (a == b) return bg_dag_const(d, 0.0);
  if (cb && vb < 0) return bg_dag_add(d, a, bg_dag_const(d, -vb));
  if (d->nodes[b].op == BG_OP_NEG) return bg_dag_add(d, a, d->nodes[b].a);
  if (d->nodes[a].op == BG_OP_NEG) return bg_dag_neg(d, bg_dag_add(d, d->nodes[a].a, b));
  if (neg_const_product(d, b, &pos)) return bg_dag_add(d, a, pos);
  return intern2(d, BG_OP_SUB, a, b);
}

bg_ex bg_dag_mul(bg_dag *d, bg_ex a, bg_ex b) {
  if (!check2(d, a, b)) return BG_EX_NONE;
  double va, vb;
  int ca = cval(d, a, &va), cb = cval(d, b, &vb);
  if (ca && cb) return bg_dag_const(d, va * vb);
  if ((ca && va == 0) || (cb && vb == 0)) return bg_dag_const(d, 0.0);
  if (ca && va == 1) return b;
  if (cb && vb == 1) return a;
  if (ca && va == -1) return bg_dag_neg(d, b);
  if (cb && vb == -1) return bg_dag_neg(d, a);
  if (cb) { /* constants first: 2*x */
    bg_ex t = a;
    a = b;
    b = t;
    va = vb;
    ca = 1;
  }
  bg_op oa = d->nodes[a].op, ob = d->nodes[b].op;
  if (ca && ob == BG_OP_NEG) return bg_dag_mul(d, bg_dag_const(d, -va), d->nodes[b].a);
  if (oa == BG_OP_NEG && ob == BG_OP_NEG) return bg_dag_mul(d, d->nodes[a].a, d->nodes[b].a);
  if (oa == BG_OP_NEG) return bg_dag_neg(d, bg_dag_mul(d, d->nodes[a].a, b));
  if (ob == BG_OP_NEG) return bg_dag_neg(d, bg_dag_mul(d, a, d->nodes[b].a));
  return intern2(d, BG_OP_MUL, a, b);
}

bg_ex bg_dag_div(bg_dag *d, bg_ex a, bg_ex b) {
  if (!check2(d, a, b)) return BG_EX_NONE;
  double va, vb;
  int ca = cval(d, a, &va), cb = cval(d, b, &vb);
  if (ca && cb) return bg_dag_const(d, va / vb);
  if (cb && vb == 1) return a;
  if (cb && vb == -1) return bg_dag_neg(d, a);
  if (ca && va == 0) return bg_dag_const(d, 0.0);
  if (d->nodes[a].op == BG_OP_NEG) return bg_dag_neg(d, bg_dag_div(d, d->nodes[a].a, b));
  if (d->nodes[b].op == BG_OP_NEG) return bg_dag_neg(d, bg_dag_div(d, a, d->nodes[b].a));
  return intern2(d, BG_OP_DIV, a, b);
}

bg_ex bg_dag_op(bg_dag *d, bg_op op, bg_ex a, bg_ex b, bg_ex c) {
  if (!d) return BG_EX_NONE;
  int ar = bg_op_arity(op);
  if (ar < 0) return fail(d);
  if (ar == 0) return op == BG_OP_TIME ? bg_dag_leaf(d, op, 0) : fail(d);
  bg_ex opnd[3] = {a, b, c};
  for (int i = 0; i < 3; i++) {
    if (i >= ar) {
      opnd[i] = BG_EX_NONE;
    } else if (opnd[i] == BG_EX_NONE) {
      return BG_EX_NONE;
    } else if (!valid(d, opnd[i])) {
      return fail(d);
    }
  }
  if (d->failed) return BG_EX_NONE;
  a = opnd[0];
  b = opnd[1];
  c = opnd[2];
  switch (op) {
  case BG_OP_ADD: return bg_dag_add(d, a, b);
  case BG_OP_SUB: return bg_dag_sub(d, a, b);
  case BG_OP_MUL: return bg_dag_mul(d, a, b);
  case BG_OP_DIV: return bg_dag_div(d, a, b);
  case BG_OP_NEG: return bg_dag_neg(d, a);
  default: break;
  }
  double v[3] = {0, 0, 0};
  int allc = 1;
  for (int i = 0; i < ar; i++) allc &= cval(d, opnd[i], &v[i]);
  if (allc) return bg_dag_const(d, apply(op, v[0], v[1], v[2]));
  switch (op) {
  case BG_OP_POW:
    if (is_cv(d, b, 1)) return a;
    if (is_cv(d, b, 0) || is_cv(d, a, 1)) return bg_dag_const(d, 1.0);
    break;
  case BG_OP_IF:
    if (cval(d, a, &v[0])) return v[0] != 0 ? b : c;
    if (b == c) return b;
    break;
  case BG_OP_MIN:
  case BG_OP_MAX:
    if (a == b) return a;
    break;
  case BG_OP_ABS:
    if (d->nodes[a].op == BG_OP_NEG) return bg_dag_op(d, op, d->nodes[a].a, BG_EX_NONE, BG_EX_NONE);
    if (d->nodes[a].op == BG_OP_ABS) return a;
    break;
  default: break;
  }
  return ar == 3 ? intern(d, op, a, b, c, 0.0, 0) : intern2(d, op, a, b);
}

/* ---- traversal scratch ----------------------------------------------------------------- */

/* Make the scratch arrays cover every current node and start a new generation.  Their contents
** do not outlive a traversal, so growing them is a fresh zeroed block, not a copy: a
** traversal touches only the pages of the nodes it visits (the C library maps a large calloc
** as zero pages). */
static int scratch_begin(bg_dag *d) {
  if (d->scap < d->n) {
    size_t ncap = (size_t)d->n + (size_t)d->n / 2;
    size_t bytes = ncap * (sizeof *d->vmemo + sizeof *d->stamp + sizeof *d->memo + sizeof *d->stack);
    bg_free(d->scratch);
    d->scratch = bg_calloc(1, bytes);
    d->scratch_bytes = d->scratch ? bytes : 0;
    d->scap = 0;
    d->gen = 0;
    if (!d->scratch) return -1;
    d->vmemo = d->scratch;
    d->stamp = (unsigned *)(d->vmemo + ncap);
    d->memo = (int *)(d->stamp + ncap);
    d->stack = d->memo + ncap;
    d->scap = (int)ncap;
  }
  if (++d->gen == 0) { /* wrapped: forget every old stamp */
    memset(d->stamp, 0, (size_t)d->scap * sizeof *d->stamp);
    d->gen = 1;
  }
  return 0;
}

#define FRAME(node, k) ((node) << 2 | (k))

/* ---- derivative ------------------------------------------------------------------------ */

static bg_ex u1(bg_dag *d, bg_op op, bg_ex a) { return bg_dag_op(d, op, a, BG_EX_NONE, BG_EX_NONE); }
static bg_ex kc(bg_dag *d, double v) { return bg_dag_const(d, v); }

/* d(node e)/dv given the operands' derivatives da, db, dc. */
static bg_ex diff_rule(bg_dag *d, bg_ex e, bg_ex da, bg_ex db, bg_ex dc) {
  bg_node n = d->nodes[e];
  bg_ex a = n.a, b = n.b, zero = kc(d, 0.0);
  double cb;
  switch (n.op) {
  case BG_OP_ADD: return bg_dag_add(d, da, db);
  case BG_OP_SUB: return bg_dag_sub(d, da, db);
  case BG_OP_MUL: return bg_dag_add(d, bg_dag_mul(d, da, b), bg_dag_mul(d, a, db));
  case BG_OP_DIV: /* (da - (a/b) db) / b, reusing the node a/b itself */
    return bg_dag_div(d, bg_dag_sub(d, da, bg_dag_mul(d, e, db)), b);
  case BG_OP_POW:
    if (cval(d, b, &cb)) {
      bg_ex pw = bg_dag_op(d, BG_OP_POW, a, kc(d, cb - 1), BG_EX_NONE);
      return bg_dag_mul(d, bg_dag_mul(d, kc(d, cb), pw), da);
    } else {
      /* a^b (db log a + b da / a) */
      bg_ex t1 = bg_dag_mul(d, db, u1(d, BG_OP_LOG, a));
      bg_ex t2 = bg_dag_div(d, bg_dag_mul(d, b, da), a);
      return bg_dag_mul(d, e, bg_dag_add(d, t1, t2));
    }
  case BG_OP_NEG: return bg_dag_neg(d, da);
  case BG_OP_SIN: return bg_dag_mul(d, u1(d, BG_OP_COS, a), da);
  case BG_OP_COS: return bg_dag_neg(d, bg_dag_mul(d, u1(d, BG_OP_SIN, a), da));
  case BG_OP_TAN: return bg_dag_mul(d, bg_dag_add(d, kc(d, 1.0), bg_dag_mul(d, e, e)), da);
  case BG_OP_ASIN:
  case BG_OP_ACOS: {
    bg_ex r = u1(d, BG_OP_SQRT, bg_dag_sub(d, kc(d, 1.0), bg_dag_mul(d, a, a)));
    bg_ex q = bg_dag_div(d, da, r);
    return n.op == BG_OP_ASIN ? q : bg_dag_neg(d, q);
  }
  case BG_OP_ATAN: return bg_dag_div(d, da, bg_dag_add(d, kc(d, 1.0), bg_dag_mul(d, a, a)));
  case BG_OP_ATAN2: /* atan2(a, b): (b da - a db) / (a^2 + b^2) */
    return bg_dag_div(d, bg_dag_sub(d, bg_dag_mul(d, b, da), bg_dag_mul(d, a, db)),
                      bg_dag_add(d, bg_dag_mul(d, a, a), bg_dag_mul(d, b, b)));
  case BG_OP_SINH: return bg_dag_mul(d, u1(d, BG_OP_COSH, a), da);
  case BG_OP_COSH: return bg_dag_mul(d, u1(d, BG_OP_SINH, a), da);
  case BG_OP_TANH: return bg_dag_mul(d, bg_dag_sub(d, kc(d, 1.0), bg_dag_mul(d, e, e)), da);
  case BG_OP_EXP: return bg_dag_mul(d, e, da);
  case BG_OP_LOG: return bg_dag_div(d, da, a);
  case BG_OP_SQRT: return bg_dag_div(d, da, bg_dag_mul(d, kc(d, 2.0), e));
  case BG_OP_ABS: return bg_dag_mul(d, u1(d, BG_OP_SIGN, a), da);
  case BG_OP_MIN: return bg_dag_op(d, BG_OP_IF, bg_dag_op(d, BG_OP_LE, a, b, BG_EX_NONE), da, db);
  case BG_OP_MAX: return bg_dag_op(d, BG_OP_IF, bg_dag_op(d, BG_OP_GE, a, b, BG_EX_NONE), da, db);
  case BG_OP_IF: return bg_dag_op(d, BG_OP_IF, a, db, dc);
  default: return zero; /* SIGN, STEP, comparisons: piecewise constant */
  }
}

bg_ex bg_dag_diff(bg_dag *d, bg_ex e, bg_op leaf_op, int leaf_index) {
  if (!d || e == BG_EX_NONE || d->failed) return BG_EX_NONE;
  if (!valid(d, e) || !is_leaf_op(leaf_op)) return fail(d);
  if (leaf_op == BG_OP_TIME) leaf_index = 0;
  unsigned char bit = (unsigned char)(1u << leaf_op);
  bg_ex zero = kc(d, 0.0), one = kc(d, 1.0);
  if (zero < 0 || one < 0) return BG_EX_NONE;
  if (!(d->mask[e] & bit)) return zero;
  if (scratch_begin(d) != 0) return fail(d);
  unsigned gen = d->gen;
  int sp = 0;
  d->stack[sp++] = FRAME(e, 0);
  while (sp > 0) {
    int f = d->stack[sp - 1], id = f >> 2, k = f & 3;
    bg_node n = d->nodes[id];
    int ar = op_arities[n.op];
    if (k < ar) {
      d->stack[sp - 1] = f + 1;
      bg_ex ch = k == 0 ? n.a : k == 1 ? n.b : n.c;
      if ((d->mask[ch] & bit) && d->stamp[ch] != gen) d->stack[sp++] = FRAME(ch, 0);
      continue;
    }
    bg_ex r;
    if (ar == 0) {
      r = (n.op == leaf_op && n.index == leaf_index) ? one : zero;
    } else {
      bg_ex dd[3] = {zero, zero, zero}, ops[3] = {n.a, n.b, n.c};
      for (int i = 0; i < ar; i++)
        if (d->mask[ops[i]] & bit) dd[i] = d->memo[ops[i]];
      r = diff_rule(d, id, dd[0], dd[1], dd[2]);
      if (r == BG_EX_NONE) return BG_EX_NONE;
    }
    d->memo[id] = r;
    d->stamp[id] = gen;
    sp--;
  }
  return d->memo[e];
}

/* ---- substitution ---------------------------------------------------------------------- */

bg_ex bg_dag_subst(bg_dag *d, bg_ex e, bg_op leaf_op, int n, const bg_ex *with) {
  if (!d || e == BG_EX_NONE || d->failed) return BG_EX_NONE;
  if (!valid(d, e) || !is_leaf_op(leaf_op) || (n > 0 && !with)) return fail(d);
  for (int i = 0; i < n; i++)
    if (with[i] != BG_EX_NONE && !valid(d, with[i])) return fail(d);
  unsigned char bit = (unsigned char)(1u << leaf_op);
  if (!(d->mask[e] & bit)) return e;
  if (scratch_begin(d) != 0) return fail(d);
  unsigned gen = d->gen;
  int sp = 0;
  d->stack[sp++] = FRAME(e, 0);
  while (sp > 0) {
    int f = d->stack[sp - 1], id = f >> 2, k = f & 3;
    bg_node nd = d->nodes[id];
    int ar = op_arities[nd.op];
    if (k < ar) {
      d->stack[sp - 1] = f + 1;
      bg_ex ch = k == 0 ? nd.a : k == 1 ? nd.b : nd.c;
      if ((d->mask[ch] & bit) && d->stamp[ch] != gen) d->stack[sp++] = FRAME(ch, 0);
      continue;
    }
    bg_ex r = id;
    if (ar == 0) {
      if (nd.op == leaf_op && nd.index < n && with[nd.index] != BG_EX_NONE) r = with[nd.index];
    } else {
      bg_ex ops[3] = {nd.a, nd.b, nd.c}, rs[3] = {nd.a, nd.b, nd.c};
      int changed = 0;
      for (int i = 0; i < ar; i++)
        if (d->mask[ops[i]] & bit) {
          rs[i] = d->memo[ops[i]];
          changed |= rs[i] != ops[i];
        }
      if (changed) r = bg_dag_op(d, nd.op, rs[0], rs[1], rs[2]);
      if (r == BG_EX_NONE) return BG_EX_NONE;
    }
    d->memo[id] = r;
    d->stamp[id] = gen;
    sp--;
  }
  return d->memo[e];
}

/* ---- dependence ------------------------------------------------------------------------ */

int bg_dag_depends(const bg_dag *cd, bg_ex e, bg_op leaf_op, int leaf_index) {
  if (!valid(cd, e) || !is_leaf_op(leaf_op)) return 0;
  unsigned char bit = (unsigned char)(1u << leaf_op);
  if (!(cd->mask[e] & bit)) return 0;
  if (leaf_index < 0 || leaf_op == BG_OP_TIME) return 1;
  bg_dag *d = (bg_dag *)cd; /* scratch only */
  if (scratch_begin(d) != 0) return 1; /* no memory for the search: answer conservatively */
  unsigned gen = d->gen;
  int sp = 0;
  d->stack[sp++] = e;
  d->stamp[e] = gen;
  while (sp > 0) {
    bg_node n = d->nodes[d->stack[--sp]];
    if (n.op == leaf_op && n.index == leaf_index) return 1;
    bg_ex ops[3] = {n.a, n.b, n.c};
    for (int i = 0; i < op_arities[n.op]; i++) {
      bg_ex ch = ops[i];
      if ((d->mask[ch] & bit) && d->stamp[ch] != gen) {
        d->stamp[ch] = gen;
        d->stack[sp++] = ch;
      }
    }
  }
  return 0;
}

/* ---- evaluation ------------------------------------------------------------------------ */

static double leaf_value(const bg_node *n, double t, const double *x, const double *p,
                         const double *u, const double *z) {
  const double *src = NULL;
  switch (n->op) {
  case BG_OP_CONST: return n->value;
  case BG_OP_TIME: return t;
  case BG_OP_STATE: src = x; break;
  case BG_OP_PARAM: src = p; break;
  case BG_OP_INPUT: src = u; break;
  case BG_OP_UNKNOWN: src = z; break;
  default: break;
  }
  return src ? src[n->index] : 0.0;
}

double bg_dag_eval(const bg_dag *cd, bg_ex e, double t, const double *x, const double *p,
                   const double *u, const double *z) {
  if (!valid(cd, e)) return NAN;
  bg_dag *d = (bg_dag *)cd; /* scratch only */
  if (op_arities[d->nodes[e].op] == 0) return leaf_value(&d->nodes[e], t, x, p, u, z);
  if (scratch_begin(d) != 0) return NAN;
  unsigned gen = d->gen;
  int sp = 0;
  d->stack[sp++] = FRAME(e, 0);
  while (sp > 0) {
    int f = d->stack[sp - 1], id = f >> 2, k = f & 3;
    const bg_node *n = &d->nodes[id];
    int ar = op_arities[n->op];
    if (k < ar) {
      d->stack[sp - 1] = f + 1;
      bg_ex ch = k == 0 ? n->a : k == 1 ? n->b : n->c;
      if (d->stamp[ch] != gen) d->stack[sp++] = FRAME(ch, 0);
      continue;
    }
    double v;
    if (ar == 0) {
      v = leaf_value(n, t, x, p, u, z);
    } else {
      double a = d->vmemo[n->a];
      double b = ar > 1 ? d->vmemo[n->b] : 0.0;
      double c = ar > 2 ? d->vmemo[n->c] : 0.0;
      v = apply(n->op, a, b, c);
    }
    d->vmemo[id] = v;
    d->stamp[id] = gen;
    sp--;
  }
  return d->vmemo[e];
}

/* ---- where a function of time stops being smooth --------------------------------------------
** An abstract evaluation over the reachable subgraph, in post-order with the traversal stack:
** each node becomes a number (CONST), an affine function c0 + c1 t with c1 != 0 (AFFINE), some
** other function of t alone (TIME) or something that also depends on the states or on an
** input the DAG cannot see (OTHER).  Besides the kind, a node carries the shortest time scale
** of the affine arguments below it (1/|c1|), which is what a smooth op that is not a polynomial
** (sin, exp, a division by a function of t) makes of them.  Nothing is added to the DAG. */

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
  int ar = op_arities[op];
  if (op == BG_OP_IF && A->kind == TV_CONST) return A->c0 != 0 ? *B : *C;
  if (A->kind == TV_CONST && (ar < 2 || B->kind == TV_CONST) && (ar < 3 || C->kind == TV_CONST))
    return tv_const(apply(op, A->c0, ar > 1 ? B->c0 : 0, ar > 2 ? C->c0 : 0));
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

int bg_dag_time_breaks(const bg_dag *cd, const bg_ex *roots, int nroots, const bg_time_view *v,
                       double **br, int *nbr, double *scale, unsigned char *used) {
  tscan s = {v, NULL, 0, 0, HUGE_VAL, 0};
  *br = NULL;
  *nbr = 0;
  *scale = HUGE_VAL;
  if (!cd || nroots <= 0) return 0;
  bg_dag *d = (bg_dag *)cd; /* scratch only */
  tval *val = NULL;         /* per visited node, found through memo[] */
  int nval = 0, capval = 0;
  if (scratch_begin(d) != 0) return -1;
  unsigned gen = d->gen;
  const unsigned char keep = (unsigned char)(1u << BG_OP_TIME | 1u << BG_OP_INPUT);
  for (int r = 0; r < nroots && !s.oom; r++) {
    if (!valid(d, roots[r]) || d->stamp[roots[r]] == gen) continue;
    int sp = 0;
    d->stack[sp++] = FRAME(roots[r], 0);
    while (sp > 0 && !s.oom) {
      int f = d->stack[sp - 1], id = f >> 2, k = f & 3;
      const bg_node *n = &d->nodes[id];
      /* an input that stands for an expression has that expression as its one operand */
      bg_ex via = n->op == BG_OP_INPUT && n->index < v->nu && v->u_ex ? v->u_ex[n->index] : BG_EX_NONE;
      if (!valid(d, via)) via = BG_EX_NONE;
      int ar = via != BG_EX_NONE ? 1 : op_arities[n->op];
      /* a subgraph of states and parameters, with no time or input in it, needs no visit */
      int other = !(d->mask[id] & keep) && (d->mask[id] & (1u << BG_OP_STATE | 1u << BG_OP_UNKNOWN));
      if (k < ar && !other) {
        d->stack[sp - 1] = f + 1;
        bg_ex ch = via != BG_EX_NONE ? via : k == 0 ? n->a : k == 1 ? n->b : n->c;
        if (d->stamp[ch] != gen) d->stack[sp++] = FRAME(ch, 0);
        continue;
      }
      tval t;
      if (via != BG_EX_NONE) t = val[d->memo[via]];
      else if (ar == 0) t = tv_leaf(&s, n);
      else if (other) t = (tval){TV_OTHER, 0, 0, HUGE_VAL};
      else
        t = tv_node(&s, n, &val[d->memo[n->a]], ar > 1 ? &val[d->memo[n->b]] : NULL,
                    ar > 2 ? &val[d->memo[n->c]] : NULL);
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
      val[nval] = t;
      d->memo[id] = nval++;
      d->stamp[id] = gen;
      sp--;
    }
  }
  bg_free(val);
  if (s.oom) {
    bg_free(s.br);
    return -1;
  }
  *br = s.br;
  *nbr = s.nbr;
  *scale = s.scale;
  return 0;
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
    const bg_node *n = &d->nodes[e];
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
    const bg_node *n = &d->nodes[e];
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
  const bg_node *n = &pr->d->nodes[e];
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

/* Push the parts of node e (already decided: no parentheses needed around it). */
static void expand(printer *pr, bg_ex e) {
  const bg_dag *d = pr->d;
  const bg_node *n = &d->nodes[e];
  bg_print_style st = pr->style;
  int latex = st == BG_STYLE_LATEX, cst = st == BG_STYLE_C;
  bg_ex a = n->a, b = n->b, c = n->c;
  /* pushed in reverse order of printing */
  switch (n->op) {
  case BG_OP_ADD:
  case BG_OP_SUB: {
    int sub = n->op == BG_OP_SUB;
    const bg_node *nb = &d->nodes[b];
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
    return;
  }
  case BG_OP_MUL: {
    push(pr, NULL, b, P_MUL + 1);
    if (latex) {
      const bg_node *nb = &d->nodes[b];
      int digit = !cut_name(pr, b) && (nb->op == BG_OP_CONST || leads_minus(pr, b));
      push_text(pr, digit ? " \\cdot " : " ");
    } else {
      push_text(pr, "*");
    }
    push(pr, NULL, a, P_MUL);
    return;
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
    return;
  case BG_OP_NEG:
    push(pr, NULL, a, leads_minus(pr, a) ? P_ATOM : P_MUL);
    push_text(pr, "-");
    return;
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
    return;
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
  int ar = op_arities[n->op];
  push_text(pr, latex ? "\\right)" : ")");
  bg_ex ops[3] = {a, b, c};
  for (int i = ar - 1; i >= 0; i--) {
    push(pr, NULL, ops[i], P_CMP);
    if (i > 0) push_text(pr, ", ");
  }
  push_text(pr, latex ? "\\left(" : "(");
  push_text(pr, spell(fn_spelling(n->op), st));
}

static void print_node(printer *pr, bg_ex e, int level) {
  const bg_node *n = &pr->d->nodes[e];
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
    const bg_node *na = &pr->d->nodes[n->a];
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
  if (op_arities[n->op] == 0) {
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

int bg_dag_print_cut(const bg_dag *d, bg_ex e, FILE *out, bg_print_style style,
                     bg_leaf_namer namer, void *ud, bg_node_cut cut, void *cut_ud) {
  if (!out) return -1;
  if (!valid(d, e)) return fprintf(out, "<none>");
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

int bg_dag_print(const bg_dag *d, bg_ex e, FILE *out, bg_print_style style, bg_leaf_namer namer,
                 void *ud) {
  return bg_dag_print_cut(d, e, out, style, namer, ud, NULL, NULL);
}
