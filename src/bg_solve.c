/*
** bg_solve.c -- the solver stage: CVODE for integration, KINSOL and minimum-norm Newton for
** equilibria, LAPACK for eigenvalues and linear solves.
**
** This is the only file that sees SUNDIALS and LAPACK.  A bg_integrator owns one SUNContext,
** one CVODE memory block, a serial state vector, two scratch vectors (local errors and error
** weights, read only when a run fails) and a dense matrix with its LU solver; all are made once
** and a run only calls CVodeReInit, so many short runs cost no allocation.  The linear solver
** is a small SUNDIALS direct solver of our own (LU in place, reciprocal pivots): its solve is
** the hot loop of a step, and with SUNLinSol_Dense instead the 4 s step steer takes 16 % longer
** (docs/performance.md).  CVODE's Jacobian storage
** is the same dense column-major layout as bg_ode's J[i + j*n], so the user's Jacobian is
** written straight into it.  CVODE's and KINSOL's error handlers copy the message
** into the object instead of printing it; failures become one line in the caller's buffer
** that names the time, the reason and the states involved.  Equilibria: KINSOL (Newton with
** line search) when the Jacobian at the guess has full rank, otherwise -- or when KINSOL fails
** -- a damped Newton iteration whose steps are minimum-norm least-squares solutions (dgelsd),
** which walks along the free directions of a singular Jacobian instead of failing on them.
** LAPACK workspaces are sized by a query and taken from bg_malloc.
*/
#include "bg_solve.h"

#include "bg.h"
#include "bg_mem.h"

#include <float.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cvode/cvode.h>
#include <kinsol/kinsol.h>
#include <nvector/nvector_serial.h>
#include <sundials/sundials_context.h>
#include <sundials/sundials_dense.h>
#include <sunlinsol/sunlinsol_dense.h>
#include <sunmatrix/sunmatrix_dense.h>

#include <lapacke.h>

#define RCOND 1e-12           /* relative singular-value cut-off for rank and min-norm solves */
#define EQ_MAX_ITERS 100      /* damped min-norm Newton iterations */
#define KIN_MAX_ITERS 200
#define TWO_PI 6.283185307179586476925286766559

/* ---- messages ------------------------------------------------------------------------ */

/* A bounded string builder over the caller's err buffer (which may be NULL). */
typedef struct {
  char *buf;
  size_t cap, len;
} msgbuf;

static void mb_init(msgbuf *m, char *buf, size_t cap) {
  m->buf = (buf && cap) ? buf : NULL;
  m->cap = m->buf ? cap : 0;
  m->len = 0;
  if (m->buf) m->buf[0] = 0;
}

static void mb_printf(msgbuf *m, const char *fmt, ...) {
  va_list ap;
  int k;
  if (!m->buf || m->len + 1 >= m->cap) return;
  va_start(ap, fmt);
  k = vsnprintf(m->buf + m->len, m->cap - m->len, fmt, ap);
  va_end(ap);
  if (k < 0) return;
  m->len += (size_t)k;
  if (m->len >= m->cap) m->len = m->cap - 1;
}

static void set_err(char *err, size_t errlen, const char *fmt, ...) {
  va_list ap;
  if (!err || !errlen) return;
  va_start(ap, fmt);
  vsnprintf(err, errlen, fmt, ap);
  va_end(ap);
}

static void mb_state(msgbuf *m, const bg_ode *ode, int i) {
  if (ode->state_names && ode->state_names[i])
    mb_printf(m, "%s", ode->state_names[i]);
  else
    mb_printf(m, "x[%d]", i);
}

/* Indices of the (up to) k largest values of score[0..n-1], largest first; NaN ranks highest.
** Zero scores are not listed.  Returns how many were found. */
static int top_k(const double *score, int n, int k, int *idx) {
  int found = 0;
  for (int i = 0; i < n; i++) {
    double s = isnan(score[i]) ? INFINITY : score[i];
    int pos;
    if (!(s > 0)) continue;
    pos = found < k ? found : k;
    while (pos > 0) {
      double p = isnan(score[idx[pos - 1]]) ? INFINITY : score[idx[pos - 1]];
      if (p >= s) break;
      if (pos < k) idx[pos] = idx[pos - 1];
      pos--;
    }
    if (pos < k) {
      idx[pos] = i;
      if (found < k) found++;
    }
  }
  return found;
}

static int first_nonfinite(const double *v, int n) {
  for (int i = 0; i < n; i++)
    if (!isfinite(v[i])) return i;
  return -1;
}

/* CVODE's messages start "At t = T, " or "At t = T and h = H, "; the time is reported by us. */
static const char *strip_time_prefix(const char *msg) {
  const char *p = msg;
  char *end;
  if (strncmp(p, "At t = ", 7) != 0) return msg;
  p += 7;
  strtod(p, &end);
  if (end == p) return msg;
  p = end;
  if (strncmp(p, " and h = ", 9) == 0) {
    p += 9;
    strtod(p, &end);
    if (end == p) return msg;
    p = end;
  }
  if (*p == ',') p++;
  while (*p == ' ') p++;
  return *p ? p : msg;
}

/* ---- options ------------------------------------------------------------------------- */

