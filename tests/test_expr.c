/*
** test_expr.c -- the expression DAG, the tape and the C emitter.
**
** Derivatives are checked against central finite differences (independent of the symbolic
** rules), the tape and the emitted C against the DAG's own evaluator on random DAGs that use
** every op, printing against exact strings, and every entry point against an out-of-memory loop.
** Deep chains (200k nodes) check that no traversal recurses on the C stack.
*/
#ifndef _POSIX_C_SOURCE
#define _POSIX_C_SOURCE 200809L
#endif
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

#include "bg_dag.h"
#include "bg_emit.h"
#include "bg_tape.h"
#include "bg_time.h"
#include "bg_mem.h"

/* ---- helpers ----------------------------------------------------------------------------- */

static uint64_t rng_state = 0x2545F4914F6CDD1Du;

static double urand(void) { /* uniform in [0, 1) */
  rng_state ^= rng_state << 13;
  rng_state ^= rng_state >> 7;
  rng_state ^= rng_state << 17;
  return (double)(rng_state >> 11) * (1.0 / 9007199254740992.0);
}

static double urange(double lo, double hi) { return lo + (hi - lo) * urand(); }

static const char *test_namer(void *ud, bg_op op, int index) {
  static const char *const xs[] = {"q_ks", "p_mu", "p_ms"};
  static const char *const ps[] = {"k_s", "b_s", "m_u", "m_s"};
  static const char *const xl[] = {"q_{ks}", "p_{mu}", "p_{ms}"};
  static const char *const pl[] = {"k_{s}", "b_{s}", "m_{u}", "m_{s}"};
  int latex = ud != NULL;
  if (op == BG_OP_STATE && index < 3) return latex ? xl[index] : xs[index];
  if (op == BG_OP_PARAM && index < 4) return latex ? pl[index] : ps[index];
  return NULL;
}

/* Print e into a static buffer. */
static const char *sprint(const bg_dag *d, bg_ex e, bg_print_style st, bg_leaf_namer namer,
                          void *ud) {
  static char buf[4096];
  FILE *f = tmpfile();
  assert_non_null(f);
  int n = bg_emit_expr(d, e, f, st, namer, ud);
  rewind(f);
  size_t got = fread(buf, 1, sizeof buf - 1, f);
  buf[got] = 0;
  fclose(f);
  assert_int_equal(n, (int)got);
  return buf;
}

static int close_enough(double a, double b, double rtol) {
  if (isnan(a) || isnan(b)) return isnan(a) && isnan(b);
  if (isinf(a) || isinf(b)) return a == b;
  return fabs(a - b) <= rtol * (1.0 + fabs(a) + fabs(b));
}

static bg_ex X(bg_dag *d, int i) { return bg_dag_leaf(d, BG_OP_STATE, i); }
static bg_ex P(bg_dag *d, int i) { return bg_dag_leaf(d, BG_OP_PARAM, i); }
static bg_ex K(bg_dag *d, double v) { return bg_dag_const(d, v); }
static bg_ex OP1(bg_dag *d, bg_op op, bg_ex a) { return bg_dag_op(d, op, a, BG_EX_NONE, BG_EX_NONE); }
static bg_ex OP2(bg_dag *d, bg_op op, bg_ex a, bg_ex b) { return bg_dag_op(d, op, a, b, BG_EX_NONE); }

/* ---- construction ------------------------------------------------------------------------ */

static void test_hash_consing(void **state) {
  (void)state;
  bg_dag *d = bg_dag_new();
  assert_non_null(d);
  bg_ex x = X(d, 0), y = X(d, 1), p = P(d, 0);
  assert_int_equal(X(d, 0), x);
  assert_int_not_equal(x, y);
  assert_int_not_equal(x, p);
  assert_int_equal(bg_dag_add(d, x, y), bg_dag_add(d, y, x));
  assert_int_equal(bg_dag_mul(d, x, y), bg_dag_mul(d, y, x));
  assert_int_equal(OP2(d, BG_OP_MAX, x, y), OP2(d, BG_OP_MAX, y, x));
  assert_int_not_equal(bg_dag_sub(d, x, y), bg_dag_sub(d, y, x));
  assert_int_not_equal(bg_dag_div(d, x, y), bg_dag_div(d, y, x));
  bg_ex s1 = OP1(d, BG_OP_SIN, bg_dag_mul(d, x, y));
  int size = bg_dag_size(d);
  bg_ex s2 = OP1(d, BG_OP_SIN, bg_dag_mul(d, y, x));
  assert_int_equal(s1, s2);
  assert_int_equal(bg_dag_size(d), size);
  assert_int_equal(K(d, 2.5), K(d, 2.5));
  assert_int_not_equal(K(d, 0.0), K(d, -0.0));
  assert_int_equal(bg_dag_leaf(d, BG_OP_TIME, 7), bg_dag_leaf(d, BG_OP_TIME, 0));
  /* ids are topological */
  for (int i = 0; i < bg_dag_size(d); i++) {
    const bg_node *n = bg_dag_node(d, i);
    assert_true(n->a < i && n->b < i && n->c < i);
  }
  assert_false(bg_dag_failed(d));
  /* BG_EX_NONE propagates */
  assert_int_equal(bg_dag_add(d, x, BG_EX_NONE), BG_EX_NONE);
  assert_int_equal(OP1(d, BG_OP_SIN, BG_EX_NONE), BG_EX_NONE);
  assert_string_equal(bg_op_name(BG_OP_ATAN2), "ATAN2");
  assert_int_equal(bg_op_arity(BG_OP_IF), 3);
  bg_dag_free(d);
  bg_dag_free(NULL);
}

