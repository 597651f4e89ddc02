/*
** ctba_params.h -- the vehicle parameter set of the ctba application.
**
** One table (CTBA_PARAM_LIST) names every parameter of the vehicle model: its ASCII name after
** Table 1 of McCrone, Margolis & Kim (2019), its LaTeX and Unicode symbols, its kind (which
** fixes the SI unit used for storage, display and dimension checks), the section it is printed
** in, sign rules, the default value and where that default comes from.  A ctba_params set holds
** one SI value per parameter and remembers which values were given explicitly (by a file, a
** --set option or ctba_params_set) and where, so later checks can point at the line to fix.
**
** Derivation rules (applied after every read/--set, checked by ctba_params_validate):
**   m_t = m_s + 4 m_us   m_t is derived unless given.  If m_t is given and m_s is not,
**                        m_s = m_t - 4 m_us.  If both are given they must agree within
**                        1e-9 m_t, or the set is refused.
**   k_trb = beam_G beam_J / L_b   when beam_J is given (beam_J has no default).  If k_trb is
**                        also given the two must agree within 1e-9, or the set is refused.
**   EI_p = beam_E beam_I_p,  EI_s = beam_E beam_I_s   likewise, triggered by beam_I_p / beam_I_s.
**   beam_E, beam_G (default: steel) and L_b alone never change k_trb or EI_p/EI_s.
**
** Parameter file format (also read by --set, one assignment per option):
**
**   # comment                        '#' starts a comment anywhere on a line
**   name = value [unit]              e.g.  k_sf = 21.9 kN/m    k_tx = 1.2e3 N m/deg
**                                          m_s = 1280 kg       L_T = 450 mm
**
** value is a decimal number (sign, digits, point, exponent; no arithmetic).  unit is any
** udunits2 unit string (spaces or '.' multiply, '/' divides, '^' or a digit raises to a power;
** "deg" and "kph" are understood); no unit means the parameter's SI unit.  A unit of the wrong
** dimension is refused.  Assigning one parameter twice in one file is an error; a later file or
** --set overrides earlier ones.  Errors read "FILE:LINE:COL: error: MESSAGE" with COL the 1-based
** column of the offending token; a --set string reports "--set:1:COL".
**
** Ownership: a set comes from ctba_params_new and is freed with ctba_params_free.  Strings
** returned (names, units, messages) are static or owned by the set.
*/
#ifndef CTBA_PARAMS_H
#define CTBA_PARAMS_H

#include <stdio.h>

#include "bg.h"

/* Kinds of quantity: id, name used in messages, SI unit (udunits syntax). */
#define CTBA_PARAM_KIND_LIST(X)                                   \
  X(MASS, "mass", "kg")                                           \
  X(INERTIA, "moment of inertia", "kg m^2")                       \
  X(LENGTH, "length", "m")                                        \
  X(ACCEL, "acceleration", "m/s^2")                               \
  X(STIFFNESS, "stiffness", "N/m")                                \
  X(DAMPING, "damping coefficient", "N s/m")                      \
  X(ROT_STIFFNESS, "rotational stiffness", "N m/rad")             \
  X(ROT_DAMPING, "rotational damping coefficient", "N m s/rad")   \
  X(CORNERING, "cornering stiffness", "N/rad")                    \
  X(RATIO, "dimensionless number", "1")                           \
  X(ANGLE, "angle", "rad")                                        \
  X(MODULUS, "elastic modulus", "Pa")                             \
  X(AREA_MOMENT, "second moment of area", "m^4")                  \
  X(BENDING, "bending stiffness", "N m^2")

typedef enum {
#define X(id, name, unit) CTBA_KIND_##id,
  CTBA_PARAM_KIND_LIST(X)
#undef X
  CTBA_NKINDS
} ctba_param_kind;

/* Sections of a written parameter file, in order. */
#define CTBA_PARAM_SECTION_LIST(X)              \
  X(MASS, "masses and inertias")                \
  X(GEOMETRY, "geometry")                       \
  X(SPRINGS, "springs and dampers")             \
  X(TYRES, "tyres")                             \
  X(BEAM, "twist beam and bushings")

