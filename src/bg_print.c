/*
** bg_print.c -- the model's printers (bg.h): causality report, state equations (plain text as in
** the paper's Appendix, or LaTeX), A B C D matrices, Graphviz DOT with power half-arrows and
** causal strokes, straight-line C, and the tape listing.  All read the compiled model; none
** changes its numbers.  The text of expressions and tapes is bg_emit's; this file names the
** leaves (states, parameters, inputs by their model names) and lays out the reports.
*/
#include "bg_int.h"

#include "bg_emit.h"
#include "bg_mem.h"

#include <ctype.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

typedef struct {
  const bg_model *m;
  int latex;
  char buf[4][512];
  int k;
} namer_ctx;

static const char *latex_name(namer_ctx *c, const char *s) {
  /* p_front.mus -> p_{\mathrm{front.mus}} */
  char *out = c->buf[c->k++ & 3];
  size_t n = 0;
  const char *us = strchr(s, '_');
  if (us && (us - s) <= 2 && us[1]) {
    n += (size_t)snprintf(out, 512, "%.*s_{\\mathrm{", (int)(us - s), s);
    s = us + 1;
  } else {
    n += (size_t)snprintf(out, 512, "\\mathrm{");
  }
  for (; *s && n < 480; s++) {
    if (*s == '_') { out[n++] = '\\'; out[n++] = '_'; }
    else out[n++] = *s;
  }
  n += (size_t)snprintf(out + n, 512 - n, us && out[1] == '_' ? "}}" : "}");
  return out;
}

static const char *leaf_name(void *ud, bg_op op, int index) {
  namer_ctx *c = ud;
  const bg_model *m = c->m;
  const char *s = "?";
  switch (op) {
    case BG_OP_STATE: s = index < m->g.nx ? m->g.xname[index] : "?"; break;
    case BG_OP_PARAM:
      if (index >= m->g.nparams) {   /* a hoisted parameter expression (tapes only) */
        char *o = c->buf[c->k++ & 3];
        snprintf(o, 512, "d%d", index - m->g.nparams);
        return o;
      }
      s = m->g.params[index].name;
      break;
    case BG_OP_INPUT: s = index < m->g.ninputs ? m->g.inputs[index].name : "?"; break;
    case BG_OP_TIME: s = "t"; break;
    case BG_OP_UNKNOWN: {
      char *o = c->buf[c->k++ & 3];
      snprintf(o, 512, "z%d", index);
      return o;
    }
    default: break;
  }
  return c->latex ? latex_name(c, s) : s;
}

static int compiled(const bg_model *m) { return m && m->compiled; }

/* A bond's end as the text writes it: the node, and the port of a two-port or field ("gear.2"). */
static const char *bond_end(const bg_model *m, int node, int port, char *buf, size_t n) {
  const bg_node_t *nd = &m->g.nodes[node];
  int numbered = nd->kind == BG_E_CF || nd->kind == BG_E_IF || nd->kind == BG_E_RF || (nd->n > 1 && nd->kind != BG_E_J0 &&
                                                                                    nd->kind != BG_E_J1);
  if (port > 0 && numbered) snprintf(buf, n, "%s.%d", nd->name, port);
  else snprintf(buf, n, "%s", m->g.nodes[node].name);
  return buf;
}

