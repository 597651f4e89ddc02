/*
** ctba_dyn_write.c -- the time histories of a handling run, written: CSV and .mat tables, the
** two figures (response and tyre forces, after the paper's Fig. 9) and the step steer's JSON.
*/
#include "ctba_dyn.h"

#include <stdio.h>
#include <string.h>

static int add_lines(ctba_figure *f, const ctba_table *t, int panel, const char *title, const char *ylabel,
                     const int *cols, const char *const *labels, int ncols) {
  const double *tt = ctba_table_column(t, H_T);
  size_t n = ctba_table_nrows(t);
  int rc = ctba_figure_panel(f, panel, title, "time [s]", ylabel);
  for (int i = 0; i < ncols && !rc; i++)
    rc = ctba_figure_line(f, panel, labels ? labels[i] : NULL, tt, ctba_table_column(t, (size_t)cols[i]), n);
  return rc;
}

static int write_fig(const ctba_figure *f, const char *dir, const char *base, char *err, size_t errlen) {
  char path[4200];
  static const char *const ext[] = {"png", "svg"};
  for (int e = 0; e < 2; e++) {
    snprintf(path, sizeof path, "%s/%s.%s", dir, base, ext[e]);
    int rc = ctba_figure_write(f, path, err, errlen);
    if (rc) return rc;
  }
  return 0;
}

/* The paper's Fig. 9 channels and more: the steering input, the response (yaw rate, lateral
** acceleration, sideslip and roll each on its own axis: a sideslip of 0.04 deg next to a roll of
** 2.5 deg would be a flat line), rear-axle kinematics, speed; and the tyre forces.  In the tyre
** figure each wheel keeps one colour and line style in both panels: the normal loads are added
** fl, fr, rl, rr, the lateral forces leave the fl and fr slots empty (zero-point series) so that
** rl and rr line up, and the front axle (one force for both front tyres) comes fifth. */
int dyn_plot_hist(const ctba_table *t, const char *dir, const char *base, const char *title, char *err,
                     size_t errlen) {
  static const char *const lr[] = {"left (rl)", "right (rr)"};
  static const char *const corners[] = {"fl", "fr", "rl", "rr"};
  ctba_figure *f = ctba_figure_new(4, 2, title);
  if (!f) return bg_cli_err(err, errlen, BG_ENOMEM, "out of memory");
  ctba_figure_set_size(f, 1100, 1200);
  int c_d[] = {H_DELTA}, c_yaw[] = {H_YAW}, c_ay[] = {H_AY}, c_b[] = {H_BETA}, c_r[] = {H_ROLL}, c_sp[] = {H_SPEED};
  int c_toe[] = {H_TOE_RL, H_TOE_RR}, c_cam[] = {H_CAM_RL, H_CAM_RR};
  int rc = add_lines(f, t, 0, "steering input (front road-wheel angle, left +)", "delta [deg]", c_d, NULL, 1);
  if (!rc) rc = add_lines(f, t, 1, "yaw rate (left +)", "yaw rate [deg/s]", c_yaw, NULL, 1);
  if (!rc) rc = add_lines(f, t, 2, "lateral acceleration (left +)", "a_y [m/s^2]", c_ay, NULL, 1);
  if (!rc) rc = add_lines(f, t, 3, "forward speed", "speed [km/h]", c_sp, NULL, 1);
  if (!rc) rc = add_lines(f, t, 4, "sideslip angle at the CG", "sideslip [deg]", c_b, NULL, 1);
  if (!rc) rc = add_lines(f, t, 5, "body roll angle", "roll [deg]", c_r, NULL, 1);
  if (!rc) rc = add_lines(f, t, 6, "rear toe (toe-in +)", "toe [deg]", c_toe, lr, 2);
  if (!rc) rc = add_lines(f, t, 7, "rear camber (top-out +, to body)", "camber [deg]", c_cam, lr, 2);
  if (!rc) rc = write_fig(f, dir, base, err, errlen);
  else bg_cli_err(err, errlen, rc, "cannot build the figure");
  ctba_figure_free(&f);
  if (rc) return rc;
  char b2[256];
  snprintf(b2, sizeof b2, "%s_tyres", base);
  f = ctba_figure_new(1, 2, title);
  if (!f) return bg_cli_err(err, errlen, BG_ENOMEM, "out of memory");
  ctba_figure_set_size(f, 1100, 450);
  const double *tt = ctba_table_column(t, H_T);
  size_t n = ctba_table_nrows(t);
  int c_n[] = {H_N_FL, H_N_FR, H_N_RL, H_N_RR};
  rc = ctba_figure_panel(f, 0, "tyre lateral forces (left +)", "time [s]", "F_y [N]");
  for (int k = 0; k < 2 && !rc; k++) rc = ctba_figure_line(f, 0, NULL, tt, tt, 0);   /* fl, fr slots */
  if (!rc) rc = ctba_figure_line(f, 0, "rl", tt, ctba_table_column(t, H_FY_RL), n);
  if (!rc) rc = ctba_figure_line(f, 0, "rr", tt, ctba_table_column(t, H_FY_RR), n);
  if (!rc) rc = ctba_figure_line(f, 0, "front axle (fl + fr)", tt, ctba_table_column(t, H_FY_F), n);
  if (!rc) rc = add_lines(f, t, 1, "tyre normal loads", "N [N]", c_n, corners, 4);
  if (!rc) rc = write_fig(f, dir, b2, err, errlen);
  else bg_cli_err(err, errlen, rc, "cannot build the figure");
  ctba_figure_free(&f);
  return rc;
}

