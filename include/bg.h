/*
** bg.h -- the public interface of the bond-graph engine.
**
** A bg_model is one bond graph on its way through the pipeline:
**
**   .bg text --parse--> AST --elaborate--> flat bond graph --causality--> causal graph
**     --equations--> expression DAG --> tape (right-hand side, Jacobian, outputs)
**     --> simulate (CVODE) / equilibrium (KINSOL) / modes (LAPACK) / print / DOT / C.
**
** Load text with bg_model_load_file() or bg_model_load_string() (several calls may register
** files that `import` finds by name, for models embedded in a program), then bg_model_compile().
** After compilation the state, parameter, input and output tables are fixed; parameter and
** input values may change at any time without recompiling.
**
** Conventions.  Every call that can fail returns an int status: 0 (BG_OK) or a negative
** bg_status code; the message is kept in the model (bg_model_errmsg), never in a global, and
** model errors read "file:line:col: error: message".  Strings returned by the model are owned by
** it and live as long as it does.  Vectors are arrays of double in the model's order; matrices
** are dense column-major (M[i + j*rows]).  All quantities are SI.
*/
#ifndef BG_H
#define BG_H

#include <stdio.h>
#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Every public function is marked BG_API; everything else in the library is compiled hidden
** (-fvisibility=hidden), and the build checks that nothing else is exported. */
#if defined(__GNUC__)
#define BG_API extern __attribute__((visibility("default")))
#else
#define BG_API extern
#endif

/* Status codes: name, value, message. */
#define BG_STATUS_LIST(X)                                           \
  X(OK, 0, "ok")                                                    \
  X(ENOMEM, -1, "out of memory")                                    \
  X(EIO, -2, "cannot read or write a file")                         \
  X(ESYNTAX, -3, "syntax error")                                    \
  X(ENAME, -4, "unknown or duplicate name")                         \
  X(EUNIT, -5, "bad unit")                                          \
  X(EMODEL, -6, "invalid bond graph")                               \
  X(ECAUSAL, -7, "causality cannot be assigned")                    \
  X(ELOOP, -8, "algebraic loop cannot be solved")                   \
  X(EDERIV, -9, "storage element in derivative causality")          \
  X(ESOLVER, -10, "solver failure")                                 \
  X(EARG, -11, "invalid argument")                                  \
  X(ESTATE, -12, "model not in the right state for this call")      \
  X(EVALUE, -13, "value out of range")

typedef enum {
#define X(name, value, msg) BG_##name = value,
  BG_STATUS_LIST(X)
#undef X
} bg_status;

BG_API const char *bg_status_string(int status);

typedef struct bg_model bg_model;

/* ---- building ------------------------------------------------------------------------- */

BG_API bg_model *bg_model_new(void);                 /* NULL when out of memory */
BG_API void bg_model_free(bg_model **m);             /* accepts NULL; clears *m */
BG_API const char *bg_model_errmsg(const bg_model *m);  /* last error, "" if none */

/* Parse a file (its directory is searched by `import`).  The first file loaded is the top-level
** model; later ones only contribute subsystem definitions. */
BG_API int bg_model_load_file(bg_model *m, const char *path);
/* Same for text in memory; name is used in messages and by `import "name"`.
** If top is 0 the text only registers subsystems for `import`. */
BG_API int bg_model_load_string(bg_model *m, const char *name, const char *text, int top);

/* Override a parameter's value (by name) before or after compiling; SI units. */
BG_API int bg_model_set(bg_model *m, const char *name, double value);

/* Elaborate subsystems, assign causality, build the equations and compile the tapes.
** On a causality problem the status is BG_ECAUSAL/BG_EDERIV/BG_ELOOP and
** bg_model_print_causality() still reports every bond and problem. */
BG_API int bg_model_compile(bg_model *m);

/* ---- tables --------------------------------------------------------------------------- */

BG_API int bg_model_nstates(const bg_model *m);
BG_API const char *bg_model_state_name(const bg_model *m, int i);   /* "p_mass", "q_spring" */
BG_API int bg_model_state_index(const bg_model *m, const char *name);  /* -1 if absent */
BG_API int bg_model_nparams(const bg_model *m);
BG_API const char *bg_model_param_name(const bg_model *m, int i);
BG_API const char *bg_model_param_unit(const bg_model *m, int i);   /* as declared, "" if none */
BG_API int bg_model_param_index(const bg_model *m, const char *name);
BG_API double bg_model_param_value(const bg_model *m, int i);
BG_API int bg_model_set_param(bg_model *m, int i, double value);   /* dependents recomputed */
BG_API int bg_model_ninputs(const bg_model *m);
BG_API const char *bg_model_input_name(const bg_model *m, int i);
BG_API const char *bg_model_input_unit(const bg_model *m, int i);   /* as declared, "" if none */
BG_API int bg_model_input_index(const bg_model *m, const char *name);
/* Replace input i's expression by a constant, or by a function of time (fn NULL: back to the
** model's own expression).  fn is called with the model's user pointer. */
BG_API int bg_model_set_input_value(bg_model *m, int i, double value);
BG_API int bg_model_set_input_fn(bg_model *m, int i, double (*fn)(double t, void *ud), void *ud);
/* Breakpoints of input i's function (call after bg_model_set_input_fn): the n times, in any
** order, at which its value or its slope jumps (a step, the ends of a ramp or of a bump, the knots
** of a table).  The array is copied; n may be 0 (smooth everywhere).  bg_model_simulate stops
** the integration at every one inside the run and restarts after it, so no step crosses it,
** and takes the function as smooth in between.  A function input that enters the state
** equations with no breakpoints given bounds the step to 1/100 of the run instead (the engine
** cannot see into it).  A later bg_model_set_input_fn or _value forgets them.  BG_ESTATE if
** the input is not given by a function. */
BG_API int bg_model_set_input_breaks(bg_model *m, int i, const double *t, int n);
BG_API int bg_model_noutputs(const bg_model *m);
BG_API const char *bg_model_output_name(const bg_model *m, int i);
BG_API const char *bg_model_output_unit(const bg_model *m, int i);  /* "" if none given */
BG_API int bg_model_output_index(const bg_model *m, const char *name);

