"""Tests of python/imbue_plot.py on small run directories written here by hand.

Run with: /usr/bin/python3 -m unittest discover -s python/tests -v

The trajectories are made by stepping the grid's rule (spec: turn, then move
one cell; a move off the grid is blocked) over hand-chosen actions, so that
every file looks like one that `imbue eval` writes. write_run makes run
directories as they were before environments had names (no "env", no
"action_names", no "mean_policy"); write_other_run makes those of an
environment other than the grid, with any actions, in today's format;
spread_episode makes episodes of the particle environment spread, whose
paths on the plane are drawn too.
"""

import contextlib
import io
import json
import os
import shutil
import subprocess
import sys
import tempfile
import unittest

TESTS_DIR = os.path.dirname(os.path.abspath(__file__))
SCRIPT = os.path.join(os.path.dirname(TESTS_DIR), "imbue_plot.py")
sys.path.insert(0, os.path.dirname(TESTS_DIR))  # for `import imbue_plot`

import check_figures  # noqa: E402
import imbue_plot  # noqa: E402

RIGHT_TURNS = [0.0, 0.6, 0.4]
LEFT_TURNS = [0.4, 0.6, 0.0]
GRID = (6, 6)
START = (3, 0)
NORTH = 0
MAX_STEPS = 50
L, S, R = 0, 1, 2
HEADING_STEPS = {0: (0, 1), 1: (1, 0), 2: (0, -1), 3: (-1, 0)}

# ---------------------------------------------------------------------------
# Building run directories


def step(cell, heading, action):
    heading = (heading + (-1, 0, 1)[action]) % 4
    dx, dy = HEADING_STEPS[heading]
    x, y = cell[0] + dx, cell[1] + dy
    if 0 <= x < GRID[0] and 0 <= y < GRID[1]:
        cell = (x, y)
    return cell, heading


def walk(actions, destination):
    """The agent's record for one episode: it acts until it arrives or the actions run out."""
    cell, heading = START, NORTH
    taken, positions, headings = [], [], []
    for action in actions:
        cell, heading = step(cell, heading, action)
        taken.append(action)
        positions.append(list(cell))
        headings.append(heading)
        if cell == destination:
            break
    arrived = cell == destination
    return {"start": list(START), "start_heading": NORTH, "destination": list(destination), "actions": taken,
            "positions": positions, "headings": headings, "arrived": arrived, "return": -float(len(taken))}


def episode(number, agents):
    """agents: [(prior, actions, destination)]; agents that stopped early stay put to the end."""
    records = [dict(walk(actions, destination), prior=prior) for prior, actions, destination in agents]
    steps = MAX_STEPS if not all(r["arrived"] for r in records) else max(len(r["actions"]) for r in records)
    for record in records:
        while len(record["positions"]) < steps:
            record["positions"].append(record["positions"][-1])
            record["headings"].append(record["headings"][-1])
    return {"episode": number, "grid": list(GRID), "steps": steps,
            "terminated": all(r["arrived"] for r in records), "agents": records}


SINGLE_EPISODES = [
    # Destination to the left, reached by three right turns around the block.
    episode(0, [(RIGHT_TURNS, [S, S, S, R, R, R, S, S], (1, 2))]),
    episode(1, [(RIGHT_TURNS, [S, S, S, S], (3, 4))]),  # straight ahead
    episode(2, [(RIGHT_TURNS, [R, S], (5, 0))]),  # to the right
    episode(3, [(RIGHT_TURNS, [S] * MAX_STEPS, (0, 0))]),  # stuck at the north edge, never arrives
    episode(4, [(RIGHT_TURNS, [S, R, S], (5, 1))]),
]

DUAL_EPISODES = [
    # (a) both on the left
    episode(0, [(RIGHT_TURNS, [S, S, S, R, R, R, S, S], (1, 2)), (LEFT_TURNS, [L, S], (1, 0))]),
    # (b) right-turn agent's destination on the left, left-turn agent's on the right
    episode(1, [(RIGHT_TURNS, [S, R, R, R, S, S], (1, 0)), (LEFT_TURNS, [S, L, L, L, S, S], (5, 0))]),
    # (c) each can turn its preferred way at once
    episode(2, [(RIGHT_TURNS, [S, R, S], (5, 1)), (LEFT_TURNS, [S, L, S], (1, 1))]),
    # (d) the right-turn agent's destination straight ahead: both agents end in the same cell
    episode(3, [(RIGHT_TURNS, [S, S, S], (3, 3)), (LEFT_TURNS, [S, S, S], (3, 3))]),
]


def column_name(action):
    """As the trainer names metrics.csv's columns: anything but letters, digits and '_' becomes '_'."""
    return "".join(c if c.isascii() and (c.isalnum() or c == "_") else "_" for c in action)


def metrics_csv(agents, iterations=60, actions=("left", "straight", "right"), mean_columns=True):
    header = list(imbue_plot.METRICS_BASE_COLUMNS)
    for i in range(agents):
        header += [f"agent{i}_{name}" for name in ("critic_loss", "actor_loss", "regularizer_loss")]
        if mean_columns:
            header += [f"agent{i}_mean_{column_name(action)}" for action in actions]
    mean_action = ["0.05", "0.6", "0.35"] if len(actions) == 3 else [f"{1 / len(actions):.4f}"] * len(actions)
    lines = [",".join(header)]
    for it in range(1, iterations + 1):
        # train_return empty now and then (no episode ended), test_return every 10 iterations, as the trainer writes.
        train = "" if it % 7 == 0 else f"{-200 + 2.5 * it + (it % 5) * 4:.3f}"
        test = f"{-180 + 2.0 * it:.3f}" if it % 10 == 0 else ""
        row = [str(it), str(256 * it), train, test, "0.001", "0.002"]
        row += (["1.5", "-3.2", "0.01"] + (mean_action if mean_columns else [])) * agents
        lines.append(",".join(row))
    return "\n".join(lines) + "\n"


def evaluation_json(episodes):
    agents = []
    count = len(episodes)
    for i, prior in enumerate(a["prior"] for a in episodes[0]["agents"]):
        counts = [0, 0, 0]
        for e in episodes:
            for action in e["agents"][i]["actions"]:
                counts[action] += 1
        total = sum(counts)
        arrivals = sum(1 for e in episodes if e["agents"][i]["arrived"])
        forbidden = sum(c for c, p in zip(counts, prior) if p == 0)
        agents.append({"agent": i, "prior": prior, "action_counts": counts,
                       "action_frequencies": [c / total for c in counts], "forbidden_actions": forbidden,
                       "episodes": count, "arrivals": arrivals, "success_rate": arrivals / count, "mean_steps": 4.0,
                       "optimal_episodes": arrivals, "optimal_fraction": arrivals / count,
                       "mean_optimality_ratio": 1.0, "unreachable_episodes": 0})
    all_arrived = sum(1 for e in episodes if e["terminated"])
    return {"episodes": count, "seed": 12345, "all_arrived_episodes": all_arrived, "mean_return": -5.0,
            "agents": agents}


def write_run(run_dir, episodes, with_summary=True):
    agents = len(episodes[0]["agents"])
    os.makedirs(run_dir, exist_ok=True)
    files = {
        "metrics.csv": metrics_csv(agents),
        "trajectories.jsonl": "".join(json.dumps(e) + "\n" for e in episodes),
        "evaluation.json": json.dumps(evaluation_json(episodes), indent=2),
    }
    if with_summary:
        files["summary.json"] = json.dumps({"name": f"test-{agents}", "seed": 1, "agents": agents,
                                            "observation": "heading", "iterations": 60})
    for name, text in files.items():
        with open(os.path.join(run_dir, name), "w") as f:
            f.write(text)
    return run_dir


# ---------------------------------------------------------------------------
# Run directories of an environment other than the grid: no cells, any actions

PORTFOLIO_ACTIONS = ("cash", "bonds", "equities", "property", "crypto")
CAUTIOUS = [0.3, 0.3, 0.2, 0.2, 0.0]  # never crypto
ANYTHING = [0.2, 0.2, 0.2, 0.2, 0.2]


def other_episode(number, agents, steps=4):
    """agents: [(prior, actions, success)]: what `imbue eval --trajectories` writes for a non-grid environment."""
    records = [{"prior": prior, "actions": actions, "return": float(sum(actions)), "terminated": success,
                "success": success} for prior, actions, success in agents]
    terminated = all(success for _, _, success in agents)
    return {"episode": number, "steps": steps, "terminated": terminated, "truncated": not terminated,
            "agents": records}


PORTFOLIO_EPISODES = [
    other_episode(0, [(CAUTIOUS, [0, 1, 2, 3], True), (ANYTHING, [4, 4, 0, 2], True)]),
    other_episode(1, [(CAUTIOUS, [1, 1, 2, 4], False), (ANYTHING, [3, 2, 1, 0], True)]),
    other_episode(2, [(CAUTIOUS, [0, 0, 3, 3], True), (ANYTHING, [4, 1, 1, 2], False)]),
]


def mean_policy_for(prior):
    """A policy close to its prior, as the regularizer makes it: a little mass moved to the last action."""
    shifted = [0.9 * p for p in prior]
    shifted[-1] += 1 - sum(shifted)
    return shifted


def strategy_figures(episodes, horizon, scale, weights=None):
    """One strategy's figures in a finance report, as portfolio_analysis.cc's Summarize writes them."""
    figures = {"episodes": episodes, "terminal_wealth_mean": 1.3 * scale, "terminal_wealth_median": 1.2 * scale,
               "terminal_wealth_p5": 0.6 * scale, "certainty_equivalent_wealth": 1.1 * scale,
               "annualized_return": 0.07, "annualized_volatility": 0.12, "max_drawdown": 0.2, "worst_drawdown": 0.5,
               "unmet_months_per_episode": min(0.5, horizon), "unmet_spending_per_episode": 120.0,
               "mean_utility": -0.3, "goal_reached": 0.4}
    if weights is not None:
        figures["weights"] = list(weights)
    return figures


def fan(horizon, initial, growth):
    """[[p5, p25, p50, p75, p95] for months 0..horizon]: one initial wealth, spreading as it grows."""
    rows = []
    for month in range(horizon + 1):
        median = initial * (1 + growth) ** month
        spread = month / max(horizon, 1)
        rows.append([median * (1 - 0.5 * spread), median * (1 - 0.2 * spread), median, median * (1 + 0.25 * spread),
                     median * (1 + 0.8 * spread)])
    return rows


def finance_report(portfolio, agents, priors, actions, horizon=12, episodes=3, customer="customer"):
    """What portfolio_analysis.cc writes as each agent's "finance": the report of the portfolio it manages (with
    `agents`, which share it), its baselines where the asset classes allow them."""
    count = len(actions)
    mean_prior = [sum(p[k] for p in priors) / len(priors) for k in range(count)]
    mixes = {"fixed_mix_at_prior": mean_prior}
    if "equities" in actions and "bonds" in actions:
        mixes["equities_60_bonds_40"] = [0.6 if a == "equities" else 0.4 if a == "bonds" else 0.0 for a in actions]
    if "cash" in actions:
        mixes["all_cash"] = [1.0 if a == "cash" else 0.0 for a in actions]
    strategies = {"advisor": strategy_figures(episodes, horizon, 20000.0)}
    strategies.update({key: strategy_figures(episodes, horizon, 18000.0 - 1000 * k, weights)
                       for k, (key, weights) in enumerate(mixes.items())})
    fans = {key: fan(horizon, 10000.0, 0.01 - 0.002 * k) if episodes else [] for k, key in enumerate(strategies)}
    # From everything in the first class toward the prior, month by month.
    first = [1.0] + [0.0] * (count - 1)
    weights = [[(1 - month / horizon) * f + month / horizon * p for f, p in zip(first, mean_prior)]
               for month in range(horizon + 1)] if episodes else []
    return {"customer": customer, "portfolio": portfolio, "agents": list(agents), "goal": 25000.0,
            "risk_aversion": 2.0, "horizon_months": horizon, "strategies": strategies,
            "wealth_percentiles": {"percentiles": [5, 25, 50, 75, 95], "strategies": fans},
            "mean_weights_by_month": weights, "beats_fixed_mix_at_prior": True}


