/*
** bg_eqn.c -- equations: the causal graph -> expressions in the DAG.
**
** Every bond's effort and flow is built on demand by asking the node that sets it (eff/flw,
** memoized per bond), following the causal strokes back to sources and states.  Element laws,
** moduli and outputs are expression trees resolved here in their scope, so a modulus may sense
** any signal of the graph (a 1-junction's flow, a 0-junction's effort, a state).  A bond chosen
** arbitrarily by the causality stage carries an algebraic unknown z_k on its flow; its residual
** z_k - (flow computed through the loop) is affine in z for linear loops, and the unknowns are
** eliminated symbolically (Gaussian elimination on DAG expressions) before anything is taped.
** A linear storage element in derivative causality has no state: an unknown z_k carries the
** effort it sets (inertia) or its flow (compliance), with the residual z_k - d/dt(m f) or
** z_k - d/dt(c e), the time derivative taken along the state derivatives (which hold the
** unknowns), so it joins the same affine system.
** Sign conventions: on every bond power is positive along its arrow; an element's own variables
** are e_el = e, f_el = sigma f, with sigma = +1 when the bond has the element's standard
** orientation (into I, C, R, fields, TF/GY port 1; out of sources, TF/GY port 2).
*/
#include "bg_int.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

typedef struct {
  bg_model *m;
  bg_dag *d;
  bg_ex *e_memo, *f_memo;
  char *e_busy, *f_busy;
  bg_ex *modulus;          /* per node: TF/GY modulus, linear law parameter */
  int depth;               /* recursion depth of eff/flw along a causal path */
  int nz;
  int *zbond;              /* bond of unknown k */
  int *znode;              /* element of unknown k in derivative causality, -1 for a loop */
  int status;
} eqb;

static int fail(eqb *E, int status, const bg_loc *loc, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 4, 5)))
#endif
    ;

/* The first error of the build is kept (later ones are consequences). */
static int fail(eqb *E, int status, const bg_loc *loc, const char *fmt, ...) {
  if (E->status == 0) {
    char msg[900];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    E->status = bg_error(E->m, status, loc, "%s", msg);
  }
  return E->status;
}

/* ---- names in expressions -------------------------------------------------------------------- */

static const struct { const char *name; bg_op op; int arity; } funcs[] = {
    {"sin", BG_OP_SIN, 1},   {"cos", BG_OP_COS, 1},   {"tan", BG_OP_TAN, 1},     {"asin", BG_OP_ASIN, 1},
    {"acos", BG_OP_ACOS, 1}, {"atan", BG_OP_ATAN, 1}, {"atan2", BG_OP_ATAN2, 2}, {"sinh", BG_OP_SINH, 1},
    {"cosh", BG_OP_COSH, 1}, {"tanh", BG_OP_TANH, 1}, {"exp", BG_OP_EXP, 1},     {"log", BG_OP_LOG, 1},
    {"sqrt", BG_OP_SQRT, 1}, {"abs", BG_OP_ABS, 1},   {"sign", BG_OP_SIGN, 1},   {"step", BG_OP_STEP, 1},
    {"min", BG_OP_MIN, 2},   {"max", BG_OP_MAX, 2},   {"if", BG_OP_IF, 3},
};

typedef enum { MODE_PARAM, MODE_TIME, MODE_SIGNAL } conv_mode;

typedef struct {
  char var;          /* local variable name, 0 none */
  bg_ex var_ex;
  conv_mode mode;
  const char *what;  /* "output 'y'" for messages, or NULL: then the law of node 'node' */
  int node;
  const char *part;  /* "law" or "matrix" when what is NULL */
} conv_ctx;

/* The description of what is being converted, formatted only when a message needs it. */
static const char *what_of(eqb *E, const conv_ctx *cx) {
  static char buf[400];
  if (cx->what) return cx->what;
  bg_node_t *nd = &E->m->nodes[cx->node];
  snprintf(buf, sizeof buf, "the %s of %s '%s'", cx->part, bg_ekind_synopsis(nd->kind), nd->name);
  return buf;
}

static bg_ex eff(eqb *E, int b);
static bg_ex flw(eqb *E, int b);

static bg_ex node_signal(eqb *E, int n, int want_flow, const bg_loc *loc, const char *name) {
  bg_model *m = E->m;
  bg_node_t *nd = &m->nodes[n];
  if (nd->kind == BG_E_J1 || nd->kind == BG_E_J0) {
    /* the bond that brings the common variable in */
    for (int k = 0; k < nd->njb; k++) {
      bg_bond *bd = &m->bonds[bg_jbonds(nd)[k]];
      int sets = (bd->eside == BG_CAUSE_TAIL && bd->tail == n) || (bd->eside == BG_CAUSE_HEAD && bd->head == n);
      if (nd->kind == BG_E_J1 && sets) {
        if (!want_flow) break;
        return flw(E, bg_jbonds(nd)[k]);
      }
      if (nd->kind == BG_E_J0 && !sets) {
        if (want_flow) break;
        return eff(E, bg_jbonds(nd)[k]);
      }
    }
    fail(E, BG_EMODEL, loc, "cannot sense the %s of %s: a 1-junction has a common flow, a 0-junction a common effort",
         want_flow ? "flow" : "effort", name);
    return BG_EX_NONE;
  }
  if (nd->n < 1) {
    fail(E, BG_EMODEL, loc, "cannot sense '%s'%s", name, "");
    return BG_EX_NONE;
  }
  int b = bg_ports(nd)[0];
  return want_flow ? flw(E, b) : eff(E, b);
}

static bg_ex conv(eqb *E, const bg_ax *a, bg_scope *s, const conv_ctx *cx);

static bg_ex conv_name(eqb *E, const bg_ax *a, bg_scope *s, const conv_ctx *cx) {
  bg_dag *d = E->d;
  bg_model *m = E->m;
  if (cx->var && a->name[0] == cx->var && a->name[1] == 0) return cx->var_ex;
  bg_sym *y;
  if (bg_scope_lookup(s, a->name, &y, 1) == 0) {
    switch (y->kind) {
      case BG_SYM_PARAM: return bg_dag_leaf(d, BG_OP_PARAM, y->index);
      case BG_SYM_INPUT:
        if (cx->mode != MODE_SIGNAL) break;   /* an input's default may use only t and parameters */
        return bg_dag_leaf(d, BG_OP_INPUT, y->index);
      case BG_SYM_NODE: {
        if (cx->mode != MODE_SIGNAL) break;
        bg_node_t *nd = &m->nodes[y->index];
        if (nd->kind == BG_E_J1) return node_signal(E, y->index, 1, &a->loc, a->name);
        if (nd->kind == BG_E_J0) return node_signal(E, y->index, 0, &a->loc, a->name);
        if ((nd->kind == BG_E_I || nd->kind == BG_E_C) && nd->state0 >= 0) return bg_dag_leaf(d, BG_OP_STATE, nd->state0);
        fail(E, BG_ENAME, &a->loc, "'%s' is a %s: write flow(%s) or effort(%s)", a->name, bg_ekind_synopsis(nd->kind),
             a->name, a->name);
        return BG_EX_NONE;
      }
      default: break;
    }
    if (cx->mode == MODE_PARAM) fail(E, BG_ENAME, &a->loc, "'%s' cannot be used in %s: only numbers and parameters", a->name, what_of(E, cx));
    else if (cx->mode == MODE_TIME) fail(E, BG_ENAME, &a->loc, "'%s' cannot be used in %s: only t, numbers and parameters", a->name, what_of(E, cx));
    else fail(E, BG_ENAME, &a->loc, "'%s' cannot be used as a value in %s", a->name, what_of(E, cx));
    return BG_EX_NONE;
  }
  if (strcmp(a->name, "t") == 0 && cx->mode != MODE_PARAM) return bg_dag_leaf(d, BG_OP_TIME, 0);
  if (strcmp(a->name, "pi") == 0) return bg_dag_const(d, 3.14159265358979323846);
  fail(E, BG_ENAME, &a->loc, "unknown name '%s' in %s", a->name, what_of(E, cx));
  return BG_EX_NONE;
}