int bg_model_print_causality(const bg_model *m, FILE *out) {
  if (!m || !m->g.causal_done) return BG_ESTATE;
  fprintf(out, "bonds (%d):\n", m->g.nbonds);
  for (int b = 0; b < m->g.nbonds; b++) {
    const bg_bond *bd = &m->g.bonds[b];
    char tb[600], hb[600];
    const char *t = bond_end(m, bd->tail, bd->tail_port, tb, sizeof tb), *h = bond_end(m, bd->head, bd->head_port, hb, sizeof hb);
    const char *setter = bd->eside == BG_CAUSE_TAIL ? t : bd->eside == BG_CAUSE_HEAD ? h : "(none)";
    const char *other = bd->eside == BG_CAUSE_TAIL ? h : t;
    fprintf(out, "  %3d  %s%s%s -> %s  effort set by %s, flow set by %s%s%s\n", b + 1, bd->label ? bd->label : "",
            bd->label ? ": " : "", t, h, setter, other, bd->loop_var >= 0 ? "  [algebraic loop variable]" : "",
            bd->conflict ? "  [CONFLICT]" : "");
  }
  fprintf(out, "states (%d):\n", m->g.nx);
  for (int k = 0; k < m->g.nx; k++) {
    const bg_node_t *nd = &m->g.nodes[m->g.xnode[k]];
    fprintf(out, "  %3d  %-28s %s '%s'\n", k + 1, m->g.xname[k], bg_ekind_synopsis(nd->kind), nd->name);
  }
  int loops = 0;
  for (int b = 0; b < m->g.nbonds; b++) loops += m->g.bonds[b].loop_var >= 0;
  if (loops) {
    fprintf(out, "algebraic loops (%d):\n", loops);
    for (int i = 0; i < m->g.nnodes; i++)
      if (m->g.nodes[i].arbitrary)
        fprintf(out, "  resistor '%s' was given arbitrary causality: an algebraic loop through it is solved symbolically\n",
                m->g.nodes[i].name);
    for (int b = 0; b < m->g.nbonds; b++)
      if (m->g.bonds[b].loop_var >= 0 && m->g.nodes[m->g.bonds[b].tail].kind != BG_E_R && m->g.nodes[m->g.bonds[b].head].kind != BG_E_R)
        fprintf(out, "  bond %s -> %s was chosen arbitrarily inside a junction structure\n", m->g.nodes[m->g.bonds[b].tail].name,
                m->g.nodes[m->g.bonds[b].head].name);
  }
  /* a storage element in derivative causality that was reduced is a note, not a problem */
  int nnotes = 0;
  for (int i = 0; i < m->g.nproblems; i++)
    nnotes += m->g.problems[i].kind == 1 && bg_storage_reducible(&m->g.nodes[m->g.problems[i].node]);
  for (int pass = 0; pass < 2; pass++) {
    int want_notes = pass == 0;
    if (want_notes && !nnotes) continue;
    fprintf(out, "%s (%d):\n", want_notes ? "notes" : "problems", want_notes ? nnotes : m->g.nproblems - nnotes);
    for (int i = 0; i < m->g.nproblems; i++) {
      const bg_problem *p = &m->g.problems[i];
      int note = p->kind == 1 && bg_storage_reducible(&m->g.nodes[p->node]);
      if (note != want_notes) continue;
      const bg_loc *l = &m->g.nodes[p->node].loc;
      fprintf(out, "  %s:%d:%d: %s\n", l->file ? l->file : "?", l->line, l->col, p->text);
    }
  }
  return 0;
}

/* Printing in the Appendix's style: inside the other equations, the rate of a compliance's
** displacement (a damper's velocity, say) is written d(q_NAME)/dt, as the paper writes q-dot,
** instead of being expanded; the printer treats it as the quotient it reads as, so a power or
** a divisor of it is parenthesized: c3*(d(q_s)/dt)^3.  LaTeX: \frac{\mathrm{d}q}{\mathrm{d}t}.
** The DAG is hash-consed, so "the same expression" is "the same node". */
typedef struct {
  const bg_model *m;
  int latex;
  bg_ex self;          /* the root being printed: never cut */
  char buf[512];
} cut_ctx;

