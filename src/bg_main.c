/*
** bg_main.c -- the `bg` command: the engine's pipeline from the shell.
**
**   bg check FILE            causality: every bond, the states, each problem
**   bg equations FILE        state equations (--latex; --matrices for A B C D)
**   bg simulate FILE ...     CVODE run to CSV (--out), JSON summary (--json), --energy
**   bg modes FILE            equilibrium, linearisation, eigenvalues (--json)
**   bg dot FILE              Graphviz DOT (--svg FILE renders through Graphviz)
**   bg emit-c FILE           straight-line C of the right-hand side and Jacobian
**   bg explain FILE          the compiled tape
**
** The command line is read by getopt_long: the command word first (before it only --help and
** --version; another option there is refused with a hint to move it), then the file and the
** options in any order, each command accepting its own (commands[] says which) and --set
** NAME=VALUE[UNIT].  Every command answers --help and --version; a mistyped command, option or
** --set name gets a did-you-mean.  A --set unit must have the dimension of the parameter's or
** input's declared unit.  Everything the engine refuses is said: errors go to stderr as
** "file:line:col: error: ..."; the exit status is 1 for a model or input error, 2 for usage.
** Output files are written through bg_afile, so none is left half-written.
*/
#include "bg.h"
#include "bg_cli.h"

#include <getopt.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

enum {
  O_SET = 1, O_OUT, O_HELP, O_VERSION,                           /* every command */
  O_JSON, O_LATEX, O_MATRICES, O_ENERGY, O_T_END, O_DT_OUT, O_RTOL, O_ATOL, O_SVG, O_H_MAX
};
#define NCOMMON 4
#define BIT(o) (1u << (o))

static const struct option all_options[] = {
    {"set", required_argument, NULL, O_SET},       {"out", required_argument, NULL, O_OUT},
    {"help", no_argument, NULL, O_HELP},           {"version", no_argument, NULL, O_VERSION},
    {"json", no_argument, NULL, O_JSON},           {"latex", no_argument, NULL, O_LATEX},
    {"matrices", no_argument, NULL, O_MATRICES},   {"energy", no_argument, NULL, O_ENERGY},
    {"t-end", required_argument, NULL, O_T_END},   {"dt-out", required_argument, NULL, O_DT_OUT},
    {"rtol", required_argument, NULL, O_RTOL},     {"atol", required_argument, NULL, O_ATOL},
    {"svg", required_argument, NULL, O_SVG},       {"h-max", required_argument, NULL, O_H_MAX},
    {NULL, 0, NULL, 0},
};

typedef struct {
  const char *file, *out, *svg;
  const char *sets[64];
  int nsets;
  int json, latex, matrices, energy;
  double t_end, dt_out, rtol, atol, h_max;
  int compile_rc;            /* what loading and compiling said (check reports it either way) */
} opts;

typedef struct {
  const char *name;
  int (*fn)(bg_model *m, const opts *o);
  unsigned allowed;          /* BIT(O_*) beyond --set, --help, --version */
  const char *synopsis, *help;
} bg_command;

static int cmd_check(bg_model *m, const opts *o);
static int cmd_equations(bg_model *m, const opts *o);
static int cmd_simulate(bg_model *m, const opts *o);
static int cmd_modes(bg_model *m, const opts *o);
static int cmd_dot(bg_model *m, const opts *o);
static int cmd_emit_c(bg_model *m, const opts *o);
static int cmd_explain(bg_model *m, const opts *o);

