"""Tests of examples/numpy_grid.py, the numpy re-implementation of imbue's grid (docs/environments/grid.md).

Run with:  /usr/bin/python3 -m unittest discover -s python/tests -p 'test_numpy_grid_env.py' -v
      or:  /usr/bin/python3 -m pytest python/tests/test_numpy_grid_env.py -q

Three parts:

* ParallelApiTest: PettingZoo's parallel-API contract (what reset and step return and for whom,
  agents leaving at termination and truncation, spaces, seeding, actions only for live agents).
* HandPlacedStateTest: the step rule, rewards and observation encodings on states placed by hand,
  against values worked out by hand from grid.md.
* CppAgreementTest: exact agreement with the C++ environment. `$IMBUE_CLI eval CONFIG --policy random`
  writes trajectory records (uniform actions; the grid has no scripted policy); every episode is
  replayed here from its initial state
  (reset_to), action by action, and every pose, reward, termination and truncation must be the C++'s.
  The records carry no observations, so each observation is checked against grid.md's encoding of the
  C++'s recorded pose. Skipped, saying why, when IMBUE_CLI is not set.
"""

import importlib.util
import json
import os
import subprocess
import sys
import tempfile
import unittest

import numpy as np

REPO_ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
EXAMPLE = os.path.join(REPO_ROOT, "examples", "numpy_grid.py")
CONFIGS = os.path.join(REPO_ROOT, "configs")


