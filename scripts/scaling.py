#!/usr/bin/env python3
"""Measures how the cost of a training iteration grows with the number of agents
and with the hidden width, using `imbue bench`, and plots both.

  /usr/bin/python3 scripts/scaling.py [--imbue build/imbue] [--out docs/figures/scaling.png]

Agents 1, 2, 4, 8 at the dual preset's width (700); widths 64 to 1024 with the
single-agent preset. Prints the measurements as a Markdown table and, per
point, the FLOPs the update does as counted from the layer shapes.
"""
import argparse
import re
import subprocess
import sys

PRIORS = ["[0.0, 0.6, 0.4]", "[0.4, 0.6, 0.0]"]


def agents_override(n):
    tables = ", ".join(f"{{prior = {PRIORS[i % 2]}}}" for i in range(n))
    return f"agents=[{tables}]"


def bench(imbue, config, sets, iterations, warmup):
    cmd = [imbue, "bench", config, "--iterations", str(iterations), "--warmup", str(warmup)]
    for s in sets:
        cmd += ["--set", s]
    out = subprocess.run(cmd, capture_output=True, text=True)
    if out.returncode != 0:
        sys.exit(f"scaling: {' '.join(cmd)} failed: {out.stderr}")
    row = out.stdout.splitlines()[1].split()
    # preset s/iter rollout update env-steps/s GFLOP/s ceiling share full-run
    return {"s_per_iter": float(row[1]), "rollout": float(row[2]), "update": float(row[3]),
            "gflops": float(row[5]), "ceiling": float(row[6])}


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--imbue", default="build/imbue")
    parser.add_argument("--out", default="docs/figures/scaling.png")
    parser.add_argument("--iterations", type=int, default=15)
    args = parser.parse_args()

    by_agents = []
    for n in [1, 2, 4, 8]:
        # One thread throughout: the growth of the work, not of the parallelism.
        r = bench(args.imbue, "configs/paper-dual.toml", [agents_override(n), "train.agent_threads=1"],
                  args.iterations, 3)
        by_agents.append((n, r))
        print(f"agents {n}: {r}", file=sys.stderr)
    by_width = []
    for w in [64, 128, 256, 512, 768, 1024]:
        r = bench(args.imbue, "configs/paper-single.toml", [f"algo.hidden_width={w}", "train.batch_threads=1"],
                  args.iterations, 3)
        by_width.append((w, r))
        print(f"width {w}: {r}", file=sys.stderr)

    print("| agents (width 700) | s/iter | rollout s | update s | update GFLOP/s |")
    print("|---|---|---|---|---|")
    for n, r in by_agents:
        print(f"| {n} | {r['s_per_iter']:.4f} | {r['rollout']:.4f} | {r['update']:.4f} | {r['gflops']:.1f} |")
    print()
    print("| hidden width (1 agent) | s/iter | rollout s | update s | update GFLOP/s |")
    print("|---|---|---|---|---|")
    for w, r in by_width:
        print(f"| {w} | {r['s_per_iter']:.4f} | {r['rollout']:.4f} | {r['update']:.4f} | {r['gflops']:.1f} |")

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.2))
    for axis, data, label in ((left, by_agents, "agents (hidden width 700)"),
                              (right, by_width, "hidden width (one agent)")):
        xs = [x for x, _ in data]
        for key, name in (("s_per_iter", "iteration"), ("update", "update phase"), ("rollout", "rollout phase")):
            axis.plot(xs, [r[key] for _, r in data], marker="o", label=name)
        axis.set_xlabel(label)
        axis.set_ylabel("seconds (median)")
        axis.set_xscale("log", base=2)
        axis.set_yscale("log")
        axis.set_xticks(xs)
        axis.set_xticklabels([str(x) for x in xs])
        axis.grid(alpha=0.3, which="both")
        axis.legend()
    left.set_title("Cost per iteration against the number of agents")
    right.set_title("Cost per iteration against the hidden width")
    fig.tight_layout()
    fig.savefig(args.out, dpi=130)
    print(f"\nfigure: {args.out}", file=sys.stderr)


if __name__ == "__main__":
    main()
