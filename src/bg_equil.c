/*
** bg_equil.c -- the solver stage's LAPACK part: equilibria, eigenvalues and dense linear solves
** (see bg_equil.h; the SUNDIALS part is bg_solve.c).
**
** This is the only file that sees LAPACK.  Equilibria: KINSOL (Newton with line search,
** bg_ode_kinsol) when the Jacobian at the guess has full rank, otherwise -- or when KINSOL fails
** -- a damped Newton iteration whose steps are minimum-norm least-squares solutions (dgelsd),
** which walks along the free directions of a singular Jacobian instead of failing on them; and
** the invariant-keeping Newton iteration for systems with dependent storage (below).  LAPACK
** workspaces are sized by a query and taken from bg_malloc.
*/
#include "bg_equil.h"

#include "bg.h"
#include "bg_err.h"
#include "bg_mem.h"

#include <float.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

#include <lapacke.h>

#define RCOND 1e-12           /* relative singular-value cut-off for rank and min-norm solves */
#define EQ_MAX_ITERS 100      /* damped min-norm Newton iterations */
#define TWO_PI 6.283185307179586476925286766559

/* ---- least squares (dgelsd) ---------------------------------------------------------- */

/* Workspace for minimum-norm solves of one n x n system, sized once by a LAPACK query. */
typedef struct {
  int n;
  double *a, *s, *work;
  lapack_int *iwork;
  lapack_int lwork;
} lsq_ws;

static void lsq_free(lsq_ws *w) {
  bg_free(w->a);
  bg_free(w->s);
  bg_free(w->work);
  bg_free(w->iwork);
  memset(w, 0, sizeof *w);
}

static int lsq_alloc(lsq_ws *w, int n) {
  double qwork = 0, dummy = 0;
  lapack_int qiwork = 0, rank = 0, liwork, nlvl = 1, info;
  memset(w, 0, sizeof *w);
  w->n = n;
  info = LAPACKE_dgelsd_work(LAPACK_COL_MAJOR, n, n, 1, &dummy, n, &dummy, n, &dummy, RCOND,
                             &rank, &qwork, -1, &qiwork);
  if (info != 0) return BG_ESOLVER;
  while ((n >> nlvl) > 26) nlvl++;  /* nlvl >= log2(n / (smlsiz + 1)) + 1, smlsiz = 25 */
  nlvl++;
  liwork = 3 * n * nlvl + 11 * n + 1;
  if (qiwork > liwork) liwork = qiwork;
  w->lwork = (lapack_int)qwork + 1;
  w->a = bg_malloc((size_t)n * (size_t)n * sizeof *w->a);
  w->s = bg_malloc((size_t)n * sizeof *w->s);
  w->work = bg_malloc((size_t)w->lwork * sizeof *w->work);
  w->iwork = bg_malloc((size_t)liwork * sizeof *w->iwork);
  if (!w->a || !w->s || !w->work || !w->iwork) {
    lsq_free(w);
    return BG_ENOMEM;
  }
  return 0;
}

/* b <- minimum-norm least-squares solution of A x = b (A not modified).  Returns LAPACK's
** info (0 ok, > 0: the SVD did not converge). */
static int lsq_solve(lsq_ws *w, const double *A, double *b, int *rank) {
  lapack_int r = 0, info;
  int n = w->n;
  memcpy(w->a, A, (size_t)n * (size_t)n * sizeof *A);
  info = LAPACKE_dgelsd_work(LAPACK_COL_MAJOR, n, n, 1, w->a, n, b, n, w->s, RCOND, &r, w->work,
                             w->lwork, w->iwork);
  if (rank) *rank = (int)r;
  return (int)info;
}

