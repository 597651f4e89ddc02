/*
** ctba_serve_eval.c -- the one evaluation path of `ctba serve`: a design evaluated for a set of
** analyses on a workspace of compiled compositions (ctba_serve.h says why and how).
**
** A workspace is made once per server thread: a parameter set of its own (its own udunits2
** system), the K&C rig (rig.bg, static state solved), and two compiled copies of the vehicle
** (vehicle.bg): one for the step steer, one for the modes, so that the model parameters each
** analysis sets for itself (U0, speed_gain, the steering input) never leak into the other's
** answer.  A request resets the set to the server's base design (ctba_params_copy), applies
** its overrides in order with the same reader as --set (each one a one-line text named after
** the request field, so a message points at the field), validates the whole set as the command
** line does, pushes it into the compositions that the analyses need, and runs them with the
** same functions as the commands: ctba_kc_rig_run for each K&C test, ctba_step_steer_sim,
** ctba_modes_run_model.  So an answer equals what `ctba kc|step-steer|modes --set ... --json`
** computes for the same design.
**
** The pool is an array of workspaces with a mutex and a condition variable; each server thread
** takes one for a request and gives it back.  The process-wide lock around udunits2 is here too.
*/
#include "ctba_serve.h"

#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static const char *const analysis_names[] = {
#define X(id, name, key) name,
    CTBA_EVAL_ANALYSIS_LIST(X)
#undef X
};
static const char *const analysis_keys[] = {
#define X(id, name, key) key,
    CTBA_EVAL_ANALYSIS_LIST(X)
#undef X
};

const char *ctba_eval_analysis_name(int bit) {
  return bit >= 0 && bit < CTBA_EVAL_NANALYSES ? analysis_names[bit] : NULL;
}

const char *ctba_eval_analysis_key(int bit) {
  return bit >= 0 && bit < CTBA_EVAL_NANALYSES ? analysis_keys[bit] : NULL;
}

/* ---- the units lock ------------------------------------------------------------------------ */

static pthread_mutex_t units_mutex = PTHREAD_MUTEX_INITIALIZER;

void ctba_eval_units_lock(void) { pthread_mutex_lock(&units_mutex); }
void ctba_eval_units_unlock(void) { pthread_mutex_unlock(&units_mutex); }

/* ---- workspaces ------------------------------------------------------------------------------ */

struct ctba_eval_ws {
  ctba_ctx ctx;                  /* ctx.params: this workspace's set; model_dir: the base's */
  const ctba_params *base;
  ctba_kc_rig *rig;
  bg_model *veh_step, *veh_modes;
  int busy;
};

struct ctba_eval_pool {
  ctba_eval_ws *ws;
  int n;
  pthread_mutex_t mu;
  pthread_cond_t freed;
};

static void ws_clear(ctba_eval_ws *w) {
  ctba_kc_rig_free(&w->rig);
  bg_model_free(&w->veh_step);
  bg_model_free(&w->veh_modes);
  ctba_params_free(&w->ctx.params);
}

/* Everything here may reach udunits2 (the set's unit system, model compilation): under the lock. */
static int ws_make(ctba_eval_ws *w, const ctba_ctx *base, char *err, size_t errlen) {
  memset(w, 0, sizeof *w);
  w->base = base->params;
  w->ctx.model_dir = base->model_dir;
  w->ctx.quiet = 1;
  ctba_eval_units_lock();
  int rc = 0;
  if (!(w->ctx.params = ctba_params_new())) rc = bg_cli_err(err, errlen, BG_ENOMEM, "cannot make a parameter set (out of memory, or no udunits2 database)");
  else if ((rc = ctba_params_copy(w->ctx.params, base->params))) bg_cli_err(err, errlen, rc, "out of memory");
  if (!rc) rc = ctba_kc_rig_new(&w->ctx, &w->rig, err, errlen);
  if (!rc) rc = ctba_build(&w->ctx, "vehicle.bg", &w->veh_step, err, errlen);
  if (!rc) rc = ctba_build(&w->ctx, "vehicle.bg", &w->veh_modes, err, errlen);
  ctba_eval_units_unlock();
  if (rc) ws_clear(w);
  return rc;
}

int ctba_eval_pool_new(const ctba_ctx *base, int n, ctba_eval_pool **out, char *err, size_t errlen) {
  *out = NULL;
  if (!base || !base->params || n < 1) return bg_cli_err(err, errlen, BG_EARG, "no base design or no workspace");
  ctba_eval_pool *p = bg_calloc(1, sizeof *p);
  if (!p || !(p->ws = bg_calloc((size_t)n, sizeof *p->ws))) {
    bg_free(p);
    return bg_cli_err(err, errlen, BG_ENOMEM, "out of memory");
  }
  pthread_mutex_init(&p->mu, NULL);
  pthread_cond_init(&p->freed, NULL);
  for (; p->n < n; p->n++) {
    int rc = ws_make(&p->ws[p->n], base, err, errlen);
    if (rc) {
      ctba_eval_pool_free(&p);
      return rc;
    }
  }
  *out = p;
  return 0;
}

void ctba_eval_pool_free(ctba_eval_pool **pp) {
  if (!pp || !*pp) return;
  ctba_eval_pool *p = *pp;
  for (int i = 0; i < p->n; i++) ws_clear(&p->ws[i]);
  pthread_mutex_destroy(&p->mu);
  pthread_cond_destroy(&p->freed);
  bg_free(p->ws);
  bg_free(p);
  *pp = NULL;
}

