/*
** bg_model.c -- the model object: drives the pipeline and answers the public interface (bg.h).
**
** bg_model_compile() runs elaborate -> causality -> equations -> tapes.  After that the model
** holds: the DAG with one expression per state derivative, output, input default and initial
** value; tapes for the right-hand side, the outputs and the inputs; and, built on first use,
** the tape of the two power sums and the stored energy and the tapes of the sparse Jacobians
** d(xdot)/dx, d(xdot)/du, dy/dx, dy/du.  Parameters and inputs are leaves read from pval[] and
** uval[], so changing them never recompiles.  Evaluation allocates nothing, but for building
** a tape on first use.
*/
#include "bg_int.h"
#include "bg_solve.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

static const char *status_msgs[] = {
#define X(name, value, msg) msg,
    BG_STATUS_LIST(X)
#undef X
};

const char *bg_status_string(int status) {
  int i = -status;
  if (i < 0 || i >= (int)(sizeof status_msgs / sizeof status_msgs[0])) return "unknown status";
  return status_msgs[i];
}

int bg_error(bg_model *m, int status, const bg_loc *loc, const char *fmt, ...) {
  if (!m) return status;
  char msg[900];
  va_list ap;
  va_start(ap, fmt);
  vsnprintf(msg, sizeof msg, fmt, ap);
  va_end(ap);
  if (loc && loc->file) snprintf(m->errmsg, sizeof m->errmsg, "%s:%d:%d: error: %s", loc->file, loc->line, loc->col, msg);
  else if (m->top) snprintf(m->errmsg, sizeof m->errmsg, "%s: error: %s", m->top->name, msg);   /* the model's file */
  else snprintf(m->errmsg, sizeof m->errmsg, "error: %s", msg);
  return status;
}

bg_model *bg_model_new(void) { return bg_calloc(1, sizeof(bg_model)); }

const char *bg_model_errmsg(const bg_model *m) { return m ? m->errmsg : "out of memory"; }

void bg_model_free(bg_model **mp) {
  if (!mp || !*mp) return;
  bg_model *m = *mp;
  if (m->own_units) bg_units_free(&m->units);
  for (bg_source *s = m->sources, *n; s; s = n) {
    n = s->next;
    bg_stmts_free(s->stmts, s->nstmts);
    bg_free(s->name);
    bg_free(s->dir);
    bg_free(s->text);
    bg_free(s);
  }
  for (int i = 0; i < m->nsubs; i++) {
    bg_stmts_free(m->subs[i]->stmts, m->subs[i]->nstmts);
    bg_free(m->subs[i]->name);
    bg_free(m->subs[i]);
  }
  bg_free(m->subs);
  bg_free(m->subidx);
  for (bg_scope *s = m->scopes, *n; s; s = n) {
    n = s->next_alloc;
    bg_free(s->syms);
    bg_free(s->hash);
    bg_free(s->prefix);
    bg_free(s);
  }
  for (int i = 0; i < m->nnodes; i++) {
    bg_free(m->nodes[i].port_bond);
    bg_free(m->nodes[i].jbonds);
    if (m->nodes[i].kind == BG_E_CF || m->nodes[i].kind == BG_E_IF) bg_free(m->nodes[i].init_field);
  }
  for (int i = 0; i < m->nfieldck; i++) bg_free(m->fieldck[i].K);
  bg_free(m->fieldck);
  bg_free(m->nodes);
  bg_free(m->bonds);
  bg_free(m->params);
  for (int i = 0; i < m->ninputs; i++) bg_free(m->inputs[i].breaks);
  bg_free(m->inputs);
  bg_free(m->outputs);
  for (int i = 0; i < m->nproblems; i++) bg_free(m->problems[i].text);
  bg_free(m->problems);
  bg_free(m->xname);
  bg_arena_free(m->names);
  bg_free(m->xnode);
  bg_free(m->xport);
  bg_dag_free(m->dag);
  bg_free(m->xdot);
  bg_free(m->yex);
  bg_free(m->uex);
  bg_free(m->x0ex);
  bg_tape *tapes[] = {m->t_rhs, m->t_out, m->t_in, m->t_pow, m->t_jac, m->t_bjac, m->t_cjac, m->t_djac};
  for (size_t i = 0; i < sizeof tapes / sizeof tapes[0]; i++) bg_tape_free(tapes[i]);
  int *idx[] = {m->jac_i, m->jac_j, m->bjac_i, m->bjac_j, m->cjac_i, m->cjac_j, m->djac_i, m->djac_j};
  for (size_t i = 0; i < sizeof idx / sizeof idx[0]; i++) bg_free(idx[i]);
  bg_free(m->work);
  bg_free(m->pval);
  bg_free(m->uval);
  bg_free(m->udef);
  bg_free(m->jbuf);
  bg_free(m->wcache);
  bg_free(m->dexpr);
  bg_free(m->dhash);
  bg_free(m->hoist_memo);
  bg_eq_cache_free(&m->eqcache);
  for (int i = 0; i < m->npending; i++) bg_free(m->pending[i].name);
  bg_free(m->pending);
  bg_free(m);
  *mp = NULL;
}

