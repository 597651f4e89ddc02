/*
** bg_parse.h -- the parser: tokens -> statements, the second stage of the pipeline.
**
** The parser turns one text into its top-level statements (bg_stmt) and registers its
** `subsystem ... end` blocks in a table by name.  Expressions are small trees (bg_ax) that the
** elaborator resolves in their scope later.  The element kinds of the language are one X-macro
** table here, since the parser, the elaborator, the equations and the printers all read them.
**
** Memory: each statement list (a text's top level, a subsystem's body) is one array behind a
** small header that owns an arena holding every name, expression node and endpoint, argument
** or matrix array of the list; bg_parse_stmts_free releases a list whole.
*/
#ifndef BG_PARSE_H
#define BG_PARSE_H

#include "bg_err.h"
#include "bg_map.h"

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
  BG_ST_USE, BG_ST_IMPORT, BG_ST_SIGNAL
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
int bg_ekind_ports(bg_ekind k);   /* as the table: -1 any (junctions), -2 the matrix's size */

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
  char law;            /* element: 0 none, 'm','k','c','r','e','f','K','M','R', 'E' (stored energy) */
  int n;               /* element: matrix size (rows = cols), or a C-field's ports (E law);
                       ** bond: endpoints; use: arguments */
  char *name;          /* declared name, port name, import file, use: instance; NULL for a bond */
  bg_loc name_loc;     /* bond: of its label */
  bg_ax *expr;         /* param, input, output, init, signal: value; element: law (NULL for a matrix) */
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

/* The subsystems defined so far, by name (the map indexes v). */
typedef struct {
  bg_subsys **v;
  int n, cap;
  bg_map idx;
} bg_subsys_table;

bg_subsys *bg_parse_find_subsys(const bg_subsys_table *t, const char *name);   /* NULL if none */
void bg_parse_free_subsys(bg_subsys_table *t);   /* every subsystem and the table */

/* Parse text (name, which must outlive the statements, is the file in their locations).
** Top-level statements go to *stmts, *nstmts (a list for bg_parse_stmts_free, even when the
** parse fails); subsystems are added to subs.  Returns 0 or a status, the message in err. */
int bg_parse(const char *name, const char *text, bg_subsys_table *subs, bg_stmt **stmts, int *nstmts,
             bg_err *err);
void bg_parse_stmts_free(bg_stmt *s);   /* accepts NULL */
/* Release a list's statement array but keep its arena (names, expressions, endpoint arrays),
** which the flat graph refers to: *s becomes an empty list, still freed by bg_parse_stmts_free. */
void bg_parse_stmts_release(bg_stmt **s, int *n);

#endif
