/*
** test_serve.c -- `ctba serve` as a client sees it: the program is started on a free port
** (--port 0, the URL read from its first line), spoken to over plain sockets, and stopped with
** SIGTERM at the end, when it must exit 0 (under the sanitizer build that also means LeakSanitizer
** found no leak in the server).
**
** Every analysis is checked against the command line: the same design given to `ctba kc`,
** `ctba step-steer`, `ctba modes` with --set and --json gives the same members, numbers equal
** to the equilibrium solver's tolerance.  The parameter catalogue is checked against unit
** conversions worked by hand, the parameter file the server writes against `ctba params` reading
** it back.  Then what a server must survive: malformed JSON, wrong types, unknown names, bad
** values (4xx naming the field), bodies over the limit (413), a client that stops sending
** (closed by the server: the test waits for the close, it does not time it), 100 clients at
** once whose answers must equal those given one at a time; and the server still answers.
*/
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <cmocka.h>

#include <arpa/inet.h>
#include <errno.h>
#include <jansson.h>
#include <math.h>
#include <netinet/in.h>
#include <pthread.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/time.h>
#include <sys/wait.h>
#include <unistd.h>

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

static pid_t server;
static int port;
static FILE *server_out;

/* ---- a minimal HTTP client ------------------------------------------------------------------ */

typedef struct {
  int status;
  char *head, *body;   /* head: status line and headers; body: NUL-terminated */
  size_t len;
} resp;

static void resp_free(resp *r) {
  free(r->head);
  r->head = r->body = NULL;
}

