/*
** bench_tape.c -- tape evaluation against the same right-hand side as compiled straight-line C.
**
** Builds the DAG of a mass-spring-damper chain (n masses, 2n states: momentum p_i and spring
** deflection q_i; coupling i joins mass i-1 and mass i, mass 0 being ground; a force F on the
** last mass), linear and with a nonlinear variant (cubic spring, tanh friction), compiles it to
** a tape, emits C for the same roots, builds that with `cc -O2 -shared -fPIC`, loads it with
** dlopen(), and times them over many evaluations: the tape (bg_tape_eval) and the C.  Prints ns
** per evaluation and the ratio tape / C.
**
**   v_i      = p_i / m_i                           (v_0 = 0)
**   f_i      = k_i q_i [+ k3 q_i^3] + b_i (v_i - v_{i-1}) [+ c tanh(v_i / v_s)]
**   pdot_i   = -f_i + f_{i+1}   (f_{n+1} = 0; + F on the last mass)
**   qdot_i   = v_i - v_{i-1}
**
** Usage: bench_tape [evaluations]  (default 200000 per case for the 17-mass chain)
*/
#ifndef _POSIX_C_SOURCE
#define _POSIX_C_SOURCE 200809L
#endif
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "bg_dag.h"
#include "bg_emit.h"
#include "bg_tape.h"

typedef int (*rhs_fn)(double t, const double *x, const double *p, const double *u, double *out);

/* Parameters per mass i (0-based): m_i = p[4i], k_i = p[4i+1], b_i = p[4i+2], c_i = p[4i+3];
** then k3 = p[4n], v_s = p[4n+1], F = p[4n+2].  States: p_i = x[2i], q_i = x[2i+1]. */
static int build_chain(bg_dag *d, int n, int nonlinear, bg_ex *roots) {
  bg_ex vprev = bg_dag_const(d, 0.0), fnext = BG_EX_NONE;
  bg_ex *f = malloc((size_t)n * sizeof *f), *v = malloc((size_t)n * sizeof *v);
  if (!f || !v) {
    free(f);
    free(v);
    return -1;
  }
  bg_ex k3 = bg_dag_leaf(d, BG_OP_PARAM, 4 * n), vs = bg_dag_leaf(d, BG_OP_PARAM, 4 * n + 1);
  for (int i = 0; i < n; i++) {
    bg_ex pi = bg_dag_leaf(d, BG_OP_STATE, 2 * i), qi = bg_dag_leaf(d, BG_OP_STATE, 2 * i + 1);
    bg_ex m = bg_dag_leaf(d, BG_OP_PARAM, 4 * i), k = bg_dag_leaf(d, BG_OP_PARAM, 4 * i + 1);
    bg_ex b = bg_dag_leaf(d, BG_OP_PARAM, 4 * i + 2), c = bg_dag_leaf(d, BG_OP_PARAM, 4 * i + 3);
    v[i] = bg_dag_div(d, pi, m);
    bg_ex dv = bg_dag_sub(d, v[i], vprev);
    bg_ex spring = bg_dag_mul(d, k, qi);
    if (nonlinear) {
      bg_ex cube = bg_dag_op(d, BG_OP_POW, qi, bg_dag_const(d, 3), BG_EX_NONE);
      spring = bg_dag_add(d, spring, bg_dag_mul(d, k3, cube));
    }
    f[i] = bg_dag_add(d, spring, bg_dag_mul(d, b, dv));
    if (nonlinear) {
      bg_ex fr = bg_dag_op(d, BG_OP_TANH, bg_dag_div(d, v[i], vs), BG_EX_NONE, BG_EX_NONE);
      f[i] = bg_dag_add(d, f[i], bg_dag_mul(d, c, fr));
    }
    roots[2 * i + 1] = dv; /* qdot_i */
    vprev = v[i];
  }
  fnext = bg_dag_leaf(d, BG_OP_PARAM, 4 * n + 2); /* F on the last mass */
  for (int i = n - 1; i >= 0; i--) {
    roots[2 * i] = bg_dag_sub(d, fnext, f[i]); /* pdot_i = f_{i+1} - f_i */
    fnext = f[i];
  }
  free(f);
  free(v);
  return bg_dag_failed(d) ? -1 : 0;
}

static double now_ns(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}