static bg_solver_opts opts_resolved(const bg_solver_opts *o) {
  bg_solver_opts r = {0};
  if (o) r = *o;
  if (!(r.rtol > 0)) r.rtol = 1e-8;
  if (!(r.atol > 0)) r.atol = 1e-10;
  if (!(r.h_max > 0) || !isfinite(r.h_max)) r.h_max = 0;
  if (r.max_steps <= 0) r.max_steps = 100000;
  if (r.max_order <= 0 || r.max_order > 5) r.max_order = 5;
  return r;
}

static int ode_check(const bg_ode *ode, char *err, size_t errlen) {
  if (!ode || !ode->rhs || ode->n < 1) {
    set_err(err, errlen, "invalid system: %s", !ode ? "no system given"
                                                 : !ode->rhs ? "no right-hand side function"
                                                             : "the number of states must be positive");
    return BG_EARG;
  }
  return 0;
}

/* ---- dense LU for CVODE --------------------------------------------------------------- */

/* A SUNDIALS direct linear solver: SUNDIALS' own LU factorisation in place in the dense
** matrix, then a solve that multiplies by stored reciprocal pivots.  The solve runs once per
** Newton iteration, so it is most of the linear algebra of a step; this one is about twice as
** fast as SUNLinSol_Dense's for the 30-40 states of a vehicle model. */
typedef struct {
  sunindextype n;
  sunindextype *piv;
  double *rdiag;     /* 1 / U[k][k] */
  sunindextype last_flag;
} lu_content;

static SUNLinearSolver_Type lu_gettype(SUNLinearSolver S) {
  (void)S;
  return SUNLINEARSOLVER_DIRECT;
}

static SUNLinearSolver_ID lu_getid(SUNLinearSolver S) {
  (void)S;
  return SUNLINEARSOLVER_CUSTOM;
}

static int lu_initialize(SUNLinearSolver S) {
  ((lu_content *)S->content)->last_flag = SUNLS_SUCCESS;
  return SUNLS_SUCCESS;
}

static int lu_setup(SUNLinearSolver S, SUNMatrix A) {
  lu_content *c = S->content;
  double **cols = SUNDenseMatrix_Cols(A);
  sunindextype k = SUNDlsMat_denseGETRF(cols, c->n, c->n, c->piv);
  if (k > 0) {
    c->last_flag = k;
    return SUNLS_LUFACT_FAIL;  /* singular: recoverable, CVODE retries with a smaller step */
  }
  for (sunindextype j = 0; j < c->n; j++) c->rdiag[j] = 1.0 / cols[j][j];
  c->last_flag = SUNLS_SUCCESS;
  return SUNLS_SUCCESS;
}

static int lu_solve(SUNLinearSolver S, SUNMatrix A, N_Vector x, N_Vector b, realtype tol) {
  lu_content *c = S->content;
  double *const *cols = SUNDenseMatrix_Cols(A);
  double *restrict v = NV_DATA_S(x);
  const sunindextype *p = c->piv;
  int n = (int)c->n;
  (void)tol;
  if (x != b) memcpy(v, NV_DATA_S(b), (size_t)n * sizeof *v);
  for (int k = 0; k < n; k++) {
    int pk = (int)p[k];
    if (pk != k) {
      double t = v[k];
      v[k] = v[pk];
      v[pk] = t;
    }
  }
  for (int k = 0; k < n - 1; k++) {  /* L y = P b, unit lower triangle */
    const double *restrict col = cols[k];
    double vk = v[k];
    for (int i = k + 1; i < n; i++) v[i] -= col[i] * vk;
  }
  for (int k = n - 1; k >= 0; k--) {  /* U x = y */
    const double *restrict col = cols[k];
    double vk = v[k] * c->rdiag[k];
    v[k] = vk;
    for (int i = 0; i < k; i++) v[i] -= col[i] * vk;
  }
  c->last_flag = SUNLS_SUCCESS;
  return SUNLS_SUCCESS;
}

static sunindextype lu_lastflag(SUNLinearSolver S) {
  return ((lu_content *)S->content)->last_flag;
}

static int lu_free(SUNLinearSolver S) {
  if (!S) return SUNLS_SUCCESS;
  if (S->content) {
    lu_content *c = S->content;
    bg_free(c->piv);
    bg_free(c->rdiag);
    bg_free(c);
    S->content = NULL;
  }
  SUNLinSolFreeEmpty(S);
  return SUNLS_SUCCESS;
}

static SUNLinearSolver lu_new(int n, SUNContext ctx) {
  SUNLinearSolver S = SUNLinSolNewEmpty(ctx);
  lu_content *c;
  if (!S) return NULL;
  S->ops->gettype = lu_gettype;
  S->ops->getid = lu_getid;
  S->ops->initialize = lu_initialize;
  S->ops->setup = lu_setup;
  S->ops->solve = lu_solve;
  S->ops->lastflag = lu_lastflag;
  S->ops->free = lu_free;
  c = bg_calloc(1, sizeof *c);
  S->content = c;
  if (!c) {
    lu_free(S);
    return NULL;
  }
  c->n = n;
  c->piv = bg_malloc((size_t)n * sizeof *c->piv);
  c->rdiag = bg_malloc((size_t)n * sizeof *c->rdiag);
  if (!c->piv || !c->rdiag) {
    lu_free(S);
    return NULL;
  }
  return S;
}

/* ---- the integrator ------------------------------------------------------------------ */

