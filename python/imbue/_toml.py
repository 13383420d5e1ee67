"""Writes the plain values a config holds (numbers, strings, booleans, lists,
tables, lists of tables) as TOML text, for the C++ reader: imbue reads every
config through the same validating reader, from a file or from a dict."""

import math
import numbers


def value(v, key="value"):
    """One TOML value: bool, int, float, str, or a list of those."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, numbers.Integral):
        return str(int(v))
    if isinstance(v, numbers.Real):
        f = float(v)
        if math.isnan(f):
            return "nan"
        if math.isinf(f):
            return "inf" if f > 0 else "-inf"
        return repr(f)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
    if hasattr(v, "tolist"):  # numpy arrays and scalars
        return value(v.tolist(), key)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(value(x, key) for x in v) + "]"
    raise TypeError(f"{key}: {type(v).__name__} cannot be written to a config (numbers, strings, booleans, lists)")


def _is_table(v):
    return isinstance(v, dict)


def _is_table_array(v):
    return isinstance(v, (list, tuple)) and len(v) > 0 and all(isinstance(x, dict) for x in v)


def dumps(config, _prefix=""):
    """A config dict as TOML: scalars first, then tables, then arrays of tables."""
    lines = []
    for key, v in config.items():
        if not (_is_table(v) or _is_table_array(v)):
            lines.append(f"{key} = {value(v, _prefix + key)}")
    for key, v in config.items():
        if _is_table(v):
            lines.append(f"\n[{_prefix}{key}]")
            lines.append(dumps(v, _prefix + key + ".").strip("\n"))
    for key, v in config.items():
        if _is_table_array(v):
            for entry in v:
                lines.append(f"\n[[{_prefix}{key}]]")
                lines.append(dumps(entry, _prefix + key + ".").strip("\n"))
    return "\n".join(line for line in lines if line != "") + "\n"


def override(key, v):
    """A --set style "key=value" override from a Python value."""
    return f"{key}={value(v, key)}"