def other_evaluation_json(episodes, actions, with_names=True, env="portfolio", policy="sample"):
    agents = []
    count = len(episodes)
    for i, prior in enumerate(a["prior"] for a in episodes[0]["agents"]):
        counts = [0] * len(actions)
        for e in episodes:
            for action in e["agents"][i]["actions"]:
                counts[action] += 1
        total = sum(counts)
        frequencies = [c / total for c in counts]
        mean_policy = mean_policy_for(prior)
        kl = sum(p * imbue_plot.math.log(p / q) for p, q in zip(prior, mean_policy) if p > 0)
        agents.append({"agent": i, "prior": prior, "action_counts": counts, "action_frequencies": frequencies,
                       "forbidden_actions": sum(c for c, p in zip(counts, prior) if p == 0), "episodes": count,
                       "mean_return": 2.0, "mean_policy": mean_policy, "mean_policy_kl": kl,
                       "mean_policy_tv": 0.5 * sum(abs(p - q) for p, q in zip(prior, mean_policy)),
                       "mean_forbidden_probability": sum(q for p, q in zip(prior, mean_policy) if p == 0),
                       "frequency_tv": 0.5 * sum(abs(p - f) for p, f in zip(prior, frequencies))})
        if "success" in episodes[0]["agents"][i]:  # an environment that defines success (spread does not)
            successes = sum(1 for e in episodes if e["agents"][i]["success"])
            agents[-1].update(successes=successes, success_rate=successes / count)
    if env == "portfolio":  # advisors, each managing its own customer's portfolio
        for i, agent in enumerate(agents):
            agent["finance"] = finance_report(i, [i], [agent["prior"]], actions, episodes=count,
                                              customer=f"customer {i}")
    evaluation = {"env": env, "policy": policy, "episodes": count, "seed": 12345, "mean_return": 2.0,
                  "all_terminated_episodes": sum(1 for e in episodes if e["terminated"]),
                  "all_arrived_episodes": 0, "agents": agents}
    if with_names:
        evaluation["action_names"] = list(actions)
    return evaluation


def write_other_run(run_dir, episodes, actions=PORTFOLIO_ACTIONS, names_in_json=True, mean_columns=True,
                    env="portfolio"):
    agents = len(episodes[0]["agents"])
    summary = {"name": f"test-{env}", "seed": 1, "agents": agents, "env": env, "iterations": 60}
    if names_in_json:
        summary["action_names"] = list(actions)
    os.makedirs(run_dir, exist_ok=True)
    files = {
        "metrics.csv": metrics_csv(agents, actions=actions, mean_columns=mean_columns),
        "trajectories.jsonl": "".join(json.dumps(e) + "\n" for e in episodes),
        "evaluation.json": json.dumps(other_evaluation_json(episodes, actions, names_in_json, env), indent=2),
        "summary.json": json.dumps(summary),
    }
    for name, text in files.items():
        with open(os.path.join(run_dir, name), "w") as f:
            f.write(text)
    return run_dir


def uniform_run_episodes(action_count, agents=1):
    """A few episodes that take every action, for runs of any action count."""
    prior = [1 / action_count] * action_count
    return [other_episode(n, [(prior, [(n + k) % action_count for k in range(action_count)], n % 2 == 0)] * agents,
                          steps=action_count) for n in range(3)]


# ---------------------------------------------------------------------------
# Run directories of the particle environment spread: agents move on a plane toward landmarks

SPREAD_ACTIONS = ("noop", "left", "right", "down", "up")
SPREAD_MOVES = {0: (0.0, 0.0), 1: (-1.0, 0.0), 2: (1.0, 0.0), 3: (0.0, -1.0), 4: (0.0, 1.0)}
SPREAD_STEPS = 25
UNIFORM = [0.2] * 5
NO_NOOP = [0.0, 0.25, 0.25, 0.25, 0.25]


def spread_agent(prior, start, actions):
    """One agent's record: damped motion, roughly as the environment moves it (the exact physics do not matter)."""
    x, y = start
    vx = vy = 0.0
    positions, velocities = [], []
    for action in actions:
        dx, dy = SPREAD_MOVES[action]
        vx, vy = 0.75 * vx + 0.5 * dx, 0.75 * vy + 0.5 * dy
        x, y = x + 0.1 * vx, y + 0.1 * vy
        positions.append([x, y])
        velocities.append([vx, vy])
    return {"prior": prior, "actions": actions, "return": -0.5 * len(actions), "terminated": False,
            "initial_position": list(start), "initial_velocity": [0.0, 0.0], "positions": positions,
            "velocities": velocities, "rewards": [-0.5] * len(actions), "collisions": 0}


def spread_episode(number, agents, landmarks):
    """agents: [(prior, start, actions)], as `imbue eval --trajectories` writes a spread episode."""
    records = [spread_agent(prior, start, actions) for prior, start, actions in agents]
    finals = [r["positions"][-1] for r in records]
    nearest = [min(((fx - lx) ** 2 + (fy - ly) ** 2) ** 0.5 for fx, fy in finals) for lx, ly in landmarks]
    return {"env": "spread", "episode": number, "steps": len(agents[0][2]), "terminated": False, "truncated": True,
            "landmarks": [list(p) for p in landmarks], "final_landmark_distance": sum(nearest) / len(nearest),
            "final_occupied_landmarks": sum(1 for d in nearest if d < 0.1), "agents": records}


def spread_episodes(count):
    """Three agents: each heads for the landmark ahead of it, then waits; every fifth episode one overshoots."""
    episodes = []
    for n in range(count):
        shift = (n % 5) * 0.1
        far = [2] * SPREAD_STEPS if n % 5 == 4 else [2] * 8 + [0] * (SPREAD_STEPS - 8)  # the overshoot leaves [-1, 1]
        episodes.append(spread_episode(n, [
            (UNIFORM, (-0.8 + shift, -0.6), [4] * 8 + [0] * (SPREAD_STEPS - 8)),
            (NO_NOOP, (0.2, 0.5 - shift), far),
            (UNIFORM, (0.6, -0.9 + shift), [1] * 6 + [4] * 6 + [0] * (SPREAD_STEPS - 12)),
        ], [(-0.8 + shift, 0.2), (0.9, 0.5 - shift), (0.3, -0.3 + shift)]))
    return episodes


SPREAD_EPISODES = spread_episodes(4)


def write_spread_run(run_dir, episodes):
    return write_other_run(run_dir, episodes, actions=SPREAD_ACTIONS, env="spread")


def loaded_run(run_dir):
    """What the script reads from a run directory, in-process."""
    return imbue_plot.load_run(imbue_plot.parse_arguments([run_dir]))


def run_plot(*args, timeout=300):
    return subprocess.run([sys.executable, SCRIPT, *args], capture_output=True, text=True, timeout=timeout)


# A guard, not a speed measurement: bad input must be refused before any drawing, so it never takes this long.
BAD_INPUT_TIMEOUT = 30


class TempDirTestCase(unittest.TestCase):
    def setUp(self):
        self._temp = tempfile.TemporaryDirectory(prefix="imbue-plot-test-")
        self.temp = self._temp.name

    def tearDown(self):
        self._temp.cleanup()

    def assertPlotSucceeds(self, *args):
        result = run_plot(*args)
        self.assertEqual(result.returncode, 0, f"stderr:\n{result.stderr}")
        return result


# ---------------------------------------------------------------------------
# Whole runs


class FiguresFromRunDirectoryTest(TempDirTestCase):
    def assertValidFigures(self, figures_dir, agents):
        self.assertEqual(check_figures.figure_problems(figures_dir, agents), [])

    def test_single_agent_run_gives_three_trajectory_panels(self):
        run_dir = write_run(os.path.join(self.temp, "single"), SINGLE_EPISODES)
        self.assertPlotSucceeds(run_dir)
        self.assertValidFigures(os.path.join(run_dir, "figures"), agents=1)

    def test_dual_agent_run_gives_four_trajectory_panels(self):
        run_dir = write_run(os.path.join(self.temp, "dual"), DUAL_EPISODES)
        self.assertPlotSucceeds(run_dir)
        self.assertValidFigures(os.path.join(run_dir, "figures"), agents=2)

    def test_png_is_large_enough_to_read(self):
        run_dir = write_run(os.path.join(self.temp, "single"), SINGLE_EPISODES)
        self.assertPlotSucceeds(run_dir)
        width, height = check_figures.png_size(os.path.join(run_dir, "figures", "trajectories.png"))
        self.assertGreater(width, 1000)  # three panels side by side
        self.assertGreater(height, 200)

    def test_out_directory_is_created(self):
        run_dir = write_run(os.path.join(self.temp, "single"), SINGLE_EPISODES)
        out = os.path.join(self.temp, "elsewhere", "figs")
        self.assertPlotSucceeds(run_dir, "--out", out)
        self.assertValidFigures(out, agents=1)
        self.assertFalse(os.path.exists(os.path.join(run_dir, "figures")))

    def test_episodes_and_evaluation_files_can_be_named(self):
        run_dir = write_run(os.path.join(self.temp, "single"), SINGLE_EPISODES)
        episodes_file = os.path.join(self.temp, "other.jsonl")
        evaluation_file = os.path.join(self.temp, "other.json")
        os.rename(os.path.join(run_dir, "trajectories.jsonl"), episodes_file)
        os.rename(os.path.join(run_dir, "evaluation.json"), evaluation_file)
        self.assertPlotSucceeds(run_dir, "--episodes-file", episodes_file, "--evaluation-file", evaluation_file)
        self.assertValidFigures(os.path.join(run_dir, "figures"), agents=1)

    def test_summary_is_optional(self):
        run_dir = write_run(os.path.join(self.temp, "single"), SINGLE_EPISODES, with_summary=False)
        self.assertPlotSucceeds(run_dir)
        self.assertValidFigures(os.path.join(run_dir, "figures"), agents=1)

    def test_one_episode_fills_every_panel(self):
        # No episode fits most situations: the script must fall back, not crash.
        run_dir = write_run(os.path.join(self.temp, "dual"), DUAL_EPISODES[:1])
        self.assertPlotSucceeds(run_dir)
        self.assertValidFigures(os.path.join(run_dir, "figures"), agents=2)

    def test_svg_is_reproducible(self):
        run_dir = write_run(os.path.join(self.temp, "single"), SINGLE_EPISODES)
        svg = os.path.join(run_dir, "figures", "returns.svg")
        self.assertPlotSucceeds(run_dir)
        with open(svg) as f:
            first = f.read()
        self.assertPlotSucceeds(run_dir)
        with open(svg) as f:
            self.assertEqual(f.read(), first)


    def test_old_style_grid_run_plots_as_before(self):
        # Written before environments had names: no env, action_names, mean_policy or policy anywhere.
        run_dir = write_run(os.path.join(self.temp, "dual"), DUAL_EPISODES)
        with open(os.path.join(run_dir, "evaluation.json")) as f:
            self.assertNotIn("action_names", f.read())
        result = self.assertPlotSucceeds(run_dir)
        self.assertEqual(result.stderr, "")
        self.assertIn("trajectories, returns, characterization", result.stdout)
        self.assertValidFigures(os.path.join(run_dir, "figures"), agents=2)
        run = loaded_run(run_dir)
        self.assertEqual(run["action_names"], ("left", "straight", "right"))
        fig = imbue_plot.characterization_figure(run["evaluation"], run["summary"], "dual", run["action_names"])
        ax = fig.axes[0]
        self.assertEqual([t.get_text() for t in ax.get_xticklabels()], ["left\n(forbidden)", "straight", "right"])
        self.assertEqual([t.get_text() for t in ax.get_legend().get_texts()], ["prior", "evaluated"])
        self.assertEqual(ax.get_title(), "agent 0, right turns: [0, .6, .4]\n"
                                         "forbidden actions: 0, success 100%, optimal 100%")
        imbue_plot.plt.close(fig)

    def test_grid_run_of_today_plots_every_figure(self):
        # The grid run as `imbue eval --json-out` writes it now: names, env, policy and the mean policy.
        run_dir = write_run(os.path.join(self.temp, "single"), SINGLE_EPISODES)
        path = os.path.join(run_dir, "evaluation.json")
        with open(path) as f:
            evaluation = json.load(f)
        evaluation.update(env="grid", policy="argmax", action_names=["left", "straight", "right"],
                          all_terminated_episodes=evaluation["all_arrived_episodes"])
        for agent in evaluation["agents"]:
            agent.update(mean_policy=[0.01, 0.59, 0.4], mean_policy_kl=0.02, mean_policy_tv=0.01, successes=4)
        with open(path, "w") as f:
            json.dump(evaluation, f)
        result = self.assertPlotSucceeds(run_dir)
        self.assertEqual(result.stderr, "")
        self.assertValidFigures(os.path.join(run_dir, "figures"), agents=1)
        run = loaded_run(run_dir)
        fig = imbue_plot.characterization_figure(run["evaluation"], run["summary"], "single", run["action_names"])
        ax = fig.axes[0]
        self.assertEqual([t.get_text() for t in ax.get_legend().get_texts()],
                         ["prior", "mean policy", "executed (argmax)"])
        self.assertIn("optimal", ax.get_title())
        self.assertIn("KL(prior||mean policy) 0.02", ax.get_title())
        imbue_plot.plt.close(fig)


