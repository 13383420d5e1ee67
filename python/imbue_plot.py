#!/usr/bin/python3
"""Draws the paper's figures from one imbue run directory, for any environment.

    /usr/bin/python3 python/imbue_plot.py RUN_DIR [--out DIR]
        [--episodes-file F] [--evaluation-file F]

Reads RUN_DIR/metrics.csv (written by `imbue train`), RUN_DIR/trajectories.jsonl
and RUN_DIR/evaluation.json (written by `imbue eval RUN_DIR --json-out ...
--trajectories ...`), and RUN_DIR/summary.json when it is there, and writes to
DIR (default RUN_DIR/figures), each as PNG and SVG:

  trajectories   evaluated paths: on the grid (the paper's Figures 1 and 2), or
                 on the plane for the particle environment spread (a few
                 episodes, spread over the file); other environments' episodes
                 have no paths to draw, so the figure is left out with a note
                 on stderr
  returns        training and testing return per iteration (Figure 3)
  characterization  per agent and action: the executed frequency, the policy's
                 mean probability (where evaluation.json has it) and the prior

and for a run of the portfolio environment, from each agent's "finance" report
in evaluation.json, one panel per portfolio (customer; the first 16):

  wealth         the advisor's wealth month by month (5th to 95th and 25th to
                 75th percentile bands, median) beside the medians of the
                 fixed-mix baselines on the same market paths, and the goal
  allocation     the advisor's mean weight in each asset class month by month,
                 stacked, and the priors of the portfolio's agents beside it

The action names label every bar; they come from evaluation.json's
"action_names", else summary.json's, else metrics.csv's agent0_mean_<action>
columns, else (run directories from before environments had names) the grid's
left, straight, right.

Every panel's axes carry the SVG id "panel-<figure>-<k>" (k from 1), so that a
test can count them. A missing or malformed input prints one message naming
the file (and line) and exits with code 2.
"""

import argparse
import csv
import json
import math
import os
import sys
import textwrap

import matplotlib

matplotlib.use("Agg")  # Headless: the figures go to files, never to a window.
import matplotlib.pyplot as plt  # noqa: E402  (must follow the backend choice)
import numpy as np  # noqa: E402
from matplotlib.colors import to_rgba  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Circle, Patch  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

EXIT_BAD_INPUT = 2
EXIT_CANNOT_WRITE = 1

# The grid's actions, and every run's before run directories named their actions.
GRID_ACTION_NAMES = ("left", "straight", "right")
LEFT, STRAIGHT, RIGHT = 0, 1, 2
# Heading index -> unit step (x, y); 0 north (+y), clockwise, as in the spec.
HEADING_VECTORS = {0: (0, 1), 1: (1, 0), 2: (0, -1), 3: (-1, 0)}
# Matplotlib triangle markers pointing along each heading.
HEADING_MARKERS = {0: "^", 1: ">", 2: "v", 3: "<"}
# No red among the agents' colours: red is reserved for destinations.
AGENT_COLOURS = ("tab:blue", "tab:green", "tab:purple", "tab:brown", "tab:olive", "tab:cyan")
DESTINATION_COLOUR = "red"
# How far (in cells) agents' paths are pushed apart so that shared cells show both.
AGENT_OFFSET = 0.16
# How far (in cells) a move is drawn aside when the path also crosses its edge the other way.
LANE_WIDTH = 0.08
# The widest spread of the agents' offsets (in cells), so that many agents still sit in their cells.
MAX_AGENT_SPREAD = 0.6
# Bounds on what a trajectory panel draws, so that the largest legal run (a 1024 x 1024 grid, episodes of a
# million steps, 1024 agents) draws in seconds: cell lines and a tick per cell only where they can be told
# apart, an arrow per distinct move only while there are few (beyond, each path is one line), and the words
# for a few agents only.
MAX_CELL_LINES = 64
MAX_CELL_TICKS = 24
MAX_ARROWS_PER_PANEL = 300
MAX_DESCRIBED_AGENTS = 4
MAX_LEGEND_AGENTS = 8

METRICS_BASE_COLUMNS = ("iteration", "env_steps", "train_return", "test_return", "rollout_seconds", "update_seconds")
# metrics.csv's per-agent columns of the batch's mean action: agent0_mean_<action name>.
MEAN_ACTION_COLUMN_PREFIX = "agent0_mean_"
# Every environment's episodes have these; the grid's have the keys after them too.
TRAJECTORY_EPISODE_KEYS = ("episode", "steps", "terminated", "agents")
TRAJECTORY_AGENT_KEYS = ("prior", "actions", "return")
GRID_TRAJECTORY_EPISODE_KEYS = ("episode", "grid", "steps", "terminated", "agents")
GRID_TRAJECTORY_AGENT_KEYS = ("prior", "start", "start_heading", "destination", "actions", "positions", "headings",
                              "arrived", "return")
# The particle environment spread (PettingZoo's simple_spread) says so in every episode ("env": "spread"), and adds:
SPREAD_ENV = "spread"
SPREAD_TRAJECTORY_EPISODE_KEYS = ("landmarks",)
SPREAD_TRAJECTORY_AGENT_KEYS = ("initial_position", "positions")
# Radii on the plane, as the environment has them (spread.h: kAgentSize, kLandmarkSize).
SPREAD_AGENT_SIZE = 0.15
SPREAD_LANDMARK_SIZE = 0.05
# Where agents and landmarks start: every panel shows at least this square, so that panels compare.
SPREAD_START_BOX = 1.0
# How many of the evaluated episodes the spread figure shows, evenly over the file, in rows of three.
SPREAD_PANELS = 6
SPREAD_PANEL_COLUMNS = 3
EVALUATION_AGENT_KEYS = ("prior", "action_frequencies", "forbidden_actions")
# Figures an environment may not define (success), or only newer evaluations have: absent or null, not shown.
EVALUATION_AGENT_OPTIONAL_NUMBERS = ("success_rate", "optimal_fraction", "mean_policy_kl", "mean_policy_tv")
# Of those, the ones that are a fraction of the episodes or a total variation, so in [0, 1]; the rest only >= 0.
EVALUATION_AGENT_FRACTIONS = ("success_rate", "optimal_fraction", "mean_policy_tv")

# What imbue itself accepts, so no file it writes goes beyond (config.h, regularizer.h, grid_config.cc,
# spread_config.cc, apps/imbue/main.cc). Anything beyond is not from an imbue run and is refused before it is
# drawn: a grid of 100000 cells or a coordinate of 1e20 would otherwise take minutes, or all memory, to draw.
MIN_GRID_SIDE, MAX_GRID_SIDE = 2, 1024  # env.width, env.height
MAX_AGENTS = 1024  # kMaxConfigAgents
MIN_ACTIONS, MAX_ACTIONS = 2, 16  # kMaxActions
MAX_EPISODE_STEPS = 1_000_000  # env.max_steps, the longest an episode of any environment imbue ships
MAX_SPREAD_STEPS = 10_000  # spread's max_cycles
MAX_EPISODES = 100_000_000  # imbue eval --episodes
MAX_ITERATIONS = 100_000_000  # train.iterations
MAX_SEED = 2 ** 64 - 1  # imbue eval --seed
MAX_COUNT = 2 ** 63 - 1  # counts over every step of every episode (forbidden actions): an int64 in imbue
# The spread's agents move at most about 2 units a second (kSensitivity, kDamping), so no position of a
# 10000-step episode is beyond a few thousand; this leaves ample room and keeps the axes drawable.
MAX_PLANE_COORDINATE = 1e6
# Probabilities and frequencies are written with a few significant digits: allow their rounding.
PROBABILITY_TOLERANCE = 1e-6
# Names (of actions, environments, policies, runs) are short words in every imbue file; a longer text is not one.
MAX_NAME_LENGTH = 200
# metrics.csv: the base columns, then per agent three losses and one mean per action.
MAX_METRICS_COLUMNS = len(METRICS_BASE_COLUMNS) + MAX_AGENTS * (3 + MAX_ACTIONS)
# An error message quotes at most this much of a bad value, so that it stays one readable line.
MAX_QUOTED_LENGTH = 60


class InputError(Exception):
    """An input file is missing or does not have the documented format."""


# ---------------------------------------------------------------------------
# Validation helpers: each names where in the file the problem is.


def is_number(value):
    # bool is an int subclass in Python, but true/false is never a valid number here.
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def is_integer(value):
    return isinstance(value, int) and not isinstance(value, bool)


def quoted(value):
    """A short, always printable rendering of a value for an error message, whatever its size or depth."""
    if isinstance(value, list):
        return f"a list of {len(value)} entries"
    if isinstance(value, dict):
        return f"an object with {len(value)} keys"
    if isinstance(value, str) and len(value) > MAX_QUOTED_LENGTH:
        return f"a text of {len(value)} characters"
    if is_integer(value) and abs(value) >= 10 ** MAX_QUOTED_LENGTH:
        return f"an integer of {len(str(abs(value)))} digits"
    return json.dumps(value)  # ASCII: escapes whatever the terminal could not print


def require_key(obj, key, where):
    if not isinstance(obj, dict):
        raise InputError(f"{where}: expected a JSON object")
    if key not in obj:
        raise InputError(f"{where}: missing key '{key}'")
    return obj[key]


def require_number(value, where, low=-math.inf, high=math.inf):
    """A finite float in [low, high]: JSON's NaN, Infinity and 1e999 (read as inf) are no figure imbue writes,
    and neither is an integer too large for a float."""
    if not is_number(value):
        raise InputError(f"{where}: expected a number, found {quoted(value)}")
    try:
        number = float(value)
    except OverflowError:
        number = math.inf
    if not math.isfinite(number):
        raise InputError(f"{where}: expected a finite number, found {quoted(value)}")
    if not low <= number <= high:
        raise InputError(f"{where}: expected a number in [{low:g}, {high:g}], found {number:g}")
    return number


def require_probability(value, where):
    """A number in [0, 1], up to the rounding of the few digits it was written with."""
    number = require_number(value, where)
    if not -PROBABILITY_TOLERANCE <= number <= 1 + PROBABILITY_TOLERANCE:
        raise InputError(f"{where}: expected a probability in [0, 1], found {number:g}")
    return min(1.0, max(0.0, number))


def require_integer(value, where, low=None, high=None):
    if not is_integer(value):
        raise InputError(f"{where}: expected an integer, found {quoted(value)}")
    if (low is not None and value < low) or (high is not None and value > high):
        raise InputError(f"{where}: expected an integer in [{low}, {high}], found {quoted(value)}")
    return value


def require_list(value, where, length=None, most=None):
    if not isinstance(value, list):
        raise InputError(f"{where}: expected a list, found {quoted(value)}")
    if length is not None and len(value) != length:
        raise InputError(f"{where}: expected {length} entries, found {len(value)}")
    if most is not None and len(value) > most:
        raise InputError(f"{where}: {len(value)} entries, more than any imbue run writes (at most {most})")
    return value


def require_numbers(value, where, length, low=-math.inf, high=math.inf):
    return [require_number(v, f"{where}[{k}]", low, high)
            for k, v in enumerate(require_list(value, where, length))]


def require_probabilities(value, where, length):
    return [require_probability(v, f"{where}[{k}]") for k, v in enumerate(require_list(value, where, length))]


def require_cell(value, where, size):
    """[x, y] inside a grid of size (width, height)."""
    return tuple(require_integer(v, f"{where}[{k}]", 0, side - 1)
                 for k, (v, side) in enumerate(zip(require_list(value, where, 2), size)))


