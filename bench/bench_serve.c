/*
** bench_serve.c -- speed of `ctba serve`.
**
** Part 1, in process: one design evaluated by the server's evaluation path (ctba_eval_run on a
** workspace whose compositions are compiled once) against the same analyses with every
** composition built per request (ctba_kc_run_tests, ctba_step_steer_run, ctba_modes_run),
** interleaved, median of N rounds each: what reusing the compiled models is worth.
**
** Part 2, over HTTP: the program is started (`ctba serve --port 0`), then C clients at once
** (argument 2, default 8) each send R requests (argument 3, default 25) one after another, every
** request a different design (k_ty varies), and the time from connect to the last byte of the
** answer is kept: median, 95th percentile and maximum over all requests, for a K&C + modes
** request (with every curve, as the page asks) and a step-steer request (five time histories,
** as the page asks).
**
** Usage: bench_serve [CTBA_EXE] [CLIENTS] [REQUESTS] [ROUNDS]   (CTBA_EXE: ./ctba beside it)
*/
#include "bench_util.h"
#include "ctba_serve.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <pthread.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

/* ---- part 1 ---------------------------------------------------------------------------------- */

/* CPU time of this thread, ms: what a request costs whatever else the machine runs. */
static double cpu_ms(void) {
  struct timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return 1e3 * (double)ts.tv_sec + 1e-6 * (double)ts.tv_nsec;
}
static double last_cpu;

static double eval_reuse(ctba_eval_ws *w, unsigned analyses, int k) {
  ctba_eval_req q;
  ctba_eval_out o;
  char set[64], err[1024];
  ctba_eval_req_init(&q);
  snprintf(set, sizeof set, "k_ty=%d", 80000 + 1000 * k);
  q.sets[0] = set;
  q.set_names[0] = "params.k_ty";
  q.nsets = 1;
  q.analyses = analyses;
  double t0 = now_ms(), c0 = cpu_ms();
  if (ctba_eval_run(w, &q, &o, err, sizeof err)) fprintf(stderr, "bench_serve: %s\n", err), exit(1);
  double t = now_ms() - t0;
  last_cpu = cpu_ms() - c0;
  ctba_eval_out_free(&o);
  return t;
}

static double eval_rebuild(unsigned analyses, int k) {
  ctba_ctx ctx;
  char set[64], err[1024];
  memset(&ctx, 0, sizeof ctx);
  ctx.params = ctba_params_new();
  snprintf(set, sizeof set, "k_ty=%d", 80000 + 1000 * k);
  /* the parameter set is made outside the timing: the server does not make one per request either */
  if (!ctx.params || ctba_params_set_string(ctx.params, set) || ctba_params_validate(ctx.params)) exit(1);
  double t0 = now_ms();
  int rc = 0;
  if (analyses & CTBA_EVAL_KC) {
    ctba_kc_test tests[CTBA_KC_NTESTS];
    ctba_kc_result res[CTBA_KC_NTESTS];
    for (int t = 0; t < CTBA_KC_NTESTS; t++) tests[t] = (ctba_kc_test)t;
    rc |= ctba_kc_run_tests(&ctx, tests, CTBA_KC_NTESTS, 50, 1.0, res, err, sizeof err);
    for (int t = 0; !rc && t < CTBA_KC_NTESTS; t++) ctba_kc_result_free(&res[t]);
  }
  if (analyses & CTBA_EVAL_STEP) {
    ctba_step_opts so;
    ctba_step_result sr;
    ctba_step_opts_default(&so);
    rc |= ctba_step_steer_run(&ctx, &so, &sr, err, sizeof err);
    ctba_step_result_free(&sr);
  }
  if (analyses & CTBA_EVAL_MODES) {
    ctba_mode *md = NULL;
    int nm;
    rc |= ctba_modes_run(&ctx, 65, &md, &nm, err, sizeof err);
    bg_free(md);
  }
  double t = now_ms() - t0;
  if (rc) fprintf(stderr, "bench_serve: %s\n", err), exit(1);
  ctba_params_free(&ctx.params);
  return t;
}

