#!/usr/bin/env bash
# The sweep's and the report's guarantees of issue 33 (docs/reliability.md,
# "Sweeps and reports"), each with the command a user would run:
#   1 a point run under other settings is refused, naming it and the setting;
#   2 values that differ never share a point's directory;
#   3 a point that cannot be written fails alone (--jobs 1 and 2), and a bad
#     evaluation.json is named by the report, which never crashes;
#   9 a grid past the bound is refused naming its axes; --list is quick;
#  10 a point another sweep is running is left to it, not marked failed, and
#     two sweeps side by side both succeed;
#  13 the report's tables neutralize formulas and markup, and a name edited
#     into sweep.json cannot lead the report outside the sweep directory.
# Usage: sweep_trust_test.sh IMBUE SOURCE_DIR [CLASS...]  (all classes by default)
set -uo pipefail
imbue=$1
source_dir=$2
shift 2
classes=${*:-"1 2 3 9 10 13"}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
failures=0
fail() { echo "FAIL: $*" >&2; failures=$((failures + 1)); }
wants() { [[ " $classes " == *" $1 "* ]]; }

# sweep_file FILE ITERATIONS AXES...: a sweep of tiny runs (a few hundredths of a second each).
sweep_file() {
  local file=$1 iterations=$2
  shift 2
  {
    echo "base = \"$source_dir/configs/paper-single.toml\""
    echo "[set]"
    echo "\"train.iterations\" = $iterations"
    echo "\"train.batch_threads\" = 1"
    echo "\"train.checkpoint_interval\" = 20"
    echo "\"algo.hidden_width\" = 16"
    echo "[axes]"
    printf '%s\n' "$@"
    echo "[eval]"
    echo "episodes = 5"
  } > "$file"
}

# 1. Settings changed since a point ran: refused with the point and the key, nothing run or rewritten.
if wants 1; then
  sweep_file "$work/c.toml" 10 '"algo.lambda" = [0, 2]'
  "$imbue" sweep "$work/c.toml" --out "$work/c" -q 2> /dev/null || fail "class 1: the first sweep failed"
  cp "$work/c/sweep.json" "$work/c-sweep.json"
  "$imbue" sweep "$work/c.toml" --out "$work/c" --set train.iterations=12 -q 2> "$work/c.err"
  code=$?
  [ "$code" -eq 2 ] || fail "class 1: a sweep under another --set exited $code, not 2: $(cat "$work/c.err")"
  grep -q "lambda=0" "$work/c.err" && grep -q "train.iterations is 10 there, 12 in this sweep" "$work/c.err" ||
    fail "class 1: the refusal does not name the point and the key: $(cat "$work/c.err")"
  cmp -s "$work/c/sweep.json" "$work/c-sweep.json" || fail "class 1: sweep.json was rewritten for the refused sweep"
  # The evaluation too is part of a point's identity.
  sed -i 's/^episodes = 5/episodes = 6/' "$work/c.toml"
  "$imbue" sweep "$work/c.toml" --out "$work/c" -q 2> "$work/c2.err"
  code=$?
  [ "$code" -eq 2 ] && grep -q "eval.episodes is 5 there, 6 in this sweep" "$work/c2.err" ||
    fail "class 1: a changed [eval] was not refused (exit $code): $(cat "$work/c2.err")"
  # --rerun-changed trains the changed points again under this sweep's settings, and the report follows.
  "$imbue" sweep "$work/c.toml" --out "$work/c" --rerun-changed -q 2> "$work/c3.err" ||
    fail "class 1: --rerun-changed failed: $(cat "$work/c3.err")"
  "$imbue" sweep "$work/c.toml" --out "$work/c" -q 2> "$work/c4.err" ||
    fail "class 1: after --rerun-changed the sweep still refuses: $(cat "$work/c4.err")"
fi

# 2. Values that differ only in spaces, accents or a repeat: one directory each, or refused naming both.
if wants 2; then
  sweep_file "$work/n.toml" 10 'name = ["a b", "ab", "café", "cafü", "caf~"]'
  "$imbue" sweep "$work/n.toml" --out "$work/n" --list > "$work/n.list" 2> "$work/n.err"
  [ "$(cut -f3 "$work/n.list" | sort -u | wc -l)" -eq 5 ] || fail "class 2: 5 values share directories: $(cat "$work/n.list" "$work/n.err")"
  sweep_file "$work/r.toml" 10 '"algo.lambda" = [0.5, 1, 0.5]'
  "$imbue" sweep "$work/r.toml" --out "$work/r" --list > /dev/null 2> "$work/r.err"
  code=$?
  [ "$code" -eq 2 ] && grep -q "listed twice" "$work/r.err" || fail "class 2: a repeated value was accepted (exit $code)"
  sweep_file "$work/t.toml" 10 'name = ["1", 1]'
  "$imbue" sweep "$work/t.toml" --out "$work/t" --list > /dev/null 2> "$work/t.err"
  code=$?
  [ "$code" -eq 2 ] && grep -q '"1"' "$work/t.err" && grep -q "= 1 (value 2)" "$work/t.err" ||
    fail "class 2: \"1\" and 1 were not refused naming both (exit $code): $(cat "$work/t.err")"
