/*
** bench_dyn.c -- how long the paper's step steer takes: 65 km/h, 3 deg, 4 s on the default
** vehicle, from the straight-running equilibrium to the ISO 7401 metrics.
**
** The composition is compiled once (as a report or a parameter sweep does); each timed run is
** ctba_step_steer_sim: equilibrium, integration with 1 ms analysis samples, metrics.  Prints
** the median of N runs (argv[1], default 31) and, for the accuracy side of the trade, the
** largest difference of every metric from a run at rtol 1e-10 / atol 1e-12.
**   usage: bench_dyn [N] [RTOL ATOL]
*/
#include "ctba.h"
#include "bench_util.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>



int main(int argc, char **argv) {
  int n = argc > 1 ? atoi(argv[1]) : 31;
  if (n < 1) n = 1;
  ctba_ctx ctx;
  memset(&ctx, 0, sizeof ctx);
  ctx.params = ctba_params_new();
  if (!ctx.params || ctba_params_validate(ctx.params)) return 1;
  char err[1024];
  bg_model *m;
  double t_build = now_ms();
  if (ctba_build(&ctx, "vehicle.bg", &m, err, sizeof err)) {
    fprintf(stderr, "bench_dyn: %s\n", err);
    return 1;
  }
  t_build = now_ms() - t_build;
  ctba_step_opts o;
  ctba_step_opts_default(&o);
  if (argc > 3) {
    o.rtol = atof(argv[2]);
    o.atol = atof(argv[3]);
  }
  double *t = malloc((size_t)n * sizeof *t);
  ctba_step_result r;
  for (int i = 0; i < n; i++) {
    double t0 = now_ms();
    if (ctba_step_steer_sim(m, &o, &r, err, sizeof err)) {
      fprintf(stderr, "bench_dyn: %s\n", err);
      return 1;
    }
    t[i] = now_ms() - t0;
    if (i < n - 1) ctba_step_result_free(&r);
  }
  qsort(t, (size_t)n, sizeof *t, bench_cmp_double);
  printf("step steer 65 km/h, 3 deg, 4 s (%d states, rtol %g, atol %g): median %.2f ms, min %.2f ms over %d runs"
         " (compile %.1f ms, once)\n",
         bg_model_nstates(m), o.rtol, o.atol, t[n / 2], t[0], n, t_build);
  ctba_step_opts ot = o;
  ot.rtol = 1e-10;
  ot.atol = 1e-12;
  ctba_step_result rt;
  if (ctba_step_steer_sim(m, &ot, &rt, err, sizeof err)) {
    fprintf(stderr, "bench_dyn: %s\n", err);
    return 1;
  }
  printf("  %-28s %12s %12s %10s\n", "metric", "this run", "tight tol", "diff");
  for (int k = 0; k < r.nmetrics; k++) {
    double a = r.metrics[k].value, b = ctba_step_metric(&rt, r.metrics[k].name);
    printf("  %-28s %12.6g %12.6g %10.2e\n", r.metrics[k].name, a, b, a - b);
  }
  ctba_step_result_free(&r);
  ctba_step_result_free(&rt);
  free(t);
  bg_model_free(&m);
  ctba_ctx_free(&ctx);
  return 0;
}
