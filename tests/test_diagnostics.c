/*
** test_diagnostics.c -- every class of bad model, through the public API.
**
** Each case is a small .bg text loaded with bg_model_load_string() under the name "diag.bg" and
** compiled.  The first failing call must return the expected status class and leave a message
** "diag.bg:LINE:COL: error: ..." that points at the offending token and names the thing at
** fault.  Cases marked "wording assumed" check only a key substring where the exact message is
** the engine's choice; where more than one location is defensible the table lists each one.
** One case is legal on purpose: a 1-junction with a single bond.
*/
#include <stdarg.h>
#include <stddef.h>
#include <setjmp.h>
#include <stdint.h>
#include <cmocka.h>

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bg.h"

#define ANY_STATUS 1   /* any negative status */
#define MAX_LOCS 4

typedef struct { int line, col; } loc;   /* col 0: any column */

typedef struct {
  const char *label;
  const char *text;
  int status;              /* expected status, or ANY_STATUS */
  loc locs[MAX_LOCS];      /* acceptable locations (first entry: the preferred one) */
  const char *keys;        /* substrings, '|' separates alternatives: one must occur */
} diag_case;

static const diag_case cases[] = {
    /* hardening: each of these once crashed or misbehaved */
    {"sensing an element by its bare name", "SE src e = 1\nR res r = 2\nbond src -> res\noutput y = res\n",
     BG_ENAME, {{4, 12}}, "flow(res)"},
    {"input default using another input", "input b = 3\ninput a = 2*b\nSE s e = a\nI m m = 1\n1 j\n"
     "bond s -> j\nbond j -> m\n", BG_ENAME, {{2, 13}}, "'b'"},
    {"infinite constant in a law", "SE F e = 1\nI m m = 1/0\n1 v\nbond F -> v\nbond v -> m\n", BG_EVALUE,
     {{2, 10}, {2, 8}}, "'m'"},
    {"port number out of range", "1 a\n1 b\nTF tf m = 2\nbond a -> tf.4294967297\nbond tf.2 -> b\n",
     BG_ESYNTAX, {{4, 11}}, "4294967297"},
    {"import inside a subsystem", "subsystem S\nimport \"x.bg\"\nend\n", BG_ESYNTAX, {{2, 1}}, "'import'"},
    {"expression nested too deeply",
     "param a = ((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((("
     "((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((("
     "((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((1\n", BG_ESYNTAX, {{1, 0}}, "nested"},
    {"unknown element kind", "param a = 1\nXF x m = 1\n", BG_ESYNTAX, {{2, 1}}, "XF"},
    {"duplicate name", "1 j\nI mass m = 1\nI mass m = 2\nbond j -> mass\n", BG_ENAME, {{3, 3}},
     "'mass'"},
    {"bond to an unknown node", "1 j\nI mass m = 1\nbond j -> mass\nbond j -> nowhere\n", BG_ENAME,
     {{4, 11}}, "'nowhere'"},
    /* wording assumed: "expected '=' ..." */
    {"missing '=' in a law", "1 j\nI mass m 1\nbond j -> mass\n", BG_ESYNTAX, {{2, 10}}, "'='"},
    {"bad number", "param a = 3.0x2\n", BG_ESYNTAX, {{1, 11}}, "3.0x2"},
    /* An unclosed '(' is reported where it was opened (the end of file says nothing useful);
    ** wording assumed. */
    {"unterminated '('", "param a = 1\nparam b = (a + 2\n", BG_ESYNTAX, {{2, 11}, {3, 1}}, "'('|')'"},
    {"unterminated '['", "0 j\nbond j -> fld\nCF fld K = [1, 0; 0, 1\n", BG_ESYNTAX, {{3, 12}},
     "'['"},
    /* wording assumed: the function's name in quotes */
    {"unknown function", "1 j\nI mass m = foo(2)\nbond j -> mass\n", ANY_STATUS, {{2, 12}},
     "'foo'"},
    {"unknown name in an expression", "1 j\nI mass m = 2*bar\nbond j -> mass\n", BG_ENAME,
     {{2, 14}}, "'bar'"},
    {"wrong arity", "1 j\nI mass m = atan2(1)\nbond j -> mass\n", ANY_STATUS, {{2, 12}},
     "'atan2'"},
    {"wrong arity (too many)", "param a = exp(1, 2)\n", ANY_STATUS, {{1, 11}, {1, 15}, {1, 18}},
     "'exp'"},
    {"bad unit", "param a = 1 furlongz\n1 j\nI mass m = a\nbond j -> mass\n", BG_EUNIT, {{1, 13}},
     "furlongz"},
    /* wording assumed: a field's matrix error names the field; location: the law or the '[' */
    {"matrix not square", "0 j\nbond j -> fld\nCF fld K = [1, 2, 3; 4, 5, 6]\n", BG_ESYNTAX,
     {{3, 8}, {3, 12}}, "'fld'"},
    {"matrix rows of unequal length", "0 j\nbond j -> fld\nCF fld K = [1, 2; 3]\n", BG_ESYNTAX,
     {{3, 20}, {3, 19}, {3, 12}, {3, 8}}, "'fld'"},
    {"more bonds than a field has ports",
     "0 j\nCF fld K = [1, 0; 0, 1]\nbond j -> fld\nbond j -> fld\nbond j -> fld\n", BG_EMODEL,
     {{5, 11}}, "'fld'"},
    {"law keyword wrong for the kind", "1 j\nC spr m = 1\nbond j -> spr\n", BG_ESYNTAX, {{2, 7}},
     "'spr'"},
    {"port number out of range", "1 a\n1 b\nTF tf m = 2\nbond a -> tf.1\nbond tf.3 -> b\n",
     BG_EMODEL, {{5, 6}}, "'tf'"},
    {"use of an unknown subsystem", "use Wheel w1\n", BG_ENAME, {{1, 5}}, "'Wheel'"},
    {"subsystem port naming a missing node",
     "subsystem S\n1 j\nI mass m = 1\nbond j -> mass\nport a = nothere\nend\nuse S s1\n", BG_ENAME,
     {{5, 10}}, "'nothere'"},
    {"'end' without subsystem", "param a = 1\nend\n", BG_ESYNTAX, {{2, 1}}, "'end'"},
    {"subsystem without 'end'", "subsystem S\n1 j\n", BG_ESYNTAX, {{1, 1}, {1, 11}, {3, 1}}, "'S'"},
    /* Causal conflicts: located at the second source, its bond or the junction; the message
    ** names the junction or the source (wording assumed). */
    {"two SF on one 1-junction",
     "SF s1 f = 1\nSF s2 f = 2\nR r1 r = 1\n1 jx\nbond s1 -> jx\nbond s2 -> jx\nbond jx -> r1\n",
     BG_ECAUSAL, {{6, 0}, {5, 0}, {2, 0}, {4, 0}}, "'jx'|'s2'|'s1'"},
    {"two SE on one 0-junction",
     "SE s1 e = 1\nSE s2 e = 2\nR r1 r = 1\n0 jx\nbond s1 -> jx\nbond s2 -> jx\nbond jx -> r1\n",
     BG_ECAUSAL, {{6, 0}, {5, 0}, {2, 0}, {4, 0}}, "'jx'|'s2'|'s1'"},
    {"element with no bond", "1 j\nI mass m = 1\nbond j -> mass\nR r1 r = 1\n", BG_EMODEL,
     {{4, 3}, {4, 1}}, "'r1'"},
    {"one-port element with two bonds",
     "1 a\n1 b\nC c1 k = 1\nI mass m = 1\nbond a -> mass\nbond a -> c1\nbond b -> c1\n", BG_EMODEL,
     {{7, 11}}, "'c1'"},
    {"init of an unknown element", "1 j\nI mass m = 1\nbond j -> mass\ninit massx = 1\n", BG_ENAME,
     {{4, 6}}, "'massx'"},
    {"bond to itself", "1 j\nI mass m = 1\nbond j -> mass\nbond j -> j\n", BG_EMODEL, {{4, 6}, {4, 11}},
     "'j'"},
    /* a model with no elements, even with parameters and outputs, is refused at its start */
    {"empty model", "", BG_EMODEL, {{1, 1}}, "no elements"},
    {"model of parameters only", "# nothing here\nparam a = 1\noutput y = a*t\n", BG_EMODEL, {{1, 1}},
     "no elements"},
    /* a C- or I-field stores energy only with a symmetric matrix: refused at the entry below
    ** the diagonal that differs, naming the field */
    {"C-field not symmetric", "CF c K = [1, 2; 3, 4]\nSF f1 f = 0\nSF f2 f = 0\nbond f1 -> c.1\nbond f2 -> c.2\n",
     BG_EMODEL, {{1, 17}}, "'c'"},
    {"I-field not symmetric", "IF w M = [2, 1; 0.5, 3]\nSE e1 e = 0\nSE e2 e = 0\nbond e1 -> w.1\nbond e2 -> w.2\n",
     BG_EMODEL, {{1, 17}}, "'w'"},
    {"C-field not symmetric by its parameters",
     "param a = 1\nparam b = 2\nCF c K = [1, a; b, 4]\nSF f1 f = 0\nSF f2 f = 0\nbond f1 -> c.1\nbond f2 -> c.2\n",
     BG_EMODEL, {{3, 17}}, "'c'"},
    {"C-field not symmetric in time", "CF c K = [1, t; 2*t, 4]\nSF f1 f = 0\nSF f2 f = 0\nbond f1 -> c.1\n"
     "bond f2 -> c.2\n", BG_EMODEL, {{1, 17}, {1, 18}}, "'c'"},
    /* init of a field's state: F.k with k in 1..n */
    {"init of a field without the state's number", "CF c K = [1, 0; 0, 1]\nSF f1 f = 0\nSF f2 f = 0\n"
     "bond f1 -> c.1\nbond f2 -> c.2\ninit c = 1\n", BG_EMODEL, {{6, 6}}, "c.1"},
    {"init of a field state out of range", "CF c K = [1, 0; 0, 1]\nSF f1 f = 0\nSF f2 f = 0\n"
     "bond f1 -> c.1\nbond f2 -> c.2\ninit c.3 = 1\n", BG_EMODEL, {{6, 6}}, "'c.3'"},
    {"init of a numbered state of a one-port", "1 j\nI mass m = 1\nbond j -> mass\ninit mass.1 = 1\n", BG_EMODEL,
     {{4, 6}}, "'mass.1'"},
    /* numbers are decimal: what strtod also reads (hexadecimal, hexadecimal floats) is refused */
    {"hexadecimal number", "param a = 0x10\n", BG_ESYNTAX, {{1, 11}}, "'0x10': numbers are decimal"},
    {"hexadecimal float", "param a = 2*0X1p4\n", BG_ESYNTAX, {{1, 13}}, "'0X1p4': numbers are decimal"},
    /* a linear storage element's modulus must not be negative (negative stored energy): refused at
    ** the element, naming it */
    {"negative mass", "SE s e = 1\nI mass m = -2\n1 j\nbond s -> j\nbond j -> mass\n", BG_EVALUE, {{2, 3}},
     "inertia 'mass' has a negative mass"},
    {"negative stiffness by its parameter", "param k = -5\nSF s f = 1\nC spring k = 2*k\n1 j\nbond s -> j\n"
     "bond j -> spring\n", BG_EVALUE, {{3, 3}}, "compliance 'spring' has a negative stiffness k = -10"},
    {"negative compliance", "SE s e = 1\nC cap c = -1e-3\n0 j\nbond s -> j\nbond j -> cap\n", BG_EVALUE, {{2, 3}},
     "compliance 'cap' has a negative compliance"},
    /* signals */
    {"signal defined in terms of itself", "signal a = b2 + 1\nsignal b2 = 2*a\nSE s e = a\nR r r = 1\nbond s -> r\n",
     BG_EMODEL, {{1, 8}}, "signal 'a' is defined in terms of itself"},
    {"signal in an input's default", "signal a = 2\ninput u = a\nSE s e = u\nR r r = 1\nbond s -> r\n", BG_ENAME,
     {{2, 11}}, "'a' cannot be used in input 'u'"},
    {"signal in a parameter", "signal a = 2\nparam p = a\nSE s e = 1\nR r r = p\nbond s -> r\n", BG_ENAME, {{2, 11}},
     "'a' is not a parameter"},
    {"signal in an initial value", "signal a = 2\nSE s e = 1\nI mass m = 1\n1 j\nbond s -> j\nbond j -> mass\n"
     "init mass = a\n", BG_ENAME, {{7, 13}}, "'a' cannot be used in the initial value of 'mass'"},
    {"dotted signal name", "signal a.b = 2\nSE s e = 1\nR r r = 1\nbond s -> r\n", BG_ENAME, {{1, 8}},
     "cannot contain '.'"},
    /* a stored energy is a function of the element's own state and parameters alone */
    {"energy depending on time", "SF s f = 1\nC c E = q^2*t\n1 j\nbond s -> j\nbond j -> c\n", BG_ENAME, {{2, 13}},
     "'t' cannot be used in the energy of compliance 'c'"},
    {"energy depending on an input", "input u = 1\nSF s f = 1\nC c E = u*q^2\n1 j\nbond s -> j\nbond j -> c\n",
     BG_ENAME, {{3, 9}}, "'u' cannot be used in the energy"},
    {"energy sensing the graph", "SF s f = 1\nC c E = flow(j)*q\n1 j\nbond s -> j\nbond j -> c\n", BG_ENAME,
     {{2, 9}}, "flow() cannot be used in the energy"},
    {"energy using a signal", "signal g = 2\nSE s e = 1\nI w E = g*p^2\n1 j\nbond s -> j\nbond j -> w\n", BG_ENAME,
     {{3, 9}}, "'g' cannot be used in the energy of inertia 'w'"},
    {"C-field energy naming no port", "SF s f = 1\nCF c E = q^2\n1 j\nbond s -> j\nbond j -> c\n", BG_ESYNTAX,
     {{2, 6}}, "names no port displacement"},
};