static void test_folding(void **state) {
  (void)state;
  bg_dag *d = bg_dag_new();
  bg_ex x = X(d, 0), y = X(d, 1);
  double v = 0;
  assert_true(bg_dag_is_const(d, bg_dag_add(d, K(d, 2), K(d, 3)), &v));
  assert_true(v == 5);
  assert_true(bg_dag_is_const(d, OP2(d, BG_OP_POW, K(d, 2), K(d, 10)), &v));
  assert_true(v == 1024);
  assert_true(bg_dag_is_const(d, OP1(d, BG_OP_COS, K(d, 0)), &v));
  assert_true(v == 1);
  assert_true(bg_dag_is_const(d, bg_dag_op(d, BG_OP_IF, K(d, 0), K(d, 4), K(d, 5)), &v));
  assert_true(v == 5);
  assert_true(bg_dag_is_const(d, OP2(d, BG_OP_LT, K(d, 1), K(d, 2)), &v));
  assert_true(v == 1);
  assert_false(bg_dag_is_const(d, x, &v));
  /* exact identities */
  bg_ex zero = K(d, 0), one = K(d, 1);
  assert_int_equal(bg_dag_add(d, x, zero), x);
  assert_int_equal(bg_dag_add(d, zero, x), x);
  assert_int_equal(bg_dag_sub(d, x, zero), x);
  assert_int_equal(bg_dag_sub(d, zero, x), bg_dag_neg(d, x));
  assert_int_equal(bg_dag_sub(d, x, x), zero);
  assert_int_equal(bg_dag_mul(d, x, one), x);
  assert_int_equal(bg_dag_mul(d, one, x), x);
  assert_int_equal(bg_dag_mul(d, x, zero), zero);
  assert_int_equal(bg_dag_mul(d, zero, x), zero);
  assert_int_equal(bg_dag_div(d, x, one), x);
  assert_int_equal(bg_dag_div(d, zero, x), zero);
  assert_int_equal(bg_dag_neg(d, bg_dag_neg(d, x)), x);
  assert_int_equal(OP2(d, BG_OP_POW, x, one), x);
  assert_int_equal(OP2(d, BG_OP_POW, x, zero), one);
  assert_int_equal(bg_dag_mul(d, x, K(d, -1)), bg_dag_neg(d, x));
  assert_int_equal(bg_dag_add(d, x, bg_dag_neg(d, y)), bg_dag_sub(d, x, y));
  assert_int_equal(bg_dag_sub(d, x, bg_dag_neg(d, y)), bg_dag_add(d, x, y));
  assert_int_equal(bg_dag_mul(d, bg_dag_neg(d, x), bg_dag_neg(d, y)), bg_dag_mul(d, x, y));
  assert_int_equal(bg_dag_mul(d, bg_dag_neg(d, x), y), bg_dag_neg(d, bg_dag_mul(d, x, y)));
  assert_int_equal(bg_dag_op(d, BG_OP_IF, x, y, y), y);
  assert_int_equal(bg_dag_op(d, BG_OP_IF, one, x, y), x);
  assert_int_equal(OP1(d, BG_OP_ABS, bg_dag_neg(d, x)), OP1(d, BG_OP_ABS, x));
  /* constants go first in products and last in sums */
  const bg_node *n = bg_dag_node(d, bg_dag_mul(d, x, K(d, 3)));
  assert_int_equal(n->op, BG_OP_MUL);
  assert_int_equal(bg_dag_node(d, n->a)->op, BG_OP_CONST);
  n = bg_dag_node(d, bg_dag_add(d, K(d, 3), x));
  assert_int_equal(bg_dag_node(d, n->b)->op, BG_OP_CONST);
  /* invalid arguments fail cleanly */
  assert_int_equal(bg_dag_leaf(d, BG_OP_ADD, 0), BG_EX_NONE);
  assert_true(bg_dag_failed(d));
  bg_dag_free(d);
}

/* ---- derivatives ------------------------------------------------------------------------- */

/* f(op) over states x0..x2 and parameter p0, with operands kept inside the op's domain. */
typedef struct {
  bg_ex f, kink;   /* kink: expression whose zero is a discontinuity of f or f' (or NONE) */
} dcase;

static dcase build_case(bg_dag *d, bg_op op, int variant) {
  bg_ex x0 = X(d, 0), x1 = X(d, 1), x2 = X(d, 2), p0 = P(d, 0);
  /* a in (-0.7, 0.7), pos in (0.8, 2.2), b in about (-1, 2) */
  bg_ex a = bg_dag_add(d, bg_dag_mul(d, K(d, 0.4), OP1(d, BG_OP_SIN, x0)),
                       bg_dag_mul(d, K(d, 0.3), bg_dag_mul(d, x1, x2)));
  bg_ex pos = bg_dag_add(d, a, K(d, 1.5));
  bg_ex b = bg_dag_add(d, OP1(d, BG_OP_COS, x1), bg_dag_mul(d, bg_dag_mul(d, K(d, 0.5), x0), p0));
  dcase c = {BG_EX_NONE, BG_EX_NONE};
  switch (op) {
  case BG_OP_ADD: case BG_OP_SUB: case BG_OP_MUL: case BG_OP_ATAN2:
    c.f = OP2(d, op, a, b);
    break;
  case BG_OP_DIV: c.f = OP2(d, op, b, pos); break;
  case BG_OP_POW:
    if (variant == 0) c.f = OP2(d, op, pos, b);            /* non-constant exponent */
    else if (variant == 1) c.f = OP2(d, op, pos, K(d, 3)); /* integer exponent */
    else c.f = OP2(d, op, pos, K(d, -2.5));
    break;
  case BG_OP_LOG: case BG_OP_SQRT: c.f = OP1(d, op, pos); break;
  case BG_OP_ASIN: case BG_OP_ACOS: case BG_OP_ATAN: case BG_OP_TAN:
  case BG_OP_SIN: case BG_OP_COS: case BG_OP_SINH: case BG_OP_COSH: case BG_OP_TANH:
  case BG_OP_EXP: case BG_OP_NEG:
    c.f = OP1(d, op, a);
    break;
  case BG_OP_ABS: case BG_OP_SIGN: case BG_OP_STEP:
    c.f = OP1(d, op, a);
    c.kink = a;
    break;
  case BG_OP_MIN: case BG_OP_MAX: case BG_OP_LT: case BG_OP_LE: case BG_OP_GT: case BG_OP_GE:
    c.f = OP2(d, op, a, b);
    c.kink = bg_dag_sub(d, a, b);
    break;
  case BG_OP_IF:
    c.f = bg_dag_op(d, op, OP2(d, BG_OP_GT, a, b), bg_dag_mul(d, a, b), OP1(d, BG_OP_SIN, b));
    c.kink = bg_dag_sub(d, a, b);
    break;
  default: break;
  }
  return c;
}