struct bg_integrator {
  bg_ode ode;
  bg_solver_opts opts;
  SUNContext ctx;
  void *cv;
  N_Vector y, ele, ewt;
  SUNMatrix A;
  SUNLinearSolver ls;
  double *breaks;        /* opts.breaks, sorted, owned */
  int nbreaks;
  bg_solver_stats acc;   /* counts of the run's earlier segments (CVodeReInit clears CVODE's) */
  char cvmsg[256];       /* CVODE's last error message in this run */
  int rhs_rc;            /* last nonzero return of the user's rhs in this run */
  int bad_state;         /* state whose derivative was not finite, -1 if none */
  double rhs_t;          /* time of that rhs call */
  int have_rhs_fail;     /* some rhs call failed since the current output interval began */
};

static int cv_rhs(realtype t, N_Vector y, N_Vector ydot, void *ud) {
  bg_integrator *it = ud;
  double *f = NV_DATA_S(ydot);
  int rc = it->ode.rhs(t, NV_DATA_S(y), f, it->ode.ud);
  if (rc == 0) {
    int bad = first_nonfinite(f, it->ode.n);
    if (bad < 0) return 0;
    it->bad_state = bad;
    rc = 1;  /* recoverable: CVODE retries with a smaller step */
  } else {
    it->bad_state = -1;
  }
  it->rhs_rc = rc;
  it->rhs_t = t;
  it->have_rhs_fail = 1;
  return rc;
}

static int cv_jac(realtype t, N_Vector y, N_Vector fy, SUNMatrix J, void *ud, N_Vector t1,
                  N_Vector t2, N_Vector t3) {
  bg_integrator *it = ud;
  double *Jd = SUNDenseMatrix_Data(J);
  size_t nn = (size_t)it->ode.n * (size_t)it->ode.n;
  int rc;
  (void)fy, (void)t1, (void)t2, (void)t3;
  memset(Jd, 0, nn * sizeof *Jd);
  rc = it->ode.jac(t, NV_DATA_S(y), Jd, it->ode.ud);
  if (rc != 0) return rc;
  for (size_t k = 0; k < nn; k++)
    if (!isfinite(Jd[k])) return 1;
  return 0;
}

static void cv_errh(int code, const char *module, const char *function, char *msg, void *ud) {
  bg_integrator *it = ud;
  (void)module, (void)function;
  if (code >= 0 || !msg) return;  /* warnings are not errors; drop them */
  snprintf(it->cvmsg, sizeof it->cvmsg, "%s", msg);
}

void bg_integrator_free(bg_integrator **ip) {
  bg_integrator *it;
  if (!ip || !*ip) return;
  it = *ip;
  if (it->cv) CVodeFree(&it->cv);
  if (it->ls) SUNLinSolFree(it->ls);
  if (it->A) SUNMatDestroy(it->A);
  if (it->y) N_VDestroy(it->y);
  if (it->ele) N_VDestroy(it->ele);
  if (it->ewt) N_VDestroy(it->ewt);
  if (it->ctx) SUNContext_Free(&it->ctx);
  bg_free(it->breaks);
  bg_free(it);
  *ip = NULL;
}

static int cmp_double(const void *a, const void *b) {
  double x = *(const double *)a, y = *(const double *)b;
  return x < y ? -1 : x > y;
}

static int integrator_create(const bg_ode *ode, const bg_solver_opts *opts, bg_integrator **out,
                             char *err, size_t errlen) {
  bg_integrator *it;
  int rc, ok;
  *out = NULL;
  if ((rc = ode_check(ode, err, errlen)) != 0) return rc;
  it = bg_calloc(1, sizeof *it);
  if (!it) {
    set_err(err, errlen, "out of memory creating the integrator");
    return BG_ENOMEM;
  }
  it->ode = *ode;
  it->opts = opts_resolved(opts);
  it->bad_state = -1;
  if (it->opts.nbreaks > 0 && it->opts.breaks) {
    it->breaks = bg_malloc((size_t)it->opts.nbreaks * sizeof *it->breaks);
    if (!it->breaks) goto nomem;
    for (int i = 0; i < it->opts.nbreaks; i++)
      if (isfinite(it->opts.breaks[i])) it->breaks[it->nbreaks++] = it->opts.breaks[i];
    qsort(it->breaks, (size_t)it->nbreaks, sizeof *it->breaks, cmp_double);
  }
  it->opts.breaks = NULL;   /* not kept: the copy is it->breaks */
  it->opts.nbreaks = 0;
  if (SUNContext_Create(NULL, &it->ctx) != 0) {
    it->ctx = NULL;
    goto nomem;
  }
  it->y = N_VNew_Serial(ode->n, it->ctx);
  it->ele = N_VNew_Serial(ode->n, it->ctx);
  it->ewt = N_VNew_Serial(ode->n, it->ctx);
  it->cv = CVodeCreate(CV_BDF, it->ctx);
  it->A = SUNDenseMatrix(ode->n, ode->n, it->ctx);
  if (!it->y || !it->ele || !it->ewt || !it->cv || !it->A) goto nomem;
  it->ls = lu_new(ode->n, it->ctx);
  if (!it->ls) goto nomem;
  N_VConst(0.0, it->y);
  ok = CVodeSetErrHandlerFn(it->cv, cv_errh, it) == CV_SUCCESS &&
       CVodeInit(it->cv, cv_rhs, 0.0, it->y) == CV_SUCCESS &&
       CVodeSetUserData(it->cv, it) == CV_SUCCESS &&
       CVodeSStolerances(it->cv, it->opts.rtol, it->opts.atol) == CV_SUCCESS &&
       CVodeSetLinearSolver(it->cv, it->ls, it->A) == CV_SUCCESS &&
       (!ode->jac || CVodeSetJacFn(it->cv, cv_jac) == CV_SUCCESS) &&
       CVodeSetMaxNumSteps(it->cv, it->opts.max_steps) == CV_SUCCESS &&
       CVodeSetMaxStep(it->cv, it->opts.h_max) == CV_SUCCESS &&
       CVodeSetMaxOrd(it->cv, it->opts.max_order) == CV_SUCCESS;
  if (!ok) {
    set_err(err, errlen, "cannot set up the integrator: %s",
            it->cvmsg[0] ? it->cvmsg : "invalid solver options");
    bg_integrator_free(&it);
    return BG_ESOLVER;
  }
  *out = it;
  return 0;
nomem:
  bg_integrator_free(&it);
  set_err(err, errlen, "out of memory creating the integrator");
  return BG_ENOMEM;
}

