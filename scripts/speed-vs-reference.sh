#!/usr/bin/env bash
# Times whole `imbue train` processes of the presets beside a PyTorch
# implementation of the same algorithm, alternating the two, ROUNDS times:
# paper-single for 300 iterations and paper-dual for 60, as the speed targets
# count them (docs/performance.md). imbue's figure is the process's wall time
# (start-up, test episodes and the final checkpoint included); the
# reference's is the training time its summary.json reports (start-up
# excluded), at one thread, its fastest setting on two cores.
#
# Usage: scripts/speed-vs-reference.sh IMBUE REFERENCE_DIR [ROUNDS] [--set KEY=VALUE ...]
#   REFERENCE_DIR holds maddpg_ref.py; extra --set arguments go to every imbue run.
set -euo pipefail
imbue=$1
reference=$2
rounds=${3:-3}
shift 3 || shift $#
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
seconds() { /usr/bin/python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["wall_s"])' "$1"; }
for round in $(seq 1 "$rounds"); do
  for preset in single dual; do
    iterations=$([ "$preset" = single ] && echo 300 || echo 60)
    agents=$([ "$preset" = single ] && echo 1 || echo 2)
    start=$(date +%s.%N)
    "$imbue" train "configs/paper-$preset.toml" --out "$work/imbue-$preset" --force -q \
      --set "train.iterations=$iterations" "$@" > /dev/null
    end=$(date +%s.%N)
    (cd "$work" && /usr/bin/python3 "$reference/maddpg_ref.py" --agents "$agents" --obs-mode full \
      --iterations "$iterations" --eval-every 0 --final-eval 0 --threads 1 --out "ref-$preset" > /dev/null)
    torch=$(seconds "$work/ref-$preset/summary.json")
    /usr/bin/python3 -c "import sys; i=float(sys.argv[2])-float(sys.argv[1]); t=float(sys.argv[3]); \
print(f'round {sys.argv[4]} paper-{sys.argv[5]} ({sys.argv[6]} iterations): imbue {i:.2f} s, torch {t:.2f} s, {t/i:.1f}x')" \
      "$start" "$end" "$torch" "$round" "$preset" "$iterations"
  done
done