static bg_ex conv_sense(eqb *E, const bg_ax *a, bg_scope *s, const conv_ctx *cx) {
  const char *fn = a->name;
  if (cx->mode != MODE_SIGNAL) {
    fail(E, BG_ENAME, &a->loc, "%s() cannot be used in %s: it senses the bond graph", fn, what_of(E, cx));
    return BG_EX_NONE;
  }
  if (a->nargs != 1 || a->args[0]->kind != AX_NAME) {
    fail(E, BG_ESYNTAX, &a->loc, "%s() takes one name: a junction, an element or a bond label%s", fn, "");
    return BG_EX_NONE;
  }
  const char *name = a->args[0]->name;
  int want_flow = fn[0] == 'f';
  bg_sym *y;
  if (bg_scope_lookup(s, name, &y, 0)) {
    /* NODE.k: port k of a two-port or field */
    const char *dot = strrchr(name, '.');
    int port = 0;
    if (dot && dot[1]) {
      port = 0;
      for (const char *c = dot + 1; *c; c++) port = (*c >= '0' && *c <= '9' && port < 100000) ? port * 10 + (*c - '0') : -1;
    }
    char base[512];
    snprintf(base, sizeof base, "%.*s", dot ? (int)(dot - name) : 0, name);
    if (port > 0 && bg_scope_lookup(s, base, &y, 0) == 0 && y->kind == BG_SYM_NODE) {
      bg_node_t *nd = &E->m->nodes[y->index];
      if (port > nd->n) {
        fail(E, BG_ENAME, &a->args[0]->loc, "'%s' has no port %s", base, dot + 1);
        return BG_EX_NONE;
      }
      if (strcmp(fn, "state") == 0) {
        if ((nd->kind != BG_E_CF && nd->kind != BG_E_IF) || nd->state0 < 0) {
          fail(E, BG_ENAME, &a->args[0]->loc, "state() of a port needs a C- or I-field; '%s' is a %s", base,
               bg_ekind_synopsis(nd->kind));
          return BG_EX_NONE;
        }
        return bg_dag_leaf(E->d, BG_OP_STATE, nd->state0 + port - 1);
      }
      int b = bg_ports(nd)[port - 1];
      return want_flow ? flw(E, b) : eff(E, b);
    }
    fail(E, BG_ENAME, &a->args[0]->loc, "%s() of unknown node or bond '%s'", fn, name);
    return BG_EX_NONE;
  }
  if (strcmp(fn, "state") == 0) {
    bg_node_t *nd = y->kind == BG_SYM_NODE ? &E->m->nodes[y->index] : NULL;
    if (!nd || nd->state0 < 0 || (nd->kind != BG_E_I && nd->kind != BG_E_C)) {
      fail(E, BG_ENAME, &a->args[0]->loc, "state() needs an I or C element with a state; '%s' is not one%s", name, "");
      return BG_EX_NONE;
    }
    return bg_dag_leaf(E->d, BG_OP_STATE, nd->state0);
  }
  if (y->kind == BG_SYM_BOND) return want_flow ? flw(E, y->index) : eff(E, y->index);
  if (y->kind == BG_SYM_NODE) return node_signal(E, y->index, want_flow, &a->args[0]->loc, name);
  fail(E, BG_ENAME, &a->args[0]->loc, "%s() needs a junction, an element or a bond label; '%s' is not one", fn, name);
  return BG_EX_NONE;
}

static bg_ex conv(eqb *E, const bg_ax *a, bg_scope *s, const conv_ctx *cx) {
  bg_dag *d = E->d;
  if (E->status) return BG_EX_NONE;
  switch (a->kind) {
    case AX_NUM: return bg_dag_const(d, a->num);
    case AX_NAME: return conv_name(E, a, s, cx);
    case AX_NEG: return bg_dag_neg(d, conv(E, a->args[0], s, cx));
    case AX_BIN: {
      bg_ex x = conv(E, a->args[0], s, cx), y = conv(E, a->args[1], s, cx);
      bg_op op;
      switch (a->op) {
        case '+': op = BG_OP_ADD; break;
        case '-': op = BG_OP_SUB; break;
        case '*': op = BG_OP_MUL; break;
        case '/': op = BG_OP_DIV; break;
        case '^': op = BG_OP_POW; break;
        case '<': op = BG_OP_LT; break;
        case 'l': op = BG_OP_LE; break;
        case '>': op = BG_OP_GT; break;
        default: op = BG_OP_GE; break;
      }
      return bg_dag_op(d, op, x, y, BG_EX_NONE);
    }
    case AX_CALL: {
      if (!strcmp(a->name, "flow") || !strcmp(a->name, "effort") || !strcmp(a->name, "state")) return conv_sense(E, a, s, cx);
      for (size_t i = 0; i < sizeof funcs / sizeof funcs[0]; i++) {
        if (strcmp(funcs[i].name, a->name)) continue;
        if (a->nargs != funcs[i].arity) {
          char msg[160];
          snprintf(msg, sizeof msg, "%d argument%s", funcs[i].arity, funcs[i].arity == 1 ? "" : "s");
          fail(E, BG_ESYNTAX, &a->loc, "function '%s' takes %s", a->name, msg);
          return BG_EX_NONE;
        }
        bg_ex v[3] = {BG_EX_NONE, BG_EX_NONE, BG_EX_NONE};
        for (int k = 0; k < a->nargs; k++) v[k] = conv(E, a->args[k], s, cx);
        return bg_dag_op(d, funcs[i].op, v[0], v[1], v[2]);
      }
      fail(E, BG_ENAME, &a->loc, "unknown function '%s' in %s", a->name, what_of(E, cx));
      return BG_EX_NONE;
    }
  }
  return BG_EX_NONE;
}

/* ---- parameters --------------------------------------------------------------------------- */

static int param_eval(bg_model *m, int i);

