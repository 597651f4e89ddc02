/*
** bg_dag.c -- the hash-consed expression DAG (see bg_dag.h): construction, derivatives,
** substitution, dependence, evaluation, Jacobians and symbolic linear solves.
**
** Data layout.  Nodes live in one growing array of bg_node, indexed by bg_ex; a parallel byte
** array holds each node's leaf-kind mask (bit op set when the node depends on some leaf of kind
** op), which answers "does e depend on any state?" in O(1) and lets derivatives and
** substitutions skip whole subgraphs.  The engine's hash map (bg_map: hash and node id per
** slot) indexes the nodes by (op, a, b, c, value bits, index); a commutative op hashes its
** operands in id order, so a op b and b op a are found by one probe sequence.  Operands are
** always created before their users, so ids are a topological order.
**
** Traversals (diff, subst, depends, eval) never recurse on the C stack: they walk the reachable
** subgraph with an explicit stack of frames (node, next operand) and memoize per node in scratch
** arrays kept in the DAG and stamped with a generation number, so a call costs time in the size
** of the subgraph it visits, not in the size of the DAG.  The scratch makes the DAG unsafe to
** use from two threads at once, including the const entry points.
*/
#include "bg_dag.h"

#include "bg_map.h"
#include "bg_mem.h"

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#define MAX_NODES (1 << 28)   /* frames pack (node << 2 | operand) into an int */

