/*
** bench_engine.c -- the bond-graph engine benchmark.
**
** Measures, on the N-mass chain of reference case 5 (generated in memory, the same text as
** bench/gen_chain.py) and on the quarter car:
**   (a) compile time: load_string + compile (parse, elaborate, causality, DAG, tapes), median;
**   (b) simulation of 20 s of the 17-mass chain with output every 0.01 s, median;
**   (c) compile time for N = 100, 1000, 10000 masses, to show linear growth (ms per bond), and
**       N = 10000 with a parameter per element;
**   (d) right-hand-side evaluation: the tape (bg_model_rhs) against the straight-line C of
**       bg_model_emit_c compiled with `cc -O2 -shared -fPIC` and loaded with dlopen.
** Prints one table; the peer figures of shared/reference/bondgraph-cases.md are quoted for
** comparison (BondGraphTools is not installed here).
** Usage: bench_engine [--quick] | bench_engine --rhs-only [EVALS]  (part (d) alone, for profilers:
** `valgrind --tool=callgrind --toggle-collect=bg_model_rhs build/bench_engine --rhs-only 100000`)
*/
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "bg.h"
#include "ctba.h"

/* ---- timing and statistics -------------------------------------------------------------- */

static double now_s(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static int cmp_double(const void *a, const void *b) {
  double x = *(const double *)a, y = *(const double *)b;
  return (x > y) - (x < y);
}

static double median(double *v, int n) {
  qsort(v, (size_t)n, sizeof *v, cmp_double);
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

static void die(const char *what, const bg_model *m) {
  fprintf(stderr, "bench_engine: %s: %s\n", what, m ? bg_model_errmsg(m) : "");
  exit(1);
}

/* ---- the chain model, as text ------------------------------------------------------------ */

typedef struct { char *s; size_t len, cap; } sbuf;

static void sb_printf(sbuf *b, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 2, 3)))
#endif
    ;

static void sb_printf(sbuf *b, const char *fmt, ...) {
  for (;;) {
    va_list ap;
    va_start(ap, fmt);
    int n = vsnprintf(b->s ? b->s + b->len : NULL, b->s ? b->cap - b->len : 0, fmt, ap);
    va_end(ap);
    if (n < 0) die("vsnprintf", NULL);
    if (b->s && b->len + (size_t)n < b->cap) {
      b->len += (size_t)n;
      return;
    }
    size_t cap = b->cap ? b->cap : 4096;
    while (cap <= b->len + (size_t)n) cap *= 2;
    char *s = realloc(b->s, cap);
    if (!s) die("out of memory", NULL);
    b->s = s;
    b->cap = cap;
  }
}

/* The N-mass chain of case 5 (k = m = F = 1, b = 0.1); *nbonds receives the bond count. */
/* own: a mass, stiffness and damping parameter per element (3 n parameters, n reciprocals for
** the model to hoist) instead of three shared ones */
static char *chain_text_params(int n, int *nbonds, int own) {
  sbuf b = {NULL, 0, 0};
  int nb = 0;
  sb_printf(&b, "param m = 1 kg\nparam k = 1 N/m\nparam b = 0.1 N s/m\nparam F = 1 N\n");
  for (int i = 1; i <= n; i++) {
    if (own) {
      sb_printf(&b, "param m%d = 1 kg\nparam k%d = 1 N/m\nparam b%d = 0.1 N s/m\n", i, i, i);
      sb_printf(&b, "I mass%d m = m%d\nC spring%d k = k%d\nR damper%d r = b%d\n1 v%d\n1 r%d\n", i, i, i, i,
                i, i, i, i);
    } else {
      sb_printf(&b, "I mass%d m = m\nC spring%d k = k\nR damper%d r = b\n1 v%d\n1 r%d\n", i, i, i, i, i);
    }
    if (i > 1) sb_printf(&b, "0 f%d\n", i);
  }
  sb_printf(&b, "SE force e = F\n");
  for (int i = 1; i <= n; i++) {
    sb_printf(&b, "bond v%d -> mass%d\n", i, i);
    if (i == 1) {
      sb_printf(&b, "bond v1 -> r1\n");
      nb += 2;
    } else {
      sb_printf(&b, "bond v%d -> f%d\nbond f%d -> v%d\nbond f%d -> r%d\n", i, i, i, i - 1, i, i);
      nb += 4;
    }
    sb_printf(&b, "bond r%d -> spring%d\nbond r%d -> damper%d\n", i, i, i, i);
    nb += 2;
  }
  sb_printf(&b, "bond force -> v%d\noutput tip_velocity = flow(v%d) m/s\n", n, n);
  nb += 1;
  if (nbonds) *nbonds = nb;
  return b.s;
}

