"""Learning a PPR from episodes: core-test discovery and parameters (paper Algorithm 1, section 5.2).

The policy matrix has one row per history h (a node of the :class:`~learning.counting.PrefixTree`)
and one column per test t, with entries P(t | h) from the bias-corrected estimator. It is never
built whole: a column is a vector over the nodes (NaN where the data say nothing), and the columns
of the extensions o a q of a core test q come from q's column in one vectorised step,
``P(o a q | h) = cond[h o a] * P(q | h o a)``.

Weights. Every regression and every independence test of a column o a q weights row h by
``Trial[h o]``, the number of times the history h occurred followed by the test's first
observation o (how often the history occurs where the column can be measured). Rows where the
column is unknown (h o never seen, or seen but q's observations never followed) are left out.
With the empty test alone this makes m_oa the plain frequency of a after o over all steps.

Discovery (both methods start from Q = [empty test] and extend each core test in turn):

* ``gauss-jordan``: each extension column is regressed on the core columns (weighted least
  squares: the elimination of Gauss-Jordan on the weighted normal equations). Its *pivot* is
  ``sqrt(RSS / sum w y^2)``, the diagonal element that the column keeps after elimination once the
  columns are scaled to unit weighted norm: 0 for a column in the span of Q, 1 for one orthogonal to
  it. With ``epsilon`` set, a column is independent when its pivot is >= epsilon (the paper's fixed
  cutoff; 0.9 keeps few core tests on small data). Without it (the default) the cutoff comes from
  the counts: a column is independent when its weighted residual exceeds the upper
  ``alpha / candidates`` quantile of what binomial sampling noise of those counts would leave (a
  scaled chi-square with the noise's mean and variance).
* ``svd``: the whitened residual matrix of all the remaining extensions of q (rows histories,
  columns candidates, each entry divided by its noise standard deviation) has a top singular value
  that noise alone keeps below ``sqrt(max column entries) + sqrt(max row entries) + z``; while it is
  above, the candidate carrying most of the top singular vector (the first pivot of column-pivoted
  QR on the signal direction) is added and the residuals recomputed.

The strongest independent candidate enters first, then the others are re-tested, so the order of
(o, a) never decides which of two near-copies becomes a core test.

Parameters: least squares against the final core set (:func:`fit_parameters`), then, for counts,
a refit on the model's own filtered states (:func:`refit`). docs/ppr.md gives the reasons.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import sparse
from scipy.linalg import cho_factor, cho_solve
from scipy.special import chdtri, ndtri  # scipy.stats costs ~0.5 s of import in every process

from learning.counting import PRIOR_WEIGHT, PrefixTree
from learning.episodes import EpisodeSet
from learning.errors import UserInputError
from learning.ppr import PPRModel
from learning.ppr_merge import machine_to_ppr, merge_states
from learning.ppr_refine import TreeFilter, refine

#: Pivots below this count as zero even for exact data (floating-point rounding).
PIVOT_TOLERANCE = 1e-7
#: Seed of the fixed split of episodes used to choose the number of core tests.
VALIDATION_SEED = 0
#: Relative ridge of the least squares on estimated data (see ``_solve``).
RIDGE = 1e-3
#: Levels of the merge test tried as candidates of the merged-histories learner (the held-out
#: fifth chooses among them and the refined PPR: docs/ppr.md, "Merged histories").
MERGE_ALPHAS = (1e-2, 1e-3, 1e-4, 1e-5, 1e-6)
#: A merged machine is a candidate only if its PPR has at most this many parameters
#: (|O| |A| N^2; about 5 MB of ppr-model JSON).
MAX_MERGED_PARAMETERS = 250_000


@dataclass
class Column:
    """A test and its column of the policy matrix over the nodes of a tree (NaN: unknown)."""

    test: tuple[tuple[int, int], ...]
    values: np.ndarray
    variances: np.ndarray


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
        return float(np.sqrt(max(self.rss, 0.0) / self.yy)) if self.yy > 0 else 0.0


class _Extensions:
    """The columns o a q, for every (o, a), of one core test q, as ``(P, |A|)`` tables over the
    observation nodes (h, o): value, whether known, and what the noise model needs."""

    def __init__(self, tree: PrefixTree, col: Column) -> None:
        kids = tree.child_table()
        has = kids >= 0
        safe = np.where(has, kids, 0)
        vq = col.values[safe]
        known_q = ~np.isnan(col.values)
        qmean = _weighted_mean(col.values, tree.count, known_q)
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


def _weighted_mean(values, weights, mask) -> float:
    w = weights[mask].astype(np.float64)
    return float((values[mask] * w).sum() / w.sum()) if w.sum() > 0 else 0.0


def empty_column(tree: PrefixTree) -> Column:
    return Column((), np.ones(tree.n_nodes), np.zeros(tree.n_nodes))


class _Design:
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
        self.means = [_weighted_mean(c.values, tree.count, ~np.isnan(c.values)) for c in cores]
        ok = tree.trials > 0
        ok &= ~np.isnan(V[tree.on_node]).any(axis=1)
        if max_history is not None:
            ok &= tree.depth[tree.on_node] <= max_history
        idx = np.flatnonzero(ok)
        order = idx[np.argsort(tree.on_obs[idx], kind="stable")]
        bounds = np.searchsorted(tree.on_obs[order], np.arange(tree.n_observations + 1))
        self.by_obs = [order[bounds[o]: bounds[o + 1]] for o in range(tree.n_observations)]


def _regress(design: _Design, ext: _Extensions, o: int, actions) -> list[Candidate]:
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
            G = _gram(Xw, Xw)
            b = _gram(Xw, y * sw)
            beta = _solve(G, b)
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


def _gram(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``A.T @ B`` for tall, thin ``A`` by einsum rather than BLAS: the learner makes thousands
    of these small products, and a threaded BLAS on a loaded machine spends most of their time
    waiting for its own threads (5 to 7 times slower on 2 busy cores)."""
    return np.einsum("ni,n...->i...", A, B)


