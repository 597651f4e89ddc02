/*
** bg_graph.c -- the elaborator: statements -> the flat bond graph.
**
** Walks the top-level statements and, for every `use`, the subsystem's statements in a child
** scope, declaring parameters, inputs, outputs, nodes (elements and junctions) and instances as
** symbols of their scope, then resolves bonds and ports.  The result is flat: nodes and bonds
** in arrays on the graph, names flattened with dots ("front.mus").  Each scope indexes its
** symbols by name in a bg_map.  Expressions stay as trees
** tied to their scope; the equation builder resolves them once causality is known.
** Parameters, inputs and signals a subsystem uses without declaring are found by climbing to
** the instantiating scopes (dynamic scope), so one set of top-level parameters serves a vehicle.
*/
#include "bg_graph.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef struct {
  bg_graph *g;
  const bg_subsys_table *subs;
  bg_units_ref *units;
  bg_err *err;
} elab;

static int oom(elab *m) { return bg_err_oom(m->err); }

/* ---- scopes ----------------------------------------------------------------------------- */

static bg_scope *scope_new(elab *m, bg_scope *parent, const char *inst, bg_subsys *def) {
  bg_scope *s = bg_calloc(1, sizeof *s);
  if (!s) return NULL;
  size_t n = parent ? strlen(parent->prefix) + strlen(inst) + 2 : 1;
  s->prefix = bg_malloc(n);
  if (!s->prefix) {
    bg_free(s);
    return NULL;
  }
  if (parent) snprintf(s->prefix, n, "%s%s.", parent->prefix, inst);
  else s->prefix[0] = 0;
  s->parent = parent;
  s->def = def;
  s->next_alloc = m->g->scopes;
  m->g->scopes = s;
  return s;
}

static const char *symkind_text(bg_sym_kind k) {
  static const char *t[] = {"parameter", "input", "output", "node", "bond", "instance", "signal"};
  return t[k];
}

typedef struct {
  const bg_scope *s;
  const char *name;
  size_t len;
} sym_key;

static int sym_eq(const void *ctx, int val) {
  const sym_key *k = ctx;
  const char *y = k->s->syms[val].name;
  return strncmp(y, k->name, k->len) == 0 && y[k->len] == 0;
}

static bg_sym *local(bg_scope *s, const char *name, size_t len) {
  sym_key k = {s, name, len};
  int i = bg_map_find(&s->index, bg_hash_str(name, len), sym_eq, &k);
  return i < 0 ? NULL : &s->syms[i];
}

static int declare(elab *m, bg_scope *s, const char *name, bg_sym_kind kind, int index, bg_scope *inst,
                   const bg_loc *loc) {
  size_t len = strlen(name);
  bg_sym *old = local(s, name, len);
  if (old)
    return bg_err_set(m->err, BG_ENAME, loc, "duplicate name '%s': already a %s in this %s", name, symkind_text(old->kind),
                    s->def ? "subsystem" : "model");
  if (bg_mem_grow((void **)&s->syms, &s->capsyms, s->nsyms + 1, sizeof *s->syms)) return oom(m);
  bg_sym *y = &s->syms[s->nsyms];
  y->name = bg_arena_strndup(&m->g->names, name, len);
  if (!y->name) return oom(m);
  y->kind = kind;
  y->index = index;
  y->scope = inst;
  if (bg_map_add(&s->index, bg_hash_str(name, len), s->nsyms)) return oom(m);
  s->nsyms++;
  return 0;
}

/* Look a (possibly dotted) name up.  climb: parameters, inputs and signals may be found in enclosing
** scopes.  Returns 0 and *out, or -1. */
int bg_graph_lookup(bg_scope *s, const char *name, bg_sym **out, int climb) {
  const char *dot = strchr(name, '.');
  if (!dot) {
    for (bg_scope *c = s; c; c = c->parent) {
      bg_sym *y = local(c, name, strlen(name));
      if (y && (c == s || y->kind == BG_SYM_PARAM || y->kind == BG_SYM_INPUT || y->kind == BG_SYM_SIGNAL)) {
        *out = y;
        return 0;
      }
      if (!climb) break;
    }
    return -1;
  }
  bg_sym *y = local(s, name, (size_t)(dot - name));
  if (!y || y->kind != BG_SYM_SCOPE) return -1;
  return bg_graph_lookup(y->scope, dot + 1, out, 0);
}

