/*
** bg_map.c -- the hash map (see bg_map.h): insertion and growth.  Growing rehashes from the
** stored hashes, so no key is read again.
*/
#include "bg_map.h"

#include "bg_mem.h"

#include <string.h>

static int rehash(bg_map *m, int cap) {
  bg_map_slot *s = bg_calloc((size_t)cap, sizeof *s);   /* all empty */
  if (!s) return -1;
  uint32_t mask = (uint32_t)cap - 1;
  for (int i = 0; i < m->cap; i++) {
    if (!m->slot[i].v1) continue;
    uint32_t k = m->slot[i].hash & mask;
    while (s[k].v1) k = (k + 1) & mask;
    s[k] = m->slot[i];
  }
  bg_free(m->slot);
  m->slot = s;
  m->cap = cap;
  return 0;
}

int bg_map_reserve(bg_map *m, int n) {
  int cap = m->cap ? m->cap : 16;
  while (2 * (long)cap < 3 * (long)n) cap *= 2;
  return cap > m->cap ? rehash(m, cap) : 0;
}

int bg_map_insert(bg_map *m, int slot, uint32_t h, int val) {
  if (slot < 0 || 3 * ((long)m->n + 1) > 2 * (long)m->cap) {
    if (3 * ((long)m->n + 1) > 2 * (long)m->cap && rehash(m, m->cap ? 2 * m->cap : 16)) return -1;
    uint32_t mask = (uint32_t)m->cap - 1, k = h & mask;
    while (m->slot[k].v1) k = (k + 1) & mask;
    slot = (int)k;
  }
  m->slot[slot].hash = h;
  m->slot[slot].v1 = val + 1;
  m->n++;
  return 0;
}

int bg_map_add(bg_map *m, uint32_t h, int val) { return bg_map_insert(m, -1, h, val); }

void bg_map_free(bg_map *m) {
  bg_free(m->slot);
  memset(m, 0, sizeof *m);
}
