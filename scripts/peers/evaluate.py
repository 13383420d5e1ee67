"""One evaluation for every library of the MADDPG peer comparison (docs/results-spread.md, "MADDPG peers,
side by side"): each trained policy acts (its argmax, unless its label asks otherwise) in PettingZoo's own simple_spread_v3
(mpe2; N = 3, max_cycles 25, local_ratio 0.5, discrete actions) on the same fresh episodes, episode i
being env.reset(seed=SEED + i).

    PYTHONPATH=build/python .venv-peers/bin/python scripts/peers/evaluate.py \
        --episodes 1000 --seed 12345 --json-out runs/peers/evaluation.json \
        random imbue:runs/peers/imbue-seed1 agilerl:runs/peers/agilerl-seed1 ...

Each positional names a policy: "random" (uniform moves, from numpy with the evaluation seed),
"imbue:RUN_DIR" (imbue.load(RUN_DIR).policies[i].act, the argmax policy; "imbue-sample:RUN_DIR" draws
from Policy.probabilities instead), "agilerl:RUN_DIR" (agilerl MADDPG.load(RUN_DIR/agent.pt) with
set_training_mode(False) and get_action, as documented, which still samples: see agilerl_policy;
"agilerl-argmax:RUN_DIR" takes the argmax of the actor's logits). The label before ':' names the row;
a word "sample" or "argmax" in it, after a '-', picks the variant ("imbue-u6" is an imbue argmax row).

Per policy it measures, over the episodes:
  return             each agent's reward summed over the 25 steps, averaged over the agents
                     (per agent and episode, as the rest of docs/results-spread.md reports it)
  final_distance     at the last step, the mean over landmarks of the distance to the nearest agent
  occupied           landmarks with an agent within 0.1 at the last step (of 3)
  colliding_pairs    per episode, the (step, pair of agents) at which the two overlap (distance below
                     the sum of their sizes, mpe2's is_collision), counted after each of the 25 steps
and, where the run directory has them, the training figures: the process's wall time and maximum
resident set size from RUN_DIR.time (/usr/bin/time -v, written by scripts/peers/train-*.sh) and the
environment steps trained. It prints one row per run and one per library (mean ± standard deviation
over its runs, ddof 1) and writes everything to --json-out. A library's
name is the part before ':', so 'imbue-u6:RUN_DIR' is an imbue run reported as its own row.
"""

import argparse
import itertools
import json
import os
import re
import time

import numpy as np
from mpe2 import simple_spread_v3

LANDMARK_OCCUPIED = 0.1


def make_env():
    return simple_spread_v3.parallel_env(N=3, local_ratio=0.5, max_cycles=25, continuous_actions=False)


def imbue_policy(run_dir, agent_ids, sample=False, seed=0):
    """imbue's argmax policy (Policy.act), or with sample=True actions drawn from Policy.probabilities."""
    import imbue

    run = imbue.load(run_dir)
    assert run.num_agents == len(agent_ids), run
    policies = run.policies
    rng = np.random.default_rng(seed)

    def act(obs):
        if sample:
            actions = {}
            for i, a in enumerate(agent_ids):
                p = np.asarray(policies[i].probabilities(np.asarray(obs[a], dtype=np.float32)[None])[0], np.float64)
                actions[a] = int(rng.choice(len(p), p=p / p.sum()))
            return actions
        return {a: int(policies[i].act(np.asarray(obs[a], dtype=np.float32)[None])[0]) for i, a in enumerate(agent_ids)}
    return act


def agilerl_policy(run_dir, agent_ids, argmax=False, seed=0):
    """AgileRL's get_action with training mode off, as documented: no exploration noise, but its discrete
    actor ends in a GumbelSoftmax module that adds Gumbel noise in every mode, so the action (the argmax
    of its output) is a sample from softmax(logits). With argmax=True that module is bypassed, and the
    action is the argmax of the logits: the deterministic policy, as imbue's act is."""
    import torch
    from agilerl.algorithms import MADDPG
    from agilerl.modules.custom_components import GumbelSoftmax

    torch.set_num_threads(1)
    torch.manual_seed(seed)
    agent = MADDPG.load(os.path.join(run_dir, "agent.pt"), device="cpu")
    agent.set_training_mode(False)
    if argmax:
        for actor in agent.actors.values():
            for module in actor.modules():
                if isinstance(module, GumbelSoftmax):
                    module.forward = lambda x: x

    def act(obs):
        action, _ = agent.get_action({a: np.asarray(obs[a], dtype=np.float32)[None] for a in agent_ids})
        return {a: int(np.asarray(action[a]).reshape(-1)[0]) for a in agent_ids}
    return act


def random_policy(seed, agent_ids):
    rng = np.random.default_rng(seed)

    def act(obs):
        return {a: int(rng.integers(5)) for a in agent_ids}
    return act


