#!/bin/sh
# cli_bg.sh -- end-to-end test of the `bg` command on the example models.
# Usage: sh tests/cli_bg.sh BG_EXE CTBA_EXE SOURCE_DIR
# Runs each subcommand (check, equations, simulate, modes, dot, emit-c), checks exit codes,
# output formats (CSV shape, JSON validity, DOT header, C that compiles) and the error path
# (message "file:line:col: error:", non-zero exit, no output file left behind).
# Prints "N passed, M failed" and exits non-zero if anything failed.

BG=${1:?usage: cli_bg.sh BG_EXE CTBA_EXE SOURCE_DIR}
SRC=${3:?usage: cli_bg.sh BG_EXE CTBA_EXE SOURCE_DIR}
EX=$SRC/examples
TMP=$(mktemp -d "${TMPDIR:-/tmp}/cli_bg.XXXXXX") || exit 1
trap 'rm -rf "$TMP"' EXIT INT TERM
PASS=0
FAIL=0

ok() { PASS=$((PASS + 1)); echo "ok   $1"; }
bad() { FAIL=$((FAIL + 1)); echo "FAIL $1"; [ -n "$2" ] && sed 's/^/     | /' "$2" | head -20; }
# check NAME CMD...: run a shell condition, record the result
check() { name=$1; shift; if "$@"; then ok "$name"; else bad "$name" "$LOG"; fi; }
json_ok() { python3 -c 'import json,sys; json.load(sys.stdin)' < "$1" 2>/dev/null; }

# ---- bg check ----------------------------------------------------------------------------
LOG=$TMP/check.out
"$BG" check "$EX/quarter_car.bg" > "$LOG" 2>&1
check "check quarter_car: exit 0" [ $? -eq 0 ]
missing=0
sed -n 's/^bond *\([A-Za-z0-9_.]*\) *-> *\([A-Za-z0-9_.]*\).*/\1 \2/p' "$EX/quarter_car.bg" > "$TMP/bonds"
[ -s "$TMP/bonds" ] || missing=1
while read -r a b; do
  grep -w -- "$a" "$LOG" | grep -qw -- "$b" || { missing=1; echo "     bond $a -> $b not listed"; }
done < "$TMP/bonds"
check "check quarter_car: lists every bond" [ $missing -eq 0 ]

# ---- bg equations ------------------------------------------------------------------------
LOG=$TMP/eq.out
"$BG" equations "$EX/quarter_car.bg" > "$LOG" 2>&1
check "equations: exit 0" [ $? -eq 0 ]
check "equations: d(p_ms)/dt line" grep -q '^d(p_ms)/dt = ' "$LOG"
check "equations: d(q_tyre)/dt line" grep -q '^d(q_tyre)/dt = ' "$LOG"
# a compliance's rate inside another equation reads as the quotient it is
check "equations: d(q_spring)/dt as a factor" grep -q 'b_s\*(d(q_spring)/dt)' "$LOG"
check "equations: no dq_NAME/dt" sh -c "! grep -q 'dq_\|dp_' '$LOG'"

# ---- bg simulate: CSV --------------------------------------------------------------------
LOG=$TMP/sim.log
CSV=$TMP/msd.csv
"$BG" simulate "$EX/msd.bg" --t-end 10 --dt-out 0.1 --out "$CSV" > "$LOG" 2>&1
check "simulate msd: exit 0" [ $? -eq 0 ]
check "simulate msd: CSV written" [ -s "$CSV" ]
if [ -s "$CSV" ]; then
  cp "$CSV" "$LOG"
  n=$(wc -l < "$CSV" | tr -d ' ')
  check "simulate msd: 102 lines (header + 101 rows), got $n" [ "$n" -eq 102 ]
  head -1 "$CSV" > "$TMP/header"
  LOG=$TMP/header
  check "simulate msd: header starts with time" grep -Eq '^"?(t|time)"?(,|$)' "$TMP/header"
  check "simulate msd: header has the states" sh -c "grep -q p_mass '$TMP/header' && grep -q q_spring '$TMP/header'"
  check "simulate msd: header has the outputs" sh -c "grep -q position '$TMP/header' && grep -q velocity '$TMP/header'"
  LOG=$CSV
  # last row: t = 10, q_spring = 0.236635118 (reference case 3), 6 digits
  check "simulate msd: x(10) matches case 3" python3 - "$CSV" <<'PY'
