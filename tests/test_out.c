/*
** test_out.c -- tests of the output layer (app/ctba_out.h).
**
** Each writer is checked against an independent reader or an exact expected text: the CSV
** bytes, the .mat file read back with matio, the JSON parsed by Python's json module, PNG and
** SVG signatures, HTML escaping.  Failure paths check that no file is left under the final
** name (nor a temporary beside it), and an out-of-memory loop runs over the writers that
** allocate.  Everything happens in a fresh mkdtemp directory that is removed at the end.
*/
#define _XOPEN_SOURCE 700

#include <stdarg.h>
#include <stddef.h>
#include <setjmp.h>
#include <stdint.h>
#include <cmocka.h>

#include <dirent.h>
#include <fcntl.h>
#include <ftw.h>
#include <math.h>
#include <poll.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include <matio.h>

#include "bg_mem.h"
#include "ctba_out.h"

static char tmpdir[256];

static const char *tpath(const char *name) {
  static char buf[4][512];
  static int k;
  k = (k + 1) % 4;
  snprintf(buf[k], sizeof buf[k], "%s/%s", tmpdir, name);
  return buf[k];
}

/* Whole file into a NUL-terminated buffer (free with free()); NULL if missing. */
static char *slurp(const char *path, size_t *len) {
  FILE *f = fopen(path, "rb");
  char *p;
  long n;
  if (!f) return NULL;
  fseek(f, 0, SEEK_END);
  n = ftell(f);
  fseek(f, 0, SEEK_SET);
  p = malloc((size_t)n + 1);
  if (fread(p, 1, (size_t)n, f) != (size_t)n) n = 0;
  p[n] = 0;
  fclose(f);
  if (len) *len = (size_t)n;
  return p;
}

static int exists(const char *path) {
  struct stat st;
  return stat(path, &st) == 0;
}

/* Entries of dir whose name starts with prefix (temporaries are ".NAME.XXXXXX"). */
static int count_prefix(const char *dir, const char *prefix) {
  DIR *d = opendir(dir);
  struct dirent *e;
  int n = 0;
  if (!d) return 0;
  while ((e = readdir(d)))
    if (strncmp(e->d_name, prefix, strlen(prefix)) == 0) n++;
  closedir(d);
  return n;
}

static int rm_entry(const char *path, const struct stat *st, int flag, struct FTW *ftw) {
  (void)st;
  (void)flag;
  (void)ftw;
  return remove(path);
}

static int setup_dir(void **state) {
  (void)state;
  snprintf(tmpdir, sizeof tmpdir, "/tmp/ctba_out_test_XXXXXX");
  return mkdtemp(tmpdir) ? 0 : -1;
}

static int teardown_dir(void **state) {
  (void)state;
  return nftw(tmpdir, rm_entry, 16, FTW_DEPTH | FTW_PHYS);
}

static ctba_table *small_table(void) {
  ctba_table *t = ctba_table_new();
  static const double rows[3][3] = {{0.0, 1.5, 1.0}, {0.1, NAN, 0.0}, {1e-10, -2.25, 3.0}};
  int i;
  assert_non_null(t);
  assert_int_equal(ctba_table_add_column(t, "t", "s"), 0);
  assert_int_equal(ctba_table_add_column(t, "yaw_rate", "deg/s"), 0);
  assert_int_equal(ctba_table_add_column(t, "gear", NULL), 0);
  for (i = 0; i < 3; i++) assert_int_equal(ctba_table_append_row(t, rows[i]), 0);
  return t;
}

/* ---- files and tables ---------------------------------------------------------------------- */

