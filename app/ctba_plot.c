/*
** ctba_plot.c -- figures of panels and series, rendered through PLplot (see ctba_out.h).
**
** A figure is a plain description (panels of copied series) rendered on demand into a fresh
** PLplot stream created with plmkstrm and ended with plend1, so any number of figures can be
** written in one process.  PLplot's cairo drivers open their file by name: they write the
** temporary of a bg_afile, renamed over the destination when the plot is complete.  Text sizes
** are set in pixels of the page whatever its size; an axis that is zero to round-off is drawn
** over a fixed -1 .. 1, and "^2" in a label becomes a superscript.
*/
#ifndef _POSIX_C_SOURCE
#define _POSIX_C_SOURCE 200809L
#endif

#include "ctba_out.h"

#include <math.h>
#include <stdio.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/types.h>

#include <plplot/plplot.h>

/* ---- plots ----------------------------------------------------------------------------------- */

/* Colour map 0: 0 background, 1 axes and text, 2 grid, then the series palette. */
#define COL_BG 0
#define COL_FG 1
#define COL_GRID 2
#define COL_FIRST 3
static const unsigned char palette[][3] = {
    {255, 255, 255}, {0, 0, 0}, {215, 215, 215},
    {31, 119, 180}, {214, 39, 40}, {44, 160, 44}, {255, 127, 14},
    {148, 103, 189}, {140, 86, 75}, {227, 119, 194}, {23, 190, 207},
    {0, 0, 0}};
#define NPALETTE ((int)(sizeof palette / sizeof palette[0]))
#define NLINE_COLOURS 8                     /* palette[COL_FIRST .. COL_FIRST+7] */
#define COL_MARK0 (NPALETTE - 1)            /* first marker series is black */

static const int line_styles[] = {1, 4, 2, 3};   /* solid, long-short dash, short, long */
static const char *const marker_glyphs[] = {"\xe2\x97\x8b", "\xe2\x96\xa0", "\xe2\x96\xb3",
                                            "\xe2\x97\x86", "\xc3\x97"};  /* o, square, ^, <>, x */
static const int marker_colours[] = {COL_MARK0, COL_FIRST + 1, COL_FIRST + 2, COL_FIRST + 4,
                                     COL_FIRST + 3};
#define NMARKERS ((int)(sizeof marker_glyphs / sizeof marker_glyphs[0]))

typedef struct series {
  int markers;
  char *label;   /* NULL: not in the legend */
  double *x, *y;
  size_t n;
  int colour, style;
  const char *glyph;
} series;

typedef struct panel {
  char *title, *xlabel, *ylabel;
  series *s;
  size_t ns, cap;
  int nlines, nmarks;
} panel;

struct ctba_figure {
  int nrows, ncols;
  char *title;
  int width, height;
  panel *panels;
};

/* Number of characters (not bytes) in a UTF-8 string. */
static size_t utf8_chars(const char *s) {
  size_t n = 0;
  for (; *s; s++) n += ((unsigned char)*s & 0xC0) != 0x80;
  return n;
}

/* Length of a unit exponent at s ("2", "-1"): digits after an optional minus; 0 if none. */
static size_t exponent_len(const char *s) {
  size_t k = (*s == '-') ? 1 : 0, d = k;
  while (s[d] >= '0' && s[d] <= '9') d++;
  return d > k ? d : 0;
}

/* A copy of s for PLplot, or NULL: '#' doubled (PLplot's text escape), and a unit exponent
** written "^2" or "^-1" ("m/s^2", "kg m^2") raised as a superscript (#u2#d). */
static char *pl_text(const char *s) {
  size_t n = 0, e;
  const char *p;
  char *d, *q;
  if (!s) return NULL;
  for (p = s; *p; p++) n += (*p == '#') ? 2 : (*p == '^' && exponent_len(p + 1)) ? 4 : 1;
  d = bg_malloc(n + 1);
  if (!d) return NULL;
  for (p = s, q = d; *p; p++) {
    if (*p == '^' && (e = exponent_len(p + 1)) > 0) {
      *q++ = '#';
      *q++ = 'u';
      memcpy(q, p + 1, e);
      q += e;
      p += e;
      *q++ = '#';
      *q++ = 'd';
      continue;
    }
    *q++ = *p;
    if (*p == '#') *q++ = '#';
  }
  *q = 0;
  return d;
}

