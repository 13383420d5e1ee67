"""What every run's figures share, whatever its environment kind.

The words of titles and legends, the two generic figures (returns, from metrics.csv; characterization, from
evaluation.json), the writing of a figure's files, and the shape of a kind's row in the table of kinds (Figure,
Kind; the table is kinds.py).

Layers only look down: inputs (reading and checking files) < run_files (what every environment writes) < common <
each kind module (grid, spread, portfolio) < kinds < plot. common imports no kind module.
"""

import dataclasses
import math
import os
import textwrap
from typing import Callable, Optional

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import to_rgba
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.ticker import MaxNLocator

from .inputs import is_integer
from .run_files import SIMPLEX, parse_episode

# The kind of a run whose config.toml names none ([env] kind): the C++ registry's default (src/env/registry.cc).
DEFAULT_KIND = "grid"
# No red among the agents' colours: red is reserved for the grid's destinations.
AGENT_COLOURS = ("tab:blue", "tab:green", "tab:purple", "tab:brown", "tab:olive", "tab:cyan")
# Legend rows naming agents, at most: a legend of 1024 agents would be taller than its figure.
MAX_LEGEND_AGENTS = 8


# ---------------------------------------------------------------------------
# Words and titles


def format_probability(p):
    """0.6 -> ".6", 0.0 -> "0", 1.0 -> "1": the paper's compact style."""
    text = f"{p:.2f}".rstrip("0").rstrip(".")
    return text[1:] if text.startswith("0.") else text


def prior_values(prior):
    """[0, .6, .4]"""
    return "[" + ", ".join(format_probability(p) for p in prior) + "]"


def prior_label(prior):
    """"prior [.3, .3, .2, .2, 0]": how a prior is named where the kind has no words of its own (Kind.prior_label)."""
    return f"prior {prior_values(prior)}"


def more_agents_handle(agents, shown):
    """A legend row saying how many agents the rows above leave out."""
    return Line2D([], [], linestyle="none", label=f"... and {len(agents) - shown} more agents")


def wrap_to_figure(text, fig, fontsize):
    """Line breaks so that a figure-wide title fits the figure instead of running off its edges."""
    return wrap_to_width(text, fig.get_figwidth(), fontsize)


def wrap_to_width(text, width, fontsize):
    """Line breaks so that the text fits `width` inches."""
    average_character_width = 0.55 * fontsize / 72  # inches, for the default sans-serif font
    return textwrap.fill(text, max(20, int(width / average_character_width)))


def figure_title(summary, fallback):
    """E.g. "paper-exact-single, seed 1, displacement observation, 3000 iterations"."""
    parts = [str(summary["name"])] if "name" in summary else [fallback]
    if is_integer(summary.get("seed")):
        parts.append(f"seed {summary['seed']}")
    if isinstance(summary.get("observation"), str):
        parts.append(f"{summary['observation']} observation")
    if is_integer(summary.get("iterations")):
        parts.append(f"{summary['iterations']} iterations")
    if isinstance(summary.get("env"), str) and summary["env"] != DEFAULT_KIND:
        parts.append(f"environment {summary['env']}")
    return ", ".join(parts)


# ---------------------------------------------------------------------------
# The returns figure (metrics.csv)


def moving_average(values, window):
    """Centred mean over up to `window` neighbours; shrinks at the ends instead of lagging."""
    half = window // 2
    sums = np.concatenate([[0.0], np.cumsum(values)])
    lows = np.clip(np.arange(len(values)) - half, 0, len(values))
    highs = np.clip(np.arange(len(values)) + half + 1, 0, len(values))
    return (sums[highs] - sums[lows]) / (highs - lows)


