/*
** bg_mem.h -- the one allocator of the engine.
**
** Every allocation in the engine (and in the programs built on it) goes through the calls that
** bg.h declares (bg_malloc ... bg_mem_fail_after), so a test can make the N-th allocation fail
** and check that every public entry point reports BG_ENOMEM cleanly (the out-of-memory loop
** that SQLite and Lua run).  Objects allocated and freed together in large numbers go to an
** arena, declared here for the engine's own stages, with the one helper that grows an array.
*/
#ifndef BG_MEM_H
#define BG_MEM_H

#include <stddef.h>

#include "bg.h"

/* Arena: a bump allocator for many small objects that die together (the parser's statements
** and expression trees).  Blocks come from bg_malloc, so the failure hook reaches them; an
** arena starts as NULL, grows by itself, and bg_arena_free releases it whole (accepts NULL).
** bg_arena_alloc's memory is aligned for any object, bg_arena_strndup's strings are packed
** without alignment; neither is zeroed.  NULL on allocation failure.  bg_arena_reserve makes
** room for n more bytes in one block, so a caller that knows its size up front gets one large
** block instead of a chain of growing ones (0 ok, -1 out of memory). */
typedef struct bg_arena bg_arena;
void *bg_arena_alloc(bg_arena **a, size_t n);
char *bg_arena_strndup(bg_arena **a, const char *s, size_t n);
int bg_arena_reserve(bg_arena **a, size_t n);
void bg_arena_free(bg_arena *a);

/* Grow the array *arr of *cap elements of elem bytes so that it holds need (capacity doubled,
** at least 8): 0, or BG_ENOMEM with *arr and *cap unchanged.  (The check is inline, the growth
** in bg_mem.c.) */
int bg_mem_grow_slow(void **arr, int *cap, int need, size_t elem);
static inline int bg_mem_grow(void **arr, int *cap, int need, size_t elem) {
  return need <= *cap ? 0 : bg_mem_grow_slow(arr, cap, need, elem);
}

#endif
