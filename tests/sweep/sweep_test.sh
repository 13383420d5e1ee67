#!/usr/bin/env bash
# imbue sweep and imbue report, end to end with real runs: every point runs
# exactly once (also after the sweep is killed and started again, on one
# machine and under mpirun), a failing point is recorded and the sweep goes
# on, one point runs alone as a Slurm array task would run it, and the
# report's tables hold every run. Usage: sweep_test.sh IMBUE SOURCE_DIR
set -euo pipefail
imbue=$1
source_dir=$2
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
fail() { echo "FAIL: $*" >&2; exit 1; }

# Points that take a second or two each, so that a kill lands inside one.
sweep_file() {  # $1: file, $2: iterations
  cat > "$1" <<TOML
base = "$source_dir/configs/paper-single.toml"
[set]
"train.iterations" = $2
"train.batch_threads" = 1
"train.checkpoint_interval" = 20
"algo.hidden_width" = 64
[axes]
"algo.lambda" = [0, 2]
seed = [1, 2, 3]
[eval]
episodes = 20
TOML
}

# Every point is finished, its metrics hold each iteration once, the log has
# at most one "done" for it and nothing started it again after one. (A kill
# can land after a point finished and before rank 0 logged it: its point.json
# says done, and the next start skips it.)
check_exactly_once() {  # $1: sweep dir, $2: points expected
  /usr/bin/python3 - "$1" "$2" <<'PY'
import csv, json, sys
directory, expected = sys.argv[1], int(sys.argv[2])
events = [json.loads(line) for line in open(f"{directory}/sweep-log.jsonl")]
points = json.load(open(f"{directory}/sweep.json"))["points"]
assert len(points) == expected, (len(points), expected)
for point in points:
    mine = [e["event"] for e in events if e["point"] == point["name"]]
    assert mine.count("done") <= 1, (point["name"], mine)
    if "done" in mine:
        after = mine[mine.index("done") + 1:]
        assert not any(e in ("start", "resume", "retry") for e in after), (point["name"], mine)
    record = json.load(open(f"{directory}/{point['name']}/point.json"))
    assert record["status"] == "done", record
    with open(f"{directory}/{point['name']}/metrics.csv") as f:
        iterations = [int(row["iteration"]) for row in csv.DictReader(f)]
    assert iterations == list(range(1, len(iterations) + 1)), (point["name"], iterations[:5])
print(f"{directory}: {expected} points, each done exactly once;",
      sum(e["event"] == "resume" for e in events), "resumed")
PY
}

