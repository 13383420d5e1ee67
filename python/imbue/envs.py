"""imbue's built-in environments as PettingZoo-style parallel environments,
and as arrays for speed.

    env = imbue.make_env("spread", agents=3)
    observations, infos = env.reset(seed=1)
    while env.agents:
        actions = {agent: env.action_space(agent).sample() for agent in env.agents}
        observations, rewards, terminations, truncations, infos = env.step(actions)

`env.arrays` is the same environment without dicts: numpy arrays that view
imbue's own buffers (no copy), updated in place by every step. `VectorEnv`
steps many copies with one call.
"""

import tomllib

import numpy as np

from . import _imbue, _toml, spaces

def _kind_defaults(kind):
    """(agents, settings) a new environment of the kind gets where the caller gives none, as the C++ registry
    states them (EnvKind::default_agents and new_env_toml: spread has 3 agents and is v3, where a stored run
    without env.version reads as v2)."""
    if kind not in _imbue.env_kinds():
        return 1, {}  # The config reader refuses the kind, naming the ones it knows.
    agents, toml_lines = _imbue.env_kind_defaults(kind)
    return agents, tomllib.loads(toml_lines)


def _integer(value, name, low=None, high=None):
    """value as an int in [low, high], or a ValueError naming the argument:
    int() would take 1.9 as 1, its message ("invalid literal for int()") names
    nothing, and pybind11's for a value out of range names nothing either."""
    if isinstance(value, bool) or not hasattr(value, "__index__"):
        raise ValueError(f"{name}: expected an integer, got {value!r} ({type(value).__name__})")
    value = value.__index__()
    if (low is not None and value < low) or (high is not None and value > high):
        raise ValueError(f"{name}: expected {low} to {high}, got {value}")
    return value

def _env_toml(kind, settings):
    return _toml.dumps(dict({"kind": kind}, **settings))


def _definition_args(kind, agents, config, settings):
    """The [env] table's TOML and the agent count, from a kind and settings or from a config."""
    if config is not None:
        from .training import config_toml  # noqa: PLC0415 - avoids an import cycle

        text = config_toml(config)
        table = tomllib.loads(text)
        env_table = dict(table.get("env", {}))
        env_table.update(settings)
        if kind is not None:
            env_table["kind"] = kind
        env_table.setdefault("kind", "grid")
        n = agents if agents is not None else len(table.get("agents", [])) or 1
        return _toml.dumps(env_table), n
    kind = kind or "grid"
    default_agents, fresh = _kind_defaults(kind)
    n = agents if agents is not None else default_agents
    return _env_toml(kind, dict(fresh, **settings)), n