static char *flat_name(elab *m, bg_scope *s, const char *name) {
  size_t np = strlen(s->prefix), nn = strlen(name);
  char *r = bg_arena_alloc(&m->g->names, np + nn + 1);
  if (r) {
    memcpy(r, s->prefix, np);
    memcpy(r + np, name, nn + 1);
  }
  return r;
}

/* ---- elaboration ---------------------------------------------------------------------------- */

static int add_node(elab *m, bg_scope *s, bg_stmt *st) {
  if (strchr(st->name, '.')) return bg_err_set(m->err, BG_ENAME, &st->name_loc, "element name '%s' cannot contain '.'", st->name);
  if (bg_mem_grow((void **)&m->g->nodes, &m->g->capnodes, m->g->nnodes + 1, sizeof *m->g->nodes)) return oom(m);
  bg_node_t *n = &m->g->nodes[m->g->nnodes];
  memset(n, 0, sizeof *n);
  n->kind = st->ekind;
  n->name = flat_name(m, s, st->name);
  if (!n->name) return oom(m);
  n->loc = st->name_loc;
  n->scope = s;
  n->law = st->law;
  if (bg_ekind_ports(st->ekind) == -2 && st->law != 'E') n->matrix = st->matrix;
  else n->law_ax = st->expr;
  n->state0 = -1;
  int ports = bg_ekind_ports(st->ekind);
  if (ports == -2) ports = st->n;
  if (ports < 0) ports = 0;
  n->n = ports;
  if (ports > BG_NODE_SMALL) {
    n->port_bond = bg_malloc((size_t)ports * sizeof(int));
    if (!n->port_bond) return oom(m);
  }
  int *pb = bg_ports(n);
  for (int k = 0; k < ports; k++) pb[k] = -1;
  m->g->nnodes++;
  return declare(m, s, st->name, BG_SYM_NODE, m->g->nnodes - 1, NULL, &st->name_loc);
}

/* Room for one more bond on junction nd: small[] first, then a block whose capacity is the
** power of two at or above njb (so it needs no field of its own). */
static int jbond_room(bg_node_t *nd) {
  int n = nd->njb;
  if (n < BG_NODE_SMALL || (n > BG_NODE_SMALL && (n & (n - 1)) != 0)) return 0;
  int *nb = bg_realloc(nd->jbonds, 2 * (size_t)n * sizeof(int));
  if (!nb) return BG_ENOMEM;
  if (!nd->jbonds) memcpy(nb, nd->small, (size_t)n * sizeof(int));
  nd->jbonds = nb;
  return 0;
}

static int add_param(elab *m, bg_scope *s, const char *name, bg_ax *ax, bg_scope *axscope, const char *unit,
                     const bg_loc *loc) {
  if (bg_mem_grow((void **)&m->g->params, &m->g->capparams, m->g->nparams + 1, sizeof *m->g->params)) return oom(m);
  bg_param *p = &m->g->params[m->g->nparams];
  memset(p, 0, sizeof *p);
  p->name = flat_name(m, s, name);
  if (!p->name) return oom(m);
  p->ax = ax;
  p->scope = axscope;
  p->unit = (char *)(unit ? unit : "");
  p->loc = *loc;
  p->factor = 1;
  m->g->nparams++;
  return declare(m, s, name, BG_SYM_PARAM, m->g->nparams - 1, NULL, loc);
}

static int unit_factor(elab *m, const char *unit, const bg_loc *loc, double *factor, double *offset) {
  *factor = 1;
  *offset = 0;
  if (!unit || !unit[0]) return 0;
  char err[256];
  double z, one;
  bg_units *u;
  int rc = bg_units_ref_get(m->units, &u, err, sizeof err);
  if (rc) return bg_err_set(m->err, rc, loc, "%s", err);
  if (bg_units_to_si(u, 0.0, unit, NULL, &z, err, sizeof err) || bg_units_to_si(u, 1.0, unit, NULL, &one, err, sizeof err))
    return bg_err_set(m->err, BG_EUNIT, loc, "bad unit '%s': %s", unit, err);
  *offset = z;
  *factor = one - z;
  return 0;
}

static int elab_scope(elab *m, bg_scope *s, bg_stmt *st, int n, bg_stmt *args_use, bg_scope *args_scope);
static int elab_init(elab *m, bg_scope *s, const bg_stmt *t);

