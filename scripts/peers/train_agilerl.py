"""AgileRL's MADDPG on PettingZoo's simple_spread_v3, for the peer comparison in docs/results-spread.md
("MADDPG peers, side by side").

    .venv-peers/bin/python scripts/peers/train_agilerl.py --seed 1 --steps 100000 --out runs/peers/agilerl-seed1

Trains one MADDPG (agilerl.algorithms.MADDPG) for --steps joint environment steps of simple_spread_v3
(N = 3, max_cycles 25, local_ratio 0.5, discrete actions) and saves the agent with save_checkpoint to
OUT/agent.pt, with OUT/train.json (steps, episodes, updates, wall time, steps per second, settings).
scripts/peers/evaluate.py evaluates it.

The hyperparameters are AgileRL's own MADDPG settings for the MPE: the INIT_HP and NET_CONFIG of
configs/training/multi_agent/maddpg.yaml in its repository (as read at commit 003e4bd; written for
simple_speaker_listener_v4): Ornstein-Uhlenbeck noise (scale 0.1, theta 0.15, dt 0.01, mean 0),
batch 64, actor lr 1e-4, critic lr 1e-3, gamma 0.95, tau 0.001, a 100 000-transition buffer, and one
update per 16 environment steps (LEARN_STEP 16 over NUM_ENVS 16 vectorized environments: one learn()
per vectorized step). Here one environment is stepped and learn() is called every 16 steps once the
buffer holds a batch, the same ratio of updates to environment steps; there is no population training
and no evolutionary mutation (its POP_SIZE is 1). Networks are its NET_CONFIG: an MLP encoder of one
64-wide hidden layer into a 64-wide latent, then a head of one 64-wide hidden layer, ReLU (AgileRL adds
LayerNorm); the actor is 18 -> 64 -> 64 -> 64 -> 5, shared by the three agents, as AgileRL shares
networks between agents whose ids have the same prefix.

Torch runs on one thread (torch.set_num_threads(1)), on the CPU.
"""

import argparse
import json
import os
import time

import numpy as np
import torch

from agilerl.algorithms import MADDPG
from agilerl.components.data import MultiAgentTransition, transition_to_tensordict
from agilerl.components.replay_buffer import ReplayBuffer
from mpe2 import simple_spread_v3

# AgileRL's configs/training/multi_agent/maddpg.yaml (INIT_HP and NET_CONFIG).
HP = dict(O_U_noise=True, expl_noise=0.1, mean_noise=0.0, theta=0.15, dt=0.01, batch_size=64, lr_actor=0.0001,
          lr_critic=0.001, gamma=0.95, tau=0.001, learn_step=16)
MEMORY_SIZE = 100_000
NET_CONFIG = {
    "latent_dim": 64,
    "encoder_config": {"hidden_size": [64], "activation": "ReLU"},
    "head_config": {"hidden_size": [64], "activation": "ReLU"},
}


def make_env():
    return simple_spread_v3.parallel_env(N=3, local_ratio=0.5, max_cycles=25, continuous_actions=False)


def batched(d):
    """Adds the leading environment dimension (1) AgileRL's vectorized loop works with."""
    return {k: np.asarray(v)[None] for k, v in d.items()}


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--steps", type=int, default=100_000, help="joint environment steps")
    parser.add_argument("--out", required=True)
    args = parser.parse_args()

    torch.set_num_threads(1)
    torch.manual_seed(args.seed)
    np.random.seed(args.seed)
    os.makedirs(args.out, exist_ok=True)

    env = make_env()
    env.reset(seed=args.seed)
    agent_ids = list(env.possible_agents)
    agent = MADDPG(
        observation_spaces=[env.observation_space(a) for a in agent_ids],
        action_spaces=[env.action_space(a) for a in agent_ids],
        agent_ids=agent_ids,
        net_config=NET_CONFIG,
        device="cpu",
        torch_compiler=None,
        **HP,
    )
    memory = ReplayBuffer(max_size=MEMORY_SIZE, device="cpu")

    start = time.perf_counter()
    agent.set_training_mode(True)
    obs, info = env.reset(seed=args.seed)
    obs = batched(obs)
    steps = episodes = updates = 0
    while steps < args.steps:
        action, raw_action = agent.get_action(obs=obs, infos=None)
        env_action = {a: int(np.asarray(action[a]).reshape(-1)[0]) for a in agent_ids}
        next_obs, reward, termination, truncation, info = env.step(env_action)
        next_obs = batched(next_obs)
        transition = transition_to_tensordict(MultiAgentTransition(
            obs=obs, action=raw_action,
            reward={a: np.asarray([reward[a]], dtype=np.float32) for a in agent_ids},
            next_obs=next_obs,
            done={a: np.asarray([termination[a]], dtype=np.float32) for a in agent_ids}))
        transition.batch_size = torch.Size([1])
        memory.add(transition)
        steps += 1
        if steps % HP["learn_step"] == 0 and len(memory) >= HP["batch_size"]:
            agent.learn(memory.sample(HP["batch_size"]))
            updates += 1
        obs = next_obs
        if all(termination[a] or truncation[a] for a in agent_ids):
            episodes += 1
            agent.reset_action_noise([0])
            obs, info = env.reset()
            obs = batched(obs)
    wall = time.perf_counter() - start

    agent.save_checkpoint(os.path.join(args.out, "agent.pt"))
    record = dict(library="agilerl", seed=args.seed, steps=steps, episodes=episodes, updates=updates,
                  train_wall_s=wall, steps_per_s=steps / wall, hyperparameters=HP, memory_size=MEMORY_SIZE,
                  net_config=NET_CONFIG, torch_threads=torch.get_num_threads())
    with open(os.path.join(args.out, "train.json"), "w") as f:
        json.dump(record, f, indent=1)
    print(json.dumps({k: record[k] for k in ("seed", "steps", "episodes", "updates", "train_wall_s", "steps_per_s")}))


if __name__ == "__main__":
    main()
