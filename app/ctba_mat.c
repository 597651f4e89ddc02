/*
** ctba_mat.c -- column tables as MATLAB MAT 5 files through libmatio (see ctba_out.h).
**
** matio opens its file by name, so it writes the temporary of a bg_afile (opened "named"),
** which is renamed over the destination only when the file is complete.
*/
#ifndef _POSIX_C_SOURCE
#define _POSIX_C_SOURCE 200809L
#endif

#include "ctba_out.h"

#include <stdio.h>
#include <string.h>

#include <matio.h>

/* ---- MAT files ------------------------------------------------------------------------------- */

#define MAT_NAME_MAX 63   /* MATLAB's namelengthmax */

void ctba_mat_identifier(const char *name, char *out, size_t outlen) {
  size_t k = 0, lim;
  const unsigned char *s = (const unsigned char *)(name ? name : "");
  if (!out || outlen == 0) return;
  lim = outlen - 1 < MAT_NAME_MAX ? outlen - 1 : MAT_NAME_MAX;
  if (!((*s >= 'A' && *s <= 'Z') || (*s >= 'a' && *s <= 'z')) && k < lim) out[k++] = 'x';
  for (; *s && k < lim; s++) {
    int ok = (*s >= 'A' && *s <= 'Z') || (*s >= 'a' && *s <= 'z') || (*s >= '0' && *s <= '9') ||
             *s == '_';
    out[k++] = ok ? (char)*s : '_';
  }
  out[k] = 0;
}

typedef char mat_name[MAT_NAME_MAX + 1];

/* Sanitized, distinct variable names for the columns; "units" is taken by the units struct. */
static void mat_names(const ctba_table *t, mat_name *names) {
  size_t j, i;
  for (j = 0; j < ctba_table_ncols(t); j++) {
    mat_name base;
    int k = 1;
    ctba_mat_identifier(ctba_table_name(t, j), base, sizeof base);
    strcpy(names[j], base);
    for (;;) {
      int clash = strcmp(names[j], "units") == 0;
      for (i = 0; i < j && !clash; i++) clash = strcmp(names[i], names[j]) == 0;
      if (!clash) break;
      k++;
      {
        char suffix[24];
        int sl = snprintf(suffix, sizeof suffix, "_%d", k);
        size_t keep = strlen(base);
        if (keep + (size_t)sl > MAT_NAME_MAX) keep = MAT_NAME_MAX - (size_t)sl;
        snprintf(names[j], sizeof names[j], "%.*s%s", (int)keep, base, suffix);
      }
    }
  }
}

int ctba_table_write_mat(const ctba_table *t, const char *path, char *err, size_t errlen) {
  static char empty[1] = "";
  bg_afile *af = NULL;
  mat_t *mat = NULL;
  mat_name *names = NULL;
  const char **fields = NULL;
  matvar_t *v, *units = NULL;
  size_t j, dims[2];
  int rc;
  if (!t) return BG_EARG;
  names = bg_malloc((ctba_table_ncols(t) ? ctba_table_ncols(t) : 1) * sizeof *names);
  fields = bg_malloc((ctba_table_ncols(t) ? ctba_table_ncols(t) : 1) * sizeof *fields);
  if (!names || !fields) {
    rc = bg_cli_err(err, errlen, BG_ENOMEM, "out of memory");
    goto done;
  }
  mat_names(t, names);
  for (j = 0; j < ctba_table_ncols(t); j++) fields[j] = names[j];
  rc = bg_afile_open_named(&af, path, err, errlen);
  if (rc) goto done;
  rc = BG_EIO;
  mat = Mat_CreateVer(bg_afile_tmpname(af), NULL, MAT_FT_MAT5);
  if (!mat) {
    bg_cli_err(err, errlen, 0, "cannot write MAT file '%s'", path);
    goto done;
  }
  for (j = 0; j < ctba_table_ncols(t); j++) {
    dims[0] = ctba_table_nrows(t);
    dims[1] = 1;
    v = Mat_VarCreate(names[j], MAT_C_DOUBLE, MAT_T_DOUBLE, 2, dims,
                      ctba_table_column(t, j) ? (void *)ctba_table_column(t, j) : (void *)empty, MAT_F_DONT_COPY_DATA);
    if (!v || Mat_VarWrite(mat, v, MAT_COMPRESSION_NONE) != 0) {
      Mat_VarFree(v);
      bg_cli_err(err, errlen, 0, "cannot write variable '%s' to '%s'", names[j], path);
      goto done;
    }
    Mat_VarFree(v);
  }
  dims[0] = dims[1] = 1;
  units = Mat_VarCreateStruct("units", 2, dims, fields, (unsigned)ctba_table_ncols(t));
  if (!units) {
    bg_cli_err(err, errlen, 0, "cannot write the units of '%s'", path);
    goto done;
  }
  for (j = 0; j < ctba_table_ncols(t); j++) {
    size_t len = strlen(ctba_table_unit(t, j));
    dims[0] = len ? 1 : 0;
    dims[1] = len;
    v = Mat_VarCreate(NULL, MAT_C_CHAR, MAT_T_UINT8, 2, dims, len ? (void *)ctba_table_unit(t, j) : (void *)empty,
                      MAT_F_DONT_COPY_DATA);
    if (!v) {
      bg_cli_err(err, errlen, 0, "cannot write the units of '%s'", path);
      goto done;
    }
    Mat_VarSetStructFieldByName(units, names[j], 0, v);
  }
  if (Mat_VarWrite(mat, units, MAT_COMPRESSION_NONE) != 0) {
    bg_cli_err(err, errlen, 0, "cannot write the units of '%s'", path);
    goto done;
  }
  rc = BG_OK;
done:
  Mat_VarFree(units);
  if (mat && Mat_Close(mat) != 0 && rc == BG_OK) {
    rc = bg_cli_err(err, errlen, BG_EIO, "cannot write MAT file '%s'", path);
  }
  if (af) {
    if (rc == BG_OK)
      rc = bg_afile_commit(&af, err, errlen);
    else
      bg_afile_abort(&af);
  }
  bg_free(names);
  bg_free(fields);
  return rc;
}

