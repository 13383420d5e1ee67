#!/usr/bin/env bash
# Regenerates fuzz/corpus/checkpoint/: real checkpoints of fuzz/checkpoint-fuzz.toml
# trained by the imbue binary given (default build/imbue) with its replay
# buffer part full (1 iteration), exactly full (4), wrapped (9, 30), then damaged
# copies of one of them, which the loader must reject or restore safely (among
# them states behind the checksum that no training reaches).
# Usage: fuzz/make-checkpoint-corpus.sh [IMBUE_BINARY]
set -euo pipefail
cd "$(dirname "$0")/.."
imbue=${1:-build/imbue}
out=fuzz/corpus/checkpoint
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

rm -f "$out"/iteration-*.bin "$out"/damaged-*.bin  # not crash-*: inputs that found bugs
for n in 1 4 9 30; do
  "$imbue" train fuzz/checkpoint-fuzz.toml --out "$work/$n" --set train.iterations=$n -q > /dev/null
  cp "$work/$n/checkpoint.bin" "$out/iteration-$n.bin"
done

base="$out/iteration-9.bin"
size=$(stat -c %s "$base")
# poke FILE OFFSET BYTE: overwrite one byte in place.
poke() { printf "\\x$3" | dd of="$1" bs=1 seek="$2" conv=notrunc status=none; }

head -c $((size / 2)) "$base" > "$out/damaged-truncated.bin"
# The checksum's last byte: only a parse that skips the checksum gets further.
cp "$base" "$out/damaged-checksum.bin" && poke "$out/damaged-checksum.bin" $((size - 1)) 00
# The CONF section's length (bytes 16-23) made huge.
cp "$base" "$out/damaged-section-length.bin" && poke "$out/damaged-section-length.bin" 23 7f
# The first network's hidden width: NETS starts after CONF (12-byte frame from byte
# 12, then its payload); past NETS's own frame come a u32 count and i32 input.
conf_length=$(od -An -t u8 -j 16 -N 8 "$base" | tr -d ' ')
cp "$base" "$out/damaged-network-shape.bin" && poke "$out/damaged-network-shape.bin" $((24 + conf_length + 12 + 8)) 09
# States no training reaches, each where the checksum would hide it from a parse
# that checks it: a NaN first Adam moment (OPTM: frame, u32 count, i64 step,
# u64 length, then the floats) and an all-zero exploration generator (RNGS:
# frame, then four u64 words).
section() { "$imbue" inspect "$base" --json | /usr/bin/python3 -c \
  "import json,sys; print(next(s['offset'] for s in json.load(sys.stdin)['sections'] if s['tag'] == '$1'))"; }
optm=$(section OPTM)
cp "$base" "$out/damaged-nan-moment.bin"
printf '\x00\x00\xc0\x7f' | dd of="$out/damaged-nan-moment.bin" bs=1 seek=$((optm + 12 + 4 + 8 + 8)) conv=notrunc status=none
rngs=$(section RNGS)
cp "$base" "$out/damaged-zero-generator.bin"
head -c 32 /dev/zero | dd of="$out/damaged-zero-generator.bin" bs=1 seek=$((rngs + 12)) conv=notrunc status=none
ls -l "$out"
