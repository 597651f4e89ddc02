/*
** test_cli.c -- the command-line support layer (include/bg_cli.h): assignments and their units,
** output files that appear whole or not at all, the line reader, CSV cells, paths and the
** closest-name suggestion.  Expected values are the definitions in bg_cli.h (columns counted by
** hand in the strings below), never the program's own earlier output.
*/
#include <stdarg.h>
#include <stddef.h>
#include <setjmp.h>
#include <stdint.h>
#include <cmocka.h>

#include <dirent.h>
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "bg_cli.h"

static char tmpdir[64];

static const char *tpath(const char *name) {
  static char buf[4][256];
  static int k;
  k = (k + 1) % 4;
  snprintf(buf[k], sizeof buf[k], "%s/%s", tmpdir, name);
  return buf[k];
}

/* Files in tmpdir whose name starts with a dot: the temporaries of bg_afile. */
static int count_hidden(void) {
  DIR *d = opendir(tmpdir);
  struct dirent *e;
  int n = 0;
  assert_non_null(d);
  while ((e = readdir(d)))
    if (e->d_name[0] == '.' && strcmp(e->d_name, ".") && strcmp(e->d_name, "..")) n++;
  closedir(d);
  return n;
}

/* ---- assignments ---------------------------------------------------------------------------- */

static void test_assign_parse(void **state) {
  (void)state;
  bg_assign a;
  char err[256];
  assert_int_equal(bg_assign_parse("  k_s = 16 kN/m  # spring", "f", 3, &a, NULL, NULL, err, sizeof err), 1);
  assert_string_equal(a.name, "k_s");
  assert_int_equal(a.name_col, 3);
  assert_true(a.value == 16);
  assert_int_equal(a.value_col, 9);
  assert_string_equal(a.unit, "kN/m");
  assert_int_equal(a.unit_col, 12);
  assert_int_equal(bg_assign_parse("m=1.5e3kg", "--set", 1, &a, NULL, NULL, err, sizeof err), 1);
  assert_true(a.value == 1500);
  assert_string_equal(a.unit, "kg");
  assert_int_equal(bg_assign_parse("   # only a comment", "f", 1, &a, NULL, NULL, err, sizeof err), 0);
  /* hex, inf and a missing '=' are refused, at the column of the token */
  assert_int_equal(bg_assign_parse("x=0x10", "--set", 1, &a, NULL, NULL, err, sizeof err), BG_ESYNTAX);
  assert_string_equal(err, "--set:1:3: error: bad number '0x10' for 'x'");
  assert_int_equal(bg_assign_parse("x=inf", "--set", 1, &a, NULL, NULL, err, sizeof err), BG_ESYNTAX);
  assert_int_equal(bg_assign_parse("x 3", "p.txt", 7, &a, NULL, NULL, err, sizeof err), BG_ESYNTAX);
  assert_string_equal(err, "p.txt:7:3: error: missing '=' after 'x' near '3'");
}

static int reject_all(void *ud, const bg_assign *a, char *err, size_t errlen) {
  (void)ud;
  return bg_cli_err_at(err, errlen, BG_ENAME, "--set", 1, a->name_col, "no '%s'", a->name);
}

static void test_assign_name_first(void **state) {
  (void)state;
  bg_assign a;
  char err[256];
  /* the name is checked before the rest: an unknown name is the error, not the missing '=' */
  assert_int_equal(bg_assign_parse("zz 3", "--set", 1, &a, reject_all, NULL, err, sizeof err), BG_ENAME);
  assert_string_equal(err, "--set:1:1: error: no 'zz'");
}

