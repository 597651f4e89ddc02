/*
** ctba_serve.c -- `ctba serve`: the live design page and its service, over HTTP with
** libmicrohttpd.
**
** One libmicrohttpd thread does the network input and output of every connection (epoll).  A
** request that computes (a run, a design, a first drawing of a bond graph) is handed to one of
** --threads workers (default one per processor) through a queue, its connection suspended
** meanwhile (a suspended connection does not time out) and resumed with the answer; each worker
** holds one workspace of the evaluation pool (ctba_serve_eval.c), so N designs are computed at
** once and pages, the catalogue and refusals are served while they are.  Routes:
**
**   GET  /, /app.js, /style.css, /assets/...   the page, embedded at build time (web/)
**   GET  /api/params                           the parameter catalogue (made once at start)
**   POST /api/run                              evaluate a design for some analyses
**   POST /api/params/read                      a parameter file (and overrides) read: the design
**   POST /api/params/file                      the design as a file that --params reads back
**   GET  /api/graph, /api/graph/NAME.svg       the bond graphs, drawn by Graphviz on first use
**
** A request body is collected up to CTBA_SERVE_MAX_BODY bytes: a Content-Length above it is
** answered 413 at once (libmicrohttpd then drops the body and closes the connection), a chunked
** body that grows beyond it is read to its end and answered 413 (or the connection is cut when
** it runs past 16 times the limit).  A connection idle for --timeout seconds is closed.  Every
** answer of the API is JSON; a refusal is {"error": ..., "field": ...} with a 4xx status.
** The main thread waits for SIGINT or SIGTERM, then stops accepting, lets the workers answer
** what is queued, stops the daemon and frees everything.
*/
#include "ctba_serve.h"

#include <arpa/inet.h>
#include <errno.h>
#include <microhttpd.h>
#include <netinet/in.h>
#include <pthread.h>
#include <signal.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

extern const ctba_web_asset ctba_web_assets[];

const ctba_web_asset *ctba_web_asset_find(const char *path) {
  for (int i = 0; ctba_web_assets[i].path; i++)
    if (!strcmp(ctba_web_assets[i].path, path)) return &ctba_web_assets[i];
  return NULL;
}

/* The bond graphs the page can show: name, composition, subsystem prefix (as `ctba graph`). */
static const struct {
  const char *name, *top, *prefix;
} graphs[] = {
    {"vehicle", "vehicle.bg", ""},       {"vehicle_body", "vehicle.bg", "body."}, {"vehicle_front", "vehicle.bg", "front."},
    {"vehicle_rear", "vehicle.bg", "rear."}, {"rig", "rig.bg", ""},
};
#define NGRAPHS ((int)(sizeof graphs / sizeof graphs[0]))

/* A request: the body collected so far, then, for the routes that compute, the job a worker
** does while the connection is suspended, and its answer. */
typedef enum { JOB_NONE, JOB_RUN, JOB_READ, JOB_FILE, JOB_GRAPH } job_kind;
typedef struct serve_req {
  char *body;
  size_t len, cap, dropped;
  int too_big;
  job_kind kind;
  int graph;                  /* JOB_GRAPH: which */
  int done;                   /* the worker has answered: status, resp */
  struct MHD_Connection *conn;
  unsigned status;
  struct MHD_Response *resp;
  struct serve_req *next;     /* in the queue */
} serve_req;

#define MAX_DROPPED (16 * (size_t)CTBA_SERVE_MAX_BODY)
#define MAX_QUEUED 1024

typedef struct {
  const ctba_ctx *base;
  ctba_eval_pool *pool;
  char *params_json;          /* GET /api/params, made at start */
  size_t params_len;
  pthread_mutex_t graph_mu;
  char *svg[NGRAPHS];         /* drawn on first request */
  size_t svg_len[NGRAPHS];
  /* the job queue of the workers */
  pthread_mutex_t qmu;
  pthread_cond_t qcv;
  serve_req *qhead, *qtail;
  int nqueued, stopping, nworkers;
  pthread_t workers[64];
} serve_ctx;

/* ---- answers ---------------------------------------------------------------------------------- */

/* An answer made but not yet sent (r NULL: out of memory, the connection is closed). */
typedef struct {
  unsigned status;
  struct MHD_Response *r;
} reply;