int bg_linsolve(int n, const double *A, double *b, int *rank, char *err, size_t errlen) {
  lsq_ws w;
  int rc, bad;
  if (err && errlen) err[0] = 0;
  if (n < 0 || (n > 0 && (!A || !b))) {
    bg_strf(err, errlen, "invalid argument to the linear solver");
    return BG_EARG;
  }
  if (n == 0) {
    if (rank) *rank = 0;
    return 0;
  }
  if ((bad = bg_ode_nonfinite(A, n * n)) >= 0) {
    bg_strf(err, errlen, "matrix entry (%d, %d) is not finite", bad % n, bad / n);
    return BG_EARG;
  }
  if ((bad = bg_ode_nonfinite(b, n)) >= 0) {
    bg_strf(err, errlen, "right-hand side entry %d is not finite", bad);
    return BG_EARG;
  }
  if ((rc = lsq_alloc(&w, n)) != 0) {
    bg_strf(err, errlen, rc == BG_ENOMEM ? "out of memory in the linear solver"
                                         : "LAPACK workspace query failed");
    return rc;
  }
  rc = lsq_solve(&w, A, b, rank);
  lsq_free(&w);
  if (rc != 0) {
    bg_strf(err, errlen, "linear solve failed: the singular value decomposition did not converge");
    return BG_ESOLVER;
  }
  return 0;
}

/* ---- equilibrium --------------------------------------------------------------------- */

typedef struct {
  const bg_ode *ode;
  double t;
  int rc;         /* last nonzero rhs return */
  int bad_state;  /* last state with a non-finite derivative, -1 if none */
} eq_ctx;

static int eq_f(eq_ctx *e, const double *x, double *f) {
  int rc = e->ode->rhs(e->t, x, f, e->ode->ud);
  e->rc = 0;
  e->bad_state = -1;
  if (rc == 0) {
    int bad = bg_ode_nonfinite(f, e->ode->n);
    if (bad < 0) return 0;
    e->bad_state = bad;
    rc = 1;
  }
  e->rc = rc;
  return rc;
}

/* J at x with f = f(x): the user's Jacobian or forward differences.  fx is scratch. */
static int eq_jac(eq_ctx *e, double *x, const double *f, double *J, double *fx) {
  int n = e->ode->n, rc;
  if (e->ode->jac) {
    memset(J, 0, (size_t)n * (size_t)n * sizeof *J);
    rc = e->ode->jac(e->t, x, J, e->ode->ud);
    if (rc != 0) return rc;
    return bg_ode_nonfinite(J, n * n) >= 0 ? 1 : 0;
  }
  for (int j = 0; j < n; j++) {
    double xj = x[j], h = sqrt(DBL_EPSILON) * fmax(fabs(xj), 1.0);
    volatile double xh = xj + h;  /* the step actually taken */
    x[j] = xh;
    h = xh - xj;
    rc = eq_f(e, x, fx);
    x[j] = xj;
    if (rc != 0) return rc;
    for (int i = 0; i < n; i++) J[(size_t)i + (size_t)j * (size_t)n] = (fx[i] - f[i]) / h;
  }
  return 0;
}

static double max_abs(const double *v, int n) {
  double m = 0;
  for (int i = 0; i < n; i++) m = fmax(m, fabs(v[i]));
  return m;
}

static double norm2(const double *v, int n) {
  double s = 0;
  for (int i = 0; i < n; i++) s += v[i] * v[i];
  return sqrt(s);
}

/* The failure line; f (residuals, may be NULL) and score[n] (scratch). */
static void eq_report(const eq_ctx *e, const double *f, double *score, const char *why, char *err,
                      size_t errlen) {
  bg_msg m;
  int idx[3], k, n = e->ode->n;
  bg_msg_init(&m, err, errlen);
  bg_msg_add(&m, "no equilibrium found at t = %.9g: %s", e->t, why);
  if (e->rc < 0)
    bg_msg_add(&m, " (the right-hand side returned %d)", e->rc);
  else if (e->rc > 0 && e->bad_state >= 0) {
    bg_msg_add(&m, " (the derivative of state ");
    bg_ode_state_name(&m, e->ode, e->bad_state);
    bg_msg_add(&m, " is not finite)");
  }
  if (!f) return;
  for (int i = 0; i < n; i++) score[i] = fabs(f[i]);
  k = bg_ode_top(score, n, 3, idx);
  if (k > 0) {
    bg_msg_add(&m, "; largest residual%s in state%s ", k > 1 ? "s" : "", k > 1 ? "s" : "");
    for (int j = 0; j < k; j++) {
      if (j) bg_msg_add(&m, ", ");
      bg_ode_state_name(&m, e->ode, idx[j]);
      bg_msg_add(&m, " (%.3g)", f[idx[j]]);
    }
  }
}