static void test_assign_units(void **state) {
  (void)state;
  bg_units *u;
  bg_assign a;
  char err[256];
  double si;
  assert_int_equal(bg_units_new(&u, err, sizeof err), 0);
  assert_int_equal(bg_assign_parse("V=3kg", "--set", 1, &a, NULL, NULL, err, sizeof err), 1);
  assert_int_equal(bg_assign_si(u, &a, "V", &si, err, sizeof err), BG_EUNIT);   /* kilograms are not volts */
  assert_int_equal(bg_assign_si(u, &a, "", &si, err, sizeof err), 0);           /* no declared unit: any */
  assert_true(si == 3);
  assert_int_equal(bg_assign_parse("V=3000mV", "--set", 1, &a, NULL, NULL, err, sizeof err), 1);
  assert_int_equal(bg_assign_si(u, &a, "V", &si, err, sizeof err), 0);
  assert_true(si > 3 - 1e-12 && si < 3 + 1e-12);                                /* 3000 mV = 3 V */
  assert_int_equal(bg_assign_parse("k=16 kN/m", "--set", 1, &a, NULL, NULL, err, sizeof err), 1);
  assert_int_equal(bg_assign_si(u, &a, "kN/m", &si, err, sizeof err), 0);       /* declared in kN/m: SI out */
  assert_true(si > 16000 - 1e-9 && si < 16000 + 1e-9);
  assert_int_equal(bg_assign_parse("k=16", "--set", 1, &a, NULL, NULL, err, sizeof err), 1);
  assert_int_equal(bg_assign_si(u, &a, "kN/m", &si, err, sizeof err), 0);       /* no unit: SI as given */
  assert_true(si == 16);
  bg_units_free(&u);
  assert_null(u);
}

/* ---- output files -------------------------------------------------------------------------- */

static void test_afile(void **state) {
  (void)state;
  bg_afile *af;
  char err[256];
  /* committed: the file appears whole, no temporary */
  assert_int_equal(bg_afile_open(&af, tpath("a.txt"), err, sizeof err), 0);
  fputs("hello\n", bg_afile_stream(af));
  assert_int_equal(access(tpath("a.txt"), F_OK), -1);   /* not there until commit */
  assert_int_equal(bg_afile_commit(&af, err, sizeof err), 0);
  assert_null(af);
  assert_int_equal(access(tpath("a.txt"), F_OK), 0);
  /* aborted: nothing */
  assert_int_equal(bg_afile_open(&af, tpath("b.txt"), err, sizeof err), 0);
  fputs("half", bg_afile_stream(af));
  bg_afile_abort(&af);
  assert_int_equal(access(tpath("b.txt"), F_OK), -1);
  assert_int_equal(count_hidden(), 0);
  /* a symbolic link, a folder: refused, left as they are */
  assert_int_equal(symlink(tpath("a.txt"), tpath("link.txt")), 0);
  assert_int_equal(bg_afile_open(&af, tpath("link.txt"), err, sizeof err), BG_EIO);
  assert_non_null(strstr(err, "symbolic link"));
  assert_int_equal(mkdir(tpath("dir"), 0777), 0);
  assert_int_equal(bg_afile_open(&af, tpath("dir"), err, sizeof err), BG_EIO);
  assert_non_null(strstr(err, "directory"));
  /* a folder that does not exist: refused, nothing created */
  assert_int_equal(bg_afile_open(&af, tpath("missing/x.txt"), err, sizeof err), BG_EIO);
  assert_null(af);
  assert_int_equal(count_hidden(), 0);
}

/* ---- lines and cells --------------------------------------------------------------------- */

