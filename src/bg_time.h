/*
** bg_time.h -- where a function of time stops being smooth: what the simulator must not step
** over (breakpoints) and how long a step may be (time scale), read from the equations.
**
** bg_time_breaks reads roots[0..n) as functions of t, with the parameters and inputs as the
** view says, and finds
**  - the breakpoints: the times in (t0, t1) at which a non-smooth op switches (step, sign, abs,
**    min, max, the comparisons, the condition of if, and sqrt or a fractional power at 0)
**    wherever its switching argument (the operand, or a - b) is affine in t with coefficients
**    that are numbers: a + b t with b != 0 crosses zero at -a/b;
**  - the time scale: the shortest 1/|b| over the affine arguments (a + b t) under a smooth op
**    that is not a polynomial (sin, exp, tanh, a division by a function of t, ...: the time over
**    which such a term changes by order one), and under a switching argument that is some other
**    function of t, whose crossings are not found.  HUGE_VAL when there is none.
** A part that depends on a state, or on an input the view marks as opaque, gives neither (a
** switch there is a state event, or unknown).  Nothing is added to the DAG.
*/
#ifndef BG_TIME_H
#define BG_TIME_H

#include "bg_dag.h"

typedef struct {
  const double *p;      /* PARAM leaf values */
  int nu;               /* INPUT leaves 0..nu */
  const bg_ex *u_ex;    /* per input: an expression of t and parameters it stands for, or BG_EX_NONE */
  const double *u_val;  /* per input without one: its constant value, NaN for an opaque function of t */
  double t0, t1;        /* the interval the breakpoints are wanted in */
} bg_time_view;

/* *br (unsorted, may repeat; bg_malloc'd, the caller frees it, NULL when *nbr = 0), *nbr and
** *scale receive the answer; used (nu bytes, may be NULL) gets 1 for every input reached.
** Returns 0, or -1 when out of memory (nothing to free). */
int bg_time_breaks(const bg_dag *d, const bg_ex *roots, int n, const bg_time_view *v, double **br, int *nbr,
                   double *scale, unsigned char *used);

#endif

