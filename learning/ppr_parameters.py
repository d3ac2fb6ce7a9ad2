"""The parameters of a PPR on its core tests (paper Algorithm 1, lines 9-10): ``initial``,
``m_oa`` and ``m_oaq``.

First weighted least squares of every extension column o a q_i on the core columns
(:func:`fit_parameters`; a column never measured after o a keeps q_i's value, :func:`_persist`).
Then, for counts, a refit with the model's own filtered states as regressors (:func:`refit`: the
core columns at rarely seen histories are noisy, and noise in regressors biases least squares),
where rows of ``m_oaq`` that q_i's observations never follow are fitted from the step after
(:func:`_from_next_steps`). docs/ppr.md gives the reasons. :func:`counting_parameters` is the two
in sequence, the counting model that the refinement (learning/ppr_refine.py) starts from.
"""

from __future__ import annotations

import numpy as np

from learning.counting import PrefixTree
from learning.policy_matrix import Column, Extensions, weighted_mean
from learning.ppr_regression import Design, gram, regress, solve
from learning.tree_filter import filter_states, training_log_likelihood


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
            v = weighted_mean(c.values, tree.count, ~np.isnan(c.values))
        initial[i] = min(max(v, 0.0), 1.0)
    initial[0] = 1.0
    design = Design(tree, cores, max_history, correct=True)
    m_oaq = np.zeros((n_obs, n_act, k, k))
    seen = np.zeros((n_obs, n_act, k), dtype=bool)
    for i, q in enumerate(cores):
        ext = Extensions(tree, q)
        for o in range(n_obs):
            if not len(design.by_obs[o]):
                continue
            for cand in regress(design, ext, o, range(n_act)):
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
    G = gram(Fw, F)
    if np.linalg.matrix_rank(G) < G.shape[0]:
        return False
    sol = solve(G, gram(Fw, y))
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
            B = solve(gram(Xw, Xw), gram(Xw, Y * sw[:, None]))  # (k, A)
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
                    m_oaq[o, a, i] = solve(gram(Xk, Xk), gram(Xk, den[known] * t[known] * swk))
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


def counting_parameters(tree: PrefixTree, cores: list[Column], max_history: int | None = None,
                        iterations: int = 20):
    """The counting model: :func:`fit_parameters`, then for counts (not an exact tree) the
    :func:`refit` of up to ``iterations`` rounds."""
    initial, m_oa, m_oaq = fit_parameters(tree, cores, max_history)
    if not tree.exact and iterations:
        m_oa, m_oaq = refit(tree, cores, initial, m_oa, m_oaq, max_history, iterations)
    return initial, m_oa, m_oaq
