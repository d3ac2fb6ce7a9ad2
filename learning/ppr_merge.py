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

A machine's moves can also be searched by likelihood with its number of states fixed: hard EM
over the moves (:func:`refine_transitions`, many starts side by side in :func:`refine_many`),
from a merged machine, from a mode controller made deterministic (:func:`machine_of_modes`), or
from splits of a smaller machine (:func:`grown_machines`).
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
#: Random splits of each state tried when a machine grows by one state, and the number of
#: machines of each size kept to grow from (:func:`grown_machines`).
SPLITS_PER_STATE = 20
GROWN_WIDTH = 3
#: :func:`refine_many` runs its starts side by side this many entries of their tables at a time
#: (starts x states x tree nodes; 8 bytes each, so about 32 MB a table).
REFINE_ELEMENTS = 4_000_000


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
    """The tree's nodes but the root, and the same by increasing depth (kept with the tree)."""
    def build(t: PrefixTree):
        order = np.argsort(t.depth, kind="stable")
        nodes = order[order != 0]
        cuts = np.flatnonzero(np.diff(t.depth[nodes])) + 1
        return nodes, np.split(nodes, cuts)

    return tree.derived("machine levels", build)


def _parents(tree: PrefixTree) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per level of :func:`_levels`, its nodes' distinct parents and each node's place among them
    (kept with the tree): a level's rows summed into their parents by ``np.bincount``, in row
    order; (the parents, None) where each node has a parent of its own."""
    def build(t: PrefixTree):
        out = []
        for lv in _levels(t)[1]:
            parents, place = np.unique(t.parent[lv], return_inverse=True)
            out.append((t.parent[lv], None) if len(parents) == len(lv) else (parents, place.ravel()))
        return out

    return tree.derived("machine parents", build)


def _node_states(tree: PrefixTree, levels: list[np.ndarray], deltas: np.ndarray) -> np.ndarray:
    """(R, nodes): each machine's state at each node of the tree (the root in state 0), for the
    moves ``deltas`` (R, K, |O|, |A|) of R machines."""
    state = np.zeros((len(deltas), tree.n_nodes), dtype=np.int64)
    runs = np.arange(len(deltas))[:, None]
    for lv in levels:
        state[:, lv] = deltas[runs, state[:, tree.parent[lv]], tree.obs[lv], tree.act[lv]]
    return state


def _state_counts(tree: PrefixTree, nodes: np.ndarray, states: np.ndarray, n_states: int) -> np.ndarray:
    """(R, K, |O|, |A|): each machine's steps (o, a) taken in state s, its states at the nodes
    ``states`` (R, nodes); each machine's cells summed in node order from zero, as ``np.add.at``
    would, by ``np.bincount``."""
    n_obs, n_act = tree.n_observations, tree.n_actions
    r = len(states)
    cell = ((np.arange(r)[:, None] * n_states + states[:, tree.parent[nodes]]) * n_obs + tree.obs[nodes]) * n_act
    cell = cell + tree.act[nodes]
    weights = np.broadcast_to(tree.count[nodes].astype(np.float64), cell.shape)
    counts = np.bincount(cell.ravel(), weights=weights.ravel(), minlength=r * n_states * n_obs * n_act)
    return counts.reshape(r, n_states, n_obs, n_act)


def _counted_log_likelihood(counts: np.ndarray, pooled: np.ndarray) -> tuple[float, np.ndarray]:
    """The log-likelihood of the steps counted, under the actions counted, and those actions."""
    pi = _machine_pi(counts, pooled)
    seen = counts > 0
    return float((counts[seen] * np.log(pi[seen])).sum()), pi


def machine_log_likelihood(tree: PrefixTree, machine: StateMachine) -> float:
    """The log-likelihood of ``tree``'s episodes under ``machine``'s moves with its actions
    counted on them (the quantity :func:`refine_transitions` raises)."""
    nodes, levels = _levels(tree)
    counts = _state_counts(tree, nodes, _node_states(tree, levels, machine.delta[None]), machine.n_states)[0]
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
    ``machine.pi`` is not read: the actions are counted from the moves.
    """
    if machine.n_states == 1 or tree.n_nodes <= 1:
        return machine
    return refine_many(tree, machine.delta[None], max_rounds)[0]