BG_INTERNAL int bg_add_source(bg_model *m, const char *name, const char *dir, char *text, bg_source **out);

static int load(bg_model *m, const char *name, const char *dir, char *text, int top) {
  if (m->elaborated) {
    bg_free(text);
    return bg_error(m, BG_ESTATE, NULL, "the model is already compiled");
  }
  bg_source *s;
  int rc = bg_add_source(m, name, dir, text, &s);
  if (rc) return rc;
  if (top) {
    if (m->top) return bg_error(m, BG_ESTATE, NULL, "a top-level model is already loaded ('%s')", m->top->name);
    m->top = s;
  }
  return bg_parse_source(m, s);
}

int bg_model_load_file(bg_model *m, const char *path) {
  if (!m || !path) return BG_EARG;
  char *buf;
  int rc = bg_read_text(m, path, NULL, &buf);
  if (rc) return rc;
  char dir[4096];
  snprintf(dir, sizeof dir, "%s", path);
  char *slash = strrchr(dir, '/');
  if (slash) *slash = 0;
  else snprintf(dir, sizeof dir, ".");
  return load(m, path, dir, buf, m->top == NULL);
}

int bg_model_load_string(bg_model *m, const char *name, const char *text, int top) {
  if (!m || !name || !text) return BG_EARG;
  char *t = bg_strdup(text);
  if (!t) return bg_error(m, BG_ENOMEM, NULL, "out of memory");
  return load(m, name, "", t, top);
}

/* ---- compile ------------------------------------------------------------------------------ */

/* ---- hoisting: subexpressions of parameters alone leave the tapes ----------------------
** A node that depends on no state, input, time or unknown is a function of the parameters only:
** it becomes a derived parameter (a PARAM leaf past the model's own), computed by
** update_derived() when the parameters change.  A division by such an expression becomes a
** product with its hoisted reciprocal.  The DAG keeps the original expressions (printing, C),
** only the tapes see the rewritten ones. */

static int param_only(const bg_dag *d, bg_ex e) {
  return !bg_dag_depends(d, e, BG_OP_STATE, -1) && !bg_dag_depends(d, e, BG_OP_INPUT, -1) &&
         !bg_dag_depends(d, e, BG_OP_TIME, -1) && !bg_dag_depends(d, e, BG_OP_UNKNOWN, -1);
}

/* (Re)build the index of dexpr[0..nderived) with room for twice as many.  -1 out of memory. */
static int derived_reindex(bg_model *m) {
  int cap = 16;
  while (cap < 4 * m->nderived + 4) cap *= 2;
  int *h = bg_calloc((size_t)cap, sizeof *h);
  if (!h) return -1;
  for (int k = 0; k < m->nderived; k++) {
    unsigned i = (unsigned)m->dexpr[k] * 2654435761u & (unsigned)(cap - 1);
    while (h[i]) i = (i + 1) & (unsigned)(cap - 1);
    h[i] = k + 1;
  }
  bg_free(m->dhash);
  m->dhash = h;
  m->dhcap = cap;
  return 0;
}

static bg_ex derived_leaf(bg_model *m, bg_ex e) {
  unsigned mask = (unsigned)m->dhcap - 1;
  for (unsigned i = (unsigned)e * 2654435761u & mask; m->dhcap && m->dhash[i]; i = (i + 1) & mask)
    if (m->dexpr[m->dhash[i] - 1] == e) return bg_dag_leaf(m->dag, BG_OP_PARAM, m->nparams + m->dhash[i] - 1);
  if (bg_grow((void **)&m->dexpr, &m->capderived, m->nderived + 1, sizeof *m->dexpr)) return BG_EX_NONE;
  m->dexpr[m->nderived++] = e;
  if (2 * m->nderived > m->dhcap) {
    if (derived_reindex(m)) {
      m->nderived--;
      return BG_EX_NONE;
    }
  } else {
    unsigned i = (unsigned)e * 2654435761u & mask;
    while (m->dhash[i]) i = (i + 1) & mask;
    m->dhash[i] = m->nderived;
  }
  return bg_dag_leaf(m->dag, BG_OP_PARAM, m->nparams + m->nderived - 1);
}