/* Central difference of e in leaf (op, i) at (x, p); h relative to the coordinate. */
static double central(const bg_dag *d, bg_ex e, bg_op op, int i, double *x, double *p, double t) {
  double *v = op == BG_OP_STATE ? &x[i] : op == BG_OP_PARAM ? &p[i] : &t;
  double v0 = *v, h = 1e-6 * fmax(1.0, fabs(v0));
  *v = v0 + h;
  double fp = bg_dag_eval(d, e, t, x, p, NULL, NULL);
  *v = v0 - h;
  double fm = bg_dag_eval(d, e, t, x, p, NULL, NULL);
  *v = v0;
  return (fp - fm) / (2 * h);
}

/* Tolerance: |symbolic - FD| <= 1e-6 (1 + |symbolic|); the FD error is O(h^2 f''') + O(eps/h),
** about 1e-9 for these smooth operands. */
#define DIFF_RTOL 1e-6

static void test_diff_all_ops(void **state) {
  (void)state;
  int checked = 0;
  for (int op = BG_OP_ADD; op < BG_OP__COUNT; op++) {
    for (int variant = 0; variant < (op == BG_OP_POW ? 3 : 1); variant++) {
      bg_dag *d = bg_dag_new();
      dcase c = build_case(d, (bg_op)op, variant);
      assert_int_not_equal(c.f, BG_EX_NONE);
      bg_ex df[5];
      const bg_op wop[5] = {BG_OP_STATE, BG_OP_STATE, BG_OP_STATE, BG_OP_PARAM, BG_OP_INPUT};
      const int widx[5] = {0, 1, 2, 0, 0};
      for (int k = 0; k < 5; k++) df[k] = bg_dag_diff(d, c.f, wop[k], widx[k]);
      /* second derivative d2f/dx0 dx1 of the smooth ops */
      bg_ex d2 = bg_dag_diff(d, df[0], BG_OP_STATE, 1);
      assert_false(bg_dag_failed(d));
      double zero = -1;
      assert_true(bg_dag_is_const(d, df[4], &zero) && zero == 0); /* no input in f */
      for (int trial = 0; trial < 20; trial++) {
        double x[3] = {urange(-1, 1), urange(-1, 1), urange(-1, 1)}, p[1] = {urange(0.5, 2)};
        if (c.kink != BG_EX_NONE && fabs(bg_dag_eval(d, c.kink, 0, x, p, NULL, NULL)) < 1e-3)
          continue;
        for (int k = 0; k < 4; k++) {
          double sym = bg_dag_eval(d, df[k], 0, x, p, NULL, NULL);
          double fd = central(d, c.f, wop[k], widx[k], x, p, 0);
          if (fabs(sym - fd) > DIFF_RTOL * (1 + fabs(sym)))
            fail_msg("d %s / d %s%d: symbolic %.12g, difference %.12g", bg_op_name((bg_op)op),
                     wop[k] == BG_OP_STATE ? "x" : "p", widx[k], sym, fd);
          checked++;
        }
        if (c.kink == BG_EX_NONE) {
          double sym = bg_dag_eval(d, d2, 0, x, p, NULL, NULL);
          double fd = central(d, df[0], BG_OP_STATE, 1, x, p, 0);
          if (fabs(sym - fd) > DIFF_RTOL * (1 + fabs(sym)))
            fail_msg("d2 %s / dx0 dx1: symbolic %.12g, difference %.12g", bg_op_name((bg_op)op),
                     sym, fd);
        }
      }
      bg_dag_free(d);
    }
  }
  assert_true(checked > 1000);
}

static void test_diff_leaves_and_time(void **state) {
  (void)state;
  bg_dag *d = bg_dag_new();
  bg_ex t = bg_dag_leaf(d, BG_OP_TIME, 0), x = X(d, 0), u = bg_dag_leaf(d, BG_OP_INPUT, 2);
  double v;
  assert_true(bg_dag_is_const(d, bg_dag_diff(d, x, BG_OP_STATE, 0), &v) && v == 1);
  assert_true(bg_dag_is_const(d, bg_dag_diff(d, x, BG_OP_STATE, 1), &v) && v == 0);
  assert_true(bg_dag_is_const(d, bg_dag_diff(d, x, BG_OP_PARAM, 0), &v) && v == 0);
  /* f = sin(t) u2 -> df/dt = cos(t) u2 */
  bg_ex f = bg_dag_mul(d, OP1(d, BG_OP_SIN, t), u);
  bg_ex dt = bg_dag_diff(d, f, BG_OP_TIME, 0);
  double uu[3] = {0, 0, 1.7};
  assert_true(close_enough(bg_dag_eval(d, dt, 0.3, NULL, NULL, uu, NULL), cos(0.3) * 1.7, 1e-15));
  bg_ex du = bg_dag_diff(d, f, BG_OP_INPUT, 2);
  assert_int_equal(du, OP1(d, BG_OP_SIN, t));
  bg_dag_free(d);
}

/* ---- subst, depends, deep DAGs --------------------------------------------------------- */

static void test_subst(void **state) {
  (void)state;
  bg_dag *d = bg_dag_new();
  bg_ex x0 = X(d, 0), x1 = X(d, 1), p0 = P(d, 0), z0 = bg_dag_leaf(d, BG_OP_UNKNOWN, 0);
  bg_ex f = bg_dag_add(d, bg_dag_mul(d, z0, x1), OP1(d, BG_OP_EXP, bg_dag_mul(d, z0, x0)));
  /* z0 := 2 p0 + x0 */
  bg_ex with[1] = {bg_dag_add(d, bg_dag_mul(d, K(d, 2), p0), x0)};
  bg_ex g = bg_dag_subst(d, f, BG_OP_UNKNOWN, 1, with);
  assert_false(bg_dag_depends(d, g, BG_OP_UNKNOWN, -1));
  assert_true(bg_dag_depends(d, f, BG_OP_UNKNOWN, 0));
  double x[2] = {0.3, -0.7}, p[1] = {0.45}, z[1] = {2 * 0.45 + 0.3};
  assert_true(close_enough(bg_dag_eval(d, g, 0, x, p, NULL, NULL),
                           bg_dag_eval(d, f, 0, x, NULL, NULL, z), 1e-15));
  /* keep (BG_EX_NONE) and no-op substitution return the same node */
  bg_ex keep[1] = {BG_EX_NONE};
  assert_int_equal(bg_dag_subst(d, f, BG_OP_UNKNOWN, 1, keep), f);
  assert_int_equal(bg_dag_subst(d, f, BG_OP_INPUT, 1, with), f);
  /* substituting a state by a constant folds */
  bg_ex c[2] = {K(d, 0), BG_EX_NONE};
  double v;
  assert_true(bg_dag_is_const(d, bg_dag_subst(d, bg_dag_mul(d, x0, x1), BG_OP_STATE, 2, c), &v));
  assert_true(v == 0);
  bg_dag_free(d);
}

