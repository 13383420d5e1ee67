"""Training imbue's learner on a user's own Python environment."""

import os
import signal

import numpy as np
import pytest

import imbue
from numpy_grid import NumpyGridEnv


@pytest.mark.long
def test_the_numpy_grid_characterizes_like_the_cpp_grid(tmp_path, config_path):
    # The same learner and budget on the C++ grid and on its numpy re-write:
    # both keep the prior "never turn left, straight 60%, right 40%".
    config = config_path("paper-single.toml")
    budget = {"train.iterations": 1000}
    cpp = imbue.train(config, overrides=budget, out=tmp_path / "cpp", progress=False)
    numpy_env = NumpyGridEnv.from_config(config)
    py = imbue.train(config, env=numpy_env, agents=[{"prior": [0.0, 0.6, 0.4]}], overrides=budget,
                     out=tmp_path / "py", progress=False)
    assert py.env_kind == "python" and py.action_names == ["left", "straight", "right"]
    cpp_report = imbue.evaluate(cpp, episodes=300)
    py_report = imbue.evaluate(py, episodes=300, env=numpy_env)
    for report in (cpp_report, py_report):
        agent = report["agents"][0]
        assert agent["forbidden_actions"] == 0
        frequencies = np.array(agent["action_frequencies"])
        assert np.abs(frequencies - [0.0, 0.6, 0.4]).sum() / 2 < 0.1
    # Comparable returns: both near the constrained optimum, far from a random policy's.
    random = imbue.evaluate(config, episodes=300, policy="random")
    assert py_report["mean_return"] > random["mean_return"] + 20
    assert abs(py_report["mean_return"] - cpp_report["mean_return"]) < 5
    # The user's own object was copied, not stepped.
    assert numpy_env.agents == []


def test_a_python_env_trains_deterministically_and_resumes(tmp_path, config_path):
    config = config_path("paper-dual.toml")
    settings = {"train.iterations": 12, "train.test_interval": 4, "train.checkpoint_interval": 4,
                "algo.hidden_width": 32}
    agents = [{"prior": [0.0, 0.6, 0.4]}, {"prior": [0.4, 0.6, 0.0], "lambda": 1.0}]
    make = lambda: NumpyGridEnv.from_config(config, seed=3)  # noqa: E731 - a factory, as users write one
    a = imbue.train(config, env=make, agents=agents, overrides=settings, out=tmp_path / "a", progress=False)
    b = imbue.train(config, env=make, agents=agents, overrides=settings, out=tmp_path / "b", progress=False)
    x = np.random.default_rng(0).normal(size=(16, 8)).astype(np.float32)
    for i in range(2):
        np.testing.assert_array_equal(a.policies[i].probabilities(x), b.policies[i].probabilities(x))
    assert a.priors == [[0.0, 0.6, 0.4], [0.4, 0.6, 0.0]]

    stopped = imbue.train(config, env=make, agents=agents, overrides=settings, out=tmp_path / "c",
                          progress=lambda p: p["iteration"] < 6)
    assert stopped.outcome["iteration"] == 6
    with pytest.raises(RuntimeError, match="pass it"):
        imbue.resume(tmp_path / "c", progress=False)  # without the environment
    resumed = imbue.resume(tmp_path / "c", progress=False, env=make)
    assert resumed.outcome["iteration"] == 12
    # A loaded run has its policies without the environment, but evaluating needs it.
    loaded = imbue.load(tmp_path / "a")
    assert loaded.policies[1].act(x).shape == (16,)
    with pytest.raises(RuntimeError, match="pass it"):
        imbue.evaluate(tmp_path / "a", episodes=3)
    assert imbue.evaluate(tmp_path / "a", episodes=3, env=make)["episodes"] == 3


class Broken(NumpyGridEnv):
    """Raises from step after a few steps."""

    def step(self, actions):
        if self.step_count >= 3:
            raise KeyError("the user's own bug")
        return super().step(actions)


class Continuous(NumpyGridEnv):
    def action_space(self, agent):
        return imbue.spaces.Box(-1, 1, (2,))


class WrongSize(NumpyGridEnv):
    def reset(self, seed=None, options=None):
        observations, infos = super().reset(seed=seed, options=options)
        return {a: o[:3] for a, o in observations.items()}, infos


class NonFinite(NumpyGridEnv):
    """Step 3 returns bad_reward as agent 0's reward, or bad_observation in its observation."""
    bad_reward = None
    bad_observation = None

    def step(self, actions):
        observations, rewards, terminations, truncations, infos = super().step(actions)
        if self.step_count == 3:
            agent = self.possible_agents[0]
            if self.bad_reward is not None:
                rewards[agent] = self.bad_reward
            if self.bad_observation is not None:
                observations[agent] = observations[agent].copy()
                observations[agent][1] = self.bad_observation
        return observations, rewards, terminations, truncations, infos