import csv, sys
rows = list(csv.reader(open(sys.argv[1])))
h = [c.strip() for c in rows[0]]
last = [float(v) for v in rows[-1]]
ok = abs(last[0] - 10) < 1e-9 and abs(last[h.index("q_spring")] - 0.236635118) < 1e-6 \
    and abs(last[h.index("p_mass")] - 0.034664857) < 1e-6
sys.exit(0 if ok else 1)
PY
fi

# ---- bg simulate: JSON -------------------------------------------------------------------
LOG=$TMP/sim.json
"$BG" simulate "$EX/msd.bg" --t-end 1 --dt-out 0.1 --json > "$LOG" 2> "$TMP/sim.err"
check "simulate --json: exit 0" [ $? -eq 0 ]
check "simulate --json: valid JSON" json_ok "$LOG"

# ---- bg simulate: a pulse between output times --------------------------------------------
# examples/pulse.bg: q = A w = 0.02 after the pulse, on the default grid and on a 2-row one
for dt in "" "--dt-out 0.5" "--dt-out 0.5 --h-max inf" "--h-max 0.01"; do
  LOG=$TMP/pulse.json
  "$BG" simulate "$EX/pulse.bg" --t-end 1 $dt --json > "$LOG" 2> "$TMP/pulse.err"
  check "simulate pulse.bg ${dt:-(default grid)}: q = A w" python3 - "$LOG" <<'PY'
import json, sys
q = json.load(open(sys.argv[1]))["states"]["q_cap"]
sys.exit(0 if abs(q - 0.02) < 1e-9 else 1)   # rtol 1e-8 of 0.02, and a constant rate is exact
PY
done

LOG=$TMP/hmax.err
"$BG" simulate "$EX/pulse.bg" --t-end 1 --h-max 0 > /dev/null 2> "$LOG"
check "simulate --h-max 0: refused with exit 2" [ $? -eq 2 ]
check "simulate --h-max 0: says why" grep -q "h-max must be positive" "$LOG"

# ---- bg modes ----------------------------------------------------------------------------
LOG=$TMP/modes.json
"$BG" modes "$EX/quarter_car.bg" --json > "$LOG" 2> "$TMP/modes.err"
check "modes --json: exit 0" [ $? -eq 0 ]
check "modes --json: valid JSON" json_ok "$LOG"
check "modes --json: 1.2254 Hz mode with its fields" python3 - "$LOG" <<'PY'
import json, sys
d = json.load(open(sys.argv[1]))
ms = d["modes"]
keys = {"re", "im", "freq_hz", "damping_ratio"}
ok = all(keys <= set(m) for m in ms) and any(
    abs(m["freq_hz"] - 1.2254) < 1e-3 and abs(m["damping_ratio"] - 0.2178) < 1e-3 for m in ms) \
    and any(abs(m["freq_hz"] - 11.1809) < 1e-3 for m in ms)
sys.exit(0 if ok else 1)
PY

# ---- --set changes the result ------------------------------------------------------------
LOG=$TMP/modes_set.json
"$BG" modes "$EX/quarter_car.bg" --set m_s=300 --json > "$LOG" 2> "$TMP/modes_set.err"
check "modes --set m_s=300: exit 0" [ $? -eq 0 ]
# heavier body: the body mode drops below 1.2254 Hz
check "modes --set m_s=300: body mode lower" python3 - "$LOG" <<'PY'
import json, sys
ms = json.load(open(sys.argv[1]))["modes"]
f = min(m["freq_hz"] for m in ms if m["freq_hz"] > 0)
sys.exit(0 if f < 1.2254 - 0.02 else 1)
PY

