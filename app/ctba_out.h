/*
** ctba_out.h -- the output layer of the ctba application: everything a command writes.
**
** A command computes its K&C or handling results into a ctba_table (named columns with units,
** one double per cell, stored column by column), then hands the table to the writers below,
** one unit per kind of output:
**   ctba_table.c     the table and its CSV form
**   ctba_mat.c       MATLAB .mat files (libmatio)
**   ctba_plot.c      PNG/SVG figures of panels and series (PLplot)
**   ctba_html.c      the HTML report page that links them all
**   ctba_progress.c  a progress bar on a terminal
** The JSON summary (bg_json), the output files that appear whole or not at all (bg_afile) and
** folders (bg_cli_mkdir_p) come from the command-line support layer, bg_cli.h, which the `bg`
** command shares.
**
** Conventions (those of bg.h).  Calls that can fail return an int status: 0 (BG_OK) or a
** negative bg_status code (BG_ENOMEM, BG_EIO, BG_EARG, BG_ESTATE, BG_ENAME).  Functions that
** touch the file system take `char *err, size_t errlen`: on failure a one-line reason naming
** the file is written there (err may be NULL).  Objects are created by *_new (NULL when out of
** memory) and destroyed by *_free(&p), which accepts NULL and clears the pointer.  Strings and
** arrays passed in are copied unless a comment says otherwise; pointers returned are owned by
** the object and live until it is changed or freed.  All allocation goes through bg_malloc.
** None of this is thread-safe (PLplot keeps global state); use it from one thread.
*/
#ifndef CTBA_OUT_H
#define CTBA_OUT_H

#include <stddef.h>
#include <stdio.h>

#include "bg.h"
#include "bg_cli.h"

