/*
** bg_eqn.c -- equations, bond by bond: the causal graph -> expressions in the DAG.
**
** Every bond's effort and flow is built on demand by asking the node that sets it (eff/flw,
** memoized per bond), following the causal strokes back to sources and states.  Element laws,
** moduli and outputs are expression trees resolved here in their scope, so a modulus may sense
** any signal of the graph (a 1-junction's flow, a 0-junction's effort, a state): conversion and
** the bond walk call each other, which is why they are one file.  A bond chosen arbitrarily by
** the causality stage carries an algebraic unknown z_k on its flow, a storage element reduced
** from derivative causality one on the effort (inertia) or flow (compliance) it sets; bg_sys
** numbers them, builds their residuals and eliminates them.
** Sign conventions: on every bond power is positive along its arrow; an element's own variables
** are e_el = e, f_el = sigma f, with sigma = +1 when the bond has the element's standard
** orientation (into I, C, R, fields, TF/GY port 1; out of sources, TF/GY port 2).
*/
#include "bg_eqn.h"

#include "bg_mem.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* The first error of the build is kept (later ones are consequences). */
int bg_eqn_fail(bg_eqb *E, int status, const bg_loc *loc, const char *fmt, ...) {
  if (E->status == 0) {
    va_list ap;
    va_start(ap, fmt);
    E->status = bg_err_vset(E->err, status, loc, fmt, ap);
    va_end(ap);
  }
  return E->status;
}

/* ---- names in expressions -------------------------------------------------------------------- */

typedef struct {
  char var;          /* local variable name, 0 none */
  bg_ex var_ex;
  bg_conv_mode mode;
  const char *what;  /* "output 'y'" for messages, or NULL: then the law of node 'node' */
  int node;
  const char *part;  /* "law" or "matrix" when what is NULL */
  int nports;        /* a C-field's energy: q.1 .. q.nports are its states from state0 on */
  int state0;
} conv_ctx;

/* The description of what is being converted, formatted only when a message needs it. */
static const char *what_of(bg_eqb *E, const conv_ctx *cx) {
  static char buf[400];
  if (cx->what) return cx->what;
  bg_node_t *nd = &E->g->nodes[cx->node];
  snprintf(buf, sizeof buf, "the %s of %s '%s'", cx->part, bg_ekind_synopsis(nd->kind), nd->name);
  return buf;
}


static bg_ex node_signal(bg_eqb *E, int n, int want_flow, const bg_loc *loc, const char *name) {
  bg_graph *g = E->g;
  bg_node_t *nd = &g->nodes[n];
  if (nd->kind == BG_E_J1 || nd->kind == BG_E_J0) {
    /* the bond that brings the common variable in */
    for (int k = 0; k < nd->njb; k++) {
      bg_bond *bd = &g->bonds[bg_jbonds(nd)[k]];
      int sets = (bd->eside == BG_CAUSE_TAIL && bd->tail == n) || (bd->eside == BG_CAUSE_HEAD && bd->head == n);
      if (nd->kind == BG_E_J1 && sets) {
        if (!want_flow) break;
        return bg_eqn_flow(E, bg_jbonds(nd)[k]);
      }
      if (nd->kind == BG_E_J0 && !sets) {
        if (want_flow) break;
        return bg_eqn_effort(E, bg_jbonds(nd)[k]);
      }
    }
    bg_eqn_fail(E, BG_EMODEL, loc, "cannot sense the %s of %s: a 1-junction has a common flow, a 0-junction a common effort",
         want_flow ? "flow" : "effort", name);
    return BG_EX_NONE;
  }
  if (nd->n < 1) {
    bg_eqn_fail(E, BG_EMODEL, loc, "cannot sense '%s'%s", name, "");
    return BG_EX_NONE;
  }
  int b = bg_ports(nd)[0];
  return want_flow ? bg_eqn_flow(E, b) : bg_eqn_effort(E, b);
}

static bg_ex conv(bg_eqb *E, const bg_ax *a, bg_scope *s, const conv_ctx *cx);

/* What a stored energy may be a function of, for messages. */
static const char *own_state(const conv_ctx *cx) {
  return cx->nports ? "displacements q.1, q.2, ..." : cx->var == 'p' ? "momentum p" : "displacement q";
}

/* A name a stored energy may not use. */
static bg_ex energy_refused(bg_eqb *E, const bg_ax *a, const conv_ctx *cx) {
  bg_eqn_fail(E, BG_ENAME, &a->loc, "'%s' cannot be used in %s: a stored energy is a function of the element's own %s and "
              "of parameters only (so that its power balance holds exactly)", a->name, what_of(E, cx), own_state(cx));
  return BG_EX_NONE;
}

