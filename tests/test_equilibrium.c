/*
** test_equilibrium.c -- bg_model_equilibrium on models whose states are not independent:
** the answer must be the equilibrium the dynamics reach, checked against closed forms and
** against a long simulation.
*/
#include <stdarg.h>
#include <stddef.h>
#include <setjmp.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <string.h>

#include "bg.h"

static bg_model *compile(const char *text) {
  bg_model *m = bg_model_new();
  assert_non_null(m);
  int rc = bg_model_load_string(m, "eq.bg", text, 1);
  if (!rc) rc = bg_model_compile(m);
  if (rc) fail_msg("%s", bg_model_errmsg(m));
  return m;
}

/* Two springs in parallel, each with its own state: equal deflection F/(k1 + k2), not the
** minimum-norm split.  Closed form, to rounding (1e-12 relative). */
static void test_parallel_springs(void **st) {
  (void)st;
  bg_model *m = compile("param k1 = 1000\nparam k2 = 3000\nSE F e = 100\nI m m = 1\nR d r = 50\n"
                        "C s1 k = k1\nC s2 k = k2\n1 v\nbond F -> v\nbond v -> m\nbond v -> d\n"
                        "bond v -> s1\nbond v -> s2\n");
  double x[3] = {0, 0, 0};
  assert_int_equal(bg_model_equilibrium(m, 0, x), 0);
  int i1 = bg_model_state_index(m, "q_s1"), i2 = bg_model_state_index(m, "q_s2");
  assert_true(fabs(x[i1] - 0.025) < 1e-12 * 0.025);
  assert_true(fabs(x[i2] - 0.025) < 1e-12 * 0.025);
  bg_model_free(&m);
}

/* The invariant keeps its initial value: springs pre-deflected differently keep their
** difference (the dynamics cannot change q1 - q2), checked against the closed form
** q1 = (F + k2 d)/(k1 + k2), q2 = q1 - d, and against a long damped simulation (1e-8). */
static void test_invariant_kept(void **st) {
  (void)st;
  bg_model *m = compile("param k1 = 1000\nparam k2 = 3000\nSE F e = 100\nI m m = 1\nR d r = 50\n"
                        "C s1 k = k1\nC s2 k = k2\n1 v\nbond F -> v\nbond v -> m\nbond v -> d\n"
                        "bond v -> s1\nbond v -> s2\ninit s1 = 0.01\n");
  double x[3], xs[3];
  bg_model_initial_state(m, x);
  memcpy(xs, x, sizeof x);
  assert_int_equal(bg_model_equilibrium(m, 0, x), 0);
  int i1 = bg_model_state_index(m, "q_s1"), i2 = bg_model_state_index(m, "q_s2");
  double d = 0.01, q1 = (100 + 3000 * d) / 4000, q2 = q1 - d;
  assert_true(fabs(x[i1] - q1) < 1e-12);
  assert_true(fabs(x[i2] - q2) < 1e-12);
  bg_sim_opts o = {1e-11, 1e-14, 0, 0};
  assert_int_equal(bg_model_simulate(m, &o, 0, xs, 30, 0.1, NULL, NULL, NULL), 0);
  assert_true(fabs(xs[i1] - q1) < 1e-8);
  assert_true(fabs(xs[i2] - q2) < 1e-8);
  bg_model_free(&m);
}

/* A regular system still goes through the ordinary path: mass-spring-damper, q = F/k. */
static void test_regular(void **st) {
  (void)st;
  bg_model *m = compile("SE F e = 2\nI m m = 3\nC s k = 8\nR d r = 1\n1 v\nbond F -> v\nbond v -> m\n"
                        "bond v -> s\nbond v -> d\n");
  double x[2] = {0.3, -1};
  assert_int_equal(bg_model_equilibrium(m, 0, x), 0);
  assert_true(fabs(x[bg_model_state_index(m, "q_s")] - 0.25) < 1e-12);
  assert_true(fabs(x[bg_model_state_index(m, "p_m")]) < 1e-12);
  bg_model_free(&m);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_parallel_springs),
      cmocka_unit_test(test_invariant_kept),
      cmocka_unit_test(test_regular),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