def test_a_non_finite_reward_or_observation_is_named_as_the_environments_not_as_divergence(tmp_path, config_path):
    # Issue 33, class 7: NaN, inf or 1e39 were reported as the learner diverging, with advice to lower its
    # learning rates.
    config = config_path("paper-single.toml")
    prior = [{"prior": [0.0, 0.6, 0.4]}]
    for k, (reward, observation, message) in enumerate([
            (float("nan"), None, r"gave agent .* the reward nan, which is not a finite float32"),
            (1e39, None, r"the reward 1e\+39, which is not a finite float32"),
            (None, float("inf"), r"observation\[1\] is inf, not a finite float32")]):
        NonFinite.bad_reward, NonFinite.bad_observation = reward, observation
        with pytest.raises(ValueError, match=message):
            imbue.train(config, env=NonFinite.from_config(config), agents=prior, out=tmp_path / f"r{k}",
                        progress=False)


class InterruptedOnce(NumpyGridEnv):
    """Sends this process SIGINT from inside one step, as a user's Ctrl-C lands: nearly always in the env."""
    steps = 0

    def step(self, actions):
        InterruptedOnce.steps += 1
        if InterruptedOnce.steps == 300:
            os.kill(os.getpid(), signal.SIGINT)
        return super().step(actions)


def test_ctrl_c_inside_a_python_env_step_ends_at_the_iteration_checkpointed_and_resumable(tmp_path, config_path):
    # Issue 33, class 8: the KeyboardInterrupt escaped from env.step with no checkpoint (and with
    # checkpoint_interval = 0 a resume started from iteration 0).
    config = config_path("paper-single.toml")
    settings = {"train.iterations": 12, "train.steps_per_iteration": 64, "train.checkpoint_interval": 0,
                "algo.hidden_width": 16, "algo.batch_size": 32}
    agents = [{"prior": [0.0, 0.6, 0.4]}]
    make = lambda: InterruptedOnce.from_config(config, seed=3)  # noqa: E731
    InterruptedOnce.steps = 0
    with pytest.raises(KeyboardInterrupt, match="checkpointed"):
        imbue.train(config, env=make, agents=agents, overrides=settings, out=tmp_path / "r", progress=False)
    # Step 300 is in iteration 5 (64 steps each, plus the testing episodes'): it ended, and was saved.
    resumed = imbue.resume(tmp_path / "r", progress=False, env=make)
    assert resumed.outcome["resumed_from"] >= 1
    assert resumed.outcome["iteration"] == 12
    # The handler is the caller's again: a later SIGINT raises as Python's default does.
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


class WrongTypes(NumpyGridEnv):
    """Step 3 returns `bad` in place of the part `where` names."""
    where = None
    bad = None

    def step(self, actions):
        parts = list(super().step(actions))
        if self.step_count == 3:
            if self.where == "result":
                return self.bad
            if self.where == "reward":
                parts[1] = {**parts[1], self.possible_agents[0]: self.bad}
            else:
                parts[{"observations": 0, "rewards": 1, "terminations": 2}[self.where]] = self.bad
        return tuple(parts)


def test_wrongly_typed_outputs_are_named_by_the_environment_and_the_field(tmp_path, config_path):
    # Issue 33, class 12: these reached the user as pybind11's "Unable to cast Python instance to C++ type"
    # or "'NoneType' object is not iterable", naming neither the environment nor the field.
    config = config_path("paper-single.toml")
    prior = [{"prior": [0.0, 0.6, 0.4]}]
    for k, (where, bad, message) in enumerate([
            ("reward", "abc", r"step's reward for agent \"agent_0\" is 'abc' \(str\), not a number"),
            ("observations", [1, 2], r"step's observations is a list, not a dict keyed by agent"),
            ("terminations", None, r"step's terminations is a NoneType, not a dict keyed by agent"),
            ("result", None, r"step returned a NoneType; the parallel API returns five dicts")]):
        WrongTypes.where, WrongTypes.bad = where, bad
        with pytest.raises(ValueError, match=message):
            imbue.train(config, env=WrongTypes.from_config(config), agents=prior, out=tmp_path / f"w{k}",
                        progress=False)


def test_wrongly_typed_arguments_are_named(tmp_path, config_path):
    env = imbue.make_env("grid")
    for seed in ("x", 1.5, -1, 2**64, True):
        with pytest.raises(ValueError, match=r"seed: expected an integer 0 to 2\*\*64 - 1"):
            env.reset(seed=seed)
        with pytest.raises(ValueError, match=r"seed: expected an integer 0 to 2\*\*64 - 1"):
            env.arrays.reset(seed)
    with pytest.raises(ValueError, match=r"num_envs: expected an integer, got 'x' \(str\)"):
        imbue.VectorEnv("grid", num_envs="x")
    with pytest.raises(ValueError, match=r"seed: expected an integer 0 to 2\*\*64 - 1, got 'x'"):
        imbue.VectorEnv("grid", num_envs=2).reset("x")
    with pytest.raises(ValueError, match=r"seed: expected 0 to \d+, got -1"):
        imbue.evaluate(config_path("paper-single.toml"), policy="random", seed=-1)


