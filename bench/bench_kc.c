/*
** bench_kc.c -- time of the whole K&C suite (bump, roll, lateral, brake-left, brake-right at
** 50 load steps each) on the default vehicle.
**
** One run = compile rig.bg (ctba_kc_rig_new: parse, causality, equations, tape, parameters,
** static equilibrium) + the five tests on that one rig, i.e. what `ctba kc all` computes before
** it writes files.  The median over N runs (argument 1, default 21) is printed for the whole
** run and for its two parts, so a slow part can be told apart; the target is 50 ms for the
** whole.  `bench_kc N -v` also prints the metrics of the last run.
*/
#include "ctba.h"
#include "bench_util.h"
#include "ctba_out.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>




int main(int argc, char **argv) {
  int runs = argc > 1 ? atoi(argv[1]) : 21, verbose = argc > 2 && !strcmp(argv[2], "-v");
  if (runs < 1) runs = 1;
  ctba_ctx ctx;
  memset(&ctx, 0, sizeof ctx);
  ctx.params = ctba_params_new();
  if (!ctx.params || ctba_params_validate(ctx.params)) {
    fprintf(stderr, "bench_kc: cannot make the default parameter set\n");
    return 1;
  }
  double *t_all = malloc(3 * (size_t)runs * sizeof *t_all), *t_build = t_all + runs,
         *t_tests = t_build + runs;
  ctba_kc_result res[CTBA_KC_NTESTS];
  char err[1024];
  int nsolves = 0;
  if (!t_all) return 1;
  for (int r = 0; r < runs; r++) {
    ctba_kc_rig *rig = NULL;
    double t0 = now_ms();
    if (ctba_kc_rig_new(&ctx, &rig, err, sizeof err)) {
      fprintf(stderr, "bench_kc: %s\n", err);
      return 1;
    }
    double t1 = now_ms();
    nsolves = 1;
    for (int t = 0; t < CTBA_KC_NTESTS; t++) {
      if (ctba_kc_rig_run(rig, (ctba_kc_test)t, 50, 1.0, &res[t], err, sizeof err)) {
        fprintf(stderr, "bench_kc: %s\n", err);
        return 1;
      }
      nsolves += (int)ctba_table_nrows(res[t].curves) + (t < 2);
    }
    double t2 = now_ms();
    ctba_kc_rig_free(&rig);
    t_all[r] = t2 - t0;
    t_build[r] = t1 - t0;
    t_tests[r] = t2 - t1;
    if (r < runs - 1 || !verbose)
      for (int t = 0; t < CTBA_KC_NTESTS; t++) ctba_kc_result_free(&res[t]);
  }
  double ma = median(t_all, runs), mb = median(t_build, runs), mt = median(t_tests, runs);
  printf("K&C suite (5 tests x 50 load steps, %d equilibrium solves): median of %d runs\n",
         nsolves, runs);
  printf("  whole suite            %8.2f ms   (target < 50 ms: %s)\n", ma, ma < 50 ? "met" : "MISSED");
  printf("  compile rig + static   %8.2f ms\n", mb);
  printf("  five tests             %8.2f ms   (%.1f us per solve)\n", mt, 1e3 * mt / nsolves);
  if (verbose) {
    bg_json *j = bg_json_new_stream(stdout);
    bg_json_begin_object(j);
    if (ctba_kc_write(&ctx, res, CTBA_KC_NTESTS, NULL, NULL, j, NULL, err, sizeof err))
      fprintf(stderr, "bench_kc: %s\n", err);
    bg_json_end_object(j);
    bg_json_finish(j);
    bg_json_free(&j);
    for (int t = 0; t < CTBA_KC_NTESTS; t++) ctba_kc_result_free(&res[t]);
  }
  free(t_all);
  ctba_params_free(&ctx.params);
  return 0;
}
