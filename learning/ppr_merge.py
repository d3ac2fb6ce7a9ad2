"""Merged histories: a structural PPR estimator for teachers whose memory is a finite state
machine of the history (docs/ppr.md, "Merged histories").

Counting (paper section 5.2) estimates every entry Pr(t | h) from the episodes that reach the
history h; refined by maximum likelihood, a linear PPR with N core tests still carries
|O||A|N^2 free parameters. When the teacher's memory is a *deterministic* function of the
history (a mode flipped by its turns, the observation two steps back), two histories that lead
to the same memory state predict the same future, and all the counts of the histories of one
state can be pooled: the estimate is then counting per (state, observation), with the variance
of the teacher's own number of parameters.

The states are found by merging the nodes of the prefix tree whose predictions are
statistically equal (state merging in the red-blue order of ALERGIA, Carrasco and Oncina 1994,
with the causal-state test of CSSR, Shalizi and Klinkner 2004, adapted to a policy: the
compared distributions are Pr(a | h, o), one per observation, the observations being inputs).
Two nodes are merged when a pooled Pearson chi-square test over every pair of their
corresponding descendants does not reject equality at level ``alpha``. The machine found is
then written as a linear PPR, exactly: its core tests are found by Algorithm 1 run on the
machine's exact policy matrix (one row per state, the conversion the context variant uses),
and eq. 4 and 5 of that PPR reproduce the machine's predictions (:func:`machine_to_ppr`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import chdtrc

from learning.counting import PrefixTree
from learning.ppr_variants import LinearPolicy, linear_to_ppr

#: Floor of a probability in the log-likelihood that compares a machine's transitions
#: (:func:`refine_transitions`: an action a state gives probability 0 costs -log of it, not -inf).
LOG_FLOOR = 1e-6


@dataclass
class StateMachine:
    """A deterministic policy machine: in state s, perceiving o, act a ~ ``pi[s, o, a]``, then
    move to ``delta[s, o, a]``; state 0 at every reset."""

    pi: np.ndarray
    delta: np.ndarray

    @property
    def n_states(self) -> int:
        return len(self.pi)


class _Folded:
    """The prefix tree as mutable per-node tables (trials per o, successes and children per
    (o, a)), into which merged nodes are folded."""

    def __init__(self, tree: PrefixTree) -> None:
        n = tree.n_nodes
        self.trials: list[dict] = [dict() for _ in range(n)]
        self.acts: list[dict] = [dict() for _ in range(n)]
        self.kids: list[dict] = [dict() for _ in range(n)]
        for h, o, t in zip(tree.on_node.tolist(), tree.on_obs.tolist(), tree.trials.tolist()):
            self.trials[h][o] = float(t)
        for c, (h, o, a, k) in enumerate(zip(tree.parent.tolist(), tree.obs.tolist(), tree.act.tolist(),
                                             tree.count.tolist())):
            if c == 0:
                continue
            self.acts[h][(o, a)] = float(k)
            self.kids[h][(o, a)] = c
        self.size = [sum(t.values()) for t in self.trials]

    def statistic(self, x: int, y: int, n_act: int) -> tuple[float, int]:
        """Pooled Pearson chi-square (and its degrees of freedom) of the hypothesis that the
        nodes x and y, and all their corresponding descendants, predict the same actions.

        Each 2 x |A| table is scaled by (n - 1) / n, which makes its mean under the hypothesis
        exactly its degrees of freedom however small its counts (the many sparse tables of deep
        histories would otherwise add up to a false rejection)."""
        stat, dof = 0.0, 0
        stack = [(x, y)]
        trials, acts, kids = self.trials, self.acts, self.kids
        while stack:
            x, y = stack.pop()
            tx, ty, ax, ay = trials[x], trials[y], acts[x], acts[y]
            for o, n2 in ty.items():
                n1 = tx.get(o)
                if not n1:
                    continue
                n = n1 + n2
                s, d = 0.0, -1
                for a in range(n_act):
                    c1 = ax.get((o, a), 0.0)
                    c2 = ay.get((o, a), 0.0)
                    c = c1 + c2
                    if c <= 0.0:
                        continue
                    d += 1
                    e1 = n1 * c / n
                    e2 = n2 * c / n
                    s += (c1 - e1) ** 2 / e1 + (c2 - e2) ** 2 / e2
                if d > 0 and n > 1:
                    stat += s * (n - 1) / n
                    dof += d
            kx = kids[x]
            for key, yk in kids[y].items():
                xk = kx.get(key)
                if xk is not None:
                    stack.append((xk, yk))
        return stat, dof

    def fold(self, x: int, y: int) -> None:
        """Add y's counts and subtree into x's."""
        stack = [(x, y)]
        trials, acts, kids = self.trials, self.acts, self.kids
        while stack:
            x, y = stack.pop()
            if x == y:
                continue
            tx, ax, kx = trials[x], acts[x], kids[x]
            for o, t in trials[y].items():
                tx[o] = tx.get(o, 0.0) + t
            for key, c in acts[y].items():
                ax[key] = ax.get(key, 0.0) + c
            self.size[x] += self.size[y]
            for key, yk in kids[y].items():
                xk = kx.get(key)
                if xk is None:
                    kx[key] = yk
                else:
                    stack.append((xk, yk))


def merge_states(tree: PrefixTree, alpha: float = 0.01) -> StateMachine:
    """The state machine of ``tree``'s episodes by red-blue state merging (module docstring).

    The blue node with the most trials is taken first; it is merged into the red state whose
    pooled test gives the highest p-value if that is at least ``alpha``, else it becomes red.
    An (o, a) a state never saw keeps the state (no evidence of a change); an (s, o) never seen
    predicts the plain frequencies of the actions after o.
    """
    n_obs, n_act = tree.n_observations, tree.n_actions
    f = _Folded(tree)
    red = [0]
    is_red = {0}
    parent_of: dict[int, tuple[int, tuple[int, int]]] = {}

    def blues():
        out = []
        for r in red:
            for key, k in f.kids[r].items():
                if k not in is_red:
                    parent_of[k] = (r, key)
                    out.append(k)
        return out

    while True:
        fringe = blues()
        if not fringe:
            break
        b = max(fringe, key=lambda k: (f.size[k], -k))
        best, best_p = None, -1.0
        for r in red:
            stat, dof = f.statistic(r, b, n_act)
            p = 1.0 if dof == 0 else float(chdtrc(dof, stat))  # chi-square upper tail
            if p > best_p:
                best, best_p = r, p
        if best is not None and best_p >= alpha:
            r, key = parent_of[b]
            f.kids[r][key] = best
            f.fold(best, b)
        else:
            red.append(b)
            is_red.add(b)
    index = {r: i for i, r in enumerate(red)}
    K = len(red)
    delta = np.empty((K, n_obs, n_act), dtype=np.int64)
    counts = np.zeros((K, n_obs, n_act))
    for i, r in enumerate(red):
        for (o, a), c in f.acts[r].items():
            counts[i, o, a] = c
        delta[i] = i
        for (o, a), k in f.kids[r].items():
            delta[i, o, a] = index[k]
    return StateMachine(_machine_pi(counts, np.asarray(tree.pooled, dtype=np.float64)), delta)


def machine_to_ppr(machine: StateMachine):
    """A linear PPR (core tests, initial, m_oa, m_oaq) whose eq. 4 and 5 give exactly the
    machine's predictions.

    The machine is a linear policy over the one-hot state vector x(h) = e_s(h): a test o a q
    succeeds from state s with probability ``pi[s, o, a] * P(q | delta[s, o, a])``, so the
    column of o a q is ``A_oa' u_q`` with ``(A_oa' u)[s] = pi[s, o, a] u[delta[s, o, a]]``. The
    exact conversion of :func:`learning.ppr_variants.linear_to_ppr` (Algorithm 1 on that exact
    policy matrix, one row per state) gives the core tests and parameters; at most K core tests.
    """
    pi, delta = machine.pi, machine.delta
    K, n_obs, n_act = pi.shape

    def apply_t(o: int, a: int, u: np.ndarray) -> np.ndarray:
        return pi[:, o, a] * u[delta[:, o, a]]

    tests, initial, m_oa, m_oaq = linear_to_ppr(LinearPolicy(n_obs, n_act, np.eye(K)[0], apply_t))
    return [list(t) for t in tests], initial, m_oa, m_oaq


def _machine_pi(counts: np.ndarray, pooled: np.ndarray) -> np.ndarray:
    """Pr(a | s, o) as counted (counts[s, o, a]); an (s, o) never seen predicts the pooled
    frequencies of the actions after o."""
    tot = counts.sum(axis=2, keepdims=True)
    return np.where(tot > 0, counts / np.where(tot > 0, tot, 1.0), pooled[None])


def _levels(tree: PrefixTree) -> tuple[np.ndarray, list[np.ndarray]]:
    """The tree's nodes but the root, and the same by increasing depth."""
    order = np.argsort(tree.depth, kind="stable")
    nodes = order[order != 0]
    cuts = np.flatnonzero(np.diff(tree.depth[nodes])) + 1
    return nodes, np.split(nodes, cuts)