static const char *cut_rates(void *ud, bg_ex e) {
  cut_ctx *c = ud;
  const bg_model *m = c->m;
  if (e == c->self) return NULL;
  const bg_node *nd = bg_dag_node(m->sys.dag, e);
  if (!nd || bg_op_arity(nd->op) == 0 || nd->op == BG_OP_NEG) return NULL;
  for (int k = 0; k < m->g.nx; k++) {
    if (m->sys.xdot[k] != e || m->g.xname[k][0] != 'q') continue;
    if (c->latex) {
      namer_ctx nc = {m, 1, {{0}}, 0};
      snprintf(c->buf, sizeof c->buf, "\\frac{\\mathrm{d}%s}{\\mathrm{d}t}", leaf_name(&nc, BG_OP_STATE, k));
    } else snprintf(c->buf, sizeof c->buf, "d(%s)/dt", m->g.xname[k]);
    return c->buf;
  }
  return NULL;
}

int bg_model_print_equations(const bg_model *m, FILE *out, bg_print_format fmt) {
  if (!compiled(m)) return BG_ESTATE;
  namer_ctx c = {m, fmt == BG_PRINT_LATEX, {{0}}, 0};
  cut_ctx cc = {m, fmt == BG_PRINT_LATEX, BG_EX_NONE, {0}};
  bg_print_style st = fmt == BG_PRINT_LATEX ? BG_STYLE_LATEX : BG_STYLE_PLAIN;
  if (fmt == BG_PRINT_LATEX) fprintf(out, "\\begin{align*}\n");
  for (int k = 0; k < m->g.nx; k++) {
    cc.self = m->sys.xdot[k];
    if (fmt == BG_PRINT_LATEX) {
      const char *nm = leaf_name(&c, BG_OP_STATE, k);
      fprintf(out, "\\frac{\\mathrm{d}%s}{\\mathrm{d}t} &= ", nm);
      bg_emit_expr_cut(m->sys.dag, m->sys.xdot[k], out, st, leaf_name, &c, cut_rates, &cc);
      fprintf(out, " \\\\\n");
    } else {
      fprintf(out, "d(%s)/dt = ", m->g.xname[k]);
      bg_emit_expr_cut(m->sys.dag, m->sys.xdot[k], out, st, leaf_name, &c, cut_rates, &cc);
      fprintf(out, "\n");
    }
  }
  cc.self = BG_EX_NONE;
  for (int i = 0; i < m->g.noutputs; i++) {
    if (fmt == BG_PRINT_LATEX) {
      fprintf(out, "%s &= ", latex_name(&c, m->g.outputs[i].name));
      bg_emit_expr_cut(m->sys.dag, m->sys.yex[i], out, st, leaf_name, &c, cut_rates, &cc);
      fprintf(out, " \\\\\n");
    } else {
      fprintf(out, "%s = ", m->g.outputs[i].name);
      bg_emit_expr_cut(m->sys.dag, m->sys.yex[i], out, st, leaf_name, &c, cut_rates, &cc);
      fprintf(out, "%s%s%s\n", m->g.outputs[i].unit[0] ? "   [" : "", m->g.outputs[i].unit, m->g.outputs[i].unit[0] ? "]" : "");
    }
  }
  if (fmt == BG_PRINT_LATEX) fprintf(out, "\\end{align*}\n");
  return 0;
}

static void print_matrix(FILE *out, const char *name, const double *M, int r, int c) {
  fprintf(out, "%s (%d x %d):\n", name, r, c);
  for (int i = 0; i < r; i++) {
    fprintf(out, " ");
    for (int j = 0; j < c; j++) fprintf(out, " %12.6g", M[i + (size_t)j * r]);
    fprintf(out, "\n");
  }
}

