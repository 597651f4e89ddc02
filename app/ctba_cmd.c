/*
** ctba_cmd.c -- the bodies of the ctba commands that have no unit of their own: the arguments,
** already checked by the command line (ctba_main.c), become calls of the units and text or JSON
** on stdout.
*/
#include "ctba_dyn.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static int fail(const char *msg) {
  fprintf(stderr, "ctba: error: %s\n", msg);
  return 1;
}

/* ---- params, equations, graph, static --------------------------------------------------------- */

int ctba_cmd_params(ctba_ctx *ctx, const ctba_args *a) {
  (void)a;
  if (ctba_params_write(ctx->params, stdout)) return fail("cannot write the parameters");
  return 0;
}

int ctba_cmd_equations(ctba_ctx *ctx, const ctba_args *a) {
  int latex = 0;
  const char *top = "vehicle.bg";
  for (int i = 0; i < a->nopt; i++) {
    if (a->opt[i].id == CTBA_OPT_LATEX) latex = 1;
    else top = "rig.bg";
  }
  bg_model *m;
  char err[1024];
  if (ctba_build(ctx, top, &m, err, sizeof err)) return fail(err);
  int rc = bg_model_print_equations(m, stdout, latex ? BG_PRINT_LATEX : BG_PRINT_TEXT);
  if (rc) fail(bg_model_errmsg(m));
  bg_model_free(&m);
  return rc ? 1 : 0;
}

typedef struct {
  bg_model *m;
  const char *prefix;
} dot_subset;

static int write_subset(void *ud, FILE *f) {
  const dot_subset *d = ud;
  return bg_model_write_dot_subset(d->m, f, d->prefix);
}

/* DOT of the whole composition (and of each subsystem instance) into DIR, SVG through dot. */
int ctba_cmd_graph(ctba_ctx *ctx, const ctba_args *a) {
  const char *dir = ctx->out_dir ? ctx->out_dir : "ctba-graph";
  char err[1024];
  (void)a;
  if (bg_cli_mkdir_p(dir, err, sizeof err)) return fail(err);
  static const char *tops[] = {"vehicle.bg", "rig.bg"};
  int have_dot = bg_cli_have_program("dot");
  for (size_t t = 0; t < sizeof tops / sizeof tops[0]; t++) {
    bg_model *m;
    if (ctba_build(ctx, tops[t], &m, err, sizeof err)) return fail(err);
    const char *prefixes[] = {"", "body.", "front.", "rear.", NULL};
    for (int k = 0; prefixes[k]; k++) {
      if (t == 1 && k > 0) break;
      char base[256], path[4400];
      snprintf(base, sizeof base, "%.*s%s%.*s", (int)(strlen(tops[t]) - 3), tops[t], k ? "_" : "",
               k ? (int)strlen(prefixes[k]) - 1 : 0, prefixes[k]);
      snprintf(path, sizeof path, "%s/%s.dot", dir, base);
      bg_afile *af;
      if (bg_afile_open(&af, path, err, sizeof err)) {
        bg_model_free(&m);
        return fail(err);
      }
      int rc = bg_model_write_dot_subset(m, bg_afile_stream(af), prefixes[k]);
      if (rc || bg_afile_commit(&af, err, sizeof err)) {
        bg_afile_abort(&af);
        if (rc) fail(bg_model_errmsg(m));
        else fail(err);
        bg_model_free(&m);
        return 1;
      }
      if (have_dot) {
        dot_subset d = {m, prefixes[k]};
        snprintf(path, sizeof path, "%s/%s.svg", dir, base);
        if (bg_cli_dot_svg(path, write_subset, &d, err, sizeof err))
          fprintf(stderr, "ctba: warning: Graphviz could not render %s.dot: %s\n", base, err);
      }
      if (!ctx->quiet) printf("%s/%s.dot%s\n", dir, base, have_dot ? " (+ .svg)" : "");
    }
    bg_model_free(&m);
  }
  return 0;
}