static void test_csv_exact(void **state) {
  ctba_table *t = small_table();
  char err[256] = "";
  char *text;
  (void)state;
  assert_int_equal(ctba_table_write_csv(t, tpath("small.csv"), err, sizeof err), 0);
  text = slurp(tpath("small.csv"), NULL);
  assert_non_null(text);
  assert_string_equal(text, "t [s],yaw_rate [deg/s],gear\n"
                            "0,1.5,1\n"
                            "0.1,NaN,0\n"
                            "1e-10,-2.25,3\n");
  free(text);
  assert_int_equal(count_prefix(tmpdir, ".small.csv."), 0);

  /* accessors, fixed columns, duplicate names */
  assert_int_equal(ctba_table_nrows(t), 3);
  assert_int_equal(ctba_table_ncols(t), 3);
  assert_int_equal(ctba_table_find(t, "yaw_rate"), 1);
  assert_int_equal(ctba_table_find(t, "nope"), -1);
  assert_string_equal(ctba_table_unit(t, 2), "");
  assert_true(ctba_table_column(t, 2)[2] == 3.0);
  assert_null(ctba_table_name(t, 3));
  assert_int_equal(ctba_table_add_column(t, "late", "m"), BG_ESTATE);
  ctba_table_free(&t);
  assert_null(t);
  ctba_table_free(&t);

  t = ctba_table_new();
  assert_int_equal(ctba_table_add_column(t, "a,b", "N\"m"), 0);
  assert_int_equal(ctba_table_add_column(t, "a,b", "x"), BG_ENAME);
  assert_int_equal(ctba_table_add_column(t, "", "x"), BG_ENAME);
  {
    double v = INFINITY;
    FILE *f = tmpfile();
    char buf[128] = "";
    size_t n;
    assert_int_equal(ctba_table_append_row(t, &v), 0);
    v = -INFINITY;
    assert_int_equal(ctba_table_append_row(t, &v), 0);
    assert_int_equal(ctba_table_print_csv(t, f), 0);
    rewind(f);
    n = fread(buf, 1, sizeof buf - 1, f);
    buf[n] = 0;
    fclose(f);
    assert_string_equal(buf, "\"a,b [N\"\"m]\"\nInf\n-Inf\n");
  }
  ctba_table_free(&t);
}

static void test_table_grows(void **state) {
  ctba_table *t = ctba_table_new();
  int i;
  (void)state;
  assert_int_equal(ctba_table_add_column(t, "i", ""), 0);
  assert_int_equal(ctba_table_add_column(t, "sq", ""), 0);
  for (i = 0; i < 5000; i++) {
    double row[2];
    row[0] = i;
    row[1] = (double)i * i;
    assert_int_equal(ctba_table_append_row(t, row), 0);
  }
  assert_int_equal(ctba_table_nrows(t), 5000);
  assert_true(ctba_table_column(t, 1)[4999] == 4999.0 * 4999.0);
  ctba_table_free(&t);
}

static void test_no_partial_file(void **state) {
  ctba_table *t = small_table();
  char err[256] = "";
  bg_afile *af = NULL;
  (void)state;

  /* parent directory missing */
  assert_int_equal(ctba_table_write_csv(t, tpath("missing/out.csv"), err, sizeof err), BG_EIO);
  assert_non_null(strstr(err, "missing/out.csv"));
  assert_false(exists(tpath("missing/out.csv")));

  /* parent is a regular file */
  assert_int_equal(ctba_table_write_csv(t, tpath("small_plain"), err, sizeof err), 0);
  err[0] = 0;
  assert_int_equal(ctba_table_write_csv(t, tpath("small_plain/x.csv"), err, sizeof err), BG_EIO);
  assert_true(err[0] != 0);

  /* the rename fails (the final name is a directory): the temporary must go */
  assert_int_equal(mkdir(tpath("taken.csv"), 0777), 0);
  err[0] = 0;
  assert_int_equal(ctba_table_write_csv(t, tpath("taken.csv"), err, sizeof err), BG_EIO);
  assert_non_null(strstr(err, "taken.csv"));
  assert_int_equal(count_prefix(tmpdir, ".taken.csv."), 0);
  rmdir(tpath("taken.csv"));

  /* the same for the other writers */
  assert_int_equal(ctba_table_write_mat(t, tpath("missing/out.mat"), err, sizeof err), BG_EIO);
  assert_false(exists(tpath("missing/out.mat")));
  {
    ctba_report *r = ctba_report_new("x");
    bg_json *j = bg_json_new();
    ctba_figure *f = ctba_figure_new(1, 1, NULL);
    assert_int_equal(ctba_report_write(r, tpath("missing/r.html"), err, sizeof err), BG_EIO);
    assert_int_equal(bg_json_null(j), 0);
    assert_int_equal(bg_json_write_file(j, tpath("missing/j.json"), err, sizeof err), BG_EIO);
    assert_int_equal(ctba_figure_write(f, tpath("missing/p.png"), err, sizeof err), BG_EIO);
    assert_false(exists(tpath("missing")));
    ctba_report_free(&r);
    bg_json_free(&j);
    ctba_figure_free(&f);
  }

  /* an aborted file leaves nothing, a committed one appears only at commit */
  assert_int_equal(bg_afile_open(&af, tpath("aborted.txt"), err, sizeof err), 0);
  fputs("half", bg_afile_stream(af));
  assert_false(exists(tpath("aborted.txt")));
  bg_afile_abort(&af);
  assert_null(af);
  assert_false(exists(tpath("aborted.txt")));
  assert_int_equal(count_prefix(tmpdir, ".aborted.txt."), 0);
  bg_afile_abort(&af);

  assert_int_equal(bg_afile_open(&af, tpath("done.txt"), err, sizeof err), 0);
  fputs("whole\n", bg_afile_stream(af));
  assert_false(exists(tpath("done.txt")));
  assert_int_equal(bg_afile_commit(&af, err, sizeof err), 0);
  assert_true(exists(tpath("done.txt")));
  assert_int_equal(count_prefix(tmpdir, ".done.txt."), 0);
  ctba_table_free(&t);
}