def refine_many(tree: PrefixTree, deltas: np.ndarray, max_rounds: int = 50) -> list[StateMachine]:
    """:func:`refine_transitions` from each of the moves ``deltas`` (R, K, |O|, |A|), the starts
    side by side: each round's passes over the tree's levels run once for all the starts still
    moving, and each start follows the path it would alone, bit for bit (a start leaves when its
    round gains nothing).

    Why together: a pass is a few array operations per level of the tree, whose fixed cost is
    most of a start's time on the short episodes of the memory teachers; the splits that grow a
    machine (:func:`grow`) try tens of starts on one tree. Starts are taken ``REFINE_ELEMENTS``
    tables' entries at a time (their states times the tree's nodes), which bounds the memory."""
    R, K, n_obs, n_act = deltas.shape
    chunk = max(1, REFINE_ELEMENTS // (K * max(tree.n_nodes, 1)))
    if R > chunk:
        return [m for r0 in range(0, R, chunk) for m in refine_many(tree, deltas[r0:r0 + chunk], max_rounds)]
    pooled = np.asarray(tree.pooled, dtype=np.float64)
    nodes, levels = _levels(tree)
    into = _parents(tree)
    parent, obs, act = tree.parent, tree.obs, tree.act
    w = tree.count.astype(np.float64)
    states = np.arange(K)
    in_order = np.array_equal(nodes, np.arange(1, tree.n_nodes))

    def log_likelihoods(counts):  # each run's as _counted_log_likelihood gives it alone
        got = [_counted_log_likelihood(c, pooled) for c in counts]
        return np.array([g[0] for g in got]), np.stack([g[1] for g in got])

    delta = deltas.copy()
    # a start whose moves equal an earlier one's follows its path: it is dropped and copied at the end
    same_as = np.arange(R)
    active = _first_of_each(delta, np.arange(R), same_as)
    state = np.zeros((R, tree.n_nodes), dtype=np.int64)
    ll, pi = np.zeros(R), np.zeros((R, K, n_obs, n_act))
    state[active] = _node_states(tree, levels, delta[active])
    ll[active], pi[active] = log_likelihoods(_state_counts(tree, nodes, state[active], K))
    for _ in range(max_rounds):
        if not len(active):
            break
        d, st = delta[active], state[active]
        r = len(active)
        runs = np.arange(r)[:, None]
        # L[c, s] of each run as (s, run, node), so that each state's table is contiguous
        log_pi = np.log(np.maximum(pi[active], LOG_FLOOR)).transpose(1, 0, 2, 3)  # (K, r, O, A)
        moves = d.transpose(1, 0, 2, 3)
        below = np.zeros((K, r, tree.n_nodes))
        for lv, (parents, place) in zip(reversed(levels), reversed(into)):
            o, a = obs[lv], act[lv]
            step = w[lv] * log_pi[:, :, o, a] + np.take_along_axis(below[:, :, lv], moves[:, :, o, a], axis=0)
            # the parents' entries are still zero: summed from zero in row order, as np.add.at would
            if place is None:  # a parent per node
                below[:, :, parents] = step
            else:
                cell = (np.arange(K * r)[:, None] * len(parents) + place).ravel()
                below[:, :, parents] = np.bincount(cell, weights=step.ravel(),
                                                   minlength=K * r * len(parents)).reshape(K, r, len(parents))
        # gain[run, s, o, a, s']: L[c, s'] summed over the nodes c that (s, o, a) leads to, in node order
        n_cells = r * K * n_obs * n_act
        cell = ((runs * K + st[:, parent[nodes]]) * n_obs + obs[nodes]) * n_act + act[nodes]  # (r, n)
        if in_order:  # the nodes are 1 .. n - 1: the root's row goes to a cell past the end
            cell = np.concatenate([np.full((r, 1), n_cells), cell], axis=1).ravel()
            rows = [below[k].ravel() for k in states]
        else:
            cell = cell.ravel()
            rows = [below[k][:, nodes].ravel() for k in states]
        gain = np.stack([np.bincount(cell, weights=row, minlength=n_cells + 1)[:n_cells] for row in rows], axis=1)
        gain = gain.reshape(r, K, n_obs, n_act, K)
        current = np.take_along_axis(gain, d[..., None], axis=4)[..., 0]
        best = gain.argmax(axis=4)
        top = gain.max(axis=4)
        better = top > current + 1e-9
        moving = better.reshape(r, -1).any(axis=1)
        trial = np.where(better, best, d)
        trial_state = _node_states(tree, levels, trial)
        new_ll, new_pi = log_likelihoods(_state_counts(tree, nodes, trial_state, K))
        worse = moving & (new_ll <= ll[active] + 1e-9)  # the changes interact: the single best one alone
        for i in np.flatnonzero(worse):
            cell_i = np.unravel_index(np.argmax(np.where(better[i], top[i] - current[i], -np.inf)), better[i].shape)
            trial[i] = d[i]
            trial[i][cell_i] = best[i][cell_i]
        if worse.any():
            again = np.flatnonzero(worse)
            trial_state[again] = _node_states(tree, levels, trial[again])
            new_ll[again], new_pi[again] = log_likelihoods(_state_counts(tree, nodes, trial_state[again], K))
        gained = moving & (new_ll > ll[active] + 1e-9)
        keep = active[gained]
        delta[keep], state[keep], ll[keep], pi[keep] = trial[gained], trial_state[gained], new_ll[gained], new_pi[gained]
        active = _first_of_each(delta, keep, same_as)
    out = []
    for i in range(R):
        out.append(out[same_as[i]] if same_as[i] < i else _drop_unreached(tree, nodes, delta[i], state[i], pi[i], pooled))
    return out


def _first_of_each(delta: np.ndarray, runs: np.ndarray, same_as: np.ndarray) -> np.ndarray:
    """Of ``runs`` (ascending), those whose moves no earlier one of them has; each other run is
    marked in ``same_as`` as following the first with its moves (an earlier index)."""
    if len(runs) < 2:
        return runs
    _, first, which = np.unique(delta[runs].reshape(len(runs), -1), axis=0, return_index=True, return_inverse=True)
    same_as[runs] = runs[first[which.ravel()]]
    return runs[np.sort(first)]


def _drop_unreached(tree: PrefixTree, nodes: np.ndarray, delta: np.ndarray, state: np.ndarray,
                    pi: np.ndarray, pooled: np.ndarray) -> StateMachine:
    """The machine of moves ``delta`` (its states at the nodes ``state``, its actions ``pi``)
    without the states no node reaches: moves into one stay where they are."""
    K = len(delta)
    used = np.unique(np.concatenate([[0], state]))
    if len(used) == K:
        return StateMachine(pi, delta)
    index = np.full(K, -1)
    index[used] = np.arange(len(used))
    delta = delta[used]
    stranded = index[delta] < 0
    delta = np.where(stranded, np.arange(len(used))[:, None, None], index[delta])
    state = index[state]
    return StateMachine(_machine_pi(_state_counts(tree, nodes, state[None], len(used))[0], pooled), delta)


def _canonical(delta: np.ndarray) -> np.ndarray:
    """The moves with the states renumbered in the order a breadth-first walk from state 0 first
    reaches them, the moves of each state taken in (o, a) order: one form for the machines that
    differ only in their states' names (states the walk does not reach follow, in their order)."""
    K = len(delta)
    order, seen = [0], {0}
    for s in order:
        for t in delta[s].ravel().tolist():
            if t not in seen:
                seen.add(t)
                order.append(t)
    order += [s for s in range(K) if s not in seen]
    new = np.empty(K, dtype=np.int64)
    new[order] = np.arange(K)
    return new[delta[order]]


def grow(tree: PrefixTree, machines: list[StateMachine], n_splits: int, width: int,
         rng: np.random.Generator) -> list[StateMachine]:
    """The ``width`` most likely machines of one state more than ``machines`` (all of one size)
    found by splitting one of their states: for each state s of each machine, ``n_splits`` times,
    a copy of s takes its moves, each move into s is sent to the copy with probability one half,
    and the transitions are refined (:func:`refine_many`). Splits that lose a state are left
    out, and the same machine found twice (up to its states' names) counts once; the most likely
    first, on ``tree``'s episodes."""
    deltas = []
    for machine in machines:
        K = machine.n_states
        for s in range(K):
            for _ in range(n_splits):
                delta = np.concatenate([machine.delta, machine.delta[s:s + 1]])
                delta[(delta == s) & (rng.random(delta.shape) < 0.5)] = K
                deltas.append(delta)
    if not deltas:
        return []
    size = machines[0].n_states + 1
    found = {}
    for grown in refine_many(tree, np.stack(deltas)):
        if grown.n_states == size:
            found.setdefault(_canonical(grown.delta).tobytes(), grown)
    ranked = sorted(found.values(), key=lambda m: -machine_log_likelihood(tree, m))
    return ranked[:width]


def grown_machines(tree: PrefixTree, n_states: int, n_splits: int = SPLITS_PER_STATE,
                   width: int = GROWN_WIDTH, seed: int = 0) -> list[StateMachine]:
    """Machines of ``n_states`` states grown from one state on ``tree``'s episodes, a state at a
    time: at each size the ``width`` most likely (most likely first) of ``n_splits`` random splits
    of each state of the machines kept one state smaller (:func:`grow`, each size its own seed; a
    beam search). Empty where no split keeps every state. Kept with the tree, so the sizes share
    their smaller machines.

    Why: the transitions of a machine are a discrete search, and hard EM
    (:func:`refine_transitions`) from random starts, or from EM's mode controller made
    deterministic, stops in local optima. On second-right-flip at 3000 steps a hundred random
    starts never reached the likelihood of the teacher's own machine (refined), nor the best of
    sixty runs of EM; a split keeps what the smaller machine found (docs/ppr.md, "Machines grown
    by splitting states")."""
    if n_states == 1:
        n_obs, n_act = tree.n_observations, tree.n_actions
        return [StateMachine(np.zeros((1, n_obs, n_act)), np.zeros((1, n_obs, n_act), dtype=np.int64))]

    def build(t: PrefixTree):
        smaller = grown_machines(t, n_states - 1, n_splits, width, seed)
        return grow(t, smaller, n_splits, width, np.random.default_rng([seed, n_states])) if smaller else []

    return tree.derived(f"grown_machines {n_states} {n_splits} {width} {seed}", build)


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