static const bg_command commands[] = {
    {"check", cmd_check, 0, "FILE.bg", "assign causality; print every bond, the states and each problem\n"},
    {"equations", cmd_equations, BIT(O_LATEX) | BIT(O_MATRICES) | BIT(O_OUT), "FILE.bg [--latex] [--matrices] [--out FILE]",
     "print the state equations (--latex for LaTeX, --matrices for A B C D of a linear model)\n"},
    {"simulate", cmd_simulate,
     BIT(O_T_END) | BIT(O_DT_OUT) | BIT(O_OUT) | BIT(O_JSON) | BIT(O_ENERGY) | BIT(O_RTOL) | BIT(O_ATOL) | BIT(O_H_MAX),
     "FILE.bg --t-end T [--dt-out D] [--out FILE.csv] [--json] [--energy] [--rtol R] [--atol A]\n"
     "             [--h-max H]",
     "integrate from the initial state with CVODE: every D (default T/1000) a row of the CSV file,\n"
     "the final state and outputs on stdout (--json: as JSON); --energy: the power balance;\n"
     "--h-max: the largest step (default: a quarter of the inputs' shortest time scale; inf: none)\n"},
    {"modes", cmd_modes, BIT(O_JSON), "FILE.bg [--json]", "equilibrium, linearisation and eigenvalues\n"},
    {"dot", cmd_dot, BIT(O_OUT) | BIT(O_SVG), "FILE.bg [--out FILE] [--svg FILE]",
     "Graphviz DOT to stdout or --out FILE; --svg renders it through Graphviz\n"},
    {"emit-c", cmd_emit_c, BIT(O_OUT), "FILE.bg [--out FILE]",
     "straight-line C of the right-hand side and Jacobian\n"},
    {"explain", cmd_explain, BIT(O_OUT), "FILE.bg [--out FILE]", "listing of the compiled right-hand-side tape\n"},
};
#define NCOMMANDS ((int)(sizeof commands / sizeof commands[0]))

static const char set_help[] =
    "  --set NAME=VALUE[UNIT]   override a parameter, or hold an input constant; the unit must\n"
    "                           have the dimension of the declared one (e.g. --set m_s=300,\n"
    "                           --set k_s=16kN/m, --set delta=2deg)\n"
    "  --help, --version        this help (or a command's), the version\n";

static void usage(FILE *f) {
  fprintf(f,
          "usage: bg COMMAND FILE.bg [options]\n"
          "commands:\n"
          "  check       assign causality; print every bond, the states and each problem\n"
          "  equations   print the state equations (--latex for LaTeX, --matrices for A B C D)\n"
          "  simulate    integrate: --t-end T [--dt-out D] [--out FILE.csv] [--json] [--energy]\n"
          "              [--rtol R] [--atol A] [--h-max H]\n"
          "  modes       equilibrium, linearisation and eigenvalues [--json]\n"
          "  dot         Graphviz DOT to stdout or --out FILE [--svg FILE]\n"
          "  emit-c      straight-line C of the right-hand side and Jacobian [--out FILE]\n"
          "  explain     listing of the compiled right-hand-side tape\n"
          "options for every command:\n%s"
          "'bg COMMAND --help' describes one command.\n",
          set_help);
}

static int command_help(const bg_command *c) {
  printf("usage: bg %s %s\n%soptions:\n%s", c->name, c->synopsis, c->help, set_help);
  return 0;
}

static int version(void) {
  printf("bg %s\n", bg_cli_version());
  return 0;
}

static int usage_error(const char *fmt, const char *a, const char *b) {
  fprintf(stderr, "bg: error: ");
  fprintf(stderr, fmt, a, b);
  fputc('\n', stderr);
  return 2;
}

/* ---- the command line ------------------------------------------------------------------- */

static int num_arg(const char *s, double *v, const char *opt) {
  char *end;
  *v = strtod(s, &end);
  if (end == s || *end || !isfinite(*v)) {
    fprintf(stderr, "bg: error: --%s needs a number, got '%s'\n", opt, s);
    return 2;
  }
  return 0;
}

static const char *option_name(int val) {
  for (int i = 0; all_options[i].name; i++)
    if (all_options[i].val == val) return all_options[i].name;
  return "?";
}

static int unknown_option(const char *arg, const bg_command *c) {
  const char *names[sizeof all_options / sizeof all_options[0]], *w = arg + strspn(arg, "-");
  char word[64];
  int n = 0;
  for (int i = 0; all_options[i].name; i++)
    if (i < NCOMMON || !c || (c->allowed & BIT(all_options[i].val))) names[n++] = all_options[i].name;
  snprintf(word, sizeof word, "%.*s", (int)strcspn(w, "="), w);
  const char *near = bg_cli_closest(word, names, n);
  if (near) fprintf(stderr, "bg: error: unknown option '%s' (did you mean '--%s'?)\n", arg, near);
  else fprintf(stderr, "bg: error: unknown option '%s'\n", arg);
  return 2;
}