static void test_lines(void **state) {
  (void)state;
  enum { LONG = 100000 };
  FILE *f = fopen(tpath("l.csv"), "w");
  assert_non_null(f);
  fputs("first\r\n", f);
  for (int i = 0; i < LONG; i++) fputc('a' + i % 26, f);
  fputs("\nlast", f);   /* no newline at the end */
  fclose(f);
  bg_lines *r;
  char err[256];
  const char *line;
  size_t len;
  assert_int_equal(bg_lines_open(&r, tpath("l.csv"), err, sizeof err), 0);
  assert_int_equal(bg_lines_next(r, &line, &len, err, sizeof err), 1);
  assert_string_equal(line, "first");   /* "\r\n" cut */
  assert_int_equal(bg_lines_next(r, &line, &len, err, sizeof err), 1);
  assert_int_equal(len, LONG);          /* a 100 000-byte line, whole */
  assert_int_equal(line[LONG - 1], 'a' + (LONG - 1) % 26);
  assert_int_equal(bg_lines_number(r), 2);
  assert_int_equal(bg_lines_next(r, &line, &len, err, sizeof err), 1);
  assert_string_equal(line, "last");
  assert_int_equal(bg_lines_next(r, &line, &len, err, sizeof err), 0);
  bg_lines_close(&r);
  assert_null(r);
  /* a NUL byte is an error at its column */
  f = fopen(tpath("nul.csv"), "w");
  fwrite("ab\0c\n", 1, 5, f);
  fclose(f);
  assert_int_equal(bg_lines_open(&r, tpath("nul.csv"), err, sizeof err), 0);
  assert_int_equal(bg_lines_next(r, &line, &len, err, sizeof err), BG_ESYNTAX);
  assert_non_null(strstr(err, "nul.csv:1:3: error: NUL character"));
  bg_lines_close(&r);
  assert_int_equal(bg_lines_open(&r, tpath("none.csv"), err, sizeof err), BG_EIO);
  assert_null(r);
}

static void test_csv_split(void **state) {
  (void)state;
  const char *beg[4], *end[4];
  const char *line = " a , b,,c d ,e";
  int n = bg_csv_split(line, ',', 4, beg, end);
  assert_int_equal(n, 5);   /* more cells than room: counted all the same */
  assert_int_equal(end[0] - beg[0], 1);
  assert_int_equal(*beg[0], 'a');
  assert_int_equal(end[2] - beg[2], 0);   /* empty cell */
  assert_int_equal(end[3] - beg[3], 3);   /* "c d", blanks inside kept */
}

/* ---- paths, names ------------------------------------------------------------------------ */

static void test_paths_and_names(void **state) {
  (void)state;
  char out[64];
  assert_int_equal(bg_cli_dirlen("dir/sub/f.scn"), 8);
  assert_int_equal(bg_cli_dirlen("f.scn"), 0);
  assert_int_equal(bg_cli_path_beside(out, sizeof out, "dir/f.scn", "s.csv"), 0);
  assert_string_equal(out, "dir/s.csv");
  assert_int_equal(bg_cli_path_beside(out, sizeof out, "dir/f.scn", "/abs/s.csv"), 0);
  assert_string_equal(out, "/abs/s.csv");
  assert_int_equal(bg_cli_path_beside(out, 4, "dir/f.scn", "s.csv"), BG_EARG);
  static const char *const cmds[] = {"check", "equations", "simulate", "modes"};
  assert_string_equal(bg_cli_closest("simulat", cmds, 4), "simulate");
  assert_string_equal(bg_cli_closest("CHEK", cmds, 4), "check");   /* case-insensitive */
  assert_null(bg_cli_closest("frobnicate", cmds, 4));
  char err[64];
  assert_int_equal(bg_cli_err_at(err, sizeof err, BG_EIO, "f", 0, 0, "x %d", 1), BG_EIO);
  assert_string_equal(err, "f: error: x 1");
  assert_int_equal(bg_cli_err_at(err, sizeof err, BG_EIO, NULL, 0, 0, "y"), BG_EIO);
  assert_string_equal(err, "error: y");
}

static int setup(void **state) {
  (void)state;
  snprintf(tmpdir, sizeof tmpdir, "/tmp/test_cli.XXXXXX");
  return mkdtemp(tmpdir) ? 0 : -1;
}

static int teardown(void **state) {
  char cmd[128];
  (void)state;
  snprintf(cmd, sizeof cmd, "rm -rf '%s'", tmpdir);
  return system(cmd) == 0 ? 0 : -1;
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_assign_parse), cmocka_unit_test(test_assign_name_first),
      cmocka_unit_test(test_assign_units), cmocka_unit_test(test_afile),
      cmocka_unit_test(test_lines),        cmocka_unit_test(test_csv_split),
      cmocka_unit_test(test_paths_and_names),
  };
  return cmocka_run_group_tests(tests, setup, teardown);
}
