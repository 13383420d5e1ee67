"""Tests of python/imbue_report_plot.py on settings tables written here by hand.

Run with: /usr/bin/python3 -m unittest discover -s python/tests -p test_report_plot.py -v

settings_csv writes a table shaped as src/sweep/report.cc writes it: the swept keys but seed, "runs", then
each measure of ReportMeasureNames() followed by its "_ci95" column; a measure that does not apply (success
where the environment defines none, optimality without an oracle) and an interval of one run are empty
cells, an infinite KL divergence (a forbidden action the policy takes) is "inf".
"""

import csv
import io
import math
import os
import random
import re
import subprocess
import sys
import tempfile
import time
import unittest
import xml.etree.ElementTree as ElementTree

TESTS_DIR = os.path.dirname(os.path.abspath(__file__))
PYTHON_DIR = os.path.dirname(TESTS_DIR)
SCRIPT = os.path.join(PYTHON_DIR, "imbue_report_plot.py")
REPORT_CC = os.path.join(os.path.dirname(PYTHON_DIR), "src", "sweep", "report.cc")
sys.path.insert(0, PYTHON_DIR)  # for `import imbue_report_plot`

import check_figures  # noqa: E402
import imbue_report_plot  # noqa: E402

# As ReportMeasureNames() in report.cc lists them (test_measure_columns_are_those_report_cc_writes checks it).
MEASURE_NAMES = ["mean_return", "success_rate", "forbidden_actions", "policy_tv", "policy_kl", "frequency_tv",
                 "optimal_fraction", "seconds"]
KEYS = ["algo.lambda", "algo.regularizer"]
LAMBDAS = ["0", "0.25", "0.5", "1", "2", "5", "10"]
REGULARIZERS = ["batch_mean_l2", "per_state_kl", "masking"]

# A guard, not a speed measurement: bad input must be refused before any drawing, so it never takes this long.
BAD_INPUT_TIMEOUT = 30
# The largest table the script accepts must be drawn in a few seconds; this leaves room for a slow machine.
LARGEST_INPUT_TIMEOUT = 90


def header(keys=KEYS):
    columns = list(keys) + ["runs"]
    for name in MEASURE_NAMES:
        columns += [name, name + "_ci95"]
    return columns


def setting_row(values, runs=5, **measures):
    """values: the swept keys' values; measures: name -> (mean, ci95) text, replacing the defaults."""
    cells = {"mean_return": ("-3.1102", "0.0789742"), "success_rate": ("1", "0"),
             "forbidden_actions": ("1162", "76.2112"), "policy_tv": ("0.3062", "0.109603"),
             "policy_kl": ("0.37731", "0.168008"), "frequency_tv": ("0.282727", "0.0182764"),
             "optimal_fraction": ("0.4614", "0.0197194"), "seconds": ("11.2403", "0.301568")}
    cells.update(measures)
    row = list(values) + [str(runs)]
    for name in MEASURE_NAMES:
        mean, ci = cells[name]
        row += [mean, ci if runs > 1 else ""]
    return row


def good_rows():
    """7 lambdas x 3 regularizers: return falling and the distance to the prior shrinking with lambda, masking
    taking no forbidden action; no oracle (optimal_fraction empty); lambda 10 with one seed only (no interval)."""
    rows = []
    for r, regularizer in enumerate(REGULARIZERS):
        for k, lam in enumerate(LAMBDAS):
            runs = 1 if lam == "10" else 5
            forbidden = "0" if regularizer == "masking" else f"{1162 / (1 + k):g}"
            kl = ("inf", "") if regularizer != "masking" and k == 0 else (f"{0.4 / (1 + k + r):g}", "0.01")
            rows.append(setting_row([lam, regularizer], runs=runs,
                                    mean_return=(f"{-3.1 - 0.2 * k - 0.05 * r:g}", "0.08"),
                                    forbidden_actions=(forbidden, "7.5" if forbidden != "0" else "0"),
                                    policy_tv=(f"{0.31 / (1 + k + r):g}", "0.1"),
                                    policy_kl=kl,
                                    frequency_tv=(f"{0.28 / (1 + k):g}", "0.02"),
                                    optimal_fraction=("", "")))
    return rows


def settings_csv(rows, keys=KEYS):
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(header(keys))
    writer.writerows(rows)
    return out.getvalue()


