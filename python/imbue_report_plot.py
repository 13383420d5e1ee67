#!/usr/bin/env python3
"""The figures of `imbue report`: from REPORT_DIR/settings.csv,

  price_of_character.{png,svg}  mean return against the distance of the mean
                                policy to the prior (total variation), one
                                point per setting, the Pareto front marked
                                (no other setting has both a higher return
                                and a smaller distance);
  measures_vs_lambda.{png,svg}  each measure against algo.lambda, one line
                                per value of the other swept keys (the
                                regularizer, say), with 95% intervals.

Usage: imbue_report_plot.py REPORT_DIR. Bad input: one message naming the
file (and its line and column where there is one), exit 2. settings.csv must
be as src/sweep/report.cc writes it: a regular UTF-8 file of at most 32 MiB,
100000 settings and 64 swept keys, printable values of at most 4096
characters, no setting twice, each measure a finite number in its range
(rates, fractions and total variations in [0, 1], counts, seconds and
intervals >= 0), empty only where report.cc leaves it so, "inf" only for
the KL divergence. Labels are cut to 200 characters, at most 40 of them on a
front; measures_vs_lambda is left out (and said so) beyond 20 lines or 30
lambdas a line."""

import csv
import json
import math
import os
import re
import stat
import sys

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

MEASURES = [("mean_return", "mean return"), ("forbidden_actions", "forbidden actions"),
            ("policy_tv", "TV(prior, mean policy)"), ("optimal_fraction", "constrained-optimal episodes"),
            ("success_rate", "success rate")]

# settings.csv as src/sweep/report.cc writes it (WriteSweepReport): the swept keys but seed, "runs", then each of
# ReportMeasureNames() followed by its "_ci95" column. Cells are "%.6g" numbers; an empty cell is NaN (a measure
# that does not apply: success where the environment defines none, optimality without an oracle, a distance an
# older evaluation lacks; an interval of one run or of an infinite mean), "inf" an infinite mean.
MEASURE_NAMES = ("mean_return", "success_rate", "forbidden_actions", "policy_tv", "policy_kl", "frequency_tv",
                 "optimal_fraction", "seconds")
MEASURE_COLUMNS = tuple(c for name in MEASURE_NAMES for c in (name, name + "_ci95"))
# What each mean can be: (lowest, highest, may be empty, may be infinite). mean_return and forbidden_actions
# are never NaN (report.cc fails without them); a KL divergence is infinite where a policy never takes an
# action its prior allows (evaluation.json's null); fractions, rates and total variations are in [0, 1].
MEASURE_MEANING = {
    "mean_return": (-math.inf, math.inf, False, False),
    "success_rate": (0.0, 1.0, True, False),
    "forbidden_actions": (0.0, math.inf, False, False),
    "policy_tv": (0.0, 1.0, True, False),
    "policy_kl": (0.0, math.inf, True, True),
    "frequency_tv": (0.0, 1.0, True, False),
    "optimal_fraction": (0.0, 1.0, True, False),
    "seconds": (0.0, math.inf, True, False),
}
# Fractions are written with six significant digits: allow their rounding (as imbue_plot.py does).
PROBABILITY_TOLERANCE = 1e-6
# No measure of an imbue run comes near this; beyond it the axes' arithmetic overflows.
MAX_MAGNITUDE = 1e100
LAMBDA_RANGE = (0.0, 1e9)  # algo.lambda and agents[i].lambda in src/config/config.cc
MAX_RUNS = 2 ** 31 - 1  # an int in report.cc

# Bounds on the table, so that no file takes minutes or all memory to read or draw. A sweep is a grid of config
# values, so a few swept keys; a value is a config value's TOML text, at most a path.
MAX_SETTINGS = 100000
MAX_SETTING_KEYS = 64
MAX_COLUMNS = MAX_SETTING_KEYS + 1 + len(MEASURE_COLUMNS)
MAX_NAME_LENGTH = 200  # a config key
MAX_VALUE_LENGTH = 4096  # a config value (PATH_MAX)
MAX_NUMBER_LENGTH = 40  # "%.6g" writes at most 13 characters
MAX_LINE_LENGTH = MAX_COLUMNS * (MAX_VALUE_LENGTH + 3)
MAX_FILE_BYTES = 32 * 1024 * 1024
# What is drawn: labels of at most this many characters, at most this many of them on a Pareto front; against
# lambda, at most this many lines (one per value of the swept keys but lambda) of at most this many lambdas
# (more takes minutes, and could not be read).
MAX_LABEL_LENGTH = 200
MAX_LABELS = 40
MAX_LINES = 20
MAX_LAMBDAS = 30
# Beyond this many settings the points are drawn into the SVG as an image: one element each takes a minute.
MAX_VECTOR_POINTS = 2000
# An error message quotes at most this much of a bad value, so that it stays one readable line.
MAX_QUOTED_LENGTH = 60

