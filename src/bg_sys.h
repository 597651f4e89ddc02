/*
** bg_sys.h -- the system of equations: the causal graph -> state derivatives, outputs, input
** defaults, initial values and the power sums, as expressions in one DAG (the fifth stage, with
** bg_eqn, which builds them bond by bond).
**
** Algebraic unknowns (loops, storage reduced from derivative causality) are eliminated before
** the system is handed on, so every expression here is one of states, parameters, inputs and t.
*/
#ifndef BG_SYS_H
#define BG_SYS_H

#include "bg_dag.h"
#include "bg_err.h"
#include "bg_graph.h"
#include "bg_param.h"

typedef struct {
  bg_dag *dag;
  bg_ex *xdot;               /* nx */
  bg_ex *yex;                /* noutputs */
  bg_ex *uex;                /* ninputs: default expressions */
  bg_ex *x0ex;               /* nx: initial values */
  bg_ex e_stored, p_diss, p_src;
  int linear_energy;         /* stored energy has a closed form */
  int nz;                    /* algebraic unknowns eliminated (loops and reduced storage) */
} bg_sys;

/* Build S (zeroed) from the causal graph g; field-symmetry checks by value go to checks.
** 0 or a status, the message in err.  S is freed with bg_sys_free either way. */
int bg_sys_build(bg_sys *S, bg_graph *g, bg_param_checks *checks, bg_err *err);
void bg_sys_free(bg_sys *S);

#endif