# ---- error path --------------------------------------------------------------------------
printf '1 j\nI mass m = 1\nbond j -> nowhere\n' > "$TMP/bad.bg"
OUT=$TMP/bad.csv
LOG=$TMP/bad.err
"$BG" simulate "$TMP/bad.bg" --t-end 1 --dt-out 0.1 --out "$OUT" > "$TMP/bad.stdout" 2> "$LOG"
check "bad model: non-zero exit" [ $? -ne 0 ]
check "bad model: file:line:col: error: on stderr" grep -q 'bad\.bg:3:11: error:' "$LOG"
check "bad model: message names 'nowhere'" grep -q 'nowhere' "$LOG"
check "bad model: no output file left" [ ! -e "$OUT" ]
# a model that loads but fails in the solver (zero mass: the rhs is not finite)
printf 'param m0 = 0\nI mass m = m0\nC spring k = 1\n1 v\nbond v -> mass\nbond v -> spring\ninit spring = 1\n' > "$TMP/nan.bg"
OUT=$TMP/nan.csv
"$BG" simulate "$TMP/nan.bg" --t-end 1 --dt-out 0.1 --out "$OUT" > "$TMP/nan.stdout" 2> "$LOG"
check "solver failure: non-zero exit" [ $? -ne 0 ]
check "solver failure: error on stderr" grep -q 'error:' "$LOG"
check "solver failure: no output file left" [ ! -e "$OUT" ]
"$BG" check "$TMP/no_such_file.bg" > /dev/null 2> "$LOG"
check "missing file: non-zero exit" [ $? -ne 0 ]
"$BG" > /dev/null 2> "$LOG"
check "no arguments: non-zero exit" [ $? -ne 0 ]
"$BG" frobnicate "$EX/msd.bg" > /dev/null 2> "$LOG"
check "unknown subcommand: non-zero exit" [ $? -ne 0 ]

# ---- bg dot ------------------------------------------------------------------------------
LOG=$TMP/qc.dot
"$BG" dot "$EX/quarter_car.bg" > "$LOG" 2>&1
check "dot: exit 0" [ $? -eq 0 ]
check "dot: starts with digraph" [ "$(head -c 7 "$LOG")" = "digraph" ]

# ---- bg emit-c ---------------------------------------------------------------------------
LOG=$TMP/qc.c
"$BG" emit-c "$EX/quarter_car.bg" > "$LOG" 2> "$TMP/emit.err"
check "emit-c: exit 0" [ $? -eq 0 ]
cc -std=c11 -Wall -c "$LOG" -o "$TMP/qc.o" > "$TMP/cc.log" 2>&1
rc=$?
LOG=$TMP/cc.log
check "emit-c: output compiles with cc -c" [ $rc -eq 0 ]