static void test_mkdir_p(void **state) {
  char err[256] = "";
  struct stat st;
  (void)state;
  assert_int_equal(bg_cli_mkdir_p(tpath("a/b//c/"), err, sizeof err), 0);
  assert_int_equal(stat(tpath("a/b/c"), &st), 0);
  assert_true(S_ISDIR(st.st_mode));
  assert_int_equal(bg_cli_mkdir_p(tpath("a/b/c"), err, sizeof err), 0);   /* exists: fine */
  assert_int_equal(ctba_table_write_csv(NULL, tpath("a/x"), err, sizeof err), BG_EARG);
  {
    FILE *f = fopen(tpath("a/file"), "w");
    fclose(f);
  }
  assert_int_equal(bg_cli_mkdir_p(tpath("a/file/d"), err, sizeof err), BG_EIO);
  assert_non_null(strstr(err, "a/file"));
  assert_int_equal(bg_cli_mkdir_p("", err, sizeof err), BG_EARG);
}

/* ---- MAT ----------------------------------------------------------------------------------- */

static void check_mat_column(mat_t *mat, const char *name, const double *expect, size_t n) {
  matvar_t *v = Mat_VarRead(mat, name);
  size_t i;
  assert_non_null(v);
  assert_int_equal(v->class_type, MAT_C_DOUBLE);
  assert_int_equal(v->rank, 2);
  assert_int_equal(v->dims[0], n);
  assert_int_equal(v->dims[1], 1);
  for (i = 0; i < n; i++) {
    double got = ((const double *)v->data)[i];
    if (isnan(expect[i]))
      assert_true(isnan(got));
    else
      assert_true(got == expect[i]);
  }
  Mat_VarFree(v);
}

static void check_mat_unit(matvar_t *units, const char *field, const char *expect) {
  matvar_t *u = Mat_VarGetStructFieldByName(units, field, 0);
  size_t len = strlen(expect), i, n;
  assert_non_null(u);
  assert_int_equal(u->class_type, MAT_C_CHAR);
  n = u->rank == 2 ? u->dims[0] * u->dims[1] : 0;
  assert_int_equal(n, len);
  for (i = 0; i < len; i++) {
    int c = u->data_type == MAT_T_UINT16 || u->data_type == MAT_T_UTF16
                ? ((const unsigned short *)u->data)[i]
                : ((const unsigned char *)u->data)[i];
    assert_int_equal(c, (unsigned char)expect[i]);
  }
}