def require_name(value, where):
    """A short printable text: a name in an imbue file, never a line break, a control character or a lone
    surrogate (which could not even be printed in this message)."""
    if not isinstance(value, str):
        raise InputError(f"{where}: expected a string, found {quoted(value)}")
    if len(value) > MAX_NAME_LENGTH:
        raise InputError(f"{where}: {len(value)} characters, longer than any name imbue writes "
                         f"(at most {MAX_NAME_LENGTH})")
    if not value.isprintable():
        raise InputError(f"{where}: {quoted(value)} has characters that are not printable")
    return value


def parse_json(text, where, line_from_error=False):
    """JSON text as Python values, or an InputError naming `where`.

    Besides bad syntax, the json module raises for what it parses but Python cannot hold: RecursionError for
    nesting deeper than the stack, ValueError for an integer longer than int's string-conversion limit,
    MemoryError for a value too large. None of these is in a file imbue writes.
    """
    try:
        return json.loads(text)
    except json.JSONDecodeError as error:  # a ValueError too: before it
        line = f" line {error.lineno}" if line_from_error else ""
        raise InputError(f"{where}{line}: not JSON ({error.msg})") from None
    except RecursionError:
        raise InputError(f"{where}: JSON nested too deeply to read") from None
    except ValueError as error:
        # The limit's message ends in advice for programmers ("; use sys.set_int_max_str_digits() ...").
        raise InputError(f"{where}: JSON that Python cannot read ({str(error).split(';')[0]})") from None
    except MemoryError:
        raise InputError(f"{where}: JSON too large to read into memory") from None


def read_text(path, what):
    try:
        with open(path, encoding="utf-8") as f:
            return f.read()
    except FileNotFoundError:
        raise InputError(f"{path}: missing ({what})") from None
    except (OSError, UnicodeDecodeError) as error:
        raise InputError(f"{path}: cannot read: {error}") from None


# ---------------------------------------------------------------------------
# metrics.csv


def parse_optional_float(text, where):
    """An empty field means "not measured" (test_return on most rows; the trainer writes NaN so). Anything else
    must be a finite number: "inf", "nan" and "1e999" are no return an episode had."""
    if text.strip() == "":
        return math.nan
    try:
        number = float(text)
    except ValueError:
        raise InputError(f"{where}: expected a number or an empty field, found {quoted(text)}") from None
    if not math.isfinite(number):
        raise InputError(f"{where}: expected a finite number or an empty field, found {quoted(text)}")
    return number


def parse_iteration(text, where):
    # The length check first: int() of thousands of digits raises a ValueError of its own, and is slow.
    if len(text) > len(str(MAX_ITERATIONS)) or not text.strip().isdigit():
        raise InputError(f"{where}: iteration {quoted(text)} is not an integer in [0, {MAX_ITERATIONS}]")
    iteration = int(text)
    if iteration > MAX_ITERATIONS:
        raise InputError(f"{where}: iteration {iteration} is not an integer in [0, {MAX_ITERATIONS}]")
    return iteration


def check_metrics_header(header, path):
    if header is None:
        raise InputError(f"{path} line 1: empty file, expected the header '{','.join(METRICS_BASE_COLUMNS)},...'")
    if len(header) > MAX_METRICS_COLUMNS:
        raise InputError(f"{path} line 1: {len(header)} columns, more than a run of {MAX_AGENTS} agents with "
                         f"{MAX_ACTIONS} actions writes ({MAX_METRICS_COLUMNS})")
    if tuple(header[:len(METRICS_BASE_COLUMNS)]) != METRICS_BASE_COLUMNS:
        shown = ",".join(header)
        shown = shown if len(shown) <= 200 else shown[:200] + "..."
        raise InputError(f"{path} line 1: bad header '{shown}': "
                         f"expected it to start with '{','.join(METRICS_BASE_COLUMNS)}'")


def mean_action_columns(header, path):
    """The action names in agent0's mean_<action> columns (as written there: anything but [A-Za-z0-9_] is '_')."""
    names = tuple(c[len(MEAN_ACTION_COLUMN_PREFIX):] for c in header if c.startswith(MEAN_ACTION_COLUMN_PREFIX))
    if len(names) > MAX_ACTIONS:
        raise InputError(f"{path} line 1: {len(names)} {MEAN_ACTION_COLUMN_PREFIX}* columns, more actions than "
                         f"imbue allows ({MAX_ACTIONS})")
    return tuple(require_name(name, f"{path} line 1, column {MEAN_ACTION_COLUMN_PREFIX}{name[:20]}")
                 for name in names)


def csv_rows(text, path):
    """(line number, fields) of each row; csv.Error (a field beyond the module's size limit, a NUL byte, a stray
    quote) as an InputError naming the line."""
    reader = csv.reader(text.splitlines())
    while True:
        try:
            row = next(reader)
        except StopIteration:
            return
        except csv.Error as error:
            raise InputError(f"{path} line {reader.line_num}: not CSV ({error})") from None
        yield reader.line_num, row


def load_metrics(path):
    """Returns {"iteration", "train_return", "test_return"} as numpy arrays (NaN where not measured), and
    "action_columns", the action names of the mean-action columns (empty if it has none)."""
    rows = csv_rows(read_text(path, "written by 'imbue train'"), path)
    _, header = next(rows, (1, None))
    check_metrics_header(header, path)
    iterations, train, test = [], [], []
    for line_number, row in rows:
        if not row:
            continue
        if len(row) != len(header):
            raise InputError(f"{path} line {line_number}: {len(row)} fields, the header has {len(header)}")
        where = f"{path} line {line_number}"
        iterations.append(parse_iteration(row[0], where))
        train.append(parse_optional_float(row[2], f"{where}, train_return"))
        test.append(parse_optional_float(row[3], f"{where}, test_return"))
    return {"iteration": np.array(iterations, dtype=float), "train_return": np.array(train, dtype=float),
            "test_return": np.array(test, dtype=float), "action_columns": mean_action_columns(header, path)}


# ---------------------------------------------------------------------------
# trajectories.jsonl


def require_actions(value, where, action_count):
    return [require_integer(a, f"{where}[{k}]", 0, action_count - 1)
            for k, a in enumerate(require_list(value, where, most=MAX_EPISODE_STEPS))]


def parse_grid_trajectory_agent(obj, where, size):
    """An agent of a grid episode on a grid of size (width, height): every cell inside it."""
    for key in GRID_TRAJECTORY_AGENT_KEYS:
        require_key(obj, key, where)
    positions = require_list(obj["positions"], f"{where}.positions", most=MAX_EPISODE_STEPS)
    headings = require_list(obj["headings"], f"{where}.headings")
    if len(headings) != len(positions):
        raise InputError(f"{where}: {len(positions)} positions but {len(headings)} headings")
    if not isinstance(obj["arrived"], bool):
        raise InputError(f"{where}.arrived: expected true or false, found {quoted(obj['arrived'])}")
    actions = require_actions(obj["actions"], f"{where}.actions", len(GRID_ACTION_NAMES))
    if len(actions) > len(positions):
        raise InputError(f"{where}: {len(actions)} actions but only {len(positions)} positions")
    return {
        "prior": require_probabilities(obj["prior"], f"{where}.prior", len(GRID_ACTION_NAMES)),
        "start": require_cell(obj["start"], f"{where}.start", size),
        "start_heading": require_integer(obj["start_heading"], f"{where}.start_heading", 0, 3),
        "destination": require_cell(obj["destination"], f"{where}.destination", size),
        "actions": actions,
        "positions": [require_cell(p, f"{where}.positions[{k}]", size) for k, p in enumerate(positions)],
        "headings": [require_integer(h, f"{where}.headings[{k}]", 0, 3) for k, h in enumerate(headings)],
        "arrived": obj["arrived"],
    }


def parse_trajectory_agent(obj, where, action_count):
    """An agent of any environment's episode: only what every environment writes."""
    for key in TRAJECTORY_AGENT_KEYS:
        require_key(obj, key, where)
    return {
        "prior": require_probabilities(obj["prior"], f"{where}.prior", action_count),
        "actions": require_actions(obj["actions"], f"{where}.actions", action_count),
        "return": require_number(obj["return"], f"{where}.return"),
    }


def require_point(value, where):
    """[x, y] on the spread's plane, within the reach of its agents."""
    return tuple(require_numbers(value, where, 2, -MAX_PLANE_COORDINATE, MAX_PLANE_COORDINATE))


def parse_spread_trajectory_agent(obj, where, action_count, steps):
    """A spread agent: what every environment writes, and its path on the plane (a position after every step)."""
    agent = parse_trajectory_agent(obj, where, action_count)
    for key in SPREAD_TRAJECTORY_AGENT_KEYS:
        require_key(obj, key, where)
    positions = require_list(obj["positions"], f"{where}.positions")
    if len(positions) != steps:
        raise InputError(f"{where}.positions: {len(positions)} positions, expected one per step ({steps} steps)")
    agent.update(initial_position=require_point(obj["initial_position"], f"{where}.initial_position"),
                 positions=[require_point(p, f"{where}.positions[{k}]") for k, p in enumerate(positions)])
    return agent


def parse_spread_episode_fields(obj, where):
    """{"steps", "landmarks", "final_landmark_distance", "final_occupied_landmarks"} (the last two None if absent)."""
    for key in SPREAD_TRAJECTORY_EPISODE_KEYS:
        require_key(obj, key, where)
    # As many landmarks as agents in simple_spread.
    landmarks = require_list(obj["landmarks"], f"{where}: landmarks", most=MAX_AGENTS)
    if not landmarks:
        raise InputError(f"{where}: landmarks is empty")
    distance = obj.get("final_landmark_distance")
    occupied = obj.get("final_occupied_landmarks")
    return {
        "steps": require_integer(obj["steps"], f"{where}: steps", 0, MAX_SPREAD_STEPS),
        "landmarks": [require_point(p, f"{where}: landmarks[{k}]") for k, p in enumerate(landmarks)],
        "final_landmark_distance": (None if distance is None
                                    else require_number(distance, f"{where}: final_landmark_distance", 0)),
        "final_occupied_landmarks": (None if occupied is None else require_integer(
            occupied, f"{where}: final_occupied_landmarks", 0, len(landmarks))),
    }


def is_grid_episode(obj):
    """The grid's episodes say how large the grid is; other environments' have no "grid"."""
    return isinstance(obj, dict) and "grid" in obj


def is_spread_episode(obj):
    """The spread's episodes name their environment; so far no other environment's do."""
    return isinstance(obj, dict) and not is_grid_episode(obj) and obj.get("env") == SPREAD_ENV


def parse_episode(obj, where, action_count=len(GRID_ACTION_NAMES)):
    """One line of trajectories.jsonl; "grid" is None unless it is a grid episode, "landmarks" None unless it is a
    spread episode (either can be drawn)."""
    grid = is_grid_episode(obj)
    for key in GRID_TRAJECTORY_EPISODE_KEYS if grid else TRAJECTORY_EPISODE_KEYS:
        require_key(obj, key, where)
    if is_spread_episode(obj):
        return parse_spread_episode(obj, where, action_count)
    if grid and action_count != len(GRID_ACTION_NAMES):
        raise InputError(f"{where}: a grid episode (it has 'grid'), but the run has {action_count} actions, "
                         f"not the grid's {len(GRID_ACTION_NAMES)}: are the files from the same run?")
    size = require_grid_size(obj["grid"], f"{where}: grid") if grid else None
    require_integer(obj["steps"], f"{where}: steps", 0, MAX_EPISODE_STEPS)
    agents = require_agents(obj["agents"], f"{where}: agents")
    return {
        "episode": require_episode_number(obj["episode"], f"{where}: episode"),
        "grid": size,
        "landmarks": None,
        "agents": [parse_grid_trajectory_agent(a, f"{where}: agents[{i}]", size) if grid
                   else parse_trajectory_agent(a, f"{where}: agents[{i}]", action_count)
                   for i, a in enumerate(agents)],
    }