/* Static equilibrium under gravity: tyre loads per corner, spring deflections, ride height. */
int ctba_cmd_static(ctba_ctx *ctx, const ctba_args *a) {
  (void)a;
  bg_model *m;
  char err[1024];
  if (ctba_build(ctx, "vehicle.bg", &m, err, sizeof err)) return fail(err);
  int n = bg_model_nstates(m), ny = bg_model_noutputs(m);
  double *x = bg_calloc((size_t)n + 1, sizeof(double)), *y = bg_calloc((size_t)ny + 1, sizeof(double));
  int rc = !x || !y ? bg_cli_err(err, sizeof err, BG_ENOMEM, "out of memory")
                    : ctba_static_equilibrium(m, x, err, sizeof err);
  if (!rc && (rc = bg_model_outputs(m, 0, x, y))) snprintf(err, sizeof err, "%s", bg_model_errmsg(m));
  if (rc) {
    bg_free(x);
    bg_free(y);
    bg_model_free(&m);
    return fail(err);
  }
  static const char *loads[] = {"N_fl", "N_fr", "N_rl", "N_rr"};
  static const char *defl[] = {"q_s_fl", "q_s_fr", "q_s_rl", "q_s_rr"};
  static const char *corner[] = {"fl", "fr", "rl", "rr"};
  double N[4], S[4];
  for (int k = 0; k < 4; k++) {
    int i = ctba_out_index(m, loads[k], err, sizeof err), j = ctba_out_index(m, defl[k], err, sizeof err);
    if (i < 0 || j < 0) {
      bg_free(x);
      bg_free(y);
      bg_model_free(&m);
      return fail(err);
    }
    N[k] = y[i];
    S[k] = y[j];
  }
  int ih = bg_model_output_index(m, "ride_height_change");
  double rh = ih >= 0 ? y[ih] : NAN;
  double W = 0;
  for (int k = 0; k < 4; k++) W += N[k];
  if (ctx->json) {
    bg_json *j = bg_json_new_stream(stdout);
    bg_json_begin_object(j);
    bg_json_key(j, "tire_load_N");
    bg_json_begin_object(j);
    for (int k = 0; k < 4; k++) {
      bg_json_key(j, corner[k]);
      bg_json_number(j, N[k]);
    }
    bg_json_end_object(j);
    bg_json_key(j, "spring_deflection_m");
    bg_json_begin_object(j);
    for (int k = 0; k < 4; k++) {
      bg_json_key(j, corner[k]);
      bg_json_number(j, S[k]);
    }
    bg_json_end_object(j);
    bg_json_key(j, "total_load_N");
    bg_json_number(j, W);
    bg_json_key(j, "front_axle_share");
    bg_json_number(j, (N[0] + N[1]) / W);
    bg_json_key(j, "ride_height_change_m");
    bg_json_number(j, rh);
    bg_json_end_object(j);
    bg_json_finish(j);
    bg_json_free(&j);
  } else {
    printf("static equilibrium under gravity (vehicle at rest)\n");
    printf("  corner   tyre load [N]   spring deflection [mm]\n");
    for (int k = 0; k < 4; k++) printf("  %-6s %15.1f %24.3f\n", corner[k], N[k], S[k] * 1e3);
    printf("  total tyre load %.1f N, front axle share %.1f %%\n", W, 100 * (N[0] + N[1]) / W);
    if (isfinite(rh)) printf("  ride height change at the CG %.3f mm\n", rh * 1e3);
  }
  bg_free(x);
  bg_free(y);
  bg_model_free(&m);
  return 0;
}


/* ---- step steer ------------------------------------------------------------------------------ */

static int parse_num_opt(const char *opt, const char *s, double *v) {
  char *end;
  errno = 0;
  *v = strtod(s, &end);
  if (end == s || *end || errno || !isfinite(*v)) {
    fprintf(stderr, "ctba: error: option %s: '%s' is not a number\n", opt, s);
    return 2;
  }
  return 0;
}