static void test_mat_round_trip(void **state) {
  ctba_table *t = ctba_table_new();
  char err[256] = "", id[64];
  double rows[4][4];
  double col[4][4];
  mat_t *mat;
  matvar_t *units;
  int i, k;
  (void)state;
  assert_int_equal(ctba_table_add_column(t, "t", "s"), 0);
  assert_int_equal(ctba_table_add_column(t, "yaw rate", "deg/s"), 0);
  assert_int_equal(ctba_table_add_column(t, "2nd-order", ""), 0);
  assert_int_equal(ctba_table_add_column(t, "units", "m"), 0);
  for (i = 0; i < 4; i++) {
    rows[i][0] = 0.25 * i;
    rows[i][1] = sin(i) * 1e3;
    rows[i][2] = i == 2 ? NAN : 1.0 / (i + 1);
    rows[i][3] = -i;
    for (k = 0; k < 4; k++) col[k][i] = rows[i][k];
    assert_int_equal(ctba_table_append_row(t, rows[i]), 0);
  }
  assert_int_equal(ctba_table_write_mat(t, tpath("kc.mat"), err, sizeof err), 0);
  assert_int_equal(count_prefix(tmpdir, ".kc.mat."), 0);

  mat = Mat_Open(tpath("kc.mat"), MAT_ACC_RDONLY);
  assert_non_null(mat);
  assert_int_equal(Mat_GetVersion(mat), MAT_FT_MAT5);
  check_mat_column(mat, "t", col[0], 4);
  check_mat_column(mat, "yaw_rate", col[1], 4);
  check_mat_column(mat, "x2nd_order", col[2], 4);
  check_mat_column(mat, "units_2", col[3], 4);
  units = Mat_VarRead(mat, "units");
  assert_non_null(units);
  assert_int_equal(units->class_type, MAT_C_STRUCT);
  check_mat_unit(units, "t", "s");
  check_mat_unit(units, "yaw_rate", "deg/s");
  check_mat_unit(units, "x2nd_order", "");
  check_mat_unit(units, "units_2", "m");
  Mat_VarFree(units);
  Mat_Close(mat);
  ctba_table_free(&t);

  ctba_mat_identifier("_a.b", id, sizeof id);
  assert_string_equal(id, "x_a_b");
  ctba_mat_identifier("toe_deg_per_kN_with_a_very_long_name_that_goes_past_63_chars_xxxxxx",
                      id, sizeof id);
  assert_int_equal(strlen(id), 63);
}

/* ---- JSON ---------------------------------------------------------------------------------- */

static int python_json_ok(const char *path) {
  char cmd[1024];
  snprintf(cmd, sizeof cmd,
           "python3 -c 'import json,sys; json.load(open(sys.argv[1], encoding=\"utf-8\"))' '%s'",
           path);
  return system(cmd) == 0;
}

static void test_json_exact(void **state) {
  bg_json *j = bg_json_new();
  const char *text;
  (void)state;
  assert_int_equal(bg_json_begin_object(j), 0);
  assert_int_equal(bg_json_key(j, "name"), 0);
  assert_int_equal(bg_json_string(j, "a\"b\\c\n\x01"), 0);
  assert_int_equal(bg_json_key(j, "v"), 0);
  assert_int_equal(bg_json_begin_array(j), 0);
  assert_int_equal(bg_json_number(j, 1.5), 0);
  assert_int_equal(bg_json_number(j, NAN), 0);
  assert_int_equal(bg_json_begin_object(j), 0);
  assert_int_equal(bg_json_end_object(j), 0);
  assert_int_equal(bg_json_end_array(j), 0);
  assert_int_equal(bg_json_key(j, "n"), 0);
  assert_int_equal(bg_json_number_array(j, (const double[]){1, -INFINITY, 1e-12}, 3), 0);
  assert_int_equal(bg_json_key(j, "ok"), 0);
  assert_int_equal(bg_json_bool(j, 1), 0);
  assert_int_equal(bg_json_end_object(j), 0);
  assert_int_equal(bg_json_finish(j), 0);
  text = bg_json_text(j, NULL);
  assert_string_equal(text, "{\n"
                            "  \"name\": \"a\\\"b\\\\c\\n\\u0001\",\n"
                            "  \"v\": [\n"
                            "    1.5,\n"
                            "    null,\n"
                            "    {}\n"
                            "  ],\n"
                            "  \"n\": [\n"
                            "    1,\n"
                            "    null,\n"
                            "    9.9999999999999998e-13\n"   /* 17 digits: reads back as 1e-12 */
                            "  ],\n"
                            "  \"ok\": true\n"
                            "}\n");
  assert_int_equal(bg_json_null(j), BG_ESTATE);   /* after finish */
  bg_json_free(&j);
  assert_null(j);
}

