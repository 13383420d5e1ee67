"""Tests of what every run's figures share (python/imbue_figures/inputs.py, run_files.py, common.py, kinds.py,
plot.py): the command line, the kind of a run, action names, the generic figures, and the checks of metrics.csv,
evaluation.json and summary.json.

Run with: /usr/bin/python3 -m unittest discover -s python/tests -v
"""

import json
import os
import unittest

import numpy as np

from plot_fixtures import (BAD_INPUT_TIMEOUT, CAUTIOUS, DEEP, DUAL_EPISODES, LONG_INTEGER, PORTFOLIO_ACTIONS,
                           PORTFOLIO_EPISODES, PORTFOLIO_RUN_EPISODES, SINGLE_EPISODES, SPREAD_EPISODES, TESTS_DIR,
                           BadInputTestCase, drop_env, evaluation_json, figure_files, loaded_run, metrics_csv,
                           nested_list, plt, run_plot, TempDirTestCase, uniform_run_episodes, write_config,
                           write_other_run, write_run, write_spread_run)
import check_figures  # noqa: E402
# After plot_fixtures, which finds the package.
from imbue_figures import common, grid, inputs, portfolio, run_files, spread  # noqa: E402


# ---------------------------------------------------------------------------
# Whole runs: what the command line does for a run of any kind


class CommandLineTest(TempDirTestCase):
    def assertValidFigures(self, figures_dir, agents):
        self.assertEqual(check_figures.figure_problems(figures_dir, agents), [])

    def test_out_directory_is_created(self):
        run_dir = write_run(os.path.join(self.temp, "single"), SINGLE_EPISODES)
        out = os.path.join(self.temp, "elsewhere", "figs")
        self.assertPlotSucceeds(run_dir, "--out", out)
        self.assertValidFigures(out, agents=1)
        self.assertFalse(os.path.exists(os.path.join(run_dir, "figures")))

    def test_episodes_and_evaluation_files_can_be_named(self):
        run_dir = write_run(os.path.join(self.temp, "single"), SINGLE_EPISODES)
        episodes_file = os.path.join(self.temp, "other.jsonl")
        evaluation_file = os.path.join(self.temp, "other.json")
        os.rename(os.path.join(run_dir, "trajectories.jsonl"), episodes_file)
        os.rename(os.path.join(run_dir, "evaluation.json"), evaluation_file)
        self.assertPlotSucceeds(run_dir, "--episodes-file", episodes_file, "--evaluation-file", evaluation_file)
        self.assertValidFigures(os.path.join(run_dir, "figures"), agents=1)

    def test_summary_is_optional(self):
        run_dir = write_run(os.path.join(self.temp, "single"), SINGLE_EPISODES, with_summary=False)
        self.assertPlotSucceeds(run_dir)
        self.assertValidFigures(os.path.join(run_dir, "figures"), agents=1)

    def test_svg_is_reproducible(self):
        run_dir = write_run(os.path.join(self.temp, "single"), SINGLE_EPISODES)
        svg = os.path.join(run_dir, "figures", "returns.svg")
        self.assertPlotSucceeds(run_dir)
        with open(svg) as f:
            first = f.read()
        self.assertPlotSucceeds(run_dir)
        with open(svg) as f:
            self.assertEqual(f.read(), first)


def loaded_run_kind(run_dir):
    return loaded_run(run_dir)["kind"]


