"""imbue: multi-agent reinforcement learning (MADDPG) whose agents are
characterized by design: each agent's action distribution is pulled toward
its own prior ("never turn left, go straight 60%, turn right 40%").

    import imbue
    run = imbue.train("configs/paper-single.toml", out="runs/single")
    report = imbue.evaluate(run, episodes=1000)
    env = imbue.make_env("spread", agents=3)

Environments: make_env (PettingZoo-style parallel API), VectorEnv (many
copies, numpy arrays, no copies of the data). Training: train, resume, load,
evaluate. Errors from imbue's core are imbue.Error, with its message.
"""

from . import spaces
from ._imbue import Error, env_kinds
from .envs import ParallelEnv, VectorEnv, make_env
from .progress import TextProgress
from .training import Policy, Run, evaluate, load, resume, train

__all__ = [
    "Error", "ParallelEnv", "Policy", "Run", "TextProgress", "VectorEnv", "env_kinds", "evaluate", "load",
    "make_env", "resume", "spaces", "train",
]
