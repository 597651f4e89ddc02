/*
** bg_int.h -- what the engine's stages share: source locations, the error sink, the AST
** (parser -> elaborator), the flat bond graph (elaborator -> causality -> equations) and the
** model object that carries them through the pipeline.  Not part of the public interface.
*/
#ifndef BG_INT_H
#define BG_INT_H

#include "bg.h"
#include "bg_expr.h"
#include "bg_mem.h"

#include <stddef.h>

#define BG_INTERNAL

/* ---- errors ----------------------------------------------------------------------------- */

typedef struct {
  const char *file;   /* owned by the model's source list */
  int line, col;
} bg_loc;

/* Set the model's error text "file:line:col: error: ..." (loc may be NULL) and return status. */
int bg_error(bg_model *m, int status, const bg_loc *loc, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 4, 5)))
#endif
    ;

/* ---- AST -------------------------------------------------------------------------------- */

typedef enum { AX_NUM, AX_NAME, AX_CALL, AX_BIN, AX_NEG } bg_ax_kind;

/* Small fields first: 32 bytes and the operands, one arena allocation. */
typedef struct bg_ax {
  unsigned char kind;    /* bg_ax_kind */
  unsigned char op;      /* AX_BIN: '+', '-', '*', '/', '^', '<', 'l' (<=), '>', 'g' (>=) */
  unsigned char nargs;
  unsigned short depth;  /* height of the tree, bounded by the parser */
  bg_loc loc;
  union {
    double num;          /* AX_NUM */
    char *name;          /* AX_NAME, AX_CALL (function name) */
  };
  struct bg_ax *args[];  /* AX_CALL args, AX_BIN/AX_NEG operands */
} bg_ax;

typedef enum {
  BG_ST_PARAM, BG_ST_INPUT, BG_ST_OUTPUT, BG_ST_INIT, BG_ST_ELEM, BG_ST_BOND, BG_ST_PORT,
  BG_ST_USE, BG_ST_IMPORT
} bg_st_kind;

/* Element kinds: name in the text, number of ports (-1: any, -2: matrix size), synopsis. */
#define BG_ELEM_KINDS(X)                                        \
  X(SE, "SE", 1, "effort source")                               \
  X(SF, "SF", 1, "flow source")                                 \
  X(MSE, "MSE", 1, "modulated effort source")                   \
  X(MSF, "MSF", 1, "modulated flow source")                     \
  X(I, "I", 1, "inertia")                                       \
  X(C, "C", 1, "compliance")                                    \
  X(R, "R", 1, "resistor")                                      \
  X(TF, "TF", 2, "transformer")                                 \
  X(MTF, "MTF", 2, "modulated transformer")                     \
  X(GY, "GY", 2, "gyrator")                                     \
  X(MGY, "MGY", 2, "modulated gyrator")                         \
  X(J0, "0", -1, "0-junction")                                  \
  X(J1, "1", -1, "1-junction")                                  \
  X(CF, "CF", -2, "C-field")                                    \
  X(IF, "IF", -2, "I-field")                                    \
  X(RF, "RF", -2, "R-field")

typedef enum {
#define X(id, text, ports, syn) BG_E_##id,
  BG_ELEM_KINDS(X)
#undef X
  BG_E__COUNT
} bg_ekind;

const char *bg_ekind_text(bg_ekind k);
const char *bg_ekind_synopsis(bg_ekind k);

typedef struct {
  bg_loc loc;
  char *ref;     /* node reference as written, without the port suffix */
  int port;      /* explicit port number, 0 = none */
} bg_endpoint;

typedef struct {
  char *name;
  bg_ax *value;
  bg_loc loc;
} bg_arg;

/* One statement: the fields every kind has, then one union member per kind (72 bytes). */
typedef struct bg_stmt {
  unsigned char kind;  /* bg_st_kind */
  unsigned char ekind; /* element: bg_ekind */
  char law;            /* element: 0 none, 'm','k','c','r','e','f','K','M','R' */
  int n;               /* element: matrix size (rows = cols); bond: endpoints; use: arguments */
  char *name;          /* declared name, port name, import file, use: instance; NULL for a bond */
  bg_loc name_loc;     /* bond: of its label */
  bg_ax *expr;         /* param, input, output, init: value; element: law (NULL for a matrix) */
  union {
    struct {           /* param, input, output */
      char *unit;      /* "" when absent */
      bg_loc unit_loc;
    };
    bg_ax **matrix;    /* element: n*n entries, row-major */
    struct {           /* bond */
      char *label;     /* NULL when unlabelled */
      bg_endpoint *ends;
    };
    struct {           /* port: the node it exposes; use: the subsystem and its arguments */
      char *target;
      bg_loc target_loc;
      bg_arg *args;
    };
  };
} bg_stmt;