ctba_eval_ws *ctba_eval_acquire(ctba_eval_pool *p) {
  pthread_mutex_lock(&p->mu);
  for (;;) {
    for (int i = 0; i < p->n; i++)
      if (!p->ws[i].busy) {
        p->ws[i].busy = 1;
        pthread_mutex_unlock(&p->mu);
        return &p->ws[i];
      }
    pthread_cond_wait(&p->freed, &p->mu);
  }
}

void ctba_eval_release(ctba_eval_pool *p, ctba_eval_ws *w) {
  if (!w) return;
  pthread_mutex_lock(&p->mu);
  w->busy = 0;
  pthread_cond_signal(&p->freed);
  pthread_mutex_unlock(&p->mu);
}

/* ---- requests -------------------------------------------------------------------------------- */

void ctba_eval_req_init(ctba_eval_req *r) {
  memset(r, 0, sizeof *r);
  r->kc_steps = 50;
  ctba_step_opts_default(&r->step);
  r->modes_speed_kph = 65;
}

void ctba_eval_out_free(ctba_eval_out *o) {
  if (!o) return;
  for (int i = 0; i < o->nkc; i++) ctba_kc_result_free(&o->kc[i]);
  o->nkc = 0;
  ctba_step_result_free(&o->step);
  o->have_step = 0;
  bg_free(o->modes);
  o->modes = NULL;
  o->nmodes = 0;
}

/* The source named at the start of a parameter-set message "NAME:LINE:COL: error: ...": the
** request field (set_names[i]), "file" for the file's text, or NULL. */
static const char *field_of(const ctba_eval_req *req, const char *msg) {
  for (int i = 0; i < req->nsets; i++) {
    size_t l = strlen(req->set_names[i]);
    if (!strncmp(msg, req->set_names[i], l) && msg[l] == ':') return req->set_names[i];
  }
  if (req->text_name) {
    size_t l = strlen(req->text_name);
    if (!strncmp(msg, req->text_name, l) && msg[l] == ':') return "file";
  }
  return NULL;
}

/* The base design, the file's text, the overrides in order, then the checks of the whole set. */
static int make_design(ctba_eval_ws *w, const ctba_eval_req *req, ctba_eval_out *out, char *err, size_t errlen) {
  ctba_params *p = w->ctx.params;
  int rc;
  ctba_eval_units_lock();
  rc = ctba_params_copy(p, w->base);
  if (!rc && req->text) rc = ctba_params_read_string(p, req->text_name ? req->text_name : "file", req->text);
  for (int i = 0; !rc && i < req->nsets; i++) rc = ctba_params_read_string(p, req->set_names[i], req->sets[i]);
  ctba_eval_units_unlock();
  if (!rc) rc = ctba_params_validate(p);
  if (rc) {
    const char *msg = ctba_params_errmsg(p)[0] ? ctba_params_errmsg(p) : bg_status_string(rc);
    out->design_error = rc != BG_ENOMEM;
    out->field = field_of(req, msg);
    /* an override is one line of its own: "params.k_ty:1:6: error: ..." reads "params.k_ty: ..." */
    const char *rest = out->field && strcmp(out->field, "file") ? strstr(msg, ": error: ") : NULL;
    if (rest) bg_cli_err(err, errlen, rc, "%s: %s", out->field, rest + 9);
    else bg_cli_err(err, errlen, rc, "%s", msg);
  }
  return rc;
}

static int run_kc(ctba_eval_ws *w, const ctba_eval_req *req, ctba_eval_out *out, char *err, size_t errlen) {
  int rc = ctba_kc_rig_update(w->rig, w->ctx.params, err, errlen);
  for (int t = 0; !rc && t < CTBA_KC_NTESTS; t++) {
    rc = ctba_kc_rig_run(w->rig, (ctba_kc_test)t, req->kc_steps, 1.0, &out->kc[t], err, errlen);
    if (!rc) out->nkc = t + 1;
  }
  return rc;
}

static int run_step(ctba_eval_ws *w, const ctba_eval_req *req, ctba_eval_out *out, char *err, size_t errlen) {
  int rc = ctba_push_params(w->ctx.params, w->veh_step, err, errlen);
  if (!rc) rc = ctba_step_steer_sim(w->veh_step, &req->step, &out->step, err, errlen);
  out->have_step = !rc;
  return rc;
}

static int run_modes(ctba_eval_ws *w, const ctba_eval_req *req, ctba_eval_out *out, char *err, size_t errlen) {
  int rc = ctba_push_params(w->ctx.params, w->veh_modes, err, errlen);
  out->modes_speed_kph = req->modes_speed_kph > 0 ? req->modes_speed_kph : 65;
  if (!rc) rc = ctba_modes_run_model(w->veh_modes, out->modes_speed_kph, &out->modes, &out->nmodes, err, errlen);
  return rc;
}

int ctba_eval_run(ctba_eval_ws *w, const ctba_eval_req *req, ctba_eval_out *out, char *err, size_t errlen) {
  memset(out, 0, sizeof *out);
  out->failed_analysis = -1;
  if (err && errlen) err[0] = 0;
  if (!w || !req) return bg_cli_err(err, errlen, BG_EARG, "no workspace or request");
  out->ctx = &w->ctx;
  int rc = make_design(w, req, out, err, errlen);
  static int (*const run[CTBA_EVAL_NANALYSES])(ctba_eval_ws *, const ctba_eval_req *, ctba_eval_out *, char *,
                                               size_t) = {run_kc, run_step, run_modes};
  for (int b = 0; !rc && b < CTBA_EVAL_NANALYSES; b++) {
    if (!(req->analyses & (1u << b))) continue;
    if ((rc = run[b](w, req, out, err, errlen))) out->failed_analysis = b;
  }
  return rc;
}
