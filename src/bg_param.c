/*
** bg_param.c -- parameters (see bg_param.h): values, checks, derived parameters.
**
** A parameter's value is its expression evaluated as a number in its scope, the parameters it
** names first (state 0 unvisited, 1 in progress: a cycle, 2 done); the operators and functions
** are the DAG's (bg_dag_apply), so a value is the same number a tape would compute.  Derived
** parameters are found by walking each tape's roots once (memoized per node) and indexed by
** node in a bg_map.
*/
#include "bg_param.h"

#include "bg_mem.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

/* ---- values ------------------------------------------------------------------------------ */

static int param_eval(bg_graph *g, int i, bg_err *err);

static int ax_eval_param(bg_graph *g, const bg_ax *a, bg_scope *s, double *v, const char *what, bg_err *err) {
  switch (a->kind) {
    case AX_NUM: *v = a->num; return 0;
    case AX_NAME: {
      bg_sym *y;
      if (bg_graph_lookup(s, a->name, &y, 1) == 0 && y->kind == BG_SYM_PARAM) {
        int rc = param_eval(g, y->index, err);
        if (rc) return rc;
        *v = g->params[y->index].value;
        return 0;
      }
      if (strcmp(a->name, "pi") == 0) {
        *v = 3.14159265358979323846;
        return 0;
      }
      return bg_err_set(err, BG_ENAME, &a->loc, "'%s' is not a parameter: %s may only use numbers and parameters", a->name, what);
    }
    case AX_NEG: {
      int rc = ax_eval_param(g, a->args[0], s, v, what, err);
      *v = -*v;
      return rc;
    }
    default: {   /* operators and functions */
      double x[3] = {0, 0, 0};
      for (int k = 0; k < a->nargs && k < 3; k++) {
        int rc = ax_eval_param(g, a->args[k], s, &x[k], what, err);
        if (rc) return rc;
      }
      bg_op op = a->kind == AX_BIN ? bg_op_binary(a->op) : bg_op_function(a->name);
      if (op == BG_OP__COUNT) return bg_err_set(err, BG_ENAME, &a->loc, "unknown function '%s' in %s", a->name, what);
      int ar = bg_op_arity(op);
      if (a->kind == AX_CALL && ar != a->nargs)
        return bg_err_set(err, BG_ESYNTAX, &a->loc, "function '%s' takes %d argument%s", a->name, ar, ar == 1 ? "" : "s");
      *v = bg_dag_apply(op, x[0], ar > 1 ? x[1] : 0, ar > 2 ? x[2] : 0);
      return 0;
    }
  }
}

static int param_eval(bg_graph *g, int i, bg_err *err) {
  bg_param *p = &g->params[i];
  if (p->state == 2) return 0;
  if (p->overridden) {
    p->state = 2;
    return 0;
  }
  if (p->state == 1) return bg_err_set(err, BG_EMODEL, &p->loc, "parameter '%s' is defined in terms of itself", p->name);
  p->state = 1;
  char what[300];
  snprintf(what, sizeof what, "the value of parameter '%s'", p->name);
  double v;
  int rc = ax_eval_param(g, p->ax, p->scope, &v, what, err);
  if (rc) return rc;
  p->value = v * p->factor + p->offset;
  if (!isfinite(p->value)) return bg_err_set(err, BG_EVALUE, &p->loc, "parameter '%s' is not a finite number", p->name);
  p->state = 2;
  return 0;
}

int bg_param_evaluate(bg_graph *g, bg_err *err) {
  for (int i = 0; i < g->nparams; i++) g->params[i].state = 0;
  for (int i = 0; i < g->nparams; i++) {
    int rc = param_eval(g, i, err);
    if (rc) return rc;
  }
  return 0;
}

/* ---- checks ------------------------------------------------------------------------------
** A C-field stores q^T K q / 2 and an I-field p^T M^-1 p / 2: a matrix that is not symmetric has
** no such energy (and gives a system that gains energy from nowhere), so both are refused unless
** K(i,j) = K(j,i).  Equal expressions are one DAG node (the equation builder refuses different
** expressions of time, inputs or states); entries of parameters alone are compared by value, to
** within FIELD_SYM_TOL times the matrix's largest entry (rounding of entries computed from the
** parameters in different orders is 1e-16 relative; a physical asymmetry is orders of magnitude
** above 1e-9), now and whenever the parameters change.  An R-field may be non-symmetric: its
** antisymmetric part gyrates power between its ports without loss, and the power it
** dissipates, f^T R f, is set by the symmetric part alone. */
#define FIELD_SYM_TOL 1e-9

