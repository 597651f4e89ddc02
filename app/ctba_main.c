/*
** ctba_main.c -- the `ctba` command line: the CTBA vehicle model and its tests from the shell.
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
**   ctba serve           the live design page and its JSON service (ctba_serve.c)
**
** The command line is read by getopt_long in two passes.  Before the command word only the
** common options (--params, --set, --out, --json, --model-dir, --quiet) and --help / --version
** are accepted; an option of one command placed there is refused with a hint to move it.  After
** the command word getopt_long reads the common options and that command's own (the commands[]
** table says which), in any order with the operands; the command function gets its own options
** in order (ctba_args) and the context (ctba_ctx) with the parameter set already read, set and
** validated.  Every command answers --help (its usage, exit 0) and --version; a mistyped
** command or option gets a did-you-mean.  Exit status: 0, 1 for a model or input error, 2 for
** a usage error.
*/
#include "ctba.h"
#include "ctba_out.h"

#include <getopt.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

enum { OPT_PARAMS = 1, OPT_SET, OPT_OUT, OPT_JSON, OPT_MODEL_DIR, OPT_QUIET, OPT_HELP, OPT_VERSION };

/* Every long option: the common ones, then each command's own (ids CTBA_OPT_*). */
static const struct option all_options[] = {
    {"params", required_argument, NULL, OPT_PARAMS},
    {"set", required_argument, NULL, OPT_SET},
    {"out", required_argument, NULL, OPT_OUT},
    {"json", no_argument, NULL, OPT_JSON},
    {"model-dir", required_argument, NULL, OPT_MODEL_DIR},
    {"quiet", no_argument, NULL, OPT_QUIET},
    {"help", no_argument, NULL, OPT_HELP},
    {"version", no_argument, NULL, OPT_VERSION},
    {"speed", required_argument, NULL, CTBA_OPT_SPEED},
    {"steer", required_argument, NULL, CTBA_OPT_STEER},
    {"ramp", required_argument, NULL, CTBA_OPT_RAMP},
    {"t-end", required_argument, NULL, CTBA_OPT_T_END},
    {"t-step", required_argument, NULL, CTBA_OPT_T_STEP},
    {"speed-gain", required_argument, NULL, CTBA_OPT_SPEED_GAIN},
    {"dt", required_argument, NULL, CTBA_OPT_DT},
    {"steps", required_argument, NULL, CTBA_OPT_STEPS},
    {"measured", required_argument, NULL, CTBA_OPT_MEASURED},
    {"latex", no_argument, NULL, CTBA_OPT_LATEX},
    {"rig", no_argument, NULL, CTBA_OPT_RIG},
    {"port", required_argument, NULL, CTBA_OPT_PORT},
    {"bind", required_argument, NULL, CTBA_OPT_BIND},
    {"threads", required_argument, NULL, CTBA_OPT_THREADS},
    {"timeout", required_argument, NULL, CTBA_OPT_TIMEOUT},
    {NULL, 0, NULL, 0},
};
#define NCOMMON 8   /* the first NCOMMON entries are accepted by every command */
#define BIT(id) (1u << ((id)-CTBA_OPT_SPEED))

typedef struct {
  const char *name;
  int (*fn)(ctba_ctx *, const ctba_args *);
  unsigned opts;             /* BIT(CTBA_OPT_*) of the command's own options */
  int max_operands;          /* -1: any number */
  const char *synopsis;      /* after "ctba NAME" */
  const char *help;          /* what it does, and its own options */
} ctba_command;

