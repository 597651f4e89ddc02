/*
** bg_solve.h -- the solver stage: numerical integration (CVODE) and Newton's method (KINSOL); the
** equilibria of singular systems, eigenvalues and dense solves are bg_equil.h.
**
** The only module that includes SUNDIALS headers.  It knows nothing of bond graphs:
** it sees a first-order system x' = f(t, x) through callbacks that follow CVODE's contract
** (0 ok, > 0 recoverable: the solver retries with a smaller step, < 0 fatal), with an exact
** dense Jacobian (column-major, J[i + j*n] = d f_i / d x_j) when one is given.
** Errors are written into the caller's buffer err[errlen] as one line that says when (t),
** which states (by name) and why; the return value is 0 on success, negative on failure.
*/
#ifndef BG_SOLVE_H
#define BG_SOLVE_H

#include <stddef.h>

#include "bg_err.h"

typedef struct {
  int n;                                                 /* number of states */
  int (*rhs)(double t, const double *x, double *xdot, void *ud);
  int (*jac)(double t, const double *x, double *J, void *ud);   /* may be NULL: CVODE's own DQ */
  void *ud;
  const char *const *state_names;                        /* n names, for messages; may be NULL */
} bg_ode;

typedef struct {
  double rtol;        /* default 1e-8 when <= 0 */
  double atol;        /* default 1e-10 when <= 0 (scalar absolute tolerance) */
  double h_max;       /* maximum step, 0 = unlimited */
  long max_steps;     /* per output interval, default 100000 when <= 0; with h_max the interval's
                      ** length / h_max more */
  int max_order;      /* BDF order limit 1..5, default 5 when <= 0 */
  const double *breaks;  /* nbreaks times (any order) at which the right-hand side jumps or has a
                         ** kink: the integration stops at each one inside a run and restarts
                         ** after it, so no step crosses it; copied by the integrator */
  int nbreaks;
  int stab_lim_det;   /* nonzero: CVODE's stability-limit detection (CVodeSetStabLimDet) */
} bg_solver_opts;

typedef struct {
  long steps, rhs_evals, jac_evals, lin_setups, err_test_fails, nonlin_iters;
  long stab_order_reds;   /* order reductions by stability-limit detection (opts.stab_lim_det) */
} bg_solver_stats;

/* Called at t0 and at each output time t0 + k*dt_out (and at t_end); nonzero stops the run
** (and is returned by bg_ode_simulate). */
typedef int (*bg_output_fn)(double t, const double *x, void *ud);

/* Integrate from (t0, x) to t_end with CVODE (BDF, dense direct linear solver, jac if given).
** x holds x(t0) on entry and x(t_end) on return.  dt_out <= 0 means outputs at t0 and t_end
** only.  The run is integrated piecewise between the breakpoints of opts (a stop time at each,
** a restart after it); stats, which may be NULL, count all the pieces. */
int bg_ode_simulate(const bg_ode *ode, const bg_solver_opts *opts, double t0, double *x,
                    double t_end, double dt_out, bg_output_fn out, void *out_ud,
                    bg_solver_stats *stats, char *err, size_t errlen);

/* A reusable integrator for many short runs of the same system (no allocation per run). */
typedef struct bg_integrator bg_integrator;
bg_integrator *bg_integrator_new(const bg_ode *ode, const bg_solver_opts *opts);  /* NULL on failure */
void bg_integrator_free(bg_integrator **ip);          /* accepts NULL and *ip == NULL; clears *ip */
int bg_integrator_run(bg_integrator *it, double t0, double *x, double t_end, double dt_out,
                      bg_output_fn out, void *out_ud, bg_solver_stats *stats, char *err,
                      size_t errlen);

/* Newton's method with line search (KINSOL, dense, ode->jac if given) from x: x receives
** KINSOL's last iterate when it is finite.  0 when KINSOL reports convergence to ftol, BG_ESOLVER
** when it fails, BG_ENOMEM when its objects cannot be made.  The caller checks the answer. */
int bg_ode_kinsol(const bg_ode *ode, double t, double *x, double ftol);

/* ---- for the solvers' messages ---------------------------------------------------------- */

/* 0, or BG_EARG with the reason in err: no system, no right-hand side, no states. */
int bg_ode_check(const bg_ode *ode, char *err, size_t errlen);
/* The first entry of v[0..n) that is not finite, -1 if none. */
int bg_ode_nonfinite(const double *v, int n);
/* Indices of the (up to) k largest values of score[0..n), largest first; NaN ranks highest, zero
** scores are not listed.  Returns how many were found. */
int bg_ode_top(const double *score, int n, int k, int *idx);
/* State i's name (or "x[i]") onto the message. */
void bg_ode_state_name(bg_msg *m, const bg_ode *ode, int i);

#endif
