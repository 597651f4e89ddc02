/*
** bg_units.c -- unit strings to SI and back, on top of udunits2.
**
** Model files, parameter files and the command line give quantities as `value unit` with the
** unit in udunits2 syntax ("kN/m", "N m/deg", "km/h"); everything inside the engine is SI.
** A bg_units context holds one unit system, read from udunits' own XML database when the context
** is made (some milliseconds), with udunits' messages silenced and two aliases it lacks added:
** "deg" (arc degree) and "kph" (km/h; udunits would otherwise read it as kilo-phot-hour).  A
** model makes its own context the first time it converts a unit (a bg_units_ref), unless a
** program shares one with bg_model_set_units (the ctba application makes one per run).  Radians are dimensionless in udunits, so
** "N m/deg" and "N m" both convert to "N m/rad".
**
** A conversion is a cv_converter between the parsed unit and a target: si_unit when the caller
** names one (after checking that the two are convertible), otherwise the unit's own SI base
** form (the product of base units under udunits' scale/offset layer, found with a visitor).
** Converters are kept in the context, in a small round-robin cache keyed by (direction, unit,
** target), since parsing and converter creation cost far more than the conversion itself.  A
** context is used by one thread at a time.
*/
#include "bg_units.h"

#include "bg_err.h"
#include "bg_mem.h"

#include <ctype.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <udunits2.h>

#define UNITS_CACHE_SIZE 32
#define UNITS_MAX_STR 256

typedef struct {
  int to_si;            /* 1: unit -> target, 0: target -> unit */
  char *unit;           /* trimmed unit text as given */
  char *target;         /* si_unit text, "" for the SI base form */
  cv_converter *cv;
} units_cache_entry;

struct bg_units {
  ut_system *sys;
  units_cache_entry cache[UNITS_CACHE_SIZE];
  int next;
};

/* Named quantities for messages, keyed by the SI definition udunits prints (UT_DEFINITION). */
static const struct { const char *definition, *quantity; } units_quantities[] = {
  {"kg", "mass"},
  {"m", "length"},
  {"s", "time"},
  {"rad", "angle"},
  {"1", "dimensionless number"},
  {"m2.kg", "moment of inertia"},
  {"m.s-1", "speed"},
  {"m.s-2", "acceleration"},
  {"s-1.rad", "angular velocity"},
  {"m.kg.s-2", "force"},
  {"m2.kg.s-2", "torque"},
  {"kg.s-2", "stiffness"},
  {"kg.s-1", "damping coefficient"},
  {"m2.kg.s-2.rad-1", "rotational stiffness"},
  {"m2.kg.s-1.rad-1", "rotational damping coefficient"},
  {"m.kg.s-2.rad-1", "cornering stiffness"},
  {"m-1.kg.s-2", "pressure or elastic modulus"},
  {"m4", "second moment of area"},
  {"m3.kg.s-2", "bending stiffness"},
};

/* Map an alias symbol to the unit that `definition` parses to. */
static void units_alias(ut_system *sys, const char *symbol, const char *definition) {
  ut_unit *u = ut_parse(sys, definition, UT_ASCII);
  if (!u) return;
  ut_map_symbol_to_unit(symbol, UT_ASCII, u);
  ut_free(u);
}

int bg_units_new(bg_units **out, char *err, size_t errlen) {
  bg_units *u;
  if (!out) return BG_EARG;
  *out = NULL;
  u = bg_calloc(1, sizeof *u);
  if (!u) {
    bg_strf(err, errlen, "out of memory");
    return BG_ENOMEM;
  }
  ut_set_error_message_handler(ut_ignore);
  u->sys = ut_read_xml(NULL);
  if (!u->sys) {
    bg_free(u);
    bg_strf(err, errlen, "the udunits2 unit database could not be read (set UDUNITS2_XML_PATH)");
    return BG_EUNIT;
  }
  units_alias(u->sys, "deg", "degree");
  units_alias(u->sys, "kph", "km/h");
  *out = u;
  return BG_OK;
}

void bg_units_free(bg_units **up) {
  bg_units *u;
  if (!up || !*up) return;
  u = *up;
  for (int i = 0; i < UNITS_CACHE_SIZE; i++) {
    units_cache_entry *e = &u->cache[i];
    if (e->cv) cv_free(e->cv);
    bg_free(e->unit);
    bg_free(e->target);
  }
  ut_free_system(u->sys);
  bg_free(u);
  *up = NULL;
}