bg_integrator *bg_integrator_new(const bg_ode *ode, const bg_solver_opts *opts) {
  bg_integrator *it;
  integrator_create(ode, opts, &it, NULL, 0);
  return it;
}

/* The run's counts: the earlier segments' and the current one's. */
static void fill_stats(const bg_integrator *it, int started, bg_solver_stats *s) {
  long nfe = 0, nfels = 0;
  if (!s) return;
  memset(s, 0, sizeof *s);
  if (!started) return;
  CVodeGetNumSteps(it->cv, &s->steps);
  CVodeGetNumRhsEvals(it->cv, &nfe);
  CVodeGetNumLinRhsEvals(it->cv, &nfels);
  s->rhs_evals = nfe + nfels;
  CVodeGetNumJacEvals(it->cv, &s->jac_evals);
  CVodeGetNumLinSolvSetups(it->cv, &s->lin_setups);
  CVodeGetNumErrTestFails(it->cv, &s->err_test_fails);
  CVodeGetNumNonlinSolvIters(it->cv, &s->nonlin_iters);
  s->steps += it->acc.steps;
  s->rhs_evals += it->acc.rhs_evals;
  s->jac_evals += it->acc.jac_evals;
  s->lin_setups += it->acc.lin_setups;
  s->err_test_fails += it->acc.err_test_fails;
  s->nonlin_iters += it->acc.nonlin_iters;
}

/* The one-line report of a failed CVode call. */
static void report_failure(bg_integrator *it, int flag, double tret, char *err, size_t errlen) {
  msgbuf m;
  double t = tret;
  int rhs_flag = (flag == CV_RHSFUNC_FAIL || flag == CV_FIRST_RHSFUNC_ERR ||
                  flag == CV_REPTD_RHSFUNC_ERR || flag == CV_UNREC_RHSFUNC_ERR) &&
                 it->have_rhs_fail;
  int n = it->ode.n, idx[3], k;
  long nst = 0;
  double *ele, *ewt;
  mb_init(&m, err, errlen);
  if (!m.buf) return;
  if (rhs_flag)
    t = it->rhs_t;
  else if (CVodeGetCurrentTime(it->cv, &t) != CV_SUCCESS)
    t = tret;
  mb_printf(&m, "solver failed at t = %.9g: ", t);
  if (it->cvmsg[0]) {
    const char *r = strip_time_prefix(it->cvmsg);
    size_t len = strlen(r);
    while (len > 0 && (r[len - 1] == '.' || r[len - 1] == '\n' || r[len - 1] == ' ')) len--;
    mb_printf(&m, "%.*s", (int)len, r);
  } else {
    mb_printf(&m, "CVODE returned %s", CVodeGetReturnFlagName(flag));
  }
  if (rhs_flag || it->have_rhs_fail) {
    if (rhs_flag)
      mb_printf(&m, " (");
    else
      mb_printf(&m, " (after a failed right-hand side evaluation at t = %.9g: ", it->rhs_t);
    if (it->bad_state >= 0) {
      mb_printf(&m, "the derivative of state ");
      mb_state(&m, &it->ode, it->bad_state);
      mb_printf(&m, " is not finite)");
    } else {
      mb_printf(&m, "the right-hand side returned %d)", it->rhs_rc);
    }
  }
  /* Local error estimates exist only once a step has been taken. */
  if (CVodeGetNumSteps(it->cv, &nst) == CV_SUCCESS && nst > 0 &&
      CVodeGetEstLocalErrors(it->cv, it->ele) == CV_SUCCESS &&
      CVodeGetErrWeights(it->cv, it->ewt) == CV_SUCCESS) {
    ele = NV_DATA_S(it->ele);
    ewt = NV_DATA_S(it->ewt);
    for (int i = 0; i < n; i++) ele[i] = fabs(ele[i] * ewt[i]);  /* scratch: weighted errors */
    k = top_k(ele, n, 3, idx);
    if (k > 0) {
      mb_printf(&m, "; largest local error in state%s ", k > 1 ? "s" : "");
      for (int j = 0; j < k; j++) {
        if (j) mb_printf(&m, ", ");
        mb_state(&m, &it->ode, idx[j]);
      }
    }
  }
}

/* ---- a run: segments between breakpoints, outputs on the grid --------------------------- */