static char *chain_text(int n, int *nbonds) { return chain_text_params(n, nbonds, 0); }

static char *file_text(const char *path) {
  FILE *f = fopen(path, "rb");
  if (!f) return NULL;
  sbuf b = {NULL, 0, 0};
  char buf[4096];
  size_t got;
  sb_printf(&b, "%s", "");
  while ((got = fread(buf, 1, sizeof buf - 1, f)) > 0) {
    buf[got] = 0;
    sb_printf(&b, "%s", buf);
  }
  fclose(f);
  return b.s;
}

static bg_model *build(const char *name, const char *text) {
  bg_model *m = bg_model_new();
  if (!m) die("bg_model_new", NULL);
  if (bg_model_load_string(m, name, text, 1) != BG_OK) die("load", m);
  if (bg_model_compile(m) != BG_OK) die("compile", m);
  return m;
}

/* Median wall time (s) of load_string + compile over runs. */
/* Every compile shares one unit system, as a program that compiles many models does
** (bg_model_set_units): reading udunits' database is not part of a compile. */
static double time_compile(const char *name, const char *text, int runs) {
  double *t = malloc((size_t)runs * sizeof *t);
  static bg_units *units;
  if (!t) die("out of memory", NULL);
  if (!units && bg_units_new(&units, NULL, 0)) die("bg_units_new", NULL);
  for (int r = 0; r < runs; r++) {
    bg_model *m = bg_model_new();
    if (!m) die("bg_model_new", NULL);
    bg_model_set_units(m, units);
    double t0 = now_s();
    if (bg_model_load_string(m, name, text, 1) != BG_OK) die("load", m);
    if (bg_model_compile(m) != BG_OK) die("compile", m);
    t[r] = now_s() - t0;
    bg_model_free(&m);
  }
  double med = median(t, runs);
  free(t);
  return med;
}

/* ---- (d) the emitted C, compiled and loaded -------------------------------------------- */

typedef int (*c_rhs_fn)(double t, const double *x, const double *p, const double *u, double *out);

/* Find the emitted right-hand-side function: the first definition
** "int NAME(double t, const double *x, ..." whose name contains "rhs" (else the first one). */
static int find_rhs_name(const char *code, char *name, size_t len) {
  const char *p = code;
  char first[128] = "";
  while ((p = strstr(p, "(double t, const double *x")) != NULL) {
    const char *e = p, *s = p;
    while (s > code && (s[-1] == '_' || (s[-1] >= 'a' && s[-1] <= 'z') ||
                        (s[-1] >= 'A' && s[-1] <= 'Z') || (s[-1] >= '0' && s[-1] <= '9')))
      s--;
    size_t n = (size_t)(e - s);
    int is_def = s >= code + 4 && strncmp(s - 4, "int ", 4) == 0;
    if (n > 0 && n < sizeof first && is_def) {
      char buf[128];
      memcpy(buf, s, n);
      buf[n] = 0;
      if (!first[0]) snprintf(first, sizeof first, "%s", buf);
      if (strstr(buf, "rhs")) {
        snprintf(name, len, "%s", buf);
        return 0;
      }
    }
    p++;
  }
  if (!first[0]) return -1;
  snprintf(name, len, "%s", first);
  return 0;
}

typedef struct {
  double tape_ns, c_ns, max_rel_diff;
  char fn[128];
  int ok;
  char why[1200];
} emit_result;

#define REPS 5 /* timed runs per side; the fastest is reported */