int bg_units_ref_get(bg_units_ref *r, bg_units **u, char *err, size_t errlen) {
  int rc;
  if (!r->u) {
    if ((rc = bg_units_new(&r->u, err, errlen))) return rc;
    r->own = 1;
  }
  *u = r->u;
  return 0;
}

void bg_units_ref_set(bg_units_ref *r, bg_units *u) {
  bg_units_ref_free(r);
  r->u = u;
}

void bg_units_ref_free(bg_units_ref *r) {
  if (r->own) bg_units_free(&r->u);
  r->u = NULL;
  r->own = 0;
}

/* Copy s without leading and trailing blanks into buf; "" stays "". */
static int units_trim(const char *s, char *buf, size_t n) {
  size_t len;
  while (*s && isspace((unsigned char)*s)) s++;
  len = strlen(s);
  while (len > 0 && isspace((unsigned char)s[len - 1])) len--;
  if (len >= n) return -1;
  memcpy(buf, s, len);
  buf[len] = '\0';
  return 0;
}

/* Parse a trimmed unit string; "" is the dimensionless unit one.  Caller frees with ut_free. */
static ut_unit *units_parse(ut_system *sys, const char *text, char *err, size_t errlen) {
  ut_unit *u;
  if (text[0] == '\0') return ut_clone(ut_get_dimensionless_unit_one(sys));
  u = ut_parse(sys, text, UT_UTF8);
  if (!u) {
    ut_status st = ut_get_status();
    bg_strf(err, errlen, "cannot parse unit '%s'%s", text,
              st == UT_UNKNOWN ? ": unknown unit name"
              : st == UT_SYNTAX ? ": syntax error" : "");
  }
  return u;
}

/* ---- the SI base form of a unit: strip the scale/offset layer ---- */

static const ut_visitor units_si_visitor;

static ut_status units_visit_basic(const ut_unit *u, void *arg) {
  *(const ut_unit **)arg = u;
  return UT_SUCCESS;
}
static ut_status units_visit_product(const ut_unit *u, int count, const ut_unit *const *basics,
                                     const int *powers, void *arg) {
  (void)count; (void)basics; (void)powers;
  *(const ut_unit **)arg = u;
  return UT_SUCCESS;
}
static ut_status units_visit_galilean(const ut_unit *u, double scale, const ut_unit *under,
                                      double offset, void *arg) {
  (void)u; (void)scale; (void)offset;
  return ut_accept_visitor(under, &units_si_visitor, arg);
}
static ut_status units_visit_timestamp(const ut_unit *u, const ut_unit *tu, double origin,
                                       void *arg) {
  (void)u; (void)tu; (void)origin; (void)arg;
  return UT_BAD_ARG;
}
static ut_status units_visit_log(const ut_unit *u, double base, const ut_unit *ref, void *arg) {
  (void)u; (void)base; (void)ref; (void)arg;
  return UT_BAD_ARG;
}
static const ut_visitor units_si_visitor = {
  units_visit_basic, units_visit_product, units_visit_galilean, units_visit_timestamp,
  units_visit_log
};

static ut_unit *units_si_base(const ut_unit *u) {
  const ut_unit *base = NULL;
  if (ut_accept_visitor(u, &units_si_visitor, (void *)&base) != UT_SUCCESS || !base) return NULL;
  return ut_clone(base);
}

/* "a stiffness", "an angle", or NULL when the SI unit names no known quantity. */
static const char *units_quantity(const ut_unit *si) {
  char def[UNITS_MAX_STR];
  size_t i;
  int n = ut_format(si, def, sizeof def, UT_ASCII | UT_DEFINITION);
  if (n < 0 || (size_t)n >= sizeof def) return NULL;
  for (i = 0; i < sizeof units_quantities / sizeof units_quantities[0]; i++)
    if (strcmp(def, units_quantities[i].definition) == 0) return units_quantities[i].quantity;
  return NULL;
}

/* ---- converter cache ---- */

static cv_converter *units_cache_find(const bg_units *U, int to_si, const char *unit, const char *target) {
  int i;
  for (i = 0; i < UNITS_CACHE_SIZE; i++) {
    const units_cache_entry *e = &U->cache[i];
    if (e->cv && e->to_si == to_si && strcmp(e->unit, unit) == 0 && strcmp(e->target, target) == 0)
      return e->cv;
  }
  return NULL;
}