int dyn_write_tables(const ctba_table *t, const char *dir, const char *base, char *err, size_t errlen) {
  char path[4200];
  int rc = bg_cli_mkdir_p(dir, err, errlen);
  if (rc) return rc;
  snprintf(path, sizeof path, "%s/%s.csv", dir, base);
  if ((rc = ctba_table_write_csv(t, path, err, errlen))) return rc;
  snprintf(path, sizeof path, "%s/%s.mat", dir, base);
  return ctba_table_write_mat(t, path, err, errlen);
}

void dyn_json_files(bg_json *j, const char *base, int tyres) {
  static const char *const ext[] = {"csv", "mat", "png", "svg"};
  char name[300];
  bg_json_key(j, "files");
  bg_json_begin_array(j);
  for (int i = 0; i < 4; i++) {
    snprintf(name, sizeof name, "%s.%s", base, ext[i]);
    bg_json_string(j, name);
  }
  for (int i = 2; tyres && i < 4; i++) {
    snprintf(name, sizeof name, "%s_tyres.%s", base, ext[i]);
    bg_json_string(j, name);
  }
  bg_json_end_array(j);
}

int ctba_step_write(const ctba_step_result *r, const char *dir, bg_json *json, char *err, size_t errlen) {
  if (!r || !r->hist || !dir) return bg_cli_err(err, errlen, BG_EARG, "no step-steer result to write");
  int rc = dyn_write_tables(r->hist, dir, "step_steer", err, errlen);
  if (!rc) {
    /* the conditions from the histories: the final steer and the initial speed */
    const double *d = ctba_table_column(r->hist, H_DELTA), *u = ctba_table_column(r->hist, H_SPEED);
    size_t n = ctba_table_nrows(r->hist);
    char title[128];
    if (n && d && u)
      snprintf(title, sizeof title, "step steer %.3g deg, %.3g km/h", d[n - 1], u[0]);
    else
      snprintf(title, sizeof title, "step steer");
    rc = dyn_plot_hist(r->hist, dir, "step_steer", title, err, errlen);
  }
  if (rc || !json) return rc;
  ctba_step_json(r, json);
  dyn_json_files(json, "step_steer", 1);
  return 0;
}

void ctba_step_json(const ctba_step_result *r, bg_json *json) {
  bg_json_key(json, "metrics");
  bg_json_begin_object(json);
  for (int i = 0; i < r->nmetrics; i++) {
    bg_json_key(json, r->metrics[i].name);
    bg_json_number(json, r->metrics[i].value);
  }
  bg_json_end_object(json);
  bg_json_key(json, "run");
  bg_json_begin_object(json);
  bg_json_key(json, "settled");
  bg_json_bool(json, r->settled);
  bg_json_key(json, "speed_dev_max_kph");
  bg_json_number(json, r->speed_dev_max_kph);
  bg_json_key(json, "drive_torque_ss_N_m");
  bg_json_number(json, r->drive_torque_ss_Nm);
  bg_json_key(json, "drive_torque_max_N_m");
  bg_json_number(json, r->drive_torque_max_Nm);
  bg_json_end_object(json);
}

