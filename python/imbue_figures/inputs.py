"""Reading and checking a run's files, whatever its environment kind: InputError, the require_* checks (each
naming the file and the place in it), JSON and CSV text, and metrics.csv.

The lowest layer: it imports no other module of the package. What every environment writes in trajectories.jsonl,
evaluation.json and summary.json is read by run_files, on top of these checks.
"""

import csv
import json
import math
import os
import stat

import numpy as np

METRICS_BASE_COLUMNS = ("iteration", "env_steps", "train_return", "test_return", "rollout_seconds", "update_seconds")
# metrics.csv's per-agent columns of the batch's mean action: agent0_mean_<action name>.
MEAN_ACTION_COLUMN_PREFIX = "agent0_mean_"

# What imbue itself accepts, so no file it writes goes beyond (config.h, regularizer.h, apps/imbue/main.cc); a
# kind's module has its own (the grid's sides, the spread's plane). Anything beyond is not from an imbue run and
# is refused before it is drawn: it would otherwise take minutes, or all memory, to draw.
MAX_AGENTS = 1024  # kMaxConfigAgents
MIN_ACTIONS, MAX_ACTIONS = 2, 16  # kMaxActions
MAX_EPISODE_STEPS = 1_000_000  # env.max_steps, the longest an episode of any environment imbue ships
MAX_EPISODES = 100_000_000  # imbue eval --episodes
MAX_ITERATIONS = 100_000_000  # train.iterations
MAX_SEED = 2 ** 64 - 1  # imbue eval --seed
MAX_COUNT = 2 ** 63 - 1  # counts over every step of every episode (forbidden actions): an int64 in imbue
# Probabilities and frequencies are written with a few significant digits: allow their rounding.
PROBABILITY_TOLERANCE = 1e-6
# Names (of actions, environments, policies, runs) are short words in every imbue file; a longer text is not one.
MAX_NAME_LENGTH = 200
# metrics.csv: the base columns, then per agent three losses and one mean per action.
MAX_METRICS_COLUMNS = len(METRICS_BASE_COLUMNS) + MAX_AGENTS * (3 + MAX_ACTIONS)
# An error message quotes at most this much of a bad value, so that it stays one readable line.
MAX_QUOTED_LENGTH = 60
# Keys named in a message, at most.
MAX_QUOTED_KEYS = 3


class InputError(Exception):
    """An input file is missing or does not have the documented format."""


# ---------------------------------------------------------------------------
# Validation helpers: each names where in the file the problem is.


def is_number(value):
    # bool is an int subclass in Python, but true/false is never a valid number here.
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def is_integer(value):
    return isinstance(value, int) and not isinstance(value, bool)


def quoted(value):
    """A short, always printable rendering of a value for an error message, whatever its size or depth."""
    if isinstance(value, list):
        return f"a list of {len(value)} entries"
    if isinstance(value, dict):
        return f"an object with {len(value)} keys"
    if isinstance(value, str) and len(value) > MAX_QUOTED_LENGTH:
        return f"a text of {len(value)} characters"
    if is_integer(value) and abs(value) >= 10 ** MAX_QUOTED_LENGTH:
        return f"an integer of {len(str(abs(value)))} digits"
    return json.dumps(value)  # ASCII: escapes whatever the terminal could not print


def require_key(obj, key, where):
    if not isinstance(obj, dict):
        raise InputError(f"{where}: expected a JSON object")
    if key not in obj:
        raise InputError(f"{where}: missing key '{key}'")
    return obj[key]


def require_number(value, where, low=-math.inf, high=math.inf):
    """A finite float in [low, high]: JSON's NaN, Infinity and 1e999 (read as inf) are no figure imbue writes,
    and neither is an integer too large for a float."""
    if not is_number(value):
        raise InputError(f"{where}: expected a number, found {quoted(value)}")
    try:
        number = float(value)
    except OverflowError:
        number = math.inf
    if not math.isfinite(number):
        raise InputError(f"{where}: expected a finite number, found {quoted(value)}")
    if not low <= number <= high:
        raise InputError(f"{where}: expected a number in [{low:g}, {high:g}], found {number:g}")
    return number


def require_probability(value, where):
    """A number in [0, 1], up to the rounding of the few digits it was written with."""
    number = require_number(value, where)
    if not -PROBABILITY_TOLERANCE <= number <= 1 + PROBABILITY_TOLERANCE:
        raise InputError(f"{where}: expected a probability in [0, 1], found {number:g}")
    return min(1.0, max(0.0, number))


def require_integer(value, where, low=None, high=None):
    if not is_integer(value):
        raise InputError(f"{where}: expected an integer, found {quoted(value)}")
    if (low is not None and value < low) or (high is not None and value > high):
        raise InputError(f"{where}: expected an integer in [{low}, {high}], found {quoted(value)}")
    return value


