/*
** bench_report.c -- the computation behind `ctba report`, without writing anything.
**
** One run = the five K&C tests on one compiled rig (ctba_kc_run_tests), the ISO 7401 step
** steer (ctba_step_steer_run, default options) and the modes at the step-steer speed
** (ctba_modes_run), each building its composition from the embedded model files, as the report
** does.  Prints the median, min and max over N runs (default 15) and each part's median;
** the target for the whole is under 100 ms.  Usage: bench_report [N].
*/
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "bg_mem.h"
#include "ctba.h"
#include "bench_util.h"




int main(int argc, char **argv) {
  int N = argc > 1 ? atoi(argv[1]) : 15;
  if (N < 1) N = 1;
  ctba_ctx ctx;
  memset(&ctx, 0, sizeof ctx);
  ctx.params = ctba_params_new();
  ctx.quiet = 1;
  if (!ctx.params || ctba_params_validate(ctx.params)) return 1;
  double *t = bg_calloc(4 * (size_t)N, sizeof *t);
  if (!t) return 1;
  char err[1024];
  ctba_kc_test tests[CTBA_KC_NTESTS];
  for (int k = 0; k < CTBA_KC_NTESTS; k++) tests[k] = (ctba_kc_test)k;
  for (int i = 0; i < N; i++) {
    ctba_kc_result kc[CTBA_KC_NTESTS];
    ctba_step_result st;
    ctba_step_opts so;
    ctba_mode *md;
    int nm;
    memset(kc, 0, sizeof kc);
    memset(&st, 0, sizeof st);
    double t0 = now_s();
    if (ctba_kc_run_tests(&ctx, tests, CTBA_KC_NTESTS, 0, 1.0, kc, err, sizeof err)) goto fail;
    double t1 = now_s();
    ctba_step_opts_default(&so);
    if (ctba_step_steer_run(&ctx, &so, &st, err, sizeof err)) goto fail;
    double t2 = now_s();
    if (ctba_modes_run(&ctx, so.speed_kph, &md, &nm, err, sizeof err)) goto fail;
    double t3 = now_s();
    t[i] = t3 - t0;
    t[N + i] = t1 - t0;
    t[2 * N + i] = t2 - t1;
    t[3 * N + i] = t3 - t2;
    for (int k = 0; k < CTBA_KC_NTESTS; k++) ctba_kc_result_free(&kc[k]);
    ctba_step_result_free(&st);
    bg_free(md);
  }
  double lo = t[0], hi = t[0];
  for (int i = 0; i < N; i++) lo = t[i] < lo ? t[i] : lo, hi = t[i] > hi ? t[i] : hi;
  double total = median(t, N);
  printf("report computation (K&C suite + step steer + modes), %d runs\n", N);
  printf("  median %8.1f ms   (min %.1f, max %.1f; target < 100 ms: %s)\n", 1e3 * total, 1e3 * lo, 1e3 * hi,
         total < 0.1 ? "met" : "NOT met");
  printf("  K&C suite (5 tests)  %8.1f ms\n", 1e3 * median(t + N, N));
  printf("  step steer           %8.1f ms\n", 1e3 * median(t + 2 * N, N));
  printf("  modes                %8.1f ms\n", 1e3 * median(t + 3 * N, N));
  bg_free(t);
  ctba_params_free(&ctx.params);
  return 0;
fail:
  fprintf(stderr, "bench_report: %s\n", err);
  return 1;
}