/* Replace *dst with an escaped copy of src (NULL clears it). */
static int set_pl_text(char **dst, const char *src) {
  char *c = NULL;
  if (src && !(c = pl_text(src))) return BG_ENOMEM;
  bg_free(*dst);
  *dst = c;
  return BG_OK;
}

ctba_figure *ctba_figure_new(int nrows, int ncols, const char *title) {
  ctba_figure *f;
  if (nrows < 1 || ncols < 1 || nrows > 16 || ncols > 16) return NULL;
  f = bg_calloc(1, sizeof *f);
  if (!f) return NULL;
  f->nrows = nrows;
  f->ncols = ncols;
  f->width = 900;
  f->height = 600;
  f->panels = bg_calloc((size_t)(nrows * ncols), sizeof *f->panels);
  if (!f->panels || set_pl_text(&f->title, title)) {
    ctba_figure_free(&f);
    return NULL;
  }
  return f;
}

void ctba_figure_free(ctba_figure **fp) {
  ctba_figure *f;
  int k;
  size_t i;
  if (!fp || !*fp) return;
  f = *fp;
  if (f->panels) {
    for (k = 0; k < f->nrows * f->ncols; k++) {
      panel *p = &f->panels[k];
      for (i = 0; i < p->ns; i++) {
        bg_free(p->s[i].label);
        bg_free(p->s[i].x);
        bg_free(p->s[i].y);
      }
      bg_free(p->s);
      bg_free(p->title);
      bg_free(p->xlabel);
      bg_free(p->ylabel);
    }
  }
  bg_free(f->panels);
  bg_free(f->title);
  bg_free(f);
  *fp = NULL;
}

int ctba_figure_set_size(ctba_figure *f, int width_px, int height_px) {
  if (!f || width_px < 100 || height_px < 100 || width_px > 10000 || height_px > 10000)
    return BG_EARG;
  f->width = width_px;
  f->height = height_px;
  return BG_OK;
}

static panel *get_panel(ctba_figure *f, int k) {
  return f && k >= 0 && k < f->nrows * f->ncols ? &f->panels[k] : NULL;
}

int ctba_figure_panel(ctba_figure *f, int k, const char *title, const char *xlabel,
                      const char *ylabel) {
  panel *p = get_panel(f, k);
  if (!p) return BG_EARG;
  if (set_pl_text(&p->title, title) || set_pl_text(&p->xlabel, xlabel) ||
      set_pl_text(&p->ylabel, ylabel))
    return BG_ENOMEM;
  return BG_OK;
}

static int add_series(ctba_figure *f, int k, int markers, const char *label, const double *x,
                      const double *y, size_t n) {
  panel *p = get_panel(f, k);
  series s;
  if (!p || (n && (!x || !y))) return BG_EARG;
  memset(&s, 0, sizeof s);
  if (p->ns == p->cap) {
    size_t cap = p->cap ? 2 * p->cap : 4;
    series *ns = bg_realloc(p->s, cap * sizeof *ns);
    if (!ns) return BG_ENOMEM;
    p->s = ns;
    p->cap = cap;
  }
  s.markers = markers;
  s.n = n;
  s.x = bg_malloc((n ? n : 1) * sizeof(double));
  s.y = bg_malloc((n ? n : 1) * sizeof(double));
  if (!s.x || !s.y || (label && !(s.label = pl_text(label)))) {
    bg_free(s.x);
    bg_free(s.y);
    bg_free(s.label);
    return BG_ENOMEM;
  }
  if (n) {
    memcpy(s.x, x, n * sizeof(double));
    memcpy(s.y, y, n * sizeof(double));
  }
  if (markers) {
    s.colour = marker_colours[p->nmarks % NMARKERS];
    s.glyph = marker_glyphs[p->nmarks % NMARKERS];
    p->nmarks++;
  } else {
    s.colour = COL_FIRST + p->nlines % NLINE_COLOURS;
    s.style = line_styles[p->nlines % (int)(sizeof line_styles / sizeof line_styles[0])];
    p->nlines++;
  }
  p->s[p->ns++] = s;
  return BG_OK;
}