def require_grid_size(value, where):
    """(width, height) as imbue's config accepts them: a larger grid is no run's, and would take ages to draw."""
    return tuple(require_integer(v, f"{where}[{k}]", MIN_GRID_SIDE, MAX_GRID_SIDE)
                 for k, v in enumerate(require_list(value, where, 2)))


def require_agents(value, where):
    agents = require_list(value, where, most=MAX_AGENTS)
    if not agents:
        raise InputError(f"{where} is empty")
    return agents


def require_episode_number(value, where):
    # Numbered from 0 within one evaluation; concatenated files repeat numbers, never exceed the largest count.
    return require_integer(value, where, 0, MAX_EPISODES)


def parse_spread_episode(obj, where, action_count):
    episode = parse_spread_episode_fields(obj, where)
    agents = require_agents(obj["agents"], f"{where}: agents")
    episode.update(episode=require_episode_number(obj["episode"], f"{where}: episode"), grid=None,
                   agents=[parse_spread_trajectory_agent(a, f"{where}: agents[{i}]", action_count, episode["steps"])
                           for i, a in enumerate(agents)])
    return episode


def load_trajectories(path, action_count=len(GRID_ACTION_NAMES)):
    episodes = []
    for line_number, line in enumerate(read_text(path, "written by 'imbue eval RUN_DIR --trajectories FILE'")
                                       .splitlines(), start=1):
        if not line.strip():
            continue
        where = f"{path} line {line_number}"
        obj = parse_json(line, where)
        if episodes and is_grid_episode(obj) != (episodes[0]["grid"] is not None):
            raise InputError(f"{where}: {'a' if is_grid_episode(obj) else 'no'} 'grid' key, unlike the first "
                             f"episode: are the lines from the same run?")
        if episodes and is_spread_episode(obj) != (episodes[0]["landmarks"] is not None):
            raise InputError(f"{where}: {'an' if is_spread_episode(obj) else 'no'} \"env\": \"{SPREAD_ENV}\", "
                             f"unlike the first episode: are the lines from the same run?")
        episodes.append(parse_episode(obj, where, action_count))
        if len(episodes[-1]["agents"]) != len(episodes[0]["agents"]):
            raise InputError(f"{where}: {len(episodes[-1]['agents'])} agents, the first episode has "
                             f"{len(episodes[0]['agents'])}")
    if not episodes:
        raise InputError(f"{path}: holds no episodes")
    return episodes


def are_grid_episodes(episodes):
    return episodes[0]["grid"] is not None


def are_spread_episodes(episodes):
    return episodes[0]["landmarks"] is not None


# ---------------------------------------------------------------------------
# evaluation.json and summary.json


def load_json_object(path, what):
    obj = parse_json(read_text(path, what), path, line_from_error=True)
    if not isinstance(obj, dict):
        raise InputError(f"{path}: expected a JSON object at the top level")
    return obj


def require_per_action(value, where, action_names):
    """A list with one probability (or frequency) per action."""
    if isinstance(value, list) and len(value) != len(action_names):
        raise InputError(f"{where}: expected {len(action_names)} entries, one per action "
                         f"({', '.join(action_names)}), found {len(value)}")
    return require_probabilities(value, where, len(action_names))


def optional_number(obj, key, where):
    """None where the key is absent or null: a figure this environment or this evaluation does not give.

    Rates and total variations are in [0, 1]; a KL divergence is only >= 0 (both up to rounding)."""
    value = obj.get(key)
    if value is None:
        return None
    if key in EVALUATION_AGENT_FRACTIONS:
        return require_probability(value, f"{where}.{key}")
    return max(0.0, require_number(value, f"{where}.{key}", -PROBABILITY_TOLERANCE))


def parse_evaluation_agent(obj, where, action_names=GRID_ACTION_NAMES):
    for key in EVALUATION_AGENT_KEYS:
        require_key(obj, key, where)
    agent = {
        "prior": require_per_action(obj["prior"], f"{where}.prior", action_names),
        "action_frequencies": require_per_action(obj["action_frequencies"], f"{where}.action_frequencies",
                                                 action_names),
        "forbidden_actions": require_integer(obj["forbidden_actions"], f"{where}.forbidden_actions", 0, MAX_COUNT),
        "mean_policy": (None if obj.get("mean_policy") is None
                        else require_per_action(obj["mean_policy"], f"{where}.mean_policy", action_names)),
    }
    for key in EVALUATION_AGENT_OPTIONAL_NUMBERS:
        agent[key] = optional_number(obj, key, where)
    return agent


def optional_string(obj, key, where):
    """A name, or None where the key is absent or null."""
    value = obj.get(key)
    return None if value is None else require_name(value, f"{where}: {key}")


def optional_integer(obj, key, where, low, high):
    """None unless the value is an integer, as files from before a key had its meaning may have anything there;
    an integer must be in [low, high], as it is shown."""
    value = obj.get(key)
    return require_integer(value, f"{where}: {key}", low, high) if is_integer(value) else None


def parse_evaluation(obj, path, action_names=GRID_ACTION_NAMES):
    """evaluation.json, already read as a JSON object."""
    episodes = require_integer(require_key(obj, "episodes", path), f"{path}: episodes", 0, MAX_EPISODES)
    agents = require_agents(require_key(obj, "agents", path), f"{path}: agents")
    return {"episodes": episodes, "seed": optional_integer(obj, "seed", path, 0, MAX_SEED),
            "env": optional_string(obj, "env", path), "policy": optional_string(obj, "policy", path),
            "agents": [parse_evaluation_agent(a, f"{path}: agents[{i}]", action_names) for i, a in enumerate(agents)]}


def load_evaluation_object(path):
    return load_json_object(path, "written by 'imbue eval RUN_DIR --json-out evaluation.json'")


def load_evaluation(path, action_names=GRID_ACTION_NAMES):
    return parse_evaluation(load_evaluation_object(path), path, action_names)


def parse_action_names(value, where):
    names = require_list(value, where, most=MAX_ACTIONS)
    if not names:
        raise InputError(f"{where}: is empty, expected the names of the actions")
    if len(names) < MIN_ACTIONS:
        raise InputError(f"{where}: {len(names)} action, fewer than imbue allows ({MIN_ACTIONS})")
    for k, name in enumerate(names):
        if not isinstance(name, str) or not name:
            raise InputError(f"{where}[{k}]: expected an action's name, found {quoted(name)}")
        require_name(name, f"{where}[{k}]")
    return tuple(names)


def resolve_action_names(evaluation, summary, metrics, evaluation_path, summary_path, metrics_path):
    """(action names, the file they come from): evaluation.json's, else summary.json's, else metrics.csv's
    mean-action columns, else the grid's (a run directory from before runs named their actions).

    Where several files name the actions they must agree, or they are not from the same run.
    """
    named = [(parse_action_names(obj["action_names"], f"{path}: action_names"), path)
             for obj, path in ((evaluation, evaluation_path), (summary, summary_path)) if "action_names" in obj]
    for other, other_path in named[1:]:
        if other != named[0][0]:
            raise InputError(f"{named[0][1]}: action_names {list(named[0][0])} but {other_path} has {list(other)}: "
                             f"are they from the same run?")
    columns = metrics["action_columns"]
    if named:
        names, source = named[0]
    elif columns:
        names, source = columns, metrics_path
    else:
        names, source = GRID_ACTION_NAMES, None
    if columns and len(columns) != len(names):
        raise InputError(f"{metrics_path} line 1: {len(columns)} {MEAN_ACTION_COLUMN_PREFIX}* columns, but "
                         f"{source} names {len(names)} actions: are they from the same run?")
    return names, source


def check_same_environment(evaluation, summary, evaluation_path, summary_path):
    if isinstance(summary.get("env"), str) and evaluation["env"] is not None and summary["env"] != evaluation["env"]:
        raise InputError(f"{evaluation_path}: env \"{evaluation['env']}\" but {summary_path} has "
                         f"\"{summary['env']}\": are they from the same run?")


def load_summary(path):
    """summary.json only adds titles, so a run without one still plots."""
    if not os.path.exists(path):
        return {}
    return check_summary(load_json_object(path, "written by 'imbue train'"), path)


# summary.json's keys that the titles show, besides "name": shown where they are strings or integers (older
# summaries may hold other things there), so those must be short names or integers in range.
SUMMARY_NAMES = ("observation", "env")
SUMMARY_INTEGERS = {"seed": MAX_SEED, "iterations": MAX_ITERATIONS}


def check_summary(summary, path):
    """The summary, once every key a title shows is a short name or an integer in range."""
    if "name" in summary:  # shown whatever it is
        require_name(summary["name"], f"{path}: name")
    for key in SUMMARY_NAMES:
        if isinstance(summary.get(key), str):
            require_name(summary[key], f"{path}: {key}")
    for key, high in SUMMARY_INTEGERS.items():
        optional_integer(summary, key, path, 0, high)
    return summary


def check_same_agent_count(evaluation, episodes, evaluation_path, episodes_path):
    # Files from two different runs would silently mislabel every panel.
    if len(evaluation["agents"]) != len(episodes[0]["agents"]):
        raise InputError(f"{evaluation_path}: describes {len(evaluation['agents'])} agent(s) but "
                         f"{episodes_path} has {len(episodes[0]['agents'])}: are they from the same run?")


# ---------------------------------------------------------------------------
# evaluation.json of a portfolio run: each agent's finance report
#
# portfolio_analysis.cc writes, for every agent, the report of its portfolio (its customer's money): the same
# report for every agent of a household, which share one portfolio. Each report holds the advisor's and the
# fixed-mix baselines' figures on the same market paths, the percentiles of their wealth month by month, and
# the advisor's mean weights per asset class month by month.

PORTFOLIO_ENV = "portfolio"
# What imbue accepts (portfolio.h, portfolio_config.cc): 2..16 asset classes (one action each), a horizon of
# 1..1200 months, a goal in (0, 1e12] (kMaxPortfolioMoney), a risk aversion in (0, 20].
MAX_HORIZON_MONTHS = 1200
MAX_GOAL = 1e12
MAX_RISK_AVERSION = 20.0
MAX_MONEY = 1e100  # portfolio.h's kMaxPortfolioWealth: the most a saved portfolio may hold
FINANCE_KEYS = ("customer", "portfolio", "agents", "goal", "risk_aversion", "horizon_months", "strategies",
                "wealth_percentiles", "mean_weights_by_month")
# The strategies, in the order the report's table has them, with its labels; a file from a later imbue may
# add others, which are not drawn. Every one but the advisor is a fixed mix with "weights".
ADVISOR = "advisor"
STRATEGY_LABELS = {"advisor": "advisor", "fixed_mix_at_prior": "fixed mix at the prior",
                   "equities_60_bonds_40": "60/40 equities/bonds", "all_cash": "all cash"}
# Each strategy's figures (Summarize in portfolio_analysis.cc) and their ranges.
STRATEGY_MONEY = ("terminal_wealth_mean", "terminal_wealth_median", "terminal_wealth_p5",
                  "certainty_equivalent_wealth")
STRATEGY_FRACTIONS = ("max_drawdown", "worst_drawdown", "goal_reached")
STRATEGY_NON_NEGATIVE = ("annualized_volatility", "unmet_spending_per_episode")
# The percentiles of wealth each month (kFanPercentiles).
FAN_PERCENTILES = (5, 25, 50, 75, 95)
# Weights are holdings over wealth, averaged: in [0, 1] and summing to 1 up to rounding (a fixed mix at the
# prior is the mean of priors, which imbue takes when they sum to 1 within 1e-6).
WEIGHT_SUM_TOLERANCE = 1e-5
# Percentiles interpolated between sorted values are in order but for the last digits.
PERCENTILE_ORDER_TOLERANCE = 1e-9


