"""The built-in environments behind PettingZoo's parallel API, their array
views and the vector environment."""

import numpy as np
import pytest

import imbue

# Every built-in kind, with settings that change its shape.
CASES = [
    ("grid", {}, None),
    ("grid", {"agents": 2, "width": 4, "height": 5, "observation": "full", "max_steps": 12}, None),
    ("spread", {}, None),
    ("spread", {"agents": 2, "local_ratio": 0.3, "max_cycles": 7}, None),
    ("portfolio", {}, None),
    ("portfolio", {"agents": 2, "mode": "household", "horizon_months": 24, "return_lookback": 1}, None),
    (None, {}, "paper-dual.toml"),
    (None, {}, "advisors.toml"),
]


def make(case, config_path):
    kind, settings, config = case
    settings = dict(settings)
    agents = settings.pop("agents", None)
    return imbue.make_env(kind, agents=agents, config=config_path(config) if config else None, **settings)


@pytest.mark.parametrize("case", CASES, ids=lambda c: c[2] or f"{c[0]}-{len(c[1])}")
def test_parallel_api_contract(case, config_path):
    env = make(case, config_path)
    assert env.agents == []
    observations, infos = env.reset(seed=5)
    assert set(observations) == set(env.possible_agents) == set(infos)
    assert env.agents == env.possible_agents
    for agent, obs in observations.items():
        assert obs.dtype == np.float32
        assert env.observation_space(agent).contains(obs)
    rng = np.random.default_rng(0)
    steps = 0
    while env.agents:
        live = list(env.agents)
        actions = {a: int(rng.integers(env.action_space(a).n)) for a in live}
        observations, rewards, terminations, truncations, infos = env.step(actions)
        steps += 1
        for d in (observations, rewards, terminations, truncations, infos):
            assert set(d) == set(live)
        for agent in live:
            assert env.observation_space(agent).contains(observations[agent])
            assert isinstance(rewards[agent], float)
            gone = terminations[agent] or truncations[agent]
            assert (agent not in env.agents) == gone
        assert steps <= env.max_steps
    # Every agent left by termination or by truncation at the step limit.
    assert steps == env.max_steps or not any(truncations.values())
    with pytest.raises(RuntimeError, match="call reset"):
        env.step({})


@pytest.mark.parametrize("case", CASES, ids=lambda c: c[2] or f"{c[0]}-{len(c[1])}")
def test_seeding_reproduces(case, config_path):
    def episode(seed):
        env = make(case, config_path)
        observations, _ = env.reset(seed=seed)
        trace = [np.concatenate(list(observations.values()))]
        rng = np.random.default_rng(1)
        for _ in range(3):  # episodes continue the env's own stream after a seeded reset
            while env.agents:
                observations, rewards, *_ = env.step({a: int(rng.integers(env.action_space(a).n)) for a in env.agents})
                trace.append(np.array(list(rewards.values())))
            observations, _ = env.reset()
            trace.append(np.concatenate(list(observations.values())))
        return np.concatenate(trace)

    a, b, c = episode(11), episode(11), episode(12)
    np.testing.assert_array_equal(a, b)
    assert a.shape != c.shape or not np.array_equal(a, c)


def test_spaces_and_names():
    env = imbue.make_env("spread", agents=3)
    assert env.possible_agents == ["agent_0", "agent_1", "agent_2"]
    assert env.observation_space("agent_1").shape == (18,)
    assert env.action_space("agent_0").n == 5
    assert env.action_names == ["noop", "left", "right", "down", "up"]
    assert env.max_steps == 25
    env.reset(seed=1)
    assert "agent 0" in env.render()


def test_a_fresh_spread_is_v3_and_a_stated_version_is_kept():
    # A config file without env.version reads as v2 (stored runs); a new environment is PettingZoo's v3.
    assert "version = 3" in imbue.make_env("spread")._env.to_toml()
    assert "version = 2" in imbue.make_env("spread", version=2)._env.to_toml()


def test_a_new_environments_defaults_come_from_the_registry():
    # Issue 32, item 2: Python asks the C++ registry (EnvKind::default_agents, new_env_toml) rather than
    # repeating its figures.
    from imbue import _imbue
    for kind in ("grid", "spread", "portfolio"):  # ("python" is a Python environment's, made by imbue.train)
        agents, toml_lines = _imbue.env_kind_defaults(kind)
        assert imbue.make_env(kind).max_num_agents == agents
        for line in toml_lines.splitlines():
            assert line in imbue.make_env(kind)._env.to_toml()
    assert _imbue.env_kind_defaults("spread") == (3, "version = 3\n")


def test_steps_only_live_agents_and_refuses_bad_actions(config_path):
    env = imbue.make_env(config=config_path("paper-dual.toml"))
    env.reset(seed=3)
    with pytest.raises(ValueError, match="no action for live agent"):
        env.step({"agent_0": 1})
    with pytest.raises(ValueError, match="not an integer in 0..2"):
        env.step({"agent_0": 1, "agent_1": 3})
    for unreadable in ("x", None, [1, 2]):  # named by the same message, not by int()'s own
        with pytest.raises(ValueError, match=r"agent_1's action .* is not an integer in 0..2"):
            env.step({"agent_0": 1, "agent_1": unreadable})
    with pytest.raises(ValueError, match="not live agents"):
        env.step({"agent_0": 1, "agent_1": 1, "agent_7": 0})


def test_bad_settings_raise_imbue_errors_naming_the_key():
    with pytest.raises(imbue.Error, match=r'did you mean "grid"'):
        imbue.make_env("gird")
    with pytest.raises(imbue.Error, match=r"env\.widht"):
        imbue.make_env("grid", widht=5)
    with pytest.raises(imbue.Error, match=r"env\.width"):
        imbue.make_env("grid", width=-3)
    with pytest.raises(imbue.Error, match="agents"):
        imbue.make_env("spread", agents=0)