typedef enum {
#define X(id, title) CTBA_SEC_##id,
  CTBA_PARAM_SECTION_LIST(X)
#undef X
  CTBA_NSECTIONS
} ctba_param_section;

/* Flags. */
#define CTBA_PF_POS 1u       /* must be > 0 */
#define CTBA_PF_NONNEG 2u    /* must be >= 0 */
#define CTBA_PF_OPTIONAL 4u  /* no default: unset until given (value NaN) */
#define CTBA_PF_AUX 8u       /* input to a derivation only, not a parameter of the bond graph */

/* The parameters: id, name, LaTeX symbol, Unicode symbol, kind, section, flags, default (SI),
** meaning, source of the default ("est." where estimated; see docs/parameters.md). */
#define CTBA_PARAM_LIST(X)                                                                     \
  /* ---- masses and inertias ---- */                                                        \
  X(M_S, "m_s", "m_s", "m_s", MASS, MASS, CTBA_PF_POS, 1279.8,                               \
    "sprung mass", "m_t - 4 m_us")                                                           \
  X(M_T, "m_t", "m_t", "m_t", MASS, MASS, CTBA_PF_POS, 1411.0,                               \
    "total mass of the vehicle", "Elantra curb 1275 kg + 136 kg cargo (openpilot)")          \
  X(M_US, "m_us", "m_{us}", "m_us", MASS, MASS, CTBA_PF_POS, 32.8,                           \
    "unsprung mass at each of the 4 corners", "CommonRoad vehicle 1")                        \
  X(J_X, "J_x", "J_x", "J_x", INERTIA, MASS, CTBA_PF_POS, 450.0,                             \
    "sprung-mass roll moment of inertia", "est. (NHTSA regression)")                         \
  X(J_Z, "J_z", "J_z", "J_z", INERTIA, MASS, CTBA_PF_POS, 2700.0,                            \
    "yaw moment of inertia", "NHTSA regression / yaw index")                                 \
  X(J_W, "J_w", "J_\\omega", "J_ω", INERTIA, MASS, CTBA_PF_POS, 0.9,                         \
    "tyre spin (rotational) moment of inertia", "est.")                                      \
  X(J_WD, "J_wd", "J_{\\omega d}", "J_ωd", INERTIA, MASS, CTBA_PF_POS, 0.45,                 \
    "tyre diametral moment of inertia", "est. (thin disc, J_w / 2)")                         \
  X(G, "g", "g", "g", ACCEL, MASS, CTBA_PF_POS, 9.80665,                                     \
    "acceleration due to gravity", "standard gravity")                                       \
  /* ---- geometry ---- */                                                                   \
  X(A, "a", "a", "a", LENGTH, GEOMETRY, CTBA_PF_POS, 1.08,                                   \
    "x-distance from sprung-mass CG to front axle", "openpilot Elantra (0.4 L, L = 2.70 m)") \
  X(B, "b", "b", "b", LENGTH, GEOMETRY, CTBA_PF_POS, 1.17,                                   \
    "x-distance from sprung-mass CG to trailing-arm bushing",                                \
    "CG to rear axle 1.62 m (openpilot Elantra) - L_T")                                      \
  X(W2, "w2", "w_2", "w_2", LENGTH, GEOMETRY, CTBA_PF_POS, 0.775,                            \
    "half track width (y-distance of a tyre contact patch from the centre line)",            \
    "est. for the class")                                                                    \
  X(T_F, "t_f", "t_f", "t_f", LENGTH, GEOMETRY, CTBA_PF_POS, 0.775,                          \
    "front and rear half track (front roll-moment arm)", "est. (= w2)")                      \
  X(H_G, "h_g", "h_g", "h_g", LENGTH, GEOMETRY, CTBA_PF_POS, 0.265,                          \
    "z-distance from wheel centre to sprung-mass CG", "NHTSA CG height 0.57 m - R_wh")       \
  X(R_WH, "R_wh", "R_{wh}", "R_wh", LENGTH, GEOMETRY, CTBA_PF_POS, 0.305,                    \
    "tyre rolling radius", "205/55R16, loaded")                                              \
  X(L_T, "L_T", "L_T", "L_T", LENGTH, GEOMETRY, CTBA_PF_POS, 0.45,                           \
    "trailing-arm length, bushing to wheel centre", "est. (0.40 - 0.55 m)")                  \
  X(L_1, "L_1", "L_1", "L_1", LENGTH, GEOMETRY, CTBA_PF_POS, 0.18,                           \
    "distance along the trailing arm from bushing to twist beam", "est. (40 % of L_T)")      \
  X(L_0, "L_0", "L_0", "L_0", LENGTH, GEOMETRY, CTBA_PF_NONNEG, 0.15,                        \
    "distance from trailing arm to wheel centre along the wheel axis",                       \
    "est. (chosen with k_ty and theta_0 for typical K&C; docs/parameters.md)")               \
  X(THETA_0, "theta_0", "\\theta_0", "θ_0", ANGLE, GEOMETRY, 0, 0.13962634015954636,        \
    "design angle of the trailing arm about y (beam end above the bushing +): couples arm "   \
    "swing to fore-aft beam-end motion (roll steer)", "est. (8 deg, chosen for typical roll steer; docs/model.md)")   \
  /* ---- springs and dampers ---- */                                                        \
  X(K_SF, "k_sf", "k_{sf}", "k_sf", STIFFNESS, SPRINGS, CTBA_PF_POS, 21900.0,                \
    "front suspension stiffness (wheel rate per corner)", "CommonRoad vehicle 1")            \
  X(K_SR, "k_sr", "k_{sr}", "k_sr", STIFFNESS, SPRINGS, CTBA_PF_POS, 21900.0,                \
    "rear suspension stiffness (wheel rate per corner)", "CommonRoad vehicle 1")             \
  X(B_SF, "b_sf", "b_{sf}", "b_sf", DAMPING, SPRINGS, CTBA_PF_NONNEG, 1459.0,                \
    "front suspension damping coefficient per corner", "CommonRoad vehicle 1")               \
  X(B_SR, "b_sr", "b_{sr}", "b_sr", DAMPING, SPRINGS, CTBA_PF_NONNEG, 1459.0,                \
    "rear suspension damping coefficient per corner", "CommonRoad vehicle 1")                \
  X(K_TRBF, "k_trbf", "k_{\\tau rbf}", "k_τrbf", ROT_STIFFNESS, SPRINGS, CTBA_PF_NONNEG,     \
    12880.0, "front roll bar stiffness", "CommonRoad vehicle 1")                             \
  X(K_T, "k_t", "k_t", "k_t", STIFFNESS, SPRINGS, CTBA_PF_POS, 189800.0,                     \
    "tyre vertical stiffness", "CommonRoad vehicle 1")                                       \
  /* ---- tyres ---- */                                                                      \
  X(C_ALPHA_F, "C_alpha_f", "C_{\\alpha f}", "C_αf", CORNERING, TYRES, CTBA_PF_POS, 55000.0, \
    "cornering stiffness per front tyre", "Abe, Vehicle Handling Dynamics")                  \
  X(C_ALPHA_R, "C_alpha_r", "C_{\\alpha r}", "C_αr", CORNERING, TYRES, CTBA_PF_POS, 60000.0, \
    "cornering stiffness per rear tyre", "Abe, Vehicle Handling Dynamics")                   \
  X(MU, "mu", "\\mu", "μ", RATIO, TYRES, CTBA_PF_POS, 20.0,                                  \
    "longitudinal slip stiffness per unit load (F = mu s N)", "CommonRoad Pacejka p_kx1 = 22.3") \
  /* ---- twist beam and bushings ---- */                                                    \
  X(K_TRB, "k_trb", "k_{\\tau rb}", "k_τrb", ROT_STIFFNESS, BEAM, CTBA_PF_POS, 1080.0,       \
    "twist-beam torsional stiffness G J / L_b (rear roll bar)",                              \
    "Adams/Chassis twist-beam example")                                                      \
  X(L_B, "L_b", "L_b", "L_b", LENGTH, BEAM, CTBA_PF_POS, 1.25,                               \
    "twist-beam length between the trailing arms", "est. (2 (w2 - L_0); range 1.3 - 1.6 m)") \
  X(EI_P, "EI_p", "EI_p", "EI_p", BENDING, BEAM, CTBA_PF_POS, 3.9e4,                         \
    "twist-beam bending stiffness, primary (y-z plane)", "Adams/Chassis twist-beam example") \
  X(EI_S, "EI_s", "EI_s", "EI_s", BENDING, BEAM, CTBA_PF_POS, 3.9e4,                         \
    "twist-beam bending stiffness, secondary (x-y plane)",                                   \
    "Adams/Chassis twist-beam example")                                                      \
  X(BEAM_E, "beam_E", "E", "E", MODULUS, BEAM, CTBA_PF_POS | CTBA_PF_AUX, 210e9,             \
    "twist-beam Young's modulus", "steel")                                                   \
  X(BEAM_G, "beam_G", "G", "G", MODULUS, BEAM, CTBA_PF_POS | CTBA_PF_AUX, 80.8e9,            \
    "twist-beam shear modulus", "steel, E / (2 (1 + 0.3))")                                  \
  X(BEAM_J, "beam_J", "J_b", "J_b", AREA_MOMENT, BEAM,                                       \
    CTBA_PF_POS | CTBA_PF_AUX | CTBA_PF_OPTIONAL, 0.0,                                       \
    "twist-beam torsion constant (sets k_trb = beam_G beam_J / L_b)", "none")                \
  X(BEAM_I_P, "beam_I_p", "I_p", "I_p", AREA_MOMENT, BEAM,                                   \
    CTBA_PF_POS | CTBA_PF_AUX | CTBA_PF_OPTIONAL, 0.0,                                       \
    "twist-beam second moment of area, primary plane (sets EI_p)", "none")                   \
  X(BEAM_I_S, "beam_I_s", "I_s", "I_s", AREA_MOMENT, BEAM,                                   \
    CTBA_PF_POS | CTBA_PF_AUX | CTBA_PF_OPTIONAL, 0.0,                                       \
    "twist-beam second moment of area, secondary plane (sets EI_s)", "none")                 \
  X(K_TX, "k_tx", "k_{\\tau x}", "k_τx", ROT_STIFFNESS, BEAM, CTBA_PF_POS, 9.0e4,            \
    "trailing-arm bushing rotational stiffness about body x", "est. placeholder, tuned later") \
  X(K_TY, "k_ty", "k_{\\tau y}", "k_τy", ROT_STIFFNESS, BEAM, CTBA_PF_POS, 9.0e4,            \
    "trailing-arm bushing rotational stiffness about body z (toe)", "est. placeholder, tuned later") \
  X(B_TX, "b_tx", "b_{\\tau x}", "b_τx", ROT_DAMPING, BEAM, CTBA_PF_NONNEG, 100.0,           \
    "trailing-arm bushing rotational damping about body x", "est. placeholder, tuned later") \
  X(B_TY, "b_ty", "b_{\\tau y}", "b_τy", ROT_DAMPING, BEAM, CTBA_PF_NONNEG, 200.0,           \
    "trailing-arm bushing rotational damping about body z (toe)", "est. placeholder, tuned later")

