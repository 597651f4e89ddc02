/*
** bg_model.c -- the model object: drives the pipeline and answers the public interface (bg.h):
** building, tables, parameters and inputs, evaluation, energy and Jacobians.
**
** bg_model_compile() runs imports -> elaborate -> parameter values -> causality -> equations ->
** tapes.  After that the model holds: the DAG with one expression per state derivative, output,
** input default and initial value; tapes for the right-hand side, the outputs and the inputs;
** and, built on first use, the tape of the two power sums and the stored energy and the tapes
** of the sparse Jacobians d(xdot)/dx, d(xdot)/du, dy/dx, dy/du.  Parameters and inputs are
** leaves read from pval[] and uval[], so changing them never recompiles.  Evaluation allocates
** nothing, but for building a tape on first use.  Simulation, equilibria and modes are in
** bg_sim.c, the printers in bg_print.c.
*/
#include "bg_int.h"

#include "bg_causal.h"
#include "bg_mem.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

bg_model *bg_model_new(void) { return bg_calloc(1, sizeof(bg_model)); }

const char *bg_model_errmsg(const bg_model *m) { return m ? m->err.msg : "out of memory"; }

static void jac_free(bg_jac *J) {
  bg_tape_free(J->t);
  bg_free(J->i);
  bg_free(J->j);
  memset(J, 0, sizeof *J);
}

void bg_model_free(bg_model **mp) {
  if (!mp || !*mp) return;
  bg_model *m = *mp;
  bg_units_ref_free(&m->units);
  bg_load_free(&m->src);
  bg_graph_free(&m->g);
  bg_param_checks_free(&m->checks);
  bg_sys_free(&m->sys);
  bg_tape *tapes[] = {m->t_rhs, m->t_out, m->t_in, m->t_pow};
  for (size_t i = 0; i < sizeof tapes / sizeof tapes[0]; i++) bg_tape_free(tapes[i]);
  bg_jac *jacs[] = {&m->jac, &m->bjac, &m->cjac, &m->djac};
  for (size_t i = 0; i < sizeof jacs / sizeof jacs[0]; i++) jac_free(jacs[i]);
  bg_free(m->work);
  bg_free(m->pval);
  bg_free(m->uval);
  bg_free(m->udef);
  bg_free(m->jbuf);
  bg_free(m->wcache);
  bg_param_derived_free(&m->derived);
  bg_eq_cache_free(&m->eqcache);
  for (int i = 0; i < m->npending; i++) bg_free(m->pending[i].name);
  bg_free(m->pending);
  bg_free(m);
  *mp = NULL;
}

int bg_model_set_units(bg_model *m, bg_units *u) {
  if (!m || !u) return BG_EARG;
  bg_units_ref_set(&m->units, u);
  return BG_OK;
}

/* ---- loading ----------------------------------------------------------------------------- */

static int load(bg_model *m, const char *name, const char *dir, char *text, int top) {
  if (m->elaborated) {
    bg_free(text);
    return bg_err_set(&m->err, BG_ESTATE, NULL, "the model is already compiled");
  }
  return bg_load_text(&m->src, name, dir, text, top, &m->err);
}

int bg_model_load_file(bg_model *m, const char *path) {
  if (!m || !path) return BG_EARG;
  char *buf;
  int rc = bg_load_read(path, NULL, &buf, &m->err);
  if (rc) return rc;
  char dir[4096];
  bg_load_dir(path, dir, sizeof dir);
  return load(m, path, dir, buf, m->src.top == NULL);
}

int bg_model_load_string(bg_model *m, const char *name, const char *text, int top) {
  if (!m || !name || !text) return BG_EARG;
  char *t = bg_strdup(text);
  if (!t) return bg_err_oom(&m->err);
  return load(m, name, "", t, top);
}

/* ---- compile ------------------------------------------------------------------------------ */

bg_tape *bg_model_tape(bg_model *m, const bg_ex *roots, int n) {
  bg_ex *h = bg_malloc(((size_t)n + 1) * sizeof *h);
  if (!h) return NULL;
  if (bg_param_hoist(&m->derived, m->sys.dag, m->g.nparams, roots, n, h, &m->pval)) {
    bg_free(h);
    return NULL;
  }
  m->udef_ok = 0;
  bg_tape *t = bg_tape_compile(m->sys.dag, h, n);
  bg_free(h);
  if (t && bg_tape_work_size(t) > m->nwork) {
    double *w = bg_realloc(m->work, bg_tape_work_size(t) * sizeof(double));
    if (!w) {
      bg_tape_free(t);
      return NULL;
    }
    m->work = w;
    m->nwork = bg_tape_work_size(t);
  }
  return t;
}