/* Damped Newton with minimum-norm least-squares steps from (x, f = f(x)), scratch J, dx, xt, ft:
** NULL when the residual is below ftol, else why not; *rcp receives the status of the last
** right-hand side or Jacobian evaluation. */
static const char *minnorm_newton(eq_ctx *e, lsq_ws *w, double ftol, double *x, double *f, double *J, double *dx,
                                  double *xt, double *ft, int *rcp) {
  int n = e->ode->n, rank = 0, rc = *rcp;
  for (int iter = 0; iter < EQ_MAX_ITERS; iter++) {
    double fn = norm2(f, n), lambda = 1.0;
    int accepted = 0;
    if (max_abs(f, n) <= ftol) return NULL;
    if ((rc = eq_jac(e, x, f, J, ft)) != 0) {
      *rcp = rc;
      return "the Jacobian cannot be evaluated";
    }
    for (int i = 0; i < n; i++) dx[i] = -f[i];
    if (lsq_solve(w, J, dx, &rank) != 0) {
      *rcp = rc;
      return "the singular value decomposition of the Jacobian did not converge";
    }
    for (int ls = 0; ls < 40 && !accepted; ls++, lambda *= 0.5) {
      for (int i = 0; i < n; i++) xt[i] = x[i] + lambda * dx[i];
      rc = eq_f(e, xt, ft);
      if (rc < 0) {
        *rcp = rc;
        return "the right-hand side failed";
      }
      if (rc == 0 && (norm2(ft, n) <= (1.0 - 1e-4 * lambda) * fn || max_abs(ft, n) <= ftol))
        accepted = 1;
    }
    if (!accepted) {
      *rcp = rc;
      return rank < n ? "the residual cannot be reduced (the Jacobian is singular and the "
                        "system may have no equilibrium)"
                      : "the residual cannot be reduced";
    }
    memcpy(x, xt, (size_t)n * sizeof *x);
    memcpy(f, ft, (size_t)n * sizeof *f);
  }
  *rcp = rc;
  return max_abs(f, n) <= ftol ? NULL : "no convergence within the iteration limit";
}