static void test_json_valid(void **state) {
  bg_json *j = bg_json_new();
  char err[256] = "";
  int i;
  (void)state;
  bg_json_begin_object(j);
  bg_json_key(j, "quote\"key\\");
  bg_json_string(j, "tab\there, newline\nthere, </script>, deg \xc2\xb0, bad \xff\xfe, "
                      "cut \xe2\x82, bell \a, del \x7f");
  bg_json_key(j, "nan");
  bg_json_number(j, NAN);
  bg_json_key(j, "inf");
  bg_json_number(j, -INFINITY);
  bg_json_key(j, "tiny");
  bg_json_number(j, 1e-300);
  bg_json_key(j, "big");
  bg_json_integer(j, -9007199254740993LL);
  bg_json_key(j, "none");
  bg_json_string(j, NULL);
  bg_json_key(j, "deep");
  for (i = 0; i < 40; i++) bg_json_begin_array(j);
  bg_json_begin_object(j);
  bg_json_end_object(j);
  for (i = 0; i < 40; i++) bg_json_end_array(j);
  bg_json_key(j, "empty");
  bg_json_number_array(j, NULL, 0);
  assert_int_equal(bg_json_end_object(j), 0);
  assert_int_equal(bg_json_write_file(j, tpath("summary.json"), err, sizeof err), 0);
  assert_true(python_json_ok(tpath("summary.json")));
  bg_json_free(&j);

  /* a stream writer produces the same kind of document */
  {
    FILE *f = fopen(tpath("stream.json"), "w");
    j = bg_json_new_stream(f);
    bg_json_begin_array(j);
    bg_json_number(j, 3.0);
    bg_json_string(j, "x");
    bg_json_end_array(j);
    assert_int_equal(bg_json_finish(j), 0);
    assert_string_equal(bg_json_text(j, NULL), "");
    bg_json_free(&j);
    fclose(f);
    assert_true(python_json_ok(tpath("stream.json")));
  }
}

static void test_json_misuse(void **state) {
  bg_json *j;
  char err[256] = "";
  (void)state;
  j = bg_json_new();
  assert_int_equal(bg_json_key(j, "k"), BG_ESTATE);          /* key outside an object */
  assert_non_null(strstr(bg_json_errmsg(j), "key"));
  assert_int_equal(bg_json_begin_object(j), BG_ESTATE);      /* sticky */
  bg_json_free(&j);

  j = bg_json_new();
  bg_json_begin_object(j);
  assert_int_equal(bg_json_number(j, 1), BG_ESTATE);         /* value without key */
  bg_json_free(&j);

  j = bg_json_new();
  bg_json_begin_array(j);
  assert_int_equal(bg_json_end_object(j), BG_ESTATE);        /* mismatched end */
  bg_json_free(&j);

  j = bg_json_new();
  bg_json_begin_object(j);
  bg_json_key(j, "k");
  assert_int_equal(bg_json_end_object(j), BG_ESTATE);        /* key without value */
  bg_json_free(&j);

  j = bg_json_new();
  bg_json_number(j, 1);
  assert_int_equal(bg_json_number(j, 2), BG_ESTATE);         /* second top-level value */
  bg_json_free(&j);

  j = bg_json_new();
  bg_json_begin_array(j);
  assert_int_equal(bg_json_finish(j), BG_ESTATE);            /* unclosed */
  assert_int_equal(bg_json_write_file(j, tpath("bad.json"), err, sizeof err), BG_ESTATE);
  assert_true(err[0] != 0);
  assert_false(exists(tpath("bad.json")));
  bg_json_free(&j);

  j = bg_json_new();
  assert_int_equal(bg_json_finish(j), BG_ESTATE);            /* empty document */
  bg_json_free(&j);
}

