#!/bin/sh
# Install the Debian packages ctba needs, only those missing. Runs as root (or via sudo).
set -e
PKGS="build-essential cmake pkg-config clang libclang-rt-14-dev libsundials-dev liblapacke-dev liblapack-dev libblas-dev libplplot-dev plplot-driver-cairo libmatio-dev libudunits2-dev graphviz libcmocka-dev libjansson-dev help2man libmicrohttpd-dev chromium"
missing=""
for p in $PKGS; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing="$missing $p"
done
# Node.js and npm for the design page of `ctba serve` (its npm packages are installed by the
# build, `npm ci`), from Debian unless a Node.js is already there.
command -v node >/dev/null 2>&1 || missing="$missing nodejs"
command -v npm >/dev/null 2>&1 || missing="$missing npm"
[ -z "$missing" ] && exit 0
echo "installing:$missing"
SUDO=""
[ "$(id -u)" -ne 0 ] && SUDO="sudo"
$SUDO apt-get update -qq
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq $missing