def _node_states(tree: PrefixTree, levels: list[np.ndarray], delta: np.ndarray) -> np.ndarray:
    """The machine's state at each node of the tree (the root in state 0)."""
    state = np.zeros(tree.n_nodes, dtype=np.int64)
    for lv in levels:
        state[lv] = delta[state[tree.parent[lv]], tree.obs[lv], tree.act[lv]]
    return state


def _state_counts(tree: PrefixTree, nodes: np.ndarray, state: np.ndarray, n_states: int) -> np.ndarray:
    """counts[s, o, a]: the steps (o, a) taken in state s."""
    counts = np.zeros((n_states, tree.n_observations, tree.n_actions))
    np.add.at(counts, (state[tree.parent[nodes]], tree.obs[nodes], tree.act[nodes]),
              tree.count[nodes].astype(np.float64))
    return counts


def _counted_log_likelihood(counts: np.ndarray, pooled: np.ndarray) -> tuple[float, np.ndarray]:
    """The log-likelihood of the steps counted, under the actions counted, and those actions."""
    pi = _machine_pi(counts, pooled)
    seen = counts > 0
    return float((counts[seen] * np.log(pi[seen])).sum()), pi


def machine_log_likelihood(tree: PrefixTree, machine: StateMachine) -> float:
    """The log-likelihood of ``tree``'s episodes under ``machine``'s moves with its actions
    counted on them (the quantity :func:`refine_transitions` raises)."""
    nodes, levels = _levels(tree)
    counts = _state_counts(tree, nodes, _node_states(tree, levels, machine.delta), machine.n_states)
    return _counted_log_likelihood(counts, np.asarray(tree.pooled, dtype=np.float64))[0]


