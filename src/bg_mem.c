/*
** bg_mem.c -- the one allocator (see bg_mem.h): malloc with a failure hook for tests, and an
** arena on top of it.
**
** Large blocks (BIG_BLOCK bytes and more) are placed on 2 MiB boundaries and advised for
** transparent huge pages where the system has them (Linux MADV_HUGEPAGE): the first touch of
** each 2 MiB then costs one page fault instead of 512, which is most of the time of a large
** compile on a machine where faults are slow.  A tail of half a huge page or more is rounded up
** to a whole one; a shorter tail stays in small pages, so no block wastes more than 1 MiB.  They remain
** ordinary malloc memory (posix_memalign), so bg_free and bg_realloc take them like any other;
** bg_realloc keeps a block where the C library puts it, bg_resize (which knows the old size)
** moves a block that grows to BIG_BLOCK into a new large one.  Elsewhere, or when the advice is
** refused, they are plain malloc blocks.  bg_sparse_alloc maps zero pages straight from the
** system, for large arrays of which a use touches only a few pages (calloc would clear recycled
** heap memory whole).
**
** An arena is a chain of blocks, newest first.  A block hands out aligned objects upward from
** its start and strings (no alignment) downward from its end, so names packed between objects
** waste no padding.  Each new block is at least as large as all before it together (so an
** arena of n bytes has O(log n) blocks and the large ones get huge pages); a request larger
** than a quarter of the block size gets a block of its own.
*/
#define _DEFAULT_SOURCE   /* madvise, MADV_HUGEPAGE */
#include "bg_mem.h"

#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#if defined(__linux__)
#include <sys/mman.h>
#endif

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

#define HUGE_UNIT ((size_t)2 << 20)
#define BIG_BLOCK ((size_t)1 << 20)

#if defined(MADV_HUGEPAGE)
static void *big_alloc(size_t n) {
  size_t r = (n + 4095) & ~(size_t)4095;
  if ((r & (HUGE_UNIT - 1)) >= HUGE_UNIT / 2) r = (r + HUGE_UNIT - 1) & ~(HUGE_UNIT - 1);
  void *p;
  if (r < n || posix_memalign(&p, HUGE_UNIT, r) != 0) return NULL;
  (void)madvise(p, r, MADV_HUGEPAGE);   /* advice only: refused, the block still works */
  return p;
}
#else
static void *big_alloc(size_t n) { return malloc(n); }
#endif

void *bg_malloc(size_t n) {
  if (should_fail()) return NULL;
  if (n >= BIG_BLOCK) return big_alloc(n);
  return malloc(n ? n : 1);
}

void *bg_calloc(size_t c, size_t s) {
  if (should_fail()) return NULL;
  return calloc(c ? c : 1, s ? s : 1);
}

void *bg_realloc(void *p, size_t n) {
  if (should_fail()) return NULL;
  if (!p && n >= BIG_BLOCK) return big_alloc(n);
  return realloc(p, n ? n : 1);
}

void *bg_resize(void *p, size_t old_n, size_t n) {
  if (n < BIG_BLOCK || (p && old_n >= n)) return bg_realloc(p, n);
  if (should_fail()) return NULL;
  void *q = big_alloc(n);
  if (!q) return NULL;
  if (p) memcpy(q, p, old_n);
  free(p);
  return q;
}

void bg_free(void *p) { free(p); }

#if defined(MAP_ANONYMOUS)
#define SPARSE_MAP_MIN (1u << 20) /* smaller blocks are calloc'd: a mapping costs syscalls and faults */
void *bg_sparse_alloc(size_t n) {
  if (should_fail()) return NULL;
  if (n < SPARSE_MAP_MIN) return calloc(n ? n : 1, 1);
  void *p = mmap(NULL, n, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
  return p == MAP_FAILED ? NULL : p;
}

void bg_sparse_free(void *p, size_t n) {
  if (!p) return;
  if (n < SPARSE_MAP_MIN) free(p);
  else munmap(p, n);
}
#else
void *bg_sparse_alloc(size_t n) {
  if (should_fail()) return NULL;
  return calloc(n ? n : 1, 1);
}

void bg_sparse_free(void *p, size_t n) {
  (void)n;
  free(p);
}
#endif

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
  size_t lo, hi;             /* free bytes of data[] are [lo, hi): objects below, strings above */
  size_t total;              /* bytes of this block and all before it */
  max_align_t data[];
};

/* A new block with at least n free bytes (and at least the whole arena's size so far). */
static bg_arena *arena_block(bg_arena *cur, size_t n) {
  size_t cap = cur && cur->total > ARENA_BLOCK ? cur->total : ARENA_BLOCK;
  if (cap < n) cap = n;
  size_t bytes = sizeof(bg_arena) + cap;
  if (bytes >= BIG_BLOCK) bytes = (bytes + HUGE_UNIT - 1) & ~(HUGE_UNIT - 1);   /* fill the huge pages */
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