int bg_param_field_error(const bg_graph *g, int node, int i, int j, const char *why, bg_err *err) {
  const bg_node_t *nd = &g->nodes[node];
  char c = nd->kind == BG_E_CF ? 'K' : 'M';
  return bg_err_set(err, BG_EMODEL, &nd->matrix[j * nd->n + i]->loc,
                    "%s '%s': matrix %c is not symmetric: %s; %s needs %c(i,j) = %c(j,i)", bg_ekind_synopsis(nd->kind),
                    nd->name, c, why, nd->kind == BG_E_CF ? "the stored energy q^T K q / 2" : "the kinetic energy p^T M^-1 p / 2",
                    c, c);
}

/* Entries K[i*n + j] of parameters alone, with parameter values p. */
static int field_values_check(const bg_graph *g, const bg_dag *d, int node, const bg_ex *K, const double *p,
                              bg_err *err) {
  const bg_node_t *nd = &g->nodes[node];
  int n = nd->n;
  double big = 0;
  for (int k = 0; k < n * n; k++) big = fmax(big, fabs(bg_dag_eval(d, K[k], 0, NULL, p, NULL, NULL)));
  for (int i = 0; i < n; i++)
    for (int j = i + 1; j < n; j++) {
      if (K[i * n + j] == K[j * n + i]) continue;
      double a = bg_dag_eval(d, K[i * n + j], 0, NULL, p, NULL, NULL);
      double b = bg_dag_eval(d, K[j * n + i], 0, NULL, p, NULL, NULL);
      if (fabs(a - b) <= FIELD_SYM_TOL * big) continue;
      char why[200];
      char c = nd->kind == BG_E_CF ? 'K' : 'M';
      snprintf(why, sizeof why, "%c(%d,%d) = %.9g but %c(%d,%d) = %.9g (tolerance %g of its largest entry)", c, i + 1,
               j + 1, a, c, j + 1, i + 1, b, FIELD_SYM_TOL);
      return bg_param_field_error(g, node, i, j, why, err);
    }
  return 0;
}

static int keep(bg_param_checks *c, int node, bg_ex *K, bg_ex e, bg_err *err) {
  if (bg_mem_grow((void **)&c->v, &c->cap, c->n + 1, sizeof *c->v)) {
    bg_free(K);
    return bg_err_oom(err);
  }
  c->v[c->n].node = node;
  c->v[c->n].K = K;
  c->v[c->n++].e = e;
  return 0;
}

int bg_param_check_field(bg_param_checks *c, const bg_graph *g, const bg_dag *d, int node, bg_ex *K,
                         const double *p, bg_err *err) {
  int rc = field_values_check(g, d, node, K, p, err);
  if (rc) {
    bg_free(K);
    return rc;
  }
  return keep(c, node, K, BG_EX_NONE, err);
}

/* A linear inertia stores p^2 / (2 m), a compliance k q^2 / 2 = q^2 / (2 c): with a negative
** modulus the energy is negative and the system gains energy from nowhere (a negative mass
** accelerates against its force).  Zero stiffness is a free integrator, and legal. */
static int modulus_value_check(const bg_graph *g, const bg_dag *d, int node, bg_ex e, const double *p, bg_err *err) {
  const bg_node_t *nd = &g->nodes[node];
  double v = bg_dag_eval(d, e, 0, NULL, p, NULL, NULL);
  if (!(v < 0)) return 0;
  const bg_loc *at = &nd->loc;   /* the element, whatever form its law has */
  if (nd->kind == BG_E_I)
    return bg_err_set(err, BG_EVALUE, at, "inertia '%s' has a negative mass m = %.9g: its kinetic energy p^2/(2 m) would "
                      "be negative; a mass is positive", nd->name, v);
  if (nd->law == 'k')
    return bg_err_set(err, BG_EVALUE, at, "compliance '%s' has a negative stiffness k = %.9g: its stored energy k q^2/2 "
                      "would be negative (k = 0, a free integrator, is allowed)", nd->name, v);
  return bg_err_set(err, BG_EVALUE, at, "compliance '%s' has a negative compliance c = %.9g: its stored energy q^2/(2 c) "
                    "would be negative", nd->name, v);
}

int bg_param_check_modulus(bg_param_checks *c, const bg_graph *g, const bg_dag *d, int node, bg_ex e,
                           const double *p, bg_err *err) {
  int rc = modulus_value_check(g, d, node, e, p, err);
  return rc ? rc : keep(c, node, NULL, e, err);
}

int bg_param_check_all(const bg_param_checks *c, const bg_graph *g, const bg_dag *d, const double *p, bg_err *err) {
  for (int k = 0; k < c->n; k++) {
    const bg_param_check *ck = &c->v[k];
    int rc = ck->K ? field_values_check(g, d, ck->node, ck->K, p, err) : modulus_value_check(g, d, ck->node, ck->e, p, err);
    if (rc) return rc;
  }
  return 0;
}