static reply rep_buf(unsigned status, const char *type, char *buf, size_t len, const char *extra_name,
                     const char *extra_value) {
  reply p = {status, MHD_create_response_from_buffer_with_free_callback(len, buf, bg_free)};
  if (!p.r) {
    bg_free(buf);
    return p;
  }
  MHD_add_response_header(p.r, MHD_HTTP_HEADER_CONTENT_TYPE, type);
  MHD_add_response_header(p.r, MHD_HTTP_HEADER_CACHE_CONTROL, "no-store");
  MHD_add_response_header(p.r, "X-Content-Type-Options", "nosniff");
  if (extra_name) MHD_add_response_header(p.r, extra_name, extra_value);
  return p;
}

static reply rep_static(unsigned status, const char *type, const void *data, size_t len) {
  reply p = {status, MHD_create_response_from_buffer(len, (void *)data, MHD_RESPMEM_PERSISTENT)};
  if (!p.r) return p;
  MHD_add_response_header(p.r, MHD_HTTP_HEADER_CONTENT_TYPE, type);
  MHD_add_response_header(p.r, MHD_HTTP_HEADER_CACHE_CONTROL, "no-cache");
  MHD_add_response_header(p.r, "X-Content-Type-Options", "nosniff");
  /* everything the page uses comes from this server */
  MHD_add_response_header(p.r, "Content-Security-Policy",
                          "default-src 'self'; style-src 'self' 'unsafe-inline'; img-src 'self' data: blob:");
  return p;
}

static reply rep_json_doc(unsigned status, bg_json *j) {
  const char *t = bg_json_finish(j) ? NULL : bg_json_text(j, NULL);
  char *copy = t ? bg_strdup(t) : NULL;
  bg_json_free(&j);
  if (!copy) return (reply){status, NULL};
  return rep_buf(status, "application/json", copy, strlen(copy), NULL, NULL);
}

static reply rep_error(unsigned status, const char *msg, const char *field) {
  bg_json *j = bg_json_new();
  if (!j) return (reply){status, NULL};
  ctba_serve_error_json(j, msg, field);
  return rep_json_doc(status, j);
}

static reply rep_errorf(unsigned status, const char *field, const char *fmt, ...) BG_CLI_PRINTF(3, 4);
static reply rep_errorf(unsigned status, const char *field, const char *fmt, ...) {
  char msg[512];
  va_list ap;
  va_start(ap, fmt);
  vsnprintf(msg, sizeof msg, fmt, ap);
  va_end(ap);
  return rep_error(status, msg, field);
}

static enum MHD_Result queue(struct MHD_Connection *c, reply p) {
  if (!p.r) return MHD_NO;
  enum MHD_Result rc = MHD_queue_response(c, p.status, p.r);
  MHD_destroy_response(p.r);
  return rc;
}

/* The status for a failed evaluation: the design refused (400), out of memory (503), or the
** model could not answer for this design (422). */
static reply rep_eval_error(const ctba_eval_out *o, int rc, const char *err) {
  if (o->design_error) return rep_error(MHD_HTTP_BAD_REQUEST, err, o->field ? o->field : "params");
  if (rc == BG_ENOMEM) return rep_error(MHD_HTTP_SERVICE_UNAVAILABLE, "out of memory", NULL);
  const char *a = ctba_eval_analysis_name(o->failed_analysis);
  if (a) return rep_errorf(MHD_HTTP_UNPROCESSABLE_CONTENT, a, "%s: %s", a, err);
  return rep_error(MHD_HTTP_INTERNAL_SERVER_ERROR, err, NULL);
}

static double now_ms(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return 1e3 * (double)ts.tv_sec + 1e-6 * (double)ts.tv_nsec;
}

/* ---- the jobs (in a worker thread, on its workspace) ------------------------------------------- */

static reply api_run(ctba_eval_ws *w, const serve_req *q) {
  char err[2048], field[128];
  double t0 = now_ms();
  ctba_serve_run *run = ctba_serve_run_parse(q->body, q->len, "run", err, sizeof err, field, sizeof field);
  if (!run) return rep_error(MHD_HTTP_BAD_REQUEST, err, field);
  ctba_eval_out o;
  int rc = ctba_eval_run(w, ctba_serve_run_req(run), &o, err, sizeof err);
  reply p;
  char *text = NULL;
  if (rc) p = rep_eval_error(&o, rc, err);
  else if ((rc = ctba_serve_run_answer(run, &o, now_ms() - t0, &text, err, sizeof err)))
    p = rc == BG_ESYNTAX ? rep_error(MHD_HTTP_BAD_REQUEST, err, "measured") : rep_error(MHD_HTTP_INTERNAL_SERVER_ERROR, err, NULL);
  else
    p = rep_buf(MHD_HTTP_OK, "application/json", text, strlen(text), NULL, NULL);
  ctba_eval_out_free(&o);
  ctba_serve_run_free(&run);
  return p;
}