class KindTest(TempDirTestCase):
    """The kind comes from the run directory's files (config.toml, else the JSON files' "env"), never from the
    shape of its data."""

    def test_kind_read_from_config_toml(self):
        # A spread run whose JSON files name no environment: only config.toml says it is one.
        run_dir = drop_env(write_spread_run(os.path.join(self.temp, "spread"), SPREAD_EPISODES))
        write_config(run_dir, ['kind = "spread"', "local_ratio = 0.5"])
        run = loaded_run(run_dir)
        self.assertIs(run["kind"], spread.KIND)
        self.assertEqual(run["kind_source"], os.path.join(run_dir, "config.toml"))
        result = self.assertPlotSucceeds(run_dir)
        self.assertEqual(result.stderr, "")
        self.assertIn("trajectories, returns, characterization", result.stdout)
        self.assertEqual(check_figures.figure_problems(os.path.join(run_dir, "figures"), agents=3,
                                                       trajectory_panels=4), [])

    def test_without_a_kind_the_same_files_are_a_grid_run(self):
        # Nothing is guessed from the episodes' shape: no file names the kind, so it is the grid, whose episodes
        # these are not.
        run_dir = drop_env(write_spread_run(os.path.join(self.temp, "spread"), SPREAD_EPISODES))
        result = run_plot(run_dir, timeout=BAD_INPUT_TIMEOUT)
        self.assertEqual(result.returncode, 2, result.stderr)
        self.assertIn("trajectories.jsonl line 1", result.stderr)
        self.assertIn("environment \"spread\"", result.stderr)
        self.assertIn("same run", result.stderr)

    def test_config_without_a_kind_is_of_the_grid(self):
        for env_table in (None, ["width = 6", "height = 6"]):
            with self.subTest(env_table=env_table):
                run_dir = write_config(write_run(os.path.join(self.temp, f"grid{env_table is None}"), DUAL_EPISODES),
                                       env_table)
                self.assertIs(loaded_run_kind(run_dir), grid.KIND)
                result = self.assertPlotSucceeds(run_dir)
                self.assertEqual(result.stderr, "")
                self.assertEqual(check_figures.figure_problems(os.path.join(run_dir, "figures"), agents=2), [])

    def test_the_portfolio_samples_are_read_as_their_config_says(self):
        for name in ("advisors", "household"):
            with self.subTest(run=name):
                run_dir = os.path.join(TESTS_DIR, "data", "portfolio", name)
                run = loaded_run(run_dir)
                self.assertIs(run["kind"], portfolio.KIND)
                self.assertEqual(run["kind_source"], os.path.join(run_dir, "config.toml"))

    def test_config_and_evaluation_naming_different_kinds(self):
        run_dir = write_config(write_other_run(os.path.join(self.temp, "run"), PORTFOLIO_EPISODES),
                               ['kind = "spread"'])
        result = run_plot(run_dir, timeout=BAD_INPUT_TIMEOUT)
        self.assertEqual(result.returncode, 2, result.stderr)
        for fragment in ("evaluation.json", "config.toml", "portfolio", "spread", "same run"):
            self.assertIn(fragment, result.stderr)
        self.assertEqual(len(result.stderr.strip().splitlines()), 1, result.stderr)

    def test_malformed_config_is_refused_naming_it(self):
        for text, fragment in (("[env\nkind = 'grid'\n", "not TOML"), ("[env]\nkind = 3\n", "[env] kind"),
                               ("env = [1, 2]\n", "[env]"), ("[env]\nkind = 1979-05-27\n", "TOML date")):
            with self.subTest(config=text):
                run_dir = write_run(os.path.join(self.temp, f"run{len(os.listdir(self.temp))}"), SINGLE_EPISODES)
                with open(os.path.join(run_dir, "config.toml"), "w") as f:
                    f.write(text)
                result = run_plot(run_dir, timeout=BAD_INPUT_TIMEOUT)
                self.assertEqual(result.returncode, 2, result.stderr)
                self.assertIn("config.toml", result.stderr)
                self.assertIn(fragment, result.stderr)
                self.assertNotIn("Traceback", result.stderr)
                self.assertEqual(len(result.stderr.strip().splitlines()), 1, result.stderr)

    def test_unknown_kind_gets_the_generic_figures_and_a_note(self):
        # A kind the table has no line for, named by the JSON files or by config.toml alone.
        named_by_json = write_other_run(os.path.join(self.temp, "json"), PORTFOLIO_EPISODES, env="bandit")
        named_by_config = write_config(drop_env(write_other_run(os.path.join(self.temp, "config"), PORTFOLIO_EPISODES,
                                                                env="bandit")), ['kind = "bandit"'])
        for run_dir in (named_by_json, named_by_config):
            with self.subTest(run=os.path.basename(run_dir)):
                result = self.assertPlotSucceeds(run_dir)
                figures = os.path.join(run_dir, "figures")
                self.assertEqual(figure_files(figures), ["characterization", "returns"])
                self.assertEqual(check_figures.figure_problems(figures, agents=2, trajectories=False), [])
                self.assertIn("returns, characterization (.png, .svg)", result.stdout)
                (note,) = result.stderr.strip().splitlines()
                self.assertIn("note: environment kind bandit", note)
                self.assertIn("kind-specific figures were skipped", note)

    def test_unknown_kind_with_unnamed_actions_is_not_given_the_grid_s(self):
        # Three actions, named nowhere: numbered, never "left, straight, right".
        run_dir = write_other_run(os.path.join(self.temp, "run"), uniform_run_episodes(3), actions=("a", "b", "c"),
                                  names_in_json=False, mean_columns=False, env="bandit")
        run = loaded_run(run_dir)
        self.assertEqual(run["action_names"], ("action 0", "action 1", "action 2"))
        fig = common.characterization_figure(run["evaluation"], run["summary"], "run", run["action_names"],
                                             run["kind"].prior_label)
        self.assertEqual([t.get_text() for t in fig.axes[0].get_xticklabels()], ["action 0", "action 1", "action 2"])
        plt.close(fig)
        self.assertPlotSucceeds(run_dir)


