/*
** ctba_dyn.h -- inside the handling simulations: what the run (ctba_dyn.c), the scenario
** language (ctba_scenario.c) and the writers of time histories (ctba_dyn_write.c) share.  Not
** part of the application's interface (ctba.h).
**
** An input channel (dyn_chan) is a list of terms summed at each call: ramps and steps,
** half-cosine bumps and potholes (as road vertical velocity), and CSV series.  A run (dyn_run)
** is the compiled vehicle, its seven input channels, the recorded columns (HIST_LIST, in display
** units) and the table they go into.
*/
#ifndef CTBA_DYN_H
#define CTBA_DYN_H

#include "ctba.h"
#include "ctba_out.h"

#define DEG (180.0 / 3.14159265358979323846)
#define PI 3.14159265358979323846
#define KPH 3.6
#define SS_WINDOW 0.5          /* steady state: mean over the last 0.5 s */
#define DEFAULT_GAIN 1500.0    /* N m s/m, see docs/dynamics.md */

typedef enum { TERM_RAMP, TERM_BUMP, TERM_SERIES } term_kind;

typedef struct {
  size_t n;
  double *t, *v;               /* v: value (SI) at t, t increasing */
} dyn_series;

typedef struct {
  term_kind kind;
  double at;                   /* start time (s), delay included */
  double amp;                  /* RAMP: final value; BUMP: height (m, negative: pothole) */
  double dur;                  /* RAMP: ramp time (0 = step); BUMP: time to cross it (s) */
  const dyn_series *ser;       /* SERIES: values, shifted by at */
  int deriv;                   /* SERIES: feed d(value)/dt (a height profile) */
} dyn_term;

typedef struct {
  dyn_term *terms;
  int nterms, cap;
} dyn_chan;


/* Append a term to a channel (0 or BG_ENOMEM). */
int chan_add(dyn_chan *c, const dyn_term *k);

enum { IN_VFL, IN_VFR, IN_VRL, IN_VRR, IN_DELTA, IN_TAURL, IN_TAURR, NIN };

/* Recorded columns: name, unit, model output (NULL: computed), scale to the display unit. */
#define HIST_LIST(X)                                         \
  X(T, "t", "s", NULL, 1)                                    \
  X(DELTA, "delta", "deg", NULL, DEG)                        \
  X(YAW, "yaw_rate", "deg/s", "yaw_rate", DEG)               \
  X(AY, "lat_accel", "m/s^2", "lat_accel", 1)                \
  X(BETA, "sideslip", "deg", "sideslip", DEG)                \
  X(ROLL, "roll", "deg", "roll", DEG)                        \
  X(SPEED, "speed", "km/h", "U", KPH)                        \
  X(TOE_RL, "toe_rl", "deg", "toe_rl", DEG)                  \
  X(TOE_RR, "toe_rr", "deg", "toe_rr", DEG)                  \
  X(CAM_RL, "camber_rl", "deg", "camber_rl", DEG)            \
  X(CAM_RR, "camber_rr", "deg", "camber_rr", DEG)            \
  X(FY_F, "Fy_f", "N", "Fy_f", 1)                            \
  X(FY_RL, "Fy_rl", "N", "Fy_rl", 1)                         \
  X(FY_RR, "Fy_rr", "N", "Fy_rr", 1)                         \
  X(FX_RL, "Fx_rl", "N", "Fx_rl", 1)                         \
  X(FX_RR, "Fx_rr", "N", "Fx_rr", 1)                         \
  X(N_FL, "N_fl", "N", "N_fl", 1)                            \
  X(N_FR, "N_fr", "N", "N_fr", 1)                            \
  X(N_RL, "N_rl", "N", "N_rl", 1)                            \
  X(N_RR, "N_rr", "N", "N_rr", 1)                            \
  X(TQ_RL, "drive_torque_rl", "N m", NULL, 1)                \
  X(TQ_RR, "drive_torque_rr", "N m", NULL, 1)                \
  X(V_FL, "v_road_fl", "m/s", NULL, 1)                       \
  X(V_FR, "v_road_fr", "m/s", NULL, 1)                       \
  X(V_RL, "v_road_rl", "m/s", NULL, 1)                       \
  X(V_RR, "v_road_rr", "m/s", NULL, 1)

enum {
#define X(id, name, unit, out, scale) H_##id,
  HIST_LIST(X)
#undef X
  NHIST
};
typedef struct {
  const char *name, *unit, *out;
  double scale;
} dyn_hist_col;
extern const dyn_hist_col hist_cols[NHIST];

typedef struct {
  bg_model *m;
  dyn_chan chan[NIN];
  int in_idx[NIN];
  int out_idx[NHIST];
  int ip_u0, ip_gain;
  double u0, gain;
  double t_end, dt;            /* run length, sample interval */
  int keep_every;              /* rows kept in the table: every k-th sample */
  long nsample;                /* samples seen */
  ctba_table *tab;
  /* optional fine-grid copies for the analysis */
  double *ft, *fyaw, *fay;
  size_t fn, fcap;
  ctba_progress prog;
  int progress;
  int fail;                    /* a status from inside the callback */
} dyn_run;


/* Look up the inputs, outputs and parameters by name and make the table (run_free undoes). */
int run_bind(dyn_run *r, bg_model *m, char *err, size_t errlen);
/* Equilibrium at U0 with zero inputs, then the channels in, then the integration. */
int run_sim(dyn_run *r, const bg_sim_opts *so, char *err, size_t errlen);
void run_free(dyn_run *r);

/* The writers (ctba_dyn_write.c): DIR/BASE.csv and .mat; the two figures BASE.png/.svg and
** BASE_tyres.png/.svg; the "files" member of a JSON summary. */
int dyn_write_tables(const ctba_table *t, const char *dir, const char *base, char *err, size_t errlen);
int dyn_plot_hist(const ctba_table *t, const char *dir, const char *base, const char *title, char *err,
                  size_t errlen);
void dyn_json_files(bg_json *j, const char *base, int tyres);

#endif
