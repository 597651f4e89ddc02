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
** Common options: --set NAME=VALUE[UNIT] (repeatable).  Errors go to stderr as
** "file:line:col: error: ..."; the exit status is 1 for a model or input error, 2 for usage.
** Output files are written to a temporary name and renamed, so none is left half-written.
*/
#include "bg.h"
#include "bg_solve.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

typedef struct {
  const char *cmd, *file, *out, *svg;
  const char *sets[64];
  int nsets;
  int json, latex, matrices, energy;
  double t_end, dt_out, rtol, atol;
} opts;

static void usage(FILE *f) {
  fprintf(f,
          "usage: bg COMMAND FILE.bg [options]\n"
          "commands:\n"
          "  check       assign causality; print every bond, the states and each problem\n"
          "  equations   print the state equations (--latex for LaTeX, --matrices for A B C D)\n"
          "  simulate    integrate: --t-end T [--dt-out D] [--out FILE.csv] [--json] [--energy]\n"
          "              [--rtol R] [--atol A]\n"
          "  modes       equilibrium, linearisation and eigenvalues [--json]\n"
          "  dot         Graphviz DOT to stdout or --out FILE [--svg FILE]\n"
          "  emit-c      straight-line C of the right-hand side and Jacobian [--out FILE]\n"
          "  explain     listing of the compiled right-hand-side tape\n"
          "options for every command:\n"
          "  --set NAME=VALUE[UNIT]   override a parameter, or hold an input constant\n"
          "                           (e.g. --set m_s=300, --set k_s=16kN/m, --set delta=2deg)\n");
}

static int num_arg(const char *s, double *v, const char *opt) {
  char *end;
  *v = strtod(s, &end);
  if (end == s || *end || !isfinite(*v)) {
    fprintf(stderr, "bg: error: %s needs a number, got '%s'\n", opt, s);
    return -1;
  }
  return 0;
}

static int parse_args(int argc, char **argv, opts *o) {
  memset(o, 0, sizeof *o);
  o->t_end = NAN;
  o->dt_out = NAN;
  if (argc < 2) return -1;
  o->cmd = argv[1];
  for (int i = 2; i < argc; i++) {
    const char *a = argv[i];
#define NEXT()                                                         \
  do {                                                                 \
    if (i + 1 >= argc) {                                               \
      fprintf(stderr, "bg: error: option %s needs a value\n", a);      \
      return -1;                                                       \
    }                                                                  \
  } while (0)
    if (!strcmp(a, "--json")) o->json = 1;
    else if (!strcmp(a, "--latex")) o->latex = 1;
    else if (!strcmp(a, "--matrices")) o->matrices = 1;
    else if (!strcmp(a, "--energy")) o->energy = 1;
    else if (!strcmp(a, "--out") || !strcmp(a, "-o")) { NEXT(); o->out = argv[++i]; }
    else if (!strcmp(a, "--svg")) { NEXT(); o->svg = argv[++i]; }
    else if (!strcmp(a, "--set")) {
      NEXT();
      if (o->nsets == 64) { fprintf(stderr, "bg: error: too many --set options\n"); return -1; }
      o->sets[o->nsets++] = argv[++i];
    }
    else if (!strcmp(a, "--t-end")) { NEXT(); if (num_arg(argv[++i], &o->t_end, a)) return -1; }
    else if (!strcmp(a, "--dt-out")) { NEXT(); if (num_arg(argv[++i], &o->dt_out, a)) return -1; }
    else if (!strcmp(a, "--rtol")) { NEXT(); if (num_arg(argv[++i], &o->rtol, a)) return -1; }
    else if (!strcmp(a, "--atol")) { NEXT(); if (num_arg(argv[++i], &o->atol, a)) return -1; }
    else if (a[0] == '-' && a[1]) { fprintf(stderr, "bg: error: unknown option '%s'\n", a); return -1; }
    else if (!o->file) o->file = a;
    else { fprintf(stderr, "bg: error: unexpected argument '%s'\n", a); return -1; }
#undef NEXT
  }
  if (!o->file) { fprintf(stderr, "bg: error: no model file given\n"); return -1; }
  return 0;
}

