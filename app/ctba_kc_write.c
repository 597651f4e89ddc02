/*
** ctba_kc_write.c -- the K&C results written: the measured-data file (docs/kc.md) read and
** checked completely before anything is written, the comparison of measured and simulated
** slopes, the curves (CSV), the Figure-8 style plots with measured markers, the JSON summary,
** the text table, and the `ctba kc` command.
*/
#include "ctba_kc.h"

#include <ctype.h>
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* ---- measured data ---------------------------------------------------------------------- */

static const char *const meas_cols[] = {"test", "input", "toe_l_deg", "toe_r_deg",
                                        "camber_l_deg", "camber_r_deg"};
#define NMEAS_COLS 6
/* curve column of the simulated table for each measured channel */
static const int meas_sim_col[4] = {COL_TOE_L, COL_TOE_R, COL_CAM_L, COL_CAM_R};
static const char *const meas_curve[4] = {"toe_l", "toe_r", "camber_l", "camber_r"};

typedef struct {
  size_t n, cap;
  double *v;               /* n rows of 5: input, toe_l, toe_r, camber_l, camber_r (NaN: empty) */
  int first_line;
} meas_set;

typedef struct {
  meas_set t[CTBA_KC_NTESTS];
} kc_measured;

static void meas_free(kc_measured *m) {
  for (int t = 0; t < CTBA_KC_NTESTS; t++) bg_free(m->t[t].v);
  memset(m, 0, sizeof *m);
}

static int meas_push(meas_set *s, const double *row) {
  if (s->n == s->cap) {
    size_t cap = s->cap ? 2 * s->cap : 32;
    double *v = bg_realloc(s->v, cap * 5 * sizeof *v);
    if (!v) return BG_ENOMEM;
    s->v = v;
    s->cap = cap;
  }
  memcpy(s->v + 5 * s->n++, row, 5 * sizeof *row);
  return 0;
}

#define MEAS_HEADER "test,input,toe_l_deg,toe_r_deg,camber_l_deg,camber_r_deg"

/* The header line: the six column names in order. */
static int meas_header(const char *path, int ln, const char *line, const char **beg, const char **end, int nc,
                       char *err, size_t errlen) {
  for (int k = 0; k < NMEAS_COLS && k < nc; k++) {
    size_t l = (size_t)(end[k] - beg[k]);
    if (l != strlen(meas_cols[k]) || strncmp(beg[k], meas_cols[k], l))
      return bg_cli_err_at(err, errlen, BG_ESYNTAX, path, ln, (int)(beg[k] - line) + 1,
                           "header column %d is '%.*s', expected '%s' (header: %s)", k + 1, (int)l, beg[k],
                           meas_cols[k], MEAS_HEADER);
  }
  if (nc != NMEAS_COLS)
    return bg_cli_err_at(err, errlen, BG_ESYNTAX, path, ln,
                         nc > NMEAS_COLS ? (int)(beg[NMEAS_COLS] - line) + 1 : (int)strlen(line) + 1,
                         "the header has %d columns, expected %d (%s)", nc, NMEAS_COLS, MEAS_HEADER);
  return 0;
}