/* /api/params/read (file: 0) and /api/params/file (file: 1): the design only. */
static reply api_design(ctba_eval_ws *w, const serve_req *q, int file) {
  char err[2048], field[128];
  ctba_serve_run *run = ctba_serve_run_parse(q->body, q->len, "design", err, sizeof err, field, sizeof field);
  if (!run) return rep_error(MHD_HTTP_BAD_REQUEST, err, field);
  ctba_eval_out o;
  int rc = ctba_eval_run(w, ctba_serve_run_req(run), &o, err, sizeof err);
  reply p = {MHD_HTTP_OK, NULL};
  if (rc) {
    p = rep_eval_error(&o, rc, err);
  } else if (file) {
    char *buf = NULL;
    size_t len = 0;
    FILE *f = open_memstream(&buf, &len);
    rc = !f || ctba_params_write(o.ctx->params, f);
    if (f) fclose(f);
    char *copy = !rc && buf ? bg_strndup(buf, len) : NULL;
    free(buf);   /* open_memstream's buffer is the C library's */
    p = copy ? rep_buf(MHD_HTTP_OK, "text/plain; charset=utf-8", copy, len, "Content-Disposition",
                       "attachment; filename=\"ctba-params.txt\"")
             : rep_error(MHD_HTTP_SERVICE_UNAVAILABLE, "out of memory", NULL);
  } else {
    bg_json *j = bg_json_new();
    if (j) {
      bg_json_begin_object(j);
      bg_json_key(j, "design");
      bg_json_begin_object(j);
      ctba_serve_design_json(o.ctx->params, j);
      bg_json_end_object(j);
      bg_json_end_object(j);
      p = rep_json_doc(MHD_HTTP_OK, j);
    }
  }
  ctba_eval_out_free(&o);
  ctba_serve_run_free(&run);
  return p;
}

typedef struct {
  bg_model *m;
  const char *prefix;
} dot_subset;

static int write_subset(void *ud, FILE *f) {
  const dot_subset *d = ud;
  return bg_model_write_dot_subset(d->m, f, d->prefix);
}

/* The whole file at path, or NULL. */
static char *read_all(const char *path, size_t *len) {
  FILE *f = fopen(path, "rb");
  char *buf = NULL;
  size_t cap = 0, got;
  *len = 0;
  if (!f) return NULL;
  do {
    if (cap - *len < 65536) {
      char *nb = bg_realloc(buf, cap + 262144);
      if (!nb) break;
      buf = nb;
      cap += 262144;
    }
    got = fread(buf + *len, 1, cap - *len, f);
    *len += got;
  } while (got > 0);
  int bad = ferror(f) || got > 0;
  fclose(f);
  if (bad) {
    bg_free(buf);
    return NULL;
  }
  return buf;
}

/* Graph k as SVG through Graphviz into s->svg[k], once (called under graph_mu). */
static int draw_graph(serve_ctx *s, int k, char *err, size_t errlen) {
  if (s->svg[k]) return 0;
  if (!bg_cli_have_program("dot")) return bg_cli_err(err, errlen, BG_EIO, "Graphviz (dot) is not installed");
  const char *tmp = getenv("TMPDIR");
  char dir[4096], path[4200];
  snprintf(dir, sizeof dir, "%s/ctba-serve-XXXXXX", tmp && *tmp ? tmp : "/tmp");
  if (!mkdtemp(dir)) return bg_cli_err(err, errlen, BG_EIO, "cannot make a temporary folder: %s", strerror(errno));
  snprintf(path, sizeof path, "%s/%s.svg", dir, graphs[k].name);
  bg_model *m = NULL;
  ctba_eval_units_lock();
  int rc = ctba_build(s->base, graphs[k].top, &m, err, errlen);
  ctba_eval_units_unlock();
  dot_subset d = {m, graphs[k].prefix};
  if (!rc) rc = bg_cli_dot_svg(path, write_subset, &d, err, errlen);
  bg_model_free(&m);
  if (!rc && !(s->svg[k] = read_all(path, &s->svg_len[k]))) rc = bg_cli_err(err, errlen, BG_EIO, "cannot read the drawing");
  remove(path);
  rmdir(dir);
  return rc;
}