/* ---- evaluation (after compile) -------------------------------------------------------- */

BG_API int bg_model_rhs(bg_model *m, double t, const double *x, double *xdot);
BG_API int bg_model_outputs(bg_model *m, double t, const double *x, double *y);
BG_API int bg_model_jacobian(bg_model *m, double t, const double *x, double *J);  /* n x n */
BG_API int bg_model_input_jacobian(bg_model *m, double t, const double *x, double *B); /* n x nu */
/* Output Jacobians: C (ny x n) and D (ny x nu). */
BG_API int bg_model_output_jacobian(bg_model *m, double t, const double *x, double *C, double *D);
/* Energy bookkeeping at (t, x): stored energy, power dissipated in R elements and fields, and
** net power delivered by sources.  d(stored)/dt = p_source - p_dissipated holds exactly.  The
** stored energy is exact for linear laws and energy-form laws (C E = ..., I E = ..., CF E = ...),
** NaN when some storage element has a force or momentum law (e = ..., f = ...). */
BG_API int bg_model_energy(bg_model *m, double t, const double *x, double *stored,
                           double *p_dissipated, double *p_source);
/* Diagonal of the Hessian of the stored energy, d2E/dx_i^2 at x = 0 (1/m for an inertia, k for
** a spring): weights that turn a mode shape into its energy distribution over the states. */
BG_API int bg_model_energy_weights(bg_model *m, double *w);
/* Initial state: the values given in the model (`init` or zeros). */
BG_API int bg_model_initial_state(const bg_model *m, double *x);

/* ---- solving --------------------------------------------------------------------------- */

/* Inputs between output times are never stepped over, and the answer does not depend on the
** output grid: bg_model_simulate stops and restarts the integration at every breakpoint of the
** equations in the run -- where a step, sign, abs, min, max, comparison or if switches on an
** argument affine in t with known coefficients (t - t1, (t - t0)/w, ...), and the breakpoints
** given for function inputs (bg_model_set_input_breaks) -- and bounds the step by the inputs'
** time scale: a quarter of the shortest 1/|b| over the affine arguments a + b t of sin, exp,
** tanh, ... (the bump exp(-((t - 0.5)/0.05)^2): 0.05 s, h <= 0.0125 s), and 1/100 of the run
** when a function input with no breakpoints given enters the equations (docs/engine.md). */
typedef struct {
  double rtol, atol;      /* defaults 1e-8, 1e-10 */
  double h_max;           /* largest step; 0 = the default bound above, HUGE_VAL = none */
  long max_steps;         /* per output interval (plus its length / h_max); 0 = default */
  /* Fields added later; a positional initialiser of the four above leaves them 0 (the default).
  ** max_order: the largest order of CVODE's BDF method, 1..5 (0 = 5).  A lightly damped stiff
  ** mode (a stiff bushing) lies outside the stability region of orders 3-5 unless the step is
  ** small, so CVODE takes many small steps at high order; max_order 2 (A-stable) or 3 lets it
  ** step over such modes.  stab_lim_det: 1 turns on CVODE's stability-limit detection
  ** (CVodeSetStabLimDet), which lowers the order when it finds the step limited by stability
  ** rather than accuracy; it acts at orders 3 and above.  Either changes the step sequence, so
  ** answers agree with the default's to the tolerances, not bit for bit.  BG_EARG for values
  ** outside these ranges. */
  int max_order;
  int stab_lim_det;
} bg_sim_opts;

/* Called at every output time with the state and the outputs; nonzero stops. */
typedef int (*bg_sim_fn)(double t, const double *x, const double *y, void *ud);