static int ax_eval_param(bg_model *m, const bg_ax *a, bg_scope *s, double *v, const char *what) {
  switch (a->kind) {
    case AX_NUM: *v = a->num; return 0;
    case AX_NAME: {
      bg_sym *y;
      if (bg_scope_lookup(s, a->name, &y, 1) == 0 && y->kind == BG_SYM_PARAM) {
        int rc = param_eval(m, y->index);
        if (rc) return rc;
        *v = m->params[y->index].value;
        return 0;
      }
      if (strcmp(a->name, "pi") == 0) {
        *v = 3.14159265358979323846;
        return 0;
      }
      return bg_error(m, BG_ENAME, &a->loc, "'%s' is not a parameter: %s may only use numbers and parameters", a->name, what);
    }
    case AX_NEG: {
      int rc = ax_eval_param(m, a->args[0], s, v, what);
      *v = -*v;
      return rc;
    }
    default: {
      /* build a tiny DAG for the rest: functions and operators */
      double x[3] = {0, 0, 0};
      for (int k = 0; k < a->nargs && k < 3; k++) {
        int rc = ax_eval_param(m, a->args[k], s, &x[k], what);
        if (rc) return rc;
      }
      bg_dag *d = bg_dag_new();
      if (!d) return bg_error(m, BG_ENOMEM, NULL, "out of memory");
      bg_ex c[3];
      for (int k = 0; k < 3; k++) c[k] = bg_dag_const(d, x[k]);
      bg_ex r = BG_EX_NONE;
      if (a->kind == AX_BIN) {
        bg_op op = a->op == '+' ? BG_OP_ADD : a->op == '-' ? BG_OP_SUB : a->op == '*' ? BG_OP_MUL : a->op == '/' ? BG_OP_DIV
                 : a->op == '^' ? BG_OP_POW : a->op == '<' ? BG_OP_LT : a->op == 'l' ? BG_OP_LE : a->op == '>' ? BG_OP_GT : BG_OP_GE;
        r = bg_dag_op(d, op, c[0], c[1], BG_EX_NONE);
      } else {
        size_t i;
        for (i = 0; i < sizeof funcs / sizeof funcs[0]; i++)
          if (strcmp(funcs[i].name, a->name) == 0) break;
        if (i == sizeof funcs / sizeof funcs[0]) {
          bg_dag_free(d);
          return bg_error(m, BG_ENAME, &a->loc, "unknown function '%s' in %s", a->name, what);
        }
        if (funcs[i].arity != a->nargs) {
          bg_dag_free(d);
          return bg_error(m, BG_ESYNTAX, &a->loc, "function '%s' takes %d argument%s", a->name, funcs[i].arity,
                          funcs[i].arity == 1 ? "" : "s");
        }
        r = bg_dag_op(d, funcs[i].op, c[0], funcs[i].arity > 1 ? c[1] : BG_EX_NONE, funcs[i].arity > 2 ? c[2] : BG_EX_NONE);
      }
      *v = r == BG_EX_NONE ? NAN : bg_dag_eval(d, r, 0, NULL, NULL, NULL, NULL);
      int failed = bg_dag_failed(d);
      bg_dag_free(d);
      if (failed) return bg_error(m, BG_ENOMEM, NULL, "out of memory");
      return 0;
    }
  }
}

static int param_eval(bg_model *m, int i) {
  bg_param *p = &m->params[i];
  if (p->state == 2) return 0;
  if (p->overridden) {
    p->state = 2;
    return 0;
  }
  if (p->state == 1) return bg_error(m, BG_EMODEL, &p->loc, "parameter '%s' is defined in terms of itself", p->name);
  p->state = 1;
  char what[300];
  snprintf(what, sizeof what, "the value of parameter '%s'", p->name);
  double v;
  int rc = ax_eval_param(m, p->ax, p->scope, &v, what);
  if (rc) return rc;
  p->value = v * p->factor + p->offset;
  if (!isfinite(p->value)) return bg_error(m, BG_EVALUE, &p->loc, "parameter '%s' is not a finite number", p->name);
  p->state = 2;
  return 0;
}

int bg_params_evaluate(bg_model *m) {
  for (int i = 0; i < m->nparams; i++) m->params[i].state = 0;
  for (int i = 0; i < m->nparams; i++) {
    int rc = param_eval(m, i);
    if (rc) return rc;
  }
  if (m->pval) {
    for (int i = 0; i < m->nparams; i++) m->pval[i] = m->params[i].value;
    if (m->nfieldck) return bg_fields_check(m, m->pval);
  }
  return 0;
}

/* ---- efforts and flows ------------------------------------------------------------------------ */

static int std_in(const bg_node_t *nd, int port) {
  switch (nd->kind) {
    case BG_E_SE: case BG_E_SF: case BG_E_MSE: case BG_E_MSF: return 0;
    case BG_E_TF: case BG_E_MTF: case BG_E_GY: case BG_E_MGY: return port == 1;
    default: return 1;
  }
}

/* sigma of bond b seen from node n at port */
static double sigma(const bg_model *m, int b, int n, int port) {
  const bg_bond *bd = &m->bonds[b];
  int into = bd->head == n;
  return into == std_in(&m->nodes[n], port) ? 1.0 : -1.0;
}

static int port_of(const bg_bond *bd, int n) { return bd->tail == n ? bd->tail_port : bd->head_port; }

static bg_ex sgn(eqb *E, double s, bg_ex e) { return s > 0 ? e : bg_dag_neg(E->d, e); }

/* A law or matrix entry that folds to an infinite or NaN constant (m = 1/0) is refused. */
static bg_ex finite_or_fail(eqb *E, bg_ex e, const conv_ctx *cx, const bg_loc *loc) {
  double v;
  if (e != BG_EX_NONE && bg_dag_is_const(E->d, e, &v) && !isfinite(v)) {
    fail(E, BG_EVALUE, loc, "%s is not a finite number%s", what_of(E, cx), "");
    return BG_EX_NONE;
  }
  return e;
}

static bg_ex law_ex(eqb *E, int n, char var, bg_ex var_ex) {
  bg_node_t *nd = &E->m->nodes[n];
  conv_ctx cx = {var, var_ex, MODE_SIGNAL, NULL, n, "law"};
  if (var) return conv(E, nd->law_ax, nd->scope, &cx);
  if (E->modulus[n] == BG_EX_NONE)
    E->modulus[n] = finite_or_fail(E, conv(E, nd->law_ax, nd->scope, &cx), &cx, &nd->law_ax->loc);
  return E->modulus[n];
}

static bg_ex matrix_entry(eqb *E, int n, int i, int j) {
  bg_node_t *nd = &E->m->nodes[n];
  conv_ctx cx = {0, BG_EX_NONE, MODE_SIGNAL, NULL, n, "matrix"};
  return finite_or_fail(E, conv(E, nd->matrix[i * nd->n + j], nd->scope, &cx), &cx, &nd->matrix[i * nd->n + j]->loc);
}

/* ---- field matrices --------------------------------------------------------------------------
** A C-field stores q^T K q / 2 and an I-field p^T M^-1 p / 2: a matrix that is not symmetric has
** no such energy (and gives a system that gains energy from nowhere), so both are refused unless
** K(i,j) = K(j,i).  Equal expressions are one DAG node; entries of parameters alone are compared
** by value, to within FIELD_SYM_TOL times the matrix's largest entry (rounding of entries
** computed from the parameters in different orders is 1e-16 relative; a physical asymmetry is
** orders of magnitude above 1e-9), now and whenever the parameters change.  An R-field may be
** non-symmetric: its antisymmetric part gyrates power between its ports without loss, and the
** power it dissipates, f^T R f, is set by the symmetric part alone. */
#define FIELD_SYM_TOL 1e-9

