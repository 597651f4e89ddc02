/*
** ctba_build.c -- building the vehicle's compositions for the commands.
**
** The model files (the model folder) are embedded in the program at build time
** (ctba_embedded_models[]), so every command works with no file; --model-dir reads them from a
** folder instead, for engineers who change the bond graph.  A composition is compiled by the
** engine like any user's model, then the parameter set is pushed in by name.
*/
#include "ctba.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

extern const struct {
  const char *name;
  const char *text;
} ctba_embedded_models[];

const char *ctba_model_text(const char *name) {
  for (int i = 0; ctba_embedded_models[i].name; i++)
    if (strcmp(ctba_embedded_models[i].name, name) == 0) return ctba_embedded_models[i].text;
  return NULL;
}

const char *const *ctba_model_names(void) {
  static const char *names[64];
  if (!names[0]) {
    int k = 0;
    for (int i = 0; ctba_embedded_models[i].name && k < 63; i++) names[k++] = ctba_embedded_models[i].name;
    names[k] = NULL;
  }
  return names;
}

void ctba_ctx_free(ctba_ctx *ctx) {
  if (ctx) ctba_params_free(&ctx->params);
}

int ctba_push_params(const ctba_params *p, bg_model *m, char *err, size_t errlen) {
  int pos = 0;
  ctba_param_item it;
  while (ctba_params_next(p, &pos, &it)) {
    if (!it.model || !it.set) continue;
    int i = bg_model_param_index(m, it.name);
    if (i < 0) continue;   /* a composition need not use every parameter */
    int rc = bg_model_set_param(m, i, it.value);
    if (rc) {
      snprintf(err, errlen, "parameter %s: %s", it.name, bg_model_errmsg(m));
      return rc;
    }
  }
  return 0;
}

int ctba_build(const ctba_ctx *ctx, const char *top, bg_model **out, char *err, size_t errlen) {
  *out = NULL;
  bg_model *m = bg_model_new();
  if (!m) {
    snprintf(err, errlen, "out of memory");
    return BG_ENOMEM;
  }
  int rc = 0;
  if (ctx && ctx->params) bg_model_set_units(m, ctba_params_units(ctx->params));
  if (ctx && ctx->model_dir) {
    char path[4096];
    snprintf(path, sizeof path, "%s/%s", ctx->model_dir, top);
    rc = bg_model_load_file(m, path);
  } else {
    if (!ctba_model_text(top)) {
      snprintf(err, errlen, "no built-in model file '%s'", top);
      bg_model_free(&m);
      return BG_ENAME;
    }
    for (int i = 0; ctba_embedded_models[i].name && !rc; i++)
      rc = bg_model_load_string(m, ctba_embedded_models[i].name, ctba_embedded_models[i].text,
                                strcmp(ctba_embedded_models[i].name, top) == 0);
  }
  if (!rc) rc = bg_model_compile(m);
  if (rc) {
    const char *msg = bg_model_errmsg(m);
    if (strncmp(msg, "error: ", 7) == 0) msg += 7;   /* no location: the caller says "error:" */
    snprintf(err, errlen, "%s", msg);
    bg_model_free(&m);
    return rc;
  }
  if (ctx && ctx->params && (rc = ctba_push_params(ctx->params, m, err, errlen))) {
    bg_model_free(&m);
    return rc;
  }
  *out = m;
  return 0;
}

int ctba_out_index(const bg_model *m, const char *name, char *err, size_t errlen) {
  int i = bg_model_output_index(m, name);
  if (i < 0) snprintf(err, errlen, "the model has no output '%s'", name);
  return i;
}

int ctba_in_index(const bg_model *m, const char *name, char *err, size_t errlen) {
  int i = bg_model_input_index(m, name);
  if (i < 0) snprintf(err, errlen, "the model has no input '%s'", name);
  return i;
}

int ctba_static_equilibrium(bg_model *m, double *x, char *err, size_t errlen) {
  int iu = bg_model_param_index(m, "U0"), rc = 0;
  if (iu >= 0) rc = bg_model_set_param(m, iu, 0.0);
  if (!rc) rc = bg_model_initial_state(m, x);
  /* at rest: the steering input is held at zero */
  int id = bg_model_input_index(m, "delta");
  if (!rc && id >= 0) rc = bg_model_set_input_value(m, id, 0.0);
  if (!rc) rc = bg_model_equilibrium(m, 0.0, x);
  if (rc) snprintf(err, errlen, "%s", bg_model_errmsg(m));
  return rc;
}
