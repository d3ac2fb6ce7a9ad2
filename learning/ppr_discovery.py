"""Core-test discovery (paper Algorithm 1, lines 2-8): grow the core set Q from the empty test by
the independent extensions o a q of each core test q.

Both methods start from Q = [empty test] and extend each core test in turn; each extension column
is regressed on the core columns (:func:`learning.ppr_regression.regress`):

* ``gauss-jordan``: the regression is the elimination of Gauss-Jordan on the weighted normal
  equations. A column's *pivot* is ``sqrt(RSS / sum w y^2)``, the diagonal element that the column
  keeps after elimination once the columns are scaled to unit weighted norm: 0 for a column in the
  span of Q, 1 for one orthogonal to it. With ``epsilon`` set, a column is independent when its
  pivot is >= epsilon (the paper's fixed cutoff; 0.9 keeps few core tests on small data). Without
  it (the default) the cutoff comes from the counts: a column is independent when its weighted
  residual exceeds the upper ``alpha / candidates`` quantile of what binomial sampling noise of
  those counts would leave (a scaled chi-square with the noise's mean and variance,
  :func:`_noise_quantile`).
* ``svd``: the whitened residual matrix of all the remaining extensions of q (rows histories,
  columns candidates, each entry divided by its noise standard deviation) has a top singular value
  that noise alone keeps below ``sqrt(max column entries) + sqrt(max row entries) + z``; while it is
  above, the candidate carrying most of the top singular vector (the first pivot of column-pivoted
  QR on the signal direction) is added and the residuals recomputed.

The strongest independent candidate enters first (:func:`_pick`), then the others are re-tested,
so the order of (o, a) never decides which of two near-copies becomes a core test.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse
from scipy.special import chdtri, ndtri  # scipy.stats costs ~0.5 s of import in every process

from learning.counting import PrefixTree
from learning.policy_matrix import Column, Extensions, empty_column
from learning.ppr_regression import PIVOT_TOLERANCE, Candidate, Design, regress


@dataclass
class DiscoveryResult:
    """The core tests found (the empty test first, each test after its tail), their columns and
    the pivot with which each entered."""

    core_tests: list[tuple[tuple[int, int], ...]]
    columns: list[Column]
    pivots: list[float]  # the pivot (or singular value) with which each core test entered


def discover(
    tree: PrefixTree, method: str = "gauss-jordan", epsilon: float | None = None,
    max_history: int | None = None, max_test: int | None = None, max_core_tests: int = 64,
    alpha: float = 0.01,
) -> DiscoveryResult:
    """Algorithm 1: grow the core set from the empty test by independent extensions o a q."""
    if method not in ("gauss-jordan", "svd"):
        raise ValueError(f"unknown discovery method {method!r} (gauss-jordan or svd)")
    cores = [empty_column(tree)]
    pivots = [1.0]
    queue = [0]
    n_act = tree.n_actions
    while queue and len(cores) < max_core_tests:
        qi = queue.pop(0)
        q = cores[qi]
        if max_test is not None and len(q.test) + 1 > max_test:
            continue
        ext = Extensions(tree, q)
        have = {c.test for c in cores}
        remaining = [
            (o, a) for o in range(tree.n_observations) for a in range(n_act)
            if ((o, a),) + q.test not in have
        ]
        while remaining and len(cores) < max_core_tests:
            design = Design(tree, cores, max_history)
            by_o: dict[int, list[int]] = {}
            for o, a in remaining:
                by_o.setdefault(o, []).append(a)
            cands = [c for o, acts in by_o.items() for c in regress(design, ext, o, acts)]
            cands = [c for c in cands if c.n > len(cores) and c.yy > 0]
            if not cands:
                break
            best = _pick(cands, method, epsilon, alpha / len(cands), tree.pooled)
            if best is None:
                break
            cand, pivot = best
            test = ((cand.o, cand.a),) + q.test
            cores.append(ext.column(tree, test, cand.o, cand.a))
            pivots.append(pivot)
            queue.append(len(cores) - 1)
            remaining = [(o, a) for o, a in remaining if (o, a) != (cand.o, cand.a)]
    return DiscoveryResult([c.test for c in cores], cores, pivots)


def _noise_quantile(mean: float, sd: float, level: float) -> float:
    """Upper ``level`` quantile of a residual sum of squares of noise with this mean and sd.

    A scaled chi-square with the same two moments (Satterthwaite): its right tail is heavier
    than a Gaussian's, as that of a sum of a few dozen squared binomial deviations is.
    """
    if sd <= 0:
        return mean
    dof = 2.0 * mean * mean / (sd * sd)
    if dof <= 0:
        return mean + sd * float(-ndtri(level))
    scale = sd * sd / (2.0 * mean)
    return scale * float(chdtri(dof, level))


def _pick(cands: list[Candidate], method: str, epsilon: float | None, level: float, pooled):
    """The candidate to add next and its pivot, or None when every candidate is dependent.

    ``level`` is the per-candidate false-discovery probability of the noise cutoff.
    """
    z = float(-ndtri(level))
    if method == "gauss-jordan":
        best, score = None, 1.0  # a candidate must reach its cutoff: score >= 1
        for c in cands:
            if c.pivot <= PIVOT_TOLERANCE:
                continue
            if epsilon is not None:
                s = c.pivot / epsilon
            elif c.noise + c.noise_sd > 0:
                s = c.rss / _noise_quantile(c.noise, c.noise_sd, level)
            else:  # exact probabilities: only rounding is noise
                s = c.pivot / PIVOT_TOLERANCE
            if s >= score:
                best, score = c, s
        return (best, best.pivot) if best is not None else None
    # svd: one sparse matrix of the residuals of every candidate.
    if epsilon is not None:
        cols = [np.sqrt(np.maximum(c.rss, 0) / c.yy) * _unit(c.z) for c in cands]
    else:
        cols = [c.z for c in cands]
    rows = np.concatenate([c.rows for c in cands])
    colid = np.concatenate([np.full(len(c.rows), j) for j, c in enumerate(cands)])
    vals = np.concatenate(cols)
    uniq, r_inv = np.unique(rows, return_inverse=True)
    Z = sparse.csc_matrix((vals, (r_inv.reshape(-1), colid)), shape=(len(uniq), len(cands)))
    G = (Z.T @ Z).toarray()
    eigval, eigvec = np.linalg.eigh(G)
    top = float(np.sqrt(max(eigval[-1], 0.0)))
    if epsilon is not None:
        cutoff = epsilon
    else:
        # Noise bound of a sparse matrix of unit-variance entries: sqrt(largest column) + sqrt(largest
        # row) (+ z for the fluctuation). The columns o a q for the actions of one observation share
        # the multinomial noise of the same frequencies, so a group's columns count with the top
        # eigenvalue of their correlation (2 for two actions of probability 1/2 each).
        col_term = 0.0
        for o in {c.o for c in cands}:
            acts = [c.a for c in cands if c.o == o]
            p = np.clip(pooled[o, acts], 1e-6, 1 - 1e-6)
            r = np.sqrt(p / (1 - p))
            corr = -np.outer(r, r)
            np.fill_diagonal(corr, 1.0)
            lam = max(float(np.linalg.eigvalsh(corr)[-1]), 1.0)
            col_term = max(col_term, max(c.n for c in cands if c.o == o) * lam)
        max_row = int(np.bincount(r_inv.reshape(-1)).max())
        cutoff = np.sqrt(col_term) + np.sqrt(max_row) + z
    # The column that carries most of the top singular direction (a column of large norm may be
    # large only because it has many noisy rows).
    j = int(np.argmax(np.abs(eigvec[:, -1])))
    if top < cutoff or cands[j].pivot <= PIVOT_TOLERANCE:
        return None
    return cands[j], top


def _unit(z: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(z)
    return z / n if n > 0 else z