#define NCASES (sizeof cases / sizeof cases[0])

/* Load + compile; returns the first non-OK status. */
static int load_compile(bg_model *m, const char *text) {
  int rc = bg_model_load_string(m, "diag.bg", text, 1);
  if (rc == BG_OK) rc = bg_model_compile(m);
  return rc;
}

static int has_key(const char *msg, const char *keys) {
  if (!keys[0]) return 1;
  char buf[256];
  snprintf(buf, sizeof buf, "%s", keys);
  for (char *k = strtok(buf, "|"); k; k = strtok(NULL, "|"))
    if (strstr(msg, k)) return 1;
  return 0;
}

static void test_case(void **st) {
  const diag_case *c = *st;
  bg_model *m = bg_model_new();
  assert_non_null(m);
  int rc = load_compile(m, c->text);
  const char *msg = bg_model_errmsg(m);
  if (rc >= 0) fail_msg("[%s] accepted (status %d), expected an error", c->label, rc);
  if (c->status != ANY_STATUS && rc != c->status)
    fail_msg("[%s] status %d (%s), expected %d (%s): %s", c->label, rc, bg_status_string(rc),
             c->status, bg_status_string(c->status), msg);
  int line = 0, col = 0, used = 0;
  if (sscanf(msg, "diag.bg:%d:%d: error: %n", &line, &col, &used) != 2 || used == 0)
    fail_msg("[%s] message is not 'diag.bg:LINE:COL: error: ...': \"%s\"", c->label, msg);
  if (!msg[used]) fail_msg("[%s] empty message text", c->label);
  int ok = 0;
  for (int k = 0; k < MAX_LOCS && (k == 0 || c->locs[k].line); k++) {
    if (c->locs[k].line == 0) ok = 1;   /* any location */
    else if (line == c->locs[k].line && (c->locs[k].col == 0 || col == c->locs[k].col)) ok = 1;
  }
  if (!ok)
    fail_msg("[%s] location %d:%d, expected %d:%d: %s", c->label, line, col, c->locs[0].line,
             c->locs[0].col, msg);
  if (!has_key(msg, c->keys)) fail_msg("[%s] message does not name %s: %s", c->label, c->keys, msg);
  bg_model_free(&m);
  assert_null(m);
}