static int field_param_only(const bg_dag *d, bg_ex e) {
  return !bg_dag_depends(d, e, BG_OP_STATE, -1) && !bg_dag_depends(d, e, BG_OP_INPUT, -1) &&
         !bg_dag_depends(d, e, BG_OP_TIME, -1) && !bg_dag_depends(d, e, BG_OP_UNKNOWN, -1);
}

static int field_asymmetric(bg_model *m, const bg_node_t *nd, int i, int j, const char *why) {
  char c = nd->kind == BG_E_CF ? 'K' : 'M';
  return bg_error(m, BG_EMODEL, &nd->matrix[j * nd->n + i]->loc,
                  "%s '%s': matrix %c is not symmetric: %s; %s needs %c(i,j) = %c(j,i)", bg_ekind_synopsis(nd->kind),
                  nd->name, c, why, nd->kind == BG_E_CF ? "the stored energy q^T K q / 2" : "the kinetic energy p^T M^-1 p / 2",
                  c, c);
}

/* Entries K[i*n + j] of parameters alone, with parameter values p. */
static int field_values_check(bg_model *m, int node, const bg_ex *K, const double *p) {
  const bg_node_t *nd = &m->nodes[node];
  int n = nd->n;
  double big = 0;
  for (int k = 0; k < n * n; k++) big = fmax(big, fabs(bg_dag_eval(m->dag, K[k], 0, NULL, p, NULL, NULL)));
  for (int i = 0; i < n; i++)
    for (int j = i + 1; j < n; j++) {
      if (K[i * n + j] == K[j * n + i]) continue;
      double a = bg_dag_eval(m->dag, K[i * n + j], 0, NULL, p, NULL, NULL);
      double b = bg_dag_eval(m->dag, K[j * n + i], 0, NULL, p, NULL, NULL);
      if (fabs(a - b) <= FIELD_SYM_TOL * big) continue;
      char why[200];
      char c = nd->kind == BG_E_CF ? 'K' : 'M';
      snprintf(why, sizeof why, "%c(%d,%d) = %.9g but %c(%d,%d) = %.9g (tolerance %g of its largest entry)", c, i + 1,
               j + 1, a, c, j + 1, i + 1, b, FIELD_SYM_TOL);
      return field_asymmetric(m, nd, i, j, why);
    }
  return 0;
}

int bg_fields_check(bg_model *m, const double *p) {
  for (int k = 0; k < m->nfieldck; k++) {
    int rc = field_values_check(m, m->fieldck[k].node, m->fieldck[k].K, p);
    if (rc) return rc;
  }
  return 0;
}

/* Every C- and I-field's matrix is symmetric: as expressions, or by value (kept in m->fieldck). */
static int fields_symmetric(eqb *E) {
  bg_model *m = E->m;
  for (int n = 0; n < m->nnodes && !E->status; n++) {
    bg_node_t *nd = &m->nodes[n];
    if (nd->kind != BG_E_CF && nd->kind != BG_E_IF) continue;
    int k = nd->n, by_value = 0;
    bg_ex *K = bg_malloc(((size_t)k * (size_t)k + 1) * sizeof *K);
    if (!K) return fail(E, BG_ENOMEM, NULL, "out of memory%s%s", "", "");
    for (int i = 0; i < k * k && !E->status; i++) K[i] = matrix_entry(E, n, i / k, i % k);
    for (int i = 0; i < k && !E->status; i++)
      for (int j = i + 1; j < k && !E->status; j++) {
        if (K[i * k + j] == K[j * k + i]) continue;
        if (field_param_only(E->d, K[i * k + j]) && field_param_only(E->d, K[j * k + i])) {
          by_value = 1;
          continue;
        }
        char why[160];
        char c = nd->kind == BG_E_CF ? 'K' : 'M';
        snprintf(why, sizeof why, "%c(%d,%d) and %c(%d,%d) are different expressions of time, inputs or states", c,
                 i + 1, j + 1, c, j + 1, i + 1);
        E->status = field_asymmetric(m, nd, i, j, why);
      }
    if (!E->status && by_value) {
      double *p = bg_malloc(((size_t)m->nparams + 1) * sizeof *p);
      if (!p || bg_grow((void **)&m->fieldck, &m->nfieldck_cap, m->nfieldck + 1, sizeof *m->fieldck)) {
        bg_free(p);
        bg_free(K);
        return fail(E, BG_ENOMEM, NULL, "out of memory%s%s", "", "");
      }
      for (int i = 0; i < m->nparams; i++) p[i] = m->params[i].value;
      E->status = field_values_check(m, n, K, p);
      bg_free(p);
      if (!E->status) {
        m->fieldck[m->nfieldck].node = n;
        m->fieldck[m->nfieldck++].K = K;
        continue;
      }
    }
    bg_free(K);
  }
  return E->status;
}

/* Symbolic solve of A x = b (n x n, row-major DAG entries) by Gaussian elimination; x into b. */
static int dag_solve(eqb *E, bg_ex *A, bg_ex *b, int n, const bg_loc *loc, const char *what) {
  bg_dag *d = E->d;
  for (int k = 0; k < n; k++) {
    int piv = -1;
    double v;
    for (int r = k; r < n && piv < 0; r++)
      if (!(bg_dag_is_const(d, A[r * n + k], &v) && v == 0)) piv = r;
    if (piv < 0) return fail(E, BG_ELOOP, loc, "%s is singular: %s", what, "the algebraic equations have no unique solution");
    if (piv != k) {
      for (int c = 0; c < n; c++) {
        bg_ex t = A[k * n + c];
        A[k * n + c] = A[piv * n + c];
        A[piv * n + c] = t;
      }
      bg_ex t = b[k];
      b[k] = b[piv];
      b[piv] = t;
    }
    for (int r = k + 1; r < n; r++) {
      if (bg_dag_is_const(d, A[r * n + k], &v) && v == 0) continue;
      bg_ex f = bg_dag_div(d, A[r * n + k], A[k * n + k]);
      for (int c = k; c < n; c++) A[r * n + c] = bg_dag_sub(d, A[r * n + c], bg_dag_mul(d, f, A[k * n + c]));
      b[r] = bg_dag_sub(d, b[r], bg_dag_mul(d, f, b[k]));
    }
  }
  for (int k = n - 1; k >= 0; k--) {
    bg_ex s = b[k];
    for (int c = k + 1; c < n; c++) s = bg_dag_sub(d, s, bg_dag_mul(d, A[k * n + c], b[c]));
    b[k] = bg_dag_div(d, s, A[k * n + k]);
  }
  return bg_dag_failed(d) ? fail(E, BG_ENOMEM, NULL, "out of memory%s%s", "", "") : 0;
}

