"""Training, loading and evaluating runs from Python.

    run = imbue.train("configs/paper-single.toml", overrides={"seed": 2}, out="runs/s2")
    run.policies[0].act(observations)          # batched numpy in, actions out
    report = imbue.evaluate("runs/s2", episodes=1000)

Everything runs in imbue's C++ core with the GIL released; results are plain
dicts and numpy arrays (pandas.DataFrame(run.metrics()) makes a table).
"""

import contextlib
import copy
import csv
import json
import os
import signal
import threading
import tomllib

import numpy as np

from . import _imbue, _toml
from .envs import _integer
from .progress import TextProgress


def config_toml(config):
    """A config (a TOML file's path, TOML text is not accepted, or a dict) as TOML text and its name for messages."""
    return _config_text(config)[0]


def _config_text(config):
    if isinstance(config, dict):
        return _toml.dumps(config), "<config dict>"
    if isinstance(config, (str, os.PathLike)):
        path = os.fspath(config)
        if not os.path.isfile(path):
            raise FileNotFoundError(f"{path}: no such config file")
        with open(path, encoding="utf-8") as f:
            return f.read(), path
    raise TypeError(f"config: expected a path or a dict, got {type(config).__name__}")


def _overrides(overrides):
    """--set style overrides from a dict {"train.iterations": 100} or a list of "key=value" strings."""
    if overrides is None:
        return []
    if isinstance(overrides, dict):
        return [_toml.override(k, v) for k, v in overrides.items()]
    if isinstance(overrides, str):
        return [overrides]
    return [str(o) for o in overrides]


def _progress(progress):
    if progress is True:
        return TextProgress()
    if progress is False or progress is None:
        return None
    if not callable(progress):
        raise TypeError("progress: expected True, False, None or a callable taking a progress dict")
    return progress


@contextlib.contextmanager
def _interrupts_at_iteration_ends(progress):
    """Ctrl-C during training ends the run as the CLI's does: at the end of the iteration, checkpointed, then
    KeyboardInterrupt. Python raises KeyboardInterrupt wherever the interpreter is when the signal comes, and
    with a Python environment that is nearly always inside its step, whose exception then tore through the
    trainer before any checkpoint (issue 33). So while training, SIGINT only records itself; the progress
    callback imbue calls after each iteration says stop. Yields the progress callable to pass on."""
    if threading.current_thread() is not threading.main_thread():
        yield progress  # signal handlers belong to the main thread; elsewhere nothing changes
        return
    received = []

    def record(signum, frame):
        received.append(signum)

    def checked(metrics):
        if received:
            return False
        return True if progress is None else progress(metrics)

    previous = signal.signal(signal.SIGINT, record)
    try:
        yield checked
    finally:
        signal.signal(signal.SIGINT, previous)
    if received:
        raise KeyboardInterrupt("training interrupted: the run was checkpointed at the end of its iteration; "
                                "imbue.resume(run_dir) continues it")


def _env_factory(env):
    """A zero-argument callable making fresh copies of the user's environment:
    one to read its spec from, then one per environment imbue runs (a trainer
    runs two: training and testing; with train.stop_when = "characterized",
    one more for each check of the stopping rule). An environment object is copied with
    copy.deepcopy (the object itself is never stepped); a callable (a class,
    a function) is called."""
    if env is None:
        return None
    if hasattr(env, "possible_agents") and not isinstance(env, type):
        return lambda: copy.deepcopy(env)
    if callable(env):
        return env
    raise TypeError("env: expected a PettingZoo-style parallel environment or a callable returning one")


