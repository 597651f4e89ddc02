/*
** ctba.h -- the CTBA application layer: the paper's vehicle as bond-graph files compiled by the
** engine (bg.h), and the tests engineers run on it.
**
**   ctba_params.c    the parameter set (ctba_params.h): table, reader, derivations, writer
**   ctba_build.c     build a composition (vehicle.bg on the road, rig.bg on the K&C rig) from
**                    the embedded model files or a folder, with a parameter set pushed in
**   ctba_kc.c        SPMD kinematics & compliance tests on the rig (bump, roll, lateral, brake)
**   ctba_kc_write.c  K&C measured data, comparison, curves, plots, JSON, table, `ctba kc`
**   ctba_dyn.c       the handling run, ISO 7401 analysis, the step steer (ctba_dyn.h inside)
**   ctba_scenario.c  scenario files and `ctba simulate`
**   ctba_dyn_write.c time histories written: CSV, .mat, figures, JSON
**   ctba_modes.c     eigenvalues named by motion, `ctba modes`
**   ctba_report.c    the report: K&C + step steer + modes in one folder
**   ctba_cmd.c       the commands static, equations, graph, params and step-steer
**   ctba_serve.c ctba_serve_eval.c ctba_serve_json.c   `ctba serve` (ctba_serve.h inside)
**   ctba_main.c      the `ctba` command line (getopt_long), the common options into ctba_ctx
**   ctba_table.c ctba_mat.c ctba_plot.c ctba_html.c ctba_progress.c   the outputs (ctba_out.h)
** The application includes only the public headers (bg.h, bg_cli.h) and its own.  Status
** codes are the engine's (bg_status); messages go into the caller's buffer.  Nothing here
** writes state equations by hand: the equations of every composition come out of the engine.
*/
#ifndef CTBA_H
#define CTBA_H

#include "bg.h"
#include "bg_cli.h"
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

/* The options of one command after the command line was read (getopt_long, ctba_main.c):
** the command's own options in the order given, each with its value (NULL for a flag), and the
** operands.  The common options are in the ctba_ctx. */
typedef enum {
  CTBA_OPT_SPEED = 256, CTBA_OPT_STEER, CTBA_OPT_RAMP, CTBA_OPT_T_END, CTBA_OPT_T_STEP, CTBA_OPT_SPEED_GAIN,
  CTBA_OPT_DT, CTBA_OPT_STEPS, CTBA_OPT_MEASURED, CTBA_OPT_LATEX, CTBA_OPT_RIG,
  CTBA_OPT_PORT, CTBA_OPT_BIND, CTBA_OPT_THREADS, CTBA_OPT_TIMEOUT
} ctba_opt_id;
typedef struct {
  ctba_opt_id id;
  const char *name;          /* "--speed", for messages */
  const char *arg;
} ctba_opt;
#define CTBA_MAX_OPTS 64
typedef struct {
  ctba_opt opt[CTBA_MAX_OPTS];
  int nopt;
  char **pos;                /* operands */
  int npos;
} ctba_args;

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

/* Run one test with steps load steps (50 when <= 0; steps + 1 rows from the unloaded end) on
** the K&C rig.  res is the caller's: ctba_kc_result_free.  Metric definitions: docs/kc.md. */
int ctba_kc_run(const ctba_ctx *ctx, ctba_kc_test test, int steps, ctba_kc_result *res, char *err, size_t errlen);
void ctba_kc_result_free(ctba_kc_result *r);   /* accepts NULL; frees curves */
/* A metric by JSON key ("wheel_rate_N_per_mm", "compliance_steer_deg_per_kN.left"), or NaN. */
double ctba_kc_metric(const ctba_kc_result *r, const char *key);