int ctba_figure_line(ctba_figure *f, int panel_index, const char *label, const double *x,
                     const double *y, size_t n) {
  return add_series(f, panel_index, 0, label, x, y, n);
}

int ctba_figure_markers(ctba_figure *f, int panel_index, const char *label, const double *x,
                        const double *y, size_t n) {
  return add_series(f, panel_index, 1, label, x, y, n);
}

/* A "nice" tick spacing (1, 2 or 5 times a power of ten) giving about five intervals. */
static double nice_tick(double span) {
  if (!(span > 0) || !isfinite(span)) return 1.0;
  double raw = span / 5, p = pow(10, floor(log10(raw))), f = raw / p;
  return (f < 1.5 ? 1 : f < 3.5 ? 2 : f < 7.5 ? 5 : 10) * p;
}

/* Decimals needed to print multiples of tick distinctly. */
static int tick_decimals(double tick) {
  int d = (int)ceil(-log10(tick) - 1e-9);
  return d < 0 ? 0 : d > 8 ? 8 : d;
}

/* Below this magnitude every value of an axis counts as zero (round-off of a quantity that is
** zero by symmetry, such as the toe in parallel bump: 1e-15 deg). */
#define ZERO_AXIS 1e-9      /* in the plotted unit (deg, mm, kN, ...) */
/* A span below this fraction of the values' magnitude is flat (65 km/h held to 1e-13). */
#define FLAT_AXIS 1e-9

/* Data range of a panel over finite points, widened by a margin.  An axis whose values are all
** zero to round-off gets the fixed range -1 .. 1, so a zero curve is a flat line at 0 with
** short tick labels instead of an auto-ranged plot of the noise; a flat nonzero axis gets a
** band of 10 % around its value; an empty one 0 .. 1. */
static void panel_range(const panel *p, double r[4]) {
  double lo[2] = {HUGE_VAL, HUGE_VAL}, hi[2] = {-HUGE_VAL, -HUGE_VAL};
  static const double margin[2] = {0.02, 0.06};
  size_t i, k;
  int a;
  for (k = 0; k < p->ns; k++)
    for (i = 0; i < p->s[k].n; i++) {
      double v[2];
      v[0] = p->s[k].x[i];
      v[1] = p->s[k].y[i];
      if (!isfinite(v[0]) || !isfinite(v[1])) continue;
      for (a = 0; a < 2; a++) {
        if (v[a] < lo[a]) lo[a] = v[a];
        if (v[a] > hi[a]) hi[a] = v[a];
      }
    }
  for (a = 0; a < 2; a++) {
    double span, big = fmax(fabs(lo[a]), fabs(hi[a]));
    if (lo[a] > hi[a]) {
      lo[a] = 0.0;
      hi[a] = 1.0;
    } else if (big < ZERO_AXIS) {
      lo[a] = -1.0;
      hi[a] = 1.0;
    } else if (hi[a] - lo[a] <= FLAT_AXIS * big) {
      double band = 0.1 * big;
      lo[a] -= band;
      hi[a] += band;
    } else {
      span = hi[a] - lo[a];
      lo[a] -= margin[a] * span;
      hi[a] += margin[a] * span;
    }
    r[2 * a] = lo[a];
    r[2 * a + 1] = hi[a];
  }
}

/* Data points of a panel inside the legend box at corner c (0 top-right, 1 top-left,
** 2 bottom-right, 3 bottom-left) of size bw x bh (viewport fractions) for range r.  Line
** segments are sampled so that a steep, sparsely sampled line still counts. */
static size_t legend_hits(const panel *p, const double r[4], int c, double bw, double bh) {
  size_t cnt = 0, k, i;
  int q, nsub;
  for (k = 0; k < p->ns; k++) {
    const series *s = &p->s[k];
    nsub = s->markers ? 1 : 8;
    for (i = 0; i < s->n; i++)
      for (q = 0; q < nsub; q++) {
        double x = s->x[i], y = s->y[i], u, v;
        int in_x, in_y;
        if (q > 0) {
          if (i + 1 >= s->n) break;
          x += (s->x[i + 1] - x) * q / nsub;
          y += (s->y[i + 1] - y) * q / nsub;
        }
        u = (x - r[0]) / (r[1] - r[0]);
        v = (y - r[2]) / (r[3] - r[2]);
        in_x = (c == 0 || c == 2) ? u > 1 - bw : u < bw;
        in_y = (c < 2) ? v > 1 - bh : v < bh;
        if (isfinite(u) && isfinite(v) && in_x && in_y) cnt++;
      }
  }
  return cnt;
}

