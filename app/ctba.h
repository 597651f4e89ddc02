/*
** ctba.h -- the CTBA application layer: the paper's vehicle as bond-graph files compiled by the
** engine (bg.h), and the tests engineers run on it.
**
**   ctba_vehicle.c   build a composition (vehicle.bg on the road, rig.bg on the K&C rig) from
**                    the embedded model files or a folder, with a parameter set pushed in
**   ctba_kc.c        SPMD kinematics & compliance tests (bump, roll, lateral, brake lock)
**   ctba_dyn.c       step steer (ISO 7401 metrics) and scenario simulation
**   ctba_report.c    the report: K&C + step steer + modes in one folder
**   ctba_main.c      the `ctba` command
** Every command takes the common options parsed by ctba_ctx_parse().  Status codes are the
** engine's (bg_status); messages go into the caller's buffer.  Nothing here writes state
** equations by hand: the equations of every composition come out of the engine.
*/
#ifndef CTBA_H
#define CTBA_H

#include "bg.h"
#include "ctba_params.h"

#include <stddef.h>
#include <stdio.h>

/* Options every command shares. */
typedef struct {
  ctba_params *params;       /* the vehicle: defaults, --params FILE, --set NAME=VALUE */
  const char *model_dir;     /* --model-dir DIR: read the .bg files from DIR, not the built-in ones */
  const char *out_dir;       /* --out DIR */
  int json;                  /* --json: JSON summary on stdout */
  int quiet;                 /* --quiet: no progress, no chatter */
} ctba_ctx;

/* Parse the common options out of argv (they may appear anywhere); the rest is left in
** argv[0..*argc) in order.  Applies --params and --set to ctx->params (created here), then
** validates it.  Returns 0, or prints the error to stderr and returns nonzero. */
int ctba_ctx_parse(ctba_ctx *ctx, int *argc, char **argv);
void ctba_ctx_free(ctba_ctx *ctx);

/* Build and compile a composition ("vehicle.bg", "rig.bg", or any file of the model folder)
** and push every model parameter of ctx->params into it.  *out is the caller's (bg_model_free).
** On failure returns a status with the message in err. */
int ctba_build(const ctba_ctx *ctx, const char *top, bg_model **out, char *err, size_t errlen);

/* Push the parameter set into an already compiled model (e.g. after changing a value). */
int ctba_push_params(const ctba_params *p, bg_model *m, char *err, size_t errlen);

/* The text of a built-in model file, or NULL. */
const char *ctba_model_text(const char *name);
/* Names of the built-in model files, NULL-terminated. */
const char *const *ctba_model_names(void);

/* Index of the named output / input / state, or -1 with a message in err (a model bug). */
int ctba_out_index(const bg_model *m, const char *name, char *err, size_t errlen);
int ctba_in_index(const bg_model *m, const char *name, char *err, size_t errlen);

/* Static equilibrium of the vehicle under gravity at rest (U = 0 regime): x receives the
** state (nstates). */
int ctba_static_equilibrium(bg_model *m, double *x, char *err, size_t errlen);

/* ---- results shared by the commands and the report ---------------------------------- */

typedef struct ctba_table ctba_table;   /* ctba_out.h */

typedef struct {
  char name[64];             /* JSON key, e.g. "wheel_rate_N_per_mm" */
  char label[96];            /* for tables, e.g. "wheel rate" */
  char unit[24];             /* display unit, e.g. "N/mm" */
  double value;
} ctba_metric;

#define CTBA_MAX_METRICS 24

/* K&C tests (ctba_kc.c). */
typedef enum { CTBA_KC_BUMP, CTBA_KC_ROLL, CTBA_KC_LATERAL, CTBA_KC_BRAKE_LEFT, CTBA_KC_BRAKE_RIGHT, CTBA_KC_NTESTS } ctba_kc_test;
const char *ctba_kc_test_name(ctba_kc_test t);       /* "bump", ..., "brake-left" */
const char *ctba_kc_test_key(ctba_kc_test t);        /* JSON key: "bump", ..., "brake_left" */

typedef struct {
  ctba_kc_test test;
  ctba_table *curves;        /* one row per load step; owned, freed by ctba_kc_result_free */
  ctba_metric metrics[CTBA_MAX_METRICS];
  int nmetrics;
} ctba_kc_result;

/* Run one test with steps load steps (50 when <= 0) on the K&C rig. */
int ctba_kc_run(const ctba_ctx *ctx, ctba_kc_test test, int steps, ctba_kc_result *res, char *err, size_t errlen);
void ctba_kc_result_free(ctba_kc_result *r);

/* Step steer (ctba_dyn.c). */
typedef struct {
  double speed_kph;          /* 65 */
  double steer_deg;          /* 3, front road-wheel angle, to the left */
  double ramp_s;             /* 0.1: duration of the steering ramp */
  double t_step_s;           /* 0.5: time the ramp starts */
  double t_end_s;            /* 4 */
} ctba_step_opts;
void ctba_step_opts_default(ctba_step_opts *o);

typedef struct {
  ctba_table *hist;          /* time histories; owned */
  ctba_metric metrics[CTBA_MAX_METRICS];   /* ISO 7401 metrics */
  int nmetrics;
} ctba_step_result;

int ctba_step_steer_run(const ctba_ctx *ctx, const ctba_step_opts *o, ctba_step_result *res, char *err, size_t errlen);
void ctba_step_result_free(ctba_step_result *r);

/* Modes (ctba_modes.c): eigenvalues of the vehicle linearised at speed, each named by the
** motion that holds most of its energy ("body bounce", "roll", "wheel hop front", ...). */
typedef struct {
  double re, im, freq_hz, zeta;
  char name[64];
} ctba_mode;
int ctba_modes_run(const ctba_ctx *ctx, double speed_kph, ctba_mode **modes, int *nmodes, char *err, size_t errlen);

/* Commands (argv excludes the command word; common options already removed). */
int ctba_cmd_modes(ctba_ctx *ctx, int argc, char **argv);
int ctba_cmd_kc(ctba_ctx *ctx, int argc, char **argv);
int ctba_cmd_step_steer(ctba_ctx *ctx, int argc, char **argv);
int ctba_cmd_simulate(ctba_ctx *ctx, int argc, char **argv);
int ctba_cmd_report(ctba_ctx *ctx, int argc, char **argv);

#endif
