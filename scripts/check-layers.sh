#!/bin/sh
# check-layers.sh SRC_DIR LIB.a -- the engine's files form layers without cycles.
#  1. No include cycle between the modules of SRC_DIR (a module is a file pair bg_X.c/bg_X.h;
#     bg_int.h, the model object, belongs to bg_model), bg_main.c left out.
#  2. No call cycle between them: the object files of LIB.a, joined where one uses a symbol
#     another defines (nm), form no cycle either.
#  3. Only the facade (bg_model.c, bg_sim.c, bg_print.c) includes bg_int.h: the stages below
#     see their own headers, not the whole model.
# Prints every offence and exits 1 if there is one.
set -e
src=$1
lib=$2
tmp=${TMPDIR:-/tmp}/check-layers.$$
trap 'rm -f "$tmp".*' EXIT INT TERM
bad=0

module() {   # file name -> module name
  case "$1" in
    bg_int.h) echo bg_model ;;
    *) echo "${1%.*}" ;;
  esac
}

# ---- 1. includes
: > "$tmp.inc"
for f in "$src"/bg_*.c "$src"/bg_*.h; do
  b=$(basename "$f")
  [ "$b" = bg_main.c ] && continue
  from=$(module "$b")
  sed -n 's/^#include "\(bg_[a-z_]*\.h\)".*/\1/p' "$f" | while read -r h; do
    [ -f "$src/$h" ] || continue
    to=$(module "$h")
    if [ "$from" != "$to" ]; then echo "$from $to"; fi
  done >> "$tmp.inc"
done

# ---- 2. symbols: which object defines what, and who uses it
nm -A "$lib" 2>/dev/null | awk '
  NF == 3 { split($1, p, ":"); obj = p[2]; sub(/\.c\.o$/, "", obj); sub(/\.o$/, "", obj)
    if ($2 ~ /^[TDBRC]$/) def[$3] = obj
    else if ($2 == "U") use[obj, $3] = 1 }
  END { for (key in use) { split(key, q, SUBSEP); if ((q[2] in def) && def[q[2]] != q[1]) print q[1], def[q[2]] } }
' | sort -u > "$tmp.sym"

# Kahn: strip modules with no outgoing edge until none is left; what remains lies on a cycle.
cycles() {   # edges file, what
  sort -u "$1" | awk -v what="$2" '
    { out[$1] = out[$1] " " $2; deg[$1]++; if (!($2 in deg)) deg[$2] += 0; edge[NR] = $0 }
    END {
      changed = 1
      while (changed) {
        changed = 0
        for (m in deg) if (!(m in gone) && deg[m] == 0) {
          gone[m] = 1; changed = 1
          for (i in edge) { split(edge[i], e, " "); if (e[2] == m && !(e[1] in gone)) deg[e[1]]-- }
        }
      }
      for (i in edge) { split(edge[i], e, " "); if (!(e[1] in gone) && !(e[2] in gone)) { print what " cycle: " e[1] " -> " e[2]; bad = 1 } }
      exit bad
    }'
}
cycles "$tmp.inc" include || bad=1
cycles "$tmp.sym" call || bad=1
[ -s "$tmp.sym" ] || { echo "no symbols read from $lib"; bad=1; }

# ---- 3. bg_int.h only in the facade
for f in "$src"/bg_*.c "$src"/bg_*.h; do
  b=$(basename "$f")
  case "$b" in bg_model.c|bg_sim.c|bg_print.c|bg_int.h|bg_main.c) continue ;; esac
  if grep -q '^#include "bg_int.h"' "$f"; then
    echo "$b includes bg_int.h: a stage below the facade sees only the headers of the stages it uses"
    bad=1
  fi
done

[ $bad -eq 0 ] && echo "layers: no include or call cycle between the engine's modules; bg_int.h only in the facade"
exit $bad