def test_bad_environments_raise_python_exceptions_naming_the_problem(tmp_path, config_path):
    config = config_path("paper-single.toml")
    prior = [{"prior": [0.0, 0.6, 0.4]}]
    with pytest.raises(KeyError, match="the user's own bug"):
        imbue.train(config, env=Broken.from_config(config), agents=prior, out=tmp_path / "a", progress=False)
    with pytest.raises(ValueError, match="needs discrete actions"):
        imbue.train(config, env=Continuous.from_config(config), agents=prior, out=tmp_path / "b", progress=False)
    with pytest.raises(ValueError, match="has 3 values, its observation space 8"):
        imbue.train(config, env=WrongSize.from_config(config), agents=prior, out=tmp_path / "c", progress=False)
    with pytest.raises(ValueError, match="2 given for an environment with 1 agents"):
        imbue.train(config, env=NumpyGridEnv.from_config(config), agents=prior * 2, out=tmp_path / "d")
    with pytest.raises(imbue.Error, match=r"agents\[0\]\.prior"):
        imbue.train(config, env=NumpyGridEnv.from_config(config), agents=[{"prior": [0.5, 0.5]}],
                    out=tmp_path / "e", progress=False)
    with pytest.raises(TypeError, match="parallel environment"):
        imbue.train(config, env=42, out=tmp_path / "f")


def test_a_class_is_a_factory(tmp_path, config_path):
    class SixBySix(NumpyGridEnv):
        def __init__(self):
            super().__init__(1, observation="full", reward="step", max_steps=50)

    run = imbue.train(config_path("paper-single.toml"), env=SixBySix, agents=[{"prior": [0.0, 0.6, 0.4]}],
                      overrides={"train.iterations": 3}, out=tmp_path / "r", progress=False)
    assert run.outcome["iteration"] == 3
    metrics = run.metrics()
    assert metrics["iteration"].dtype == np.int64 and metrics["iteration"].tolist() == [1, 2, 3]


class Corridor:
    """Two walkers on a line, without a max_steps attribute: the horizon is
    the caller's to give, once."""

    possible_agents = ["near", "far"]

    def observation_space(self, agent):
        return imbue.spaces.Box(0.0, 1.0, (2,))

    def action_space(self, agent):
        return imbue.spaces.Discrete(3)  # back, stay, forward

    def reset(self, seed=None, options=None):
        self.agents = list(self.possible_agents)
        self.position = {"near": 0, "far": 0}
        self.t = 0
        return {a: self._observe(a) for a in self.agents}, {a: {} for a in self.agents}

    def _observe(self, agent):
        return np.array([self.position[agent] / 6, self.t / 10], dtype=np.float32)

    def step(self, actions):
        self.t += 1
        for agent, action in actions.items():
            self.position[agent] = min(6, max(0, self.position[agent] + int(action) - 1))
        rewards = {a: 1.0 if self.position[a] == 6 else -0.1 for a in actions}
        terminations = {a: self.position[a] == 6 for a in actions}
        truncations = {a: False for a in actions}
        observations = {a: self._observe(a) for a in actions}
        self.agents = [a for a in self.agents if not terminations[a]]
        return observations, rewards, terminations, truncations, {a: {} for a in actions}


def test_a_run_carries_its_environment_and_its_horizon(tmp_path):
    agents = [{"prior": [0.0, 0.3, 0.7]}, {"prior": [0.2, 0.4, 0.4]}]
    settings = {"train.iterations": 8, "train.steps_per_iteration": 32, "train.test_interval": 4,
                "train.checkpoint_interval": 4, "algo.hidden_width": 16}
    run = imbue.train(env=Corridor, agents=agents, max_steps=9, overrides=settings, out=tmp_path / "a",
                      progress=False)
    assert run.config_dict["env"]["max_steps"] == 9
    # The Run from imbue.train evaluates with the environment it was trained on.
    carried = imbue.evaluate(run, episodes=4)
    assert carried == run.evaluate(episodes=4)
    # A run directory with the environment given again: the recorded horizon, not a second max_steps=.
    assert imbue.evaluate(tmp_path / "a", episodes=4, env=Corridor) == carried
    assert all(t["steps"] <= 9 for t in imbue.evaluate(run, episodes=4, trajectories=True)["trajectories"])
    # Another horizon would characterize other episodes, or resume another training: refused, by name.
    with pytest.raises(imbue.Error, match="horizon of 9 steps, the environment given has 12"):
        imbue.evaluate(tmp_path / "a", episodes=4, env=Corridor, max_steps=12)
    stopped = imbue.train(env=Corridor, agents=agents, max_steps=9, overrides=settings, out=tmp_path / "b",
                          progress=lambda p: p["iteration"] < 4)
    assert stopped.outcome["iteration"] == 4
    with pytest.raises(imbue.Error, match="horizon of 9 steps, the environment given has 5"):
        imbue.resume(tmp_path / "b", progress=False, env=Corridor, max_steps=5)
    resumed = imbue.resume(stopped, progress=False)  # the stopped Run still holds its environment
    assert resumed.outcome["iteration"] == 8
    # (Not the same bits as straight through: a Python environment restarts its episode on a resume.)
    assert imbue.evaluate(resumed, episodes=4)["episodes"] == 4