/* Parameter values from their expressions, and (once compiled) into pval and checked. */
static int params_update(bg_model *m) {
  int rc = bg_param_evaluate(&m->g, &m->err);
  if (rc || !m->pval) return rc;
  for (int i = 0; i < m->g.nparams; i++) m->pval[i] = m->g.params[i].value;
  return bg_param_check_all(&m->checks, &m->g, m->sys.dag, m->pval, &m->err);
}

static int elaborate(bg_model *m) {
  int rc = bg_load_imports(&m->src, &m->err);
  if (!rc) rc = bg_graph_build(&m->g, m->src.top->stmts, m->src.top->nstmts, &m->src.subs, &m->units, &m->err);
  if (rc) return rc;
  bg_load_release(&m->src);   /* what the graph uses of the statements lives in their arenas */
  m->elaborated = 1;
  return 0;
}

static int compile_stages(bg_model *m) {
  if (!m->src.top) return bg_err_set(&m->err, BG_ESTATE, NULL, "no model loaded");
  int rc;
  if (!m->elaborated && (rc = elaborate(m))) return rc;
  /* values given with bg_model_set before elaboration */
  for (int i = 0; i < m->npending; i++) {
    int k = bg_model_param_index(m, m->pending[i].name);
    if (k < 0) return bg_err_set(&m->err, BG_ENAME, NULL, "no parameter '%s' in the model", m->pending[i].name);
    m->g.params[k].overridden = 1;
    m->g.params[k].value = m->pending[i].value;
  }
  if ((rc = params_update(m))) return rc;
  if (m->g.nnodes == 0) {
    bg_loc at = {m->src.top->name, 1, 1};
    return bg_err_set(&m->err, BG_EMODEL, &at, "the model has no elements: a bond graph needs at least one element and its bond "
                      "(a file of subsystems only is imported by another, or instantiated with 'use')");
  }
  if (!m->g.causal_done && (rc = bg_causal_assign(&m->g, &m->err))) return rc;
  if ((rc = bg_sys_build(&m->sys, &m->g, &m->checks, &m->err))) return rc;
  m->pval = bg_calloc((size_t)m->g.nparams + 1, sizeof(double));
  m->uval = bg_calloc((size_t)m->g.ninputs + 1, sizeof(double));
  m->udef = bg_calloc((size_t)m->g.ninputs + 1, sizeof(double));
  if (!m->pval || !m->uval || !m->udef) return bg_err_oom(&m->err);
  for (int i = 0; i < m->g.nparams; i++) m->pval[i] = m->g.params[i].value;
  m->t_rhs = bg_model_tape(m, m->sys.xdot, m->g.nx);
  m->t_out = bg_model_tape(m, m->sys.yex, m->g.noutputs);
  m->t_in = bg_model_tape(m, m->sys.uex, m->g.ninputs);
  if (!m->t_rhs || !m->t_out || !m->t_in) return bg_err_oom(&m->err);
  m->compiled = 1;
  return 0;
}

/* A failed compile leaves the stages half done; later calls return the same status and message
** instead of building on them. */
int bg_model_compile(bg_model *m) {
  if (!m) return BG_EARG;
  if (m->compiled) return 0;
  if (m->compile_status) return m->compile_status;
  int rc = compile_stages(m);
  if (rc) m->compile_status = rc;
  return rc;
}

/* ---- tables --------------------------------------------------------------------------------- */

int bg_model_nstates(const bg_model *m) { return m ? m->g.nx : 0; }
const char *bg_model_state_name(const bg_model *m, int i) { return m && i >= 0 && i < m->g.nx ? m->g.xname[i] : NULL; }
int bg_model_state_index(const bg_model *m, const char *name) {
  for (int i = 0; m && name && i < m->g.nx; i++)
    if (strcmp(m->g.xname[i], name) == 0) return i;
  return -1;
}
int bg_model_nparams(const bg_model *m) { return m ? m->g.nparams : 0; }
const char *bg_model_param_name(const bg_model *m, int i) { return m && i >= 0 && i < m->g.nparams ? m->g.params[i].name : NULL; }
const char *bg_model_param_unit(const bg_model *m, int i) { return m && i >= 0 && i < m->g.nparams ? m->g.params[i].unit : NULL; }
int bg_model_param_index(const bg_model *m, const char *name) {
  for (int i = 0; m && name && i < m->g.nparams; i++)
    if (strcmp(m->g.params[i].name, name) == 0) return i;
  return -1;
}
double bg_model_param_value(const bg_model *m, int i) {
  return m && i >= 0 && i < m->g.nparams ? m->g.params[i].value : NAN;
}

