#!/usr/bin/env bash
# The reproduction study of docs/results.md: both kinds of preset, every
# observation mode, 3 seeds for one agent and 2 for two, 1000 evaluation
# episodes each, then the ablations that justify each change in the tuned
# presets. Runs land in runs/study/; finished runs are reused when re-run.
# Arguments select parts: single, dual (or dual-exact and dual-tuned, to run
# the two halves side by side), ablations (default: single dual ablations),
# and shipped: the tuned presets as they ship, with the kernel "fastest" picks
# (bf16 where the CPU has AVX512-BF16) and paper-single's two batch threads.
#
# The study's tables were made with Eigen's matrix products and one batch
# thread, before the presets took the faster settings, which round
# differently; the other parts pin those two settings so that every number
# reproduces bit for bit with the -march=native build.
set -euo pipefail
cd "$(dirname "$0")/.."
[ -x build/imbue ] || scripts/build.sh
study_as_shipped() { /usr/bin/python3 scripts/study.py --imbue build/imbue --runs runs/study --episodes 1000 "$@"; }
study() { study_as_shipped --set train.matmul=eigen --set train.batch_threads=1 "$@"; }
parts=${*:-single dual ablations shipped}
for part in $parts; do
  case "$part" in
    single)
      for preset in paper-exact-single paper-single; do
        for mode in displacement heading full; do
          study --seeds 1 2 3 --variant "$preset-$mode=configs/$preset.toml env.observation=$mode"
        done
      done ;;
    dual|dual-exact|dual-tuned)
      presets="paper-exact-dual paper-dual"
      [ "$part" = dual-exact ] && presets=paper-exact-dual
      [ "$part" = dual-tuned ] && presets=paper-dual
      for preset in $presets; do
        for mode in displacement heading full; do
          study --seeds 1 2 --variant "$preset-$mode=configs/$preset.toml env.observation=$mode"
        done
      done ;;
    ablations)
      # paper-single with one change undone at a time.
      study --seeds 1 2 3 \
        --variant "undo-reward=configs/paper-single.toml env.reward=distance" \
        --variant "undo-regularizer=configs/paper-single.toml algo.regularizer=batch_mean_l2" \
        --variant "undo-lr=configs/paper-single.toml algo.actor_lr=0.04 algo.critic_lr=0.06" \
        --variant "undo-lr-actor=configs/paper-single.toml algo.actor_lr=0.04" \
        --variant "per-state-l2=configs/paper-single.toml algo.regularizer=per_state_l2" \
        --variant "lambda0=configs/paper-single.toml algo.lambda=0" ;;
    shipped)
      study_as_shipped --seeds 1 2 3 --variant "shipped-paper-single=configs/paper-single.toml"
      study_as_shipped --seeds 1 2 --variant "shipped-paper-dual=configs/paper-dual.toml" ;;
    *) echo "unknown part '$part' (single, dual, dual-exact, dual-tuned, ablations, shipped)" >&2; exit 2 ;;
  esac
done