def test_array_view_is_imbues_buffer_updated_in_place():
    env = imbue.make_env("spread", agents=3)
    env.reset(seed=2)
    view = env.arrays.observations
    assert view.shape == (3, 18) and not view.flags.writeable and not view.flags.owndata
    assert np.shares_memory(view, env.arrays.observations)
    before = view.copy()
    env.arrays.step(np.array([2, 2, 2], dtype=np.int32))
    assert not np.array_equal(before, view)  # the same array, changed by the step
    np.testing.assert_array_equal(view, env.arrays.observations)
    np.testing.assert_array_equal(view[0], env.state()[:18])


def test_vector_env_auto_resets_and_reproduces():
    def run(seed):
        venv = imbue.VectorEnv("spread", num_envs=6, agents=3, max_cycles=5)
        obs = venv.reset(seed=seed).copy()
        assert obs.shape == (6, 54)
        rng = np.random.default_rng(0)
        rewards = []
        for step in range(12):
            o, r, term, trunc = venv.step(rng.integers(0, 5, size=(6, 3)))
            rewards.append(r.copy())
            ends = (step + 1) % 5 == 0
            assert venv.done.all() == ends and trunc.all() == ends and not term.any()
            if ends:
                # The copies restarted: at rest, where the ended episode was moving.
                assert np.all(o[:, 0:2] == 0) and np.any(venv.final_observations[:, 0:2] != 0)
        return obs, np.array(rewards)

    a, b, c = run(4), run(4), run(5)
    np.testing.assert_array_equal(a[1], b[1])
    assert not np.array_equal(a[0], c[0])
    # Copies are distinct streams.
    assert len({tuple(row) for row in a[0]}) == 6


def test_vector_env_copies_step_like_single_envs(config_path):
    # Each copy is the environment a single Env would be with copy k's seed,
    # reset to its next episode whenever one ends.
    config = config_path("paper-dual.toml")
    toml_text, agents = imbue.envs._definition_args(None, None, config, {})
    venv = imbue.VectorEnv(num_envs=4, config=config)
    venv.reset(seed=9)
    singles = [imbue._imbue.Env(toml_text, agents) for _ in range(4)]
    for env, seed in zip(singles, imbue._imbue.vector_seeds(9, 4)):
        env.reset(seed)
    rng = np.random.default_rng(3)
    ended = 0
    for _ in range(300):
        actions = rng.integers(0, 3, size=(4, 2)).astype(np.int32)
        observations, rewards, terminated, truncated = venv.step(actions)
        for k, env in enumerate(singles):
            env.step(actions[k])
            np.testing.assert_array_equal(rewards[k], env.rewards)
            np.testing.assert_array_equal(terminated[k], env.terminated)
            assert truncated[k] == (env.truncated and not env.terminated.all())
            assert venv.done[k] == env.done
            if env.done:
                ended += 1
                np.testing.assert_array_equal(venv.final_observations[k], env.observations.reshape(-1))
                env.reset()
            np.testing.assert_array_equal(observations[k], env.observations.reshape(-1))
    assert ended > 10
    with pytest.raises(ValueError, match="expected 8 actions"):
        venv.step(np.zeros(3, dtype=np.int32))


def test_integers_of_any_width_are_refused_out_of_range_never_wrapped(config_path):
    # Issue 33, class 11: 2**32 + 2 was cast to a C int and executed as action 2.
    env = imbue.make_env(config=config_path("paper-single.toml"))
    env.reset(seed=1)
    before = env.arrays.observations.copy()
    for wide in (np.array([2**32 + 2], dtype=np.int64), np.array([2**63 + 2], dtype=np.uint64),
                 np.array([-2**32 + 1], dtype=np.int64)):
        with pytest.raises(ValueError, match=r"actions\[0\] = .*not an action"):
            env.arrays.step(wide)
    np.testing.assert_array_equal(before, env.arrays.observations)
    env.arrays.step(np.array([1], dtype=np.int64))  # in range at 64 bits: fine
    venv = imbue.VectorEnv(num_envs=2, config=config_path("paper-dual.toml"))
    venv.reset(seed=2)
    with pytest.raises(ValueError, match=r"actions\[3\] = 4294967297"):
        venv.step(np.array([[1, 1], [1, 2**32 + 1]], dtype=np.int64))


def test_array_interfaces_refuse_what_they_would_misread(config_path):
    env = imbue.make_env(config=config_path("paper-single.toml"))
    env.reset(seed=1)
    with pytest.raises(TypeError, match="expected integers"):
        env.arrays.step(np.array([1.7]))
    for _ in range(env.max_steps):
        env.arrays.step(np.array([1], dtype=np.int32))
        if env.arrays.done:
            break
    with pytest.raises(RuntimeError, match="episode has ended"):
        env.arrays.step(np.array([1], dtype=np.int32))

    venv = imbue.VectorEnv(num_envs=3, config=config_path("paper-dual.toml"))
    venv.reset(seed=2)
    venv.step(np.ones((3, 2), dtype=np.int32))
    before = venv.observations.copy()
    with pytest.raises(IndexError, match="copy 2's agent 1 has action 7"):
        venv.step(np.array([[1, 1], [1, 1], [1, 7]], dtype=np.int32))
    np.testing.assert_array_equal(before, venv.observations)  # no copy moved
    with pytest.raises(TypeError, match="expected integers"):
        venv.step(np.full((3, 2), 1.0))
