#!/usr/bin/env bash
# Regenerates the README's figures (docs/figures/) from the reference runs:
# paper-single and paper-dual, seed 1, as the reproduction study trains them
# (Eigen's matrix products and one batch thread, see scripts/reproduce-study.sh).
# Runs that already exist under runs/study/ are reused, not retrained.
set -euo pipefail
cd "$(dirname "$0")/.."
[ -x build/imbue ] || scripts/build.sh
for preset in paper-single paper-dual; do
  run=runs/study/$preset-full-seed1
  if [ ! -f "$run/evaluation.json" ]; then
    build/imbue train "configs/$preset.toml" --set seed=1 --set env.observation=full \
      --set train.matmul=eigen --set train.batch_threads=1 --out "$run" --force -q
    build/imbue eval "$run" --episodes 1000 --trajectories "$run/trajectories.jsonl" --json-out "$run/evaluation.json" > /dev/null
  fi
  build/imbue plot "$run" --out "docs/figures/$preset"
  rm -f "docs/figures/$preset"/*.svg  # The README shows PNGs; SVGs stay a plot output.
done