fi

# 3. A point whose directory name is too long, and one whose directory is a symbolic link loop: each fails
# alone, recorded in the log, the others run, exit 1; with one job and with two.
if wants 3; then
  long=$(printf 'x%.0s' $(seq 300))
  for jobs in 1 2; do
    sweep_file "$work/l$jobs.toml" 10 "name = [\"ok\", \"$long\", \"loop\", \"fine\"]"
    mkdir -p "$work/l$jobs"
    ln -s "name=loop" "$work/l$jobs/name=loop"
    "$imbue" sweep "$work/l$jobs.toml" --out "$work/l$jobs" --jobs "$jobs" -q > /dev/null 2> "$work/l$jobs.err"
    code=$?
    [ "$code" -eq 1 ] || fail "class 3: --jobs $jobs exited $code, not 1: $(tail -n 5 "$work/l$jobs.err")"
    grep -q "2 ran, 0 resumed, 0 already done, 2 failed" "$work/l$jobs.err" ||
      fail "class 3: --jobs $jobs did not run the other points: $(tail -n 5 "$work/l$jobs.err")"
    [ "$(grep -c '"failed"' "$work/l$jobs/sweep-log.jsonl" 2> /dev/null)" = 2 ] ||
      fail "class 3: --jobs $jobs: the failures are not in the log"
    grep -q "filesystem error" "$work/l$jobs.err" && fail "class 3: --jobs $jobs printed a raw filesystem error"
  done
  # The report: an evaluation.json without agents, then one of the wrong type, each named.
  sweep_file "$work/e.toml" 10 '"algo.lambda" = [0, 2]'
  "$imbue" sweep "$work/e.toml" --out "$work/e" -q 2> /dev/null || fail "class 3: the sweep to report failed"
  evaluation="$work/e/lambda=2/evaluation.json"
  cp "$evaluation" "$work/evaluation.json"
  /usr/bin/python3 -c 'import json, sys; e = json.load(open(sys.argv[1])); e["agents"] = []; json.dump(e, open(sys.argv[1], "w"))' "$evaluation"
  "$imbue" report "$work/e" --no-figures 2> "$work/e.err"
  code=$?
  [ "$code" -eq 2 ] && grep -q "lambda=2/evaluation.json: 'agents' is empty" "$work/e.err" ||
    fail "class 3: report of an empty 'agents' exited $code: $(cat "$work/e.err")"
  /usr/bin/python3 -c 'import json, sys; e = json.load(open(sys.argv[1])); e["mean_return"] = "high"; json.dump(e, open(sys.argv[1], "w"))' "$work/evaluation.json"
  cp "$work/evaluation.json" "$evaluation"
  "$imbue" report "$work/e" --no-figures 2> "$work/e2.err"
  code=$?
  [ "$code" -eq 2 ] && grep -q "lambda=2/evaluation.json: mean_return" "$work/e2.err" && ! grep -q "sweep.json" "$work/e2.err" ||
    fail "class 3: a bad evaluation.json is not named as such (exit $code): $(cat "$work/e2.err")"
fi

# 9. 16 axes of 16 values (2^64 points) and 10^12 points: refused at once naming the axes; 100,000 points
# listed in seconds.
if wants 9; then
  axes=()
  for a in $(seq 16); do axes+=("\"env.k$a\" = [$(seq -s, 16)]"); done
  sweep_file "$work/big.toml" 10 "${axes[@]}"
  timeout 20 "$imbue" sweep "$work/big.toml" --out "$work/big" --list > /dev/null 2> "$work/big.err"
  code=$?
  [ "$code" -eq 2 ] && grep -q "more than the 100000" "$work/big.err" && grep -q "env.k16 (16)" "$work/big.err" ||
    fail "class 9: 2^64 points: exit $code: $(head -c 400 "$work/big.err")"
  axes=()
  for a in $(seq 6); do axes+=("\"env.k$a\" = [$(seq -s, 100)]"); done
  sweep_file "$work/tera.toml" 10 "${axes[@]}"
  timeout 20 "$imbue" sweep "$work/tera.toml" --out "$work/tera" 2> "$work/tera.err" > /dev/null
  code=$?
  [ "$code" -eq 2 ] && grep -q "1e+12 points" "$work/tera.err" || fail "class 9: 10^12 points: exit $code: $(head -c 400 "$work/tera.err")"
  sweep_file "$work/many.toml" 10 "seed = [$(seq -s, 1000)]" '"algo.lambda" = [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]' \
    '"algo.actor_lr" = [0.001, 0.002, 0.003, 0.004, 0.005, 0.006, 0.007, 0.008, 0.009, 0.01]'
  start=$SECONDS
  timeout 60 "$imbue" sweep "$work/many.toml" --out "$work/many" --list > "$work/many.list" 2> "$work/many.err"
  code=$?
  [ "$code" -eq 0 ] && [ "$(wc -l < "$work/many.list")" -eq 100000 ] ||
    fail "class 9: --list of 100,000 points: exit $code, $(wc -l < "$work/many.list") lines: $(head -c 300 "$work/many.err")"
  echo "class 9: --list of 100,000 points took $((SECONDS - start)) s"
