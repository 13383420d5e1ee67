#!/usr/bin/env python3
"""The spread study of docs/results-spread.md: configs/spread.toml (plain MADDPG) and
configs/spread-characterized.toml over seeds 1-3, each evaluated on 1000 fresh episodes, beside the
uniform-random and scripted baselines on the same episodes. Trains what is missing under --runs, then
prints the two Markdown tables.

  /usr/bin/python3 scripts/spread-study.py [--imbue build/imbue] [--runs runs/spread-study] [--seeds 1 2 3]
"""
import argparse
import json
import os
import statistics
import subprocess

from study_format import mean_sd

PRESETS = ["spread", "spread-characterized"]


def run(cmd, **kwargs):
    subprocess.run(cmd, check=True, **kwargs)


def evaluate(args, target, out, policy=None):
    path = os.path.join(out, "evaluation.json") if policy is None else out
    if not os.path.exists(path):
        cmd = [args.imbue, "eval", target, "--episodes", str(args.episodes), "--json-out", path]
        if policy is None:
            cmd += ["--trajectories", os.path.join(out, "trajectories.jsonl")]
        else:
            cmd += ["--policy", policy]
        run(cmd, stdout=subprocess.DEVNULL)
    with open(path) as f:
        return json.load(f)


def train(args, preset, seed):
    out = os.path.join(args.runs, f"{preset}-seed{seed}")
    if not os.path.exists(os.path.join(out, "summary.json")):
        run([args.imbue, "train", f"configs/{preset}.toml", "--set", f"seed={seed}", "--out", out, "-q", "--force"])
    with open(os.path.join(out, "summary.json")) as f:
        summary = json.load(f)
    return evaluate(args, out, out), summary


def figures(evaluation):
    agents = evaluation["agents"]
    return {
        "return": statistics.mean(a["mean_return"] for a in agents),
        "distance": agents[0]["mean_final_landmark_distance"],
        "occupied": agents[0]["mean_final_occupied_landmarks"],
        "collisions": sum(a["collisions_per_episode"] for a in agents) / 2,  # Each collision counts for both agents.
        "forbidden": sum(a["forbidden_actions"] for a in agents),
    }


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--imbue", default="build/imbue")
    parser.add_argument("--runs", default="runs/spread-study")
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    args = parser.parse_args()
    os.makedirs(args.runs, exist_ok=True)

    results = {p: [train(args, p, s) for s in args.seeds] for p in PRESETS}
    baselines = {p: evaluate(args, "configs/spread-characterized.toml", os.path.join(args.runs, f"{p}.json"), p)
                 for p in ["random", "scripted"]}

    print("| policy | mean return per agent and episode | final landmark distance (mean, nearest agent) | "
          "landmarks occupied (of 3) | colliding pairs per episode (pair-steps) | training |")
    print("|---|---|---|---|---|---|")
    for name, evaluation in baselines.items():
        f = figures(evaluation)
        print(f"| {name} baseline | {f['return']:.2f} | {f['distance']:.3f} | {f['occupied']:.2f} | "
              f"{f['collisions']:.2f} | none |")
    random_return = figures(baselines["random"])["return"]
    scripted_return = figures(baselines["scripted"])["return"]
    for preset in PRESETS:
        fs = [figures(e) for e, _ in results[preset]]
        summaries = [s for _, s in results[preset]]
        returns = [f["return"] for f in fs]
        gap = [(r - random_return) / (scripted_return - random_return) for r in returns]
        seconds = [s["wall_seconds"] for s in summaries]
        print(f"| {preset} ({len(fs)} seeds) | {mean_sd(returns, 2)} ({100 * statistics.mean(gap):.0f}% of the "
              f"random-to-scripted gap) | {mean_sd([f['distance'] for f in fs], 3)} | "
              f"{mean_sd([f['occupied'] for f in fs], 2)} | {mean_sd([f['collisions'] for f in fs], 2)} | "
              f"{summaries[0]['iterations']} iterations, {summaries[0]['env_steps']} steps, "
              f"{mean_sd(seconds, 0)} s |")

    print()
    print("| seed | agent | prior (noop, left, right, down, up) | forbidden moves taken | executed frequencies | "
          "mean policy | TV(mean policy, prior) | return | plain run's return, same seed and agent |")
    print("|---|---|---|---|---|---|---|---|---|")
    for (char_eval, _), (plain_eval, _), seed in zip(results["spread-characterized"], results["spread"], args.seeds):
        for i, (a, p) in enumerate(zip(char_eval["agents"], plain_eval["agents"])):
            fmt = lambda v: "[" + ", ".join(f"{x:.2f}" for x in v) + "]"
            print(f"| {seed} | {i} | {fmt(a['prior'])} | {a['forbidden_actions']} | {fmt(a['action_frequencies'])} | "
                  f"{fmt(a['mean_policy'])} | {a['mean_policy_tv']:.3f} | {a['mean_return']:.2f} | "
                  f"{p['mean_return']:.2f} |")


if __name__ == "__main__":
    main()