static reply api_graph_svg(serve_ctx *s, int k) {
  char err[1024];
  pthread_mutex_lock(&s->graph_mu);
  int rc = draw_graph(s, k, err, sizeof err);
  pthread_mutex_unlock(&s->graph_mu);
  if (rc) return rep_errorf(MHD_HTTP_SERVICE_UNAVAILABLE, NULL, "bond graph %s: %s", graphs[k].name, err);
  return rep_static(MHD_HTTP_OK, "image/svg+xml", s->svg[k], s->svg_len[k]);
}

/* A worker: takes jobs until the server stops and the queue is empty; the answer goes into the
** request and the connection is resumed, so libmicrohttpd's thread sends it. */
static void *worker_main(void *arg) {
  serve_ctx *s = arg;
  ctba_eval_ws *w = ctba_eval_acquire(s->pool);
  for (;;) {
    pthread_mutex_lock(&s->qmu);
    while (!s->qhead && !s->stopping) pthread_cond_wait(&s->qcv, &s->qmu);
    serve_req *q = s->qhead;
    if (q) {
      s->qhead = q->next;
      if (!s->qhead) s->qtail = NULL;
      s->nqueued--;
    }
    pthread_mutex_unlock(&s->qmu);
    if (!q) break;
    reply p = q->kind == JOB_RUN     ? api_run(w, q)
              : q->kind == JOB_GRAPH ? api_graph_svg(s, q->graph)
                                     : api_design(w, q, q->kind == JOB_FILE);
    q->status = p.status;
    q->resp = p.r;
    q->done = 1;
    MHD_resume_connection(q->conn);
  }
  ctba_eval_release(s->pool, w);
  return NULL;
}

/* Hand the request to a worker: the connection is suspended (no time-out while it waits) and
** resumed with the answer. */
static enum MHD_Result submit(serve_ctx *s, struct MHD_Connection *c, serve_req *q, job_kind kind) {
  pthread_mutex_lock(&s->qmu);
  if (s->stopping || s->nqueued >= MAX_QUEUED) {
    pthread_mutex_unlock(&s->qmu);
    return queue(c, rep_error(MHD_HTTP_SERVICE_UNAVAILABLE, s->stopping ? "the server is stopping" : "the server is busy", NULL));
  }
  q->kind = kind;
  q->conn = c;
  MHD_suspend_connection(c);
  if (s->qtail) s->qtail->next = q;
  else s->qhead = q;
  s->qtail = q;
  s->nqueued++;
  pthread_cond_signal(&s->qcv);
  pthread_mutex_unlock(&s->qmu);
  return MHD_YES;
}

/* ---- routes (in libmicrohttpd's thread) ------------------------------------------------------- */

static enum MHD_Result api_graph(serve_ctx *s, struct MHD_Connection *c, const char *url, serve_req *q) {
  if (!strcmp(url, "/api/graph")) {
    bg_json *j = bg_json_new();
    if (!j) return MHD_NO;
    bg_json_begin_object(j);
    bg_json_key(j, "graphs");
    bg_json_begin_array(j);
    for (int k = 0; k < NGRAPHS; k++) bg_json_string(j, graphs[k].name);
    bg_json_end_array(j);
    bg_json_end_object(j);
    return queue(c, rep_json_doc(MHD_HTTP_OK, j));
  }
  const char *name = url + strlen("/api/graph/");
  for (int k = 0; k < NGRAPHS; k++) {
    size_t l = strlen(graphs[k].name);
    if (strncmp(name, graphs[k].name, l) || strcmp(name + l, ".svg")) continue;
    q->graph = k;
    return submit(s, c, q, JOB_GRAPH);   /* the first drawing runs Graphviz */
  }
  return queue(c, rep_errorf(MHD_HTTP_NOT_FOUND, NULL, "no bond graph '%.100s' (GET /api/graph lists them)", name));
}

