/*
** bg_int.h -- the model object: what the public interface (bg.h) is answered from.  Only the
** facade includes it (bg_model.c: building, tables, evaluation; bg_sim.c: simulation,
** equilibrium, modes; bg_print.c: the printers); the stages below see only their own headers.
**
** A bg_model carries one bond graph through the pipeline: its texts (bg_load), the flat graph
** (bg_graph, with causality), the system of equations in the DAG (bg_sys), the checks and
** derived parameters (bg_param), and the tapes it evaluates, with the buffers that let an
** evaluation run without allocating.
*/
#ifndef BG_INT_H
#define BG_INT_H

#include "bg.h"
#include "bg_equil.h"
#include "bg_err.h"
#include "bg_graph.h"
#include "bg_load.h"
#include "bg_param.h"
#include "bg_sys.h"
#include "bg_tape.h"
#include "bg_units.h"

#include <stddef.h>

/* A sparse Jacobian: the tape of its non-zero entries and their (row, column). */
typedef struct {
  bg_tape *t;
  int *i, *j;
  int n;
} bg_jac;

struct bg_model {
  bg_err err;
  bg_units_ref units;
  bg_sources src;            /* the texts and their subsystems */
  bg_graph g;                /* the flat graph, causality, states */
  bg_sys sys;                /* the equations */
  bg_param_checks checks;    /* checks on the parameter values, made on every change */
  bg_derived derived;        /* parameter-only subexpressions hoisted out of the tapes */
  int elaborated, compiled;
  int compile_status;        /* status of a failed bg_model_compile, returned again by later calls */
  /* values set before elaboration (bg_model_set) */
  struct bg_pending { char *name; double value; } *pending; int npending, cappending;
  /* tapes: right-hand side, outputs, input defaults, power sums (on first use) */
  bg_tape *t_rhs, *t_out, *t_in, *t_pow;
  bg_jac jac, bjac, cjac, djac;   /* d xdot/dx, d xdot/du, dy/dx, dy/du, on first use */
  double *work; size_t nwork;     /* registers of the largest tape */
  double *pval;              /* nparams, then the derived parameters */
  double *uval;              /* ninputs */
  double *udef;              /* ninputs: the inputs' default expressions, from t_in */
  int udef_ok;               /* udef holds them for the current parameters (t_in reads no t) */
  double *jbuf; int njbuf;   /* the largest Jacobian tape's output */
  double *wcache;            /* energy weights (bg_model_energy_weights), NULL until needed */
  int wcache_ok;             /* wcache valid for the current parameter values */
  bg_eq_cache *eqcache;      /* equilibrium solver's cache */
};

/* ---- shared by the facade's files (bg_model.c) ------------------------------------------ */

/* BG_EARG without a model, BG_ESTATE (with a message) before it is compiled, else 0. */
int bg_model_ready(bg_model *m);
/* Inputs at time t into m->uval: a value or function set through the API, else the default. */
void bg_model_inputs_at(bg_model *m, double t);
/* A tape of roots[0..n) with the parameter-only parts hoisted; NULL when out of memory. */
bg_tape *bg_model_tape(bg_model *m, const bg_ex *roots, int n);
/* The Jacobian tape of roots with respect to leaves (op, 0..nv), built into *J on first use. */
int bg_model_jac(bg_model *m, bg_jac *J, const bg_ex *roots, int nr, bg_op op, int nv);
/* The dense rows x cols matrix M (column-major) of J at (time, x), inputs as bg_model_inputs_at. */
void bg_model_jac_eval(bg_model *m, const bg_jac *J, int rows, int cols, double time, const double *x, double *M);
/* The tape of the stored energy and the two power sums, built on first use. */
int bg_model_power_tape(bg_model *m);

#endif