typedef enum {
#define X(id, name, latex, uni, kind, sec, flags, def, meaning, source) CTBA_P_##id,
  CTBA_PARAM_LIST(X)
#undef X
  CTBA_NPARAMS
} ctba_param_id;

/* Static description of one parameter. */
typedef struct {
  const char *name;         /* "k_trb" */
  const char *latex;        /* "k_{\\tau rb}" */
  const char *symbol;       /* Unicode, "k_τrb" */
  const char *unit;         /* SI unit in udunits syntax: storage, display and dimension check */
  ctba_param_kind kind;
  ctba_param_section section;
  unsigned flags;           /* CTBA_PF_* */
  double def;               /* default, SI (NaN for CTBA_PF_OPTIONAL) */
  const char *meaning;
  const char *source;       /* where the default comes from */
} ctba_param_info;

/* Table access.  ctba_param_info_get returns NULL for an id out of range; ctba_param_lookup
** returns the id of an exact name or -1. */
const ctba_param_info *ctba_param_info_get(int id);
int ctba_param_lookup(const char *name);
const char *ctba_param_kind_name(ctba_param_kind kind);
const char *ctba_param_section_title(ctba_param_section section);

typedef struct ctba_params ctba_params;

/* A set with every default.  NULL when out of memory or when udunits' database cannot be read.  Free with ctba_params_free. */
ctba_params *ctba_params_new(void);
void ctba_params_free(ctba_params **p);      /* accepts NULL; clears *p */
/* The set's unit system (made with the set, NULL when out of memory or udunits' database cannot
** be read, when ctba_params_new fails too): it converts the units of files and --set, and the
** compositions built for the set share it. */
bg_units *ctba_params_units(const ctba_params *p);
/* Last error, "FILE:LINE:COL: error: MESSAGE" (or "error: MESSAGE" with no location); "" if
** none.  Owned by the set, valid until the next call on it. */
const char *ctba_params_errmsg(const ctba_params *p);