typedef struct bg_subsys {
  char *name;
  bg_loc loc;
  bg_stmt *stmts;
  int nstmts;
} bg_subsys;

typedef struct bg_source {
  char *name;        /* path or registered name */
  char *dir;         /* directory for imports ("" for memory) */
  char *text;
  struct bg_source *next;
  int parsed;
  bg_stmt *stmts;    /* top-level statements */
  int nstmts;
} bg_source;

/* FNV-1a of a name's first len bytes: the hash of the scopes' and the subsystems' indexes. */
unsigned bg_name_hash(const char *s, size_t len);

/* The subsystem defined under this name, or NULL. */
bg_subsys *bg_subsys_find(bg_model *m, const char *name);

/* Parse src->text; appends subsystems to m.  Returns status (message in m). */
int bg_parse_source(bg_model *m, bg_source *src);
void bg_stmts_free(bg_stmt *s, int n);
/* Release a list's statement array but keep its arena (names, expressions, endpoint arrays),
** which the flat graph refers to: *s becomes an empty list, still freed by bg_stmts_free. */
void bg_stmts_release(bg_stmt **s, int *n);

/* ---- flat bond graph ------------------------------------------------------------------------ */

typedef struct bg_scope bg_scope;

typedef enum { BG_SYM_PARAM, BG_SYM_INPUT, BG_SYM_OUTPUT, BG_SYM_NODE, BG_SYM_BOND, BG_SYM_SCOPE } bg_sym_kind;

typedef struct {
  char *name;           /* local name */
  bg_sym_kind kind;
  int index;            /* flat index of the thing */
  bg_scope *scope;      /* BG_SYM_SCOPE: the instance */
} bg_sym;

typedef struct {
  int k;                /* symbol index + 1, 0 empty */
  unsigned hash;        /* of the name: probes compare names only on a match */
} bg_symslot;

struct bg_scope {
  char *prefix;         /* "" at top level, "front." inside instance front */
  bg_scope *parent;
  bg_subsys *def;       /* NULL at top level */
  bg_sym *syms;
  int nsyms, capsyms;
  bg_symslot *hash;     /* open addressing: sym index + 1 (0 empty) and name hash; hcap slots */
  int hcap;
  bg_scope *next_alloc; /* all scopes of a model, for freeing */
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
  bg_ex ex;             /* DAG expression in PARAM leaves (after compile) */
  int state;            /* 0 unvisited, 1 in progress, 2 done (evaluation order) */
} bg_param;

typedef struct {
  char *name;
  bg_ax *ax;
  bg_scope *scope;
  char *unit;
  bg_loc loc;
  double factor, offset;
  bg_ex ex;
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
  bg_ex ex;
} bg_output;

/* A node of the flat graph.  Its bonds (per port for elements and fields, attached bonds for
** junctions) are kept in small[] while they fit, else in a block of their own (port_bond,
** jbonds); bg_ports() and bg_jbonds() give the array either way. */
#define BG_NODE_SMALL 4
typedef struct bg_init {  /* one state's init statement */
  bg_ax *ax;
  bg_scope *scope;
} bg_init;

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

