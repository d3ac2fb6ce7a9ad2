"""Likelihood refinement of a linear PPR (beyond the paper, after Algorithm 1's parameters):
maximum likelihood of the training episodes through eq. 4 and eq. 5, with the gradient
back-propagated through the filter (docs/ppr.md).

The training log-likelihood of a PPR is a sum over the steps of the episodes of
log Pr(a | h, o), each a prediction of eq. 5 from the state that eq. 4 computed along the
history. On a :class:`~learning.counting.PrefixTree` every history is one node, weighted by how
many episodes passed through it, so one forward pass over the nodes (depth by depth, every node
of a depth at once) gives the whole likelihood, and one backward pass (deepest first) its
gradient with respect to ``initial`` and ``m_oaq`` (``m_oa`` is ``m_oaq[:, :, 0]``). The forward
pass is the shared one of :mod:`learning.tree_filter`; the backward pass is this module's. The clipping
of eq. 4 and the floor of the denominator are part of the function (their derivative is 0 where
they act), so the model optimised is exactly the model that runs.

The optimiser is L-BFGS (scipy) started from the counting model, with a small ridge toward it,
run to convergence; the learner chooses the number of core tests by the held-out score of
refined models (:func:`learning.ppr_select.select_rank`). :func:`refine_from_two_starts` is
what the learner runs: the refinement from the counting model and from the plain least squares.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse
from scipy.optimize import minimize

from learning.counting import PrefixTree
from learning.policy_matrix import Column
from learning.ppr import eq5_predict
from learning.ppr_parameters import fit_parameters
from learning.tree_filter import TreeFilter, run_slice

#: Share of the uniform distribution mixed into eq. 5 in the likelihood optimised (an action the
#: model calls impossible costs about log(1e-6), not infinity).
LIKELIHOOD_FLOOR = 1e-6
#: The second start is abandoned when, after ``ABANDON_AFTER`` L-BFGS iterations, its objective
#: is still above ``ABANDON_RATIO`` times the first start's final loss (minus its training
#: log-likelihood). Where the second start won (the memory teachers' sets: docs/ppr.md, "Two
#: starts"), it was at most 1.18 times that after 10 iterations; on whole routes, where it never
#: won, it ends 5 to 7 times worse and cost up to 60% of the rank scan's refinements. The rank
#: scan (learning.ppr_select.select_rank) ends by the same ratio against fewer core tests.
ABANDON_AFTER = 10
ABANDON_RATIO = 1.5


class TreeLikelihood:
    """The training log-likelihood of a PPR on a prefix tree (eq. 5 at the observation nodes, from
    the states of the shared forward pass :class:`~learning.tree_filter.TreeFilter`) and its
    gradient by the backward pass through eq. 4."""

    def __init__(self, tree: PrefixTree) -> None:
        self.tree = tree
        self.filter = TreeFilter.of(tree)
        self.n_obs, self.n_act = tree.n_observations, tree.n_actions
        levels = self.filter.levels
        self.all_parent = np.concatenate([lv[1] for lv in levels]) if levels else np.zeros(0, np.int64)
        all_key = np.concatenate([lv[2] for lv in levels]) if levels else np.zeros(0, np.int64)
        n_all = len(all_key)
        self.all_to_key = sparse.csr_matrix((np.ones(n_all), (all_key, np.arange(n_all))),
                                            shape=(self.n_obs * self.n_act, n_all))
        kids = tree.child_table()
        self.success = np.where(kids >= 0, tree.count[np.maximum(kids, 0)], 0).astype(np.float64)
        self.trials = tree.trials.astype(np.float64)
        p = tree.n_onodes
        self.on_to_obs = sparse.csr_matrix((np.ones(p), (tree.on_obs, np.arange(p))), shape=(self.n_obs, p))
        self.n_steps = float(self.trials.sum())
        # each observation node's gradient adds into its history's: a sparse product sums each
        # row's entries in order from zero, as np.add.at did, at a sixth of its cost
        self.on_to_history = sparse.csr_matrix((np.ones(p), (tree.on_node, np.arange(p))), shape=(tree.n_nodes, p))
        # per level, how its rows add into their parents, in row order (as np.add.at and the
        # sparse product before it did), so the gradient is the same bit for bit: where each row
        # has a parent of its own, (the parents, None), as a slice where they are one run of nodes;
        # else (the parents, each row's place among them) for a bincount in row order
        self.scatter = []
        for _idx, parent, _key in levels:
            parents, place = np.unique(parent, return_inverse=True)
            if len(parents) == len(parent):
                run = run_slice(parent)
                self.scatter.append((parent if run is None else run, None))
            else:
                self.scatter.append((parents, place.ravel()))

    @classmethod
    def of(cls, tree: PrefixTree) -> TreeLikelihood:
        """The likelihood of ``tree``, built once per tree (its tables depend on the tree only)."""
        return tree.derived(cls.__name__, cls)

    # -- eq. 5 at the observation nodes, the likelihood ----------------------------------------

    def log_likelihood(self, initial, m_oaq) -> float:
        P = self.filter.states(initial, m_oaq)
        return -self._loss(m_oaq[:, :, 0], P)[0]

    def _loss(self, m_oa, P):
        tree = self.tree
        # take: the same rows as indexing with the arrays, at a fifth of its cost
        Ph = P.take(tree.on_node, axis=0)
        rows = m_oa.take(tree.on_obs, axis=0)
        _, pos, S = eq5_predict(rows, Ph, parts=True)  # the model's eq. 5
        good = S > 0
        all_good = bool(good.all())  # the usual case: the same numbers without the masks
        Ssafe = S if all_good else np.where(good, S, 1.0)
        n = self.success
        # q = (1 - delta) r+ / S + delta / |A|: eq. 5 mixed with a trace of the uniform
        # distribution, so that an action the model calls impossible costs about log(delta)
        # and the gradient still pushes it up (smooth where r > 0, unlike a floor).
        delta = LIKELIHOOD_FLOOR
        q = (1 - delta) * pos / Ssafe[:, None]
        if not all_good:
            q = np.where(good[:, None], q, 0.0)
        q += delta / self.n_act
        if not all_good:
            q = np.where(good[:, None], q, 1.0 / self.n_act)
        loss = -float((n * np.log(q)).sum())
        nq = n / q
        inner = (nq * pos).sum(axis=1) / Ssafe
        dpos = -(1 - delta) / Ssafe[:, None] * (nq - inner[:, None])
        dR = np.where(pos > 0, dpos, 0.0)  # r+ > 0 only where S > 0: no need of `good`
        return loss, dR, Ph, rows

    def loss_and_grad(self, initial, m_oaq):
        """Minus the log-likelihood and its gradient (d initial, d m_oaq)."""
        k = len(initial)
        P, saved = self.filter.forward(initial, m_oaq)
        m_oa = m_oaq[:, :, 0]
        loss, dR, Ph, rows_oa = self._loss(m_oa, P)
        d_oaq = np.zeros_like(m_oaq)
        d_oaq[:, :, 0] = (self.on_to_obs @ (dR[:, :, None] * Ph[:, None, :]).reshape(len(Ph), -1)
                          ).reshape(self.n_obs, self.n_act, k)
        dP = self.on_to_history @ np.einsum("pak,pa->pk", rows_oa, dR)
        d_init = np.zeros(k)
        grads = []
        for (idx, _parent, _key), (ok, u, den, rows), scatter in zip(
                reversed(self.filter.levels), reversed(saved), reversed(self.scatter)):
            g = dP[idx] * ((u > 0.0) & (u < 1.0))
            g[:, 0] = 0.0
            if ok.all():  # the usual case: no state restarted at this depth (the same numbers, fewer steps)
                a = g / den[:, None]
                a[:, 0] -= (a * u).sum(axis=1)  # d/d den = -(g . num) / den^2, den = row 0 of M
            else:
                d_init += g[~ok].sum(axis=0)
                g = np.where(ok[:, None], g, 0.0)
                a = g / np.where(ok, den, 1.0)[:, None]
                a[:, 0] -= (a * u).sum(axis=1) * ok
            grads.append(a)
            back = np.einsum("nij,ni->nj", rows, a)
            parents, place = scatter
            if place is None:
                dP[parents] += back
            else:
                # each parent's cell summed from zero in row order, as np.add.at would, at a
                # fraction of its cost: a row's k entries go to cells place * k + 0 .. k - 1
                cells = (place[:, None] * k + np.arange(k)).ravel()
                dP[parents] += np.bincount(cells, weights=back.ravel(), minlength=len(parents) * k).reshape(-1, k)
        # d M for every node at once: sum over the nodes of each (o, a) of outer(a, p(parent))
        a_all = np.concatenate(grads[::-1])
        outer = (a_all[:, :, None] * P.take(self.all_parent, axis=0)[:, None, :]).reshape(len(a_all), -1)
        d_oaq += (self.all_to_key @ outer).reshape(d_oaq.shape)
        d_init += dP[0]
        d_init[0] = 0.0
        return loss, d_init, d_oaq


@dataclass
class Refinement:
    initial: np.ndarray
    m_oaq: np.ndarray
    iterations: int  # L-BFGS iterations run
    train_ll: float  # log-likelihood of the training episodes (eq. 5 with the trace of uniform)


class _Abandoned(Exception):
    """Raised from L-BFGS's callback: the refinement is too far behind to be kept."""