static void part1(int rounds) {
  ctba_ctx base;
  ctba_eval_pool *pool;
  char err[1024];
  memset(&base, 0, sizeof base);
  base.params = ctba_params_new();
  if (!base.params || ctba_params_validate(base.params) || ctba_eval_pool_new(&base, 1, &pool, err, sizeof err)) exit(1);
  ctba_eval_ws *w = ctba_eval_acquire(pool);
  static const struct { const char *name; unsigned a; } cases[] = {
      {"K&C + modes", CTBA_EVAL_KC | CTBA_EVAL_MODES}, {"step steer", CTBA_EVAL_STEP}, {"modes", CTBA_EVAL_MODES}};
  double *a = malloc(3 * (size_t)rounds * sizeof *a), *b = a + rounds, *cpu = b + rounds;
  printf("evaluation in process, one thread, median of %d interleaved rounds\n", rounds);
  printf("  %-14s %14s %14s %8s %16s\n", "analyses", "reused [ms]", "rebuilt [ms]", "faster", "reused, CPU [ms]");
  for (size_t c = 0; c < sizeof cases / sizeof cases[0]; c++) {
    eval_reuse(w, cases[c].a, 0);
    eval_rebuild(cases[c].a, 0);
    for (int r = 0; r < rounds; r++) {
      a[r] = eval_reuse(w, cases[c].a, r);
      cpu[r] = last_cpu;
      b[r] = eval_rebuild(cases[c].a, r);
    }
    double ma = median(a, rounds), mb = median(b, rounds);
    printf("  %-14s %14.2f %14.2f %7.0f %% %16.2f\n", cases[c].name, ma, mb, 100 * (mb - ma) / mb, median(cpu, rounds));
  }
  /* the answer written as JSON (what the server adds to the evaluation) */
  static const struct { const char *name, *body; } answers[] = {
      {"K&C + modes", "{\"analyses\": [\"kc\", \"modes\"]}"}, {"step steer", "{\"analyses\": [\"step-steer\"]}"}};
  printf("  the answer as JSON text, with the curves (median of %d):\n", rounds);
  for (size_t c = 0; c < sizeof answers / sizeof answers[0]; c++) {
    char field[64];
    ctba_serve_run *run = ctba_serve_run_parse(answers[c].body, strlen(answers[c].body), "run", err, sizeof err, field, sizeof field);
    ctba_eval_out o;
    size_t len = 0;
    if (!run || ctba_eval_run(w, ctba_serve_run_req(run), &o, err, sizeof err)) exit(1);
    for (int r = 0; r < rounds; r++) {
      char *text;
      double t0 = now_ms();
      if (ctba_serve_run_answer(run, &o, 0, &text, err, sizeof err)) exit(1);
      a[r] = now_ms() - t0;
      len = strlen(text);
      bg_free(text);
    }
    printf("  %-14s %14.2f ms for %zu bytes\n", answers[c].name, median(a, rounds), len);
    ctba_eval_out_free(&o);
    ctba_serve_run_free(&run);
  }
  free(a);
  ctba_eval_release(pool, w);
  ctba_eval_pool_free(&pool);
  ctba_params_free(&base.params);
}

/* ---- part 2 ---------------------------------------------------------------------------------- */

static int port;

static double request(const char *body) {
  double t0 = now_ms();
  int s = socket(AF_INET, SOCK_STREAM, 0);
  struct sockaddr_in a;
  memset(&a, 0, sizeof a);
  a.sin_family = AF_INET;
  a.sin_port = htons((unsigned short)port);
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (connect(s, (struct sockaddr *)&a, sizeof a)) exit(1);
  char head[256];
  int n = snprintf(head, sizeof head, "POST /api/run HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\nContent-Length: %zu\r\n\r\n",
                   strlen(body));
  if (send(s, head, (size_t)n, MSG_NOSIGNAL) != n || send(s, body, strlen(body), MSG_NOSIGNAL) != (ssize_t)strlen(body)) exit(1);
  static __thread char buf[1 << 16];
  ssize_t k, total = 0;
  int ok = 0;
  while ((k = recv(s, buf, sizeof buf, 0)) > 0) {
    if (!total) ok = !strncmp(buf, "HTTP/1.1 200", 12);
    total += k;
  }
  close(s);
  if (!ok) fprintf(stderr, "bench_serve: a request failed\n"), exit(1);
  return now_ms() - t0;
}