class MissingInputTest(TempDirTestCase):
    """A missing optional input skips the figures that need it, each with a note saying why: exit 0. metrics.csv
    must be there (MalformedInputTest), and so must a file named on the command line."""

    def test_missing_evaluation_gives_returns_and_a_note(self):
        # Formerly an error ("evaluation.json: missing"): the figures that need only other files are drawn.
        run_dir = write_run(os.path.join(self.temp, "run"), SINGLE_EPISODES)
        os.remove(os.path.join(run_dir, "evaluation.json"))
        result = self.assertPlotSucceeds(run_dir)
        figures = os.path.join(run_dir, "figures")
        self.assertEqual(figure_files(figures), ["returns", "trajectories"])
        self.assertEqual(check_figures.svg_problems(os.path.join(figures, "returns.svg"), "returns", 1), [])
        self.assertEqual(check_figures.svg_problems(os.path.join(figures, "trajectories.svg"), "trajectories", 3), [])
        self.assertIn("trajectories, returns (.png, .svg)", result.stdout)
        (note,) = result.stderr.strip().splitlines()
        self.assertIn("note: no characterization figure", note)
        self.assertIn(f"{os.path.join(run_dir, 'evaluation.json')} is missing", note)
        self.assertIn(f"imbue eval {run_dir} --json-out", note)

    def test_returns_need_only_metrics(self):
        run_dir = write_run(os.path.join(self.temp, "run"), DUAL_EPISODES, with_summary=False)
        for name in ("evaluation.json", "trajectories.jsonl"):
            os.remove(os.path.join(run_dir, name))
        self.assertEqual(sorted(os.listdir(run_dir)), ["metrics.csv"])
        result = self.assertPlotSucceeds(run_dir)
        self.assertEqual(figure_files(os.path.join(run_dir, "figures")), ["returns"])
        self.assertIn("figures in", result.stdout)
        notes = result.stderr.strip().splitlines()
        self.assertEqual(len(notes), 2, result.stderr)
        self.assertIn("no trajectories figure", notes[0])
        self.assertIn("trajectories.jsonl is missing", notes[0])
        self.assertIn("no characterization figure", notes[1])
        self.assertIn("evaluation.json is missing", notes[1])
        self.assertNotIn("Traceback", result.stderr)

    def test_portfolio_run_without_evaluation_skips_each_of_its_figures(self):
        run_dir = write_other_run(os.path.join(self.temp, "run"), PORTFOLIO_EPISODES)
        os.remove(os.path.join(run_dir, "evaluation.json"))
        result = self.assertPlotSucceeds(run_dir)
        self.assertEqual(figure_files(os.path.join(run_dir, "figures")), ["returns"])
        notes = result.stderr.strip().splitlines()
        self.assertEqual([note.split(":")[2].strip() for note in notes],
                         ["no trajectories figure", "no characterization figure", "no wealth figure",
                          "no allocation figure", "no baselines figure"])
        for note in notes[1:]:
            self.assertIn("evaluation.json is missing", note)

    def test_a_file_named_on_the_command_line_must_be_there(self):
        run_dir = write_run(os.path.join(self.temp, "run"), SINGLE_EPISODES)
        for option in ("--episodes-file", "--evaluation-file"):
            with self.subTest(option=option):
                named = os.path.join(self.temp, "no-such-file")
                result = run_plot(run_dir, option, named, timeout=BAD_INPUT_TIMEOUT)
                self.assertEqual(result.returncode, 2, result.stderr)
                self.assertIn(f"{named}: missing", result.stderr)
                self.assertNotIn("Traceback", result.stderr)