/* The command word, with the options allowed before it.  NULL and *rc set when done. */
static const bg_command *read_command_word(int argc, char **argv, int *rc) {
  int c;
  opterr = 0;
  optind = 0;   /* 0, not 1: glibc then starts afresh */
  while ((c = getopt_long(argc, argv, "+:ho:", all_options, NULL)) != -1) {
    if (c == 'h' || c == O_HELP) return usage(stdout), *rc = 0, NULL;
    if (c == O_VERSION) return *rc = version(), NULL;
    if (c == '?') return *rc = unknown_option(argv[optind - 1], NULL), NULL;
    if (c == ':') return *rc = usage_error("option '%s' needs a value%s", argv[optind - 1], ""), NULL;
    const char *o = c == 'o' ? "out" : option_name(c);
    return *rc = usage_error("option '--%s' goes after the command word (bg COMMAND FILE.bg --%s ...)", o, o), NULL;
  }
  if (optind >= argc) {
    usage(stderr);
    return *rc = 2, NULL;
  }
  const char *word = argv[optind], *names[NCOMMANDS];
  if (!strcmp(word, "help")) {
    for (int i = 0; optind + 1 < argc && i < NCOMMANDS; i++)
      if (!strcmp(argv[optind + 1], commands[i].name)) return *rc = command_help(&commands[i]), NULL;
    usage(stdout);
    return *rc = 0, NULL;
  }
  for (int i = 0; i < NCOMMANDS; i++) {
    if (!strcmp(word, commands[i].name)) return &commands[i];
    names[i] = commands[i].name;
  }
  const char *near = bg_cli_closest(word, names, NCOMMANDS);
  if (near) fprintf(stderr, "bg: error: unknown command '%s' (did you mean '%s'?)\n", word, near);
  else fprintf(stderr, "bg: error: unknown command '%s'\n", word);
  usage(stderr);
  return *rc = 2, NULL;
}

static int take_option(const bg_command *cmd, opts *o, int c, const char *arg) {
  if (c == 'o') c = O_OUT;
  if (c >= NCOMMON + 1 && !(cmd->allowed & BIT(c)))
    return usage_error("'%s' has no option '--%s'", cmd->name, option_name(c));
  if (c == O_OUT && !(cmd->allowed & BIT(O_OUT))) return usage_error("'%s' has no option '--%s'", cmd->name, "out");
  switch (c) {
  case O_SET:
    if (o->nsets == 64) return usage_error("too many --set options%s%s", "", "");
    o->sets[o->nsets++] = arg;
    return 0;
  case O_OUT: o->out = arg; return 0;
  case O_SVG: o->svg = arg; return 0;
  case O_JSON: o->json = 1; return 0;
  case O_LATEX: o->latex = 1; return 0;
  case O_MATRICES: o->matrices = 1; return 0;
  case O_ENERGY: o->energy = 1; return 0;
  case O_T_END: return num_arg(arg, &o->t_end, "t-end");
  case O_DT_OUT: return num_arg(arg, &o->dt_out, "dt-out");
  case O_RTOL: return num_arg(arg, &o->rtol, "rtol");
  case O_ATOL: return num_arg(arg, &o->atol, "atol");
  case O_H_MAX:
    if (strcmp(arg, "inf") == 0) {
      o->h_max = HUGE_VAL;   /* no bound beyond the breakpoints */
      return 0;
    }
    if (num_arg(arg, &o->h_max, "h-max")) return 2;
    if (o->h_max > 0) return 0;
    fprintf(stderr, "bg: error: --h-max must be positive (or inf), got '%s'\n", arg);
    return 2;
  }
  return 2;
}

