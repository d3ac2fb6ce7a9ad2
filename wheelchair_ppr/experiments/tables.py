"""Markdown table cells from the summaries of experiment rows (mean +- standard error)."""

from __future__ import annotations

import math
from collections import defaultdict

import numpy as np


def summarise(rows, metric: str):
    """method -> sorted [(size, mean, standard error, n)] over trials."""
    groups = defaultdict(list)
    for r in rows:
        if r["metric"] == metric and not math.isnan(r["value"]):
            groups[(r["method"], r["size"])].append(r["value"])
    out = defaultdict(list)
    for (method, size), values in sorted(groups.items()):
        v = np.array(values)
        se = v.std(ddof=1) / np.sqrt(len(v)) if len(v) > 1 else 0.0
        out[method].append((size, float(v.mean()), float(se), len(v)))
    return out


def cell(summary, method, size) -> str:
    """``mean +- se`` of one method at one size, ``-`` where it did not run."""
    for s, mean, se, _n in summary.get(method, []):
        if s == size:
            return f"{mean:.4f} +- {se:.4f}"
    return "-"


def value(summary, method, size) -> float:
    """The mean of one method at one size, NaN where it did not run."""
    for s, mean, _, _ in summary.get(method, []):
        if s == size:
            return mean
    return math.nan