class ActionNamesTest(TempDirTestCase):
    def test_without_success_or_mean_policy_the_title_says_less(self):
        agent = {"prior": CAUTIOUS, "action_frequencies": [0.2] * 5, "forbidden_actions": 3, "mean_policy": None}
        self.assertEqual(common.characterization_title(0, agent),
                         "agent 0, prior [.3, .3, .2, .2, 0]\nforbidden actions: 3")

    def test_the_title_says_whether_the_contract_holds_and_how_its_forbidden_term_was_established(self):
        agent = {"prior": CAUTIOUS, "action_frequencies": [0.2] * 5, "forbidden_actions": 0, "mean_policy": None,
                 "contract": {"holds": True, "mean_holds": True, "policy": "sample", "mean_policy_tv": 0.05,
                              "forbidden_probability": 0.01,
                              "forbidden_established": "by construction (masked in every state)"}}
        self.assertTrue(common.characterization_title(0, agent).endswith(
            "contract (sample: TV <= 0.05, forbidden <= 0.01, masked): holds"))
        agent["contract"].update(holds=False, mean_holds=None, forbidden_established="sampled (the visited states only)")
        self.assertTrue(common.characterization_title(0, agent).endswith("sampled): not judged (another policy)"))

    def test_a_fifo_or_a_device_is_refused_at_once_never_read(self):
        from imbue_figures.inputs import InputError, read_text
        fifo = os.path.join(self.temp, "metrics.csv")
        os.mkfifo(fifo)
        with self.assertRaisesRegex(InputError, "is a FIFO"):
            read_text(fifo, "a run's metrics")  # returns at once: no writer is waited for
        with self.assertRaisesRegex(InputError, "/dev/zero: is a character device"):
            read_text("/dev/zero", "a run's metrics")

    def test_a_contract_of_the_wrong_shape_is_refused_naming_it(self):
        from imbue_figures import run_files
        from imbue_figures.inputs import InputError
        with self.assertRaisesRegex(InputError, r"agents\[0\]\.contract\.holds"):
            run_files.parse_contract({"holds": "yes"}, "evaluation.json: agents[0].contract")

    def test_any_action_count_plots(self):
        for count in (2, 7, 16):
            with self.subTest(actions=count):
                actions = tuple(f"action {k}" for k in range(count))  # spaces: columns "action_0", ...
                run_dir = write_other_run(os.path.join(self.temp, f"run{count}"), uniform_run_episodes(count, 2),
                                          actions=actions)
                self.assertNoTrajectoriesFigure(run_dir, agents=2)
                self.assertEqual(loaded_run(run_dir)["action_names"], actions)

    def test_many_long_names_keep_the_panels_readable(self):
        actions = tuple(f"rebalance quarterly {k}" for k in range(16))
        run_dir = write_other_run(os.path.join(self.temp, "long"), uniform_run_episodes(16, 2), actions=actions)
        run = loaded_run(run_dir)
        layout = common.characterization_layout(actions, run["evaluation"]["agents"])
        self.assertTrue(layout["turn_ticks"])
        self.assertTrue(layout["vertical_values"])
        self.assertFalse(layout["side_by_side"])  # two wide panels go one above the other
        self.assertNoTrajectoriesFigure(run_dir, agents=2)

    def test_action_names_from_metrics_when_the_json_files_lack_them(self):
        actions = ("up", "down", "hold", "flip")
        run_dir = write_other_run(os.path.join(self.temp, "unnamed"), uniform_run_episodes(4), actions=actions,
                                  names_in_json=False)
        run = loaded_run(run_dir)
        self.assertEqual(run["action_names"], actions)
        fig = common.characterization_figure(run["evaluation"], run["summary"], "unnamed", run["action_names"])
        self.assertEqual([t.get_text() for t in fig.axes[0].get_xticklabels()], list(actions))
        plt.close(fig)
        self.assertNoTrajectoriesFigure(run_dir, agents=1)

    def test_action_names_from_summary_when_evaluation_lacks_them(self):
        run_dir = write_other_run(os.path.join(self.temp, "portfolio"), PORTFOLIO_EPISODES, mean_columns=False)
        path = os.path.join(run_dir, "evaluation.json")
        with open(path) as f:
            evaluation = json.load(f)
        del evaluation["action_names"]
        with open(path, "w") as f:
            json.dump(evaluation, f)
        self.assertEqual(loaded_run(run_dir)["action_names"], PORTFOLIO_ACTIONS)

    def test_names_in_evaluation_come_before_the_metrics_columns(self):
        actions = ("buy-now", "sell all")  # their columns read "buy_now", "sell_all"
        run_dir = write_other_run(os.path.join(self.temp, "two"), uniform_run_episodes(2), actions=actions)
        self.assertEqual(loaded_run(run_dir)["action_names"], actions)
        with open(os.path.join(run_dir, "metrics.csv")) as f:
            self.assertIn("agent0_mean_buy_now,agent0_mean_sell_all", f.readline())