#ifdef __cplusplus
extern "C" {
#endif

/* ---- column tables ------------------------------------------------------------------------ */

/* Named columns with units ("t" [s], "yaw_rate" [deg/s]), rows appended one at a time.
** Columns are fixed once the first row is appended.  Values are stored column-major, so
** ctba_table_column() gives a contiguous array of nrows doubles. */
typedef struct ctba_table ctba_table;

ctba_table *ctba_table_new(void);
void ctba_table_free(ctba_table **t);
/* Add a column; unit may be NULL or "" (dimensionless).  BG_ENAME if the name is empty or
** already used, BG_ESTATE once rows exist. */
int ctba_table_add_column(ctba_table *t, const char *name, const char *unit);
/* Append one row of ncols values (in column order). */
int ctba_table_append_row(ctba_table *t, const double *values);
size_t ctba_table_ncols(const ctba_table *t);
size_t ctba_table_nrows(const ctba_table *t);
const char *ctba_table_name(const ctba_table *t, size_t col);   /* NULL if col out of range */
const char *ctba_table_unit(const ctba_table *t, size_t col);   /* "" when dimensionless */
const double *ctba_table_column(const ctba_table *t, size_t col); /* nrows values, or NULL */
int ctba_table_find(const ctba_table *t, const char *name);     /* column index, -1 if none */

/* A double as %.<prec>g, with NaN, Inf and -Inf spelled out (CSV and HTML cells). */
void ctba_fmt_double(char *buf, size_t n, double v, int prec);

/* CSV: one header row of "name [unit]" fields ("name" alone when dimensionless; quoted per
** RFC 4180 when needed), then one line per row, numbers as %.9g, NaN/Inf as NaN, Inf, -Inf. */
int ctba_table_print_csv(const ctba_table *t, FILE *out);
int ctba_table_write_csv(const ctba_table *t, const char *path, char *err, size_t errlen);

/* MATLAB MAT 5 file: each column as an nrows x 1 double variable named after the column,
** made a valid MATLAB identifier (other characters -> '_', a leading non-letter gets an "x"
** prefix, at most 63 characters, clashes get "_2", "_3"...), plus a struct "units" whose field
** for each variable holds its unit as a char array. */
int ctba_table_write_mat(const ctba_table *t, const char *path, char *err, size_t errlen);

/* The MATLAB variable name for a column name (as used by ctba_table_write_mat, but without
** clash resolution); writes at most outlen bytes including the terminator. */
void ctba_mat_identifier(const char *name, char *out, size_t outlen);

/* ---- plots ----------------------------------------------------------------------------------- */

/* A figure of nrows x ncols panels (PLplot).  Each panel has a title, axis labels (put the
** unit in the label: "yaw rate [deg/s]") and any number of series: lines, which get distinct
** colours and line styles in the order added, or marker-only series (measured data over a
** simulated curve).  Axes range over the finite data with a small margin; a flat series gets a
** band around its value.  The legend goes in the corner of the panel that covers least data.
** Text is UTF-8; '#' is shown literally (it is PLplot's escape character). */
typedef struct ctba_figure ctba_figure;

/* title (may be NULL) is drawn above all panels; the default size is 900 x 600 px. */
ctba_figure *ctba_figure_new(int nrows, int ncols, const char *title);
void ctba_figure_free(ctba_figure **f);
int ctba_figure_set_size(ctba_figure *f, int width_px, int height_px);
/* Panels are numbered row by row from 0.  Any text may be NULL. */
int ctba_figure_panel(ctba_figure *f, int panel, const char *title, const char *xlabel,
                      const char *ylabel);
/* Add a series of n points (copied); label NULL leaves it out of the legend.  Non-finite
** points are skipped (a line breaks there). */
int ctba_figure_line(ctba_figure *f, int panel, const char *label, const double *x,
                     const double *y, size_t n);
int ctba_figure_markers(ctba_figure *f, int panel, const char *label, const double *x,
                        const double *y, size_t n);
/* Render to path atomically; the format follows the extension: ".png" (PLplot device
** pngcairo) or ".svg" (svgcairo, else svg).  BG_EARG for another extension, BG_EIO if the
** device is not installed or the file cannot be written. */
int ctba_figure_write(const ctba_figure *f, const char *path, char *err, size_t errlen);

/* ---- HTML report ------------------------------------------------------------------------------ */

/* A self-contained HTML page (inline CSS, no external resources) built in order: sections,
** paragraphs, tables, images and links to data files.  All text is HTML-escaped; paths are
** used as given (relative to the report) with unsafe characters percent-encoded. */
typedef struct ctba_report ctba_report;

ctba_report *ctba_report_new(const char *title);
void ctba_report_free(ctba_report **r);
int ctba_report_section(ctba_report *r, const char *heading);
int ctba_report_paragraph(ctba_report *r, const char *text);
/* A table: begin with the header cells, add rows, end.  Rows of text cells, or a label cell
** followed by numbers (%.6g, NaN/Inf shown as such). */
int ctba_report_table_begin(ctba_report *r, const char *caption, size_t ncols,
                            const char *const *header);
int ctba_report_table_row(ctba_report *r, const char *const *cells);
int ctba_report_table_row_values(ctba_report *r, const char *label, const double *values);
int ctba_report_table_end(ctba_report *r);
int ctba_report_image(ctba_report *r, const char *relpath, const char *caption);
/* A link to a data file, listed with neighbouring links; text NULL shows the path. */
int ctba_report_link(ctba_report *r, const char *relpath, const char *text);
/* Close the page and write it atomically (the report may be written again later). */
int ctba_report_write(ctba_report *r, const char *path, char *err, size_t errlen);

/* ---- progress ------------------------------------------------------------------------------- */

/* "\r[########............] 42% step-steer" on a terminal, redrawn when the percentage
** changes; nothing at all when the stream is not a terminal.  A plain value (no allocation);
** the fields are private.  label is not copied and must outlive the progress. */
typedef struct ctba_progress {
  FILE *out;
  const char *label;
  int active;
  int last_pct;
} ctba_progress;

/* stream is normally stderr. */
void ctba_progress_begin(ctba_progress *p, FILE *stream, const char *label);
void ctba_progress_update(ctba_progress *p, double fraction);   /* 0..1, clamped */
void ctba_progress_end(ctba_progress *p);                        /* 100% and a newline */

#ifdef __cplusplus
}
#endif
#endif
