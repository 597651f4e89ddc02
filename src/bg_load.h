/*
** bg_load.h -- model texts: files read whole, texts registered from memory, and `import`.
**
** Between the parser and the elaborator: the loader keeps every text of a model (the first one
** loaded as the top level is the model, the others contribute subsystem definitions), parses
** each as it arrives, and before elaboration follows the `import` statements of every text,
** reading each imported file once (a registered name first, then a file beside the importing
** one).  The subsystem table of all texts lives here.
*/
#ifndef BG_LOAD_H
#define BG_LOAD_H

#include "bg_err.h"
#include "bg_parse.h"

typedef struct bg_source {
  char *name;        /* path or registered name */
  char *dir;         /* directory for imports ("" for memory) */
  char *text;
  struct bg_source *next;
  bg_stmt *stmts;    /* top-level statements */
  int nstmts;
} bg_source;

typedef struct {
  bg_source *sources;     /* in the order loaded */
  bg_source *top;         /* the model; NULL until one is loaded */
  bg_subsys_table subs;   /* every text's subsystems */
} bg_sources;

/* Read a model file whole into *out (bg_free it).  Refuses what is not a regular file, a file
** over 64 MiB and a file with NUL bytes; the message is placed at loc when one is given. */
int bg_load_read(const char *path, const bg_loc *loc, char **out, bg_err *err);
/* Register text (owned from now on, freed on failure too) under name, with dir the folder its
** imports are read from, and parse it.  top: it is the model (an error if one is loaded). */
int bg_load_text(bg_sources *S, const char *name, const char *dir, char *text, int top, bg_err *err);
/* The folder of path, where its imports are looked for: "." when path has none. */
void bg_load_dir(const char *path, char *dir, size_t n);
/* Follow every text's imports (once each): 0 or a status. */
int bg_load_imports(bg_sources *S, bg_err *err);
/* Free the statement arrays once the graph is built (their arenas stay: the graph uses them). */
void bg_load_release(bg_sources *S);
void bg_load_free(bg_sources *S);

#endif
