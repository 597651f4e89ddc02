/*
** bg_units.c -- unit strings to SI and back, on top of udunits2.
**
** Model files, parameter files and the command line give quantities as `value unit` with the
** unit in udunits2 syntax ("kN/m", "N m/deg", "km/h"); everything inside the engine is SI.
** The unit system is read once, lazily, from udunits' own XML database, with its messages
** silenced, and two aliases it lacks are added: "deg" (arc degree) and "kph" (km/h; udunits
** would otherwise read it as kilo-phot-hour).  Radians are dimensionless in udunits, so
** "N m/deg" and "N m" both convert to "N m/rad".
**
** A conversion is a cv_converter between the parsed unit and a target: si_unit when the caller
** names one (after checking that the two are convertible), otherwise the unit's own SI base
** form (the product of base units under udunits' scale/offset layer, found with a visitor).
** Converters are kept in a small round-robin cache keyed by (direction, unit, target), since
** parsing and converter creation cost far more than the conversion itself.  The system and the
** cache are released at exit.  Not thread-safe.
*/
#include "bg.h"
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

static ut_system *units_sys = NULL;
static int units_load_failed = 0;
static units_cache_entry units_cache[UNITS_CACHE_SIZE];
static int units_cache_next = 0;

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

static void units_err(char *err, size_t errlen, const char *fmt, ...) {
  va_list ap;
  if (!err || errlen == 0) return;
  va_start(ap, fmt);
  vsnprintf(err, errlen, fmt, ap);
  va_end(ap);
}

static void units_cleanup(void) {
  int i;
  for (i = 0; i < UNITS_CACHE_SIZE; i++) {
    units_cache_entry *e = &units_cache[i];
    if (e->cv) cv_free(e->cv);
    bg_free(e->unit);
    bg_free(e->target);
    memset(e, 0, sizeof *e);
  }
  if (units_sys) ut_free_system(units_sys);
  units_sys = NULL;
}

/* Map an alias symbol to the unit that `definition` parses to. */
static void units_alias(const char *symbol, const char *definition) {
  ut_unit *u = ut_parse(units_sys, definition, UT_ASCII);
  if (!u) return;
  ut_map_symbol_to_unit(symbol, UT_ASCII, u);
  ut_free(u);
}

static ut_system *units_system(char *err, size_t errlen) {
  if (units_sys) return units_sys;
  if (units_load_failed) {
    units_err(err, errlen, "the udunits2 unit database could not be read");
    return NULL;
  }
  ut_set_error_message_handler(ut_ignore);
  units_sys = ut_read_xml(NULL);
  if (!units_sys) {
    units_load_failed = 1;
    units_err(err, errlen, "the udunits2 unit database could not be read (set UDUNITS2_XML_PATH)");
    return NULL;
  }
  units_alias("deg", "degree");
  units_alias("kph", "km/h");
  atexit(units_cleanup);
  return units_sys;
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
    units_err(err, errlen, "cannot parse unit '%s'%s", text,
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

static cv_converter *units_cache_find(int to_si, const char *unit, const char *target) {
  int i;
  for (i = 0; i < UNITS_CACHE_SIZE; i++) {
    const units_cache_entry *e = &units_cache[i];
    if (e->cv && e->to_si == to_si && strcmp(e->unit, unit) == 0 && strcmp(e->target, target) == 0)
      return e->cv;
  }
  return NULL;
}

/* Take ownership of cv; if the entry cannot be stored the converter is still returned and the
** caller frees it (*owned = 1). */
static cv_converter *units_cache_put(int to_si, const char *unit, const char *target,
                                     cv_converter *cv, int *owned) {
  units_cache_entry *e = &units_cache[units_cache_next];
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
  units_cache_next = (units_cache_next + 1) % UNITS_CACHE_SIZE;
  *owned = 0;
  return cv;
}

/* Converter between unit and target (si_unit text or "" for the SI base form), either way. */
static cv_converter *units_converter(int to_si, const char *unit_in, const char *si_unit,
                                     int *owned, char *err, size_t errlen) {
  char unit[UNITS_MAX_STR], target[UNITS_MAX_STR];
  ut_system *sys;
  ut_unit *u = NULL, *t = NULL;
  cv_converter *cv;

  *owned = 0;
  if (!unit_in) unit_in = "";
  if (units_trim(unit_in, unit, sizeof unit) || units_trim(si_unit ? si_unit : "", target, sizeof target)) {
    units_err(err, errlen, "unit string too long");
    return NULL;
  }
  if (si_unit && target[0] == '\0') strcpy(target, "1");  /* "" would mean the SI base form */
  cv = units_cache_find(to_si, unit, target);
  if (cv) return cv;
  sys = units_system(err, errlen);
  if (!sys) return NULL;
  u = units_parse(sys, unit, err, errlen);
  if (!u) return NULL;
  if (si_unit) {
    t = units_parse(sys, target, NULL, 0);
    if (!t) {
      units_err(err, errlen, "cannot parse the expected unit '%s'", target);
      ut_free(u);
      return NULL;
    }
    if (!ut_are_convertible(u, t)) {
      const char *q = units_quantity(t);
      if (q)
        units_err(err, errlen, "unit '%s' is not a%s %s: expected a unit convertible to %s",
                  unit, strchr("aeiou", q[0]) ? "n" : "", q, target);
      else
        units_err(err, errlen, "unit '%s' has the wrong dimension: expected a unit convertible to %s",
                  unit, target);
      ut_free(u);
      ut_free(t);
      return NULL;
    }
  } else {
    t = units_si_base(u);
    if (!t) {
      units_err(err, errlen, "unit '%s' has no SI equivalent (timestamp or logarithmic unit)", unit);
      ut_free(u);
      return NULL;
    }
  }
  cv = to_si ? ut_get_converter(u, t) : ut_get_converter(t, u);
  ut_free(u);
  ut_free(t);
  if (!cv) {
    units_err(err, errlen, "cannot convert unit '%s'", unit);
    return NULL;
  }
  return units_cache_put(to_si, unit, target, cv, owned);
}

int bg_units_to_si(double value, const char *unit, const char *si_unit, double *si,
                   char *err, size_t errlen) {
  int owned;
  cv_converter *cv;
  if (!si) {
    units_err(err, errlen, "no place for the result");
    return BG_EARG;
  }
  cv = units_converter(1, unit, si_unit, &owned, err, errlen);
  if (!cv) return BG_EUNIT;
  *si = cv_convert_double(cv, value);
  if (owned) cv_free(cv);
  return BG_OK;
}

int bg_units_from_si(double si, const char *unit, double *value, char *err, size_t errlen) {
  int owned;
  cv_converter *cv;
  if (!value) {
    units_err(err, errlen, "no place for the result");
    return BG_EARG;
  }
  cv = units_converter(0, unit, NULL, &owned, err, errlen);
  if (!cv) return BG_EUNIT;
  *value = cv_convert_double(cv, si);
  if (owned) cv_free(cv);
  return BG_OK;
}