/* I-field: f = M^-1 p, by solving M f = p symbolically (cached per field as f_k). */
static bg_ex ifield_flow(eqb *E, int n, int port) {
  bg_node_t *nd = &E->m->nodes[n];
  int k = nd->n;
  bg_ex A[64], b[8];
  if (k > 8) {
    fail(E, BG_EMODEL, &nd->loc, "I-field '%s' has more than 8 ports%s", nd->name, "");
    return BG_EX_NONE;
  }
  for (int i = 0; i < k; i++) {
    for (int j = 0; j < k; j++) A[i * k + j] = matrix_entry(E, n, i, j);
    b[i] = bg_dag_leaf(E->d, BG_OP_STATE, nd->state0 + i);
  }
  if (dag_solve(E, A, b, k, &nd->loc, "the mass matrix")) return BG_EX_NONE;
  return b[port - 1];
}

/* ---- derivative causality ------------------------------------------------------------------ */

static bg_ex deriv_refused(eqb *E, int n) {
  bg_node_t *nd = &E->m->nodes[n];
  fail(E, BG_EDERIV, &nd->loc,
       "%s '%s' is in derivative causality and the engine reduces only an inertia or compliance with a linear "
       "law (m = ..., k = ... or c = ...): merge it with the storage it is rigidly tied to, or add a compliance/inertia between them",
       bg_ekind_synopsis(nd->kind), nd->name);
  return BG_EX_NONE;
}

/* d/dt of g(x, u, t) along the motion: sum_j dg/dx_j xdot_j + sum_i dg/du_i du_i/dt + dg/dt, with
** du_i/dt the time derivative of input i's own expression.  xdot and uex must be built. */
static bg_ex time_derivative(eqb *E, bg_ex g) {
  bg_model *m = E->m;
  bg_dag *d = E->d;
  bg_ex r = bg_dag_diff(d, g, BG_OP_TIME, 0);
  for (int j = 0; j < m->nx; j++)
    if (bg_dag_depends(d, g, BG_OP_STATE, j)) r = bg_dag_add(d, r, bg_dag_mul(d, bg_dag_diff(d, g, BG_OP_STATE, j), m->xdot[j]));
  for (int i = 0; i < m->ninputs; i++)
    if (bg_dag_depends(d, g, BG_OP_INPUT, i)) {
      /* the rate of the input's own expression: the input can no longer be replaced at run time */
      m->inputs[i].rate_used = 1;
      r = bg_dag_add(d, r, bg_dag_mul(d, bg_dag_diff(d, g, BG_OP_INPUT, i), bg_dag_diff(d, m->uex[i], BG_OP_TIME, 0)));
    }
  return r;
}

/* The residual of the unknown of element n in derivative causality (bond b):
**   inertia:    z = e_el = d/dt (m f_el),             f_el = sigma f set by the graph;
**   compliance: z = f = sigma f_el = sigma d/dt q,    q = c e or e / k, e set by the graph. */
static bg_ex deriv_residual(eqb *E, int k, int n, int b) {
  bg_model *m = E->m;
  bg_dag *d = E->d;
  bg_node_t *nd = &m->nodes[n];
  double s = sigma(m, b, n, 1);
  bg_ex g, par = law_ex(E, n, 0, BG_EX_NONE);
  if (nd->kind == BG_E_I) g = bg_dag_mul(d, par, sgn(E, s, flw(E, b)));
  else if (nd->law == 'c') g = bg_dag_mul(d, par, eff(E, b));
  else g = bg_dag_div(d, eff(E, b), par);
  if (E->status) return BG_EX_NONE;
  if (bg_dag_depends(d, g, BG_OP_UNKNOWN, -1)) {
    char who[400];
    snprintf(who, sizeof who, "%s '%s'", bg_ekind_synopsis(nd->kind), nd->name);
    fail(E, BG_EDERIV, &nd->loc,
         "%s is in derivative causality and its %s depends on an algebraic unknown (an algebraic loop or another "
         "element in derivative causality): the engine cannot reduce it; merge it with the storage it is rigidly tied "
         "to, or add a compliance/inertia between them",
         who, nd->kind == BG_E_I ? "momentum" : "displacement");
    return BG_EX_NONE;
  }
  bg_ex rate = time_derivative(E, g);
  return bg_dag_sub(d, bg_dag_leaf(d, BG_OP_UNKNOWN, k), nd->kind == BG_E_I ? rate : sgn(E, s, rate));
}

static bg_ex effort_by(eqb *E, int n, int b) {
  bg_model *m = E->m;
  bg_dag *d = E->d;
  bg_node_t *nd = &m->nodes[n];
  int port = port_of(&m->bonds[b], n);
  switch (nd->kind) {
    case BG_E_SE: case BG_E_MSE: return law_ex(E, n, 0, BG_EX_NONE);
    case BG_E_C: {
      if (nd->derivative) break;
      bg_ex q = bg_dag_leaf(d, BG_OP_STATE, nd->state0);
      if (nd->law == 'k') return bg_dag_mul(d, law_ex(E, n, 0, BG_EX_NONE), q);
      if (nd->law == 'c') return bg_dag_div(d, q, law_ex(E, n, 0, BG_EX_NONE));
      return law_ex(E, n, 'q', q);
    }
    case BG_E_CF: {
      bg_ex s = bg_dag_const(d, 0);
      for (int j = 0; j < nd->n; j++)
        s = bg_dag_add(d, s, bg_dag_mul(d, matrix_entry(E, n, port - 1, j), bg_dag_leaf(d, BG_OP_STATE, nd->state0 + j)));
      return s;
    }
    case BG_E_R: {
      bg_ex f = sgn(E, sigma(m, b, n, 1), flw(E, b));
      if (nd->law == 'r') return bg_dag_mul(d, law_ex(E, n, 0, BG_EX_NONE), f);
      return law_ex(E, n, 'f', f);
    }
    case BG_E_RF: {
      bg_ex s = bg_dag_const(d, 0);
      for (int j = 0; j < nd->n; j++) {
        int bj = bg_ports(nd)[j];
        s = bg_dag_add(d, s, bg_dag_mul(d, matrix_entry(E, n, port - 1, j), sgn(E, sigma(m, bj, n, j + 1), flw(E, bj))));
      }
      return s;
    }
    case BG_E_TF: case BG_E_MTF: {
      bg_ex mod = law_ex(E, n, 0, BG_EX_NONE);
      if (port == 1) return bg_dag_mul(d, mod, eff(E, bg_ports(nd)[1]));
      return bg_dag_div(d, eff(E, bg_ports(nd)[0]), mod);
    }
    case BG_E_GY: case BG_E_MGY: {
      bg_ex mod = law_ex(E, n, 0, BG_EX_NONE);
      int ob = bg_ports(nd)[port == 1 ? 1 : 0];
      return bg_dag_mul(d, mod, sgn(E, sigma(m, ob, n, port == 1 ? 2 : 1), flw(E, ob)));
    }
    case BG_E_J0:
      for (int k = 0; k < nd->njb; k++) {
        bg_bond *bd = &m->bonds[bg_jbonds(nd)[k]];
        int sets = (bd->eside == BG_CAUSE_TAIL && bd->tail == n) || (bd->eside == BG_CAUSE_HEAD && bd->head == n);
        if (!sets) return eff(E, bg_jbonds(nd)[k]);
      }
      break;
    case BG_E_J1: {
      /* e_b = -s_b * sum_{i != b} s_i e_i, s = +1 into the junction */
      bg_ex s = bg_dag_const(d, 0);
      for (int k = 0; k < nd->njb; k++) {
        int bi = bg_jbonds(nd)[k];
        if (bi == b) continue;
        bg_ex e = eff(E, bi);
        s = m->bonds[bi].head == n ? bg_dag_add(d, s, e) : bg_dag_sub(d, s, e);
      }
      return m->bonds[b].head == n ? bg_dag_neg(d, s) : s;
    }
    default: break;
  }
  if (nd->derivative) return deriv_refused(E, n);
  fail(E, BG_EMODEL, &nd->loc, "%s '%s' cannot set an effort here", bg_ekind_synopsis(nd->kind), nd->name);
  return BG_EX_NONE;
}