static emit_result bench_emitted(bg_model *m, long evals) {
  emit_result r;
  memset(&r, 0, sizeof r);
  int n = bg_model_nstates(m), np = bg_model_nparams(m), nu = bg_model_ninputs(m);
  double *x = malloc(sizeof(double) * (size_t)n), *f1 = malloc(sizeof(double) * (size_t)n),
         *f2 = malloc(sizeof(double) * (size_t)n), *p = malloc(sizeof(double) * (size_t)(np + 1)),
         *u = calloc((size_t)nu + 1, sizeof(double));
  if (!x || !f1 || !f2 || !p || !u) die("out of memory", NULL);
  for (int i = 0; i < n; i++) x[i] = sin(1.0 + i);
  for (int i = 0; i < np; i++) p[i] = bg_model_param_value(m, i);

  /* tape: best of REPS runs (the first run also warms caches and the clock) */
  double acc = 0, t0;
  r.tape_ns = HUGE_VAL;
  for (int rep = 0; rep < REPS; rep++) {
    t0 = now_s();
    for (long k = 0; k < evals; k++) {
      x[0] += 1e-12;
      if (bg_model_rhs(m, 0.0, x, f1) != BG_OK) die("rhs", m);
      acc += f1[k % n];
    }
    r.tape_ns = fmin(r.tape_ns, (now_s() - t0) / (double)evals * 1e9);
  }

  char dir[] = "/tmp/bench_engine.XXXXXX", cfile[256], sofile[256], cmd[1024];
  if (!mkdtemp(dir)) {
    snprintf(r.why, sizeof r.why, "mkdtemp failed");
    goto out;
  }
  snprintf(cfile, sizeof cfile, "%s/model.c", dir);
  snprintf(sofile, sizeof sofile, "%s/model.so", dir);
  FILE *fc = fopen(cfile, "w");
  if (!fc || bg_model_emit_c(m, fc) != BG_OK) {
    if (fc) fclose(fc);
    snprintf(r.why, sizeof r.why, "bg_model_emit_c failed: %s", bg_model_errmsg(m));
    goto clean;
  }
  fclose(fc);
  char *code = file_text(cfile);
  if (!code || find_rhs_name(code, r.fn, sizeof r.fn) != 0) {
    free(code);
    snprintf(r.why, sizeof r.why, "no 'int NAME(double t, const double *x, ...)' in the emitted C");
    goto clean;
  }
  free(code);
  const char *cc = getenv("CC");
  snprintf(cmd, sizeof cmd, "%s -O2 -shared -fPIC -o '%s' '%s'", cc && *cc ? cc : "cc", sofile, cfile);
  if (system(cmd) != 0) {
    snprintf(r.why, sizeof r.why, "'%s' failed", cmd);
    goto clean;
  }
  void *h = dlopen(sofile, RTLD_NOW | RTLD_LOCAL);
  if (!h) {
    snprintf(r.why, sizeof r.why, "dlopen: %s", dlerror());
    goto clean;
  }
  void *sym = dlsym(h, r.fn);
  if (!sym) {
    snprintf(r.why, sizeof r.why, "dlsym %s: %s", r.fn, dlerror());
    dlclose(h);
    goto clean;
  }
  c_rhs_fn fn;
  memcpy(&fn, &sym, sizeof fn);
  /* agreement check at one state */
  if (bg_model_rhs(m, 0.0, x, f1) != BG_OK) die("rhs", m);
  fn(0.0, x, p, u, f2);
  for (int i = 0; i < n; i++) {
    double d = fabs(f1[i] - f2[i]) / fmax(fabs(f1[i]), 1e-300);
    if (d > r.max_rel_diff) r.max_rel_diff = d;
  }
  r.c_ns = HUGE_VAL;
  for (int rep = 0; rep < REPS; rep++) {
    t0 = now_s();
    for (long k = 0; k < evals; k++) {
      x[0] += 1e-12;
      fn(0.0, x, p, u, f2);
      acc += f2[k % n];
    }
    r.c_ns = fmin(r.c_ns, (now_s() - t0) / (double)evals * 1e9);
  }
  r.ok = 1;
  dlclose(h);
clean:
  unlink(cfile);
  unlink(sofile);
  rmdir(dir);
out:
  if (acc == 42.0) fputc(' ', stderr);   /* keep the loops from being optimised away */
  free(x);
  free(f1);
  free(f2);
  free(p);
  free(u);
  return r;
}

/* ---- main ---------------------------------------------------------------------------------- */

