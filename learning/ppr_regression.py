"""The weighted least squares of Algorithm 1: an extension column o a q regressed on the core
columns (lines 2-8, the dependence test of discovery, and lines 9-10, the parameters).

Every regression and every independence test of a column o a q weights row h by
``Trial[h o]``, the number of times the history h occurred followed by the test's first
observation o (how often the history occurs where the column can be measured). Rows where the
column is unknown (h o never seen, or seen but q's observations never followed) are left out.
With the empty test alone this makes m_oa the plain frequency of a after o over all steps.

Each regression also carries what the noise cutoff of discovery needs (:class:`Candidate`): the
residual sum of squares, the sum that binomial sampling noise alone would leave and its spread,
and the whitened residuals. The parameters use the same regression with the correction for noisy
regressors (:func:`_corrected`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import cho_factor, cho_solve

from learning.counting import PRIOR_WEIGHT, PrefixTree
from learning.policy_matrix import Column, Extensions, weighted_mean

#: Pivots below this count as zero even for exact data (floating-point rounding).
PIVOT_TOLERANCE = 1e-7
#: Relative ridge of the least squares on estimated data (see ``solve``).
RIDGE = 1e-3


@dataclass
class Candidate:
    """Regression of one extension column o a q on the core columns."""

    o: int
    a: int
    beta: np.ndarray
    n: int = 0
    rss: float = 0.0
    yy: float = 0.0
    noise: float = 0.0  # expected weighted RSS from sampling noise alone
    noise_sd: float = 0.0
    measured: int = 0
    rows: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))  # history nodes
    z: np.ndarray = field(default_factory=lambda: np.zeros(0))  # whitened residuals at rows

    @property
    def pivot(self) -> float:
        """The Gauss-Jordan pivot ``sqrt(RSS / sum w y^2)``: 0 in the span of the core columns,
        1 orthogonal to it (Algorithm 1's eigenvalue compared with epsilon)."""
        return float(np.sqrt(max(self.rss, 0.0) / self.yy)) if self.yy > 0 else 0.0


class Design:
    """The core columns at the candidate rows, grouped by the first observation of the column."""

    def __init__(
        self, tree: PrefixTree, cores: list[Column], max_history: int | None, correct: bool = False,
    ) -> None:
        self.tree = tree
        self.correct = correct  # correct the regressions for noisy regressors (costs time)
        V = np.stack([c.values for c in cores], axis=1)  # (M, k)
        self.V = V
        # Per core test o a r: its first step and the index of its tail r (a core test too).
        index = {c.test: i for i, c in enumerate(cores)}
        self.firsts = [
            (col.test[0][0], col.test[0][1], index[col.test[1:]]) if col.test else None
            for col in cores
        ]
        self.Vvar = np.stack([c.variances for c in cores], axis=1)
        self.means = [weighted_mean(c.values, tree.count, ~np.isnan(c.values)) for c in cores]
        ok = tree.trials > 0
        ok &= ~np.isnan(V[tree.on_node]).any(axis=1)
        if max_history is not None:
            ok &= tree.depth[tree.on_node] <= max_history
        idx = np.flatnonzero(ok)
        order = idx[np.argsort(tree.on_obs[idx], kind="stable")]
        bounds = np.searchsorted(tree.on_obs[order], np.arange(tree.n_observations + 1))
        self.by_obs = [order[bounds[o]: bounds[o + 1]] for o in range(tree.n_observations)]


def regress(design: Design, ext: Extensions, o: int, actions) -> list[Candidate]:
    """Weighted least squares of the columns o a q (a in ``actions``) on the core columns."""
    tree = design.tree
    rows_all = design.by_obs[o]
    k = design.V.shape[1]
    out = []
    for a in actions:
        rows = rows_all[ext.known[rows_all, a]]
        cand = Candidate(o, a, np.zeros(k), n=len(rows))
        # Rows where q itself was measured after h o a (for the empty test every row counts).
        cand.measured = len(rows) if ext.empty else int(ext.has[rows, a].sum())
        if len(rows) == 0:
            out.append(cand)
            continue
        h = tree.on_node[rows]
        w = tree.trials[rows].astype(np.float64)
        sw = np.sqrt(w)
        X = design.V[h]
        y = ext.values[rows, a]
        Xw = X * sw[:, None]
        if tree.exact:  # orthogonal factorisation: exact data must give exact parameters
            beta = np.linalg.lstsq(Xw, y * sw, rcond=None)[0]
        else:  # normal equations: k is small, rows many, and the noise correction needs them
            G = gram(Xw, Xw)
            b = gram(Xw, y * sw)
            beta = solve(G, b)
            if design.correct:
                beta = _corrected(design, ext, o, a, rows, h, w, G, b, beta)
        fit = X @ beta
        r = y - fit
        cand.beta = beta
        cand.rss = float((w * r * r).sum())
        cand.yy = float((w * y * y).sum())
        cand.rows = h
        if tree.exact:
            s = np.zeros(len(rows))
            kappa = np.full(len(rows), 2.0)
        else:
            # Binomial noise of the first step under the fitted (null) model, then the noise of the
            # rest of the test and of the regressors themselves.
            after = np.maximum(ext.after[rows, a], 1e-12)
            lo = 0.5 / (w + 1.0)  # a fitted 0 or 1 from few trials is not certain
            pf = np.clip(fit / after, lo, 1.0 - lo)
            var = pf * (1 - pf) * after ** 2 / w + ext.tail_var[rows, a]
            var += (np.nan_to_num(design.Vvar[h]) * beta ** 2).sum(axis=1)
            s = w * var
            # Fourth moment of a binomial frequency: heavier tails than a Gaussian at small counts.
            kappa = 2.0 + np.maximum(0.0, 1.0 / np.maximum(pf * (1 - pf), 0.01) - 6.0) / w
        dof = max(len(rows) - k, 0) / len(rows)
        cand.noise = float(s.sum() * dof)
        cand.noise_sd = float(np.sqrt((kappa * s * s).sum()))
        floor = PIVOT_TOLERANCE ** 2 * max(cand.yy, 1e-300) / len(rows)
        cand.z = sw * r / np.sqrt(np.maximum(s, floor))
        out.append(cand)
    return out


def gram(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``A.T @ B`` for tall, thin ``A`` by einsum rather than BLAS: the learner makes thousands
    of these small products, and a threaded BLAS on a loaded machine spends most of their time
    waiting for its own threads (5 to 7 times slower on 2 busy cores)."""
    return np.einsum("ni,n...->i...", A, B)


def solve(G: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``G x = b`` for a symmetric positive semi-definite ``G`` of estimated data: Cholesky, or
    least squares when ``G`` is (nearly) singular.

    A small ridge (``RIDGE`` times the mean diagonal) keeps the directions that the data barely
    see from taking huge coefficients: core columns that nearly coincide on the rows of one
    regression would otherwise make parameters of 1e10 that the clipping of eq. 4 then hides.
    """
    G = G + RIDGE * max(float(np.trace(G)) / max(len(G), 1), 1e-300) * np.eye(len(G))
    try:
        factor = cho_factor(G, check_finite=False)
        d = np.abs(np.diag(factor[0]))
        if d.min() > 1e-7 * d.max():
            x = cho_solve(factor, b, check_finite=False)
            if np.all(np.isfinite(x)):
                return x
    except (np.linalg.LinAlgError, ValueError):
        pass
    return np.linalg.lstsq(G, b, rcond=None)[0]


def _corrected(design, ext, o, a, rows, h, w, G, b, beta) -> np.ndarray:
    """Least squares corrected for the sampling noise of the regressors (errors in variables).

    The core columns at a rarely seen history are themselves noisy estimates, which would shrink
    every slope toward 0 (attenuation) and leave a biased model however much data comes. The
    expected noise part of the normal equations, ``sum_h w_h Cov(x_h)`` and ``sum_h w_h Cov(x_h,
    y_h)``, is subtracted; where that would leave a matrix near singular the correction is scaled
    down so that it never removes more than half of any direction of the data.

    Covariances: a core test o' a' r has the noise of its own column; two core tests (or a core
    test and the target) whose first steps share the observation o' share the multinomial
    frequencies of the actions after (h, o').
    """
    tree = design.tree
    k = len(b)
    if k == 1:  # the empty test alone: a constant regressor has no noise
        return beta
    C = np.diag((np.nan_to_num(design.Vvar[h]) * w[:, None]).sum(axis=0))
    c = np.zeros(k)
    kids = tree.child_table()
    firsts = design.firsts  # per core test: (first obs, first action, index of the tail) or None
    groups: dict[int, list[int]] = {}
    for i, f in enumerate(firsts):
        if f is not None:
            groups.setdefault(f[0], []).append(i)
    for o2, members in groups.items():
        if o2 == o:
            on = rows
        else:
            on = tree.onode_of(h, o2)
        ok = on >= 0
        if not ok.any():
            continue
        on_ok, w_ok = on[ok], w[ok]
        trials = tree.trials[on_ok].astype(np.float64)
        tails = {}
        probs = {}
        for i in members:
            _, a_i, rest = firsts[i]
            kid = kids[on_ok, a_i]
            tail = design.V[np.maximum(kid, 0), rest]
            tails[i] = np.where((kid >= 0) & ~np.isnan(tail), tail, design.means[rest])
            probs[a_i] = _smoothed(tree, on_ok, kid, o2, a_i, trials)
        for i in members:
            for j in members:
                if i == j:
                    continue
                a_i, a_j = firsts[i][1], firsts[j][1]
                cov = (-probs[a_i] * probs[a_j] if a_i != a_j else probs[a_i] * (1 - probs[a_i])) / trials
                C[i, j] += float((w_ok * cov * tails[i] * tails[j]).sum())
        if o2 == o:
            kid_t = kids[on_ok, a]
            p_t = _smoothed(tree, on_ok, kid_t, o, a, trials)
            vq = ext.after[on_ok, a]
            for i in members:
                a_i = firsts[i][1]
                cov = (-probs[a_i] * p_t if a_i != a else p_t * (1 - p_t)) / trials
                c[i] += float((w_ok * cov * tails[i] * vq).sum())
    if not C.any() and not c.any():
        return beta
    rho = float(np.max(np.abs(np.linalg.eigvals(np.linalg.pinv(G) @ C)))) if C.any() else 0.0
    lam = 1.0 if rho <= 0.5 else 0.5 / rho
    corrected = solve(G - lam * C, b - lam * c)
    return corrected if np.all(np.isfinite(corrected)) else beta


def _smoothed(tree: PrefixTree, onodes, kids, o: int, a: int, trials) -> np.ndarray:
    """Frequencies of a after (h, o), shrunk toward the pooled Pr(a | o) (for variances)."""
    counts = np.where(kids >= 0, tree.count[np.maximum(kids, 0)], 0).astype(np.float64)
    return (counts + PRIOR_WEIGHT * tree.pooled[o, a]) / (trials + PRIOR_WEIGHT)

