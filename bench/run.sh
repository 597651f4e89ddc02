#!/bin/sh
# run.sh -- run the engine benchmark and print its table.
# Usage: sh bench/run.sh [BUILD_DIR] [--quick]   (BUILD_DIR defaults to build)
# The binary is built by CMake from bench/bench_engine.c as BUILD_DIR/bench_engine; the
# emitted-C part needs a C compiler on PATH (cc, or $CC).
BUILD=${1:-build}
shift 2>/dev/null || true
HERE=$(cd "$(dirname "$0")/.." && pwd)
case $BUILD in /*) ;; *) BUILD=$HERE/$BUILD ;; esac
EXE=$BUILD/bench_engine
if [ ! -x "$EXE" ]; then
  echo "run.sh: $EXE not found; build first: cmake -S . -B build && cmake --build build" >&2
  exit 1
fi
echo "host: $(uname -srm), $(getconf _NPROCESSORS_ONLN 2>/dev/null || echo '?') cpus"
echo "cc:   $(${CC:-cc} --version 2>/dev/null | head -1)"
echo
exec "$EXE" "$@"