/* The rig compiled once (rig.bg with ctx's parameters, static equilibrium solved) and reused
** by any number of tests: each load step only sets the pad inputs and solves the equilibrium.
** range_scale multiplies the nominal load range of docs/kc.md (<= 0: 1).  Free with
** ctba_kc_rig_free (accepts NULL, clears the pointer). */
typedef struct ctba_kc_rig ctba_kc_rig;
int ctba_kc_rig_new(const ctba_ctx *ctx, ctba_kc_rig **rig, char *err, size_t errlen);
void ctba_kc_rig_free(ctba_kc_rig **rig);
int ctba_kc_rig_run(ctba_kc_rig *rig, ctba_kc_test test, int steps, double range_scale, ctba_kc_result *res, char *err, size_t errlen);
/* Push another parameter set into a compiled rig and solve its static state again: the rig then
** answers as one made by ctba_kc_rig_new with that set (no recompilation). */
int ctba_kc_rig_update(ctba_kc_rig *rig, const ctba_params *p, char *err, size_t errlen);
/* ntests tests on one rig into res[0..ntests); on failure every res[i] is left empty. */
int ctba_kc_run_tests(const ctba_ctx *ctx, const ctba_kc_test *tests, int ntests, int steps, double range_scale, ctba_kc_result *res, char *err, size_t errlen);

/* Write the results of nres tests: into dir (when not NULL; created) kc_KEY.csv (curves),
** kc_KEY.png and .svg (toe and camber vs load, as the paper's Fig. 8) and kc.json; with
** measured_csv (the format of docs/kc.md) also the measured markers on the plots and
** kc_comparison.csv.  When json is not NULL the members "bump", ..., "fit_ranges" and (with
** measured data) "comparison" go into its currently open object; when table is not NULL the
** metrics (and comparison) table is printed there.  The measured file is checked completely
** first: a bad file is refused with "FILE:LINE:COL: error: ..." in err and nothing written. */
int ctba_kc_write(const ctba_ctx *ctx, const ctba_kc_result *res, int nres, const char *dir, const char *measured_csv, bg_json *json, FILE *table, char *err, size_t errlen);

/* Step steer (ctba_dyn.c). */
typedef struct {
  double speed_kph;          /* 65 */
  double steer_deg;          /* 3, front road-wheel angle, to the left (negative: right) */
  double ramp_s;             /* 0.1: duration of the steering ramp (0: a true step) */
  double t_step_s;           /* 0.5: time the ramp starts */
  double t_end_s;            /* 4 */
  double speed_gain;         /* 1500 N m s/m: speed controller (model param speed_gain); 0 = free */
  double dt_out_s;           /* 0.005: sample interval of the time histories */
  double rtol, atol;         /* integrator tolerances: 1e-5, 1e-7 (see docs/dynamics.md) */
} ctba_step_opts;
void ctba_step_opts_default(ctba_step_opts *o);

typedef struct {
  ctba_table *hist;          /* time histories; owned */
  ctba_metric metrics[CTBA_MAX_METRICS];   /* ISO 7401 metrics, the JSON keys of docs/dynamics.md */
  int nmetrics;
  /* how the run went (not ISO metrics): */
  int settled;               /* yaw rate and lateral acceleration steady over the last 0.5 s */
  double speed_dev_max_kph;  /* max |U - U0| over the run */
  double drive_torque_ss_Nm; /* steady drive torque per rear wheel from the speed controller */
  double drive_torque_max_Nm;/* max |drive torque| per rear wheel */
} ctba_step_result;

int ctba_step_steer_run(const ctba_ctx *ctx, const ctba_step_opts *o, ctba_step_result *res, char *err, size_t errlen);
/* The same on a compiled vehicle composition m with the parameters already pushed (benchmarks,
** tests that reuse one model).  m's U0, speed_gain and inputs are changed. */
int ctba_step_steer_sim(bg_model *m, const ctba_step_opts *o, ctba_step_result *res, char *err, size_t errlen);
void ctba_step_result_free(ctba_step_result *r);   /* accepts NULL; frees hist */
/* Look up a metric by JSON key: its value, or NaN. */
double ctba_step_metric(const ctba_step_result *r, const char *key);
/* Write the time histories (DIR/step_steer.csv, .mat), the figures (step_steer.png/.svg,
** step_steer_tyres.png/.svg) and, when json is not NULL, the members "metrics", "run" and
** "files" into json's currently open object. */
int ctba_step_write(const ctba_step_result *r, const char *dir, bg_json *json, char *err, size_t errlen);
/* Only the JSON members of ctba_step_write ("metrics", "run"), no files. */
void ctba_step_json(const ctba_step_result *r, bg_json *json);