/* Compile the emitted C into a shared object and load FUNC from it; NULL if unavailable. */
static rhs_fn build_c(const bg_dag *d, const bg_ex *roots, int nroots, const char *dir,
                      const char *tag, void **handle) {
  char src[512], so[512], cmd[2048];
  snprintf(src, sizeof src, "%s/%s.c", dir, tag);
  snprintf(so, sizeof so, "%s/%s.so", dir, tag);
  FILE *f = fopen(src, "w");
  if (!f) return NULL;
  fprintf(f, "#include <math.h>\n\n");
  int rc = bg_emit_c_function(d, roots, nroots, "rhs", f, NULL, NULL);
  fclose(f);
  if (rc != 0) return NULL;
  snprintf(cmd, sizeof cmd, "cc -std=c11 -O2 -shared -fPIC -o %s %s -lm", so, src);
  if (system(cmd) != 0) return NULL;
  *handle = dlopen(so, RTLD_NOW | RTLD_LOCAL);
  if (!*handle) return NULL;
  rhs_fn fn;
  void *sym = dlsym(*handle, "rhs");
  memcpy(&fn, &sym, sizeof fn); /* object pointer to function pointer, as POSIX allows */
  return fn;
}

static volatile double sink;

static void run_case(const char *name, int n, int nonlinear, long iters, const char *dir) {
  int nx = 2 * n, np = 4 * n + 3;
  bg_dag *d = bg_dag_new();
  bg_ex *roots = malloc((size_t)nx * sizeof *roots);
  double *x = malloc((size_t)nx * sizeof *x), *p = malloc((size_t)np * sizeof *p);
  double *out1 = malloc((size_t)nx * sizeof *out1), *out2 = malloc((size_t)nx * sizeof *out2);
  if (!d || !roots || !x || !p || !out1 || !out2 || build_chain(d, n, nonlinear, roots) != 0) {
    fprintf(stderr, "%s: cannot build the DAG\n", name);
    goto done;
  }
  for (int i = 0; i < nx; i++) x[i] = 0.01 * (i + 1);
  for (int i = 0; i < np; i++) p[i] = 1.0 + 0.001 * i;
  bg_tape *t = bg_tape_compile(d, roots, nx);
  if (!t) {
    fprintf(stderr, "%s: cannot compile the tape\n", name);
    goto done;
  }
  double *w = malloc(bg_tape_work_size(t) * sizeof *w);
  void *h = NULL;
  rhs_fn fn = build_c(d, roots, nx, dir, name, &h);

  double best_tape = 1e300, best_c = 1e300;
  for (int rep = 0; rep < 5; rep++) {
    double t0 = now_ns(), t1;
    for (long it = 0; it < iters; it++) {
      x[0] += 1e-12;
      bg_tape_eval(t, 0.0, x, p, NULL, w, out1);
      sink = out1[nx - 1];
    }
    t1 = now_ns();
    if ((t1 - t0) / (double)iters < best_tape) best_tape = (t1 - t0) / (double)iters;
    if (fn) {
      t0 = now_ns();
      for (long it = 0; it < iters; it++) {
        x[0] += 1e-12;
        fn(0.0, x, p, NULL, out2);
        sink = out2[nx - 1];
      }
      t1 = now_ns();
      if ((t1 - t0) / (double)iters < best_c) best_c = (t1 - t0) / (double)iters;
    }
  }
  double maxdiff = 0;
  if (fn) {
    bg_tape_eval(t, 0.0, x, p, NULL, w, out1);
    fn(0.0, x, p, NULL, out2);
    for (int i = 0; i < nx; i++) {
      double e = out1[i] - out2[i];
      if (e < 0) e = -e;
      if (e > maxdiff) maxdiff = e;
    }
  }
  printf("%-14s %6d %7d %6d %6zu %10.1f ", name, nx, bg_dag_size(d), bg_tape_ninstr(t),
         bg_tape_work_size(t), best_tape);
  if (fn)
    printf("%10.1f %7.2f %9.1e\n", best_c, best_tape / best_c, maxdiff);
  else
    printf("%10s %7s %9s\n", "n/a", "n/a", "n/a");
  if (h) dlclose(h);
  free(w);
  bg_tape_free(t);
done:
  bg_dag_free(d);
  free(roots);
  free(x);
  free(p);
  free(out1);
  free(out2);
}

int main(int argc, char **argv) {
  long iters = argc > 1 ? atol(argv[1]) : 200000;
  if (iters <= 0) iters = 200000;
  char dir[] = "/tmp/bench_tape_XXXXXX";
  if (!mkdtemp(dir)) {
    perror("mkdtemp");
    return 1;
  }
  printf("%-14s %6s %7s %6s %6s %10s %10s %7s %9s\n", "case", "states", "nodes", "instr", "work",
         "tape ns", "C -O2 ns", "ratio", "max|diff|");
  run_case("chain17", 17, 0, iters, dir);
  run_case("chain17_nl", 17, 1, iters, dir);
  run_case("chain500", 500, 0, iters / 20 > 0 ? iters / 20 : 1, dir);
  run_case("chain500_nl", 500, 1, iters / 20 > 0 ? iters / 20 : 1, dir);
  char cmd[600];
  snprintf(cmd, sizeof cmd, "rm -rf %s", dir);
  if (system(cmd) != 0) fprintf(stderr, "could not remove %s\n", dir);
  return 0;
}