/* Choose the legend corner: one that covers no data if there is one, else raise the top of
** the y range until the top band of the legend's height is free of data. */
static PLINT legend_place(const panel *p, double r[4], int nentries, size_t maxlabel) {
  static const PLINT corners[4] = {
      PL_POSITION_TOP | PL_POSITION_RIGHT, PL_POSITION_TOP | PL_POSITION_LEFT,
      PL_POSITION_BOTTOM | PL_POSITION_RIGHT, PL_POSITION_BOTTOM | PL_POSITION_LEFT};
  PLFLT def_ht, ht, sx0, sx1, sy0, sy1, vx0, vx1, vy0, vy1;
  double w_mm, h_mm, bw, bh;
  size_t hits[4];
  int c, best = 0;
  plgchr(&def_ht, &ht);
  plgspa(&sx0, &sx1, &sy0, &sy1);
  plgvpd(&vx0, &vx1, &vy0, &vy1);
  w_mm = (vx1 - vx0) * (sx1 - sx0);
  h_mm = (vy1 - vy0) * (sy1 - sy0);
  bw = 0.12 + ((double)maxlabel * 0.62 + 2.5) * ht / w_mm;
  bh = 0.05 + ((double)nentries + 1.0) * 1.7 * ht / h_mm;
  if (bw > 0.95) bw = 0.95;
  if (bh > 0.6) bh = 0.6;
  for (c = 0; c < 4; c++) {
    hits[c] = legend_hits(p, r, c, bw, bh);
    if (hits[c] < hits[best]) best = c;
  }
  if (hits[best] == 0) return corners[best];
  r[3] = r[2] + (r[3] - r[2]) / (1.0 - bh);
  return corners[legend_hits(p, r, 1, bw, bh) < legend_hits(p, r, 0, bw, bh) ? 1 : 0];
}

static void draw_series(const series *s) {
  size_t i = 0;
  plcol0(s->colour);
  if (s->markers) {
    PLFLT *xs = bg_malloc((s->n ? s->n : 1) * sizeof *xs);
    PLFLT *ys = bg_malloc((s->n ? s->n : 1) * sizeof *ys);
    PLINT m = 0;
    if (xs && ys) {
      for (i = 0; i < s->n; i++)
        if (isfinite(s->x[i]) && isfinite(s->y[i])) {
          xs[m] = s->x[i];
          ys[m] = s->y[i];
          m++;
        }
      if (m) plstring(m, xs, ys, s->glyph);
    }
    bg_free(xs);
    bg_free(ys);
    return;
  }
  pllsty(s->style);
  plwidth(2.0);
  while (i < s->n) {     /* one plline per run of finite points */
    size_t j;
    while (i < s->n && !(isfinite(s->x[i]) && isfinite(s->y[i]))) i++;
    j = i;
    while (j < s->n && isfinite(s->x[j]) && isfinite(s->y[j])) j++;
    if (j - i >= 2)
      plline((PLINT)(j - i), s->x + i, s->y + i);
    else if (j - i == 1)
      plstring(1, s->x + i, s->y + i, "\xe2\x80\xa2");
    i = j;
  }
  pllsty(1);
  plwidth(1.0);
}