def _python_env_config(config, env, agents):
    """The config for training on a Python environment: the base config's
    settings (or imbue's defaults), [env] kind "python", and one [[agents]]
    table per agent (uniform prior and lambda 0 where `agents` names none)."""
    base = {}
    if config is not None:
        text, _ = _config_text(config)
        base = tomllib.loads(text)
    base["env"] = {"kind": "python"}
    sample = _env_factory(env)()
    names = list(sample.possible_agents)
    if agents is None:
        if base.get("agents") and len(base["agents"]) != len(names):
            raise ValueError(f"the config has {len(base['agents'])} [[agents]] tables for an environment with "
                             f"{len(names)} agents ({names}); pass agents=[...] with one dict per agent")
        agents = base.get("agents") or [{} for _ in names]
    if len(agents) != len(names):
        raise ValueError(f"agents: {len(agents)} given for an environment with {len(names)} agents ({names})")
    tables = []
    for name, agent in zip(names, agents):
        table = dict(agent)
        if "prior" not in table:
            n = sample.action_space(name).n
            table["prior"] = [1.0 / n] * n
            table.setdefault("lambda", 0.0)
        tables.append(table)
    base["agents"] = tables
    base.setdefault("name", type(sample).__name__)
    return _toml.dumps(base)


def train(config=None, overrides=None, out=None, progress=True, overwrite=False, env=None, agents=None,
          max_steps=None):
    """Trains a run and returns it (a Run).

    config: a config file's path or a dict (the TOML file's structure).
    overrides: {"train.iterations": 100, "agents[0].prior": [...]} or
        ["train.iterations=100", ...], applied as `imbue train --set` does.
    out: the run directory (default runs/NAME-seedSEED).
    progress: True for a text progress bar, a callable taking a dict
        (iteration, iterations, env_steps, test_return, ...) that returns
        False to stop the run (it is checkpointed first: imbue.resume
        continues it), or False for silence.
    overwrite: replace an existing run directory's run.
    env: train on your own PettingZoo-style parallel environment (discrete
        actions, flat float observations), or a callable making one; config
        then supplies the learner's settings only.
    agents: with env, one dict per agent: {"prior": [...], "lambda": 0.5}.
    max_steps: with env, the episode horizon if the env has no max_steps or
        max_cycles attribute.

    Raises imbue.Error with imbue's message for a bad config; a Python
    environment's own exceptions come through unchanged.
    """
    factory = _env_factory(env)
    if factory is not None:
        text, source = _python_env_config(config, env, agents), "<config for a Python environment>"
    else:
        if agents is not None:
            raise ValueError("agents: only with env= (a config's [[agents]] tables set a built-in environment's agents)")
        if config is None:
            raise ValueError("train: give a config (a path or a dict), or env= to train on your own environment")
        text, source = _config_text(config)
    try:
        with _interrupts_at_iteration_ends(_progress(progress)) as on_iteration:
            outcome = _imbue.train(text, source, _overrides(overrides), "" if out is None else os.fspath(out),
                                   bool(overwrite), on_iteration, factory, int(max_steps or 0))
    except _imbue.Error as error:
        if "already holds a run" in str(error):
            raise _imbue.Error(f"{error} (from Python: imbue.resume(run_dir) continues it, overwrite=True starts "
                               "over)") from None
        raise
    return Run(outcome["run_dir"], outcome=outcome, env=env)


def resume(run_dir, progress=True, env=None, max_steps=None):
    """Continues a stopped or interrupted run from its checkpoint (as
    `imbue train --resume`). A run directory on a Python environment needs
    env= again (a Run that imbue.train returned holds it), and runs on the
    horizon its config.toml records; the environment restarts with a fresh
    episode (a Python object's state is not in the checkpoint), everything
    else continues exactly."""
    # A Run from imbue.train(env=...) carries its environment: resuming it needs no env= again.
    if env is None and isinstance(run_dir, Run):
        env = run_dir._env
    path = os.fspath(run_dir.dir if isinstance(run_dir, Run) else run_dir)
    with _interrupts_at_iteration_ends(_progress(progress)) as on_iteration:
        outcome = _imbue.resume(path, on_iteration, _env_factory(env), int(max_steps or 0))
    return Run(outcome["run_dir"], outcome=outcome, env=env)


