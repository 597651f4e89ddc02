/*
** bg_causal.c -- causality: the sequential causality assignment procedure (SCAP).
**
** Works on the flat graph's bonds, setting bond->eside (which end sets the effort):
**   1. each source gets its required causality, then propagates;
**   2. each storage element (I, C, fields) gets preferred integral causality, then propagates;
**      one already fixed the other way is in derivative causality: with a linear law (I m = ...,
**      C k = ... or c = ...) the equation builder reduces it (no state: its momentum m f or
**      displacement c e follows the rest of the graph), a nonlinear one is refused;
**   3. each remaining R gets an arbitrary (resistance) causality, then propagates: it marks an
**      algebraic loop, whose flow becomes an algebraic unknown of the equation builder;
**   4. bonds left (junction structures alone) are chosen arbitrarily, likewise unknowns.
** Propagation applies the junction, TF and GY rules from a work list until nothing changes.
** Problems (conflicts, derivative causality) are collected, not stopped at, so `bg check` can
** report all of them; bg_causal_assign() returns the worst status.
*/
#include "bg_causal.h"

#include "bg_mem.h"

#include <stdarg.h>
#include <stdio.h>
#include <string.h>

/* Does node n set the effort on bond b? */
static int sets_effort(const bg_bond *b, int n) {
  return (b->eside == BG_CAUSE_TAIL && b->tail == n) || (b->eside == BG_CAUSE_HEAD && b->head == n);
}
static int receives_effort(const bg_bond *b, int n) { return b->eside != BG_CAUSE_NONE && !sets_effort(b, n); }
static bg_cause side_of(const bg_bond *b, int n) { return b->tail == n ? BG_CAUSE_TAIL : BG_CAUSE_HEAD; }
static int other_end(const bg_bond *b, int n) { return b->tail == n ? b->head : b->tail; }

typedef struct {
  bg_graph *g;
  int *queue;
  int nq, capq;
  char *inq;
} scap;

static int add_problem(bg_graph *g, int kind, int node, int bond, const char *fmt, ...) BG_PRINTF(5, 6);
static int add_problem(bg_graph *g, int kind, int node, int bond, const char *fmt, ...) {
  for (int i = 0; i < g->nproblems; i++)
    if (g->problems[i].kind == kind && g->problems[i].node == node) return 0;   /* once per node */
  if (bg_mem_grow((void **)&g->problems, &g->capproblems, g->nproblems + 1, sizeof *g->problems)) return BG_ENOMEM;
  char buf[1024];
  va_list ap;
  va_start(ap, fmt);
  vsnprintf(buf, sizeof buf, fmt, ap);
  va_end(ap);
  bg_problem *p = &g->problems[g->nproblems];
  p->kind = kind;
  p->node = node;
  p->bond = bond;
  p->text = bg_strdup(buf);
  if (!p->text) return BG_ENOMEM;
  g->nproblems++;
  return 0;
}

static int push(scap *S, int n) {
  if (S->inq[n]) return 0;
  if (bg_mem_grow((void **)&S->queue, &S->capq, S->nq + 1, sizeof(int))) return BG_ENOMEM;
  S->queue[S->nq++] = n;
  S->inq[n] = 1;
  return 0;
}

/* Assign bond b so that node n sets (want = 1) or receives (want = 0) its effort.
** Returns 1 if it was already assigned the other way (a clash), 0 otherwise. */
static int assign(scap *S, int b, int n, int want, int *rc) {
  bg_bond *bd = &S->g->bonds[b];
  bg_cause c = want ? side_of(bd, n) : side_of(bd, other_end(bd, n));
  if (bd->eside == c) return 0;
  if (bd->eside != BG_CAUSE_NONE) return 1;
  bd->eside = c;
  if ((*rc = push(S, bd->tail)) || (*rc = push(S, bd->head))) return 0;
  return 0;
}

