#!/usr/bin/env bash
# imbue's side of the MADDPG peer comparison on simple_spread_v3 (docs/results-spread.md,
# "MADDPG peers, side by side"): trains configs/spread.toml at the comparison's reduced budget,
# one run per seed, each under /usr/bin/time -v (wall time and peak resident memory).
#
#   scripts/peers/train-imbue.sh [ITERATIONS] [SEEDS...]
#     ITERATIONS  default 1000 (x 100 env steps per iteration = 100 000 joint environment steps)
#     SEEDS       default 1 2 3
#
# Writes runs/peers/imbue-seedN/ (the run directory) and runs/peers/imbue-seedN.time (time -v's
# report). train.agent_threads is set to 1 so that imbue, like the PyTorch peers (torch at one
# thread), trains on one core. Needs build/imbue (scripts/build.sh).
# PEERS_NAME (default imbue) names the run directories and PEERS_SET adds one more --set, e.g.
# PEERS_NAME=imbue-u6 PEERS_SET=train.updates_per_iteration=6 for 6 updates per 100 steps.
# scripts/peers/evaluate.py then evaluates the runs in PettingZoo's own simple_spread_v3.
set -euo pipefail
cd "$(dirname "$0")/../.."
iterations=${1:-1000}
shift || true
seeds=("$@")
[ ${#seeds[@]} -gt 0 ] || seeds=(1 2 3)
mkdir -p runs/peers
for seed in "${seeds[@]}"; do
  out=runs/peers/${PEERS_NAME:-imbue}-seed$seed
  /usr/bin/time -v -o "$out.time" build/imbue train configs/spread.toml --out "$out" -q --force \
    --set seed="$seed" --set train.iterations="$iterations" --set train.agent_threads=1 \
    ${PEERS_SET:+--set "$PEERS_SET"}
  grep -E "Elapsed|Maximum resident" "$out.time" | sed "s|^|seed $seed: |"
done
