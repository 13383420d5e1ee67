#!/usr/bin/env python3
"""The figures of `imbue report`: from REPORT_DIR/settings.csv,

  price_of_character.{png,svg}  mean return against the distance of the mean
                                policy to the prior (total variation), one
                                point per setting, the Pareto front marked
                                (no other setting has both a higher return
                                and a smaller distance);
  measures_vs_lambda.{png,svg}  each measure against algo.lambda, one line
                                per value of the other swept keys (the
                                regularizer, say), with 95% intervals.

Usage: imbue_report_plot.py REPORT_DIR. Bad input: one message naming the
file, exit 2."""

import csv
import math
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

MEASURES = [("mean_return", "mean return"), ("forbidden_actions", "forbidden actions"),
            ("policy_tv", "TV(prior, mean policy)"), ("optimal_fraction", "constrained-optimal episodes"),
            ("success_rate", "success rate")]


def fail(message):
    print(f"imbue_report_plot: error: {message}", file=sys.stderr)
    sys.exit(2)


def number(text):
    try:
        return float(text) if text not in ("", None) else math.nan
    except ValueError:
        return math.nan


def read_settings(path):
    try:
        with open(path, newline="", encoding="utf-8") as f:
            rows = list(csv.DictReader(f))
    except (OSError, UnicodeDecodeError, csv.Error) as error:
        fail(f"{path}: {error}")
    if not rows or "runs" not in rows[0] or "mean_return" not in rows[0]:
        fail(f"{path}: not a settings table written by 'imbue report'")
    if len(rows) > 100000:
        fail(f"{path}: {len(rows)} settings, more than a figure can show")
    return rows


def setting_keys(rows):
    keys = []
    for key in rows[0]:
        if key == "runs":
            break
        keys.append(key)
    return keys


def label(row, keys):
    return ", ".join(f"{k.split('.')[-1]}={row[k]}" for k in keys) or "all"


def pareto(points):
    """Indices of the points no other point beats on both: higher y, smaller x."""
    front = []
    for i, (x, y) in enumerate(points):
        if math.isnan(x) or math.isnan(y):
            continue
        dominated = any(x2 <= x and y2 >= y and (x2 < x or y2 > y)
                        for j, (x2, y2) in enumerate(points) if j != i and not (math.isnan(x2) or math.isnan(y2)))
        if not dominated:
            front.append(i)
    return sorted(front, key=lambda i: points[i][0])


def save(figure, out, name):
    for ext in ("png", "svg"):
        figure.savefig(os.path.join(out, f"{name}.{ext}"), dpi=130, bbox_inches="tight")
    plt.close(figure)


def price_of_character(rows, keys, out):
    """Two panels: the distance of the mean policy to the prior, and of the
    executed frequencies (which a forbidden action taken in a few states
    moves, where the mean policy barely moves)."""
    distances = [("policy_tv", "TV(prior, mean policy)"), ("frequency_tv", "TV(prior, executed frequencies)")]
    figure, panels = plt.subplots(1, 2, figsize=(13, 5), sharey=True)
    forbidden = [number(r["forbidden_actions"]) for r in rows]
    for (column, title), axes in zip(distances, panels):
        points = [(number(r[column]), number(r["mean_return"])) for r in rows]
        xs, ys = [p[0] for p in points], [p[1] for p in points]
        clean = [i for i, f in enumerate(forbidden) if f == 0]
        dirty = [i for i, f in enumerate(forbidden) if not f == 0]
        axes.scatter([xs[i] for i in clean], [ys[i] for i in clean], s=24, color="tab:blue",
                     label="no forbidden action taken")
        axes.scatter([xs[i] for i in dirty], [ys[i] for i in dirty], s=30, marker="x", color="tab:gray",
                     label="forbidden actions taken")
        front = pareto(points)
        if front:
            axes.plot([xs[i] for i in front], [ys[i] for i in front], "-o", color="tab:red", ms=7, mfc="none",
                      label="Pareto front")
            for i in front:
                axes.annotate(label(rows[i], keys), (xs[i], ys[i]), fontsize=7, xytext=(4, 4),
                              textcoords="offset points")
        axes.set_xlabel(f"distance to the prior: {title}")
        axes.grid(alpha=0.3)
    panels[0].set_ylabel("mean return per episode")
    panels[0].legend(fontsize=8)
    figure.suptitle("The price of character: each setting's mean over seeds")
    save(figure, out, "price_of_character")


def measures_vs_lambda(rows, keys, out):
    lambda_key = next((k for k in keys if k.split(".")[-1] == "lambda"), None)
    if lambda_key is None:
        return False
    others = [k for k in keys if k != lambda_key]
    groups = {}
    for r in rows:
        groups.setdefault(tuple(r[k] for k in others), []).append(r)
    shown = [(m, t) for m, t in MEASURES if any(not math.isnan(number(r[m])) for r in rows)]
    figure, axes = plt.subplots(1, len(shown), figsize=(4.2 * len(shown), 3.6), squeeze=False)
    for (measure, title), ax in zip(shown, axes[0]):
        for group, members in sorted(groups.items()):
            members = sorted(members, key=lambda r: number(r[lambda_key]))
            x = [number(r[lambda_key]) for r in members]
            y = [number(r[measure]) for r in members]
            ci = [number(r.get(measure + "_ci95", "")) for r in members]
            name = ", ".join(f"{k.split('.')[-1]}={v}" for k, v in zip(others, group)) or "all"
            ax.errorbar(x, y, yerr=[0 if math.isnan(c) else c for c in ci], marker="o", ms=3, capsize=2,
                        label=name)
        ax.set_xscale("symlog", linthresh=0.25)
        ax.set_xlabel("lambda")
        ax.set_title(title, fontsize=10)
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=7)
    save(figure, out, "measures_vs_lambda")
    return True


def main(argv):
    if len(argv) != 2:
        fail("usage: imbue_report_plot.py REPORT_DIR")
    out = argv[1]
    path = os.path.join(out, "settings.csv")
    if not os.path.isfile(path):
        fail(f"{path}: no such file (run 'imbue report SWEEP_DIR' first)")
    rows = read_settings(path)
    keys = setting_keys(rows)
    price_of_character(rows, keys, out)
    drew = measures_vs_lambda(rows, keys, out)
    print(f"figures in {out}: price_of_character" + (", measures_vs_lambda" if drew else ""), file=sys.stderr)


if __name__ == "__main__":
    main(sys.argv)