/* The command's file and options (argv[0] is the command word); -1 to go on, or an exit status. */
static int read_options(const bg_command *cmd, int argc, char **argv, opts *o) {
  int c, rc;
  optind = 0;
  while ((c = getopt_long(argc, argv, ":ho:", all_options, NULL)) != -1) {
    if (c == 'h' || c == O_HELP) return command_help(cmd);
    if (c == O_VERSION) return version();
    if (c == '?') return unknown_option(argv[optind - 1], cmd);
    if (c == ':') return usage_error("option '%s' needs a value%s", argv[optind - 1], "");
    if ((rc = take_option(cmd, o, c, optarg))) return rc;
  }
  if (optind >= argc) return usage_error("%s: no model file given (bg %s FILE.bg ...)", cmd->name, cmd->name);
  if (optind + 1 < argc) return usage_error("unexpected argument '%s'%s", argv[optind + 1], "");
  o->file = argv[optind];
  return -1;
}

/* ---- --set NAME=VALUE[UNIT] ------------------------------------------------------------- */

typedef struct {
  bg_model *m;
  int param, input;
} set_target;

static int set_name(void *ud, const bg_assign *a, char *err, size_t errlen) {
  set_target *t = ud;
  t->param = bg_model_param_index(t->m, a->name);
  t->input = t->param < 0 ? bg_model_input_index(t->m, a->name) : -1;
  if (t->param >= 0 || t->input >= 0) return 0;
  int np = bg_model_nparams(t->m), nu = bg_model_ninputs(t->m);
  const char **names = bg_malloc(((size_t)np + (size_t)nu + 1) * sizeof *names);
  const char *near = NULL;
  if (names) {
    for (int i = 0; i < np; i++) names[i] = bg_model_param_name(t->m, i);
    for (int i = 0; i < nu; i++) names[np + i] = bg_model_input_name(t->m, i);
    near = bg_cli_closest(a->name, names, np + nu);
  }
  if (near)
    bg_cli_err_at(err, errlen, BG_ENAME, "--set", 1, a->name_col,
                  "the model has no parameter or input '%s' (did you mean '%s'?)", a->name, near);
  else
    bg_cli_err_at(err, errlen, BG_ENAME, "--set", 1, a->name_col, "the model has no parameter or input '%s'", a->name);
  bg_free(names);
  return BG_ENAME;
}

static int apply_set(bg_model *m, bg_units *units, const char *s) {
  set_target t = {m, -1, -1};
  bg_assign a;
  char err[1024], uerr[512];
  double v;
  int rc = bg_assign_parse(s, "--set", 1, &a, set_name, &t, err, sizeof err);
  if (rc == 0) rc = bg_cli_err_at(err, sizeof err, BG_ESYNTAX, "--set", 1, 1, "expected NAME=VALUE[UNIT], got '%s'", s);
  if (rc < 0) {
    fprintf(stderr, "%s\n", err);
    return 1;
  }
  const char *declared = t.param >= 0 ? bg_model_param_unit(m, t.param) : bg_model_input_unit(m, t.input);
  if (bg_assign_si(units, &a, declared, &v, uerr, sizeof uerr)) {
    fprintf(stderr, "--set:1:%d: error: bad unit '%s' for '%s': %s\n", a.unit_col, a.unit, a.name, uerr);
    return 1;
  }
  rc = t.param >= 0 ? bg_model_set_param(m, t.param, v) : bg_model_set_input_value(m, t.input, v);
  if (rc) {
    fprintf(stderr, "%s\n", bg_model_errmsg(m));
    return 1;
  }
  return 0;
}

/* ---- output files ----------------------------------------------------------------------- */

/* stdout, or a bg_afile for path. */
static FILE *open_out(const char *path, bg_afile **af) {
  char err[1024];
  *af = NULL;
  if (!path) return stdout;
  if (bg_afile_open(af, path, err, sizeof err)) {
    fprintf(stderr, "bg: error: %s\n", err);
    return NULL;
  }
  return bg_afile_stream(*af);
}