# ---- every refusal is said ----------------------------------------------------------------
# an input whose time derivative the equations use (a capacitor across an effort source)
printf 'param c = 2 F\nparam r = 1 ohm\ninput E = sin(t) V\nSE src e = E\nC cap c = c\nR res r = r\nC cap2 c = c\n0 v\n1 j\nbond src -> v\nbond v -> cap\nbond v -> j\nbond j -> res\nbond j -> cap2\n' > "$TMP/rate.bg"
LOG=$TMP/rate.err
"$BG" simulate "$TMP/rate.bg" --t-end 1 --set E=1 > /dev/null 2> "$LOG"
check "--set of an input whose rate is used: non-zero exit" [ $? -ne 0 ]
check "--set of an input whose rate is used: the engine's message on stderr" grep -q "input 'E' cannot be replaced" "$LOG"
# a --set unit of the wrong dimension: volts declared, kilograms given
printf 'param V = 12 V\nparam r = 2 ohm\nparam c = 0.25 F\nSE src e = V\nR res r = r\nC cap c = c\n1 j\nbond src -> j\nbond j -> res\nbond j -> cap\n' > "$TMP/volts.bg"
LOG=$TMP/volts.err
"$BG" simulate "$TMP/volts.bg" --t-end 1 --set V=3kg > "$TMP/volts.out" 2> "$LOG"
check "--set V=3kg on a parameter in volts: non-zero exit" [ $? -ne 0 ]
check "--set V=3kg: --set:1:4: error: naming the unit" grep -q "^--set:1:4: error: bad unit 'kg' for 'V'" "$LOG"
"$BG" simulate "$TMP/volts.bg" --t-end 1 --set V=3000mV > "$TMP/volts.out" 2> "$LOG"
check "--set V=3000mV: accepted" [ $? -eq 0 ]
"$BG" simulate "$TMP/volts.bg" --t-end 1 --set Vv=3 > /dev/null 2> "$LOG"
check "--set of a mistyped name: did you mean" grep -q "did you mean 'V'" "$LOG"

# ---- the command line: --help, --version, misplaced and mistyped words --------------------
for c in check equations simulate modes dot emit-c explain; do
  LOG=$TMP/help_$c.out
  "$BG" $c --help > "$LOG" 2>&1
  check "bg $c --help: exit 0 and usage" sh -c "[ $? -eq 0 ] && grep -q '^usage: bg $c' '$LOG'"
done
LOG=$TMP/version.out
"$BG" --version > "$LOG" 2>&1
check "bg --version: exit 0" sh -c "[ $? -eq 0 ] && grep -q '^bg [0-9]' '$LOG'"
"$BG" simulate --version > "$LOG" 2>&1
check "bg simulate --version: exit 0" sh -c "[ $? -eq 0 ] && grep -q '^bg [0-9]' '$LOG'"
LOG=$TMP/before.err
"$BG" --json modes "$EX/msd.bg" > /dev/null 2> "$LOG"
check "an option before the command word: exit 2 with a hint" sh -c "[ $? -eq 2 ] && grep -q 'goes after the command word' '$LOG'"
LOG=$TMP/typo.err
"$BG" simulat "$EX/msd.bg" > /dev/null 2> "$LOG"
check "a mistyped command: did you mean" sh -c "[ $? -eq 2 ] && grep -q \"did you mean 'simulate'\" '$LOG'"
"$BG" simulate "$EX/msd.bg" --t-edn 1 > /dev/null 2> "$LOG"
check "a mistyped option: did you mean" sh -c "[ $? -eq 2 ] && grep -q \"did you mean '--t-end'\" '$LOG'"
"$BG" check "$EX/msd.bg" --json > /dev/null 2> "$LOG"
check "an option the command does not take: refused" [ $? -eq 2 ]

# ---- output files: a destination that is not a regular file is refused, nothing left behind ----
echo keep > "$TMP/target.txt"
ln -s "$TMP/target.txt" "$TMP/link.csv"
LOG=$TMP/link.err
"$BG" simulate "$EX/msd.bg" --t-end 1 --out "$TMP/link.csv" > /dev/null 2> "$LOG"
check "--out to a symbolic link: refused" [ $? -ne 0 ]
check "--out to a symbolic link: the link and its target untouched" sh -c "[ -L '$TMP/link.csv' ] && [ \"\$(cat '$TMP/target.txt')\" = keep ]"
mkdir "$TMP/outdir"
"$BG" emit-c "$EX/msd.bg" --out "$TMP/outdir" > /dev/null 2> "$LOG"
check "--out to a folder: refused with a message" sh -c "[ $? -ne 0 ] && grep -q 'is a directory' '$LOG'"
check "no temporary left beside the outputs" sh -c "! ls -A '$TMP' | grep -q '^\.'"

echo "$PASS passed, $FAIL failed"
[ "$FAIL" -eq 0 ]
