/*
** bg_graph.h -- the elaborator: statements -> the flat bond graph, the third stage.
**
** The flat graph is what causality, the equations and the printers work on: nodes (elements and
** junctions) and bonds in arrays, parameters, inputs and outputs, every name flattened with
** dots ("front.mus"), and the scopes that the expressions still to be resolved refer to.  The
** elaborator walks the top-level statements and, for every `use`, the subsystem's statements in
** a child scope; a name a subsystem uses but does not declare (a parameter, an input) is looked
** up in the scopes that instantiate it.  Causality later fills in each bond's causal side and
** the state table.
*/
#ifndef BG_GRAPH_H
#define BG_GRAPH_H

#include "bg_err.h"
#include "bg_map.h"
#include "bg_mem.h"
#include "bg_parse.h"
#include "bg_units.h"

typedef struct bg_scope bg_scope;

typedef enum {
  BG_SYM_PARAM, BG_SYM_INPUT, BG_SYM_OUTPUT, BG_SYM_NODE, BG_SYM_BOND, BG_SYM_SCOPE, BG_SYM_SIGNAL
} bg_sym_kind;

typedef struct {
  char *name;           /* local name */
  bg_sym_kind kind;
  int index;            /* flat index of the thing */
  bg_scope *scope;      /* BG_SYM_SCOPE: the instance */
} bg_sym;

struct bg_scope {
  char *prefix;         /* "" at top level, "front." inside instance front */
  bg_scope *parent;
  bg_subsys *def;       /* NULL at top level */
  bg_sym *syms;
  int nsyms, capsyms;
  bg_map index;         /* of syms by name */
  bg_scope *next_alloc; /* all scopes of a graph, for freeing */
};

typedef struct {
  char *name;
  bg_ax *ax;            /* value expression, evaluated in scope */
  bg_scope *scope;
  char *unit;
  bg_loc loc;
  double factor, offset;   /* unit conversion: si = value*factor + offset */
  int overridden;       /* value set by the program */
  double value;
  int state;            /* 0 unvisited, 1 in progress, 2 done (evaluation order) */
} bg_param;

typedef struct {
  char *name;
  bg_ax *ax;
  bg_scope *scope;
  char *unit;
  bg_loc loc;
  double factor, offset;
  int mode;             /* 0 expression, 1 constant, 2 function */
  double value;
  double (*fn)(double, void *);
  void *fn_ud;
  int rate_used;        /* its time derivative entered a reduced storage element's equation */
  double *breaks;       /* mode 2: the function's breakpoints (bg_model_set_input_breaks) */
  int nbreaks;
  int breaks_given;     /* the program said where the function is not smooth (nbreaks may be 0) */
} bg_input;

typedef struct {
  char *name;
  bg_ax *ax;
  bg_scope *scope;
  char *unit;
  bg_loc loc;
  double factor, offset;   /* display = (si - offset) / factor */
} bg_output;

typedef struct bg_init {  /* one state's init statement */
  bg_ax *ax;
  bg_scope *scope;
} bg_init;

/* A named expression of the graph's signals, states, inputs, parameters and t (`signal`),
** resolved in its own scope; bg_eqn converts it once. */
typedef struct {
  char *name;
  bg_ax *ax;
  bg_scope *scope;
  bg_loc loc;
} bg_signal;

/* A node of the flat graph.  Its bonds (per port for elements and fields, attached bonds for
** junctions) are kept in small[] while they fit, else in a block of their own (port_bond,
** jbonds); bg_ports() and bg_jbonds() give the array either way. */
#define BG_NODE_SMALL 4
typedef struct {
  unsigned char kind;    /* bg_ekind */
  char law;
  unsigned char derivative;  /* storage in derivative causality */
  unsigned char arbitrary;   /* R given arbitrary causality */
  int n;                 /* ports (fields: matrix size) */
  int njb;               /* junctions: attached bonds */
  int state0;            /* first state index, -1 if none */
  char *name;            /* flattened */
  bg_loc loc;
  bg_scope *scope;       /* where its law is resolved */
  union {
    bg_ax *law_ax;       /* elements */
    bg_ax **matrix;      /* fields: n*n entries */
  };
  int *port_bond;        /* per port: bond index, -1 free; NULL while in small[] */
  int *jbonds;           /* junctions: attached bonds; NULL while in small[] */
  union {
    bg_ax *init_ax;      /* I, C: init statement, NULL = 0 */
    bg_init *init_field; /* CF, IF: per state (n), ax NULL = 0; NULL while none is given */
  };
  bg_scope *init_scope;  /* I, C */
  int small[BG_NODE_SMALL];
} bg_node_t;

static inline int *bg_ports(bg_node_t *nd) { return nd->port_bond ? nd->port_bond : nd->small; }
static inline int *bg_jbonds(bg_node_t *nd) { return nd->jbonds ? nd->jbonds : nd->small; }

/* A storage element in derivative causality that the equation builder reduces: a linear law,
** p = m f (inertia) or q = c e, e = k q (compliance).  Fields and nonlinear laws are not. */
static inline int bg_storage_reducible(const bg_node_t *nd) {
  return (nd->kind == BG_E_I && nd->law == 'm') || (nd->kind == BG_E_C && (nd->law == 'c' || nd->law == 'k'));
}

typedef enum { BG_CAUSE_NONE = 0, BG_CAUSE_TAIL = 1, BG_CAUSE_HEAD = 2 } bg_cause;

typedef struct {
  int tail, head;        /* node indices: power from tail to head */
  int tail_port, head_port;  /* 1-based port on a two-port/field, 0 on junctions/one-ports */
  char *label;
  bg_loc loc;
  unsigned char eside;   /* bg_cause: which end sets the effort */
  unsigned char conflict;    /* causal conflict was found at this bond */
  int loop_var;          /* index of the algebraic unknown on its flow, -1 none */
} bg_bond;

typedef struct {
  int kind;              /* 0 conflict at junction, 1 derivative causality (fatal unless the element
                         ** is bg_storage_reducible), 2 algebraic loop, 3 other */
  int node;
  int bond;
  char *text;
} bg_problem;

typedef struct {
  bg_scope *scopes;          /* all scopes (bg_scope.next_alloc), the top one last */
  bg_arena *names;           /* names: symbols, nodes, bonds, parameters, states */
  bg_node_t *nodes; int nnodes, capnodes;
  bg_bond *bonds; int nbonds, capbonds;
  bg_param *params; int nparams, capparams;
  bg_input *inputs; int ninputs, capinputs;
  bg_output *outputs; int noutputs, capoutputs;
  bg_signal *signals; int nsignals, capsignals;
  bg_problem *problems; int nproblems, capproblems;   /* found by causality */
  int causal_done;           /* every bond has its causal side */
  /* states, numbered by causality */
  int nx;
  char **xname;              /* "p_name" / "q_name" (fields: "q_name.k") */
  int *xnode;                /* owning node */
  int *xport;                /* field port (1-based) or 0 */
} bg_graph;

/* Elaborate the top-level statements st[0..n) with the subsystems subs into g (empty).  Units
** of parameters, inputs and outputs are read through units.  0 or a status, the message in err. */
int bg_graph_build(bg_graph *g, bg_stmt *st, int n, const bg_subsys_table *subs, bg_units_ref *units,
                   bg_err *err);
void bg_graph_free(bg_graph *g);
/* Look a (possibly dotted) name up in scope s.  climb: parameters, inputs and signals may be
** found in enclosing scopes.  0 and *out, or -1. */
int bg_graph_lookup(bg_scope *s, const char *name, bg_sym **out, int climb);

#endif
