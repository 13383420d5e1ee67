"""imbue's grid-navigation environment in pure numpy, behind PettingZoo's *parallel* API.

This is a re-implementation of `[env] kind = "grid"` exactly as docs/environments/grid.md specifies
it (the C++ is include/imbue/env/grid/grid_navigation.h and src/env/grid/grid_navigation.cc):

* a width x height grid, x to the east, y to the **north**, (0, 0) the south-west corner;
* every agent starts on the same start cell and heading (default (3, 0), north); headings are numbered
  clockwise 0 north, 1 east, 2 south, 3 west;
* 3 actions, 0 turn left, 1 go straight, 2 turn right: turn first, then try to move one cell along the
  *new* heading; a move off the grid is blocked but the turn is kept;
* each reset draws every agent's destination, in agent order, uniformly from the cells other than the
  start cell;
* an agent that reaches its destination has arrived: it is terminated and leaves `agents`; the episode
  is truncated when `max_steps` steps have passed and someone is still on the way;
* rewards "distance" (-Euclidean distance to the destination after the move, float32) or "step" (-1,
  0 on the arriving step);
* observations "displacement" (D - L), "heading" (+ one-hot heading) or "full" (+ L), float32, the same
  floats in the same order as the C++ environment writes them.

Only the random stream differs from the C++: destinations come from a numpy Generator, not from imbue's
xoshiro256**, so the same seed gives other destinations than `imbue` does; the rules are the same.
`reset_to` puts the environment into any given state, which is how a C++ trajectory is replayed here
(python/tests/test_numpy_grid_env.py does that for hundreds of episodes).

Run `python3 examples/numpy_grid.py --help` for a demo that plays one random episode.
"""

from __future__ import annotations

import difflib
import math
import operator
import os

import numpy as np

try:  # Real gymnasium spaces where gymnasium is installed; small stand-ins (below) otherwise.
    from gymnasium import spaces as _gym_spaces
except ImportError:  # pragma: no cover - depends on the machine
    _gym_spaces = None

try:  # Subclass PettingZoo's ParallelEnv where PettingZoo is installed, so its wrappers accept us.
    from pettingzoo.utils.env import ParallelEnv as _ParallelEnvBase
except ImportError:  # pragma: no cover - depends on the machine
    _ParallelEnvBase = object

__all__ = ["NumpyGridEnv", "Box", "Discrete", "ACTION_NAMES", "HEADING_NAMES", "OBSERVATION_SIZES"]

# The grid's constants (grid.md, "Headings" and "Actions and the step rule").
NUM_ACTIONS = 3
ACTION_NAMES = ("left", "straight", "right")
ACTION_TURN = (-1, 0, +1)  # left turns counter-clockwise, right clockwise
NUM_HEADINGS = 4
HEADING_NAMES = ("north", "east", "south", "west")
HEADING_DX = (0, +1, 0, -1)
HEADING_DY = (+1, 0, -1, 0)  # y grows to the north
ARROWS = "^>v<"
OBSERVATION_SIZES = {"displacement": 2, "heading": 2 + NUM_HEADINGS, "full": 2 + NUM_HEADINGS + 2}
REWARD_KINDS = ("distance", "step")

# The keys of the grid's [env] table (grid.md, "Configuration"), for from_config.
ENV_KEYS = ("kind", "width", "height", "start", "start_heading", "max_steps", "observation", "reward")
DEFAULT_START = (3, 0)


# ---------------------------------------------------------------------------
# Spaces: stand-ins for gymnasium.spaces.Box / Discrete when gymnasium is missing.


class Discrete:
    """Integers 0 .. n-1 (gymnasium.spaces.Discrete's interface, as much as this env needs)."""

    def __init__(self, n: int, seed=None):
        self.n = int(n)
        self.shape = ()
        self.dtype = np.dtype(np.int64)
        self.np_random = np.random.default_rng(seed)

    def seed(self, seed=None):
        self.np_random = np.random.default_rng(seed)

    def sample(self) -> np.int64:
        return np.int64(self.np_random.integers(self.n))

    def contains(self, x) -> bool:
        if isinstance(x, (bool, np.bool_)):
            return False
        if isinstance(x, (int, np.integer)):
            return 0 <= int(x) < self.n
        if isinstance(x, np.ndarray) and x.shape == () and np.issubdtype(x.dtype, np.integer):
            return 0 <= int(x) < self.n
        return False

    __contains__ = contains

    def __repr__(self):
        return f"Discrete({self.n})"