static int connect_server(void) {
  int s = socket(AF_INET, SOCK_STREAM, 0);
  assert_true(s >= 0);
  /* a guard against a hung server, not a measurement: the test fails instead of hanging */
  struct timeval tv = {120, 0};
  setsockopt(s, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  setsockopt(s, SOL_SOCKET, SO_SNDTIMEO, &tv, sizeof tv);
  struct sockaddr_in a;
  memset(&a, 0, sizeof a);
  a.sin_family = AF_INET;
  a.sin_port = htons((unsigned short)port);
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (connect(s, (struct sockaddr *)&a, sizeof a)) {
    close(s);
    return -1;
  }
  return s;
}

static int send_all(int s, const void *p, size_t n) {
  const char *c = p;
  while (n) {
    ssize_t k = send(s, c, n, MSG_NOSIGNAL);
    if (k <= 0) return -1;
    c += k;
    n -= (size_t)k;
  }
  return 0;
}

/* Everything until the server closes; 0 with *r filled, -1 on a socket error. */
static int read_resp(int s, resp *r) {
  size_t cap = 65536, len = 0;
  char *buf = malloc(cap);
  ssize_t k;
  memset(r, 0, sizeof *r);
  while ((k = recv(s, buf + len, cap - len - 1, 0)) > 0) {
    len += (size_t)k;
    if (cap - len < 4096) buf = realloc(buf, cap *= 2);
  }
  buf[len] = 0;
  char *sep = strstr(buf, "\r\n\r\n");
  if (k < 0 && !sep) {
    free(buf);
    return -1;
  }
  r->head = buf;
  if (sscanf(buf, "HTTP/1.%*d %d", &r->status) != 1) r->status = -1;
  r->body = sep ? sep + 4 : buf + len;
  r->len = (size_t)(buf + len - r->body);
  if (sep) *sep = 0;
  return 0;
}

static resp http(const char *method, const char *path, const char *body) {
  resp r;
  int s = connect_server();
  assert_true(s >= 0);
  char head[512];
  size_t n = body ? strlen(body) : 0;
  snprintf(head, sizeof head,
           "%s %s HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\nContent-Type: application/json\r\n"
           "Content-Length: %zu\r\n\r\n",
           method, path, n);
  assert_int_equal(send_all(s, head, strlen(head)), 0);
  if (n) assert_int_equal(send_all(s, body, n), 0);
  assert_int_equal(read_resp(s, &r), 0);
  close(s);
  return r;
}

static json_t *json_of(const resp *r) {
  json_error_t e;
  json_t *j = json_loadb(r->body, r->len, 0, &e);
  if (!j) fail_msg("not JSON (%s): %.300s", e.text, r->body);
  return j;
}

/* A POST /api/run: the status and the parsed answer. */
static json_t *run(const char *body, int *status) {
  resp r = http("POST", "/api/run", body);
  *status = r.status;
  json_t *j = json_of(&r);
  resp_free(&r);
  return j;
}

/* ---- the command line ---------------------------------------------------------------------- */

#define OUT_DIR "serve_test_out"

static json_t *cli_json(const char *args) {
  char cmd[2048];
  snprintf(cmd, sizeof cmd, "%s %s --json --out " OUT_DIR " 2>/dev/null", CTBA_EXE, args);
  FILE *p = popen(cmd, "r");
  assert_non_null(p);
  json_error_t e;
  json_t *j = json_loadf(p, 0, &e);
  assert_int_equal(pclose(p), 0);
  if (!j) fail_msg("%s: not JSON (%s)", cmd, e.text);
  return j;
}

/* a and b agree: the same keys (but those in skip), arrays of the same length, equal strings and
** booleans, numbers within rtol relative (or 1e-12 absolute, for values that are zero up to
** round-off). */
static void same_json(json_t *a, json_t *b, const char *path, double rtol, const char *const *skip) {
  char sub[512];
  if (json_is_number(a) && json_is_number(b)) {
    double x = json_number_value(a), y = json_number_value(b);
    if (!(fabs(x - y) <= rtol * fmax(fabs(x), fabs(y)) + 1e-12)) fail_msg("%s: %.17g != %.17g", path, x, y);
    return;
  }
  if (json_typeof(a) != json_typeof(b)) fail_msg("%s: different JSON types", path);
  if (json_is_object(a)) {
    const char *k;
    json_t *v;
    json_object_foreach(a, k, v) {
      int skipped = 0;
      for (int i = 0; skip && skip[i]; i++) skipped |= !strcmp(skip[i], k);
      if (skipped) continue;
      snprintf(sub, sizeof sub, "%s.%s", path, k);
      json_t *w = json_object_get(b, k);
      if (!w) fail_msg("%s: missing in the second", sub);
      same_json(v, w, sub, rtol, skip);
    }
    json_object_foreach(b, k, v) {
      int skipped = 0;
      for (int i = 0; skip && skip[i]; i++) skipped |= !strcmp(skip[i], k);
      if (!skipped && !json_object_get(a, k)) fail_msg("%s.%s: missing in the first", path, k);
    }
  } else if (json_is_array(a)) {
    if (json_array_size(a) != json_array_size(b)) fail_msg("%s: arrays of %zu and %zu", path, json_array_size(a), json_array_size(b));
    for (size_t i = 0; i < json_array_size(a); i++) {
      snprintf(sub, sizeof sub, "%s[%zu]", path, i);
      same_json(json_array_get(a, i), json_array_get(b, i), sub, rtol, skip);
    }
  } else if (json_is_string(a)) {
    if (strcmp(json_string_value(a), json_string_value(b)))
      fail_msg("%s: '%s' != '%s'", path, json_string_value(a), json_string_value(b));
  } else if (!json_equal(a, b)) {
    fail_msg("%s: different values", path);
  }
}

/* The server reuses compiled compositions and the equilibrium solver's cache between designs;
** the command line compiles afresh.  Both converge each solve to the solver's tolerance (max
** residual 1e-9), so results may differ in round-off only: 1e-9 relative is far above that and
** far below any change a parameter makes. */
#define RTOL 1e-9

/* ---- the server ---------------------------------------------------------------------------- */

static int start(void **state) {
  (void)state;
  int fd[2];
  signal(SIGPIPE, SIG_IGN);
  mkdir(OUT_DIR, 0777);
  if (pipe(fd)) return -1;
  server = fork();
  if (server < 0) return -1;
  if (server == 0) {
    dup2(fd[1], 1);
    close(fd[0]);
    close(fd[1]);
    if (!freopen("serve_test_server.log", "w", stderr)) _exit(127);
    execl(CTBA_EXE, "ctba", "serve", "--port", "0", "--threads", "2", "--timeout", "2", (char *)NULL);
    _exit(127);
  }
  close(fd[1]);
  server_out = fdopen(fd[0], "r");
  char line[256];
  if (!server_out || !fgets(line, sizeof line, server_out)) return -1;
  const char *u = strstr(line, "http://127.0.0.1:");
  if (!u || sscanf(u, "http://127.0.0.1:%d/", &port) != 1) return -1;
  return 0;
}

static int stop(void **state) {
  (void)state;
  int st = 0;
  kill(server, SIGTERM);
  if (waitpid(server, &st, 0) != server) return -1;
  fclose(server_out);
  /* a clean stop frees everything: under the sanitizer build a leak makes this non-zero */
  if (!WIFEXITED(st) || WEXITSTATUS(st) != 0) {
    fprintf(stderr, "the server did not stop cleanly (status %d); see serve_test_server.log\n", st);
    return -1;
  }
  return 0;
}

/* ---- tests --------------------------------------------------------------------------------- */

static json_t *find_param(json_t *cat, const char *name) {
  size_t i;
  json_t *p;
  json_array_foreach(json_object_get(cat, "params"), i, p) if (!strcmp(json_string_value(json_object_get(p, "name")), name)) return p;
  return NULL;
}

/* The catalogue: every parameter, units and display factors as converted by hand. */
static void test_catalogue(void **state) {
  (void)state;
  resp r = http("GET", "/api/params", NULL);
  assert_int_equal(r.status, 200);
  assert_non_null(strstr(r.head, "application/json"));
  json_t *cat = json_of(&r);
  resp_free(&r);
  json_t *k = find_param(cat, "k_ty"), *e = find_param(cat, "EI_s"), *l = find_param(cat, "L_T"), *th = find_param(cat, "theta_0");
  assert_non_null(k);
  assert_non_null(e);
  assert_string_equal(json_string_value(json_object_get(k, "unit")), "N m/rad");
  assert_string_equal(json_string_value(json_object_get(k, "display_unit")), "N m/deg");
  /* 1 N m/rad = pi/180 N m/deg; 1 N m^2 = 1e-3 kN m^2; 1 m = 1000 mm; 1 rad = 180/pi deg (1e-12: conversion round-off) */
  assert_true(fabs(json_number_value(json_object_get(k, "display_per_si")) - M_PI / 180) < 1e-12);
  assert_true(fabs(json_number_value(json_object_get(e, "display_per_si")) - 1e-3) < 1e-15);
  assert_true(fabs(json_number_value(json_object_get(l, "display_per_si")) - 1e3) < 1e-9);
  assert_true(fabs(json_number_value(json_object_get(th, "display_per_si")) - 180 / M_PI) < 1e-9);
  /* each slider spans the default design, in the display unit */
  size_t i;
  json_t *p;
  int nslider = 0;
  json_array_foreach(json_object_get(cat, "params"), i, p) {
    json_t *sl = json_object_get(p, "slider");
    if (!json_is_object(sl)) continue;
    nslider++;
    double v = json_number_value(json_object_get(p, "value")) * json_number_value(json_object_get(p, "display_per_si"));
    double lo = json_number_value(json_object_get(sl, "min")), hi = json_number_value(json_object_get(sl, "max"));
    if (!(v >= lo && v <= hi)) fail_msg("%s: default %g outside the slider [%g, %g]", json_string_value(json_object_get(p, "name")), v, lo, hi);
  }
  assert_true(nslider >= 20);
  /* the typical ranges are those of docs/kc.md */
  json_array_foreach(json_object_get(cat, "kc_metrics"), i, p) {
    if (strcmp(json_string_value(json_object_get(p, "key")), "roll.roll_steer_deg_per_deg")) continue;
    json_t *t = json_object_get(p, "typical");
    assert_true(fabs(json_number_value(json_array_get(t, 0)) - 0.03) < 1e-15);
    assert_true(fabs(json_number_value(json_array_get(t, 1)) - 0.10) < 1e-15);
  }
  json_decref(cat);
}

/* Every analysis, one request, against the three commands with the same design. */
static void test_analyses_vs_cli(void **state) {
  (void)state;
  int st;
  json_t *a = run("{\"params\": {\"k_ty\": \"2000 N m/deg\", \"EI_s\": \"30 kN m^2\", \"k_sr\": 25000},"
                  " \"analyses\": [\"kc\", \"step-steer\", \"modes\"],"
                  " \"options\": {\"step-steer\": {\"speed_kph\": 80, \"steer_deg\": 2}, \"modes\": {\"speed_kph\": 100}}}",
                  &st);
  assert_int_equal(st, 200);
  const char *set = "--set 'k_ty=2000 N m/deg' --set 'EI_s=30 kN m^2' --set k_sr=25000";
  char args[512];
  snprintf(args, sizeof args, "kc %s", set);
  json_t *kc = cli_json(args);
  static const char *const kc_skip[] = {"curves", "metric_list", NULL};
  same_json(json_object_get(a, "kc"), kc, "kc", RTOL, kc_skip);
  snprintf(args, sizeof args, "step-steer --speed 80 --steer 2 %s", set);
  json_t *ss = cli_json(args);
  static const char *const ss_skip[] = {"curves", "metric_list", "out_dir", "files", NULL};
  same_json(json_object_get(a, "step_steer"), ss, "step_steer", RTOL, ss_skip);
  snprintf(args, sizeof args, "modes --speed 100 %s", set);
  json_t *md = cli_json(args);
  same_json(json_object_get(a, "modes"), md, "modes", RTOL, NULL);
  /* the design echoed: the overrides in SI (2000 N m/deg = 2000 * 180/pi N m/rad) */
  json_t *given = json_object_get(json_object_get(a, "design"), "given");
  assert_true(fabs(json_number_value(json_object_get(given, "k_ty")) - 2000 * 180 / M_PI) < 1e-9 * 2000 * 180 / M_PI);
  assert_true(fabs(json_number_value(json_object_get(given, "EI_s")) - 30000) < 1e-9);
  json_decref(kc);
  json_decref(ss);
  json_decref(md);
  json_decref(a);
}

/* One analysis per request, the default design: the same as the commands with no --set; the
** K&C curves equal the CSV the command writes (9 significant digits there). */
static void test_each_analysis_vs_cli(void **state) {
  (void)state;
  int st;
  static const char *const skip[] = {"curves", "metric_list", "out_dir", "files", NULL};
  json_t *a = run("{\"analyses\": [\"kc\"]}", &st);
  assert_int_equal(st, 200);
  assert_null(json_object_get(a, "step_steer"));
  assert_null(json_object_get(a, "modes"));
  json_t *c = cli_json("kc");
  same_json(json_object_get(a, "kc"), c, "kc", RTOL, skip);
  json_decref(c);
  FILE *f = fopen(OUT_DIR "/kc_roll.csv", "r");
  assert_non_null(f);
  json_t *roll = json_object_get(json_object_get(json_object_get(a, "kc"), "curves"), "roll");
  json_t *cols = json_object_get(roll, "columns"), *data = json_object_get(roll, "data");
  char line[8192];
  assert_non_null(fgets(line, sizeof line, f));   /* header: "roll [deg],toe_l [deg],..." */
  assert_int_equal(strncmp(line, "roll [deg],toe_l [deg]", 22), 0);
  assert_string_equal(json_string_value(json_array_get(cols, 1)), "toe_l");
  size_t row = 0;
  while (fgets(line, sizeof line, f)) {
    char *p = line;
    for (size_t k = 0; k < json_array_size(cols); k++) {
      double v = strtod(p, &p);
      double w = json_number_value(json_array_get(json_array_get(data, k), row));
      /* %.9g in the CSV: 5e-9 relative, plus 1e-12 for entries that are round-off around 0 */
      if (!(fabs(v - w) <= 5e-9 * fabs(w) + 1e-12)) fail_msg("roll curve row %zu column %zu: %.17g vs CSV %.9g", row, k, w, v);
      if (*p == ',') p++;
    }
    row++;
  }
  fclose(f);
  assert_int_equal(row, json_array_size(json_array_get(data, 0)));
  json_decref(a);

  a = run("{\"analyses\": [\"step-steer\"], \"curves\": false}", &st);
  assert_int_equal(st, 200);
  assert_null(json_object_get(json_object_get(a, "step_steer"), "curves"));
  c = cli_json("step-steer");
  same_json(json_object_get(a, "step_steer"), c, "step_steer", RTOL, skip);
  json_decref(c);
  json_decref(a);

  /* only the columns asked for, after the abscissa */
  a = run("{\"analyses\": [\"step-steer\", \"kc\"], \"curves\": [\"yaw_rate\", \"toe_r\", \"nothing\"]}", &st);
  assert_int_equal(st, 200);
  json_t *sc = json_object_get(json_object_get(json_object_get(a, "step_steer"), "curves"), "columns");
  assert_int_equal(json_array_size(sc), 2);
  assert_string_equal(json_string_value(json_array_get(sc, 0)), "t");
  assert_string_equal(json_string_value(json_array_get(sc, 1)), "yaw_rate");
  json_t *kcc = json_object_get(json_object_get(json_object_get(json_object_get(a, "kc"), "curves"), "lateral"), "columns");
  assert_int_equal(json_array_size(kcc), 2);
  assert_string_equal(json_string_value(json_array_get(kcc, 1)), "toe_r");
  json_decref(a);

  a = run("{\"analyses\": [\"modes\"]}", &st);
  assert_int_equal(st, 200);
  c = cli_json("modes");
  same_json(json_object_get(a, "modes"), c, "modes", RTOL, NULL);
  json_decref(c);
  json_decref(a);
}

typedef struct {
  const char *body;
  int status;
  const char *field;     /* NULL: no field member */
  const char *text;      /* in the message */
} bad_case;

static void test_bad_requests(void **state) {
  (void)state;
  static const bad_case cases[] = {
      {"{", 400, NULL, "malformed JSON"},
      {"", 400, NULL, "malformed JSON"},
      {"[\"kc\"]", 400, NULL, "expected a JSON object"},
      {"{\"analyses\": [\"kc\"], \"analyses\": [\"modes\"]}", 400, NULL, "duplicate"},
      {"{\"analyses\": [\"kc\"], \"parms\": {}}", 400, "parms", "did you mean 'params'"},
      {"{}", 400, "analyses", "missing"},
      {"{\"analyses\": \"kc\"}", 400, "analyses", "expected an array"},
      {"{\"analyses\": [\"kc\", 7]}", 400, "analyses[1]", "expected a string"},
      {"{\"analyses\": [\"kcc\"]}", 400, "analyses[0]", "did you mean 'kc'"},
      {"{\"analyses\": [\"kc\"], \"params\": [1]}", 400, "params", "expected an object"},
      {"{\"analyses\": [\"kc\"], \"params\": {\"k_tyy\": 1}}", 400, "params.k_tyy", "unknown parameter 'k_tyy' (did you mean 'k_ty'?)"},
      {"{\"analyses\": [\"kc\"], \"params\": {\"k_ty\": true}}", 400, "params.k_ty", "expected a number"},
      {"{\"analyses\": [\"kc\"], \"params\": {\"k_ty\": null}}", 400, "params.k_ty", "expected a number"},
      {"{\"analyses\": [\"kc\"], \"params\": {\"k_ty\": \"\"}}", 400, "params.k_ty", "empty value"},
      {"{\"analyses\": [\"kc\"], \"params\": {\"k_ty\": \"5 kg\"}}", 400, "params.k_ty", "is not a rotational stiffness"},
      {"{\"analyses\": [\"kc\"], \"params\": {\"k_ty\": \"fast\"}}", 400, "params.k_ty", "k_ty"},
      {"{\"analyses\": [\"kc\"], \"params\": {\"k_ty\": -5}}", 400, "params.k_ty", "k_ty must be positive"},
      {"{\"analyses\": [\"kc\"], \"params\": {\"k_ty\": \"1\\nk_tx = 5\"}}", 400, "params.k_ty", "control character"},
      {"{\"analyses\": [\"kc\"], \"params\": {\"k_ty=1\": 5}}", 400, "params", "is not a parameter name"},
      {"{\"analyses\": [\"kc\"], \"params\": {\"L_1\": \"0.5 m\"}}", 400, "params.L_1", "L_1 < L_T fails"},
      {"{\"analyses\": [\"kc\"], \"options\": {\"kc\": {\"steps\": 100000}}}", 400, "options.kc.steps", "integer from 2"},
      {"{\"analyses\": [\"kc\"], \"options\": {\"kc\": {\"step\": 10}}}", 400, "options.kc.step", "did you mean 'steps'"},
      {"{\"analyses\": [\"kc\"], \"options\": {\"step-steer\": {\"speed_kph\": \"fast\"}}}", 400, "options.step-steer.speed_kph", "expected a number"},
      {"{\"analyses\": [\"kc\"], \"options\": {\"step-steer\": {\"steer_deg\": 0}}}", 400, "options.step-steer.steer_deg", "must not be 0"},
      {"{\"analyses\": [\"kc\"], \"options\": {\"step-steer\": {\"t_end_s\": 0.7}}}", 400, "options.step-steer.t_end_s", "0.5 s after"},
      {"{\"analyses\": [\"kc\"], \"options\": {\"modes\": {\"speed_kph\": -1}}}", 400, "options.modes.speed_kph", "outside"},
      {"{\"analyses\": [\"kc\"], \"curves\": 1}", 400, "curves", "expected true, false or an array"},
      {"{\"analyses\": [\"kc\"], \"curves\": [\"toe_l\", 2]}", 400, "curves[1]", "expected a column name"},
      {"{\"analyses\": [\"modes\"], \"measured\": {\"text\": \"x\"}}", 400, "measured", "needs the analysis kc"},
      {"{\"analyses\": [\"kc\"], \"measured\": {\"name\": \"rig.csv\", \"text\": \"test,input\\nbump,1\\n\"}}", 400, "measured", "rig.csv:1:"},
      {"{\"analyses\": [\"kc\"], \"measured\": {\"name\": \"../../etc/rig.csv\", \"text\": \"# x\\n\"}}", 400, "measured", "rig.csv:"},
      {"{\"analyses\": [\"kc\"], \"measured\": 3}", 400, "measured", "expected {"},
      {"{\"analyses\": [\"kc\"], \"file\": {\"name\": \"p.txt\", \"text\": \"k_ty = 5\\nk_tx 6\\n\"}}", 400, "file", "p.txt:2:"},
  };
  for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
    resp r = http("POST", "/api/run", cases[i].body);
    if (r.status != cases[i].status) fail_msg("case %zu (%s): status %d: %s", i, cases[i].body, r.status, r.body);
    json_t *j = json_of(&r);
    const char *err = json_string_value(json_object_get(j, "error"));
    const char *field = json_string_value(json_object_get(j, "field"));
    if (!err || !strstr(err, cases[i].text)) fail_msg("case %zu (%s): message '%s' lacks '%s'", i, cases[i].body, err, cases[i].text);
    if (cases[i].field ? !field || strcmp(field, cases[i].field) : field != NULL)
      fail_msg("case %zu (%s): field '%s', expected '%s'", i, cases[i].body, field ? field : "(none)",
               cases[i].field ? cases[i].field : "(none)");
    json_decref(j);
    resp_free(&r);
  }
  /* bytes that are not UTF-8 */
  resp r = http("POST", "/api/run", "{\"analyses\": [\"k\xff\"]}");
  assert_int_equal(r.status, 400);
  resp_free(&r);
  /* methods and paths */
  static const struct { const char *method, *path; int status; } routes[] = {
      {"GET", "/api/run", 405}, {"PUT", "/api/params", 405}, {"POST", "/", 405},
      {"GET", "/api/nothing", 404}, {"POST", "/nowhere", 404}, {"GET", "/api/graph/none.svg", 404},
  };
  for (size_t i = 0; i < sizeof routes / sizeof routes[0]; i++) {
    r = http(routes[i].method, routes[i].path, NULL);
    if (r.status != routes[i].status) fail_msg("%s %s: %d", routes[i].method, routes[i].path, r.status);
    json_t *j = json_of(&r);
    assert_true(json_is_string(json_object_get(j, "error")));
    json_decref(j);
    resp_free(&r);
  }
}

