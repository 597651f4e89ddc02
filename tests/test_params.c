/*
** test_params.c -- unit conversion (bg_units) and the vehicle parameter set (ctba_params).
**
** Conversions are checked against factors worked out by hand (kN, mm, deg = pi/180 rad,
** km/h = 1/3.6 m/s).  Parameter files are written to mkstemp() files; every error class is
** checked for its exact "FILE:LINE:COL: error:" prefix and a message substring, and that a
** failed read leaves the set unchanged.  The write/read round trip must reproduce every value
** bit for bit.  An out-of-memory loop runs the public entry points with allocation N failing.
*/
#include <stdarg.h>
#include <stddef.h>
#include <setjmp.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "bg.h"
#include "bg_mem.h"
#include "ctba_params.h"

#define PI 3.14159265358979323846

/* |a - b| <= tol, with both values in the failure message. */
#define assert_near(a, b, tol)                                                              \
  do {                                                                                      \
    double near_a_ = (a), near_b_ = (b), near_t_ = (tol);                                   \
    if (!(fabs(near_a_ - near_b_) <= near_t_))                                              \
      fail_msg("%s = %.17g, expected %.17g (tolerance %g)", #a, near_a_, near_b_, near_t_); \
  } while (0)

/* ---- helpers ---- */

/* Write text to a fresh temporary file; path receives its name. */
static void temp_file(char *path, size_t n, const char *text) {
  int fd;
  FILE *f;
  snprintf(path, n, "/tmp/ctba_params_XXXXXX");
  fd = mkstemp(path);
  assert_true(fd >= 0);
  f = fdopen(fd, "w");
  assert_non_null(f);
  fputs(text, f);
  assert_int_equal(fclose(f), 0);
}

/* Read text from a temp file and expect an error with prefix "PATH:LINE:COL: error: " and a
** message containing want.  Returns the status. */
static int expect_read_error(const char *text, int line, int col, const char *want) {
  char path[64], prefix[128];
  ctba_params *p = ctba_params_new();
  const char *msg;
  int rc;
  assert_non_null(p);
  temp_file(path, sizeof path, text);
  rc = ctba_params_read_file(p, path);
  if (rc == BG_OK) rc = ctba_params_validate(p);
  msg = ctba_params_errmsg(p);
  snprintf(prefix, sizeof prefix, "%s:%d:%d: error: ", path, line, col);
  if (rc == BG_OK || strncmp(msg, prefix, strlen(prefix)) != 0 || !strstr(msg, want))
    fail_msg("for %s\n  expected %s...%s\n  got (%d) %s", text, prefix, want, rc, msg);
  unlink(path);
  ctba_params_free(&p);
  assert_null(p);
  return rc;
}

static void expect_set_error(const char *assignment, int col, const char *want) {
  char prefix[64];
  ctba_params *p = ctba_params_new();
  const char *msg;
  int rc;
  assert_non_null(p);
  rc = ctba_params_set_string(p, assignment);
  if (rc == BG_OK) rc = ctba_params_validate(p);
  msg = ctba_params_errmsg(p);
  snprintf(prefix, sizeof prefix, "--set:1:%d: error: ", col);
  if (rc == BG_OK || strncmp(msg, prefix, strlen(prefix)) != 0 || !strstr(msg, want))
    fail_msg("for --set %s\n  expected %s...%s\n  got (%d) %s", assignment, prefix, want, rc, msg);
  ctba_params_free(&p);
}

/* One unit system for the unit tests, made on first use (the process frees it at exit). */
static bg_units *U(void) {
  static bg_units *u;
  if (!u) assert_int_equal(bg_units_new(&u, NULL, 0), BG_OK);
  return u;
}

static double to_si(double v, const char *unit, const char *si_unit) {
  char err[256];
  double si = NAN;
  int rc = bg_units_to_si(U(), v, unit, si_unit, &si, err, sizeof err);
  if (rc != BG_OK) fail_msg("%g %s -> %s: %s", v, unit, si_unit ? si_unit : "SI", err);
  return si;
}

/* ---- units ---- */

static void test_units_convert(void **state) {
  double v;
  char err[256];
  (void)state;
  assert_near(to_si(21.9, "kN/m", "N/m"), 21900.0, 1e-9);
  assert_near(to_si(1.2, "N/mm", "N/m"), 1200.0, 1e-9);
  assert_near(to_si(1.0, "N m/deg", "N m/rad"), 57.2957795, 1e-7);
  assert_near(to_si(1.0, "N m/deg", "N m/rad"), 180.0 / PI, 1e-12);
  assert_near(to_si(65.0, "km/h", "m/s"), 18.0555556, 1e-7);
  assert_near(to_si(65.0, "kph", "m/s"), 65.0 / 3.6, 1e-12);
  assert_near(to_si(3.0, "deg", "rad"), 0.0523598776, 1e-10);
  assert_near(to_si(3.0, "deg", NULL), 3.0 * PI / 180.0, 1e-15);
  assert_near(to_si(450.0, "mm", "m"), 0.45, 1e-15);
  assert_near(to_si(2.0, "kN", "N"), 2000.0, 1e-12);
  assert_near(to_si(1.0, "kg m^2", "kg m^2"), 1.0, 0);
  assert_near(to_si(1459.0, "N s/m", "N s/m"), 1459.0, 1e-12);
  assert_near(to_si(9.81, "m/s^2", NULL), 9.81, 1e-15);
  assert_near(to_si(5.0, "1", "1"), 5.0, 0);
  assert_near(to_si(5.0, "", ""), 5.0, 0);
  assert_near(to_si(5.0, "  kN/m ", "N/m"), 5000.0, 1e-12);
  assert_near(to_si(18000.0, "mm^4", "m^4"), 1.8e-8, 1e-22);
  assert_near(to_si(210.0, "GPa", "Pa"), 210e9, 1e-3);
  /* radians are dimensionless: torque units are accepted for a rotational stiffness */
  assert_near(to_si(12.88, "kN m/rad", "N m/rad"), 12880.0, 1e-9);
  assert_near(to_si(12.88, "kN m", "N m/rad"), 12880.0, 1e-9);
  /* cached converters give the same answer */
  assert_near(to_si(21.9, "kN/m", "N/m"), 21900.0, 1e-9);

  assert_int_equal(bg_units_from_si(U(), 65.0 / 3.6, "km/h", &v, err, sizeof err), BG_OK);
  assert_near(v, 65.0, 1e-12);
  assert_int_equal(bg_units_from_si(U(), 0.0523598776, "deg", &v, err, sizeof err), BG_OK);
  assert_near(v, 3.0, 1e-8);
  assert_int_equal(bg_units_from_si(U(), 21900.0, "kN/m", &v, err, sizeof err), BG_OK);
  assert_near(v, 21.9, 1e-12);
}

static void test_units_refused(void **state) {
  char err[256];
  double v = 0;
  (void)state;
  assert_int_equal(bg_units_to_si(U(), 1.0, "kg", "N/m", &v, err, sizeof err), BG_EUNIT);
  assert_string_equal(err, "unit 'kg' is not a stiffness: expected a unit convertible to N/m");
  assert_int_equal(bg_units_to_si(U(), 1.0, "N/m", "N m/rad", &v, err, sizeof err), BG_EUNIT);
  assert_non_null(strstr(err, "not a rotational stiffness"));
  assert_int_equal(bg_units_to_si(U(), 1.0, "m", "", &v, err, sizeof err), BG_EUNIT);
  assert_non_null(strstr(err, "expected a unit convertible to 1"));
  assert_int_equal(bg_units_to_si(U(), 1.0, "furlongs_per_blob", "m", &v, err, sizeof err), BG_EUNIT);
  assert_non_null(strstr(err, "cannot parse unit 'furlongs_per_blob'"));
  assert_int_equal(bg_units_to_si(U(), 1.0, "kN//m", "N/m", &v, err, sizeof err), BG_EUNIT);
  assert_non_null(strstr(err, "cannot parse unit"));
  assert_int_equal(bg_units_from_si(U(), 1.0, "nonsense_unit", &v, err, sizeof err), BG_EUNIT);
  /* an unnamed dimension still gets a clear message */
  assert_int_equal(bg_units_to_si(U(), 1.0, "kg", "m^3/s", &v, err, sizeof err), BG_EUNIT);
  assert_non_null(strstr(err, "wrong dimension: expected a unit convertible to m^3/s"));
}

/* ---- the table and defaults ---- */

static void test_defaults(void **state) {
  ctba_params *p = ctba_params_new();
  double v;
  int i, pos = 0, count = 0;
  ctba_param_item it;
  (void)state;
  assert_non_null(p);
  assert_int_equal(ctba_params_validate(p), BG_OK);
  assert_string_equal(ctba_params_errmsg(p), "");
  assert_near(ctba_params_get(p, CTBA_P_M_T), 1411.0, 1e-9);
  assert_true(ctba_params_is_derived(p, CTBA_P_M_T));
  assert_false(ctba_params_is_explicit(p, CTBA_P_M_T));
  assert_near(ctba_params_get(p, CTBA_P_K_TRB), 1080.0, 0);
  assert_near(ctba_params_get(p, CTBA_P_K_SF), 21900.0, 0);
  assert_near(ctba_params_get(p, CTBA_P_T_F), ctba_params_get(p, CTBA_P_W2), 0);
  assert_true(isnan(ctba_params_get(p, CTBA_P_BEAM_J)));
  assert_true(isnan(ctba_params_get(p, -1)));
  assert_int_equal(ctba_params_get_by_name(p, "h_g", &v), BG_OK);
  assert_near(v, 0.265, 0);
  assert_int_equal(ctba_params_get_by_name(p, "h_cg", &v), BG_ENAME);
  assert_int_equal(ctba_param_lookup("C_alpha_r"), CTBA_P_C_ALPHA_R);
  assert_int_equal(ctba_param_lookup("nope"), -1);
  assert_null(ctba_param_info_get(CTBA_NPARAMS));
  assert_string_equal(ctba_param_info_get(CTBA_P_K_TX)->unit, "N m/rad");
  assert_string_equal(ctba_param_kind_name(ctba_param_info_get(CTBA_P_EI_P)->kind),
                      "bending stiffness");

  /* every table unit parses and is its own SI form */
  for (i = 0; i < CTBA_NPARAMS; i++) {
    const ctba_param_info *inf = ctba_param_info_get(i);
    assert_near(to_si(1.0, inf->unit, NULL), 1.0, 1e-15);
  }
  /* the iterator visits every parameter once, in table order */
  while (ctba_params_next(p, &pos, &it)) {
    assert_int_equal(it.id, count);
    assert_string_equal(it.name, ctba_param_info_get(count)->name);
    count++;
  }
  assert_int_equal(count, CTBA_NPARAMS);
  pos = CTBA_P_BEAM_J;
  assert_true(ctba_params_next(p, &pos, &it));
  assert_false(it.set);
  assert_false(it.model);
  pos = CTBA_P_K_TRB;
  assert_true(ctba_params_next(p, &pos, &it));
  assert_true(it.set && it.model);
  ctba_params_free(&p);
  ctba_params_free(NULL);
}

/* ---- reading ---- */

static void test_read_file(void **state) {
  char path[64];
  ctba_params *p = ctba_params_new();
  (void)state;
  temp_file(path, sizeof path,
            "# a vehicle\r\n"
            "\n"
            "k_sf = 21.9 kN/m   # wheel rate\n"
            "  k_tx = 1.2e3 N m/deg\n"
            "m_s = 1280 kg\n"
            "\tL_T=450 mm\n"
            "mu = 18\n"
            "k_sr = 2.5e4\n"
            "b_tx = 0.5 N m s/deg\n"
            "C_alpha_f = 1 kN/deg");
  assert_int_equal(ctba_params_read_file(p, path), BG_OK);
  assert_int_equal(ctba_params_validate(p), BG_OK);
  assert_near(ctba_params_get(p, CTBA_P_K_SF), 21900.0, 1e-9);
  assert_near(ctba_params_get(p, CTBA_P_K_TX), 1.2e3 * 180.0 / PI, 1e-9);
  assert_near(ctba_params_get(p, CTBA_P_M_S), 1280.0, 0);
  assert_near(ctba_params_get(p, CTBA_P_M_T), 1280.0 + 4 * 32.8, 1e-9);
  assert_near(ctba_params_get(p, CTBA_P_L_T), 0.45, 1e-15);
  assert_near(ctba_params_get(p, CTBA_P_MU), 18.0, 0);
  assert_near(ctba_params_get(p, CTBA_P_K_SR), 25000.0, 0);
  assert_near(ctba_params_get(p, CTBA_P_B_TX), 0.5 * 180.0 / PI, 1e-12);
  assert_near(ctba_params_get(p, CTBA_P_C_ALPHA_F), 1000.0 * 180.0 / PI, 1e-9);
  assert_true(ctba_params_is_explicit(p, CTBA_P_K_SF));
  assert_false(ctba_params_is_explicit(p, CTBA_P_K_T));
  unlink(path);

  /* a missing file */
  assert_int_equal(ctba_params_read_file(p, "/nonexistent/dir/vehicle.par"), BG_EIO);
  assert_non_null(strstr(ctba_params_errmsg(p), "cannot open parameter file"));
  ctba_params_free(&p);
}

static void test_read_errors(void **state) {
  (void)state;
  assert_int_equal(expect_read_error("# x\nh_cg = 0.3\n", 2, 1,
                                     "unknown parameter 'h_cg' (did you mean 'h_g'?)"), BG_ENAME);
  expect_read_error("K_SF = 3\n", 1, 1, "did you mean 'k_sf'?");
  expect_read_error("k_torb = 3\n", 1, 1, "did you mean 'k_trb'?");
  expect_read_error("completely_unrelated = 3\n", 1, 1, "unknown parameter 'completely_unrelated'");
  assert_int_equal(expect_read_error("m_s = 1280\nk_sf 21.9 kN/m\n", 2, 6, "missing '=' after 'k_sf'"),
                   BG_ESYNTAX);
  expect_read_error("k_sf\n", 1, 5, "missing '='");
  expect_read_error("= 3\n", 1, 1, "expected a parameter name");
  assert_int_equal(expect_read_error("k_sf = abc\n", 1, 8, "bad number 'abc' for 'k_sf'"), BG_ESYNTAX);
  expect_read_error("k_sf =   1.2.3 kN/m\n", 1, 10, "bad number '1.2.3'");
  expect_read_error("k_sf =\n", 1, 7, "expected a number after '='");
  expect_read_error("k_sf = 0x10\n", 1, 8, "bad number '0x10'");
  expect_read_error("k_sf = 1e999\n", 1, 8, "out of range");
  assert_int_equal(expect_read_error("\nk_sf = 3 kg\n", 2, 10,
                                     "parameter 'k_sf' (stiffness, N/m): unit 'kg' is not a "
                                     "stiffness: expected a unit convertible to N/m"), BG_EUNIT);
  expect_read_error("k_tx = 3 N/m # bushing\n", 1, 10, "not a rotational stiffness");
  expect_read_error("k_sf = 3 kN//m\n", 1, 10, "cannot parse unit 'kN//m'");
  assert_int_equal(expect_read_error("m_us = -3 kg\n", 1, 8, "m_us must be positive"), BG_EVALUE);
  expect_read_error("k_sf = 0\n", 1, 8, "k_sf must be positive");
  expect_read_error("b_sf = -1\n", 1, 8, "b_sf must be zero or positive");
  assert_int_equal(expect_read_error("k_sf = 1\nk_sr = 2\n  k_sf = 3\n", 3, 3,
                                     "duplicate assignment to 'k_sf' (first set at"), BG_ENAME);
  /* validation: the location is the latest assignment involved */
  assert_int_equal(expect_read_error("m_t = 1500 kg\nm_s =  1280 kg\n", 2, 8,
                                     "inconsistent m_t: m_t = 1500 kg is given, but the rule "
                                     "m_t = m_s + 4 m_us with m_s = 1280 kg, m_us = 32.8 kg gives "
                                     "1411.2 kg"), BG_EVALUE);
  expect_read_error("m_t = 100 kg\n", 1, 7, "leaves no sprung mass");
  expect_read_error("L_1 = 0.5\n", 1, 7, "L_1 < L_T fails");
  expect_read_error("L_1 = 0.3\nL_T = 0.25\n", 2, 7, "L_1 < L_T fails");
  expect_read_error("L_0 = 0.9\n", 1, 7, "L_0 < w2 fails");
  expect_read_error("L_b = 1.6\n", 1, 7, "L_b < 2 w2 fails");
  expect_read_error("h_g = -0.1\n", 1, 7, "h_g must be positive");
  expect_read_error("beam_J = 2e-8 m^4\nk_trb = 1080\n", 2, 9,
                    "inconsistent k_trb: k_trb = 1080 N m/rad is given, but the section");
}

static void test_failed_read_changes_nothing(void **state) {
  ctba_params *p = ctba_params_new();
  (void)state;
  assert_int_equal(ctba_params_read_string(p, "x.par", "k_sf = 30 kN/m\nk_sr = 1 kg\n"), BG_EUNIT);
  assert_string_equal(ctba_params_errmsg(p),
                      "x.par:2:10: error: parameter 'k_sr' (stiffness, N/m): unit 'kg' is not a "
                      "stiffness: expected a unit convertible to N/m");
  assert_near(ctba_params_get(p, CTBA_P_K_SF), 21900.0, 0);
  assert_false(ctba_params_is_explicit(p, CTBA_P_K_SF));
  /* a later read may override an earlier one */
  assert_int_equal(ctba_params_read_string(p, "a.par", "k_sf = 30 kN/m\n"), BG_OK);
  assert_int_equal(ctba_params_read_string(p, "b.par", "k_sf = 31 kN/m\n"), BG_OK);
  assert_near(ctba_params_get(p, CTBA_P_K_SF), 31000.0, 1e-9);
  ctba_params_free(&p);
}

/* ---- derivation rules ---- */

static void test_mass_rules(void **state) {
  ctba_params *p = ctba_params_new();
  (void)state;
  /* m_t alone: m_s follows */
  assert_int_equal(ctba_params_read_string(p, "m.par", "m_t = 1500 kg\nm_us = 40 kg\n"), BG_OK);
  assert_int_equal(ctba_params_validate(p), BG_OK);
  assert_near(ctba_params_get(p, CTBA_P_M_S), 1340.0, 1e-9);
  assert_true(ctba_params_is_derived(p, CTBA_P_M_S));
  assert_false(ctba_params_is_derived(p, CTBA_P_M_T));
  ctba_params_free(&p);

  /* all three, consistent: accepted */
  p = ctba_params_new();
  assert_int_equal(ctba_params_read_string(p, "m.par", "m_t = 1411\nm_s = 1279.8\nm_us = 32.8\n"),
                   BG_OK);
  assert_int_equal(ctba_params_validate(p), BG_OK);
  /* then an override of m_us breaks the rule: refused */
  assert_int_equal(ctba_params_set_string(p, "m_us=35kg"), BG_OK);
  assert_int_equal(ctba_params_validate(p), BG_EVALUE);
  assert_non_null(strstr(ctba_params_errmsg(p), "--set:1:6: error: inconsistent m_t"));
  ctba_params_free(&p);

  /* programmatic set: no location */
  p = ctba_params_new();
  assert_int_equal(ctba_params_set(p, CTBA_P_M_T, 1600.0), BG_OK);
  assert_int_equal(ctba_params_set(p, CTBA_P_M_S, 1000.0), BG_OK);
  assert_int_equal(ctba_params_validate(p), BG_EVALUE);
  assert_true(strncmp(ctba_params_errmsg(p), "error: inconsistent m_t", 23) == 0);
  assert_int_equal(ctba_params_set(p, CTBA_P_J_Z, -1.0), BG_EVALUE);
  assert_int_equal(ctba_params_set(p, CTBA_NPARAMS, 1.0), BG_ENAME);
  ctba_params_free(&p);
}

static void test_beam_rules(void **state) {
  ctba_params *p = ctba_params_new();
  double k;
  (void)state;
  assert_int_equal(ctba_params_read_string(p, "beam.par",
                                           "beam_G = 80 GPa\n"
                                           "beam_J = 18000 mm^4\n"
                                           "L_b = 1.4 m\n"
                                           "beam_E = 200e9\n"
                                           "beam_I_p = 2.0e-7 m^4\n"),
                   BG_OK);
  assert_int_equal(ctba_params_validate(p), BG_OK);
  k = 80e9 * 1.8e-8 / 1.4;
  assert_near(ctba_params_get(p, CTBA_P_K_TRB), k, 1e-9 * k);
  assert_true(ctba_params_is_derived(p, CTBA_P_K_TRB));
  assert_near(ctba_params_get(p, CTBA_P_EI_P), 4.0e4, 1e-6);
  assert_true(ctba_params_is_derived(p, CTBA_P_EI_P));
  assert_false(ctba_params_is_derived(p, CTBA_P_EI_S));
  assert_near(ctba_params_get(p, CTBA_P_EI_S), 3.9e4, 0);
  /* k_trb given as well, and consistent: accepted */
  assert_int_equal(ctba_params_set(p, CTBA_P_K_TRB, k), BG_OK);
  assert_int_equal(ctba_params_validate(p), BG_OK);
  ctba_params_free(&p);

  /* without beam_J, L_b alone leaves k_trb alone */
  p = ctba_params_new();
  assert_int_equal(ctba_params_set_string(p, "L_b=1.5 m"), BG_OK);
  assert_near(ctba_params_get(p, CTBA_P_K_TRB), 1080.0, 0);
  ctba_params_free(&p);
}

/* ---- --set ---- */

static void test_set_string(void **state) {
  ctba_params *p = ctba_params_new();
  (void)state;
  assert_int_equal(ctba_params_set_string(p, "k_sf=25kN/m"), BG_OK);
  assert_near(ctba_params_get(p, CTBA_P_K_SF), 25000.0, 1e-9);
  assert_int_equal(ctba_params_set_string(p, "k_tx = 1.2e3 N m/deg"), BG_OK);
  assert_near(ctba_params_get(p, CTBA_P_K_TX), 1.2e3 * 180.0 / PI, 1e-9);
  assert_int_equal(ctba_params_set_string(p, "k_sf=26"), BG_OK);   /* overrides */
  assert_near(ctba_params_get(p, CTBA_P_K_SF), 26.0, 0);
  assert_int_equal(ctba_params_set_string(p, "mu=-2"), BG_EVALUE);
  assert_near(ctba_params_get(p, CTBA_P_MU), 20.0, 0);
  assert_int_equal(ctba_params_set_string(p, ""), BG_ESYNTAX);
  assert_int_equal(ctba_params_set_string(p, "k_sf=1\nk_sr=2"), BG_ESYNTAX);
  assert_int_equal(ctba_params_validate(p), BG_OK);
  ctba_params_free(&p);

  expect_set_error("k_sf 25", 6, "missing '=' after 'k_sf'");
  expect_set_error("k_sf=25 kg", 9, "is not a stiffness");
  expect_set_error("k_sff=25", 1, "did you mean 'k_sf'?");
  expect_set_error("k_sf=x", 6, "bad number 'x'");
  expect_set_error("L_1=0.6m", 5, "L_1 < L_T fails");
}

/* ---- writing ---- */

static void assert_same_sets(const ctba_params *a, const ctba_params *b) {
  int i;
  for (i = 0; i < CTBA_NPARAMS; i++) {
    double va = ctba_params_get(a, i), vb = ctba_params_get(b, i);
    if (!(va == vb || (isnan(va) && isnan(vb))))
      fail_msg("%s: %.17g != %.17g", ctba_param_info_get(i)->name, va, vb);
    assert_int_equal(ctba_params_is_derived(a, i), ctba_params_is_derived(b, i));
  }
}

static void round_trip(ctba_params *p) {
  char path[64];
  FILE *f;
  int fd;
  ctba_params *q = ctba_params_new();
  snprintf(path, sizeof path, "/tmp/ctba_params_XXXXXX");
  fd = mkstemp(path);
  assert_true(fd >= 0);
  f = fdopen(fd, "w");
  assert_non_null(f);
  assert_int_equal(ctba_params_write(p, f), BG_OK);
  assert_int_equal(fclose(f), 0);
  assert_int_equal(ctba_params_read_file(q, path), BG_OK);
  assert_int_equal(ctba_params_validate(q), BG_OK);
  assert_same_sets(p, q);
  unlink(path);
  ctba_params_free(&q);
}

static void test_round_trip(void **state) {
  ctba_params *p = ctba_params_new();
  char *text = NULL;
  size_t len = 0;
  FILE *mem;
  (void)state;
  round_trip(p);
  /* awkward values, derived m_s and k_trb */
  assert_int_equal(ctba_params_read_string(p, "v.par",
                                           "m_t = 1433.3 kg\n"
                                           "k_tx = 1.234e3 N m/deg\n"
                                           "L_T = 0.4711\n"
                                           "beam_J = 17777 mm^4\n"
                                           "mu = 0.1\n"
                                           "b_sf = 1.1\n"),
                   BG_OK);
  assert_int_equal(ctba_params_validate(p), BG_OK);
  assert_true(ctba_params_is_derived(p, CTBA_P_M_S));
  assert_true(ctba_params_is_derived(p, CTBA_P_K_TRB));
  round_trip(p);

  /* the written text is grouped in sections and comments derived values */
  mem = open_memstream(&text, &len);
  assert_non_null(mem);
  assert_int_equal(ctba_params_write(p, mem), BG_OK);
  fclose(mem);
  assert_non_null(strstr(text, "# ---- masses and inertias ----"));
  assert_non_null(strstr(text, "# ---- twist beam and bushings ----"));
  assert_non_null(strstr(text, "# m_s       = "));
  assert_non_null(strstr(text, "derived: m_s = m_t - 4 m_us"));
  assert_non_null(strstr(text, "k_sf      = 21900 N/m"));
  assert_non_null(strstr(text, "# beam_I_p  = (not set)"));
  assert_non_null(strstr(text, "[k_τrb]"));
  assert_true(strstr(text, "masses and inertias") < strstr(text, "geometry") &&
              strstr(text, "geometry") < strstr(text, "springs and dampers") &&
              strstr(text, "springs and dampers") < strstr(text, "---- tyres") &&
              strstr(text, "---- tyres") < strstr(text, "twist beam and bushings"));
  free(text);
  ctba_params_free(&p);
}

/* ---- out of memory ---- */

static void test_oom(void **state) {
  long n;
  int ok = 0;
  (void)state;
  for (n = 1; n < 200 && !ok; n++) {
    ctba_params *p;
    int rc = BG_ENOMEM;
    bg_mem_fail_after(n);
    p = ctba_params_new();
    if (p) {
      rc = ctba_params_read_string(p, "oom.par", "k_sf = 22 kN/m\nbeam_J = 2e-8 m^4\n");
      if (rc == BG_OK) rc = ctba_params_set_string(p, "C_alpha_r = 61 kN/rad");
      if (rc == BG_OK) rc = ctba_params_validate(p);
      if (rc == BG_OK) {
        assert_near(ctba_params_get(p, CTBA_P_C_ALPHA_R), 61000.0, 1e-9);
        ok = 1;
      } else {
        assert_int_equal(rc, BG_ENOMEM);
      }
    }
    ctba_params_free(&p);
  }
  bg_mem_fail_after(0);
  assert_true(ok);
}

int main(void) {
  const struct CMUnitTest tests[] = {
    cmocka_unit_test(test_units_convert),
    cmocka_unit_test(test_units_refused),
    cmocka_unit_test(test_defaults),
    cmocka_unit_test(test_read_file),
    cmocka_unit_test(test_read_errors),
    cmocka_unit_test(test_failed_read_changes_nothing),
    cmocka_unit_test(test_mass_rules),
    cmocka_unit_test(test_beam_rules),
    cmocka_unit_test(test_set_string),
    cmocka_unit_test(test_round_trip),
    cmocka_unit_test(test_oom),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
