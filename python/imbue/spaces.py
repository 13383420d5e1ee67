"""Observation and action spaces.

gymnasium is not required (it is not a Debian package): where it imports,
imbue's environments describe themselves with gymnasium.spaces.Box and
Discrete; elsewhere with the small classes below, which offer the same
attributes a training loop reads (shape, dtype, n, low, high, contains,
sample)."""

import numpy as np

try:  # pragma: no cover - depends on the user's environment
    import gymnasium.spaces as _gym_spaces
except Exception:  # noqa: BLE001 - any import failure means "not available"
    _gym_spaces = None


class Box:
    """Real vectors of a fixed shape between low and high."""

    def __init__(self, low, high, shape, dtype=np.float32):
        self.shape = tuple(shape)
        self.dtype = np.dtype(dtype)
        self.low = np.full(self.shape, low, dtype=self.dtype)
        self.high = np.full(self.shape, high, dtype=self.dtype)
        self._rng = np.random.default_rng()

    def contains(self, x):
        x = np.asarray(x)
        return x.shape == self.shape and bool(np.all(x >= self.low) and np.all(x <= self.high))

    def sample(self):
        low = np.where(np.isfinite(self.low), self.low, -1.0)
        high = np.where(np.isfinite(self.high), self.high, 1.0)
        return self._rng.uniform(low, high).astype(self.dtype)

    def seed(self, seed=None):
        self._rng = np.random.default_rng(seed)

    def __repr__(self):
        return f"Box({self.low.min()}, {self.high.max()}, {self.shape}, {self.dtype})"


class Discrete:
    """The integers 0 .. n-1."""

    def __init__(self, n):
        self.n = int(n)
        self.shape = ()
        self.dtype = np.dtype(np.int64)
        self._rng = np.random.default_rng()

    def contains(self, x):
        try:
            return 0 <= int(x) < self.n and int(x) == x
        except (TypeError, ValueError):
            return False

    def sample(self):
        return int(self._rng.integers(self.n))

    def seed(self, seed=None):
        self._rng = np.random.default_rng(seed)

    def __repr__(self):
        return f"Discrete({self.n})"


def box(size):
    """An unbounded float32 vector of `size` values."""
    if _gym_spaces is not None:  # pragma: no cover
        return _gym_spaces.Box(-np.inf, np.inf, (size,), np.float32)
    return Box(-np.inf, np.inf, (size,), np.float32)


def discrete(n):
    if _gym_spaces is not None:  # pragma: no cover
        return _gym_spaces.Discrete(n)
    return Discrete(n)
