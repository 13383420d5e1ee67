#!/usr/bin/env bash
# Regenerates docs/results.md's "price of character" tables and figures: the
# shipped sweep (175 runs of paper-single; about 17 minutes with two jobs on
# two cores), its report, and the copies under docs/figures/price-of-character/.
# Extra arguments go to `imbue sweep` (e.g. --set train.iterations=100 for a
# smoke test, with --out elsewhere).
set -euo pipefail
cd "$(dirname "$0")/.."
[ -x build/imbue ] || scripts/build.sh
out=runs/sweeps/price-of-character
build/imbue sweep configs/sweeps/price-of-character.toml --out "$out" --jobs 2 -q "$@"
build/imbue report "$out"
mkdir -p docs/figures/price-of-character
cp "$out"/report/{settings.md,settings.csv,runs.csv,price_of_character.png,measures_vs_lambda.png} \
   docs/figures/price-of-character/
echo "docs/figures/price-of-character/ regenerated from $out"
