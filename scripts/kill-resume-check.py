#!/usr/bin/env python3
"""Kills training runs at random moments and checks that resuming them ends
bit-identical to the same run never interrupted.

Each trial starts `imbue train`, SIGKILLs it after a random delay, resumes it
with `imbue train --resume` (killing it again, --kills-per-trial times in all),
then lets it finish. Signal trials send SIGTERM or SIGINT instead and expect a
clean stop (exit 128 + signal) before resuming. Every finished run is compared
with the uninterrupted reference on:
  - every checkpoint section but RLOG, by digest (`imbue inspect --json`):
    networks, optimizers, replay buffer, generators, environments, counters;
  - metrics.csv with its two timing columns removed;
  - `imbue eval --json` of the final model.
(RLOG holds metrics.csv's text, timings included, which no two runs share.)

Exit status 1 when any run differs. Only the standard library is used.
"""

import argparse
import csv
import glob
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time

TIMING_COLUMNS = ("rollout_seconds", "update_seconds")


def run(command, **kwargs):
    return subprocess.run(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kwargs)


class Imbue:
    def __init__(self, binary, config, sets):
        self.binary = binary
        self.config = config
        self.sets = sets

    def train_command(self, run_dir):
        command = [self.binary, "train", self.config, "--out", run_dir, "-q"]
        if self.sets:
            command += ["--set"] + self.sets
        return command

    def resume_command(self, run_dir):
        return [self.binary, "train", "--resume", run_dir, "-q"]

    def inspect(self, run_dir):
        result = run([self.binary, "inspect", run_dir, "--json"])
        if result.returncode != 0:
            return None
        return json.loads(result.stdout)

    def fingerprint(self, run_dir, episodes):
        """What must be identical between an interrupted and an uninterrupted run."""
        report = self.inspect(run_dir)
        if report is None:
            raise RuntimeError(f"{run_dir}: imbue inspect failed")
        sections = {s["tag"]: s["digest"] for s in report["sections"] if s["tag"] != "RLOG"}
        with open(os.path.join(run_dir, "metrics.csv"), newline="") as f:
            rows = list(csv.reader(f))
        keep = [k for k, name in enumerate(rows[0]) if name not in TIMING_COLUMNS]
        metrics = [[row[k] for k in keep] for row in rows]
        evaluation = run([self.binary, "eval", run_dir, "--episodes", str(episodes), "--json"])
        if evaluation.returncode != 0:
            raise RuntimeError(f"{run_dir}: imbue eval failed: {evaluation.stderr}")
        return {"sections": sections, "metrics": metrics, "eval": json.loads(evaluation.stdout)}


def differences(reference, candidate):
    found = []
    for tag, digest in reference["sections"].items():
        if candidate["sections"].get(tag) != digest:
            found.append(f"section {tag}")
    if candidate["metrics"] != reference["metrics"]:
        found.append("metrics.csv")
    if candidate["eval"] != reference["eval"]:
        found.append("evaluation")
    return found