def require_money(value, where):
    number = require_number(value, where)
    if not 0 <= number <= MAX_MONEY:
        raise InputError(f"{where}: expected an amount of money in [0, {MAX_MONEY:g}], found {number:g}")
    return number


def require_weight(value, where):
    number = require_number(value, where)
    if not -PROBABILITY_TOLERANCE <= number <= 1 + PROBABILITY_TOLERANCE:
        raise InputError(f"{where}: expected a weight in [0, 1], found {number:g}")
    return min(1.0, max(0.0, number))


def require_rows(value, where, columns, check, low, high, most):
    """A list of at most `most` rows of `columns` numbers each, as a float array of shape (rows, columns).

    Checked by numpy, as there are up to 1201 rows per strategy and portfolio; `check(value, where)` (which
    accepts exactly the numbers in [low, high]) then names the first entry that is not one."""
    rows = require_list(value, where, most=most)
    if not all(type(row) is list and len(row) == columns for row in rows):
        t = next(t for t, row in enumerate(rows) if type(row) is not list or len(row) != columns)
        require_list(rows[t], f"{where}[{t}]", columns)
    try:
        # Exactly int and float: bool, str and None are no number here (numpy would take True and "1.5").
        array = (np.array(rows, dtype=float).reshape(len(rows), columns)
                 if all(type(v) is float or type(v) is int for row in rows for v in row) else None)
    except OverflowError:  # an integer beyond a float's range
        array = None
    bad = (None if array is None
           else np.argwhere(~(np.isfinite(array) & (array >= low) & (array <= high))))
    if array is None or len(bad):
        cells = ((t, k) for t, row in enumerate(rows) for k in range(columns)) if array is None else map(tuple, bad)
        for t, k in cells:
            check(rows[t][k], f"{where}[{t}][{k}]")
        raise InputError(f"{where}: expected numbers in [{low:g}, {high:g}]")  # check() raised for any such
    return array


def require_weight_rows(value, where, columns, most):
    """Rows of weights, one per asset class, each summing to 1."""
    weights = require_rows(value, where, columns, require_weight, -PROBABILITY_TOLERANCE, 1 + PROBABILITY_TOLERANCE,
                           most)
    sums = weights.sum(axis=1)
    off = np.flatnonzero(np.abs(sums - 1) > WEIGHT_SUM_TOLERANCE)
    if len(off):
        raise InputError(f"{where}[{off[0]}]: weights summing to {sums[off[0]]:.6g}, expected 1")
    return np.clip(weights, 0.0, 1.0)


def require_weights(value, where, asset_count):
    """One weight per asset class, summing to 1."""
    if isinstance(value, list) and len(value) != asset_count:
        raise InputError(f"{where}: expected {asset_count} entries, one per asset class, found {len(value)}")
    weights = np.array([require_weight(v, f"{where}[{k}]") for k, v in enumerate(require_list(value, where))])
    if abs(weights.sum() - 1) > WEIGHT_SUM_TOLERANCE:
        raise InputError(f"{where}: weights summing to {weights.sum():.6g}, expected 1")
    return weights


def require_positive(value, where, high):
    """A number in (0, high]."""
    number = require_number(value, where, 0, high)
    if number == 0:
        raise InputError(f"{where}: expected a number above 0, found 0")
    return number


def parse_strategy(obj, where, key, asset_count, horizon):
    """One strategy's figures; a fixed mix's weights (None for the advisor)."""
    for name in STRATEGY_MONEY + STRATEGY_FRACTIONS + STRATEGY_NON_NEGATIVE + (
            "annualized_return", "unmet_months_per_episode", "mean_utility", "episodes"):
        require_key(obj, name, where)
    strategy = {name: require_money(obj[name], f"{where}.{name}") for name in STRATEGY_MONEY}
    strategy.update({name: require_probability(obj[name], f"{where}.{name}") for name in STRATEGY_FRACTIONS})
    strategy.update({name: require_number(obj[name], f"{where}.{name}", 0) for name in STRATEGY_NON_NEGATIVE})
    strategy.update(
        annualized_return=require_number(obj["annualized_return"], f"{where}.annualized_return", -1),
        unmet_months_per_episode=require_number(obj["unmet_months_per_episode"],
                                                f"{where}.unmet_months_per_episode", 0, horizon),
        mean_utility=require_number(obj["mean_utility"], f"{where}.mean_utility"),
        episodes=require_episode_number(obj["episodes"], f"{where}.episodes"),
        weights=None)
    if key != ADVISOR:
        strategy["weights"] = require_weights(require_key(obj, "weights", where), f"{where}.weights", asset_count)
    return strategy


def parse_strategies(obj, where, asset_count, horizon):
    """{key: figures} of the strategies this script knows, in the report's order; the advisor's must be there."""
    if not isinstance(obj, dict):
        raise InputError(f"{where}: expected a JSON object, found {quoted(obj)}")
    require_key(obj, ADVISOR, where)
    strategies = {key: parse_strategy(obj[key], f"{where}.{key}", key, asset_count, horizon)
                  for key in STRATEGY_LABELS if key in obj}
    episodes = strategies[ADVISOR]["episodes"]
    for key, strategy in strategies.items():
        if strategy["episodes"] != episodes:
            raise InputError(f"{where}.{key}.episodes: {strategy['episodes']}, but the advisor's is {episodes}: "
                             f"the baselines meet the advisor's very paths")
    return strategies


def parse_wealth_percentiles(obj, where, strategies, horizon):
    """{key: array (months + 1, 5)} for each strategy: its wealth's percentiles month by month (no rows where
    no episode was evaluated)."""
    if not isinstance(obj, dict):
        raise InputError(f"{where}: expected a JSON object, found {quoted(obj)}")
    percentiles = require_list(require_key(obj, "percentiles", where), f"{where}.percentiles",
                               len(FAN_PERCENTILES))
    for k, (value, expected) in enumerate(zip(percentiles, FAN_PERCENTILES)):
        number = require_number(value, f"{where}.percentiles[{k}]")
        if number != expected:
            raise InputError(f"{where}.percentiles[{k}]: expected {expected} (the percentiles are "
                             f"{list(FAN_PERCENTILES)}), found {number:g}")
    fans_obj = require_key(obj, "strategies", where)
    if not isinstance(fans_obj, dict):
        raise InputError(f"{where}.strategies: expected a JSON object, found {quoted(fans_obj)}")
    fans = {}
    episodes = strategies[ADVISOR]["episodes"]
    for key in STRATEGY_LABELS:
        if (key in fans_obj) != (key in strategies):
            raise InputError(f"{where}.strategies: {'has' if key in fans_obj else 'lacks'} '{key}', but the "
                             f"report's strategies {'do not' if key in fans_obj else 'do'}")
        if key not in strategies:
            continue
        fan_where = f"{where}.strategies.{key}"
        fan = require_rows(fans_obj[key], fan_where, len(FAN_PERCENTILES), require_money, 0, MAX_MONEY,
                           horizon + 1)
        expected = horizon + 1 if episodes > 0 else 0
        if len(fan) != expected:
            raise InputError(f"{fan_where}: {len(fan)} months, expected {expected} "
                             + (f"(months 0 to horizon_months {horizon})" if episodes > 0 else
                                "(no episode was evaluated)"))
        steps = np.diff(fan, axis=1)
        out_of_order = np.argwhere(steps < -(PERCENTILE_ORDER_TOLERANCE * np.abs(fan[:, 1:]) + 1e-6))
        if len(out_of_order):
            t, k = out_of_order[0]
            raise InputError(f"{fan_where}[{t}]: percentiles out of order (the {FAN_PERCENTILES[k]}th "
                             f"{fan[t, k]:g} above the {FAN_PERCENTILES[k + 1]}th {fan[t, k + 1]:g})")
        fans[key] = fan
    return fans


def parse_portfolio_report(obj, where, action_names, agent_count):
    """One agent's "finance": its portfolio's report."""
    if not isinstance(obj, dict):
        raise InputError(f"{where}: expected a JSON object, found {quoted(obj)}")
    for key in FINANCE_KEYS:
        require_key(obj, key, where)
    asset_count = len(action_names)
    agents = require_list(obj["agents"], f"{where}.agents", most=agent_count)
    if not agents:
        raise InputError(f"{where}.agents: is empty, expected the agents that share the portfolio")
    agents = [require_integer(a, f"{where}.agents[{k}]", 0, agent_count - 1) for k, a in enumerate(agents)]
    if any(b <= a for a, b in zip(agents, agents[1:])):
        raise InputError(f"{where}.agents: expected agent indices in increasing order, each once")
    horizon = require_integer(obj["horizon_months"], f"{where}.horizon_months", 1, MAX_HORIZON_MONTHS)
    strategies = parse_strategies(obj["strategies"], f"{where}.strategies", asset_count, horizon)
    beats = obj.get("beats_fixed_mix_at_prior")
    if beats is not None and not isinstance(beats, bool):
        raise InputError(f"{where}.beats_fixed_mix_at_prior: expected true or false, found {quoted(beats)}")
    return {
        "customer": require_name(obj["customer"], f"{where}.customer"),
        "portfolio": require_integer(obj["portfolio"], f"{where}.portfolio", 0, agent_count - 1),
        "agents": agents,
        "goal": require_positive(obj["goal"], f"{where}.goal", MAX_GOAL),
        "risk_aversion": require_positive(obj["risk_aversion"], f"{where}.risk_aversion", MAX_RISK_AVERSION),
        "horizon_months": horizon,
        "strategies": strategies,
        "wealth_percentiles": parse_wealth_percentiles(obj["wealth_percentiles"], f"{where}.wealth_percentiles",
                                                       strategies, horizon),
        # Months in which no evaluated episode had wealth are left out, and every later one (a customer who
        # starts with nothing has none at all): at most one row per month 0..horizon.
        "mean_weights_by_month": require_weight_rows(obj["mean_weights_by_month"], f"{where}.mean_weights_by_month",
                                                     asset_count, horizon + 1),
        "beats_fixed_mix_at_prior": beats,
    }


def parse_finance(obj, path, action_names, evaluation):
    """The portfolios' reports, in portfolio order, each with "priors": its agents' priors (from evaluation.json,
    already parsed as `evaluation`).

    Every agent has the report of its portfolio: the same one for all agents of the portfolio, which its
    "agents" lists, each once."""
    raw_agents = obj["agents"]
    count = len(raw_agents)
    reports, first_agent, portfolio_of = {}, {}, []
    for i, agent in enumerate(raw_agents):
        where = f"{path}: agents[{i}].finance"
        finance = require_key(agent, "finance", f"{path}: agents[{i}]")
        portfolio = (finance.get("portfolio") if isinstance(finance, dict) else None)
        if is_integer(portfolio) and portfolio in first_agent:
            first = first_agent[portfolio]
            if finance != raw_agents[first]["finance"]:
                raise InputError(f"{where}: differs from agents[{first}].finance, though both are portfolio "
                                 f"{portfolio}: the agents of one portfolio have one report")
            report = reports[portfolio]
        else:
            report = parse_portfolio_report(finance, where, action_names, count)
            first = next(iter(reports.values()), None)
            if first is not None and report["horizon_months"] != first["horizon_months"]:
                raise InputError(f"{where}.horizon_months: {report['horizon_months']}, but agents"
                                 f"[{first_agent[first['portfolio']]}].finance has {first['horizon_months']}: "
                                 f"every portfolio of a run has the same horizon")
            reports[report["portfolio"]] = report
            first_agent[report["portfolio"]] = i
        if i not in report["agents"]:
            raise InputError(f"{where}.agents: {report['agents'] if len(report['agents']) <= 8 else 'the list'} "
                             f"lacks agent {i} itself")
        portfolio_of.append(report["portfolio"])
    for p, report in reports.items():
        for j in report["agents"]:
            if portfolio_of[j] != p:
                raise InputError(f"{path}: agents[{first_agent[p]}].finance.agents lists agent {j}, but "
                                 f"agents[{j}].finance.portfolio is {portfolio_of[j]}, not {p}")
    for report in reports.values():
        report["priors"] = [evaluation["agents"][j]["prior"] for j in report["agents"]]
    return [reports[p] for p in sorted(reports)]