int bg_ode_equilibrium(const bg_ode *ode, double t, double *x, double ftol, char *err,
                       size_t errlen) {
  eq_ctx e;
  lsq_ws w;
  int n, rc, rank = 0, bad, have_f = 0;
  double *mem, *f, *ft, *xt, *dx, *J, *x0;
  const char *why = NULL;
  if (err && errlen) err[0] = 0;
  if ((rc = bg_ode_check(ode, err, errlen)) != 0) return rc;
  if (!x || !isfinite(t)) {
    bg_strf(err, errlen, "invalid argument: %s", !x ? "no state vector" : "time is not finite");
    return BG_EARG;
  }
  n = ode->n;
  if ((bad = bg_ode_nonfinite(x, n)) >= 0) {
    bg_msg m;
    bg_msg_init(&m, err, errlen);
    bg_msg_add(&m, "initial guess for state ");
    bg_ode_state_name(&m, ode, bad);
    bg_msg_add(&m, " is not finite (%g)", x[bad]);
    return BG_EARG;
  }
  if (!(ftol > 0)) ftol = 1e-9;
  e.ode = ode;
  e.t = t;
  e.rc = 0;
  e.bad_state = -1;

  mem = bg_malloc(((size_t)n * (size_t)n + 5 * (size_t)n) * sizeof *mem);
  if (!mem) {
    bg_strf(err, errlen, "out of memory in the equilibrium solver");
    return BG_ENOMEM;
  }
  if ((rc = lsq_alloc(&w, n)) != 0) {
    bg_free(mem);
    bg_strf(err, errlen, rc == BG_ENOMEM ? "out of memory in the equilibrium solver"
                                         : "LAPACK workspace query failed");
    return rc;
  }
  J = mem;
  f = J + (size_t)n * (size_t)n;
  ft = f + n;
  xt = ft + n;
  dx = xt + n;
  x0 = dx + n;
  memcpy(x0, x, (size_t)n * sizeof *x);

  if (eq_f(&e, x, f) != 0) {
    why = "the right-hand side cannot be evaluated at the initial guess";
    goto fail;
  }
  have_f = 1;
  if (max_abs(f, n) <= ftol) goto ok;
  if (eq_jac(&e, x, f, J, ft) != 0) {
    why = "the Jacobian cannot be evaluated at the initial guess";
    goto fail;
  }
  memcpy(dx, f, (size_t)n * sizeof *f);
  if (lsq_solve(&w, J, dx, &rank) != 0) rank = 0;

  if (rank == n) {
    /* Regular Jacobian: KINSOL, verified by our own residual test. */
    memcpy(xt, x, (size_t)n * sizeof *x);
    rc = bg_ode_kinsol(ode, t, xt, ftol);
    if (rc == BG_ENOMEM) {
      why = "out of memory in KINSOL";
      goto fail;
    }
    if (eq_f(&e, xt, ft) == 0) {
      if (max_abs(ft, n) <= ftol) {
        memcpy(x, xt, (size_t)n * sizeof *x);
        goto ok;
      }
      if (norm2(ft, n) < norm2(f, n)) {  /* keep KINSOL's progress */
        memcpy(x, xt, (size_t)n * sizeof *x);
        memcpy(f, ft, (size_t)n * sizeof *f);
      }
    }
  }

  /* Damped Newton with minimum-norm least-squares steps. */
  why = minnorm_newton(&e, &w, ftol, x, f, J, dx, xt, ft, &rc);
  if (!why) goto ok;

fail:
  eq_report(&e, have_f ? f : NULL, dx, why, err, errlen);
  memcpy(x, x0, (size_t)n * sizeof *x);
  lsq_free(&w);
  bg_free(mem);
  return rc == BG_ENOMEM ? BG_ENOMEM : BG_ESOLVER;
ok:
  lsq_free(&w);
  bg_free(mem);
  return 0;
}

/* ---- eigenvalues --------------------------------------------------------------------- */

int bg_eigen(int n, const double *A, double *re, double *im, double *vr, char *err, size_t errlen) {
  double *a = NULL, *wr, *wi, *v = NULL, *work = NULL, qwork = 0, dummy = 0;
  int *blk = NULL, nb = 0, bad, rc = 0;
  lapack_int info, lwork;
  char jobvr = vr ? 'V' : 'N';
  if (err && errlen) err[0] = 0;
  if (n < 0 || (n > 0 && (!A || !re || !im))) {
    bg_strf(err, errlen, "invalid argument to the eigenvalue solver");
    return BG_EARG;
  }
  if (n == 0) return 0;
  if ((bad = bg_ode_nonfinite(A, n * n)) >= 0) {
    bg_strf(err, errlen, "matrix entry (%d, %d) is not finite", bad % n, bad / n);
    return BG_EARG;
  }
  info = LAPACKE_dgeev_work(LAPACK_COL_MAJOR, 'N', jobvr, n, &dummy, n, &dummy, &dummy, NULL, 1,
                            &dummy, n, &qwork, -1);
  if (info != 0) {
    bg_strf(err, errlen, "LAPACK workspace query failed");
    return BG_ESOLVER;
  }
  lwork = (lapack_int)qwork + 1;
  a = bg_malloc(((size_t)n * (size_t)n + 2 * (size_t)n) * sizeof *a);
  work = bg_malloc((size_t)lwork * sizeof *work);
  blk = bg_malloc((size_t)n * sizeof *blk);
  if (vr) v = bg_malloc((size_t)n * (size_t)n * sizeof *v);
  if (!a || !work || !blk || (vr && !v)) {
    bg_strf(err, errlen, "out of memory in the eigenvalue solver");
    rc = BG_ENOMEM;
    goto done;
  }
  wr = a + (size_t)n * (size_t)n;
  wi = wr + n;
  memcpy(a, A, (size_t)n * (size_t)n * sizeof *A);
  info = LAPACKE_dgeev_work(LAPACK_COL_MAJOR, 'N', jobvr, n, a, n, wr, wi, NULL, 1,
                            v ? v : &dummy, n, work, lwork);
  if (info != 0) {
    bg_strf(err, errlen, "eigenvalue computation failed: the QR algorithm did not converge");
    rc = BG_ESOLVER;
    goto done;
  }
  /* Blocks: a real eigenvalue or a conjugate pair (positive imaginary part first). */
  for (int j = 0; j < n; j++) {
    blk[nb++] = j;
    if (wi[j] != 0 && j + 1 < n) j++;
  }
  /* Stable insertion sort of the blocks by |lambda|, then real part. */
  for (int i = 1; i < nb; i++) {
    int b = blk[i], j = i;
    double mb = hypot(wr[b], wi[b]);
    while (j > 0) {
      int c = blk[j - 1];
      double mc = hypot(wr[c], wi[c]);
      if (mc < mb || (mc == mb && wr[c] <= wr[b])) break;
      blk[j] = c;
      j--;
    }
    blk[j] = b;
  }
  for (int i = 0, col = 0; i < nb; i++) {
    int b = blk[i], w = (wi[b] != 0 && b + 1 < n) ? 2 : 1;
    for (int c = 0; c < w; c++) {
      re[col + c] = wr[b + c];
      im[col + c] = wi[b + c];
      if (vr)
        memcpy(vr + (size_t)(col + c) * (size_t)n, v + (size_t)(b + c) * (size_t)n,
               (size_t)n * sizeof *v);
    }
    col += w;
  }
done:
  bg_free(a);
  bg_free(work);
  bg_free(blk);
  bg_free(v);
  return rc;
}