static enum MHD_Result route(serve_ctx *s, struct MHD_Connection *c, const char *url, const char *method, serve_req *q) {
  int get = !strcmp(method, MHD_HTTP_METHOD_GET) || !strcmp(method, MHD_HTTP_METHOD_HEAD);
  int post = !strcmp(method, MHD_HTTP_METHOD_POST);
  static const char *const post_routes[] = {"/api/run", "/api/params/read", "/api/params/file"};
  static const job_kind post_jobs[] = {JOB_RUN, JOB_READ, JOB_FILE};
  for (int i = 0; i < 3; i++)
    if (!strcmp(url, post_routes[i])) {
      if (!post) return queue(c, rep_errorf(MHD_HTTP_METHOD_NOT_ALLOWED, NULL, "%s takes POST with a JSON body", url));
      if (q->too_big)
        return queue(c, rep_errorf(MHD_HTTP_CONTENT_TOO_LARGE, NULL, "the request body is over the limit of %u bytes",
                                   CTBA_SERVE_MAX_BODY));
      return submit(s, c, q, post_jobs[i]);
    }
  int api = !strncmp(url, "/api/", 5) || !strcmp(url, "/api");
  const ctba_web_asset *a = api ? NULL : ctba_web_asset_find(!strcmp(url, "/index.html") ? "/" : url);
  int known = a || !strcmp(url, "/api/params") || !strcmp(url, "/api/graph") || !strncmp(url, "/api/graph/", 11);
  if (known && !get) return queue(c, rep_errorf(MHD_HTTP_METHOD_NOT_ALLOWED, NULL, "%s takes GET", url));
  if (!strcmp(url, "/api/params")) return queue(c, rep_static(MHD_HTTP_OK, "application/json", s->params_json, s->params_len));
  if (!strcmp(url, "/api/graph") || !strncmp(url, "/api/graph/", 11)) return api_graph(s, c, url, q);
  if (a) return queue(c, rep_static(MHD_HTTP_OK, a->type, a->data, a->len));
  return queue(c, rep_errorf(MHD_HTTP_NOT_FOUND, NULL, "no such page or API: %.200s", url));
}

/* libmicrohttpd's access handler: called once with the headers, then with each piece of the
** body, then once more when the request is complete, and again after a worker resumed it. */
static enum MHD_Result on_request(void *cls, struct MHD_Connection *c, const char *url, const char *method,
                                  const char *version, const char *upload, size_t *upload_size, void **con_cls) {
  serve_ctx *s = cls;
  serve_req *q = *con_cls;
  (void)version;
  if (!q) {
    if (!(q = bg_calloc(1, sizeof *q))) return MHD_NO;
    *con_cls = q;
    const char *cl = MHD_lookup_connection_value(c, MHD_HEADER_KIND, MHD_HTTP_HEADER_CONTENT_LENGTH);
    if (cl && strtoull(cl, NULL, 10) > CTBA_SERVE_MAX_BODY)
      return queue(c, rep_errorf(MHD_HTTP_CONTENT_TOO_LARGE, NULL, "the request body (%.30s bytes) is over the limit of %u bytes",
                                 cl, CTBA_SERVE_MAX_BODY));
    return MHD_YES;
  }
  if (q->done) {   /* back from a worker */
    reply p = {q->status, q->resp};
    q->resp = NULL;
    return queue(c, p);
  }
  if (*upload_size) {
    size_t n = *upload_size;
    *upload_size = 0;
    if (q->too_big || q->len + n > CTBA_SERVE_MAX_BODY) {
      q->too_big = 1;
      q->dropped += n;
      return q->dropped > MAX_DROPPED ? MHD_NO : MHD_YES;
    }
    if (q->len + n + 1 > q->cap) {
      size_t cap = q->cap ? q->cap : 4096;
      while (cap < q->len + n + 1) cap *= 2;
      char *b = bg_realloc(q->body, cap);
      if (!b) return MHD_NO;
      q->body = b;
      q->cap = cap;
    }
    memcpy(q->body + q->len, upload, n);
    q->len += n;
    return MHD_YES;
  }
  return route(s, c, url, method, q);
}

static void on_completed(void *cls, struct MHD_Connection *c, void **con_cls, enum MHD_RequestTerminationCode toe) {
  serve_req *q = *con_cls;
  (void)cls;
  (void)c;
  (void)toe;
  if (q) {
    if (q->resp) MHD_destroy_response(q->resp);
    bg_free(q->body);
    bg_free(q);
  }
  *con_cls = NULL;
}

/* libmicrohttpd's messages: kept for a failure to start, dropped afterwards. */
static char mhd_last_error[512];
static _Atomic int mhd_started;
static void on_mhd_log(void *cls, const char *fmt, va_list ap) {
  (void)cls;
  if (!mhd_started) vsnprintf(mhd_last_error, sizeof mhd_last_error, fmt, ap);
}