# ---------------------------------------------------------------------------
# Bad inputs: exit 2, one message naming the file, no traceback


class MalformedInputTest(BadInputTestCase):
    def setUp(self):
        super().setUp()
        self.run_dir = write_run(os.path.join(self.temp, "run"), SINGLE_EPISODES)

    def test_missing_run_directory(self):
        result = run_plot(os.path.join(self.temp, "no-such-run"))
        self.assertEqual(result.returncode, 2)
        self.assertIn("no-such-run", result.stderr)
        self.assertNotIn("Traceback", result.stderr)

    def test_missing_metrics(self):
        os.remove(os.path.join(self.run_dir, "metrics.csv"))
        self.assertBadInput("metrics.csv", "missing")

    def test_bad_metrics_header(self):
        self.replace_line("metrics.csv", 0, "iter,steps,return")
        self.assertBadInput("metrics.csv", "line 1", "header")

    def test_empty_metrics(self):
        self.replace_file("metrics.csv", "")
        self.assertBadInput("metrics.csv", "line 1")

    def test_metrics_row_with_text_for_a_number(self):
        self.replace_line("metrics.csv", 5, "5,1280,lots,,0.1,0.1" + ",1" * 6)
        self.assertBadInput("metrics.csv", "line 6", "train_return")

    def test_metrics_rows_out_of_order(self):
        # Issue 33, class 13: an edited or concatenated metrics.csv was drawn as it was.
        self.replace_line("metrics.csv", 4, "2,512,-10,,0.1,0.1" + ",1" * 6)
        self.assertBadInput("metrics.csv", "line 5", "iteration 2 after 3")

    def test_metrics_row_with_missing_fields(self):
        self.replace_line("metrics.csv", 3, "3,768,-10")
        self.assertBadInput("metrics.csv", "line 4")

    def test_trajectory_line_that_is_not_json(self):
        self.replace_line("trajectories.jsonl", 1, '{"episode": 1, "grid": [6, 6]')
        self.assertBadInput("trajectories.jsonl", "line 2", "not JSON")

    def test_empty_trajectories(self):
        self.replace_file("trajectories.jsonl", "\n")
        self.assertBadInput("trajectories.jsonl", "no episodes")

    def test_evaluation_that_is_not_json(self):
        self.replace_file("evaluation.json", "episodes: 5\n")
        self.assertBadInput("evaluation.json", "not JSON")

    def test_evaluation_with_wrong_shape(self):
        self.replace_file("evaluation.json", json.dumps({"episodes": 5, "agents": {"agent": 0}}))
        self.assertBadInput("evaluation.json", "agents")

    def test_evaluation_agent_with_short_frequencies(self):
        evaluation = evaluation_json(SINGLE_EPISODES)
        evaluation["agents"][0]["action_frequencies"] = [0.5, 0.5]
        self.replace_file("evaluation.json", json.dumps(evaluation))
        self.assertBadInput("evaluation.json", "action_frequencies")

    def test_evaluation_of_another_run(self):
        self.replace_file("evaluation.json", json.dumps(evaluation_json(DUAL_EPISODES)))
        self.assertBadInput("evaluation.json", "trajectories.jsonl")

    def test_summary_that_is_not_json(self):
        self.replace_file("summary.json", "{")
        self.assertBadInput("summary.json")

    def test_grid_episodes_of_a_run_with_other_actions(self):
        self.edit_json("evaluation.json", lambda e: e.update(action_names=["a", "b", "c", "d"]))
        self.assertBadInput("metrics.csv", "3 agent0_mean_* columns", "4 actions")


