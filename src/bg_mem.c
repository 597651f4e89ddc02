/*
** bg_mem.c -- the one allocator (see bg_mem.h): malloc with a failure hook for tests, and an
** arena on top of it.
**
** Large blocks (BIG_BLOCK = 128 KiB and more) are mappings of their own on 2 MiB boundaries,
** advised for transparent huge pages where the system has them (Linux MADV_HUGEPAGE): the first
** touch of each 2 MiB then costs one page fault instead of 512, which is most of the time of a
** large compile on a machine where faults are slow.  A tail of half a huge page or more is
** rounded up to a whole one; a shorter tail stays in small pages.  Freed large blocks are kept,
** up to 256 MB in 64 blocks, and handed out again for requests of at least half their size (the
** C library would unmap them, or trim its heap, and the next compile would fault them in
** again).  A registry knows their lengths; bg_free, bg_realloc and bg_resize take them like any
** other block (bg_resize, which knows the old size, moves a block that grows to BIG_BLOCK into a
** large one).  Elsewhere, under AddressSanitizer and under valgrind they are plain malloc
** blocks.  bg_sparse_alloc maps zero pages straight from the system, for large arrays of which
** a use touches only a few pages (calloc would clear recycled heap memory whole).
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
#define BIG_BLOCK ((size_t)128 << 10)

#if defined(__has_feature)
#if __has_feature(address_sanitizer)
#define BG_ASAN 1
#endif
#endif
#if defined(__SANITIZE_ADDRESS__)
#define BG_ASAN 1
#endif

/* Under AddressSanitizer, and when running under valgrind, large blocks stay malloc blocks, so
** that the checkers see them too. */
#if defined(MADV_HUGEPAGE) && defined(MAP_ANONYMOUS) && !defined(BG_ASAN)
#include <pthread.h>
#if defined(__has_include)
#if __has_include(<valgrind/valgrind.h>)
#include <valgrind/valgrind.h>
#endif
#endif
#ifndef RUNNING_ON_VALGRIND
#define RUNNING_ON_VALGRIND 0
#endif
/* Large blocks are anonymous mappings of their own, 2 MiB-aligned and advised for huge pages,
** unmapped when freed (so the next large compile reuses the same physical memory instead of
** growing a fragmented heap).  A registry holds each block's length; only 2 MiB-aligned
** pointers are looked up in it, so freeing a malloc block costs one test. */
typedef struct {
  uintptr_t p;              /* 0 empty, 1 deleted */
  size_t n;
} big_ent;
static big_ent *big_tab;
static size_t big_cap, big_used, big_live;   /* slots, slots not empty, live blocks */
static pthread_mutex_t big_lock = PTHREAD_MUTEX_INITIALIZER;

static size_t big_slot(uintptr_t p) { return (size_t)((p >> 21) * 0x9E3779B97F4A7C15u >> 7); }

/* Under the lock: insert (p, n); 0, or -1 when the registry cannot grow. */
static int big_put(uintptr_t p, size_t n) {
  if (2 * (big_used + 1) > big_cap) { /* rebuilt without the deleted slots; larger if need be */
    size_t cap = !big_cap ? 64 : 4 * (big_live + 1) > big_cap ? 2 * big_cap : big_cap;
    big_ent *t = calloc(cap, sizeof *t);
    if (!t) return -1;
    for (size_t i = 0; i < big_cap; i++)
      if (big_tab[i].p > 1) {
        size_t k = big_slot(big_tab[i].p) & (cap - 1);
        while (t[k].p) k = (k + 1) & (cap - 1);
        t[k] = big_tab[i];
      }
    free(big_tab);
    big_tab = t;
    big_cap = cap;
    big_used = 0;
    for (size_t i = 0; i < cap; i++) big_used += t[i].p != 0;
  }
  size_t k = big_slot(p) & (big_cap - 1);
  while (big_tab[k].p > 1) k = (k + 1) & (big_cap - 1);
  if (!big_tab[k].p) big_used++;
  big_live++;
  big_tab[k].p = p;
  big_tab[k].n = n;
  return 0;
}

/* Under the lock: the slot of p, or NULL. */
static big_ent *big_get(uintptr_t p) {
  if (!big_cap) return NULL;
  for (size_t k = big_slot(p) & (big_cap - 1); big_tab[k].p; k = (k + 1) & (big_cap - 1))
    if (big_tab[k].p == p) return &big_tab[k];
  return NULL;
}

/* Freed large blocks are kept (up to BIG_KEEP bytes, in BIG_NKEEP blocks) and handed out again:
** their pages are already there, so reusing them costs neither faults nor the kernel's zeroing. */
#define BIG_NKEEP 64
#define BIG_KEEP ((size_t)256 << 20)
static big_ent big_kept[BIG_NKEEP];
static size_t big_nkept, big_kept_bytes;