static const ctba_command commands[] = {
    {"report", ctba_cmd_report, 0, 0, "[--out DIR]",
     "K&C suite, step steer and modes: HTML, CSV, .mat, JSON and plots in one folder (default ctba-report).\n"},
    {"kc", ctba_cmd_kc, BIT(CTBA_OPT_STEPS) | BIT(CTBA_OPT_MEASURED), -1,
     "[bump|roll|lateral|brake-left|brake-right|all] [--steps N] [--measured FILE.csv]",
     "SPMD kinematics & compliance tests on the rig (default: all), curves and metrics.\n"
     "  --steps N              load steps per test (2 to 100000, default 50)\n"
     "  --measured FILE.csv    measured curves to compare with (format: docs/kc.md)\n"},
    {"step-steer", ctba_cmd_step_steer,
     BIT(CTBA_OPT_SPEED) | BIT(CTBA_OPT_STEER) | BIT(CTBA_OPT_RAMP) | BIT(CTBA_OPT_T_END) | BIT(CTBA_OPT_T_STEP) |
         BIT(CTBA_OPT_SPEED_GAIN) | BIT(CTBA_OPT_DT),
     0, "[--speed KPH] [--steer DEG] [--ramp S] [--t-end S] [--t-step S] [--speed-gain G] [--dt S]",
     "ISO 7401 step steer (default 65 km/h, 3 deg left) with its metrics and time histories.\n"
     "  --speed KPH            test speed (65)\n"
     "  --steer DEG            front road-wheel angle, left + (3)\n"
     "  --ramp S               steering ramp time (0.1; 0: a true step)\n"
     "  --t-end S              end of the run (4)\n"
     "  --t-step S             start of the ramp (0.5)\n"
     "  --speed-gain G         speed controller gain, N m s/m (1500; 0: speed free)\n"
     "  --dt S                 sample interval of the time histories (0.005)\n"},
    {"simulate", ctba_cmd_simulate, 0, 1, "SCENARIO [--out DIR] [--json]",
     "Simulate a scenario file (speed, road, steer and wheel-torque inputs; docs/dynamics.md).\n"},
    {"modes", ctba_cmd_modes, BIT(CTBA_OPT_SPEED), 0, "[--speed KPH]",
     "Natural frequencies and damping ratios at a speed (65 km/h), each named by its motion.\n"
     "  --speed KPH            forward speed\n"},
    {"static", ctba_cmd_static, 0, 0, "", "Equilibrium under gravity at rest: tyre loads, spring deflections.\n"},
    {"equations", ctba_cmd_equations, BIT(CTBA_OPT_LATEX) | BIT(CTBA_OPT_RIG), 0, "[--latex] [--rig]",
     "The state equations of the vehicle (or the K&C rig) as the engine derives them.\n"
     "  --latex                as LaTeX\n"
     "  --rig                  the K&C rig composition instead of the vehicle on the road\n"},
    {"graph", ctba_cmd_graph, 0, 0, "[--out DIR]",
     "The bond graph and each subsystem as DOT, and SVG through Graphviz (default ctba-graph).\n"},
    {"params", ctba_cmd_params, 0, 0, "", "The parameter set, as a file --params reads back.\n"},
    {"serve", ctba_cmd_serve, BIT(CTBA_OPT_PORT) | BIT(CTBA_OPT_BIND) | BIT(CTBA_OPT_THREADS) | BIT(CTBA_OPT_TIMEOUT), 0,
     "[--port P] [--bind ADDR] [--threads N] [--timeout S]",
     "The live design page and its JSON service over HTTP (docs/serve.md); prints the URL.\n"
     "  --port P               port to listen on (8765; 0: any free port)\n"
     "  --bind ADDR            address to listen on (127.0.0.1; an IPv4 or IPv6 address)\n"
     "  --threads N            designs computed at once (one per processor)\n"
     "  --timeout S            close a connection idle for S seconds (10)\n"},
};
#define NCOMMANDS ((int)(sizeof commands / sizeof commands[0]))

static const char common_help[] =
    "common options (before or after the command word):\n"
    "  --params FILE          read a parameter file (name = value unit)\n"
    "  --set NAME=VALUE[UNIT] override one parameter (repeatable), e.g. --set k_ty=300kN.m/rad\n"
    "  --out DIR              output folder\n"
    "  --json                 JSON summary on stdout\n"
    "  --model-dir DIR        read the bond-graph files from DIR instead of the built-in ones\n"
    "  --quiet                no progress display\n"
    "  --help, --version      this help (or a command's), the version\n";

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
          "  serve [--port P] [--bind ADDR] the live design page (prints its URL)\n"
          "%s"
          "'ctba COMMAND --help' describes one command.\n",
          common_help);
}

static void command_help(const ctba_command *c) {
  printf("usage: ctba %s%s%s\n%s%s", c->name, *c->synopsis ? " " : "", c->synopsis, c->help, common_help);
}

static int version(void) {
  printf("ctba %s\n", bg_cli_version());
  return 0;
}

static const ctba_command *find_command(const char *name) {
  for (int i = 0; i < NCOMMANDS; i++)
    if (!strcmp(name, commands[i].name)) return &commands[i];
  return NULL;
}