void bg_mode_info(double re, double im, double *freq_hz, double *zeta) {
  double mag = hypot(re, im), f = 0, z = 0;
  if (mag > 0) {
    if (im != 0) {
      f = mag / TWO_PI;
      z = -re / mag;
    } else {
      z = re < 0 ? 1.0 : -1.0;
    }
  }
  if (freq_hz) *freq_hz = f;
  if (zeta) *zeta = z;
}

/* ---- equilibrium that keeps the invariants ----------------------------------------------
** A bond graph with dependent storage (two springs driven by one flow, a twist-beam angle that
** is a combination of two spring deflections) has linear invariants c^T x = const: c is a left
** null vector of the Jacobian (c^T J = 0 because c^T f(x) = 0 for every x).  Its equilibria form
** a family, and the one the dynamics reach from x0 keeps c^T x = c^T x0.  So: find the left null
** space once, in energy-scaled coordinates y = D x (D = diag(scale), entries of D J D^-1 are
** then frequencies, so a relative singular-value threshold separates true zeros from slow
** modes), and take Newton steps that solve [D J D^-1; U^T] dy = [-D f; U^T D (x0 - x)] in the
** least-squares sense (dgelsd). */

static int left_null(int n, const double *Js, double *U, int *k, double *svals) {
  double *a = bg_malloc((size_t)n * (size_t)n * sizeof *a);
  double *vt = bg_malloc(sizeof *vt);
  double *superb = bg_malloc(((size_t)n + 1) * sizeof *superb);
  if (!a || !vt || !superb) {
    bg_free(a); bg_free(vt); bg_free(superb);
    return BG_ENOMEM;
  }
  memcpy(a, Js, (size_t)n * (size_t)n * sizeof *a);
  lapack_int info = LAPACKE_dgesvd(LAPACK_COL_MAJOR, 'A', 'N', n, n, a, n, svals, U, n, vt, 1, superb);
  bg_free(a); bg_free(vt); bg_free(superb);
  if (info != 0) return BG_ESOLVER;
  double smax = n > 0 ? svals[0] : 0;
  int r = 0;
  while (r < n && svals[r] > 1e-10 * smax) r++;
  /* the null vectors are the trailing columns r..n-1; move them to the front */
  *k = n - r;
  if (r > 0 && *k > 0) memmove(U, U + (size_t)r * (size_t)n, (size_t)(*k) * (size_t)n * sizeof *U);
  return 0;
}

struct bg_eq_cache {
  int n, k, valid;
  double *Js;     /* scaled Jacobian the cache was made for (n x n) */
  double *U;      /* left null vectors (n x k) */
  double *pinv;   /* pseudo-inverse of [Js; U^T] (n x (n + k)) */
};