/* Commit (ok) or abort the output file; 0 when everything was written. */
static int close_out(bg_afile **af, int ok) {
  char err[1024];
  if (!*af) return ok && !ferror(stdout) ? 0 : -1;
  if (!ok) {
    bg_afile_abort(af);
    return -1;
  }
  if (bg_afile_commit(af, err, sizeof err)) {
    fprintf(stderr, "bg: error: %s\n", err);
    return -1;
  }
  return 0;
}

static int engine_error(const bg_model *m) {
  fprintf(stderr, "%s\n", bg_model_errmsg(m));
  return 1;
}

static int out_of_memory(void) {
  fprintf(stderr, "bg: error: out of memory\n");
  return 1;
}

/* ---- commands --------------------------------------------------------------------------- */

/* Causality problems are the report itself: printed whatever the compile said; an error that
** leaves nothing to print (a syntax error) is said as such. */
static int cmd_check(bg_model *m, const opts *o) {
  if (bg_model_print_causality(m, stdout) != 0 || o->compile_rc) return engine_error(m);
  return 0;
}

static int cmd_equations(bg_model *m, const opts *o) {
  bg_afile *af;
  FILE *f = open_out(o->out, &af);
  if (!f) return 1;
  int rc = o->matrices ? bg_model_print_matrices(m, f)
                       : bg_model_print_equations(m, f, o->latex ? BG_PRINT_LATEX : BG_PRINT_TEXT);
  if (rc) engine_error(m);
  return close_out(&af, rc == 0) || rc ? 1 : 0;
}

static int write_with(bg_model *m, const opts *o, int (*print)(const bg_model *, FILE *));

static int write_dot(void *ud, FILE *f) { return bg_model_write_dot(ud, f); }

static int cmd_dot(bg_model *m, const opts *o) {
  char err[1024];
  if (o->svg) {
    int rc = bg_cli_dot_svg(o->svg, write_dot, m, err, sizeof err);
    if (rc) {
      if (bg_model_errmsg(m)[0]) fprintf(stderr, "%s\n", bg_model_errmsg(m));
      fprintf(stderr, "bg: error: %s\n", err);
      return 1;
    }
    if (!o->out) return 0;
  }
  return write_with(m, o, bg_model_write_dot);
}

/* A printer of the model to stdout or --out. */
static int write_with(bg_model *m, const opts *o, int (*print)(const bg_model *, FILE *)) {
  bg_afile *af;
  FILE *f = open_out(o->out, &af);
  if (!f) return 1;
  int rc = print(m, f);
  if (rc) engine_error(m);
  return close_out(&af, rc == 0) || rc ? 1 : 0;
}

static int cmd_emit_c(bg_model *m, const opts *o) { return write_with(m, o, bg_model_emit_c); }
static int cmd_explain(bg_model *m, const opts *o) { return write_with(m, o, bg_model_explain); }

typedef struct {
  FILE *csv;
  int nx, ny;
  long rows;
} sim_out;

static int on_output(double t, const double *x, const double *y, void *ud) {
  sim_out *s = ud;
  s->rows++;
  if (!s->csv) return 0;
  fprintf(s->csv, "%.10g", t);
  for (int i = 0; i < s->nx; i++) fprintf(s->csv, ",%.10g", x[i]);
  for (int i = 0; i < s->ny; i++) fprintf(s->csv, ",%.10g", y[i]);
  fputc('\n', s->csv);
  return 0;
}

static void json_named(bg_json *j, const char *key, const bg_model *m, const char *(*name)(const bg_model *, int),
                       const double *v, int n) {
  bg_json_key(j, key);
  bg_json_begin_object(j);
  for (int i = 0; i < n; i++) {
    bg_json_key(j, name(m, i));
    bg_json_number(j, v[i]);
  }
  bg_json_end_object(j);
}