def checkpoint_iteration(imbue, run_dir):
    if not os.path.exists(os.path.join(run_dir, "checkpoint.bin")):
        return None
    report = imbue.inspect(run_dir)
    return None if report is None else report["iteration"]


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--imbue", required=True, help="the imbue binary")
    parser.add_argument("--config", required=True)
    parser.add_argument("--set", nargs="*", default=[], dest="sets", help="config overrides, as for imbue train")
    parser.add_argument("--trials", type=int, default=10, help="SIGKILL trials")
    parser.add_argument("--kills-per-trial", type=int, default=2)
    parser.add_argument("--signal-trials", type=int, default=2, help="SIGTERM/SIGINT trials")
    parser.add_argument("--eval-episodes", type=int, default=200)
    parser.add_argument("--seed", type=int, default=1, help="seeds the kill delays")
    parser.add_argument("--work", required=True, help="a scratch directory (replaced)")
    parser.add_argument("--json-out", help="also write the tallies as JSON here")
    args = parser.parse_args()

    rng = random.Random(args.seed)
    imbue = Imbue(args.imbue, args.config, args.sets)
    shutil.rmtree(args.work, ignore_errors=True)
    os.makedirs(args.work)

    reference_dir = os.path.join(args.work, "reference")
    start = time.monotonic()
    result = run(imbue.train_command(reference_dir))
    duration = time.monotonic() - start
    if result.returncode != 0:
        sys.exit(f"the reference run failed: {result.stderr}")
    reference = imbue.fingerprint(reference_dir, args.eval_episodes)
    iterations = len(reference["metrics"]) - 1
    print(f"reference: {iterations} iterations in {duration:.2f} s")

    tally = {"trials": 0, "kills": 0, "kills_before_config": 0, "kills_before_first_checkpoint": 0, "kills_during_checkpoint_write": 0,
             "finished_before_kill": 0, "signal_stops": 0, "signals_before_handler": 0, "resumes": 0, "runs_compared": 0, "identical": 0,
             "differing": [], "kill_iterations": []}

    def one_session(command, run_dir, send, delay):
        process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        time.sleep(delay)
        if process.poll() is None:
            process.send_signal(send)
        _, stderr = process.communicate()
        return process.returncode, stderr

    for trial in range(args.trials + args.signal_trials):
        run_dir = os.path.join(args.work, f"trial-{trial}")
        is_signal_trial = trial >= args.trials
        command = imbue.train_command(run_dir)
        finished = False
        for _ in range(1 if is_signal_trial else args.kills_per_trial):
            send = rng.choice([signal.SIGTERM, signal.SIGINT]) if is_signal_trial else signal.SIGKILL
            delay = rng.uniform(0.1, 0.9) * duration if is_signal_trial else rng.uniform(0, 1.05) * duration
            code, stderr = one_session(command, run_dir, send, delay)
            if code == 0:
                finished = True
                tally["finished_before_kill"] += 1
                break
            if send == signal.SIGKILL:
                if code != -signal.SIGKILL:
                    sys.exit(f"{run_dir}: expected death by SIGKILL, got exit {code}: {stderr}")
                tally["kills"] += 1
                # Temporary files are named checkpoint.bin.tmp.PID (checkpoint.bin.tmp before).
                if glob.glob(os.path.join(glob.escape(run_dir), "checkpoint.bin.tmp*")):
                    tally["kills_during_checkpoint_write"] += 1
            elif code == -send and not os.path.exists(os.path.join(run_dir, "checkpoint.bin")):
                # Arrived before the handler was installed (start-up): the default action, nothing saved yet.
                tally["signals_before_handler"] += 1
            else:
                if code != 128 + send:
                    sys.exit(f"{run_dir}: expected exit {128 + send} after {send.name}, got {code}: {stderr}")
                tally["signal_stops"] += 1
            if not os.path.exists(os.path.join(run_dir, "config.toml")):
                # Stopped before the run existed on disk: nothing was saved, so
                # there is nothing to resume; the same train command starts it.
                tally["kills_before_config"] += 1
                continue
            iteration = checkpoint_iteration(imbue, run_dir)
            if iteration is None:
                tally["kills_before_first_checkpoint"] += 1
            tally["kill_iterations"].append(iteration if iteration is not None else 0)
            command = imbue.resume_command(run_dir)
        if not finished:
            tally["resumes"] += 1
            final = run(command)
            if final.returncode != 0:
                sys.exit(f"{run_dir}: the final resume failed (exit {final.returncode}): {final.stderr}")
        tally["trials"] += 1
        tally["runs_compared"] += 1
        diff = differences(reference, imbue.fingerprint(run_dir, args.eval_episodes))
        if diff:
            tally["differing"].append({"trial": trial, "differs_in": diff})
            print(f"trial {trial}: DIFFERS in {', '.join(diff)}")
        else:
            tally["identical"] += 1
        shutil.rmtree(run_dir)

    print(f"{tally['runs_compared']} runs compared, {tally['identical']} bit-identical to the reference; "
          f"{tally['kills']} SIGKILLs ({tally['kills_before_config']} before config.toml existed, "
          f"{tally['kills_before_first_checkpoint']} before any checkpoint, "
          f"{tally['kills_during_checkpoint_write']} during a checkpoint write), "
          f"{tally['signal_stops']} SIGTERM/SIGINT stops, {tally['finished_before_kill']} sessions finished first")
    if args.json_out:
        with open(args.json_out, "w") as f:
            json.dump(tally, f, indent=2)
    sys.exit(1 if tally["differing"] else 0)


if __name__ == "__main__":
    main()