/* Measured data (docs/kc.md) compared through the K&C writer, shown by the name it was given:
** a file with the model's own right-toe roll curve has a slope ratio of 1. */
static void test_measured(void **state) {
  (void)state;
  int st;
  json_t *a = run("{\"analyses\": [\"kc\"], \"curves\": false, \"measured\": {\"name\": \"rig.csv\", \"text\":"
                  " \"test,input,toe_l_deg,toe_r_deg,camber_l_deg,camber_r_deg\\nroll,-2,,-0.08,,\\nroll,2,,0.08,,\\n\"}}",
                  &st);
  assert_int_equal(st, 200);
  json_t *cmp = json_object_get(json_object_get(a, "kc"), "comparison");
  assert_string_equal(json_string_value(json_object_get(cmp, "file")), "rig.csv");
  json_t *c = json_object_get(json_object_get(cmp, "roll"), "toe_r");
  /* measured slope (0.08 + 0.08) / 4 = 0.04 deg/deg, by construction */
  assert_true(fabs(json_number_value(json_object_get(c, "measured_slope")) - 0.04) < 1e-12);
  json_decref(a);
}

static char *slurp(const char *path, size_t *len) {
  FILE *f = fopen(path, "rb");
  if (!f) return NULL;
  fseek(f, 0, SEEK_END);
  long n = ftell(f);
  rewind(f);
  char *b = malloc((size_t)n + 1);
  *len = fread(b, 1, (size_t)n, f);
  b[*len] = 0;
  fclose(f);
  return b;
}

