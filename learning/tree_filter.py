"""Eq. 4 and eq. 5 over every node of a prefix tree at once: the model's states Pr(Q | h) at
every history of the data, and the log-probability and the quadratic score of every step taken.

On a :class:`~learning.counting.PrefixTree` every history is one node, weighted by how many
episodes passed through it, so one forward pass over the nodes (depth by depth, every node of a
depth at once) filters every episode of the data. Used by the parameters' refit
(learning/ppr_parameters.py), the model selection on held-out episodes (learning/ppr_select.py)
and, with its backward pass, the likelihood refinement (learning/ppr_refine.py).
"""

from __future__ import annotations

import numpy as np

from learning.counting import PrefixTree
from learning.metrics import quadratic_score
from learning.ppr import QUIET, eq4_update_quiet, eq5_predict


def run_slice(indices: np.ndarray) -> slice | None:
    """The slice equal to ``indices`` where they are one increasing run (i, i + 1, ...), else None:
    indexing by it gives the same rows as a view."""
    if len(indices) and (np.diff(indices) == 1).all():
        return slice(int(indices[0]), int(indices[-1]) + 1)
    return None


class TreeFilter:
    """Eq. 4 over every node of a prefix tree, one depth at a time.

    ``levels`` holds, per depth, the nodes ``idx``, their parents and the flat key
    ``o * |A| + a`` of their step.
    """

    def __init__(self, tree: PrefixTree) -> None:
        self.tree = tree
        self.n_obs, self.n_act = tree.n_observations, tree.n_actions
        order = np.argsort(tree.depth, kind="stable")
        bounds = np.searchsorted(tree.depth[order], np.arange(int(tree.depth.max()) + 2))
        self.levels = []
        for d in range(1, len(bounds) - 1):
            idx = order[bounds[d]: bounds[d + 1]]
            parent = tree.parent[idx]
            key = tree.obs[idx] * self.n_act + tree.act[idx]
            run = run_slice(idx)  # a tree built depth by depth: a view, not a copy
            self.levels.append((idx if run is None else run, parent, key))

    @classmethod
    def of(cls, tree: PrefixTree) -> TreeFilter:
        """The filter of ``tree``, built once per tree (its level tables depend on the tree only)."""
        return tree.derived(cls.__name__, cls)

    def states(self, initial, m_oaq) -> np.ndarray:
        """``(M, N)``: the state at every node from ``initial`` at the root."""
        return self.forward(initial, m_oaq)[0]

    def forward(self, initial, m_oaq):
        """The states and, per level, what the backward pass needs: whether the quotient of eq. 4
        was used, the state before clipping, the denominator (the model's own eq. 4,
        :func:`~learning.ppr.eq4_update`) and the level's rows of m_oaq."""
        k = len(initial)
        flat = m_oaq.reshape(-1, k, k)
        P = np.empty((self.tree.n_nodes, k))
        P[0] = initial
        saved = []
        with np.errstate(**QUIET):  # once for every depth (eq. 4 guards itself)
            for idx, parent, key in self.levels:
                # take: the same rows as indexing, at a third of its cost on these small levels
                rows = flat.take(key, axis=0)
                new, ok, u, den = eq4_update_quiet(rows, P.take(parent, axis=0), initial, parts=True)
                P[idx] = new
                saved.append((ok, u, den, rows))
        return P, saved


def filter_states(tree: PrefixTree, initial, m_oa, m_oaq) -> np.ndarray:
    """``(M, N)``: the model's state Pr(Q | h) at every node, by eq. 4 with the model's clipping
    (:class:`TreeFilter`, cached on the tree)."""
    m = np.array(m_oaq, dtype=np.float64)
    m[:, :, 0] = m_oa  # the denominator of eq. 4 is m_oa . p
    return TreeFilter.of(tree).states(np.asarray(initial, dtype=np.float64), m)


def _node_chunks(tree: PrefixTree, m_oa, P, chunk: int):
    """Per block of at most ``chunk`` nodes (the root left out): the nodes and eq. 5's
    prediction for the step into each, from its parent's state in ``P``."""
    for start in range(1, tree.n_nodes, chunk):
        idx = np.arange(start, min(start + chunk, tree.n_nodes))
        yield idx, eq5_predict(m_oa[tree.obs[idx]], P[tree.parent[idx]])


def node_log_probs(tree: PrefixTree, m_oa, P, chunk: int = 4096, floor: float = 1e-12) -> np.ndarray:
    """log Pr(a | h, o) of the step into every node h o a (eq. 5 from the parent's state in
    ``P``, probabilities floored at ``floor``); 0 at the root."""
    out = np.zeros(tree.n_nodes)
    for idx, p in _node_chunks(tree, m_oa, P, chunk):
        out[idx] = np.log(np.maximum(p[np.arange(len(idx)), tree.act[idx]], floor))
    return out


def node_scores(tree: PrefixTree, m_oa, P, chunk: int = 4096) -> np.ndarray:
    """The quadratic score (:func:`learning.metrics.quadratic_score`) of eq. 5's prediction from
    the parent's state in ``P`` for the step into every node h o a; 0 at the root."""
    out = np.zeros(tree.n_nodes)
    for idx, p in _node_chunks(tree, m_oa, P, chunk):
        out[idx] = quadratic_score(p, tree.act[idx])
    return out


def training_log_likelihood(tree: PrefixTree, m_oa, P, chunk: int = 4096, floor: float = 1e-12) -> float:
    """Sum over the steps of the episodes of log Pr(a | h, o) (eq. 5 with the model's clipping), from
    the states ``P`` at the nodes: each node's step weighted by how many episodes took it."""
    return float((tree.count * node_log_probs(tree, m_oa, P, chunk, floor)).sum())
