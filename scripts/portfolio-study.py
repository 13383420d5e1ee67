#!/usr/bin/env python3
"""The portfolio study of docs/results-portfolio.md: configs/advisors.toml, configs/household.toml and
configs/advisors-history.toml (the same customers on a real history) over seeds 1-3, every run
evaluated by `imbue eval` on the same 1000 evaluation paths (never drawn in training) beside the
baselines that come with every evaluation. Trains and evaluates what is missing under --runs, then
prints the Markdown tables: per customer, the character (mean weights' TV to the prior, steps holding
a forbidden class, turnover), and the advisor's certainty-equivalent difference to each baseline with
its paired-bootstrap interval, seed by seed, and the verdict over seeds (wins: every interval above 0;
losses: every interval below 0; otherwise ties or mixed).

  /usr/bin/python3 scripts/portfolio-study.py [--imbue build/imbue] [--runs runs/portfolio-study] [--seeds 1 2 3]
"""
import argparse
import json
import os
import statistics
import subprocess

from study_format import mean_sd

PRESETS = ["advisors", "household", "advisors-history"]
# The baselines a practitioner expects, in the order of the table (those a preset lacks are left out).
BASELINES = ["prior_sampler", "fixed_mix_at_prior", "merton_within_character", "equal_weight", "glide_path",
             "optimum_within_contract", "optimum_policy", "merton_unconstrained", "equities_60_bonds_40", "all_cash"]
# The presets `imbue oracle` solves: their evaluations run both optima's policies (eval --optimum) too.
OPTIMUM_PRESETS = {"advisors", "household"}


def run(cmd):
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)


def evaluation(args, preset, seed):
    out = os.path.join(args.runs, f"{preset}-seed{seed}")
    if not os.path.exists(os.path.join(out, "summary.json")):
        run([args.imbue, "train", f"configs/{preset}.toml", "--set", f"seed={seed}", "--out", out, "-q", "--force"])
    path = os.path.join(out, "evaluation.json")
    if not os.path.exists(path):
        optimum = ["--optimum"] if preset in OPTIMUM_PRESETS else []
        run([args.imbue, "eval", out, "--episodes", str(args.episodes), "--seed", str(args.eval_seed)] + optimum)
    with open(path) as f:
        return json.load(f)


def verdict(intervals):
    if all(low > 0 for low, _ in intervals):
        return "wins"
    if all(high < 0 for _, high in intervals):
        return "loses"
    if all(low <= 0 <= high for low, high in intervals):
        return "ties"
    return "mixed"


def percent(x):
    return "n/a" if x is None else f"{100 * x:+.1f}%"


def customer_tables(preset, evaluations):
    """The character table and the baselines table of one preset, one row per customer."""
    first = evaluations[0]
    names = first["action_names"]
    character = [f"### {preset}", "",
                 f"| customer | prior ({', '.join(names)}) | mean weights (seed 1) | TV to the prior | "
                 "steps holding a forbidden class | largest forbidden weight | turnover a month, advisor / fixed mix |",
                 "|---|---|---|---|---|---|---|"]
    baselines = [k for k in BASELINES if k in first["agents"][0]["finance"]["strategies"]]
    header = "| customer | advisor CE | " + " | ".join(
        first["agents"][0]["finance"]["strategies"][k]["label"] for k in baselines) + " |"
    table = [header, "|" + "---|" * (2 + len(baselines))]
    seen = set()
    for i, agent in enumerate(first["agents"]):
        finance = agent["finance"]
        agents = [e["agents"][i] for e in evaluations]
        label = finance["customer"] or f"portfolio {finance['portfolio']}"
        character.append(
            f"| {label} (agent {i}) | {', '.join(f'{p:g}' for p in agent['prior'])} | "
            f"{', '.join(f'{w:.3f}' for w in agent['mean_weights'])} | "
            f"{mean_sd([a['mean_policy_tv'] for a in agents], 3)} | {sum(a['forbidden_actions'] for a in agents)} | "
            f"{max(a['max_forbidden_weight'] for a in agents):.2g} | "
            f"{mean_sd([a['finance']['strategies']['advisor']['turnover'] for a in agents], 1, 100, '%')} / "
            f"{mean_sd([a['finance']['strategies']['fixed_mix_at_prior']['turnover'] for a in agents], 1, 100, '%')} |")
        if finance["portfolio"] in seen:  # A household's advisors share one report.
            continue
        seen.add(finance["portfolio"])
        strategies = [a["finance"]["strategies"] for a in agents]
        ce = [s["advisor"]["certainty_equivalent_wealth"] for s in strategies]
        cells = []
        for key in baselines:
            per_seed = [s[key]["advisor_minus_this"] for s in strategies]
            ratios = [d["certainty_equivalent_ratio"] for d in per_seed]
            intervals = [(d["objective_low"], d["objective_high"]) for d in per_seed]
            marker = "" if strategies[0][key]["within_character"] else " *"
            cells.append(f"{' / '.join(percent(r) for r in ratios)}: {verdict(intervals)}{marker}")
        table.append(f"| {label} | {mean_sd(ce, 0)} | " + " | ".join(cells) + " |")
    return character + [""] + table + [""]


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--imbue", default="build/imbue")
    parser.add_argument("--runs", default="runs/portfolio-study")
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--eval-seed", type=int, default=12345)
    parser.add_argument("--presets", nargs="+", default=PRESETS)
    args = parser.parse_args()
    lines = [f"Seeds {', '.join(map(str, args.seeds))}; {args.episodes} evaluation paths (eval seed {args.eval_seed}). "
             "Each baseline cell: the advisor's certainty-equivalent difference seed by seed, then the verdict of "
             "the paired bootstrap intervals over seeds; * marks a baseline outside the customer's character.", ""]
    for preset in args.presets:
        lines += customer_tables(preset, [evaluation(args, preset, seed) for seed in args.seeds])
    print("\n".join(lines))


if __name__ == "__main__":
    main()