class Policy:
    """One agent's trained policy mu_i."""

    def __init__(self, run, agent):
        self._run = run
        self.agent = agent

    @property
    def prior(self):
        return np.asarray(self._run.priors[self.agent])

    def probabilities(self, observations):
        """mu_i(o): float32 [batch, num_actions] for observations [batch, observation_size] (or one [observation_size])."""
        return self._run.probabilities(self.agent, np.asarray(observations, dtype=np.float32))

    def act(self, observations):
        """The deterministic policy's actions (the most probable, first of ties): int [batch] (or one int)."""
        actions = self._run.act(self.agent, np.asarray(observations, dtype=np.float32))
        return int(actions) if np.ndim(actions) == 0 else actions

    def __repr__(self):
        return f"Policy(agent {self.agent}, prior {self.prior.round(3).tolist()})"


class Run:
    """A run directory: its config, policies, metrics and summary."""

    def __init__(self, run_dir, outcome=None, env=None):
        self.dir = os.fspath(run_dir)
        self.outcome = outcome
        self._env = env
        self._run = _imbue.Run(self.dir)
        self.config = self._run.config_toml
        self.spec = self._run.spec
        self.env_kind = self._run.env_kind
        self.num_agents = self._run.num_agents
        self.priors = self._run.priors
        self.action_names = self.spec["action_names"]
        self.policies = [Policy(self._run, i) for i in range(self.num_agents)]

    @property
    def config_dict(self):
        return tomllib.loads(self.config)

    @property
    def summary(self):
        """summary.json as a dict (None until the run is complete)."""
        path = os.path.join(self.dir, "summary.json")
        if not os.path.exists(path):
            return None
        with open(path, encoding="utf-8") as f:
            return json.load(f)

    def metrics(self):
        """metrics.csv as {column: numpy array}, one entry per iteration."""
        with open(os.path.join(self.dir, "metrics.csv"), encoding="utf-8", newline="") as f:
            rows = list(csv.reader(f))
        header, body = rows[0], rows[1:]
        columns = {}
        for j, name in enumerate(header):
            values = [row[j] if j < len(row) else "" for row in body]
            try:
                columns[name] = np.array([int(v) for v in values], dtype=np.int64)
            except ValueError:
                try:
                    columns[name] = np.array([float(v) if v != "" else np.nan for v in values])
                except ValueError:
                    columns[name] = np.array(values)
        return columns

    def evaluate(self, episodes=1000, seed=12345, policy="argmax", trajectories=False, env=None):
        """imbue.evaluate of this run."""
        return evaluate(self, episodes=episodes, seed=seed, policy=policy, trajectories=trajectories, env=env)

    def __repr__(self):
        return f"Run({self.dir!r}, {self.env_kind}, {self.num_agents} agents)"


def load(run_dir):
    """A trained run's policies, read from its checkpoint."""
    return Run(run_dir)


def evaluate(run, episodes=1000, seed=12345, policy="argmax", trajectories=False, env=None, max_steps=None):
    """The characterization of a run's policy (as `imbue eval --json`) as a dict.

    run: a run directory, or, for the baselines policy="random" or
        "scripted", a config file's path.
    policy: "argmax" (the deterministic policy), "sample" (actions drawn from
        mu), "random" or "scripted" (baselines needing no model).
    trajectories: also return every episode's record under "trajectories".
    env: the Python environment a run was trained on (needed to evaluate it;
        a Run returned by imbue.train(env=...) or imbue.resume carries it).
    """
    if env is None and isinstance(run, Run):
        env = run._env
    path = os.fspath(run.dir if isinstance(run, Run) else run)
    config_path = path if os.path.isfile(path) else ""
    if config_path and policy not in ("random", "scripted"):
        raise ValueError(f"{path}: a config file can only be evaluated with policy \"random\" or \"scripted\"; "
                         "pass a run directory")
    text, records = _imbue.evaluate("" if config_path else path, config_path, _integer(episodes, "episodes", 1, 2**31 - 1),
                                    _integer(seed, "seed", 0, 2**64 - 1), policy, bool(trajectories), _env_factory(env),
                                    _integer(max_steps or 0, "max_steps", 0, 2**31 - 1))
    result = json.loads(text)
    if trajectories:
        result["trajectories"] = [json.loads(r) for r in records]
    return result