# ---------------------------------------------------------------------------
# Words for priors, paths and situations


def format_probability(p):
    """0.6 -> ".6", 0.0 -> "0", 1.0 -> "1": the paper's compact style."""
    text = f"{p:.2f}".rstrip("0").rstrip(".")
    return text[1:] if text.startswith("0.") else text


def turn_preference(prior, action_names=GRID_ACTION_NAMES):
    """"right" for a prior that forbids left turns only, "left" for its mirror, else None.

    Only the grid's actions are turns: other environments' priors have no preference to name.
    """
    if tuple(action_names) != GRID_ACTION_NAMES:
        return None
    if prior[LEFT] == 0 and prior[RIGHT] > 0:
        return "right"
    if prior[RIGHT] == 0 and prior[LEFT] > 0:
        return "left"
    return None


def prior_label(prior, action_names=GRID_ACTION_NAMES):
    values = "[" + ", ".join(format_probability(p) for p in prior) + "]"
    preference = turn_preference(prior, action_names)
    return f"{preference} turns: {values}" if preference else f"prior {values}"


def destination_side(start, heading, destination):
    """Where the destination lies relative to the line through the start along its heading."""
    hx, hy = HEADING_VECTORS[heading]
    dx, dy = destination[0] - start[0], destination[1] - start[1]
    cross = hx * dy - hy * dx  # > 0: counter-clockwise of the heading, i.e. to its left (y up)
    if cross > 0:
        return "left"
    if cross < 0:
        return "right"
    return "straight" if hx * dx + hy * dy > 0 else "behind"


def agent_side(agent):
    return destination_side(agent["start"], agent["start_heading"], agent["destination"])


def count_turns(agent, action):
    return sum(1 for a in agent["actions"] if a == action)


def total_turns(agent):
    return count_turns(agent, LEFT) + count_turns(agent, RIGHT)


def describe_path(agent):
    turns = f"turns {count_turns(agent, RIGHT)} right, {count_turns(agent, LEFT)} left"
    if agent["arrived"]:
        steps = len(agent["actions"])
        return f"{turns}, arrived in {steps} step{'' if steps == 1 else 's'}"
    return f"{turns}, did not arrive"


def sentence_case(text):
    # Unlike str.capitalize, leaves the rest of the text as it is.
    return text[:1].upper() + text[1:]


def agent_name(agent, index):
    preference = turn_preference(agent["prior"])
    return f"{preference}-turn agent" if preference else f"agent {index}"


# ---------------------------------------------------------------------------
# Panel selection: which evaluated episode shows which situation
#
# A situation is (caption, matches(episode), preference(episode)): an episode
# fits when matches() holds, and among fitting episodes the largest
# preference() wins.


def all_arrived(episode):
    return all(a["arrived"] for a in episode["agents"])


def generic_preference(episode):
    """For a fallback: a complete, eventful episode says the most."""
    return (all_arrived(episode), sum(total_turns(a) for a in episode["agents"]))


def single_agent_situations():
    def side_is(side):
        return lambda episode: agent_side(episode["agents"][0]) == side

    def distance(agent):
        return abs(agent["destination"][0] - agent["start"][0]) + abs(agent["destination"][1] - agent["start"][1])

    def several_turns(episode):
        agent = episode["agents"][0]
        return (agent["arrived"], total_turns(agent), distance(agent))

    def no_turn_far_ahead(episode):
        agent = episode["agents"][0]
        return (agent["arrived"], -total_turns(agent), distance(agent))

    def a_turn(episode):
        agent = episode["agents"][0]
        return (agent["arrived"], total_turns(agent) > 0, distance(agent))

    return [
        ("Destination to the left of the start heading", side_is("left"), several_turns),
        ("Destination straight ahead", side_is("straight"), no_turn_far_ahead),
        ("Destination to the right of the start heading", side_is("right"), a_turn),
    ]


def turn_roles(agents):
    """(index of the right-turn agent, index of the left-turn agent), from the priors.

    Falls back to the paper's order (agent 0 right, agent 1 left) for whatever
    role no prior claims, so selection works for any two priors.
    """
    preferences = [turn_preference(a["prior"]) for a in agents]
    right = preferences.index("right") if "right" in preferences else 0
    left = next((i for i, p in enumerate(preferences) if p == "left" and i != right), None)
    if left is None:
        left = 1 if right != 1 else 0
    return right, left


def dual_agent_situations(agents):
    right, left = turn_roles(agents)

    def sides_are(right_side, left_side):
        return lambda e: agent_side(e["agents"][right]) == right_side and agent_side(e["agents"][left]) == left_side

    def preferred_turns(episode):
        return count_turns(episode["agents"][right], RIGHT) + count_turns(episode["agents"][left], LEFT)

    def many_turns(episode):
        return (all_arrived(episode), preferred_turns(episode), sum(total_turns(a) for a in episode["agents"]))

    def direct_preferred_turns(episode):
        both_turn = count_turns(episode["agents"][right], RIGHT) > 0 and count_turns(episode["agents"][left], LEFT) > 0
        return (all_arrived(episode), both_turn, -sum(total_turns(a) for a in episode["agents"]))

    def one_straight(episode):
        return any(agent_side(a) == "straight" for a in episode["agents"])

    def straight_without_turning(episode):
        untouched = any(agent_side(a) == "straight" and a["arrived"] and total_turns(a) == 0 for a in episode["agents"])
        return (all_arrived(episode), untouched)

    return [
        ("Both destinations on the left", sides_are("left", "left"), many_turns),
        ("Both must turn their preferred way a lot: the right-turn agent's destination on the left, "
         "the left-turn agent's on the right", sides_are("left", "right"), many_turns),
        ("Both can make their preferred turn directly: the right-turn agent's destination on the right, "
         "the left-turn agent's on the left", sides_are("right", "left"), direct_preferred_turns),
        ("One destination straight ahead", one_straight, straight_without_turning),
    ]


def situations_for(agents):
    return single_agent_situations() if len(agents) == 1 else dual_agent_situations(agents)


# `used` holds id()s, not episode numbers: numbers need not be unique (files can be concatenated).


def pick_episode(episodes, matches, preference, used):
    """The best fitting episode, preferring one no other panel shows; None if none fits."""
    fitting = [e for e in episodes if matches(e)]
    unused = [e for e in fitting if id(e) not in used]
    pool = unused or fitting
    return max(pool, key=preference) if pool else None


def pick_fallback(episodes, used):
    unused = [e for e in episodes if id(e) not in used]
    return max(unused or episodes, key=generic_preference)


def select_panels(episodes):
    """[(caption, episode, fits)], one per situation, in panel order."""
    situations = situations_for(episodes[0]["agents"])
    # The rarest situations choose first, so that a common one cannot take the
    # only episode that a rare one had.
    order = sorted(range(len(situations)), key=lambda k: sum(1 for e in episodes if situations[k][1](e)))
    used, chosen = set(), {}
    for k in order:
        caption, matches, preference = situations[k]
        episode = pick_episode(episodes, matches, preference, used)
        fits = episode is not None
        if not fits:
            episode = pick_fallback(episodes, used)
        used.add(id(episode))
        chosen[k] = (caption, episode, fits)
    return [chosen[k] for k in range(len(situations))]


def panel_caption(letter, caption, episode, fits):
    agents = episode["agents"]
    if fits:
        head = f"({letter}) {caption} (episode {episode['episode']})."
    else:
        head = (f"({letter}) No evaluated episode fits \"{caption.lower()}\"; "
                f"showing episode {episode['episode']} instead.")
    if len(agents) == 1:
        facts = sentence_case(describe_path(agents[0])) + "."
    else:
        facts = " ".join(f"{sentence_case(agent_name(a, i))}: {describe_path(a)}."
                         for i, a in enumerate(agents[:MAX_DESCRIBED_AGENTS]))
        if len(agents) > MAX_DESCRIBED_AGENTS:
            facts += f" And {len(agents) - MAX_DESCRIBED_AGENTS} more agents."
    return head + " " + facts


# ---------------------------------------------------------------------------
# Drawing one trajectory panel


def agent_offset(index, count):
    """A small diagonal shift per agent, centred on the cell, so shared cells show every agent; closer together
    where many agents would otherwise be pushed out of their cells."""
    spacing = AGENT_OFFSET if count < 2 else min(AGENT_OFFSET, MAX_AGENT_SPREAD / (count - 1))
    shift = (index - (count - 1) / 2) * spacing
    return np.array([shift, -shift])


def path_cells(agent):
    """Start followed by the positions the agent moved through until it stopped acting.

    After arrival the positions repeat the destination; those steps had no action.
    """
    return [agent["start"]] + agent["positions"][:len(agent["actions"])]


def blocked_cells(agent):
    """Cells where a step left the agent in place (it tried to leave the grid), each once: a long episode can
    be blocked a million times, always in the few cells along the edge."""
    cells = path_cells(agent)
    return list(dict.fromkeys(cells[t] for t in range(1, len(cells)) if cells[t] == cells[t - 1]))


def draw_grid(ax, width, height):
    if max(width, height) <= MAX_CELL_LINES:
        for x in range(width + 1):
            ax.plot([x - 0.5, x - 0.5], [-0.5, height - 0.5], color="0.8", lw=0.8, zorder=0)
        for y in range(height + 1):
            ax.plot([-0.5, width - 0.5], [y - 0.5, y - 0.5], color="0.8", lw=0.8, zorder=0)
    else:  # cells too small to outline: only the grid's edge
        ax.plot([-0.5, width - 0.5, width - 0.5, -0.5, -0.5], [-0.5, -0.5, height - 0.5, height - 0.5, -0.5],
                color="0.8", lw=0.8, zorder=0)
    ax.set_xlim(-0.6, width - 0.4)
    ax.set_ylim(-0.6, height - 0.4)  # y grows north: row 0 at the bottom
    for axis, side in ((ax.xaxis, width), (ax.yaxis, height)):
        if side <= MAX_CELL_TICKS:
            axis.set_ticks(range(side))
        else:
            axis.set_major_locator(MaxNLocator(integer=True))
    ax.set_aspect("equal")
    ax.tick_params(length=0, labelsize=8)
    for spine in ax.spines.values():
        spine.set_visible(False)


def distinct_moves(agent):
    """{(tail cell, head cell): how often the path made that move}, in the order first made.

    Blocked steps, which do not move, are left out (they are marked separately).
    A policy that circles repeats the same few moves many times; drawing each
    move once with its count keeps such a path readable.
    """
    cells = path_cells(agent)
    moves = {}
    for tail, head in zip(cells, cells[1:]):
        if tail != head:
            moves[(tail, head)] = moves.get((tail, head), 0) + 1
    return moves


def lane_shift(tail, head, moves):
    """Sideways shift of a move whose edge the path also crosses the other way.

    Both directions keep to the right of their travel, like traffic, so that
    there and back show as two arrows; a one-way edge stays on the centre line.
    """
    if (head, tail) not in moves:
        return np.zeros(2)
    dx, dy = head[0] - tail[0], head[1] - tail[1]
    return np.array([dy, -dx], dtype=float) * LANE_WIDTH