class Box:
    """A float32 box low <= x <= high, elementwise (gymnasium.spaces.Box's interface, as much as needed)."""

    def __init__(self, low, high, seed=None):
        self.low = np.asarray(low, dtype=np.float32)
        self.high = np.asarray(high, dtype=np.float32)
        if self.low.shape != self.high.shape:
            raise ValueError("Box: low and high differ in shape")
        self.shape = self.low.shape
        self.dtype = np.dtype(np.float32)
        self.np_random = np.random.default_rng(seed)

    def seed(self, seed=None):
        self.np_random = np.random.default_rng(seed)

    def sample(self) -> np.ndarray:
        return self.np_random.uniform(self.low, self.high).astype(np.float32)

    def contains(self, x) -> bool:
        x = np.asarray(x)
        if x.shape != self.shape or not np.can_cast(x.dtype, self.dtype):
            return False
        return bool(np.all(x >= self.low) and np.all(x <= self.high))

    __contains__ = contains

    def __repr__(self):
        return f"Box({self.low.tolist()}, {self.high.tolist()}, {self.shape}, float32)"


def _make_box(low, high):
    if _gym_spaces is not None:
        return _gym_spaces.Box(np.asarray(low, np.float32), np.asarray(high, np.float32), dtype=np.float32)
    return Box(low, high)


def _make_discrete(n):
    return _gym_spaces.Discrete(n) if _gym_spaces is not None else Discrete(n)


# ---------------------------------------------------------------------------
# Checking settings and states.