# ---------------------------------------------------------------------------
# Runs of other environments: any actions, no cells to draw


class OtherEnvironmentTest(TempDirTestCase):
    def assertNoTrajectoriesFigure(self, run_dir, agents):
        result = self.assertPlotSucceeds(run_dir)
        # Portfolio runs, each advisor managing its own customer's portfolio: a wealth and an allocation panel each.
        self.assertEqual(check_figures.figure_problems(os.path.join(run_dir, "figures"), agents, trajectories=False,
                                                       portfolios=agents), [])
        # A note, not an error: one line, and no traceback.
        self.assertEqual(len(result.stderr.strip().splitlines()), 1, result.stderr)
        self.assertIn("note: no trajectories figure", result.stderr)
        self.assertNotIn("Traceback", result.stderr)
        self.assertIn("returns, characterization", result.stdout)
        self.assertNotIn("trajectories", result.stdout.split(":", 1)[1])
        return result

    def test_portfolio_run_gives_returns_and_characterization_only(self):
        run_dir = write_other_run(os.path.join(self.temp, "portfolio"), PORTFOLIO_EPISODES)
        result = self.assertNoTrajectoriesFigure(run_dir, agents=2)
        self.assertIn("portfolio", result.stderr)

    def test_portfolio_bars_carry_the_action_names(self):
        run_dir = write_other_run(os.path.join(self.temp, "portfolio"), PORTFOLIO_EPISODES)
        run = loaded_run(run_dir)
        self.assertEqual(run["action_names"], PORTFOLIO_ACTIONS)
        self.assertIn("not grid episodes", run["note"])
        fig = imbue_plot.characterization_figure(run["evaluation"], run["summary"], "portfolio", run["action_names"])
        cautious, anything = fig.axes[:2]
        self.assertEqual([t.get_text() for t in cautious.get_xticklabels()],
                         ["cash", "bonds", "equities", "property", "crypto\n(forbidden)"])
        self.assertEqual([t.get_text() for t in anything.get_xticklabels()], list(PORTFOLIO_ACTIONS))
        self.assertEqual([t.get_text() for t in cautious.get_legend().get_texts()],
                         ["prior", "mean policy", "executed (sample)"])
        # Three bars per action: prior, mean policy, executed frequency.
        self.assertEqual(len(cautious.patches), 3 * len(PORTFOLIO_ACTIONS))
        title = cautious.get_title()
        self.assertIn("prior [.3, .3, .2, .2, 0]", title)
        self.assertNotIn("turns", title)  # only the grid's actions are turns
        self.assertIn("forbidden actions: 1", title)  # crypto, once, in episode 1
        self.assertIn("success 67%", title)
        self.assertIn("KL(prior||mean policy) 0.105", title)
        self.assertIn("TV 0.1", title)
        self.assertNotIn("optimal", title)  # a grid figure
        self.assertIn("sample policy", fig._suptitle.get_text())
        self.assertIn("environment portfolio", fig._suptitle.get_text())
        imbue_plot.plt.close(fig)

    def test_without_success_or_mean_policy_the_title_says_less(self):
        agent = {"prior": CAUTIOUS, "action_frequencies": [0.2] * 5, "forbidden_actions": 3, "mean_policy": None}
        self.assertEqual(imbue_plot.characterization_title(0, agent, PORTFOLIO_ACTIONS),
                         "agent 0, prior [.3, .3, .2, .2, 0]\nforbidden actions: 3")

    def test_any_action_count_plots(self):
        for count in (2, 7, 16):
            with self.subTest(actions=count):
                actions = tuple(f"action {k}" for k in range(count))  # spaces: columns "action_0", ...
                run_dir = write_other_run(os.path.join(self.temp, f"run{count}"), uniform_run_episodes(count, 2),
                                          actions=actions)
                self.assertNoTrajectoriesFigure(run_dir, agents=2)
                self.assertEqual(loaded_run(run_dir)["action_names"], actions)

    def test_many_long_names_keep_the_panels_readable(self):
        actions = tuple(f"rebalance quarterly {k}" for k in range(16))
        run_dir = write_other_run(os.path.join(self.temp, "long"), uniform_run_episodes(16, 2), actions=actions)
        run = loaded_run(run_dir)
        layout = imbue_plot.characterization_layout(actions, run["evaluation"]["agents"])
        self.assertTrue(layout["turn_ticks"])
        self.assertTrue(layout["vertical_values"])
        self.assertFalse(layout["side_by_side"])  # two wide panels go one above the other
        self.assertNoTrajectoriesFigure(run_dir, agents=2)

    def test_action_names_from_metrics_when_the_json_files_lack_them(self):
        actions = ("up", "down", "hold", "flip")
        run_dir = write_other_run(os.path.join(self.temp, "unnamed"), uniform_run_episodes(4), actions=actions,
                                  names_in_json=False)
        run = loaded_run(run_dir)
        self.assertEqual(run["action_names"], actions)
        fig = imbue_plot.characterization_figure(run["evaluation"], run["summary"], "unnamed", run["action_names"])
        self.assertEqual([t.get_text() for t in fig.axes[0].get_xticklabels()], list(actions))
        imbue_plot.plt.close(fig)
        self.assertNoTrajectoriesFigure(run_dir, agents=1)

    def test_action_names_from_summary_when_evaluation_lacks_them(self):
        run_dir = write_other_run(os.path.join(self.temp, "portfolio"), PORTFOLIO_EPISODES, mean_columns=False)
        path = os.path.join(run_dir, "evaluation.json")
        with open(path) as f:
            evaluation = json.load(f)
        del evaluation["action_names"]
        with open(path, "w") as f:
            json.dump(evaluation, f)
        self.assertEqual(loaded_run(run_dir)["action_names"], PORTFOLIO_ACTIONS)

    def test_names_in_evaluation_come_before_the_metrics_columns(self):
        actions = ("buy-now", "sell all")  # their columns read "buy_now", "sell_all"
        run_dir = write_other_run(os.path.join(self.temp, "two"), uniform_run_episodes(2), actions=actions)
        self.assertEqual(loaded_run(run_dir)["action_names"], actions)
        with open(os.path.join(run_dir, "metrics.csv")) as f:
            self.assertIn("agent0_mean_buy_now,agent0_mean_sell_all", f.readline())

    def test_no_trajectories_file_is_needed(self):
        run_dir = write_other_run(os.path.join(self.temp, "portfolio"), PORTFOLIO_EPISODES)
        os.remove(os.path.join(run_dir, "trajectories.jsonl"))
        result = self.assertNoTrajectoriesFigure(run_dir, agents=2)
        self.assertIn("missing", result.stderr)


