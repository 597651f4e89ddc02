/*
** ctba_html.c -- the self-contained HTML report page (see ctba_out.h).
**
** The body is built in order into a growable string buffer (sbuf, whose out-of-memory state is
** sticky: every append after a failure is a no-op and the page reports BG_ENOMEM); the head is
** put in front when the page is written through a bg_afile.
*/
#ifndef _POSIX_C_SOURCE
#define _POSIX_C_SOURCE 200809L
#endif

#include "ctba_out.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

/* Growable string buffer; oom is sticky and every append after it is a no-op. */
typedef struct sbuf {
  char *p;
  size_t len, cap;
  int oom;
} sbuf;

static int sb_reserve(sbuf *b, size_t extra) {
  size_t need, cap;
  char *np;
  if (b->oom) return BG_ENOMEM;
  need = b->len + extra + 1;
  if (need <= b->cap) return BG_OK;
  cap = b->cap ? b->cap : 256;
  while (cap < need) cap *= 2;
  np = bg_realloc(b->p, cap);
  if (!np) {
    b->oom = 1;
    return BG_ENOMEM;
  }
  b->p = np;
  b->cap = cap;
  return BG_OK;
}

static void sb_add(sbuf *b, const char *s, size_t n) {
  if (sb_reserve(b, n)) return;
  memcpy(b->p + b->len, s, n);
  b->len += n;
  b->p[b->len] = 0;
}

static void sb_puts(sbuf *b, const char *s) { sb_add(b, s, strlen(s)); }

static void sb_printf(sbuf *b, const char *fmt, ...) {
  va_list ap;
  int n;
  char small[256];
  va_start(ap, fmt);
  n = vsnprintf(small, sizeof small, fmt, ap);
  va_end(ap);
  if (n < 0) return;
  if ((size_t)n < sizeof small) {
    sb_add(b, small, (size_t)n);
    return;
  }
  if (sb_reserve(b, (size_t)n)) return;
  va_start(ap, fmt);
  vsnprintf(b->p + b->len, (size_t)n + 1, fmt, ap);
  va_end(ap);
  b->len += (size_t)n;
}

static void sb_free(sbuf *b) {
  bg_free(b->p);
  b->p = NULL;
  b->len = b->cap = 0;
  b->oom = 0;
}

/* ---- HTML report ----------------------------------------------------------------------------- */

struct ctba_report {
  char *title;
  sbuf body;
  int in_list;      /* inside the <ul> of file links */
  size_t tcols;     /* columns of the open table, 0 when none */
};

static void html_text(sbuf *b, const char *s) {
  for (; s && *s; s++) {
    switch (*s) {
    case '&': sb_puts(b, "&amp;"); break;
    case '<': sb_puts(b, "&lt;"); break;
    case '>': sb_puts(b, "&gt;"); break;
    case '"': sb_puts(b, "&quot;"); break;
    case '\'': sb_puts(b, "&#39;"); break;
    default: sb_add(b, s, 1);
    }
  }
}