/* param := 'param' NAME '=' expr [UNIT], its value replaced by the instance's argument if the
** `use` that instantiates the scope gives one. */
static int decl_param(elab *m, bg_scope *s, const bg_stmt *t, const bg_stmt *use, bg_scope *use_scope) {
  bg_ax *ax = t->expr;
  bg_scope *axs = s;
  const char *unit = t->unit;
  bg_loc loc = t->name_loc;
  if (use) {
    for (int k = 0; k < use->n; k++)
      if (strcmp(use->args[k].name, t->name) == 0) {
        ax = use->args[k].value;
        axs = use_scope;
        unit = "";
        loc = use->args[k].loc;
      }
  }
  int rc = add_param(m, s, t->name, ax, axs, unit, &loc);
  if (rc) return rc;
  bg_param *p = &m->g->params[m->g->nparams - 1];
  return unit_factor(m, p->unit, &t->unit_loc, &p->factor, &p->offset);
}

static int decl_input(elab *m, bg_scope *s, const bg_stmt *t) {
  if (bg_mem_grow((void **)&m->g->inputs, &m->g->capinputs, m->g->ninputs + 1, sizeof *m->g->inputs)) return oom(m);
  bg_input *u = &m->g->inputs[m->g->ninputs];
  memset(u, 0, sizeof *u);
  u->name = flat_name(m, s, t->name);
  if (!u->name) return oom(m);
  u->ax = t->expr;
  u->scope = s;
  u->unit = t->unit;
  u->loc = t->name_loc;
  m->g->ninputs++;
  int rc = unit_factor(m, t->unit, &t->unit_loc, &u->factor, &u->offset);
  return rc ? rc : declare(m, s, t->name, BG_SYM_INPUT, m->g->ninputs - 1, NULL, &t->name_loc);
}

static int decl_output(elab *m, bg_scope *s, const bg_stmt *t) {
  if (bg_mem_grow((void **)&m->g->outputs, &m->g->capoutputs, m->g->noutputs + 1, sizeof *m->g->outputs)) return oom(m);
  bg_output *o = &m->g->outputs[m->g->noutputs];
  memset(o, 0, sizeof *o);
  o->name = flat_name(m, s, t->name);
  if (!o->name) return oom(m);
  o->ax = t->expr;
  o->scope = s;
  o->unit = t->unit;
  o->loc = t->name_loc;
  m->g->noutputs++;
  int rc = unit_factor(m, t->unit, &t->unit_loc, &o->factor, &o->offset);
  return rc ? rc : declare(m, s, t->name, BG_SYM_OUTPUT, m->g->noutputs - 1, NULL, &t->name_loc);
}

/* signal := 'signal' NAME '=' expr: a named expression, converted in this scope once. */
static int decl_signal(elab *m, bg_scope *s, const bg_stmt *t) {
  if (strchr(t->name, '.')) return bg_err_set(m->err, BG_ENAME, &t->name_loc, "signal name '%s' cannot contain '.'", t->name);
  if (bg_mem_grow((void **)&m->g->signals, &m->g->capsignals, m->g->nsignals + 1, sizeof *m->g->signals)) return oom(m);
  bg_signal *y = &m->g->signals[m->g->nsignals];
  y->name = flat_name(m, s, t->name);
  if (!y->name) return oom(m);
  y->ax = t->expr;
  y->scope = s;
  y->loc = t->name_loc;
  m->g->nsignals++;
  return declare(m, s, t->name, BG_SYM_SIGNAL, m->g->nsignals - 1, NULL, &t->name_loc);
}

/* Pass 1: the scope's parameters, inputs, outputs, signals and nodes; every argument of the
** `use` must name one of its parameters. */
static int declarations(elab *m, bg_scope *s, bg_stmt *st, int n, const bg_stmt *use, bg_scope *use_scope) {
  int rc = 0;
  for (int i = 0; i < n && !rc; i++) {
    bg_stmt *t = &st[i];
    switch (t->kind) {
      case BG_ST_PARAM: rc = decl_param(m, s, t, use, use_scope); break;
      case BG_ST_INPUT: rc = decl_input(m, s, t); break;
      case BG_ST_OUTPUT: rc = decl_output(m, s, t); break;
      case BG_ST_SIGNAL: rc = decl_signal(m, s, t); break;
      case BG_ST_ELEM: rc = add_node(m, s, t); break;
      default: break;
    }
  }
  for (int k = 0; use && !rc && k < use->n; k++) {
    bg_sym *y = local(s, use->args[k].name, strlen(use->args[k].name));
    if (!y || y->kind != BG_SYM_PARAM)
      return bg_err_set(m->err, BG_ENAME, &use->args[k].loc, "subsystem '%s' has no parameter '%s'", use->target,
                        use->args[k].name);
  }
  return rc;
}