int bg_model_set_param(bg_model *m, int i, double value) {
  if (!m || i < 0 || i >= m->g.nparams) return BG_EARG;
  if (!isfinite(value)) return bg_err_set(&m->err, BG_EVALUE, NULL, "parameter '%s' must be a finite number", m->g.params[i].name);
  int was_over = m->g.params[i].overridden;
  double was = m->g.params[i].value;
  m->g.params[i].overridden = 1;
  m->g.params[i].value = value;
  m->wcache_ok = 0;
  int rc = params_update(m);
  if (rc) {   /* refused (a dependent parameter became infinite, say): back to the previous values */
    char msg[sizeof m->err.msg];
    snprintf(msg, sizeof msg, "%s", m->err.msg);
    m->g.params[i].overridden = was_over;
    m->g.params[i].value = was;
    params_update(m);
    snprintf(m->err.msg, sizeof m->err.msg, "%s", msg);
  }
  if (m->pval) {
    bg_param_derive(&m->derived, m->sys.dag, m->g.nparams, m->pval);
    m->udef_ok = 0;
  }
  return rc;
}

int bg_model_set(bg_model *m, const char *name, double value) {
  if (!m || !name) return BG_EARG;
  if (m->elaborated) {
    int i = bg_model_param_index(m, name);
    if (i < 0) return bg_err_set(&m->err, BG_ENAME, NULL, "no parameter '%s' in the model", name);
    return bg_model_set_param(m, i, value);
  }
  if (bg_mem_grow((void **)&m->pending, &m->cappending, m->npending + 1, sizeof *m->pending))
    return bg_err_oom(&m->err);
  m->pending[m->npending].name = bg_strdup(name);
  if (!m->pending[m->npending].name) return bg_err_oom(&m->err);
  m->pending[m->npending++].value = value;
  return 0;
}

int bg_model_ninputs(const bg_model *m) { return m ? m->g.ninputs : 0; }
const char *bg_model_input_name(const bg_model *m, int i) { return m && i >= 0 && i < m->g.ninputs ? m->g.inputs[i].name : NULL; }
const char *bg_model_input_unit(const bg_model *m, int i) { return m && i >= 0 && i < m->g.ninputs ? m->g.inputs[i].unit : NULL; }
int bg_model_input_index(const bg_model *m, const char *name) {
  for (int i = 0; m && name && i < m->g.ninputs; i++)
    if (strcmp(m->g.inputs[i].name, name) == 0) return i;
  return -1;
}
/* An input whose time derivative the equations use (a storage element reduced from derivative
** causality) keeps its own expression: replacing it would leave a stale rate in the equations. */
static int input_fixed(bg_model *m, int i) {
  if (!m->g.inputs[i].rate_used) return 0;
  return bg_err_set(&m->err, BG_ESTATE, &m->g.inputs[i].loc,
                  "input '%s' cannot be replaced: the equations use its time derivative (a storage element in "
                  "derivative causality depends on it); change its expression in the model instead",
                  m->g.inputs[i].name);
}

/* A new value or function forgets the breakpoints given for the old one. */
static void input_forget_breaks(bg_input *u) {
  bg_free(u->breaks);
  u->breaks = NULL;
  u->nbreaks = 0;
  u->breaks_given = 0;
}