static void test_depends(void **state) {
  (void)state;
  bg_dag *d = bg_dag_new();
  bg_ex x0 = X(d, 0), x3 = X(d, 3), p1 = P(d, 1);
  bg_ex f = bg_dag_add(d, bg_dag_mul(d, x0, p1), OP1(d, BG_OP_COS, x3));
  assert_true(bg_dag_depends(d, f, BG_OP_STATE, -1));
  assert_true(bg_dag_depends(d, f, BG_OP_STATE, 0));
  assert_true(bg_dag_depends(d, f, BG_OP_STATE, 3));
  assert_false(bg_dag_depends(d, f, BG_OP_STATE, 1));
  assert_true(bg_dag_depends(d, f, BG_OP_PARAM, 1));
  assert_false(bg_dag_depends(d, f, BG_OP_PARAM, 0));
  assert_false(bg_dag_depends(d, f, BG_OP_INPUT, -1));
  assert_false(bg_dag_depends(d, f, BG_OP_TIME, 0));
  assert_false(bg_dag_depends(d, K(d, 1), BG_OP_STATE, -1));
  bg_dag_free(d);
}

/* A chain 200k operations deep: every traversal must work without deep recursion. */
static void test_deep_chain(void **state) {
  (void)state;
  const int depth = 200000;
  bg_dag *d = bg_dag_new();
  bg_ex x0 = X(d, 0), x1 = X(d, 1), e = x0;
  bg_ex k = K(d, 0.999999);
  for (int i = 0; i < depth; i++) e = bg_dag_add(d, bg_dag_mul(d, k, e), i % 2 ? x1 : x0);
  assert_false(bg_dag_failed(d));
  assert_true(bg_dag_size(d) > 2 * depth);
  assert_true(bg_dag_depends(d, e, BG_OP_STATE, 1));
  assert_false(bg_dag_depends(d, e, BG_OP_STATE, 2));
  /* f = sum_i k^i * (alternating x0, x1): closed form for x0 = x1 = 1 */
  double x[2] = {1, 1};
  double v = bg_dag_eval(d, e, 0, x, NULL, NULL, NULL);
  double want = (1 - pow(0.999999, depth + 1)) / (1 - 0.999999);
  assert_true(close_enough(v, want, 1e-9));
  bg_ex de = bg_dag_diff(d, e, BG_OP_STATE, 0);
  assert_int_not_equal(de, BG_EX_NONE);
  bg_ex dx1 = bg_dag_diff(d, e, BG_OP_STATE, 1);
  double s0 = bg_dag_eval(d, de, 0, x, NULL, NULL, NULL);
  double s1 = bg_dag_eval(d, dx1, 0, x, NULL, NULL, NULL);
  assert_true(close_enough(s0 + s1, want, 1e-9));
  bg_ex with[2] = {BG_EX_NONE, x0};
  bg_ex g = bg_dag_subst(d, e, BG_OP_STATE, 2, with);
  assert_false(bg_dag_depends(d, g, BG_OP_STATE, 1));
  bg_tape *t = bg_tape_compile(d, &e, 1);
  assert_non_null(t);
  assert_true(bg_tape_work_size(t) < 16);
  double *w = malloc(bg_tape_work_size(t) * sizeof *w), out[1];
  bg_tape_eval(t, 0, x, NULL, NULL, w, out);
  assert_true(close_enough(out[0], v, 1e-12));
  free(w);
  bg_tape_free(t);
  FILE *null = fopen("/dev/null", "w");
  assert_non_null(null);
  assert_true(bg_emit_expr(d, e, null, BG_STYLE_PLAIN, NULL, NULL) > depth);
  assert_int_equal(bg_emit_c_function(d, &e, 1, "deep", null, NULL, NULL), 0);
  fclose(null);
  bg_dag_free(d);
}

/* ---- printing ---------------------------------------------------------------------------- */