int bg_model_print_matrices(bg_model *m, FILE *out) {
  if (!compiled(m)) return BG_ESTATE;
  /* linear iff no Jacobian entry depends on a state, an input or time */
  bg_ex *roots[2] = {m->sys.xdot, m->sys.yex};
  int nr[2] = {m->g.nx, m->g.noutputs};
  for (int r = 0; r < 2; r++) {
    bg_op ops[2] = {BG_OP_STATE, BG_OP_INPUT};
    int nv[2] = {m->g.nx, m->g.ninputs};
    for (int o = 0; o < 2; o++) {
      bg_ex *e;
      int *ri, *rj, n;
      if (bg_dag_jacobian(m->sys.dag, roots[r], nr[r], ops[o], nv[o], &e, &ri, &rj, &n)) return bg_err_oom(&m->err);
      int nonlin = 0;
      for (int k = 0; k < n && !nonlin; k++)
        nonlin = bg_dag_depends(m->sys.dag, e[k], BG_OP_STATE, -1) || bg_dag_depends(m->sys.dag, e[k], BG_OP_INPUT, -1) ||
                 bg_dag_depends(m->sys.dag, e[k], BG_OP_TIME, -1);
      bg_free(e);
      bg_free(ri);
      bg_free(rj);
      if (nonlin) return bg_err_set(&m->err, BG_EVALUE, NULL, "the model is nonlinear: A, B, C, D exist only for a linear model (use modes for a linearisation)");
    }
  }
  int n = m->g.nx, nu = m->g.ninputs, ny = m->g.noutputs;
  size_t sz = (size_t)(n + ny) * (size_t)(n + nu) + 4;
  double *A = bg_calloc(sz, sizeof(double)), *B = bg_calloc(sz, sizeof(double));
  double *C = bg_calloc(sz, sizeof(double)), *D = bg_calloc(sz, sizeof(double));
  double *x = bg_calloc((size_t)n + 1, sizeof(double));
  int rc = 0;
  if (!A || !B || !C || !D || !x) rc = bg_err_oom(&m->err);
  if (!rc) rc = bg_model_jacobian(m, 0, x, A);
  if (!rc) rc = bg_model_input_jacobian(m, 0, x, B);
  if (!rc) rc = bg_model_output_jacobian(m, 0, x, C, D);
  if (!rc) {
    fprintf(out, "x = (");
    for (int k = 0; k < n; k++) fprintf(out, "%s%s", k ? ", " : "", m->g.xname[k]);
    fprintf(out, ")\nu = (");
    for (int k = 0; k < nu; k++) fprintf(out, "%s%s", k ? ", " : "", m->g.inputs[k].name);
    fprintf(out, ")\ny = (");
    for (int k = 0; k < ny; k++) fprintf(out, "%s%s", k ? ", " : "", m->g.outputs[k].name);
    fprintf(out, ")\n");
    print_matrix(out, "A", A, n, n);
    print_matrix(out, "B", B, n, nu);
    print_matrix(out, "C", C, ny, n);
    print_matrix(out, "D", D, ny, nu);
  }
  bg_free(A); bg_free(B); bg_free(C); bg_free(D); bg_free(x);
  return rc;
}

static void dot_id(FILE *out, const char *s) {
  fputc('"', out);
  for (; *s; s++) {
    if (*s == '"' || *s == '\\') fputc('\\', out);
    fputc(*s, out);
  }
  fputc('"', out);
}

static int in_subset(const bg_model *m, int n, const char *prefix) {
  return strncmp(m->g.nodes[n].name, prefix, strlen(prefix)) == 0;
}

static void dot_node(const bg_model *m, FILE *out, int i, const char *indent) {
  const bg_node_t *nd = &m->g.nodes[i];
  char lab[600];
  const char *base = strrchr(nd->name, '.');
  base = base ? base + 1 : nd->name;
  fprintf(out, "%sn%d [label=", indent, i);
  if (nd->kind == BG_E_J0 || nd->kind == BG_E_J1) snprintf(lab, sizeof lab, "%s", bg_ekind_text(nd->kind));
  else snprintf(lab, sizeof lab, "%s:%s", bg_ekind_text(nd->kind), base);
  dot_id(out, lab);
  if (nd->kind == BG_E_J0 || nd->kind == BG_E_J1) {
    fprintf(out, ", xlabel=");
    dot_id(out, base);
    fprintf(out, ", fontsize=16");
  }
  if (nd->derivative) fprintf(out, ", fontcolor=red");
  fprintf(out, "];\n");
}