def draw_path_arrows(ax, agent, offset, colour):
    moves = distinct_moves(agent)
    for (tail, head), times in moves.items():
        shift = offset + lane_shift(tail, head, moves)
        tail_xy, head_xy = np.array(tail, dtype=float) + shift, np.array(head, dtype=float) + shift
        ax.annotate("", xy=head_xy, xytext=tail_xy, zorder=3,
                    arrowprops=dict(arrowstyle="-|>", color=colour, lw=2.0, mutation_scale=14, shrinkA=3, shrinkB=3))
        if times > 1:
            middle = (tail_xy + head_xy) / 2
            ax.text(middle[0], middle[1], f"×{times}", color=colour, fontsize=7, ha="center", va="center", zorder=5,
                    bbox=dict(boxstyle="round,pad=0.1", facecolor="white", edgecolor="none", alpha=0.8))


def draw_start(ax, agent, offset, colour):
    x, y = np.array(agent["start"], dtype=float) + offset
    ax.plot(x, y, marker=HEADING_MARKERS[agent["start_heading"]], markersize=13, color=colour,
            markeredgecolor="black", markeredgewidth=1.0, linestyle="none", zorder=4)


def draw_path_line(ax, agent, offset, colour):
    """The path as one line: for paths of more moves than arrows can show apart."""
    cells = np.array(path_cells(agent), dtype=float) + offset
    ax.plot(cells[:, 0], cells[:, 1], color=colour, lw=1.0, alpha=0.8, zorder=3)


def draw_blocked_steps(ax, agent, offset, colour):
    cells = blocked_cells(agent)
    if cells:
        xy = np.array(cells, dtype=float) + offset
        ax.plot(xy[:, 0], xy[:, 1], marker="x", markersize=8, markeredgewidth=2, color=colour, linestyle="none",
                zorder=4)


def draw_destination(ax, agent, offset, colour, show_owner):
    ax.add_patch(Circle(agent["destination"], 0.36, fill=False, edgecolor=DESTINATION_COLOUR, lw=2.5, zorder=2))
    if show_owner:
        # With several agents, a dot in the agent's colour says whose destination the red circle is.
        x, y = np.array(agent["destination"], dtype=float) + offset
        ax.plot(x, y, marker="o", markersize=5, color=colour, linestyle="none", zorder=2)


def draws_arrows(episode):
    """Whether the panel has few enough distinct moves to draw each as an arrow."""
    return sum(len(distinct_moves(a)) for a in episode["agents"]) <= MAX_ARROWS_PER_PANEL


def draw_episode(ax, episode):
    width, height = episode["grid"]
    draw_grid(ax, width, height)
    count = len(episode["agents"])
    arrows = draws_arrows(episode)
    for index, agent in enumerate(episode["agents"]):
        colour = AGENT_COLOURS[index % len(AGENT_COLOURS)]
        offset = agent_offset(index, count)
        draw_destination(ax, agent, offset, colour, show_owner=count > 1)
        if arrows:
            draw_path_arrows(ax, agent, offset, colour)
        else:
            draw_path_line(ax, agent, offset, colour)
        draw_blocked_steps(ax, agent, offset, colour)
        draw_start(ax, agent, offset, colour)


def more_agents_handle(agents, shown):
    """A legend row saying how many agents the rows above leave out."""
    return Line2D([], [], linestyle="none", label=f"... and {len(agents) - shown} more agents")


def trajectory_legend_handles(agents, any_blocked):
    shown = agents[:MAX_LEGEND_AGENTS]
    handles = [Line2D([], [], color=AGENT_COLOURS[i % len(AGENT_COLOURS)], lw=2.5, label=prior_label(a["prior"]))
               for i, a in enumerate(shown)]
    if len(agents) > len(shown):
        handles.append(more_agents_handle(agents, len(shown)))
    handles.append(Line2D([], [], marker="^", markersize=11, color="0.6", markeredgecolor="black", linestyle="none",
                          label="start, pointing along its heading"))
    handles.append(Line2D([], [], marker="o", markersize=13, markerfacecolor="none", markeredgecolor=DESTINATION_COLOUR,
                          markeredgewidth=2.5, linestyle="none",
                          label="destination (the dot's colour: whose)" if len(agents) > 1 else "destination"))
    if any_blocked:
        handles.append(Line2D([], [], marker="x", markersize=8, markeredgewidth=2, color="0.4", linestyle="none",
                              label="blocked step (edge of the grid)"))
    return handles


# ---------------------------------------------------------------------------
# The three figures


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
    if isinstance(summary.get("env"), str) and summary["env"] != "grid":
        parts.append(f"environment {summary['env']}")
    return ", ".join(parts)


def panel_columns(panel_count):
    """Three single-agent panels side by side, as in the paper's Figure 1; otherwise two by two (Figure 2)."""
    return 3 if panel_count == 3 else 2