int bg_model_set_input_value(bg_model *m, int i, double value) {
  if (!m || i < 0 || i >= m->g.ninputs) return BG_EARG;
  if (input_fixed(m, i)) return BG_ESTATE;
  input_forget_breaks(&m->g.inputs[i]);
  m->g.inputs[i].mode = 1;
  m->g.inputs[i].value = value;
  return 0;
}
int bg_model_set_input_fn(bg_model *m, int i, double (*fn)(double, void *), void *ud) {
  if (!m || i < 0 || i >= m->g.ninputs) return BG_EARG;
  if (fn && input_fixed(m, i)) return BG_ESTATE;
  input_forget_breaks(&m->g.inputs[i]);
  m->g.inputs[i].mode = fn ? 2 : 0;
  m->g.inputs[i].fn = fn;
  m->g.inputs[i].fn_ud = ud;
  return 0;
}
int bg_model_set_input_breaks(bg_model *m, int i, const double *t, int n) {
  if (!m || i < 0 || i >= m->g.ninputs || n < 0 || (n > 0 && !t)) return BG_EARG;
  bg_input *u = &m->g.inputs[i];
  if (u->mode != 2)
    return bg_err_set(&m->err, BG_ESTATE, NULL, "input '%s' is not given by a function: its breakpoints are the engine's to find "
                    "(set the function first with bg_model_set_input_fn)", u->name);
  for (int k = 0; k < n; k++)
    if (!isfinite(t[k])) return bg_err_set(&m->err, BG_EVALUE, NULL, "breakpoint %d of input '%s' is not a finite time", k + 1, u->name);
  double *b = n ? bg_malloc((size_t)n * sizeof *b) : NULL;
  if (n && !b) return bg_err_oom(&m->err);
  if (n) memcpy(b, t, (size_t)n * sizeof *b);
  input_forget_breaks(u);
  u->breaks = b;
  u->nbreaks = n;
  u->breaks_given = 1;
  return 0;
}
int bg_model_noutputs(const bg_model *m) { return m ? m->g.noutputs : 0; }
const char *bg_model_output_name(const bg_model *m, int i) { return m && i >= 0 && i < m->g.noutputs ? m->g.outputs[i].name : NULL; }
const char *bg_model_output_unit(const bg_model *m, int i) { return m && i >= 0 && i < m->g.noutputs ? m->g.outputs[i].unit : NULL; }
int bg_model_output_index(const bg_model *m, const char *name) {
  for (int i = 0; m && name && i < m->g.noutputs; i++)
    if (strcmp(m->g.outputs[i].name, name) == 0) return i;
  return -1;
}

/* ---- evaluation ------------------------------------------------------------------------------ */
/* ---- evaluation ------------------------------------------------------------------------------ */

int bg_model_ready(bg_model *m) {
  if (!m) return BG_EARG;
  if (!m->compiled) return bg_err_set(&m->err, BG_ESTATE, NULL, "the model is not compiled");
  return 0;
}

/* Inputs at time t: a value or function set through the API, else the default expression (from
** the input tape, evaluated again only when it reads t or the parameters changed). */
void bg_model_inputs_at(bg_model *m, double t) {
  if (m->g.ninputs == 0) return;
  if (!m->udef_ok) {
    bg_tape_eval(m->t_in, t, NULL, m->pval, NULL, m->work, m->udef);
    m->udef_ok = !bg_tape_reads_time(m->t_in);
  }
  for (int i = 0; i < m->g.ninputs; i++) {
    bg_input *u = &m->g.inputs[i];
    m->uval[i] = u->mode == 1 ? u->value : u->mode == 2 ? u->fn(t, u->fn_ud) : m->udef[i];
  }
}

int bg_model_rhs(bg_model *m, double t, const double *x, double *xdot) {
  int rc = bg_model_ready(m);
  if (rc) return rc;
  bg_model_inputs_at(m, t);
  bg_tape_eval(m->t_rhs, t, x, m->pval, m->uval, m->work, xdot);
  return 0;
}

int bg_model_outputs(bg_model *m, double t, const double *x, double *y) {
  int rc = bg_model_ready(m);
  if (rc) return rc;
  bg_model_inputs_at(m, t);
  bg_tape_eval(m->t_out, t, x, m->pval, m->uval, m->work, y);
  return 0;
}

int bg_model_energy_weights(bg_model *m, double *w) {
  int rc = bg_model_ready(m);
  if (rc) return rc;
  if (!m->wcache_ok) {   /* symbolic second derivatives, once per set of parameter values */
    if (!m->wcache && !(m->wcache = bg_malloc(((size_t)m->g.nx + 1) * sizeof(double))))
      return bg_err_oom(&m->err);
    for (int k = 0; k < m->g.nx; k++) {
      bg_ex d2 = bg_dag_diff(m->sys.dag, bg_dag_diff(m->sys.dag, m->sys.e_stored, BG_OP_STATE, k), BG_OP_STATE, k);
      m->wcache[k] = bg_dag_eval(m->sys.dag, d2, 0, NULL, m->pval, NULL, NULL);
    }
    if (bg_dag_failed(m->sys.dag)) return bg_err_oom(&m->err);
    m->wcache_ok = 1;
  }
  memcpy(w, m->wcache, (size_t)m->g.nx * sizeof(double));
  return 0;
}

