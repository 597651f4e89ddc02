/*
** bg_sys.c -- the system of equations (see bg_sys.h).
**
** The build, in this order (node ids, and so the operand order of commutative nodes and the
** tapes' listings, follow it): unknowns on the bonds the causality stage chose arbitrarily and
** on the storage it left in derivative causality; the fields' symmetry; the state derivatives;
** the loops' residuals z - (flow through the loop); the power sums (stored energy, dissipated
** and source power); outputs, input defaults and initial values; the residuals of the reduced
** storage, z - d/dt(m f) or z - d/dt(c e), whose time derivative is taken along the state
** derivatives; then the unknowns are eliminated from res(z) = A z + c = 0, which is affine in
** z, by symbolic Gaussian elimination.
*/
#include "bg_sys.h"

#include "bg_eqn.h"
#include "bg_mem.h"

#include <stdio.h>
#include <string.h>

#define MAX_UNKNOWNS 256   /* the dense symbolic elimination grows as nz^3 */

/* d/dt of g(x, u, t) along the motion: sum_j dg/dx_j xdot_j + sum_i dg/du_i du_i/dt + dg/dt, with
** du_i/dt the time derivative of input i's own expression.  xdot and uex must be built. */
static bg_ex time_derivative(bg_eqb *E, bg_sys *S, bg_ex g) {
  bg_graph *G = E->g;
  bg_dag *d = E->d;
  bg_ex r = bg_dag_diff(d, g, BG_OP_TIME, 0);
  for (int j = 0; j < G->nx; j++)
    if (bg_dag_depends(d, g, BG_OP_STATE, j)) r = bg_dag_add(d, r, bg_dag_mul(d, bg_dag_diff(d, g, BG_OP_STATE, j), S->xdot[j]));
  for (int i = 0; i < G->ninputs; i++)
    if (bg_dag_depends(d, g, BG_OP_INPUT, i)) {
      /* the rate of the input's own expression: the input can no longer be replaced at run time */
      G->inputs[i].rate_used = 1;
      r = bg_dag_add(d, r, bg_dag_mul(d, bg_dag_diff(d, g, BG_OP_INPUT, i), bg_dag_diff(d, S->uex[i], BG_OP_TIME, 0)));
    }
  return r;
}

/* The residual of the unknown of element n in derivative causality (bond b):
**   inertia:    z = e_el = d/dt (m f_el),             f_el = sigma f set by the graph;
**   compliance: z = f = sigma f_el = sigma d/dt q,    q = c e or e / k, e set by the graph. */
static bg_ex deriv_residual(bg_eqb *E, bg_sys *S, int k, int n, int b) {
  bg_dag *d = E->d;
  bg_node_t *nd = &E->g->nodes[n];
  double s = bg_eqn_sigma(E->g, b, n, 1);
  bg_ex g, par = bg_eqn_law(E, n, 0, BG_EX_NONE);
  if (nd->kind == BG_E_I) g = bg_dag_mul(d, par, bg_eqn_sgn(E, s, bg_eqn_flow(E, b)));
  else if (nd->law == 'c') g = bg_dag_mul(d, par, bg_eqn_effort(E, b));
  else g = bg_dag_div(d, bg_eqn_effort(E, b), par);
  if (E->status) return BG_EX_NONE;
  if (bg_dag_depends(d, g, BG_OP_UNKNOWN, -1)) {
    char who[400];
    snprintf(who, sizeof who, "%s '%s'", bg_ekind_synopsis(nd->kind), nd->name);
    bg_eqn_fail(E, BG_EDERIV, &nd->loc,
                "%s is in derivative causality and its %s depends on an algebraic unknown (an algebraic loop or another "
                "element in derivative causality): the engine cannot reduce it; merge it with the storage it is rigidly "
                "tied to, or add a compliance/inertia between them",
                who, nd->kind == BG_E_I ? "momentum" : "displacement");
    return BG_EX_NONE;
  }
  bg_ex rate = time_derivative(E, S, g);
  return bg_dag_sub(d, bg_dag_leaf(d, BG_OP_UNKNOWN, k), nd->kind == BG_E_I ? rate : bg_eqn_sgn(E, s, rate));
}