def _solve(G: np.ndarray, b: np.ndarray) -> np.ndarray:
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
    corrected = _solve(G - lam * C, b - lam * c)
    return corrected if np.all(np.isfinite(corrected)) else beta


def _smoothed(tree: PrefixTree, onodes, kids, o: int, a: int, trials) -> np.ndarray:
    """Frequencies of a after (h, o), shrunk toward the pooled Pr(a | o) (for variances)."""
    counts = np.where(kids >= 0, tree.count[np.maximum(kids, 0)], 0).astype(np.float64)
    return (counts + PRIOR_WEIGHT * tree.pooled[o, a]) / (trials + PRIOR_WEIGHT)


@dataclass
class DiscoveryResult:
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
        ext = _Extensions(tree, q)
        have = {c.test for c in cores}
        remaining = [
            (o, a) for o in range(tree.n_observations) for a in range(n_act)
            if ((o, a),) + q.test not in have
        ]
        while remaining and len(cores) < max_core_tests:
            design = _Design(tree, cores, max_history)
            by_o: dict[int, list[int]] = {}
            for o, a in remaining:
                by_o.setdefault(o, []).append(a)
            cands = [c for o, acts in by_o.items() for c in _regress(design, ext, o, acts)]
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


def columns_for(tree: PrefixTree, tests) -> list[Column]:
    """The columns of ``tests`` (the empty test first, each test after its tail) on a tree."""
    columns = {(): empty_column(tree)}
    exts: dict = {}
    for t in tests[1:]:
        t = tuple(t)
        if t[1:] not in exts:
            exts[t[1:]] = _Extensions(tree, columns[t[1:]])
        columns[t] = exts[t[1:]].column(tree, t, t[0][0], t[0][1])
    return [columns[tuple(t)] for t in tests]