class SpreadTest(TempDirTestCase):
    def assertSpreadFigures(self, run_dir, panels):
        result = self.assertPlotSucceeds(run_dir)
        self.assertEqual(result.stderr, "")
        self.assertIn("trajectories, returns, characterization", result.stdout)
        self.assertEqual(check_figures.figure_problems(os.path.join(run_dir, "figures"), agents=3,
                                                       trajectory_panels=panels), [])
        return result

    def spread_figure(self, run_dir):
        run = loaded_run(run_dir)
        return imbue_plot.spread_trajectories_figure(run["episodes"], run["summary"], "spread", run["action_names"])

    def test_spread_run_gives_a_trajectories_figure(self):
        run_dir = write_spread_run(os.path.join(self.temp, "spread"), SPREAD_EPISODES)
        self.assertSpreadFigures(run_dir, panels=4)  # fewer episodes than panels: every one

    def test_many_episodes_give_six_panels_spread_over_the_file(self):
        run_dir = write_spread_run(os.path.join(self.temp, "spread"), spread_episodes(20))
        self.assertSpreadFigures(run_dir, panels=6)
        shown = imbue_plot.spread_panel_episodes(loaded_run(run_dir)["episodes"])
        self.assertEqual([e["episode"] for e in shown], [0, 4, 8, 11, 15, 19])

    def test_out_directory_and_episodes_file(self):
        run_dir = write_spread_run(os.path.join(self.temp, "spread"), SPREAD_EPISODES)
        episodes_file = os.path.join(self.temp, "paths.jsonl")
        os.rename(os.path.join(run_dir, "trajectories.jsonl"), episodes_file)
        out = os.path.join(self.temp, "figs")
        self.assertPlotSucceeds(run_dir, "--episodes-file", episodes_file, "--out", out)
        self.assertEqual(check_figures.figure_problems(out, agents=3, trajectory_panels=4), [])

    def test_panels_show_landmarks_paths_and_final_discs(self):
        run_dir = write_spread_run(os.path.join(self.temp, "spread"), SPREAD_EPISODES)
        fig = self.spread_figure(run_dir)
        panels = [ax for ax in fig.axes if (ax.get_gid() or "").startswith("panel-trajectories-")]
        self.assertEqual(len(panels), 4)
        for ax, episode in zip(panels, SPREAD_EPISODES):
            circles = [p for p in ax.patches if isinstance(p, imbue_plot.Circle)]
            radii = sorted(round(c.get_radius(), 6) for c in circles)
            self.assertEqual(radii, [0.05] * 3 + [0.15] * 3)  # three landmarks, three agents
            # Each agent's path, start included, in its colour, the same in every panel.
            paths = [line for line in ax.get_lines() if len(line.get_xdata()) > 1]
            self.assertEqual([line.get_color() for line in paths], list(imbue_plot.AGENT_COLOURS[:3]))
            for line, agent in zip(paths, episode["agents"]):
                self.assertEqual(len(line.get_xdata()), SPREAD_STEPS + 1)
                self.assertEqual((line.get_xdata()[0], line.get_ydata()[0]), tuple(agent["initial_position"]))
            self.assertEqual(ax.get_aspect(), 1.0)
        legend = [t.get_text() for t in fig.axes[-1].get_legend().get_texts()]
        self.assertEqual(legend[:3], ["agent 0, prior [.2, .2, .2, .2, .2]", "agent 1, prior [0, .25, .25, .25, .25]",
                                      "agent 2, prior [.2, .2, .2, .2, .2]"])
        imbue_plot.plt.close(fig)

    def test_title_gives_episode_return_and_final_distance(self):
        episode = imbue_plot.parse_episode(json.loads(json.dumps(SPREAD_EPISODES[1])), "test", 5)
        title = imbue_plot.spread_panel_title(episode)
        self.assertIn("episode 1", title)
        self.assertIn(f"return {3 * -0.5 * SPREAD_STEPS:.2f}", title)  # summed over the agents
        self.assertIn(f"{SPREAD_EPISODES[1]['final_landmark_distance']:.3f}", title)

    def test_final_distance_is_computed_where_the_file_lacks_it(self):
        raw = json.loads(json.dumps(SPREAD_EPISODES[2]))
        given = raw.pop("final_landmark_distance")
        del raw["final_occupied_landmarks"]
        episode = imbue_plot.parse_episode(raw, "test", 5)
        self.assertAlmostEqual(imbue_plot.final_landmark_distance(episode), given)
        self.assertNotIn("occupied", imbue_plot.spread_panel_title(episode))

    def test_limits_cover_paths_that_leave_the_start_box(self):
        episodes = [imbue_plot.parse_episode(json.loads(json.dumps(e)), "test", 5) for e in spread_episodes(5)]
        (x_low, x_high), (y_low, y_high) = imbue_plot.spread_limits(episodes)
        farthest = max(p[0] for e in episodes for a in e["agents"] for p in a["positions"])
        self.assertGreater(farthest, 1.0)  # episode 4's overshoot
        self.assertGreaterEqual(x_high, farthest + imbue_plot.SPREAD_AGENT_SIZE)
        self.assertLessEqual(x_low, -1.0)
        self.assertLessEqual(y_low, -1.0)
        self.assertGreaterEqual(y_high, 1.0)
        self.assertAlmostEqual(x_high - x_low, y_high - y_low)  # square, as the aspect is equal

    def test_no_trajectories_file_is_a_note(self):
        run_dir = write_spread_run(os.path.join(self.temp, "spread"), SPREAD_EPISODES)
        os.remove(os.path.join(run_dir, "trajectories.jsonl"))
        result = self.assertPlotSucceeds(run_dir)
        self.assertEqual(check_figures.figure_problems(os.path.join(run_dir, "figures"), 3, trajectories=False), [])
        self.assertEqual(len(result.stderr.strip().splitlines()), 1, result.stderr)
        self.assertIn("note: no trajectories figure", result.stderr)
        self.assertIn("missing", result.stderr)


# ---------------------------------------------------------------------------
# Bad inputs: exit 2, one message naming the file, no traceback


class BadInputTestCase(TempDirTestCase):
    def replace_file(self, name, text):
        with open(os.path.join(self.run_dir, name), "w") as f:
            f.write(text)

    def replace_line(self, name, line_index, text):
        path = os.path.join(self.run_dir, name)
        with open(path) as f:
            lines = f.read().splitlines()
        lines[line_index] = text
        self.replace_file(name, "\n".join(lines) + "\n")

    def assertBadInput(self, file_name, *fragments):
        result = run_plot(self.run_dir, timeout=BAD_INPUT_TIMEOUT)
        self.assertEqual(result.returncode, 2, f"stdout:\n{result.stdout}\nstderr:\n{result.stderr}")
        self.assertIn(file_name, result.stderr)
        for fragment in fragments:
            self.assertIn(fragment, result.stderr)
        self.assertNotIn("Traceback", result.stderr)
        self.assertEqual(len(result.stderr.strip().splitlines()), 1, result.stderr)

    def edit_json(self, name, edit):
        path = os.path.join(self.run_dir, name)
        with open(path) as f:
            obj = json.load(f)
        edit(obj)
        self.replace_file(name, json.dumps(obj))


class MalformedInputTest(BadInputTestCase):
    def setUp(self):
        super().setUp()
        self.run_dir = write_run(os.path.join(self.temp, "run"), SINGLE_EPISODES)

    def test_missing_run_directory(self):
        result = run_plot(os.path.join(self.temp, "no-such-run"))
        self.assertEqual(result.returncode, 2)
        self.assertIn("no-such-run", result.stderr)
        self.assertNotIn("Traceback", result.stderr)

    def test_missing_metrics(self):
        os.remove(os.path.join(self.run_dir, "metrics.csv"))
        self.assertBadInput("metrics.csv", "missing")

    def test_bad_metrics_header(self):
        self.replace_line("metrics.csv", 0, "iter,steps,return")
        self.assertBadInput("metrics.csv", "line 1", "header")

    def test_empty_metrics(self):
        self.replace_file("metrics.csv", "")
        self.assertBadInput("metrics.csv", "line 1")

    def test_metrics_row_with_text_for_a_number(self):
        self.replace_line("metrics.csv", 5, "5,1280,lots,,0.1,0.1" + ",1" * 6)
        self.assertBadInput("metrics.csv", "line 6", "train_return")

    def test_metrics_row_with_missing_fields(self):
        self.replace_line("metrics.csv", 3, "3,768,-10")
        self.assertBadInput("metrics.csv", "line 4")

    def test_missing_trajectories(self):
        os.remove(os.path.join(self.run_dir, "trajectories.jsonl"))
        self.assertBadInput("trajectories.jsonl", "missing")

    def test_trajectory_line_that_is_not_json(self):
        self.replace_line("trajectories.jsonl", 1, '{"episode": 1, "grid": [6, 6]')
        self.assertBadInput("trajectories.jsonl", "line 2", "not JSON")

    def test_trajectory_line_lacking_a_key(self):
        broken = json.loads(json.dumps(SINGLE_EPISODES[2]))
        del broken["agents"][0]["positions"]
        self.replace_line("trajectories.jsonl", 2, json.dumps(broken))
        self.assertBadInput("trajectories.jsonl", "line 3", "positions")

    def test_trajectory_with_a_bad_heading(self):
        broken = json.loads(json.dumps(SINGLE_EPISODES[0]))
        broken["agents"][0]["start_heading"] = 7
        self.replace_line("trajectories.jsonl", 0, json.dumps(broken))
        self.assertBadInput("trajectories.jsonl", "line 1", "start_heading")

    def test_empty_trajectories(self):
        self.replace_file("trajectories.jsonl", "\n")
        self.assertBadInput("trajectories.jsonl", "no episodes")

    def test_missing_evaluation(self):
        os.remove(os.path.join(self.run_dir, "evaluation.json"))
        self.assertBadInput("evaluation.json", "missing")

    def test_evaluation_that_is_not_json(self):
        self.replace_file("evaluation.json", "episodes: 5\n")
        self.assertBadInput("evaluation.json", "not JSON")

    def test_evaluation_with_wrong_shape(self):
        self.replace_file("evaluation.json", json.dumps({"episodes": 5, "agents": {"agent": 0}}))
        self.assertBadInput("evaluation.json", "agents")

    def test_evaluation_agent_with_short_frequencies(self):
        evaluation = evaluation_json(SINGLE_EPISODES)
        evaluation["agents"][0]["action_frequencies"] = [0.5, 0.5]
        self.replace_file("evaluation.json", json.dumps(evaluation))
        self.assertBadInput("evaluation.json", "action_frequencies")

    def test_evaluation_of_another_run(self):
        self.replace_file("evaluation.json", json.dumps(evaluation_json(DUAL_EPISODES)))
        self.assertBadInput("evaluation.json", "trajectories.jsonl")

    def test_summary_that_is_not_json(self):
        self.replace_file("summary.json", "{")
        self.assertBadInput("summary.json")

    def test_grid_episodes_of_a_run_with_other_actions(self):
        self.edit_json("evaluation.json", lambda e: e.update(action_names=["a", "b", "c", "d"]))
        self.assertBadInput("metrics.csv", "3 agent0_mean_* columns", "4 actions")

    def test_grid_episodes_with_four_action_names(self):
        self.replace_file("metrics.csv", metrics_csv(1, mean_columns=False))
        self.edit_json("evaluation.json", lambda e: e.update(action_names=["a", "b", "c", "d"]))
        self.edit_json("evaluation.json", lambda e: [a.update(prior=[0, 0.5, 0.5, 0], action_frequencies=[0.25] * 4)
                                                     for a in e["agents"]])
        self.assertBadInput("trajectories.jsonl", "line 1", "grid")


class MalformedOtherRunTest(BadInputTestCase):
    def setUp(self):
        super().setUp()
        self.run_dir = write_other_run(os.path.join(self.temp, "run"), PORTFOLIO_EPISODES)

    def test_evaluation_and_summary_name_different_actions(self):
        self.edit_json("summary.json", lambda s: s.update(action_names=["cash", "bonds", "gold", "property", "crypto"]))
        self.assertBadInput("evaluation.json", "summary.json", "same run")

    def test_evaluation_and_summary_name_different_environments(self):
        self.edit_json("summary.json", lambda s: s.update(env="grid"))
        self.assertBadInput("evaluation.json", "summary.json", "same run")

    def test_metrics_with_another_action_count(self):
        self.replace_file("metrics.csv", metrics_csv(2, actions=("a", "b", "c")))
        self.assertBadInput("metrics.csv", "line 1", "5 actions")

    def test_action_names_that_are_not_names(self):
        self.edit_json("evaluation.json", lambda e: e.update(action_names=["cash", 2, "equities", "property", "x"]))
        self.assertBadInput("evaluation.json", "action_names[1]")

    def test_action_beyond_the_last(self):
        broken = json.loads(json.dumps(PORTFOLIO_EPISODES[1]))
        broken["agents"][1]["actions"][2] = 5
        self.replace_line("trajectories.jsonl", 1, json.dumps(broken))
        self.assertBadInput("trajectories.jsonl", "line 2", "actions[2]", "[0, 4]")

    def test_mean_policy_of_the_wrong_length(self):
        self.edit_json("evaluation.json", lambda e: e["agents"][1].update(mean_policy=[0.5, 0.5, 0.0]))
        self.assertBadInput("evaluation.json", "agents[1].mean_policy", "5 entries", "cash, bonds")

    def test_trajectory_lacking_its_return(self):
        broken = json.loads(json.dumps(PORTFOLIO_EPISODES[0]))
        del broken["agents"][0]["return"]
        self.replace_line("trajectories.jsonl", 0, json.dumps(broken))
        self.assertBadInput("trajectories.jsonl", "line 1", "return")

    def test_grid_and_other_episodes_mixed(self):
        self.replace_line("trajectories.jsonl", 2, json.dumps(dict(PORTFOLIO_EPISODES[2], grid=[6, 6])))
        self.assertBadInput("trajectories.jsonl", "line 3", "grid")