static void test_print(void **state) {
  (void)state;
  bg_dag *d = bg_dag_new();
  bg_ex q = X(d, 0), pmu = X(d, 1), pms = X(d, 2);
  bg_ex ks = P(d, 0), bs = P(d, 1), mu = P(d, 2), ms = P(d, 3);
  bg_ex f = bg_dag_sub(d, bg_dag_mul(d, ks, q),
                       bg_dag_mul(d, bs, bg_dag_sub(d, bg_dag_div(d, pmu, mu), bg_dag_div(d, pms, ms))));
  assert_string_equal(sprint(d, f, BG_STYLE_PLAIN, test_namer, NULL),
                      "k_s*q_ks - b_s*(p_mu/m_u - p_ms/m_s)");
  assert_string_equal(sprint(d, f, BG_STYLE_LATEX, test_namer, (void *)1),
                      "k_{s} q_{ks} - b_{s} \\left(\\frac{p_{mu}}{m_{u}} - \\frac{p_{ms}}{m_{s}}\\right)");
  assert_string_equal(sprint(d, f, BG_STYLE_C, NULL, NULL),
                      "p[0]*x[0] - p[1]*(x[1]/p[2] - x[2]/p[3])");
  struct {
    bg_ex e;
    const char *plain;
  } cases[] = {
    {bg_dag_add(d, q, bg_dag_neg(d, pmu)), "q_ks - p_mu"},
    {bg_dag_mul(d, q, K(d, -1)), "-q_ks"},
    {bg_dag_mul(d, q, K(d, 2)), "2*q_ks"},
    {bg_dag_mul(d, q, K(d, -2)), "-2*q_ks"},
    {bg_dag_add(d, q, K(d, -1.5)), "q_ks - 1.5"},
    {bg_dag_add(d, q, bg_dag_mul(d, K(d, -3), pmu)), "q_ks - 3*p_mu"},
    {OP2(d, BG_OP_POW, bg_dag_add(d, q, pmu), K(d, 2)), "(q_ks + p_mu)^2"},
    {OP2(d, BG_OP_POW, q, K(d, -0.5)), "q_ks^(-0.5)"},
    {bg_dag_neg(d, bg_dag_add(d, q, pmu)), "-(q_ks + p_mu)"},
    {bg_dag_neg(d, bg_dag_mul(d, q, pmu)), "-q_ks*p_mu"},
    {bg_dag_div(d, q, bg_dag_mul(d, pmu, pms)), "q_ks/(p_mu*p_ms)"},
    {bg_dag_div(d, bg_dag_mul(d, pmu, pms), q), "p_mu*p_ms/q_ks"},
    {bg_dag_mul(d, q, bg_dag_div(d, pmu, pms)), "q_ks*(p_mu/p_ms)"},
    {bg_dag_sub(d, q, bg_dag_sub(d, pmu, pms)), "q_ks - (p_mu - p_ms)"},
    {bg_dag_sub(d, bg_dag_sub(d, q, pmu), pms), "q_ks - p_mu - p_ms"},
    {bg_dag_mul(d, bg_dag_add(d, q, pmu), bg_dag_sub(d, q, pmu)), "(q_ks + p_mu)*(q_ks - p_mu)"},
    {OP1(d, BG_OP_SIN, bg_dag_add(d, q, pmu)), "sin(q_ks + p_mu)"},
    {OP2(d, BG_OP_ATAN2, q, pmu), "atan2(q_ks, p_mu)"},
    {bg_dag_mul(d, OP2(d, BG_OP_LT, q, pmu), pms), "(q_ks < p_mu)*p_ms"},
    {bg_dag_op(d, BG_OP_IF, OP2(d, BG_OP_GE, q, K(d, 0)), q, pmu), "if(q_ks >= 0, q_ks, p_mu)"},
    {K(d, 0.1), "0.1"},
    {K(d, 2), "2"},
    {K(d, 0.5), "0.5"},
    {K(d, 1.0 / 3.0), "0.3333333333333333"},
    {K(d, 1e-5), "1e-05"},
    {K(d, -4), "-4"},
  };
  for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++)
    assert_string_equal(sprint(d, cases[i].e, BG_STYLE_PLAIN, test_namer, NULL), cases[i].plain);
  bg_ex x0 = q;
  assert_string_equal(sprint(d, OP2(d, BG_OP_POW, x0, K(d, 2)), BG_STYLE_C, NULL, NULL), "pow(x[0], 2.0)");
  assert_string_equal(sprint(d, bg_dag_mul(d, K(d, 2), OP1(d, BG_OP_ABS, x0)), BG_STYLE_C, NULL, NULL),
                      "2.0*fabs(x[0])");
  assert_string_equal(sprint(d, OP1(d, BG_OP_SIGN, x0), BG_STYLE_C, NULL, NULL),
                      "(x[0] > 0 ? 1.0 : x[0] < 0 ? -1.0 : x[0])");
  assert_string_equal(sprint(d, bg_dag_neg(d, bg_dag_mul(d, K(d, 2), x0)), BG_STYLE_C, NULL, NULL),
                      "-2.0*x[0]");
  /* x1*x0 is the node x0*x1 built earlier, printed in the order first built */
  assert_string_equal(sprint(d, bg_dag_neg(d, bg_dag_mul(d, pmu, x0)), BG_STYLE_C, NULL, NULL),
                      "-x[0]*x[1]");
  assert_string_equal(sprint(d, OP1(d, BG_OP_SQRT, x0), BG_STYLE_LATEX, NULL, NULL), "\\sqrt{x_{0}}");
  assert_string_equal(sprint(d, OP2(d, BG_OP_POW, bg_dag_add(d, q, pmu), K(d, 2)), BG_STYLE_LATEX,
                             test_namer, (void *)1),
                      "\\left(q_{ks} + p_{mu}\\right)^{2}");
  assert_string_equal(sprint(d, bg_dag_mul(d, K(d, 1.5e-7), x0), BG_STYLE_LATEX, NULL, NULL),
                      "1.5 \\cdot 10^{-7} x_{0}");
  assert_string_equal(sprint(d, bg_dag_leaf(d, BG_OP_TIME, 0), BG_STYLE_PLAIN, NULL, NULL), "t");
  bg_dag_free(d);
}

/* ---- tape -------------------------------------------------------------------------------- */

/* Same bits, or both NaN. */
static int same_value(double a, double b) {
  return (isnan(a) && isnan(b)) || memcmp(&a, &b, sizeof a) == 0;
}

/* A random DAG that uses every op, over 3 states, 2 parameters, 2 inputs and time. */
static int random_dag(bg_dag *d, bg_ex *pool, int npool_max, bg_ex *roots, int nroots) {
  int n = 0;
  for (int i = 0; i < 3; i++) pool[n++] = X(d, i);
  for (int i = 0; i < 2; i++) pool[n++] = P(d, i);
  for (int i = 0; i < 2; i++) pool[n++] = bg_dag_leaf(d, BG_OP_INPUT, i);
  pool[n++] = bg_dag_leaf(d, BG_OP_TIME, 0);
  pool[n++] = K(d, 0.75);
  pool[n++] = K(d, 2);
  while (n < npool_max) {
    bg_op op = (bg_op)(BG_OP_ADD + (int)(urand() * (BG_OP__COUNT - BG_OP_ADD)));
    /* operands from the recent end of the pool, so chains get deep */
    bg_ex o[3];
    for (int i = 0; i < 3; i++) {
      int lo = n > 12 ? n - 12 : 0;
      o[i] = pool[urand() < 0.7 ? lo + (int)(urand() * (n - lo)) : (int)(urand() * n)];
    }
    if (op == BG_OP_POW && urand() < 0.5) o[1] = K(d, urand() < 0.5 ? 2 : 3);
    bg_ex e = bg_dag_op(d, op, o[0], o[1], o[2]);
    if (e == BG_EX_NONE) return -1;
    pool[n++] = e;
  }
  for (int k = 0; k < nroots; k++) roots[k] = pool[n - 1 - (int)(urand() * (n / 2))];
  return 0;
}