/* --set NAME=VALUE[UNIT] */
static int apply_set(bg_model *m, const char *s) {
  const char *eq = strchr(s, '=');
  if (!eq || eq == s) {
    fprintf(stderr, "--set:1:1: error: expected NAME=VALUE, got '%s'\n", s);
    return -1;
  }
  char name[256];
  snprintf(name, sizeof name, "%.*s", (int)(eq - s), s);
  char *end;
  double v = strtod(eq + 1, &end);
  if (end == eq + 1 || !isfinite(v)) {
    fprintf(stderr, "--set:1:%d: error: value of '%s' is not a number: '%s'\n", (int)(eq - s) + 2, name, eq + 1);
    return -1;
  }
  while (*end == ' ') end++;
  if (*end) {
    char err[256];
    double si;
    if (bg_units_to_si(v, end, NULL, &si, err, sizeof err)) {
      fprintf(stderr, "--set:1:%d: error: bad unit '%s' for '%s': %s\n", (int)(end - s) + 1, end, name, err);
      return -1;
    }
    v = si;
  }
  int i = bg_model_param_index(m, name);
  if (i < 0) {
    int u = bg_model_input_index(m, name);
    if (u >= 0) return bg_model_set_input_value(m, u, v) ? -1 : 0;   /* an input held constant */
    fprintf(stderr, "--set:1:1: error: the model has no parameter or input '%s'\n", name);
    return -1;
  }
  if (bg_model_set_param(m, i, v)) {
    fprintf(stderr, "%s\n", bg_model_errmsg(m));
    return -1;
  }
  return 0;
}

static FILE *open_out(const char *path, char *tmp, size_t n) {
  if (!path) return stdout;
  snprintf(tmp, n, "%s.tmp.%ld", path, (long)getpid());
  FILE *f = fopen(tmp, "w");
  if (!f) fprintf(stderr, "bg: error: cannot write '%s'\n", path);
  return f;
}

static int close_out(FILE *f, const char *path, const char *tmp, int ok) {
  if (!path) return ok ? 0 : -1;
  int bad = ferror(f);
  if (fclose(f)) bad = 1;
  if (!ok || bad) {
    remove(tmp);
    if (ok) fprintf(stderr, "bg: error: cannot write '%s'\n", path);
    return -1;
  }
  if (rename(tmp, path)) {
    remove(tmp);
    fprintf(stderr, "bg: error: cannot write '%s'\n", path);
    return -1;
  }
  return 0;
}

static void json_str(FILE *f, const char *s) {
  fputc('"', f);
  for (; *s; s++) {
    if (*s == '"' || *s == '\\') fprintf(f, "\\%c", *s);
    else if ((unsigned char)*s < 0x20) fprintf(f, "\\u%04x", *s);
    else fputc(*s, f);
  }
  fputc('"', f);
}

static void json_num(FILE *f, double v) {
  if (isfinite(v)) fprintf(f, "%.10g", v);
  else fprintf(f, "null");
}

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

