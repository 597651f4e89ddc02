/*
** ctba_serve.h -- inside `ctba serve`: what the evaluation path (ctba_serve_eval.c), the JSON
** layer of the service (ctba_serve_json.c) and the HTTP server (ctba_serve.c) share.  Not part
** of the application's interface (ctba.h), which only gains the command.
**
** One evaluation path.  Every answer of the service comes from ctba_eval_run: a design (the
** server's base parameter set with NAME=VALUE[UNIT] overrides applied exactly as --set applies
** them, then validated) evaluated for a set of analyses on a workspace.  A workspace holds the
** compositions compiled once (the K&C rig, the vehicle for the step steer, the vehicle for the
** modes) and a parameter set of its own; a request only pushes the design's values into them.
** Workspaces live in a pool, one per worker thread of the server, each taken by its worker.
**
** Thread safety.  Each workspace is used by one thread at a time.  udunits2, under every unit
** conversion (parameter values with units, model compilation), keeps global parser state, so
** the calls that may reach it are serialised by one process-wide lock (ctba_eval_units_lock).
** Everything else a request touches is its own: models, solver contexts, tables, JSON.  PLplot
** is never used on this path (the K&C JSON is written with no output folder).
*/
#ifndef CTBA_SERVE_H
#define CTBA_SERVE_H

#include "ctba.h"
#include "ctba_out.h"

#include <stddef.h>

/* ---- the evaluation path (ctba_serve_eval.c) ----------------------------------------------- */

/* Analyses, as bits. */
#define CTBA_EVAL_ANALYSIS_LIST(X)                      \
  X(KC, "kc", "kc")                                     \
  X(STEP, "step-steer", "step_steer")                   \
  X(MODES, "modes", "modes")
enum {
#define X(id, name, key) CTBA_EVAL_BIT_##id,
  CTBA_EVAL_ANALYSIS_LIST(X)
#undef X
  CTBA_EVAL_NANALYSES
};
#define CTBA_EVAL_KC (1u << CTBA_EVAL_BIT_KC)
#define CTBA_EVAL_STEP (1u << CTBA_EVAL_BIT_STEP)
#define CTBA_EVAL_MODES (1u << CTBA_EVAL_BIT_MODES)
const char *ctba_eval_analysis_name(int bit);   /* "step-steer" (request), NULL out of range */
const char *ctba_eval_analysis_key(int bit);    /* "step_steer" (response key) */

#define CTBA_EVAL_MAX_SETS 128   /* overrides per design, as --set on the command line */

/* A design and what to compute for it.  The strings are the caller's. */
typedef struct {
  const char *text, *text_name;   /* a parameter file's text read first (NULL: none), its name */
  const char *sets[CTBA_EVAL_MAX_SETS];   /* "k_ty=90000", "EI_s=39 kN m^2": --set semantics */
  const char *set_names[CTBA_EVAL_MAX_SETS];  /* where each came from, for messages: "params.k_ty" */
  int nsets;
  unsigned analyses;              /* CTBA_EVAL_* */
  int kc_steps;                   /* load steps per K&C test (50 when <= 0) */
  ctba_step_opts step;            /* the step steer's conditions */
  double modes_speed_kph;         /* the speed of the modes (65 when <= 0) */
} ctba_eval_req;
void ctba_eval_req_init(ctba_eval_req *r);   /* no design change, no analysis, CLI defaults */

/* The answer.  Owned by the caller (ctba_eval_out_free); params points into the workspace and
** stays valid until the workspace's next call. */
typedef struct {
  const ctba_ctx *ctx;            /* the design evaluated (ctx->params) */
  ctba_kc_result kc[CTBA_KC_NTESTS];
  int nkc;
  ctba_step_result step;
  int have_step;
  ctba_mode *modes;
  int nmodes;
  double modes_speed_kph;
  /* on failure: which part failed */
  int design_error;               /* 1: the design was refused (a 4xx: bad name, unit, value) */
  const char *field;              /* for a design error: set_names[i] or "file" at fault, or NULL */
  int failed_analysis;            /* bit of the analysis that failed, -1 for none */
} ctba_eval_out;
void ctba_eval_out_free(ctba_eval_out *o);