/* The end of the segment that starts at t: the first breakpoint after t + eps, or t_end when
** none comes before t_end - eps (closer ones are merged with their neighbour: a pulse that
** short moves the answer by less than eps times its height). */
static double segment_end(const bg_integrator *it, int *ib, double t, double t_end, double eps) {
  while (*ib < it->nbreaks && it->breaks[*ib] <= t + eps) (*ib)++;
  return *ib < it->nbreaks && it->breaks[*ib] < t_end - eps ? it->breaks[*ib] : t_end;
}

/* Start a segment at (t, it->y) that no step leaves before t_stop. */
static int segment_start(bg_integrator *it, double t, double t_stop, int first) {
  if (!first) {   /* keep the finished segment's counts */
    bg_solver_stats s;
    fill_stats(it, 1, &s);
    it->acc = s;
  }
  return CVodeReInit(it->cv, t, it->y) == CV_SUCCESS && CVodeSetStopTime(it->cv, t_stop) == CV_SUCCESS ? 0
                                                                                                       : BG_ESOLVER;
}

/* CVode to tout from tprev; a bounded step needs (tout - tprev) / h_max steps on top of the
** per-interval allowance. */
static int advance(bg_integrator *it, double tprev, double tout, double *tret) {
  if (it->opts.h_max > 0) {
    double need = (double)it->opts.max_steps + (tout - tprev) / it->opts.h_max + 1;
    CVodeSetMaxNumSteps(it->cv, (long)fmin(need, 1e15));
  }
  it->have_rhs_fail = 0;
  return CVode(it->cv, tout, it->y, tret, CV_NORMAL);
}

int bg_integrator_run(bg_integrator *it, double t0, double *x, double t_end, double dt_out,
                      bg_output_fn out, void *out_ud, bg_solver_stats *stats, char *err,
                      size_t errlen) {
  int n, bad, rc, ib = 0;
  double tol, eps, seg, tprev, *y;
  long k;
  if (err && errlen) err[0] = 0;
  if (stats) memset(stats, 0, sizeof *stats);
  if (!it || !x) {
    set_err(err, errlen, "invalid argument: %s", !it ? "no integrator" : "no state vector");
    return BG_EARG;
  }
  n = it->ode.n;
  if (!isfinite(t0) || !isfinite(t_end) || t_end < t0 || isnan(dt_out)) {
    set_err(err, errlen, "invalid time interval: t0 = %g, t_end = %g, dt_out = %g", t0, t_end,
            dt_out);
    return BG_EARG;
  }
  if ((bad = first_nonfinite(x, n)) >= 0) {
    msgbuf m;
    mb_init(&m, err, errlen);
    mb_printf(&m, "initial state ");
    mb_state(&m, &it->ode, bad);
    mb_printf(&m, " is not finite (%g)", x[bad]);
    return BG_EARG;
  }
  it->cvmsg[0] = 0;
  it->bad_state = -1;
  it->rhs_rc = 0;
  memset(&it->acc, 0, sizeof it->acc);
  if (out && (rc = out(t0, x, out_ud)) != 0) return rc;
  if (t_end == t0) return 0;

  y = NV_DATA_S(it->y);
  memcpy(y, x, (size_t)n * sizeof *y);
  /* breakpoints this close together, or to an end, are one (CVODE cannot start a segment of a
  ** few ulps) */
  eps = 1e-10 * fmax(t_end - t0, fmax(fabs(t0), fabs(t_end)));
  seg = segment_end(it, &ib, t0, t_end, eps);
  if (segment_start(it, t0, seg, 1)) {
    set_err(err, errlen, "cannot restart the integrator: %s", it->cvmsg);
    return BG_ESOLVER;
  }
  /* An output time this close to t_end is t_end (k*dt_out carries rounding). */
  tol = dt_out > 0 ? 1e-6 * dt_out : 0;
  tprev = t0;
  for (k = 1;; k++) {
    double tout = t_end, tret = t0;
    int last = 1, flag = CV_SUCCESS;
    if (dt_out > 0) {
      tout = t0 + (double)k * dt_out;
      last = tout >= t_end - tol;
      if (last) tout = t_end;
    }
    /* every breakpoint before tout: integrate to it exactly, restart there */
    for (;;) {
      double to = seg < tout - eps ? seg : fmin(tout, seg);
      flag = advance(it, tprev, to, &tret);
      if (flag < 0) break;
      tprev = to;
      if (to < seg || seg >= t_end) break;
      double next = segment_end(it, &ib, seg, t_end, eps);
      if (segment_start(it, seg, next, 0)) {
        set_err(err, errlen, "cannot restart the integrator at t = %.9g: %s", seg, it->cvmsg);
        memcpy(x, y, (size_t)n * sizeof *y);
        fill_stats(it, 1, stats);
        return BG_ESOLVER;
      }
      int done = to >= tout - eps;
      seg = next;
      if (done) break;
    }
    if (flag < 0) {
      report_failure(it, flag, tret, err, errlen);
      memcpy(x, y, (size_t)n * sizeof *y);
      fill_stats(it, 1, stats);
      return BG_ESOLVER;
    }
    if (out && (rc = out(tout, y, out_ud)) != 0) {
      memcpy(x, y, (size_t)n * sizeof *y);
      fill_stats(it, 1, stats);
      return rc;
    }
    if (last) break;
  }
  memcpy(x, y, (size_t)n * sizeof *y);
  fill_stats(it, 1, stats);
  return 0;
}