static int show_metrics_text(const ctba_step_result *r, const ctba_step_opts *o) {
  printf("step steer: %.1f km/h, %.2f deg %s, ramp %.3f s at %.2f s, %.1f s\n", o->speed_kph, fabs(o->steer_deg),
         o->steer_deg > 0 ? "left" : "right", o->ramp_s, o->t_step_s, o->t_end_s);
  for (int i = 0; i < r->nmetrics; i++)
    printf("  %-44s %10.4g %s\n", r->metrics[i].label, r->metrics[i].value, r->metrics[i].unit);
  printf("  speed held within %.3f km/h; drive torque per rear wheel %.1f N m steady, %.1f N m max\n",
         r->speed_dev_max_kph, r->drive_torque_ss_Nm, r->drive_torque_max_Nm);
  if (!r->settled) printf("  warning: not settled over the last %.1f s: steady values are approximate\n", SS_WINDOW);
  return 0;
}

int ctba_cmd_step_steer(ctba_ctx *ctx, const ctba_args *a) {
  ctba_step_opts o;
  ctba_step_opts_default(&o);
  for (int i = 0; i < a->nopt; i++) {
    double *dst = a->opt[i].id == CTBA_OPT_SPEED        ? &o.speed_kph
                  : a->opt[i].id == CTBA_OPT_STEER      ? &o.steer_deg
                  : a->opt[i].id == CTBA_OPT_RAMP       ? &o.ramp_s
                  : a->opt[i].id == CTBA_OPT_T_END      ? &o.t_end_s
                  : a->opt[i].id == CTBA_OPT_T_STEP     ? &o.t_step_s
                  : a->opt[i].id == CTBA_OPT_SPEED_GAIN ? &o.speed_gain
                                                        : &o.dt_out_s;
    if (parse_num_opt(a->opt[i].name, a->opt[i].arg, dst)) return 2;
  }
  char err[1024];
  ctba_step_result r;
  if (ctba_step_steer_run(ctx, &o, &r, err, sizeof err)) {
    fprintf(stderr, "ctba: error: step steer: %s\n", err);
    return 1;
  }
  const char *dir = ctx->out_dir ? ctx->out_dir : "ctba-step-steer";
  bg_json *j = ctx->json ? bg_json_new_stream(stdout) : NULL;
  if (ctx->json && !j) {
    ctba_step_result_free(&r);
    fprintf(stderr, "ctba: error: out of memory\n");
    return 1;
  }
  if (j) {
    bg_json_begin_object(j);
    bg_json_key(j, "test");
    bg_json_string(j, "step_steer");
    bg_json_key(j, "speed_kph");
    bg_json_number(j, o.speed_kph);
    bg_json_key(j, "steer_deg");
    bg_json_number(j, o.steer_deg);
    bg_json_key(j, "ramp_s");
    bg_json_number(j, o.ramp_s);
    bg_json_key(j, "out_dir");
    bg_json_string(j, dir);
    /* the ISO 7401 metrics at the top level as well as under "metrics" (with the run's details) */
    for (int k = 0; k < r.nmetrics; k++) {
      bg_json_key(j, r.metrics[k].name);
      bg_json_number(j, r.metrics[k].value);
    }
  }
  int rc = ctba_step_write(&r, dir, j, err, sizeof err);
  if (rc) {
    fprintf(stderr, "ctba: error: step steer: %s\n", err);
    bg_json_free(&j);
    ctba_step_result_free(&r);
    return 1;
  }
  if (j) {
    bg_json_end_object(j);
    rc = bg_json_finish(j);
    bg_json_free(&j);
  } else if (!ctx->quiet) {
    show_metrics_text(&r, &o);
    printf("  results in %s/ (step_steer.csv .mat .png .svg, step_steer_tyres.png .svg)\n", dir);
  }
  ctba_step_result_free(&r);
  return rc ? 1 : 0;
}