/* A large block of n bytes; *fresh (if not NULL) tells whether it is new zero pages. */
static void *big_alloc(size_t n, int *fresh) {
  if (fresh) *fresh = 0;
  if (RUNNING_ON_VALGRIND) return malloc(n);
  size_t len = (n + 4095) & ~(size_t)4095;
  if ((len & (HUGE_UNIT - 1)) >= HUGE_UNIT / 2) len = (len + HUGE_UNIT - 1) & ~(HUGE_UNIT - 1);
  if (len < n) return NULL;
  pthread_mutex_lock(&big_lock);
  size_t best = BIG_NKEEP;   /* the smallest kept block that fits and is at most twice the need */
  for (size_t i = 0; i < big_nkept; i++)
    if (big_kept[i].n >= len && big_kept[i].n <= 2 * len && (best == BIG_NKEEP || big_kept[i].n < big_kept[best].n))
      best = i;
  if (best < BIG_NKEEP && big_put(big_kept[best].p, big_kept[best].n) == 0) {
    void *q = (void *)big_kept[best].p;
    big_kept_bytes -= big_kept[best].n;
    big_kept[best] = big_kept[--big_nkept];
    pthread_mutex_unlock(&big_lock);
    return q;
  }
  pthread_mutex_unlock(&big_lock);
  unsigned char *m = mmap(NULL, len + HUGE_UNIT, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
  if (m == MAP_FAILED) return NULL;
  uintptr_t a = ((uintptr_t)m + HUGE_UNIT - 1) & ~(uintptr_t)(HUGE_UNIT - 1);
  size_t head = (size_t)(a - (uintptr_t)m), tail = HUGE_UNIT - head;
  if (head) munmap(m, head);
  if (tail) munmap((void *)(a + len), tail);
  (void)madvise((void *)a, len, MADV_HUGEPAGE);   /* advice only: refused, the block still works */
  pthread_mutex_lock(&big_lock);
  int rc = big_put(a, len);
  pthread_mutex_unlock(&big_lock);
  if (rc) {
    munmap((void *)a, len);
    return NULL;
  }
  if (fresh) *fresh = 1;
  return (void *)a;
}

/* The length of the large block p, 0 if p is not one. */
static size_t big_len(const void *p) {
  uintptr_t a = (uintptr_t)p;
  if (!p || (a & (HUGE_UNIT - 1))) return 0;
  pthread_mutex_lock(&big_lock);
  big_ent *e = big_get(a);
  size_t n = e ? e->n : 0;
  pthread_mutex_unlock(&big_lock);
  return n;
}

static int big_free(void *p) {
  uintptr_t a = (uintptr_t)p;
  if (!p || (a & (HUGE_UNIT - 1))) return 0;
  pthread_mutex_lock(&big_lock);
  big_ent *e = big_get(a);
  size_t n = e ? e->n : 0;
  if (e) {
    e->p = 1;
    big_live--;
  }
  int kept = n && big_nkept < BIG_NKEEP && big_kept_bytes + n <= BIG_KEEP;
  if (kept) {
    big_kept[big_nkept].p = a;
    big_kept[big_nkept++].n = n;
    big_kept_bytes += n;
  }
  pthread_mutex_unlock(&big_lock);
  if (!n) return 0;
  if (!kept) munmap(p, n);
  return 1;
}
#else
static void *big_alloc(size_t n, int *fresh) {
  if (fresh) *fresh = 0;
  return malloc(n);
}
static size_t big_len(const void *p) { (void)p; return 0; }
static int big_free(void *p) { (void)p; return 0; }
#endif

void *bg_malloc(size_t n) {
  if (should_fail()) return NULL;
  if (n >= BIG_BLOCK) return big_alloc(n, NULL);
  return malloc(n ? n : 1);
}

void *bg_calloc(size_t c, size_t s) {
  if (should_fail()) return NULL;
  if (s && c >= BIG_BLOCK / s && c <= SIZE_MAX / s) { /* a kept large block is cleared here */
    int fresh;
    void *p = big_alloc(c * s, &fresh);
    if (p && !fresh) memset(p, 0, c * s);
    return p;
  }
  return calloc(c ? c : 1, s ? s : 1);
}

void *bg_realloc(void *p, size_t n) {
  if (should_fail()) return NULL;
  size_t old = big_len(p);
  if (old || (!p && n >= BIG_BLOCK)) { /* to or from a large block: move */
    void *q = n >= BIG_BLOCK ? big_alloc(n, NULL) : malloc(n ? n : 1);
    if (!q) return NULL;
    if (p) {
      memcpy(q, p, old < n ? old : n);
      big_free(p);
    }
    return q;
  }
  return realloc(p, n ? n : 1);
}

void *bg_resize(void *p, size_t old_n, size_t n) {
  if (n < BIG_BLOCK || (p && old_n >= n)) return bg_realloc(p, n);
  if (big_len(p)) return bg_realloc(p, n);
  if (should_fail()) return NULL;
  void *q = big_alloc(n, NULL);
  if (!q) return NULL;
  if (p) memcpy(q, p, old_n);
  free(p);
  return q;
}

void bg_free(void *p) {
  if (!big_free(p)) free(p);
}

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