static void bond_desc(const bg_graph *g, int b, char *buf, size_t n) {
  const bg_bond *bd = &g->bonds[b];
  snprintf(buf, n, "%s -> %s", g->nodes[bd->tail].name, g->nodes[bd->head].name);
}

/* Apply the constraint of node n to its bonds. */
static int propagate_node(scap *S, int n) {
  bg_graph *g = S->g;
  bg_node_t *nd = &g->nodes[n];
  int rc = 0;
  if (nd->kind == BG_E_J0 || nd->kind == BG_E_J1) {
    /* 0: exactly one bond brings the effort in; 1: exactly one bond brings the flow in,
    ** i.e. has its effort set by the junction. */
    int zero = nd->kind == BG_E_J0;
    const int *jb = bg_jbonds(nd);
    int nspecial = 0, nfree = 0, free_b = -1, first = -1, second = -1;
    for (int k = 0; k < nd->njb; k++) {
      bg_bond *bd = &g->bonds[jb[k]];
      if (bd->eside == BG_CAUSE_NONE) {
        nfree++;
        free_b = jb[k];
      } else if (zero ? receives_effort(bd, n) : sets_effort(bd, n)) {
        if (nspecial == 0) first = jb[k];
        else if (nspecial == 1) second = jb[k];
        nspecial++;
      }
    }
    if (nspecial > 1) {
      char b1[256], b2[256];
      bond_desc(g, first, b1, sizeof b1);
      bond_desc(g, second, b2, sizeof b2);
      g->bonds[second].conflict = 1;
      return add_problem(g, 0, n, second,
                         "causal conflict at %s '%s': bonds %s and %s both set its %s", bg_ekind_synopsis(nd->kind),
                         nd->name, b1, b2, zero ? "effort" : "flow");
    }
    if (nspecial == 1) {
      for (int k = 0; k < nd->njb && !rc; k++) {
        int b = jb[k];
        if (g->bonds[b].eside == BG_CAUSE_NONE) assign(S, b, n, zero ? 1 : 0, &rc);
      }
    } else if (nfree == 1) {
      assign(S, free_b, n, zero ? 0 : 1, &rc);
    } else if (nfree == 0 && nd->njb > 0) {
      return add_problem(g, 0, n, jb[0], "causal conflict at %s '%s': no bond sets its %s",
                         bg_ekind_synopsis(nd->kind), nd->name, zero ? "effort" : "flow");
    }
    return rc;
  }
  if (nd->kind == BG_E_TF || nd->kind == BG_E_MTF || nd->kind == BG_E_GY || nd->kind == BG_E_MGY) {
    int gy = nd->kind == BG_E_GY || nd->kind == BG_E_MGY;
    int b1 = bg_ports(nd)[0], b2 = bg_ports(nd)[1];
    bg_bond *p1 = &g->bonds[b1], *p2 = &g->bonds[b2];
    if (p1->eside == BG_CAUSE_NONE && p2->eside == BG_CAUSE_NONE) return 0;
    int s1 = p1->eside != BG_CAUSE_NONE ? sets_effort(p1, n) : -1;
    int s2 = p2->eside != BG_CAUSE_NONE ? sets_effort(p2, n) : -1;
    /* TF: sets effort on exactly one port; GY: on both or neither */
    if (s1 >= 0 && s2 >= 0) {
      if ((gy && s1 != s2) || (!gy && s1 == s2)) {
        p2->conflict = 1;
        return add_problem(g, 0, n, b2, "causal conflict at %s '%s': its two ports cannot both %s", bg_ekind_synopsis(nd->kind),
                           nd->name, gy ? "take opposite causalities" : (s1 ? "set the effort" : "receive the effort"));
      }
      return 0;
    }
    if (s1 >= 0) assign(S, b2, n, gy ? s1 : !s1, &rc);
    else assign(S, b1, n, gy ? s2 : !s2, &rc);
    return rc;
  }
  return 0;
}

