/*
** bg_err.h -- errors: source locations, the error sink a stage writes its message into, and the
** one bounded formatter for messages.
**
** The lowest layer of the engine: every stage reports a failure by writing one line into a
** bg_err (the model keeps one; bg_model_errmsg returns its text) and returning a negative
** bg_status.  A message with a place reads "file:line:col: error: ..."; one without a place
** names the model's file ("quarter_car.bg: error: ...").  Modules that write into a caller's
** char buffer instead (the solvers, the unit system) use bg_strf and bg_msg.
*/
#ifndef BG_ERR_H
#define BG_ERR_H

#include <stdarg.h>
#include <stddef.h>

#include "bg.h"

#if defined(__GNUC__)
#define BG_PRINTF(f, a) __attribute__((format(printf, f, a)))
#else
#define BG_PRINTF(f, a)
#endif

typedef struct {
  const char *file;   /* owned by the model's source list */
  int line, col;
} bg_loc;

typedef struct {
  char msg[1024];     /* the last error, "" if none */
  const char *file;   /* the model's file, named by errors with no place; NULL until one is loaded */
} bg_err;

/* Set e's message ("file:line:col: error: ..." when loc names a file) and return status.
** e may be NULL (the status is returned unchanged). */
int bg_err_set(bg_err *e, int status, const bg_loc *loc, const char *fmt, ...) BG_PRINTF(4, 5);
int bg_err_vset(bg_err *e, int status, const bg_loc *loc, const char *fmt, va_list ap) BG_PRINTF(4, 0);
/* BG_ENOMEM with the message "out of memory". */
int bg_err_oom(bg_err *e);

/* snprintf into a caller's message buffer; buf may be NULL or n 0 (nothing is written). */
void bg_strf(char *buf, size_t n, const char *fmt, ...) BG_PRINTF(3, 4);

/* A message built in pieces into a caller's buffer, truncated at its size (buf may be NULL). */
typedef struct {
  char *buf;
  size_t cap, len;
} bg_msg;
void bg_msg_init(bg_msg *m, char *buf, size_t cap);
void bg_msg_add(bg_msg *m, const char *fmt, ...) BG_PRINTF(2, 3);

#endif