def fit_parameters(
    tree: PrefixTree, cores: list[Column], max_history: int | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``initial``, ``m_oa`` and ``m_oaq`` by weighted least squares against the final core set."""
    n_obs, n_act, k = tree.n_observations, tree.n_actions, len(cores)
    index = {c.test: i for i, c in enumerate(cores)}
    initial = np.empty(k)
    for i, c in enumerate(cores):
        v = c.values[0]
        if np.isnan(v):  # q's observations never followed a reset: its average over the data
            v = _weighted_mean(c.values, tree.count, ~np.isnan(c.values))
        initial[i] = min(max(v, 0.0), 1.0)
    initial[0] = 1.0
    design = _Design(tree, cores, max_history, correct=True)
    m_oaq = np.zeros((n_obs, n_act, k, k))
    seen = np.zeros((n_obs, n_act, k), dtype=bool)
    for i, q in enumerate(cores):
        ext = _Extensions(tree, q)
        for o in range(n_obs):
            if not len(design.by_obs[o]):
                continue
            for cand in _regress(design, ext, o, range(n_act)):
                # A column known only through the zeros of a not taken, with q never measured
                # after o a, says nothing about q: leave it to the fall-back below.
                if cand.n and (tree.exact or i == 0 or cand.measured >= k):
                    m_oaq[o, cand.a, i] = cand.beta
                    seen[o, cand.a, i] = True
    for i, q in enumerate(cores):
        for o in range(n_obs):
            for a in range(n_act):
                j = index.get(((o, a),) + q.test)
                if j is not None:  # o a q is itself a core test: its own coordinate
                    m_oaq[o, a, i] = 0.0
                    m_oaq[o, a, i, j] = 1.0
                elif not seen[o, a, i] and i > 0:
                    _persist(m_oaq, o, a, i, m_oaq[:, :, 0])
    return initial, m_oaq[:, :, 0, :].copy(), m_oaq


def _from_next_steps(tree: PrefixTree, m_oa, m_oaq, o: int, a: int, unknown: list[int],
                     kids: np.ndarray, X: np.ndarray, den: np.ndarray, cache: dict) -> bool:
    """Fit the rows ``unknown`` of M = m_oaq[o, a] from the step after h o a.

    When q_i's observations never follow o a, the state after it is still measured by whatever
    step does follow: Pr(a' | h o a, o') = m_o'a' . p(h o a) and p(h o a) = M p(h) / (m_oa . p(h)),
    so (m_oa . p(h)) * cond[h o a o' a'] = m_o'a' . M p(h), linear in the unknown rows of M.
    Returns False when those steps say nothing about them (then the caller keeps q_i's value).
    """
    if not len(kids):
        return False
    k = X.shape[1]
    if (o, a) not in cache:  # the steps after h o a depend on the tree only
        order, bounds = tree.onodes_by_node()
        starts, stops = bounds[kids], bounds[kids + 1]
        counts = stops - starts
        parent_row = np.repeat(np.arange(len(kids)), counts)
        g = order[np.repeat(starts, counts) + np.arange(counts.sum())
                  - np.repeat(np.cumsum(counts) - counts, counts)]
        grand = tree.child_table()[g]  # (G, A)
        cache[(o, a)] = (parent_row, tree.on_obs[g], tree.trials[g].astype(np.float64),
                         np.where(grand >= 0, tree.cond[np.maximum(grand, 0)], 0.0))
    parent_row, o2, w, freq = cache[(o, a)]
    if len(parent_row) < len(unknown) * k:
        return False
    P = X[parent_row]
    d = den[parent_row]
    known_rows = [j for j in range(k) if j not in unknown]
    ys, fs, ws = [], [], []
    for a2 in range(tree.n_actions):
        mv = m_oa[o2, a2]  # (G, k): Pr(a2 | ., o2) as a function of the state
        y = d * freq[:, a2]
        for j in known_rows:
            y = y - mv[:, j] * np.einsum("gk,k->g", P, m_oaq[o, a, j])
        ys.append(y)
        fs.append(np.concatenate([mv[:, [i]] * P for i in unknown], axis=1))
        ws.append(w)
    y, F, w = np.concatenate(ys), np.concatenate(fs), np.concatenate(ws)
    if not np.any(F):
        return False
    Fw = F * w[:, None]
    G = _gram(Fw, F)
    if np.linalg.matrix_rank(G) < G.shape[0]:
        return False
    sol = _solve(G, _gram(Fw, y))
    for n, i in enumerate(unknown):
        m_oaq[o, a, i] = sol[n * k: (n + 1) * k]
    return True


def _persist(m_oaq, o: int, a: int, i: int, m_oa) -> None:
    """Never measured after o a (q_i's observations cannot follow that step, or did not in these
    data): the step leaves Pr(q_i) as it was, p'_i = p_i. The linear form of Pr(o a | h) p_i used
    is (m_0 + m_i) p_i, exact when p_i is 0 or 1 and the other core tests do not enter
    Pr(o a | h)."""
    m_oaq[o, a, i] = 0.0
    m_oaq[o, a, i, i] = m_oa[o, a, 0] + m_oa[o, a, i]


def filter_states(tree: PrefixTree, initial, m_oa, m_oaq) -> np.ndarray:
    """``(M, N)``: the model's state Pr(Q | h) at every node, by eq. 4 with SPEC's clipping (the
    one batched implementation, :class:`~learning.ppr_refine.TreeFilter`, cached on the tree)."""
    m = np.array(m_oaq, dtype=np.float64)
    m[:, :, 0] = m_oa  # the denominator of eq. 4 is m_oa . p
    return TreeFilter.of(tree).states(np.asarray(initial, dtype=np.float64), m)


def refit(
    tree: PrefixTree, cores: list[Column], initial, m_oa, m_oaq, max_history: int | None = None,
    iterations: int = 20, tol: float = 1e-6,
):
    """Refit m_oa and m_oaq with the model's own states as regressors (counts only as targets).

    The core columns measured at a rarely seen history are noisy, and noise in regressors biases
    least squares; the states that the model computes by filtering are smooth functions of the
    history instead. m_oa: Pr(a | h, o) ~ m_oa . p(h) over the rows (h, o), weight Trial[h o].
    m_oaq: (m_oa . p(h)) * P(q | h o a) ~ m_oaq . p(h) over the histories h where h o a occurred
    and q was measured after it, weight Success[h o a]: whether q was measured depends on the world
    only, so keeping those rows does not bias the fit.
    """
    n_obs, n_act, k = tree.n_observations, tree.n_actions, len(cores)
    index = {c.test: i for i, c in enumerate(cores)}
    kids = tree.child_table()
    ok = tree.trials > 0
    if max_history is not None:
        ok &= tree.depth[tree.on_node] <= max_history
    m_oa, m_oaq = m_oa.copy(), m_oaq.copy()
    T = np.stack([c.values for c in cores], axis=1)
    previous = None
    cache: dict = {}
    best = (-np.inf, m_oa.copy(), m_oaq.copy())
    for it in range(iterations + 1):
        P = filter_states(tree, initial, m_oa, m_oaq)
        # The iteration is a fixed-point search that can oscillate where data are thin: keep the
        # parameters under which the training episodes are most likely.
        score = training_log_likelihood(tree, m_oa, P)
        if score > best[0]:
            best = (score, m_oa.copy(), m_oaq.copy())
        if it == iterations:
            break
        for o in range(n_obs):
            rows = np.flatnonzero(ok & (tree.on_obs == o))
            if len(rows) < k:
                continue
            X = P[tree.on_node[rows]]
            sw = np.sqrt(tree.trials[rows].astype(np.float64))
            kid = kids[rows]
            Y = np.where(kid >= 0, tree.cond[np.maximum(kid, 0)], 0.0)
            Xw = X * sw[:, None]
            B = _solve(_gram(Xw, Xw), _gram(Xw, Y * sw[:, None]))  # (k, A)
            m_oa[o] = B.T
            for a in range(n_act):
                has = kid[:, a] >= 0
                c = kid[has, a]
                Xa = X[has]
                den = np.clip(Xa @ m_oa[o, a], 0.0, 1.0)
                w = tree.count[c].astype(np.float64)
                unmeasured = []
                for i in range(1, k):
                    if ((o, a),) + cores[i].test in index:
                        continue
                    t = T[c, i]
                    known = ~np.isnan(t)
                    if known.sum() < k:
                        unmeasured.append(i)
                        continue
                    swk = np.sqrt(w[known])
                    Xk = Xa[known] * swk[:, None]
                    m_oaq[o, a, i] = _solve(_gram(Xk, Xk), _gram(Xk, den[known] * t[known] * swk))
                if unmeasured and not _from_next_steps(tree, m_oa, m_oaq, o, a, unmeasured, c, Xa,
                                                       den, cache):
                    for i in unmeasured:  # nothing measured after o a either: q_i keeps its value
                        _persist(m_oaq, o, a, i, m_oa)
        m_oaq[:, :, 0] = m_oa
        change = float(np.max(np.abs(m_oaq - previous))) if previous is not None else np.inf
        previous = m_oaq.copy()
        if k == 1 or change < tol:
            P = filter_states(tree, initial, m_oa, m_oaq)
            score = training_log_likelihood(tree, m_oa, P)
            if score > best[0]:
                best = (score, m_oa.copy(), m_oaq.copy())
            break
    return best[1], best[2]


def training_log_likelihood(tree: PrefixTree, m_oa, P, chunk: int = 4096, floor: float = 1e-12) -> float:
    """Sum over the steps of the episodes of log Pr(a | h, o) (eq. 5 with SPEC's clipping), from
    the states ``P`` at the nodes: each node's step weighted by how many episodes took it."""
    return float((tree.count * node_log_probs(tree, m_oa, P, chunk, floor)).sum())


def _within_one_se(counts: np.ndarray, best: np.ndarray, other: np.ndarray) -> bool:
    """Whether the held-out log-likelihood of ``other`` (per node, ``node_log_probs``) is within
    one standard error of ``best``'s: the error of the summed per-step difference, the steps
    taken as independent."""
    w = counts.astype(np.float64)
    d = best - other
    mean = float((w * d).sum()) / w.sum()
    return float((w * d).sum()) <= float(np.sqrt((w * (d - mean) ** 2).sum()))


def _fewest_within_one_se(counts: np.ndarray, log_probs: list[np.ndarray]) -> int:
    """The fewest core tests whose held-out log-likelihood is within one standard error of the
    best's (the one-standard-error rule of cross-validation). Below the best, the fixed fifth
    cannot tell the two numbers apart (see ``PPRLearner._select_rank``)."""
    w = counts.astype(np.float64)
    best = int(np.argmax([float((w * lp).sum()) for lp in log_probs]))
    for r in range(best):
        if _within_one_se(counts, log_probs[best], log_probs[r]):
            return r + 1
    return best + 1


def node_log_probs(tree: PrefixTree, m_oa, P, chunk: int = 4096, floor: float = 1e-12) -> np.ndarray:
    """log Pr(a | h, o) of the step into every node h o a (eq. 5 from the parent's state in
    ``P``, probabilities floored at ``floor``); 0 at the root."""
    out = np.zeros(tree.n_nodes)
    n_act = tree.n_actions
    for start in range(1, tree.n_nodes, chunk):
        idx = np.arange(start, min(start + chunk, tree.n_nodes))
        r = np.einsum("nak,nk->na", m_oa[tree.obs[idx]], P[tree.parent[idx]])
        r = np.maximum(r, 0.0)
        s = r.sum(axis=1)
        p = np.where(s > 0, r[np.arange(len(idx)), tree.act[idx]] / np.where(s > 0, s, 1.0), 1.0 / n_act)
        out[idx] = np.log(np.maximum(p, floor))
    return out


class PPRLearner:
    """Estimator of a PPR from episodes (scikit-learn style: ``fit(data)`` returns ``self``).

    Parameters are stored unchanged. ``method`` is ``"gauss-jordan"`` (Algorithm 1) or ``"svd"``;
    ``epsilon`` None takes the cutoff from the sampling noise of the counts, a number is the
    paper's fixed pivot cutoff (0.9 in section 6.2). ``max_history`` limits the histories used as
    rows, ``max_test`` the length of core tests, ``max_core_tests`` their number; ``alpha`` is the
    false-discovery level of the noise cutoff over all candidates of one round.
    ``refit_iterations`` bounds the refit on the model's own states; ``select_rank`` (None: on
    when ``epsilon`` is None) cuts the core tests found to the number that best predicts a fixed
    held-out fifth of the episodes. ``refine`` (None: on with the noise cutoff) ends with the
    likelihood refinement (learning/ppr_refine.py). ``merge`` (None: on with the noise cutoff)
    also learns the merged-histories machine (learning/ppr_merge.py) at each level of
    ``MERGE_ALPHAS`` when discovery proposes more than one core test, and keeps it, written as
    a linear PPR, where it predicts the held-out fifth better than the refined PPR.

    Learned attributes: ``model_`` (a :class:`~learning.ppr.PPRModel`), ``core_tests_``, ``rank_``,
    ``pivots_``, ``discovered_tests_`` (before the cut), ``validation_scores_`` (held-out
    log-likelihood per number of core tests), ``cross_validation_scores_`` (the same summed over
    five folds, when the fifth alone could not tell: empty otherwise), ``tree_`` (the counts),
    ``n_steps_``;
    ``merge_scores_`` (held-out log-likelihood per merge level tried), ``merge_alpha_`` and
    ``n_states_`` (the level and number of states of the machine kept, None when the refined
    PPR is kept).
    """

    def __init__(
        self, method: str = "gauss-jordan", epsilon: float | None = None,
        max_history: int | None = None, max_test: int | None = 8, max_core_tests: int = 64,
        alpha: float = 0.01, refit_iterations: int = 20, select_rank: bool | None = None,
        refine: bool | None = None, refine_iterations: int = 300, candidate_alpha: float | None = 0.2,
        merge: bool | None = None,
    ) -> None:
        self.method = method
        self.epsilon = epsilon
        self.max_history = max_history
        self.max_test = max_test
        self.max_core_tests = max_core_tests
        self.alpha = alpha
        self.refit_iterations = refit_iterations
        self.select_rank = select_rank
        self.refine = refine
        self.refine_iterations = refine_iterations
        self.candidate_alpha = candidate_alpha
        self.merge = merge

    def _check(self) -> None:
        if self.method not in ("gauss-jordan", "svd"):
            raise UserInputError(f"method must be 'gauss-jordan' or 'svd', got {self.method!r}")
        if self.epsilon is not None and not 0.0 < self.epsilon <= 1.0:
            raise UserInputError(f"epsilon must be in (0, 1], got {self.epsilon!r}")
        for name in ("max_history", "max_test"):
            v = getattr(self, name)
            if v is not None and v < 1:
                raise UserInputError(f"{name} must be at least 1, got {v!r}")
        if self.max_core_tests < 1:
            raise UserInputError(f"max_core_tests must be at least 1, got {self.max_core_tests!r}")
        if not 0.0 < self.alpha < 1.0:
            raise UserInputError(f"alpha must be in (0, 1), got {self.alpha!r}")
        if self.refine_iterations < 0:
            raise UserInputError(f"refine_iterations must be at least 0, got {self.refine_iterations!r}")

    def fit(self, data: EpisodeSet) -> PPRLearner:
        from learning.episodes import check_episode_set  # the check every learner's fit shares

        check_episode_set(data)
        self._check()
        if data.n_steps == 0:
            raise UserInputError("the episodes hold no step to learn from")
        depth = None
        if self.max_history is not None and self.max_test is not None:
            depth = self.max_history + self.max_test
        tree = PrefixTree.from_episodes(data, max_depth=depth)
        return self.fit_tree(tree, data.observations, data.actions, data, depth)

    def fit_tree(self, tree: PrefixTree, observations, actions, data: EpisodeSet | None = None,
                 depth: int | None = None) -> PPRLearner:
        """Discovery and parameters from a prefix tree, estimated or exact.

        With the episodes (``data``) and ``select_rank``, the core tests found are cut to the
        number that best predicts held-out episodes (a fixed fifth, learned on the others).
        """
        self._check()
        # By default only with the noise cutoff: a fixed epsilon is the paper's Algorithm 1 as is.
        select = self.epsilon is None if self.select_rank is None else self.select_rank
        alpha = self.alpha
        if (select and self.candidate_alpha is not None and data is not None and not tree.exact
                and len(data.episodes) >= 10):
            # the held-out fifth judges how many core tests the data support: discovery only
            # proposes them, at a looser level (docs/ppr.md)
            alpha = max(alpha, self.candidate_alpha)
        found = discover(tree, self.method, self.epsilon, self.max_history, self.max_test,
                         self.max_core_tests, alpha)
        tests, columns = list(found.core_tests), list(found.columns)
        self.discovered_tests_ = [list(t) for t in tests]
        self.validation_scores_: list[float] = []
        self.cross_validation_scores_: list[float] = []
        refine_on = (self.epsilon is None if self.refine is None else self.refine) and self.refine_iterations > 0
        held_out = data is not None and not tree.exact and len(tests) > 1 and len(data.episodes) >= 10
        iterations = 0
        self.refine_iterations_ = 0
        merge_on = self.epsilon is None if self.merge is None else self.merge
        self._held_out_log_probs: dict = {}
        self._merge_sizes: dict = {}
        self._fold_totals: dict = {}
        split = _split(data, depth) if held_out and (select or refine_on or merge_on) else None
        if held_out and (select or refine_on):
            keep, self.validation_scores_, its = self._select_rank(data, depth, tests, select, refine_on, split)
            tests, columns = tests[:keep], columns[:keep]
            iterations = its[keep - 1]
        self.merge_scores_: dict[float, float] = {}
        self.n_states_ = None
        alpha_merge = None
        if split is not None and merge_on:
            # merged histories against the refined PPR, on the same held-out fifth
            self.merge_scores_ = self._merge_scores(data, split)
            alpha_merge = self._choose(split, tree.n_observations, tree.n_actions, len(tests))
        self.merge_alpha_ = alpha_merge
        self._held_out_log_probs, self._fold_totals = {}, {}  # scratch of the choice: not kept
        if alpha_merge is not None:
            machine = self._final_machine(tree, alpha_merge)
            tests, initial, m_oa, m_oaq = machine_to_ppr(machine)
            tests = [tuple(t) for t in tests]
            self.n_states_ = machine.n_states
            self.pivots_ = []
        else:
            initial, m_oa, m_oaq = self._parameters(tree, columns)
            if iterations > 0:  # the likelihood refinement
                r = self._refine(tree, columns, initial, m_oaq)
                initial, m_oaq = r.initial, r.m_oaq
                m_oa = m_oaq[:, :, 0].copy()
                self.refine_iterations_ = r.iterations
            self.pivots_ = list(found.pivots[: len(tests)])
        self.tree_ = tree
        self.core_tests_ = [list(t) for t in tests]
        self.rank_ = len(tests)
        self.n_steps_ = tree.n_steps
        self.model_ = PPRModel(observations, actions, self.core_tests_, initial, m_oa, m_oaq)
        return self

    def _parameters(self, tree: PrefixTree, columns: list[Column], iterations: int | None = None):
        initial, m_oa, m_oaq = fit_parameters(tree, columns, self.max_history)
        iterations = self.refit_iterations if iterations is None else iterations
        if not tree.exact and iterations:
            m_oa, m_oaq = refit(tree, columns, initial, m_oa, m_oaq, self.max_history, iterations)
        return initial, m_oa, m_oaq

    def _refine(self, tree: PrefixTree, columns: list[Column], initial, m_oaq):
        """The likelihood refinement from two starts, the counting model after its refit and the
        plain least squares before it (the likelihood has local optima and either can be the
        better start: docs/ppr.md), keeping the one with the higher training likelihood."""
        best = refine(tree, initial, m_oaq, max_iter=self.refine_iterations)
        lsq_initial, _, lsq_m_oaq = fit_parameters(tree, columns, self.max_history)
        if not np.allclose(lsq_m_oaq, m_oaq):
            other = refine(tree, lsq_initial, lsq_m_oaq, max_iter=self.refine_iterations)
            if other.train_ll > best.train_ll:
                best = other
        return best

    def _select_rank(self, data: EpisodeSet, depth, tests, select: bool = True,
                     refine_on: bool = False, split=None) -> tuple[int, list[float], list[int]]:
        """How many of the discovered core tests (in their order of discovery, each test's tail
        comes before it) give the best log-likelihood of held-out episodes, and for each number
        the refinement iterations after which the held-out likelihood was best (0: none).

        Without ``select`` only the full number is scored (for the refinement's stopping point).
        """
        split = _split(data, depth) if split is None else split
        if split is None:
            return len(tests), [], [0] * len(tests)
        fit_tree, val_tree = split
        columns = columns_for(fit_tree, tests)
        scores: list[float] = []
        its = [0] * len(tests)
        ranks = range(1, len(tests) + 1) if select else [len(tests)]
        for r in ranks:
            # a shorter refit: ranks are compared, the final fit comes after on all the data
            initial, m_oa, m_oaq = self._parameters(fit_tree, columns[:r], min(self.refit_iterations, 5))
            P = filter_states(val_tree, initial, m_oa, m_oaq)
            # floor 1e-6: an action a model calls impossible costs log(1e-6), not infinity
            if refine_on and r > 1:  # rank 1: the counts are already the likelihood's maximum
                ref = self._refine(fit_tree, columns[:r], initial, m_oaq)
                m_oa = ref.m_oaq[:, :, 0]
                P = filter_states(val_tree, ref.initial, m_oa, ref.m_oaq)
                its[r - 1] = max(ref.iterations, 1)
            lp = node_log_probs(val_tree, m_oa, P, floor=1e-6)
            score = float((val_tree.count * lp).sum())
            self._held_out_log_probs[("ppr", r)] = lp
            scores.append(score)
            if len(scores) >= 3 and scores[-1] < scores[-2] < scores[-3]:
                break  # two losses in a row: more core tests only fit noise (saves the time)
        if not select:
            return len(tests), scores, its
        best = int(np.argmax(scores)) + 1
        lps = [self._held_out_log_probs[("ppr", r)] for r in range(1, len(scores) + 1)]
        if _fewest_within_one_se(val_tree.count, lps) < best:
            # the fifth cannot tell: the other four fifths are held out in turn and the sum of
            # the five folds' log-likelihoods decides (a 600-step reactive stream: +0.15 nats on
            # the fifth for a spurious second test, -32 nats over the five folds; docs/ppr.md)
            totals = [scores[r - 1] + self._fold_total(data, depth, ("ppr", r), tests, refine_on)
                      for r in range(1, len(scores) + 1)]
            self.cross_validation_scores_ = [float(t) for t in totals]
            best = int(np.argmax(totals)) + 1
        return best, scores, its

    def _candidate(self, tree: PrefixTree, key, tests, refine_on: bool):
        """(initial, m_oa, m_oaq) of candidate ``("ppr", r)`` learned on ``tree``: the PPR of the
        first r core tests, refined as the fifth scores it."""
        arg = key[1]
        columns = columns_for(tree, tests[:arg])
        initial, m_oa, m_oaq = self._parameters(tree, columns, min(self.refit_iterations, 5))
        if refine_on and arg > 1:
            ref = self._refine(tree, columns, initial, m_oaq)
            initial, m_oaq = ref.initial, ref.m_oaq
            m_oa = m_oaq[:, :, 0]
        return initial, m_oa, m_oaq

    def _fold_total(self, data: EpisodeSet, depth, key, tests, refine_on: bool) -> float:
        """The held-out log-likelihood of candidate ``key`` summed over folds 1 to 4 (each learned
        on the other four; with the fifth's score, five-fold cross-validation). Cached per
        candidate for one fit."""
        if key not in self._fold_totals:
            total = 0.0
            for fit_k, val_k in _other_folds(data, depth):
                initial, m_oa, m_oaq = self._candidate(fit_k, key, tests, refine_on)
                P = filter_states(val_k, initial, m_oa, m_oaq)
                total += float((val_k.count * node_log_probs(val_k, m_oa, P, floor=1e-6)).sum())
            self._fold_totals[key] = total
        return self._fold_totals[key]

    def _merge_scores(self, data: EpisodeSet, split) -> dict[float, float]:
        """Held-out log-likelihood of the merged-histories PPR learned on the other four fifths,
        per level of the merge test in ``MERGE_ALPHAS`` (levels giving the same machine size are
        scored once; machines too large for ``max_core_tests`` or ``MAX_MERGED_PARAMETERS`` are
        left out)."""
        fit_tree, val_tree = split
        scores: dict[float, float] = {}
        seen: set = set()
        for a in sorted(MERGE_ALPHAS):  # of equal machines the strictest level is kept
            machine = merge_states(fit_tree, a)
            key = (machine.n_states, machine.delta.tobytes())
            if key in seen:
                continue
            seen.add(key)
            K = machine.n_states
            if K == 1:
                continue  # one state is the PPR of rank 1, which the rank selection scored
            if K > self.max_core_tests or data.n_observations * data.n_actions * K * K > MAX_MERGED_PARAMETERS:
                continue
            _, initial, m_oa, m_oaq = machine_to_ppr(machine)
            P = filter_states(val_tree, initial, m_oa, m_oaq)
            lp = node_log_probs(val_tree, m_oa, P, floor=1e-6)
            scores[a] = float((val_tree.count * lp).sum())
            self._held_out_log_probs[("merge", a)] = lp
            self._merge_sizes[a] = K
        return scores

    def _choose(self, split, n_obs: int, n_act: int, rank: int) -> float | None:
        """The level of the merge test whose machine to keep, or None for the refined PPR of
        ``rank`` core tests: the candidate with the highest held-out log-likelihood (of equal
        scores, the one with the fewest free parameters: |O| |A| N^2 for the PPR,
        K |O| (|A| - 1) for a machine of K states). (Five folds where the fifth cannot tell, as
        for the rank, were tried here: on the memory teachers they changed no choice, at up to
        five times the cost; docs/ppr.md.)"""
        if ("ppr", rank) not in self._held_out_log_probs:
            return None  # the PPR was not scored (no rank selection, no refinement): no judge
        lp = self._held_out_log_probs[("ppr", rank)]
        cands = [(float((split[1].count * lp).sum()), -n_obs * n_act * rank * rank, None)]
        for a, K in self._merge_sizes.items():
            lp = self._held_out_log_probs[("merge", a)]
            cands.append((float((split[1].count * lp).sum()), -K * n_obs * (n_act - 1), a))
        return max(cands, key=lambda c: c[:2])[2]

    def _final_machine(self, tree: PrefixTree, alpha: float):
        """The machine of all the episodes with as many states as the held-out fifth chose: the
        number of states is what the fifth judged, and a level that splits the four fifths
        into K states can split more data into more (on a teacher whose memory is not finite
        state the machine grows with data). The level chosen when no level gives K states."""
        K = self._merge_sizes[alpha]
        chosen = merge_states(tree, alpha)
        if chosen.n_states == K:
            return chosen
        for a in sorted(MERGE_ALPHAS):
            if a != alpha:
                m = merge_states(tree, a)
                if m.n_states == K:
                    return m
        return chosen


def _folds(n_episodes: int) -> np.ndarray:
    """Fold 0 to 4 of each episode: fold 0 is the fixed pseudo-random fifth (a rule such as every
    fifth episode could pick one segment of a route, or one phase of any periodic protocol, as
    the whole held-out set), the rest drawn into folds 1 to 4."""
    held = np.random.default_rng(VALIDATION_SEED).random(n_episodes) < 0.2
    rest = np.random.default_rng(VALIDATION_SEED + 1).integers(1, 5, n_episodes)
    return np.where(held, 0, rest)


def _fold_trees(data: EpisodeSet, depth, fold: np.ndarray, k: int) -> tuple[PrefixTree, PrefixTree] | None:
    held = [e for e, f in zip(data.episodes, fold) if f == k]
    rest = [e for e, f in zip(data.episodes, fold) if f != k]
    if not held or not rest:
        return None
    return (PrefixTree.from_episodes(EpisodeSet(data.observations, data.actions, rest), depth),
            PrefixTree.from_episodes(EpisodeSet(data.observations, data.actions, held), depth))


def _split(data: EpisodeSet, depth) -> tuple[PrefixTree, PrefixTree] | None:
    """The prefix trees of the four fifths learned on and the fixed fifth held out (fold 0 of
    ``_folds``; None when either is empty)."""
    return _fold_trees(data, depth, _folds(len(data.episodes)), 0)


def _other_folds(data: EpisodeSet, depth):
    """The (learned on, held out) trees of folds 1 to 4 (empty ones skipped): with the fifth,
    five-fold cross-validation."""
    fold = _folds(len(data.episodes))
    for k in range(1, 5):
        pair = _fold_trees(data, depth, fold, k)
        if pair is not None:
            yield pair