/* Unknowns on arbitrarily chosen bonds (their flow) and, after the fields' check, for storage in
** derivative causality: the effort it sets (I) or its flow (C). */
static int unknowns(bg_eqb *E) {
  bg_graph *g = E->g;
  bg_dag *d = E->d;
  for (int b = 0; b < g->nbonds; b++) {
    if (g->bonds[b].loop_var < 0) continue;
    g->bonds[b].loop_var = E->nz;
    E->zbond[E->nz] = b;
    E->znode[E->nz] = -1;
    E->f_memo[b] = bg_dag_leaf(d, BG_OP_UNKNOWN, E->nz);
    E->nz++;
  }
  if (bg_eqn_fields(E)) return E->status;
  for (int n = 0; n < g->nnodes && !E->status; n++) {
    bg_node_t *nd = &g->nodes[n];
    if (!nd->derivative) continue;
    if (!bg_storage_reducible(nd)) {
      bg_eqn_deriv_refused(E, n);
      break;
    }
    int b = bg_ports(nd)[0];
    E->zbond[E->nz] = b;
    E->znode[E->nz] = n;
    if (nd->kind == BG_E_I) E->e_memo[b] = bg_dag_leaf(d, BG_OP_UNKNOWN, E->nz);
    else E->f_memo[b] = bg_dag_leaf(d, BG_OP_UNKNOWN, E->nz);
    E->nz++;
  }
  return E->status;
}

/* The state derivatives, then the loops' residuals z - (flow computed through the loop). */
static void derivatives(bg_eqb *E, bg_sys *S, bg_ex *res) {
  bg_graph *g = E->g;
  bg_dag *d = E->d;
  for (int k = 0; k < g->nx && !E->status; k++) {
    int n = g->xnode[k];
    bg_node_t *nd = &g->nodes[n];
    int port = g->xport[k] ? g->xport[k] : 1;
    int b = bg_ports(nd)[port - 1];
    if (nd->kind == BG_E_I || nd->kind == BG_E_IF) S->xdot[k] = bg_eqn_effort(E, b);
    else S->xdot[k] = bg_eqn_sgn(E, bg_eqn_sigma(g, b, n, port), bg_eqn_flow(E, b));
  }
  for (int k = 0; k < E->nz && !E->status; k++) {
    if (E->znode[k] >= 0) continue;
    int b = E->zbond[k];
    bg_bond *bd = &g->bonds[b];
    int n = bd->eside == BG_CAUSE_TAIL ? bd->head : bd->tail;
    res[k] = bg_dag_sub(d, bg_dag_leaf(d, BG_OP_UNKNOWN, k), bg_eqn_flow_by(E, n, b));
  }
}

