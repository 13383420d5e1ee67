#!/usr/bin/env python3
"""How fast imbue's Python interfaces step the grid, against the C++ environment alone.

    PYTHONPATH=build/python /usr/bin/python3 python/bench_python.py [--quick] [--json FILE]

For the grid of configs/paper-single.toml (1 agent) and configs/paper-dual.toml (2 agents) it measures

  a. the C++ environment's own rate: imbue._imbue.Env.step_many steps one environment many times with
     the GIL released (auto-reset), no Python between steps;
  b. imbue.VectorEnv driven from a Python loop, one step(actions[K, n]) call per step, for several K
     (and, beside it, the module's own VectorEnv.step without the Python wrapper), and its ratio to (a);
  c. the PettingZoo-style dict API of imbue.make_env: microseconds per reset/step;
  d. the Python-environment path imbue.train takes: examples/numpy_grid.py's NumpyGridEnv stepped from
     C++ (imbue._imbue.time_python_env_steps) against the same environment stepped from a Python loop.

Random actions are drawn before the timed loops. Every measurement is repeated (7 times, 5 with
--quick), the repetitions of all parts interleaved so that the ratios compare numbers taken side by side,
and medians are reported. Rates are agent-steps per second (environment steps x agents).
"""

import argparse
import json
import os
import platform
import statistics
import sys
import time

import numpy as np

# Run as python/bench_python.py, Python puts python/ first on sys.path, and python/imbue (the sources,
# without the compiled module) would shadow the built package that PYTHONPATH names: drop it.
HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:] = [p for p in sys.path if os.path.abspath(p or os.curdir) != HERE]

import imbue  # noqa: E402
from imbue import _imbue  # noqa: E402

ROOT = os.path.dirname(HERE)
sys.path.insert(0, os.path.join(ROOT, "examples"))
from numpy_grid import NumpyGridEnv  # noqa: E402 - examples/ is put on the path just above

CONFIGS = {"paper-single": os.path.join(ROOT, "configs", "paper-single.toml"),
           "paper-dual": os.path.join(ROOT, "configs", "paper-dual.toml")}
TARGET = 0.90  # the batched interface's share of the C++ environment's own rate

# Work per measurement: full, quick.
SIZES = {
    False: {"reps": 7, "native_agent_steps": 2_000_000, "vector_agent_steps": 1_500_000,
            "vector_max_steps": 50_000, "dict_steps": 20_000, "python_env_steps": 20_000},
    True: {"reps": 5, "native_agent_steps": 400_000, "vector_agent_steps": 200_000,
           "vector_max_steps": 5_000, "dict_steps": 2_000, "python_env_steps": 2_000},
}


def random_actions(rng, shape):
    return rng.integers(0, 3, size=shape, dtype=np.int32)


def median(values):
    return statistics.median(values)