/* ---- plots ----------------------------------------------------------------------------------- */

static void check_plot_files(const char *png, const char *svg) {
  size_t n = 0;
  char *p = slurp(png, &n);
  assert_non_null(p);
  assert_true(n > 1000);
  assert_memory_equal(p, "\x89PNG\r\n\x1a\n", 8);
  free(p);
  p = slurp(svg, &n);
  assert_non_null(p);
  assert_true(n > 100);
  assert_true(strncmp(p, "<?xml", 5) == 0 || strncmp(p, "<svg", 4) == 0);
  assert_non_null(strstr(p, "</svg>"));
  free(p);
}

static void test_plots(void **state) {
  enum { N = 200, M = 20 };
  double t[N], r[N], flat[N], tm[M], rm[M];
  char err[256] = "";
  ctba_figure *f;
  int i, round;
  (void)state;
  for (i = 0; i < N; i++) {
    t[i] = 0.02 * i;
    r[i] = t[i] < 0.5 ? 0.0 : 12.0 * (1.0 - exp(-3.0 * (t[i] - 0.5)));
    flat[i] = 3.0;
  }
  r[50] = NAN;   /* a gap in the line */
  for (i = 0; i < M; i++) {
    tm[i] = 0.2 * i;
    rm[i] = tm[i] < 0.5 ? 0.1 : 11.5 * (1.0 - exp(-3.2 * (tm[i] - 0.5)));
  }
  /* several figures in one process: each gets and releases its own PLplot stream */
  for (round = 0; round < 3; round++) {
    f = ctba_figure_new(2, 2, "Step steer # 80 km/h");
    assert_non_null(f);
    assert_int_equal(ctba_figure_panel(f, 0, "Yaw rate", "t [s]", "yaw rate [deg/s]"), 0);
    assert_int_equal(ctba_figure_line(f, 0, "Sim", t, r, N), 0);
    assert_int_equal(ctba_figure_markers(f, 0, "SPMD", tm, rm, M), 0);
    assert_int_equal(ctba_figure_panel(f, 1, "Flat", "t [s]", "steer [deg]"), 0);
    assert_int_equal(ctba_figure_line(f, 1, "constant", t, flat, N), 0);
    assert_int_equal(ctba_figure_panel(f, 2, "Empty", NULL, NULL), 0);
    assert_int_equal(ctba_figure_line(f, 3, NULL, t, r, N), 0);
    assert_int_equal(ctba_figure_line(f, 3, "zero points", t, r, 0), 0);
    assert_int_equal(ctba_figure_line(f, 4, "no such panel", t, r, N), BG_EARG);
    assert_int_equal(ctba_figure_write(f, tpath("step.png"), err, sizeof err), 0);
    assert_int_equal(ctba_figure_write(f, tpath("step.svg"), err, sizeof err), 0);
    check_plot_files(tpath("step.png"), tpath("step.svg"));
    assert_int_equal(count_prefix(tmpdir, ".step."), 0);
    ctba_figure_free(&f);
    assert_null(f);
  }
  f = ctba_figure_new(1, 1, NULL);
  assert_int_equal(ctba_figure_set_size(f, 640, 480), 0);
  assert_int_equal(ctba_figure_set_size(f, 0, 480), BG_EARG);
  assert_int_equal(ctba_figure_write(f, tpath("plot.pdf"), err, sizeof err), BG_EARG);
  assert_false(exists(tpath("plot.pdf")));
  assert_int_equal(ctba_figure_write(f, tpath("empty.png"), err, sizeof err), 0);
  ctba_figure_free(&f);
  assert_null(ctba_figure_new(0, 1, NULL));
}

/* ---- HTML -------------------------------------------------------------------------------- */