/* The parameter file the server writes is the one `ctba params` writes for the same design, and
** reads back to it; a file read by the server gives its values and the derived ones. */
static void test_param_files(void **state) {
  (void)state;
  resp r = http("POST", "/api/params/file", "{\"params\": {\"k_ty\": \"2000 N m/deg\", \"m_t\": 1500}}");
  assert_int_equal(r.status, 200);
  assert_non_null(strstr(r.head, "text/plain"));
  FILE *f = fopen(OUT_DIR "/served.params", "wb");
  fwrite(r.body, 1, r.len, f);
  fclose(f);
  char cmd[1024];
  snprintf(cmd, sizeof cmd, "%s params --params " OUT_DIR "/served.params > " OUT_DIR "/cli.params", CTBA_EXE);
  assert_int_equal(system(cmd), 0);
  size_t n;
  char *cli = slurp(OUT_DIR "/cli.params", &n);
  assert_non_null(cli);
  assert_int_equal(n, r.len);
  assert_memory_equal(cli, r.body, n);
  free(cli);
  resp_free(&r);

  r = http("POST", "/api/params/read", "{\"file\": {\"name\": \"p.txt\", \"text\": \"# design B\\nk_ty = 2000 N m/deg\\nm_t = 1500 kg\\n\"}}");
  assert_int_equal(r.status, 200);
  json_t *j = json_of(&r), *d = json_object_get(j, "design");
  json_t *given = json_object_get(d, "given"), *values = json_object_get(d, "values");
  assert_true(fabs(json_number_value(json_object_get(given, "k_ty")) - 2000 * 180 / M_PI) < 1e-6);
  assert_true(fabs(json_number_value(json_object_get(given, "m_t")) - 1500) < 1e-12);
  assert_null(json_object_get(given, "m_s"));
  /* m_s = m_t - 4 m_us (docs/parameters.md), m_us at its default 32.8 kg */
  assert_true(fabs(json_number_value(json_object_get(values, "m_s")) - (1500 - 4 * 32.8)) < 1e-9);
  json_decref(j);
  resp_free(&r);
}