/* Add the stored energy of storage element n to *stored (closed form for the linear laws); 0
** when it has none.  (The constants are made where they are used: node ids follow the order of
** construction.) */
static int stored_energy(bg_eqb *E, int n, bg_ex *stored) {
  bg_dag *d = E->d;
  bg_node_t *nd = &E->g->nodes[n];
  if (nd->kind == BG_E_I) {
    if (nd->derivative) {   /* m f^2 / 2, f set by the graph */
      bg_ex f = bg_eqn_flow(E, bg_ports(nd)[0]);
      *stored = bg_dag_add(d, *stored, bg_dag_mul(d, bg_dag_const(d, 0.5), bg_dag_mul(d, bg_eqn_law(E, n, 0, BG_EX_NONE), bg_dag_mul(d, f, f))));
      return 1;
    }
    bg_ex p = bg_dag_leaf(d, BG_OP_STATE, nd->state0);
    if (nd->law == 'E') {
      *stored = bg_dag_add(d, *stored, bg_eqn_energy(E, n));
      return 1;
    }
    if (nd->law != 'm') return 0;
    *stored = bg_dag_add(d, *stored, bg_dag_div(d, bg_dag_mul(d, p, p), bg_dag_mul(d, bg_dag_const(d, 2), bg_eqn_law(E, n, 0, BG_EX_NONE))));
    return 1;
  }
  if (nd->kind == BG_E_C) {
    if (nd->derivative) {   /* c e^2 / 2 = e^2 / (2 k), e set by the graph */
      bg_ex e = bg_eqn_effort(E, bg_ports(nd)[0]);
      bg_ex ee = bg_dag_mul(d, bg_dag_const(d, 0.5), bg_dag_mul(d, e, e));
      bg_ex par = bg_eqn_law(E, n, 0, BG_EX_NONE);
      *stored = bg_dag_add(d, *stored, nd->law == 'c' ? bg_dag_mul(d, ee, par) : bg_dag_div(d, ee, par));
      return 1;
    }
    bg_ex q = bg_dag_leaf(d, BG_OP_STATE, nd->state0);
    bg_ex qq = bg_dag_mul(d, bg_dag_const(d, 0.5), bg_dag_mul(d, q, q));
    if (nd->law == 'k') *stored = bg_dag_add(d, *stored, bg_dag_mul(d, qq, bg_eqn_law(E, n, 0, BG_EX_NONE)));
    else if (nd->law == 'c') *stored = bg_dag_add(d, *stored, bg_dag_div(d, qq, bg_eqn_law(E, n, 0, BG_EX_NONE)));
    else if (nd->law == 'E') *stored = bg_dag_add(d, *stored, bg_eqn_energy(E, n));
    else return 0;
    return 1;
  }
  if (nd->law == 'E') {   /* a C-field given by its energy */
    *stored = bg_dag_add(d, *stored, bg_eqn_energy(E, n));
    return 1;
  }
  /* fields: 1/2 x^T K x = 1/2 sum_k x_k e_k (C-field), 1/2 sum_k p_k f_k (I-field) */
  for (int j = 0; j < nd->n; j++) {
    int b = bg_ports(nd)[j];
    bg_ex x = bg_dag_leaf(d, BG_OP_STATE, nd->state0 + j);
    bg_ex v = nd->kind == BG_E_CF ? bg_eqn_effort_by(E, n, b) : bg_eqn_ifield_flow(E, n, j + 1);
    *stored = bg_dag_add(d, *stored, bg_dag_mul(d, bg_dag_const(d, 0.5), bg_dag_mul(d, x, v)));
  }
  return 1;
}

/* Power bookkeeping: stored energy, power dissipated in resistors and R-fields, net power of the
** sources. */
static void power_sums(bg_eqb *E, bg_sys *S) {
  bg_graph *g = E->g;
  bg_dag *d = E->d;
  bg_ex stored = bg_dag_const(d, 0), pd = bg_dag_const(d, 0), ps = bg_dag_const(d, 0);
  int linear = 1;
  for (int n = 0; n < g->nnodes && !E->status; n++) {
    bg_node_t *nd = &g->nodes[n];
    switch (nd->kind) {
      case BG_E_R: case BG_E_RF:
        for (int j = 0; j < nd->n; j++) {
          int b = bg_ports(nd)[j];
          pd = bg_dag_add(d, pd, bg_dag_mul(d, bg_eqn_effort(E, b), bg_eqn_sgn(E, bg_eqn_sigma(g, b, n, j + 1), bg_eqn_flow(E, b))));
        }
        break;
      case BG_E_SE: case BG_E_SF: case BG_E_MSE: case BG_E_MSF: {
        int b = bg_ports(nd)[0];
        ps = bg_dag_add(d, ps, bg_dag_mul(d, bg_eqn_effort(E, b), bg_eqn_sgn(E, bg_eqn_sigma(g, b, n, 1), bg_eqn_flow(E, b))));
        break;
      }
      case BG_E_I: case BG_E_C: case BG_E_CF: case BG_E_IF:
        if (!stored_energy(E, n, &stored)) linear = 0;
        break;
      default: break;
    }
  }
  S->linear_energy = linear;
  S->e_stored = stored;
  S->p_diss = pd;
  S->p_src = ps;
}

