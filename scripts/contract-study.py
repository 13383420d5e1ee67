#!/usr/bin/env python3
"""lambda = "auto" against every fixed lambda of a grid, on one preset and contract.

Trains the preset at each fixed lambda and with lambda = "auto", seeds 1..N, evaluates each run on 1000
unseen episodes under the contract's policy (`imbue eval --policy`), and prints, per setting, the mean
return, success, each agent's mean policy TV to its prior and largest forbidden mass, and whether the
contract held on every seed. The verdict line compares "auto" with the best fixed lambda that met the
same contract on every seed. Runs that exist are not trained again.

  /usr/bin/python3 scripts/contract-study.py [--imbue build/imbue] [--preset configs/paper-single.toml]
      [--set 'agents[0].prior=[0.2, 0.5, 0.3]'] [--lambdas 0.5 1 2 4 8 16 32 64] [--seeds 1 2 3]
      [--policy sample] [--runs runs/contract-study]
"""
import argparse
import json
import os
import statistics
import subprocess


def train_and_evaluate(args, tag, sets):
    out = os.path.join(args.runs, tag)
    evaluation = os.path.join(out, "evaluation.json")
    if not os.path.exists(evaluation):
        cmd = [args.imbue, "train", args.preset, "--out", out, "-q", "--force"]
        for s in args.set + sets:
            cmd += ["--set", s]
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        subprocess.run([args.imbue, "eval", out, "--episodes", str(args.episodes), "--seed", "12345",
                        "--policy", args.policy, "--json-out", evaluation, "--trajectories", os.devnull],
                       check=True, stdout=subprocess.DEVNULL)
    with open(evaluation) as f:
        return json.load(f)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--imbue", default="build/imbue")
    parser.add_argument("--preset", default="configs/paper-single.toml")
    parser.add_argument("--set", action="append", default=[], help="a --set for every run")
    parser.add_argument("--lambdas", nargs="+", default=["0.5", "1", "2", "4", "8", "16", "32", "64"])
    parser.add_argument("--seeds", nargs="+", type=int, default=[1, 2, 3])
    parser.add_argument("--policy", default="sample", choices=["sample", "argmax"])
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--runs", default="runs/contract-study")
    args = parser.parse_args()
    os.makedirs(args.runs, exist_ok=True)

    settings = [(f"lambda {x}", [f"algo.lambda={x}"]) for x in args.lambdas]
    settings.append(("auto", ['algo.lambda="auto"']))
    contract = [f'contract.policy="{args.policy}"']
    rows = []
    print(f"{args.preset} {' '.join(args.set)}; contract under the {args.policy} policy; seeds {args.seeds}; "
          f"{args.episodes} unseen episodes each\n")
    print("| lambda | mean return | success | per agent: TV to the prior (max over seeds), largest forbidden "
          "mass | contract held |")
    print("|---|---:|---:|---|---|")
    for label, sets in settings:
        evaluations = [train_and_evaluate(args, f"{label.replace(' ', '')}-seed{seed}", sets + contract +
                                          [f"seed={seed}"]) for seed in args.seeds]
        returns = [e["mean_return"] for e in evaluations]
        agents = len(evaluations[0]["agents"])
        success = [statistics.mean(a["success_rate"] for a in e["agents"]) for e in evaluations]
        per_agent = []
        for i in range(agents):
            tv = max(e["agents"][i]["mean_policy_tv"] for e in evaluations)
            mass = max(e["agents"][i]["max_forbidden_probability"] for e in evaluations)
            per_agent.append(f"{tv:.3f}, {mass:.3f}")
        held = [all(a["contract"]["holds"] for a in e["agents"]) for e in evaluations]
        rows.append((label, statistics.mean(returns), all(held)))
        print(f"| {label} | {statistics.mean(returns):.2f} ± {statistics.pstdev(returns):.2f} | "
              f"{100 * statistics.mean(success):.1f}% | {'; '.join(per_agent)} | {sum(held)} of {len(held)} |")
    fixed = [r for r in rows if r[0] != "auto" and r[2]]
    auto = next(r for r in rows if r[0] == "auto")
    if fixed:
        best = max(fixed, key=lambda r: r[1])
        print(f"\nbest fixed lambda meeting the contract on every seed: {best[0]} (mean return {best[1]:.2f}); "
              f"auto: {auto[1]:.2f}, contract {'held' if auto[2] else 'broken'} on every seed")
    else:
        print(f"\nno fixed lambda met the contract on every seed; auto: mean return {auto[1]:.2f}, contract "
              f"{'held' if auto[2] else 'broken'} on every seed")


if __name__ == "__main__":
    main()