/* One data row: a test name, then input and four values (empty: not measured), the input within
** the simulated range of that test (tests not run are only syntax-checked). */
static int meas_row(const char *path, int ln, const char *line, const char **beg, const char **end, int nc,
                    const ctba_kc_result *res, int nres, kc_measured *m, char *err, size_t errlen) {
#define MERR(col, ...) return bg_cli_err_at(err, errlen, BG_ESYNTAX, path, ln, (int)(col), __VA_ARGS__)
  if (nc != NMEAS_COLS)
    MERR(nc > NMEAS_COLS ? beg[NMEAS_COLS] - line + 1 : (long)strlen(line) + 1, "%d columns, expected %d (%s)", nc,
         NMEAS_COLS, MEAS_HEADER);
  char name[64];
  size_t l = (size_t)(end[0] - beg[0]);
  snprintf(name, sizeof name, "%.*s", (int)(l < 63 ? l : 63), beg[0]);
  int t = l < 63 ? kc_test_lookup(name) : -1;
  if (t < 0)
    MERR(beg[0] - line + 1, "unknown test '%.*s' (expected bump, roll, lateral, brake-left or brake-right)", (int)l,
         beg[0]);
  double row[5];
  for (int k = 1; k < NMEAS_COLS; k++) {
    char cell[128];
    size_t cl = (size_t)(end[k] - beg[k]);
    if (cl == 0) {
      if (k == 1) MERR(beg[k] - line + 1, "column 'input' is empty");
      row[k - 1] = NAN;
      continue;
    }
    if (cl >= sizeof cell) MERR(beg[k] - line + 1, "column '%s': the cell is too long to be a number", meas_cols[k]);
    memcpy(cell, beg[k], cl);
    cell[cl] = 0;
    char *ep;
    errno = 0;
    double v = strtod(cell, &ep);
    if (ep == cell || *ep || !isfinite(v) || errno == ERANGE || strpbrk(cell, "xX"))   /* decimal only */
      MERR(beg[k] - line + 1, "column '%s': '%s' is not a finite number", meas_cols[k], cell);
    row[k - 1] = v;
  }
  if (!(isfinite(row[1]) || isfinite(row[2]) || isfinite(row[3]) || isfinite(row[4])))
    MERR(beg[2] - line + 1, "the row has an input but no measured value");
  for (int i = 0; i < nres; i++) {
    if (res[i].test != (ctba_kc_test)t || !res[i].curves) continue;
    const double *x = ctba_table_column(res[i].curves, COL_X);
    size_t n = ctba_table_nrows(res[i].curves);
    double lo = INFINITY, hi = -INFINITY;
    for (size_t j = 0; j < n; j++) lo = fmin(lo, x[j]), hi = fmax(hi, x[j]);
    double tol = 1e-6 * (hi - lo);
    if (!(row[0] >= lo - tol && row[0] <= hi + tol))
      MERR(beg[1] - line + 1, "input %g %s is outside the simulated %s range [%g, %g] %s", row[0], kc_specs[t].xunit,
           kc_specs[t].name, lo, hi, kc_specs[t].xunit);
  }
#undef MERR
  if (!m->t[t].n) m->t[t].first_line = ln;
  return meas_push(&m->t[t], row) ? bg_cli_err(err, errlen, BG_ENOMEM, "out of memory") : 0;
}

/* Read and check a measured-data file against the simulated results (docs/kc.md): lines of any
** length, '#' comment lines, a header, then rows; every test given needs two distinct inputs. */
static int meas_read(const char *path, const ctba_kc_result *res, int nres, kc_measured *m, char *err,
                     size_t errlen) {
  memset(m, 0, sizeof *m);
  bg_lines *lr;
  if (bg_lines_open(&lr, path, NULL, 0))
    return errno == ENOMEM ? bg_cli_err(err, errlen, BG_ENOMEM, "out of memory")
                           : bg_cli_err(err, errlen, BG_EIO, "%s: error: cannot open the measured-data file: %s", path,
                                        strerror(errno));
  const char *line, *beg[NMEAS_COLS + 1], *end[NMEAS_COLS + 1];
  int have_header = 0, rc = 0, got;
  while (!rc && (got = bg_lines_next(lr, &line, NULL, err, errlen)) > 0) {
    const char *p = line;
    while (isspace((unsigned char)*p)) p++;
    if (!*p || *p == '#') continue;
    int nc = bg_csv_split(line, ',', NMEAS_COLS + 1, beg, end), ln = bg_lines_number(lr);
    if (have_header) rc = meas_row(path, ln, line, beg, end, nc, res, nres, m, err, errlen);
    else rc = meas_header(path, ln, line, beg, end, nc, err, errlen), have_header = 1;
  }
  if (!rc && got < 0) rc = got;
  int lineno = bg_lines_number(lr);
  bg_lines_close(&lr);
  if (!rc && !have_header)
    rc = bg_cli_err_at(err, errlen, BG_ESYNTAX, path, lineno ? lineno : 1, 1, "no header line (expected %s)", MEAS_HEADER);
  for (int t = 0; t < CTBA_KC_NTESTS && !rc; t++) {
    meas_set *s = &m->t[t];
    if (!s->n) continue;
    int spread = 0;
    for (size_t j = 1; j < s->n; j++) spread |= s->v[5 * j] != s->v[0];
    if (!spread)
      rc = bg_cli_err_at(err, errlen, BG_ESYNTAX, path, s->first_line, 1,
                         "test '%s' has %s: a slope needs at least 2 different inputs", kc_specs[t].name,
                         s->n == 1 ? "a single point" : "one input value only");
  }
  if (rc) meas_free(m);
  return rc;
}