void bg_param_checks_free(bg_param_checks *c) {
  for (int k = 0; k < c->n; k++) bg_free(c->v[k].K);
  bg_free(c->v);
  memset(c, 0, sizeof *c);
}

/* ---- derived parameters ------------------------------------------------------------------ */

static int expr_eq(const void *ctx, int val) {
  const struct { const bg_derived *dv; bg_ex e; } *k = ctx;
  return k->dv->expr[val] == k->e;
}

/* The index of expr[0..n) afresh.  -1 out of memory (the index is then stale). */
static int reindex(bg_derived *dv) {
  bg_map_free(&dv->index);
  dv->stale = 1;
  if (bg_map_reserve(&dv->index, dv->n + 1)) return -1;
  for (int k = 0; k < dv->n; k++)
    if (bg_map_add(&dv->index, bg_hash_int(dv->expr[k]), k)) return -1;
  dv->stale = 0;
  return 0;
}

/* The PARAM leaf that stands for e (parameters alone), made if new. */
static bg_ex derived_leaf(bg_derived *dv, bg_dag *d, int nparams, bg_ex e) {
  if (dv->stale && reindex(dv)) return BG_EX_NONE;
  struct { const bg_derived *dv; bg_ex e; } key = {dv, e};
  int k = bg_map_find(&dv->index, bg_hash_int(e), expr_eq, &key);
  if (k >= 0) return bg_dag_leaf(d, BG_OP_PARAM, nparams + k);
  if (bg_mem_grow((void **)&dv->expr, &dv->cap, dv->n + 1, sizeof *dv->expr) ||
      bg_map_add(&dv->index, bg_hash_int(e), dv->n))
    return BG_EX_NONE;
  dv->expr[dv->n++] = e;
  return bg_dag_leaf(d, BG_OP_PARAM, nparams + dv->n - 1);
}

static bg_ex hoist(bg_derived *dv, bg_dag *d, int np, bg_ex e) {
  if (e == BG_EX_NONE) return e;
  if (e < dv->nmemo && dv->memo[e] != BG_EX_NONE) return dv->memo[e];
  const bg_node *nd = bg_dag_node(d, e);
  bg_op op = nd->op;
  bg_ex a = nd->a, b = nd->b, c = nd->c, r;
  if (bg_op_arity(op) == 0) r = e;
  else if (bg_dag_params_only(d, e)) r = derived_leaf(dv, d, np, e);
  else if (op == BG_OP_DIV && bg_dag_params_only(d, b) && !bg_dag_is_const(d, b, NULL))
    r = bg_dag_mul(d, hoist(dv, d, np, a), derived_leaf(dv, d, np, bg_dag_div(d, bg_dag_const(d, 1), b)));
  else {
    bg_ex ha = hoist(dv, d, np, a), hb = hoist(dv, d, np, b), hc = hoist(dv, d, np, c);
    r = bg_dag_op(d, op, ha, hb, hc);
  }
  if (e < dv->nmemo) dv->memo[e] = r;
  return r;
}

void bg_param_derive(const bg_derived *dv, const bg_dag *d, int nparams, double *pval) {
  for (int k = 0; k < dv->n; k++) pval[nparams + k] = bg_dag_eval(d, dv->expr[k], 0, NULL, pval, NULL, NULL);
}

int bg_param_hoist(bg_derived *dv, bg_dag *d, int nparams, const bg_ex *in, int n, bg_ex *out, double **pval) {
  int size = bg_dag_size(d);
  if (size > dv->nmemo) {
    bg_ex *memo = bg_realloc(dv->memo, ((size_t)size + 1) * sizeof *memo);
    if (!memo) return BG_ENOMEM;
    for (int i = dv->nmemo; i < size; i++) memo[i] = BG_EX_NONE;
    dv->memo = memo;
    dv->nmemo = size;
  }
  int n0 = dv->n;
  for (int i = 0; i < n; i++) out[i] = hoist(dv, d, nparams, in[i]);
  double *pv = bg_dag_failed(d) ? NULL : bg_realloc(*pval, ((size_t)nparams + (size_t)dv->n + 1) * sizeof *pv);
  if (!pv) {   /* pval keeps its size: forget the derived parameters it has no room for */
    dv->n = n0;
    for (int i = 0; i < dv->nmemo; i++) dv->memo[i] = BG_EX_NONE;
    reindex(dv);   /* no room for the index: the next derived parameter rebuilds it */
    return BG_ENOMEM;
  }
  *pval = pv;
  bg_param_derive(dv, d, nparams, pv);
  return 0;
}

void bg_param_derived_free(bg_derived *dv) {
  bg_free(dv->expr);
  bg_map_free(&dv->index);
  bg_free(dv->memo);
  memset(dv, 0, sizeof *dv);
}
