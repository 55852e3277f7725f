#!/usr/bin/env bash
# Installs the Debian 12 packages impactsim needs to build, test and run.
# Non-interactive; skips what is already installed. Needs root (or sudo).
# gnuplot renders `impactctl plot`'s figures (SVG and PNG) and is part of the
# default set, since the tests check those figures; --with-plots is accepted
# for older instructions and changes nothing. clang-14 and its runtime
# (libFuzzer, sanitizers) build the fuzz targets that scripts/test.sh runs.
# locales brings localedef and the POSIX locale source: the number tests
# compile a locale with a decimal comma from them (they fall back to an
# iostreams-only stand-in without it). libcpp-httplib-dev is the live view's
# tests' HTTP client (the server serves it with its own front); chromium is the headless browser its test drives. libpq-dev is
# the PostgreSQL store's client library; postgresql-15 is the server the
# store and replica tests start themselves (initdb + pg_ctl in a temporary
# folder, on 127.0.0.1): the package's own "main" cluster is not used, and
# is stopped if the installation started it. --with-benchmark-peers adds
# DART (libdart-dev) and NLopt (libnlopt-cxx-dev), core_bench's optional
# peers, for scripts/benchmarks.sh; nothing else needs them.
set -euo pipefail

PACKAGES=(
  build-essential cmake ninja-build pkg-config
  libeigen3-dev
  libprotobuf-dev protobuf-compiler
  libgrpc++-dev protobuf-compiler-grpc
  cyclonedds-dev cyclonedds-tools
  libgtest-dev libgmock-dev googletest libbenchmark-dev
  libcli11-dev libyaml-cpp-dev libsqlite3-dev libjemalloc-dev
  libpq-dev postgresql-15
  libcpp-httplib-dev libssl-dev zlib1g-dev libbrotli-dev
  openssl locales
  gnuplot-nox
  clang-14 libclang-rt-14-dev
  chromium
)
for arg in "$@"; do
  case "$arg" in
    --with-benchmark-peers) PACKAGES+=(libdart-dev libnlopt-cxx-dev) ;;
    --with-plots) ;;
    *) echo "install-deps: unknown option $arg (--with-benchmark-peers)" >&2; exit 2 ;;
  esac
done

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q 'install ok installed'; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#PACKAGES[@]} packages present"
  exit 0
fi

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
echo "install-deps: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
# The tests start their own PostgreSQL; the package's cluster is not left running.
if command -v pg_lsclusters >/dev/null && pg_lsclusters --no-header 2>/dev/null | grep -q online; then
  pg_lsclusters --no-header | awk '$4 == "online" {print $1, $2}' | while read -r v c; do
    $SUDO pg_ctlcluster "$v" "$c" stop || true
  done
fi