static bg_ex hoist(bg_model *m, bg_ex e) {
  bg_dag *d = m->dag;
  if (e == BG_EX_NONE) return e;
  if (e < m->nhoist_memo && m->hoist_memo[e] != BG_EX_NONE) return m->hoist_memo[e];
  const bg_node *nd = bg_dag_node(d, e);
  bg_op op = nd->op;
  bg_ex a = nd->a, b = nd->b, c = nd->c, r;
  if (bg_op_arity(op) == 0) r = e;
  else if (param_only(d, e)) r = derived_leaf(m, e);
  else if (op == BG_OP_DIV && param_only(d, b) && !bg_dag_is_const(d, b, NULL))
    r = bg_dag_mul(d, hoist(m, a), derived_leaf(m, bg_dag_div(d, bg_dag_const(d, 1), b)));
  else {
    bg_ex ha = hoist(m, a), hb = hoist(m, b), hc = hoist(m, c);
    r = bg_dag_op(d, op, ha, hb, hc);
  }
  if (e < m->nhoist_memo) m->hoist_memo[e] = r;
  return r;
}

/* Derived parameter values into pval[nparams ...]. */
static void update_derived(bg_model *m) {
  m->udef_ok = 0;
  for (int k = 0; k < m->nderived; k++)
    m->pval[m->nparams + k] = bg_dag_eval(m->dag, m->dexpr[k], 0, NULL, m->pval, NULL, NULL);
}

/* Rewrite roots for a tape; grows pval for new derived parameters and fills them in. */
static int hoist_roots(bg_model *m, const bg_ex *in, int n, bg_ex *out) {
  int size = bg_dag_size(m->dag);
  if (size > m->nhoist_memo) {
    bg_ex *memo = bg_realloc(m->hoist_memo, ((size_t)size + 1) * sizeof *memo);
    if (!memo) return BG_ENOMEM;
    for (int i = m->nhoist_memo; i < size; i++) memo[i] = BG_EX_NONE;
    m->hoist_memo = memo;
    m->nhoist_memo = size;
  }
  int nd0 = m->nderived;
  for (int i = 0; i < n; i++) out[i] = hoist(m, in[i]);
  double *pv = bg_dag_failed(m->dag) ? NULL
               : bg_realloc(m->pval, ((size_t)m->nparams + (size_t)m->nderived + 1) * sizeof *pv);
  if (!pv) {   /* pval keeps its size: forget the derived parameters it has no room for */
    m->nderived = nd0;
    for (int i = 0; i < m->nhoist_memo; i++) m->hoist_memo[i] = BG_EX_NONE;
    if (derived_reindex(m)) {   /* no room for the index: the next derived parameter rebuilds it */
      bg_free(m->dhash);
      m->dhash = NULL;
      m->dhcap = 0;
    }
    return BG_ENOMEM;
  }
  m->pval = pv;
  update_derived(m);
  return 0;
}