/* Pass 2: use := 'use' SUBSYSTEM INSTANCE [...]: a child scope, elaborated whole. */
static int instances(elab *m, bg_scope *s, bg_stmt *st, int n) {
  int rc;
  for (int i = 0; i < n; i++) {
    bg_stmt *t = &st[i];
    if (t->kind != BG_ST_USE) continue;
    bg_subsys *def = bg_parse_find_subsys(m->subs, t->target);
    if (!def) return bg_err_set(m->err, BG_ENAME, &t->target_loc, "unknown subsystem '%s' (define it or import its file)", t->target);
    int depth = 0;
    for (bg_scope *c = s; c; c = c->parent) depth++;
    if (depth > 64)
      return bg_err_set(m->err, BG_EMODEL, &t->target_loc, "subsystems nested more than 64 deep at instance '%s'", t->name);
    if (m->g->nnodes > 5000000)
      return bg_err_set(m->err, BG_EMODEL, &t->target_loc, "the model has more than 5 000 000 elements at instance '%s'", t->name);
    for (bg_scope *c = s; c; c = c->parent)
      if (c->def == def) return bg_err_set(m->err, BG_EMODEL, &t->target_loc, "subsystem '%s' instantiates itself", def->name);
    bg_scope *child = scope_new(m, s, t->name, def);
    if (!child) return oom(m);
    if ((rc = declare(m, s, t->name, BG_SYM_SCOPE, -1, child, &t->name_loc))) return rc;
    if ((rc = elab_scope(m, child, def->stmts, def->nstmts, t, s))) return rc;
  }
  return 0;
}

/* End j (0 tail, 1 head) of bond b at node nd, on the port the text names or, without one, for
** power in the first free port counted from 1, for power out the first free from the last. */
static int attach(elab *m, int b, int j, bg_node_t *nd, const bg_endpoint *e) {
  bg_bond *bd = &m->g->bonds[b];
  int p = e->port;
  if (nd->kind == BG_E_J0 || nd->kind == BG_E_J1) {
    if (p) return bg_err_set(m->err, BG_EMODEL, &e->loc, "junction '%s' has no numbered ports", nd->name);
    if (jbond_room(nd)) return oom(m);
    bg_jbonds(nd)[nd->njb++] = b;
    return 0;
  }
  if (p > nd->n)
    return bg_err_set(m->err, BG_EMODEL, &e->loc, "%s '%s' has %d port%s, not port %d", bg_ekind_synopsis(nd->kind),
                      nd->name, nd->n, nd->n == 1 ? "" : "s", p);
  if (!p) {
    if (j == 1) {
      for (int q = 1; q <= nd->n && !p; q++)
        if (bg_ports(nd)[q - 1] < 0) p = q;
    } else {
      for (int q = nd->n; q >= 1 && !p; q--)
        if (bg_ports(nd)[q - 1] < 0) p = q;
    }
    if (!p)
      return bg_err_set(m->err, BG_EMODEL, &e->loc, "%s '%s' already has all its %d bond%s", bg_ekind_synopsis(nd->kind),
                        nd->name, nd->n, nd->n == 1 ? "" : "s");
  }
  if (bg_ports(nd)[p - 1] >= 0)
    return bg_err_set(m->err, BG_EMODEL, &e->loc, "port %d of %s '%s' already has a bond", p, bg_ekind_synopsis(nd->kind),
                      nd->name);
  bg_ports(nd)[p - 1] = b;
  if (j == 0) bd->tail_port = p;
  else bd->head_port = p;
  return 0;
}

/* bond := 'bond' [LABEL ':'] endpoint '->' endpoint {'->' endpoint}: one bond per arrow. */
static int elab_bond(elab *m, bg_scope *s, const bg_stmt *t) {
  int rc;
  for (int k = 0; k + 1 < t->n; k++) {
    bg_endpoint *e[2] = {&t->ends[k], &t->ends[k + 1]};
    int idx[2];
    for (int j = 0; j < 2; j++) {
      bg_sym *y;
      if (bg_graph_lookup(s, e[j]->ref, &y, 0) || y->kind != BG_SYM_NODE)
        return bg_err_set(m->err, BG_ENAME, &e[j]->loc, "bond to unknown node '%s'", e[j]->ref);
      idx[j] = y->index;
    }
    if (bg_mem_grow((void **)&m->g->bonds, &m->g->capbonds, m->g->nbonds + 1, sizeof *m->g->bonds)) return oom(m);
    int b = m->g->nbonds;
    bg_bond *bd = &m->g->bonds[b];
    memset(bd, 0, sizeof *bd);
    bd->tail = idx[0];
    bd->head = idx[1];
    bd->loc = e[0]->loc;
    bd->loop_var = -1;
    if (t->label) {
      bd->label = flat_name(m, s, t->label);
      if (!bd->label) return oom(m);
    }
    m->g->nbonds++;
    if (idx[0] == idx[1]) return bg_err_set(m->err, BG_EMODEL, &e[0]->loc, "bond from '%s' to itself", e[0]->ref);
    for (int j = 0; j < 2; j++)
      if ((rc = attach(m, b, j, &m->g->nodes[idx[j]], e[j]))) return rc;
    if (t->label && (rc = declare(m, s, t->label, BG_SYM_BOND, b, NULL, &t->name_loc))) return rc;
  }
  return 0;
}

