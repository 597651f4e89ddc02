/*
** bg_map.h -- the engine's one hash map: open addressing over int values.
**
** Every index of the engine maps a key to a small non-negative int (a symbol, a subsystem, a
** derived parameter, a DAG node), and the key itself lives in the caller's array at that int.
** So the map stores only (hash, value) pairs, 8 bytes a slot, in a power-of-two table with
** linear probing, at most two-thirds full; a lookup compares keys only on a hash match, through
** the caller's eq function (inlined: bg_map_find is defined here).  Values are never removed.
** A zeroed bg_map is an empty map; bg_map_free releases it.
*/
#ifndef BG_MAP_H
#define BG_MAP_H

#include <stddef.h>
#include <stdint.h>

typedef struct {
  uint32_t hash;
  int32_t v1;           /* value + 1; 0: empty (so a table is calloc'd, not filled) */
} bg_map_slot;

typedef struct {
  bg_map_slot *slot;
  int cap, n;           /* cap: 0 or a power of two */
} bg_map;

/* Whether entry val is the key being looked for (ctx describes the key). */
typedef int (*bg_map_eq)(const void *ctx, int val);

/* The value stored under hash h whose key eq accepts, or -1. */
static inline int bg_map_find(const bg_map *m, uint32_t h, bg_map_eq eq, const void *ctx) {
  if (!m->cap) return -1;
  uint32_t mask = (uint32_t)m->cap - 1;
  for (uint32_t i = h & mask;; i = (i + 1) & mask) {
    const bg_map_slot *s = &m->slot[i];
    if (!s->v1) return -1;
    if (s->hash == h && eq(ctx, s->v1 - 1)) return s->v1 - 1;
  }
}

/* As bg_map_find, and when the key is absent *slot receives the empty slot where it belongs,
** for bg_map_insert (-1 when the map has no table yet). */
static inline int bg_map_lookup(const bg_map *m, uint32_t h, bg_map_eq eq, const void *ctx, int *slot) {
  *slot = -1;
  if (!m->cap) return -1;
  uint32_t mask = (uint32_t)m->cap - 1;
  for (uint32_t i = h & mask;; i = (i + 1) & mask) {
    const bg_map_slot *s = &m->slot[i];
    if (!s->v1) {
      *slot = (int)i;
      return -1;
    }
    if (s->hash == h && eq(ctx, s->v1 - 1)) return s->v1 - 1;
  }
}

/* Store val (>= 0) under hash h; the caller has checked that its key is not there yet.
** 0, or -1 when out of memory (the map is unchanged). */
int bg_map_add(bg_map *m, uint32_t h, int val);
/* The same at the slot bg_map_lookup gave for this hash, with nothing added since (a table that
** must grow is rehashed and probed again). */
int bg_map_insert(bg_map *m, int slot, uint32_t h, int val);
/* Room for n entries in all without growing: 0, or -1 when out of memory. */
int bg_map_reserve(bg_map *m, int n);
void bg_map_free(bg_map *m);   /* leaves an empty map */

/* FNV-1a of the first len bytes of s: the hash of names. */
static inline uint32_t bg_hash_str(const char *s, size_t len) {
  uint32_t h = 2166136261u;
  for (size_t i = 0; i < len; i++) h = (h ^ (unsigned char)s[i]) * 16777619u;
  return h;
}
/* A multiplicative hash of an int (Knuth's): the hash of node ids. */
static inline uint32_t bg_hash_int(int v) { return (uint32_t)v * 2654435761u; }

#endif