/* The field's own state q.k of a C-field's energy, or BG_EX_NONE when the name is not one. */
static bg_ex field_state(bg_eqb *E, const char *name, const conv_ctx *cx) {
  if (!cx->nports || name[0] != 'q' || name[1] != '.' || !name[2] || strspn(name + 2, "0123456789") != strlen(name + 2) ||
      strlen(name + 2) > 6)
    return BG_EX_NONE;
  int k = atoi(name + 2);
  return k >= 1 && k <= cx->nports ? bg_dag_leaf(E->d, BG_OP_STATE, cx->state0 + k - 1) : BG_EX_NONE;
}

/* signal := 'signal' NAME '=' expr: converted once, in its own scope, whoever uses it. */
static bg_ex signal_ex(bg_eqb *E, int k) {
  if (E->sig_memo[k] != BG_EX_NONE) return E->sig_memo[k];
  bg_signal *y = &E->g->signals[k];
  if (E->sig_busy[k]) {
    bg_eqn_fail(E, BG_EMODEL, &y->loc, "signal '%s' is defined in terms of itself", y->name);
    return BG_EX_NONE;
  }
  char what[300];
  snprintf(what, sizeof what, "signal '%s'", y->name);
  conv_ctx cx = {0, BG_EX_NONE, BG_CONV_SIGNAL, what, 0, NULL, 0, 0};
  E->sig_busy[k] = 1;
  bg_ex r = conv(E, y->ax, y->scope, &cx);
  E->sig_busy[k] = 0;
  return E->sig_memo[k] = r;
}

static bg_ex conv_name(bg_eqb *E, const bg_ax *a, bg_scope *s, const conv_ctx *cx) {
  bg_dag *d = E->d;
  bg_graph *g = E->g;
  if (cx->var && a->name[0] == cx->var && a->name[1] == 0) return cx->var_ex;
  bg_ex own = field_state(E, a->name, cx);
  if (own != BG_EX_NONE) return own;
  bg_sym *y;
  if (bg_graph_lookup(s, a->name, &y, 1) == 0) {
    switch (y->kind) {
      case BG_SYM_PARAM: return bg_dag_leaf(d, BG_OP_PARAM, y->index);
      case BG_SYM_SIGNAL:
        if (cx->mode != BG_CONV_SIGNAL) break;   /* a signal may depend on anything */
        return signal_ex(E, y->index);
      case BG_SYM_INPUT:
        if (cx->mode != BG_CONV_SIGNAL) break;   /* an input's default may use only t and parameters */
        return bg_dag_leaf(d, BG_OP_INPUT, y->index);
      case BG_SYM_NODE: {
        if (cx->mode != BG_CONV_SIGNAL) break;
        bg_node_t *nd = &g->nodes[y->index];
        if (nd->kind == BG_E_J1) return node_signal(E, y->index, 1, &a->loc, a->name);
        if (nd->kind == BG_E_J0) return node_signal(E, y->index, 0, &a->loc, a->name);
        if ((nd->kind == BG_E_I || nd->kind == BG_E_C) && nd->state0 >= 0) return bg_dag_leaf(d, BG_OP_STATE, nd->state0);
        bg_eqn_fail(E, BG_ENAME, &a->loc, "'%s' is a %s: write flow(%s) or effort(%s)", a->name, bg_ekind_synopsis(nd->kind),
             a->name, a->name);
        return BG_EX_NONE;
      }
      default: break;
    }
    if (cx->mode == BG_CONV_ENERGY) return energy_refused(E, a, cx);
    if (cx->mode == BG_CONV_PARAM) bg_eqn_fail(E, BG_ENAME, &a->loc, "'%s' cannot be used in %s: only numbers and parameters", a->name, what_of(E, cx));
    else if (cx->mode == BG_CONV_TIME) bg_eqn_fail(E, BG_ENAME, &a->loc, "'%s' cannot be used in %s: only t, numbers and parameters", a->name, what_of(E, cx));
    else bg_eqn_fail(E, BG_ENAME, &a->loc, "'%s' cannot be used as a value in %s", a->name, what_of(E, cx));
    return BG_EX_NONE;
  }
  if (strcmp(a->name, "t") == 0 && cx->mode == BG_CONV_ENERGY) return energy_refused(E, a, cx);
  if (strcmp(a->name, "t") == 0 && cx->mode != BG_CONV_PARAM) return bg_dag_leaf(d, BG_OP_TIME, 0);
  if (strcmp(a->name, "pi") == 0) return bg_dag_const(d, 3.14159265358979323846);
  bg_eqn_fail(E, BG_ENAME, &a->loc, "unknown name '%s' in %s", a->name, what_of(E, cx));
  return BG_EX_NONE;
}

