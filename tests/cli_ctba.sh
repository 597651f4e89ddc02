#!/bin/sh
# cli_ctba.sh -- end-to-end checks of the `ctba` command: its outputs read back, its error
# messages on bad parameter files, and the files `ctba report` writes (JSON checked by Python).
# Usage: sh tests/cli_ctba.sh BG_EXE CTBA_EXE SOURCE_DIR.  Prints "N passed, M failed"; exits
# non-zero when any check fails.  Works in a fresh temporary folder removed at the end.
BG=$1
CTBA=$2
SRC=$3
[ -x "$CTBA" ] || { echo "usage: cli_ctba.sh BG_EXE CTBA_EXE SOURCE_DIR"; exit 2; }
T=$(mktemp -d) || exit 2
trap 'rm -rf "$T"' EXIT
pass=0
fail=0
ok() { pass=$((pass + 1)); }
bad() { fail=$((fail + 1)); echo "FAIL: $1"; }
check() { if eval "$2"; then ok; else bad "$1"; fi; }

# python3 -c helper: json file, python expression on d
jq_py() { python3 -c "import json,sys; d=json.load(open(sys.argv[1])); sys.exit(0 if ($2) else 1)" "$1"; }

# ---- params round trip ----
"$CTBA" params >"$T/p1.txt" 2>"$T/err" ; check "ctba params" '[ $? -eq 0 ] && [ -s "$T/p1.txt" ]'
"$CTBA" params --params "$T/p1.txt" >"$T/p2.txt" 2>"$T/err"
check "params read back" 'cmp -s "$T/p1.txt" "$T/p2.txt"'

# ---- bad parameter files: FILE:LINE:COL: error:, exit != 0 ----
printf 'm_s = 1280 kg\nk_nonsense = 3 N/m\n' >"$T/unknown.txt"
printf 'k_sf = 21.9 kg\n' >"$T/unit.txt"
printf '# masses\nm_us = -3 kg\n' >"$T/mass.txt"
for f in unknown unit mass; do
  "$CTBA" static --params "$T/$f.txt" >"$T/out" 2>"$T/err"
  rc=$?
  check "bad params ($f): exit code" '[ $rc -ne 0 ]'
  check "bad params ($f): message" 'grep -q "$T/$f.txt:[0-9][0-9]*:[0-9][0-9]*: error:" "$T/err"'
done

# ---- static ----
"$CTBA" static --json >"$T/static.json" 2>"$T/err"
check "static --json" '[ $? -eq 0 ] && jq_py "$T/static.json" "all(k in d[\"tire_load_N\"] for k in (\"fl\",\"fr\",\"rl\",\"rr\"))"'

# ---- modes ----
"$CTBA" modes --json >"$T/modes.json" 2>"$T/err"
check "modes --json" '[ $? -eq 0 ] && jq_py "$T/modes.json" "len(d[\"modes\"]) > 5 and all(k in d[\"modes\"][0] for k in (\"name\",\"re\",\"im\",\"freq_hz\",\"damping_ratio\")) and d[\"speed_kph\"] == 65"'
check "modes names bounce/roll/hop" 'jq_py "$T/modes.json" "all(any(m[\"name\"].startswith(p) for m in d[\"modes\"]) for p in (\"body bounce\",\"roll\",\"wheel hop front\",\"wheel hop rear\"))"'
check "modes: the two arm camber modes are told apart" 'jq_py "$T/modes.json" "sum(m[\"name\"].startswith(\"arm camber rotation, in phase\") for m in d[\"modes\"]) == 1 and sum(m[\"name\"].startswith(\"arm camber rotation, anti-phase\") for m in d[\"modes\"]) == 1"'
"$CTBA" modes >"$T/modes_text.txt" 2>"$T/err"
check "modes text: zero eigenvalues in one row" '[ "$(grep -c "zero eigenvalues" "$T/modes_text.txt")" -eq 1 ] && ! grep -q "static:" "$T/modes_text.txt"'
"$CTBA" modes --speed 100 >"$T/modes.txt" 2>"$T/err"
check "modes --speed text" '[ $? -eq 0 ] && grep -q "100 km/h" "$T/modes.txt"'

# ---- equations, graph ----
"$CTBA" equations >"$T/eq.txt" 2>"$T/err"
check "equations" '[ $? -eq 0 ] && grep -q "^d(p_[^)]*)/dt = " "$T/eq.txt" && ! grep -q "dq_\|dp_" "$T/eq.txt"'
"$CTBA" graph --out "$T/graph" --quiet >"$T/out" 2>"$T/err"
check "graph --out" '[ $? -eq 0 ] && ls "$T/graph"/*.dot >/dev/null 2>&1'

