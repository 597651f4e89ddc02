/*
** bg_dag.h -- the expression DAG, the middle of the engine's pipeline.
**
** Every effort, flow, state derivative and output of a compiled bond graph is a node in one
** hash-consed DAG: a node is (op, a, b, c, value, index) and structurally equal nodes are the
** same node, so common subexpressions are shared by construction.  Constructors fold constants
** and apply the algebraic identities that are always exact (x+0, x*1, x*0, --x, ...).  Leaves
** are constants, states x[i], parameters p[i], inputs u[i], time t, and algebraic unknowns z[i]
** (loop-breaking variables that the equation builder eliminates before taping).
**
** Node ids are small non-negative ints; BG_EX_NONE (-1) is returned when allocation fails, and
** every constructor given BG_EX_NONE returns BG_EX_NONE, so a builder may check once at the end
** (bg_dag_failed()).  The DAG owns all its nodes; bg_dag_free() releases everything.
*/
#ifndef BG_DAG_H
#define BG_DAG_H

#include <stddef.h>

typedef int bg_ex;
#define BG_EX_NONE (-1)

/* The op table: name, arity, synopsis.  Leaves have arity 0. */
#define BG_EXPR_OPS(X)                                              \
  X(CONST, 0, "value")                                              \
  X(STATE, 0, "x[index]")                                           \
  X(PARAM, 0, "p[index]")                                           \
  X(INPUT, 0, "u[index]")                                           \
  X(TIME, 0, "t")                                                   \
  X(UNKNOWN, 0, "z[index] (eliminated before taping)")              \
  X(ADD, 2, "a + b")                                                \
  X(SUB, 2, "a - b")                                                \
  X(MUL, 2, "a * b")                                                \
  X(DIV, 2, "a / b")                                                \
  X(POW, 2, "a ^ b")                                                \
  X(NEG, 1, "-a")                                                   \
  X(SIN, 1, "sin(a)")                                               \
  X(COS, 1, "cos(a)")                                               \
  X(TAN, 1, "tan(a)")                                               \
  X(ASIN, 1, "asin(a)")                                             \
  X(ACOS, 1, "acos(a)")                                             \
  X(ATAN, 1, "atan(a)")                                             \
  X(ATAN2, 2, "atan2(a, b)")                                        \
  X(SINH, 1, "sinh(a)")                                             \
  X(COSH, 1, "cosh(a)")                                             \
  X(TANH, 1, "tanh(a)")                                             \
  X(EXP, 1, "exp(a)")                                               \
  X(LOG, 1, "log(a)")                                               \
  X(SQRT, 1, "sqrt(a)")                                             \
  X(ABS, 1, "abs(a)")                                               \
  X(SIGN, 1, "sign(a): -1, 0 or 1")                                 \
  X(STEP, 1, "step(a): 1 if a >= 0 else 0")                         \
  X(MIN, 2, "min(a, b)")                                            \
  X(MAX, 2, "max(a, b)")                                            \
  X(LT, 2, "a < b ? 1 : 0")                                         \
  X(LE, 2, "a <= b ? 1 : 0")                                        \
  X(GT, 2, "a > b ? 1 : 0")                                         \
  X(GE, 2, "a >= b ? 1 : 0")                                        \
  X(IF, 3, "a != 0 ? b : c")

typedef enum {
#define X(name, arity, syn) BG_OP_##name,
  BG_EXPR_OPS(X)
#undef X
  BG_OP__COUNT
} bg_op;

typedef struct bg_dag bg_dag;

/* Node as seen from outside (read-only view). */
typedef struct {
  bg_op op;
  bg_ex a, b, c;   /* operands, BG_EX_NONE when unused */
  double value;    /* CONST */
  int index;       /* STATE, PARAM, INPUT, UNKNOWN */
} bg_node;

bg_dag *bg_dag_new(void);             /* NULL on allocation failure; free with bg_dag_free */
/* Room for n nodes without regrowing (a hint: the DAG grows past it as needed).  -1 when out of
** memory (the DAG is unchanged). */
int bg_dag_reserve(bg_dag *d, int n);
void bg_dag_free(bg_dag *d);          /* accepts NULL */
int bg_dag_failed(const bg_dag *d);   /* nonzero once any allocation has failed */
int bg_dag_size(const bg_dag *d);     /* number of nodes */
const bg_node *bg_dag_node(const bg_dag *d, bg_ex e);
/* The kinds of leaf e depends on: bit (1 << op) for each leaf op below it, in O(1). */
unsigned bg_dag_leaves(const bg_dag *d, bg_ex e);
const char *bg_op_name(bg_op op);     /* "ADD", ... */
int bg_op_arity(bg_op op);
/* The op of a function of the expression language ("sin" ... "max", "if"), BG_OP__COUNT if none. */
bg_op bg_op_function(const char *name);
/* The op of a binary operator as the parser stores it ('+', '-', '*', '/', '^', '<', 'l' for <=,
** '>', 'g' for >=). */
bg_op bg_op_binary(int c);