/* "unknown option '--spede' (did you mean '--speed'?)" among the options a command takes. */
static void unknown_option(const char *prog, const char *arg, const ctba_command *c) {
  const char *names[sizeof all_options / sizeof all_options[0]];
  char word[64];
  int n = 0;
  for (int i = 0; all_options[i].name; i++)
    if (i < NCOMMON || (c && (c->opts & BIT(all_options[i].val)))) names[n++] = all_options[i].name;
  snprintf(word, sizeof word, "%.*s", (int)strcspn(arg + strspn(arg, "-"), "="), arg + strspn(arg, "-"));
  const char *near = bg_cli_closest(word, names, n);
  if (near) fprintf(stderr, "%s: error: unknown option '%s' (did you mean '--%s'?)\n", prog, arg, near);
  else fprintf(stderr, "%s: error: unknown option '%s'\n", prog, arg);
}

/* Parameter files, then --set assignments, then the checks of the whole set. */
typedef struct {
  const char *pfiles[16], *sets[128];
  int npf, nsets;
} pending_params;

static int common_option(ctba_ctx *ctx, pending_params *pp, int c, const char *arg) {
  switch (c) {
  case OPT_PARAMS:
    if (pp->npf == 16) return fprintf(stderr, "ctba: error: too many --params\n"), 2;
    pp->pfiles[pp->npf++] = arg;
    break;
  case OPT_SET:
    if (pp->nsets == 128) return fprintf(stderr, "ctba: error: too many --set\n"), 2;
    pp->sets[pp->nsets++] = arg;
    break;
  case OPT_OUT: ctx->out_dir = arg; break;
  case OPT_JSON: ctx->json = 1; break;
  case OPT_MODEL_DIR: ctx->model_dir = arg; break;
  case OPT_QUIET: ctx->quiet = 1; break;
  default: return -1;
  }
  return 0;
}

static int apply_params(ctba_ctx *ctx, const pending_params *pp) {
  ctx->params = ctba_params_new();
  if (!ctx->params) return fprintf(stderr, "ctba: error: out of memory\n"), 1;
  for (int i = 0; i < pp->npf; i++)
    if (ctba_params_read_file(ctx->params, pp->pfiles[i])) return fprintf(stderr, "%s\n", ctba_params_errmsg(ctx->params)), 1;
  for (int i = 0; i < pp->nsets; i++)
    if (ctba_params_set_string(ctx->params, pp->sets[i])) return fprintf(stderr, "%s\n", ctba_params_errmsg(ctx->params)), 1;
  if (ctba_params_validate(ctx->params)) return fprintf(stderr, "%s\n", ctba_params_errmsg(ctx->params)), 1;
  return 0;
}

static const char *option_name(int val) {
  for (int i = 0; all_options[i].name; i++)
    if (all_options[i].val == val) return all_options[i].name;
  return "?";
}

/* An option of some command where it does not belong: before the command word, or after the
** word of a command that does not take it. */
static int misplaced_option(const char *prog, int c, const ctba_command *cmd) {
  const char *o = option_name(c);
  if (!cmd) {
    char who[160] = "";
    size_t n = 0;
    for (int i = 0; i < NCOMMANDS; i++)
      if (commands[i].opts & BIT(c))
        n += (size_t)snprintf(who + n, sizeof who - n, "%sctba %s --%s", n ? ", " : "", commands[i].name, o);
    fprintf(stderr, "%s: error: option '--%s' goes after the command word (%s)\n", prog, o, who);
  } else
    fprintf(stderr, "%s: error: '%s' has no option '--%s' (ctba %s --help)\n", prog, cmd->name, o, cmd->name);
  return 2;
}

/* The message for an option getopt_long did not accept (c is '?' or ':'). */
static int bad_option(const char *prog, char **argv, int c, const ctba_command *cmd) {
  const char *arg = argv[optind - 1];
  if (c == ':') fprintf(stderr, "%s: error: option '%s' needs a value\n", prog, arg);
  else unknown_option(prog, arg, cmd);
  return 2;
}

/* Pass 1: the options before the command word.  Returns -1 to go on, or an exit status. */
static int read_global(int argc, char **argv, ctba_ctx *ctx, pending_params *pp) {
  int c;
  opterr = 0;
  optind = 0;   /* 0, not 1: glibc then starts afresh (its permutation state included) */
  while ((c = getopt_long(argc, argv, "+:hq", all_options, NULL)) != -1) {
    if (c == 'h' || c == OPT_HELP) return usage(stdout), 0;
    if (c == OPT_VERSION) return version();
    if (c == 'q') c = OPT_QUIET;
    if (c == '?' || c == ':') return bad_option("ctba", argv, c, NULL);
    if (c >= CTBA_OPT_SPEED) return misplaced_option("ctba", c, NULL);
    int rc = common_option(ctx, pp, c, optarg);
    if (rc) return rc;
  }
  return -1;
}