/* One curve compared (slopes per abscissa unit of the test). */
typedef struct {
  ctba_kc_test test;
  int curve;               /* 0..3: toe_l toe_r camber_l camber_r */
  int npoints;
  double sim_slope, meas_slope, ratio, rms_deg;
  int sign_agree;
} kc_cmp;

/* Compare every measured curve of the tests that were run. cmp has room for 4 * nres. */
static int kc_compare(const kc_measured *m, const ctba_kc_result *res, int nres, kc_cmp *cmp) {
  int nc = 0;
  for (int i = 0; i < nres; i++) {
    const meas_set *s = &m->t[res[i].test];
    if (!s->n || !res[i].curves) continue;
    const double *x = ctba_table_column(res[i].curves, COL_X);
    size_t n = ctba_table_nrows(res[i].curves);
    double *mx = bg_malloc(2 * s->n * sizeof *mx);
    if (!mx) return -1;
    double *my = mx + s->n;
    for (int c = 0; c < 4; c++) {
      const double *ys = ctba_table_column(res[i].curves, (size_t)meas_sim_col[c]);
      size_t k = 0;
      double ss = 0;
      for (size_t j = 0; j < s->n; j++) {
        double v = s->v[5 * j + 1 + c];
        if (!isfinite(v)) continue;
        mx[k] = s->v[5 * j];
        my[k] = v;
        double d = kc_interp(x, ys, n, mx[k]) - v;
        ss += d * d;
        k++;
      }
      if (!k) continue;
      kc_cmp *o = &cmp[nc++];
      o->test = res[i].test;
      o->curve = c;
      o->npoints = (int)k;
      o->sim_slope = kc_lsq_slope(x, ys, n);
      o->meas_slope = kc_lsq_slope(mx, my, k);
      o->ratio = o->meas_slope != 0 ? o->sim_slope / o->meas_slope : NAN;
      /* slopes below 1e-9 deg per unit count as zero: zero agrees only with zero */
      int ss_ = fabs(o->sim_slope) < 1e-9 ? 0 : o->sim_slope > 0 ? 1 : -1;
      int sm_ = fabs(o->meas_slope) < 1e-9 ? 0 : o->meas_slope > 0 ? 1 : -1;
      o->sign_agree = isfinite(o->sim_slope) && isfinite(o->meas_slope) && ss_ == sm_;
      o->rms_deg = sqrt(ss / (double)k);
    }
    bg_free(mx);
  }
  return nc;
}

/* ---- writers ---------------------------------------------------------------------------- */

/* The metrics of one result as JSON members of the open object; "a.b" names nest. */
static void json_metrics(bg_json *j, const ctba_kc_result *r) {
  char open[64] = "";
  for (int i = 0; i < r->nmetrics; i++) {
    const char *name = r->metrics[i].name, *dot = strchr(name, '.');
    size_t pl = dot ? (size_t)(dot - name) : 0;
    if (open[0] && (!dot || strlen(open) != pl || strncmp(open, name, pl))) {
      bg_json_end_object(j);
      open[0] = 0;
    }
    if (dot && !open[0]) {
      snprintf(open, sizeof open, "%.*s", (int)pl, name);
      bg_json_key(j, open);
      bg_json_begin_object(j);
    }
    bg_json_key(j, dot ? dot + 1 : name);
    bg_json_number(j, r->metrics[i].value);
  }
  if (open[0]) bg_json_end_object(j);
}