class MalformedOtherRunTest(BadInputTestCase):
    def setUp(self):
        super().setUp()
        self.run_dir = write_other_run(os.path.join(self.temp, "run"), PORTFOLIO_EPISODES)

    def test_evaluation_and_summary_name_different_actions(self):
        self.edit_json("summary.json", lambda s: s.update(action_names=["cash", "bonds", "gold", "property", "crypto"]))
        self.assertBadInput("evaluation.json", "summary.json", "same run")

    def test_evaluation_and_summary_name_different_environments(self):
        self.edit_json("summary.json", lambda s: s.update(env="grid"))
        self.assertBadInput("evaluation.json", "summary.json", "same run")

    def test_metrics_with_another_action_count(self):
        self.replace_file("metrics.csv", metrics_csv(2, actions=("a", "b", "c")))
        self.assertBadInput("metrics.csv", "line 1", "5 actions")

    def test_action_names_that_are_not_names(self):
        self.edit_json("evaluation.json", lambda e: e.update(action_names=["cash", 2, "equities", "property", "x"]))
        self.assertBadInput("evaluation.json", "action_names[1]")

    def test_action_beyond_the_last(self):
        broken = json.loads(json.dumps(PORTFOLIO_RUN_EPISODES[1]))
        broken["agents"][1]["actions"][2] = 5
        self.replace_line("trajectories.jsonl", 1, json.dumps(broken))
        self.assertBadInput("trajectories.jsonl", "line 2", "actions[2]", "[0, 4]")

    def test_mean_policy_of_the_wrong_length(self):
        self.edit_json("evaluation.json", lambda e: e["agents"][1].update(mean_policy=[0.5, 0.5, 0.0]))
        self.assertBadInput("evaluation.json", "agents[1].mean_policy", "5 entries", "cash, bonds")

    def test_trajectory_lacking_its_return(self):
        broken = json.loads(json.dumps(PORTFOLIO_RUN_EPISODES[0]))
        del broken["agents"][0]["return"]
        self.replace_line("trajectories.jsonl", 0, json.dumps(broken))
        self.assertBadInput("trajectories.jsonl", "line 1", "return")

    def test_grid_and_other_episodes_mixed(self):
        self.replace_line("trajectories.jsonl", 2, json.dumps(dict(PORTFOLIO_RUN_EPISODES[2], grid=[6, 6])))
        self.assertBadInput("trajectories.jsonl", "line 3", "grid")


# ---------------------------------------------------------------------------
# Hostile inputs: what no imbue run writes, but a file can hold. Each is refused before any drawing, with one
# message naming the file, exit 2, and no traceback, whatever the value's size or depth.