static bg_tape *tape_of(bg_model *m, const bg_ex *roots, int n) {
  bg_ex *h = bg_malloc(((size_t)n + 1) * sizeof *h);
  if (!h) return NULL;
  if (hoist_roots(m, roots, n, h)) {
    bg_free(h);
    return NULL;
  }
  bg_tape *t = bg_tape_compile(m->dag, h, n);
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

static int compile_stages(bg_model *m);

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

static int compile_stages(bg_model *m) {
  if (!m->top) return bg_error(m, BG_ESTATE, NULL, "no model loaded");
  int rc;
  if (!m->elaborated && (rc = bg_elaborate(m))) return rc;
  /* values given with bg_model_set before elaboration */
  for (int i = 0; i < m->npending; i++) {
    int k = bg_model_param_index(m, m->pending[i].name);
    if (k < 0) return bg_error(m, BG_ENAME, NULL, "no parameter '%s' in the model", m->pending[i].name);
    m->params[k].overridden = 1;
    m->params[k].value = m->pending[i].value;
  }
  if ((rc = bg_params_evaluate(m))) return rc;
  if (m->nnodes == 0) {
    bg_loc at = {m->top->name, 1, 1};
    return bg_error(m, BG_EMODEL, &at, "the model has no elements: a bond graph needs at least one element and its bond "
                    "(a file of subsystems only is imported by another, or instantiated with 'use')");
  }
  if (!m->causal_done && (rc = bg_causality(m))) return rc;
  if ((rc = bg_equations(m))) return rc;
  m->pval = bg_calloc((size_t)m->nparams + 1, sizeof(double));
  m->uval = bg_calloc((size_t)m->ninputs + 1, sizeof(double));
  m->udef = bg_calloc((size_t)m->ninputs + 1, sizeof(double));
  if (!m->pval || !m->uval || !m->udef) return bg_error(m, BG_ENOMEM, NULL, "out of memory");
  for (int i = 0; i < m->nparams; i++) m->pval[i] = m->params[i].value;
  m->t_rhs = tape_of(m, m->xdot, m->nx);
  m->t_out = tape_of(m, m->yex, m->noutputs);
  m->t_in = tape_of(m, m->uex, m->ninputs);
  if (!m->t_rhs || !m->t_out || !m->t_in) return bg_error(m, BG_ENOMEM, NULL, "out of memory");
  m->compiled = 1;
  return 0;
}

/* ---- tables --------------------------------------------------------------------------------- */

int bg_model_nstates(const bg_model *m) { return m ? m->nx : 0; }
const char *bg_model_state_name(const bg_model *m, int i) { return m && i >= 0 && i < m->nx ? m->xname[i] : NULL; }
int bg_model_state_index(const bg_model *m, const char *name) {
  for (int i = 0; m && name && i < m->nx; i++)
    if (strcmp(m->xname[i], name) == 0) return i;
  return -1;
}
int bg_model_nparams(const bg_model *m) { return m ? m->nparams : 0; }
const char *bg_model_param_name(const bg_model *m, int i) { return m && i >= 0 && i < m->nparams ? m->params[i].name : NULL; }
const char *bg_model_param_unit(const bg_model *m, int i) { return m && i >= 0 && i < m->nparams ? m->params[i].unit : NULL; }
int bg_model_param_index(const bg_model *m, const char *name) {
  for (int i = 0; m && name && i < m->nparams; i++)
    if (strcmp(m->params[i].name, name) == 0) return i;
  return -1;
}
double bg_model_param_value(const bg_model *m, int i) {
  return m && i >= 0 && i < m->nparams ? m->params[i].value : NAN;
}

int bg_model_set_param(bg_model *m, int i, double value) {
  if (!m || i < 0 || i >= m->nparams) return BG_EARG;
  if (!isfinite(value)) return bg_error(m, BG_EVALUE, NULL, "parameter '%s' must be a finite number", m->params[i].name);
  int was_over = m->params[i].overridden;
  double was = m->params[i].value;
  m->params[i].overridden = 1;
  m->params[i].value = value;
  m->wcache_ok = 0;
  int rc = bg_params_evaluate(m);
  if (rc) {   /* refused (a dependent parameter became infinite, say): back to the previous values */
    char msg[sizeof m->errmsg];
    snprintf(msg, sizeof msg, "%s", m->errmsg);
    m->params[i].overridden = was_over;
    m->params[i].value = was;
    bg_params_evaluate(m);
    snprintf(m->errmsg, sizeof m->errmsg, "%s", msg);
  }
  if (m->pval) update_derived(m);
  return rc;
}

int bg_model_set(bg_model *m, const char *name, double value) {
  if (!m || !name) return BG_EARG;
  if (m->elaborated) {
    int i = bg_model_param_index(m, name);
    if (i < 0) return bg_error(m, BG_ENAME, NULL, "no parameter '%s' in the model", name);
    return bg_model_set_param(m, i, value);
  }
  if (bg_grow((void **)&m->pending, &m->cappending, m->npending + 1, sizeof *m->pending))
    return bg_error(m, BG_ENOMEM, NULL, "out of memory");
  m->pending[m->npending].name = bg_strdup(name);
  if (!m->pending[m->npending].name) return bg_error(m, BG_ENOMEM, NULL, "out of memory");
  m->pending[m->npending++].value = value;
  return 0;
}

int bg_model_ninputs(const bg_model *m) { return m ? m->ninputs : 0; }
const char *bg_model_input_name(const bg_model *m, int i) { return m && i >= 0 && i < m->ninputs ? m->inputs[i].name : NULL; }
const char *bg_model_input_unit(const bg_model *m, int i) { return m && i >= 0 && i < m->ninputs ? m->inputs[i].unit : NULL; }
int bg_model_input_index(const bg_model *m, const char *name) {
  for (int i = 0; m && name && i < m->ninputs; i++)
    if (strcmp(m->inputs[i].name, name) == 0) return i;
  return -1;
}
/* An input whose time derivative the equations use (a storage element reduced from derivative
** causality) keeps its own expression: replacing it would leave a stale rate in the equations. */
static int input_fixed(bg_model *m, int i) {
  if (!m->inputs[i].rate_used) return 0;
  return bg_error(m, BG_ESTATE, &m->inputs[i].loc,
                  "input '%s' cannot be replaced: the equations use its time derivative (a storage element in "
                  "derivative causality depends on it); change its expression in the model instead",
                  m->inputs[i].name);
}

/* A new value or function forgets the breakpoints given for the old one. */
static void input_forget_breaks(bg_input *u) {
  bg_free(u->breaks);
  u->breaks = NULL;
  u->nbreaks = 0;
  u->breaks_given = 0;
}

int bg_model_set_input_value(bg_model *m, int i, double value) {
  if (!m || i < 0 || i >= m->ninputs) return BG_EARG;
  if (input_fixed(m, i)) return BG_ESTATE;
  input_forget_breaks(&m->inputs[i]);
  m->inputs[i].mode = 1;
  m->inputs[i].value = value;
  return 0;
}
int bg_model_set_input_fn(bg_model *m, int i, double (*fn)(double, void *), void *ud) {
  if (!m || i < 0 || i >= m->ninputs) return BG_EARG;
  if (fn && input_fixed(m, i)) return BG_ESTATE;
  input_forget_breaks(&m->inputs[i]);
  m->inputs[i].mode = fn ? 2 : 0;
  m->inputs[i].fn = fn;
  m->inputs[i].fn_ud = ud;
  return 0;
}
int bg_model_set_input_breaks(bg_model *m, int i, const double *t, int n) {
  if (!m || i < 0 || i >= m->ninputs || n < 0 || (n > 0 && !t)) return BG_EARG;
  bg_input *u = &m->inputs[i];
  if (u->mode != 2)
    return bg_error(m, BG_ESTATE, NULL, "input '%s' is not given by a function: its breakpoints are the engine's to find "
                    "(set the function first with bg_model_set_input_fn)", u->name);
  for (int k = 0; k < n; k++)
    if (!isfinite(t[k])) return bg_error(m, BG_EVALUE, NULL, "breakpoint %d of input '%s' is not a finite time", k + 1, u->name);
  double *b = n ? bg_malloc((size_t)n * sizeof *b) : NULL;
  if (n && !b) return bg_error(m, BG_ENOMEM, NULL, "out of memory");
  if (n) memcpy(b, t, (size_t)n * sizeof *b);
  input_forget_breaks(u);
  u->breaks = b;
  u->nbreaks = n;
  u->breaks_given = 1;
  return 0;
}
int bg_model_noutputs(const bg_model *m) { return m ? m->noutputs : 0; }
const char *bg_model_output_name(const bg_model *m, int i) { return m && i >= 0 && i < m->noutputs ? m->outputs[i].name : NULL; }
const char *bg_model_output_unit(const bg_model *m, int i) { return m && i >= 0 && i < m->noutputs ? m->outputs[i].unit : NULL; }
int bg_model_output_index(const bg_model *m, const char *name) {
  for (int i = 0; m && name && i < m->noutputs; i++)
    if (strcmp(m->outputs[i].name, name) == 0) return i;
  return -1;
}

/* ---- evaluation ------------------------------------------------------------------------------ */

static int ready(bg_model *m) {
  if (!m) return BG_EARG;
  if (!m->compiled) return bg_error(m, BG_ESTATE, NULL, "the model is not compiled");
  return 0;
}

/* Inputs at time t: a value or function set through the API, else the default expression (from
** the input tape, evaluated again only when it reads t or the parameters changed). */
static void inputs_at(bg_model *m, double t) {
  if (m->ninputs == 0) return;
  if (!m->udef_ok) {
    bg_tape_eval(m->t_in, t, NULL, m->pval, NULL, m->work, m->udef);
    m->udef_ok = !bg_tape_reads_time(m->t_in);
  }
  for (int i = 0; i < m->ninputs; i++) {
    bg_input *u = &m->inputs[i];
    m->uval[i] = u->mode == 1 ? u->value : u->mode == 2 ? u->fn(t, u->fn_ud) : m->udef[i];
  }
}

int bg_model_rhs(bg_model *m, double t, const double *x, double *xdot) {
  int rc = ready(m);
  if (rc) return rc;
  inputs_at(m, t);
  bg_tape_eval(m->t_rhs, t, x, m->pval, m->uval, m->work, xdot);
  return 0;
}

int bg_model_outputs(bg_model *m, double t, const double *x, double *y) {
  int rc = ready(m);
  if (rc) return rc;
  inputs_at(m, t);
  bg_tape_eval(m->t_out, t, x, m->pval, m->uval, m->work, y);
  return 0;
}

int bg_model_energy_weights(bg_model *m, double *w) {
  int rc = ready(m);
  if (rc) return rc;
  if (!m->wcache_ok) {   /* symbolic second derivatives, once per set of parameter values */
    if (!m->wcache && !(m->wcache = bg_malloc(((size_t)m->nx + 1) * sizeof(double))))
      return bg_error(m, BG_ENOMEM, NULL, "out of memory");
    for (int k = 0; k < m->nx; k++) {
      bg_ex d2 = bg_dag_diff(m->dag, bg_dag_diff(m->dag, m->e_stored, BG_OP_STATE, k), BG_OP_STATE, k);
      m->wcache[k] = bg_dag_eval(m->dag, d2, 0, NULL, m->pval, NULL, NULL);
    }
    if (bg_dag_failed(m->dag)) return bg_error(m, BG_ENOMEM, NULL, "out of memory");
    m->wcache_ok = 1;
  }
  memcpy(w, m->wcache, (size_t)m->nx * sizeof(double));
  return 0;
}

int bg_model_initial_state(const bg_model *m, double *x) {
  if (!m || !m->compiled) return BG_ESTATE;
  for (int k = 0; k < m->nx; k++) x[k] = bg_dag_eval(m->dag, m->x0ex[k], 0, NULL, m->pval, NULL, NULL);
  return 0;
}

/* The power tape, built on first use: energy bookkeeping is optional. */
static int power_tape(bg_model *m) {
  if (m->t_pow) return 0;
  bg_ex pw[3] = {m->e_stored, m->p_diss, m->p_src};
  m->t_pow = tape_of(m, pw, 3);
  return m->t_pow ? 0 : bg_error(m, BG_ENOMEM, NULL, "out of memory");
}

int bg_model_energy(bg_model *m, double t, const double *x, double *stored, double *pd, double *ps) {
  int rc = ready(m);
  if (rc) return rc;
  if ((rc = power_tape(m))) return rc;
  double v[3];
  inputs_at(m, t);
  bg_tape_eval(m->t_pow, t, x, m->pval, m->uval, m->work, v);
  if (stored) *stored = m->linear_energy ? v[0] : NAN;
  if (pd) *pd = v[1];
  if (ps) *ps = v[2];
  return 0;
}

/* The non-zero entries of the Jacobian of roots[0..nr) with respect to the leaves (op, 0..nv),
** with their (row, col); the caller frees the three arrays. */
int bg_jac_entries(bg_model *m, const bg_ex *roots, int nr, bg_op op, int nv, bg_ex **pe, int **pi, int **pj, int *pn) {
  int cap = 0, n = 0, capi = 0, capj = 0;
  bg_ex *ent = NULL;
  int *ri = NULL, *rj = NULL;
  for (int j = 0; j < nv; j++) {
    for (int i = 0; i < nr; i++) {
      if (!bg_dag_depends(m->dag, roots[i], op, j)) continue;
      bg_ex dv = bg_dag_diff(m->dag, roots[i], op, j);
      double c;
      if (bg_dag_is_const(m->dag, dv, &c) && c == 0) continue;
      if (bg_grow((void **)&ent, &cap, n + 1, sizeof *ent) || bg_grow((void **)&ri, &capi, n + 1, sizeof *ri) ||
          bg_grow((void **)&rj, &capj, n + 1, sizeof *rj))
        goto oom;
      ent[n] = dv;
      ri[n] = i;
      rj[n] = j;
      n++;
    }
  }
  if (bg_dag_failed(m->dag)) goto oom;
  *pe = ent;
  *pi = ri;
  *pj = rj;
  *pn = n;
  return 0;
oom:
  bg_free(ent);
  bg_free(ri);
  bg_free(rj);
  return bg_error(m, BG_ENOMEM, NULL, "out of memory");
}

/* Sparse symbolic Jacobian as a tape of its non-zero entries. */
static int build_jac(bg_model *m, const bg_ex *roots, int nr, bg_op op, int nv, bg_tape **tp, int **pi, int **pj,
                     int *pn) {
  bg_ex *ent;
  int rc = bg_jac_entries(m, roots, nr, op, nv, &ent, pi, pj, pn);
  if (rc) return rc;
  *tp = tape_of(m, ent, *pn);
  bg_free(ent);
  size_t need = (size_t)*pn + 1;
  if (*tp && (!m->jbuf || need > (size_t)m->njbuf)) {
    double *b = bg_realloc(m->jbuf, need * sizeof(double));
    if (b) {
      m->jbuf = b;
      m->njbuf = (int)need;
    } else {
      bg_tape_free(*tp);
      *tp = NULL;
    }
  }
  if (!*tp) {
    bg_free(*pi);
    bg_free(*pj);
    *pi = *pj = NULL;
    return bg_error(m, BG_ENOMEM, NULL, "out of memory");
  }
  return 0;
}

static int scatter(bg_model *m, bg_tape *t, const int *ri, const int *rj, int n, int rows, int cols, double time,
                   const double *x, double *M) {
  memset(M, 0, (size_t)rows * (size_t)cols * sizeof(double));
  bg_tape_eval(t, time, x, m->pval, m->uval, m->work, m->jbuf);
  for (int k = 0; k < n; k++) M[ri[k] + (size_t)rj[k] * (size_t)rows] = m->jbuf[k];
  return 0;
}

int bg_model_jacobian(bg_model *m, double t, const double *x, double *J) {
  int rc = ready(m);
  if (rc) return rc;
  if (!m->t_jac && (rc = build_jac(m, m->xdot, m->nx, BG_OP_STATE, m->nx, &m->t_jac, &m->jac_i, &m->jac_j, &m->njac)))
    return rc;
  inputs_at(m, t);
  return scatter(m, m->t_jac, m->jac_i, m->jac_j, m->njac, m->nx, m->nx, t, x, J);
}

int bg_model_input_jacobian(bg_model *m, double t, const double *x, double *B) {
  int rc = ready(m);
  if (rc) return rc;
  if (!m->t_bjac && (rc = build_jac(m, m->xdot, m->nx, BG_OP_INPUT, m->ninputs, &m->t_bjac, &m->bjac_i, &m->bjac_j, &m->nbjac)))
    return rc;
  inputs_at(m, t);
  return scatter(m, m->t_bjac, m->bjac_i, m->bjac_j, m->nbjac, m->nx, m->ninputs, t, x, B);
}

int bg_model_output_jacobian(bg_model *m, double t, const double *x, double *C, double *D) {
  int rc = ready(m);
  if (rc) return rc;
  if (!m->t_cjac && (rc = build_jac(m, m->yex, m->noutputs, BG_OP_STATE, m->nx, &m->t_cjac, &m->cjac_i, &m->cjac_j, &m->ncjac)))
    return rc;
  if (!m->t_djac && (rc = build_jac(m, m->yex, m->noutputs, BG_OP_INPUT, m->ninputs, &m->t_djac, &m->djac_i, &m->djac_j, &m->ndjac)))
    return rc;
  inputs_at(m, t);
  if (C) scatter(m, m->t_cjac, m->cjac_i, m->cjac_j, m->ncjac, m->noutputs, m->nx, t, x, C);
  if (D) scatter(m, m->t_djac, m->djac_i, m->djac_j, m->ndjac, m->noutputs, m->ninputs, t, x, D);
  return 0;
}

/* ---- solving ----------------------------------------------------------------------------------- */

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
  inputs_at(m, t);
  bg_tape_eval(m->t_rhs, t, x, m->pval, m->uval, m->work, xdot);
  if (c->energy) {
    double v[3];
    bg_tape_eval(m->t_pow, t, x, m->pval, m->uval, m->work, v);
    xdot[m->nx] = v[2];
    xdot[m->nx + 1] = v[1];
  }
  return 0;   /* the solver checks the values and names a non-finite derivative */
}