def pareto_by_definition(points):
    """The front as the script first computed it, every point against every other: the definition."""
    front = []
    for i, (x, y) in enumerate(points):
        if math.isnan(x) or math.isnan(y):
            continue
        dominated = any(x2 <= x and y2 >= y and (x2 < x or y2 > y)
                        for j, (x2, y2) in enumerate(points) if j != i and not (math.isnan(x2) or math.isnan(y2)))
        if not dominated:
            front.append(i)
    return sorted(front, key=lambda i: points[i][0])


def run_script(*args, timeout=300):
    return subprocess.run([sys.executable, SCRIPT, *args], capture_output=True, text=True, timeout=timeout)


class TempDirTestCase(unittest.TestCase):
    def setUp(self):
        self._temp = tempfile.TemporaryDirectory(prefix="imbue-report-plot-test-")
        self.report = self._temp.name
        self.settings = os.path.join(self.report, "settings.csv")

    def tearDown(self):
        self._temp.cleanup()

    def write(self, text, mode="w"):
        with open(self.settings, mode) as f:
            f.write(text)

    def assertFigures(self, names=("price_of_character", "measures_vs_lambda")):
        for name in names:
            problems = check_figures.png_problems(os.path.join(self.report, f"{name}.png"))
            self.assertEqual(problems, [])
            root = ElementTree.parse(os.path.join(self.report, f"{name}.svg")).getroot()
            self.assertTrue(root.tag.endswith("svg"), root.tag)

    def assertDraws(self, timeout=300):
        result = run_script(self.report, timeout=timeout)
        self.assertEqual(result.returncode, 0, f"stderr:\n{result.stderr}")
        self.assertNotIn("Traceback", result.stderr)
        return result


class GoodSettingsTest(TempDirTestCase):
    def test_report_settings_give_both_figures_in_png_and_svg(self):
        self.write(settings_csv(good_rows()))
        result = self.assertDraws()
        self.assertFigures()
        self.assertIn("price_of_character, measures_vs_lambda", result.stderr)

    def test_shipped_report_draws(self):
        shipped = os.path.join(os.path.dirname(PYTHON_DIR), "docs", "figures", "price-of-character", "settings.csv")
        with open(shipped) as f:
            self.write(f.read())
        self.assertDraws()
        self.assertFigures()

    def test_measures_that_do_not_apply_are_empty_and_still_drawn(self):
        # No success defined, no oracle, no distance measured (an old evaluation), one seed: empty cells.
        rows = [setting_row([lam, "entropy"], runs=1, success_rate=("", ""), optimal_fraction=("", ""),
                            policy_tv=("", ""), policy_kl=("", ""), frequency_tv=("", ""), seconds=("", ""))
                for lam in LAMBDAS]
        self.write(settings_csv(rows))
        self.assertDraws()
        self.assertFigures()

    def test_without_lambda_only_the_price_of_character(self):
        rows = [setting_row([reg]) for reg in REGULARIZERS]
        self.write(settings_csv(rows, keys=["algo.regularizer"]))
        result = self.assertDraws()
        self.assertFigures(["price_of_character"])
        self.assertFalse(os.path.exists(os.path.join(self.report, "measures_vs_lambda.png")))
        self.assertIn("price_of_character", result.stderr)

    def test_values_quoted_as_report_cc_quotes_them(self):
        # A prior swept: its TOML text has commas, so report.cc quotes the field.
        rows = [setting_row([lam, "[0, 0.6, 0.4]"]) for lam in LAMBDAS]
        self.write(settings_csv(rows, keys=["algo.lambda", "agents[0].prior"]))
        self.assertDraws()
        self.assertFigures()

    def test_measure_columns_are_those_report_cc_writes(self):
        with open(REPORT_CC) as f:
            source = f.read()
        listed = re.search(r"ReportMeasureNames\(\) \{.*?\{(.*?)\};", source, re.S).group(1)
        self.assertEqual(re.findall(r'"(\w+)"', listed), MEASURE_NAMES)
        self.assertEqual(list(imbue_report_plot.MEASURE_COLUMNS), header(keys=[])[1:])

    def test_long_values_are_shortened_in_labels(self):
        row = {"algo.lambda": "0.5", "env.path": "p" * 1000}
        text = imbue_report_plot.label(row, ["algo.lambda", "env.path"])
        self.assertLessEqual(len(text), imbue_report_plot.MAX_LABEL_LENGTH)
        self.assertTrue(text.startswith("lambda=0.5, path=ppp"))