def require_list(value, where, length=None, most=None):
    if not isinstance(value, list):
        raise InputError(f"{where}: expected a list, found {quoted(value)}")
    if length is not None and len(value) != length:
        raise InputError(f"{where}: expected {length} entries, found {len(value)}")
    if most is not None and len(value) > most:
        raise InputError(f"{where}: {len(value)} entries, more than any imbue run writes (at most {most})")
    return value


def require_numbers(value, where, length, low=-math.inf, high=math.inf):
    return [require_number(v, f"{where}[{k}]", low, high)
            for k, v in enumerate(require_list(value, where, length))]


def require_probabilities(value, where, length):
    return [require_probability(v, f"{where}[{k}]") for k, v in enumerate(require_list(value, where, length))]


def require_name(value, where):
    """A short printable text: a name in an imbue file, never a line break, a control character or a lone
    surrogate (which could not even be printed in this message)."""
    if not isinstance(value, str):
        raise InputError(f"{where}: expected a string, found {quoted(value)}")
    if len(value) > MAX_NAME_LENGTH:
        raise InputError(f"{where}: {len(value)} characters, longer than any name imbue writes "
                         f"(at most {MAX_NAME_LENGTH})")
    if not value.isprintable():
        raise InputError(f"{where}: {quoted(value)} has characters that are not printable")
    return value


def parse_json(text, where, line_from_error=False):
    """JSON text as Python values, or an InputError naming `where`.

    Besides bad syntax, the json module raises for what it parses but Python cannot hold: RecursionError for
    nesting deeper than the stack, ValueError for an integer longer than int's string-conversion limit,
    MemoryError for a value too large. None of these is in a file imbue writes.
    """
    try:
        return json.loads(text)
    except json.JSONDecodeError as error:  # a ValueError too: before it
        line = f" line {error.lineno}" if line_from_error else ""
        raise InputError(f"{where}{line}: not JSON ({error.msg})") from None
    except RecursionError:
        raise InputError(f"{where}: JSON nested too deeply to read") from None
    except ValueError as error:
        # The limit's message ends in advice for programmers ("; use sys.set_int_max_str_digits() ...").
        raise InputError(f"{where}: JSON that Python cannot read ({str(error).split(';')[0]})") from None
    except MemoryError:
        raise InputError(f"{where}: JSON too large to read into memory") from None


# The most any file the figures read may hold: a million episodes' trajectories fit well within it.
MAX_INPUT_BYTES = 4 << 30


def read_text(path, what):
    """A regular file's text (the rule every imbue reader follows: a FIFO or a device is refused at once, never
    read, and so is a file larger than MAX_INPUT_BYTES)."""
    try:
        # O_NONBLOCK: opening a FIFO with no writer returns instead of hanging.
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise InputError(f"{path}: missing ({what})") from None
    except OSError as error:
        raise InputError(f"{path}: cannot read: {error}") from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            kind = ("a FIFO (named pipe)" if stat.S_ISFIFO(info.st_mode) else "a character device"
                    if stat.S_ISCHR(info.st_mode) else "a directory" if stat.S_ISDIR(info.st_mode)
                    else "not a regular file")
            raise InputError(f"{path}: is {kind}; the figures read only regular files ({what})")
        if info.st_size > MAX_INPUT_BYTES:
            raise InputError(f"{path}: {info.st_size} bytes, more than the {MAX_INPUT_BYTES >> 20} MiB a figure's "
                             f"input may hold")
        os.set_blocking(fd, True)
        with os.fdopen(fd, encoding="utf-8", closefd=True) as f:
            fd = None
            return f.read()
    except (OSError, UnicodeDecodeError) as error:
        raise InputError(f"{path}: cannot read: {error}") from None
    finally:
        if fd is not None:
            os.close(fd)



# ---------------------------------------------------------------------------
# JSON objects and their optional fields


def key_names(keys):
    """"'grid'", "'a', 'b' and 2 more": a few of the keys, each quoted short."""
    keys = sorted(keys)
    shown = ", ".join(f"'{key}'" if len(key) <= MAX_QUOTED_LENGTH else quoted(key) for key in keys[:MAX_QUOTED_KEYS])
    return shown + (f" and {len(keys) - MAX_QUOTED_KEYS} more" if len(keys) > MAX_QUOTED_KEYS else "")


def load_json_object(path, what):
    obj = parse_json(read_text(path, what), path, line_from_error=True)
    if not isinstance(obj, dict):
        raise InputError(f"{path}: expected a JSON object at the top level")
    return obj


def optional_string(obj, key, where):
    """A name, or None where the key is absent or null."""
    value = obj.get(key)
    return None if value is None else require_name(value, f"{where}: {key}")


