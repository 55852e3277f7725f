#!/usr/bin/env bash
# Configures (once) and builds impactsim with Ninja. BUILD_DIR (default
# build), BUILD_TYPE (default Release) and extra CMake arguments may be given.
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD_DIR=${BUILD_DIR:-build}
BUILD_TYPE=${BUILD_TYPE:-Release}
cmake -S . -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE="$BUILD_TYPE" "$@" > /dev/null
cmake --build "$BUILD_DIR" -j "${JOBS:-$(nproc)}"
