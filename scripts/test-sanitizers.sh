#!/usr/bin/env bash
# Builds the library, CLI and unit tests with AddressSanitizer and
# UndefinedBehaviorSanitizer in build-asan/ and runs the whole unit suite
# (the CLI tests run the sanitized binary too). Any report fails the run.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install-deps.sh
cmake -S . -B build-asan -DCMAKE_BUILD_TYPE=RelWithDebInfo -DIMBUE_SANITIZE=ON -DIMBUE_NATIVE=ON > /dev/null
cmake --build build-asan -j "$(nproc)" --target imbue_tests imbue_cli
ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1 build-asan/tests/imbue_tests