static int ode_jac(double t, const double *x, double *J, void *ud) {
  sim_ctx *c = ud;
  bg_model *m = c->m;
  int n = m->nx, N = n + (c->energy ? 2 : 0);
  inputs_at(m, t);
  if (!c->energy) return scatter(m, m->t_jac, m->jac_i, m->jac_j, m->njac, n, n, t, x, J);
  scatter(m, m->t_jac, m->jac_i, m->jac_j, m->njac, n, n, t, x, c->J);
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
    inputs_at(m, t);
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
  int nu = m->ninputs, nr = m->nx + (energy ? 2 : 0), nbr = 0, rc = 0;
  bg_ex *roots = bg_malloc(((size_t)nr + 1) * sizeof *roots), *uex = bg_malloc(((size_t)nu + 1) * sizeof *uex);
  double *uval = bg_malloc(((size_t)nu + 1) * sizeof *uval), *br = NULL, scale = HUGE_VAL, h = HUGE_VAL;
  unsigned char *used = bg_calloc((size_t)nu + 1, 1);
  if (roots && uex && uval && used) {
    memcpy(roots, m->xdot, (size_t)m->nx * sizeof *roots);
    if (energy) {
      roots[m->nx] = m->p_src;
      roots[m->nx + 1] = m->p_diss;
    }
    for (int i = 0; i < nu; i++) {
      uex[i] = m->inputs[i].mode == 0 ? m->uex[i] : BG_EX_NONE;
      uval[i] = m->inputs[i].mode == 1 ? m->inputs[i].value : NAN;
    }
    bg_time_view v = {m->pval, nu, uex, uval, t0, t_end};
    if (bg_dag_time_breaks(m->dag, roots, nr, &v, &br, &nbr, &scale, used)) rc = BG_ENOMEM;
  } else {
    rc = BG_ENOMEM;
  }
  if (scale < HUGE_VAL) h = SCALE_STEP * scale;
  for (int i = 0; i < nu && !rc; i++) {
    bg_input *u = &m->inputs[i];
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
    return bg_error(m, BG_ENOMEM, NULL, "out of memory");
  }
  *pbr = br;
  *pnbr = nbr;
  *ph = h < HUGE_VAL ? h : 0;
  return 0;
}