static void test_tape_random(void **state) {
  (void)state;
  enum { NPOOL = 400, NROOTS = 12 };
  bg_ex pool[NPOOL], roots[NROOTS];
  for (int rep = 0; rep < 40; rep++) {
    bg_dag *d = bg_dag_new();
    assert_int_equal(random_dag(d, pool, NPOOL, roots, NROOTS), 0);
    roots[0] = pool[0]; /* a leaf root */
    roots[1] = pool[9]; /* a constant root */
    bg_tape *t = bg_tape_compile(d, roots, NROOTS);
    assert_non_null(t);
    assert_int_equal(bg_tape_nroots(t), NROOTS);
    assert_true(bg_tape_work_size(t) <= (size_t)bg_dag_size(d));
    double *w = malloc((bg_tape_work_size(t) + 1) * sizeof *w), out[NROOTS];
    for (int trial = 0; trial < 10; trial++) {
      double x[3], p[2], u[2], tm = urange(-2, 2);
      for (int i = 0; i < 3; i++) x[i] = urange(-2, 2);
      for (int i = 0; i < 2; i++) p[i] = urange(-2, 2);
      for (int i = 0; i < 2; i++) u[i] = urange(-2, 2);
      assert_int_equal(bg_tape_eval(t, tm, x, p, u, w, out), 0);
      for (int k = 0; k < NROOTS; k++) {
        double want = bg_dag_eval(d, roots[k], tm, x, p, u, NULL);
        /* the tape does the DAG's arithmetic in the DAG's order: the same bits */
        if (!same_value(out[k], want))
          fail_msg("rep %d root %d: tape %.17g, dag %.17g", rep, k, out[k], want);
      }
    }
    free(w);
    bg_tape_free(t);
    bg_dag_free(d);
  }
}

static void test_tape_ops_and_explain(void **state) {
  (void)state;
  bg_dag *d = bg_dag_new();
  bg_ex x0 = X(d, 0), x1 = X(d, 1), p0 = P(d, 0);
  bg_ex roots[BG_OP__COUNT + 4];
  int nr = 0;
  for (int op = BG_OP_ADD; op < BG_OP__COUNT; op++)
    roots[nr++] = bg_dag_op(d, (bg_op)op, OP1(d, BG_OP_SIN, x0), bg_dag_mul(d, x1, p0), x1);
  /* fused forms */
  roots[nr++] = bg_dag_add(d, bg_dag_mul(d, x0, p0), x1);   /* MULADD */
  roots[nr++] = bg_dag_sub(d, bg_dag_mul(d, x1, p0), x0);   /* MULSUB */
  roots[nr++] = bg_dag_sub(d, x0, bg_dag_mul(d, p0, p0));   /* NMULADD */
  roots[nr++] = OP2(d, BG_OP_POW, bg_dag_add(d, x0, x1), K(d, 2)); /* SQR */
  bg_tape *t = bg_tape_compile(d, roots, nr);
  assert_non_null(t);
  double x[2] = {0.3, 0.4}, p[1] = {1.2}, out[BG_OP__COUNT + 4];
  double *w = malloc(bg_tape_work_size(t) * sizeof *w);
  bg_tape_eval(t, 0, x, p, NULL, w, out);
  for (int k = 0; k < nr; k++)
    assert_true(close_enough(out[k], bg_dag_eval(d, roots[k], 0, x, p, NULL, NULL), 1e-14));
  /* NULL arrays read as zeros */
  bg_tape_eval(t, 0, NULL, NULL, NULL, w, out);
  for (int k = 0; k < nr; k++)
    assert_true(close_enough(out[k], bg_dag_eval(d, roots[k], 0, NULL, NULL, NULL, NULL), 1e-14));
  free(w);
  char *buf = NULL;
  size_t len = 0;
  FILE *f = open_memstream(&buf, &len);
  bg_emit_tape(t, f, test_namer, NULL);
  fclose(f);
  assert_non_null(strstr(buf, "MULADD   r"));
  assert_non_null(strstr(buf, "= q_ks * k_s + p_mu"));
  assert_non_null(strstr(buf, "NMULADD"));
  assert_non_null(strstr(buf, "SQR"));
  assert_non_null(strstr(buf, "LOAD     r"));
  assert_non_null(strstr(buf, "= atan2("));
  free(buf);
  bg_tape_free(t);
  /* an UNKNOWN leaf cannot be taped */
  bg_ex z = bg_dag_add(d, x0, bg_dag_leaf(d, BG_OP_UNKNOWN, 0));
  assert_null(bg_tape_compile(d, &z, 1));
  assert_int_not_equal(bg_emit_c_function(d, &z, 1, "f", stdout, NULL, NULL), 0);
  bg_dag_free(d);
}

/* ---- emitted C --------------------------------------------------------------------------- */

static void test_emit_c_compiles(void **state) {
  (void)state;
  if (system("cc --version > /dev/null 2>&1") != 0) {
    skip();
    return;
  }
  enum { NPOOL = 300, NROOTS = 10, NPOINT = 5 };
  bg_ex pool[NPOOL], roots[NROOTS];
  bg_dag *d = bg_dag_new();
  assert_int_equal(random_dag(d, pool, NPOOL, roots, NROOTS), 0);
  roots[0] = pool[1];
  roots[1] = pool[10];
  char dir[] = "/tmp/test_expr_XXXXXX";
  assert_non_null(mkdtemp(dir));
  char src[256], exe[256], cmd[1024];
  snprintf(src, sizeof src, "%s/f.c", dir);
  snprintf(exe, sizeof exe, "%s/f", dir);
  FILE *f = fopen(src, "w");
  assert_non_null(f);
  fprintf(f, "#include <math.h>\n#include <stdio.h>\n\n");
  assert_int_equal(bg_emit_c_function(d, roots, NROOTS, "rhs", f, test_namer, NULL), 0);
  double pts[NPOINT][8];
  fprintf(f, "\nint main(void)\n{\n  static const double pts[%d][8] = {\n", NPOINT);
  for (int i = 0; i < NPOINT; i++) {
    fprintf(f, "    {");
    for (int j = 0; j < 8; j++) {
      pts[i][j] = urange(-2, 2);
      fprintf(f, "%a%s", pts[i][j], j < 7 ? ", " : "},\n");
    }
  }
  fprintf(f, "  };\n  double out[%d];\n  for (int i = 0; i < %d; i++) {\n", NROOTS, NPOINT);
  fprintf(f, "    rhs(pts[i][0], pts[i] + 1, pts[i] + 4, pts[i] + 6, out);\n");
  fprintf(f, "    for (int k = 0; k < %d; k++) printf(\"%%a\\n\", out[k]);\n  }\n  return 0;\n}\n",
          NROOTS);
  fclose(f);
  snprintf(cmd, sizeof cmd,
           "cc -std=c11 -O1 -Wall -Wextra -Werror -Wno-unused-variable -o %s %s -lm", exe, src);
  assert_int_equal(system(cmd), 0);
  FILE *pp = popen(exe, "r");
  assert_non_null(pp);
  for (int i = 0; i < NPOINT; i++)
    for (int k = 0; k < NROOTS; k++) {
      char line[128];
      assert_non_null(fgets(line, sizeof line, pp));
      double got = strtod(line, NULL);
      double want = bg_dag_eval(d, roots[k], pts[i][0], pts[i] + 1, pts[i] + 4, pts[i] + 6, NULL);
      if (!close_enough(got, want, 1e-12))
        fail_msg("point %d root %d: emitted C %.17g, dag %.17g", i, k, got, want);
    }
  assert_int_equal(pclose(pp), 0);
  snprintf(cmd, sizeof cmd, "rm -rf %s", dir);
  assert_int_equal(system(cmd), 0);
  bg_dag_free(d);
}

