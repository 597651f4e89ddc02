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

int ctba_cmd_step_steer(ctba_ctx *ctx, int argc, char **argv) {
  ctba_step_opts o;
  ctba_step_opts_default(&o);
  for (int i = 0; i < argc; i++) {
    static const char *const names[] = {"--speed", "--steer", "--ramp", "--t-end", "--t-step", "--speed-gain", "--dt"};
    double *dst[] = {&o.speed_kph, &o.steer_deg, &o.ramp_s, &o.t_end_s, &o.t_step_s, &o.speed_gain, &o.dt_out_s};
    int k = -1;
    for (int j = 0; j < 7; j++)
      if (!strcmp(argv[i], names[j])) k = j;
    if (k < 0) {
      fprintf(stderr, "ctba: error: step-steer: unknown argument '%s'\n", argv[i]);
      return 2;
    }
    if (i + 1 >= argc) {
      fprintf(stderr, "ctba: error: option %s needs a value\n", argv[i]);
      return 2;
    }
    if (parse_num_opt(argv[i], argv[i + 1], dst[k])) return 2;
    i++;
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