/* ---- the command ------------------------------------------------------------------------------ */

typedef struct {
  long port, threads, timeout;
  const char *bind;
} serve_opts;

static int parse_long(const char *opt, const char *v, long lo, long hi, long *out) {
  char *e;
  errno = 0;
  long x = strtol(v, &e, 10);
  if (e == v || *e || errno || x < lo || x > hi) {
    fprintf(stderr, "ctba serve: error: %s '%s': expected an integer from %ld to %ld\n", opt, v, lo, hi);
    return 2;
  }
  *out = x;
  return 0;
}

static int read_opts(const ctba_args *a, serve_opts *o) {
  long ncpu = sysconf(_SC_NPROCESSORS_ONLN);
  o->port = 8765;
  o->bind = "127.0.0.1";
  o->threads = ncpu > 0 ? (ncpu < 64 ? ncpu : 64) : 2;
  o->timeout = 10;
  for (int i = 0; i < a->nopt; i++) {
    const char *v = a->opt[i].arg;
    int rc = 0;
    switch (a->opt[i].id) {
      case CTBA_OPT_PORT: rc = parse_long("--port", v, 0, 65535, &o->port); break;
      case CTBA_OPT_THREADS: rc = parse_long("--threads", v, 1, 64, &o->threads); break;
      case CTBA_OPT_TIMEOUT: rc = parse_long("--timeout", v, 1, 3600, &o->timeout); break;
      default: o->bind = v; break;
    }
    if (rc) return rc;
  }
  return 0;
}

/* The listening address: an IPv4 or IPv6 literal, or "localhost". */
static int make_addr(const serve_opts *o, struct sockaddr_storage *ss, int *v6) {
  const char *b = !strcmp(o->bind, "localhost") ? "127.0.0.1" : o->bind;
  memset(ss, 0, sizeof *ss);
  struct sockaddr_in *a4 = (struct sockaddr_in *)ss;
  struct sockaddr_in6 *a6 = (struct sockaddr_in6 *)ss;
  if (inet_pton(AF_INET, b, &a4->sin_addr) == 1) {
    a4->sin_family = AF_INET;
    a4->sin_port = htons((unsigned short)o->port);
    *v6 = 0;
    return 0;
  }
  if (inet_pton(AF_INET6, b, &a6->sin6_addr) == 1) {
    a6->sin6_family = AF_INET6;
    a6->sin6_port = htons((unsigned short)o->port);
    *v6 = 1;
    return 0;
  }
  fprintf(stderr, "ctba serve: error: --bind '%s': expected an IPv4 or IPv6 address or 'localhost'\n", o->bind);
  return 2;
}

/* The catalogue of GET /api/params, once. */
static int make_catalogue(serve_ctx *s, char *err, size_t errlen) {
  bg_json *j = bg_json_new();
  if (!j) return bg_cli_err(err, errlen, BG_ENOMEM, "out of memory");
  int rc = ctba_serve_params_json(s->base->params, ctba_params_units(s->base->params), j, err, errlen);
  if (!rc && bg_json_finish(j)) rc = bg_cli_err(err, errlen, BG_ESTATE, "%s", bg_json_errmsg(j));
  if (!rc && !(s->params_json = bg_strdup(bg_json_text(j, &s->params_len))))
    rc = bg_cli_err(err, errlen, BG_ENOMEM, "out of memory");
  bg_json_free(&j);
  return rc;
}

static void serve_free(serve_ctx *s) {
  ctba_eval_pool_free(&s->pool);
  bg_free(s->params_json);
  for (int k = 0; k < NGRAPHS; k++) bg_free(s->svg[k]);
  pthread_mutex_destroy(&s->graph_mu);
  pthread_mutex_destroy(&s->qmu);
  pthread_cond_destroy(&s->qcv);
}

/* Stop the workers once the queue is empty (nothing is queued after this). */
static void stop_workers(serve_ctx *s) {
  pthread_mutex_lock(&s->qmu);
  s->stopping = 1;
  pthread_cond_broadcast(&s->qcv);
  pthread_mutex_unlock(&s->qmu);
  for (int i = 0; i < s->nworkers; i++) pthread_join(s->workers[i], NULL);
  s->nworkers = 0;
}