static void test_html(void **state) {
  ctba_report *r = ctba_report_new("K&C <twist beam>");
  const char *hdr[] = {"quantity", "value [deg/kN]", "ref"};
  const char *cells[] = {"a<b", "c&d", "\"q\""};
  const double vals[] = {0.123456789, NAN};
  char err[256] = "";
  char *html;
  (void)state;
  assert_non_null(r);
  assert_int_equal(ctba_report_section(r, "Compliance & <steer>"), 0);
  assert_int_equal(ctba_report_paragraph(r, "x < y & z > w"), 0);
  assert_int_equal(ctba_report_table_row(r, cells), BG_ESTATE);   /* no table open */
  assert_int_equal(ctba_report_table_begin(r, "Lateral force", 3, hdr), 0);
  assert_int_equal(ctba_report_table_row(r, cells), 0);
  assert_int_equal(ctba_report_table_row_values(r, "toe", vals), 0);
  assert_int_equal(ctba_report_table_end(r), 0);
  assert_int_equal(ctba_report_image(r, "step steer.png", "Step <steer>"), 0);
  assert_int_equal(ctba_report_link(r, "data file.csv", NULL), 0);
  assert_int_equal(ctba_report_link(r, "kc.mat", "MAT & data"), 0);
  assert_int_equal(ctba_report_write(r, tpath("report.html"), err, sizeof err), 0);
  ctba_report_free(&r);
  assert_null(r);

  html = slurp(tpath("report.html"), NULL);
  assert_non_null(html);
  assert_true(strncmp(html, "<!DOCTYPE html>", 15) == 0);
  assert_non_null(strstr(html, "<title>K&amp;C &lt;twist beam&gt;</title>"));
  assert_non_null(strstr(html, "<h2>Compliance &amp; &lt;steer&gt;</h2>"));
  assert_non_null(strstr(html, "<p>x &lt; y &amp; z &gt; w</p>"));
  assert_non_null(strstr(html, "<td>a&lt;b</td><td>c&amp;d</td><td>&quot;q&quot;</td>"));
  assert_non_null(strstr(html, "<td class=\"num\">0.123457</td><td class=\"num\">NaN</td>"));
  assert_non_null(strstr(html, "<img src=\"step%20steer.png\" alt=\"Step &lt;steer&gt;\">"));
  assert_non_null(strstr(html, "<a href=\"data%20file.csv\">data file.csv</a>"));
  assert_non_null(strstr(html, "<a href=\"kc.mat\">MAT &amp; data</a>"));
  assert_null(strstr(html, "<twist"));
  assert_null(strstr(html, "<steer"));
  assert_null(strstr(html, "http"));          /* self-contained */
  assert_non_null(strstr(html, "</ul>\n</body>\n</html>\n"));
  free(html);
}

/* ---- progress ---------------------------------------------------------------------------- */

static void test_progress(void **state) {
  ctba_progress p;
  FILE *f = tmpfile();
  int master, slave;
  char buf[512];
  ssize_t n;
  (void)state;
  /* not a terminal: nothing at all */
  ctba_progress_begin(&p, f, "step-steer");
  ctba_progress_update(&p, 0.42);
  ctba_progress_end(&p);
  assert_int_equal(ftell(f), 0);
  fclose(f);

  /* a terminal: the bar */
  master = posix_openpt(O_RDWR | O_NOCTTY);
  if (master < 0 || grantpt(master) != 0 || unlockpt(master) != 0) {
    if (master >= 0) close(master);
    skip();
  }
  slave = open(ptsname(master), O_RDWR | O_NOCTTY);
  assert_true(slave >= 0);
  f = fdopen(slave, "w");
  ctba_progress_begin(&p, f, "step-steer");
  ctba_progress_update(&p, 0.42);
  ctba_progress_update(&p, 0.421);   /* same percentage: not redrawn */
  ctba_progress_end(&p);
  /* the terminal may deliver the text in pieces: read until the final newline (1 s at most) */
  n = 0;
  while ((size_t)n < sizeof buf - 1) {
    struct pollfd pf = {master, POLLIN, 0};
    if (poll(&pf, 1, 1000) <= 0) break;
    ssize_t r = read(master, buf + n, sizeof buf - 1 - (size_t)n);
    if (r <= 0) break;
    n += r;
    buf[n] = 0;
    if (strstr(buf, "] 100% step-steer") && buf[n - 1] == '\n') break;
  }
  assert_true(n > 0);
  buf[n] = 0;
  assert_non_null(strstr(buf, "\r[########............]  42% step-steer"));
  assert_non_null(strstr(buf, "] 100% step-steer"));
  assert_null(strstr(strstr(buf, " 42%") + 4, " 42%"));
  assert_true(buf[n - 1] == '\n');
  fclose(f);
  close(master);
}

