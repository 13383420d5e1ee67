#!/usr/bin/env bash
# Times whole `imbue train` processes of the presets beside a PyTorch
# implementation of the same algorithm, alternating the two, ROUNDS times:
# paper-single for 300 iterations and paper-dual for 60, as the speed targets
# count them (docs/performance.md). imbue's figure is the process's wall time
# (start-up, test episodes and the final checkpoint included); the
# reference's is the training time its summary.json reports (start-up
# excluded), at one thread (--threads 1) unless told otherwise: Debian's
# 1.13's fastest setting on two cores; PyTorch 2.13 is faster at two
# (docs/performance.md).
#
# The reference runs under each Python in REFERENCE_PYTHONS (space-separated;
# PATH:N runs it at N threads instead of one). By default: Debian's
# /usr/bin/python3 (python3-torch, 1.13) and .venv-torch/bin/python (PyTorch
# 2.13's CPU wheel, made by scripts/torch-venv.sh), each where it exists and
# imports torch. Within a round each preset runs imbue before each reference,
# so that every ratio compares two processes run one after the other; the
# references' order alternates from round to round. Each line names the
# reference's torch version and threads, and the end prints each ratio's
# median per preset, torch version and threads.
#
# Usage: scripts/speed-vs-reference.sh IMBUE REFERENCE_DIR [ROUNDS] [--set KEY=VALUE ...]
#   Run from the repository root. REFERENCE_DIR holds maddpg_ref.py; extra
#   --set arguments go to every imbue run.
set -euo pipefail
imbue=$1
reference=$(cd "$2" && pwd)
rounds=${3:-3}
shift 3 || shift $#
root=$(cd "$(dirname "$0")/.." && pwd)
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

if [ -z "${REFERENCE_PYTHONS:-}" ]; then
  REFERENCE_PYTHONS=
  for candidate in /usr/bin/python3 "$root/.venv-torch/bin/python"; do
    if [ -x "$candidate" ] && "$candidate" -c 'import torch' 2> /dev/null; then
      REFERENCE_PYTHONS="$REFERENCE_PYTHONS $candidate"
    fi
  done
fi
pythons=()
versions=()
counts=()
for entry in $REFERENCE_PYTHONS; do
  python=$entry
  threads=1
  case $entry in *:*) python=${entry%:*} threads=${entry##*:} ;; esac
  # The reference runs in a scratch directory: make a relative path absolute.
  case $python in
    /*) ;;
    */*) [ -d "$(dirname "$python")" ] && python=$(cd "$(dirname "$python")" && pwd)/$(basename "$python") ;;
  esac
  if ! version=$("$python" -c 'import torch; print(torch.__version__)' 2> /dev/null); then
    echo "speed-vs-reference: $python does not import torch" >&2
    exit 2
  fi
  pythons+=("$python")
  versions+=("$version")
  counts+=("$threads")
  echo "reference python $python: torch $version, --threads $threads"
done
if [ ${#pythons[@]} -eq 0 ]; then
  echo "speed-vs-reference: no Python that imports torch (install python3-torch, run scripts/torch-venv.sh, or set REFERENCE_PYTHONS)" >&2
  exit 2
fi

seconds() { /usr/bin/python3 -c 'import json,sys; s=json.load(open(sys.argv[1])); print(s["wall_s"], s["rollout_s"], s["update_s"])' "$1"; }
for round in $(seq 1 "$rounds"); do
  order=$(seq 0 $((${#pythons[@]} - 1)))
  [ $((round % 2)) -eq 0 ] && order=$(echo "$order" | tac)
  for preset in single dual; do
    iterations=$([ "$preset" = single ] && echo 300 || echo 60)
    agents=$([ "$preset" = single ] && echo 1 || echo 2)
    for k in $order; do
      start=$(date +%s.%N)
      "$imbue" train "configs/paper-$preset.toml" --out "$work/imbue-$preset" --force -q \
        --set "train.iterations=$iterations" "$@" > /dev/null
      end=$(date +%s.%N)
      rm -rf "$work/ref-$preset"
      (cd "$work" && "${pythons[$k]}" "$reference/maddpg_ref.py" --agents "$agents" --obs-mode full \
        --iterations "$iterations" --eval-every 0 --final-eval 0 --threads "${counts[$k]}" --out "ref-$preset" > /dev/null)
      read -r torch rollout update < <(seconds "$work/ref-$preset/summary.json")
      /usr/bin/python3 -c "import sys; i=float(sys.argv[2])-float(sys.argv[1]); t=float(sys.argv[3]); \
n=int(sys.argv[10]); \
print(f'round {sys.argv[4]} paper-{sys.argv[5]} ({sys.argv[6]} iterations): imbue {i:.2f} s, torch {sys.argv[7]} \
on {n} thread{\"s\" if n > 1 else \"\"} {t:.2f} s (rollout {float(sys.argv[8]):.2f} s, update {float(sys.argv[9]):.2f} s), {t/i:.1f}x')" \
        "$start" "$end" "$torch" "$round" "$preset" "$iterations" "${versions[$k]}" "$rollout" "$update" "${counts[$k]}" \
        | tee -a "$work/lines"
    done
  done
done
# The medians, per preset, torch version and threads, from the lines above.
/usr/bin/python3 - "$work/lines" << 'EOF'
import re, statistics, sys
ratios = {}
for line in open(sys.argv[1]):
    m = re.match(r"round \d+ (\S+) .*: imbue .* s, torch (\S+ on \d+ threads?) .*, ([0-9.]+)x$", line)
    ratios.setdefault((m.group(1), m.group(2)), []).append(float(m.group(3)))
for (preset, version), values in ratios.items():
    print(f"median {preset}, torch {version}: {statistics.median(values):.1f}x "
          f"({' / '.join(f'{v:.1f}' for v in values)}, {len(values)} rounds)")
EOF