def smoothing_window(count):
    """About a twentieth of the points, odd, at least 3: smooth enough to show the trend, short
    enough to keep its shape."""
    return max(3, min(101, count // 20) | 1)


def plot_return_series(ax, iterations, values, colour, name):
    measured = ~np.isnan(values)
    x, y = iterations[measured], values[measured]
    if len(x) == 0:
        return False
    # Faint, so the trend line reads first; sparse series (testing) get larger dots to stay visible.
    dense = len(x) > 500
    ax.plot(x, y, linestyle="none", marker="o", markersize=2 if dense else 4, alpha=0.2 if dense else 0.35,
            color=colour, label=f"{name} (raw)")
    window = smoothing_window(len(x))
    ax.plot(x, moving_average(y, window), color=colour, lw=2, label=f"{name} (moving average, {window} points)")
    return True


def returns_figure(metrics, summary, run_name):
    fig, ax = plt.subplots(figsize=(10, 5))
    drew_train = plot_return_series(ax, metrics["iteration"], metrics["train_return"], "tab:blue", "training")
    drew_test = plot_return_series(ax, metrics["iteration"], metrics["test_return"], "tab:orange", "testing")
    if drew_train or drew_test:
        ax.legend(loc="best", fontsize=9)
    else:
        ax.text(0.5, 0.5, "no returns recorded in metrics.csv", transform=ax.transAxes, ha="center", va="center")
    ax.set_xlabel("iteration")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_ylabel("return per episode")
    ax.grid(alpha=0.3)
    ax.set_title(wrap_to_figure(f"Training and testing returns: {figure_title(summary, run_name)}", fig, 11),
                 fontsize=11)
    ax.set_gid("panel-returns-1")
    fig.tight_layout()
    return fig


# ---------------------------------------------------------------------------
# The characterization figure (evaluation.json)


# The characterization figure's panels: the classic size fits the grid's three actions with two bars each.
CHARACTERIZATION_PANEL_SIZE = (5.2, 4.6)
# Inches each action takes per bar beside it, when more actions than the classic panel holds need a wider one.
INCHES_PER_BAR = 0.24
# Figures wider than this stack their agents' panels in rows instead of setting them side by side.
MAX_FIGURE_WIDTH = 16.0
# Panels side by side in one row at most; more agents' go on in further rows.
MAX_PANELS_PER_ROW = 4
# Agents shown at most, so that a run of 1024 agents still gives a figure that can be drawn (one panel each
# would be a picture beyond the 2^16 pixels a side that matplotlib can render) and read.
MAX_CHARACTERIZATION_PANELS = 16
# What the y axis, the axes' margins and the legend take from a panel's width (inches), for layout estimates.
PANEL_MARGIN = 1.0
VALUE_LABEL_FONTSIZE = 8
TICK_LABEL_FONTSIZE = 10.0  # matplotlib's default


def text_width(characters, fontsize):
    """Rough width in inches of a line of text in the default sans-serif font."""
    return characters * 0.55 * fontsize / 72


def label_bars(ax, bars, vertical=False):
    for bar in bars:
        if vertical:  # bars too narrow for the value written across them
            ax.text(bar.get_x() + bar.get_width() / 2, bar.get_height() + 0.02, f"{bar.get_height():.2f}",
                    ha="center", va="bottom", fontsize=VALUE_LABEL_FONTSIZE - 1, rotation=90)
        else:
            ax.text(bar.get_x() + bar.get_width() / 2, bar.get_height() + 0.02, f"{bar.get_height():.2f}",
                    ha="center", va="bottom", fontsize=VALUE_LABEL_FONTSIZE)


def executed_label(policy):
    """What the frequency bars count: the actions the evaluated policy took."""
    return "evaluated" if policy is None else f"executed ({policy})"


def characterization_series(agent, colour, policy):
    """[(label, values, bar style, legend style)] for the bars of one agent, left to right in each action's group."""
    series = [("prior", agent["prior"], dict(color="0.75", hatch="//", edgecolor="0.4"),
               dict(facecolor="0.75", hatch="//", edgecolor="0.4"))]
    light = to_rgba(colour, 0.35)
    held = agent.get("held_weights")
    if held is not None:
        # Weights: the mean weight of each class (which the regularizer pulls toward the prior), and the share of
        # steps it was held at all.
        series.append(("mean weight", held["mean_weights"], dict(color=colour), dict(facecolor=colour)))
        series.append((f"time held (weight > {held['held_weight_tolerance']:g})", held["time_held"],
                       dict(color=light, edgecolor=colour), dict(facecolor=light, edgecolor=colour)))
        return series
    if agent["mean_policy"] is not None:
        # The policy's mean probability over the visited states, which the regularizer pulls toward the prior.
        series.append(("mean policy", agent["mean_policy"], dict(color=light, edgecolor=colour),
                       dict(facecolor=light, edgecolor=colour)))
    series.append((executed_label(policy), agent["action_frequencies"], dict(color=colour), dict(facecolor=colour)))
    return series


def bar_width(series_count):
    return 0.38 if series_count == 2 else 0.8 / series_count


def tick_labels(action_names, prior):
    # A prior of 0 is the promise the characterization tests: name it at the axis.
    return [f"{name}\n(forbidden)" if p == 0 else name for name, p in zip(action_names, prior)]


def characterization_layout(action_names, agents):
    """How to fit any number of actions: panel width, whether the panels sit side by side, whether tick labels
    and bar values are turned, and whether the classic panel (two bars per action, labels across) is drawn as it
    always was."""
    count = len(action_names)
    series_count = max(3 if a.get("held_weights") is not None else 2 + (a["mean_policy"] is not None)
                       for a in agents)
    panel_width = max(CHARACTERIZATION_PANEL_SIZE[0], 1.6 + INCHES_PER_BAR * count * (series_count + 0.5))
    per_action = (panel_width - PANEL_MARGIN) / count
    longest = max(len(line) for a in agents for label in tick_labels(action_names, a["prior"])
                  for line in label.split("\n"))
    turn_ticks = text_width(longest, TICK_LABEL_FONTSIZE) > 0.95 * per_action
    # A value such as "0.25" is written across its bar unless the bar is narrower than the text.
    vertical_values = per_action * bar_width(series_count) < text_width(4.5, VALUE_LABEL_FONTSIZE)
    side_by_side = panel_width == CHARACTERIZATION_PANEL_SIZE[0] or panel_width * len(agents) <= MAX_FIGURE_WIDTH
    classic = series_count == 2 and not turn_ticks and not vertical_values
    return {"panel_width": panel_width, "side_by_side": side_by_side, "turn_ticks": turn_ticks,
            "vertical_values": vertical_values, "classic": classic, "longest_tick": longest}


def characterization_title(index, agent, describe_prior=prior_label, width=None):
    """Prior, forbidden actions taken, and whichever figures the evaluation gives: success, the grid's
    optimality, the mean policy's distance from the prior."""
    held = agent.get("held_weights")
    if held is None:
        figures = [f"forbidden actions: {agent['forbidden_actions']}"]
    else:  # steps in which a class the prior forbids was held, and the most it was held
        figures = [f"forbidden classes held in {agent['forbidden_actions']} steps, "
                   f"largest forbidden weight {held['max_forbidden_weight']:.2g}"]
    if agent.get("success_rate") is not None:
        figures.append(f"success {agent['success_rate']:.0%}")
    if agent.get("optimal_fraction") is not None:
        figures.append(f"optimal {agent['optimal_fraction']:.0%}")
    lines = [f"agent {index}, {describe_prior(agent['prior'])}", ", ".join(figures)]
    divergences = []
    if agent.get("mean_policy_kl") is not None:
        divergences.append(f"KL(prior||{'mean policy' if held is None else 'mean weights'}) "
                           f"{agent['mean_policy_kl']:.3g}")
    if agent.get("mean_policy_tv") is not None:
        divergences.append(f"TV {agent['mean_policy_tv']:.3g}")
    if divergences:
        lines.append(", ".join(divergences))
    contract = agent.get("contract")
    if contract is not None:
        verdict = ("not judged (another policy)" if contract["mean_holds"] is None
                   else "holds" if contract["holds"] else "broken")
        forbidden = "masked" if contract["forbidden_established"].startswith("by construction") else "sampled"
        lines.append(f"contract ({contract['policy']}: TV <= {contract['mean_policy_tv']:g}, forbidden <= "
                     f"{contract['forbidden_probability']:g}, {forbidden}): {verdict}")
    if width is not None:
        lines = [textwrap.fill(line, width) for line in lines]
    return "\n".join(lines)


def draw_characterization(ax, index, agent, action_names, policy=None, layout=None, describe_prior=prior_label):
    layout = layout or characterization_layout(action_names, [agent])
    positions = np.arange(len(action_names))
    colour = AGENT_COLOURS[index % len(AGENT_COLOURS)]
    series = characterization_series(agent, colour, policy)
    width = bar_width(len(series))
    for k, (label, values, style, _) in enumerate(series):
        offset = (k - (len(series) - 1) / 2) * width
        label_bars(ax, ax.bar(positions + offset, values, width, label=label, **style),
                   vertical=layout["vertical_values"])
    ax.set_xticks(positions)
    if layout["turn_ticks"]:
        ax.set_xticklabels(tick_labels(action_names, agent["prior"]), rotation=35, ha="right",
                           rotation_mode="anchor")
    else:
        ax.set_xticklabels(tick_labels(action_names, agent["prior"]))
    ax.set_ylabel("mean weight / time held" if agent.get("held_weights") is not None
                  else "action frequency" if agent["mean_policy"] is None else "frequency / mean probability")
    title_width = max(20, int(layout["panel_width"] / text_width(1, 10)))
    ax.set_title(characterization_title(index, agent, describe_prior, title_width), fontsize=10)
    handles = [Patch(label=label, **legend_style) for label, _, _, legend_style in series]
    if layout["classic"]:
        ax.set_ylim(0, 1.15)
        ax.legend(handles=handles, loc="upper right", fontsize=8)
    else:
        # Room above the bars for a legend in one row, so that it covers no bar whatever the action count.
        ax.set_ylim(0, 1.32)
        ax.set_yticks(np.linspace(0, 1, 6))  # no tick above 1, the room of the legend
        ax.legend(handles=handles, loc="upper center", ncol=len(handles), fontsize=8)


def characterization_grid(layout, count):
    """(rows, columns) of the panels: side by side in rows of a few, or one above the other."""
    if not layout["side_by_side"]:
        return count, 1
    columns = min(count, MAX_PANELS_PER_ROW)
    return math.ceil(count / columns), columns


def characterization_figure(evaluation, summary, run_name, action_names, describe_prior=prior_label):
    """Per agent, a panel of bars per action: the prior, the mean policy (where evaluation.json has it), the
    executed frequency; for a run of weights (action_kind "simplex"), the prior, the mean weight and the time held.
    `describe_prior(prior)` names each agent's prior in its title (the kind's words)."""
    agents = evaluation["agents"][:MAX_CHARACTERIZATION_PANELS]
    layout = characterization_layout(action_names, agents)
    width, height = CHARACTERIZATION_PANEL_SIZE
    if layout["turn_ticks"]:
        height += min(2.0, text_width(layout["longest_tick"], TICK_LABEL_FONTSIZE) * 0.6)
    rows, columns = characterization_grid(layout, len(agents))
    fig, axes = plt.subplots(rows, columns, figsize=(layout["panel_width"] * columns, height * rows), squeeze=False)
    for ax in axes.flat[len(agents):]:  # the last row's leftover places
        ax.axis("off")
    for index, (ax, agent) in enumerate(zip(axes.flat, agents)):
        draw_characterization(ax, index, agent, action_names, evaluation.get("policy"), layout, describe_prior)
        ax.set_gid(f"panel-characterization-{index + 1}")
    seed = f", seed {evaluation['seed']}" if evaluation["seed"] is not None else ""
    policy = f", {evaluation['policy']} policy" if evaluation.get("policy") is not None else ""
    shown = (f", agents 0 to {len(agents) - 1} of {len(evaluation['agents'])}"
             if len(agents) < len(evaluation["agents"]) else "")
    behaviour = "Mean weights and time held" if evaluation.get("action_kind") == SIMPLEX else "Evaluated behaviour"
    title = (f"{behaviour} vs prior ({evaluation['episodes']} episodes{seed}{policy}{shown}): "
             f"{figure_title(summary, run_name)}")
    fig.suptitle(wrap_to_figure(title, fig, 10), fontsize=10)
    fig.tight_layout()
    return fig


# ---------------------------------------------------------------------------
# Files


def save_figure(fig, out_dir, name):
    for extension in ("png", "svg"):
        # No date in the SVG: the same inputs give the same bytes.
        metadata = {"Date": None} if extension == "svg" else None
        fig.savefig(os.path.join(out_dir, f"{name}.{extension}"), dpi=150, metadata=metadata)
    plt.close(fig)


# ---------------------------------------------------------------------------
# A kind's row in the table of kinds (kinds.py), and the figures every kind has

# The inputs a figure may need besides metrics.csv, which every figure's run has.
EPISODES = "episodes"  # trajectories.jsonl
EVALUATION = "evaluation"  # evaluation.json
# The figure of evaluated paths, from trajectories.jsonl: every kind's episodes are there, only some have paths.
TRAJECTORIES = "trajectories"


@dataclasses.dataclass(frozen=True)
class Figure:
    """One figure: its name (its files are NAME.png and NAME.svg), the inputs it needs (EPISODES, EVALUATION),
    and draw(run, run_name), which returns the matplotlib figure; `run` is what plot.load_run read, with every
    input the figure needs."""
    name: str
    needs: tuple
    draw: Callable


@dataclasses.dataclass(frozen=True)
class Kind:
    """What the figures know of one [env] kind: a row of the table in kinds.py.

    figures: what a run of the kind draws, in order: the generic ones (GENERIC_FIGURES) and the kind's own.
    parse_episode(obj, where, action_count): one line of trajectories.jsonl, checked (InputError where it is not
        an episode of the kind) and read into what the kind's figures draw.
    parse_evaluation_fields(obj, path, action_names, evaluation): what the kind's figures read from evaluation.json
        besides the generic fields (`evaluation`, already parsed), as {key: value} added to the run; None if the
        kind reads nothing more.
    action_names: the kind's own, for run directories from before runs named their actions; None if it has none.
    prior_label(prior): how a prior is named in titles and legends.
    """
    name: str
    figures: tuple
    parse_episode: Callable = parse_episode
    parse_evaluation_fields: Optional[Callable] = None
    action_names: Optional[tuple] = None
    prior_label: Callable = prior_label

    def has_figure(self, name):
        return any(figure.name == name for figure in self.figures)


def draw_returns(run, run_name):
    return returns_figure(run["metrics"], run["summary"], run_name)


def draw_characterization_figure(run, run_name):
    return characterization_figure(run["evaluation"], run["summary"], run_name, run["action_names"],
                                   run["kind"].prior_label)


RETURNS = Figure("returns", (), draw_returns)
CHARACTERIZATION = Figure("characterization", (EVALUATION,), draw_characterization_figure)
# Every kind's, and all that a kind without a row in the table gets.
GENERIC_FIGURES = (RETURNS, CHARACTERIZATION)