# ---- kc, step steer ----
"$CTBA" kc --json --out "$T/kc" >"$T/kc.json" 2>"$T/err"
check "kc --json" '[ $? -eq 0 ] && jq_py "$T/kc.json" "\"bump\" in json.dumps(d) and \"roll\" in json.dumps(d)"'
# signs a chassis engineer expects of a twist beam: roll understeer (bumped wheel toes in),
# lateral-force oversteer, brake toe-out, positive wheel rate
check "kc signs" 'jq_py "$T/kc.json" "d[\"roll\"][\"roll_steer_deg_per_deg\"] > 0 and d[\"lateral\"][\"compliance_steer_deg_per_kN\"] < 0 and d[\"brake_left\"][\"compliance_steer_deg_per_kN\"][\"left\"] < 0 and d[\"bump\"][\"wheel_rate_N_per_mm\"] > 0"'
"$CTBA" step-steer --json --out "$T/step" >"$T/step.json" 2>"$T/err"
check "step-steer --json" '[ $? -eq 0 ] && jq_py "$T/step.json" "\"yaw_rate_gain_1_s\" in d[\"metrics\"]"'
# a left steer turns left: positive yaw rate and lateral acceleration, a_y = U r at steady state
check "step-steer signs" 'jq_py "$T/step.json" "d[\"metrics\"][\"yaw_rate_ss_deg_s\"] > 0 and d[\"metrics\"][\"lat_accel_ss_m_s2\"] > 0 and abs(d[\"metrics\"][\"lat_accel_ss_m_s2\"] - 65/3.6*d[\"metrics\"][\"yaw_rate_ss_deg_s\"]*3.141592653589793/180) < 0.02*d[\"metrics\"][\"lat_accel_ss_m_s2\"]"'

# ---- report ----
"$CTBA" report --out "$T/rep" --quiet >"$T/rep.txt" 2>"$T/err"
rc=$?
check "report: exit 0" '[ $rc -eq 0 ]'
check "report: index.html" '[ -s "$T/rep/index.html" ] && grep -q "<html" "$T/rep/index.html"'
check "report: report.json" 'jq_py "$T/rep/report.json" "all(k in d for k in (\"kc\",\"step_steer\",\"modes\",\"params\")) and len(d[\"modes\"]) > 5"'
check "report: summary on stdout" 'grep -q "index.html" "$T/rep.txt"'
check "report: bump steer zero to round-off printed as 0" 'grep -q "bump steer (toe-in +)  *0  deg/m" "$T/rep.txt"'
check "report: svg and kc.json linked" 'grep -q "href=\"kc_bump.svg\"" "$T/rep/index.html" && grep -q "href=\"kc.json\"" "$T/rep/index.html" && grep -q "href=\"step_steer.svg\"" "$T/rep/index.html"'
check "report: the single-track reference beside the step steer" 'grep -q "<td>steady yaw rate</td><td>[0-9.]*</td><td>deg/s</td><td>[0-9]" "$T/rep/index.html"'
check "report: no temporaries" '[ -z "$(ls -A "$T/rep" | grep "^\.")" ]'
check "report: images referenced exist" 'for p in $(grep -o "src=\"[^\"]*\"" "$T/rep/index.html" | sed "s/src=\"//;s/\"//"); do [ -f "$T/rep/$p" ] || exit 1; done'
"$CTBA" report --out "$T/rep_bad" --quiet --set k_nonsense=3 >"$T/out" 2>"$T/err"
rc=$?
check "failing report: exit != 0" '[ $rc -ne 0 ]'
check "failing report: no content" '[ ! -d "$T/rep_bad" ] || [ -z "$(ls -A "$T/rep_bad")" ]'

# ---- a scenario's CSV series with a line longer than 1 KB: read whole, not cut at 1024 bytes ----
printf 'duration 1 s\nspeed 65 km/h\nsteer csv long.csv unit=deg\n' >"$T/long.scn"
{ printf 't, deg\n0, 0\n'; printf '0.5, 1   # %s\n' "$(head -c 1500 /dev/zero | tr '\0' c)"; printf '1, 1\n'; } >"$T/long.csv"
"$CTBA" simulate "$T/long.scn" --out "$T/long" --quiet >"$T/out" 2>"$T/err"
check "scenario CSV with a 1.5 KB line" '[ $? -eq 0 ] && [ -s "$T/long/long.csv" ]'

# ---- the command line: --help, --version, options before the command word, did-you-mean ----
for c in report kc step-steer simulate modes static equations graph params; do
  "$CTBA" $c --help >"$T/help.out" 2>&1
  check "ctba $c --help" '[ $? -eq 0 ] && grep -q "^usage: ctba $c" "$T/help.out"'
done
"$CTBA" --version >"$T/out" 2>&1; check "ctba --version" '[ $? -eq 0 ] && grep -q "^ctba [0-9]" "$T/out"'
"$CTBA" kc --version >"$T/out" 2>&1; check "ctba kc --version" '[ $? -eq 0 ] && grep -q "^ctba [0-9]" "$T/out"'
"$CTBA" --json static >"$T/static2.json" 2>"$T/err"
check "a common option before the command word is accepted" '[ $? -eq 0 ] && cmp -s "$T/static.json" "$T/static2.json"'
"$CTBA" --speed 100 modes >"$T/out" 2>"$T/err"
check "a command option before the command word: exit 2, hint" '[ $? -eq 2 ] && grep -q "goes after the command word (.*ctba modes --speed" "$T/err"'
"$CTBA" stati >"$T/out" 2>"$T/err"
check "a mistyped command: did you mean" '[ $? -eq 2 ] && grep -q "did you mean .static." "$T/err"'
"$CTBA" modes --sped 100 >"$T/out" 2>"$T/err"
check "a mistyped option: did you mean" '[ $? -eq 2 ] && grep -q "did you mean .--speed." "$T/err"'
"$CTBA" static --latex >"$T/out" 2>"$T/err"
check "an option the command does not take: exit 2" '[ $? -eq 2 ] && grep -q "no option .--latex." "$T/err"'

echo "$pass passed, $fail failed"
[ "$fail" -eq 0 ]