/* Part (d) alone: the right-hand sides of the 17-mass chain and the vehicle, tape and emitted C. */
static int rhs_only(long evals) {
  char *chain17 = chain_text(17, NULL);
  bg_model *m = build("chain17.bg", chain17);
  emit_result er = bench_emitted(m, evals);
  printf("%-58s %11.1f ns\n", "(d) rhs, tape (bg_model_rhs), 34 states", er.tape_ns);
  if (er.ok) {
    printf("%-58s %11.1f ns\n", "    rhs, emitted C -O2 (dlopen)", er.c_ns);
    printf("%-58s %14.2f\n", "    tape / emitted C", er.tape_ns / er.c_ns);
    printf("%-58s %14.1e\n", "    max relative difference tape vs C", er.max_rel_diff);
  } else {
    printf("    emitted C not measured: %s\n", er.why);
  }

  bg_model *veh = NULL;
  char verr[1024];
  if (ctba_build(NULL, "vehicle.bg", &veh, verr, sizeof verr) == 0) {
    emit_result ev = bench_emitted(veh, evals / 2);
    printf("%-58s %11.1f ns\n", "(d) rhs, tape, CTBA vehicle (model/vehicle.bg)", ev.tape_ns);
    if (ev.ok) {
      printf("%-58s %11.1f ns\n", "    rhs, emitted C -O2 (dlopen)", ev.c_ns);
      printf("%-58s %14.2f\n", "    tape / emitted C", ev.tape_ns / ev.c_ns);
      printf("%-58s %14.1e\n", "    max relative difference tape vs C", ev.max_rel_diff);
    }
  }
  bg_model_free(&veh);
  bg_model_free(&m);
  free(chain17);
  return 0;
}