/* ---- out of memory ------------------------------------------------------------------------ */

/* Build, differentiate, substitute, tape and emit; returns 0 if all succeeded.  Any failure must
** be reported as BG_EX_NONE / NULL / nonzero, never a crash or a leak. */
static int oom_workload(void) {
  bg_dag *d = bg_dag_new();
  if (!d) return -1;
  int rc = 0;
  bg_ex roots[4], e = X(d, 0);
  for (int i = 0; i < 60; i++)
    e = bg_dag_add(d, bg_dag_mul(d, OP1(d, BG_OP_SIN, e), P(d, i % 5)), X(d, i % 7));
  roots[0] = e;
  roots[1] = bg_dag_diff(d, e, BG_OP_STATE, 0);
  bg_ex with[2] = {P(d, 1), BG_EX_NONE};
  roots[2] = bg_dag_subst(d, roots[1], BG_OP_STATE, 2, with);
  roots[3] = bg_dag_div(d, roots[2], OP2(d, BG_OP_POW, X(d, 3), K(d, 2)));
  if (bg_dag_failed(d)) {
    for (int k = 0; k < 4; k++)
      if (roots[k] != BG_EX_NONE && !bg_dag_node(d, roots[k])) rc = -99;
    bg_dag_free(d);
    return rc ? rc : -1;
  }
  bg_tape *t = bg_tape_compile(d, roots, 4);
  if (!t) {
    rc = -1;
  } else {
    double x[8] = {0}, p[8] = {0}, w[4096], out[4];
    if (bg_tape_work_size(t) <= 4096) bg_tape_eval(t, 0, x, p, NULL, w, out);
    FILE *null = fopen("/dev/null", "w");
    if (null) {
      bg_emit_tape(t, null, NULL, NULL);
      if (bg_emit_c_function(d, roots, 4, "f", null, NULL, NULL) != 0) rc = -1;
      if (bg_emit_expr(d, roots[1], null, BG_STYLE_LATEX, NULL, NULL) < 0) rc = -1;
      if (bg_dag_depends(d, roots[0], BG_OP_STATE, 6) != 1) rc = -99;
      fclose(null);
    }
    bg_tape_free(t);
  }
  bg_dag_free(d);
  return rc;
}

/* ---- breakpoints and time scales ------------------------------------------------------------ */

/* Every breakpoint of one root, sorted, into want-sized comparison. */
static void expect_breaks(bg_dag *d, bg_ex e, const bg_time_view *v, const double *want, int nwant, double want_scale) {
  double *br, scale;
  int n;
  assert_int_equal(bg_time_breaks(d, &e, 1, v, &br, &n, &scale, NULL), 0);
  for (int i = 1; i < n; i++)   /* insertion sort: a handful */
    for (int j = i; j > 0 && br[j - 1] > br[j]; j--) {
      double t = br[j];
      br[j] = br[j - 1];
      br[j - 1] = t;
    }
  if (n != nwant) fail_msg("%d breakpoints, want %d (first %g)", n, nwant, n ? br[0] : NAN);
  /* crossings are -c0/c1 of coefficients folded in double: a few ulps */
  for (int i = 0; i < n; i++)
    if (!(fabs(br[i] - want[i]) <= 1e-14 * fabs(want[i]))) fail_msg("breakpoint %d: %.17g, want %.17g", i, br[i], want[i]);
  if (!(scale == want_scale || fabs(scale - want_scale) <= 1e-14 * want_scale))
    fail_msg("time scale %.17g, want %.17g", scale, want_scale);
  bg_free(br);
}