static void test_page_and_graph(void **state) {
  (void)state;
  resp r = http("GET", "/", NULL);
  assert_int_equal(r.status, 200);
  assert_non_null(strstr(r.head, "text/html"));
  assert_non_null(strstr(r.body, "/app.js"));
  resp_free(&r);
  /* what is served is what the build installed and what web/ holds */
  static const struct { const char *url, *file; } files[] = {
      {"/app.js", SOURCE_DIR "/web/src/app.js"},
      {"/style.css", SOURCE_DIR "/web/src/style.css"},
      {"/assets/uPlot.iife.min.js", "web/node_modules/uplot/dist/uPlot.iife.min.js"},
  };
  for (size_t i = 0; i < sizeof files / sizeof files[0]; i++) {
    size_t n;
    char *want = slurp(files[i].file, &n);
    if (!want) fail_msg("cannot read %s", files[i].file);
    r = http("GET", files[i].url, NULL);
    assert_int_equal(r.status, 200);
    assert_int_equal(r.len, n);
    assert_memory_equal(r.body, want, n);
    free(want);
    resp_free(&r);
  }
  r = http("GET", "/api/graph", NULL);
  assert_int_equal(r.status, 200);
  json_t *g = json_of(&r);
  assert_true(json_array_size(json_object_get(g, "graphs")) >= 2);
  json_decref(g);
  resp_free(&r);
  r = http("GET", "/api/graph/rig.svg", NULL);
  assert_int_equal(r.status, 200);
  assert_non_null(strstr(r.head, "image/svg+xml"));
  assert_non_null(strstr(r.body, "<svg"));
  assert_non_null(strstr(r.body, "</svg>"));
  resp_free(&r);
}