/* ---- out of memory ------------------------------------------------------------------------ */

static int oom_round(void) {
  ctba_table *t = NULL;
  bg_json *j = NULL;
  ctba_report *r = NULL;
  ctba_figure *f = NULL;
  double row[2] = {1.0, 2.0};
  const char *hdr[] = {"a", "b"};
  char err[256];
  int rc = BG_ENOMEM, i;
  if (!(t = ctba_table_new())) goto out;
  if (ctba_table_add_column(t, "t", "s") || ctba_table_add_column(t, "y", "m")) goto out;
  for (i = 0; i < 100; i++)
    if (ctba_table_append_row(t, row)) goto out;
  if ((rc = ctba_table_write_csv(t, tpath("oom.csv"), err, sizeof err))) goto out;
  if ((rc = ctba_table_write_mat(t, tpath("oom.mat"), err, sizeof err))) goto out;
  rc = BG_ENOMEM;
  if (!(j = bg_json_new())) goto out;
  bg_json_begin_object(j);
  for (i = 0; i < 30; i++) {
    bg_json_key(j, "s");
    bg_json_string(j, "a fairly long string to make the buffer grow a few times over");
    bg_json_key(j, "k");
    bg_json_begin_object(j);
  }
  for (i = 0; i < 30; i++) bg_json_end_object(j);
  bg_json_end_object(j);
  if ((rc = bg_json_write_file(j, tpath("oom.json"), err, sizeof err))) goto out;
  rc = BG_ENOMEM;
  if (!(r = ctba_report_new("oom"))) goto out;
  ctba_report_section(r, "s");
  ctba_report_table_begin(r, NULL, 2, hdr);
  for (i = 0; i < 30; i++) ctba_report_table_row_values(r, "row", row);
  if ((rc = ctba_report_write(r, tpath("oom.html"), err, sizeof err))) goto out;
  rc = BG_ENOMEM;
  if (!(f = ctba_figure_new(1, 2, "t"))) goto out;
  if (ctba_figure_panel(f, 1, "p", "x", "y")) goto out;
  if (ctba_figure_line(f, 1, "l", row, row, 2)) goto out;
  rc = BG_OK;
out:
  ctba_table_free(&t);
  bg_json_free(&j);
  ctba_report_free(&r);
  ctba_figure_free(&f);
  return rc;
}

static void test_oom_loop(void **state) {
  long n;
  int rc = BG_ENOMEM;
  (void)state;
  for (n = 1; n < 2000 && rc != BG_OK; n++) {
    bg_mem_fail_after(n);
    rc = oom_round();
    bg_mem_fail_after(0);
    assert_true(rc == BG_OK || rc == BG_ENOMEM);
    assert_int_equal(count_prefix(tmpdir, ".oom."), 0);
  }
  assert_int_equal(rc, BG_OK);
  assert_true(n > 10);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_csv_exact),      cmocka_unit_test(test_table_grows),
      cmocka_unit_test(test_no_partial_file), cmocka_unit_test(test_mkdir_p),
      cmocka_unit_test(test_mat_round_trip), cmocka_unit_test(test_json_exact),
      cmocka_unit_test(test_json_valid),     cmocka_unit_test(test_json_misuse),
      cmocka_unit_test(test_plots),          cmocka_unit_test(test_html),
      cmocka_unit_test(test_progress),       cmocka_unit_test(test_oom_loop),
  };
  return cmocka_run_group_tests(tests, setup_dir, teardown_dir);
}
