/*
** bg_sim.c -- the model's runs (bg.h): simulation with CVODE, equilibrium, modes.
**
** The model is handed to the solver stage as a first-order system (bg_ode): its right-hand side
** and Jacobian are the model's tapes, read at the inputs of the moment; when the work of the
** sources and the resistors is wanted it is integrated as two extra states.  Before each run the
** equations are read for where they stop being smooth in time (bg_time), so that no step
** crosses a breakpoint and the step is bounded by the inputs' time scale; a model with no states
** has its outputs evaluated on the output grid.
*/
#include "bg_int.h"

#include "bg_mem.h"
#include "bg_solve.h"
#include "bg_time.h"

#include <math.h>
#include <string.h>


typedef struct {
  bg_model *m;
  int energy;          /* two extra states: source work, dissipated work */
  double *J;           /* nx*nx scratch */
  double *y;
  bg_sim_fn fn;
  void *ud;
} sim_ctx;

static int ode_rhs(double t, const double *x, double *xdot, void *ud) {
  sim_ctx *c = ud;
  bg_model *m = c->m;
  bg_model_inputs_at(m, t);
  bg_tape_eval(m->t_rhs, t, x, m->pval, m->uval, m->work, xdot);
  if (c->energy) {
    double v[3];
    bg_tape_eval(m->t_pow, t, x, m->pval, m->uval, m->work, v);
    xdot[m->g.nx] = v[2];
    xdot[m->g.nx + 1] = v[1];
  }
  return 0;   /* the solver checks the values and names a non-finite derivative */
}

static int ode_jac(double t, const double *x, double *J, void *ud) {
  sim_ctx *c = ud;
  bg_model *m = c->m;
  int n = m->g.nx, N = n + (c->energy ? 2 : 0);
  bg_model_inputs_at(m, t);
  if (!c->energy) {
    bg_model_jac_eval(m, &m->jac, n, n, t, x, J);
    return 0;
  }
  bg_model_jac_eval(m, &m->jac, n, n, t, x, c->J);
  memset(J, 0, (size_t)N * (size_t)N * sizeof(double));
  for (int j = 0; j < n; j++)
    for (int i = 0; i < n; i++) J[i + (size_t)j * N] = c->J[i + (size_t)j * n];
  /* the work states' rows: central differences of the power sums (two rows only) */
  double v0[3], v1[3];
  double *xp = c->J;   /* reuse as scratch after copying */
  memcpy(xp, x, (size_t)n * sizeof(double));
  for (int j = 0; j < n; j++) {
    double h = 1e-7 * (fabs(x[j]) + 1e-3);
    xp[j] = x[j] + h;
    bg_tape_eval(m->t_pow, t, xp, m->pval, m->uval, m->work, v1);
    xp[j] = x[j] - h;
    bg_tape_eval(m->t_pow, t, xp, m->pval, m->uval, m->work, v0);
    xp[j] = x[j];
    J[n + (size_t)j * N] = (v1[2] - v0[2]) / (2 * h);
    J[n + 1 + (size_t)j * N] = (v1[1] - v0[1]) / (2 * h);
  }
  return 0;
}

static int sim_out(double t, const double *x, void *ud) {
  sim_ctx *c = ud;
  if (!c->fn) return 0;
  bg_model *m = c->m;
  if (c->y) {
    bg_model_inputs_at(m, t);
    bg_tape_eval(m->t_out, t, x, m->pval, m->uval, m->work, c->y);
  }
  return c->fn(t, x, c->y, c->ud);
}

/* ---- what the integration must not step over ---------------------------------------------
** The breakpoints of the equations integrated (the state derivatives, and the two power sums
** when the work is integrated too) in the run, found by bg_dag_time_breaks with every input
** read through its own expression, its constant or, for a function, the breakpoints its
** program gave (bg_model_set_input_breaks); and the default step bound: a quarter of the
** shortest time scale found, and 1/100 of the run when a function input with no breakpoints
** given enters the equations (the engine cannot see into it). */
#define SCALE_STEP 0.25      /* h <= SCALE_STEP * time scale */
#define OPAQUE_STEP 0.01     /* h <= OPAQUE_STEP * (t_end - t0) */