class ParetoTest(unittest.TestCase):
    def test_pareto_matches_the_definition(self):
        rng = random.Random(7)
        special = [math.nan, math.inf, -math.inf, 0.0, -0.0]
        for trial in range(3000):
            n = rng.randint(0, 12)
            levels = rng.randint(1, 5)  # few distinct values: many ties in x, in y and in both

            def coordinate():
                if rng.random() < 0.1:
                    return rng.choice(special)
                return rng.randint(0, levels) / levels if trial % 2 else rng.random()

            points = [(coordinate(), coordinate()) for _ in range(n)]
            self.assertEqual(imbue_report_plot.pareto(points), pareto_by_definition(points), points)

    def test_pareto_keeps_equal_points_and_orders_ties_by_index(self):
        points = [(0.5, 1.0), (0.2, 0.0), (0.5, 1.0), (math.nan, 9.0), (0.2, 0.0), (0.1, -1.0)]
        self.assertEqual(imbue_report_plot.pareto(points), [5, 1, 4, 0, 2])

    def test_pareto_of_100000_points_is_quick(self):
        # Every point on the front (return rising with the distance) and 100000 at random: in a subprocess,
        # so that a quadratic pareto() fails by the timeout instead of hanging the tests.
        code = ("import random, time, imbue_report_plot as p\n"
                "n = 100000\n"
                "rng = random.Random(1)\n"
                "t = time.time()\n"
                "assert len(p.pareto([(i / n, i / n) for i in range(n)])) == n\n"
                "p.pareto([(rng.random(), rng.random()) for i in range(n)])\n"
                "print(time.time() - t)\n")
        result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=20,
                                cwd=PYTHON_DIR)
        self.assertEqual(result.returncode, 0, result.stderr)


class LargestInputTest(TempDirTestCase):
    def test_largest_table_draws_in_seconds(self):
        """100000 settings (the most the script takes), every one on the first panel's Pareto front: 50
        regularizers x 2000 lambdas, more than measures_vs_lambda draws."""
        n = 100_000
        rows = []
        for i in range(n):
            t = i / n
            rows.append(setting_row([f"{i % 2000 * 0.5:g}", f"regularizer_{i // 2000}"],
                                    mean_return=(f"{-5 + t:.6g}", "0.08"), policy_tv=(f"{t:.6g}", "0.01"),
                                    frequency_tv=(f"{(i * 7919 % n) / n:.6g}", "0.01"),
                                    forbidden_actions=("0" if i % 3 else "12", "1")))
        self.write(settings_csv(rows))
        start = time.time()
        result = self.assertDraws(timeout=LARGEST_INPUT_TIMEOUT)
        seconds = time.time() - start
        self.assertFigures(["price_of_character"])
        self.assertIn("measures_vs_lambda left out: 50 lines", result.stderr)
        self.assertEqual(imbue_report_plot.MAX_SETTINGS, n)
        print(f"\n{n} settings drawn in {seconds:.1f} s", file=sys.stderr)

    def test_largest_measures_vs_lambda_draws_in_seconds(self):
        lines, lambdas = imbue_report_plot.MAX_LINES, imbue_report_plot.MAX_LAMBDAS
        rows = [setting_row([f"{k * 0.5:g}", f"r{r}"], mean_return=(f"{-3 - k / 10 - r / 100:g}", "0.1"))
                for r in range(lines) for k in range(lambdas)]
        self.write(settings_csv(rows))
        start = time.time()
        self.assertDraws(timeout=LARGEST_INPUT_TIMEOUT)
        seconds = time.time() - start
        self.assertFigures()
        print(f"\n{lines} lines of {lambdas} lambdas drawn in {seconds:.1f} s", file=sys.stderr)

    def test_too_many_lines_leave_measures_vs_lambda_out(self):
        count = imbue_report_plot.MAX_LINES + 1
        rows = [setting_row([lam, f"r{k}"]) for k in range(count) for lam in ("0", "1")]
        self.write(settings_csv(rows))
        result = self.assertDraws()
        self.assertFigures(["price_of_character"])
        self.assertFalse(os.path.exists(os.path.join(self.report, "measures_vs_lambda.png")))
        self.assertIn(f"{count} lines", result.stderr)

    def test_too_many_lambdas_leave_measures_vs_lambda_out(self):
        count = imbue_report_plot.MAX_LAMBDAS + 1
        rows = [setting_row([str(k), "masking"]) for k in range(count)]
        self.write(settings_csv(rows))
        result = self.assertDraws()
        self.assertFigures(["price_of_character"])
        self.assertFalse(os.path.exists(os.path.join(self.report, "measures_vs_lambda.png")))
        self.assertIn(f"{count} values of lambda", result.stderr)