static void json_all(bg_json *j, const ctba_kc_result *res, int nres, int steps,
                     const char *measured, const kc_cmp *cmp, int ncmp) {
  for (int i = 0; i < nres; i++) {
    bg_json_key(j, ctba_kc_test_key(res[i].test));
    bg_json_begin_object(j);
    json_metrics(j, &res[i]);
    bg_json_end_object(j);
  }
  bg_json_key(j, "fit_ranges");
  bg_json_begin_object(j);
  for (int i = 0; i < nres; i++) {
    const kc_spec *s = &kc_specs[res[i].test];
    const double *x = res[i].curves ? ctba_table_column(res[i].curves, COL_X) : NULL;
    size_t n = res[i].curves ? ctba_table_nrows(res[i].curves) : 0;
    bg_json_key(j, s->key);
    bg_json_begin_object(j);
    bg_json_key(j, "input");
    bg_json_string(j, s->xname);
    bg_json_key(j, "unit");
    bg_json_string(j, s->xunit);
    bg_json_key(j, "from");
    bg_json_number(j, n ? x[0] : NAN);
    bg_json_key(j, "to");
    bg_json_number(j, n ? x[n - 1] : NAN);
    bg_json_key(j, "steps");
    bg_json_integer(j, n ? (long long)n - 1 : steps);
    bg_json_end_object(j);
  }
  bg_json_end_object(j);
  if (!measured) return;
  bg_json_key(j, "comparison");
  bg_json_begin_object(j);
  bg_json_key(j, "file");
  bg_json_string(j, measured);
  for (int i = 0; i < ncmp;) {
    ctba_kc_test t = cmp[i].test;
    bg_json_key(j, ctba_kc_test_key(t));
    bg_json_begin_object(j);
    for (; i < ncmp && cmp[i].test == t; i++) {
      char unit[32];
      snprintf(unit, sizeof unit, "deg/%s", kc_specs[t].xunit);
      bg_json_key(j, meas_curve[cmp[i].curve]);
      bg_json_begin_object(j);
      bg_json_key(j, "points");
      bg_json_integer(j, cmp[i].npoints);
      bg_json_key(j, "slope_unit");
      bg_json_string(j, unit);
      bg_json_key(j, "sim_slope");
      bg_json_number(j, cmp[i].sim_slope);
      bg_json_key(j, "measured_slope");
      bg_json_number(j, cmp[i].meas_slope);
      bg_json_key(j, "ratio");
      bg_json_number(j, cmp[i].ratio);
      bg_json_key(j, "sign_agree");
      bg_json_bool(j, cmp[i].sign_agree);
      bg_json_key(j, "rms_deg");
      bg_json_number(j, cmp[i].rms_deg);
      bg_json_end_object(j);
    }
    bg_json_end_object(j);
  }
  bg_json_end_object(j);
}

static void print_table(FILE *out, const ctba_kc_result *res, int nres, const char *measured,
                        const kc_cmp *cmp, int ncmp) {
  fprintf(out, "K&C rig (body clamped, slopes fitted over the whole load range)\n");
  fprintf(out, "  %-12s %-36s %12s  %-8s %s\n", "test", "metric", "value", "unit", "typical");
  for (int i = 0; i < nres; i++)
    for (int k = 0; k < res[i].nmetrics; k++) {
      const ctba_metric *m = &res[i].metrics[k];
      const char *typ = "";
      for (int q = 0; q < kc_nmetrics; q++)
        if (kc_metrics[q].test == res[i].test && !strcmp(kc_metrics[q].name, m->name))
          typ = kc_metrics[q].typical;
      fprintf(out, "  %-12s %-36s %12.5g  %-8s %s\n", k ? "" : ctba_kc_test_name(res[i].test),
              m->label, m->value, m->unit, typ);
    }
  if (!measured) return;
  fprintf(out, "\ncomparison with %s (slopes in deg per input unit)\n", measured);
  fprintf(out, "  %-12s %-9s %6s %12s %12s %9s %5s %10s\n", "test", "curve", "points", "sim slope",
          "meas slope", "ratio", "sign", "RMS [deg]");
  for (int i = 0; i < ncmp; i++)
    fprintf(out, "  %-12s %-9s %6d %12.5g %12.5g %9.4g %5s %10.4g\n",
            ctba_kc_test_name(cmp[i].test), meas_curve[cmp[i].curve], cmp[i].npoints,
            cmp[i].sim_slope, cmp[i].meas_slope, cmp[i].ratio, cmp[i].sign_agree ? "ok" : "DIFF",
            cmp[i].rms_deg);
}