/* ISO 7401 analysis of one response channel y(t), n samples: t0 is the instant the input
** reaches 50 % of its final value; steady = mean over [t_end - 0.5 s, t_end]; response time =
** first 90 % crossing after t0 (linear interpolation); peak = first local maximum beyond 90 %
** (parabolic refinement), NaN times when there is none (then overshoot 0).  Signs are handled
** (a negative steady state is analysed as -y).  settled: max deviation from steady over the
** averaging window below 2 % of |steady|. */
typedef struct {
  double steady, response_time, peak_time, peak, overshoot_pct;
  int settled;
} ctba_response;
int ctba_response_analyse(const double *t, const double *y, size_t n, double t0, ctba_response *r);

/* Scenarios (docs/dynamics.md): a line-based file of speed, road, steer and torque inputs. */
typedef struct ctba_scenario ctba_scenario;
/* Parse a file; errors read "FILE:LINE:COL: error: ..." (status BG_ESYNTAX, BG_EUNIT, BG_EIO,
** BG_EVALUE).  *out is the caller's (ctba_scenario_free). */
int ctba_scenario_load(const char *path, ctba_scenario **out, char *err, size_t errlen);
void ctba_scenario_free(ctba_scenario **s);            /* accepts NULL; clears *s */
/* Simulate; *hist receives the time histories (caller's, ctba_table_free).  show_progress: draw
** a progress bar on stderr when it is a terminal. */
int ctba_scenario_run(const ctba_ctx *ctx, const ctba_scenario *s, int show_progress, ctba_table **hist,
                      char *err, size_t errlen);

/* Modes (ctba_modes.c): eigenvalues of the vehicle linearised at speed, each named by the
** motion that holds most of its energy ("body bounce", "roll", "wheel hop front", ...). */
typedef struct {
  double re, im, freq_hz, zeta;
  char name[64];
} ctba_mode;
int ctba_modes_run(const ctba_ctx *ctx, double speed_kph, ctba_mode **modes, int *nmodes, char *err, size_t errlen);
/* The same on a compiled vehicle composition m with the parameters already pushed; m's U0 and
** steering input are changed.  *modes is the caller's (bg_free). */
int ctba_modes_run_model(bg_model *m, double speed_kph, ctba_mode **modes, int *nmodes, char *err, size_t errlen);
/* The modes as the JSON array of `ctba modes --json` (name, re, im, freq_hz, damping_ratio). */
void ctba_modes_json(bg_json *j, const ctba_mode *md, int nm);

/* Commands: 0, 1 (a model or input error, message on stderr) or 2 (usage). */
int ctba_cmd_modes(ctba_ctx *ctx, const ctba_args *a);
int ctba_cmd_kc(ctba_ctx *ctx, const ctba_args *a);
int ctba_cmd_step_steer(ctba_ctx *ctx, const ctba_args *a);
int ctba_cmd_simulate(ctba_ctx *ctx, const ctba_args *a);
int ctba_cmd_report(ctba_ctx *ctx, const ctba_args *a);
int ctba_cmd_static(ctba_ctx *ctx, const ctba_args *a);
int ctba_cmd_equations(ctba_ctx *ctx, const ctba_args *a);
int ctba_cmd_graph(ctba_ctx *ctx, const ctba_args *a);
int ctba_cmd_params(ctba_ctx *ctx, const ctba_args *a);
int ctba_cmd_serve(ctba_ctx *ctx, const ctba_args *a);     /* ctba_serve.c: the live design page */

#endif
