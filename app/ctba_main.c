/*
** ctba_main.c -- the `ctba` command: the CTBA vehicle model and its tests from the shell.
**
**   ctba report          K&C suite + step steer + modes into one folder (the main job)
**   ctba kc [TEST]       SPMD kinematics & compliance tests
**   ctba step-steer      the paper's 65 km/h, 3 deg step steer with ISO 7401 metrics
**   ctba simulate FILE   a scenario: road, steer and wheel-torque inputs
**   ctba modes           natural frequencies and damping ratios, named by motion
**   ctba static          equilibrium under gravity: tyre loads, spring deflections
**   ctba equations       the state equations as the engine derives them (--latex)
**   ctba graph           the bond graph through Graphviz (--out DIR)
**   ctba params          the parameter set as a file that --params reads back
** Common options: --params FILE, --set NAME=VALUE[UNIT], --out DIR, --json, --model-dir DIR.
*/
#include "ctba.h"
#include "ctba_out.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

static void usage(FILE *f) {
  fprintf(f,
          "usage: ctba COMMAND [options]\n"
          "commands:\n"
          "  report [--out DIR]             K&C suite, step steer and modes: HTML, CSV, .mat, JSON, plots\n"
          "  kc [bump|roll|lateral|brake-left|brake-right|all] [--measured FILE.csv]\n"
          "                                 SPMD kinematics & compliance tests\n"
          "  step-steer [--speed KPH] [--steer DEG] [--ramp S] [--t-end S]\n"
          "                                 step steer with ISO 7401 metrics\n"
          "  simulate SCENARIO              a scenario file (road, steer, wheel torques)\n"
          "  modes [--speed KPH]            natural frequencies and damping ratios\n"
          "  static                         equilibrium under gravity: tyre loads, deflections\n"
          "  equations [--latex]            the state equations as the engine derives them\n"
          "  graph [--out DIR]              the bond graph (DOT, and SVG through Graphviz)\n"
          "  params                         the parameter set, as a file --params reads back\n"
          "common options:\n"
          "  --params FILE          read a parameter file (name = value unit)\n"
          "  --set NAME=VALUE[UNIT] override one parameter (repeatable), e.g. --set k_ty=300kN.m/rad\n"
          "  --out DIR              output folder\n"
          "  --json                 JSON summary on stdout\n"
          "  --model-dir DIR        read the bond-graph files from DIR instead of the built-in ones\n"
          "  --quiet                no progress display\n");
}

static int fail(const char *msg) {
  fprintf(stderr, "ctba: error: %s\n", msg);
  return 1;
}

static int cmd_params(ctba_ctx *ctx, int argc, char **argv) {
  if (argc > 0) return fail("params takes no arguments");
  if (ctba_params_write(ctx->params, stdout)) return fail("cannot write the parameters");
  return 0;
}

static int cmd_equations(ctba_ctx *ctx, int argc, char **argv) {
  int latex = 0;
  const char *top = "vehicle.bg";
  for (int i = 0; i < argc; i++) {
    if (!strcmp(argv[i], "--latex")) latex = 1;
    else if (!strcmp(argv[i], "--rig")) top = "rig.bg";
    else {
      fprintf(stderr, "ctba: error: unknown argument '%s'\n", argv[i]);
      return 2;
    }
  }
  bg_model *m;
  char err[1024];
  if (ctba_build(ctx, top, &m, err, sizeof err)) return fail(err);
  int rc = bg_model_print_equations(m, stdout, latex ? BG_PRINT_LATEX : BG_PRINT_TEXT);
  bg_model_free(&m);
  return rc ? 1 : 0;
}

/* DOT of the whole composition (and of each subsystem instance) into DIR, SVG through dot. */
static int cmd_graph(ctba_ctx *ctx, int argc, char **argv) {
  const char *dir = ctx->out_dir ? ctx->out_dir : "ctba-graph";
  if (argc > 0) return fail("graph takes no arguments besides --out DIR");
  char err[1024];
  if (bg_cli_mkdir_p(dir, err, sizeof err)) return fail(err);
  static const char *tops[] = {"vehicle.bg", "rig.bg"};
  int have_dot = system("command -v dot >/dev/null 2>&1") == 0;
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
        bg_model_free(&m);
        return fail(rc ? bg_model_errmsg(m) : err);
      }
      if (have_dot) {
        char cmd[9000];
        snprintf(cmd, sizeof cmd, "dot -Tsvg '%s/%s.dot' -o '%s/.%s.svg.tmp' && mv '%s/.%s.svg.tmp' '%s/%s.svg'", dir, base,
                 dir, base, dir, base, dir, base);
        if (system(cmd) != 0) fprintf(stderr, "ctba: warning: Graphviz could not render %s.dot\n", base);
      }
      if (!ctx->quiet) printf("%s/%s.dot%s\n", dir, base, have_dot ? " (+ .svg)" : "");
    }
    bg_model_free(&m);
  }
  return 0;
}

/* Static equilibrium under gravity: tyre loads per corner, spring deflections, ride height. */
static int cmd_static(ctba_ctx *ctx, int argc, char **argv) {
  if (argc > 0) return fail("static takes no arguments");
  bg_model *m;
  char err[1024];
  if (ctba_build(ctx, "vehicle.bg", &m, err, sizeof err)) return fail(err);
  int n = bg_model_nstates(m), ny = bg_model_noutputs(m);
  double *x = calloc((size_t)n + 1, sizeof(double)), *y = calloc((size_t)ny + 1, sizeof(double));
  if (!x || !y) return fail("out of memory");
  int rc = ctba_static_equilibrium(m, x, err, sizeof err);
  if (!rc) rc = bg_model_outputs(m, 0, x, y);
  if (rc) {
    free(x);
    free(y);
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
      free(x);
      free(y);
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
  free(x);
  free(y);
  bg_model_free(&m);
  return 0;
}

int main(int argc, char **argv) {
  if (argc < 2 || !strcmp(argv[1], "--help") || !strcmp(argv[1], "-h") || !strcmp(argv[1], "help")) {
    usage(argc < 2 ? stderr : stdout);
    return argc < 2 ? 2 : 0;
  }
  const char *cmd = argv[1];
  static const struct {
    const char *name;
    int (*fn)(ctba_ctx *, int, char **);
  } cmds[] = {
      {"report", ctba_cmd_report},   {"kc", ctba_cmd_kc},         {"step-steer", ctba_cmd_step_steer},
      {"simulate", ctba_cmd_simulate}, {"modes", ctba_cmd_modes},  {"static", cmd_static},
      {"equations", cmd_equations},  {"graph", cmd_graph},        {"params", cmd_params},
  };
  for (size_t i = 0; i < sizeof cmds / sizeof cmds[0]; i++) {
    if (strcmp(cmd, cmds[i].name)) continue;
    ctba_ctx ctx;
    int n = argc - 2;
    char **rest = argv + 2;
    int rc = ctba_ctx_parse(&ctx, &n, rest);
    if (!rc) rc = cmds[i].fn(&ctx, n, rest);
    ctba_ctx_free(&ctx);
    return rc;
  }
  fprintf(stderr, "ctba: error: unknown command '%s'\n", cmd);
  usage(stderr);
  return 2;
}