static int cmd_simulate(bg_model *m, const opts *o) {
  if (isnan(o->t_end) || o->t_end < 0) {
    fprintf(stderr, "bg: error: simulate needs --t-end T (T >= 0)\n");
    return 2;
  }
  int nx = bg_model_nstates(m), ny = bg_model_noutputs(m);
  if (!isnan(o->dt_out) && !(o->dt_out > 0)) {
    fprintf(stderr, "bg: error: --dt-out must be positive (got %g)\n", o->dt_out);
    return 2;
  }
  double dt = isnan(o->dt_out) ? o->t_end / 1000 : o->dt_out;
  double *x = calloc((size_t)nx + 1, sizeof(double));
  if (!x) return 1;
  bg_model_initial_state(m, x);
  char tmp[4200];
  FILE *csv = NULL;
  if (o->out) {
    csv = open_out(o->out, tmp, sizeof tmp);
    if (!csv) {
      free(x);
      return 1;
    }
    fprintf(csv, "time");
    for (int i = 0; i < nx; i++) fprintf(csv, ",%s", bg_model_state_name(m, i));
    for (int i = 0; i < ny; i++) fprintf(csv, ",%s", bg_model_output_name(m, i));
    fputc('\n', csv);
  }
  sim_out so = {csv, nx, ny, 0};
  bg_sim_opts sopt = {o->rtol, o->atol, 0, 0};
  double energy[3];
  double e0 = NAN, e1 = NAN;
  bg_model_energy(m, 0, x, &e0, NULL, NULL);
  int rc = bg_model_simulate(m, &sopt, 0, x, o->t_end, dt, on_output, &so, o->energy ? energy : NULL);
  if (rc) fprintf(stderr, "%s\n", bg_model_errmsg(m));
  if (csv && close_out(csv, o->out, tmp, rc == 0)) rc = rc ? rc : -1;
  if (rc) {
    free(x);
    return 1;
  }
  bg_model_energy(m, o->t_end, x, &e1, NULL, NULL);
  double *y = calloc((size_t)ny + 1, sizeof(double));
  bg_model_outputs(m, o->t_end, x, y);
  if (o->json) {
    printf("{\n  \"t_end\": ");
    json_num(stdout, o->t_end);
    printf(",\n  \"rows\": %ld,\n  \"states\": {", so.rows);
    for (int i = 0; i < nx; i++) {
      printf("%s\n    ", i ? "," : "");
      json_str(stdout, bg_model_state_name(m, i));
      printf(": ");
      json_num(stdout, x[i]);
    }
    printf("\n  },\n  \"outputs\": {");
    for (int i = 0; i < ny; i++) {
      printf("%s\n    ", i ? "," : "");
      json_str(stdout, bg_model_output_name(m, i));
      printf(": ");
      json_num(stdout, y[i]);
    }
    printf("\n  }");
    if (o->energy) {
      printf(",\n  \"energy\": {\"stored_start\": ");
      json_num(stdout, e0);
      printf(", \"stored_end\": ");
      json_num(stdout, e1);
      printf(", \"source_work\": ");
      json_num(stdout, energy[0]);
      printf(", \"dissipated_work\": ");
      json_num(stdout, energy[1]);
      printf(", \"balance_residual\": ");
      json_num(stdout, energy[2]);
      printf("}");
    }
    printf("\n}\n");
  } else {
    printf("t = %g: %d states, %d outputs, %ld output rows%s%s\n", o->t_end, nx, ny, so.rows, o->out ? " written to " : "",
           o->out ? o->out : "");
    for (int i = 0; i < nx; i++) printf("  %-30s %.10g\n", bg_model_state_name(m, i), x[i]);
    for (int i = 0; i < ny; i++) printf("  %-30s %.10g\n", bg_model_output_name(m, i), y[i]);
    if (o->energy)
      printf("energy: stored %.10g -> %.10g J, source work %.10g J, dissipated %.10g J, balance residual %.3g J\n", e0, e1,
             energy[0], energy[1], energy[2]);
  }
  free(y);
  free(x);
  return 0;
}

static int cmd_modes(bg_model *m, const opts *o) {
  int n = bg_model_nstates(m);
  double *x = calloc((size_t)n + 1, sizeof(double));
  double *re = calloc((size_t)n + 1, sizeof(double)), *im = calloc((size_t)n + 1, sizeof(double));
  if (!x || !re || !im) return 1;
  bg_model_initial_state(m, x);
  int eq = bg_model_equilibrium(m, 0, x) == 0;
  if (!eq) bg_model_initial_state(m, x);
  if (bg_model_modes(m, 0, x, re, im, NULL)) {
    fprintf(stderr, "%s\n", bg_model_errmsg(m));
    return 1;
  }
  if (o->json) {
    printf("{\n  \"equilibrium\": %s,\n  \"modes\": [", eq ? "true" : "false");
    for (int i = 0; i < n; i++) {
      double f, z;
      bg_mode_info(re[i], im[i], &f, &z);
      printf("%s\n    {\"re\": ", i ? "," : "");
      json_num(stdout, re[i]);
      printf(", \"im\": ");
      json_num(stdout, im[i]);
      printf(", \"freq_hz\": ");
      json_num(stdout, f);
      printf(", \"damping_ratio\": ");
      json_num(stdout, z);
      printf("}");
    }
    printf("\n  ]\n}\n");
  } else {
    printf("%s; %d eigenvalues of the Jacobian:\n", eq ? "linearised at the equilibrium" : "no equilibrium found: linearised at the initial state", n);
    printf("  %3s  %14s  %14s  %10s  %8s\n", "#", "re", "im", "freq [Hz]", "zeta");
    for (int i = 0; i < n; i++) {
      double f, z;
      bg_mode_info(re[i], im[i], &f, &z);
      printf("  %3d  %14.6g  %14.6g  %10.5g  %8.4f\n", i + 1, re[i], im[i], f, z);
    }
  }
  free(x);
  free(re);
  free(im);
  return 0;
}