/* Bodies over the limit: a Content-Length above it is refused at once; a chunked body that
** grows past it is refused when it ends. */
static void test_huge_bodies(void **state) {
  (void)state;
  int s = connect_server();
  const char *h = "POST /api/run HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Length: 2097152\r\n\r\n";
  assert_int_equal(send_all(s, h, strlen(h)), 0);
  resp r;
  assert_int_equal(read_resp(s, &r), 0);
  close(s);
  assert_int_equal(r.status, 413);
  json_t *j = json_of(&r);
  assert_non_null(strstr(json_string_value(json_object_get(j, "error")), "over the limit"));
  json_decref(j);
  resp_free(&r);

  s = connect_server();
  h = "POST /api/run HTTP/1.1\r\nHost: 127.0.0.1\r\nTransfer-Encoding: chunked\r\nConnection: close\r\n\r\n";
  assert_int_equal(send_all(s, h, strlen(h)), 0);
  static char chunk[65536 + 16];
  int hl = snprintf(chunk, sizeof chunk, "10000\r\n");
  memset(chunk + hl, ' ', 65536);
  memcpy(chunk + hl + 65536, "\r\n", 2);
  for (int i = 0; i < 24; i++) assert_int_equal(send_all(s, chunk, (size_t)hl + 65536 + 2), 0);   /* 1.5 MiB */
  assert_int_equal(send_all(s, "0\r\n\r\n", 5), 0);
  assert_int_equal(read_resp(s, &r), 0);
  close(s);
  assert_int_equal(r.status, 413);
  resp_free(&r);
}

