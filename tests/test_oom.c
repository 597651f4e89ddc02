/*
** test_oom.c -- the out-of-memory loop over the engine's public entry points (as SQLite and Lua
** run theirs): for n = 1, 2, ... the n-th allocation and all after it fail; every call must then
** return BG_ENOMEM (or succeed, if it needed no more memory), never crash, and leak nothing
** (the sanitizer build checks the leaks).  The loop ends at the first n where everything
** succeeds.
*/
#include <stdarg.h>
#include <stddef.h>
#include <setjmp.h>
#include <stdint.h>
#include <cmocka.h>

#include <stdio.h>
#include <string.h>

#include "bg.h"
#include "bg_mem.h"

static const char *model =
    "param m_s = 250 kg\nparam m_u = 35 kg\nparam k_s = 16 kN/m\nparam b_s = 1000 N s/m\n"
    "param k_t = 160000 N/m\ninput v_r = 0.1*exp(-((t - 0.5)/0.05)^2) m/s\n"
    "subsystem corner\n  port top = jb\n  port road = jt\n  C tyre k = k_t\n  I mu m = m_u\n"
    "  C spring k = k_s\n  R damper r = b_s\n  0 jt\n  1 ju\n  0 js\n  1 jrel\n  1 jb\n"
    "  bond jt -> tyre\n  bond jt -> ju\n  bond ju -> mu\n  bond ju -> js\n  bond js -> jrel\n"
    "  bond jrel -> spring\n  bond jrel -> damper\n  bond js -> jb\nend\n"
    "use corner c\nSF road f = v_r\nI ms m = m_s\n1 body\nbond road -> c.road\nbond c.top -> body\n"
    "bond body -> ms\nR r1 r = 10\nR r2 r = 20\n1 loop\n0 jl\nbond body -> jl\nbond jl -> loop\n"
    "bond loop -> r1\nbond loop -> r2\nC kl k = 100\nbond jl -> kl\n"
    "output v = flow(body) m/s\noutput f = effort(c.js) N\n";

static double kerb_velocity(double t, void *ud) {
  (void)ud;
  return t >= 0.2 && t < 0.25 ? 0.4 : 0;
}

/* Every public call in sequence; returns the first failing status (0 if all succeeded). */
static int run_all(void) {
  bg_model *m = bg_model_new();
  if (!m) return BG_ENOMEM;
  int rc = bg_model_load_string(m, "oom.bg", model, 1);
  if (!rc) rc = bg_model_set(m, "m_s", 260);
  if (!rc) rc = bg_model_compile(m);
  double x[16], y[4], J[256], B[16], E[3];
  if (!rc) rc = bg_model_initial_state(m, x);
  if (!rc) rc = bg_model_rhs(m, 0, x, J);
  if (!rc) rc = bg_model_outputs(m, 0, x, y);
  if (!rc) rc = bg_model_jacobian(m, 0, x, J);
  if (!rc) rc = bg_model_input_jacobian(m, 0, x, B);
  if (!rc) rc = bg_model_output_jacobian(m, 0, x, J, B);
  if (!rc) rc = bg_model_energy(m, 0, x, &E[0], &E[1], &E[2]);
  if (!rc) rc = bg_model_simulate(m, NULL, 0, x, 1.0, 0.1, NULL, NULL, E);
  /* a function input with its breakpoints (a kerb), integrated piecewise */
  static const double kerb[2] = {0.2, 0.25};
  if (!rc) rc = bg_model_set_input_fn(m, 0, kerb_velocity, NULL);
  if (!rc) rc = bg_model_set_input_breaks(m, 0, kerb, 2);
  if (!rc) rc = bg_model_simulate(m, NULL, 0, x, 0.5, 0.1, NULL, NULL, NULL);
  if (!rc) rc = bg_model_set_input_fn(m, 0, NULL, NULL);
  if (!rc) rc = bg_model_equilibrium(m, 0, x);
  double re[16], im[16];
  if (!rc) rc = bg_model_modes(m, 0, x, re, im, NULL);
  FILE *null = fopen("/dev/null", "w");
  if (!rc) rc = bg_model_print_causality(m, null);
  if (!rc) rc = bg_model_print_equations(m, null, BG_PRINT_TEXT);
  if (!rc) rc = bg_model_print_equations(m, null, BG_PRINT_LATEX);
  if (!rc) rc = bg_model_print_matrices(m, null);
  if (!rc) rc = bg_model_write_dot(m, null);
  if (!rc) rc = bg_model_emit_c(m, null);
  if (!rc) rc = bg_model_explain(m, null);
  fclose(null);
  bg_model_free(&m);
  assert_null(m);
  return rc;
}

static void test_oom_loop(void **st) {
  (void)st;
  bg_mem_fail_after(0);
  assert_int_equal(run_all(), 0);   /* the model itself is fine */
  long n;
  int done = 0, failures = 0;
  for (n = 1; n < 200000 && !done; n++) {
    bg_mem_fail_after(n);
    int rc = run_all();
    bg_mem_fail_after(0);
    if (rc == 0) done = 1;
    else {
      /* solver and printer statuses wrap the allocation failure; anything else is a bug */
      if (rc != BG_ENOMEM && rc != BG_ESOLVER) fail_msg("allocation %ld: status %d (%s)", n, rc, bg_status_string(rc));
      failures++;
    }
  }
  assert_true(done);
  assert_true(failures > 100);   /* the loop really exercised the failure paths */
}

int main(void) {
  const struct CMUnitTest tests[] = {cmocka_unit_test(test_oom_loop)};
  return cmocka_run_group_tests(tests, NULL, NULL);
}