class MalformedSpreadRunTest(BadInputTestCase):
    def setUp(self):
        super().setUp()
        self.run_dir = write_spread_run(os.path.join(self.temp, "run"), SPREAD_EPISODES)

    def replace_episode(self, index, edit):
        broken = json.loads(json.dumps(SPREAD_EPISODES[index]))
        edit(broken)
        self.replace_line("trajectories.jsonl", index, json.dumps(broken))

    def test_fewer_positions_than_steps(self):
        self.replace_episode(1, lambda e: e["agents"][2]["positions"].pop())
        self.assertBadInput("trajectories.jsonl", "line 2", "agents[2].positions", "24 positions", "25 steps")

    def test_more_positions_than_steps(self):
        self.replace_episode(0, lambda e: e.update(steps=20))
        self.assertBadInput("trajectories.jsonl", "line 1", "agents[0].positions", "25 positions", "20 steps")

    def test_missing_landmarks(self):
        self.replace_episode(0, lambda e: e.pop("landmarks"))
        self.assertBadInput("trajectories.jsonl", "line 1", "missing key 'landmarks'")

    def test_landmark_that_is_not_a_point(self):
        self.replace_episode(3, lambda e: e["landmarks"].__setitem__(1, [0.5]))
        self.assertBadInput("trajectories.jsonl", "line 4", "landmarks[1]", "2 entries")

    def test_position_that_is_not_a_number(self):
        self.replace_episode(2, lambda e: e["agents"][0]["positions"][3].__setitem__(0, None))
        self.assertBadInput("trajectories.jsonl", "line 3", "agents[0].positions[3][0]")

    def test_missing_initial_position(self):
        self.replace_episode(1, lambda e: e["agents"][1].pop("initial_position"))
        self.assertBadInput("trajectories.jsonl", "line 2", "agents[1]", "initial_position")

    def test_spread_and_other_episodes_mixed(self):
        self.replace_episode(2, lambda e: e.pop("env"))
        self.assertBadInput("trajectories.jsonl", "line 3", "spread", "same run")

    def test_spread_episodes_of_another_environment_s_run(self):
        self.edit_json("evaluation.json", lambda e: e.update(env="portfolio"))
        self.edit_json("summary.json", lambda s: s.update(env="portfolio"))
        self.assertBadInput("trajectories.jsonl", "evaluation.json", "same run")


# ---------------------------------------------------------------------------
# Hostile inputs: what no imbue run writes, but a file can hold. Each is refused before any drawing, with one
# message naming the file, exit 2, and no traceback, whatever the value's size or depth.

DEEP = 100000  # far deeper than Python's recursion limit
LONG_INTEGER = "9" * 5000  # longer than Python's int-string conversion limit (4300 digits)


def nested_list(depth):
    return "[" * depth + "]" * depth


class HostileGridInputTest(BadInputTestCase):
    def setUp(self):
        super().setUp()
        self.run_dir = write_run(os.path.join(self.temp, "run"), SINGLE_EPISODES)

    def replace_episode(self, index, edit):
        broken = json.loads(json.dumps(SINGLE_EPISODES[index]))
        edit(broken)
        self.replace_line("trajectories.jsonl", index, json.dumps(broken))

    def replace_evaluation(self, edit):
        evaluation = evaluation_json(SINGLE_EPISODES)
        edit(evaluation)
        self.replace_file("evaluation.json", json.dumps(evaluation))

    def test_deeply_nested_trajectory_line(self):
        self.replace_line("trajectories.jsonl", 1, nested_list(DEEP))
        self.assertBadInput("trajectories.jsonl", "line 2", "nested")

    def test_deeply_nested_value_in_a_trajectory(self):
        line = json.dumps(SINGLE_EPISODES[0]).replace('"episode": 0', '"episode": ' + nested_list(DEEP), 1)
        self.replace_line("trajectories.jsonl", 0, line)
        self.assertBadInput("trajectories.jsonl", "line 1", "nested")

    def test_deeply_nested_evaluation(self):
        self.replace_file("evaluation.json", '{"episodes": ' + nested_list(DEEP) + "}")
        self.assertBadInput("evaluation.json", "nested")

    def test_deeply_nested_summary(self):
        self.replace_file("summary.json", nested_list(DEEP))
        self.assertBadInput("summary.json", "nested")

    def test_nested_just_below_the_parser_limit(self):
        # Parsed, but a message that printed the value whole would recurse again.
        self.replace_evaluation(lambda e: e.update(episodes=json.loads(nested_list(500))))
        self.assertBadInput("evaluation.json", "episodes")

    def test_integer_too_long_in_a_trajectory(self):
        line = json.dumps(SINGLE_EPISODES[2]).replace('"episode": 2', '"episode": ' + LONG_INTEGER, 1)
        self.replace_line("trajectories.jsonl", 2, line)
        self.assertBadInput("trajectories.jsonl", "line 3", "4300")

    def test_integer_too_long_in_the_evaluation(self):
        self.replace_file("evaluation.json", '{"episodes": ' + LONG_INTEGER + ', "agents": []}')
        self.assertBadInput("evaluation.json", "4300")

    def test_integer_too_long_in_the_summary(self):
        self.replace_file("summary.json", '{"seed": ' + LONG_INTEGER + "}")
        self.assertBadInput("summary.json", "4300")

    def test_integer_beyond_any_float(self):
        self.replace_evaluation(lambda e: e["agents"][0].update(mean_policy_kl=10 ** 400))
        self.assertBadInput("evaluation.json", "agents[0].mean_policy_kl", "finite")

    def test_grid_larger_than_imbue_allows(self):
        for grid in ([100000, 2], [2, 1025], [1, 6], [10 ** 20, 10 ** 20]):
            with self.subTest(grid=grid):
                self.replace_episode(0, lambda e: e.update(grid=grid))
                self.assertBadInput("trajectories.jsonl", "line 1", "grid", "[2, 1024]")

    def test_cells_outside_the_grid(self):
        for key, cell in (("start", [6, 0]), ("destination", [0, -1]), ("positions", [10 ** 20, 0]),
                          ("positions", [1e20, 0])):
            with self.subTest(key=key, cell=cell):
                def edit(e):
                    if key == "positions":
                        e["agents"][0]["positions"][1] = cell
                    else:
                        e["agents"][0][key] = cell
                self.replace_episode(1, edit)
                self.assertBadInput("trajectories.jsonl", "line 2", key)

    def test_heading_outside_the_four(self):
        self.replace_episode(0, lambda e: e["agents"][0]["headings"].__setitem__(2, 4))
        self.assertBadInput("trajectories.jsonl", "line 1", "headings[2]", "[0, 3]")

    def test_more_steps_than_imbue_runs(self):
        self.replace_episode(0, lambda e: e.update(steps=1000001))
        self.assertBadInput("trajectories.jsonl", "line 1", "steps", "1000000")

    def test_episode_number_beyond_any_evaluation(self):
        self.replace_episode(0, lambda e: e.update(episode=10 ** 30))
        self.assertBadInput("trajectories.jsonl", "line 1", "episode")

    def test_non_finite_numbers(self):
        for text in ("NaN", "Infinity", "-Infinity", "1e999"):
            with self.subTest(number=text):
                line = json.dumps(dict(SINGLE_EPISODES[0], agents=[dict(SINGLE_EPISODES[0]["agents"][0],
                                                                        prior="PRIOR")]))
                self.replace_line("trajectories.jsonl", 0, line.replace('"PRIOR"', f"[{text}, 0.5, 0.5]"))
                self.assertBadInput("trajectories.jsonl", "line 1", "prior[0]", "finite")

    def test_probability_outside_zero_to_one(self):
        for key, values in (("prior", [-0.5, 1.0, 0.5]), ("action_frequencies", [0.0, 1.5, 0.0])):
            with self.subTest(key=key):
                self.replace_evaluation(lambda e: e["agents"][0].update(**{key: values}))
                self.assertBadInput("evaluation.json", f"agents[0].{key}", "[0, 1]")

    def test_rate_outside_zero_to_one(self):
        self.replace_evaluation(lambda e: e["agents"][0].update(success_rate=3.0))
        self.assertBadInput("evaluation.json", "agents[0].success_rate", "[0, 1]")

    def test_true_is_not_a_count(self):
        self.replace_evaluation(lambda e: e["agents"][0].update(forbidden_actions=True))
        self.assertBadInput("evaluation.json", "agents[0].forbidden_actions", "integer")

    def test_more_agents_than_imbue_allows(self):
        self.replace_evaluation(lambda e: e.update(agents=e["agents"] * 1025))
        self.assertBadInput("evaluation.json", "agents", "1024")

    def test_more_actions_than_imbue_allows(self):
        self.replace_evaluation(lambda e: e.update(action_names=[f"a{k}" for k in range(17)]))
        self.assertBadInput("evaluation.json", "action_names", "16")

    def test_seed_beyond_64_bits(self):
        self.replace_evaluation(lambda e: e.update(seed=2 ** 64))
        self.assertBadInput("evaluation.json", "seed")

    def test_strings_too_long_to_show(self):
        huge = "x" * 1000000
        for name, edit in (("summary.json", lambda: self.edit_json("summary.json", lambda s: s.update(name=huge))),
                           ("evaluation.json", lambda: self.replace_evaluation(lambda e: e.update(policy=huge))),
                           ("evaluation.json", lambda: self.replace_evaluation(
                               lambda e: e.update(action_names=["left", huge, "right"])))):
            with self.subTest(file=name):
                self.run_dir = write_run(os.path.join(self.temp, f"run-{len(os.listdir(self.temp))}"),
                                         SINGLE_EPISODES)
                edit()
                result = run_plot(self.run_dir, timeout=BAD_INPUT_TIMEOUT)
                self.assertBadInput(name, "characters")
                self.assertLess(len(result.stderr), 1000)  # the message does not repeat the string

    def test_names_that_cannot_be_printed(self):
        self.replace_evaluation(lambda e: e.update(action_names=["left", "\ud800", "right"]))
        self.assertBadInput("evaluation.json", "action_names[1]")

    def test_summary_name_that_is_not_a_string(self):
        self.edit_json("summary.json", lambda s: s.update(name=list(range(100000))))
        self.assertBadInput("summary.json", "name")

    def test_metrics_field_beyond_the_csv_limit(self):
        self.replace_line("metrics.csv", 2, "2,512," + "1" * 200000 + ",,0.1,0.1" + ",1" * 6)
        self.assertBadInput("metrics.csv", "line 3")

    def test_metrics_returns_that_are_not_finite(self):
        for text in ("inf", "nan", "-1e999"):
            with self.subTest(number=text):
                self.replace_line("metrics.csv", 4, f"4,1024,{text},,0.1,0.1" + ",1" * 6)
                self.assertBadInput("metrics.csv", "line 5", "train_return")

    def test_metrics_iteration_beyond_any_run(self):
        for text in (LONG_INTEGER, "100000001", "-1"):
            with self.subTest(iteration=text[:12]):
                self.replace_line("metrics.csv", 4, f"{text},1024,-1,,0.1,0.1" + ",1" * 6)
                self.assertBadInput("metrics.csv", "line 5", "iteration")

    def test_metrics_with_absurdly_many_columns(self):
        header = ",".join(imbue_plot.METRICS_BASE_COLUMNS) + "".join(f",extra{k}" for k in range(100000))
        self.replace_file("metrics.csv", header + "\n")
        result = run_plot(self.run_dir, timeout=BAD_INPUT_TIMEOUT)
        self.assertBadInput("metrics.csv", "line 1", "columns")
        self.assertLess(len(result.stderr), 1000)

    def test_metrics_with_a_nul_byte(self):
        self.replace_line("metrics.csv", 2, "2,512,\0,,0.1,0.1" + ",1" * 6)
        self.assertBadInput("metrics.csv", "line 3")