/* Declarations of one scope, then its instances, then its connections (ports, then bonds and
** inits). */
static int elab_scope(elab *m, bg_scope *s, bg_stmt *st, int n, bg_stmt *use, bg_scope *use_scope) {
  int rc;
  if ((rc = declarations(m, s, st, n, use, use_scope)) || (rc = instances(m, s, st, n))) return rc;
  for (int i = 0; i < n; i++) {
    bg_stmt *t = &st[i];
    if (t->kind == BG_ST_PORT) {
      bg_sym *y;
      if (bg_graph_lookup(s, t->target, &y, 0) || y->kind != BG_SYM_NODE)
        return bg_err_set(m->err, BG_ENAME, &t->target_loc, "port '%s' exposes '%s', which is not a node of subsystem '%s'",
                          t->name, t->target, s->def->name);
      if (strcmp(t->name, t->target) == 0) continue;   /* already visible under that name */
      if ((rc = declare(m, s, t->name, BG_SYM_NODE, y->index, NULL, &t->name_loc))) return rc;
    }
  }
  for (int i = 0; i < n; i++) {
    bg_stmt *t = &st[i];
    if (t->kind == BG_ST_BOND) rc = elab_bond(m, s, t);
    else if (t->kind == BG_ST_INIT) rc = elab_init(m, s, t);
    if (rc) return rc;
  }
  return 0;
}

/* init := 'init' NAME '=' expr, where NAME is an I or C element, or FIELD.k for state k
** (1..n) of a C- or I-field. */
static int elab_init(elab *m, bg_scope *s, const bg_stmt *t) {
  bg_sym *y;
  long k = 0;
  int found = bg_graph_lookup(s, t->name, &y, 0) == 0 && y->kind == BG_SYM_NODE;
  const char *dot = strrchr(t->name, '.');
  if (!found && dot && dot[1] >= '1' && dot[1] <= '9' && strspn(dot + 1, "0123456789") == strlen(dot + 1) &&
      strlen(dot + 1) <= 6) {
    char *base = bg_strndup(t->name, (size_t)(dot - t->name));
    if (!base) return oom(m);
    found = bg_graph_lookup(s, base, &y, 0) == 0 && y->kind == BG_SYM_NODE;
    bg_free(base);
    k = strtol(dot + 1, NULL, 10);
  }
  if (!found) return bg_err_set(m->err, BG_ENAME, &t->name_loc, "init of unknown storage element '%s'", t->name);
  bg_node_t *nd = &m->g->nodes[y->index];
  int field = nd->kind == BG_E_CF || nd->kind == BG_E_IF;
  if (k > 0 && !field)
    return bg_err_set(m->err, BG_EMODEL, &t->name_loc, "init of '%s': only a C- or I-field has numbered states; '%s' is a %s",
                    t->name, nd->name, bg_ekind_synopsis(nd->kind));
  if (k == 0 && field)
    return bg_err_set(m->err, BG_EMODEL, &t->name_loc, "init of %s '%s' needs the state's number: init %s.1 = ... (states 1..%d)",
                    bg_ekind_synopsis(nd->kind), t->name, t->name, nd->n);
  if (k == 0 && nd->kind != BG_E_I && nd->kind != BG_E_C)
    return bg_err_set(m->err, BG_EMODEL, &t->name_loc, "init needs an I or C element or a field state; '%s' is a %s", t->name,
                    bg_ekind_synopsis(nd->kind));
  if (k > nd->n)
    return bg_err_set(m->err, BG_EMODEL, &t->name_loc, "init of '%s': %s '%s' has %d state%s", t->name, bg_ekind_synopsis(nd->kind),
                    nd->name, nd->n, nd->n == 1 ? "" : "s");
  if (!field) {
    nd->init_ax = t->expr;
    nd->init_scope = s;
    return 0;
  }
  if (!nd->init_field && !(nd->init_field = bg_calloc((size_t)nd->n, sizeof *nd->init_field))) return oom(m);
  nd->init_field[k - 1].ax = t->expr;
  nd->init_field[k - 1].scope = s;
  return 0;
}

