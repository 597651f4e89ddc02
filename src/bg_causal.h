/*
** bg_causal.h -- causality: the flat bond graph -> the causal graph, the fourth stage.
**
** Sets every bond's causal side (bg_bond.eside), marks storage in derivative causality and the
** resistors given arbitrary causality, lists the problems (conflicts, derivative causality,
** algebraic loops) in the graph for `bg check`, and numbers the states.
*/
#ifndef BG_CAUSAL_H
#define BG_CAUSAL_H

#include "bg_err.h"
#include "bg_graph.h"

/* 0, or the worst status among the problems (the first one's message in err); the graph's
** causal_done is set once every bond has its side, even when a problem is found. */
int bg_causal_assign(bg_graph *g, bg_err *err);

#endif