int main(int argc, char **argv) {
  if (argc > 1 && strcmp(argv[1], "--rhs-only") == 0)
    return rhs_only(argc > 2 && atol(argv[2]) > 0 ? atol(argv[2]) : 500000L);
  int quick = argc > 1 && strcmp(argv[1], "--quick") == 0;
  int nb17 = 0;
  char *chain17 = chain_text(17, &nb17);

  /* (a) compile time */
  int runs_a = quick ? 20 : 200;
  double t_a = time_compile("chain17.bg", chain17, runs_a);
  char *qc = file_text(SOURCE_DIR "/examples/quarter_car.bg");
  double t_qc = qc ? time_compile("quarter_car.bg", qc, runs_a) : -1;

  /* (b) simulation */
  bg_model *m = build("chain17.bg", chain17);
  int n = bg_model_nstates(m);
  double *x = malloc(sizeof(double) * (size_t)n);
  if (!x) die("out of memory", NULL);
  int runs_b = quick ? 5 : 50;
  double *tb = malloc(sizeof(double) * (size_t)runs_b);
  if (!tb) die("out of memory", NULL);
  bg_sim_opts o;
  memset(&o, 0, sizeof o);
  o.rtol = 1e-8;
  o.atol = 1e-10;
  for (int r = 0; r < runs_b; r++) {
    bg_model_initial_state(m, x);
    double t0 = now_s();
    if (bg_model_simulate(m, &o, 0.0, x, 20.0, 0.01, NULL, NULL, NULL) != BG_OK) die("simulate", m);
    tb[r] = now_s() - t0;
  }
  double t_b = median(tb, runs_b);
  free(tb);

  /* (c) scaling */
  static const int sizes[3] = {100, 1000, 10000};
  double t_c[3];
  int nb_c[3];
  for (int k = 0; k < 3; k++) {
    char *text = chain_text(sizes[k], &nb_c[k]);
    int runs = quick ? 1 : (sizes[k] <= 100 ? 21 : sizes[k] <= 1000 ? 9 : 5);
    t_c[k] = time_compile("chain.bg", text, runs);
    free(text);
  }

  /* (c) again, with parameters per element */
  char *ptext = chain_text_params(10000, NULL, 1);
  double t_cp = time_compile("chain_p.bg", ptext, quick ? 1 : 5);
  free(ptext);

  /* (d) tape vs emitted C: the chain, and the CTBA vehicle (nonlinear, 37 states) */
  emit_result er = bench_emitted(m, quick ? 50000L : 500000L);
  bg_model *veh = NULL;
  char verr[1024];
  emit_result ev;
  memset(&ev, 0, sizeof ev);
  if (ctba_build(NULL, "vehicle.bg", &veh, verr, sizeof verr) == 0) ev = bench_emitted(veh, quick ? 20000L : 200000L);
  else snprintf(ev.why, sizeof ev.why, "%s", verr);

  printf("ctba engine benchmark%s\n\n", quick ? " (quick)" : "");
  printf("%-58s %14s\n", "measurement", "value");
  printf("%-58s %14s\n", "----------------------------------------------------------",
         "--------------");
  char label[96];
  snprintf(label, sizeof label, "(a) compile 17-mass chain, 34 states (median of %d)", runs_a);
  printf("%-58s %11.1f us\n", label, t_a * 1e6);
  if (t_qc >= 0) printf("%-58s %11.1f us\n", "    compile quarter car, 4 states", t_qc * 1e6);
  snprintf(label, sizeof label, "(b) simulate chain 20 s, 2001 outputs (median of %d)", runs_b);
  printf("%-58s %11.2f ms\n", label, t_b * 1e3);
  for (int k = 0; k < 3; k++) {
    char what[96];
    snprintf(what, sizeof what, "(c) compile chain N = %d (%d states, %d bonds)", sizes[k],
             2 * sizes[k], nb_c[k]);
    printf("%-58s %11.2f ms\n", what, t_c[k] * 1e3);
    snprintf(what, sizeof what, "    per bond");
    printf("%-58s %11.3f us\n", what, t_c[k] / nb_c[k] * 1e6);
  }
  /* time ~ bonds^k: k = 1 is linear growth */
  printf("%-58s %14.2f\n", "    growth exponent k (time ~ bonds^k), N = 100 -> 1000",
         log(t_c[1] / t_c[0]) / log((double)nb_c[1] / nb_c[0]));
  printf("%-58s %14.2f\n", "    growth exponent k (time ~ bonds^k), N = 1000 -> 10000",
         log(t_c[2] / t_c[1]) / log((double)nb_c[2] / nb_c[1]));
  printf("%-58s %11.2f ms\n", "    N = 10000, a parameter per mass, spring, damper", t_cp * 1e3);
  printf("%-58s %11.1f ns\n", "(d) rhs, tape (bg_model_rhs), 34 states", er.tape_ns);
  if (er.ok) {
    printf("%-58s %11.1f ns\n", "    rhs, emitted C -O2 (dlopen)", er.c_ns);
    printf("%-58s %14.2f\n", "    tape / emitted C", er.tape_ns / er.c_ns);
    printf("%-58s %14.1e\n", "    max relative difference tape vs C", er.max_rel_diff);
  } else {
    printf("    emitted C not measured: %s\n", er.why);
  }
  if (ev.ok) {
    printf("%-58s %11.1f ns\n", "(d) rhs, tape, CTBA vehicle (model/vehicle.bg)", ev.tape_ns);
    printf("%-58s %11.1f ns\n", "    rhs, emitted C -O2 (dlopen)", ev.c_ns);
    printf("%-58s %14.2f\n", "    tape / emitted C", ev.tape_ns / ev.c_ns);
    printf("%-58s %14.1e\n", "    max relative difference tape vs C", ev.max_rel_diff);
  } else {
    printf("    vehicle not measured: %s\n", ev.why);
  }
  bg_model_free(&veh);
  printf("\npeer (BondGraphTools 0.4.6, Python/sympy, same machine; bondgraph-cases.md):\n");
  printf("%-58s %11.0f ms\n", "    derive equations, 34-state chain", 17000.0);
  printf("%-58s %11.0f ms\n", "    derive equations, quarter car", 330.0);
  printf("%-58s %11.0f ms\n", "    solve chain, 2001 outputs", 40.0);
  printf("%-58s %14.0fx\n", "    compile speed-up, 34-state chain", 17.0 / t_a);
  printf("%-58s %14.1fx\n", "    simulation speed-up, 34-state chain", 0.040 / t_b);
  printf("    (its derivation time grows about as the square of the state count)\n");

  free(x);
  bg_model_free(&m);
  free(chain17);
  free(qc);
  return 0;
}