/* A relative URL from a file path: bytes outside a safe set are percent-encoded. */
static void html_url(sbuf *b, const char *s) {
  static const char safe[] = "/._-~+,=:@";
  for (; s && *s; s++) {
    unsigned char c = (unsigned char)*s;
    if ((c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') ||
        strchr(safe, c))
      sb_add(b, s, 1);
    else
      sb_printf(b, "%%%02X", c);
  }
}

/* Close whatever open construct the next block must not be nested in. */
static void report_close(ctba_report *r) {
  if (r->in_list) sb_puts(&r->body, "</ul>\n");
  if (r->tcols) sb_puts(&r->body, "</tbody></table>\n");
  r->in_list = 0;
  r->tcols = 0;
}

static int report_status(const ctba_report *r) { return r->body.oom ? BG_ENOMEM : BG_OK; }

ctba_report *ctba_report_new(const char *title) {
  ctba_report *r = bg_calloc(1, sizeof *r);
  if (!r) return NULL;
  r->title = bg_strdup(title ? title : "ctba report");
  if (!r->title) ctba_report_free(&r);
  return r;
}

void ctba_report_free(ctba_report **rp) {
  if (!rp || !*rp) return;
  bg_free((*rp)->title);
  sb_free(&(*rp)->body);
  bg_free(*rp);
  *rp = NULL;
}

int ctba_report_section(ctba_report *r, const char *heading) {
  if (!r || !heading) return BG_EARG;
  report_close(r);
  sb_puts(&r->body, "<h2>");
  html_text(&r->body, heading);
  sb_puts(&r->body, "</h2>\n");
  return report_status(r);
}

int ctba_report_paragraph(ctba_report *r, const char *text) {
  if (!r || !text) return BG_EARG;
  report_close(r);
  sb_puts(&r->body, "<p>");
  html_text(&r->body, text);
  sb_puts(&r->body, "</p>\n");
  return report_status(r);
}

int ctba_report_table_begin(ctba_report *r, const char *caption, size_t ncols,
                            const char *const *header) {
  size_t j;
  if (!r || ncols == 0 || !header) return BG_EARG;
  report_close(r);
  sb_puts(&r->body, "<table>\n");
  if (caption) {
    sb_puts(&r->body, "<caption>");
    html_text(&r->body, caption);
    sb_puts(&r->body, "</caption>\n");
  }
  sb_puts(&r->body, "<thead><tr>");
  for (j = 0; j < ncols; j++) {
    sb_puts(&r->body, "<th>");
    html_text(&r->body, header[j]);
    sb_puts(&r->body, "</th>");
  }
  sb_puts(&r->body, "</tr></thead>\n<tbody>\n");
  r->tcols = ncols;
  return report_status(r);
}

int ctba_report_table_row(ctba_report *r, const char *const *cells) {
  size_t j;
  if (!r || !cells) return BG_EARG;
  if (!r->tcols) return BG_ESTATE;
  sb_puts(&r->body, "<tr>");
  for (j = 0; j < r->tcols; j++) {
    sb_puts(&r->body, "<td>");
    html_text(&r->body, cells[j]);
    sb_puts(&r->body, "</td>");
  }
  sb_puts(&r->body, "</tr>\n");
  return report_status(r);
}

int ctba_report_table_row_values(ctba_report *r, const char *label, const double *values) {
  size_t j;
  char num[40];
  if (!r || (!values && r->tcols > 1)) return BG_EARG;
  if (!r->tcols) return BG_ESTATE;
  sb_puts(&r->body, "<tr><td>");
  html_text(&r->body, label);
  sb_puts(&r->body, "</td>");
  for (j = 1; j < r->tcols; j++) {
    ctba_fmt_double(num, sizeof num, values[j - 1], 6);
    sb_printf(&r->body, "<td class=\"num\">%s</td>", num);
  }
  sb_puts(&r->body, "</tr>\n");
  return report_status(r);
}

int ctba_report_table_end(ctba_report *r) {
  if (!r) return BG_EARG;
  if (!r->tcols) return BG_ESTATE;
  report_close(r);
  return report_status(r);
}

int ctba_report_image(ctba_report *r, const char *relpath, const char *caption) {
  if (!r || !relpath) return BG_EARG;
  report_close(r);
  sb_puts(&r->body, "<figure><img src=\"");
  html_url(&r->body, relpath);
  sb_puts(&r->body, "\" alt=\"");
  html_text(&r->body, caption ? caption : relpath);
  sb_puts(&r->body, "\">");
  if (caption) {
    sb_puts(&r->body, "<figcaption>");
    html_text(&r->body, caption);
    sb_puts(&r->body, "</figcaption>");
  }
  sb_puts(&r->body, "</figure>\n");
  return report_status(r);
}

int ctba_report_link(ctba_report *r, const char *relpath, const char *text) {
  if (!r || !relpath) return BG_EARG;
  if (r->tcols) report_close(r);
  if (!r->in_list) sb_puts(&r->body, "<ul class=\"files\">\n");
  r->in_list = 1;
  sb_puts(&r->body, "<li><a href=\"");
  html_url(&r->body, relpath);
  sb_puts(&r->body, "\">");
  html_text(&r->body, text ? text : relpath);
  sb_puts(&r->body, "</a></li>\n");
  return report_status(r);
}

static const char report_css[] =
    "body{font-family:-apple-system,'Segoe UI',Helvetica,Arial,sans-serif;color:#222;"
    "max-width:980px;margin:2em auto;padding:0 1em;line-height:1.45}\n"
    "h1{font-size:1.6em;border-bottom:2px solid #1f77b4;padding-bottom:.3em}\n"
    "h2{font-size:1.25em;margin-top:1.8em;color:#1f4e79}\n"
    "table{border-collapse:collapse;margin:1em 0;font-size:.95em}\n"
    "caption{text-align:left;font-weight:600;padding-bottom:.4em}\n"
    "th,td{border:1px solid #ccc;padding:.3em .7em}\n"
    "th{background:#f0f4f8;text-align:left}\n"
    "td.num{text-align:right;font-variant-numeric:tabular-nums}\n"
    "tbody tr:nth-child(even){background:#fafafa}\n"
    "figure{margin:1.2em 0}\nimg{max-width:100%;height:auto;border:1px solid #ddd}\n"
    "figcaption{font-size:.9em;color:#555;margin-top:.3em}\n"
    "ul.files{padding-left:1.2em}\na{color:#1f77b4}\n";

int ctba_report_write(ctba_report *r, const char *path, char *err, size_t errlen) {
  bg_afile *af;
  FILE *out;
  int rc;
  if (!r) return BG_EARG;
  report_close(r);
  if (r->body.oom) {
    return bg_cli_err(err, errlen, BG_ENOMEM, "out of memory");
  }
  {
    sbuf head = {0};
    sb_puts(&head, "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
                   "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n"
                   "<title>");
    html_text(&head, r->title);
    sb_puts(&head, "</title>\n<style>\n");
    sb_puts(&head, report_css);
    sb_puts(&head, "</style>\n</head>\n<body>\n<h1>");
    html_text(&head, r->title);
    sb_puts(&head, "</h1>\n");
    if (head.oom) {
      sb_free(&head);
      return bg_cli_err(err, errlen, BG_ENOMEM, "out of memory");
    }
    rc = bg_afile_open(&af, path, err, errlen);
    if (rc) {
      sb_free(&head);
      return rc;
    }
    out = bg_afile_stream(af);
    fwrite(head.p, 1, head.len, out);
    sb_free(&head);
  }
  if (r->body.len) fwrite(r->body.p, 1, r->body.len, out);
  fputs("</body>\n</html>\n", out);
  return bg_afile_commit(&af, err, errlen);
}