/* Outputs (converted to their display unit), input defaults (to SI) and initial values. */
static void values(bg_eqb *E, bg_sys *S) {
  bg_graph *g = E->g;
  bg_dag *d = E->d;
  char what[300];
  for (int i = 0; i < g->noutputs && !E->status; i++) {
    bg_output *o = &g->outputs[i];
    snprintf(what, sizeof what, "output '%s'", o->name);
    bg_ex y = bg_eqn_convert(E, o->ax, o->scope, BG_CONV_SIGNAL, what);
    if (o->factor != 1 || o->offset != 0)
      y = bg_dag_div(d, bg_dag_sub(d, y, bg_dag_const(d, o->offset)), bg_dag_const(d, o->factor));
    S->yex[i] = y;
  }
  for (int i = 0; i < g->ninputs && !E->status; i++) {
    bg_input *u = &g->inputs[i];
    snprintf(what, sizeof what, "input '%s'", u->name);
    bg_ex v = bg_eqn_convert(E, u->ax, u->scope, BG_CONV_TIME, what);
    if (u->factor != 1 || u->offset != 0) v = bg_dag_add(d, bg_dag_mul(d, v, bg_dag_const(d, u->factor)), bg_dag_const(d, u->offset));
    S->uex[i] = v;
  }
  for (int k = 0; k < g->nx && !E->status; k++) {
    bg_node_t *nd = &g->nodes[g->xnode[k]];
    S->x0ex[k] = bg_dag_const(d, 0);
    int port = g->xport[k];   /* a field's state: its own init */
    const bg_init *in = port ? (nd->init_field ? &nd->init_field[port - 1] : NULL) : NULL;
    bg_ax *ax = port ? (in ? in->ax : NULL) : nd->init_ax;
    if (ax) {
      if (port) snprintf(what, sizeof what, "the initial value of '%s.%d'", nd->name, port);
      else snprintf(what, sizeof what, "the initial value of '%s'", nd->name);
      S->x0ex[k] = bg_eqn_convert(E, ax, port ? in->scope : nd->init_scope, BG_CONV_PARAM, what);
    }
  }
}

/* res(z) = A z + c = 0, affine in the unknowns: solve it and put z into every expression. */
static int eliminate(bg_eqb *E, bg_sys *S, bg_ex *res) {
  bg_graph *g = E->g;
  bg_dag *d = E->d;
  int nz = E->nz;
  bg_ex *A = bg_malloc((size_t)nz * (size_t)nz * sizeof(bg_ex));
  bg_ex *c = bg_malloc((size_t)nz * sizeof(bg_ex));
  bg_ex *zero = bg_malloc((size_t)nz * sizeof(bg_ex));
  if (!A || !c || !zero) {
    bg_free(A); bg_free(c); bg_free(zero);
    return bg_eqn_fail(E, BG_ENOMEM, NULL, "out of memory%s", "");
  }
  for (int j = 0; j < nz; j++) zero[j] = bg_dag_const(d, 0);
  for (int i = 0; i < nz && !E->status; i++) {
    c[i] = bg_dag_neg(d, bg_dag_subst(d, res[i], BG_OP_UNKNOWN, nz, zero));
    for (int j = 0; j < nz; j++) {
      A[i * nz + j] = bg_dag_diff(d, res[i], BG_OP_UNKNOWN, j);
      if (bg_dag_depends(d, A[i * nz + j], BG_OP_UNKNOWN, -1) && E->znode[i] >= 0) {
        bg_node_t *nd = &g->nodes[E->znode[i]];
        bg_eqn_fail(E, BG_EDERIV, &nd->loc, "%s '%s' is in derivative causality and the rate of its state depends "
                    "nonlinearly on the efforts and flows the reduction solves for: merge it with the storage it is rigidly "
                    "tied to, or add a compliance/inertia between them", bg_ekind_synopsis(nd->kind), nd->name);
      } else if (bg_dag_depends(d, A[i * nz + j], BG_OP_UNKNOWN, -1)) {
        bg_bond *bd = &g->bonds[E->zbond[i]];
        char buf[600];
        snprintf(buf, sizeof buf, "%s -> %s", g->nodes[bd->tail].name, g->nodes[bd->head].name);
        bg_eqn_fail(E, BG_ELOOP, &bd->loc, "nonlinear algebraic loop through bond %s%s: the engine solves linear loops only", buf, "");
      }
    }
  }
  if (!E->status) bg_eqn_solve(E, A, c, nz, &g->bonds[E->zbond[0]].loc, "the algebraic loop");
  if (!E->status) {
    for (int k = 0; k < g->nx; k++) S->xdot[k] = bg_dag_subst(d, S->xdot[k], BG_OP_UNKNOWN, nz, c);
    for (int i = 0; i < g->noutputs; i++) S->yex[i] = bg_dag_subst(d, S->yex[i], BG_OP_UNKNOWN, nz, c);
    S->p_diss = bg_dag_subst(d, S->p_diss, BG_OP_UNKNOWN, nz, c);
    S->p_src = bg_dag_subst(d, S->p_src, BG_OP_UNKNOWN, nz, c);
    S->e_stored = bg_dag_subst(d, S->e_stored, BG_OP_UNKNOWN, nz, c);
  }
  bg_free(A); bg_free(c); bg_free(zero);
  return E->status;
}

