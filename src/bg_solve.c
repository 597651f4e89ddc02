/*
** bg_solve.c -- the solver stage's SUNDIALS part: CVODE for integration, KINSOL for Newton on a
** regular system (see bg_solve.h; the LAPACK part is bg_equil.c).
**
** This is the only file that sees SUNDIALS.  A bg_integrator owns one SUNContext, one CVODE
** memory block, a serial state vector, two scratch vectors (local errors and error weights, read
** only when a run fails) and a dense matrix with its LU solver; all are made once and a run only
** calls CVodeReInit, so many short runs cost no allocation.  The linear solver is a small
** SUNDIALS direct solver of our own (LU in place, reciprocal pivots): its solve is the hot loop
** of a step, and with SUNLinSol_Dense instead the 4 s step steer takes 16 % longer
** (docs/performance.md).  CVODE's Jacobian storage is the same dense column-major layout as
** bg_ode's J[i + j*n], so the user's Jacobian is written straight into it.  CVODE's and
** KINSOL's error handlers copy the message into the object instead of printing it; failures
** become one line in the caller's buffer that names the time, the reason and the states
** involved.
*/
#include "bg_solve.h"

#include "bg.h"
#include "bg_err.h"
#include "bg_mem.h"

#include <math.h>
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

#define KIN_MAX_ITERS 200

/* ---- messages ------------------------------------------------------------------------ */

void bg_ode_state_name(bg_msg *m, const bg_ode *ode, int i) {
  if (ode->state_names && ode->state_names[i])
    bg_msg_add(m, "%s", ode->state_names[i]);
  else
    bg_msg_add(m, "x[%d]", i);
}