/* A 1-junction with a single bond is legal: a free mass, p' = 0. */
static void test_single_bond_junction(void **st) {
  (void)st;
  bg_model *m = bg_model_new();
  assert_non_null(m);
  int rc = load_compile(m, "1 j\nI mass m = 2\nbond j -> mass\ninit mass = 3\n");
  if (rc != BG_OK) fail_msg("rejected: %s", bg_model_errmsg(m));
  assert_int_equal(bg_model_nstates(m), 1);
  assert_int_equal(bg_model_state_index(m, "p_mass"), 0);
  double x[1], xd[1] = {1};
  assert_int_equal(bg_model_initial_state(m, x), BG_OK);
  assert_true(x[0] == 3.0);
  assert_int_equal(bg_model_rhs(m, 0.0, x, xd), BG_OK);
  assert_true(xd[0] == 0.0);
  assert_string_equal(bg_model_errmsg(m), "");
  bg_model_free(&m);
}

/* Error paths that are not about the model text. */
static void test_api_misuse(void **st) {
  (void)st;
  bg_model *m = bg_model_new();
  assert_non_null(m);
  assert_string_equal(bg_model_errmsg(m), "");
  /* compile with nothing loaded */
  assert_true(bg_model_compile(m) < 0);
  assert_true(strlen(bg_model_errmsg(m)) > 0);
  /* evaluation before compile */
  double x[1] = {0}, xd[1];
  assert_int_equal(bg_model_rhs(m, 0.0, x, xd), BG_ESTATE);
  bg_model_free(&m);

  m = bg_model_new();
  assert_non_null(m);
  int rc = bg_model_load_file(m, SOURCE_DIR "/examples/no_such_model.bg");
  assert_int_equal(rc, BG_EIO);
  assert_non_null(strstr(bg_model_errmsg(m), "no_such_model.bg"));
  bg_model_free(&m);
  bg_model_free(&m);   /* clears the pointer, so a second free is harmless */
  bg_model_free(NULL);

  /* every status has a message */
  static const int codes[] = {BG_OK, BG_ENOMEM, BG_EIO, BG_ESYNTAX, BG_ENAME, BG_EUNIT,
                              BG_EMODEL, BG_ECAUSAL, BG_ELOOP, BG_EDERIV, BG_ESOLVER, BG_EARG,
                              BG_ESTATE, BG_EVALUE};
  for (size_t k = 0; k < sizeof codes / sizeof codes[0]; k++) {
    const char *s = bg_status_string(codes[k]);
    assert_non_null(s);
    assert_true(strlen(s) > 0);
  }
  assert_string_equal(bg_status_string(BG_EDERIV), "storage element in derivative causality");
}

