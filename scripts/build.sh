#!/usr/bin/env bash
# Configures and builds imbue in build/ (Release). Extra arguments go to cmake,
# e.g. scripts/build.sh -DIMBUE_NATIVE=ON
set -euo pipefail
cd "$(dirname "$0")/.."
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release "$@" > /dev/null
cmake --build build -j "$(nproc)"