/* Take ownership of cv; if the entry cannot be stored the converter is still returned and the
** caller frees it (*owned = 1). */
static cv_converter *units_cache_put(bg_units *U, int to_si, const char *unit, const char *target,
                                     cv_converter *cv, int *owned) {
  units_cache_entry *e = &U->cache[U->next];
  char *u = bg_strdup(unit), *t = bg_strdup(target);
  if (!u || !t) {
    bg_free(u);
    bg_free(t);
    *owned = 1;
    return cv;
  }
  if (e->cv) cv_free(e->cv);
  bg_free(e->unit);
  bg_free(e->target);
  e->to_si = to_si;
  e->unit = u;
  e->target = t;
  e->cv = cv;
  U->next = (U->next + 1) % UNITS_CACHE_SIZE;
  *owned = 0;
  return cv;
}

/* Converter between unit and target (si_unit text or "" for the SI base form), either way. */
static cv_converter *units_converter(bg_units *U, int to_si, const char *unit_in, const char *si_unit,
                                     int *owned, char *err, size_t errlen) {
  char unit[UNITS_MAX_STR], target[UNITS_MAX_STR];
  ut_system *sys;
  ut_unit *u = NULL, *t = NULL;
  cv_converter *cv;

  *owned = 0;
  if (!unit_in) unit_in = "";
  if (units_trim(unit_in, unit, sizeof unit) || units_trim(si_unit ? si_unit : "", target, sizeof target)) {
    bg_strf(err, errlen, "unit string too long");
    return NULL;
  }
  if (si_unit && target[0] == '\0') strcpy(target, "1");  /* "" would mean the SI base form */
  cv = units_cache_find(U, to_si, unit, target);
  if (cv) return cv;
  sys = U->sys;
  u = units_parse(sys, unit, err, errlen);
  if (!u) return NULL;
  if (si_unit) {
    t = units_parse(sys, target, NULL, 0);
    if (!t) {
      bg_strf(err, errlen, "cannot parse the expected unit '%s'", target);
      ut_free(u);
      return NULL;
    }
    if (!ut_are_convertible(u, t)) {
      const char *q = units_quantity(t);
      if (q)
        bg_strf(err, errlen, "unit '%s' is not a%s %s: expected a unit convertible to %s",
                  unit, strchr("aeiou", q[0]) ? "n" : "", q, target);
      else
        bg_strf(err, errlen, "unit '%s' has the wrong dimension: expected a unit convertible to %s",
                  unit, target);
      ut_free(u);
      ut_free(t);
      return NULL;
    }
  } else {
    t = units_si_base(u);
    if (!t) {
      bg_strf(err, errlen, "unit '%s' has no SI equivalent (timestamp or logarithmic unit)", unit);
      ut_free(u);
      return NULL;
    }
  }
  cv = to_si ? ut_get_converter(u, t) : ut_get_converter(t, u);
  ut_free(u);
  ut_free(t);
  if (!cv) {
    bg_strf(err, errlen, "cannot convert unit '%s'", unit);
    return NULL;
  }
  return units_cache_put(U, to_si, unit, target, cv, owned);
}

int bg_units_to_si(bg_units *u, double value, const char *unit, const char *si_unit, double *si,
                   char *err, size_t errlen) {
  int owned;
  cv_converter *cv;
  if (!u) {
    bg_strf(err, errlen, "no unit system");
    return BG_EARG;
  }
  if (!si) {
    bg_strf(err, errlen, "no place for the result");
    return BG_EARG;
  }
  cv = units_converter(u, 1, unit, si_unit, &owned, err, errlen);
  if (!cv) return BG_EUNIT;
  *si = cv_convert_double(cv, value);
  if (owned) cv_free(cv);
  return BG_OK;
}

int bg_units_from_si(bg_units *u, double si, const char *unit, double *value, char *err, size_t errlen) {
  int owned;
  cv_converter *cv;
  if (!u) {
    bg_strf(err, errlen, "no unit system");
    return BG_EARG;
  }
  if (!value) {
    bg_strf(err, errlen, "no place for the result");
    return BG_EARG;
  }
  cv = units_converter(u, 0, unit, NULL, &owned, err, errlen);
  if (!cv) return BG_EUNIT;
  *value = cv_convert_double(cv, si);
  if (owned) cv_free(cv);
  return BG_OK;
}
