#!/usr/bin/env python3
"""The portfolio study of docs/results-portfolio.md: configs/advisors.toml and configs/household.toml
over seeds 1-3, each beside the same learner without a personality (lambda 0, plain MADDPG: no prior,
no mask), every run evaluated on the same 1000 evaluation market paths (never drawn in training), by
sampling its policy and by its most probable class. The fixed-mix baselines come with every
evaluation. Trains and evaluates what is missing under --runs, then prints the Markdown tables.

  /usr/bin/python3 scripts/portfolio-study.py [--imbue build/imbue] [--runs runs/portfolio-study] [--seeds 1 2 3]
"""
import argparse
import json
import os
import statistics
import subprocess

from study_format import mean_sd

PRESETS = ["advisors", "household"]
# The same learner with no personality: lambda 0 and no mask (masked_kl at lambda 0 would still forbid).
PLAIN = ["algo.lambda=0", "algo.regularizer=\"per_state_kl\""]
POLICIES = ["sample", "argmax"]
BASELINES = [("fixed_mix_at_prior", "fixed mix at the prior"), ("equities_60_bonds_40", "60/40 equities/bonds"),
             ("all_cash", "all cash")]


def run(cmd):
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)


def train(args, preset, seed, plain):
    out = os.path.join(args.runs, f"{preset}{'-lambda0' if plain else ''}-seed{seed}")
    if not os.path.exists(os.path.join(out, "summary.json")):
        overrides = [f"seed={seed}"] + (PLAIN if plain else [])
        run([args.imbue, "train", f"configs/{preset}.toml", "--set", *overrides, "--out", out, "-q", "--force"])
    with open(os.path.join(out, "summary.json")) as f:
        summary = json.load(f)
    evaluations = {}
    for policy in POLICIES:
        path = os.path.join(out, f"evaluation-{policy}.json")
        if not os.path.exists(path):
            run([args.imbue, "eval", out, "--episodes", str(args.episodes), "--seed", str(args.eval_seed),
                 "--policy", policy, "--json-out", path])
        with open(path) as f:
            evaluations[policy] = json.load(f)
    return {"summary": summary, "eval": evaluations}


def money(values):
    values = [v / 1000 for v in values]
    if len(set(round(v, 1) for v in values)) == 1:
        return f"{values[0]:.1f}k"
    return f"{statistics.mean(values):.1f}k ± {statistics.stdev(values):.1f}k"