/* A model with no states: its outputs, functions of the inputs and t, at the output times. */
static int sim_outputs_only(bg_model *m, double t0, double t_end, double dt_out, bg_sim_fn fn, void *ud) {
  if (!fn) return 0;
  double *y = bg_malloc(((size_t)m->noutputs + 1) * sizeof *y), x0 = 0, tol = dt_out > 0 ? 1e-6 * dt_out : 0;
  if (!y) return bg_error(m, BG_ENOMEM, NULL, "out of memory");
  for (long k = 0;; k++) {
    double t = t0;
    int last = t_end == t0;
    if (k > 0) {
      t = dt_out > 0 ? t0 + (double)k * dt_out : t_end;
      last = dt_out <= 0 || t >= t_end - tol;
      if (last) t = t_end;
    }
    inputs_at(m, t);
    bg_tape_eval(m->t_out, t, &x0, m->pval, m->uval, m->work, y);
    if (fn(t, &x0, y, ud) || last) break;
  }
  bg_free(y);
  return 0;
}

int bg_model_simulate(bg_model *m, const bg_sim_opts *opts, double t0, double *x, double t_end, double dt_out,
                      bg_sim_fn fn, void *ud, double energy[3]) {
  int rc = ready(m);
  if (rc) return rc;
  if (!(t_end >= t0) || !isfinite(t0) || !isfinite(t_end))
    return bg_error(m, BG_EARG, NULL, "the end time must not be before the start time, and both must be finite");
  if (m->nx == 0 && !energy) return sim_outputs_only(m, t0, t_end, dt_out, fn, ud);
  if (!m->t_jac && (rc = build_jac(m, m->xdot, m->nx, BG_OP_STATE, m->nx, &m->t_jac, &m->jac_i, &m->jac_j, &m->njac)))
    return rc;
  if (energy && (rc = power_tape(m))) return rc;
  sim_ctx c = {m, energy != NULL, NULL, NULL, fn, ud};
  int N = m->nx + (energy ? 2 : 0);
  double *xx = bg_malloc(((size_t)N + 1) * sizeof(double));
  c.J = bg_malloc(((size_t)m->nx * (size_t)m->nx + (size_t)m->nx + 1) * sizeof(double));
  c.y = bg_malloc(((size_t)m->noutputs + 1) * sizeof(double));
  if (!xx || !c.J || !c.y) {
    bg_free(xx); bg_free(c.J); bg_free(c.y);
    return bg_error(m, BG_ENOMEM, NULL, "out of memory");
  }
  if (m->nx) memcpy(xx, x, (size_t)m->nx * sizeof(double));
  double e0 = 0;
  if (energy) {
    xx[m->nx] = xx[m->nx + 1] = 0;
    bg_model_energy(m, t0, m->nx ? x : xx, &e0, NULL, NULL);
  }
  bg_ode ode = {N, ode_rhs, ode_jac, &c, (const char *const *)m->xname};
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
  }
  char err[600];
  err[0] = 0;
  rc = bg_ode_simulate(&ode, &so, t0, xx, t_end, dt_out, sim_out, &c, NULL, err, sizeof err);
  bg_free(br);
  if (rc == 0) {
    if (m->nx) memcpy(x, xx, (size_t)m->nx * sizeof(double));
    if (energy) {
      double e1 = 0;
      bg_model_energy(m, t_end, m->nx ? x : xx, &e1, NULL, NULL);
      energy[0] = xx[m->nx];
      energy[1] = xx[m->nx + 1];
      energy[2] = e1 - e0 - energy[0] + energy[1];
    }
  } else if (rc > 0) {
    rc = 0;   /* stopped by the callback */
  } else {
    rc = bg_error(m, BG_ESOLVER, NULL, "%s", err[0] ? err : "the integrator failed");
  }
  bg_free(xx);
  bg_free(c.J);
  bg_free(c.y);
  return rc;
}