def evaluate(act, episodes, seed):
    env = make_env()
    returns, distances, occupied, collisions = [], [], [], []
    start = time.perf_counter()
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed + episode)
        world = env.unwrapped.world
        total = {a: 0.0 for a in env.possible_agents}
        pairs = 0
        while env.agents:
            obs, reward, termination, truncation, _ = env.step(act(obs))
            for a, r in reward.items():
                total[a] += r
            for x, y in itertools.combinations(world.agents, 2):
                if np.linalg.norm(x.state.p_pos - y.state.p_pos) < x.size + y.size:
                    pairs += 1
        nearest = [min(np.linalg.norm(ag.state.p_pos - lm.state.p_pos) for ag in world.agents)
                   for lm in world.landmarks]
        returns.append(np.mean(list(total.values())))
        distances.append(np.mean(nearest))
        occupied.append(sum(d < LANDMARK_OCCUPIED for d in nearest))
        collisions.append(pairs)
    return dict(episodes=episodes, seed=seed, eval_wall_s=time.perf_counter() - start,
                mean_return=float(np.mean(returns)), final_distance=float(np.mean(distances)),
                occupied=float(np.mean(occupied)), colliding_pairs=float(np.mean(collisions)))


def training_figures(run_dir):
    """Wall time and peak memory from RUN_DIR.time (/usr/bin/time -v) and the steps trained."""
    out = {}
    time_file = run_dir.rstrip("/") + ".time"
    if os.path.exists(time_file):
        text = open(time_file, encoding="utf-8").read()
        m = re.search(r"Elapsed \(wall clock\) time \(h:mm:ss or m:ss\): (\S+)", text)
        if m:
            parts = [float(p) for p in m.group(1).split(":")]
            out["train_wall_s"] = sum(p * 60 ** i for i, p in enumerate(reversed(parts)))
        m = re.search(r"Maximum resident set size \(kbytes\): (\d+)", text)
        if m:
            out["peak_rss_mib"] = int(m.group(1)) / 1024
    if os.path.exists(os.path.join(run_dir, "train.json")):
        record = json.load(open(os.path.join(run_dir, "train.json"), encoding="utf-8"))
        out["train_steps"] = record["steps"]
        out["train_loop_s"] = record["train_wall_s"]
    elif os.path.exists(os.path.join(run_dir, "summary.json")):
        import tomllib
        config = tomllib.load(open(os.path.join(run_dir, "config.toml"), "rb"))
        out["train_steps"] = config["train"]["iterations"] * config["train"]["steps_per_iteration"]
    if "train_steps" in out and "train_wall_s" in out:
        out["steps_per_s"] = out["train_steps"] / out["train_wall_s"]
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("policies", nargs="+", help="random | imbue:RUN_DIR | agilerl:RUN_DIR")
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=12345)
    parser.add_argument("--json-out")
    args = parser.parse_args()

    agent_ids = list(make_env().possible_agents)
    rows = []
    for spec in args.policies:
        library, _, run_dir = spec.partition(":")
        if library == "random":
            act = random_policy(args.seed, agent_ids)
        elif library.split("-")[0] == "imbue":
            act = imbue_policy(run_dir, agent_ids, sample="sample" in library.split("-"), seed=args.seed)
        elif library.split("-")[0] == "agilerl":
            act = agilerl_policy(run_dir, agent_ids, argmax="argmax" in library.split("-"), seed=args.seed)
        else:
            parser.error(f"{spec}: unknown library")
        row = dict(library=library, run=run_dir, **evaluate(act, args.episodes, args.seed))
        if run_dir:
            row.update(training_figures(run_dir))
        rows.append(row)
        print(json.dumps(row), flush=True)

    keys = ["mean_return", "final_distance", "occupied", "colliding_pairs", "train_wall_s", "steps_per_s",
            "peak_rss_mib"]
    libraries = {}
    for library in dict.fromkeys(r["library"] for r in rows):
        runs = [r for r in rows if r["library"] == library]
        libraries[library] = {k: (float(np.mean([r[k] for r in runs])),
                                  float(np.std([r[k] for r in runs], ddof=1)) if len(runs) > 1 else 0.0)
                              for k in keys if all(k in r for r in runs)}
        cells = [f"{k} {m:.3f} ± {s:.3f}" for k, (m, s) in libraries[library].items()]
        libraries[library]["runs"] = len(runs)
        print(f"{library} ({len(runs)} runs): " + ", ".join(cells))
    if args.json_out:
        with open(args.json_out, "w", encoding="utf-8") as f:
            json.dump(dict(episodes=args.episodes, seed=args.seed, runs=rows, libraries=libraries), f, indent=1)


if __name__ == "__main__":
    main()
