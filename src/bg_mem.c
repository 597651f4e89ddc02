/*
** bg_mem.c -- the one allocator (see bg_mem.h): malloc with a failure hook for tests.
*/
#include "bg_mem.h"

#include <stdlib.h>
#include <string.h>

static long fail_at = 0;   /* allocation number that fails, 0 = never */
static long count = 0;     /* allocations since the last bg_mem_fail_after() */

static int should_fail(void) {
  count++;
  return fail_at > 0 && count >= fail_at;
}

long bg_mem_fail_after(long n) {
  long c = count;
  count = 0;
  fail_at = n;
  return c;
}

void *bg_malloc(size_t n) {
  if (should_fail()) return NULL;
  return malloc(n ? n : 1);
}

void *bg_calloc(size_t c, size_t s) {
  if (should_fail()) return NULL;
  return calloc(c ? c : 1, s ? s : 1);
}

void *bg_realloc(void *p, size_t n) {
  if (should_fail()) return NULL;
  return realloc(p, n ? n : 1);
}

void bg_free(void *p) { free(p); }

char *bg_strndup(const char *s, size_t n) {
  char *d = bg_malloc(n + 1);
  if (!d) return NULL;
  memcpy(d, s, n);
  d[n] = 0;
  return d;
}

char *bg_strdup(const char *s) { return bg_strndup(s, strlen(s)); }