/* A client that stops halfway: the server closes the connection (after --timeout 2 s of
** silence).  recv returns 0 (closed) or fails with a reset; it must not hang until the guard. */
static void test_slow_client(void **state) {
  (void)state;
  static const char *const partial[] = {
      "POST /api/run HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Length: 100\r\n\r\n{\"anal",
      "GET /api/par",
  };
  for (size_t i = 0; i < 2; i++) {
    int s = connect_server();
    assert_int_equal(send_all(s, partial[i], strlen(partial[i])), 0);
    char buf[4096];
    ssize_t k;
    while ((k = recv(s, buf, sizeof buf, 0)) > 0) {
    }
    int e = errno;
    close(s);
    if (k < 0 && e != ECONNRESET) fail_msg("slow client %zu: %s (the server did not close the connection)", i, strerror(e));
  }
}

/* ---- 100 clients at once -------------------------------------------------------------------- */

#define NCLIENTS 100
#define NDESIGNS 12

typedef struct {
  int id;
  int status;
  json_t *answer;
} client;

static const char *design_body(int d, char *buf, size_t n) {
  snprintf(buf, n, "{\"params\": {\"k_ty\": \"%d N m/deg\", \"EI_s\": %d}, \"analyses\": [\"kc\", \"modes\"], \"curves\": false}",
           800 + 150 * d, 30000 + 1000 * d);
  return buf;
}