int bg_sys_build(bg_sys *S, bg_graph *g, bg_param_checks *checks, bg_err *err) {
  int nb = g->nbonds, nx = g->nx;
  S->dag = bg_dag_new();
  /* about three nodes a bond, and half as many again when the model hoists parameter-only
  ** subexpressions: reserving them spares the table's rehashing */
  if (S->dag && nb > 1000 && nb < (1 << 24)) (void)bg_dag_reserve(S->dag, 5 * nb);
  bg_eqb E0, *E = &E0;
  int rc = bg_eqn_begin(E, g, S->dag, checks, err);
  S->xdot = bg_malloc(((size_t)nx + 1) * sizeof(bg_ex));
  S->x0ex = bg_malloc(((size_t)nx + 1) * sizeof(bg_ex));
  S->yex = bg_malloc(((size_t)g->noutputs + 1) * sizeof(bg_ex));
  S->uex = bg_malloc(((size_t)g->ninputs + 1) * sizeof(bg_ex));
  bg_ex *res = bg_malloc(((size_t)nb + 1) * sizeof(bg_ex));
  if (!rc && (!S->xdot || !S->x0ex || !S->yex || !S->uex || !res)) rc = bg_err_oom(err);
  if (!rc && !unknowns(E)) {
    derivatives(E, S, res);
    power_sums(E, S);
    values(E, S);
    /* residuals of the storage in derivative causality: they need the state derivatives and the
    ** inputs' expressions, built above */
    for (int k = 0; k < E->nz && !E->status; k++)
      if (E->znode[k] >= 0) res[k] = deriv_residual(E, S, k, E->znode[k], E->zbond[k]);
    if (!E->status && E->nz > MAX_UNKNOWNS)
      bg_eqn_fail(E, BG_ELOOP, &g->bonds[E->zbond[0]].loc,
                  "%d algebraic unknowns (loops and storage in derivative causality): more than the %d the engine "
                  "eliminates; add storage elements to break the loops", E->nz, MAX_UNKNOWNS);
    if (!E->status && E->nz > 0) eliminate(E, S, res);
    S->nz = E->nz;
    if (!E->status && bg_dag_failed(S->dag)) bg_eqn_fail(E, BG_ENOMEM, NULL, "out of memory%s", "");
  }
  if (!rc) rc = E->status;
  bg_eqn_end(E);
  bg_free(res);
  return rc;
}

void bg_sys_free(bg_sys *S) {
  bg_dag_free(S->dag);
  bg_free(S->xdot);
  bg_free(S->yex);
  bg_free(S->uex);
  bg_free(S->x0ex);
  memset(S, 0, sizeof *S);
}