bg_eq_cache *bg_eq_cache_new(int n) {
  bg_eq_cache *c = bg_calloc(1, sizeof *c);
  if (!c) return NULL;
  size_t nn = (size_t)n * (size_t)n + 1;
  c->n = n;
  c->Js = bg_malloc(nn * sizeof(double));
  c->U = bg_malloc(nn * sizeof(double));
  c->pinv = bg_malloc(2 * nn * sizeof(double));
  if (!c->Js || !c->U || !c->pinv) bg_eq_cache_free(&c);
  return c;
}

void bg_eq_cache_free(bg_eq_cache **cp) {
  if (!cp || !*cp) return;
  bg_free((*cp)->Js);
  bg_free((*cp)->U);
  bg_free((*cp)->pinv);
  bg_free(*cp);
  *cp = NULL;
}

/* pinv <- pseudo-inverse of the m x n matrix A (column-major), by SVD; rcond as dgelsd. */
static int pseudo_inverse(int m, int n, const double *A, double *pinv) {
  int r = m < n ? m : n;
  double *a = bg_malloc((size_t)m * (size_t)n * sizeof *a), *u = bg_malloc((size_t)m * (size_t)r * sizeof *u);
  double *vt = bg_malloc((size_t)r * (size_t)n * sizeof *vt), *sv = bg_malloc((size_t)r * sizeof *sv);
  double *sb = bg_malloc(((size_t)r + 1) * sizeof *sb);
  int rc = 0;
  if (!a || !u || !vt || !sv || !sb) rc = BG_ENOMEM;
  if (!rc) {
    memcpy(a, A, (size_t)m * (size_t)n * sizeof *a);
    if (LAPACKE_dgesvd(LAPACK_COL_MAJOR, 'S', 'S', m, n, a, m, sv, u, m, vt, r, sb) != 0) rc = BG_ESOLVER;
  }
  if (!rc) {
    double cut = RCOND * (r > 0 ? sv[0] : 0);
    memset(pinv, 0, (size_t)n * (size_t)m * sizeof *pinv);
    for (int q = 0; q < r; q++) {
      if (!(sv[q] > cut)) continue;
      double inv = 1 / sv[q];
      for (int j = 0; j < m; j++) {
        double uj = u[(size_t)j + (size_t)q * m] * inv;
        if (uj == 0) continue;
        for (int i = 0; i < n; i++) pinv[(size_t)i + (size_t)j * n] += vt[(size_t)q + (size_t)i * r] * uj;
      }
    }
  }
  bg_free(a); bg_free(u); bg_free(vt); bg_free(sv); bg_free(sb);
  return rc;
}

/* b = [-D f; U^T D (x0 - x)]: the right-hand side of the stacked Newton system (n + k rows). */
static void eq_stacked_rhs(int n, int k, const double *D, const double *f, const double *U, const double *x0,
                           const double *x, double *b) {
  for (int i = 0; i < n; i++) b[i] = -D[i] * f[i];
  for (int c = 0; c < k; c++) {
    double acc = 0;
    for (int j = 0; j < n; j++) acc += U[(size_t)j + (size_t)c * n] * D[j] * (x0[j] - x[j]);
    b[n + c] = acc;
  }
}

/* b[0..n) = pinv b, the cached pseudo-inverse (n x m) times the stacked right-hand side. */
static void eq_pinv_step(const double *pinv, int n, int m, double *b, double *scratch) {
  for (int i = 0; i < n; i++) {
    double acc = 0;
    for (int j = 0; j < m; j++) acc += pinv[(size_t)i + (size_t)j * n] * b[j];
    scratch[i] = acc;
  }
  memcpy(b, scratch, (size_t)n * sizeof *b);
}