static bg_ex flow_by(eqb *E, int n, int b) {
  bg_model *m = E->m;
  bg_dag *d = E->d;
  bg_node_t *nd = &m->nodes[n];
  int port = port_of(&m->bonds[b], n);
  double sg = nd->kind == BG_E_J0 || nd->kind == BG_E_J1 ? 1 : sigma(m, b, n, port ? port : 1);
  switch (nd->kind) {
    case BG_E_SF: case BG_E_MSF: return sgn(E, sg, law_ex(E, n, 0, BG_EX_NONE));
    case BG_E_I: {
      if (nd->derivative) break;
      bg_ex p = bg_dag_leaf(d, BG_OP_STATE, nd->state0);
      bg_ex f = nd->law == 'm' ? bg_dag_div(d, p, law_ex(E, n, 0, BG_EX_NONE)) : law_ex(E, n, 'p', p);
      return sgn(E, sg, f);
    }
    case BG_E_IF: return sgn(E, sg, ifield_flow(E, n, port));
    case BG_E_R: {
      if (nd->law != 'r') {
        fail(E, BG_ELOOP, &nd->loc,
             "nonlinear resistor '%s' is in conductance causality (its effort is set by the graph); the engine "
             "cannot invert a nonlinear law%s: write it as a linear r = ... or change the graph", nd->name, "");
        return BG_EX_NONE;
      }
      return sgn(E, sg, bg_dag_div(d, eff(E, b), law_ex(E, n, 0, BG_EX_NONE)));
    }
    case BG_E_TF: case BG_E_MTF: {
      bg_ex mod = law_ex(E, n, 0, BG_EX_NONE);
      int ob = bg_ports(nd)[port == 1 ? 1 : 0];
      double so = sigma(m, ob, n, port == 1 ? 2 : 1);
      bg_ex fo = sgn(E, so, flw(E, ob));   /* the other port's own flow */
      return sgn(E, sg, port == 2 ? bg_dag_mul(d, mod, fo) : bg_dag_div(d, fo, mod));
    }
    case BG_E_GY: case BG_E_MGY: {
      bg_ex mod = law_ex(E, n, 0, BG_EX_NONE);
      int ob = bg_ports(nd)[port == 1 ? 1 : 0];
      return sgn(E, sg, bg_dag_div(d, eff(E, ob), mod));
    }
    case BG_E_J1:
      for (int k = 0; k < nd->njb; k++) {
        bg_bond *bd = &m->bonds[bg_jbonds(nd)[k]];
        int sets = (bd->eside == BG_CAUSE_TAIL && bd->tail == n) || (bd->eside == BG_CAUSE_HEAD && bd->head == n);
        if (sets) return flw(E, bg_jbonds(nd)[k]);
      }
      break;
    case BG_E_J0: {
      bg_ex s = bg_dag_const(d, 0);
      for (int k = 0; k < nd->njb; k++) {
        int bi = bg_jbonds(nd)[k];
        if (bi == b) continue;
        bg_ex f = flw(E, bi);
        s = m->bonds[bi].head == n ? bg_dag_add(d, s, f) : bg_dag_sub(d, s, f);
      }
      return m->bonds[b].head == n ? bg_dag_neg(d, s) : s;
    }
    default: break;
  }
  if (nd->derivative) return deriv_refused(E, n);
  fail(E, BG_EMODEL, &nd->loc, "%s '%s' cannot set a flow here", bg_ekind_synopsis(nd->kind), nd->name);
  return BG_EX_NONE;
}

static void loop_error(eqb *E, int b, const char *what) {
  bg_model *m = E->m;
  bg_bond *bd = &m->bonds[b];
  char buf[600];
  snprintf(buf, sizeof buf, "%s -> %s", m->nodes[bd->tail].name, m->nodes[bd->head].name);
  fail(E, BG_ELOOP, &bd->loc,
       "algebraic loop: the %s on bond %s depends on itself (through a modulated element or a sensed signal)", what, buf);
}

static bg_ex eff(eqb *E, int b) {
  if (E->status) return BG_EX_NONE;
  if (E->depth > 3000) {   /* keep within the C stack: a causal path through 3000 nodes */
    bg_bond *bd = &E->m->bonds[b];
    fail(E, BG_EMODEL, &bd->loc, "the causal path to the effort of bond %s -> %s passes more than 3000 bonds; split the "
         "chain with storage elements", E->m->nodes[bd->tail].name, E->m->nodes[bd->head].name);
    return BG_EX_NONE;
  }
  if (E->e_memo[b] != BG_EX_NONE) return E->e_memo[b];
  if (E->e_busy[b]) {
    loop_error(E, b, "effort");
    return BG_EX_NONE;
  }
  E->e_busy[b] = 1;
  bg_bond *bd = &E->m->bonds[b];
  int n = bd->eside == BG_CAUSE_TAIL ? bd->tail : bd->head;
  E->depth++;
  bg_ex r = effort_by(E, n, b);
  E->depth--;
  E->e_busy[b] = 0;
  E->e_memo[b] = r;
  return r;
}

static bg_ex flw(eqb *E, int b) {
  if (E->status) return BG_EX_NONE;
  if (E->depth > 3000) {   /* keep within the C stack: a causal path through 3000 nodes */
    bg_bond *bd = &E->m->bonds[b];
    fail(E, BG_EMODEL, &bd->loc, "the causal path to the flow of bond %s -> %s passes more than 3000 bonds; split the "
         "chain with storage elements", E->m->nodes[bd->tail].name, E->m->nodes[bd->head].name);
    return BG_EX_NONE;
  }
  if (E->f_memo[b] != BG_EX_NONE) return E->f_memo[b];
  if (E->f_busy[b]) {
    loop_error(E, b, "flow");
    return BG_EX_NONE;
  }
  E->f_busy[b] = 1;
  bg_bond *bd = &E->m->bonds[b];
  int n = bd->eside == BG_CAUSE_TAIL ? bd->head : bd->tail;
  E->depth++;
  bg_ex r = flow_by(E, n, b);
  E->depth--;
  E->f_busy[b] = 0;
  E->f_memo[b] = r;
  return r;
}

/* ---- the whole system ------------------------------------------------------------------------ */