/* Size the flat arrays and the top scope's symbol table once from the top-level statement
** counts (exact for a model without subsystems; instances grow them as before), so a large
** model is not copied by repeated doubling. */
static int reserve(elab *m, bg_scope *top, const bg_stmt *st, int n) {
  int ne = 0, nb = 0, np = 0, nsym = 0;
  for (int i = 0; i < n; i++) {
    switch (st[i].kind) {
      case BG_ST_ELEM: ne++; nsym++; break;
      case BG_ST_BOND: nb += st[i].n > 1 ? st[i].n - 1 : 0; nsym += st[i].label != NULL; break;
      case BG_ST_PARAM: np++; nsym++; break;
      case BG_ST_INPUT: case BG_ST_OUTPUT: case BG_ST_USE: case BG_ST_SIGNAL: nsym++; break;
      default: break;
    }
  }
  if (bg_mem_grow((void **)&m->g->nodes, &m->g->capnodes, ne, sizeof *m->g->nodes) ||
      bg_mem_grow((void **)&m->g->bonds, &m->g->capbonds, nb, sizeof *m->g->bonds) ||
      bg_mem_grow((void **)&m->g->params, &m->g->capparams, np, sizeof *m->g->params) ||
      bg_mem_grow((void **)&top->syms, &top->capsyms, nsym, sizeof *top->syms))
    return oom(m);
  if (bg_map_reserve(&top->index, nsym + 1)) return oom(m);
  return 0;
}

int bg_graph_build(bg_graph *g, bg_stmt *st, int n, const bg_subsys_table *subs, bg_units_ref *units,
                   bg_err *err) {
  elab E = {g, subs, units, err}, *m = &E;
  int rc;
  bg_scope *top = scope_new(m, NULL, "", NULL);
  if (!top) return oom(m);
  if ((rc = reserve(m, top, st, n))) return rc;
  if ((rc = elab_scope(m, top, st, n, NULL, NULL))) return rc;
  /* every element must be connected on all its ports */
  for (int i = 0; i < g->nnodes; i++) {
    bg_node_t *nd = &g->nodes[i];
    if (nd->kind == BG_E_J0 || nd->kind == BG_E_J1) {
      if (nd->njb == 0) return bg_err_set(err, BG_EMODEL, &nd->loc, "junction '%s' has no bonds", nd->name);
      continue;
    }
    for (int k = 0; k < nd->n; k++)
      if (bg_ports(nd)[k] < 0) {
        if (nd->n == 1) return bg_err_set(err, BG_EMODEL, &nd->loc, "%s '%s' is not connected: it needs one bond", bg_ekind_synopsis(nd->kind), nd->name);
        return bg_err_set(err, BG_EMODEL, &nd->loc, "port %d of %s '%s' is not connected", k + 1, bg_ekind_synopsis(nd->kind), nd->name);
      }
  }
  return 0;
}

void bg_graph_free(bg_graph *g) {
  for (bg_scope *s = g->scopes, *n; s; s = n) {
    n = s->next_alloc;
    bg_free(s->syms);
    bg_map_free(&s->index);
    bg_free(s->prefix);
    bg_free(s);
  }
  for (int i = 0; i < g->nnodes; i++) {
    bg_free(g->nodes[i].port_bond);
    bg_free(g->nodes[i].jbonds);
    if (g->nodes[i].kind == BG_E_CF || g->nodes[i].kind == BG_E_IF) bg_free(g->nodes[i].init_field);
  }
  bg_free(g->nodes);
  bg_free(g->bonds);
  bg_free(g->params);
  for (int i = 0; i < g->ninputs; i++) bg_free(g->inputs[i].breaks);
  bg_free(g->inputs);
  bg_free(g->outputs);
  bg_free(g->signals);
  for (int i = 0; i < g->nproblems; i++) bg_free(g->problems[i].text);
  bg_free(g->problems);
  bg_free(g->xname);
  bg_arena_free(g->names);
  bg_free(g->xnode);
  bg_free(g->xport);
  memset(g, 0, sizeof *g);
}