/* Each client does one thing: a design (ids below NDESIGNS), the catalogue, a malformed body, an
** unknown parameter, or a body over the limit. */
static void *client_main(void *arg) {
  client *c = arg;
  char body[512];
  int s = connect_server();
  if (s < 0) {
    c->status = -1;
    return NULL;
  }
  const char *path = "/api/run", *method = "POST";
  switch (c->id < NDESIGNS ? 0 : c->id % 4) {
    case 0: design_body(c->id % NDESIGNS, body, sizeof body); break;
    case 1: method = "GET", path = "/api/params", body[0] = 0; break;
    case 2: snprintf(body, sizeof body, "{\"analyses\": [\"kc\"], \"params\": {\"k_t\": [%d]}", c->id); break;
    default: snprintf(body, sizeof body, "{\"analyses\": [\"modes\"], \"params\": {\"zz%d\": 1}}", c->id); break;
  }
  char head[512];
  snprintf(head, sizeof head, "%s %s HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\nContent-Length: %zu\r\n\r\n", method,
           path, strlen(body));
  resp r;
  if (send_all(s, head, strlen(head)) || send_all(s, body, strlen(body)) || read_resp(s, &r)) {
    close(s);
    c->status = -1;
    return NULL;
  }
  close(s);
  c->status = r.status;
  c->answer = json_loadb(r.body, r.len, 0, NULL);
  resp_free(&r);
  return NULL;
}

static void test_concurrent(void **state) {
  (void)state;
  static client cl[NCLIENTS];
  pthread_t th[NCLIENTS];
  for (int i = 0; i < NCLIENTS; i++) {
    cl[i].id = i;
    assert_int_equal(pthread_create(&th[i], NULL, client_main, &cl[i]), 0);
  }
  for (int i = 0; i < NCLIENTS; i++) pthread_join(th[i], NULL);
  for (int i = 0; i < NCLIENTS; i++) {
    int kind = i < NDESIGNS ? 0 : i % 4;
    int want = kind == 0 || kind == 1 ? 200 : 400;
    if (cl[i].status != want) fail_msg("client %d: status %d, expected %d", i, cl[i].status, want);
    assert_non_null(cl[i].answer);
  }
  /* the designs answered at once equal the same designs answered one at a time */
  for (int d = 0; d < NDESIGNS; d++) {
    char body[512];
    int st;
    json_t *one = run(design_body(d, body, sizeof body), &st);
    assert_int_equal(st, 200);
    static const char *const skip[] = {"elapsed_ms", NULL};
    same_json(cl[d].answer, one, "answer", RTOL, skip);
    json_decref(one);
  }
  for (int i = 0; i < NCLIENTS; i++) json_decref(cl[i].answer);
}

/* After all that, the server still answers, and right. */
static void test_still_answers(void **state) {
  (void)state;
  resp r = http("GET", "/api/params", NULL);
  assert_int_equal(r.status, 200);
  resp_free(&r);
  int st;
  json_t *a = run("{\"params\": {\"k_ty\": 200000}, \"analyses\": [\"kc\"], \"curves\": false}", &st);
  assert_int_equal(st, 200);
  json_t *c = cli_json("kc --set k_ty=200000");
  static const char *const skip[] = {"curves", "metric_list", NULL};
  same_json(json_object_get(a, "kc"), c, "kc", RTOL, skip);
  json_decref(c);
  json_decref(a);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_catalogue),      cmocka_unit_test(test_analyses_vs_cli), cmocka_unit_test(test_each_analysis_vs_cli),
      cmocka_unit_test(test_bad_requests),   cmocka_unit_test(test_measured),        cmocka_unit_test(test_param_files),
      cmocka_unit_test(test_page_and_graph), cmocka_unit_test(test_huge_bodies),     cmocka_unit_test(test_slow_client),
      cmocka_unit_test(test_concurrent),     cmocka_unit_test(test_still_answers),
  };
  return cmocka_run_group_tests(tests, start, stop);
}
