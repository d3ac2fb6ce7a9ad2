"""Two operations on discrete distributions that every model and teacher shares."""

from __future__ import annotations

import numpy as np


def normalise_rows(x: np.ndarray) -> np.ndarray:
    """Divide the last axis by its sum; rows with no mass become uniform."""
    x = np.asarray(x, dtype=float)
    s = x.sum(axis=-1, keepdims=True)
    if s.size and s.min() > 0:  # the common case (EM's smoothed counts): the same quotients, faster
        return x / s
    return np.where(s > 0, x / np.where(s > 0, s, 1.0), 1.0 / x.shape[-1])


def draw(p: np.ndarray, u: float) -> int:
    """The index with cumulative probability just above the uniform ``u`` (inverse CDF)."""
    return int(min(np.searchsorted(np.cumsum(p), u, side="right"), len(p) - 1))