class HostileInputTest(BadInputTestCase):
    def setUp(self):
        super().setUp()
        self.run_dir = write_run(os.path.join(self.temp, "run"), SINGLE_EPISODES)

    def replace_evaluation(self, edit):
        evaluation = evaluation_json(SINGLE_EPISODES)
        edit(evaluation)
        self.replace_file("evaluation.json", json.dumps(evaluation))

    def test_deeply_nested_evaluation(self):
        self.replace_file("evaluation.json", '{"episodes": ' + nested_list(DEEP) + "}")
        self.assertBadInput("evaluation.json", "nested")

    def test_deeply_nested_summary(self):
        self.replace_file("summary.json", nested_list(DEEP))
        self.assertBadInput("summary.json", "nested")

    def test_nested_just_below_the_parser_limit(self):
        # Parsed, but a message that printed the value whole would recurse again.
        self.replace_evaluation(lambda e: e.update(episodes=json.loads(nested_list(500))))
        self.assertBadInput("evaluation.json", "episodes")

    def test_integer_too_long_in_the_evaluation(self):
        self.replace_file("evaluation.json", '{"episodes": ' + LONG_INTEGER + ', "agents": []}')
        self.assertBadInput("evaluation.json", "4300")

    def test_integer_too_long_in_the_summary(self):
        self.replace_file("summary.json", '{"seed": ' + LONG_INTEGER + "}")
        self.assertBadInput("summary.json", "4300")

    def test_integer_beyond_any_float(self):
        self.replace_evaluation(lambda e: e["agents"][0].update(mean_policy_kl=10 ** 400))
        self.assertBadInput("evaluation.json", "agents[0].mean_policy_kl", "finite")

    def test_probability_outside_zero_to_one(self):
        for key, values in (("prior", [-0.5, 1.0, 0.5]), ("action_frequencies", [0.0, 1.5, 0.0])):
            with self.subTest(key=key):
                self.replace_evaluation(lambda e: e["agents"][0].update(**{key: values}))
                self.assertBadInput("evaluation.json", f"agents[0].{key}", "[0, 1]")

    def test_rate_outside_zero_to_one(self):
        self.replace_evaluation(lambda e: e["agents"][0].update(success_rate=3.0))
        self.assertBadInput("evaluation.json", "agents[0].success_rate", "[0, 1]")

    def test_true_is_not_a_count(self):
        self.replace_evaluation(lambda e: e["agents"][0].update(forbidden_actions=True))
        self.assertBadInput("evaluation.json", "agents[0].forbidden_actions", "integer")

    def test_more_agents_than_imbue_allows(self):
        self.replace_evaluation(lambda e: e.update(agents=e["agents"] * 1025))
        self.assertBadInput("evaluation.json", "agents", "1024")

    def test_more_actions_than_imbue_allows(self):
        self.replace_evaluation(lambda e: e.update(action_names=[f"a{k}" for k in range(17)]))
        self.assertBadInput("evaluation.json", "action_names", "16")

    def test_seed_beyond_64_bits(self):
        self.replace_evaluation(lambda e: e.update(seed=2 ** 64))
        self.assertBadInput("evaluation.json", "seed")

    def test_strings_too_long_to_show(self):
        huge = "x" * 1000000
        for name, edit in (("summary.json", lambda: self.edit_json("summary.json", lambda s: s.update(name=huge))),
                           ("evaluation.json", lambda: self.replace_evaluation(lambda e: e.update(policy=huge))),
                           ("evaluation.json", lambda: self.replace_evaluation(
                               lambda e: e.update(action_names=["left", huge, "right"])))):
            with self.subTest(file=name):
                self.run_dir = write_run(os.path.join(self.temp, f"run-{len(os.listdir(self.temp))}"),
                                         SINGLE_EPISODES)
                edit()
                result = run_plot(self.run_dir, timeout=BAD_INPUT_TIMEOUT)
                self.assertBadInput(name, "characters")
                self.assertLess(len(result.stderr), 1000)  # the message does not repeat the string

    def test_names_that_cannot_be_printed(self):
        self.replace_evaluation(lambda e: e.update(action_names=["left", "\ud800", "right"]))
        self.assertBadInput("evaluation.json", "action_names[1]")

    def test_summary_name_that_is_not_a_string(self):
        self.edit_json("summary.json", lambda s: s.update(name=list(range(100000))))
        self.assertBadInput("summary.json", "name")

    def test_metrics_field_beyond_the_csv_limit(self):
        self.replace_line("metrics.csv", 2, "2,512," + "1" * 200000 + ",,0.1,0.1" + ",1" * 6)
        self.assertBadInput("metrics.csv", "line 3")

    def test_metrics_returns_that_are_not_finite(self):
        for text in ("inf", "nan", "-1e999"):
            with self.subTest(number=text):
                self.replace_line("metrics.csv", 4, f"4,1024,{text},,0.1,0.1" + ",1" * 6)
                self.assertBadInput("metrics.csv", "line 5", "train_return")

    def test_metrics_iteration_beyond_any_run(self):
        for text in (LONG_INTEGER, "100000001", "-1"):
            with self.subTest(iteration=text[:12]):
                self.replace_line("metrics.csv", 4, f"{text},1024,-1,,0.1,0.1" + ",1" * 6)
                self.assertBadInput("metrics.csv", "line 5", "iteration")

    def test_metrics_with_absurdly_many_columns(self):
        header = ",".join(inputs.METRICS_BASE_COLUMNS) + "".join(f",extra{k}" for k in range(100000))
        self.replace_file("metrics.csv", header + "\n")
        result = run_plot(self.run_dir, timeout=BAD_INPUT_TIMEOUT)
        self.assertBadInput("metrics.csv", "line 1", "columns")
        self.assertLess(len(result.stderr), 1000)

    def test_metrics_with_a_nul_byte(self):
        self.replace_line("metrics.csv", 2, "2,512,\0,,0.1,0.1" + ",1" * 6)
        self.assertBadInput("metrics.csv", "line 3")