/* text_scale: the panel's character scale, which the legend entries use too. */
static void draw_legend(const panel *p, PLINT position, double text_scale) {
  PLINT opt[64], tcol[64], bcol[64], bpat[64], lcol[64], lsty[64], scol[64], snum[64];
  PLFLT bscale[64], bwidth[64], lwidth[64], sscale[64];
  const char *text[64], *sym[64];
  PLFLT lw, lh;
  int n = 0;
  size_t k;
  for (k = 0; k < p->ns && n < 64; k++) {
    const series *s = &p->s[k];
    if (!s->label) continue;
    opt[n] = s->markers ? PL_LEGEND_SYMBOL : PL_LEGEND_LINE;
    tcol[n] = COL_FG;
    text[n] = s->label;
    bcol[n] = COL_BG;
    bpat[n] = 0;
    bscale[n] = 1.0;
    bwidth[n] = 1.0;
    lcol[n] = s->colour;
    lsty[n] = s->markers ? 1 : s->style;
    lwidth[n] = 2.0;
    scol[n] = s->colour;
    sscale[n] = 1.0;
    snum[n] = 1;
    sym[n] = s->markers ? s->glyph : "";
    n++;
  }
  if (n == 0) return;
  pllegend(&lw, &lh, PL_LEGEND_BACKGROUND | PL_LEGEND_BOUNDING_BOX,
           PL_POSITION_INSIDE | position, 0.02, 0.03, 0.08, COL_BG, COL_GRID, 1,
           n, 1, n, opt, 0.5, text_scale, 1.8, 0.0, tcol, text, bcol, bpat, bscale, bwidth, lcol, lsty,
           lwidth, scol, sscale, snum, sym);
}

/* Draw the whole figure on the current (initialised) PLplot stream. */
static void draw_figure(const ctba_figure *f) {
  /* Margins in page fractions, converted from a fixed size in pixels so that text fits at any
  ** figure size. */
  double ml = 96.0 / f->width, mr = 18.0 / f->width;
  double mt = 34.0 / f->height, mb = 60.0 / f->height;
  double top = f->title ? 1.0 - 34.0 / f->height : 1.0;
  double cw = 1.0 / f->ncols, ch = top / f->nrows;
  int row, col;
  /* PLplot's default character height grows with the page (the mean of its width and height);
  ** scaling by 750 px / that mean keeps text the same size in pixels as on the default
  ** 900 x 600 page, so figures of different sizes share one title size.  Panel text shrinks
  ** with the panel: eff is the grid the panels would make on a 900 x 600 page (0.95 of the
  ** default for one panel, 0.78 for two across, 0.66 from three, linear in between). */
  double page = 750.0 / (0.5 * (f->width + f->height));
  double eff = fmax(f->ncols * 900.0 / f->width, f->nrows * 600.0 / f->height);
  double text = (eff <= 1 ? 0.95 : eff <= 2 ? 0.95 - 0.17 * (eff - 1) : eff <= 3 ? 0.78 - 0.12 * (eff - 2) : 0.66) * page;
  pladv(0);
  plschr(0.0, text);
  if (f->title) {
    plvpor(0.0, 1.0, 0.0, 1.0);
    plwind(0.0, 1.0, 0.0, 1.0);
    plcol0(COL_FG);
    plschr(0.0, 1.25 * page);
    plmtex("t", -1.6, 0.5, 0.5, f->title);
    plschr(0.0, text);
  }
  for (row = 0; row < f->nrows; row++)
    for (col = 0; col < f->ncols; col++) {
      const panel *p = &f->panels[row * f->ncols + col];
      double r[4];
      size_t k;
      double x0 = col * cw, y1 = top - row * ch;
      PLINT position = 0;
      int nlegend = 0;
      size_t maxlabel = 0;
      plvpor(x0 + ml, x0 + cw - mr, y1 - ch + mb, y1 - mt);
      panel_range(p, r);
      for (k = 0; k < p->ns; k++)
        if (p->s[k].label) {
          size_t len = utf8_chars(p->s[k].label);
          nlegend++;
          if (len > maxlabel) maxlabel = len;
        }
      if (nlegend) position = legend_place(p, r, nlegend, maxlabel);
      plwind(r[0], r[1], r[2], r[3]);
      plcol0(COL_GRID);
      plwidth(0.6);
      plbox("g", 0.0, 0, "g", 0.0, 0);
      for (k = 0; k < p->ns; k++) draw_series(&p->s[k]);
      plcol0(COL_FG);
      plwidth(1.0);
      {
        /* explicit tick spacing and label decimals per axis, so a narrow range (a speed held
        ** at 65 km/h within 0.1 km/h) gets distinct tick labels */
        double tx = nice_tick(r[1] - r[0]), ty = nice_tick(r[3] - r[2]);
        plsxax(8, 0);
        plsyax(8, 0);
        plprec(1, tick_decimals(tx));
        plbox("bcnst", tx, 0, "", 0.0, 0);
        plprec(1, tick_decimals(ty));
        plbox("", 0.0, 0, "bcnstv", ty, 0);
        plprec(0, 0);
      }
      if (p->title) plmtex("t", 0.9, 0.5, 0.5, p->title);
      if (p->xlabel) plmtex("b", 3.2, 0.5, 0.5, p->xlabel);
      if (p->ylabel) {
        /* clear the widest tick label: sign, integer digits, point and decimals */
        double big = fmax(fabs(r[2]), fabs(r[3]));
        int dec = tick_decimals(nice_tick(r[3] - r[2]));
        int chars = (big >= 1 ? (int)floor(log10(big)) + 1 : 1) + (dec ? dec + 1 : 0) + (r[2] < 0 ? 1 : 0);
        double disp = 2.2 + 0.75 * chars;
        plmtex("l", disp < 3.2 ? 3.2 : disp, 0.5, 0.5, p->ylabel);
      }
      if (nlegend) draw_legend(p, position, text);
    }
}