def row(label, strategies, forbidden="", tv=""):
    """One table row over seeds: strategies is a list of per-seed strategy dicts."""
    get = lambda key: [s[key] for s in strategies]
    return (f"| {label} | {forbidden} | {tv} | {money(get('terminal_wealth_mean'))} | "
            f"{money(get('terminal_wealth_median'))} | {money(get('terminal_wealth_p5'))} | "
            f"**{money(get('certainty_equivalent_wealth'))}** | {mean_sd(get('annualized_return'), 2, 100, '%')} | "
            f"{mean_sd(get('annualized_volatility'), 1, 100, '%')} | {mean_sd(get('max_drawdown'), 1, 100, '%')} | "
            f"{mean_sd(get('unmet_months_per_episode'), 2)} | {mean_sd(get('goal_reached'), 0, 100, '%')} |")


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--imbue", default="build/imbue")
    parser.add_argument("--runs", default="runs/portfolio-study")
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--eval-seed", type=int, default=12345)
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    args = parser.parse_args()
    os.makedirs(args.runs, exist_ok=True)

    for preset in PRESETS:
        characterized = [train(args, preset, s, plain=False) for s in args.seeds]
        plain = [train(args, preset, s, plain=True) for s in args.seeds]
        first = characterized[0]["eval"]["sample"]
        n = len(args.seeds)
        seconds = [r["summary"]["wall_seconds"] for r in characterized]
        print(f"### {preset}\n")
        print(f"Training: {characterized[0]['summary']['iterations']} iterations, "
              f"{characterized[0]['summary']['env_steps']} environment steps, {mean_sd(seconds, 0)} s per run "
              f"(lambda 0: {mean_sd([r['summary']['wall_seconds'] for r in plain], 0)} s). Evaluation: "
              f"{args.episodes} market paths, evaluation seed {args.eval_seed}, the same paths for every row.\n")
        # One table per customer (portfolio): its agents' characterization, then the money.
        portfolios = sorted({a["finance"]["portfolio"] for a in first["agents"]})
        for p in portfolios:
            agent_ids = [i for i, a in enumerate(first["agents"]) if a["finance"]["portfolio"] == p]
            finance = first["agents"][agent_ids[0]]["finance"]
            names = first["action_names"]
            priors = "; ".join(
                f"agent {i}: " + ", ".join(f"{names[j]} {100 * x:.0f}%" for j, x in enumerate(first["agents"][i]["prior"])
                                           if x > 0) for i in agent_ids)
            print(f"**{finance['customer'] or f'portfolio {p}'}** (goal {finance['goal']:.0f}, risk aversion "
                  f"{finance['risk_aversion']:g}; prior {priors})\n")
            print("| strategy | forbidden purchases | TV(mean policy, prior) | wealth at 10 years: mean | median | "
                  "5th percentile | certainty equivalent | return/yr | volatility/yr | max drawdown | "
                  "months unmet per path | paths reaching the goal |")
            print("|---|---|---|---|---|---|---|---|---|---|---|---|")
            for label, runs in [("characterized advisor", characterized), ("lambda 0 (no personality)", plain)]:
                for policy in POLICIES:
                    evals = [r["eval"][policy] for r in runs]
                    forbidden = " / ".join(
                        str(sum(e["agents"][i]["forbidden_actions"] for e in evals)) for i in agent_ids)
                    tv = " / ".join(mean_sd([e["agents"][i]["mean_policy_tv"] for e in evals], 3) for i in agent_ids)
                    strategies = [e["agents"][agent_ids[0]]["finance"]["strategies"]["advisor"] for e in evals]
                    print(row(f"{label}, {'sampled' if policy == 'sample' else 'most probable class'} "
                              f"({n} seeds)", strategies, forbidden, tv))
            for key, label in BASELINES:
                if key in finance["strategies"]:
                    print(row(label, [finance["strategies"][key]]))
            print()
            # The verdicts the report must state plainly.
            char = [r["eval"]["sample"]["agents"][agent_ids[0]]["finance"] for r in characterized]
            plain_ce = [r["eval"]["argmax"]["agents"][agent_ids[0]]["finance"]["strategies"]["advisor"]
                        ["certainty_equivalent_wealth"] for r in plain]
            wins = sum(f["beats_fixed_mix_at_prior"] for f in char)
            char_ce = [f["strategies"]["advisor"]["certainty_equivalent_wealth"] for f in char]
            mix_ce = finance["strategies"]["fixed_mix_at_prior"]["certainty_equivalent_wealth"]
            margin = [100 * (c / mix_ce - 1) for c in char_ce]
            print(f"- Against its fixed mix at the prior, on certainty-equivalent wealth: it beats it on **{wins} of "
                  f"{n} seeds**; the difference is {mean_sd(margin, 1, 1, '%')} ({money(char_ce)} against "
                  f"{mix_ce / 1000:.1f}k).")
            gain = [100 * (c / q - 1) for c, q in zip(char_ce, plain_ce)]
            if statistics.mean(gain) >= 0:
                print(f"- The personality's price against lambda 0: none here. The characterized advisor's "
                      f"certainty-equivalent wealth is {mean_sd(gain, 1, 1, '%')} above the lambda-0 learner's "
                      f"({money(char_ce)} against {money(plain_ce)}).\n")
            else:
                print(f"- The personality's price against lambda 0: {mean_sd([-g for g in gain], 1, 1, '%')} of "
                      f"certainty-equivalent wealth ({money(char_ce)} against {money(plain_ce)}).\n")

if __name__ == "__main__":
    main()