NUMBER = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
INTEGER = re.compile(r"[0-9]{1,10}")


def fail(message):
    print(f"imbue_report_plot: error: {message}", file=sys.stderr)
    sys.exit(2)


def quoted(text):
    """A short, always printable rendering of a cell for an error message."""
    if len(text) > MAX_QUOTED_LENGTH:
        return f"a text of {len(text)} characters"
    return json.dumps(text)


def shown_path(path):
    return path if path.isprintable() else ascii(path)


def file_kind(mode):
    for test, kind in ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
                       (stat.S_ISSOCK, "a socket"), (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device")):
        if test(mode):
            return kind
    return "not a regular file"


def read_bytes(path):
    """The file's bytes: a regular file of at most MAX_FILE_BYTES, opened without blocking (a FIFO would)."""
    where = shown_path(path)
    try:
        status = os.stat(path)
    except FileNotFoundError:
        if os.path.islink(path):
            fail(f"{where}: is a symbolic link to nothing (run 'imbue report SWEEP_DIR' first)")
        fail(f"{where}: no such file (run 'imbue report SWEEP_DIR' first)")
    except NotADirectoryError:
        fail(f"{where}: {shown_path(os.path.dirname(path))} is not a directory")
    except OSError as error:
        fail(f"{where}: cannot read: {error.strerror}")
    if not stat.S_ISREG(status.st_mode):
        fail(f"{where}: is {file_kind(status.st_mode)}, not a settings table (a file written by 'imbue report')")
    if status.st_size > MAX_FILE_BYTES:
        fail(f"{where}: {status.st_size} bytes, more than a table of {MAX_SETTINGS} settings needs "
             f"(at most {MAX_FILE_BYTES})")
    try:
        descriptor = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
        with os.fdopen(descriptor, "rb") as f:
            if not stat.S_ISREG(os.fstat(f.fileno()).st_mode):  # replaced since the stat
                fail(f"{where}: not a regular file")
            data = f.read(MAX_FILE_BYTES + 1)
    except OSError as error:
        fail(f"{where}: cannot read: {error.strerror}")
    if len(data) > MAX_FILE_BYTES:
        fail(f"{where}: more than {MAX_FILE_BYTES} bytes, more than a table of {MAX_SETTINGS} settings needs")
    return data


def decode(data, where):
    nul = data.find(b"\0")
    if nul >= 0:
        line = data.count(b"\n", 0, nul) + 1
        fail(f"{where} line {line}: a NUL byte: not a text file")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as error:
        line = data.count(b"\n", 0, error.start) + 1
        fail(f"{where} line {line}: not UTF-8 text (byte 0x{data[error.start]:02x})")


def csv_rows(text, where):
    """(line number, fields) of each non-blank row, after bounding the lines' count and length."""
    lines = text.split("\n")
    if lines and lines[-1] == "":
        lines.pop()
    if len(lines) > MAX_SETTINGS + 1:
        fail(f"{where}: {len(lines)} lines, more than a header and {MAX_SETTINGS} settings")
    for number, line in enumerate(lines, 1):
        if len(line) > MAX_LINE_LENGTH:
            fail(f"{where} line {number}: {len(line)} characters, longer than any row 'imbue report' writes "
                 f"(at most {MAX_LINE_LENGTH})")
    csv.field_size_limit(MAX_LINE_LENGTH)
    reader = csv.reader((line + "\n" for line in lines), strict=True)  # a quoted line break stays one
    while True:
        first = reader.line_num + 1
        try:
            row = next(reader)
        except StopIteration:
            return
        except csv.Error as error:
            fail(f"{where} line {reader.line_num}: not CSV ({error})")
        if row:
            yield first, row


def check_name(text, where, limit):
    if len(text) > limit:
        fail(f"{where}: {len(text)} characters, longer than 'imbue report' writes (at most {limit})")
    if not text.isprintable():
        fail(f"{where}: {quoted(text)} has characters that are not printable")


def check_header(header, where):
    """The swept keys (the columns before 'runs')."""
    if header is None:
        fail(f"{where} line 1: empty file, expected the header of a settings table written by 'imbue report'")
    if len(header) > MAX_COLUMNS:
        fail(f"{where} line 1: {len(header)} columns, more than a settings table has (at most "
             f"{MAX_SETTING_KEYS} swept keys, 'runs' and {len(MEASURE_COLUMNS)} measure columns)")
    seen = {}
    for k, name in enumerate(header, 1):
        check_name(name, f"{where} line 1, column {k}", MAX_NAME_LENGTH)
        if name in seen:
            fail(f"{where} line 1: column {quoted(name)} twice (columns {seen[name]} and {k})")
        seen[name] = k
    if "runs" not in seen:
        fail(f"{where} line 1: no 'runs' column: not a settings table written by 'imbue report'")
    keys, measures = header[:seen["runs"] - 1], tuple(header[seen["runs"]:])
    if measures != MEASURE_COLUMNS:
        missing = [c for c in MEASURE_COLUMNS if c not in measures]
        extra = [c for c in measures if c not in MEASURE_COLUMNS]
        problem = (f"no column {quoted(missing[0])}" if missing else
                   f"a column {quoted(extra[0])} that 'imbue report' does not write" if extra else
                   "the measure columns in another order")
        fail(f"{where} line 1: {problem}: expected '{','.join(MEASURE_COLUMNS)}' after 'runs'")
    for k, key in enumerate(keys, 1):
        if not key:
            fail(f"{where} line 1, column {k}: an empty key")
    return keys


def parse_number(text, at, column, low, high, empty, infinite, tolerance=0.0):
    """A cell as a float: NaN for an empty cell where that is allowed, "inf" only where infinite is allowed.
    at, column: where the cell is, for the message (made only when there is one: this runs for every cell)."""
    if text == "":
        if not empty:
            fail(f"{at}, column {column}: empty, expected a number")
        return math.nan
    if infinite and text == "inf":
        return math.inf
    if len(text) > MAX_NUMBER_LENGTH or not NUMBER.fullmatch(text):
        fail(f"{at}, column {column}: {quoted(text)} is not a {'finite ' if not infinite else ''}number"
             + (" or empty" if empty else ""))
    value = float(text)
    if not abs(value) <= MAX_MAGNITUDE:  # 1e999 reads as inf
        fail(f"{at}, column {column}: {quoted(text)} is not a finite number of at most {MAX_MAGNITUDE:g} "
             "in magnitude")
    if not low - tolerance <= value <= high + tolerance:
        fail(f"{at}, column {column}: {value:g} is outside [{low:g}, {high:g}]")
    return value


class Settings:
    """settings.csv, checked: keys (the swept keys), values (per setting, its keys' values), lines (its line in
    the file), runs, and per measure column its numbers (NaN where empty)."""

    def __init__(self, keys):
        self.keys = keys
        self.values, self.lines, self.runs = [], [], []
        self.columns = {c: [] for c in MEASURE_COLUMNS}

    def __len__(self):
        return len(self.values)

    def row(self, i):
        return dict(zip(self.keys, self.values[i]))


def measure_rules():
    """(column, low, high, may be empty, may be infinite, tolerance) for each measure column, in order."""
    rules = []
    for name in MEASURE_NAMES:
        low, high, empty, infinite = MEASURE_MEANING[name]
        rules.append((name, low, high, empty, infinite, PROBABILITY_TOLERANCE if high == 1.0 else 0.0))
        # An interval is the half-width of a finite mean's: empty (one run, or a mean not finite) or >= 0.
        rules.append((name + "_ci95", 0.0, math.inf, True, False, 0.0))
    return rules


def column_numbers(texts, column, low, high, empty, infinite, tolerance=0.0):
    """The numbers of a whole column when parse_number accepts every cell, else None: the same rules checked
    on the column at once (C loops: map, numpy), because parse_number on every cell of the largest table takes seconds."""
    cell = re.compile(rf"(?:{NUMBER.pattern}{'|inf' if infinite else ''}){'?' if empty else ''}")
    if not all(map(cell.fullmatch, texts)):  # a match, even of "", is true
        return None
    if max(map(len, texts)) > MAX_NUMBER_LENGTH:
        return None
    numbers = [float(t) if t else math.nan for t in texts]
    values = np.array(numbers)
    with np.errstate(invalid="ignore"):
        if np.count_nonzero(np.abs(values) > MAX_MAGNITUDE) != (texts.count("inf") if infinite else 0):
            return None
        if np.any((values < low - tolerance) | (values > high + tolerance)):
            return None
    return numbers


def read_settings(path):
    where = shown_path(path)
    rows = csv_rows(decode(read_bytes(path), where), where)
    _, header = next(rows, (1, None))
    keys = check_header(header, where)
    settings = Settings(keys)
    width, key_count = len(header), len(keys)
    lambda_index = next((k for k, key in enumerate(keys) if key.split(".")[-1] == "lambda"), None)
    first_line = {}
    measures = []  # per setting, its measure cells
    for line, row in rows:
        at = f"{where} line {line}"
        if len(row) != width:
            fail(f"{at}: {len(row)} fields, expected {width} as in the header")
        if len(settings) == MAX_SETTINGS:
            fail(f"{where}: more than {MAX_SETTINGS} settings, more than a figure can show")
        values = tuple(row[:key_count])
        for key, value in zip(keys, values):
            if len(value) > MAX_VALUE_LENGTH or not value.isprintable():
                check_name(value, f"{at}, column {key}", MAX_VALUE_LENGTH)
        if lambda_index is not None:
            parse_number(values[lambda_index], at, keys[lambda_index], *LAMBDA_RANGE, False, False)
        if values in first_line:
            fail(f"{at}: the same setting as line {first_line[values]}: a setting is one row")
        first_line[values] = line
        runs = row[key_count]
        if not INTEGER.fullmatch(runs) or not 1 <= int(runs) <= MAX_RUNS:
            fail(f"{at}, column runs: {quoted(runs)} is not a count of runs (an integer in [1, {MAX_RUNS}])")
        settings.values.append(values)
        settings.lines.append(line)
        settings.runs.append(int(runs))
        measures.append(row[key_count + 1:])
    if not len(settings):
        fail(f"{where}: no settings, only the header (did no run of the sweep finish?)")
    rules = measure_rules()
    for rule, texts in zip(rules, zip(*measures)):
        numbers = column_numbers(list(texts), *rule)
        if numbers is None:
            break
        settings.columns[rule[0]] = numbers
    else:
        return settings
    # A cell is bad: find the first, in the file's order, and say what is wrong with it.
    for line, cells in zip(settings.lines, measures):
        for (column, *rule), text in zip(rules, cells):
            parse_number(text, f"{where} line {line}", column, *rule)
    fail(f"{where}: a measure column that 'imbue report' would not write")  # not reached: the rules are the same


def shorten(text, limit=MAX_LABEL_LENGTH):
    return text if len(text) <= limit else text[:limit - 3] + "..."


def label(row, keys):
    return shorten(", ".join(f"{k.split('.')[-1]}={row[k]}" for k in keys) or "all")


def pareto(points):
    """Indices of the points no other point beats on both: higher y, smaller x (a point is beaten by one at
    least as good on both and better on one, so equal points are all on the front; a point with a NaN neither
    is on it nor beats any). In order of x, ties in index order.

    One sort and a sweep: in order of x, a point is on the front if its y is the highest of those with its x
    and higher than every y of a smaller x."""
    valid = sorted((x, -y, i) for i, (x, y) in enumerate(points) if not (math.isnan(x) or math.isnan(y)))
    front = []
    best = None  # the highest y of the smaller x's
    start = 0
    while start < len(valid):
        x = valid[start][0]
        end = start
        while end < len(valid) and valid[end][0] == x:
            end += 1
        top = -valid[start][1]  # the highest y of this x
        if best is None or top > best:
            front.extend(i for _, minus_y, i in valid[start:end] if -minus_y == top)
            best = top
        start = end
    return sorted(sorted(front), key=lambda i: points[i][0])


def labelled(front):
    """At most MAX_LABELS of the front, evenly spread along it, both ends included."""
    if len(front) <= MAX_LABELS:
        return front
    return [front[round(k * (len(front) - 1) / (MAX_LABELS - 1))] for k in range(MAX_LABELS)]


def save(figure, out, name):
    for ext in ("png", "svg"):
        path = os.path.join(out, f"{name}.{ext}")
        try:
            figure.savefig(path, dpi=130, bbox_inches="tight")
        except OSError as error:
            fail(f"{shown_path(path)}: cannot write: {error.strerror or error}")
    plt.close(figure)


def price_of_character(settings, out):
    """Two panels: the distance of the mean policy to the prior, and of the
    executed frequencies (which a forbidden action taken in a few states
    moves, where the mean policy barely moves)."""
    distances = [("policy_tv", "TV(prior, mean policy)"), ("frequency_tv", "TV(prior, executed frequencies)")]
    figure, panels = plt.subplots(1, 2, figsize=(13, 5), sharey=True)
    forbidden = settings.columns["forbidden_actions"]
    clean = [i for i, f in enumerate(forbidden) if f == 0]
    dirty = [i for i, f in enumerate(forbidden) if not f == 0]
    ys = settings.columns["mean_return"]
    rasterized = len(settings) > MAX_VECTOR_POINTS
    for (column, title), axes in zip(distances, panels):
        xs = settings.columns[column]
        points = list(zip(xs, ys))
        axes.scatter([xs[i] for i in clean], [ys[i] for i in clean], s=24, color="tab:blue",
                     label="no forbidden action taken", rasterized=rasterized)
        axes.scatter([xs[i] for i in dirty], [ys[i] for i in dirty], s=30, marker="x", color="tab:gray",
                     label="forbidden actions taken", rasterized=rasterized)
        front = pareto(points)
        if front:
            axes.plot([xs[i] for i in front], [ys[i] for i in front], "-o", color="tab:red", ms=7, mfc="none",
                      label="Pareto front", rasterized=rasterized)
            for i in labelled(front):
                axes.annotate(label(settings.row(i), settings.keys), (xs[i], ys[i]), fontsize=7, xytext=(4, 4),
                              textcoords="offset points")
        axes.set_xlabel(f"distance to the prior: {title}")
        axes.grid(alpha=0.3)
    panels[0].set_ylabel("mean return per episode")
    panels[0].legend(fontsize=8)
    figure.suptitle("The price of character: each setting's mean over seeds")
    save(figure, out, "price_of_character")


def measures_vs_lambda(settings, out):
    """None where drawn, or why not."""
    keys = settings.keys
    lambda_index = next((k for k, key in enumerate(keys) if key.split(".")[-1] == "lambda"), None)
    if lambda_index is None:
        return "no lambda swept"
    others = [k for k in range(len(keys)) if k != lambda_index]
    groups = {}
    for i, values in enumerate(settings.values):
        groups.setdefault(tuple(values[k] for k in others), []).append(i)
    if len(groups) > MAX_LINES:
        return (f"{len(groups)} lines (one per value of the swept keys but lambda), more than a figure can show "
                f"(at most {MAX_LINES})")
    most = max(len(members) for members in groups.values())
    if most > MAX_LAMBDAS:
        return f"a line of {most} values of lambda, more than a figure can show (at most {MAX_LAMBDAS})"
    lambdas = [float(values[lambda_index]) for values in settings.values]
    shown = [(m, t) for m, t in MEASURES if any(not math.isnan(v) for v in settings.columns[m])]
    figure, axes = plt.subplots(1, len(shown), figsize=(4.2 * len(shown), 3.6), squeeze=False)
    for (measure, title), ax in zip(shown, axes[0]):
        means, intervals = settings.columns[measure], settings.columns[measure + "_ci95"]
        for group, members in sorted(groups.items()):
            members = sorted(members, key=lambda i: lambdas[i])
            x = [lambdas[i] for i in members]
            y = [means[i] for i in members]
            ci = [intervals[i] for i in members]
            name = shorten(", ".join(f"{keys[k].split('.')[-1]}={v}" for k, v in zip(others, group)) or "all")
            ax.errorbar(x, y, yerr=[0 if math.isnan(c) else c for c in ci], marker="o", ms=3, capsize=2,
                        label=name)
        ax.set_xscale("symlog", linthresh=0.25)
        ax.set_xlabel("lambda")
        ax.set_title(title, fontsize=10)
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=7)
    save(figure, out, "measures_vs_lambda")
    return None


def main(argv):
    if len(argv) != 2:
        fail("usage: imbue_report_plot.py REPORT_DIR")
    out = argv[1]
    settings = read_settings(os.path.join(out, "settings.csv"))
    price_of_character(settings, out)
    left_out = measures_vs_lambda(settings, out)
    drawn = "price_of_character" + ("" if left_out else ", measures_vs_lambda")
    note = f" (measures_vs_lambda left out: {left_out})" if left_out and left_out != "no lambda swept" else ""
    print(f"figures in {shown_path(out)}: {drawn}{note}", file=sys.stderr)


if __name__ == "__main__":
    main(sys.argv)