/* The summary of a run: the final state and outputs, and the energy balance. */
static int sim_report(bg_model *m, const opts *o, const sim_out *so, const double *x, const double *y,
                      const double *e) {
  int nx = so->nx, ny = so->ny;
  if (o->json) {
    bg_json *j = bg_json_new_stream(stdout);
    if (!j) return out_of_memory();
    bg_json_begin_object(j);
    bg_json_key(j, "t_end");
    bg_json_number(j, o->t_end);
    bg_json_key(j, "rows");
    bg_json_integer(j, so->rows);
    json_named(j, "states", m, bg_model_state_name, x, nx);
    json_named(j, "outputs", m, bg_model_output_name, y, ny);
    if (o->energy) {
      static const char *const keys[] = {"stored_start", "stored_end", "source_work", "dissipated_work", "balance_residual"};
      bg_json_key(j, "energy");
      bg_json_begin_object(j);
      for (int k = 0; k < 5; k++) {
        bg_json_key(j, keys[k]);
        bg_json_number(j, e[k]);
      }
      bg_json_end_object(j);
    }
    bg_json_end_object(j);
    int rc = bg_json_finish(j);
    if (rc) fprintf(stderr, "bg: error: %s\n", bg_json_errmsg(j));
    bg_json_free(&j);
    return rc ? 1 : 0;
  }
  printf("t = %g: %d states, %d outputs, %ld output rows%s%s\n", o->t_end, nx, ny, so->rows, o->out ? " written to " : "",
         o->out ? o->out : "");
  for (int i = 0; i < nx; i++) printf("  %-30s %.10g\n", bg_model_state_name(m, i), x[i]);
  for (int i = 0; i < ny; i++) printf("  %-30s %.10g\n", bg_model_output_name(m, i), y[i]);
  if (o->energy)
    printf("energy: stored %.10g -> %.10g J, source work %.10g J, dissipated %.10g J, balance residual %.3g J\n", e[0],
           e[1], e[2], e[3], e[4]);
  return 0;
}

static int cmd_simulate(bg_model *m, const opts *o) {
  if (isnan(o->t_end) || o->t_end < 0) return usage_error("simulate needs --t-end T (T >= 0)%s%s", "", "");
  if (!isnan(o->dt_out) && !(o->dt_out > 0)) {
    fprintf(stderr, "bg: error: --dt-out must be positive (got %g)\n", o->dt_out);
    return 2;
  }
  int nx = bg_model_nstates(m), ny = bg_model_noutputs(m), rc;
  double dt = isnan(o->dt_out) ? o->t_end / 1000 : o->dt_out;
  double *x = bg_calloc((size_t)nx + 1, sizeof(double)), *y = bg_calloc((size_t)ny + 1, sizeof(double));
  double e[5] = {NAN, NAN, NAN, NAN, NAN}, work[3];   /* stored start, end; source, dissipated, residual */
  bg_afile *af = NULL;
  sim_out so = {NULL, nx, ny, 0};
  if (!x || !y) {
    rc = out_of_memory();
    goto done;
  }
  if ((rc = bg_model_initial_state(m, x)) || (rc = bg_model_energy(m, 0, x, &e[0], NULL, NULL))) {
    rc = engine_error(m);
    goto done;
  }
  if (o->out) {
    if (!(so.csv = open_out(o->out, &af))) {
      rc = 1;
      goto done;
    }
    fprintf(so.csv, "time");
    for (int i = 0; i < nx; i++) fprintf(so.csv, ",%s", bg_model_state_name(m, i));
    for (int i = 0; i < ny; i++) fprintf(so.csv, ",%s", bg_model_output_name(m, i));
    fputc('\n', so.csv);
  }
  bg_sim_opts sopt = {o->rtol, o->atol, o->h_max, 0};
  rc = bg_model_simulate(m, &sopt, 0, x, o->t_end, dt, on_output, &so, o->energy ? work : NULL);
  if (!rc) rc = bg_model_energy(m, o->t_end, x, &e[1], NULL, NULL);
  if (!rc) rc = bg_model_outputs(m, o->t_end, x, y);
  if (rc) engine_error(m);
  if (close_out(&af, rc == 0) && !rc) rc = 1;
  if (rc) {
    rc = 1;
    goto done;
  }
  if (o->energy) memcpy(e + 2, work, sizeof work);
  rc = sim_report(m, o, &so, x, y, e);
done:
  bg_free(x);
  bg_free(y);
  return rc;
}

