/*
** bg_err.c -- errors (see bg_err.h): the status strings of bg.h's X-macro list, the error sink
** and the bounded formatters.  Nothing here allocates, so an out-of-memory message can always
** be written.
*/
#include "bg_err.h"

#include <stdio.h>

static const char *status_msgs[] = {
#define X(name, value, msg) msg,
    BG_STATUS_LIST(X)
#undef X
};

const char *bg_status_string(int status) {
  int i = -status;
  if (i < 0 || i >= (int)(sizeof status_msgs / sizeof status_msgs[0])) return "unknown status";
  return status_msgs[i];
}

int bg_err_vset(bg_err *e, int status, const bg_loc *loc, const char *fmt, va_list ap) {
  if (!e) return status;
  char msg[900];
  vsnprintf(msg, sizeof msg, fmt, ap);
  if (loc && loc->file) snprintf(e->msg, sizeof e->msg, "%s:%d:%d: error: %s", loc->file, loc->line, loc->col, msg);
  else if (e->file) snprintf(e->msg, sizeof e->msg, "%s: error: %s", e->file, msg);   /* the model's file */
  else snprintf(e->msg, sizeof e->msg, "error: %s", msg);
  return status;
}

int bg_err_set(bg_err *e, int status, const bg_loc *loc, const char *fmt, ...) {
  va_list ap;
  va_start(ap, fmt);
  bg_err_vset(e, status, loc, fmt, ap);
  va_end(ap);
  return status;
}

int bg_err_oom(bg_err *e) { return bg_err_set(e, BG_ENOMEM, NULL, "out of memory"); }

void bg_strf(char *buf, size_t n, const char *fmt, ...) {
  va_list ap;
  if (!buf || !n) return;
  va_start(ap, fmt);
  vsnprintf(buf, n, fmt, ap);
  va_end(ap);
}

void bg_msg_init(bg_msg *m, char *buf, size_t cap) {
  m->buf = (buf && cap) ? buf : NULL;
  m->cap = m->buf ? cap : 0;
  m->len = 0;
  if (m->buf) m->buf[0] = 0;
}

void bg_msg_add(bg_msg *m, const char *fmt, ...) {
  va_list ap;
  int k;
  if (!m->buf || m->len + 1 >= m->cap) return;
  va_start(ap, fmt);
  k = vsnprintf(m->buf + m->len, m->cap - m->len, fmt, ap);
  va_end(ap);
  if (k < 0) return;
  m->len += (size_t)k;
  if (m->len >= m->cap) m->len = m->cap - 1;
}