/* Indices of the (up to) k largest values of score[0..n-1], largest first; NaN ranks highest.
** Zero scores are not listed.  Returns how many were found. */
int bg_ode_top(const double *score, int n, int k, int *idx) {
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

int bg_ode_nonfinite(const double *v, int n) {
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

int bg_ode_check(const bg_ode *ode, char *err, size_t errlen) {
  if (!ode || !ode->rhs || ode->n < 1) {
    bg_strf(err, errlen, "invalid system: %s", !ode ? "no system given"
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
    int bad = bg_ode_nonfinite(f, it->ode.n);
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
  if ((rc = bg_ode_check(ode, err, errlen)) != 0) return rc;
  it = bg_calloc(1, sizeof *it);
  if (!it) {
    bg_strf(err, errlen, "out of memory creating the integrator");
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
       CVodeSetMaxOrd(it->cv, it->opts.max_order) == CV_SUCCESS &&
       (!it->opts.stab_lim_det || CVodeSetStabLimDet(it->cv, SUNTRUE) == CV_SUCCESS);
  if (!ok) {
    bg_strf(err, errlen, "cannot set up the integrator: %s",
            it->cvmsg[0] ? it->cvmsg : "invalid solver options");
    bg_integrator_free(&it);
    return BG_ESOLVER;
  }
  *out = it;
  return 0;
nomem:
  bg_integrator_free(&it);
  bg_strf(err, errlen, "out of memory creating the integrator");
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
  if (it->opts.stab_lim_det) CVodeGetNumStabLimOrderReds(it->cv, &s->stab_order_reds);
  s->steps += it->acc.steps;
  s->rhs_evals += it->acc.rhs_evals;
  s->jac_evals += it->acc.jac_evals;
  s->lin_setups += it->acc.lin_setups;
  s->err_test_fails += it->acc.err_test_fails;
  s->nonlin_iters += it->acc.nonlin_iters;
  s->stab_order_reds += it->acc.stab_order_reds;
}

/* The one-line report of a failed CVode call. */
static void report_failure(bg_integrator *it, int flag, double tret, char *err, size_t errlen) {
  bg_msg m;
  double t = tret;
  int rhs_flag = (flag == CV_RHSFUNC_FAIL || flag == CV_FIRST_RHSFUNC_ERR ||
                  flag == CV_REPTD_RHSFUNC_ERR || flag == CV_UNREC_RHSFUNC_ERR) &&
                 it->have_rhs_fail;
  int n = it->ode.n, idx[3], k;
  long nst = 0;
  double *ele, *ewt;
  bg_msg_init(&m, err, errlen);
  if (!m.buf) return;
  if (rhs_flag)
    t = it->rhs_t;
  else if (CVodeGetCurrentTime(it->cv, &t) != CV_SUCCESS)
    t = tret;
  bg_msg_add(&m, "solver failed at t = %.9g: ", t);
  if (it->cvmsg[0]) {
    const char *r = strip_time_prefix(it->cvmsg);
    size_t len = strlen(r);
    while (len > 0 && (r[len - 1] == '.' || r[len - 1] == '\n' || r[len - 1] == ' ')) len--;
    bg_msg_add(&m, "%.*s", (int)len, r);
  } else {
    bg_msg_add(&m, "CVODE returned %s", CVodeGetReturnFlagName(flag));
  }
  if (rhs_flag || it->have_rhs_fail) {
    if (rhs_flag)
      bg_msg_add(&m, " (");
    else
      bg_msg_add(&m, " (after a failed right-hand side evaluation at t = %.9g: ", it->rhs_t);
    if (it->bad_state >= 0) {
      bg_msg_add(&m, "the derivative of state ");
      bg_ode_state_name(&m, &it->ode, it->bad_state);
      bg_msg_add(&m, " is not finite)");
    } else {
      bg_msg_add(&m, "the right-hand side returned %d)", it->rhs_rc);
    }
  }
  /* Local error estimates exist only once a step has been taken. */
  if (CVodeGetNumSteps(it->cv, &nst) == CV_SUCCESS && nst > 0 &&
      CVodeGetEstLocalErrors(it->cv, it->ele) == CV_SUCCESS &&
      CVodeGetErrWeights(it->cv, it->ewt) == CV_SUCCESS) {
    ele = NV_DATA_S(it->ele);
    ewt = NV_DATA_S(it->ewt);
    for (int i = 0; i < n; i++) ele[i] = fabs(ele[i] * ewt[i]);  /* scratch: weighted errors */
    k = bg_ode_top(ele, n, 3, idx);
    if (k > 0) {
      bg_msg_add(&m, "; largest local error in state%s ", k > 1 ? "s" : "");
      for (int j = 0; j < k; j++) {
        if (j) bg_msg_add(&m, ", ");
        bg_ode_state_name(&m, &it->ode, idx[j]);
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
    bg_strf(err, errlen, "invalid argument: %s", !it ? "no integrator" : "no state vector");
    return BG_EARG;
  }
  n = it->ode.n;
  if (!isfinite(t0) || !isfinite(t_end) || t_end < t0 || isnan(dt_out)) {
    bg_strf(err, errlen, "invalid time interval: t0 = %g, t_end = %g, dt_out = %g", t0, t_end,
            dt_out);
    return BG_EARG;
  }
  if ((bad = bg_ode_nonfinite(x, n)) >= 0) {
    bg_msg m;
    bg_msg_init(&m, err, errlen);
    bg_msg_add(&m, "initial state ");
    bg_ode_state_name(&m, &it->ode, bad);
    bg_msg_add(&m, " is not finite (%g)", x[bad]);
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
    bg_strf(err, errlen, "cannot restart the integrator: %s", it->cvmsg);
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
        bg_strf(err, errlen, "cannot restart the integrator at t = %.9g: %s", seg, it->cvmsg);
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

/* ---- Newton with KINSOL -------------------------------------------------------------- */

typedef struct {
  const bg_ode *ode;
  double t;
} kin_ctx;

/* f(x); a derivative that is not finite is a recoverable failure (1). */
static int kin_f(N_Vector u, N_Vector fv, void *ud) {
  kin_ctx *e = ud;
  double *f = NV_DATA_S(fv);
  int rc = e->ode->rhs(e->t, NV_DATA_S(u), f, e->ode->ud);
  if (rc == 0 && bg_ode_nonfinite(f, e->ode->n) >= 0) rc = 1;
  return rc;
}

static int kin_jac(N_Vector u, N_Vector fu, SUNMatrix J, void *ud, N_Vector t1, N_Vector t2) {
  kin_ctx *e = ud;
  double *Jd = SUNDenseMatrix_Data(J);
  int n = e->ode->n, rc;
  (void)fu, (void)t1, (void)t2;
  memset(Jd, 0, (size_t)n * (size_t)n * sizeof *Jd);
  rc = e->ode->jac(e->t, NV_DATA_S(u), Jd, e->ode->ud);
  if (rc != 0) return rc;
  return bg_ode_nonfinite(Jd, n * n) >= 0 ? 1 : 0;
}

static void kin_errh(int code, const char *module, const char *function, char *msg, void *ud) {
  (void)code, (void)module, (void)function, (void)msg, (void)ud;  /* silenced: we fall back */
}

int bg_ode_kinsol(const bg_ode *ode, double t, double *x, double ftol) {
  kin_ctx ctx0 = {ode, t}, *e = &ctx0;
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
  if (bg_ode_nonfinite(NV_DATA_S(u), n) < 0) memcpy(x, NV_DATA_S(u), (size_t)n * sizeof *x);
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