static int sim_breaks(bg_model *m, double t0, double t_end, int energy, double **pbr, int *pnbr, double *ph) {
  int nu = m->g.ninputs, nr = m->g.nx + (energy ? 2 : 0), nbr = 0, rc = 0;
  bg_ex *roots = bg_malloc(((size_t)nr + 1) * sizeof *roots), *uex = bg_malloc(((size_t)nu + 1) * sizeof *uex);
  double *uval = bg_malloc(((size_t)nu + 1) * sizeof *uval), *br = NULL, scale = HUGE_VAL, h = HUGE_VAL;
  unsigned char *used = bg_calloc((size_t)nu + 1, 1);
  if (roots && uex && uval && used) {
    memcpy(roots, m->sys.xdot, (size_t)m->g.nx * sizeof *roots);
    if (energy) {
      roots[m->g.nx] = m->sys.p_src;
      roots[m->g.nx + 1] = m->sys.p_diss;
    }
    for (int i = 0; i < nu; i++) {
      uex[i] = m->g.inputs[i].mode == 0 ? m->sys.uex[i] : BG_EX_NONE;
      uval[i] = m->g.inputs[i].mode == 1 ? m->g.inputs[i].value : NAN;
    }
    bg_time_view v = {m->pval, nu, uex, uval, t0, t_end};
    if (bg_time_breaks(m->sys.dag, roots, nr, &v, &br, &nbr, &scale, used)) rc = BG_ENOMEM;
  } else {
    rc = BG_ENOMEM;
  }
  if (scale < HUGE_VAL) h = SCALE_STEP * scale;
  for (int i = 0; i < nu && !rc; i++) {
    bg_input *u = &m->g.inputs[i];
    if (!used[i] || u->mode != 2) continue;
    if (!u->breaks_given) {
      h = fmin(h, OPAQUE_STEP * (t_end - t0));
      continue;
    }
    if (!u->nbreaks) continue;
    double *nb = bg_realloc(br, ((size_t)nbr + (size_t)u->nbreaks) * sizeof *nb);
    if (!nb) {
      rc = BG_ENOMEM;
      break;
    }
    br = nb;
    for (int k = 0; k < u->nbreaks; k++)
      if (u->breaks[k] > t0 && u->breaks[k] < t_end) br[nbr++] = u->breaks[k];
  }
  bg_free(roots);
  bg_free(uex);
  bg_free(uval);
  bg_free(used);
  if (rc) {
    bg_free(br);
    return bg_err_oom(&m->err);
  }
  *pbr = br;
  *pnbr = nbr;
  *ph = h < HUGE_VAL ? h : 0;
  return 0;
}

/* A model with no states: its outputs, functions of the inputs and t, at the output times. */
static int sim_outputs_only(bg_model *m, double t0, double t_end, double dt_out, bg_sim_fn fn, void *ud) {
  if (!fn) return 0;
  double *y = bg_malloc(((size_t)m->g.noutputs + 1) * sizeof *y), x0 = 0, tol = dt_out > 0 ? 1e-6 * dt_out : 0;
  if (!y) return bg_err_oom(&m->err);
  for (long k = 0;; k++) {
    double t = t0;
    int last = t_end == t0;
    if (k > 0) {
      t = dt_out > 0 ? t0 + (double)k * dt_out : t_end;
      last = dt_out <= 0 || t >= t_end - tol;
      if (last) t = t_end;
    }
    bg_model_inputs_at(m, t);
    bg_tape_eval(m->t_out, t, &x0, m->pval, m->uval, m->work, y);
    if (fn(t, &x0, y, ud) || last) break;
  }
  bg_free(y);
  return 0;
}

