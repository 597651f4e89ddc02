/*
** bg_param.h -- parameters: their values, the checks on them, and the expressions of parameters
** alone that are hoisted out of the tapes.
**
** Values: every parameter's expression is evaluated in its scope, in dependency order (a
** program's override is kept), each time a parameter changes.  Checks: what must hold of the
** values for the equations to mean what they say (a C- or I-field's matrix symmetric when its
** entries are parameters, a linear storage element's modulus not negative), tested when the
** model is compiled and again on every change.
** Derived parameters: a subexpression of parameters alone becomes a PARAM leaf past the model's
** own (nparams + k), computed once per change of the parameters instead of at every evaluation
** of a tape; a division by one becomes a product with its hoisted reciprocal.  The DAG keeps the
** original expressions (printing, C); only the tapes see the rewritten ones.
*/
#ifndef BG_PARAM_H
#define BG_PARAM_H

#include "bg_dag.h"
#include "bg_err.h"
#include "bg_graph.h"
#include "bg_map.h"

/* ---- values ------------------------------------------------------------------------------ */

/* Evaluate every parameter of g that the program has not overridden: 0, or a status (a name
** that is not a parameter, a cycle, a value that is not finite) with the message in err. */
int bg_param_evaluate(bg_graph *g, bg_err *err);

/* ---- checks ------------------------------------------------------------------------------ */

/* A check on parameter values: the field at node whose matrix K[n*n] (row-major) has entries of
** parameters alone that must be symmetric, or (K NULL) the modulus e of a linear inertia or
** compliance at node, which must not be negative. */
typedef struct {
  int node;
  bg_ex *K;
  bg_ex e;
} bg_param_check;

typedef struct {
  bg_param_check *v;
  int n, cap;
} bg_param_checks;

/* Test the field at node (matrix K, owned by the list from now on, also on failure) with the
** values p, and keep the check: 0, BG_EMODEL at the entry that fails, or BG_ENOMEM. */
int bg_param_check_field(bg_param_checks *c, const bg_graph *g, const bg_dag *d, int node, bg_ex *K,
                         const double *p, bg_err *err);
/* Test the modulus e (parameters alone) of the linear I or C at node with the values p, and keep
** the check: 0, BG_EVALUE at the element when it is negative (a mass, stiffness or compliance below
** zero: negative stored energy; k = 0, a free integrator, is allowed), or BG_ENOMEM. */
int bg_param_check_modulus(bg_param_checks *c, const bg_graph *g, const bg_dag *d, int node, bg_ex e,
                           const double *p, bg_err *err);
/* The message refusing field node's matrix: entry (j, i) is not the mirror of (i, j) for the
** reason why.  Returns BG_EMODEL. */
int bg_param_field_error(const bg_graph *g, int node, int i, int j, const char *why, bg_err *err);
/* Every kept check with the values p: 0, or the first failure's status and message. */
int bg_param_check_all(const bg_param_checks *c, const bg_graph *g, const bg_dag *d, const double *p, bg_err *err);
void bg_param_checks_free(bg_param_checks *c);

/* ---- derived parameters ------------------------------------------------------------------ */

typedef struct {
  bg_ex *expr; int n, cap;   /* derived parameter k stands for expr[k] */
  bg_map index;              /* of expr by node id */
  int stale;                 /* index lost to a failed allocation: rebuilt before the next use */
  bg_ex *memo; int nmemo;    /* per DAG node: its hoisted form, BG_EX_NONE unknown */
} bg_derived;

/* out[i] = in[i] with its parameter-only subexpressions hoisted; *pval (nparams own values,
** then the derived ones) grows for the new derived parameters and gets their values.
** 0, or BG_ENOMEM (nothing new is kept). */
int bg_param_hoist(bg_derived *dv, bg_dag *d, int nparams, const bg_ex *in, int n, bg_ex *out, double **pval);
/* The derived parameters' values into pval[nparams ...] from the own ones in pval[0..nparams). */
void bg_param_derive(const bg_derived *dv, const bg_dag *d, int nparams, double *pval);
void bg_param_derived_free(bg_derived *dv);

#endif
