#!/bin/sh
# check-exports.sh LIB.a... INCLUDE_DIR -- every symbol a library exports (defined, global, default
# visibility) must be declared in a public header of INCLUDE_DIR: the rest is compiled hidden
# (-fvisibility=hidden, BG_API marks the exports).  Prints the offenders and exits 1 if any.
set -e
n=$#
inc=$(eval echo "\${$n}")
bad=0
i=1
while [ $i -lt $n ]; do
  lib=$(eval echo "\${$i}")
  # readelf -s: Num Value Size Type Bind Vis Ndx Name
  for s in $(readelf -sW "$lib" | awk '$5 == "GLOBAL" && $6 == "DEFAULT" && $7 != "UND" && ($4 == "FUNC" || $4 == "OBJECT") { print $8 }' | sort -u); do
    if ! grep -q -w -- "$s" "$inc"/*.h; then
      echo "exported but not in a public header: $s ($(basename "$lib"))"
      bad=1
    fi
  done
  i=$((i + 1))
done
[ $bad -eq 0 ] && echo "exports: every exported symbol is in $inc"
exit $bad