/* Figure 8 style: toe and camber (to the body) vs the load, left and right, measured markers;
** the roll test adds the camber to ground (its checked metric) in a third panel.  The brake
** tests are plotted against the braking force B = -F_x (positive, kN), the abscissa of their
** metrics.  Each legend entry carries the curve's fitted slope, in the unit of the metrics:
** per m of travel, per deg of roll, per kN of force on the wheel (half the total in the lateral
** test), per kN of braking force. */
static int write_figure(const ctba_kc_result *r, const meas_set *ms, const char *dir, char *err,
                        size_t errlen) {
  const kc_spec *s = &kc_specs[r->test];
  char title[128], path[4096], xlabel[128];
  int brake = r->test == CTBA_KC_BRAKE_LEFT || r->test == CTBA_KC_BRAKE_RIGHT;
  int npanel = r->test == CTBA_KC_ROLL ? 3 : 2;
  snprintf(title, sizeof title, "K&C %s test: toe and camber of the rear wheels", s->name);
  ctba_figure *f = ctba_figure_new(1, npanel, title);
  if (!f) {
    snprintf(err, errlen, "out of memory");
    return BG_ENOMEM;
  }
  int rc = ctba_figure_set_size(f, npanel == 3 ? 1400 : 1000, 440);
  const double *x0 = ctba_table_column(r->curves, COL_X);
  size_t n = ctba_table_nrows(r->curves);
  /* plotted abscissa (B for the brake tests) and the fit's abscissa in the metric's unit */
  double *x = bg_malloc(2 * (n ? n : 1) * sizeof *x), *u = x ? x + (n ? n : 1) : NULL;
  double *mx = NULL, *my = NULL;
  if (!x) rc = BG_ENOMEM;
  for (size_t i = 0; x && i < n; i++) {
    x[i] = brake ? -x0[i] : x0[i];
    u[i] = r->test == CTBA_KC_BUMP ? 1e-3 * x[i] : r->test == CTBA_KC_LATERAL ? 0.5 * x[i] : x[i];
  }
  const char *slope_unit = r->test == CTBA_KC_BUMP      ? "deg/m"
                           : r->test == CTBA_KC_ROLL    ? "deg/deg"
                           : r->test == CTBA_KC_LATERAL ? "deg/kN per wheel"
                                                        : "deg/kN";
  if (brake)
    snprintf(xlabel, sizeof xlabel, "braking force B = -F_x, %s patch [kN]", r->test == CTBA_KC_BRAKE_LEFT ? "left" : "right");
  else
    snprintf(xlabel, sizeof xlabel, "%s", s->xlabel);
  if (ms && ms->n && !rc) {
    mx = bg_malloc(2 * ms->n * sizeof *mx);
    if (!mx) rc = BG_ENOMEM;
    my = mx ? mx + ms->n : NULL;
  }
  const double *cc[NCOL];
  for (int k = 0; k < NCOL; k++) cc[k] = ctba_table_column(r->curves, (size_t)k);
  double sc = x ? kc_angle_slope_scale(cc, u, n) : 0;
  static const char *const ptitle[3] = {"toe (toe-in +)", "camber (top-out +, to body)", "camber to ground (top-out +)"};
  static const int pcol[3][2] = {{COL_TOE_L, COL_TOE_R}, {COL_CAM_L, COL_CAM_R}, {COL_CAMG_L, COL_CAMG_R}};
  for (int p = 0; !rc && p < npanel; p++) {
    rc = ctba_figure_panel(f, p, ptitle[p], xlabel, p ? "camber [deg]" : "toe [deg]");
    for (int side = 0; !rc && side < 2; side++) {
      const double *y = cc[pcol[p][side]];
      char label[96];
      snprintf(label, sizeof label, "%s (%.3g %s)", side ? "right" : "left", kc_snap_zero(kc_lsq_slope(u, y, n), sc) + 0.0,
               slope_unit);
      rc = ctba_figure_line(f, p, label, x, y, n);
      if (!rc && mx && p < 2) {
        int c = 2 * p + side;
        size_t k = 0;
        for (size_t j = 0; j < ms->n; j++)
          if (isfinite(ms->v[5 * j + 1 + c]))
            mx[k] = brake ? -ms->v[5 * j] : ms->v[5 * j], my[k++] = ms->v[5 * j + 1 + c];
        if (k) rc = ctba_figure_markers(f, p, side ? "right (measured)" : "left (measured)", mx, my, k);
      }
    }
  }
  if (rc) snprintf(err, errlen, "K&C %s: cannot make the figure: %s", s->name, bg_status_string(rc));
  for (int e = 0; !rc && e < 2; e++) {
    snprintf(path, sizeof path, "%s/kc_%s.%s", dir, s->key, e ? "svg" : "png");
    rc = ctba_figure_write(f, path, err, errlen);
  }
  bg_free(mx);
  bg_free(x);
  ctba_figure_free(&f);
  return rc;
}