static void test_time_breaks(void **state) {
  (void)state;
  bg_dag *d = bg_dag_new();
  assert_non_null(d);
  bg_ex t = bg_dag_leaf(d, BG_OP_TIME, 0), x = bg_dag_leaf(d, BG_OP_STATE, 0);
  bg_ex p0 = bg_dag_leaf(d, BG_OP_PARAM, 0), p1 = bg_dag_leaf(d, BG_OP_PARAM, 1);
  bg_ex u0 = bg_dag_leaf(d, BG_OP_INPUT, 0), u1 = bg_dag_leaf(d, BG_OP_INPUT, 1), u2 = bg_dag_leaf(d, BG_OP_INPUT, 2);
  const double p[2] = {0.3, 0.05};
  /* input 0 stands for step(t - p0), input 1 is the constant 2, input 2 an opaque function */
  bg_ex uex[3] = {bg_dag_op(d, BG_OP_STEP, bg_dag_sub(d, t, p0), BG_EX_NONE, BG_EX_NONE), BG_EX_NONE, BG_EX_NONE};
  const double uval[3] = {NAN, 2, NAN};
  bg_time_view v = {p, 3, uex, uval, 0, 10};
#define K(c) bg_dag_const(d, c)
#define OP1(o, a) bg_dag_op(d, BG_OP_##o, a, BG_EX_NONE, BG_EX_NONE)
#define OP2(o, a, b) bg_dag_op(d, BG_OP_##o, a, b, BG_EX_NONE)
  /* a pulse of parameters: step(t - p0) * step(p0 + p1 - t) */
  bg_ex pulse = bg_dag_mul(d, OP1(STEP, bg_dag_sub(d, t, p0)), OP1(STEP, bg_dag_sub(d, bg_dag_add(d, p0, p1), t)));
  expect_breaks(d, pulse, &v, (double[]){0.3, 0.35}, 2, HUGE_VAL);
  /* min, max, abs, sign, comparisons, if, sqrt: each switch, scaled and shifted */
  expect_breaks(d, OP2(MIN, t, K(2)), &v, (double[]){2}, 1, HUGE_VAL);
  expect_breaks(d, OP2(MAX, bg_dag_mul(d, K(3), t), bg_dag_add(d, t, K(4))), &v, (double[]){2}, 1, HUGE_VAL);
  expect_breaks(d, OP1(ABS, bg_dag_div(d, bg_dag_sub(d, t, K(1)), p1)), &v, (double[]){1}, 1, HUGE_VAL);
  expect_breaks(d, OP1(SIGN, bg_dag_sub(d, K(7), t)), &v, (double[]){7}, 1, HUGE_VAL);
  expect_breaks(d, bg_dag_op(d, BG_OP_IF, OP2(GT, t, K(3)), x, K(0)), &v, (double[]){3}, 1, HUGE_VAL);
  expect_breaks(d, OP1(SQRT, bg_dag_sub(d, t, K(5))), &v, (double[]){5}, 1, 1);
  /* outside the interval, or not switching in t: nothing */
  expect_breaks(d, OP1(STEP, bg_dag_sub(d, t, K(12))), &v, NULL, 0, HUGE_VAL);
  expect_breaks(d, OP1(STEP, bg_dag_sub(d, x, K(1))), &v, NULL, 0, HUGE_VAL);          /* a state event */
  expect_breaks(d, OP1(STEP, bg_dag_sub(d, u1, K(1))), &v, NULL, 0, HUGE_VAL);         /* a constant */
  expect_breaks(d, OP1(STEP, bg_dag_sub(d, u2, K(1))), &v, NULL, 0, HUGE_VAL);         /* opaque */
  /* through an input's expression, inside a product with a state */
  expect_breaks(d, bg_dag_mul(d, x, u0), &v, (double[]){0.3}, 1, HUGE_VAL);
  /* time scales: the bump exp(-((t - 0.5)/p1)^2) has p1; sin(2 pi 4 t) 1/(8 pi); a polynomial and
  ** a piecewise constant have none; a switch on a non-affine function of t gives its scale */
  bg_ex a = bg_dag_div(d, bg_dag_sub(d, t, K(0.5)), p1);
  expect_breaks(d, OP1(EXP, bg_dag_neg(d, OP2(POW, a, K(2)))), &v, NULL, 0, 0.05);
  expect_breaks(d, OP1(SIN, bg_dag_mul(d, K(8 * 3.14159265358979323846), t)), &v, NULL, 0, 1 / (8 * 3.14159265358979323846));
  expect_breaks(d, bg_dag_add(d, OP2(POW, t, K(3)), bg_dag_mul(d, t, t)), &v, NULL, 0, HUGE_VAL);
  expect_breaks(d, OP1(STEP, OP2(POW, bg_dag_mul(d, K(4), t), K(2))), &v, NULL, 0, 0.25);
  expect_breaks(d, bg_dag_div(d, K(1), bg_dag_add(d, K(1), OP2(POW, a, K(2)))), &v, NULL, 0, 0.05);
  /* every input reached is reported */
  unsigned char used[3] = {0, 0, 0};
  bg_ex roots[2] = {bg_dag_mul(d, x, u0), u2};
  double *br, scale;
  int n;
  assert_int_equal(bg_time_breaks(d, roots, 2, &v, &br, &n, &scale, used), 0);
  assert_true(used[0] && !used[1] && used[2]);
  bg_free(br);
#undef K
#undef OP1
#undef OP2
  bg_dag_free(d);
}

/* A cut name that reads as a quotient is parenthesized where a quotient would be. */
static const char *cut_rate(void *ud, bg_ex e) {
  const bg_ex *which = ud;
  return e == *which ? "d(q)/dt" : NULL;
}

static void test_print_cut_quotient(void **state) {
  (void)state;
  bg_dag *d = bg_dag_new();
  assert_non_null(d);
  bg_ex q = bg_dag_div(d, bg_dag_leaf(d, BG_OP_STATE, 1), bg_dag_leaf(d, BG_OP_PARAM, 2));
  bg_ex e = bg_dag_add(d, bg_dag_mul(d, bg_dag_leaf(d, BG_OP_PARAM, 0), bg_dag_op(d, BG_OP_POW, q, bg_dag_const(d, 3), BG_EX_NONE)),
                       bg_dag_div(d, bg_dag_leaf(d, BG_OP_PARAM, 1), q));
  e = bg_dag_add(d, e, q);
  FILE *f = tmpfile();
  assert_non_null(f);
  bg_emit_expr_cut(d, e, f, BG_STYLE_PLAIN, test_namer, NULL, cut_rate, &q);
  char buf[256];
  rewind(f);
  buf[fread(buf, 1, sizeof buf - 1, f)] = 0;
  fclose(f);
  assert_string_equal(buf, "k_s*(d(q)/dt)^3 + b_s/(d(q)/dt) + d(q)/dt");
  bg_dag_free(d);
}

static void test_out_of_memory(void **state) {
  (void)state;
  bg_mem_fail_after(0);
  assert_int_equal(oom_workload(), 0);
  long total = bg_mem_fail_after(0);
  assert_true(total > 10);
  int failures = 0;
  for (long n = 1; n <= total + 1; n++) {
    bg_mem_fail_after(n);
    int rc = oom_workload();
    bg_mem_fail_after(0);
    assert_int_not_equal(rc, -99);
    if (n > total) assert_int_equal(rc, 0); /* no allocation failed */
    if (rc != 0) failures++;
  }
  /* a few late allocations only degrade output (tape listing labels), the rest must fail */
  assert_true(failures >= total - 4);
  bg_mem_fail_after(0);
}

int main(void) {
  const struct CMUnitTest tests[] = {
    cmocka_unit_test(test_hash_consing),
    cmocka_unit_test(test_folding),
    cmocka_unit_test(test_diff_all_ops),
    cmocka_unit_test(test_diff_leaves_and_time),
    cmocka_unit_test(test_subst),
    cmocka_unit_test(test_depends),
    cmocka_unit_test(test_deep_chain),
    cmocka_unit_test(test_print),
    cmocka_unit_test(test_tape_random),
    cmocka_unit_test(test_tape_ops_and_explain),
    cmocka_unit_test(test_emit_c_compiles),
    cmocka_unit_test(test_time_breaks),
    cmocka_unit_test(test_print_cut_quotient),
    cmocka_unit_test(test_out_of_memory),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
