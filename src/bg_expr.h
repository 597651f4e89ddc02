/*
** bg_expr.h -- the expression DAG, the middle of the engine's pipeline.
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
#ifndef BG_EXPR_H
#define BG_EXPR_H

#include <stdio.h>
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

/* Names for leaves when printing: return the printable name of leaf (op, index). */
typedef const char *(*bg_leaf_namer)(void *ud, bg_op op, int index);

typedef enum { BG_STYLE_PLAIN, BG_STYLE_LATEX, BG_STYLE_C } bg_print_style;

bg_dag *bg_dag_new(void);             /* NULL on allocation failure; free with bg_dag_free */
/* Room for n nodes without regrowing (a hint: the DAG grows past it as needed).  -1 when out of
** memory (the DAG is unchanged). */
int bg_dag_reserve(bg_dag *d, int n);
void bg_dag_free(bg_dag *d);          /* accepts NULL */
int bg_dag_failed(const bg_dag *d);   /* nonzero once any allocation has failed */
int bg_dag_size(const bg_dag *d);     /* number of nodes */
const bg_node *bg_dag_node(const bg_dag *d, bg_ex e);
const char *bg_op_name(bg_op op);     /* "ADD", ... */
int bg_op_arity(bg_op op);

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

/* MIN and MAX of every evaluator: fmin and fmax with min(-0, +0) = -0 and max(-0, +0) = +0 in
** either order.  The emitted C defines the same two functions. */
double bg_fmin(double a, double b);
double bg_fmax(double a, double b);

/* Symbolic derivative of e with respect to the leaf (op, index); the result is in the same DAG. */
bg_ex bg_dag_diff(bg_dag *d, bg_ex e, bg_op leaf_op, int leaf_index);

/* Replace every leaf (leaf_op, i) for 0 <= i < n by with[i] (BG_EX_NONE in with[] = keep). */
bg_ex bg_dag_subst(bg_dag *d, bg_ex e, bg_op leaf_op, int n, const bg_ex *with);

/* 1 if e depends on any leaf of kind leaf_op (index < 0) or on that exact leaf. */
int bg_dag_depends(const bg_dag *d, bg_ex e, bg_op leaf_op, int leaf_index);

/* Evaluate by recursion (for parameters and one-off values); leaves read from the arrays
** (NULL arrays read as zeros).  Returns NaN on a domain error, as C's math does. */
double bg_dag_eval(const bg_dag *d, bg_ex e, double t, const double *x, const double *p,
                   const double *u, const double *z);

/* ---- where a function of time stops being smooth -----------------------------------------
** bg_dag_time_breaks reads roots[0..n) as functions of t, with the parameters and inputs as the
** view says, and finds
**  - the breakpoints: the times in (t0, t1) at which a non-smooth op switches (step, sign, abs,
**    min, max, the comparisons, the condition of if, and sqrt or a fractional power at 0)
**    wherever its switching argument (the operand, or a - b) is affine in t with coefficients
**    that are numbers: a + b t with b != 0 crosses zero at -a/b;
**  - the time scale: the shortest 1/|b| over the affine arguments (a + b t) under a smooth op
**    that is not a polynomial (sin, exp, tanh, a division by a function of t, ...: the time over
**    which such a term changes by order one), and under a switching argument that is some other
**    function of t, whose crossings are not found.  HUGE_VAL when there is none.
** A part that depends on a state, or on an input the view marks as opaque, gives neither (a
** switch there is a state event, or unknown).  Nothing is added to the DAG. */
typedef struct {
  const double *p;      /* PARAM leaf values */
  int nu;               /* INPUT leaves 0..nu */
  const bg_ex *u_ex;    /* per input: an expression of t and parameters it stands for, or BG_EX_NONE */
  const double *u_val;  /* per input without one: its constant value, NaN for an opaque function of t */
  double t0, t1;        /* the interval the breakpoints are wanted in */
} bg_time_view;

/* *br (unsorted, may repeat; bg_malloc'd, the caller frees it, NULL when *nbr = 0), *nbr and
** *scale receive the answer; used (nu bytes, may be NULL) gets 1 for every input reached.
** Returns 0, or -1 when out of memory (nothing to free). */
int bg_dag_time_breaks(const bg_dag *d, const bg_ex *roots, int n, const bg_time_view *v,
                       double **br, int *nbr, double *scale, unsigned char *used);

/* Print e as an infix expression with minimal parentheses.  Returns the number of characters
** written (as fprintf). */
int bg_dag_print(const bg_dag *d, bg_ex e, FILE *out, bg_print_style style, bg_leaf_namer namer,
                 void *ud);

/* As bg_dag_print, but every node other than e itself for which cut(cut_ud, node) returns a
** name is printed as that name (the C emitter's locals); cut may return a static buffer. */
typedef const char *(*bg_node_cut)(void *cut_ud, bg_ex e);
int bg_dag_print_cut(const bg_dag *d, bg_ex e, FILE *out, bg_print_style style,
                     bg_leaf_namer namer, void *ud, bg_node_cut cut, void *cut_ud);

/* ---- the tape: the DAG flattened into instructions, evaluated without allocating ------------ */

typedef struct bg_tape bg_tape;

/* Compile the nodes reachable from roots[0..nroots) into a tape whose evaluation writes
** out[k] = value of roots[k].  The tape keeps no pointer into the DAG.  NULL on failure
** (allocation, or an UNKNOWN leaf).  Free with bg_tape_free. */
bg_tape *bg_tape_compile(const bg_dag *d, const bg_ex *roots, int nroots);
void bg_tape_free(bg_tape *t);            /* accepts NULL */
int bg_tape_nroots(const bg_tape *t);
int bg_tape_ninstr(const bg_tape *t);
size_t bg_tape_work_size(const bg_tape *t);   /* doubles of scratch bg_tape_eval needs */

/* Evaluate: returns 0.  work must hold bg_tape_work_size() doubles; out must not overlap x, p,
** u or work (later steps read earlier roots back from out).  A tape, like a model, is evaluated
** by one thread at a time. */
int bg_tape_eval(const bg_tape *t, double time, const double *x, const double *p, const double *u,
                 double *work, double *out);

int bg_tape_reads_time(const bg_tape *t);   /* whether any value depends on t */

/* Human-readable listing of the tape (one instruction a line: "r12 = r3 * r7"). */
void bg_tape_explain(const bg_tape *t, FILE *out, bg_leaf_namer namer, void *ud);

/* Straight-line C for the same roots:
**   int FUNC(double t, const double *x, const double *p, const double *u, double *out)
** with one local per shared node, returns 0.  namer gives comments for leaves (may be NULL). */
int bg_emit_c_function(const bg_dag *d, const bg_ex *roots, int nroots, const char *func,
                       FILE *out, bg_leaf_namer namer, void *ud);

#endif