static int write_comparison_csv(const kc_cmp *cmp, int ncmp, const char *dir, char *err,
                                size_t errlen) {
  char path[4096];
  snprintf(path, sizeof path, "%s/kc_comparison.csv", dir);
  bg_afile *af = NULL;
  int rc = bg_afile_open(&af, path, err, errlen);
  if (rc) return rc;
  FILE *o = bg_afile_stream(af);
  fprintf(o, "test,curve,points,slope_unit,sim_slope,measured_slope,ratio,sign_agree,rms_deg\n");
  for (int i = 0; i < ncmp; i++)
    fprintf(o, "%s,%s,%d,deg/%s,%.9g,%.9g,%.9g,%d,%.9g\n", ctba_kc_test_name(cmp[i].test),
            meas_curve[cmp[i].curve], cmp[i].npoints, kc_specs[cmp[i].test].xunit,
            cmp[i].sim_slope, cmp[i].meas_slope, cmp[i].ratio, cmp[i].sign_agree, cmp[i].rms_deg);
  return bg_afile_commit(&af, err, errlen);
}

int ctba_kc_write(const ctba_ctx *ctx, const ctba_kc_result *res, int nres, const char *dir,
                  const char *measured_csv, bg_json *json, FILE *table, char *err,
                  size_t errlen) {
  (void)ctx;
  kc_measured meas;
  kc_cmp *cmp = NULL;
  int ncmp = 0, rc = 0;
  memset(&meas, 0, sizeof meas);
  if (err && errlen) err[0] = 0;
  for (int i = 0; i < nres; i++)
    if (!res[i].curves || (unsigned)res[i].test >= CTBA_KC_NTESTS) {
      snprintf(err, errlen, "K&C: result %d has no curves", i);
      return BG_EARG;
    }
  /* everything that can be refused is checked before the first file is written */
  if (measured_csv) {
    if ((rc = meas_read(measured_csv, res, nres, &meas, err, errlen))) return rc;
    cmp = bg_calloc((size_t)(4 * (nres > 0 ? nres : 1)), sizeof *cmp);
    if (!cmp || (ncmp = kc_compare(&meas, res, nres, cmp)) < 0) {
      snprintf(err, errlen, "out of memory");
      rc = BG_ENOMEM;
      goto done;
    }
  }
  if (dir) {
    char path[4096];
    if ((rc = bg_cli_mkdir_p(dir, err, errlen))) goto done;
    for (int i = 0; !rc && i < nres; i++) {
      snprintf(path, sizeof path, "%s/kc_%s.csv", dir, ctba_kc_test_key(res[i].test));
      rc = ctba_table_write_csv(res[i].curves, path, err, errlen);
      if (!rc) rc = write_figure(&res[i], measured_csv ? &meas.t[res[i].test] : NULL, dir, err, errlen);
    }
    if (!rc && measured_csv) rc = write_comparison_csv(cmp, ncmp, dir, err, errlen);
    if (!rc) {
      bg_json *j = bg_json_new();
      if (!j) {
        snprintf(err, errlen, "out of memory");
        rc = BG_ENOMEM;
        goto done;
      }
      bg_json_begin_object(j);
      json_all(j, res, nres, 0, measured_csv, cmp, ncmp);
      bg_json_end_object(j);
      snprintf(path, sizeof path, "%s/kc.json", dir);
      rc = bg_json_write_file(j, path, err, errlen);
      bg_json_free(&j);
    }
    if (rc) goto done;
  }
  if (json) {
    json_all(json, res, nres, 0, measured_csv, cmp, ncmp);
    if (bg_json_errmsg(json)[0]) {
      snprintf(err, errlen, "K&C JSON: %s", bg_json_errmsg(json));
      rc = BG_ESTATE;
    }
  }
  if (table) print_table(table, res, nres, measured_csv, cmp, ncmp);
done:
  bg_free(cmp);
  meas_free(&meas);
  return rc;
}

