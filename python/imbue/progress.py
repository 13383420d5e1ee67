"""The default progress display of imbue.train: one text line redrawn in
place, which a terminal and a notebook's output cell both show."""

import math
import sys
import time


class TextProgress:
    """A progress bar: iteration, percent, iterations per second, time left
    and the last testing return. Call it with each progress dict; it returns
    True (go on)."""

    def __init__(self, stream=None, width=30, min_interval=0.2):
        self.stream = stream or sys.stderr
        self.width = width
        self.min_interval = min_interval
        self._start = None
        self._last_draw = 0.0

    def __call__(self, progress):
        now = time.monotonic()
        if self._start is None:
            self._start = (now, progress["iteration"] - 1)
        done = progress["iteration"]
        total = max(progress["iterations"], 1)
        finished = done >= total
        if not finished and now - self._last_draw < self.min_interval:
            return True
        self._last_draw = now
        elapsed = now - self._start[0]
        rate = (done - self._start[1]) / elapsed if elapsed > 0 else 0.0
        left = (total - done) / rate if rate > 0 else math.nan
        filled = int(self.width * done / total)
        test = progress.get("last_test_return")
        test_text = "" if test is None or math.isnan(test) else f"  test return {test:.3f}"
        line = (f"\r[{'#' * filled}{'.' * (self.width - filled)}] {done}/{total} {100 * done / total:5.1f}%"
                f"  {rate:.1f} it/s  {_duration(left)} left{test_text}")
        self.stream.write(line)
        if finished:
            self.stream.write("\n")
        self.stream.flush()
        return True


def _duration(seconds):
    if math.isnan(seconds):
        return "?"
    seconds = int(round(seconds))
    return f"{seconds // 60}m{seconds % 60:02d}s" if seconds >= 60 else f"{seconds}s"