int bg_model_simulate(bg_model *m, const bg_sim_opts *opts, double t0, double *x, double t_end, double dt_out,
                      bg_sim_fn fn, void *ud, double energy[3]) {
  int rc = bg_model_ready(m);
  if (rc) return rc;
  if (!(t_end >= t0) || !isfinite(t0) || !isfinite(t_end))
    return bg_err_set(&m->err, BG_EARG, NULL, "the end time must not be before the start time, and both must be finite");
  if (opts && (opts->max_order < 0 || opts->max_order > 5))
    return bg_err_set(&m->err, BG_EARG, NULL, "max_order must be 1 to 5 (the largest BDF order), or 0 for the default 5; "
                      "got %d", opts->max_order);
  if (opts && opts->stab_lim_det != 0 && opts->stab_lim_det != 1)
    return bg_err_set(&m->err, BG_EARG, NULL, "stab_lim_det must be 0 (off) or 1 (on); got %d", opts->stab_lim_det);
  if (m->g.nx == 0 && !energy) return sim_outputs_only(m, t0, t_end, dt_out, fn, ud);
  if ((rc = bg_model_jac(m, &m->jac, m->sys.xdot, m->g.nx, BG_OP_STATE, m->g.nx))) return rc;
  if (energy && (rc = bg_model_power_tape(m))) return rc;
  sim_ctx c = {m, energy != NULL, NULL, NULL, fn, ud};
  int N = m->g.nx + (energy ? 2 : 0);
  double *xx = bg_malloc(((size_t)N + 1) * sizeof(double));
  c.J = bg_malloc(((size_t)m->g.nx * (size_t)m->g.nx + (size_t)m->g.nx + 1) * sizeof(double));
  c.y = bg_malloc(((size_t)m->g.noutputs + 1) * sizeof(double));
  if (!xx || !c.J || !c.y) {
    bg_free(xx); bg_free(c.J); bg_free(c.y);
    return bg_err_oom(&m->err);
  }
  if (m->g.nx) memcpy(xx, x, (size_t)m->g.nx * sizeof(double));
  double e0 = 0;
  if (energy) {
    xx[m->g.nx] = xx[m->g.nx + 1] = 0;
    bg_model_energy(m, t0, m->g.nx ? x : xx, &e0, NULL, NULL);
  }
  bg_ode ode = {N, ode_rhs, ode_jac, &c, (const char *const *)m->g.xname};
  bg_solver_opts so = {0};
  double h_auto = 0, *br = NULL;
  if ((rc = sim_breaks(m, t0, t_end, energy != NULL, &br, &so.nbreaks, &h_auto))) {
    bg_free(xx); bg_free(c.J); bg_free(c.y);
    return rc;
  }
  so.breaks = br;
  so.h_max = opts && opts->h_max > 0 ? opts->h_max : h_auto;   /* the grid plays no part */
  if (opts) {
    so.rtol = opts->rtol;
    so.atol = opts->atol;
    so.max_steps = opts->max_steps;
    so.max_order = opts->max_order;
    so.stab_lim_det = opts->stab_lim_det;
  }
  char err[600];
  err[0] = 0;
  rc = bg_ode_simulate(&ode, &so, t0, xx, t_end, dt_out, sim_out, &c, NULL, err, sizeof err);
  bg_free(br);
  if (rc == 0) {
    if (m->g.nx) memcpy(x, xx, (size_t)m->g.nx * sizeof(double));
    if (energy) {
      double e1 = 0;
      bg_model_energy(m, t_end, m->g.nx ? x : xx, &e1, NULL, NULL);
      energy[0] = xx[m->g.nx];
      energy[1] = xx[m->g.nx + 1];
      energy[2] = e1 - e0 - energy[0] + energy[1];
    }
  } else if (rc > 0) {
    rc = 0;   /* stopped by the callback */
  } else {
    rc = bg_err_set(&m->err, BG_ESOLVER, NULL, "%s", err[0] ? err : "the integrator failed");
  }
  bg_free(xx);
  bg_free(c.J);
  bg_free(c.y);
  return rc;
}

int bg_model_equilibrium(bg_model *m, double t, double *x) {
  int rc = bg_model_ready(m);
  if (rc) return rc;
  if ((rc = bg_model_jac(m, &m->jac, m->sys.xdot, m->g.nx, BG_OP_STATE, m->g.nx))) return rc;
  double *w = bg_malloc(((size_t)m->g.nx + 1) * sizeof(double));
  if (!w) return bg_err_oom(&m->err);
  if ((rc = bg_model_energy_weights(m, w))) {
    bg_free(w);
    return rc;
  }
  for (int k = 0; k < m->g.nx; k++) w[k] = w[k] > 0 && isfinite(w[k]) ? sqrt(w[k]) : 1.0;
  sim_ctx c = {m, 0, NULL, NULL, NULL, NULL};
  bg_ode ode = {m->g.nx, ode_rhs, ode_jac, &c, (const char *const *)m->g.xname};
  char err[600];
  err[0] = 0;
  if (!m->eqcache) m->eqcache = bg_eq_cache_new(m->g.nx);   /* NULL is fine: no caching */
  rc = bg_ode_equilibrium_scaled(&ode, t, x, w, 1e-9, m->eqcache, err, sizeof err);
  bg_free(w);
  if (rc) return bg_err_set(&m->err, BG_ESOLVER, NULL, "%s", err[0] ? err : "no equilibrium found");
  return 0;
}

int bg_model_modes(bg_model *m, double t, const double *x, double *re, double *im, double *vr) {
  int rc = bg_model_ready(m);
  if (rc) return rc;
  int n = m->g.nx;
  double *J = bg_malloc(((size_t)n * (size_t)n + 1) * sizeof(double));
  if (!J) return bg_err_oom(&m->err);
  rc = bg_model_jacobian(m, t, x, J);
  if (!rc) {
    char err[300];
    if (bg_eigen(n, J, re, im, vr, err, sizeof err)) rc = bg_err_set(&m->err, BG_ESOLVER, NULL, "%s", err);
  }
  bg_free(J);
  return rc;
}