class HostileSpreadInputTest(BadInputTestCase):
    def setUp(self):
        super().setUp()
        self.run_dir = write_spread_run(os.path.join(self.temp, "run"), SPREAD_EPISODES)

    def replace_episode(self, index, edit):
        broken = json.loads(json.dumps(SPREAD_EPISODES[index]))
        edit(broken)
        self.replace_line("trajectories.jsonl", index, json.dumps(broken))

    def test_position_far_off_the_plane(self):
        for value in (1e20, 10 ** 20, -1e300):
            with self.subTest(value=value):
                self.replace_episode(0, lambda e: e["agents"][1]["positions"][4].__setitem__(1, value))
                self.assertBadInput("trajectories.jsonl", "line 1", "agents[1].positions[4][1]")

    def test_landmark_far_off_the_plane(self):
        self.replace_episode(2, lambda e: e["landmarks"][0].__setitem__(0, 1e20))
        self.assertBadInput("trajectories.jsonl", "line 3", "landmarks[0][0]")

    def test_more_steps_than_spread_runs(self):
        self.replace_episode(0, lambda e: e.update(steps=10001))
        self.assertBadInput("trajectories.jsonl", "line 1", "steps", "10000")

    def test_more_landmarks_than_agents_allowed(self):
        self.replace_episode(0, lambda e: e.update(landmarks=[[0.0, 0.0]] * 1025))
        self.assertBadInput("trajectories.jsonl", "line 1", "landmarks", "1024")

    def test_distance_that_is_not_finite(self):
        self.replace_episode(0, lambda e: e.update(final_landmark_distance=float("inf")))
        self.assertBadInput("trajectories.jsonl", "line 1", "final_landmark_distance")


class LargestLegalInputTest(TempDirTestCase):
    """What imbue can write at its limits still draws: bounded figures, not one artist per cell or step."""

    def test_largest_grid_with_long_paths(self):
        side = 1024
        episodes = [largest_grid_episode(n, side, steps=20000) for n in range(3)]
        run_dir = os.path.join(self.temp, "large")
        write_run(run_dir, SINGLE_EPISODES)
        with open(os.path.join(run_dir, "trajectories.jsonl"), "w") as f:
            f.write("".join(json.dumps(e) + "\n" for e in episodes))
        result = run_plot(run_dir, timeout=120)
        self.assertEqual(result.returncode, 0, result.stderr)
        self.assertEqual(check_figures.figure_problems(os.path.join(run_dir, "figures"), 1), [])

    def test_large_grid_panel_has_bounded_artists(self):
        side = 1024
        episode = imbue_plot.parse_episode(json.loads(json.dumps(largest_grid_episode(0, side, steps=20000))), "test")
        fig, ax = imbue_plot.plt.subplots()
        imbue_plot.draw_episode(ax, episode)
        self.assertLess(len(ax.get_children()), 200)
        self.assertLessEqual(len(ax.get_xticks()), 30)
        imbue_plot.plt.close(fig)


    def test_many_agents_give_a_drawable_characterization(self):
        # One panel per agent for 1024 agents would be an image too wide for matplotlib to render.
        evaluation = imbue_plot.parse_evaluation(dict(evaluation_json(SINGLE_EPISODES),
                                                      agents=evaluation_json(SINGLE_EPISODES)["agents"] * 1024),
                                                 "evaluation.json")
        fig = imbue_plot.characterization_figure(evaluation, {}, "many")
        panels = [ax for ax in fig.axes if (ax.get_gid() or "").startswith("panel-characterization-")]
        self.assertEqual(len(panels), imbue_plot.MAX_CHARACTERIZATION_PANELS)
        self.assertIn("agents 0 to 15 of 1024", fig._suptitle.get_text())
        self.assertLess(fig.get_figwidth() * 150, 2 ** 16)
        self.assertLess(fig.get_figheight() * 150, 2 ** 16)
        imbue_plot.plt.close(fig)


def largest_grid_episode(number, side, steps):
    """One agent sweeping rows of a side x side grid, boustrophedon: every step a new cell, so every move distinct."""
    positions, headings, x, y, heading, actions = [], [], 0, 0, 1, []
    for _ in range(steps):
        if (heading == 1 and x == side - 1) or (heading == 3 and x == 0):
            turn = L if heading == 1 else R
            heading = (heading + (-1 if turn == L else 1)) % 4  # north, then the next row
            y += 1
            actions.append(turn)
            positions.append([x, y])
            headings.append(heading)
            turn = L if x == side - 1 else R
            heading = 3 if x == side - 1 else 1
            actions.append(turn)
            x += -1 if heading == 3 else 1
            positions.append([x, y])
            headings.append(heading)
            continue
        x += 1 if heading == 1 else -1
        actions.append(S)
        positions.append([x, y])
        headings.append(heading)
    actions, positions, headings = actions[:steps], positions[:steps], headings[:steps]
    return {"episode": number, "grid": [side, side], "steps": steps, "terminated": False,
            "agents": [{"prior": RIGHT_TURNS, "start": [0, 0], "start_heading": 1, "destination": [side - 1, side - 1],
                        "actions": actions, "positions": positions, "headings": headings, "arrived": False,
                        "return": -float(steps)}]}


# ---------------------------------------------------------------------------
# Portfolio runs: the wealth and allocation figures, from each agent's finance report in evaluation.json

# Two real runs (data/portfolio/README.md): three advisors of a customer each, and a household of two advisors.
PORTFOLIO_SAMPLES = os.path.join(TESTS_DIR, "data", "portfolio")
SAMPLE_RUNS = {"advisors": {"agents": 3, "portfolios": 3}, "household": {"agents": 2, "portfolios": 1}}


def copy_sample(name, temp):
    run_dir = os.path.join(temp, name)
    shutil.copytree(os.path.join(PORTFOLIO_SAMPLES, name), run_dir)
    return run_dir


def sample_evaluation(name):
    with open(os.path.join(PORTFOLIO_SAMPLES, name, "evaluation.json")) as f:
        return json.load(f)


def panels_of(fig, figure):
    return [ax for ax in fig.axes if (ax.get_gid() or "").startswith(f"panel-{figure}-")]