class Setting:
    """One config's environments and pre-drawn actions, and one timed repetition of each part."""

    def __init__(self, name, path, ks, sizes, seed):
        self.name, self.path, self.ks = name, path, ks
        probe = imbue.make_env(config=path)
        self.n = probe.spec["num_agents"]
        self.toml = probe.arrays.to_toml()
        rng = np.random.default_rng(seed)

        # (a) one environment, actions for every step in one flat int32 array.
        self.native_steps = sizes["native_agent_steps"] // self.n
        self.native = _imbue.Env(self.toml, self.n)
        self.native.reset(seed)
        self.native_actions = random_actions(rng, self.native_steps * self.n)

        # (b) a VectorEnv per K, actions[steps, K, n]: each actions[t] is a C-contiguous int32 block,
        # so neither the wrapper nor the module copies or converts it.
        self.vectors = {}
        for k in ks:
            steps = max(20, min(sizes["vector_max_steps"], sizes["vector_agent_steps"] // (k * self.n)))
            env = imbue.VectorEnv("grid", num_envs=k, config=path)
            env.reset(seed)
            self.vectors[k] = (env, random_actions(rng, (steps, k, self.n)))

        # (c) the dict API; (d) NumpyGridEnv from C++ and from Python. Actions as Python ints.
        self.dict_steps = sizes["dict_steps"]
        self.dict_env = imbue.make_env(config=path)
        self.dict_actions = random_actions(rng, (self.dict_steps, self.n)).tolist()
        self.python_env_steps = sizes["python_env_steps"]
        self.numpy_env = NumpyGridEnv.from_config(path, seed=seed)
        self.numpy_actions = random_actions(rng, (self.python_env_steps, self.n)).tolist()
        self.seed = seed

        self.results = {"native": [], "vector": {k: [] for k in ks}, "vector_module": {k: [] for k in ks},
                        "dict_us": [], "python_env_from_cpp_us": [], "python_env_from_python_us": []}

    # -- the parts, each returning its measurement -------------------------------------------------

    def time_native(self):
        start = time.perf_counter()
        self.native.step_many(self.native_actions)
        return self.native_steps * self.n / (time.perf_counter() - start)

    def time_vector(self, k, module_only=False):
        env, actions = self.vectors[k]
        step = env._env.step if module_only else env.step
        start = time.perf_counter()
        for a in actions:
            step(a)
        elapsed = time.perf_counter() - start
        return actions.shape[0] * k * self.n / elapsed

    @staticmethod
    def _dict_loop(env, rows, index):
        """Steps a parallel env with pre-drawn actions, resetting when no agent is left; seconds."""
        start = time.perf_counter()
        for row in rows:
            env.step({a: row[index[a]] for a in env.agents})
            if not env.agents:
                env.reset()
        return time.perf_counter() - start

    def time_dict(self):
        env = self.dict_env
        env.reset(seed=self.seed)
        index = {a: i for i, a in enumerate(env.possible_agents)}
        return 1e6 * self._dict_loop(env, self.dict_actions, index) / self.dict_steps

    def time_python_env_from_cpp(self):
        path, seed = self.path, self.seed
        seconds = _imbue.time_python_env_steps(lambda: NumpyGridEnv.from_config(path, seed=seed), 0,
                                               self.python_env_steps, seed)
        return 1e6 * seconds / self.python_env_steps

    def time_python_env_from_python(self):
        env = self.numpy_env
        env.reset(seed=self.seed)
        index = {a: i for i, a in enumerate(env.possible_agents)}
        return 1e6 * self._dict_loop(env, self.numpy_actions, index) / self.python_env_steps

    def repetition(self, record=True):
        """One of each measurement, in a fixed order."""
        r = self.results
        values = [("native", None, self.time_native())]
        for k in self.ks:
            values.append(("vector", k, self.time_vector(k)))
            values.append(("vector_module", k, self.time_vector(k, module_only=True)))
        values.append(("dict_us", None, self.time_dict()))
        values.append(("python_env_from_cpp_us", None, self.time_python_env_from_cpp()))
        values.append(("python_env_from_python_us", None, self.time_python_env_from_python()))
        if record:
            for key, k, value in values:
                (r[key][k] if k is not None else r[key]).append(value)

    # -- the summary --------------------------------------------------------------------------------

    def summary(self):
        r = self.results
        native = median(r["native"])
        vector = {}
        for k in self.ks:
            rate = median(r["vector"][k])
            module_rate = median(r["vector_module"][k])
            per_rep = [v / a for v, a in zip(r["vector"][k], r["native"])]
            vector[k] = {"agent_steps_per_s": rate, "ratio_to_native": rate / native,
                         "ratio_to_native_per_rep_median": median(per_rep),
                         "module_agent_steps_per_s": module_rate, "module_ratio_to_native": module_rate / native,
                         "steps_per_rep": int(self.vectors[k][1].shape[0]), "reps": r["vector"][k]}
        met = [k for k in self.ks if vector[k]["ratio_to_native"] >= TARGET]
        best = max(self.ks, key=lambda k: vector[k]["ratio_to_native"])
        from_cpp = median(r["python_env_from_cpp_us"])
        from_python = median(r["python_env_from_python_us"])
        return {
            "config": os.path.relpath(self.path, ROOT), "num_agents": self.n,
            "native": {"agent_steps_per_s": native, "steps_per_rep": self.native_steps, "reps": r["native"]},
            "vector": {str(k): v for k, v in vector.items()},
            "target": {"ratio": TARGET, "met": bool(met), "met_at_k": met, "best_k": best,
                       "best_ratio": vector[best]["ratio_to_native"]},
            "dict_api": {"us_per_step": median(r["dict_us"]), "steps_per_rep": self.dict_steps, "reps": r["dict_us"]},
            "python_env": {
                "from_cpp_us_per_step": from_cpp, "from_python_us_per_step": from_python,
                "overhead_us_per_step": from_cpp - from_python,
                "overhead_per_rep_median_us": median(
                    [c - p for c, p in zip(r["python_env_from_cpp_us"], r["python_env_from_python_us"])]),
                "steps_per_rep": self.python_env_steps,
                "reps_from_cpp_us": r["python_env_from_cpp_us"], "reps_from_python_us": r["python_env_from_python_us"],
            },
        }


def rate_text(rate):
    return f"{rate / 1e6:8.2f} M"


def print_report(summaries, sizes, seconds):
    print(f"imbue Python interfaces on the grid: medians of {sizes['reps']} repetitions, rates in agent-steps/s "
          f"(M = 10^6)\n")
    for name, s in summaries.items():
        native = s["native"]["agent_steps_per_s"]
        print(f"{name} ({s['config']}, {s['num_agents']} agent{'s' if s['num_agents'] > 1 else ''})")
        print(f"  {'interface':44s} {'agent-steps/s':>13s} {'of (a)':>7s}")
        print(f"  {'(a) C++ Env.step_many, no Python in the loop':44s} {rate_text(native):>13s} {'100%':>7s}")
        for k, v in s["vector"].items():
            print(f"  {'(b) VectorEnv.step, K = ' + k:44s} {rate_text(v['agent_steps_per_s']):>13s} "
                  f"{100 * v['ratio_to_native']:6.0f}%")
            print(f"  {'    module step (no wrapper), K = ' + k:44s} {rate_text(v['module_agent_steps_per_s']):>13s} "
                  f"{100 * v['module_ratio_to_native']:6.0f}%")
        t = s["target"]
        verdict = (f"met at K = {', '.join(map(str, t['met_at_k']))}" if t["met"]
                   else f"not met; best {100 * t['best_ratio']:.0f}% at K = {t['best_k']}")
        print(f"  target (b) >= {100 * t['ratio']:.0f}% of (a): {verdict}")
        d, p = s["dict_api"], s["python_env"]
        print(f"  (c) make_env dict API, reset/step          {d['us_per_step']:8.2f} us/step")
        print(f"  (d) NumpyGridEnv stepped from C++           {p['from_cpp_us_per_step']:8.2f} us/step")
        print(f"      NumpyGridEnv stepped from Python        {p['from_python_us_per_step']:8.2f} us/step")
        print(f"      overhead of the C++-driven path         {p['overhead_us_per_step']:+8.2f} us/step\n")
    print(f"({seconds:.1f} s)")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="a few seconds: smaller runs, 5 repetitions")
    parser.add_argument("--json", metavar="FILE", help="also write the numbers (every repetition) as JSON")
    parser.add_argument("--ks", default="1,16,64,256,1024,4096",
                        help="VectorEnv sizes K, comma-separated (default 1,16,64,256,1024,4096)")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args(argv)
    ks = [int(k) for k in args.ks.split(",") if k.strip()]
    if not ks or min(ks) < 1:
        parser.error("--ks: positive integers")
    sizes = SIZES[args.quick]

    start = time.perf_counter()
    settings = [Setting(name, path, ks, sizes, args.seed) for name, path in CONFIGS.items()]
    for setting in settings:
        setting.repetition(record=False)  # warm-up: caches, allocations, first calls
    for _ in range(sizes["reps"]):
        for setting in settings:
            setting.repetition()
    summaries = {s.name: s.summary() for s in settings}
    seconds = time.perf_counter() - start
    print_report(summaries, sizes, seconds)

    if args.json:
        document = {
            "date": time.strftime("%Y-%m-%d %H:%M:%S %z"),
            "mode": "quick" if args.quick else "full",
            "machine": {"platform": platform.platform(), "python": platform.python_version(),
                        "cpus": os.cpu_count(), "processor": platform.processor()},
            "numpy": np.__version__, "sizes": sizes, "ks": ks, "seed": args.seed, "seconds": seconds,
            "settings": summaries,
        }
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(document, f, indent=2)
            f.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