# Waits until a point of sweep directory $1 is past its first checkpoint and not finished (at most $2
# twentieths of a second): a kill then lands inside a point, whatever the machine's speed. (A fixed
# sleep after the first checkpoint could land between two points on a fast or a loaded machine.)
wait_mid_point() {
  for _ in $(seq "$2"); do
    for checkpoint in "$1"/*/checkpoint.bin; do
      [ -e "$checkpoint" ] && [ ! -e "$(dirname "$checkpoint")/point.json" ] && return 0
    done
    sleep 0.05
  done
}

# 1. One machine, two jobs; a second start runs nothing.
sweep_file "$work/a.toml" 40
"$imbue" sweep "$work/a.toml" --out "$work/a" --jobs 2 -q
check_exactly_once "$work/a" 6
"$imbue" sweep "$work/a.toml" --out "$work/a" -q 2> "$work/again.txt"
grep -q "0 ran, 0 resumed, 6 already done" "$work/again.txt" || fail "a finished sweep ran again: $(cat "$work/again.txt")"

# 2. Killed in the middle, started again: the interrupted point resumes.
sweep_file "$work/k.toml" 400
"$imbue" sweep "$work/k.toml" --out "$work/k" -q &
pid=$!
wait_mid_point "$work/k" 200
kill -9 "$pid"
wait "$pid" 2>/dev/null || true
"$imbue" sweep "$work/k.toml" --out "$work/k" -q
check_exactly_once "$work/k" 6
grep -q '"resume"' "$work/k/sweep-log.jsonl" || fail "the killed point was not resumed"

# 3. A failing point is recorded with its error, the others run, exit 1.
sweep_file "$work/f.toml" 20
mkdir -p "$work/f"
touch "$work/f/lambda=2,seed=2"   # a file where that point's run directory must go
set +e
"$imbue" sweep "$work/f.toml" --out "$work/f" -q 2> "$work/failed.txt"
code=$?
set -e
[ "$code" -eq 1 ] || fail "a sweep with a failed point exited $code, not 1"
grep -q "1 failed" "$work/failed.txt" || fail "no failure in the summary: $(cat "$work/failed.txt")"
[ "$(grep -c '"done"' "$work/f/sweep-log.jsonl")" -eq 5 ] || fail "the other points did not all run"
grep -q '"failed"' "$work/f/sweep-log.jsonl" || fail "the failure is not in the log"

# 4. A Slurm array task: one point by its index, nothing else.
sweep_file "$work/s.toml" 20
export SLURM_ARRAY_TASK_ID=4   # as Slurm sets it for task 4 of an array
"$imbue" sweep "$work/s.toml" --out "$work/s" --index "$SLURM_ARRAY_TASK_ID" 2> /dev/null
"$imbue" sweep "$work/s.toml" --out "$work/s" --list > "$work/list.txt"
[ "$(grep -c $'\tdone\t' "$work/list.txt")" -eq 1 ] || fail "--index ran other points: $(cat "$work/list.txt")"
grep -q $'^4\tdone\t' "$work/list.txt" || fail "--index 4 did not run point 4: $(cat "$work/list.txt")"

# 5. The report: every run, and the settings over seeds.
"$imbue" report "$work/a" 2> /dev/null
[ -s "$work/a/report/price_of_character.png" ] && [ -s "$work/a/report/measures_vs_lambda.svg" ] || fail "no report figures"
[ "$(wc -l < "$work/a/report/runs.csv")" -eq 7 ] || fail "runs.csv does not hold 6 runs"
[ "$(wc -l < "$work/a/report/settings.csv")" -eq 3 ] || fail "settings.csv does not hold 2 settings"
grep -q "± " "$work/a/report/settings.md" || fail "no confidence intervals in settings.md"

# 6. Under mpirun (where the build has MPI): three ranks share the points, a
# killed rank takes the job down, and the restarted job runs what is left.
if command -v mpirun > /dev/null && ldd "$imbue" | grep -q libmpi; then
  mpi=(mpirun --allow-run-as-root --oversubscribe -np 3)
  "${mpi[@]}" "$imbue" sweep "$work/a.toml" --out "$work/m" -q
  check_exactly_once "$work/m" 6
  for point in "$work"/a/*=*/; do
    name=$(basename "$point")
    cmp -s "$work/a/$name/evaluation.json" "$work/m/$name/evaluation.json" || fail "$name differs under mpirun"
  done
  "${mpi[@]}" "$imbue" sweep "$work/k.toml" --out "$work/mk" -q > /dev/null 2>&1 &
  wait_mid_point "$work/mk" 400
  pkill -9 -f "imbue sweep $work/k.toml --out $work/mk" || true
  wait 2>/dev/null || true
  "${mpi[@]}" "$imbue" sweep "$work/k.toml" --out "$work/mk" -q
  check_exactly_once "$work/mk" 6

  # 7. Each worker logs its own points' events (issue 33, class 10): with rank 0 stopped, the point the
  # worker was running finishes and is in sweep-log.jsonl at once (rank 0 logged it, so a rank 0 killed
  # before it heard of the point lost the event).
  mpirun --allow-run-as-root --oversubscribe -np 2 "$imbue" sweep "$work/k.toml" --out "$work/ms" -q \
    > /dev/null 2>&1 &
  job=$!
  rank0=""
  for _ in $(seq 400); do
    for pid in $(pgrep -f "^$imbue sweep $work/k.toml --out $work/ms" || true); do
      tr '\0' '\n' < "/proc/$pid/environ" 2>/dev/null | grep -qx "OMPI_COMM_WORLD_RANK=0" && rank0=$pid
    done
    [ -n "$rank0" ] && break
    sleep 0.05
  done
  [ -n "$rank0" ] || fail "no rank 0 found under mpirun"
  wait_mid_point "$work/ms" 400
  kill -STOP "$rank0"
  done_before=$(grep -l '"done"' "$work"/ms/*/point.json 2>/dev/null || true)
  name=""
  for _ in $(seq 1200); do
    for record in $(grep -l '"done"' "$work"/ms/*/point.json 2>/dev/null || true); do
      grep -qxF "$record" <<< "$done_before" || name=$(basename "$(dirname "$record")")
    done
    [ -n "$name" ] && break
    sleep 0.05
  done
  [ -n "$name" ] || { kill -CONT "$rank0"; fail "no point finished under mpirun with rank 0 stopped"; }
  sleep 0.5
  logged=$(/usr/bin/python3 -c '
import json, sys
print(sum(1 for line in open(sys.argv[1]) if json.loads(line)["point"] == sys.argv[2]
          and json.loads(line)["event"] == "done"))' "$work/ms/sweep-log.jsonl" "$name")
  kill -CONT "$rank0"
  wait "$job" || fail "the mpirun sweep with rank 0 paused failed"
  [ "$logged" -ge 1 ] || fail "$name finished while rank 0 was stopped, and sweep-log.jsonl has no done for it"
  check_exactly_once "$work/ms" 6
else
  echo "no MPI in this build: the mpirun part is skipped"
fi
echo "sweep tests passed"