static int render_svg(bg_model *m, const char *svg) {
  char tmp[4200], cmd[8600];
  snprintf(tmp, sizeof tmp, "%s.tmp.%ld", svg, (long)getpid());
  snprintf(cmd, sizeof cmd, "dot -Tsvg -o '%s'", tmp);
  FILE *p = popen(cmd, "w");
  if (!p) {
    fprintf(stderr, "bg: error: cannot run Graphviz 'dot'\n");
    return 1;
  }
  bg_model_write_dot(m, p);
  int st = pclose(p);
  if (st != 0) {
    remove(tmp);
    fprintf(stderr, "bg: error: Graphviz 'dot' failed (is graphviz installed?)\n");
    return 1;
  }
  if (rename(tmp, svg)) {
    remove(tmp);
    fprintf(stderr, "bg: error: cannot write '%s'\n", svg);
    return 1;
  }
  return 0;
}

int main(int argc, char **argv) {
  opts o;
  if (argc >= 2 && (!strcmp(argv[1], "--help") || !strcmp(argv[1], "-h") || !strcmp(argv[1], "help"))) {
    usage(stdout);
    return 0;
  }
  if (parse_args(argc, argv, &o)) {
    usage(stderr);
    return 2;
  }
  static const char *cmds[] = {"check", "equations", "simulate", "modes", "dot", "emit-c", "explain"};
  int known = 0;
  for (size_t i = 0; i < sizeof cmds / sizeof cmds[0]; i++) known |= !strcmp(o.cmd, cmds[i]);
  if (!known) {
    fprintf(stderr, "bg: error: unknown command '%s'\n", o.cmd);
    usage(stderr);
    return 2;
  }
  bg_model *m = bg_model_new();
  if (!m) return 1;
  int rc = bg_model_load_file(m, o.file);
  int exit_code = 0;
  if (!rc) rc = bg_model_compile(m);
  if (!strcmp(o.cmd, "check")) {
    /* causality problems are the report itself; other errors stop */
    if (bg_model_print_causality(m, stdout) == 0) {
      if (rc) fprintf(stderr, "%s\n", bg_model_errmsg(m));
      bg_model_free(&m);
      return rc ? 1 : 0;
    }
  }
  if (rc == 0)
    for (int i = 0; i < o.nsets && rc == 0; i++)
      if (apply_set(m, o.sets[i])) {
        bg_model_free(&m);
        return 1;
      }
  if (rc) {
    fprintf(stderr, "%s\n", bg_model_errmsg(m));
    bg_model_free(&m);
    return 1;
  }
  char tmp[4200];
  if (!strcmp(o.cmd, "equations")) {
    FILE *f = open_out(o.out, tmp, sizeof tmp);
    if (!f) exit_code = 1;
    else {
      rc = o.matrices ? bg_model_print_matrices(m, f) : bg_model_print_equations(m, f, o.latex ? BG_PRINT_LATEX : BG_PRINT_TEXT);
      if (rc) fprintf(stderr, "%s\n", bg_model_errmsg(m));
      if (close_out(f, o.out, tmp, rc == 0) || rc) exit_code = 1;
    }
  } else if (!strcmp(o.cmd, "simulate")) {
    exit_code = cmd_simulate(m, &o);
  } else if (!strcmp(o.cmd, "modes")) {
    exit_code = cmd_modes(m, &o);
  } else if (!strcmp(o.cmd, "dot") || !strcmp(o.cmd, "emit-c") || !strcmp(o.cmd, "explain")) {
    if (!strcmp(o.cmd, "dot") && o.svg) exit_code = render_svg(m, o.svg);
    if (exit_code == 0 && (!o.svg || o.out || strcmp(o.cmd, "dot"))) {
      FILE *f = open_out(o.out, tmp, sizeof tmp);
      if (!f) exit_code = 1;
      else {
        rc = !strcmp(o.cmd, "dot") ? bg_model_write_dot(m, f) : !strcmp(o.cmd, "emit-c") ? bg_model_emit_c(m, f) : bg_model_explain(m, f);
        if (rc) fprintf(stderr, "%s\n", bg_model_errmsg(m));
        if (close_out(f, o.out, tmp, rc == 0) || rc) exit_code = 1;
      }
    }
  }
  bg_model_free(&m);
  return exit_code;
}
