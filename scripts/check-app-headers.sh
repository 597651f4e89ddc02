#!/bin/sh
# check-app-headers.sh CC SOURCE_DIR [INCLUDE_DIR...] -- compile every file of the application
# (app/*.c) with only the public headers (include/), its own folder and the system libraries'
# include folders on the include path: app/ must not need the engine's internal headers (src/).
CC=$1
SRC=$2
shift 2
flags="-std=c11 -D_POSIX_C_SOURCE=200809L -fsyntax-only -I$SRC/include -I$SRC/app"
for d in "$@"; do flags="$flags -I$d"; done
fail=0
for f in "$SRC"/app/*.c; do
  if ! $CC $flags "$f" 2>/tmp/check-app-headers.$$; then
    echo "app/$(basename "$f") does not build with only include/ and app/:"
    head -5 /tmp/check-app-headers.$$
    fail=1
  fi
done
rm -f /tmp/check-app-headers.$$
[ $fail -eq 0 ] && echo "app/: every file builds with only include/ and app/ on the include path"
exit $fail