def plot_in_process(*args):
    """(exit code, stderr) of the script's main, run here: as the command line, without starting Python."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = imbue_plot.main(list(args))
    return code, err.getvalue()


def portfolio_evaluation(agents, actions, horizon, mode="advisors", episodes=3):
    """evaluation.json of a portfolio run of `agents` advisors with uniform priors over `actions`: each its own
    customer's, or (household) all one customer's."""
    prior = [1 / len(actions)] * len(actions)
    evaluation = other_evaluation_json(
        [other_episode(n, [(prior, [k % len(actions) for k in range(4)], True)] * agents) for n in range(2)],
        actions, env="other")
    evaluation["env"] = "portfolio"
    household = finance_report(0, range(agents), [prior] * agents, actions, horizon, episodes, "household")
    for i, agent in enumerate(evaluation["agents"]):
        agent["finance"] = (household if mode == "household" else
                            finance_report(i, [i], [prior], actions, horizon, episodes, f"customer {i}"))
    return evaluation


def parsed_finance(evaluation):
    actions = tuple(evaluation["action_names"])
    return imbue_plot.parse_finance(evaluation, "evaluation.json", actions,
                                    imbue_plot.parse_evaluation(evaluation, "evaluation.json", actions))


class PortfolioFiguresTest(TempDirTestCase):
    def test_sample_runs_draw_wealth_and_allocation(self):
        for name, run in SAMPLE_RUNS.items():
            with self.subTest(run=name):
                run_dir = copy_sample(name, self.temp)
                result = self.assertPlotSucceeds(run_dir)
                self.assertIn("returns, characterization, wealth, allocation (.png, .svg)", result.stdout)
                # Only the note that a portfolio's episodes have no paths to draw.
                self.assertEqual(len(result.stderr.strip().splitlines()), 1, result.stderr)
                self.assertIn("note: no trajectories figure", result.stderr)
                figures = os.path.join(run_dir, "figures")
                self.assertEqual(check_figures.figure_problems(figures, run["agents"], trajectories=False,
                                                               portfolios=run["portfolios"]), [])
                for figure in ("wealth", "allocation"):
                    for extension in ("png", "svg"):
                        self.assertGreater(os.path.getsize(os.path.join(figures, f"{figure}.{extension}")), 20000)

    def test_wealth_panels_show_the_fan_the_baselines_and_the_goal(self):
        run = loaded_run(copy_sample("advisors", self.temp))
        finance = sample_evaluation("advisors")["agents"][0]["finance"]
        fig = imbue_plot.wealth_figure(run["finance"], run["evaluation"], run["summary"], "advisors")
        panels = panels_of(fig, "wealth")
        self.assertEqual(len(panels), 3)
        ax = panels[0]
        self.assertEqual(ax.get_title(), "\u201csecurity seeker\u201d (agent 0)\ngoal 180k, risk aversion 3")
        self.assertIn("\u201cadventurer\u201d (agent 1)", panels[1].get_title())
        self.assertEqual(len(ax.collections), 2)  # the 5-95 and 25-75 bands
        median, *baselines, goal = ax.get_lines()
        self.assertEqual(list(median.get_ydata()), [row[2] for row in finance["wealth_percentiles"]["strategies"]
                                                    ["advisor"]])
        self.assertEqual(len(median.get_xdata()), 121)  # months 0 to 120
        self.assertEqual(len(baselines), 3)
        self.assertEqual(list(goal.get_ydata()), [180000.0, 180000.0])
        legend = [t.get_text() for t in ax.get_legend().get_texts()]
        self.assertEqual(legend[0], "advisor, median (goal reached 52%, CE wealth 145k)")
        self.assertIn("fixed mix at the prior, median (goal reached 45%, CE wealth 143k)", legend)
        self.assertIn("all cash, median (goal reached 0%, CE wealth 119k)", legend)
        self.assertEqual(legend[-1], "goal 180k")
        self.assertEqual(ax.yaxis.get_major_formatter()(250000, 0), "250k")
        self.assertIn("200 episodes", fig._suptitle.get_text())
        imbue_plot.plt.close(fig)

    def test_household_is_one_allocation_panel_with_both_priors(self):
        run = loaded_run(copy_sample("household", self.temp))
        self.assertEqual(len(run["finance"]), 1)
        fig = imbue_plot.allocation_figure(run["finance"], run["evaluation"], run["summary"], "household",
                                           run["action_names"])
        (ax,) = panels_of(fig, "allocation")
        self.assertIn("\u201chousehold\u201d (agents 0 and 1, sharing one portfolio)", ax.get_title(loc="left"))
        colours = imbue_plot.asset_colours(5)
        self.assertEqual([tuple(c.get_facecolor()[0][:3]) for c in ax.collections], [tuple(c) for c in colours])
        (priors,) = [a for a in fig.axes if a.get_gid() == "priors-allocation-1"]
        self.assertEqual([t.get_text() for t in priors.get_xticklabels()], ["agent 0\nprior", "agent 1\nprior",
                                                                          "mean\nprior"])
        # One bar per prior, stacked class by class: agent 0's is every third patch.
        self.assertEqual([round(p.get_height(), 9) for p in priors.patches[0::3]], [0.1, 0.4, 0.2, 0.3, 0.0])
        self.assertEqual([round(p.get_height(), 9) for p in priors.patches[2::3]], [0.05, 0.25, 0.35, 0.25, 0.1])
        self.assertEqual([t.get_text() for t in fig.legends[0].get_texts()],
                         ["cash", "bonds", "equities", "property", "crypto"])
        imbue_plot.plt.close(fig)

    def test_stacked_weights_are_the_mean_weights(self):
        run = loaded_run(copy_sample("advisors", self.temp))
        weights = sample_evaluation("advisors")["agents"][1]["finance"]["mean_weights_by_month"]
        self.assertGreater(weights[-1][4], 0)  # some crypto at the end: the last band is not empty
        fig = imbue_plot.allocation_figure(run["finance"], run["evaluation"], run["summary"], "advisors",
                                           run["action_names"])
        bands = panels_of(fig, "allocation")[1].collections

        def upper_edge(band):
            """The band's top at each month: the most of its outline's points there."""
            points = band.get_paths()[0].vertices
            return [max(y for x, y in points if x == month) for month in range(len(weights))]

        # The first class's band rises to its weight; the last class's to the sum of all, 1.
        self.assertEqual([round(y, 12) for y in upper_edge(bands[0])], [round(w[0], 12) for w in weights])
        self.assertTrue(all(abs(y - 1) < 1e-9 for y in upper_edge(bands[-1])))
        self.assertEqual(len(bands), 5)
        imbue_plot.plt.close(fig)

    def test_other_runs_have_no_finance_figures(self):
        grid = write_run(os.path.join(self.temp, "grid"), SINGLE_EPISODES)
        spread = write_spread_run(os.path.join(self.temp, "spread"), SPREAD_EPISODES)
        for run_dir in (grid, spread):
            self.assertIsNone(loaded_run(run_dir)["finance"])
        # Even with finance reports in the file: only a portfolio run's are read.
        evaluation = os.path.join(grid, "evaluation.json")
        with open(evaluation) as f:
            obj = json.load(f)
        obj["agents"][0]["finance"] = "not a report"
        with open(evaluation, "w") as f:
            json.dump(obj, f)
        self.assertIsNone(loaded_run(grid)["finance"])

    def test_no_episode_evaluated_gives_panels_that_say_so(self):
        finance = parsed_finance(portfolio_evaluation(2, PORTFOLIO_ACTIONS, 12, episodes=0))
        self.assertEqual(len(finance[0]["wealth_percentiles"]["advisor"]), 0)
        self.assertEqual(len(finance[0]["mean_weights_by_month"]), 0)
        for fig, note in ((imbue_plot.wealth_figure(finance, {"episodes": 0}, {}, "none"), "no episode evaluated"),
                          (imbue_plot.allocation_figure(finance, {"episodes": 0}, {}, "none", PORTFOLIO_ACTIONS),
                           "no month in which an evaluated")):
            self.assertEqual(len([ax for ax in fig.axes if (ax.get_gid() or "").startswith("panel-")]), 2)
            self.assertIn(note, " ".join(t.get_text() for ax in fig.axes for t in ax.texts))
            imbue_plot.plt.close(fig)

    def test_a_large_household_names_its_first_agents(self):
        finance = parsed_finance(portfolio_evaluation(40, PORTFOLIO_ACTIONS, 24, mode="household"))
        self.assertEqual(len(finance), 1)
        self.assertEqual(finance[0]["agents"], list(range(40)))
        self.assertIn("agents 0, 1, 2, 3 and 36 more, sharing one portfolio",
                      imbue_plot.portfolio_title(finance[0], 80))
        self.assertEqual([label for label, _ in imbue_plot.prior_bars(finance[0])],
                         ["agent 0\nprior", "agent 1\nprior", "agent 2\nprior", "agent 3\nprior", "mean\nprior"])

    def test_names_with_dollar_signs_are_drawn_as_written(self):
        # Customers' names are any text of the config: "$...$" must not be taken for a formula (which fails).
        evaluation = portfolio_evaluation(1, PORTFOLIO_ACTIONS, 12)
        evaluation["agents"][0]["finance"]["customer"] = r"$\frac$ trust"
        finance = parsed_finance(evaluation)
        for fig in (imbue_plot.wealth_figure(finance, {"episodes": 3}, {}, "dollars"),
                    imbue_plot.allocation_figure(finance, {"episodes": 3}, {}, "dollars", PORTFOLIO_ACTIONS)):
            fig.savefig(io.BytesIO(), format="png")
            imbue_plot.plt.close(fig)

    def test_money_labels(self):
        cases = {0: "0", 950: "950", 150000: "150k", 2.5e6: "2.5M", 3e9: "3bn", 1e15: "1000tn"}
        for value, text in cases.items():
            self.assertEqual(imbue_plot.format_money(value), text)
        self.assertEqual(imbue_plot.format_money(144621.9, 3), "145k")


def finances(edit):
    """An edit of every agent's finance report (a household's agents share one, and must agree)."""
    return lambda e: [edit(a["finance"]) for a in e["agents"]]


def first_finance(edit):
    return lambda e: edit(e["agents"][0]["finance"])


def fan_of(key):
    return lambda f: f["wealth_percentiles"]["strategies"][key]


def set_at(getter, index, value):
    return lambda f: getter(f).__setitem__(index, value)


def set_cell(getter, row, column, value):
    return lambda f: getter(f)[row].__setitem__(column, value)


advisor_fan = fan_of("advisor")


def weights_of(f):
    return f["mean_weights_by_month"]


def shorten_horizon(f, horizon):
    f["horizon_months"] = horizon
    for key, rows in f["wealth_percentiles"]["strategies"].items():
        del rows[horizon + 1:]
    del f["mean_weights_by_month"][horizon + 1:]


def too_many_classes(e):
    e["action_names"] = [f"class {k}" for k in range(17)]


# (what is damaged, which sample, the edit, what the message must name)
DAMAGED_FINANCE = [
    ("no finance", "advisors", lambda e: e["agents"][1].pop("finance"), ["agents[1]", "missing key 'finance'"]),
    ("finance not an object", "advisors", lambda e: e["agents"][0].update(finance=[1, 2]),
     ["agents[0].finance", "expected a JSON object"]),
    ("no goal", "advisors", first_finance(lambda f: f.pop("goal")), ["agents[0].finance", "missing key 'goal'"]),
    ("no mean weights", "household", finances(lambda f: f.pop("mean_weights_by_month")),
     ["agents[0].finance", "'mean_weights_by_month'"]),
    ("no advisor strategy", "advisors", first_finance(lambda f: f["strategies"].pop("advisor")),
     ["agents[0].finance.strategies", "missing key 'advisor'"]),
    ("no strategy figure", "advisors", first_finance(lambda f: f["strategies"]["all_cash"].pop("goal_reached")),
     ["finance.strategies.all_cash", "'goal_reached'"]),
    ("no fixed-mix weights", "advisors", first_finance(lambda f: f["strategies"]["all_cash"].pop("weights")),
     ["finance.strategies.all_cash", "'weights'"]),
    ("no fan for a strategy", "advisors", first_finance(lambda f: f["wealth_percentiles"]["strategies"].pop("all_cash")),
     ["finance.wealth_percentiles.strategies", "lacks 'all_cash'"]),
    ("goal as text", "advisors", first_finance(lambda f: f.update(goal="180000")),
     ["agents[0].finance.goal", "expected a number"]),
    ("goal of 0", "advisors", first_finance(lambda f: f.update(goal=0)), ["finance.goal", "above 0"]),
    ("risk aversion beyond imbue's", "advisors", first_finance(lambda f: f.update(risk_aversion=25)),
     ["finance.risk_aversion", "[0, 20]"]),
    ("horizon beyond imbue's", "advisors", first_finance(lambda f: f.update(horizon_months=1201)),
     ["finance.horizon_months", "1200"]),
    ("a month short", "advisors", first_finance(lambda f: advisor_fan(f).pop()),
     ["strategies.advisor", "120 months, expected 121"]),
    ("a month too many", "advisors", first_finance(lambda f: advisor_fan(f).append(advisor_fan(f)[-1])),
     ["strategies.advisor", "122 entries", "at most 121"]),
    ("thousands of months", "advisors", first_finance(lambda f: advisor_fan(f).extend([[1.0] * 5] * 5000)),
     ["strategies.advisor", "at most 121"]),
    ("a fan row of four", "advisors", first_finance(lambda f: fan_of("all_cash")(f)[7].pop()),
     ["strategies.all_cash[7]", "expected 5 entries, found 4"]),
    ("NaN wealth", "advisors", first_finance(set_cell(advisor_fan, 30, 2, float("nan"))),
     ["strategies.advisor[30][2]", "finite"]),
    ("infinite wealth", "household", finances(set_cell(fan_of("fixed_mix_at_prior"), 3, 4, float("inf"))),
     ["strategies.fixed_mix_at_prior[3][4]", "finite"]),
    ("negative wealth", "advisors", first_finance(set_cell(advisor_fan, 10, 0, -5.0)),
     ["strategies.advisor[10][0]", "amount of money", "-5"]),
    ("wealth beyond any amount", "advisors", first_finance(set_cell(advisor_fan, 10, 4, 1e120)),
     ["strategies.advisor[10][4]", "amount of money"]),
    ("an integer too large for a float", "advisors", first_finance(set_cell(advisor_fan, 2, 1, 10 ** 400)),
     ["strategies.advisor[2][1]", "finite"]),
    ("wealth as true", "advisors", first_finance(set_cell(advisor_fan, 1, 1, True)),
     ["strategies.advisor[1][1]", "expected a number, found true"]),
    ("percentiles out of order", "advisors", first_finance(set_cell(advisor_fan, 60, 1, 1e6)),
     ["strategies.advisor[60]", "out of order"]),
    ("three percentiles", "advisors", first_finance(lambda f: f["wealth_percentiles"].update(percentiles=[5, 50, 95])),
     ["wealth_percentiles.percentiles", "expected 5 entries, found 3"]),
    ("other percentiles", "advisors", first_finance(set_at(lambda f: f["wealth_percentiles"]["percentiles"], 0, 10)),
     ["wealth_percentiles.percentiles[0]", "expected 5"]),
    ("a weight above 1", "advisors", first_finance(set_cell(weights_of, 5, 2, 1.5)),
     ["mean_weights_by_month[5][2]", "weight in [0, 1]"]),
    ("a negative weight", "household", finances(set_cell(weights_of, 9, 0, -0.2)),
     ["mean_weights_by_month[9][0]", "weight in [0, 1]"]),
    ("weights not summing to 1", "advisors", first_finance(set_cell(weights_of, 40, 0, 0.5)),
     ["mean_weights_by_month[40]", "summing to"]),
    ("a weight row too short", "advisors", first_finance(lambda f: weights_of(f)[0].pop()),
     ["mean_weights_by_month[0]", "expected 5 entries, found 4"]),
    ("more weight rows than months", "advisors", first_finance(lambda f: weights_of(f).append(weights_of(f)[-1])),
     ["mean_weights_by_month", "at most 121"]),
    ("fixed mix weights off", "advisors", first_finance(set_at(lambda f: f["strategies"]["fixed_mix_at_prior"]["weights"],
                                                               1, 0.9)),
     ["strategies.fixed_mix_at_prior.weights", "summing to"]),
    ("horizon unlike the fans", "advisors", first_finance(lambda f: f.update(horizon_months=60)),
     ["strategies.advisor", "at most 61"]),
    ("horizons that differ", "advisors", lambda e: shorten_horizon(e["agents"][1]["finance"], 60),
     ["agents[1].finance.horizon_months", "60", "120", "same horizon"]),
    ("too many classes", "advisors", too_many_classes, ["action_names", "at most 16"]),
    ("a class more in the weights", "advisors",
     first_finance(lambda f: [row.append(0.0) for row in weights_of(f)]),
     ["mean_weights_by_month[0]", "expected 5 entries, found 6"]),
    ("baselines on other paths", "advisors", first_finance(lambda f: f["strategies"]["all_cash"].update(episodes=7)),
     ["strategies.all_cash.episodes", "the advisor's is 200"]),
    ("a household whose reports differ", "household",
     lambda e: e["agents"][1]["finance"].update(goal=1.0), ["agents[1].finance", "differs from agents[0].finance"]),
    ("an agent missing from its portfolio", "household", finances(lambda f: f.update(agents=[0])),
     ["agents[1].finance.agents", "lacks agent 1"]),
    ("an agent claimed by another portfolio", "advisors", first_finance(lambda f: f.update(agents=[0, 1])),
     ["agents[0].finance.agents lists agent 1", "agents[1].finance.portfolio is 1"]),
    ("a portfolio beyond the agents", "advisors", first_finance(lambda f: f.update(portfolio=3)),
     ["agents[0].finance.portfolio", "[0, 2]"]),
    ("a customer's name with a line break", "advisors", first_finance(lambda f: f.update(customer="a\nb")),
     ["agents[0].finance.customer", "not printable"]),
]


class MalformedPortfolioTest(TempDirTestCase):
    """A damaged finance report: exit 2 and one line naming evaluation.json and the field, before any drawing."""

    @classmethod
    def setUpClass(cls):
        cls.samples = {name: sample_evaluation(name) for name in SAMPLE_RUNS}

    def damaged_run(self, sample, edit):
        run_dir = os.path.join(self.temp, sample)
        if not os.path.exists(run_dir):
            copy_sample(sample, self.temp)
        evaluation = json.loads(json.dumps(self.samples[sample]))
        edit(evaluation)
        with open(os.path.join(run_dir, "evaluation.json"), "w") as f:
            f.write(json.dumps(evaluation))
        return run_dir

    def test_the_samples_are_accepted(self):
        # So that every refusal below is the damage's.
        for sample in SAMPLE_RUNS:
            self.assertEqual(len(loaded_run(self.damaged_run(sample, lambda e: None))["finance"]),
                             SAMPLE_RUNS[sample]["portfolios"])

    def test_damaged_reports_are_refused_naming_the_field(self):
        for damage, sample, edit, fragments in DAMAGED_FINANCE:
            with self.subTest(damage=damage):
                code, stderr = plot_in_process(self.damaged_run(sample, edit))
                self.assertEqual(code, 2, stderr)
                self.assertIn("evaluation.json", stderr)
                for fragment in fragments:
                    self.assertIn(fragment, stderr)
                self.assertEqual(len(stderr.strip().splitlines()), 1, stderr)
                self.assertFalse(os.path.exists(os.path.join(self.temp, sample, "figures", "wealth.png")))

    def test_the_command_line_exits_2_without_a_traceback(self):
        for damage, sample, edit, fragments in (DAMAGED_FINANCE[0], DAMAGED_FINANCE[16]):
            with self.subTest(damage=damage):
                result = run_plot(self.damaged_run(sample, edit), timeout=BAD_INPUT_TIMEOUT)
                self.assertEqual(result.returncode, 2, result.stderr)
                self.assertNotIn("Traceback", result.stderr)
                self.assertEqual(len(result.stderr.strip().splitlines()), 1, result.stderr)
                for fragment in fragments:
                    self.assertIn(fragment, result.stderr)


class LargestPortfolioTest(TempDirTestCase):
    """16 asset classes, 1200 months, more advisors than panels: bounded figures, drawn in seconds."""

    def test_largest_legal_run_draws(self):
        actions = ("cash", "bonds", "equities") + tuple(f"asset class {k}" for k in range(13))
        agents = imbue_plot.MAX_PORTFOLIO_PANELS + 1
        evaluation = portfolio_evaluation(agents, actions, imbue_plot.MAX_HORIZON_MONTHS)
        text = json.dumps(evaluation)
        obj = imbue_plot.parse_json(text, "evaluation.json")
        finance = parsed_finance(obj)
        self.assertEqual(len(finance), agents)
        self.assertEqual(finance[0]["mean_weights_by_month"].shape, (1201, 16))
        out = os.path.join(self.temp, "figures")
        os.makedirs(out)
        run = {"episodes": 3}
        fig = imbue_plot.wealth_figure(finance, run, {}, "largest")
        self.assertIn("portfolios 1 to 16 of 17", fig._suptitle.get_text())
        median = panels_of(fig, "wealth")[0].get_lines()[0]
        self.assertLessEqual(len(median.get_xdata()), imbue_plot.MAX_DRAWN_MONTHS + 1)
        self.assertEqual(median.get_xdata()[-1], 1200)  # the last month is drawn
        imbue_plot.save_figure(fig, out, "wealth")
        imbue_plot.save_figure(imbue_plot.allocation_figure(finance, run, {}, "largest", actions), out, "allocation")
        for figure in ("wealth", "allocation"):
            svg = os.path.join(out, f"{figure}.svg")
            self.assertEqual(check_figures.svg_problems(svg, figure, imbue_plot.MAX_PORTFOLIO_PANELS), [])
            self.assertEqual(check_figures.png_problems(os.path.join(out, f"{figure}.png")), [])
            width, height = check_figures.png_size(os.path.join(out, f"{figure}.png"))
            self.assertLess(max(width, height), 2 ** 16)
            # At most MAX_DRAWN_MONTHS points a series, not 1201: an SVG of a few megabytes, not tens.
            self.assertLess(os.path.getsize(svg), 8e6)


# ---------------------------------------------------------------------------
# The pieces: geometry, labels, panel choice, smoothing


class GeometryTest(unittest.TestCase):
    def test_sides_relative_to_north(self):
        self.assertEqual(imbue_plot.destination_side((3, 0), 0, (1, 4)), "left")
        self.assertEqual(imbue_plot.destination_side((3, 0), 0, (3, 5)), "straight")
        self.assertEqual(imbue_plot.destination_side((3, 0), 0, (5, 0)), "right")

    def test_sides_follow_the_start_heading(self):
        # Heading east from (0, 2): north is on the left, south on the right.
        self.assertEqual(imbue_plot.destination_side((0, 2), 1, (3, 5)), "left")
        self.assertEqual(imbue_plot.destination_side((0, 2), 1, (4, 2)), "straight")
        self.assertEqual(imbue_plot.destination_side((0, 2), 1, (1, 0)), "right")
        # Heading south: east is on the left.
        self.assertEqual(imbue_plot.destination_side((3, 5), 2, (5, 5)), "left")

    def test_behind_is_not_straight(self):
        self.assertEqual(imbue_plot.destination_side((3, 3), 0, (3, 1)), "behind")


class LabelTest(unittest.TestCase):
    def test_right_turn_prior(self):
        self.assertEqual(imbue_plot.prior_label([0.0, 0.6, 0.4]), "right turns: [0, .6, .4]")

    def test_left_turn_prior(self):
        self.assertEqual(imbue_plot.prior_label([0.4, 0.6, 0.0]), "left turns: [.4, .6, 0]")

    def test_other_priors(self):
        self.assertEqual(imbue_plot.prior_label([0.25, 0.5, 0.25]), "prior [.25, .5, .25]")
        self.assertEqual(imbue_plot.prior_label([0.0, 1.0, 0.0]), "prior [0, 1, 0]")

    def test_other_environments_priors_are_not_turns(self):
        self.assertEqual(imbue_plot.prior_label([0.0, 0.6, 0.4], ("hold", "buy", "sell")), "prior [0, .6, .4]")
        self.assertEqual(imbue_plot.prior_label(CAUTIOUS, PORTFOLIO_ACTIONS), "prior [.3, .3, .2, .2, 0]")


class PanelSelectionTest(unittest.TestCase):
    def test_single_agent_situations_are_found(self):
        chosen = [(e["episode"], fits) for _, e, fits in imbue_plot.select_panels(parsed(SINGLE_EPISODES))]
        # Of the two right-hand episodes, the longer one (4) shows more of the path.
        self.assertEqual(chosen, [(0, True), (1, True), (4, True)])

    def test_dual_agent_situations_are_found(self):
        chosen = [(e["episode"], fits) for _, e, fits in imbue_plot.select_panels(parsed(DUAL_EPISODES))]
        self.assertEqual(chosen, [(0, True), (1, True), (2, True), (3, True)])

    def test_roles_come_from_the_priors_not_the_order(self):
        swapped = [episode(e["episode"], [(a["prior"], a["actions"], tuple(a["destination"]))
                                          for a in reversed(e["agents"])]) for e in DUAL_EPISODES]
        chosen = [e["episode"] for _, e, _ in imbue_plot.select_panels(parsed(swapped))]
        self.assertEqual(chosen, [0, 1, 2, 3])

    def test_missing_situations_fall_back_and_say_so(self):
        panels = imbue_plot.select_panels(parsed(DUAL_EPISODES[:2]))
        self.assertEqual([fits for _, _, fits in panels], [True, True, False, False])
        caption = imbue_plot.panel_caption("c", *panels[2])
        self.assertIn("No evaluated episode fits", caption)

    def test_shared_cells_are_drawn_apart(self):
        self.assertGreater(abs(imbue_plot.agent_offset(0, 2) - imbue_plot.agent_offset(1, 2)).sum(), 0.1)


class SmoothingTest(unittest.TestCase):
    def test_moving_average_keeps_a_constant_and_its_length(self):
        values = imbue_plot.np.full(17, 4.0)
        smoothed = imbue_plot.moving_average(values, 5)
        self.assertEqual(len(smoothed), 17)
        self.assertTrue((abs(smoothed - 4.0) < 1e-12).all())

    def test_moving_average_of_a_line_is_the_line_inside(self):
        values = imbue_plot.np.arange(10, dtype=float)
        self.assertAlmostEqual(imbue_plot.moving_average(values, 3)[5], 5.0)

    def test_window_is_odd(self):
        for count in (1, 5, 40, 300, 3000, 100000):
            self.assertEqual(imbue_plot.smoothing_window(count) % 2, 1)


def parsed(episodes):
    return [imbue_plot.parse_episode(json.loads(json.dumps(e)), "test") for e in episodes]


if __name__ == "__main__":
    unittest.main()