typedef struct {
  int id, nreq;
  const char *analyses;
  double *lat;
} client;

static void *client_main(void *arg) {
  client *c = arg;
  char body[256];
  for (int i = 0; i < c->nreq; i++) {
    snprintf(body, sizeof body, "{\"params\": {\"k_ty\": %d}, \"analyses\": [%s]}", 60000 + 997 * (c->id * c->nreq + i), c->analyses);
    c->lat[i] = request(body);
  }
  return NULL;
}

static void load(const char *name, const char *analyses, int nclients, int nreq) {
  pthread_t th[64];
  client cl[64];
  int total = nclients * nreq;
  double *lat = malloc((size_t)total * sizeof *lat);
  double t0 = now_ms();
  for (int i = 0; i < nclients; i++) {
    cl[i] = (client){i, nreq, analyses, lat + i * nreq};
    pthread_create(&th[i], NULL, client_main, &cl[i]);
  }
  for (int i = 0; i < nclients; i++) pthread_join(th[i], NULL);
  double wall = now_ms() - t0;
  qsort(lat, (size_t)total, sizeof *lat, bench_cmp_double);
  double p50 = lat[total / 2], p95 = lat[(int)(0.95 * (total - 1) + 0.5)], mx = lat[total - 1];
  printf("  %-28s %3d clients x %3d: median %7.1f ms, p95 %7.1f ms, max %7.1f ms, %6.1f requests/s\n", name, nclients, nreq,
         p50, p95, mx, 1e3 * total / wall);
  free(lat);
}

static pid_t start_server(const char *exe, int threads) {
  int fd[2];
  char th[16];
  snprintf(th, sizeof th, "%d", threads);
  if (pipe(fd)) exit(1);
  pid_t p = fork();
  if (p == 0) {
    dup2(fd[1], 1);
    close(fd[0]);
    execl(exe, "ctba", "serve", "--port", "0", "--threads", th, "--quiet", (char *)NULL);
    _exit(127);
  }
  close(fd[1]);
  FILE *f = fdopen(fd[0], "r");
  char line[256];
  if (!f || !fgets(line, sizeof line, f) || sscanf(strstr(line, "http://127.0.0.1:") ? strstr(line, "http://127.0.0.1:") : "", "http://127.0.0.1:%d", &port) != 1) {
    fprintf(stderr, "bench_serve: cannot start %s serve\n", exe);
    exit(1);
  }
  return p;
}

int main(int argc, char **argv) {
  char exe[4096];
  if (argc > 1) snprintf(exe, sizeof exe, "%s", argv[1]);
  else snprintf(exe, sizeof exe, "%.*sctba", (int)(strrchr(argv[0], '/') ? strrchr(argv[0], '/') - argv[0] + 1 : 0), argv[0]);
  int nclients = argc > 2 ? atoi(argv[2]) : 8, nreq = argc > 3 ? atoi(argv[3]) : 25, rounds = argc > 4 ? atoi(argv[4]) : 11;
  if (nclients < 1 || nclients > 64 || nreq < 1 || rounds < 1) return 2;
  signal(SIGPIPE, SIG_IGN);
  part1(rounds);
  long ncpu = sysconf(_SC_NPROCESSORS_ONLN);
  pid_t srv = start_server(exe, (int)(ncpu > 0 ? ncpu : 2));
  printf("over HTTP (ctba serve, %ld threads), time from connect to the end of the answer\n", ncpu);
  for (int i = 0; i < 3; i++) request("{\"analyses\": [\"kc\", \"modes\", \"step-steer\"]}");
  /* as the page asks: K&C with every curve, the step steer with the five on show */
  static const char step[] = "\"step-steer\"], \"curves\": [\"yaw_rate\", \"lat_accel\", \"roll\", \"sideslip\", \"toe_rl\"";
  load("K&C + modes", "\"kc\", \"modes\"", 1, nreq);
  load("K&C + modes", "\"kc\", \"modes\"", nclients, nreq);
  load("step steer", step, 1, nreq);
  load("step steer", step, nclients, nreq);
  kill(srv, SIGTERM);
  waitpid(srv, NULL, 0);
  return 0;
}