struct bg_dag {
  bg_node *nodes;
  unsigned char *mask;   /* leaf kinds each node depends on: bit (1 << op) */
  int n, cap;
  bg_map index;          /* of nodes by content; a slot keeps the hash beside the id, so a probe
                         ** compares nodes only on a hash match */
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

/* The functions of the expression language and the ops they build (arity from the op table). */
static const struct { const char *name; bg_op op; } funcs[] = {
    {"sin", BG_OP_SIN},   {"cos", BG_OP_COS},   {"tan", BG_OP_TAN},     {"asin", BG_OP_ASIN}, {"acos", BG_OP_ACOS},
    {"atan", BG_OP_ATAN}, {"atan2", BG_OP_ATAN2}, {"sinh", BG_OP_SINH}, {"cosh", BG_OP_COSH}, {"tanh", BG_OP_TANH},
    {"exp", BG_OP_EXP},   {"log", BG_OP_LOG},   {"sqrt", BG_OP_SQRT},   {"abs", BG_OP_ABS},   {"sign", BG_OP_SIGN},
    {"step", BG_OP_STEP}, {"min", BG_OP_MIN},   {"max", BG_OP_MAX},     {"if", BG_OP_IF},
};

bg_op bg_op_function(const char *name) {
  for (size_t i = 0; i < sizeof funcs / sizeof funcs[0]; i++)
    if (strcmp(funcs[i].name, name) == 0) return funcs[i].op;
  return BG_OP__COUNT;
}

bg_op bg_op_binary(int c) {
  switch (c) {
  case '+': return BG_OP_ADD;
  case '-': return BG_OP_SUB;
  case '*': return BG_OP_MUL;
  case '/': return BG_OP_DIV;
  case '^': return BG_OP_POW;
  case '<': return BG_OP_LT;
  case 'l': return BG_OP_LE;
  case '>': return BG_OP_GT;
  default: return BG_OP_GE;
  }
}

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

double bg_dag_apply(bg_op op, double a, double b, double c) {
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
  d->nodes = bg_malloc((size_t)d->cap * sizeof *d->nodes);
  d->mask = bg_malloc((size_t)d->cap);
  if (!d->nodes || !d->mask || bg_map_reserve(&d->index, 64)) {
    bg_dag_free(d);
    return NULL;
  }
  return d;
}

void bg_dag_free(bg_dag *d) {
  if (!d) return;
  bg_free(d->nodes);
  bg_free(d->mask);
  bg_map_free(&d->index);
  bg_free(d->scratch);
  bg_free(d);
}

int bg_dag_failed(const bg_dag *d) { return !d || d->failed; }
int bg_dag_size(const bg_dag *d) { return d ? d->n : 0; }

static int valid(const bg_dag *d, bg_ex e) { return d && e >= 0 && e < d->n; }

const bg_node *bg_dag_node(const bg_dag *d, bg_ex e) { return valid(d, e) ? &d->nodes[e] : NULL; }

unsigned bg_dag_leaves(const bg_dag *d, bg_ex e) { return valid(d, e) ? d->mask[e] : 0; }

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

/* A key being looked up: the node's fields, and the DAG whose nodes the map's values name. */
typedef struct {
  const bg_dag *d;
  bg_op op;
  bg_ex a, b, c;
  uint64_t vbits;
  int index;
} node_key;

static int same(const void *ctx, int id) {
  const node_key *k = ctx;
  const bg_node *n = &k->d->nodes[id];
  return n->op == k->op && n->a == k->a && n->b == k->b && n->c == k->c && n->index == k->index &&
         dbits(n->value) == k->vbits;
}

/* The same, with a commutative op's operands in either order. */
static int same_commuted(const void *ctx, int id) {
  const node_key *k = ctx;
  const bg_node *n = &k->d->nodes[id];
  return n->op == k->op && n->c == BG_EX_NONE && ((n->a == k->a && n->b == k->b) || (n->a == k->b && n->b == k->a));
}

static int fail(bg_dag *d) {
  d->failed = 1;
  return BG_EX_NONE;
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
  return bg_map_reserve(&d->index, n);
}

/* The node (op, a, b, c, value, index), created if new.  No simplification here. */
static bg_ex intern(bg_dag *d, bg_op op, bg_ex a, bg_ex b, bg_ex c, double value, int index) {
  if (d->failed) return BG_EX_NONE;
  uint32_t h = hash_key(op, a, b, c, value, index);
  node_key k = {d, op, a, b, c, dbits(value), index};
  int slot, found = bg_map_lookup(&d->index, h, same, &k, &slot);
  if (found >= 0) return found;
  if (d->n >= d->cap && grow_nodes(d) != 0) return fail(d);
  if (bg_map_insert(&d->index, slot, h, d->n)) return fail(d);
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
  return id;
}

/* Commutative ops: b op a is the same node as a op b; the order first built is kept. */
static bg_ex intern2(bg_dag *d, bg_op op, bg_ex a, bg_ex b) {
  if (is_commutative(op) && a != b && !d->failed) {
    node_key k = {d, op, a, b, BG_EX_NONE, 0, 0};
    int found = bg_map_find(&d->index, hash_key(op, a, b, BG_EX_NONE, 0.0, 0), same_commuted, &k);
    if (found >= 0) return found;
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
  if (allc) return bg_dag_const(d, bg_dag_apply(op, v[0], v[1], v[2]));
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

/* The post-order walk behind diff and subst: every node below e that depends on a leaf of kind
** bit, each once, operands first; visit(d, id, ctx) gives the node's result from its operands'
** (in d->memo) and may add nodes to the DAG (so it reads node id by value).  Returns e's result,
** or BG_EX_NONE when a visit fails. */
typedef bg_ex (*walk_fn)(bg_dag *d, int id, void *ctx);

static bg_ex walk(bg_dag *d, bg_ex e, unsigned char bit, walk_fn visit, void *ctx) {
  if (scratch_begin(d) != 0) return fail(d);
  unsigned gen = d->gen;
  int sp = 0;
  d->stack[sp++] = FRAME(e, 0);
  while (sp > 0) {
    int f = d->stack[sp - 1], id = f >> 2, k = f & 3;
    bg_node n = d->nodes[id];
    if (k < op_arities[n.op]) {
      d->stack[sp - 1] = f + 1;
      bg_ex ch = k == 0 ? n.a : k == 1 ? n.b : n.c;
      if ((d->mask[ch] & bit) && d->stamp[ch] != gen) d->stack[sp++] = FRAME(ch, 0);
      continue;
    }
    bg_ex r = visit(d, id, ctx);
    if (r == BG_EX_NONE) return BG_EX_NONE;
    d->memo[id] = r;
    d->stamp[id] = gen;
    sp--;
  }
  return d->memo[e];
}

typedef struct {
  bg_op leaf_op;
  int leaf_index;
  unsigned char bit;
  bg_ex zero, one;
} diff_ctx;

static bg_ex diff_visit(bg_dag *d, int id, void *ud) {
  const diff_ctx *c = ud;
  bg_node n = d->nodes[id];
  int ar = op_arities[n.op];
  if (ar == 0) return (n.op == c->leaf_op && n.index == c->leaf_index) ? c->one : c->zero;
  bg_ex dd[3] = {c->zero, c->zero, c->zero}, ops[3] = {n.a, n.b, n.c};
  for (int i = 0; i < ar; i++)
    if (d->mask[ops[i]] & c->bit) dd[i] = d->memo[ops[i]];
  return diff_rule(d, id, dd[0], dd[1], dd[2]);
}

bg_ex bg_dag_diff(bg_dag *d, bg_ex e, bg_op leaf_op, int leaf_index) {
  if (!d || e == BG_EX_NONE || d->failed) return BG_EX_NONE;
  if (!valid(d, e) || !is_leaf_op(leaf_op)) return fail(d);
  if (leaf_op == BG_OP_TIME) leaf_index = 0;
  bg_ex zero = kc(d, 0.0), one = kc(d, 1.0);   /* in this order: node ids follow construction */
  diff_ctx c = {leaf_op, leaf_index, (unsigned char)(1u << leaf_op), zero, one};
  if (c.zero < 0 || c.one < 0) return BG_EX_NONE;
  if (!(d->mask[e] & c.bit)) return c.zero;
  return walk(d, e, c.bit, diff_visit, &c);
}

/* ---- substitution ---------------------------------------------------------------------- */

typedef struct {
  bg_op leaf_op;
  int n;
  const bg_ex *with;
  unsigned char bit;
} subst_ctx;

static bg_ex subst_visit(bg_dag *d, int id, void *ud) {
  const subst_ctx *c = ud;
  bg_node nd = d->nodes[id];
  int ar = op_arities[nd.op];
  if (ar == 0) return nd.op == c->leaf_op && nd.index < c->n && c->with[nd.index] != BG_EX_NONE ? c->with[nd.index] : id;
  bg_ex ops[3] = {nd.a, nd.b, nd.c}, rs[3] = {nd.a, nd.b, nd.c};
  int changed = 0;
  for (int i = 0; i < ar; i++)
    if (d->mask[ops[i]] & c->bit) {
      rs[i] = d->memo[ops[i]];
      changed |= rs[i] != ops[i];
    }
  return changed ? bg_dag_op(d, nd.op, rs[0], rs[1], rs[2]) : id;
}

bg_ex bg_dag_subst(bg_dag *d, bg_ex e, bg_op leaf_op, int n, const bg_ex *with) {
  if (!d || e == BG_EX_NONE || d->failed) return BG_EX_NONE;
  if (!valid(d, e) || !is_leaf_op(leaf_op) || (n > 0 && !with)) return fail(d);
  for (int i = 0; i < n; i++)
    if (with[i] != BG_EX_NONE && !valid(d, with[i])) return fail(d);
  subst_ctx c = {leaf_op, n, with, (unsigned char)(1u << leaf_op)};
  if (!(d->mask[e] & c.bit)) return e;
  return walk(d, e, c.bit, subst_visit, &c);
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

int bg_dag_params_only(const bg_dag *d, bg_ex e) {
  const unsigned other = 1u << BG_OP_STATE | 1u << BG_OP_INPUT | 1u << BG_OP_TIME | 1u << BG_OP_UNKNOWN;
  return valid(d, e) && !(d->mask[e] & other);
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
      v = bg_dag_apply(n->op, a, b, c);
    }
    d->vmemo[id] = v;
    d->stamp[id] = gen;
    sp--;
  }
  return d->vmemo[e];
}


/* ---- Jacobians, linear solves, reachability --------------------------------------------- */

int bg_dag_jacobian(bg_dag *d, const bg_ex *roots, int nr, bg_op op, int nv, bg_ex **pe, int **pi, int **pj,
                    int *pn) {
  int cap = 0, n = 0, capi = 0, capj = 0;
  bg_ex *ent = NULL;
  int *ri = NULL, *rj = NULL;
  for (int j = 0; j < nv; j++) {
    for (int i = 0; i < nr; i++) {
      if (!bg_dag_depends(d, roots[i], op, j)) continue;
      bg_ex dv = bg_dag_diff(d, roots[i], op, j);
      double c;
      if (bg_dag_is_const(d, dv, &c) && c == 0) continue;
      if (bg_mem_grow((void **)&ent, &cap, n + 1, sizeof *ent) || bg_mem_grow((void **)&ri, &capi, n + 1, sizeof *ri) ||
          bg_mem_grow((void **)&rj, &capj, n + 1, sizeof *rj))
        goto oom;
      ent[n] = dv;
      ri[n] = i;
      rj[n] = j;
      n++;
    }
  }
  if (bg_dag_failed(d)) goto oom;
  *pe = ent;
  *pi = ri;
  *pj = rj;
  *pn = n;
  return 0;
oom:
  bg_free(ent);
  bg_free(ri);
  bg_free(rj);
  return -1;
}

int bg_dag_solve(bg_dag *d, bg_ex *A, bg_ex *b, int n) {
  for (int k = 0; k < n; k++) {
    int piv = -1;
    double v;
    for (int r = k; r < n && piv < 0; r++)
      if (!(bg_dag_is_const(d, A[r * n + k], &v) && v == 0)) piv = r;
    if (piv < 0) return 1;
    if (piv != k) {
      for (int c = 0; c < n; c++) {
        bg_ex t = A[k * n + c];
        A[k * n + c] = A[piv * n + c];
        A[piv * n + c] = t;
      }
      bg_ex t = b[k];
      b[k] = b[piv];
      b[piv] = t;
    }
    for (int r = k + 1; r < n; r++) {
      if (bg_dag_is_const(d, A[r * n + k], &v) && v == 0) continue;
      bg_ex f = bg_dag_div(d, A[r * n + k], A[k * n + k]);
      for (int c = k; c < n; c++) A[r * n + c] = bg_dag_sub(d, A[r * n + c], bg_dag_mul(d, f, A[k * n + c]));
      b[r] = bg_dag_sub(d, b[r], bg_dag_mul(d, f, b[k]));
    }
  }
  for (int k = n - 1; k >= 0; k--) {
    bg_ex s = b[k];
    for (int c = k + 1; c < n; c++) s = bg_dag_sub(d, s, bg_dag_mul(d, A[k * n + c], b[c]));
    b[k] = bg_dag_div(d, s, A[k * n + k]);
  }
  return bg_dag_failed(d) ? -1 : 0;
}

int bg_dag_reach(const bg_dag *d, const bg_ex *roots, int nroots, unsigned char **flagsp, int **usesp) {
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
  for (int k = 0; k < nroots; k++) fl[roots[k]] |= BG_REACH | BG_ROOT;
  for (int id = n - 1; id >= 0; id--) {
    if (!(fl[id] & BG_REACH)) continue;
    const bg_node *nd = &d->nodes[id];
    bg_ex ops[3] = {nd->a, nd->b, nd->c};
    for (int i = 0; i < op_arities[nd->op]; i++) {
      fl[ops[i]] |= BG_REACH;
      uses[ops[i]]++;
    }
  }
  *flagsp = fl;
  *usesp = uses;
  return n;
}