int bg_ode_simulate(const bg_ode *ode, const bg_solver_opts *opts, double t0, double *x,
                    double t_end, double dt_out, bg_output_fn out, void *out_ud,
                    bg_solver_stats *stats, char *err, size_t errlen) {
  bg_integrator *it;
  int rc;
  if (err && errlen) err[0] = 0;
  if (stats) memset(stats, 0, sizeof *stats);
  if ((rc = integrator_create(ode, opts, &it, err, errlen)) != 0) return rc;
  rc = bg_integrator_run(it, t0, x, t_end, dt_out, out, out_ud, stats, err, errlen);
  bg_integrator_free(&it);
  return rc;
}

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
    set_err(err, errlen, "invalid argument to the linear solver");
    return BG_EARG;
  }
  if (n == 0) {
    if (rank) *rank = 0;
    return 0;
  }
  if ((bad = first_nonfinite(A, n * n)) >= 0) {
    set_err(err, errlen, "matrix entry (%d, %d) is not finite", bad % n, bad / n);
    return BG_EARG;
  }
  if ((bad = first_nonfinite(b, n)) >= 0) {
    set_err(err, errlen, "right-hand side entry %d is not finite", bad);
    return BG_EARG;
  }
  if ((rc = lsq_alloc(&w, n)) != 0) {
    set_err(err, errlen, rc == BG_ENOMEM ? "out of memory in the linear solver"
                                         : "LAPACK workspace query failed");
    return rc;
  }
  rc = lsq_solve(&w, A, b, rank);
  lsq_free(&w);
  if (rc != 0) {
    set_err(err, errlen, "linear solve failed: the singular value decomposition did not converge");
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
    int bad = first_nonfinite(f, e->ode->n);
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
    return first_nonfinite(J, n * n) >= 0 ? 1 : 0;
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

static int kin_f(N_Vector u, N_Vector fv, void *ud) {
  return eq_f(ud, NV_DATA_S(u), NV_DATA_S(fv));
}

static int kin_jac(N_Vector u, N_Vector fu, SUNMatrix J, void *ud, N_Vector t1, N_Vector t2) {
  eq_ctx *e = ud;
  double *Jd = SUNDenseMatrix_Data(J);
  int n = e->ode->n, rc;
  (void)fu, (void)t1, (void)t2;
  memset(Jd, 0, (size_t)n * (size_t)n * sizeof *Jd);
  rc = e->ode->jac(e->t, NV_DATA_S(u), Jd, e->ode->ud);
  if (rc != 0) return rc;
  return first_nonfinite(Jd, n * n) >= 0 ? 1 : 0;
}

static void kin_errh(int code, const char *module, const char *function, char *msg, void *ud) {
  (void)code, (void)module, (void)function, (void)msg, (void)ud;  /* silenced: we fall back */
}

/* KINSOL from x; x receives KINSOL's last iterate.  0 when KINSOL reports success, < 0 when
** it fails, BG_ENOMEM when its objects cannot be made. */
static int eq_kinsol(eq_ctx *e, double *x, double ftol) {
  int n = e->ode->n, rc = BG_ENOMEM, flag;
  SUNContext ctx = NULL;
  N_Vector u = NULL, scale = NULL;
  SUNMatrix A = NULL;
  SUNLinearSolver ls = NULL;
  void *kin = NULL;
  if (SUNContext_Create(NULL, &ctx) != 0) return BG_ENOMEM;
  u = N_VNew_Serial(n, ctx);
  scale = N_VNew_Serial(n, ctx);
  A = SUNDenseMatrix(n, n, ctx);
  kin = KINCreate(ctx);
  if (!u || !scale || !A || !kin) goto done;
  ls = SUNLinSol_Dense(u, A, ctx);
  if (!ls) goto done;
  memcpy(NV_DATA_S(u), x, (size_t)n * sizeof *x);
  N_VConst(1.0, scale);
  rc = BG_ESOLVER;
  if (KINSetErrHandlerFn(kin, kin_errh, NULL) != KIN_SUCCESS ||
      KINInit(kin, kin_f, u) != KIN_SUCCESS || KINSetUserData(kin, e) != KIN_SUCCESS ||
      KINSetLinearSolver(kin, ls, A) != KIN_SUCCESS ||
      (e->ode->jac && KINSetJacFn(kin, kin_jac) != KIN_SUCCESS) ||
      KINSetFuncNormTol(kin, ftol) != KIN_SUCCESS ||
      KINSetNumMaxIters(kin, KIN_MAX_ITERS) != KIN_SUCCESS ||
      KINSetMaxSetupCalls(kin, 1) != KIN_SUCCESS)
    goto done;
  flag = KINSol(kin, u, KIN_LINESEARCH, scale, scale);
  if (first_nonfinite(NV_DATA_S(u), n) < 0) memcpy(x, NV_DATA_S(u), (size_t)n * sizeof *x);
  rc = flag >= 0 ? 0 : BG_ESOLVER;
done:
  if (kin) KINFree(&kin);
  if (ls) SUNLinSolFree(ls);
  if (A) SUNMatDestroy(A);
  if (u) N_VDestroy(u);
  if (scale) N_VDestroy(scale);
  SUNContext_Free(&ctx);
  return rc;
}

/* The failure line; f (residuals, may be NULL) and score[n] (scratch). */
static void eq_report(const eq_ctx *e, const double *f, double *score, const char *why, char *err,
                      size_t errlen) {
  msgbuf m;
  int idx[3], k, n = e->ode->n;
  mb_init(&m, err, errlen);
  mb_printf(&m, "no equilibrium found at t = %.9g: %s", e->t, why);
  if (e->rc < 0)
    mb_printf(&m, " (the right-hand side returned %d)", e->rc);
  else if (e->rc > 0 && e->bad_state >= 0) {
    mb_printf(&m, " (the derivative of state ");
    mb_state(&m, e->ode, e->bad_state);
    mb_printf(&m, " is not finite)");
  }
  if (!f) return;
  for (int i = 0; i < n; i++) score[i] = fabs(f[i]);
  k = top_k(score, n, 3, idx);
  if (k > 0) {
    mb_printf(&m, "; largest residual%s in state%s ", k > 1 ? "s" : "", k > 1 ? "s" : "");
    for (int j = 0; j < k; j++) {
      if (j) mb_printf(&m, ", ");
      mb_state(&m, e->ode, idx[j]);
      mb_printf(&m, " (%.3g)", f[idx[j]]);
    }
  }
}

int bg_ode_equilibrium(const bg_ode *ode, double t, double *x, double ftol, char *err,
                       size_t errlen) {
  eq_ctx e;
  lsq_ws w;
  int n, rc, rank = 0, bad, iter, have_f = 0;
  double *mem, *f, *ft, *xt, *dx, *J, *x0;
  const char *why = NULL;
  if (err && errlen) err[0] = 0;
  if ((rc = ode_check(ode, err, errlen)) != 0) return rc;
  if (!x || !isfinite(t)) {
    set_err(err, errlen, "invalid argument: %s", !x ? "no state vector" : "time is not finite");
    return BG_EARG;
  }
  n = ode->n;
  if ((bad = first_nonfinite(x, n)) >= 0) {
    msgbuf m;
    mb_init(&m, err, errlen);
    mb_printf(&m, "initial guess for state ");
    mb_state(&m, ode, bad);
    mb_printf(&m, " is not finite (%g)", x[bad]);
    return BG_EARG;
  }
  if (!(ftol > 0)) ftol = 1e-9;
  e.ode = ode;
  e.t = t;
  e.rc = 0;
  e.bad_state = -1;

  mem = bg_malloc(((size_t)n * (size_t)n + 5 * (size_t)n) * sizeof *mem);
  if (!mem) {
    set_err(err, errlen, "out of memory in the equilibrium solver");
    return BG_ENOMEM;
  }
  if ((rc = lsq_alloc(&w, n)) != 0) {
    bg_free(mem);
    set_err(err, errlen, rc == BG_ENOMEM ? "out of memory in the equilibrium solver"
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
    rc = eq_kinsol(&e, xt, ftol);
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
  for (iter = 0; iter < EQ_MAX_ITERS; iter++) {
    double fn = norm2(f, n), lambda = 1.0;
    int accepted = 0;
    if (max_abs(f, n) <= ftol) goto ok;
    if ((rc = eq_jac(&e, x, f, J, ft)) != 0) {
      why = "the Jacobian cannot be evaluated";
      goto fail;
    }
    for (int i = 0; i < n; i++) dx[i] = -f[i];
    if (lsq_solve(&w, J, dx, &rank) != 0) {
      why = "the singular value decomposition of the Jacobian did not converge";
      goto fail;
    }
    for (int ls = 0; ls < 40 && !accepted; ls++, lambda *= 0.5) {
      for (int i = 0; i < n; i++) xt[i] = x[i] + lambda * dx[i];
      rc = eq_f(&e, xt, ft);
      if (rc < 0) {
        why = "the right-hand side failed";
        goto fail;
      }
      if (rc == 0 && (norm2(ft, n) <= (1.0 - 1e-4 * lambda) * fn || max_abs(ft, n) <= ftol))
        accepted = 1;
    }
    if (!accepted) {
      why = rank < n ? "the residual cannot be reduced (the Jacobian is singular and the "
                       "system may have no equilibrium)"
                     : "the residual cannot be reduced";
      goto fail;
    }
    memcpy(x, xt, (size_t)n * sizeof *x);
    memcpy(f, ft, (size_t)n * sizeof *f);
  }
  if (max_abs(f, n) <= ftol) goto ok;
  why = "no convergence within the iteration limit";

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
    set_err(err, errlen, "invalid argument to the eigenvalue solver");
    return BG_EARG;
  }
  if (n == 0) return 0;
  if ((bad = first_nonfinite(A, n * n)) >= 0) {
    set_err(err, errlen, "matrix entry (%d, %d) is not finite", bad % n, bad / n);
    return BG_EARG;
  }
  info = LAPACKE_dgeev_work(LAPACK_COL_MAJOR, 'N', jobvr, n, &dummy, n, &dummy, &dummy, NULL, 1,
                            &dummy, n, &qwork, -1);
  if (info != 0) {
    set_err(err, errlen, "LAPACK workspace query failed");
    return BG_ESOLVER;
  }
  lwork = (lapack_int)qwork + 1;
  a = bg_malloc(((size_t)n * (size_t)n + 2 * (size_t)n) * sizeof *a);
  work = bg_malloc((size_t)lwork * sizeof *work);
  blk = bg_malloc((size_t)n * sizeof *blk);
  if (vr) v = bg_malloc((size_t)n * (size_t)n * sizeof *v);
  if (!a || !work || !blk || (vr && !v)) {
    set_err(err, errlen, "out of memory in the eigenvalue solver");
    rc = BG_ENOMEM;
    goto done;
  }
  wr = a + (size_t)n * (size_t)n;
  wi = wr + n;
  memcpy(a, A, (size_t)n * (size_t)n * sizeof *A);
  info = LAPACKE_dgeev_work(LAPACK_COL_MAJOR, 'N', jobvr, n, a, n, wr, wi, NULL, 1,
                            v ? v : &dummy, n, work, lwork);
  if (info != 0) {
    set_err(err, errlen, "eigenvalue computation failed: the QR algorithm did not converge");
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

int bg_ode_equilibrium_scaled(const bg_ode *ode, double t, double *x, const double *scale, double ftol,
                              bg_eq_cache *cache, char *err, size_t errlen) {
  int n = ode ? ode->n : 0, rc = 0, k = 0;
  if (err && errlen) err[0] = 0;
  if ((rc = ode_check(ode, err, errlen)) != 0) return rc;
  if (!ode->jac || n == 0) return bg_ode_equilibrium(ode, t, x, ftol, err, errlen);
  if (cache && cache->n != n) cache = NULL;
  if (!(ftol > 0)) ftol = 1e-9;
  int m = n;   /* rows of the stacked system: n + k, at most 2n */
  size_t nn = (size_t)n * (size_t)n;
  double *mem = bg_malloc((3 * nn + 2 * nn + 10 * (size_t)n + 4) * sizeof *mem);
  if (!mem) {
    set_err(err, errlen, "out of memory in the equilibrium solver");
    return BG_ENOMEM;
  }
  double *J = mem, *Js = J + nn, *U = Js + nn, *A = U + nn, *f = A + 2 * nn, *D = f + n, *x0 = D + n, *b = x0 + n,
         *xt = b + 2 * (size_t)n, *ft = xt + n, *sv = ft + n;
  for (int i = 0; i < n; i++) D[i] = scale && scale[i] > 0 && isfinite(scale[i]) ? scale[i] : 1.0;
  memcpy(x0, x, (size_t)n * sizeof *x);
  eq_ctx e = {ode, t, 0, -1};
  double *s = NULL, *work = NULL;
  lapack_int *iwork = NULL, lwork = 0;
  const char *why = NULL;
  if (eq_f(&e, x, f)) {
    why = "the right-hand side cannot be evaluated at the initial guess";
    goto fail;
  }
  if (max_abs(f, n) <= ftol) goto ok;
  for (int iter = 0; iter < 60; iter++) {
    memset(J, 0, nn * sizeof *J);
    if (ode->jac(t, x, J, ode->ud) || first_nonfinite(J, n * n) >= 0) {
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
      m = n + k;
    }
    if (cached && cache->k == k) {
      /* same matrix as the cached one: the step is a product with its pseudo-inverse */
      eq_stacked_rhs(n, k, D, f, U, x0, x, b);
      eq_pinv_step(cache->pinv, n, m, b, xt);
      goto step;
    }
    if (!s) {   /* dgelsd workspace for the m x n system */
      double q = 0, dummy = 0;
      lapack_int qi = 0, r = 0;
      LAPACKE_dgelsd_work(LAPACK_COL_MAJOR, m, n, 1, &dummy, m, &dummy, m, &dummy, RCOND, &r, &q, -1, &qi);
      lwork = (lapack_int)q + 1;
      s = bg_malloc(((size_t)n + 1) * sizeof *s);
      work = bg_malloc((size_t)lwork * sizeof *work);
      iwork = bg_malloc(((size_t)qi + 32 * (size_t)n + 64) * sizeof *iwork);
      if (!s || !work || !iwork) {
        why = "out of memory";
        goto fail;
      }
    }
    /* A = [Js; U^T] (m x n), b = [-D f; U^T D (x0 - x)] */
    for (int j = 0; j < n; j++) {
      for (int i = 0; i < n; i++) A[(size_t)i + (size_t)j * m] = Js[(size_t)i + (size_t)j * n];
      for (int c = 0; c < k; c++) A[(size_t)(n + c) + (size_t)j * m] = U[(size_t)j + (size_t)c * n];
    }
    eq_stacked_rhs(n, k, D, f, U, x0, x, b);
    if (cache && iter == 0) {   /* remember this matrix and its pseudo-inverse for the next call */
      if (pseudo_inverse(m, n, A, cache->pinv) == 0) {
        memcpy(cache->Js, Js, nn * sizeof *Js);
        memcpy(cache->U, U, (size_t)k * (size_t)n * sizeof *U);
        cache->k = k;
        cache->valid = 1;
      } else cache->valid = 0;
    }
    lapack_int r = 0;
    lapack_int info = LAPACKE_dgelsd_work(LAPACK_COL_MAJOR, m, n, 1, A, m, b, m, s, RCOND, &r, work, lwork, iwork);
    if (info != 0) {
      why = "the least-squares step failed";
      goto fail;
    }
  step:;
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
  bg_free(mem); bg_free(s); bg_free(work); bg_free(iwork);
  return BG_ESOLVER;
ok:
  bg_free(mem); bg_free(s); bg_free(work); bg_free(iwork);
  return 0;
}