fi

# 10. A point another sweep is running: the second sweep leaves it to it (not "failed"), exits 0; and two
# sweeps started together both exit 0, every point done once.
if wants 10; then
  sweep_file "$work/b.toml" 3000 '"algo.lambda" = [0]'
  "$imbue" sweep "$work/b.toml" --out "$work/b" -q 2> "$work/b1.err" &
  first=$!
  for _ in $(seq 400); do
    [ -e "$work/b/lambda=0/config.toml" ] && break
    sleep 0.02
  done
  "$imbue" sweep "$work/b.toml" --out "$work/b" -q 2> "$work/b2.err"
  code=$?
  [ "$code" -eq 0 ] || fail "class 10: the second sweep exited $code: $(cat "$work/b2.err")"
  grep -q "1 running elsewhere" "$work/b2.err" || fail "class 10: the second sweep did not leave the point: $(cat "$work/b2.err")"
  grep -q '"failed"' "$work/b/lambda=0/point.json" 2> /dev/null && fail "class 10: 'failed' written into a running point"
  wait "$first" || fail "class 10: the first sweep failed: $(cat "$work/b1.err")"
  grep -q '"done"' "$work/b/lambda=0/point.json" || fail "class 10: the running point did not finish"
  sweep_file "$work/two.toml" 150 '"algo.lambda" = [0, 1, 2, 3]'
  "$imbue" sweep "$work/two.toml" --out "$work/two" -q 2> "$work/two1.err" &
  one=$!
  "$imbue" sweep "$work/two.toml" --out "$work/two" -q 2> "$work/two2.err" &
  other=$!
  wait "$one" || fail "class 10: one of two sweeps side by side failed: $(cat "$work/two1.err")"
  wait "$other" || fail "class 10: one of two sweeps side by side failed: $(cat "$work/two2.err")"
  "$imbue" sweep "$work/two.toml" --out "$work/two" -q 2> "$work/two3.err"
  grep -q "0 ran, 0 resumed, 4 already done" "$work/two3.err" || fail "class 10: not every point is done: $(cat "$work/two3.err")"
fi

# 13. Formulas and markup in values and names: neutralized in the tables; a name edited into sweep.json
# that leaves the sweep directory is refused.
if wants 13; then
  sweep_file "$work/i.toml" 10 'name = ["=HYPERLINK(1)", "@SUM(1)", "+1+2", "-3*4", "a|b<img src=x onerror=alert(1)>"]'
  "$imbue" sweep "$work/i.toml" --out "$work/i" -q 2> /dev/null || fail "class 13: the sweep failed"
  "$imbue" report "$work/i" --no-figures 2> /dev/null || fail "class 13: the report failed"
  /usr/bin/python3 - "$work/i/report/runs.csv" "$work/i/report/runs.md" <<'PY' || fail "class 13: the tables are not neutralized"
import csv, re, sys
rows = list(csv.reader(open(sys.argv[1], newline="")))
bad = [c for row in rows for c in row
       if c[:1] in ("=", "+", "-", "@", "\t", "\r") and not re.fullmatch(r"[+-]?[0-9.]+(e[+-]?[0-9]+)?|-?inf", c)]
assert not bad, bad
md = open(sys.argv[2]).read()
assert "<img" not in md, "HTML passed through"
for line in md.splitlines():
    assert len(re.findall(r"(?<!\\)\|", line)) == len(rows[0]) + 1, line
PY
  /usr/bin/python3 -c '
import json, sys
m = json.load(open(sys.argv[1])); m["points"][0]["name"] = "../../outside"; json.dump(m, open(sys.argv[1], "w"))' "$work/i/sweep.json"
  "$imbue" report "$work/i" --no-figures 2> "$work/i.err"
  code=$?
  [ "$code" -eq 2 ] && grep -q "sweep.json: points\[0\]" "$work/i.err" ||
    fail "class 13: a name leading outside the sweep was accepted (exit $code): $(cat "$work/i.err")"
fi

if [ "$failures" -ne 0 ]; then
  echo "$failures sweep trust checks failed"
  exit 1
fi
echo "sweep trust tests passed ($classes)"