/* Pass 2: the command's options and operands, argv[0] being the command word. */
static int read_command(const ctba_command *cmd, int argc, char **argv, ctba_ctx *ctx, pending_params *pp,
                        ctba_args *a) {
  char prog[64];
  int c;
  snprintf(prog, sizeof prog, "ctba %s", cmd->name);
  optind = 0;
  while ((c = getopt_long(argc, argv, ":hq", all_options, NULL)) != -1) {
    if (c == 'h' || c == OPT_HELP) return command_help(cmd), 0;
    if (c == OPT_VERSION) return version();
    if (c == 'q') c = OPT_QUIET;
    if (c == '?' || c == ':') return bad_option(prog, argv, c, cmd);
    if (c >= CTBA_OPT_SPEED && !(cmd->opts & BIT(c))) return misplaced_option(prog, c, cmd);
    if (c >= CTBA_OPT_SPEED) {
      if (a->nopt == CTBA_MAX_OPTS) return fprintf(stderr, "%s: error: too many options\n", prog), 2;
      a->opt[a->nopt].id = (ctba_opt_id)c;
      a->opt[a->nopt].name = NULL;   /* name_options */
      a->opt[a->nopt++].arg = optarg;
      continue;
    }
    int rc = common_option(ctx, pp, c, optarg);
    if (rc) return rc;
  }
  a->pos = argv + optind;
  a->npos = argc - optind;
  if (cmd->max_operands >= 0 && a->npos > cmd->max_operands) {
    if (cmd->max_operands == 1 && a->npos > 1)
      fprintf(stderr, "%s: error: unexpected argument '%s' (usage: ctba %s %s)\n", prog, a->pos[1], cmd->name, cmd->synopsis);
    else
      fprintf(stderr, "%s: error: unexpected argument '%s' (usage: ctba %s%s%s)\n", prog, a->pos[cmd->max_operands],
              cmd->name, *cmd->synopsis ? " " : "", cmd->synopsis);
    return 2;
  }
  return -1;
}

/* The option names for messages: "--speed" whatever form was typed ("--spe", "--speed=3"). */
static void name_options(ctba_args *a) {
  static char names[sizeof all_options / sizeof all_options[0]][24];
  for (int i = 0; i < a->nopt; i++)
    for (int k = NCOMMON; all_options[k].name; k++)
      if (all_options[k].val == (int)a->opt[i].id) {
        snprintf(names[k], sizeof names[k], "--%s", all_options[k].name);
        a->opt[i].name = names[k];
      }
}

int main(int argc, char **argv) {
  ctba_ctx ctx;
  pending_params pp;
  memset(&ctx, 0, sizeof ctx);
  memset(&pp, 0, sizeof pp);
  if (argc < 2) {
    usage(stderr);
    return 2;
  }
  int rc = read_global(argc, argv, &ctx, &pp);
  if (rc >= 0) return rc;
  if (optind >= argc) {
    fprintf(stderr, "ctba: error: no command given\n");
    usage(stderr);
    return 2;
  }
  const char *word = argv[optind];
  if (!strcmp(word, "help")) {
    const ctba_command *c = optind + 1 < argc ? find_command(argv[optind + 1]) : NULL;
    if (c) command_help(c);
    else usage(stdout);
    return 0;
  }
  const ctba_command *cmd = find_command(word);
  if (!cmd) {
    const char *names[NCOMMANDS];
    for (int i = 0; i < NCOMMANDS; i++) names[i] = commands[i].name;
    const char *near = bg_cli_closest(word, names, NCOMMANDS);
    if (near) fprintf(stderr, "ctba: error: unknown command '%s' (did you mean '%s'?)\n", word, near);
    else fprintf(stderr, "ctba: error: unknown command '%s'\n", word);
    usage(stderr);
    return 2;
  }
  ctba_args args;
  memset(&args, 0, sizeof args);
  rc = read_command(cmd, argc - optind, argv + optind, &ctx, &pp, &args);
  if (rc >= 0) return rc;
  name_options(&args);
  rc = apply_params(&ctx, &pp);
  if (!rc) rc = cmd->fn(&ctx, &args);
  ctba_ctx_free(&ctx);
  return rc;
}