/* ---- command ---------------------------------------------------------------------------- */

int ctba_cmd_kc(ctba_ctx *ctx, const ctba_args *a) {
  ctba_kc_test tests[CTBA_KC_NTESTS];
  int ntests = 0, steps = 50, all = 0;
  const char *measured = NULL;
  for (int i = 0; i < a->nopt; i++) {
    const char *v = a->opt[i].arg;
    if (a->opt[i].id == CTBA_OPT_MEASURED) {
      measured = v;
      continue;
    }
    char *ep;
    errno = 0;
    long st = strtol(v, &ep, 10);
    if (ep == v || *ep || errno || st < 2 || st > 100000) {
      fprintf(stderr, "ctba kc: error: --steps '%s': expected an integer from 2 to 100000\n", v);
      return 2;
    }
    steps = (int)st;
  }
  for (int i = 0; i < a->npos; i++) {
    const char *w = a->pos[i];
    if (!strcmp(w, "all")) {
      all = 1;
    } else if (kc_test_lookup(w) >= 0) {
      ctba_kc_test t = (ctba_kc_test)kc_test_lookup(w);
      int dup = 0;
      for (int k = 0; k < ntests; k++) dup |= tests[k] == t;
      if (!dup) tests[ntests++] = t;
    } else {
      static const char *const names[] = {"bump", "roll", "lateral", "brake-left", "brake-right", "all"};
      const char *near = bg_cli_closest(w, names, 6);
      fprintf(stderr, "ctba kc: error: unknown test '%s'%s%s%s (tests: bump, roll, lateral, brake-left, brake-right, all)\n",
              w, near ? " (did you mean '" : "", near ? near : "", near ? "'?)" : "");
      return 2;
    }
  }
  if (all || !ntests) {
    ntests = CTBA_KC_NTESTS;
    for (int t = 0; t < CTBA_KC_NTESTS; t++) tests[t] = (ctba_kc_test)t;
  }
  const char *dir = ctx->out_dir ? ctx->out_dir : "ctba-kc";
  char err[1024] = "";
  ctba_kc_result res[CTBA_KC_NTESTS];
  int rc = ctba_kc_run_tests(ctx, tests, ntests, steps, 1.0, res, err, sizeof err);
  if (rc) {
    fprintf(stderr, "ctba kc: error: %s\n", err);
    return 1;
  }
  bg_json *j = NULL;
  if (ctx->json) {
    j = bg_json_new();
    if (!j) {
      fprintf(stderr, "ctba kc: error: out of memory\n");
      rc = 1;
      goto done;
    }
    bg_json_begin_object(j);
  }
  rc = ctba_kc_write(ctx, res, ntests, dir, measured, j, j ? NULL : stdout, err, sizeof err);
  if (rc) {
    /* measured-data errors already read FILE:LINE:COL: error: ... */
    if (measured && !strncmp(err, measured, strlen(measured))) fprintf(stderr, "%s\n", err);
    else fprintf(stderr, "ctba kc: error: %s\n", err);
    rc = 1;
    goto done;
  }
  if (j) {
    bg_json_end_object(j);
    bg_json_finish(j);
    fputs(bg_json_text(j, NULL), stdout);
  } else if (!ctx->quiet) {
    printf("\ncurves and plots in %s/\n", dir);
  }
done:
  bg_json_free(&j);
  for (int i = 0; i < ntests; i++) ctba_kc_result_free(&res[i]);
  return rc;
}