/* A bad model leaves a report from bg_model_print_causality naming the conflict. */
static void test_causality_report(void **st) {
  (void)st;
  bg_model *m = bg_model_new();
  assert_non_null(m);
  int rc = load_compile(m, "SF s1 f = 1\nSF s2 f = 2\nR r1 r = 1\n1 jx\nbond s1 -> jx\n"
                           "bond s2 -> jx\nbond jx -> r1\n");
  assert_int_equal(rc, BG_ECAUSAL);
  FILE *f = tmpfile();
  assert_non_null(f);
  assert_int_equal(bg_model_print_causality(m, f), BG_OK);
  long len = ftell(f);
  assert_true(len > 0);
  rewind(f);
  char *s = calloc(1, (size_t)len + 1);
  assert_non_null(s);
  size_t got = fread(s, 1, (size_t)len, f);
  s[got] = 0;
  fclose(f);
  if (!strstr(s, "jx")) fail_msg("causality report does not name 'jx':\n%s", s);
  free(s);
  bg_model_free(&m);
}

int main(void) {
  struct CMUnitTest tests[NCASES + 3];
  memset(tests, 0, sizeof tests);
  for (size_t k = 0; k < NCASES; k++) {
    tests[k].name = cases[k].label;
    tests[k].test_func = test_case;
    tests[k].initial_state = (void *)&cases[k];
  }
  tests[NCASES].name = "1-junction with one bond is legal";
  tests[NCASES].test_func = test_single_bond_junction;
  tests[NCASES + 1].name = "API misuse";
  tests[NCASES + 1].test_func = test_api_misuse;
  tests[NCASES + 2].name = "causality report after a conflict";
  tests[NCASES + 2].test_func = test_causality_report;
  return _cmocka_run_group_tests("diagnostics", tests, NCASES + 3, NULL, NULL);
}