/* The damped step x + lambda b / D, lambda halved until the scaled residual drops (or is below
** ftol): 1 with x, f and *lambda updated, 0 when no step of 30 does. */
static int eq_damped_step(eq_ctx *e, int n, const double *D, const double *b, double ftol, double *x, double *f,
                          double *xt, double *ft, double *lambda_out) {
  double f0 = 0;
  for (int i = 0; i < n; i++) f0 += D[i] * D[i] * f[i] * f[i];
  double lambda = 1;
  for (int ls = 0; ls < 30; ls++, lambda *= 0.5) {
    for (int i = 0; i < n; i++) xt[i] = x[i] + lambda * b[i] / D[i];
    if (eq_f(e, xt, ft)) continue;
    double f1 = 0;
    for (int i = 0; i < n; i++) f1 += D[i] * D[i] * ft[i] * ft[i];
    if (f1 < f0 || max_abs(ft, n) <= ftol) {
      memcpy(x, xt, (size_t)n * sizeof *x);
      memcpy(f, ft, (size_t)n * sizeof *f);
      *lambda_out = lambda;
      return 1;
    }
  }
  return 0;
}

/* Workspace of dgelsd for the stacked m x n system, made on the first step that needs it. */
typedef struct {
  double *s, *work;
  lapack_int *iwork, lwork;
} lsd_ws;

static void lsd_free(lsd_ws *w) {
  bg_free(w->s);
  bg_free(w->work);
  bg_free(w->iwork);
}

/* The least-squares step of the stacked system [Js; U^T] dy = b (m = n + k rows of b in, the
** step in b[0..n) out; A is scratch for m x n): a product with the cached pseudo-inverse when Js
** is the cache's, else dgelsd, keeping the first iteration's matrix and pseudo-inverse in the
** cache.  NULL, or why not. */
static const char *stacked_step(int n, int k, int first, int cached, const double *Js, const double *U, double *A,
                                double *b, double *scratch, bg_eq_cache *cache, lsd_ws *ws) {
  int m = n + k;
  size_t nn = (size_t)n * (size_t)n;
  if (cached && cache->k == k) {   /* same matrix as the cached one: one matrix-vector product */
    eq_pinv_step(cache->pinv, n, m, b, scratch);
    return NULL;
  }
  if (!ws->s) {
    double q = 0, dummy = 0;
    lapack_int qi = 0, r = 0;
    LAPACKE_dgelsd_work(LAPACK_COL_MAJOR, m, n, 1, &dummy, m, &dummy, m, &dummy, RCOND, &r, &q, -1, &qi);
    ws->lwork = (lapack_int)q + 1;
    ws->s = bg_malloc(((size_t)n + 1) * sizeof *ws->s);
    ws->work = bg_malloc((size_t)ws->lwork * sizeof *ws->work);
    ws->iwork = bg_malloc(((size_t)qi + 32 * (size_t)n + 64) * sizeof *ws->iwork);
    if (!ws->s || !ws->work || !ws->iwork) return "out of memory";
  }
  /* A = [Js; U^T] (m x n) */
  for (int j = 0; j < n; j++) {
    for (int i = 0; i < n; i++) A[(size_t)i + (size_t)j * m] = Js[(size_t)i + (size_t)j * n];
    for (int c = 0; c < k; c++) A[(size_t)(n + c) + (size_t)j * m] = U[(size_t)j + (size_t)c * n];
  }
  if (cache && first) {   /* remember this matrix and its pseudo-inverse for the next call */
    if (pseudo_inverse(m, n, A, cache->pinv) == 0) {
      memcpy(cache->Js, Js, nn * sizeof *Js);
      memcpy(cache->U, U, (size_t)k * (size_t)n * sizeof *U);
      cache->k = k;
      cache->valid = 1;
    } else cache->valid = 0;
  }
  lapack_int r = 0;
  lapack_int info = LAPACKE_dgelsd_work(LAPACK_COL_MAJOR, m, n, 1, A, m, b, m, ws->s, RCOND, &r, ws->work, ws->lwork,
                                        ws->iwork);
  return info != 0 ? "the least-squares step failed" : NULL;
}