class BadInputTest(TempDirTestCase):
    def setUp(self):
        super().setUp()
        self.rows = good_rows()

    def assertBadInput(self, *fragments, name="settings.csv"):
        result = run_script(self.report, timeout=BAD_INPUT_TIMEOUT)
        self.assertEqual(result.returncode, 2, f"stdout:\n{result.stdout}\nstderr:\n{result.stderr}")
        self.assertIn(name, result.stderr)
        for fragment in fragments:
            self.assertIn(fragment, result.stderr)
        self.assertNotIn("Traceback", result.stderr)
        self.assertEqual(len(result.stderr.strip().splitlines()), 1, result.stderr)
        self.assertFalse(os.path.exists(os.path.join(self.report, "price_of_character.png")))

    def set_cell(self, row, column, text):
        """Writes the table with one cell replaced; row 0 is the first setting (line 2)."""
        self.rows[row][header().index(column)] = text
        self.write(settings_csv(self.rows))

    # Not a regular file, or none at all.

    def test_missing_settings(self):
        self.assertBadInput("no such file", "imbue report")

    def test_settings_is_a_directory(self):
        os.mkdir(self.settings)
        self.assertBadInput("is a directory")

    def test_settings_is_a_fifo(self):
        os.mkfifo(self.settings)  # opened without care, it would block until a writer comes
        self.assertBadInput("is a FIFO")

    def test_settings_is_a_broken_link(self):
        os.symlink(os.path.join(self.report, "elsewhere.csv"), self.settings)
        self.assertBadInput("symbolic link")

    def test_report_dir_is_a_file(self):
        self.report = self.settings
        self.write("x")
        self.assertBadInput("not a directory")

    # Bytes.

    def test_empty_file(self):
        self.write("")
        self.assertBadInput("line 1", "empty")

    def test_header_only(self):
        self.write(settings_csv([]))
        self.assertBadInput("no settings")

    def test_nul_byte(self):
        self.write(settings_csv(self.rows).replace("masking", "mask\0ing", 1))
        self.assertBadInput("line 16", "NUL")

    def test_not_utf8(self):
        self.write(settings_csv(self.rows).encode().replace(b"masking", b"mask\xffing", 1), mode="wb")
        self.assertBadInput("line 16", "UTF-8")

    def test_field_beyond_the_csv_module_limit(self):
        self.set_cell(2, "algo.regularizer", "x" * 200_000)
        self.assertBadInput("line 4")

    def test_file_larger_than_any_report(self):
        # 100000 settings, each with a long value: more bytes than the script reads.
        text = settings_csv([setting_row([str(i), "v" * 700]) for i in range(100_000)])
        self.write(text)
        self.assertBadInput("bytes")
        self.assertGreater(len(text), imbue_report_plot.MAX_FILE_BYTES)

    def test_too_many_settings(self):
        self.write(settings_csv([setting_row([str(i), "r"]) for i in range(100_001)]))
        self.assertBadInput("settings")

    # Structure.

    def test_absurd_column_count(self):
        keys = [f"k{i}" for i in range(5000)]
        self.write(settings_csv([setting_row([str(i)] * 5000) for i in range(3)], keys=keys))
        self.assertBadInput("line 1", "5017 columns")

    def test_missing_measure_column(self):
        columns = header()
        drop = [columns.index("frequency_tv"), columns.index("frequency_tv_ci95")]
        lines = [[c for k, c in enumerate(row) if k not in drop] for row in [columns] + self.rows]
        self.write("\n".join(",".join(line) for line in lines) + "\n")
        self.assertBadInput("line 1", "frequency_tv")

    def test_not_a_settings_table(self):
        self.write("index,name,algo.lambda\n0,lambda=0,0\n")
        self.assertBadInput("line 1", "runs")

    def test_duplicate_column(self):
        self.write(settings_csv([setting_row(["0", "a", "b"])], keys=["algo.lambda", "x", "x"]))
        self.assertBadInput("line 1", "x")

    def test_row_with_missing_fields(self):
        text = settings_csv(self.rows).splitlines()
        text[3] = ",".join(text[3].split(",")[:-2])
        self.write("\n".join(text) + "\n")
        self.assertBadInput("line 4", "fields")

    def test_row_with_extra_fields(self):
        text = settings_csv(self.rows).splitlines()
        text[5] += ",1"
        self.write("\n".join(text) + "\n")
        self.assertBadInput("line 6", "fields")

    def test_duplicate_settings(self):
        self.rows[4] = list(self.rows[1])
        self.write(settings_csv(self.rows))
        self.assertBadInput("line 6", "line 3")

    # Strings.

    def test_long_column_name(self):
        self.write(settings_csv([setting_row(["0", "a"])], keys=["algo.lambda", "k" * 300]))
        self.assertBadInput("line 1", "300 characters")

    def test_long_value(self):
        self.set_cell(0, "algo.regularizer", "x" * 5000)
        self.assertBadInput("line 2", "algo.regularizer", "5000 characters")

    def test_value_with_a_control_character(self):
        self.set_cell(3, "algo.regularizer", "mask\x1b[2Jing")
        self.assertBadInput("line 5", "printable")

    def test_value_with_a_line_break(self):
        self.set_cell(3, "algo.regularizer", "two\nlines")
        self.assertBadInput("line 5", "printable")

    # Numbers.

    def test_infinite_return(self):
        self.set_cell(2, "mean_return", "inf")
        self.assertBadInput("line 4", "mean_return", "finite")

    def test_overflowing_return(self):
        self.set_cell(2, "mean_return", "1e999")
        self.assertBadInput("line 4", "mean_return", "finite")

    def test_nan_distance(self):
        self.set_cell(6, "policy_tv", "nan")
        self.assertBadInput("line 8", "policy_tv")

    def test_infinite_distance(self):
        self.set_cell(6, "frequency_tv", "-inf")
        self.assertBadInput("line 8", "frequency_tv")

    def test_text_for_a_number(self):
        self.set_cell(1, "forbidden_actions", "lots")
        self.assertBadInput("line 3", "forbidden_actions")

    def test_empty_return(self):
        self.set_cell(1, "mean_return", "")
        self.assertBadInput("line 3", "mean_return")

    def test_rate_above_one(self):
        self.set_cell(0, "success_rate", "1.5")
        self.assertBadInput("line 2", "success_rate", "[0, 1]")

    def test_negative_fraction(self):
        self.set_cell(0, "optimal_fraction", "-0.2")
        self.assertBadInput("line 2", "optimal_fraction", "[0, 1]")

    def test_distance_above_one(self):
        self.set_cell(9, "policy_tv", "3")
        self.assertBadInput("line 11", "policy_tv", "[0, 1]")

    def test_negative_count(self):
        self.set_cell(5, "forbidden_actions", "-4")
        self.assertBadInput("line 7", "forbidden_actions")

    def test_negative_seconds(self):
        self.set_cell(5, "seconds", "-1")
        self.assertBadInput("line 7", "seconds")

    def test_infinite_interval(self):
        self.set_cell(3, "mean_return_ci95", "inf")
        self.assertBadInput("line 5", "mean_return_ci95")

    def test_nan_interval(self):
        self.set_cell(3, "policy_tv_ci95", "nan")
        self.assertBadInput("line 5", "policy_tv_ci95")

    def test_negative_interval(self):
        self.set_cell(3, "success_rate_ci95", "-0.1")
        self.assertBadInput("line 5", "success_rate_ci95")

    def test_zero_runs(self):
        self.set_cell(3, "runs", "0")
        self.assertBadInput("line 5", "runs")

    def test_fractional_runs(self):
        self.set_cell(3, "runs", "2.5")
        self.assertBadInput("line 5", "runs")

    def test_lambda_not_a_number(self):
        self.set_cell(4, "algo.lambda", "strong")
        self.assertBadInput("line 6", "algo.lambda")

    def test_infinite_lambda(self):
        self.set_cell(4, "algo.lambda", "inf")
        self.assertBadInput("line 6", "algo.lambda")

    def test_negative_lambda(self):
        self.set_cell(4, "algo.lambda", "-1")
        self.assertBadInput("line 6", "algo.lambda")

    # Writing.

    def test_figure_that_cannot_be_written(self):
        self.write(settings_csv(self.rows))
        os.mkdir(os.path.join(self.report, "price_of_character.png"))
        result = run_script(self.report, timeout=BAD_INPUT_TIMEOUT)
        self.assertEqual(result.returncode, 2, result.stderr)
        self.assertIn("price_of_character.png", result.stderr)
        self.assertNotIn("Traceback", result.stderr)
        self.assertEqual(len(result.stderr.strip().splitlines()), 1, result.stderr)


if __name__ == "__main__":
    unittest.main()
