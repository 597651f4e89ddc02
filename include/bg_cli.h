/*
** bg_cli.h -- the command-line support layer: what a command built on the engine needs besides
** the engine, shared by the `bg` command and the `ctba` application.
**
** Layering.  include/bg.h is the engine: bond graphs in, equations and numbers out, no files
** written, no command line.  This header is the layer above it and below the commands
** (src/bg_main.c, app/): messages, paths, output files that appear whole or not at all, line
** and CSV reading, NAME=VALUE[UNIT] assignments checked against a declared unit, JSON through
** jansson, Graphviz rendering, did-you-mean and the version.  It is a header of its own rather
** than a section of bg.h because a program that embeds the engine needs none of it, and because
** it brings dependencies (jansson, a Graphviz process) that the engine does not have.  It uses
** the engine's conventions: int status (0 or a negative bg_status), messages written into the
** caller's `char *err, size_t errlen` (err may be NULL), handles created by *_open / *_new and
** released by a call that takes `T **`, accepts NULL and clears the pointer, all allocation
** through the engine's allocator (bg_malloc), so the out-of-memory tests reach it.
*/
#ifndef BG_CLI_H
#define BG_CLI_H

#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>

#include "bg.h"

#ifdef __cplusplus
extern "C" {
#endif

#if defined(__GNUC__)
#define BG_CLI_PRINTF(f, a) __attribute__((format(printf, f, a)))
#else
#define BG_CLI_PRINTF(f, a)
#endif

/* "0.1.0": the version of the engine and its commands (for --version). */
BG_API const char *bg_cli_version(void);

/* ---- messages ------------------------------------------------------------------------------ */

/* Write the message into err (NULL or errlen 0: nothing) and return status, so that a failure
** reads `return bg_cli_err(err, errlen, BG_EIO, "cannot open '%s'", path);`. */
BG_API int bg_cli_err(char *err, size_t errlen, int status, const char *fmt, ...) BG_CLI_PRINTF(4, 5);
/* The same with a location, in the form of every input error:
** "file:line:col: error: message" ("file: error: ..." when line is 0, "error: ..." when file is
** NULL). */
BG_API int bg_cli_err_at(char *err, size_t errlen, int status, const char *file, int line, int col,
                         const char *fmt, ...) BG_CLI_PRINTF(7, 8);
BG_API int bg_cli_verr_at(char *err, size_t errlen, int status, const char *file, int line, int col,
                          const char *fmt, va_list ap);
/* The candidate closest to word (case-insensitive edit distance), or NULL when none is close
** enough to suggest: at most 2 edits for words under 6 characters, half the length beyond. */
BG_API const char *bg_cli_closest(const char *word, const char *const *candidates, int n);

/* ---- paths ----------------------------------------------------------------------------------- */

/* Bytes of path's folder part including its last '/', 0 when path has no '/'. */
BG_API size_t bg_cli_dirlen(const char *path);
/* name read beside the file base ("DIR/name" for base "DIR/file"; name unchanged when it is
** absolute or base has no folder) into out; BG_EARG when it does not fit in n bytes. */
BG_API int bg_cli_path_beside(char *out, size_t n, const char *base, const char *name);
/* Whether an executable of this name is on PATH. */
BG_API int bg_cli_have_program(const char *name);
/* mkdir -p: create dir and any missing parents (mode 0777 & ~umask).  An existing directory is
** fine; an existing non-directory is BG_EIO. */
BG_API int bg_cli_mkdir_p(const char *dir, char *err, size_t errlen);

/* ---- output files that appear whole or not at all -------------------------------------------- */

/* A file being written: a temporary made by mkstemp in the destination's folder
** ("DIR/.NAME.XXXXXX"), renamed over the destination by bg_afile_commit (after flush and
** fsync) or removed by bg_afile_abort.  A destination that exists and is not a regular file
** (a symbolic link, a folder, a device) is refused at open.  The final file gets mode
** 0666 & ~umask.  On every failure the temporary is removed and the destination untouched.
** bg_afile_open_named is for libraries that open the file by name (matio, PLplot, Graphviz):
** the stream is closed and the library writes bg_afile_tmpname(). */
typedef struct bg_afile bg_afile;

BG_API int bg_afile_open(bg_afile **af, const char *path, char *err, size_t errlen);
BG_API int bg_afile_open_named(bg_afile **af, const char *path, char *err, size_t errlen);
BG_API FILE *bg_afile_stream(bg_afile *af);           /* owned by af: do not fclose it */
BG_API const char *bg_afile_tmpname(const bg_afile *af);
BG_API int bg_afile_commit(bg_afile **af, char *err, size_t errlen);  /* frees af either way */
BG_API void bg_afile_abort(bg_afile **af);            /* accepts NULL or *af == NULL */

/* Render DOT text to an SVG file through Graphviz's `dot` (run without a shell): write_dot
** writes the DOT text to the stream it is given and returns 0 or a status.  The SVG appears
** whole or not at all.  BG_EIO when Graphviz is missing or fails. */
BG_API int bg_cli_dot_svg(const char *svg_path, int (*write_dot)(void *ud, FILE *dot), void *ud,
                          char *err, size_t errlen);

/* ---- reading lines and CSV cells --------------------------------------------------------------- */

/* A text file read line by line, lines of any length.  bg_lines_next gives the next line without
** its end of line ("\n" or "\r\n"): 1 and *line (owned by the reader, valid until the next call),
** 0 at the end of the file, or BG_EIO (read error), BG_ENOMEM, BG_ESYNTAX (a NUL byte in the
** line) with "file:line:col: error: ..." in err.  bg_lines_number is the line just read. */
typedef struct bg_lines bg_lines;

BG_API int bg_lines_open(bg_lines **r, const char *path, char *err, size_t errlen);
BG_API int bg_lines_next(bg_lines *r, const char **line, size_t *len, char *err, size_t errlen);
BG_API int bg_lines_number(const bg_lines *r);
BG_API void bg_lines_close(bg_lines **r);

/* Split a line at each sep into cells trimmed of blanks: beg[k], end[k] for k < maxc.  Returns
** the number of cells in the line, which may exceed maxc. */
BG_API int bg_csv_split(const char *line, char sep, int maxc, const char **beg, const char **end);

/* ---- NAME = VALUE [UNIT] ----------------------------------------------------------------------- */

/* One assignment, the syntax of `--set` and of parameter files:
**   NAME = VALUE [UNIT] [# comment]      e.g. "k_s=16kN/m", "L_T = 450 mm"
** NAME is a letter or '_' then letters, digits, '_'; VALUE a decimal number (sign, digits,
** point, exponent: no hex, inf or nan); UNIT any udunits2 string up to a '#', blanks around it
** dropped.  Columns are 1-based. */
typedef struct {
  char name[64];
  int name_col;
  double value;          /* as written, in UNIT */
  int value_col;
  char unit[256];        /* "" when none was given */
  int unit_col;
} bg_assign;

/* Parse one line (no newline) of file (a name for messages, "--set" for an option) at lineno.
** Returns 1 with *a filled, 0 for a blank or comment-only line, or BG_ESYNTAX / BG_EUNIT with
** "file:line:col: error: ..." in err.  check_name (may be NULL) is called as soon as the name is
** read, before the rest is looked at, so that an unknown name is the error reported; it returns
** 0 or writes its own located message and returns a status, which is passed on. */
BG_API int bg_assign_parse(const char *line, const char *file, int lineno, bg_assign *a,
                           int (*check_name)(void *ud, const bg_assign *a, char *err, size_t errlen),
                           void *ud, char *err, size_t errlen);

/* The value in SI.  With declared (a udunits2 unit, such as a parameter's declared unit) the
** assignment's unit must have its dimension: "--set V=3kg" on a parameter in volts is BG_EUNIT.
** declared NULL or "": any unit.  No unit: the value is taken as SI.  The reason goes to uerr. */
BG_API int bg_assign_si(bg_units *u, const bg_assign *a, const char *declared, double *si, char *uerr,
                        size_t uerrlen);

/* ---- JSON ------------------------------------------------------------------------------------ */

/* A JSON document built in order, with jansson doing the writing: pretty-printed with a 2-space
** indent and keys in the order given; a number that is a whole number of magnitude below 1e15
** is written as an integer ("65"), any other finite one with 17 significant digits (so it reads
** back as the same double), NaN and infinities as null; invalid UTF-8 in a string becomes
** U+FFFD.  A call that would make the document invalid (a key outside an object, a value without
** a key inside one, a mismatched end, a second top-level value) fails with BG_ESTATE, and so does
** every call after it; the reason is in bg_json_errmsg().  The text is written when the document
** is finished. */
typedef struct bg_json bg_json;

/* Keep the text (read it with bg_json_text) ... */
BG_API bg_json *bg_json_new(void);
/* ... or write it to a stream, which stays the caller's, at bg_json_finish. */
BG_API bg_json *bg_json_new_stream(FILE *out);
BG_API void bg_json_free(bg_json **j);
BG_API const char *bg_json_errmsg(const bg_json *j);      /* "" if no error */

BG_API int bg_json_begin_object(bg_json *j);
BG_API int bg_json_end_object(bg_json *j);
BG_API int bg_json_begin_array(bg_json *j);
BG_API int bg_json_end_array(bg_json *j);
BG_API int bg_json_key(bg_json *j, const char *key);       /* inside an object, before each value */
BG_API int bg_json_number(bg_json *j, double v);
BG_API int bg_json_integer(bg_json *j, long long v);
BG_API int bg_json_string(bg_json *j, const char *s);      /* NULL writes null */
BG_API int bg_json_bool(bg_json *j, int v);
BG_API int bg_json_null(bg_json *j);
BG_API int bg_json_number_array(bg_json *j, const double *v, size_t n);
/* Check the document is complete (one top-level value, everything closed), write it (stream
** writers) and end it with a newline.  Further calls fail. */
BG_API int bg_json_finish(bg_json *j);
/* The text (buffer writers, after bg_json_finish; "" before and for stream writers); owned by j. */
BG_API const char *bg_json_text(const bg_json *j, size_t *len);
/* Finish a buffer writer and write its text to path through a bg_afile. */
BG_API int bg_json_write_file(bg_json *j, const char *path, char *err, size_t errlen);

#ifdef __cplusplus
}
#endif
#endif