def _load_example():
    spec = importlib.util.spec_from_file_location("numpy_grid", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    sys.modules["numpy_grid"] = module
    spec.loader.exec_module(module)
    return module


numpy_grid = _load_example()
NumpyGridEnv = numpy_grid.NumpyGridEnv

L, S, R = 0, 1, 2  # turn left, go straight, turn right
N, E, SOUTH, W = 0, 1, 2, 3  # headings


def f32(x):
    """x rounded to float32, as a Python float."""
    return float(np.float32(x))


def expected_observation(mode, x, y, heading, dest_x, dest_y):
    """grid.md's "Observations" table, written out entry by entry."""
    obs = [dest_x - x, dest_y - y]
    if mode in ("heading", "full"):
        obs += [1.0 if h == heading else 0.0 for h in range(4)]
    if mode == "full":
        obs += [x, y]
    return np.array(obs, dtype=np.float32)


def expected_reward(kind, x, y, dest_x, dest_y):
    """grid.md's "Rewards" table for an agent that had not arrived before the step (float32 values)."""
    if kind == "distance":
        return -f32(np.sqrt(np.float32((dest_x - x) ** 2 + (dest_y - y) ** 2)))
    return 0.0 if (x, y) == (dest_x, dest_y) else -1.0


def random_episode(env, rng, seed=None):
    """Plays one episode with uniform actions, checking the parallel-API contract at every step."""
    tc = unittest.TestCase()
    observations, infos = env.reset(seed=seed)
    tc.assertEqual(list(observations), env.possible_agents)
    tc.assertEqual(list(infos), env.possible_agents)
    tc.assertEqual(env.agents, env.possible_agents)
    steps = 0
    endings = {}
    while env.agents:
        live = list(env.agents)
        actions = {a: int(env.action_space(a).sample()) for a in live}
        observations, rewards, terminations, truncations, infos = env.step(actions)
        steps += 1
        for d in (observations, rewards, terminations, truncations, infos):
            tc.assertEqual(set(d), set(live))
        for a in live:
            tc.assertTrue(env.observation_space(a).contains(observations[a]), observations[a])
            tc.assertEqual(observations[a].dtype, np.float32)
            tc.assertIsInstance(rewards[a], float)
            tc.assertIsInstance(terminations[a], bool)
            tc.assertIsInstance(truncations[a], bool)
            tc.assertFalse(terminations[a] and truncations[a])
            if terminations[a] or truncations[a]:
                endings[a] = "terminated" if terminations[a] else "truncated"
        tc.assertEqual(env.agents, [a for a in live if not (terminations[a] or truncations[a])])
        tc.assertLessEqual(steps, env.max_steps)
    tc.assertEqual(set(endings), set(env.possible_agents))
    return steps, endings


class ParallelApiTest(unittest.TestCase):
    def test_reset_returns_every_agent_and_observations_in_their_spaces(self):
        for mode, size in (("displacement", 2), ("heading", 6), ("full", 8)):
            env = NumpyGridEnv(2, observation=mode, seed=1)
            self.assertEqual(env.possible_agents, ["agent_0", "agent_1"])
            self.assertEqual(env.agents, [])  # nothing is live before the first reset
            observations, infos = env.reset()
            self.assertEqual(set(observations), {"agent_0", "agent_1"})
            self.assertEqual(infos, {"agent_0": {}, "agent_1": {}})
            for agent, obs in observations.items():
                space = env.observation_space(agent)
                self.assertEqual(space.shape, (size,))
                self.assertEqual(obs.shape, (size,))
                self.assertEqual(obs.dtype, np.float32)
                self.assertTrue(space.contains(obs))
                self.assertEqual(env.action_space(agent).n, 3)
            self.assertEqual(env.state().shape, (2 * size,))
            np.testing.assert_array_equal(env.state(), np.concatenate([observations["agent_0"],
                                                                        observations["agent_1"]]))

    def test_metadata_and_attributes(self):
        env = NumpyGridEnv()
        self.assertIn("name", env.metadata)
        self.assertEqual(env.metadata["render_modes"], ["ansi"])
        self.assertEqual(env.max_steps, 50)
        self.assertEqual((env.width, env.height, env.start, env.start_heading), (6, 6, (3, 0), 0))
        self.assertEqual((env.observation, env.reward), ("displacement", "distance"))
        self.assertEqual(env.max_num_agents, 1)
        env.reset(seed=0)
        self.assertEqual(env.num_agents, 1)
        self.assertIsInstance(env.render(), str)
        env.close()

    def test_episodes_end_with_agents_removed_by_termination_or_truncation(self):
        rng = np.random.default_rng(0)
        seen = {"terminated": 0, "truncated": 0}
        for n, max_steps in ((1, 50), (2, 50), (2, 6), (3, 12)):
            env = NumpyGridEnv(n, max_steps=max_steps, observation="full", seed=n)
            for agent in env.possible_agents:
                env.action_space(agent).seed(n)
            for _ in range(40):
                _, endings = random_episode(env, rng)
                for ending in endings.values():
                    seen[ending] += 1
            with self.assertRaises(RuntimeError):  # the episode is over: nothing to step
                env.step({})
        self.assertGreater(seen["terminated"], 0)
        self.assertGreater(seen["truncated"], 0)

    def test_truncation_at_max_steps(self):
        env = NumpyGridEnv(2, max_steps=3, reward="step")
        # Both turn left from the south-west corner: west and south are walls, then one cell east.
        env.reset_to([(0, 0), (0, 0)], [N, N], [(5, 5), (5, 4)])
        for step in range(1, 4):
            self.assertEqual(env.agents, ["agent_0", "agent_1"])
            _, rewards, terminations, truncations, _ = env.step({"agent_0": L, "agent_1": L})
            self.assertEqual(rewards, {"agent_0": -1.0, "agent_1": -1.0})
            self.assertEqual(terminations, {"agent_0": False, "agent_1": False})
            self.assertEqual(truncations, {"agent_0": step == 3, "agent_1": step == 3})
        self.assertEqual(env.agents, [])
        self.assertEqual(env.step_count, 3)

    def test_arrival_on_the_last_step_is_termination_not_truncation(self):
        env = NumpyGridEnv(2, max_steps=2)
        env.reset_to([(3, 0), (3, 0)], [N, N], [(3, 2), (0, 5)])
        env.step({"agent_0": S, "agent_1": S})
        _, rewards, terminations, truncations, _ = env.step({"agent_0": S, "agent_1": S})
        self.assertEqual(terminations, {"agent_0": True, "agent_1": False})
        self.assertEqual(truncations, {"agent_0": False, "agent_1": True})
        self.assertEqual(rewards["agent_0"], 0.0)
        self.assertEqual(env.agents, [])

    def test_arrived_agent_leaves_and_the_other_goes_on(self):
        env = NumpyGridEnv(2)
        env.reset_to([(3, 0), (3, 0)], [N, N], [(3, 1), (3, 3)])
        _, _, terminations, _, _ = env.step({"agent_0": S, "agent_1": S})
        self.assertEqual(terminations, {"agent_0": True, "agent_1": False})
        self.assertEqual(env.agents, ["agent_1"])
        observations, rewards, terminations, truncations, infos = env.step({"agent_1": S})
        for d in (observations, rewards, terminations, truncations, infos):
            self.assertEqual(list(d), ["agent_1"])  # only the agents live before the step
        self.assertEqual(env.pose("agent_0"), (3, 1, N))  # the arrived agent stays put
        # Its observation in the state keeps its final pose: displacement (0, 0).
        np.testing.assert_array_equal(env.state()[:2], [0.0, 0.0])

    def test_actions_only_for_live_agents(self):
        env = NumpyGridEnv(2, observation="full")
        env.reset_to([(3, 0), (3, 0)], [N, N], [(3, 1), (0, 5)])
        env.step({"agent_0": S, "agent_1": R})  # agent_0 arrives
        before = (env.pose(0), env.pose(1), env.step_count, env.state())
        bad = [
            {"agent_0": S, "agent_1": S},  # agent_0 is no longer live
            {},  # agent_1 is missing
            {"agent_7": S, "agent_1": S},  # no such agent
            {"agent_1": 3},
            {"agent_1": -1},
            {"agent_1": 1.0},
            {"agent_1": "1"},
            {"agent_1": True},
        ]
        for actions in bad:
            with self.assertRaises(ValueError, msg=str(actions)):
                env.step(actions)
            # Rejected before anything moved.
            self.assertEqual((env.pose(0), env.pose(1), env.step_count), before[:3])
            np.testing.assert_array_equal(env.state(), before[3])
        env.step({"agent_1": np.int64(1)})  # numpy integers are fine
        env.step({"agent_1": np.array(2)})
        self.assertEqual(env.step_count, 3)

    def test_step_before_reset_raises(self):
        with self.assertRaises(RuntimeError):
            NumpyGridEnv().step({"agent_0": 1})

    def test_seeding_reproduces_and_none_continues_the_stream(self):
        def destinations(env, seeds):
            out = []
            for seed in seeds:
                env.reset(seed=seed)
                out.append(tuple(env.destination(a) for a in env.possible_agents))
            return out

        a = destinations(NumpyGridEnv(2), [5, None, None, None])
        b = destinations(NumpyGridEnv(2), [5, None, None, None])
        self.assertEqual(a, b)
        # A constructor seed is the same as reset(seed=...) on the first reset.
        c = destinations(NumpyGridEnv(2, seed=5), [None, None, None, None])
        self.assertEqual(a, c)
        # Reseeding restarts the stream; None continues it (so episodes differ).
        d = destinations(NumpyGridEnv(2), [5, None, 5, None])
        self.assertEqual(d[0], d[2])
        self.assertEqual(d[1], d[3])
        e = destinations(NumpyGridEnv(2), [5] + [None] * 30)
        self.assertGreater(len(set(e)), 10)
        # A whole episode (destinations and the trajectory under the same actions) reproduces.
        runs = []
        for _ in range(2):
            env = NumpyGridEnv(2, observation="full")
            rng = np.random.default_rng(3)
            trace = []
            env.reset(seed=9)
            while env.agents:
                out = env.step({a: int(rng.integers(3)) for a in env.agents})
                trace.append((out[1], out[2], out[3], {k: v.tolist() for k, v in out[0].items()}))
            runs.append(trace)
        self.assertEqual(runs[0], runs[1])

    def test_spaces(self):
        env = NumpyGridEnv(1, width=5, height=4, start=(0, 0), observation="full")
        space = env.observation_space("agent_0")
        np.testing.assert_array_equal(space.low, [-4, -3, 0, 0, 0, 0, 0, 0])
        np.testing.assert_array_equal(space.high, [4, 3, 1, 1, 1, 1, 4, 3])
        self.assertEqual(space.dtype, np.float32)
        self.assertTrue(space.contains(space.sample()))
        self.assertFalse(space.contains(np.zeros(7, np.float32)))
        self.assertFalse(space.contains(np.full(8, 9.0, np.float32)))
        actions = env.action_space("agent_0")
        self.assertEqual(actions.n, 3)
        for _ in range(20):
            self.assertTrue(actions.contains(actions.sample()))
        self.assertFalse(actions.contains(3))
        self.assertFalse(actions.contains(-1))

    def test_render_matches_the_docs_example(self):
        env = NumpyGridEnv()
        env.reset_to([(3, 0)], [N], [(1, 3)])
        expected = (
            "+------------------------+\n"
            "|  .   .   .   .   .   . | 5\n"
            "|  .   .   .   .   .   . | 4\n"
            "|  .  [0]  .   .   .   . | 3\n"
            "|  .   .   .   .   .   . | 2\n"
            "|  .   .   .   .   .   . | 1\n"
            "|  .   .   .  ^0   .   . | 0\n"
            "+------------------------+\n"
            "   0   1   2   3   4   5    step 0\n")
        self.assertEqual(env.render(), expected)
        for action in (S, S, S, L):
            env.step({"agent_0": action})
        frame = env.render()
        self.assertIn("|  .  [0] <0   .   .   . | 3\n", frame)  # not arrived yet: facing west on (2, 3)
        env.step({"agent_0": S})
        self.assertIn("|  .  *0   .   .   .   . | 3\n", env.render())
        self.assertTrue(env.render().endswith("step 5\n"))

    def test_settings_are_checked_as_the_env_table(self):
        for kwargs in ({"width": 1}, {"height": 1025}, {"max_steps": 0}, {"start_heading": 4},
                       {"start": (6, 0)}, {"start": (1.5, 0)}, {"observation": "pixels"},
                       {"reward": "sparse"}, {"width": 6.0}, {"width": 3}):  # default start (3, 0) off a 3-wide grid
            with self.assertRaises(ValueError, msg=str(kwargs)):
                NumpyGridEnv(**kwargs)
        with self.assertRaises(ValueError):
            NumpyGridEnv(0)
        env = NumpyGridEnv(width=3, start=[0.0, 2])  # integer-valued numbers, as the TOML key accepts
        self.assertEqual(env.start, (0, 2))

    def test_from_config(self):
        single = NumpyGridEnv.from_config(os.path.join(CONFIGS, "paper-single.toml"))
        self.assertEqual(single.max_num_agents, 1)
        self.assertEqual((single.observation, single.reward, single.max_steps), ("full", "step", 50))
        dual = NumpyGridEnv.from_config(os.path.join(CONFIGS, "paper-exact-dual.toml"))
        self.assertEqual(dual.max_num_agents, 2)
        self.assertEqual((dual.observation, dual.reward), ("displacement", "distance"))
        with self.assertRaises(ValueError):
            NumpyGridEnv.from_config({"env": {"widht": 5}, "agents": [{}]})
        with self.assertRaises(ValueError):
            NumpyGridEnv.from_config({"env": {"kind": "spread"}, "agents": [{}]})
        with self.assertRaises(ValueError):
            NumpyGridEnv.from_config({"env": {}})
        defaults = NumpyGridEnv.from_config({"agents": [{}, {}, {}]})
        self.assertEqual(defaults.max_num_agents, 3)
        self.assertEqual((defaults.width, defaults.height, defaults.start), (6, 6, (3, 0)))

    def test_destination_draw_skips_the_start_cell(self):
        class Scripted:
            """Stands in for the Generator: hands out chosen k and records the bound asked for."""

            def __init__(self, ks):
                self.ks, self.bounds = list(ks), []

            def integers(self, high):
                self.bounds.append(high)
                return self.ks.pop(0)

        env = NumpyGridEnv(3)  # 6 x 6, start (3, 0): index 3
        env.np_random = Scripted([2, 3, 34])
        env.reset()
        self.assertEqual(env.np_random.bounds, [35, 35, 35])  # k in [0, 35): the 35 other cells
        # k = 2 is cell 2 = (2, 0); k = 3 >= start index 3 becomes 4 = (4, 0); k = 34 becomes 35 = (5, 5).
        self.assertEqual([env.destination(i) for i in range(3)], [(2, 0), (4, 0), (5, 5)])
        env = NumpyGridEnv(1, width=4, height=3, start=(1, 2))  # start index 2 * 4 + 1 = 9
        env.np_random = Scripted([8, 9, 10])
        for k, cell in ((8, (0, 2)), (9, (2, 2)), (10, (3, 2))):
            env.reset()
            self.assertEqual(env.destination(0), cell, k)
        self.assertEqual(env.np_random.bounds, [11, 11, 11])

    def test_destinations_are_uniform_over_the_other_cells(self):
        env = NumpyGridEnv(2, seed=0)
        counts = np.zeros((6, 6), dtype=int)
        for _ in range(3500):
            env.reset()
            for agent in env.possible_agents:
                x, y = env.destination(agent)
                counts[x, y] += 1
        self.assertEqual(counts[3, 0], 0)  # never the start cell
        others = np.delete(counts.reshape(-1), 3 * 6 + 0)
        self.assertEqual(others.sum(), 7000)
        # 200 expected per cell; sd ~14. Every cell within 6 sd.
        self.assertGreater(others.min(), 115)
        self.assertLess(others.max(), 285)


class HandPlacedStateTest(unittest.TestCase):
    def test_step_rule_turn_then_move_and_walls_keep_the_turn(self):
        env = NumpyGridEnv(width=6, height=6)
        cases = [
            # (x, y, heading), action -> (x, y, heading)
            ((3, 0, N), S, (3, 1, N)),
            ((3, 0, N), L, (2, 0, W)),
            ((3, 0, N), R, (4, 0, E)),
            ((3, 0, E), R, (3, 0, SOUTH)),  # south is the wall: stays, but faces south
            ((0, 0, N), L, (0, 0, W)),  # west is the wall
            ((0, 5, N), S, (0, 5, N)),  # north is the wall
            ((5, 5, E), S, (5, 5, E)),
            ((5, 5, SOUTH), R, (4, 5, W)),
            ((2, 3, W), R, (2, 4, N)),  # clockwise: west + right = north
            ((2, 3, N), L, (1, 3, W)),  # counter-clockwise: north + left = west
        ]
        for (x, y, h), action, expected in cases:
            env.reset_to([(x, y)], [h], [(0, 0) if (x, y) != (0, 0) else (5, 0)])
            env.step({"agent_0": action})
            self.assertEqual(env.pose(0), expected, ((x, y, h), action))

    def test_the_docs_right_turn_reversal(self):
        # grid.md: from (3, 0) north, (2, 0) is reached with right turns in 4 steps.
        env = NumpyGridEnv(reward="step")
        env.reset_to([(3, 0)], [N], [(2, 0)])
        poses, rewards = [], []
        for action in (R, R, R, S):
            _, r, term, _, _ = env.step({"agent_0": action})
            poses.append(env.pose(0))
            rewards.append(r["agent_0"])
        self.assertEqual(poses, [(4, 0, E), (4, 0, SOUTH), (3, 0, W), (2, 0, W)])
        self.assertEqual(rewards, [-1.0, -1.0, -1.0, 0.0])
        self.assertEqual(term, {"agent_0": True})

    def test_observation_encodings_by_hand(self):
        # Agent at (4, 1) facing west, destination (0, 5): D - L = (-4, 4).
        by_mode = {
            "displacement": [-4, 4],
            "heading": [-4, 4, 0, 0, 0, 1],
            "full": [-4, 4, 0, 0, 0, 1, 4, 1],
        }
        for mode, expected in by_mode.items():
            env = NumpyGridEnv(observation=mode)
            observations, _ = env.reset_to([(4, 1)], [W], [(0, 5)])
            np.testing.assert_array_equal(observations["agent_0"], np.array(expected, np.float32), mode)
            self.assertEqual(observations["agent_0"].dtype, np.float32)
        # Two agents, full: after agent_0 goes straight north (3, 0) -> (3, 1) and agent_1 turns right
        # from (1, 2) facing south to face west and move to (0, 2); destinations (5, 4) and (0, 0).
        env = NumpyGridEnv(2, observation="full")
        env.reset_to([(3, 0), (1, 2)], [N, SOUTH], [(5, 4), (0, 0)])
        observations, rewards, _, _, _ = env.step({"agent_0": S, "agent_1": R})
        np.testing.assert_array_equal(observations["agent_0"], np.float32([2, 3, 1, 0, 0, 0, 3, 1]))
        np.testing.assert_array_equal(observations["agent_1"], np.float32([0, -2, 0, 0, 0, 1, 0, 2]))
        np.testing.assert_array_equal(env.state(), np.float32([2, 3, 1, 0, 0, 0, 3, 1, 0, -2, 0, 0, 0, 1, 0, 2]))
        # Distance reward: -sqrt(2^2 + 3^2) = -sqrt(13) and -sqrt(0 + 4) = -2, in float32.
        self.assertEqual(rewards["agent_0"], -3.605551242828369)
        self.assertEqual(rewards["agent_1"], -2.0)
        # Heading mode, arrival: agent_0 at (3, 0) facing east goes left (north) onto (3, 1).
        env = NumpyGridEnv(2, observation="heading")
        env.reset_to([(3, 0), (3, 0)], [E, E], [(3, 1), (1, 1)])
        observations, rewards, term, _, _ = env.step({"agent_0": L, "agent_1": R})
        np.testing.assert_array_equal(observations["agent_0"], np.float32([0, 0, 1, 0, 0, 0]))
        np.testing.assert_array_equal(observations["agent_1"], np.float32([-2, 1, 0, 0, 1, 0]))  # wall: (3, 0) facing S
        self.assertEqual(rewards, {"agent_0": 0.0, "agent_1": -2.2360680103302})  # -sqrt(5) in float32
        self.assertEqual(term, {"agent_0": True, "agent_1": False})

    def test_reset_to_checks_and_starting_on_the_destination(self):
        env = NumpyGridEnv(2)
        observations, infos = env.reset_to([(1, 1), (2, 2)], [0, 1], [(1, 1), (3, 3)])
        self.assertEqual(env.agents, ["agent_1"])  # agent_0 starts arrived
        self.assertEqual(list(observations), ["agent_1"])
        self.assertTrue(env.arrived("agent_0"))
        for args in (([(1, 1)], [0, 1], [(1, 1), (3, 3)]),  # one start for two agents
                     ([(1, 1), (6, 0)], [0, 1], [(1, 1), (3, 3)]),  # outside
                     ([(1, 1), (2, 2)], [0, 4], [(1, 1), (3, 3)]),  # heading 4
                     ([(1, 1), (2, 2)], [0, 1], [(1, 1), (3, -1)])):
            with self.assertRaises(ValueError):
                env.reset_to(*args)
        self.assertEqual(env.agents, ["agent_1"])  # unchanged by the refused calls
        # reset(options=...) is the same thing.
        env.reset(options={"starts": [(0, 0), (5, 5)], "headings": [E, W], "destinations": [(1, 0), (4, 5)]})
        self.assertEqual((env.pose(0), env.pose(1)), ((0, 0, E), (5, 5, W)))


def _write_config(path, env_table, n_agents):
    lines = ["[env]"]
    for key, value in env_table.items():
        lines.append(f"{key} = {json.dumps(value)}")
    for _ in range(n_agents):
        lines += ["", "[[agents]]", "prior = [0.3, 0.4, 0.3]"]
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")


class CppAgreementTest(unittest.TestCase):
    """Replays `imbue eval` trajectories through NumpyGridEnv and requires exact agreement."""

    # (name, config (a file in configs/ or an [env] table and an agent count), policy, episodes, seed)
    RUNS = [
        ("paper-single", "paper-single.toml", "random", 300, 11),
        ("paper-dual", "paper-dual.toml", "random", 300, 12),
        ("paper-exact-single", "paper-exact-single.toml", "random", 200, 14),
        ("paper-exact-dual", "paper-exact-dual.toml", "random", 200, 15),
        # Small, odd settings: arrivals on the very last step, a start away from (3, 0), other headings.
        ("3x2 heading/distance", ({"width": 3, "height": 2, "start": [0, 0], "start_heading": 1,
                                   "max_steps": 4, "observation": "heading", "reward": "distance"}, 2),
         "random", 300, 16),
        ("4x4 dual full/distance", ({"width": 4, "height": 4, "max_steps": 40, "observation": "full"}, 2),
         "random", 300, 13),
        ("5x7 full/step", ({"width": 5, "height": 7, "start": [0, 4], "start_heading": 2,
                            "max_steps": 30, "observation": "full", "reward": "step"}, 1), "random", 300, 17),
    ]

    @classmethod
    def setUpClass(cls):
        cls.cli = os.environ.get("IMBUE_CLI")
        if not cls.cli:
            raise unittest.SkipTest("IMBUE_CLI is not set: set it to the imbue binary (e.g. build/imbue) to check "
                                    "NumpyGridEnv against the C++ environment's trajectories")
        if not os.access(cls.cli, os.X_OK):
            raise unittest.SkipTest(f"IMBUE_CLI={cls.cli} is not an executable file")
        cls.tmp = tempfile.TemporaryDirectory()
        cls.totals = {}

    @classmethod
    def tearDownClass(cls):
        if hasattr(cls, "tmp"):
            cls.tmp.cleanup()
        if getattr(cls, "totals", None):
            sys.stderr.write("\nNumpyGridEnv vs C++ replay:\n")
            for name, t in cls.totals.items():
                sys.stderr.write(f"  {name:22s} {t['episodes']:4d} episodes, {t['steps']:6d} steps, "
                                 f"{t['terminated']} terminated, {t['truncated']} truncated, "
                                 f"{t['last_step_arrivals']} arrivals on the last step "
                                 f"({t['terminated_on_last_step']} episodes terminated on it): all exact\n")

    def _config_path(self, name, config):
        if isinstance(config, str):
            return os.path.join(CONFIGS, config)
        table, n_agents = config
        path = os.path.join(self.tmp.name, name.replace(" ", "_").replace("/", "_") + ".toml")
        _write_config(path, table, n_agents)
        return path

    def _trajectories(self, config_path, policy, episodes, seed):
        out = os.path.join(self.tmp.name, f"traj-{os.path.basename(config_path)}-{policy}-{seed}.jsonl")
        result = subprocess.run([self.cli, "eval", config_path, "--policy", policy, "--episodes", str(episodes),
                                 "--seed", str(seed), "--trajectories", out],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, timeout=300)
        self.assertEqual(result.returncode, 0, f"imbue eval failed:\n{result.stdout}\n{result.stderr}")
        with open(out) as f:
            records = [json.loads(line) for line in f if line.strip()]
        self.assertEqual(len(records), episodes)
        return records

    def _replay(self, env, record, name):
        """One C++ episode through `env`; returns (steps, arrivals on the last step)."""
        where = f"{name}, episode {record['episode']}"
        agents = record["agents"]
        n = len(env.possible_agents)
        self.assertEqual(len(agents), n, where)
        self.assertEqual(record["grid"], [env.width, env.height], where)
        for a in agents:
            # The C++ episode began from the configured start pose, on a destination that is not the start.
            self.assertEqual(tuple(a["start"]), env.start, where)
            self.assertEqual(a["start_heading"], env.start_heading, where)
            self.assertNotEqual(a["destination"], a["start"], where)
        starts = [a["start"] for a in agents]
        headings = [a["start_heading"] for a in agents]
        destinations = [a["destination"] for a in agents]
        observations, _ = env.reset_to(starts, headings, destinations)
        self.assertEqual(env.agents, env.possible_agents, where)
        for i, name_i in enumerate(env.possible_agents):
            x, y = starts[i]
            np.testing.assert_array_equal(observations[name_i], expected_observation(
                env.observation, x, y, headings[i], *destinations[i]), where)

        steps = record["steps"]
        self.assertLessEqual(steps, env.max_steps, where)
        returns = [0.0] * n
        last_step_arrivals = 0
        for t in range(steps):
            at = f"{where}, step {t + 1}"
            # Agent i acts on step t while it has actions left (the records stop at arrival).
            live = [env.possible_agents[i] for i in range(n) if t < len(agents[i]["actions"])]
            self.assertEqual(env.agents, live, at)
            actions = {env.possible_agents[i]: agents[i]["actions"][t] for i in range(n) if t < len(agents[i]["actions"])}
            observations, rewards, terminations, truncations, infos = env.step(actions)
            self.assertEqual(env.step_count, t + 1, at)
            for i, agent in enumerate(env.possible_agents):
                x, y = agents[i]["positions"][t]
                h = agents[i]["headings"][t]
                dx, dy = destinations[i]
                self.assertEqual(env.pose(agent), (x, y, h), f"{at}, {agent}: pose")
                if agent not in live:
                    continue
                arrives = t + 1 == len(agents[i]["actions"]) and agents[i]["arrived"]
                self.assertEqual(rewards[agent], expected_reward(env.reward, x, y, dx, dy), f"{at}, {agent}: reward")
                returns[i] += rewards[agent]
                self.assertIs(terminations[agent], arrives, f"{at}, {agent}: terminated")
                self.assertIs(truncations[agent], (not arrives) and t + 1 == env.max_steps, f"{at}, {agent}: truncated")
                np.testing.assert_array_equal(observations[agent], expected_observation(env.observation, x, y, h, dx, dy),
                                              f"{at}, {agent}: observation")
                if arrives and t + 1 == env.max_steps:
                    last_step_arrivals += 1
        self.assertEqual(env.agents, [], f"{where}: the episode must be over after {steps} steps")
        for i, agent in enumerate(env.possible_agents):
            self.assertEqual(env.arrived(agent), agents[i]["arrived"], where)
            self.assertEqual(env.arrived(agent), agents[i]["terminated"], where)
            # The C++ sums the agent's float32 rewards in double, in step order: so does this.
            self.assertEqual(returns[i], agents[i]["return"], f"{where}, {agent}: return")
        self.assertEqual(record["terminated"], all(env.arrived(a) for a in env.possible_agents), where)
        self.assertEqual(record["truncated"], not record["terminated"] and steps == env.max_steps, where)
        return steps, last_step_arrivals

    def test_replays_cpp_trajectories_exactly(self):
        for name, config, policy, episodes, seed in self.RUNS:
            with self.subTest(run=name):
                path = self._config_path(name, config)
                env = NumpyGridEnv.from_config(path)
                records = self._trajectories(path, policy, episodes, seed)
                t = {"episodes": 0, "steps": 0, "terminated": 0, "truncated": 0, "last_step_arrivals": 0,
                     "terminated_on_last_step": 0}
                for record in records:
                    steps, last = self._replay(env, record, name)
                    t["episodes"] += 1
                    t["steps"] += steps
                    t["terminated"] += record["terminated"]
                    t["truncated"] += record["truncated"]
                    t["last_step_arrivals"] += last
                    t["terminated_on_last_step"] += record["terminated"] and steps == env.max_steps
                self.totals[name] = t
                # Uniform actions on these grids end episodes both ways.
                self.assertGreater(t["terminated"], 0, name)
                self.assertGreater(t["truncated"], 0, name)
        # The last agent arriving on step max_steps: terminated, not truncated (grid.md).
        self.assertGreater(self.totals.get("3x2 heading/distance", {}).get("terminated_on_last_step", 0), 0)
        self.assertEqual(sum(t["episodes"] for t in self.totals.values()), sum(run[3] for run in self.RUNS))


if __name__ == "__main__":
    unittest.main()