def refine(tree: PrefixTree, initial, m_oaq, max_iter: int = 200, ridge: float = 1.0,
           tol: float = 1e-7, abandon_above: float | None = None,
           abandon_after: int = ABANDON_AFTER, trace: list[float] | None = None) -> Refinement | None:
    """Maximise the likelihood of ``tree``'s episodes from (``initial``, ``m_oaq``).

    ``ridge`` is the weight of ``||theta - theta_start||^2 / 2`` against the log-likelihood (in
    nats: 1 is one step's worth): it keeps the directions the data do not see where counting put
    them. L-BFGS runs until the relative gain of an iteration is below ``tol`` or ``max_iter``.
    With ``abandon_above``, None is returned instead when the objective after ``abandon_after``
    iterations is still above it (the run is not finished; the iterations before are the same).
    ``trace``, a list, is given the objective at the end of each iteration (scripts/two_starts.py).
    """
    k = len(initial)
    f = TreeLikelihood.of(tree)
    used = np.zeros(tree.n_observations, bool)
    used[tree.on_obs] = True  # parameters of an observation never perceived are left alone
    x0_init = np.asarray(initial, float)
    x0_m = np.asarray(m_oaq, float)
    start = np.concatenate([x0_init[1:], x0_m[used].ravel()])

    def unpack(x):
        ini = x0_init.copy()
        ini[1:] = x[: k - 1]
        m = x0_m.copy()
        m[used] = x[k - 1:].reshape(-1, tree.n_actions, k, k)
        return ini, m

    last = [np.inf, 0]  # the objective at the last point evaluated, iterations done

    def fun(x):
        ini, m = unpack(x)
        loss, gi, gm = f.loss_and_grad(ini, m)
        dx = x - start
        loss += 0.5 * ridge * float(dx @ dx)
        grad = np.concatenate([gi[1:], gm[used].ravel()]) + ridge * dx
        last[0] = loss
        return loss, grad

    def behind(_x):
        # called at the end of each iteration, whose last evaluation is the point accepted
        last[1] += 1
        if trace is not None:
            trace.append(last[0])
        if abandon_above is not None and last[1] == abandon_after and last[0] > abandon_above:
            raise _Abandoned

    watched = abandon_above is not None or trace is not None
    try:
        res = minimize(fun, start, jac=True, method="L-BFGS-B", callback=behind if watched else None,
                       options={"maxiter": max_iter, "maxcor": 10, "ftol": tol})
    except _Abandoned:
        return None
    ini, m = unpack(res.x)
    ini = np.clip(ini, 0.0, 1.0)
    ini[0] = 1.0
    return Refinement(ini, m, int(res.nit), f.log_likelihood(ini, m))


def refine_from_two_starts(tree: PrefixTree, columns: list[Column], initial, m_oaq, max_history: int | None,
                           max_iter: int, abandon_above: float | None = None) -> Refinement | None:
    """The likelihood refinement from two starts, the counting model after its refit
    (``initial``, ``m_oaq``) and the plain least squares before it (the likelihood has local
    optima and either can be the better start: docs/ppr.md), keeping the one with the higher
    training likelihood. The second is abandoned where it is far behind the first
    (``ABANDON_RATIO``); with ``abandon_above`` (the rank scan's screen,
    :func:`learning.ppr_select.select_rank`) None is returned where the first is above it after
    ``ABANDON_AFTER`` iterations."""
    best = refine(tree, initial, m_oaq, max_iter=max_iter, abandon_above=abandon_above)
    if best is None:
        return None
    lsq_initial, _, lsq_m_oaq = fit_parameters(tree, columns, max_history)
    if not np.allclose(lsq_m_oaq, m_oaq):
        other = refine(tree, lsq_initial, lsq_m_oaq, max_iter=max_iter,
                       abandon_above=ABANDON_RATIO * max(-best.train_ll, 0.0))
        if other is not None and other.train_ll > best.train_ll:
            best = other
    return best