static int cmd_modes(bg_model *m, const opts *o) {
  int n = bg_model_nstates(m), rc = 0;
  double *x = bg_calloc((size_t)n + 1, sizeof(double));
  double *re = bg_calloc((size_t)n + 1, sizeof(double)), *im = bg_calloc((size_t)n + 1, sizeof(double));
  if (!x || !re || !im) {
    rc = out_of_memory();
    goto done;
  }
  if (bg_model_initial_state(m, x)) {
    rc = engine_error(m);
    goto done;
  }
  int eq = bg_model_equilibrium(m, 0, x) == 0;
  if (!eq) {
    fprintf(stderr, "bg: warning: no equilibrium found: %s\n", bg_model_errmsg(m));
    bg_model_initial_state(m, x);
  }
  if (bg_model_modes(m, 0, x, re, im, NULL)) {
    rc = engine_error(m);
    goto done;
  }
  if (o->json) {
    bg_json *j = bg_json_new_stream(stdout);
    if (!j) {
      rc = out_of_memory();
      goto done;
    }
    bg_json_begin_object(j);
    bg_json_key(j, "equilibrium");
    bg_json_bool(j, eq);
    bg_json_key(j, "modes");
    bg_json_begin_array(j);
    for (int i = 0; i < n; i++) {
      double f, z;
      bg_mode_info(re[i], im[i], &f, &z);
      const double v[4] = {re[i], im[i], f, z};
      static const char *const keys[] = {"re", "im", "freq_hz", "damping_ratio"};
      bg_json_begin_object(j);
      for (int k = 0; k < 4; k++) {
        bg_json_key(j, keys[k]);
        bg_json_number(j, v[k]);
      }
      bg_json_end_object(j);
    }
    bg_json_end_array(j);
    bg_json_end_object(j);
    if (bg_json_finish(j)) {
      fprintf(stderr, "bg: error: %s\n", bg_json_errmsg(j));
      rc = 1;
    }
    bg_json_free(&j);
  } else {
    printf("%s; %d eigenvalues of the Jacobian:\n",
           eq ? "linearised at the equilibrium" : "no equilibrium found: linearised at the initial state", n);
    printf("  %3s  %14s  %14s  %10s  %8s\n", "#", "re", "im", "freq [Hz]", "zeta");
    for (int i = 0; i < n; i++) {
      double f, z;
      bg_mode_info(re[i], im[i], &f, &z);
      printf("  %3d  %14.6g  %14.6g  %10.5g  %8.4f\n", i + 1, re[i], im[i], f, z);
    }
  }
done:
  bg_free(x);
  bg_free(re);
  bg_free(im);
  return rc;
}

/* ---- main ------------------------------------------------------------------------------- */

int main(int argc, char **argv) {
  int rc = 0;
  const bg_command *cmd = read_command_word(argc, argv, &rc);
  if (!cmd) return rc;
  opts o;
  memset(&o, 0, sizeof o);
  o.t_end = o.dt_out = NAN;
  rc = read_options(cmd, argc - optind, argv + optind, &o);
  if (rc >= 0) return rc;
  char err[512];
  bg_units *units;   /* the command's unit system, shared with its model */
  if ((rc = bg_units_new(&units, err, sizeof err))) {
    fprintf(stderr, "bg: error: %s\n", err);
    return 1;
  }
  bg_model *m = bg_model_new();
  if (!m) {
    bg_units_free(&units);
    return out_of_memory();
  }
  bg_model_set_units(m, units);
  rc = bg_model_load_file(m, o.file);
  if (!rc) rc = bg_model_compile(m);
  o.compile_rc = rc;
  if (cmd->fn == cmd_check) {
    rc = cmd_check(m, &o);   /* no --set: causality does not depend on values */
  } else if (rc) {
    rc = engine_error(m);
  } else {
    for (int i = 0; i < o.nsets && !rc; i++) rc = apply_set(m, units, o.sets[i]);
    if (!rc) rc = cmd->fn(m, &o);
  }
  bg_model_free(&m);
  bg_units_free(&units);
  return rc;
}