/* Make dst a copy of src: every value, which were given and where (so messages point at the
** same lines), as if the same files and --set had been read into dst.  dst keeps its own unit
** system.  A server that holds one set per thread resets it to its base design this way before
** each request's overrides.  BG_OK, BG_EARG or BG_ENOMEM (dst then unchanged). */
int ctba_params_copy(ctba_params *dst, const ctba_params *src);

/* Read a parameter file / text (name is used in messages).  On any error the set is left as it
** was.  Status: BG_OK, BG_EIO, BG_ESYNTAX (missing '=', bad number), BG_ENAME (unknown name,
** duplicate), BG_EUNIT, BG_EVALUE (sign), BG_ENOMEM. */
int ctba_params_read_file(ctba_params *p, const char *path);
int ctba_params_read_string(ctba_params *p, const char *name, const char *text);
/* One --set override "NAME=VALUE[unit]", e.g. "k_sf=25kN/m"; same rules as a file line. */
int ctba_params_set_string(ctba_params *p, const char *assignment);
/* Set one value explicitly, SI. */
int ctba_params_set(ctba_params *p, int id, double si);

/* Apply the derivation rules and check signs, consistency and buildable geometry
** (L_1 < L_T, L_0 < w2, L_b < 2 w2, a + b > 0, ...).  Call after the last read/--set and before
** building the model.  BG_OK or BG_EVALUE with the message pointing at the latest assignment
** involved. */
int ctba_params_validate(ctba_params *p);

/* Values in SI (NaN for an unset optional parameter or a bad id). */
double ctba_params_get(const ctba_params *p, int id);
int ctba_params_get_by_name(const ctba_params *p, const char *name, double *si); /* BG_ENAME */
int ctba_params_is_explicit(const ctba_params *p, int id);
int ctba_params_is_derived(const ctba_params *p, int id);

/* Iteration over every parameter in table order:
**   int pos = 0; ctba_param_item it;
**   while (ctba_params_next(p, &pos, &it)) if (it.model && it.set) bg_model_set(m, it.name, it.value);
*/
typedef struct {
  int id;
  const char *name, *unit, *meaning;
  double value;             /* SI */
  int set;                  /* 0 for an unset optional parameter */
  int model;                /* 1 for parameters of the bond graph, 0 for derivation inputs */
  int is_explicit, derived;
} ctba_param_item;
int ctba_params_next(const ctba_params *p, int *pos, ctba_param_item *item);

/* Write the set as a parameter file that reads back to the same values: every parameter in its
** SI unit with its meaning and symbol, by section; derived and unset ones as comments.
** BG_OK or BG_EIO. */
int ctba_params_write(const ctba_params *p, FILE *out);

#endif
