/*
** bg_eqn.h -- equations, bond by bond: the effort and the flow of every bond as expressions in
** the DAG, built on demand from the causal graph (the fifth stage, with bg_sys).
**
** A bg_eqb is one build: it memoizes each bond's effort and flow, converts expression trees in
** their scope (a law, a modulus, an output), and carries the algebraic unknowns that bg_sys
** numbers and eliminates.  Every call returns BG_EX_NONE once the build has failed; the first
** failure's status is kept in status, its message in err.
*/
#ifndef BG_EQN_H
#define BG_EQN_H

#include "bg_dag.h"
#include "bg_err.h"
#include "bg_graph.h"
#include "bg_param.h"

/* What an expression may use: numbers and parameters (initial values), also t (an input's
** default), anything the graph senses (laws, moduli, outputs, signals), or the element's own
** state and parameters (a stored energy). */
typedef enum { BG_CONV_PARAM, BG_CONV_TIME, BG_CONV_SIGNAL, BG_CONV_ENERGY } bg_conv_mode;

typedef struct {
  bg_graph *g;
  bg_dag *d;
  bg_err *err;
  bg_param_checks *checks;   /* value checks found while building (field symmetry, moduli) */
  double *pval;              /* the parameters' values, for those checks */
  bg_ex *e_memo, *f_memo;    /* per bond, BG_EX_NONE until built */
  char *e_busy, *f_busy;     /* per bond: being built (a second visit is an algebraic loop) */
  bg_ex *modulus;            /* per node: TF/GY modulus, linear law parameter, or stored energy */
  bg_ex *sig_memo;           /* per signal, BG_EX_NONE until converted */
  char *sig_busy;            /* per signal: being converted (a second visit is a cycle) */
  int depth;                 /* recursion depth of the bond walk along a causal path */
  int nz;                    /* algebraic unknowns */
  int *zbond;                /* bond of unknown k */
  int *znode;                /* element of unknown k in derivative causality, -1 for a loop */
  int status;
} bg_eqb;

/* Start a build over g into d (d may be NULL: the start then fails); 0 or BG_ENOMEM.  Every
** build is ended with bg_eqn_end, which frees what bg_eqn_begin made. */
int bg_eqn_begin(bg_eqb *E, bg_graph *g, bg_dag *d, bg_param_checks *checks, bg_err *err);
void bg_eqn_end(bg_eqb *E);
/* Record the build's failure (the first one is kept); returns its status. */
int bg_eqn_fail(bg_eqb *E, int status, const bg_loc *loc, const char *fmt, ...) BG_PRINTF(4, 5);

/* The effort and flow of bond b, built by the node that sets each. */
bg_ex bg_eqn_effort(bg_eqb *E, int b);
bg_ex bg_eqn_flow(bg_eqb *E, int b);
/* The effort / flow that node n sets on its bond b (not memoized: a loop unknown's residual). */
bg_ex bg_eqn_effort_by(bg_eqb *E, int n, int b);
bg_ex bg_eqn_flow_by(bg_eqb *E, int n, int b);
/* Node n's law: its modulus (var 0, memoized), or its nonlinear law with its own variable var
** ('p', 'q', 'f') standing for var_ex. */
bg_ex bg_eqn_law(bg_eqb *E, int n, char var, bg_ex var_ex);
/* The stored energy of node n with an energy-form law (law 'E'), of its own states alone. */
bg_ex bg_eqn_energy(bg_eqb *E, int n);
/* An I-field's flow at port (1-based): M^-1 p, solved symbolically. */
bg_ex bg_eqn_ifield_flow(bg_eqb *E, int n, int port);
/* Convert an expression in scope s (what names it in messages: "output 'y'"). */
bg_ex bg_eqn_convert(bg_eqb *E, const bg_ax *a, bg_scope *s, bg_conv_mode mode, const char *what);
/* Refuse node n in derivative causality (not reducible); BG_EX_NONE. */
bg_ex bg_eqn_deriv_refused(bg_eqb *E, int n);
/* Check every C- and I-field's matrix for symmetry (by value: a check kept in E->checks). */
int bg_eqn_fields(bg_eqb *E);
/* Solve A x = b symbolically (bg_dag_solve); a singular A is refused as what, at loc. */
int bg_eqn_solve(bg_eqb *E, bg_ex *A, bg_ex *b, int n, const bg_loc *loc, const char *what);

/* sigma of bond b seen from node n at port: +1 when the bond has the element's standard
** orientation, -1 otherwise; e times sigma. */
double bg_eqn_sigma(const bg_graph *g, int b, int n, int port);
bg_ex bg_eqn_sgn(bg_eqb *E, double s, bg_ex e);

#endif
