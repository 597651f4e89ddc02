/*
** ctba_kc.h -- inside the K&C tests: what the rig and its tests (ctba_kc.c) and the writers and
** the measured-data comparison (ctba_kc_write.c) share.  Not part of the application's
** interface (ctba.h).
*/
#ifndef CTBA_KC_H
#define CTBA_KC_H

#include "ctba.h"
#include "ctba_out.h"

#define NIN_PADS 6
/* How the load parameter a [N] drives the pads (value per unit a). */
typedef struct {
  const char *name, *key;
  const char *xname, *xunit, *xlabel;  /* abscissa column and plot label */
  double lo, hi;           /* nominal range of the abscissa, swept from lo to hi */
  int displacement;        /* 1: lo/hi are a displacement (scaled by a probe); 0: a [kN] */
  double pad[NIN_PADS];         /* pad input = pad[k] * a */
} kc_spec;

extern const kc_spec kc_specs[CTBA_KC_NTESTS];
/* A test by name ("brake-left") or JSON key ("brake_left"), or -1. */
int kc_test_lookup(const char *name);

/* Curve columns: the abscissa first, then these. */
#define KC_COLUMN_LIST(X)                                                                   \
  X(TOE_L, "toe_l", "deg") X(TOE_R, "toe_r", "deg") X(CAM_L, "camber_l", "deg")             \
  X(CAM_R, "camber_r", "deg") X(CAMG_L, "camber_ground_l", "deg")                           \
  X(CAMG_R, "camber_ground_r", "deg") X(ROLL, "roll_angle", "deg")                          \
  X(WCX_L, "wc_x_l", "mm") X(WCX_R, "wc_x_r", "mm") X(WCY_L, "wc_y_l", "mm")                \
  X(WCY_R, "wc_y_r", "mm") X(WCZ_L, "wc_z_l", "mm") X(WCZ_R, "wc_z_r", "mm")                \
  X(ZP_L, "z_pad_l", "mm") X(ZP_R, "z_pad_r", "mm") X(FZ_L, "F_pad_z_l", "N")               \
  X(FZ_R, "F_pad_z_r", "N") X(FY_L, "F_y_l", "N") X(FY_R, "F_y_r", "N") X(FX_L, "F_x_l", "N") \
  X(FX_R, "F_x_r", "N") X(MROLL, "roll_moment", "N m")

enum {
  COL_X,
#define X(id, name, unit) COL_##id,
  KC_COLUMN_LIST(X)
#undef X
  NCOL
};
/* Metrics: test, JSON key, label, unit, typical range (vehicle-data.md; "" if none). */
#define KC_METRIC_LIST(X)                                                                         \
  X(BUMP, "wheel_rate_N_per_mm", "wheel rate", "N/mm", "")                                        \
  X(BUMP, "bump_steer_deg_per_m", "bump steer (toe-in +)", "deg/m", "-2 .. +2")                   \
  X(BUMP, "bump_camber_deg_per_m", "bump camber (top-out +)", "deg/m", "")                        \
  X(ROLL, "roll_stiffness_Nm_per_deg", "roll stiffness", "N m/deg", "")                           \
  X(ROLL, "roll_steer_deg_per_deg", "roll steer (bumped wheel toe-in +)", "deg/deg", "+0.03 .. +0.10") \
  X(ROLL, "roll_camber_deg_per_deg", "roll camber to ground", "deg/deg", "0.5 .. 0.85")           \
  X(LATERAL, "lateral_stiffness_N_per_mm", "lateral stiffness", "N/mm", "")                       \
  X(LATERAL, "compliance_steer_deg_per_kN", "lateral compliance steer", "deg/kN", "-0.15 .. -0.05") \
  X(LATERAL, "camber_compliance_deg_per_kN", "lateral camber compliance", "deg/kN", "0.1 .. 0.3") \
  X(BRAKE_LEFT, "longitudinal_stiffness_N_per_mm", "longitudinal stiffness", "N/mm", "")          \
  X(BRAKE_LEFT, "compliance_steer_deg_per_kN.left", "brake steer, left wheel", "deg/kN", "-0.08 .. -0.02") \
  X(BRAKE_LEFT, "compliance_steer_deg_per_kN.right", "brake steer, right wheel", "deg/kN", "")    \
  X(BRAKE_RIGHT, "longitudinal_stiffness_N_per_mm", "longitudinal stiffness", "N/mm", "")         \
  X(BRAKE_RIGHT, "compliance_steer_deg_per_kN.left", "brake steer, left wheel", "deg/kN", "")     \
  X(BRAKE_RIGHT, "compliance_steer_deg_per_kN.right", "brake steer, right wheel", "deg/kN", "-0.08 .. -0.02")

typedef struct {
  ctba_kc_test test;
  const char *name, *label, *unit, *typical;
} kc_metric_def;
extern const kc_metric_def kc_metrics[];
extern const int kc_nmetrics;

/* Round-off floor of the angle slopes.  A curve that is zero by symmetry (the toe in parallel
** bump: both beam ends move alike) still comes out of the equilibrium solves with a residue of
** order 1e-15 deg, and its fitted slope (5e-14 deg/m) would be printed as if it meant
** something.  The natural scale of an angle slope in one test is the largest toe or camber on
** its curves over the span of the fit's abscissa; a slope below ZERO_SLOPE times that scale is
** far below the solver's tolerance (1e-9) and is reported as exactly 0. */
#define ZERO_SLOPE 1e-9

/* Least-squares slope of y over x (non-finite pairs skipped); NaN with fewer than 2 points or
** no spread in x. */
double kc_lsq_slope(const double *x, const double *y, size_t n);
/* Largest |toe| or |camber| (to body or ground) of the curves c[COL_*] over the span of x[]. */
double kc_angle_slope_scale(const double *const *c, const double *x, size_t n);
/* v, or 0 when it is zero to round-off at the given scale (also turns -0 into 0). */
double kc_snap_zero(double v, double scale);
/* Linear interpolation of the curve (x[], y[]) at xq; NaN outside it.  x may run either way. */
double kc_interp(const double *x, const double *y, size_t n, double xq);

#endif