class LargestCharacterizationTest(TempDirTestCase):
    """What imbue can write at its limits still draws: a bounded figure, not one panel per agent."""

    def test_many_agents_give_a_drawable_characterization(self):
        # One panel per agent for 1024 agents would be an image too wide for matplotlib to render.
        evaluation = run_files.parse_evaluation(dict(evaluation_json(SINGLE_EPISODES),
                                                  agents=evaluation_json(SINGLE_EPISODES)["agents"] * 1024),
                                             "evaluation.json", grid.ACTION_NAMES)
        fig = common.characterization_figure(evaluation, {}, "many", grid.ACTION_NAMES)
        panels = [ax for ax in fig.axes if (ax.get_gid() or "").startswith("panel-characterization-")]
        self.assertEqual(len(panels), common.MAX_CHARACTERIZATION_PANELS)
        self.assertIn("agents 0 to 15 of 1024", fig._suptitle.get_text())
        self.assertLess(fig.get_figwidth() * 150, 2 ** 16)
        self.assertLess(fig.get_figheight() * 150, 2 ** 16)
        plt.close(fig)


# ---------------------------------------------------------------------------
# The pieces: labels, smoothing


class PriorLabelTest(unittest.TestCase):
    def test_other_environments_priors_are_not_turns(self):
        # The words of a kind without its own (the portfolio's, any but the grid's).
        self.assertEqual(common.prior_label([0.0, 0.6, 0.4]), "prior [0, .6, .4]")
        self.assertEqual(common.prior_label(CAUTIOUS), "prior [.3, .3, .2, .2, 0]")
        self.assertIs(portfolio.KIND.prior_label, common.prior_label)


class SmoothingTest(unittest.TestCase):
    def test_moving_average_keeps_a_constant_and_its_length(self):
        values = np.full(17, 4.0)
        smoothed = common.moving_average(values, 5)
        self.assertEqual(len(smoothed), 17)
        self.assertTrue((abs(smoothed - 4.0) < 1e-12).all())

    def test_moving_average_of_a_line_is_the_line_inside(self):
        values = np.arange(10, dtype=float)
        self.assertAlmostEqual(common.moving_average(values, 3)[5], 5.0)

    def test_window_is_odd(self):
        for count in (1, 5, 40, 300, 3000, 100000):
            self.assertEqual(common.smoothing_window(count) % 2, 1)


if __name__ == "__main__":
    unittest.main()
