#!/usr/bin/env bash
# The main job: install, build, train the paper's single-agent setting,
# characterize it on 1000 episodes, draw its figures, and say where it all is.
# Usage: scripts/quickstart.sh [PRESET] (default: paper-single; e.g. paper-dual)
set -euo pipefail
cd "$(dirname "$0")/.."
preset=${1:-paper-single}
run=runs/$preset

scripts/install-deps.sh
scripts/build.sh
build/imbue train "configs/$preset.toml" --out "$run" --force
build/imbue eval "$run" --episodes 1000 --trajectories "$run/trajectories.jsonl" --json-out "$run/evaluation.json"
build/imbue plot "$run"
echo
echo "Outputs in $run/: config.toml metrics.csv checkpoint.bin summary.json evaluation.json trajectories.jsonl figures/"