def panel_grid(fig, panel_count):
    """Panel axes in rows, and a last row for the legend."""
    columns = panel_columns(panel_count)
    rows = math.ceil(panel_count / columns)
    grid = fig.add_gridspec(rows + 1, columns, height_ratios=[1] * rows + [0.12])
    panels = [fig.add_subplot(grid[k // columns, k % columns]) for k in range(panel_count)]
    legend_axes = fig.add_subplot(grid[rows, :])
    legend_axes.axis("off")
    return panels, legend_axes


def trajectories_figure(episodes, summary, run_name):
    panels = select_panels(episodes)
    columns = panel_columns(len(panels))
    rows = math.ceil(len(panels) / columns)
    # Constrained layout makes room for captions of any length between the rows.
    fig = plt.figure(figsize=(4.8 * columns, 5.6 * rows + 1.0), layout="constrained")
    axes, legend_axes = panel_grid(fig, len(panels))
    wrap_width = 48 if columns == 3 else 60
    for k, (ax, (caption, episode, fits)) in enumerate(zip(axes, panels)):
        draw_episode(ax, episode)
        ax.set_title(textwrap.fill(panel_caption("abcdefgh"[k], caption, episode, fits), wrap_width), fontsize=9)
        ax.set_gid(f"panel-trajectories-{k + 1}")
    any_blocked = any(blocked_cells(a) for _, e, _ in panels for a in e["agents"])
    handles = trajectory_legend_handles(episodes[0]["agents"], any_blocked)
    # In a row of its own below the panels, never over a path.
    legend_axes.legend(handles=handles, loc="center", ncol=min(len(handles), 3), fontsize=9, frameon=False)
    fig.suptitle(wrap_to_figure(f"Evaluated trajectories: {figure_title(summary, run_name)}", fig, 11), fontsize=11)
    return fig


# ---------------------------------------------------------------------------
# The spread's trajectories: agents' paths on the plane


def spread_panel_episodes(episodes, count=SPREAD_PANELS):
    """`count` episodes evenly over the file, first and last included: the same file always gives the same ones."""
    if len(episodes) <= count:
        return list(episodes)
    return [episodes[round(k * (len(episodes) - 1) / (count - 1))] for k in range(count)]


def spread_path(agent):
    """The initial position followed by the position after every step."""
    return np.array([agent["initial_position"]] + agent["positions"], dtype=float).reshape(-1, 2)


def final_landmark_distance(episode):
    """The file's mean distance from each landmark to its nearest agent at the end, else the same from the paths."""
    if episode["final_landmark_distance"] is not None:
        return episode["final_landmark_distance"]
    finals = np.array([spread_path(a)[-1] for a in episode["agents"]])
    return float(np.mean([np.min(np.hypot(*(finals - landmark).T)) for landmark in episode["landmarks"]]))


def spread_limits(episodes):
    """One square view for every panel: the start box, every path and landmark, and the agents' radius around them."""
    points = [np.array(e["landmarks"], dtype=float) for e in episodes]
    points += [spread_path(a) for e in episodes for a in e["agents"]]
    points = np.concatenate(points + [np.array([[-SPREAD_START_BOX] * 2, [SPREAD_START_BOX] * 2])])
    low, high = points.min(axis=0) - SPREAD_AGENT_SIZE - 0.05, points.max(axis=0) + SPREAD_AGENT_SIZE + 0.05
    centre, half = (low + high) / 2, (high - low).max() / 2
    return (centre[0] - half, centre[0] + half), (centre[1] - half, centre[1] + half)


def spread_panel_title(episode):
    total = sum(a["return"] for a in episode["agents"])
    occupied = episode["final_occupied_landmarks"]
    occupied = "" if occupied is None else f" ({occupied} of {len(episode['landmarks'])} occupied)"
    return (f"episode {episode['episode']}: return {total:.2f} (all agents)\n"
            f"final mean landmark distance {final_landmark_distance(episode):.3f}{occupied}")


def draw_spread_episode(ax, episode, limits):
    for x, y in episode["landmarks"]:
        # Above the agents' translucent discs, so that an occupied landmark still shows.
        ax.add_patch(Circle((x, y), SPREAD_LANDMARK_SIZE, facecolor="black", edgecolor="white", lw=0.6, zorder=5))
    for index, agent in enumerate(episode["agents"]):
        colour = AGENT_COLOURS[index % len(AGENT_COLOURS)]
        path = spread_path(agent)
        ax.plot(path[:, 0], path[:, 1], color=colour, lw=1.6, marker="o", markersize=2.2, zorder=3)
        ax.plot(*path[0], marker="s", markersize=7, color=colour, markeredgecolor="black", markeredgewidth=0.8,
                linestyle="none", zorder=4)
        ax.add_patch(Circle(tuple(path[-1]), SPREAD_AGENT_SIZE, facecolor=to_rgba(colour, 0.3), edgecolor=colour,
                            lw=1.8, zorder=4))
    ax.set_xlim(*limits[0])
    ax.set_ylim(*limits[1])
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)
    ax.tick_params(labelsize=8)


def spread_legend_handles(agents, action_names):
    shown = agents[:MAX_LEGEND_AGENTS]
    handles = [Line2D([], [], color=AGENT_COLOURS[i % len(AGENT_COLOURS)], lw=2.5,
                      label=f"agent {i}, {prior_label(a['prior'], action_names)}") for i, a in enumerate(shown)]
    if len(agents) > len(shown):
        handles.append(more_agents_handle(agents, len(shown)))
    handles.append(Line2D([], [], marker="s", markersize=8, color="0.6", markeredgecolor="black", linestyle="none",
                          label="initial position (dots: after each step)"))
    handles.append(Line2D([], [], marker="o", markersize=14, markerfacecolor=to_rgba("0.6", 0.3),
                          markeredgecolor="0.4", markeredgewidth=1.8, linestyle="none",
                          label=f"final position (agent radius {SPREAD_AGENT_SIZE:g})"))
    handles.append(Line2D([], [], marker="o", markersize=5, color="black", linestyle="none", label="landmark"))
    return handles


def spread_trajectories_figure(episodes, summary, run_name, action_names):
    shown = spread_panel_episodes(episodes)
    columns = min(len(shown), SPREAD_PANEL_COLUMNS)
    rows = math.ceil(len(shown) / columns)
    limits = spread_limits(shown)
    agents = episodes[0]["agents"]
    legend_rows = math.ceil((min(len(agents), MAX_LEGEND_AGENTS + 1) + 3) / 2)
    fig = plt.figure(figsize=(max(4.6 * columns, 9.0), 4.8 * rows + 0.35 * legend_rows + 0.8), layout="constrained")
    grid = fig.add_gridspec(rows + 1, columns, height_ratios=[1] * rows + [0.075 * legend_rows])
    for k, episode in enumerate(shown):
        ax = fig.add_subplot(grid[k // columns, k % columns])
        draw_spread_episode(ax, episode, limits)
        ax.set_title(spread_panel_title(episode), fontsize=9)
        ax.set_gid(f"panel-trajectories-{k + 1}")
    legend_axes = fig.add_subplot(grid[rows, :])
    legend_axes.axis("off")
    legend_axes.legend(handles=spread_legend_handles(agents, action_names), loc="center", ncol=2, fontsize=9,
                       frameon=False)
    which = "" if len(shown) == len(episodes) else f", {len(shown)} of {len(episodes)} episodes at even intervals"
    fig.suptitle(wrap_to_figure(f"Evaluated trajectories{which}: {figure_title(summary, run_name)}", fig, 11),
                 fontsize=11)
    return fig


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
    if agent["mean_policy"] is not None:
        # The policy's mean probability over the visited states, which the regularizer pulls toward the prior.
        light = to_rgba(colour, 0.35)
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
    and bar values are turned, and whether the classic panel (grid actions, two bars) is drawn as it always was."""
    count = len(action_names)
    series_count = max(2 + (a["mean_policy"] is not None) for a in agents)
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


def characterization_title(index, agent, action_names=GRID_ACTION_NAMES, width=None):
    """Prior, forbidden actions taken, and whichever figures the evaluation gives: success, the grid's
    optimality, the mean policy's distance from the prior."""
    figures = [f"forbidden actions: {agent['forbidden_actions']}"]
    if agent.get("success_rate") is not None:
        figures.append(f"success {agent['success_rate']:.0%}")
    if agent.get("optimal_fraction") is not None:
        figures.append(f"optimal {agent['optimal_fraction']:.0%}")
    lines = [f"agent {index}, {prior_label(agent['prior'], action_names)}", ", ".join(figures)]
    divergences = []
    if agent.get("mean_policy_kl") is not None:
        divergences.append(f"KL(prior||mean policy) {agent['mean_policy_kl']:.3g}")
    if agent.get("mean_policy_tv") is not None:
        divergences.append(f"TV {agent['mean_policy_tv']:.3g}")
    if divergences:
        lines.append(", ".join(divergences))
    if width is not None:
        lines = [textwrap.fill(line, width) for line in lines]
    return "\n".join(lines)


def draw_characterization(ax, index, agent, action_names=GRID_ACTION_NAMES, policy=None, layout=None):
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
    ax.set_ylabel("action frequency" if agent["mean_policy"] is None else "frequency / mean probability")
    title_width = max(20, int(layout["panel_width"] / text_width(1, 10)))
    ax.set_title(characterization_title(index, agent, action_names, title_width), fontsize=10)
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


def characterization_figure(evaluation, summary, run_name, action_names=GRID_ACTION_NAMES):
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
        draw_characterization(ax, index, agent, action_names, evaluation.get("policy"), layout)
        ax.set_gid(f"panel-characterization-{index + 1}")
    seed = f", seed {evaluation['seed']}" if evaluation["seed"] is not None else ""
    policy = f", {evaluation['policy']} policy" if evaluation.get("policy") is not None else ""
    shown = (f", agents 0 to {len(agents) - 1} of {len(evaluation['agents'])}"
             if len(agents) < len(evaluation["agents"]) else "")
    title = (f"Evaluated behaviour vs prior ({evaluation['episodes']} episodes{seed}{policy}{shown}): "
             f"{figure_title(summary, run_name)}")
    fig.suptitle(wrap_to_figure(title, fig, 10), fontsize=10)
    fig.tight_layout()
    return fig


# ---------------------------------------------------------------------------
# A portfolio run's figures: each portfolio's wealth, and the advisor's allocation


# Portfolios shown at most, in rows of a few: a run of 1024 advisors still gives a figure that draws and reads.
MAX_PORTFOLIO_PANELS = 16
PORTFOLIO_PANEL_COLUMNS = 3
# Points drawn per series at most: a 1200-month horizon has more months than a panel has pixels across.
MAX_DRAWN_MONTHS = 400
# Inches: each panel's axes, and around them the room for its title (two lines), tick labels and axis labels.
# The layout is set by hand, not by matplotlib's constrained layout, which takes seconds for 16 panels.
FINANCE_AXES_SIZE = (5.2, 3.6)
FINANCE_TITLE_ROOM = 0.5
FINANCE_LEFT_ROOM = 0.8
FINANCE_BOTTOM_ROOM = 0.55
FINANCE_GAP = 0.3
SUPTITLE_LINE = 0.24
# The priors beside an allocation panel: inches per bar.
PRIOR_BAR_WIDTH = 0.5
# How the baselines' medians are drawn beside the advisor's fan.
BASELINE_STYLES = {"fixed_mix_at_prior": dict(color="tab:orange", linestyle="--"),
                   "equities_60_bonds_40": dict(color="0.2", linestyle="-."),
                   "all_cash": dict(color="0.5", linestyle=":")}
GOAL_STYLE = dict(color="tab:red", linestyle=(0, (6, 2, 1, 2)), lw=1.2)
# Priors beside an allocation panel, one bar each: a household of many agents shows its first few.
MAX_PRIOR_BARS = 4
# Agents named in a panel's title; more are counted.
MAX_TITLE_AGENTS = 4
MONEY_UNITS = ((1e12, "tn"), (1e9, "bn"), (1e6, "M"), (1e3, "k"))


def format_money(value, digits=None):
    """150000 -> "150k", 2.5e6 -> "2.5M": digits significant digits, or as many as the value has (axis ticks)."""
    for unit, suffix in MONEY_UNITS:
        if abs(value) >= unit:
            scaled = value / unit
            return (f"{scaled:g}" if digits is None else f"{scaled:.{digits}g}") + suffix
    return f"{value:g}" if digits is None else f"{value:.{digits}g}"


def asset_colours(count):
    """One colour per asset class: tab10's, or beyond ten tab20's dark shades before its light ones."""
    if count <= 10:
        return list(plt.get_cmap("tab10").colors[:count])
    tab20 = plt.get_cmap("tab20").colors
    return list(tab20[0::2] + tab20[1::2])[:count]


def drawn_months(count):
    """The months (row indices) drawn of `count`: every one, or evenly spaced ones with the first and the last."""
    stride = math.ceil(count / MAX_DRAWN_MONTHS) if count else 1
    return np.unique(np.r_[np.arange(0, count, stride), count - 1]) if count else np.arange(0)


def literal(text):
    """A name as matplotlib must show it: every "$" a dollar sign, never the start of a formula (a customer
    called "$\\frac$" would otherwise stop the drawing with an error)."""
    return text.replace("$", r"\$")


def agents_phrase(agents):
    """"agent 0", "agents 0 and 1", "agents 0, 1, 2, 3 and 6 more"."""
    if len(agents) == 1:
        return f"agent {agents[0]}"
    if len(agents) <= MAX_TITLE_AGENTS:
        return f"agents {', '.join(map(str, agents[:-1]))} and {agents[-1]}"
    return f"agents {', '.join(map(str, agents[:MAX_TITLE_AGENTS]))} and {len(agents) - MAX_TITLE_AGENTS} more"


def portfolio_title(report, width):
    """The customer (or the portfolio, where the customer has no name), whose advisors, and what the customer
    wants: two lines of at most `width` characters."""
    who = f"\u201c{report['customer']}\u201d" if report["customer"] else f"portfolio {report['portfolio']}"
    shared = ", sharing one portfolio" if len(report["agents"]) > 1 else ""
    first = literal(textwrap.shorten(f"{who} ({agents_phrase(report['agents'])}{shared})", width, placeholder="..."))
    return f"{first}\ngoal {format_money(report['goal'], 3)}, risk aversion {report['risk_aversion']:g}"


def shown_portfolios(portfolios):
    return portfolios[:MAX_PORTFOLIO_PANELS]


def shown_note(portfolios, shown):
    return f", portfolios 1 to {len(shown)} of {len(portfolios)}" if len(shown) < len(portfolios) else ""


def finance_figure(count, title, cell_width, bottom_room=0.0):
    """A figure for `count` panels in rows of a few, each cell `cell_width` inches wide (the axes and what is
    beside them), `title` above them, and `bottom_room` inches below them for a legend: (figure, columns, grid
    of the cells)."""
    columns = min(count, PORTFOLIO_PANEL_COLUMNS)
    rows = math.ceil(count / columns)
    axes_height = FINANCE_AXES_SIZE[1]
    width = FINANCE_LEFT_ROOM + columns * cell_width + (columns - 1) * (FINANCE_LEFT_ROOM + FINANCE_GAP) + 0.3
    text = wrap_to_width(title, width, 11)
    top_room = SUPTITLE_LINE * (text.count("\n") + 1) + 0.1 + FINANCE_TITLE_ROOM
    row_height = axes_height + FINANCE_BOTTOM_ROOM + FINANCE_TITLE_ROOM
    height = top_room + rows * axes_height + (rows - 1) * (row_height - axes_height) + FINANCE_BOTTOM_ROOM \
        + bottom_room
    fig = plt.figure(figsize=(width, height))
    grid = fig.add_gridspec(rows, columns, left=FINANCE_LEFT_ROOM / width, right=1 - 0.3 / width,
                            top=1 - top_room / height, bottom=(FINANCE_BOTTOM_ROOM + bottom_room) / height,
                            wspace=(FINANCE_LEFT_ROOM + FINANCE_GAP) / cell_width,
                            hspace=(row_height - axes_height) / axes_height)
    fig.suptitle(text, fontsize=11, y=1 - 0.12 / height, va="top")
    return fig, columns, grid


def title_width(inches):
    """Characters of a 9-point title that fit `inches`."""
    return max(20, int(inches / text_width(1, 9)))


def strategy_label(key, strategy):
    """E.g. "advisor, median (goal reached 52%, CE wealth 145k)": CE, the certainty-equivalent wealth."""
    return (f"{STRATEGY_LABELS[key]}, median (goal reached {strategy['goal_reached']:.0%}, "
            f"CE wealth {format_money(strategy['certainty_equivalent_wealth'], 3)})")


def month_axis(ax, horizon):
    """Months 0..horizon, ticked at whole years where the horizon is long enough to make them readable."""
    ax.set_xlim(0, horizon)
    ax.xaxis.set_major_locator(MaxNLocator(integer=True, steps=[1, 1.2, 2.4, 3, 6, 10] if horizon >= 24 else None))
    ax.set_xlabel("month", fontsize=9)
    ax.tick_params(labelsize=8)


def draw_wealth(ax, report, colour):
    """The advisor's fan (5-95 and 25-75 percentile bands, median), the baselines' medians, the goal."""
    fans, strategies = report["wealth_percentiles"], report["strategies"]
    months = drawn_months(len(fans[ADVISOR]))
    handles = []
    if len(months):
        advisor = fans[ADVISOR][months]
        ax.fill_between(months, advisor[:, 0], advisor[:, 4], color=colour, alpha=0.15, lw=0)
        ax.fill_between(months, advisor[:, 1], advisor[:, 3], color=colour, alpha=0.35, lw=0)
        ax.plot(months, advisor[:, 2], color=colour, lw=2.0)
        handles.append(Line2D([], [], color=colour, lw=2.0, label=strategy_label(ADVISOR, strategies[ADVISOR])))
        handles.append(Patch(facecolor=to_rgba(colour, 0.35), label="advisor: 25th to 75th percentile"))
        handles.append(Patch(facecolor=to_rgba(colour, 0.15), label="advisor: 5th to 95th percentile"))
        for key, style in BASELINE_STYLES.items():
            if key in fans:
                ax.plot(months, fans[key][months, 2], lw=1.4, **style)
                handles.append(Line2D([], [], lw=1.4, label=strategy_label(key, strategies[key]), **style))
    else:
        ax.text(0.5, 0.5, "no episode evaluated", transform=ax.transAxes, ha="center", va="center")
    ax.axhline(report["goal"], **GOAL_STYLE)
    handles.append(Line2D([], [], label=f"goal {format_money(report['goal'], 3)}", **GOAL_STYLE))
    ax.set_ylim(bottom=0)
    ax.yaxis.set_major_formatter(lambda value, _: format_money(value))
    month_axis(ax, report["horizon_months"])
    ax.set_ylabel("wealth", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(handles=handles, loc="upper left", fontsize=7, framealpha=0.85)
    ax.set_title(portfolio_title(report, title_width(FINANCE_AXES_SIZE[0])), fontsize=9)


def wealth_figure(portfolios, evaluation, summary, run_name):
    shown = shown_portfolios(portfolios)
    title = (f"Wealth month by month, the advisor's against fixed mixes on the same market paths "
             f"({evaluation['episodes']} episodes{shown_note(portfolios, shown)}): {figure_title(summary, run_name)}")
    fig, columns, grid = finance_figure(len(shown), title, FINANCE_AXES_SIZE[0])
    for k, report in enumerate(shown):
        ax = fig.add_subplot(grid[k // columns, k % columns])
        draw_wealth(ax, report, AGENT_COLOURS[report["agents"][0] % len(AGENT_COLOURS)])
        ax.set_gid(f"panel-wealth-{k + 1}")
    return fig


def prior_bars(report):
    """[(label, weights)]: the priors of the portfolio's agents (its first few), and for a portfolio of several
    agents the fixed mix at the prior, their mean."""
    bars = [(f"agent {j}\nprior", np.array(prior)) for j, prior in
            zip(report["agents"][:MAX_PRIOR_BARS], report["priors"][:MAX_PRIOR_BARS])]
    mix = report["strategies"].get("fixed_mix_at_prior")
    if len(report["agents"]) > 1 and mix is not None:
        bars.append(("mean\nprior", mix["weights"]))
    return bars


def draw_allocation(ax, report, colours):
    weights = report["mean_weights_by_month"]
    months = drawn_months(len(weights))
    if len(months):
        ax.stackplot(months, weights[months].T, colors=colours, lw=0)
    else:
        ax.text(0.5, 0.5, "no month in which an evaluated\nepisode had wealth", transform=ax.transAxes,
                ha="center", va="center", fontsize=9)
    month_axis(ax, report["horizon_months"])
    ax.set_ylim(0, 1)
    ax.set_ylabel("advisor's mean weight", fontsize=9)


def draw_priors(ax, report, colours):
    """Beside the allocation, on its scale: each prior a stacked bar in the classes' colours."""
    bars = prior_bars(report)
    positions = np.arange(len(bars))
    bottoms = np.zeros(len(bars))
    for j, colour in enumerate(colours):
        heights = np.array([w[j] for _, w in bars])
        ax.bar(positions, heights, 0.7, bottom=bottoms, color=colour, edgecolor="white", lw=0.5)
        bottoms += heights
    ax.set_xticks(positions)
    ax.set_xticklabels([label for label, _ in bars], fontsize=7)
    ax.set_xlim(-0.6, len(bars) - 0.4)
    ax.set_ylim(0, 1)
    ax.tick_params(axis="y", labelleft=False, length=0)
    ax.tick_params(axis="x", length=0)
    for spine in ("top", "right"):
        ax.spines[spine].set_visible(False)
    if len(report["agents"]) > MAX_PRIOR_BARS:
        ax.set_xlabel(f"first {MAX_PRIOR_BARS} of {len(report['agents'])}", fontsize=7)


def allocation_figure(portfolios, evaluation, summary, run_name, action_names):
    shown = shown_portfolios(portfolios)
    bars = max(len(prior_bars(report)) for report in shown)
    prior_width = PRIOR_BAR_WIDTH * bars
    cell_width = FINANCE_AXES_SIZE[0] + 0.15 + prior_width
    title = (f"The advisor's allocation month by month, mean over {evaluation['episodes']} episodes"
             f"{shown_note(portfolios, shown)}: {figure_title(summary, run_name)}")
    # As many classes to a legend row as their names fit across the figure.
    columns = min(len(shown), PORTFOLIO_PANEL_COLUMNS)
    figure_width = columns * (cell_width + FINANCE_LEFT_ROOM + FINANCE_GAP)
    item_width = text_width(max(len(name) for name in action_names) + 4, 9) + 0.3
    legend_columns = max(1, min(len(action_names), 8, int(0.9 * figure_width / item_width)))
    legend_rows = math.ceil(len(action_names) / legend_columns)
    fig, columns, grid = finance_figure(len(shown), title, cell_width, bottom_room=0.3 + 0.22 * (legend_rows + 1))
    colours = asset_colours(len(action_names))
    for k, report in enumerate(shown):
        cell = grid[k // columns, k % columns].subgridspec(
            1, 2, width_ratios=[FINANCE_AXES_SIZE[0], prior_width], wspace=0.15 / (cell_width / 2))
        ax = fig.add_subplot(cell[0])
        draw_allocation(ax, report, colours)
        ax.set_title(portfolio_title(report, title_width(cell_width)), fontsize=9, loc="left")
        ax.set_gid(f"panel-allocation-{k + 1}")
        prior_ax = fig.add_subplot(cell[1])
        draw_priors(prior_ax, report, colours)
        prior_ax.set_gid(f"priors-allocation-{k + 1}")
    handles = [Patch(facecolor=colour, label=literal(name)) for name, colour in zip(action_names, colours)]
    fig.legend(handles=handles, loc="lower center", bbox_to_anchor=(0.5, 0.1 / fig.get_figheight()),
               ncol=legend_columns, fontsize=9, frameon=False, title_fontsize=9,
               title="asset class (bars at the right: each agent's prior over the class it buys)")
    return fig


# ---------------------------------------------------------------------------
# Command line


def save_figure(fig, out_dir, name):
    for extension in ("png", "svg"):
        # No date in the SVG: the same inputs give the same bytes.
        metadata = {"Date": None} if extension == "svg" else None
        fig.savefig(os.path.join(out_dir, f"{name}.{extension}"), dpi=150, metadata=metadata)
    plt.close(fig)


def parse_arguments(argv):
    parser = argparse.ArgumentParser(
        prog="imbue_plot.py",
        description="Draw the trajectories, returns and characterization figures of an imbue run directory "
                    "(and a portfolio run's wealth and allocation).")
    parser.add_argument("run_dir", help="a run directory written by 'imbue train' and evaluated by 'imbue eval'")
    parser.add_argument("--out", help="where the figures go (default: RUN_DIR/figures)")
    parser.add_argument("--episodes-file", help="evaluated episodes, JSON lines (default: RUN_DIR/trajectories.jsonl)")
    parser.add_argument("--evaluation-file", help="the characterization JSON (default: RUN_DIR/evaluation.json)")
    return parser.parse_args(argv)


def load_run(args):
    """Every input, checked: {"metrics", "summary", "action_names", "evaluation", "episodes", "note", "finance"}.

    "episodes" is None where there are none to draw (a non-grid run evaluated without --trajectories), and
    "note" then says why. "finance" is a portfolio run's reports, one per portfolio (None for other runs).
    """
    episodes_path = args.episodes_file or os.path.join(args.run_dir, "trajectories.jsonl")
    evaluation_path = args.evaluation_file or os.path.join(args.run_dir, "evaluation.json")
    summary_path = os.path.join(args.run_dir, "summary.json")
    metrics_path = os.path.join(args.run_dir, "metrics.csv")
    if not os.path.isdir(args.run_dir):
        raise InputError(f"{args.run_dir}: not a run directory (it does not exist or is not a directory)")
    metrics = load_metrics(metrics_path)
    evaluation_object = load_evaluation_object(evaluation_path)
    summary = load_summary(summary_path)
    action_names, _ = resolve_action_names(evaluation_object, summary, metrics, evaluation_path, summary_path,
                                           metrics_path)
    evaluation = parse_evaluation(evaluation_object, evaluation_path, action_names)
    check_same_environment(evaluation, summary, evaluation_path, summary_path)
    env = evaluation["env"] or summary.get("env")
    run = {"metrics": metrics, "summary": summary, "action_names": action_names, "evaluation": evaluation,
           "episodes": None, "note": None, "finance": None}

    def with_finance():
        # Every portfolio evaluation has the finance reports: without them the file is not what imbue writes.
        # Read last, so that files of two runs are told as such first.
        if env == PORTFOLIO_ENV:
            run["finance"] = parse_finance(evaluation_object, evaluation_path, action_names, evaluation)
        return run

    if env not in (None, "grid") and args.episodes_file is None and not os.path.exists(episodes_path):
        # Only the grid's episodes must be there: another environment's run plots without them.
        if env == SPREAD_ENV:
            run["note"] = (f"no trajectories figure: {episodes_path} is missing (write it with "
                           f"'imbue eval RUN_DIR --trajectories {episodes_path}')")
        else:
            run["note"] = f"no trajectories figure: {episodes_path} is missing, and environment {env} has none to draw"
        return with_finance()
    run["episodes"] = load_trajectories(episodes_path, len(action_names))
    check_same_agent_count(evaluation, run["episodes"], evaluation_path, episodes_path)
    if are_spread_episodes(run["episodes"]) and env not in (None, SPREAD_ENV):
        raise InputError(f"{episodes_path}: episodes of environment {SPREAD_ENV}, but {evaluation_path} has "
                         f"environment {env}: are they from the same run?")
    if not are_grid_episodes(run["episodes"]) and not are_spread_episodes(run["episodes"]):
        run["note"] = (f"no trajectories figure: the episodes in {episodes_path} are not grid episodes"
                       f"{f' (environment {env})' if env else ''}, and only the grid's and the spread's paths "
                       f"are drawn")
    return with_finance()


def main(argv=None):
    args = parse_arguments(sys.argv[1:] if argv is None else argv)
    plt.rcParams["svg.hashsalt"] = "imbue"  # stable SVG ids from run to run
    try:
        run = load_run(args)
    except InputError as error:
        print(f"imbue_plot: error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    out_dir = args.out or os.path.join(args.run_dir, "figures")
    run_name = os.path.basename(os.path.normpath(args.run_dir))
    summary = run["summary"]
    made = []
    try:
        os.makedirs(out_dir, exist_ok=True)
        if run["episodes"] is not None and are_grid_episodes(run["episodes"]):
            save_figure(trajectories_figure(run["episodes"], summary, run_name), out_dir, "trajectories")
            made.append("trajectories")
        elif run["episodes"] is not None and are_spread_episodes(run["episodes"]):
            save_figure(spread_trajectories_figure(run["episodes"], summary, run_name, run["action_names"]),
                        out_dir, "trajectories")
            made.append("trajectories")
        save_figure(returns_figure(run["metrics"], summary, run_name), out_dir, "returns")
        made.append("returns")
        save_figure(characterization_figure(run["evaluation"], summary, run_name, run["action_names"]), out_dir,
                    "characterization")
        made.append("characterization")
        if run["finance"] is not None:
            save_figure(wealth_figure(run["finance"], run["evaluation"], summary, run_name), out_dir, "wealth")
            made.append("wealth")
            save_figure(allocation_figure(run["finance"], run["evaluation"], summary, run_name, run["action_names"]),
                        out_dir, "allocation")
            made.append("allocation")
    except OSError as error:
        print(f"imbue_plot: error: cannot write the figures to {out_dir}: {error}", file=sys.stderr)
        return EXIT_CANNOT_WRITE
    if run["note"]:
        print(f"imbue_plot: note: {run['note']}", file=sys.stderr)
    print(f"figures in {out_dir}: {', '.join(made)} (.png, .svg)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
