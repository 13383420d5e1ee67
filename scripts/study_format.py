"""Formatting shared by the study scripts' Markdown tables."""

import statistics


def mean_sd(values, digits, scale=1.0, suffix=""):
    """'mean ± sample sd' of values times scale, to digits places; the value alone for one seed."""
    values = [v * scale for v in values]
    if len(values) == 1:
        return f"{values[0]:.{digits}f}{suffix}"
    return f"{statistics.mean(values):.{digits}f} ± {statistics.stdev(values):.{digits}f}{suffix}"
