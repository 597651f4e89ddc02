/*
** bg_mem.c -- the one allocator (see bg_mem.h): malloc with a failure hook for tests, and an
** arena on top of it.
**
** Every block is the C library's: the allocator adds only the count that the failure hook
** reads.  An arena is a chain of blocks, newest first.  A block hands out aligned objects
** upward from its start and strings (no alignment) downward from its end, so names packed
** between objects waste no padding.  Each new block is at least as large as all before it
** together (so an arena of n bytes has O(log n) blocks); a request larger than a quarter of the
** block size gets a block of its own.  The first block is small (8 KiB): a small model's two
** arenas then stay well below the C library's trim threshold, so compiling one model after
** another reuses the same heap instead of returning it to the kernel and faulting it in again
** each time (docs/performance.md).
*/
#include "bg_mem.h"

#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

/* The count is per thread, so that a program that allocates from several threads (ctba serve)
** has no data race; the failure hook is set by a test before it allocates, from one thread. */
static long fail_at = 0;                 /* allocation number that fails, 0 = never */
static _Thread_local long count = 0;     /* allocations since the last bg_mem_fail_after() */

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

int bg_mem_grow_slow(void **arr, int *cap, int need, size_t elem) {
  int nc = *cap ? *cap * 2 : 8;
  while (nc < need) nc *= 2;
  void *p = bg_realloc(*arr, (size_t)nc * elem);
  if (!p) return BG_ENOMEM;
  *arr = p;
  *cap = nc;
  return 0;
}

/* ---- arena ---------------------------------------------------------------------------------- */

#define ARENA_BLOCK ((size_t)8 * 1024)   /* the first block; later ones double the arena */

struct bg_arena {
  struct bg_arena *prev;
  size_t lo, hi;             /* free bytes of data[] are [lo, hi): objects below, strings above */
  size_t total;              /* bytes of this block and all before it */
  max_align_t data[];
};

/* A new block with at least n free bytes (and at least the whole arena's size so far). */
static bg_arena *arena_block(bg_arena *cur, size_t n) {
  size_t cap = cur && cur->total > ARENA_BLOCK ? cur->total : ARENA_BLOCK;
  if (cap < n) cap = n;
  size_t bytes = sizeof(bg_arena) + cap;
  if (bytes < cap) return NULL;
  bg_arena *b = bg_malloc(bytes);
  if (!b) return NULL;
  b->prev = NULL;
  b->lo = 0;
  b->hi = bytes - sizeof(bg_arena);
  b->total = b->hi + (cur ? cur->total : 0);
  return b;
}

/* Room for n bytes: the current block, or a new one (a one-off under the current block when
** the request is large and the current block still has room).  NULL on failure. */
static bg_arena *arena_room(bg_arena **a, size_t n) {
  bg_arena *b = *a;
  if (b && b->hi - b->lo >= n) return b;
  size_t quarter = (b && b->total > ARENA_BLOCK ? b->total : ARENA_BLOCK) / 4;
  bg_arena *nb = arena_block(b, n);
  if (!nb) return NULL;
  if (b && n > quarter && b->hi - b->lo >= quarter) {
    nb->prev = b->prev;   /* a big one-off block goes under the current one, which keeps filling */
    b->prev = nb;
    nb->total = b->total;
    b->total += nb->hi;
  } else {
    nb->prev = b;
    *a = nb;
  }
  return nb;
}

void *bg_arena_alloc(bg_arena **a, size_t n) {
  const size_t al = sizeof(max_align_t);
  n = (n + al - 1) / al * al;
  if (n == 0) n = al;
  bg_arena *b = arena_room(a, n);
  if (!b) return NULL;
  void *p = (char *)b->data + b->lo;
  b->lo += n;
  return p;
}

int bg_arena_reserve(bg_arena **a, size_t n) {
  bg_arena *b = *a;
  if (b && b->hi - b->lo >= n) return 0;
  bg_arena *nb = arena_block(b, n);
  if (!nb) return -1;
  nb->prev = b;
  *a = nb;
  return 0;
}

char *bg_arena_strndup(bg_arena **a, const char *s, size_t n) {
  bg_arena *b = arena_room(a, n + 1);
  if (!b) return NULL;
  b->hi -= n + 1;
  char *d = (char *)b->data + b->hi;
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