class ParallelEnv:
    """One of imbue's environments behind PettingZoo's parallel API.

    Agents are named "agent_0", "agent_1", ...; an agent leaves `agents` when
    it terminates or when the episode is truncated, as the parallel API says.
    Observations are float32 arrays of the agent's observation size; actions
    are integers in [0, num_actions).
    """

    metadata = {"render_modes": ["ansi"], "is_parallelizable": True}

    def __init__(self, kind=None, agents=None, config=None, render_mode=None, **settings):
        toml_text, n = _definition_args(kind, agents, config, settings)
        self._env = _imbue.Env(toml_text, n)
        spec = self._env.spec
        self.spec = spec
        self.kind = tomllib.loads(toml_text)["kind"]
        self.metadata = dict(self.metadata, name=f"imbue_{self.kind}")
        self.render_mode = render_mode
        self.possible_agents = [f"agent_{i}" for i in range(spec["num_agents"])]
        self.agents = []
        self.action_names = list(spec["action_names"])
        self.max_steps = spec["max_steps"]
        self._index = {name: i for i, name in enumerate(self.possible_agents)}
        self._offsets = np.concatenate([[0], np.cumsum(spec["observation_sizes"])]).astype(int)
        self._observation_spaces = {a: spaces.box(s) for a, s in zip(self.possible_agents, spec["observation_sizes"])}
        self._action_spaces = {a: spaces.discrete(spec["num_actions"]) for a in self.possible_agents}
        self._actions = np.zeros(spec["num_agents"], dtype=np.int32)
        self.arrays = self._env

    @property
    def num_agents(self):
        return len(self.agents)

    @property
    def max_num_agents(self):
        return len(self.possible_agents)

    @property
    def unwrapped(self):
        """The environment itself, which wraps no other (PettingZoo's ParallelEnv.unwrapped)."""
        return self

    def observation_space(self, agent):
        return self._observation_spaces[agent]

    def action_space(self, agent):
        return self._action_spaces[agent]

    def _observation(self, i):
        flat = self._env.observations.reshape(-1)
        return flat[self._offsets[i]:self._offsets[i + 1]].copy()

    def reset(self, seed=None, options=None):
        """Starts an episode: reseeded when `seed` is given, otherwise the next
        one of the environment's own stream. Returns (observations, infos)."""
        self._env.reset(seed)  # Checked there: an integer 0 to 2**64 - 1, or None.
        self.agents = list(self.possible_agents)
        observations = {a: self._observation(i) for i, a in enumerate(self.possible_agents)}
        return observations, {a: {} for a in self.agents}

    def step(self, actions):
        """One step from a dict {agent: action} holding every live agent.
        Returns (observations, rewards, terminations, truncations, infos),
        each keyed by the agents that were live before the step."""
        if not self.agents:
            raise RuntimeError("step: the episode has ended (no live agents); call reset()")
        live = self.agents
        missing = [a for a in live if a not in actions]
        if missing:
            raise ValueError(f"step: no action for live agent(s) {missing}")
        unknown = [a for a in actions if a not in self._index or a not in live]
        if unknown:
            raise ValueError(f"step: {unknown} are not live agents (live: {live})")
        self._actions[:] = 0
        for agent, action in actions.items():
            try:
                a = int(action)
            except (TypeError, ValueError):
                a = None  # a string, None, an array of several values: named below, not by int()'s message
            if a is None or a != action or not 0 <= a < self.spec["num_actions"]:
                raise ValueError(f"step: {agent}'s action {action!r} is not an integer in 0..{self.spec['num_actions'] - 1}")
            self._actions[self._index[agent]] = a
        self._env.step(self._actions)
        rewards_all = self._env.rewards
        terminated_all = self._env.terminated
        truncated = self._env.truncated
        observations, rewards, terminations, truncations, infos = {}, {}, {}, {}, {}
        for agent in live:
            i = self._index[agent]
            observations[agent] = self._observation(i)
            rewards[agent] = float(rewards_all[i])
            terminations[agent] = bool(terminated_all[i])
            truncations[agent] = bool(truncated and not terminated_all[i])
            infos[agent] = {}
        self.agents = [a for a in live if not (terminations[a] or truncations[a])]
        return observations, rewards, terminations, truncations, infos

    def render(self):
        """A text picture of the environment (render mode "ansi")."""
        return self._env.render()

    def state(self):
        """Every agent's observation, concatenated (a copy)."""
        return self._env.observations.reshape(-1).copy()

    def close(self):
        pass

    def __repr__(self):
        return f"ParallelEnv({self.metadata['name']}, agents={self.possible_agents})"


def make_env(kind=None, agents=None, config=None, render_mode=None, **settings):
    """One of imbue's environments as a PettingZoo-style parallel environment.

    kind: "grid", "spread", "portfolio" (imbue.env_kinds() lists them); agents: how many
    (default 1, 3 for spread); settings: the kind's [env] keys (width=8,
    local_ratio=0.3, ...), checked as a config's are. config: a config file
    path or dict whose [env] table and agent count to use instead.
    """
    return ParallelEnv(kind=kind, agents=agents, config=config, render_mode=render_mode, **settings)


class VectorEnv:
    """num_envs copies of one environment stepped by one call, reset
    automatically when their episode ends (gymnasium's vector convention).

    Arrays view imbue's buffers and change in place: observations
    [num_envs, total_observation_size], rewards and terminated
    [num_envs, num_agents], truncated and done [num_envs];
    final_observations holds, where done, the observation an episode ended on.
    """

    def __init__(self, kind=None, num_envs=64, agents=None, config=None, **settings):
        toml_text, n = _definition_args(kind, agents, config, settings)
        self._env = _imbue.VectorEnv(toml_text, n, _integer(num_envs, "num_envs"))
        self.spec = self._env.spec
        self.num_envs = self._env.num_envs
        # The buffers never move: their views are made once.
        e = self._env
        self.observations, self.rewards, self.terminated = e.observations, e.rewards, e.terminated
        self.truncated, self.done, self.final_observations = e.truncated, e.done, e.final_observations
        self._step = e.step

    def reset(self, seed=0):
        """Reseeds every copy: copy k with imbue._imbue.vector_seeds(seed, num_envs)[k]."""
        self._env.reset(seed)
        return self._env.observations

    def step(self, actions):
        """actions: integers [num_envs, num_agents]. Returns (observations,
        rewards, terminated, truncated), views updated in place."""
        self._step(actions)
        return self.observations, self.rewards, self.terminated, self.truncated