/* Constructors: hash-consed, constant-folded, simplified.  Operands BG_EX_NONE -> BG_EX_NONE. */
bg_ex bg_dag_const(bg_dag *d, double v);
bg_ex bg_dag_leaf(bg_dag *d, bg_op op, int index);   /* STATE, PARAM, INPUT, UNKNOWN; TIME (index 0) */
bg_ex bg_dag_op(bg_dag *d, bg_op op, bg_ex a, bg_ex b, bg_ex c);  /* unused operands BG_EX_NONE */
bg_ex bg_dag_add(bg_dag *d, bg_ex a, bg_ex b);
bg_ex bg_dag_sub(bg_dag *d, bg_ex a, bg_ex b);
bg_ex bg_dag_mul(bg_dag *d, bg_ex a, bg_ex b);
bg_ex bg_dag_div(bg_dag *d, bg_ex a, bg_ex b);
bg_ex bg_dag_neg(bg_dag *d, bg_ex a);

int bg_dag_is_const(const bg_dag *d, bg_ex e, double *v);  /* 1 and *v if e is a constant */

/* The value of op applied to numbers: the one definition that folding, evaluation and the time
** analysis share (the tape and the C emitter implement the same semantics). */
double bg_dag_apply(bg_op op, double a, double b, double c);

/* MIN and MAX of every evaluator: fmin and fmax with min(-0, +0) = -0 and max(-0, +0) = +0 in
** either order.  The emitted C defines the same two functions. */
double bg_fmin(double a, double b);
double bg_fmax(double a, double b);

/* Symbolic derivative of e with respect to the leaf (op, index); the result is in the same DAG. */
bg_ex bg_dag_diff(bg_dag *d, bg_ex e, bg_op leaf_op, int leaf_index);

/* Replace every leaf (leaf_op, i) for 0 <= i < n by with[i] (BG_EX_NONE in with[] = keep). */
bg_ex bg_dag_subst(bg_dag *d, bg_ex e, bg_op leaf_op, int n, const bg_ex *with);

/* 1 if e depends on no state, input, time or unknown: a function of the parameters alone. */
int bg_dag_params_only(const bg_dag *d, bg_ex e);

/* 1 if e depends on any leaf of kind leaf_op (index < 0) or on that exact leaf. */
int bg_dag_depends(const bg_dag *d, bg_ex e, bg_op leaf_op, int leaf_index);

/* Evaluate by recursion (for parameters and one-off values); leaves read from the arrays
** (NULL arrays read as zeros).  Returns NaN on a domain error, as C's math does. */
double bg_dag_eval(const bg_dag *d, bg_ex e, double t, const double *x, const double *p,
                   const double *u, const double *z);

/* The non-zero entries of the Jacobian of roots[0..nr) with respect to the leaves (op, 0..nv):
** *pe (expressions), *pi (row), *pj (column), column by column; the caller frees the three
** arrays (NULL when *pn = 0 is possible: bg_free accepts it).  0, or -1 when out of memory. */
int bg_dag_jacobian(bg_dag *d, const bg_ex *roots, int nr, bg_op op, int nv, bg_ex **pe, int **pi, int **pj,
                    int *pn);

/* Solve A x = b symbolically (A n x n, row-major node ids; b overwritten by x) by Gaussian
** elimination with the first pivot that is not the constant 0.  0, 1 when a column has no such
** pivot (singular), -1 when out of memory. */
int bg_dag_solve(bg_dag *d, bg_ex *A, bg_ex *b, int n);

/* The nodes reachable from roots[0..nroots), for the back ends (tape, C): *flags (per node up
** to the largest root: BG_REACH, BG_ROOT) and *uses (per node: how many reachable nodes read it
** as an operand), both bg_malloc'd for the caller.  Returns the arrays' length (largest root
** + 1), -1 on failure (an invalid root, or out of memory). */
enum { BG_REACH = 1, BG_ROOT = 2 };
int bg_dag_reach(const bg_dag *d, const bg_ex *roots, int nroots, unsigned char **flags, int **uses);

#endif