typedef struct ctba_eval_ws ctba_eval_ws;
typedef struct ctba_eval_pool ctba_eval_pool;

/* n workspaces for the base context (parameters, --model-dir), each compiled now.  The base
** context must outlive the pool.  Free with ctba_eval_pool_free (accepts NULL, clears it). */
int ctba_eval_pool_new(const ctba_ctx *base, int n, ctba_eval_pool **pool, char *err, size_t errlen);
void ctba_eval_pool_free(ctba_eval_pool **pool);
/* A free workspace (waits for one), and back. */
ctba_eval_ws *ctba_eval_acquire(ctba_eval_pool *pool);
void ctba_eval_release(ctba_eval_pool *pool, ctba_eval_ws *ws);

/* Evaluate the design of req for its analyses.  0, or a status with the message in err and
** out->design_error / field / failed_analysis saying what failed; out is filled either way
** (free it).  With no analysis the design is only made and checked (out->ctx->params). */
int ctba_eval_run(ctba_eval_ws *ws, const ctba_eval_req *req, ctba_eval_out *out, char *err, size_t errlen);

/* The lock that serialises udunits2 for the whole process: anything outside ctba_eval_run that
** converts units or compiles a model while the server runs takes it. */
void ctba_eval_units_lock(void);
void ctba_eval_units_unlock(void);

/* ---- the JSON of the service (ctba_serve_json.c) --------------------------------------------- */

#define CTBA_SERVE_MAX_BODY (1u << 20)   /* bytes of a request body; more: 413 */

/* A POST /api/run request as read from its JSON body: the design and analyses (req, whose
** strings point into the request), which curves to send, and measured K&C data. */
typedef struct ctba_serve_run ctba_serve_run;

/* Read a body (JSON, len bytes, need not be NUL-terminated).  kind: "run" for /api/run (design,
** analyses, options, measured data), "design" for the routes that only need the design
** (/api/params/file, /api/params/read: params and an optional "file": {"name", "text"}).  On a
** bad request returns NULL with the reason in err and the field at fault ("params.k_ty",
** "analyses[1]", "" for the body as a whole) in field. */
ctba_serve_run *ctba_serve_run_parse(const char *body, size_t len, const char *kind, char *err, size_t errlen,
                                     char *field, size_t fieldlen);
void ctba_serve_run_free(ctba_serve_run **r);
const ctba_eval_req *ctba_serve_run_req(const ctba_serve_run *r);

/* The answer of /api/run as JSON text (*text: the caller's, bg_free): "design", one member
** per analysis with the keys of the matching --json output plus "curves" and "metric_list",
** "warnings" and "elapsed_ms".  The measured data of the request (if any) is checked and
** compared through the K&C writer; a refused file is BG_ESYNTAX with "NAME:LINE:COL: error:
** ..." in err. */
int ctba_serve_run_answer(const ctba_serve_run *r, const ctba_eval_out *out, double elapsed_ms, char **text,
                          char *err, size_t errlen);

/* GET /api/params: every parameter of the set with its unit, display unit, slider range,
** meaning, symbol, section, flags, default, value, whether it was given and whether derived;
** and the metric definitions (label, unit, typical range) the page shades.  units converts the
** display units (taken under the units lock). */
int ctba_serve_params_json(const ctba_params *p, bg_units *units, bg_json *j, char *err, size_t errlen);
/* The design as {"values": {NAME: SI}, "given": {NAME: SI}} (given: the explicit ones). */
void ctba_serve_design_json(const ctba_params *p, bg_json *j);

/* {"error": msg, "field": field} (field omitted when NULL or ""). */
void ctba_serve_error_json(bg_json *j, const char *msg, const char *field);

/* ---- the embedded page (generated from web/ at build time) ---------------------------------- */

typedef struct {
  const char *path;          /* "/", "/app.js", "/assets/uPlot.iife.min.js" */
  const char *type;          /* Content-Type */
  const unsigned char *data;
  size_t len;
} ctba_web_asset;
const ctba_web_asset *ctba_web_asset_find(const char *path);   /* NULL if none */

#endif