struct bg_model {
  char errmsg[1024];
  bg_units *units;           /* unit system (bg_units.c): given, or own_units */
  int own_units;
  bg_source *sources;        /* loaded files, first = top */
  bg_source *top;
  bg_subsys **subs;
  int nsubs, capsubs;
  int *subidx, subicap;      /* hash index of subs by name: index + 1, 0 empty (bg_parse.c) */
  bg_scope *scopes;          /* all scopes */
  bg_arena *names;           /* the flat graph's names: symbols, nodes, bonds, parameters, states */
  /* flat graph */
  bg_node_t *nodes; int nnodes, capnodes;
  bg_bond *bonds; int nbonds, capbonds;
  bg_param *params; int nparams, capparams;
  bg_input *inputs; int ninputs, capinputs;
  bg_output *outputs; int noutputs, capoutputs;
  bg_problem *problems; int nproblems, capproblems;
  int elaborated, causal_done, compiled;
  int compile_status;        /* status of a failed bg_model_compile, returned again by later calls */
  /* states */
  int nx;
  char **xname;              /* "p_name" / "q_name" (fields: "q_name.k") */
  int *xnode;                /* owning node */
  int *xport;                /* field port (1-based) or 0 */
  /* equations */
  bg_dag *dag;
  bg_ex *xdot;               /* nx */
  bg_ex *yex;                /* noutputs */
  bg_ex *uex;                /* ninputs: default expressions */
  bg_ex *x0ex;               /* nx: initial values */
  bg_ex e_stored, p_diss, p_src;
  int linear_energy;         /* stored energy has a closed form */
  int nz;                    /* algebraic unknowns eliminated (loops and reduced storage) */
  /* tapes */
  bg_tape *t_rhs, *t_out, *t_in, *t_pow, *t_jac, *t_bjac, *t_cjac, *t_djac;
  int *jac_i, *jac_j; int njac;          /* sparsity of J (row, col) */
  int *bjac_i, *bjac_j; int nbjac;
  int *cjac_i, *cjac_j; int ncjac;
  int *djac_i, *djac_j; int ndjac;
  double *work; size_t nwork;
  double *pval;              /* nparams */
  double *uval;              /* ninputs */
  double *udef;              /* ninputs: the inputs' default expressions, from t_in */
  int udef_ok;               /* udef holds them for the current parameters (t_in reads no t) */
  double *jbuf;              /* largest jacobian tape output */
  double *wcache;            /* energy weights (bg_model_energy_weights), NULL until needed */
  int wcache_ok;             /* wcache valid for the current parameter values */
  struct bg_eq_cache *eqcache;   /* equilibrium solver's cache (bg_solve.h) */
  /* hoisted parameter expressions: the tapes read them as PARAM leaves nparams + k, evaluated
  ** once per change of the parameters instead of at every evaluation */
  bg_ex *dexpr; int nderived, capderived;
  int *dhash, dhcap;         /* index of dexpr by expression: k + 1, 0 empty */
  bg_ex *hoist_memo; int nhoist_memo;
  int njbuf;                 /* capacity of jbuf */
  struct bg_pending { char *name; double value; } *pending; int npending, cappending;
  /* C- and I-fields whose matrix is symmetric only for some parameter values (K12 = a, K21 = b):
  ** checked again whenever the parameters change (bg_fields_check) */
  struct bg_fieldck { int node; bg_ex *K; } *fieldck; int nfieldck, nfieldck_cap;
};

/* elaborator (bg_graph.c) */
int bg_read_text(bg_model *m, const char *path, const bg_loc *loc, char **out);
int bg_elaborate(bg_model *m);
int bg_scope_lookup(bg_scope *s, const char *name, bg_sym **out, int climb);
/* A storage element in derivative causality that the equation builder reduces: a linear law,
** p = m f (inertia) or q = c e, e = k q (compliance).  Fields and nonlinear laws are not. */
static inline int bg_storage_reducible(const bg_node_t *nd) {
  return (nd->kind == BG_E_I && nd->law == 'm') || (nd->kind == BG_E_C && (nd->law == 'c' || nd->law == 'k'));
}

/* causality (bg_causal.c) */
int bg_causality(bg_model *m);
/* equations (bg_eqn.c) */
int bg_equations(bg_model *m);
int bg_params_evaluate(bg_model *m);   /* and bg_fields_check once compiled */
/* The symmetry of the fields in m->fieldck with parameter values p: 0 or BG_EMODEL at the entry. */
int bg_fields_check(bg_model *m, const double *p);
int bg_jac_entries(bg_model *m, const bg_ex *roots, int nr, bg_op op, int nv, bg_ex **pe, int **pi, int **pj, int *pn);
/* printers (bg_print.c) */
const char *bg_leaf_name(void *ud, bg_op op, int index);

/* vector growth helper: ensure *cap >= need for an array of elem-size items */
int bg_grow(void **arr, int *cap, int need, size_t elem);

/* The model's unit system, made on first use (bg_units.c): 0, or a status with a reason in err. */
int bg_model_units_get(bg_model *m, bg_units **u, char *err, size_t errlen);

#endif