int bg_model_equilibrium(bg_model *m, double t, double *x) {
  int rc = ready(m);
  if (rc) return rc;
  if (!m->t_jac && (rc = build_jac(m, m->xdot, m->nx, BG_OP_STATE, m->nx, &m->t_jac, &m->jac_i, &m->jac_j, &m->njac)))
    return rc;
  double *w = bg_malloc(((size_t)m->nx + 1) * sizeof(double));
  if (!w) return bg_error(m, BG_ENOMEM, NULL, "out of memory");
  if ((rc = bg_model_energy_weights(m, w))) {
    bg_free(w);
    return rc;
  }
  for (int k = 0; k < m->nx; k++) w[k] = w[k] > 0 && isfinite(w[k]) ? sqrt(w[k]) : 1.0;
  sim_ctx c = {m, 0, NULL, NULL, NULL, NULL};
  bg_ode ode = {m->nx, ode_rhs, ode_jac, &c, (const char *const *)m->xname};
  char err[600];
  err[0] = 0;
  if (!m->eqcache) m->eqcache = bg_eq_cache_new(m->nx);   /* NULL is fine: no caching */
  rc = bg_ode_equilibrium_scaled(&ode, t, x, w, 1e-9, m->eqcache, err, sizeof err);
  bg_free(w);
  if (rc) return bg_error(m, BG_ESOLVER, NULL, "%s", err[0] ? err : "no equilibrium found");
  return 0;
}

int bg_model_modes(bg_model *m, double t, const double *x, double *re, double *im, double *vr) {
  int rc = ready(m);
  if (rc) return rc;
  int n = m->nx;
  double *J = bg_malloc(((size_t)n * (size_t)n + 1) * sizeof(double));
  if (!J) return bg_error(m, BG_ENOMEM, NULL, "out of memory");
  rc = bg_model_jacobian(m, t, x, J);
  if (!rc) {
    char err[300];
    if (bg_eigen(n, J, re, im, vr, err, sizeof err)) rc = bg_error(m, BG_ESOLVER, NULL, "%s", err);
  }
  bg_free(J);
  return rc;
}