static bg_ex conv_sense(bg_eqb *E, const bg_ax *a, bg_scope *s, const conv_ctx *cx) {
  const char *fn = a->name;
  if (cx->mode != BG_CONV_SIGNAL) {
    bg_eqn_fail(E, BG_ENAME, &a->loc, "%s() cannot be used in %s: it senses the bond graph", fn, what_of(E, cx));
    return BG_EX_NONE;
  }
  if (a->nargs != 1 || a->args[0]->kind != AX_NAME) {
    bg_eqn_fail(E, BG_ESYNTAX, &a->loc, "%s() takes one name: a junction, an element or a bond label%s", fn, "");
    return BG_EX_NONE;
  }
  const char *name = a->args[0]->name;
  int want_flow = fn[0] == 'f';
  bg_sym *y;
  if (bg_graph_lookup(s, name, &y, 0)) {
    /* NODE.k: port k of a two-port or field */
    const char *dot = strrchr(name, '.');
    int port = 0;
    if (dot && dot[1]) {
      port = 0;
      for (const char *c = dot + 1; *c; c++) port = (*c >= '0' && *c <= '9' && port < 100000) ? port * 10 + (*c - '0') : -1;
    }
    char base[512];
    snprintf(base, sizeof base, "%.*s", dot ? (int)(dot - name) : 0, name);
    if (port > 0 && bg_graph_lookup(s, base, &y, 0) == 0 && y->kind == BG_SYM_NODE) {
      bg_node_t *nd = &E->g->nodes[y->index];
      if (port > nd->n) {
        bg_eqn_fail(E, BG_ENAME, &a->args[0]->loc, "'%s' has no port %s", base, dot + 1);
        return BG_EX_NONE;
      }
      if (strcmp(fn, "state") == 0) {
        if ((nd->kind != BG_E_CF && nd->kind != BG_E_IF) || nd->state0 < 0) {
          bg_eqn_fail(E, BG_ENAME, &a->args[0]->loc, "state() of a port needs a C- or I-field; '%s' is a %s", base,
               bg_ekind_synopsis(nd->kind));
          return BG_EX_NONE;
        }
        return bg_dag_leaf(E->d, BG_OP_STATE, nd->state0 + port - 1);
      }
      int b = bg_ports(nd)[port - 1];
      return want_flow ? bg_eqn_flow(E, b) : bg_eqn_effort(E, b);
    }
    bg_eqn_fail(E, BG_ENAME, &a->args[0]->loc, "%s() of unknown node or bond '%s'", fn, name);
    return BG_EX_NONE;
  }
  if (strcmp(fn, "state") == 0) {
    bg_node_t *nd = y->kind == BG_SYM_NODE ? &E->g->nodes[y->index] : NULL;
    if (!nd || nd->state0 < 0 || (nd->kind != BG_E_I && nd->kind != BG_E_C)) {
      bg_eqn_fail(E, BG_ENAME, &a->args[0]->loc, "state() needs an I or C element with a state; '%s' is not one%s", name, "");
      return BG_EX_NONE;
    }
    return bg_dag_leaf(E->d, BG_OP_STATE, nd->state0);
  }
  if (y->kind == BG_SYM_BOND) return want_flow ? bg_eqn_flow(E, y->index) : bg_eqn_effort(E, y->index);
  if (y->kind == BG_SYM_NODE) return node_signal(E, y->index, want_flow, &a->args[0]->loc, name);
  bg_eqn_fail(E, BG_ENAME, &a->args[0]->loc, "%s() needs a junction, an element or a bond label; '%s' is not one", fn, name);
  return BG_EX_NONE;
}

