/*
** bg_solve.h -- the solver stage: numerical integration, equilibrium and eigenvalues.
**
** The only module that includes SUNDIALS and LAPACK headers.  It knows nothing of bond graphs:
** it sees a first-order system x' = f(t, x) through callbacks that follow CVODE's contract
** (0 ok, > 0 recoverable: the solver retries with a smaller step, < 0 fatal), with an exact
** dense Jacobian (column-major, J[i + j*n] = d f_i / d x_j) when one is given.
** Errors are written into the caller's buffer err[errlen] as one line that says when (t),
** which states (by name) and why; the return value is 0 on success, negative on failure.
*/
#ifndef BG_SOLVE_H
#define BG_SOLVE_H

#include <stddef.h>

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
} bg_solver_opts;

typedef struct {
  long steps, rhs_evals, jac_evals, lin_setups, err_test_fails, nonlin_iters;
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

/* Solve f(t, x) = 0 for x (x: initial guess in, solution out) with KINSOL (Newton with line
** search, dense, jac if given); when the Jacobian is singular (free rigid-body motions, which
** equilibria of bond graphs often have) fall back to minimum-norm Newton steps (LAPACK dgelsd).
** Converged when max |f_i| <= ftol (default 1e-9 when <= 0). */
int bg_ode_equilibrium(const bg_ode *ode, double t, double *x, double ftol, char *err, size_t errlen);

/* The same, keeping the linear invariants of the system: where the Jacobian at the initial
** guess is singular, its left null vectors c (c^T f = 0 for all x: dependent storage, conserved
** momenta) fix c^T x at its initial value, so the equilibrium is the one the dynamics reach from
** x.  scale[n] (may be NULL) are positive state weights (sqrt of the energy Hessian's diagonal)
** that make the rank decision scale-free.  Needs ode->jac.
** cache (may be NULL; from bg_eq_cache_new) keeps the null space and the pseudo-inverse of the
** step matrix between calls: when the Jacobian is unchanged (a linear model solved for many
** inputs, as on a K&C rig) a Newton step is one matrix-vector product. */
typedef struct bg_eq_cache bg_eq_cache;
bg_eq_cache *bg_eq_cache_new(int n);        /* NULL when out of memory */
void bg_eq_cache_free(bg_eq_cache **c);     /* accepts NULL; clears *c */
int bg_ode_equilibrium_scaled(const bg_ode *ode, double t, double *x, const double *scale, double ftol,
                              bg_eq_cache *cache, char *err, size_t errlen);

/* Eigenvalues of the real n x n column-major matrix A (LAPACK dgeev); A is not modified.
** re[n], im[n] receive the eigenvalues sorted by increasing |lambda|, conjugate pairs adjacent
** with the positive imaginary part first.  If vr is not NULL it receives the right eigenvectors
** (n x n column-major, LAPACK's packing for complex pairs) in the same order. */
int bg_eigen(int n, const double *A, double *re, double *im, double *vr, char *err, size_t errlen);

/* Solve the dense linear system A x = b (A n x n column-major, not modified; b overwritten by
** x).  Singular or rank-deficient A: minimum-norm least-squares solution; *rank receives the
** numerical rank (rcond 1e-12) when rank is not NULL.  Returns 0, or negative on failure. */
int bg_linsolve(int n, const double *A, double *b, int *rank, char *err, size_t errlen);

#endif
