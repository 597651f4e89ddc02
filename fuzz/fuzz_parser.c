/*
** fuzz_parser.c -- libFuzzer target for the model parser and the stages after it.
**
** Each input is a .bg text: it is loaded, elaborated, given causality and compiled; every
** outcome must be a status code and a message, never a crash, a leak or undefined behaviour.
*/
#include "bg.h"

#include <stdint.h>
#include <stdlib.h>
#include <string.h>

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  if (size > 65536) return 0;
  char *text = malloc(size + 1);
  if (!text) return 0;
  memcpy(text, data, size);
  text[size] = 0;
  bg_model *m = bg_model_new();
  if (m) {
    int rc = bg_model_load_string(m, "fuzz.bg", text, 1);
    if (rc == 0) rc = bg_model_compile(m);
    if (rc == 0) {
      int n = bg_model_nstates(m);
      if (n > 0 && n < 64) {
        double x[64], xd[64];
        bg_model_initial_state(m, x);
        bg_model_rhs(m, 0.0, x, xd);
      }
    }
    (void)bg_model_errmsg(m);
    bg_model_free(&m);
  }
  free(text);
  return 0;
}