int bg_ode_equilibrium_scaled(const bg_ode *ode, double t, double *x, const double *scale, double ftol,
                              bg_eq_cache *cache, char *err, size_t errlen) {
  int n = ode ? ode->n : 0, rc = 0, k = 0;
  if (err && errlen) err[0] = 0;
  if ((rc = bg_ode_check(ode, err, errlen)) != 0) return rc;
  if (!ode->jac || n == 0) return bg_ode_equilibrium(ode, t, x, ftol, err, errlen);
  if (cache && cache->n != n) cache = NULL;
  if (!(ftol > 0)) ftol = 1e-9;
  size_t nn = (size_t)n * (size_t)n;
  double *mem = bg_malloc((3 * nn + 2 * nn + 10 * (size_t)n + 4) * sizeof *mem);
  if (!mem) {
    bg_strf(err, errlen, "out of memory in the equilibrium solver");
    return BG_ENOMEM;
  }
  double *J = mem, *Js = J + nn, *U = Js + nn, *A = U + nn, *f = A + 2 * nn, *D = f + n, *x0 = D + n, *b = x0 + n,
         *xt = b + 2 * (size_t)n, *ft = xt + n, *sv = ft + n;
  for (int i = 0; i < n; i++) D[i] = scale && scale[i] > 0 && isfinite(scale[i]) ? scale[i] : 1.0;
  memcpy(x0, x, (size_t)n * sizeof *x);
  eq_ctx e = {ode, t, 0, -1};
  lsd_ws ws = {NULL, NULL, NULL, 0};
  const char *why = NULL;
  if (eq_f(&e, x, f)) {
    why = "the right-hand side cannot be evaluated at the initial guess";
    goto fail;
  }
  if (max_abs(f, n) <= ftol) goto ok;
  for (int iter = 0; iter < 60; iter++) {
    memset(J, 0, nn * sizeof *J);
    if (ode->jac(t, x, J, ode->ud) || bg_ode_nonfinite(J, n * n) >= 0) {
      why = "the Jacobian cannot be evaluated";
      goto fail;
    }
    for (int j = 0; j < n; j++)
      for (int i = 0; i < n; i++) Js[(size_t)i + (size_t)j * n] = D[i] * J[(size_t)i + (size_t)j * n] / D[j];
    int cached = cache && cache->valid && memcmp(cache->Js, Js, nn * sizeof *Js) == 0;
    if (iter == 0) {
      if (cached) {
        k = cache->k;
        memcpy(U, cache->U, (size_t)k * (size_t)n * sizeof *U);
      } else if ((rc = left_null(n, Js, U, &k, sv))) {
        why = rc == BG_ENOMEM ? "out of memory" : "the singular value decomposition did not converge";
        goto fail;
      }
      if (k == 0) {   /* regular: the ordinary solver (KINSOL) */
        bg_free(mem);
        return bg_ode_equilibrium(ode, t, x, ftol, err, errlen);
      }
    }
    eq_stacked_rhs(n, k, D, f, U, x0, x, b);
    if ((why = stacked_step(n, k, iter == 0, cached, Js, U, A, b, xt, cache, &ws))) goto fail;
    /* damped step in x = D^-1 y */
    double lambda;
    if (!eq_damped_step(&e, n, D, b, ftol, x, f, xt, ft, &lambda)) {
      why = "no Newton step reduces the residual";
      goto fail;
    }
    if (max_abs(f, n) <= ftol) goto ok;
    double step = 0, size = 0;
    for (int i = 0; i < n; i++) {
      step = fmax(step, fabs(lambda * b[i]));
      size = fmax(size, fabs(D[i] * x[i]));
    }
    if (step <= 1e-13 * (1 + size)) {
      /* converged to rounding: accept if the scaled residual is at rounding level too */
      double fs = 0, js = 0;
      for (int i = 0; i < n; i++) fs = fmax(fs, fabs(D[i] * f[i]));
      for (size_t i = 0; i < nn; i++) js = fmax(js, fabs(Js[i]));
      if (fs <= 1e-9 * (1 + js * size)) goto ok;
      why = "the Newton iteration stalled";
      goto fail;
    }
  }
  why = "no convergence in 60 Newton iterations";
fail:
  memcpy(x, x0, (size_t)n * sizeof *x);
  {
    double *score = ft;
    eq_f(&e, x0, f);
    eq_report(&e, f, score, why, err, errlen);
  }
  bg_free(mem);
  lsd_free(&ws);
  return BG_ESOLVER;
ok:
  bg_free(mem);
  lsd_free(&ws);
  return 0;
}