/* Is a PLplot device of this name installed?  (Asked first: PLplot would prompt for another
** device, or exit, if plinit were given an unknown one.) */
static int have_device(const char *dev) {
  const char *menu[128], *names[128];
  const char **pm = menu, **pn = names;
  int n = 128, i;
  plgDevs(&pm, &pn, &n);
  for (i = 0; i < n; i++)
    if (names[i] && strcmp(names[i], dev) == 0) return 1;
  return 0;
}

int ctba_figure_write(const ctba_figure *f, const char *path, char *err, size_t errlen) {
  const char *ext, *dev = NULL;
  bg_afile *af = NULL;
  PLINT old = 0, strm = -1;
  struct stat st;
  int rc;
  if (!f || !path) return BG_EARG;
  ext = strrchr(path, '.');
  if (ext && strcmp(ext, ".png") == 0)
    dev = have_device("pngcairo") ? "pngcairo" : NULL;
  else if (ext && strcmp(ext, ".svg") == 0)
    dev = have_device("svgcairo") ? "svgcairo" : have_device("svg") ? "svg" : NULL;
  else {
    return bg_cli_err(err, errlen, BG_EARG, "'%s': plots are written as .png or .svg", path);
  }
  if (!dev) {
    return bg_cli_err(err, errlen, BG_EIO, "'%s': no PLplot device for %s is installed", path, ext);
  }
  rc = bg_afile_open_named(&af, path, err, errlen);
  if (rc) return rc;
  {
    PLINT r[NPALETTE], g[NPALETTE], b[NPALETTE];
    int i;
    char geometry[32];
    for (i = 0; i < NPALETTE; i++) {
      r[i] = palette[i][0];
      g[i] = palette[i][1];
      b[i] = palette[i][2];
    }
    plgstrm(&old);
    plmkstrm(&strm);
    if (strm < 0) {
      bg_cli_err(err, errlen, 0, "'%s': cannot create a PLplot stream", path);
      bg_afile_abort(&af);
      return BG_EIO;
    }
    plsdev(dev);
    plsfnam(bg_afile_tmpname(af));
    snprintf(geometry, sizeof geometry, "%dx%d", f->width, f->height);
    plsetopt("geometry", geometry);
    plspage(0.0, 0.0, f->width, f->height, 0, 0);
    plscmap0n(NPALETTE);
    plscmap0(r, g, b, NPALETTE);
    plscolbg(255, 255, 255);
    plinit();
    draw_figure(f);
    plend1();
    plsstrm(old);
  }
  if (stat(bg_afile_tmpname(af), &st) != 0 || st.st_size == 0) {
    bg_cli_err(err, errlen, 0, "'%s': the plot driver wrote nothing", path);
    bg_afile_abort(&af);
    return BG_EIO;
  }
  return bg_afile_commit(&af, err, errlen);
}

