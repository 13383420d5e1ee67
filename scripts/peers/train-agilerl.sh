#!/usr/bin/env bash
# AgileRL's side of the MADDPG peer comparison on simple_spread_v3 (docs/results-spread.md,
# "MADDPG peers, side by side"): runs scripts/peers/train_agilerl.py once per seed, one after
# another, each under /usr/bin/time -v (wall time and peak resident memory).
#
#   scripts/peers/train-agilerl.sh [STEPS] [SEEDS...]     default 100000 steps, seeds 1 2 3
#
# Writes runs/peers/agilerl-seedN/ (agent.pt, train.json) and runs/peers/agilerl-seedN.time.
# Needs the venv of scripts/peers/requirements.txt in .venv-peers (see that file).
set -euo pipefail
cd "$(dirname "$0")/../.."
steps=${1:-100000}
shift || true
seeds=("$@")
[ ${#seeds[@]} -gt 0 ] || seeds=(1 2 3)
mkdir -p runs/peers
for seed in "${seeds[@]}"; do
  out=runs/peers/agilerl-seed$seed
  PYTHONWARNINGS=ignore /usr/bin/time -v -o "$out.time" .venv-peers/bin/python scripts/peers/train_agilerl.py \
    --seed "$seed" --steps "$steps" --out "$out"
  grep -E "Elapsed|Maximum resident" "$out.time" | sed "s|^|seed $seed: |"
done
