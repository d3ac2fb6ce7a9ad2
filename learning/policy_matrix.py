"""The policy matrix P-hat of histories x tests from the Trial / Success counts (paper section 5.2,
Algorithm 1 line 1).

The matrix has one row per history h (a node of the :class:`~learning.counting.PrefixTree`)
and one column per test t, with entries P(t | h) from the bias-corrected estimator. It is never
built whole: a column is a vector over the nodes (NaN where the data say nothing), and the columns
of the extensions o a q of a core test q come from q's column in one vectorised step,
``P(o a q | h) = cond[h o a] * P(q | h o a)`` (:class:`Extensions`), with the sampling variance
of each entry that the noise cutoff of discovery and the regressions need.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from learning.counting import PRIOR_WEIGHT, PrefixTree


@dataclass
class Column:
    """A test and its column of the policy matrix over the nodes of a tree (NaN: unknown)."""

    test: tuple[tuple[int, int], ...]
    values: np.ndarray
    variances: np.ndarray


class Extensions:
    """The columns o a q, for every (o, a), of one core test q, as ``(P, |A|)`` tables over the
    observation nodes (h, o): value, whether known, and what the noise model needs."""

    def __init__(self, tree: PrefixTree, col: Column) -> None:
        kids = tree.child_table()
        has = kids >= 0
        safe = np.where(has, kids, 0)
        vq = col.values[safe]
        known_q = ~np.isnan(col.values)
        qmean = weighted_mean(col.values, tree.count, known_q)
        self.values = np.where(has, tree.cond[safe] * np.nan_to_num(vq), 0.0)
        self.known = ~has | ~np.isnan(vq)
        # The value of q after the step, for the binomial variance of the step itself.
        self.after = np.where(has, np.nan_to_num(vq, nan=qmean), qmean)
        self.tail_var = np.where(has, tree.cond[safe] ** 2 * np.nan_to_num(col.variances[safe]), 0.0)
        if tree.exact:
            own = np.zeros(has.shape)
        else:
            trials = tree.trials[:, None].astype(np.float64)
            prior = PRIOR_WEIGHT * tree.pooled[tree.on_obs] / (trials + PRIOR_WEIGHT)
            own = np.where(has, tree.cond_var[safe] * np.nan_to_num(vq) ** 2,
                           prior * (1 - prior) / trials * qmean ** 2)
        self.variances = own + self.tail_var
        self.empty = not col.test
        self.has = has

    def column(self, tree: PrefixTree, test, o: int, a: int) -> Column:
        values = np.full(tree.n_nodes, np.nan)
        variances = np.full(tree.n_nodes, np.nan)
        sel = np.flatnonzero((tree.on_obs == o) & self.known[:, a])
        values[tree.on_node[sel]] = self.values[sel, a]
        variances[tree.on_node[sel]] = self.variances[sel, a]
        return Column(tuple(test), values, variances)


def weighted_mean(values, weights, mask) -> float:
    """The mean of ``values`` where ``mask``, weighted by ``weights`` (0 where no weight)."""
    w = weights[mask].astype(np.float64)
    return float((values[mask] * w).sum() / w.sum()) if w.sum() > 0 else 0.0


def empty_column(tree: PrefixTree) -> Column:
    """The column of the empty test: probability 1 after every history, without noise."""
    return Column((), np.ones(tree.n_nodes), np.zeros(tree.n_nodes))


def columns_for(tree: PrefixTree, tests) -> list[Column]:
    """The columns of ``tests`` (the empty test first, each test after its tail) on a tree."""
    columns = {(): empty_column(tree)}
    exts: dict = {}
    for t in tests[1:]:
        t = tuple(t)
        if t[1:] not in exts:
            exts[t[1:]] = Extensions(tree, columns[t[1:]])
        columns[t] = exts[t[1:]].column(tree, t, t[0][0], t[0][1])
    return [columns[tuple(t)] for t in tests]

