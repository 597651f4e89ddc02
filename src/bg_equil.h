/*
** bg_equil.h -- the solver stage's dense linear algebra (LAPACK): equilibria, including those of
** systems with dependent storage, eigenvalues and linear solves.  Errors are written into the
** caller's buffer err[errlen] as one line; the return value is 0 or negative.
*/
#ifndef BG_EQUIL_H
#define BG_EQUIL_H

#include <stddef.h>

#include "bg_solve.h"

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