/* One libmicrohttpd thread does all the network input and output (epoll); the computing is the
** workers'. */
static struct MHD_Daemon *start_daemon(serve_ctx *s, const serve_opts *o, const struct sockaddr_storage *ss, int v6) {
  unsigned flags = MHD_USE_INTERNAL_POLLING_THREAD | MHD_USE_EPOLL | MHD_ALLOW_SUSPEND_RESUME | MHD_USE_ERROR_LOG |
                   (v6 ? MHD_USE_IPv6 : 0);
  struct MHD_OptionItem opts[] = {
      {MHD_OPTION_EXTERNAL_LOGGER, (intptr_t)on_mhd_log, NULL},
      {MHD_OPTION_SOCK_ADDR, 0, (void *)ss},
      {MHD_OPTION_CONNECTION_TIMEOUT, (intptr_t)o->timeout, NULL},
      {MHD_OPTION_CONNECTION_LIMIT, 1024, NULL},
      {MHD_OPTION_NOTIFY_COMPLETED, (intptr_t)on_completed, NULL},
      {MHD_OPTION_END, 0, NULL},
  };
  return MHD_start_daemon(flags, (uint16_t)o->port, NULL, NULL, on_request, s, MHD_OPTION_ARRAY, opts, MHD_OPTION_END);
}

int ctba_cmd_serve(ctba_ctx *ctx, const ctba_args *a) {
  serve_opts o;
  struct sockaddr_storage ss;
  int v6, rc = read_opts(a, &o);
  if (rc || (rc = make_addr(&o, &ss, &v6))) return rc;
  serve_ctx s;
  char err[2048];
  memset(&s, 0, sizeof s);
  s.base = ctx;
  pthread_mutex_init(&s.graph_mu, NULL);
  pthread_mutex_init(&s.qmu, NULL);
  pthread_cond_init(&s.qcv, NULL);
  /* lazily made tables that the threads would otherwise race to fill: made here, first */
  ctba_param_info_get(0);
  if (make_catalogue(&s, err, sizeof err) || ctba_eval_pool_new(ctx, (int)o.threads, &s.pool, err, sizeof err)) {
    fprintf(stderr, "ctba serve: error: %s\n", err);
    serve_free(&s);
    return 1;
  }
  /* SIGINT and SIGTERM are taken by sigwait below, in every thread blocked before they start */
  sigset_t sigs;
  sigemptyset(&sigs);
  sigaddset(&sigs, SIGINT);
  sigaddset(&sigs, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &sigs, NULL);
  signal(SIGPIPE, SIG_IGN);
  for (; s.nworkers < o.threads; s.nworkers++)
    if (pthread_create(&s.workers[s.nworkers], NULL, worker_main, &s)) {
      fprintf(stderr, "ctba serve: error: cannot start a thread\n");
      stop_workers(&s);
      serve_free(&s);
      return 1;
    }
  struct MHD_Daemon *d = start_daemon(&s, &o, &ss, v6);
  if (!d) {
    fprintf(stderr, "ctba serve: error: cannot listen on %s port %ld%s%s\n", o.bind, o.port,
            mhd_last_error[0] ? ": " : "", mhd_last_error);
    stop_workers(&s);
    serve_free(&s);
    return 1;
  }
  mhd_started = 1;
  const union MHD_DaemonInfo *di = MHD_get_daemon_info(d, MHD_DAEMON_INFO_BIND_PORT);
  unsigned port = di ? di->port : (unsigned)o.port;
  printf("ctba serve: http://%s%s%s:%u/\n", v6 ? "[" : "", !strcmp(o.bind, "localhost") ? "127.0.0.1" : o.bind,
         v6 ? "]" : "", port);
  fflush(stdout);
  if (!ctx->quiet) {
    fprintf(stderr, "ctba serve: %ld threads compute, connections idle for %ld s are closed; Ctrl-C stops the server\n",
            o.threads, o.timeout);
    if (strcmp(o.bind, "127.0.0.1") && strcmp(o.bind, "localhost") && strcmp(o.bind, "::1"))
      fprintf(stderr, "ctba serve: warning: listening on %s: other machines can reach the page\n", o.bind);
  }
  int sig = 0;
  sigwait(&sigs, &sig);
  /* no new connection; the queued jobs are answered and their connections resumed; then stop */
  MHD_socket ls = MHD_quiesce_daemon(d);
  stop_workers(&s);
  MHD_stop_daemon(d);
  if (ls != MHD_INVALID_SOCKET) close(ls);
  serve_free(&s);
  return 0;
}
