/*
** bg_tape.h -- the tape: the DAG flattened into instructions over one register file, evaluated
** without allocating; the back end that the solvers run on.
**
** A tape keeps no pointer into the DAG.  Its registers are, in this order: parameters, states,
** inputs, time, constants, the roots, then work registers; bg_tape_layout and bg_tape_code show
** them and the instructions to the printers (`bg explain`).
*/
#ifndef BG_TAPE_H
#define BG_TAPE_H

#include <stddef.h>
#include <stdint.h>

#include "bg_dag.h"

typedef struct bg_tape bg_tape;

/* Compile the nodes reachable from roots[0..nroots) into a tape whose evaluation writes
** out[k] = value of roots[k].  The tape keeps no pointer into the DAG.  NULL on failure
** (allocation, or an UNKNOWN leaf).  Free with bg_tape_free. */
bg_tape *bg_tape_compile(const bg_dag *d, const bg_ex *roots, int nroots);
void bg_tape_free(bg_tape *t);            /* accepts NULL */
int bg_tape_nroots(const bg_tape *t);
int bg_tape_ninstr(const bg_tape *t);
size_t bg_tape_work_size(const bg_tape *t);   /* doubles of scratch bg_tape_eval needs */

/* Evaluate: returns 0.  work must hold bg_tape_work_size() doubles; out must not overlap x, p,
** u or work (later steps read earlier roots back from out).  A tape, like a model, is evaluated
** by one thread at a time. */
int bg_tape_eval(const bg_tape *t, double time, const double *x, const double *p, const double *u,
                 double *work, double *out);

int bg_tape_reads_time(const bg_tape *t);   /* whether any value depends on t */

/* The register layout: region starts (parameters start at 0), the constants' values, and the
** roots that no instruction writes (out[fixroot[i]] = register fixreg[i]).  Pointers into t. */
typedef struct {
  int r_x, r_u, r_t, r_k, r_o, r_w, nreg, nbatch, nconst, nfix;
  const double *kval;
  const int32_t *fixroot, *fixreg;
} bg_tape_regs;
void bg_tape_layout(const bg_tape *t, bg_tape_regs *r);

/* Instruction k (0 <= k < bg_tape_ninstr, in evaluation order): its opcode's name and synopsis
** ("D = A * B + C": D the destination, A B C E the operands) and the registers reg[0..5) of
** D, A, B, C, E (unused 0).  0, or -1 for no such instruction.  batch and first are a cursor:
** zero them before the first call, keep them for a walk in order (each step is then O(1)). */
typedef struct {
  const char *name, *syn;
  int reg[5];
  int batch, first;
} bg_tape_instr;
int bg_tape_code(const bg_tape *t, int k, bg_tape_instr *in);

#endif