/* Integrate x (initial state in, final state out) from t0 to t_end with output every dt_out
** (dt_out <= 0: at t0 and t_end only).  A model with no states evaluates its outputs at the
** output times (x may then be NULL).
** Energy: when energy is not NULL, energy[0..3) receive the source work, the dissipated work
** and the residual of the power balance (stored(t_end) - stored(t0) - source + dissipated). */
BG_API int bg_model_simulate(bg_model *m, const bg_sim_opts *opts, double t0, double *x,
                             double t_end, double dt_out, bg_sim_fn fn, void *ud,
                             double energy[3]);

/* Equilibrium x' = 0 at time t; x is the initial guess in, the solution out.  Where storage
** elements are dependent (their states redundant) or momenta conserved, the equilibrium returned
** is the one the dynamics reach from x: every linear invariant keeps its initial value. */
BG_API int bg_model_equilibrium(bg_model *m, double t, double *x);

/* Eigenvalues of the Jacobian at (t, x): re[n], im[n] (n = nstates), sorted by |lambda|;
** vr (n x n, LAPACK's real packing of complex pairs) may be NULL. */
BG_API int bg_model_modes(bg_model *m, double t, const double *x, double *re, double *im,
                          double *vr);
/* Natural frequency (Hz) and damping ratio of the eigenvalue re + i im:
** omega_n = |lambda|, zeta = -re / |lambda|; a real eigenvalue has frequency 0 and zeta = +-1
** (sign of -re); lambda = 0 gives frequency 0 and zeta 0. */
BG_API void bg_mode_info(double re, double im, double *freq_hz, double *zeta);

/* ---- printing -------------------------------------------------------------------------- */

typedef enum { BG_PRINT_TEXT, BG_PRINT_LATEX } bg_print_format;

/* Every bond with the side that sets its effort, the states, and every causality problem. */
BG_API int bg_model_print_causality(const bg_model *m, FILE *out);
/* The state equations, as in the paper's Appendix: dp_NAME/dt = ... */
BG_API int bg_model_print_equations(const bg_model *m, FILE *out, bg_print_format fmt);
/* For a linear model: the A, B, C, D matrices at x = 0, u = 0 (BG_EVALUE if nonlinear). */
BG_API int bg_model_print_matrices(bg_model *m, FILE *out);
/* Graphviz DOT: power half-arrows and causal strokes; subsystem instances drawn as clusters. */
BG_API int bg_model_write_dot(const bg_model *m, FILE *out);
/* Only the nodes whose flattened name starts with prefix ("rear."); bonds leaving the subset end
** in an ellipsis node, as the paper draws the bonds that join its figures. */
BG_API int bg_model_write_dot_subset(const bg_model *m, FILE *out, const char *prefix);
/* Straight-line C for the right-hand side, the Jacobian and the outputs. */
BG_API int bg_model_emit_c(const bg_model *m, FILE *out);
/* Listing of the compiled right-hand-side tape. */
BG_API int bg_model_explain(const bg_model *m, FILE *out);

/* ---- memory -------------------------------------------------------------------------- */

/* The engine's allocator, which programs built on it may share so that one failure hook reaches
** every allocation: malloc, calloc, realloc and free of the C library, counted.  bg_free accepts
** NULL; bg_strdup's copy is freed with bg_free. */
BG_API void *bg_malloc(size_t n);
BG_API void *bg_calloc(size_t count, size_t size);
BG_API void *bg_realloc(void *p, size_t n);
BG_API void bg_free(void *p);
BG_API char *bg_strdup(const char *s);
BG_API char *bg_strndup(const char *s, size_t n);
/* Test hook: fail the allocation that comes n allocations from now (n = 1: the next one) and
** every one after it; n = 0 turns failure off.  Returns the number of allocations made since
** the last call (to size an out-of-memory loop), counted in the calling thread. */
BG_API long bg_mem_fail_after(long n);

/* ---- units ----------------------------------------------------------------------------- */

/* A unit system: udunits2's database (read when the context is made, which takes some
** milliseconds) with the aliases "deg" and "kph", and a cache of converters.  A model makes its
** own the first time it converts a unit; a program that compiles many models shares one with
** bg_model_set_units (before loading; the model does not own it, and it must outlive the
** model).  One thread at a time.  bg_units_new: BG_ENOMEM, or BG_EUNIT when the database
** cannot be read (reason in err); free with bg_units_free (accepts NULL, clears *u). */
typedef struct bg_units bg_units;
BG_API int bg_units_new(bg_units **u, char *err, size_t errlen);
BG_API void bg_units_free(bg_units **u);
BG_API int bg_model_set_units(bg_model *m, bg_units *u);

/* Convert value given in unit (udunits2 syntax: "kN/m", "N mm/deg", "km/h") to SI.  If
** si_unit is not NULL the unit must be convertible to it (same dimension) and the value is
** converted to si_unit.  On failure returns BG_EUNIT and writes a reason to err. */
BG_API int bg_units_to_si(bg_units *u, double value, const char *unit, const char *si_unit, double *si,
                          char *err, size_t errlen);
/* Convert an SI value to the given unit (for display). */
BG_API int bg_units_from_si(bg_units *u, double si, const char *unit, double *value, char *err,
                            size_t errlen);

#ifdef __cplusplus
}
#endif
#endif
