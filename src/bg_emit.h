/*
** bg_emit.h -- expressions and tapes as text: infix in plain text, LaTeX or C, straight-line C
** functions, and tape listings.  With bg_print (the model's reports) this is where everything
** the engine prints is written.
*/
#ifndef BG_EMIT_H
#define BG_EMIT_H

#include <stdio.h>

#include "bg_dag.h"
#include "bg_tape.h"

/* Names for leaves when printing: return the printable name of leaf (op, index), or NULL for
** the default (x[i], p[i], u[i], z[i], t). */
typedef const char *(*bg_leaf_namer)(void *ud, bg_op op, int index);

typedef enum { BG_STYLE_PLAIN, BG_STYLE_LATEX, BG_STYLE_C } bg_print_style;

/* Print e as an infix expression with minimal parentheses.  Returns the number of characters
** written (as fprintf). */
int bg_emit_expr(const bg_dag *d, bg_ex e, FILE *out, bg_print_style style, bg_leaf_namer namer, void *ud);

/* As bg_emit_expr, but every node other than e itself for which cut(cut_ud, node) returns a
** name is printed as that name (the C emitter's locals); cut may return a static buffer. */
typedef const char *(*bg_node_cut)(void *cut_ud, bg_ex e);
int bg_emit_expr_cut(const bg_dag *d, bg_ex e, FILE *out, bg_print_style style, bg_leaf_namer namer, void *ud,
                     bg_node_cut cut, void *cut_ud);

/* Straight-line C for roots[0..nroots):
**   int FUNC(double t, const double *x, const double *p, const double *u, double *out)
** with one local per shared node, returns 0.  namer gives comments for leaves (may be NULL). */
int bg_emit_c_function(const bg_dag *d, const bg_ex *roots, int nroots, const char *func,
                       FILE *out, bg_leaf_namer namer, void *ud);

/* Listing of the tape, one instruction a line ("MUL      r12   = r3 * r7"), leaves bound by LOAD
** lines the first time they are read, the roots by OUT lines. */
void bg_emit_tape(const bg_tape *t, FILE *out, bg_leaf_namer namer, void *ud);

#endif
