#!/usr/bin/env bash
# Builds the unit tests with ThreadSanitizer in build-tsan/ and runs every test
# that uses more than one thread: the thread team itself, agents side by side,
# the batch split, resuming runs that use them, and two trainers in one process.
# Any data race fails the run.
# OpenMP is left out of this build: libgomp is not instrumented, so TSan would
# report its internals; imbue's own threads are the thread team. IMBUE_NATIVE
# is on, as in the other builds, so that the blocked matrix kernel and its
# per-thread buffers run under it where the CPU has AVX-512.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install-deps.sh
# -O1 -g1, as the AddressSanitizer build (scripts/test-sanitizers.sh): a third of the build time.
cmake -S . -B build-tsan -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g1 -DNDEBUG" \
  -DIMBUE_OPENMP=OFF -DIMBUE_NATIVE=ON \
  -DCMAKE_CXX_FLAGS="-fsanitize=thread" -DCMAKE_EXE_LINKER_FLAGS="-fsanitize=thread" > /dev/null
cmake --build build-tsan -j "$(nproc)" --target imbue_tests imbue_env_seam_tests
export TSAN_OPTIONS=halt_on_error=1:second_deadlock_stack=1
build-tsan/tests/imbue_tests \
  --gtest_filter='ThreadTeam.*:Maddpg.*:Determinism.AgentThreads*:Determinism.BatchThreads*:*ResumeInProcess.*Thread*:BlockedMatmul.RepeatsBitForBitOnAnyThread:ScopedCompute.*'
# Two trainers on two threads at once, each with its own kernel.
build-tsan/tests/imbue_env_seam_tests --gtest_filter='EnvSeam.TrainersInOneProcessDoNotChangeEachOthersBits'