def refine_transitions(tree: PrefixTree, machine: StateMachine, max_rounds: int = 50) -> StateMachine:
    """The machine with each transition re-chosen to maximise the likelihood of the tree's
    episodes (hard EM over the deterministic transitions, the number of states fixed).

    Merging decides where a node goes from the test of its subtree against each red state, and
    a small subtree can match the wrong one (on grid-flip at 1000 steps one of six transitions
    of a 2-state machine kept the mode where the teacher flips it). Here, with
    L[c, s] the log-likelihood of the steps below node c when c is in state s (one pass up the
    tree, Pr(a | s, o) fixed), the target of transition (s, o, a) becomes the state s' that
    maximises the sum of L[c, s'] over the nodes c it leads to; the counts are redone and the
    round is kept only if the training log-likelihood rises (else the single best change is
    tried). States no node reaches are dropped. Unseen transitions keep their target.
    """
    K, n_obs, n_act = machine.pi.shape
    if K == 1 or tree.n_nodes <= 1:
        return machine
    pooled = np.asarray(tree.pooled, dtype=np.float64)
    nodes, levels = _levels(tree)
    parent, obs, act = tree.parent, tree.obs, tree.act
    w = tree.count.astype(np.float64)

    def assign(delta):
        return _node_states(tree, levels, delta)

    def counted(state):
        return _state_counts(tree, nodes, state, K)

    def log_likelihood(counts):
        return _counted_log_likelihood(counts, pooled)

    delta = machine.delta.copy()
    state = assign(delta)
    ll, pi = log_likelihood(counted(state))
    states = np.arange(K)
    for _ in range(max_rounds):
        log_pi = np.log(np.maximum(pi, LOG_FLOOR))
        below = np.zeros((tree.n_nodes, K))
        for lv in reversed(levels):
            o, a = obs[lv], act[lv]
            step = w[lv, None] * log_pi[:, o, a].T + below[lv[:, None], delta[states[None, :], o[:, None], a[:, None]]]
            np.add.at(below, parent[lv], step)
        gain = np.zeros((K, n_obs, n_act, K))
        np.add.at(gain, (state[parent[nodes]], obs[nodes], act[nodes]), below[nodes])
        current = np.take_along_axis(gain, delta[..., None], axis=3)[..., 0]
        best = gain.argmax(axis=3)
        top = gain.max(axis=3)
        better = top > current + 1e-9
        if not better.any():
            break
        trial = np.where(better, best, delta)
        trial_state = assign(trial)
        new_ll, new_pi = log_likelihood(counted(trial_state))
        if new_ll <= ll + 1e-9:  # the changes interact: the single best one alone
            s, o, a = np.unravel_index(np.argmax(np.where(better, top - current, -np.inf)), better.shape)
            trial = delta.copy()
            trial[s, o, a] = best[s, o, a]
            trial_state = assign(trial)
            new_ll, new_pi = log_likelihood(counted(trial_state))
            if new_ll <= ll + 1e-9:
                break
        delta, state, ll, pi = trial, trial_state, new_ll, new_pi
    used = np.unique(np.concatenate([[0], state]))
    if len(used) < K:  # states no node reaches any more
        index = np.full(K, -1)
        index[used] = np.arange(len(used))
        delta = delta[used]
        stranded = index[delta] < 0
        delta = np.where(stranded, np.arange(len(used))[:, None, None], index[delta])
        state = index[state]
        K = len(used)
        pi = _machine_pi(counted(state), pooled)
    return StateMachine(pi, delta)