static bg_ex conv(bg_eqb *E, const bg_ax *a, bg_scope *s, const conv_ctx *cx) {
  bg_dag *d = E->d;
  if (E->status) return BG_EX_NONE;
  switch (a->kind) {
    case AX_NUM: return bg_dag_const(d, a->num);
    case AX_NAME: return conv_name(E, a, s, cx);
    case AX_NEG: return bg_dag_neg(d, conv(E, a->args[0], s, cx));
    case AX_BIN: {
      bg_ex x = conv(E, a->args[0], s, cx), y = conv(E, a->args[1], s, cx);
      bg_op op = bg_op_binary(a->op);
      return bg_dag_op(d, op, x, y, BG_EX_NONE);
    }
    case AX_CALL: {
      if (!strcmp(a->name, "flow") || !strcmp(a->name, "effort") || !strcmp(a->name, "state")) return conv_sense(E, a, s, cx);
      bg_op op = bg_op_function(a->name);
      if (op != BG_OP__COUNT) {
        int ar = bg_op_arity(op);
        if (a->nargs != ar) {
          char msg[160];
          snprintf(msg, sizeof msg, "%d argument%s", ar, ar == 1 ? "" : "s");
          bg_eqn_fail(E, BG_ESYNTAX, &a->loc, "function '%s' takes %s", a->name, msg);
          return BG_EX_NONE;
        }
        bg_ex v[3] = {BG_EX_NONE, BG_EX_NONE, BG_EX_NONE};
        for (int k = 0; k < a->nargs; k++) v[k] = conv(E, a->args[k], s, cx);
        return bg_dag_op(d, op, v[0], v[1], v[2]);
      }
      bg_eqn_fail(E, BG_ENAME, &a->loc, "unknown function '%s' in %s", a->name, what_of(E, cx));
      return BG_EX_NONE;
    }
  }
  return BG_EX_NONE;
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
double bg_eqn_sigma(const bg_graph *g, int b, int n, int port) {
  const bg_bond *bd = &g->bonds[b];
  int into = bd->head == n;
  return into == std_in(&g->nodes[n], port) ? 1.0 : -1.0;
}

static int port_of(const bg_bond *bd, int n) { return bd->tail == n ? bd->tail_port : bd->head_port; }

bg_ex bg_eqn_sgn(bg_eqb *E, double s, bg_ex e) { return s > 0 ? e : bg_dag_neg(E->d, e); }

/* A law or matrix entry that folds to an infinite or NaN constant (m = 1/0) is refused. */
static bg_ex finite_or_fail(bg_eqb *E, bg_ex e, const conv_ctx *cx, const bg_loc *loc) {
  double v;
  if (e != BG_EX_NONE && bg_dag_is_const(E->d, e, &v) && !isfinite(v)) {
    bg_eqn_fail(E, BG_EVALUE, loc, "%s is not a finite number%s", what_of(E, cx), "");
    return BG_EX_NONE;
  }
  return e;
}

bg_ex bg_eqn_law(bg_eqb *E, int n, char var, bg_ex var_ex) {
  bg_node_t *nd = &E->g->nodes[n];
  conv_ctx cx = {var, var_ex, BG_CONV_SIGNAL, NULL, n, "law", 0, 0};
  if (var) return conv(E, nd->law_ax, nd->scope, &cx);
  if (E->modulus[n] == BG_EX_NONE) {
    bg_ex e = finite_or_fail(E, conv(E, nd->law_ax, nd->scope, &cx), &cx, &nd->law_ax->loc);
    E->modulus[n] = e;
    /* the modulus of a linear inertia or compliance must not be negative: checked now and on
    ** every change of the parameters when it is a number or a function of them */
    if (bg_storage_reducible(nd) && bg_dag_params_only(E->d, e) && !E->status)
      E->status = bg_param_check_modulus(E->checks, E->g, E->d, n, e, E->pval, E->err);
  }
  return E->modulus[n];
}

/* Node n's stored energy E (an energy-form law: C E = ..., I E = ..., CF E = ...), a function of
** its own state and parameters alone; memoized with the moduli. */
bg_ex bg_eqn_energy(bg_eqb *E, int n) {
  bg_node_t *nd = &E->g->nodes[n];
  if (E->modulus[n] != BG_EX_NONE) return E->modulus[n];
  conv_ctx cx = {nd->kind == BG_E_I ? 'p' : 'q', bg_dag_leaf(E->d, BG_OP_STATE, nd->state0), BG_CONV_ENERGY, NULL, n,
                 "energy", nd->kind == BG_E_CF ? nd->n : 0, nd->state0};
  if (nd->kind == BG_E_CF) cx.var = 0;
  return E->modulus[n] = conv(E, nd->law_ax, nd->scope, &cx);
}

static bg_ex matrix_entry(bg_eqb *E, int n, int i, int j) {
  bg_node_t *nd = &E->g->nodes[n];
  conv_ctx cx = {0, BG_EX_NONE, BG_CONV_SIGNAL, NULL, n, "matrix", 0, 0};
  return finite_or_fail(E, conv(E, nd->matrix[i * nd->n + j], nd->scope, &cx), &cx, &nd->matrix[i * nd->n + j]->loc);
}

/* Every C- and I-field's matrix is symmetric: as expressions, or by value (a check kept in
** E->checks, made again whenever the parameters change). */
int bg_eqn_fields(bg_eqb *E) {
  bg_graph *g = E->g;
  for (int n = 0; n < g->nnodes && !E->status; n++) {
    bg_node_t *nd = &g->nodes[n];
    if ((nd->kind != BG_E_CF && nd->kind != BG_E_IF) || nd->law == 'E') continue;   /* an energy's Hessian is symmetric */
    int k = nd->n, by_value = 0;
    bg_ex *K = bg_malloc(((size_t)k * (size_t)k + 1) * sizeof *K);
    if (!K) return bg_eqn_fail(E, BG_ENOMEM, NULL, "out of memory%s%s", "", "");
    for (int i = 0; i < k * k && !E->status; i++) K[i] = matrix_entry(E, n, i / k, i % k);
    for (int i = 0; i < k && !E->status; i++)
      for (int j = i + 1; j < k && !E->status; j++) {
        if (K[i * k + j] == K[j * k + i]) continue;
        if (bg_dag_params_only(E->d, K[i * k + j]) && bg_dag_params_only(E->d, K[j * k + i])) {
          by_value = 1;
          continue;
        }
        char why[160];
        char c = nd->kind == BG_E_CF ? 'K' : 'M';
        snprintf(why, sizeof why, "%c(%d,%d) and %c(%d,%d) are different expressions of time, inputs or states", c,
                 i + 1, j + 1, c, j + 1, i + 1);
        E->status = bg_param_field_error(g, n, i, j, why, E->err);
      }
    if (!E->status && by_value) {
      E->status = bg_param_check_field(E->checks, g, E->d, n, K, E->pval, E->err);   /* K kept or freed */
      continue;
    }
    bg_free(K);
  }
  return E->status;
}

/* Symbolic solve of A x = b (x into b); what names the matrix in the message when it is singular. */
int bg_eqn_solve(bg_eqb *E, bg_ex *A, bg_ex *b, int n, const bg_loc *loc, const char *what) {
  int rc = bg_dag_solve(E->d, A, b, n);
  if (rc > 0) return bg_eqn_fail(E, BG_ELOOP, loc, "%s is singular: %s", what, "the algebraic equations have no unique solution");
  return rc < 0 ? bg_eqn_fail(E, BG_ENOMEM, NULL, "out of memory%s%s", "", "") : 0;
}

/* I-field: f = M^-1 p, by solving M f = p symbolically (cached per field as f_k). */
bg_ex bg_eqn_ifield_flow(bg_eqb *E, int n, int port) {
  bg_node_t *nd = &E->g->nodes[n];
  int k = nd->n;
  bg_ex A[64], b[8];
  if (k > 8) {
    bg_eqn_fail(E, BG_EMODEL, &nd->loc, "I-field '%s' has more than 8 ports%s", nd->name, "");
    return BG_EX_NONE;
  }
  for (int i = 0; i < k; i++) {
    for (int j = 0; j < k; j++) A[i * k + j] = matrix_entry(E, n, i, j);
    b[i] = bg_dag_leaf(E->d, BG_OP_STATE, nd->state0 + i);
  }
  if (bg_eqn_solve(E, A, b, k, &nd->loc, "the mass matrix")) return BG_EX_NONE;
  return b[port - 1];
}

/* ---- derivative causality ------------------------------------------------------------------ */

bg_ex bg_eqn_deriv_refused(bg_eqb *E, int n) {
  bg_node_t *nd = &E->g->nodes[n];
  bg_eqn_fail(E, BG_EDERIV, &nd->loc,
       "%s '%s' is in derivative causality and the engine reduces only an inertia or compliance with a linear "
       "law (m = ..., k = ... or c = ...): merge it with the storage it is rigidly tied to, or add a compliance/inertia between them",
       bg_ekind_synopsis(nd->kind), nd->name);
  return BG_EX_NONE;
}

bg_ex bg_eqn_effort_by(bg_eqb *E, int n, int b) {
  bg_graph *g = E->g;
  bg_dag *d = E->d;
  bg_node_t *nd = &g->nodes[n];
  int port = port_of(&g->bonds[b], n);
  switch (nd->kind) {
    case BG_E_SE: case BG_E_MSE: return bg_eqn_law(E, n, 0, BG_EX_NONE);
    case BG_E_C: {
      if (nd->derivative) break;
      bg_ex q = bg_dag_leaf(d, BG_OP_STATE, nd->state0);
      if (nd->law == 'k') return bg_dag_mul(d, bg_eqn_law(E, n, 0, BG_EX_NONE), q);
      if (nd->law == 'c') return bg_dag_div(d, q, bg_eqn_law(E, n, 0, BG_EX_NONE));
      if (nd->law == 'E') return bg_dag_diff(d, bg_eqn_energy(E, n), BG_OP_STATE, nd->state0);   /* e = dE/dq */
      return bg_eqn_law(E, n, 'q', q);
    }
    case BG_E_CF: {
      if (nd->law == 'E') return bg_dag_diff(d, bg_eqn_energy(E, n), BG_OP_STATE, nd->state0 + port - 1);
      bg_ex s = bg_dag_const(d, 0);
      for (int j = 0; j < nd->n; j++)
        s = bg_dag_add(d, s, bg_dag_mul(d, matrix_entry(E, n, port - 1, j), bg_dag_leaf(d, BG_OP_STATE, nd->state0 + j)));
      return s;
    }
    case BG_E_R: {
      bg_ex f = bg_eqn_sgn(E, bg_eqn_sigma(g, b, n, 1), bg_eqn_flow(E, b));
      if (nd->law == 'r') return bg_dag_mul(d, bg_eqn_law(E, n, 0, BG_EX_NONE), f);
      return bg_eqn_law(E, n, 'f', f);
    }
    case BG_E_RF: {
      bg_ex s = bg_dag_const(d, 0);
      for (int j = 0; j < nd->n; j++) {
        int bj = bg_ports(nd)[j];
        s = bg_dag_add(d, s, bg_dag_mul(d, matrix_entry(E, n, port - 1, j), bg_eqn_sgn(E, bg_eqn_sigma(g, bj, n, j + 1), bg_eqn_flow(E, bj))));
      }
      return s;
    }
    case BG_E_TF: case BG_E_MTF: {
      bg_ex mod = bg_eqn_law(E, n, 0, BG_EX_NONE);
      if (port == 1) return bg_dag_mul(d, mod, bg_eqn_effort(E, bg_ports(nd)[1]));
      return bg_dag_div(d, bg_eqn_effort(E, bg_ports(nd)[0]), mod);
    }
    case BG_E_GY: case BG_E_MGY: {
      bg_ex mod = bg_eqn_law(E, n, 0, BG_EX_NONE);
      int ob = bg_ports(nd)[port == 1 ? 1 : 0];
      return bg_dag_mul(d, mod, bg_eqn_sgn(E, bg_eqn_sigma(g, ob, n, port == 1 ? 2 : 1), bg_eqn_flow(E, ob)));
    }
    case BG_E_J0:
      for (int k = 0; k < nd->njb; k++) {
        bg_bond *bd = &g->bonds[bg_jbonds(nd)[k]];
        int sets = (bd->eside == BG_CAUSE_TAIL && bd->tail == n) || (bd->eside == BG_CAUSE_HEAD && bd->head == n);
        if (!sets) return bg_eqn_effort(E, bg_jbonds(nd)[k]);
      }
      break;
    case BG_E_J1: {
      /* e_b = -s_b * sum_{i != b} s_i e_i, s = +1 into the junction */
      bg_ex s = bg_dag_const(d, 0);
      for (int k = 0; k < nd->njb; k++) {
        int bi = bg_jbonds(nd)[k];
        if (bi == b) continue;
        bg_ex e = bg_eqn_effort(E, bi);
        s = g->bonds[bi].head == n ? bg_dag_add(d, s, e) : bg_dag_sub(d, s, e);
      }
      return g->bonds[b].head == n ? bg_dag_neg(d, s) : s;
    }
    default: break;
  }
  if (nd->derivative) return bg_eqn_deriv_refused(E, n);
  bg_eqn_fail(E, BG_EMODEL, &nd->loc, "%s '%s' cannot set an effort here", bg_ekind_synopsis(nd->kind), nd->name);
  return BG_EX_NONE;
}

bg_ex bg_eqn_flow_by(bg_eqb *E, int n, int b) {
  bg_graph *g = E->g;
  bg_dag *d = E->d;
  bg_node_t *nd = &g->nodes[n];
  int port = port_of(&g->bonds[b], n);
  double sg = nd->kind == BG_E_J0 || nd->kind == BG_E_J1 ? 1 : bg_eqn_sigma(g, b, n, port ? port : 1);
  switch (nd->kind) {
    case BG_E_SF: case BG_E_MSF: return bg_eqn_sgn(E, sg, bg_eqn_law(E, n, 0, BG_EX_NONE));
    case BG_E_I: {
      if (nd->derivative) break;
      bg_ex p = bg_dag_leaf(d, BG_OP_STATE, nd->state0);
      bg_ex f = nd->law == 'm'   ? bg_dag_div(d, p, bg_eqn_law(E, n, 0, BG_EX_NONE))
                : nd->law == 'E' ? bg_dag_diff(d, bg_eqn_energy(E, n), BG_OP_STATE, nd->state0)   /* f = dE/dp */
                                 : bg_eqn_law(E, n, 'p', p);
      return bg_eqn_sgn(E, sg, f);
    }
    case BG_E_IF: return bg_eqn_sgn(E, sg, bg_eqn_ifield_flow(E, n, port));
    case BG_E_R: {
      if (nd->law != 'r') {
        bg_eqn_fail(E, BG_ELOOP, &nd->loc,
             "nonlinear resistor '%s' is in conductance causality (its effort is set by the graph); the engine "
             "cannot invert a nonlinear law%s: write it as a linear r = ... or change the graph", nd->name, "");
        return BG_EX_NONE;
      }
      return bg_eqn_sgn(E, sg, bg_dag_div(d, bg_eqn_effort(E, b), bg_eqn_law(E, n, 0, BG_EX_NONE)));
    }
    case BG_E_TF: case BG_E_MTF: {
      bg_ex mod = bg_eqn_law(E, n, 0, BG_EX_NONE);
      int ob = bg_ports(nd)[port == 1 ? 1 : 0];
      double so = bg_eqn_sigma(g, ob, n, port == 1 ? 2 : 1);
      bg_ex fo = bg_eqn_sgn(E, so, bg_eqn_flow(E, ob));   /* the other port's own flow */
      return bg_eqn_sgn(E, sg, port == 2 ? bg_dag_mul(d, mod, fo) : bg_dag_div(d, fo, mod));
    }
    case BG_E_GY: case BG_E_MGY: {
      bg_ex mod = bg_eqn_law(E, n, 0, BG_EX_NONE);
      int ob = bg_ports(nd)[port == 1 ? 1 : 0];
      return bg_eqn_sgn(E, sg, bg_dag_div(d, bg_eqn_effort(E, ob), mod));
    }
    case BG_E_J1:
      for (int k = 0; k < nd->njb; k++) {
        bg_bond *bd = &g->bonds[bg_jbonds(nd)[k]];
        int sets = (bd->eside == BG_CAUSE_TAIL && bd->tail == n) || (bd->eside == BG_CAUSE_HEAD && bd->head == n);
        if (sets) return bg_eqn_flow(E, bg_jbonds(nd)[k]);
      }
      break;
    case BG_E_J0: {
      bg_ex s = bg_dag_const(d, 0);
      for (int k = 0; k < nd->njb; k++) {
        int bi = bg_jbonds(nd)[k];
        if (bi == b) continue;
        bg_ex f = bg_eqn_flow(E, bi);
        s = g->bonds[bi].head == n ? bg_dag_add(d, s, f) : bg_dag_sub(d, s, f);
      }
      return g->bonds[b].head == n ? bg_dag_neg(d, s) : s;
    }
    default: break;
  }
  if (nd->derivative) return bg_eqn_deriv_refused(E, n);
  bg_eqn_fail(E, BG_EMODEL, &nd->loc, "%s '%s' cannot set a flow here", bg_ekind_synopsis(nd->kind), nd->name);
  return BG_EX_NONE;
}

static void loop_error(bg_eqb *E, int b, const char *what) {
  bg_graph *g = E->g;
  bg_bond *bd = &g->bonds[b];
  char buf[600];
  snprintf(buf, sizeof buf, "%s -> %s", g->nodes[bd->tail].name, g->nodes[bd->head].name);
  bg_eqn_fail(E, BG_ELOOP, &bd->loc,
       "algebraic loop: the %s on bond %s depends on itself (through a modulated element or a sensed signal)", what, buf);
}

bg_ex bg_eqn_effort(bg_eqb *E, int b) {
  if (E->status) return BG_EX_NONE;
  if (E->depth > 3000) {   /* keep within the C stack: a causal path through 3000 nodes */
    bg_bond *bd = &E->g->bonds[b];
    bg_eqn_fail(E, BG_EMODEL, &bd->loc, "the causal path to the effort of bond %s -> %s passes more than 3000 bonds; split the "
         "chain with storage elements", E->g->nodes[bd->tail].name, E->g->nodes[bd->head].name);
    return BG_EX_NONE;
  }
  if (E->e_memo[b] != BG_EX_NONE) return E->e_memo[b];
  if (E->e_busy[b]) {
    loop_error(E, b, "effort");
    return BG_EX_NONE;
  }
  E->e_busy[b] = 1;
  bg_bond *bd = &E->g->bonds[b];
  int n = bd->eside == BG_CAUSE_TAIL ? bd->tail : bd->head;
  E->depth++;
  bg_ex r = bg_eqn_effort_by(E, n, b);
  E->depth--;
  E->e_busy[b] = 0;
  E->e_memo[b] = r;
  return r;
}

bg_ex bg_eqn_flow(bg_eqb *E, int b) {
  if (E->status) return BG_EX_NONE;
  if (E->depth > 3000) {   /* keep within the C stack: a causal path through 3000 nodes */
    bg_bond *bd = &E->g->bonds[b];
    bg_eqn_fail(E, BG_EMODEL, &bd->loc, "the causal path to the flow of bond %s -> %s passes more than 3000 bonds; split the "
         "chain with storage elements", E->g->nodes[bd->tail].name, E->g->nodes[bd->head].name);
    return BG_EX_NONE;
  }
  if (E->f_memo[b] != BG_EX_NONE) return E->f_memo[b];
  if (E->f_busy[b]) {
    loop_error(E, b, "flow");
    return BG_EX_NONE;
  }
  E->f_busy[b] = 1;
  bg_bond *bd = &E->g->bonds[b];
  int n = bd->eside == BG_CAUSE_TAIL ? bd->head : bd->tail;
  E->depth++;
  bg_ex r = bg_eqn_flow_by(E, n, b);
  E->depth--;
  E->f_busy[b] = 0;
  E->f_memo[b] = r;
  return r;
}


bg_ex bg_eqn_convert(bg_eqb *E, const bg_ax *a, bg_scope *s, bg_conv_mode mode, const char *what) {
  conv_ctx cx = {0, BG_EX_NONE, mode, what, 0, NULL, 0, 0};
  return conv(E, a, s, &cx);
}

int bg_eqn_begin(bg_eqb *E, bg_graph *g, bg_dag *d, bg_param_checks *checks, bg_err *err) {
  int nb = g->nbonds;
  memset(E, 0, sizeof *E);
  E->g = g;
  E->d = d;
  E->checks = checks;
  E->err = err;
  E->e_memo = bg_malloc(((size_t)nb + 1) * sizeof(bg_ex));
  E->f_memo = bg_malloc(((size_t)nb + 1) * sizeof(bg_ex));
  E->e_busy = bg_calloc((size_t)nb + 1, 1);
  E->f_busy = bg_calloc((size_t)nb + 1, 1);
  E->modulus = bg_malloc(((size_t)g->nnodes + 1) * sizeof(bg_ex));
  E->zbond = bg_malloc(((size_t)nb + 1) * sizeof(int));
  E->znode = bg_malloc(((size_t)nb + 1) * sizeof(int));
  E->sig_memo = bg_malloc(((size_t)g->nsignals + 1) * sizeof(bg_ex));
  E->sig_busy = bg_calloc((size_t)g->nsignals + 1, 1);
  E->pval = bg_malloc(((size_t)g->nparams + 1) * sizeof(double));
  if (!d || !E->e_memo || !E->f_memo || !E->e_busy || !E->f_busy || !E->modulus || !E->zbond || !E->znode || !E->sig_memo ||
      !E->sig_busy || !E->pval)
    return E->status = bg_err_oom(err);
  for (int b = 0; b < nb; b++) E->e_memo[b] = E->f_memo[b] = BG_EX_NONE;
  for (int n = 0; n < g->nnodes; n++) E->modulus[n] = BG_EX_NONE;
  for (int k = 0; k < g->nsignals; k++) E->sig_memo[k] = BG_EX_NONE;
  for (int i = 0; i < g->nparams; i++) E->pval[i] = g->params[i].value;
  return 0;
}

void bg_eqn_end(bg_eqb *E) {
  bg_free(E->e_memo);
  bg_free(E->f_memo);
  bg_free(E->e_busy);
  bg_free(E->f_busy);
  bg_free(E->modulus);
  bg_free(E->zbond);
  bg_free(E->znode);
  bg_free(E->sig_memo);
  bg_free(E->sig_busy);
  bg_free(E->pval);
}