int bg_model_write_dot_subset(const bg_model *m, FILE *out, const char *prefix) {
  if (!m || !m->elaborated) return BG_ESTATE;
  if (!prefix) prefix = "";
  fprintf(out, "digraph bondgraph {\n  graph [rankdir=LR, fontname=\"Helvetica\", splines=true, nodesep=0.4];\n"
               "  node [shape=plaintext, fontname=\"Helvetica\", fontsize=12];\n  edge [dir=both, arrowsize=0.9];\n");
  /* nodes, grouped in one cluster per subsystem instance (first level below the prefix) */
  size_t pl = strlen(prefix);
  char *done = bg_calloc((size_t)m->g.nnodes + 1, 1);
  if (!done) return BG_ENOMEM;
  int cluster = 0;
  for (int i = 0; i < m->g.nnodes; i++) {
    if (done[i] || !in_subset(m, i, prefix)) continue;
    const char *rest = m->g.nodes[i].name + pl;
    const char *dot = strchr(rest, '.');
    if (!dot) {
      dot_node(m, out, i, "  ");
      done[i] = 1;
      continue;
    }
    size_t il = (size_t)(dot - m->g.nodes[i].name) + 1;   /* prefix + instance + '.' */
    fprintf(out, "  subgraph cluster_%d {\n    label=", cluster++);
    char lab[512];
    snprintf(lab, sizeof lab, "%.*s", (int)(il - pl - 1), rest);
    dot_id(out, lab);
    fprintf(out, "; style=rounded; color=gray60; fontcolor=gray30;\n");
    for (int j = i; j < m->g.nnodes; j++) {
      if (done[j] || strncmp(m->g.nodes[j].name, m->g.nodes[i].name, il) != 0) continue;
      dot_node(m, out, j, "    ");
      done[j] = 1;
    }
    fprintf(out, "  }\n");
  }
  int ell = 0;
  for (int b = 0; b < m->g.nbonds; b++) {
    const bg_bond *bd = &m->g.bonds[b];
    int tin = in_subset(m, bd->tail, prefix), hin = in_subset(m, bd->head, prefix);
    if (!tin && !hin) continue;
    char tail[32], head[32];
    snprintf(tail, sizeof tail, "n%d", bd->tail);
    snprintf(head, sizeof head, "n%d", bd->head);
    if (!tin || !hin) {   /* a bond joining the subset to the rest: draw an ellipsis */
      fprintf(out, "  e%d [label=\"...\", fontsize=16];\n", ell);
      snprintf(tin ? head : tail, 32, "e%d", ell);
      ell++;
    }
    /* half-arrow at the head (power direction); causal stroke at the end that receives the
    ** effort, i.e. opposite the end that sets it */
    int stroke_head = bd->eside == BG_CAUSE_TAIL, stroke_tail = bd->eside == BG_CAUSE_HEAD;
    fprintf(out, "  %s -> %s [arrowhead=\"%slvee\", arrowtail=\"%s\"", tail, head, stroke_head ? "tee" : "",
            stroke_tail ? "tee" : "none");
    if (bd->label) {
      fprintf(out, ", label=");
      const char *base = strrchr(bd->label, '.');
      dot_id(out, base ? base + 1 : bd->label);
    }
    if (bd->conflict) fprintf(out, ", color=red");
    else if (bd->loop_var >= 0) fprintf(out, ", color=blue");
    fprintf(out, "];\n");
  }
  fprintf(out, "}\n");
  bg_free(done);
  return 0;
}

int bg_model_write_dot(const bg_model *m, FILE *out) { return bg_model_write_dot_subset(m, out, ""); }

