#!/usr/bin/env bash
# A disk that fills during training: the run stops with the file and the error
# named (exit 2), the last checkpoint stays whole, no temporary file is left,
# and the run, moved to a disk with room, resumes to the same bits as a run
# that never ran out of space. Needs a 2 MB tmpfs, so root and mount(2): where
# the file system cannot be mounted it is skipped (exit 77).
# Usage: disk_full_test.sh IMBUE_BINARY CONFIG
set -euo pipefail
imbue=$1
config=$2
work=$(mktemp -d)
small="$work/small"
mkdir -p "$small"
cleanup() {
  umount "$small" 2> /dev/null || true
  rm -rf "$work"
}
trap cleanup EXIT
if ! mount -t tmpfs -o size=2m tmpfs "$small" 2> /dev/null; then
  echo "skipped: cannot mount a small tmpfs here (needs root and mount permission)"
  exit 77
fi
fail() {
  echo "FAIL: $*"
  exit 1
}
# paper-single's checkpoint is 1.5 MB: the first fits, the second cannot be
# written beside it.
sets=(train.iterations=40 train.checkpoint_interval=10)

rc=0
"$imbue" train "$config" --set "${sets[@]}" --out "$small/run" -q 2> "$work/stderr" || rc=$?
[ "$rc" -eq 2 ] || fail "expected exit 2 on a full disk, got $rc"
grep -Eq "checkpoint\.bin\.tmp\.[0-9]+: write failed: No space left on device" "$work/stderr" ||
  fail "the message does not name the file and the error: $(cat "$work/stderr")"
! compgen -G "$small/run/checkpoint.bin.tmp*" > /dev/null || fail "a temporary file was left behind"
"$imbue" inspect "$small/run" --json > "$work/kept.json" || fail "the last checkpoint is not whole"
grep -q '"iteration": 10,' "$work/kept.json" || fail "the last checkpoint is not iteration 10's"

cp -r "$small/run" "$work/moved"
"$imbue" train --resume "$work/moved" -q 2> /dev/null || fail "the resume on a disk with room failed"
"$imbue" train "$config" --set "${sets[@]}" --out "$work/reference" -q 2> /dev/null
# Every section's digest but RLOG's, which holds the timings.
digests() { "$imbue" inspect "$1" | awk '$1 ~ /^[A-Z][A-Z][A-Z][A-Z]$/ && $1 != "RLOG" {print $1, $4}'; }
[ "$(digests "$work/moved" | wc -l)" -eq 7 ] || fail "inspect did not list the 7 deterministic sections"
diff <(digests "$work/moved") <(digests "$work/reference") || fail "the resumed run differs from the reference"
echo "disk full: stopped at the second checkpoint with exit 2, iteration 10 kept, resumed bit-identical"