def _int_setting(name, value, low, high):
    """An integer in [low, high], as the [env] table's integer keys accept (no bools, no floats)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"env.{name}: an integer in [{low}, {high}], got {value!r}")
    if not low <= value <= high:
        raise ValueError(f"env.{name}: an integer in [{low}, {high}], got {value}")
    return int(value)


def _integral(value, what):
    """An integer-valued number (3 or 3.0, as `start` accepts) as an int."""
    if isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{what}: an integer, got {value!r}")
    try:
        as_float = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{what}: an integer, got {value!r}") from None
    if not math.isfinite(as_float) or as_float != math.floor(as_float):
        raise ValueError(f"{what}: an integer, got {value!r}")
    return int(as_float)


def _cell(value, width, height, what):
    """Two integer-valued numbers [x, y] inside the grid, as a tuple of ints."""
    try:
        pair = list(value)
    except TypeError:
        raise ValueError(f"{what}: two integers [x, y], got {value!r}") from None
    if len(pair) != 2:
        raise ValueError(f"{what}: two integers [x, y], got {value!r}")
    x, y = _integral(pair[0], what), _integral(pair[1], what)
    if not (0 <= x < width and 0 <= y < height):
        raise ValueError(f"{what}: a cell inside the {width}x{height} grid (0 <= x < {width}, "
                         f"0 <= y < {height}), got [{x}, {y}]")
    return x, y


def _heading(value, what):
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{what}: an integer heading in [0, 3], got {value!r}")
    if not 0 <= value < NUM_HEADINGS:
        raise ValueError(f"{what}: an integer heading in [0, 3] (0 N, 1 E, 2 S, 3 W), got {value}")
    return int(value)


# ---------------------------------------------------------------------------
# The environment.


class NumpyGridEnv(_ParallelEnvBase):
    """imbue's grid navigation (docs/environments/grid.md) as a PettingZoo parallel environment.

    Keyword settings are those of the grid's `[env]` table, with the same defaults and ranges:

    n_agents       number of agents (the C++ counts the config's [[agents]] tables), >= 1 (default 1)
    width, height  grid size, integers in [2, 1024] (default 6 x 6)
    start          the start cell [x, y] shared by every agent (default (3, 0), which must then fit the grid)
    start_heading  0 north, 1 east, 2 south, 3 west (default 0)
    max_steps      the truncation limit T, an integer in [1, 1000000] (default 50)
    observation    "displacement" (default), "heading" or "full"
    reward         "distance" (default) or "step"

    and, not in the [env] table: `seed`, which seeds the environment's numpy Generator (None: fresh
    entropy, as numpy's default_rng), and `render_mode` (None or "ansi"). `from_config` builds one from
    an imbue TOML config.

    Call `reset()` (or `reset_to(...)`) before the first `step()`.
    """

    metadata = {"name": "imbue_grid_v0", "render_modes": ["ansi"], "is_parallelizable": True}
    # The names imbue gives the actions in its tables, metrics and figures.
    action_names = ACTION_NAMES

    def __init__(self, n_agents: int = 1, *, width: int = 6, height: int = 6, start=None,
                 start_heading: int = 0, max_steps: int = 50, observation: str = "displacement",
                 reward: str = "distance", seed=None, render_mode=None):
        if isinstance(n_agents, (bool, np.bool_)) or not isinstance(n_agents, (int, np.integer)) or n_agents < 1:
            raise ValueError(f"n_agents: an integer >= 1, got {n_agents!r}")
        self.width = _int_setting("width", width, 2, 1024)
        self.height = _int_setting("height", height, 2, 1024)
        self.max_steps = _int_setting("max_steps", max_steps, 1, 1_000_000)
        self.start_heading = _int_setting("start_heading", start_heading, 0, 3)
        if start is None:
            # As the C++ config: without a start of its own the grid must hold the default one.
            if not (DEFAULT_START[0] < self.width and DEFAULT_START[1] < self.height):
                raise ValueError(f"env.start is not given and its default [{DEFAULT_START[0]}, {DEFAULT_START[1]}] "
                                 f"lies outside the {self.width}x{self.height} grid: give a start inside it")
            start = DEFAULT_START
        self.start = _cell(start, self.width, self.height, "env.start")
        if observation not in OBSERVATION_SIZES:
            raise ValueError(f"env.observation: one of {', '.join(map(repr, OBSERVATION_SIZES))}, got {observation!r}")
        if reward not in REWARD_KINDS:
            raise ValueError(f"env.reward: one of {', '.join(map(repr, REWARD_KINDS))}, got {reward!r}")
        if render_mode not in (None, "ansi"):
            raise ValueError(f"render_mode: None or 'ansi', got {render_mode!r}")
        self.observation = observation
        self.reward = reward
        self.render_mode = render_mode

        n = int(n_agents)
        self.possible_agents = [f"agent_{i}" for i in range(n)]
        self.agents = []  # filled by reset() / reset_to()
        self._index = {name: i for i, name in enumerate(self.possible_agents)}
        self.np_random = np.random.default_rng(seed)

        # Observation bounds, entry by entry: D - L lies in [-(W-1), W-1] x [-(H-1), H-1], the one-hot
        # heading in [0, 1], L in [0, W-1] x [0, H-1].
        w1, h1 = self.width - 1, self.height - 1
        low, high = [-w1, -h1], [w1, h1]
        if observation != "displacement":
            low, high = low + [0] * NUM_HEADINGS, high + [1] * NUM_HEADINGS
        if observation == "full":
            low, high = low + [0, 0], high + [w1, h1]
        self.observation_size = len(low)
        self.observation_spaces = {a: _make_box(low, high) for a in self.possible_agents}
        self.action_spaces = {a: _make_discrete(NUM_ACTIONS) for a in self.possible_agents}
        self.state_space = _make_box(low * n, high * n)

        # The state. Plain Python lists of ints: for one or two agents they are cheaper to step than
        # numpy arrays, whose element access costs more than a list's.
        self._x = [self.start[0]] * n
        self._y = [self.start[1]] * n
        self._h = [self.start_heading] * n
        self._dest_x = [0] * n
        self._dest_y = [0] * n
        self._arrived = [False] * n
        self._rewards = [0.0] * n  # each agent's reward of the last step (0 after a reset)
        self._step_count = 0
        # Observations live in one preallocated (N, d) float32 buffer, rewritten row by row; what is
        # handed out is a copy of a row (d floats), so a caller may keep it.
        self._obs = np.zeros((n, self.observation_size), dtype=np.float32)

    # -- construction from an imbue config ------------------------------------------------------

    @classmethod
    def from_config(cls, config, *, seed=None, render_mode=None) -> "NumpyGridEnv":
        """An environment for an imbue TOML config: a path, or the config already parsed into a dict.

        Reads the `[env]` table (kind "grid" or absent; any other key than the grid's is rejected, as
        imbue rejects it) and takes the number of agents from the `[[agents]]` tables.
        """
        if isinstance(config, (str, os.PathLike)):
            import tomllib  # Python 3.11+

            with open(config, "rb") as f:
                config = tomllib.load(f)
        table = dict(config.get("env", {}))
        kind = table.pop("kind", "grid")
        if kind != "grid":
            raise ValueError(f"env.kind: NumpyGridEnv is the \"grid\" environment, not {kind!r}")
        for key in table:
            if key not in ENV_KEYS:
                close = difflib.get_close_matches(key, ENV_KEYS, n=1)
                hint = f" (did you mean '{close[0]}'?)" if close else ""
                raise ValueError(f"env.{key}: not a key of the grid's [env] table{hint}")
        agents = config.get("agents", [])
        if not agents:
            raise ValueError("the config has no [[agents]] table: the grid needs at least one agent")
        return cls(len(agents), seed=seed, render_mode=render_mode, **table)

    # -- PettingZoo's parallel API --------------------------------------------------------------

    @property
    def num_agents(self) -> int:
        """Live agents, as PettingZoo's ParallelEnv.num_agents."""
        return len(self.agents)

    @property
    def max_num_agents(self) -> int:
        return len(self.possible_agents)

    def observation_space(self, agent):
        return self.observation_spaces[agent]

    def action_space(self, agent):
        return self.action_spaces[agent]

    def reset(self, seed=None, options=None):
        """A new episode: every agent on the start pose, destinations drawn afresh.

        `seed` reseeds the generator with np.random.default_rng(seed) first; without it the
        environment's own stream continues (the C++ `Reset(seed)` and `ResetNext()`). `options` may
        hold "starts", "headings" and "destinations" (lists with one entry per agent) to begin from a
        chosen state instead, as `reset_to` does; a missing "starts" or "headings" is the configured
        start pose, missing "destinations" are drawn as usual.
        Returns (observations, infos), keyed by every agent.
        """
        if seed is not None:
            self.np_random = np.random.default_rng(seed)
        if options:
            unknown = set(options) - {"starts", "headings", "destinations"}
            if unknown:
                raise ValueError(f"reset: unknown options {sorted(unknown)}; known: starts, headings, destinations")
            n = len(self.possible_agents)
            destinations = options.get("destinations")
            if destinations is None:
                destinations = [self._draw_destination() for _ in range(n)]
            return self.reset_to(options.get("starts", [self.start] * n),
                                 options.get("headings", [self.start_heading] * n), destinations)
        for i in range(len(self.possible_agents)):
            self._x[i], self._y[i] = self.start
            self._h[i] = self.start_heading
            # One draw per agent, in agent order, from the one generator.
            self._dest_x[i], self._dest_y[i] = self._draw_destination()
            self._arrived[i] = False  # never on arrival: the destination is not the start cell
            self._rewards[i] = 0.0
            self._write_observation(i)
        self._step_count = 0
        self.agents = list(self.possible_agents)
        return self._observations(self.agents), {a: {} for a in self.agents}

    def reset_to(self, starts, headings, destinations):
        """Begin an episode from a given state, with step count 0 and the generator untouched.

        `starts` and `destinations` hold one cell [x, y] per agent, `headings` one heading (0 N, 1 E,
        2 S, 3 W) per agent; starts may differ between agents here, unlike in `reset`. An agent that
        starts on its destination has arrived already (as the C++ `SetState`): it is terminated from
        the outset and not in `agents`. Replaying a C++ trajectory record is
        `reset_to([a["start"] ...], [a["start_heading"] ...], [a["destination"] ...])`.
        Returns (observations, infos), keyed by the live agents.
        """
        n = len(self.possible_agents)
        starts, headings, destinations = list(starts), list(headings), list(destinations)
        for what, values in (("starts", starts), ("headings", headings), ("destinations", destinations)):
            if len(values) != n:
                raise ValueError(f"reset_to: {what} needs one entry per agent ({n}), got {len(values)}")
        # Check everything before changing anything.
        cells = [_cell(c, self.width, self.height, f"reset_to: agent {i}'s start") for i, c in enumerate(starts)]
        goals = [_cell(c, self.width, self.height, f"reset_to: agent {i}'s destination")
                 for i, c in enumerate(destinations)]
        hs = [_heading(h, f"reset_to: agent {i}'s heading") for i, h in enumerate(headings)]
        for i in range(n):
            self._x[i], self._y[i] = cells[i]
            self._h[i] = hs[i]
            self._dest_x[i], self._dest_y[i] = goals[i]
            self._arrived[i] = cells[i] == goals[i]
            self._rewards[i] = 0.0
            self._write_observation(i)
        self._step_count = 0
        self.agents = [a for i, a in enumerate(self.possible_agents) if not self._arrived[i]]
        return self._observations(self.agents), {a: {} for a in self.agents}

    def step(self, actions: dict):
        """One step: `actions` maps every live agent (and only those) to an action in {0, 1, 2}.

        Returns (observations, rewards, terminations, truncations, infos), keyed by the agents that
        were live before the step. An agent that arrives is terminated; when the step count reaches
        max_steps every agent still on its way is truncated (one that arrives on that very step is
        terminated, not truncated). Both leave `agents`. Bad actions raise ValueError before any
        agent moves.
        """
        live = self.agents
        if not live:
            raise RuntimeError("step: no live agents (the episode is over or was never begun): call reset()")
        if len(actions) != len(live) or any(a not in actions for a in live):
            extra = sorted(set(actions) - set(live))
            missing = [a for a in live if a not in actions]
            raise ValueError(f"step takes one action for each live agent {live}; "
                             f"missing {missing}, not live or unknown {extra}")
        chosen = []
        for agent in live:
            action = actions[agent]
            try:
                if isinstance(action, (bool, np.bool_)):
                    raise TypeError
                a = operator.index(action)
            except TypeError:
                raise ValueError(f"step: {agent}'s action {action!r} is not an integer in 0..2") from None
            if not 0 <= a < NUM_ACTIONS:
                raise ValueError(f"step: {agent}'s action {a} is not in 0..2")
            chosen.append((self._index[agent], a))

        # Only live agents act; an agent that arrived earlier (not live) neither turns nor moves, and
        # its reward is 0 (kept in _rewards only: it is in none of the returned dicts).
        for i in range(len(self.possible_agents)):
            if self._arrived[i]:
                self._rewards[i] = 0.0
        for i, a in chosen:
            self._apply_action(i, a)
            dx = self._dest_x[i] - self._x[i]
            dy = self._dest_y[i] - self._y[i]
            arrives = dx == 0 and dy == 0  # the cell, whatever the heading
            if self.reward == "distance":
                # -||D - L|| after the move, in float32 as the C++ (-std::sqrt of a float). dx*dx + dy*dy
                # is an exact integer below 2^24, so float32 holds it exactly; sqrt in double, rounded once
                # to float32, is the correctly rounded float32 sqrt.
                self._rewards[i] = -float(np.float32(math.sqrt(dx * dx + dy * dy)))
            else:
                self._rewards[i] = 0.0 if arrives else -1.0
            if arrives:
                self._arrived[i] = True
            self._write_observation(i)
        self._step_count += 1

        time_up = self._step_count >= self.max_steps
        observations = self._observations(live)
        rewards, terminations, truncations, infos = {}, {}, {}, {}
        for agent in live:
            i = self._index[agent]
            rewards[agent] = self._rewards[i]
            terminations[agent] = self._arrived[i]
            truncations[agent] = time_up and not self._arrived[i]
            infos[agent] = {}
        self.agents = [a for a in live if not (terminations[a] or truncations[a])]
        return observations, rewards, terminations, truncations, infos

    def state(self) -> np.ndarray:
        """Every agent's observation, concatenated agent by agent (the C++ `observations()`), float32.

        An arrived agent's entry keeps its final pose."""
        return self._obs.reshape(-1).copy()

    def render(self) -> str:
        """The current state as the C++ RenderAscii draws it (grid.md, "ASCII rendering")."""
        n = len(self.possible_agents)
        border = "+" + "-" * (self.width * 4) + "+\n"
        rows = [border]
        for y in range(self.height - 1, -1, -1):
            cells = ["  . "] * self.width
            # Destinations first, agents over them; on a shared cell the highest index wins.
            for i in range(n):
                if self._dest_y[i] == y:
                    cells[self._dest_x[i]] = f" [{i}]"
            for i in range(n):
                if self._y[i] == y:
                    mark = "*" if self._arrived[i] else ARROWS[self._h[i]]
                    cells[self._x[i]] = f" {mark}{i} "
            rows.append("|" + "".join(cells) + f"| {y}\n")
        rows.append(border)
        rows.append(" " + "".join(f"  {x} " for x in range(self.width)) + f"   step {self._step_count}\n")
        return "".join(rows)

    def close(self):
        pass

    # -- read-only views of the state -----------------------------------------------------------

    @property
    def step_count(self) -> int:
        """Steps since the last reset."""
        return self._step_count

    def pose(self, agent):
        """(x, y, heading) of an agent, given by name or index."""
        i = self._agent_index(agent)
        return self._x[i], self._y[i], self._h[i]

    def destination(self, agent):
        """(x, y) of an agent's destination, given by name or index."""
        i = self._agent_index(agent)
        return self._dest_x[i], self._dest_y[i]

    def arrived(self, agent) -> bool:
        """Whether an agent (name or index) has reached its destination this episode."""
        return self._arrived[self._agent_index(agent)]

    # -- internals ------------------------------------------------------------------------------

    def _agent_index(self, agent) -> int:
        if isinstance(agent, str):
            return self._index[agent]
        i = operator.index(agent)
        if not 0 <= i < len(self.possible_agents):
            raise IndexError(f"agent index {i} not in 0..{len(self.possible_agents) - 1}")
        return i

    def _draw_destination(self):
        """Uniform over the width*height - 1 cells other than the start cell (grid.md, "Destinations").

        Draw k uniformly from [0, cells - 1) and skip the start: k >= start's index becomes k + 1.
        Cells are numbered row by row, index = y * width + x."""
        cells = self.width * self.height
        start_index = self.start[1] * self.width + self.start[0]
        k = int(self.np_random.integers(cells - 1))
        if k >= start_index:
            k += 1
        return k % self.width, k // self.width

    def _apply_action(self, i, action):
        """The step rule: turn first, then move one cell along the new heading unless a wall is in the
        way; a blocked move keeps the new heading."""
        h = (self._h[i] + ACTION_TURN[action]) % NUM_HEADINGS
        x = self._x[i] + HEADING_DX[h]
        y = self._y[i] + HEADING_DY[h]
        self._h[i] = h
        if 0 <= x < self.width and 0 <= y < self.height:
            self._x[i], self._y[i] = x, y

    def _write_observation(self, i):
        """Agent i's row of the observation buffer, laid out as grid.md's "Observations" table."""
        row = self._obs[i]
        row[0] = self._dest_x[i] - self._x[i]  # D_x - L_x
        row[1] = self._dest_y[i] - self._y[i]  # D_y - L_y
        if self.observation_size > 2:
            row[2:6] = 0.0
            row[2 + self._h[i]] = 1.0  # one-hot heading at 2 + h
        if self.observation_size > 6:
            row[6] = self._x[i]  # L_x
            row[7] = self._y[i]  # L_y

    def _observations(self, agents):
        return {a: self._obs[self._index[a]].copy() for a in agents}

    def __repr__(self):
        return (f"NumpyGridEnv(n_agents={len(self.possible_agents)}, width={self.width}, height={self.height}, "
                f"start={self.start}, start_heading={self.start_heading}, max_steps={self.max_steps}, "
                f"observation={self.observation!r}, reward={self.reward!r})")


# ---------------------------------------------------------------------------
# Demo: one episode of uniformly random actions, drawn frame by frame.


def _main(argv=None):
    import argparse

    parser = argparse.ArgumentParser(description="Play one random episode of imbue's grid in numpy and print it.")
    parser.add_argument("--agents", type=int, default=1, help="number of agents (default 1)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the destinations and the actions (default 0)")
    parser.add_argument("--width", type=int, default=6)
    parser.add_argument("--height", type=int, default=6)
    parser.add_argument("--max-steps", type=int, default=50)
    parser.add_argument("--observation", choices=sorted(OBSERVATION_SIZES), default="displacement")
    parser.add_argument("--reward", choices=REWARD_KINDS, default="distance")
    args = parser.parse_args(argv)

    env = NumpyGridEnv(args.agents, width=args.width, height=args.height, max_steps=args.max_steps,
                       observation=args.observation, reward=args.reward, render_mode="ansi")
    rng = np.random.default_rng(args.seed + 1)  # the policy's own stream, apart from the env's
    observations, _ = env.reset(seed=args.seed)
    print(env)
    for agent in env.possible_agents:
        print(f"{agent}: destination {env.destination(agent)}, observation {observations[agent].tolist()}")
    print(env.render())
    returns = dict.fromkeys(env.possible_agents, 0.0)
    while env.agents:
        actions = {a: int(rng.integers(NUM_ACTIONS)) for a in env.agents}
        observations, rewards, terminations, truncations, _ = env.step(actions)
        for agent, action in actions.items():
            returns[agent] += rewards[agent]
            ending = " arrived" if terminations[agent] else (" truncated" if truncations[agent] else "")
            print(f"{agent}: {ACTION_NAMES[action]:8s} -> pose {env.pose(agent)}, reward {rewards[agent]:.4f}, "
                  f"observation {observations[agent].tolist()}{ending}")
        print(env.render())
    for agent, total in returns.items():
        print(f"{agent}: return {total:.4f}, {'arrived' if env.arrived(agent) else 'did not arrive'}")
    env.close()


if __name__ == "__main__":
    _main()