def machine_of_modes(tree: PrefixTree, b0: np.ndarray, T: np.ndarray) -> StateMachine:
    """The machine of a mode controller made deterministic: each (mode, o, a) moves to its most
    likely next mode (``T``, (K, |O|, |A|, K)), the most likely first mode (``b0``) is state 0,
    and then its transitions are refined and its actions counted on ``tree``'s episodes
    (:func:`refine_transitions`; states no node reaches are dropped).

    Why: merging joins histories greedily and cannot undo a join, and on teachers drawn at random
    it kept machines of the wrong number of states; EM of the mode controller searches the
    structure as a whole, and where the teacher's memory is a function of the history its moves
    end near-deterministic. Made deterministic, its actions are counts per state, as a merged
    machine's are, without the stochastic moves that EM fits to noise (on flip at 3000 steps the
    mode controller predicts at twice the RMSD of the machine of the same two modes; docs/ppr.md,
    "Machines from the mode controller")."""
    k, n_obs, n_act, _ = T.shape
    first = int(np.argmax(b0))
    order = np.r_[first, np.delete(np.arange(k), first)]  # new state i is old mode order[i]
    new = np.argsort(order)
    delta = new[T.argmax(axis=3)[order]]
    pooled = np.asarray(tree.pooled, dtype=np.float64)
    machine = StateMachine(np.broadcast_to(pooled, (k, n_obs, n_act)).copy(), delta)
    return refine_transitions(tree, machine)