static int drain(scap *S) {
  int rc = 0;
  while (S->nq > 0 && !rc) {
    int n = S->queue[--S->nq];
    S->inq[n] = 0;
    rc = propagate_node(S, n);
  }
  return rc;
}

/* 1. every source gets its required causality */
static int sources(scap *S) {
  bg_graph *g = S->g;
  int rc = 0;
  for (int i = 0; i < g->nnodes && !rc; i++) {
    bg_node_t *nd = &g->nodes[i];
    int e = nd->kind == BG_E_SE || nd->kind == BG_E_MSE;
    int f = nd->kind == BG_E_SF || nd->kind == BG_E_MSF;
    if (!e && !f) continue;
    int b = bg_ports(nd)[0];
    if (assign(S, b, i, e, &rc)) {
      char bd[256];
      bond_desc(g, b, bd, sizeof bd);
      g->bonds[b].conflict = 1;
      rc = add_problem(g, 0, i, b, "causal conflict: %s '%s' cannot set the %s on bond %s, which another source already sets",
                       bg_ekind_synopsis(nd->kind), nd->name, e ? "effort" : "flow", bd);
    }
    if (!rc) rc = drain(S);
  }
  return rc;
}

/* 2. every storage element gets preferred integral causality; one already fixed the other way is
** in derivative causality (a note when the equation builder reduces it, else a problem) */
static int storage(scap *S) {
  bg_graph *g = S->g;
  int rc = 0;
  for (int i = 0; i < g->nnodes && !rc; i++) {
    bg_node_t *nd = &g->nodes[i];
    int want;   /* 1: the element sets the effort */
    if (nd->kind == BG_E_I || nd->kind == BG_E_IF) want = 0;
    else if (nd->kind == BG_E_C || nd->kind == BG_E_CF) want = 1;
    else continue;
    for (int k = 0; k < nd->n && !rc; k++) {
      int b = bg_ports(nd)[k];
      if (assign(S, b, i, want, &rc)) {
        nd->derivative = 1;
        char bd[256];
        bond_desc(g, b, bd, sizeof bd);
        if (bg_storage_reducible(nd))
          rc = add_problem(g, 1, i, b,
                           "%s '%s' is in derivative causality (bond %s): reduced, it has no state (its %s is %s, "
                           "%s set by the rest of the graph; its %s is the rate of that)",
                           bg_ekind_synopsis(nd->kind), nd->name, bd, want ? "displacement" : "momentum",
                           want ? (nd->law == 'c' ? "c*e" : "e/k") : "m*f", want ? "e" : "f", want ? "flow" : "effort");
        else
          rc = add_problem(g, 1, i, b,
                           "%s '%s' is in derivative causality (bond %s): its %s is fixed by the rest of the graph, so "
                           "it stores no independent state; merge it with the storage it is rigidly tied to, or add a "
                           "compliance/inertia between them (only a linear law, m = ..., k = ... or c = ..., is reduced)",
                           bg_ekind_synopsis(nd->kind), nd->name, bd, want ? "displacement" : "momentum");
      }
      if (!rc) rc = drain(S);
    }
  }
  return rc;
}

/* 3. resistors left open get arbitrary resistance causality (an algebraic loop), 4. so do bonds
** left (junction structures alone); then every junction and two-port is checked once more
** (catches conflicts not met while propagating) */
static int arbitrary(scap *S) {
  bg_graph *g = S->g;
  int rc = 0;
  for (int i = 0; i < g->nnodes && !rc; i++) {
    bg_node_t *nd = &g->nodes[i];
    if (nd->kind != BG_E_R && nd->kind != BG_E_RF) continue;
    for (int k = 0; k < nd->n && !rc; k++) {
      int b = bg_ports(nd)[k];
      if (g->bonds[b].eside != BG_CAUSE_NONE) continue;
      assign(S, b, i, 1, &rc);
      nd->arbitrary = 1;
      g->bonds[b].loop_var = 1;   /* numbered by the equation builder */
      if (!rc) rc = drain(S);
    }
  }
  for (int b = 0; b < g->nbonds && !rc; b++) {
    if (g->bonds[b].eside != BG_CAUSE_NONE) continue;
    assign(S, b, g->bonds[b].tail, 1, &rc);
    g->bonds[b].loop_var = 1;
    if (!rc) rc = drain(S);
  }
  for (int i = 0; i < g->nnodes && !rc; i++) rc = propagate_node(S, i);
  return rc;
}