int bg_model_emit_c(const bg_model *m, FILE *out) {
  if (!compiled(m)) return BG_ESTATE;
  bg_model *mm = (bg_model *)m;
  namer_ctx c = {m, 0, {{0}}, 0};
  fprintf(out, "/* State equations generated by the bg engine.\n");
  fprintf(out, "** x: states, p: parameters, u: inputs (tables below); matrices column-major. */\n#include <math.h>\n\n");
  fprintf(out, "#define BG_NX %d\n#define BG_NP %d\n#define BG_NU %d\n#define BG_NY %d\n\n", m->g.nx, m->g.nparams, m->g.ninputs, m->g.noutputs);
  fprintf(out, "static const char *const bg_state_names[] = {");
  for (int k = 0; k < m->g.nx; k++) fprintf(out, "%s\"%s\"", k ? ", " : "", m->g.xname[k]);
  fprintf(out, "%s};\nstatic const char *const bg_param_names[] = {", m->g.nx ? "" : "0");
  for (int k = 0; k < m->g.nparams; k++) fprintf(out, "%s\"%s\"", k ? ", " : "", m->g.params[k].name);
  fprintf(out, "%s};\nstatic const double bg_param_defaults[] = {", m->g.nparams ? "" : "0");
  for (int k = 0; k < m->g.nparams; k++) fprintf(out, "%s%.17g", k ? ", " : "", m->g.params[k].value);
  fprintf(out, "%s};\n\n", m->g.nparams ? "" : "0");
  fprintf(out, "/* xdot = f(t, x, p, u) */\n");
  if (bg_emit_c_function(m->sys.dag, m->sys.xdot, m->g.nx, "bg_rhs", out, leaf_name, &c)) return BG_ENOMEM;
  fprintf(out, "\n/* y = g(t, x, p, u) */\n");
  if (bg_emit_c_function(m->sys.dag, m->sys.yex, m->g.noutputs, "bg_outputs", out, leaf_name, &c)) return BG_ENOMEM;
  bg_ex *e;
  int *ri, *rj, n;
  if (bg_dag_jacobian(m->sys.dag, m->sys.xdot, m->g.nx, BG_OP_STATE, m->g.nx, &e, &ri, &rj, &n))
    return bg_err_oom(&mm->err);
  int rc;
  fprintf(out, "\n/* the %d non-zero entries of the Jacobian d xdot / d x; J[i + j*BG_NX] */\n", n);
  fprintf(out, "static const int bg_jac_row[] = {");
  for (int k = 0; k < n; k++) fprintf(out, "%s%d", k ? ", " : "", ri[k]);
  fprintf(out, "%s};\nstatic const int bg_jac_col[] = {", n ? "" : "0");
  for (int k = 0; k < n; k++) fprintf(out, "%s%d", k ? ", " : "", rj[k]);
  fprintf(out, "%s};\n", n ? "" : "0");
  rc = bg_emit_c_function(m->sys.dag, e, n, "bg_jac_entries", out, leaf_name, &c) ? BG_ENOMEM : 0;
  fprintf(out, "\nint bg_jacobian(double t, const double *x, const double *p, const double *u, double *J) {\n"
               "  double v[%d];\n  for (int k = 0; k < BG_NX * BG_NX; k++) J[k] = 0;\n"
               "  bg_jac_entries(t, x, p, u, v);\n  for (int k = 0; k < %d; k++) J[bg_jac_row[k] + bg_jac_col[k] * BG_NX] = v[k];\n"
               "  (void)bg_state_names; (void)bg_param_names; (void)bg_param_defaults;\n  return 0;\n}\n",
          n ? n : 1, n);
  bg_free(e);
  bg_free(ri);
  bg_free(rj);
  return rc;
}

int bg_model_explain(const bg_model *m, FILE *out) {
  if (!compiled(m)) return BG_ESTATE;
  namer_ctx c = {m, 0, {{0}}, 0};
  fprintf(out, "right-hand side tape: %d instructions, %zu registers (parameters, states, inputs, time, constants, roots, work), %d roots\n", bg_tape_ninstr(m->t_rhs),
          bg_tape_work_size(m->t_rhs), bg_tape_nroots(m->t_rhs));
  bg_emit_tape(m->t_rhs, out, leaf_name, &c);
  return 0;
}
