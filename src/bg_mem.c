/*
** bg_mem.c -- the one allocator (see bg_mem.h): malloc with a failure hook for tests, and an
** arena on top of it.  An arena is a chain of blocks, newest first; each block is a header and
** then its bytes, handed out in order at max_align_t alignment.  A request larger than a quarter
** of the block size gets a block of its own, so big arrays waste no tail.
*/
#include "bg_mem.h"

#include <stddef.h>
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

/* ---- arena ---------------------------------------------------------------------------------- */

#define ARENA_BLOCK ((size_t)64 * 1024)

struct bg_arena {
  struct bg_arena *prev;
  size_t used, cap;          /* bytes of data[] */
  max_align_t data[];
};

void *bg_arena_alloc(bg_arena **a, size_t n) {
  const size_t al = sizeof(max_align_t);
  n = (n + al - 1) / al * al;
  if (n == 0) n = al;
  bg_arena *b = *a;
  if (!b || b->cap - b->used < n) {
    size_t cap = n > ARENA_BLOCK / 4 ? n : ARENA_BLOCK;
    bg_arena *nb = bg_malloc(sizeof *nb + cap);
    if (!nb) return NULL;
    nb->cap = cap;
    nb->used = 0;
    if (b && n > ARENA_BLOCK / 4 && b->cap - b->used >= ARENA_BLOCK / 4) {
      nb->prev = b->prev; /* a big one-off block goes under the current one, which keeps filling */
      b->prev = nb;
    } else {
      nb->prev = b;
      *a = b = nb;
    }
    if (nb != b) {
      nb->used = n;
      return nb->data;
    }
  }
  void *p = (char *)b->data + b->used;
  b->used += n;
  return p;
}

char *bg_arena_strndup(bg_arena **a, const char *s, size_t n) {
  char *d = bg_arena_alloc(a, n + 1);
  if (!d) return NULL;
  memcpy(d, s, n);
  d[n] = 0;
  return d;
}

void bg_arena_free(bg_arena *a) {
  while (a) {
    bg_arena *p = a->prev;
    bg_free(a);
    a = p;
  }
}