/* The state table: one state per I or C in integral causality, n per field, in node order. */
static int number_states(bg_graph *g, bg_err *err) {
  int nx = 0;
  for (int i = 0; i < g->nnodes; i++) {
    bg_node_t *nd = &g->nodes[i];
    if (nd->derivative) continue;
    if (nd->kind == BG_E_I || nd->kind == BG_E_C) nx += 1;
    else if (nd->kind == BG_E_CF || nd->kind == BG_E_IF) nx += nd->n;
  }
  g->xname = bg_calloc((size_t)nx + 1, sizeof *g->xname);
  g->xnode = bg_calloc((size_t)nx + 1, sizeof(int));
  g->xport = bg_calloc((size_t)nx + 1, sizeof(int));
  if (!g->xname || !g->xnode || !g->xport) return bg_err_oom(err);
  int k = 0;
  for (int i = 0; i < g->nnodes; i++) {
    bg_node_t *nd = &g->nodes[i];
    if (nd->derivative) continue;
    int isp = nd->kind == BG_E_I || nd->kind == BG_E_IF;
    int cnt = (nd->kind == BG_E_I || nd->kind == BG_E_C) ? 1 : (nd->kind == BG_E_CF || nd->kind == BG_E_IF) ? nd->n : 0;
    if (!cnt) continue;
    nd->state0 = k;
    for (int j = 0; j < cnt; j++) {
      size_t len = strlen(nd->name);
      char *nm = bg_arena_alloc(&g->names, len + 16); /* "p_" NAME ".PORT" */
      if (nm) {
        nm[0] = isp ? 'p' : 'q';
        nm[1] = '_';
        memcpy(nm + 2, nd->name, len + 1);
        if (!(cnt == 1 && (nd->kind == BG_E_I || nd->kind == BG_E_C))) snprintf(nm + 2 + len, 14, ".%d", j + 1);
      }
      g->xname[k] = nm;
      if (!g->xname[k]) return bg_err_oom(err);
      g->xnode[k] = i;
      g->xport[k] = cnt == 1 && (nd->kind == BG_E_I || nd->kind == BG_E_C) ? 0 : j + 1;
      k++;
    }
  }
  g->nx = nx;
  return 0;
}

int bg_causal_assign(bg_graph *g, bg_err *err) {
  scap S = {0};
  S.g = g;
  S.inq = bg_calloc((size_t)g->nnodes + 1, 1);
  if (!S.inq) return bg_err_oom(err);
  int rc = sources(&S);
  if (!rc) rc = storage(&S);
  if (!rc) rc = arbitrary(&S);
  bg_free(S.queue);
  bg_free(S.inq);
  if (rc) return bg_err_oom(err);
  g->causal_done = 1;
  if ((rc = number_states(g, err))) return rc;
  int worst = 0;
  for (int i = 0; i < g->nproblems; i++) {
    bg_problem *p = &g->problems[i];
    if (p->kind == 1 && bg_storage_reducible(&g->nodes[p->node])) continue;   /* a note, not an error */
    int st = p->kind == 0 ? BG_ECAUSAL : p->kind == 1 ? BG_EDERIV : BG_ELOOP;
    if (!worst) worst = bg_err_set(err, st, &g->nodes[p->node].loc, "%s", p->text);
  }
  return worst;
}