int bg_equations(bg_model *m) {
  eqb E0, *E = &E0;
  memset(E, 0, sizeof *E);
  E->m = m;
  int nb = m->nbonds, nx = m->nx;
  m->dag = bg_dag_new();
  /* about three nodes a bond, and half as many again when the model hoists parameter-only
  ** subexpressions: reserving them spares the table's rehashing */
  if (m->dag && nb > 1000 && nb < (1 << 24)) (void)bg_dag_reserve(m->dag, 5 * nb);
  E->d = m->dag;
  E->e_memo = bg_malloc(((size_t)nb + 1) * sizeof(bg_ex));
  E->f_memo = bg_malloc(((size_t)nb + 1) * sizeof(bg_ex));
  E->e_busy = bg_calloc((size_t)nb + 1, 1);
  E->f_busy = bg_calloc((size_t)nb + 1, 1);
  E->modulus = bg_malloc(((size_t)m->nnodes + 1) * sizeof(bg_ex));
  E->zbond = bg_malloc(((size_t)nb + 1) * sizeof(int));
  E->znode = bg_malloc(((size_t)nb + 1) * sizeof(int));
  m->xdot = bg_malloc(((size_t)nx + 1) * sizeof(bg_ex));
  m->x0ex = bg_malloc(((size_t)nx + 1) * sizeof(bg_ex));
  m->yex = bg_malloc(((size_t)m->noutputs + 1) * sizeof(bg_ex));
  m->uex = bg_malloc(((size_t)m->ninputs + 1) * sizeof(bg_ex));
  bg_ex *res = bg_malloc(((size_t)nb + 1) * sizeof(bg_ex));
  int rc = 0;
  if (!m->dag || !E->e_memo || !E->f_memo || !E->e_busy || !E->f_busy || !E->modulus || !E->zbond || !E->znode || !m->xdot ||
      !m->x0ex || !m->yex || !m->uex || !res) {
    rc = bg_error(m, BG_ENOMEM, NULL, "out of memory");
    goto done;
  }
  bg_dag *d = E->d;
  for (int b = 0; b < nb; b++) E->e_memo[b] = E->f_memo[b] = BG_EX_NONE;
  for (int n = 0; n < m->nnodes; n++) E->modulus[n] = BG_EX_NONE;
  /* algebraic unknowns on arbitrarily chosen bonds */
  for (int b = 0; b < nb; b++) {
    if (m->bonds[b].loop_var < 0) continue;
    m->bonds[b].loop_var = E->nz;
    E->zbond[E->nz] = b;
    E->znode[E->nz] = -1;
    E->f_memo[b] = bg_dag_leaf(d, BG_OP_UNKNOWN, E->nz);
    E->nz++;
  }
  if (fields_symmetric(E)) {
    rc = E->status;
    goto done;
  }
  /* storage in derivative causality: an unknown for the effort it sets (I) or its flow (C) */
  for (int n = 0; n < m->nnodes && !E->status; n++) {
    bg_node_t *nd = &m->nodes[n];
    if (!nd->derivative) continue;
    if (!bg_storage_reducible(nd)) {
      deriv_refused(E, n);
      break;
    }
    int b = bg_ports(nd)[0];
    E->zbond[E->nz] = b;
    E->znode[E->nz] = n;
    if (nd->kind == BG_E_I) E->e_memo[b] = bg_dag_leaf(d, BG_OP_UNKNOWN, E->nz);
    else E->f_memo[b] = bg_dag_leaf(d, BG_OP_UNKNOWN, E->nz);
    E->nz++;
  }
  /* state derivatives */
  for (int k = 0; k < nx && !E->status; k++) {
    int n = m->xnode[k];
    bg_node_t *nd = &m->nodes[n];
    int port = m->xport[k] ? m->xport[k] : 1;
    int b = bg_ports(nd)[port - 1];
    if (nd->kind == BG_E_I || nd->kind == BG_E_IF) m->xdot[k] = eff(E, b);
    else m->xdot[k] = sgn(E, sigma(m, b, n, port), flw(E, b));
  }
  /* residuals of the loop unknowns: z - (flow computed through the loop) */
  for (int k = 0; k < E->nz && !E->status; k++) {
    if (E->znode[k] >= 0) continue;
    int b = E->zbond[k];
    bg_bond *bd = &m->bonds[b];
    int n = bd->eside == BG_CAUSE_TAIL ? bd->head : bd->tail;
    res[k] = bg_dag_sub(d, bg_dag_leaf(d, BG_OP_UNKNOWN, k), flow_by(E, n, b));
  }
  /* power bookkeeping */
  bg_ex stored = bg_dag_const(d, 0), pd = bg_dag_const(d, 0), ps = bg_dag_const(d, 0);
  int linear = 1;
  for (int n = 0; n < m->nnodes && !E->status; n++) {
    bg_node_t *nd = &m->nodes[n];
    switch (nd->kind) {
      case BG_E_R: case BG_E_RF:
        for (int j = 0; j < nd->n; j++) {
          int b = bg_ports(nd)[j];
          pd = bg_dag_add(d, pd, bg_dag_mul(d, eff(E, b), sgn(E, sigma(m, b, n, j + 1), flw(E, b))));
        }
        break;
      case BG_E_SE: case BG_E_SF: case BG_E_MSE: case BG_E_MSF: {
        int b = bg_ports(nd)[0];
        ps = bg_dag_add(d, ps, bg_dag_mul(d, eff(E, b), sgn(E, sigma(m, b, n, 1), flw(E, b))));
        break;
      }
      case BG_E_I: {
        if (nd->derivative) {   /* m f^2 / 2, f set by the graph */
          bg_ex f = flw(E, bg_ports(nd)[0]);
          stored = bg_dag_add(d, stored, bg_dag_mul(d, bg_dag_const(d, 0.5), bg_dag_mul(d, law_ex(E, n, 0, BG_EX_NONE), bg_dag_mul(d, f, f))));
          break;
        }
        bg_ex p = bg_dag_leaf(d, BG_OP_STATE, nd->state0);
        if (nd->law == 'm') stored = bg_dag_add(d, stored, bg_dag_div(d, bg_dag_mul(d, p, p), bg_dag_mul(d, bg_dag_const(d, 2), law_ex(E, n, 0, BG_EX_NONE))));
        else linear = 0;
        break;
      }
      case BG_E_C: {
        if (nd->derivative) {   /* c e^2 / 2 = e^2 / (2 k), e set by the graph */
          bg_ex e = eff(E, bg_ports(nd)[0]);
          bg_ex ee = bg_dag_mul(d, bg_dag_const(d, 0.5), bg_dag_mul(d, e, e));
          bg_ex par = law_ex(E, n, 0, BG_EX_NONE);
          stored = bg_dag_add(d, stored, nd->law == 'c' ? bg_dag_mul(d, ee, par) : bg_dag_div(d, ee, par));
          break;
        }
        bg_ex q = bg_dag_leaf(d, BG_OP_STATE, nd->state0);
        bg_ex qq = bg_dag_mul(d, bg_dag_const(d, 0.5), bg_dag_mul(d, q, q));
        if (nd->law == 'k') stored = bg_dag_add(d, stored, bg_dag_mul(d, qq, law_ex(E, n, 0, BG_EX_NONE)));
        else if (nd->law == 'c') stored = bg_dag_add(d, stored, bg_dag_div(d, qq, law_ex(E, n, 0, BG_EX_NONE)));
        else linear = 0;
        break;
      }
      case BG_E_CF: case BG_E_IF:
        /* 1/2 x^T K x = 1/2 sum_k x_k e_k (C-field), 1/2 sum_k p_k f_k (I-field) */
        for (int j = 0; j < nd->n; j++) {
          int b = bg_ports(nd)[j];
          bg_ex x = bg_dag_leaf(d, BG_OP_STATE, nd->state0 + j);
          bg_ex v = nd->kind == BG_E_CF ? effort_by(E, n, b) : ifield_flow(E, n, j + 1);
          stored = bg_dag_add(d, stored, bg_dag_mul(d, bg_dag_const(d, 0.5), bg_dag_mul(d, x, v)));
        }
        break;
      default: break;
    }
  }
  m->linear_energy = linear;
  /* outputs, inputs, initial values */
  for (int i = 0; i < m->noutputs && !E->status; i++) {
    bg_output *o = &m->outputs[i];
    char what[300];
    snprintf(what, sizeof what, "output '%s'", o->name);
    conv_ctx cx = {0, BG_EX_NONE, MODE_SIGNAL, what, 0, NULL};
    bg_ex y = conv(E, o->ax, o->scope, &cx);
    if (o->factor != 1 || o->offset != 0)
      y = bg_dag_div(d, bg_dag_sub(d, y, bg_dag_const(d, o->offset)), bg_dag_const(d, o->factor));
    m->yex[i] = y;
  }
  for (int i = 0; i < m->ninputs && !E->status; i++) {
    bg_input *u = &m->inputs[i];
    char what[300];
    snprintf(what, sizeof what, "input '%s'", u->name);
    conv_ctx cx = {0, BG_EX_NONE, MODE_TIME, what, 0, NULL};
    bg_ex v = conv(E, u->ax, u->scope, &cx);
    if (u->factor != 1 || u->offset != 0) v = bg_dag_add(d, bg_dag_mul(d, v, bg_dag_const(d, u->factor)), bg_dag_const(d, u->offset));
    m->uex[i] = v;
  }
  for (int k = 0; k < nx && !E->status; k++) {
    bg_node_t *nd = &m->nodes[m->xnode[k]];
    m->x0ex[k] = bg_dag_const(d, 0);
    int port = m->xport[k];   /* a field's state: its own init */
    const bg_init *in = port ? (nd->init_field ? &nd->init_field[port - 1] : NULL) : NULL;
    bg_ax *ax = port ? (in ? in->ax : NULL) : nd->init_ax;
    if (ax) {
      char what[300];
      if (port) snprintf(what, sizeof what, "the initial value of '%s.%d'", nd->name, port);
      else snprintf(what, sizeof what, "the initial value of '%s'", nd->name);
      conv_ctx cx = {0, BG_EX_NONE, MODE_PARAM, what, 0, NULL};
      m->x0ex[k] = conv(E, ax, port ? in->scope : nd->init_scope, &cx);
    }
  }
  /* residuals of the storage in derivative causality: they need the state derivatives and the
  ** inputs' expressions, built above */
  for (int k = 0; k < E->nz && !E->status; k++)
    if (E->znode[k] >= 0) res[k] = deriv_residual(E, k, E->znode[k], E->zbond[k]);
  if (E->status) {
    rc = E->status;
    goto done;
  }
  /* eliminate the algebraic unknowns: res(z) = A z + c = 0 */
  if (E->nz > 256) {   /* the dense symbolic elimination grows as nz^3 */
    rc = bg_error(m, BG_ELOOP, &m->bonds[E->zbond[0]].loc,
                  "%d algebraic unknowns (loops and storage in derivative causality): more than the 256 the engine "
                  "eliminates; add storage elements to break the loops", E->nz);
    goto done;
  }
  if (E->nz > 0) {
    int nz = E->nz;
    bg_ex *A = bg_malloc((size_t)nz * (size_t)nz * sizeof(bg_ex));
    bg_ex *c = bg_malloc((size_t)nz * sizeof(bg_ex));
    bg_ex *zero = bg_malloc((size_t)nz * sizeof(bg_ex));
    if (!A || !c || !zero) {
      bg_free(A); bg_free(c); bg_free(zero);
      rc = bg_error(m, BG_ENOMEM, NULL, "out of memory");
      goto done;
    }
    for (int j = 0; j < nz; j++) zero[j] = bg_dag_const(d, 0);
    for (int i = 0; i < nz && !E->status; i++) {
      c[i] = bg_dag_neg(d, bg_dag_subst(d, res[i], BG_OP_UNKNOWN, nz, zero));
      for (int j = 0; j < nz; j++) {
        A[i * nz + j] = bg_dag_diff(d, res[i], BG_OP_UNKNOWN, j);
        if (bg_dag_depends(d, A[i * nz + j], BG_OP_UNKNOWN, -1) && E->znode[i] >= 0) {
          bg_node_t *nd = &m->nodes[E->znode[i]];
          fail(E, BG_EDERIV, &nd->loc, "%s '%s' is in derivative causality and the rate of its state depends "
               "nonlinearly on the efforts and flows the reduction solves for: merge it with the storage it is rigidly "
               "tied to, or add a compliance/inertia between them", bg_ekind_synopsis(nd->kind), nd->name);
        } else if (bg_dag_depends(d, A[i * nz + j], BG_OP_UNKNOWN, -1)) {
          bg_bond *bd = &m->bonds[E->zbond[i]];
          char buf[600];
          snprintf(buf, sizeof buf, "%s -> %s", m->nodes[bd->tail].name, m->nodes[bd->head].name);
          fail(E, BG_ELOOP, &bd->loc, "nonlinear algebraic loop through bond %s%s: the engine solves linear loops only", buf, "");
        }
      }
    }
    if (!E->status) dag_solve(E, A, c, nz, &m->bonds[E->zbond[0]].loc, "the algebraic loop");
    if (!E->status) {
      for (int k = 0; k < nx; k++) m->xdot[k] = bg_dag_subst(d, m->xdot[k], BG_OP_UNKNOWN, nz, c);
      for (int i = 0; i < m->noutputs; i++) m->yex[i] = bg_dag_subst(d, m->yex[i], BG_OP_UNKNOWN, nz, c);
      pd = bg_dag_subst(d, pd, BG_OP_UNKNOWN, nz, c);
      ps = bg_dag_subst(d, ps, BG_OP_UNKNOWN, nz, c);
      stored = bg_dag_subst(d, stored, BG_OP_UNKNOWN, nz, c);
    }
    bg_free(A); bg_free(c); bg_free(zero);
    if (E->status) {
      rc = E->status;
      goto done;
    }
  }
  m->nz = E->nz;
  m->e_stored = stored;
  m->p_diss = pd;
  m->p_src = ps;
  if (bg_dag_failed(d)) rc = bg_error(m, BG_ENOMEM, NULL, "out of memory");
done:
  bg_free(E->e_memo);
  bg_free(E->f_memo);
  bg_free(E->e_busy);
  bg_free(E->f_busy);
  bg_free(E->modulus);
  bg_free(E->zbond);
  bg_free(E->znode);
  bg_free(res);
  return rc;
}
