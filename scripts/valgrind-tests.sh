#!/bin/sh
# Run the engine's test programs under valgrind (memcheck): any invalid access, use of an
# uninitialised value or definite leak fails the run.
# Usage: sh scripts/valgrind-tests.sh BUILD
set -e
BUILD=${1:-build}
command -v valgrind >/dev/null 2>&1 || { echo "valgrind: not installed, skipped"; exit 0; }
fail=0
for t in test_reference test_diagnostics test_equilibrium test_params test_solve test_expr test_inputs test_cli; do
  if valgrind -q --error-exitcode=3 --leak-check=full --errors-for-leak-kinds=definite \
       "$BUILD/$t" > "$BUILD/valgrind_$t.log" 2>&1; then
    echo "valgrind: $t clean"
  else
    echo "valgrind: $t FAILED (see $BUILD/valgrind_$t.log)"; tail -30 "$BUILD/valgrind_$t.log"; fail=1
  fi
done
exit $fail