def optional_integer(obj, key, where, low, high):
    """None unless the value is an integer, as files from before a key had its meaning may have anything there;
    an integer must be in [low, high], as it is shown."""
    value = obj.get(key)
    return require_integer(value, f"{where}: {key}", low, high) if is_integer(value) else None


# ---------------------------------------------------------------------------
# metrics.csv


def parse_optional_float(text, where):
    """An empty field means "not measured" (test_return on most rows; the trainer writes NaN so). Anything else
    must be a finite number: "inf", "nan" and "1e999" are no return an episode had."""
    if text.strip() == "":
        return math.nan
    try:
        number = float(text)
    except ValueError:
        raise InputError(f"{where}: expected a number or an empty field, found {quoted(text)}") from None
    if not math.isfinite(number):
        raise InputError(f"{where}: expected a finite number or an empty field, found {quoted(text)}")
    return number


def parse_iteration(text, where):
    # The length check first: int() of thousands of digits raises a ValueError of its own, and is slow.
    if len(text) > len(str(MAX_ITERATIONS)) or not text.strip().isdigit():
        raise InputError(f"{where}: iteration {quoted(text)} is not an integer in [0, {MAX_ITERATIONS}]")
    iteration = int(text)
    if iteration > MAX_ITERATIONS:
        raise InputError(f"{where}: iteration {iteration} is not an integer in [0, {MAX_ITERATIONS}]")
    return iteration


def check_metrics_header(header, path):
    if header is None:
        raise InputError(f"{path} line 1: empty file, expected the header '{','.join(METRICS_BASE_COLUMNS)},...'")
    if len(header) > MAX_METRICS_COLUMNS:
        raise InputError(f"{path} line 1: {len(header)} columns, more than a run of {MAX_AGENTS} agents with "
                         f"{MAX_ACTIONS} actions writes ({MAX_METRICS_COLUMNS})")
    if tuple(header[:len(METRICS_BASE_COLUMNS)]) != METRICS_BASE_COLUMNS:
        shown = ",".join(header)
        shown = shown if len(shown) <= 200 else shown[:200] + "..."
        raise InputError(f"{path} line 1: bad header '{shown}': "
                         f"expected it to start with '{','.join(METRICS_BASE_COLUMNS)}'")


def mean_action_columns(header, path):
    """The action names in agent0's mean_<action> columns (as written there: anything but [A-Za-z0-9_] is '_')."""
    names = tuple(c[len(MEAN_ACTION_COLUMN_PREFIX):] for c in header if c.startswith(MEAN_ACTION_COLUMN_PREFIX))
    if len(names) > MAX_ACTIONS:
        raise InputError(f"{path} line 1: {len(names)} {MEAN_ACTION_COLUMN_PREFIX}* columns, more actions than "
                         f"imbue allows ({MAX_ACTIONS})")
    return tuple(require_name(name, f"{path} line 1, column {MEAN_ACTION_COLUMN_PREFIX}{name[:20]}")
                 for name in names)


def csv_rows(text, path):
    """(line number, fields) of each row; csv.Error (a field beyond the module's size limit, a NUL byte, a stray
    quote) as an InputError naming the line."""
    reader = csv.reader(text.splitlines())
    while True:
        try:
            row = next(reader)
        except StopIteration:
            return
        except csv.Error as error:
            raise InputError(f"{path} line {reader.line_num}: not CSV ({error})") from None
        yield reader.line_num, row


def load_metrics(path):
    """Returns {"iteration", "train_return", "test_return"} as numpy arrays (NaN where not measured), and
    "action_columns", the action names of the mean-action columns (empty if it has none)."""
    rows = csv_rows(read_text(path, "written by 'imbue train'"), path)
    _, header = next(rows, (1, None))
    check_metrics_header(header, path)
    iterations, train, test = [], [], []
    for line_number, row in rows:
        if not row:
            continue
        if len(row) != len(header):
            raise InputError(f"{path} line {line_number}: {len(row)} fields, the header has {len(header)}")
        where = f"{path} line {line_number}"
        iteration = parse_iteration(row[0], where)
        # The trainer writes one row per iteration, in order (a resume continues the file): a row that repeats
        # or goes back is an edited or concatenated file, and would draw one run's curve over another's.
        if iterations and iteration <= iterations[-1]:
            raise InputError(f"{where}: iteration {iteration} after {iterations[-1]}: the trainer writes each "
                             "iteration once, in order (an edited or concatenated file?)")
        iterations.append(iteration)
        train.append(parse_optional_float(row[2], f"{where}, train_return"))
        test.append(parse_optional_float(row[3], f"{where}, test_return"))
    return {"iteration": np.array(iterations, dtype=float), "train_return": np.array(train, dtype=float),
            "test_return": np.array(test, dtype=float), "action_columns": mean_action_columns(header, path)}

