/*
** bg_units.h -- the unit system inside the engine (the public calls are in bg.h).
**
** A model converts the units of its parameters, inputs and outputs through a bg_units_ref: the
** context a program shared with it (bg_model_set_units), or one the model makes the first time
** it needs one and frees with itself.
*/
#ifndef BG_UNITS_H
#define BG_UNITS_H

#include <stddef.h>

#include "bg.h"

typedef struct {
  bg_units *u;   /* NULL until given or made */
  int own;       /* made here: freed by bg_units_ref_free */
} bg_units_ref;

/* The context, made on first use: 0, or a status with the reason in err. */
int bg_units_ref_get(bg_units_ref *r, bg_units **u, char *err, size_t errlen);
/* Use u (owned by the caller) from now on; an own context is freed. */
void bg_units_ref_set(bg_units_ref *r, bg_units *u);
void bg_units_ref_free(bg_units_ref *r);

#endif