int bg_model_initial_state(const bg_model *m, double *x) {
  if (!m || !m->compiled) return BG_ESTATE;
  for (int k = 0; k < m->g.nx; k++) x[k] = bg_dag_eval(m->sys.dag, m->sys.x0ex[k], 0, NULL, m->pval, NULL, NULL);
  return 0;
}

/* The power tape, built on first use: energy bookkeeping is optional. */
int bg_model_power_tape(bg_model *m) {
  if (m->t_pow) return 0;
  bg_ex pw[3] = {m->sys.e_stored, m->sys.p_diss, m->sys.p_src};
  m->t_pow = bg_model_tape(m, pw, 3);
  return m->t_pow ? 0 : bg_err_oom(&m->err);
}

int bg_model_energy(bg_model *m, double t, const double *x, double *stored, double *pd, double *ps) {
  int rc = bg_model_ready(m);
  if (rc) return rc;
  if ((rc = bg_model_power_tape(m))) return rc;
  double v[3];
  bg_model_inputs_at(m, t);
  bg_tape_eval(m->t_pow, t, x, m->pval, m->uval, m->work, v);
  if (stored) *stored = m->sys.linear_energy ? v[0] : NAN;
  if (pd) *pd = v[1];
  if (ps) *ps = v[2];
  return 0;
}


/* ---- Jacobians ------------------------------------------------------------------------------ */

int bg_model_jac(bg_model *m, bg_jac *J, const bg_ex *roots, int nr, bg_op op, int nv) {
  if (J->t) return 0;
  bg_ex *ent;
  if (bg_dag_jacobian(m->sys.dag, roots, nr, op, nv, &ent, &J->i, &J->j, &J->n)) return bg_err_oom(&m->err);
  J->t = bg_model_tape(m, ent, J->n);
  bg_free(ent);
  size_t need = (size_t)J->n + 1;
  if (J->t && (!m->jbuf || need > (size_t)m->njbuf)) {
    double *b = bg_realloc(m->jbuf, need * sizeof(double));
    if (b) {
      m->jbuf = b;
      m->njbuf = (int)need;
    } else {
      bg_tape_free(J->t);
      J->t = NULL;
    }
  }
  if (!J->t) {
    jac_free(J);
    return bg_err_oom(&m->err);
  }
  return 0;
}

void bg_model_jac_eval(bg_model *m, const bg_jac *J, int rows, int cols, double time, const double *x, double *M) {
  memset(M, 0, (size_t)rows * (size_t)cols * sizeof(double));
  bg_tape_eval(J->t, time, x, m->pval, m->uval, m->work, m->jbuf);
  for (int k = 0; k < J->n; k++) M[J->i[k] + (size_t)J->j[k] * (size_t)rows] = m->jbuf[k];
}

int bg_model_jacobian(bg_model *m, double t, const double *x, double *J) {
  int rc = bg_model_ready(m);
  if (rc || (rc = bg_model_jac(m, &m->jac, m->sys.xdot, m->g.nx, BG_OP_STATE, m->g.nx))) return rc;
  bg_model_inputs_at(m, t);
  bg_model_jac_eval(m, &m->jac, m->g.nx, m->g.nx, t, x, J);
  return 0;
}

int bg_model_input_jacobian(bg_model *m, double t, const double *x, double *B) {
  int rc = bg_model_ready(m);
  if (rc || (rc = bg_model_jac(m, &m->bjac, m->sys.xdot, m->g.nx, BG_OP_INPUT, m->g.ninputs))) return rc;
  bg_model_inputs_at(m, t);
  bg_model_jac_eval(m, &m->bjac, m->g.nx, m->g.ninputs, t, x, B);
  return 0;
}

int bg_model_output_jacobian(bg_model *m, double t, const double *x, double *C, double *D) {
  int rc = bg_model_ready(m);
  if (rc || (rc = bg_model_jac(m, &m->cjac, m->sys.yex, m->g.noutputs, BG_OP_STATE, m->g.nx)) ||
      (rc = bg_model_jac(m, &m->djac, m->sys.yex, m->g.noutputs, BG_OP_INPUT, m->g.ninputs)))
    return rc;
  bg_model_inputs_at(m, t);
  if (C) bg_model_jac_eval(m, &m->cjac, m->g.noutputs, m->g.nx, t, x, C);
  if (D) bg_model_jac_eval(m, &m->djac, m->g.noutputs, m->g.ninputs, t, x, D);
  return 0;
}
