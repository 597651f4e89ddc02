/*
** ctba_progress.c -- a progress bar on a terminal, nothing elsewhere (see ctba_out.h).
*/
#ifndef _POSIX_C_SOURCE
#define _POSIX_C_SOURCE 200809L
#endif

#include "ctba_out.h"

#include <stdio.h>
#include <unistd.h>

/* ---- progress -------------------------------------------------------------------------------- */

#define PROGRESS_WIDTH 20

void ctba_progress_begin(ctba_progress *p, FILE *stream, const char *label) {
  if (!p) return;
  p->out = stream;
  p->label = label ? label : "";
  p->active = stream && isatty(fileno(stream));
  p->last_pct = -1;
  ctba_progress_update(p, 0.0);
}

void ctba_progress_update(ctba_progress *p, double fraction) {
  char bar[PROGRESS_WIDTH + 1];
  int pct, fill, i;
  if (!p || !p->active) return;
  if (!(fraction >= 0.0)) fraction = 0.0;   /* also NaN */
  if (fraction > 1.0) fraction = 1.0;
  pct = (int)(fraction * 100.0 + 1e-9);
  if (pct == p->last_pct) return;
  p->last_pct = pct;
  fill = pct * PROGRESS_WIDTH / 100;
  for (i = 0; i < PROGRESS_WIDTH; i++) bar[i] = i < fill ? '#' : '.';
  bar[PROGRESS_WIDTH] = 0;
  fprintf(p->out, "\r[%s] %3d%% %s", bar, pct, p->label);
  fflush(p->out);
}

void ctba_progress_end(ctba_progress *p) {
  if (!p || !p->active) return;
  ctba_progress_update(p, 1.0);
  fputc('\n', p->out);
  fflush(p->out);
  p->active = 0;
}
