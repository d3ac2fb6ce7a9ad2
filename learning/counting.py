"""Trial and Success counts over the prefixes of episodes (paper section 5.2), as a prefix tree.

A *node* is a history h, a sequence of (o, a) steps from a reset point; node 0 is the empty
history. ``count[h]`` is Success[h], the number of episodes that start with h. An *observation
node* is a pair (h, o); its ``trials`` is sum_a Success[h o a], the number of episodes that start
with h and then perceive o (the Trial count of paper section 5.2). The bias-corrected estimator
of a test t = o1 a1 ... ok ak after h is the product, over the steps of t, of the conditional
frequencies ``cond[c] = Success[c] / Trial[c without its last action]`` along the path from h:

    P(t | h) = P(h t | empty) / P(h | empty) = prod_i Success[h t_1..t_i] / Trial[h t_1..t_(i-1) o_i]

The tree is built one depth at a time with numpy: a prefix's id at depth d is the rank of
``parent_id * size + symbol`` among the keys of depth d (``np.unique``), so no Python loop runs
over steps and no dense (|O||A|)^k table is ever made.

The same structure holds an *exact* policy (``PrefixTree.from_policy``): then ``cond`` are the true
Pr(a | h, o), the trials are weights of one, and there is no sampling noise. The policy matrix,
discovery and parameters (:mod:`learning.policy_matrix`, :mod:`learning.ppr_discovery`,
:mod:`learning.ppr_parameters`) work on either, which is how the tests check them against an
analytically known teacher.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from learning.episodes import EpisodeSet
from learning.probability import normalise_rows

#: Prior weight of the pooled Pr(a | o) in the smoothed frequencies used for variances only.
PRIOR_WEIGHT = 1.0


@dataclass
class PrefixTree:
    """Prefixes of episodes with their counts (or an exact policy on a complete tree).

    Node arrays (length M, node 0 the empty history): ``parent``, ``obs``, ``act``, ``depth``,
    ``count``, ``onode`` (the observation node (parent, obs)), ``cond`` (estimated
    Pr(act | parent history, obs)) and ``cond_var`` (its sampling variance).
    Observation-node arrays (length P): ``on_node`` (the history), ``on_obs``, ``trials``.
    ``pooled[o, a]`` is the frequency of a after o over all steps.
    """

    n_observations: int
    n_actions: int
    parent: np.ndarray
    obs: np.ndarray
    act: np.ndarray
    depth: np.ndarray
    count: np.ndarray
    onode: np.ndarray
    cond: np.ndarray
    cond_var: np.ndarray
    on_node: np.ndarray
    on_obs: np.ndarray
    trials: np.ndarray
    pooled: np.ndarray
    exact: bool = False
    n_steps: int = 0

    def __post_init__(self) -> None:
        # Sorted keys (observation node, action) -> child node, for vectorised look-ups.
        keys = self.onode[1:] * self.n_actions + self.act[1:]
        order = np.argsort(keys, kind="stable")
        self._child_keys = keys[order]
        self._child_ids = order + 1
        self._child_table = None
        self._on_keys = None
        self._by_node = None

    @property
    def n_nodes(self) -> int:
        return len(self.parent)

    @property
    def n_onodes(self) -> int:
        return len(self.on_node)

    def children(self, onodes: np.ndarray, action: int | np.ndarray) -> np.ndarray:
        """The node ``h o a`` for observation nodes ``(h, o)``, or -1 where it never occurred."""
        keys = np.asarray(onodes, dtype=np.int64) * self.n_actions + action
        if not len(self._child_keys):
            return np.full(keys.shape, -1, dtype=np.int64)
        pos = np.minimum(np.searchsorted(self._child_keys, keys), len(self._child_keys) - 1)
        return np.where(self._child_keys[pos] == keys, self._child_ids[pos], -1)

    def onode_of(self, nodes: np.ndarray, observation: int) -> np.ndarray:
        """The observation node ``(h, o)`` for histories ``nodes``, or -1 where o never followed."""
        if getattr(self, "_on_keys", None) is None:
            keys = self.on_node * self.n_observations + self.on_obs
            order = np.argsort(keys, kind="stable")
            self._on_keys, self._on_ids = keys[order], order
        keys = np.asarray(nodes, dtype=np.int64) * self.n_observations + observation
        if not len(self._on_keys):
            return np.full(keys.shape, -1, dtype=np.int64)
        pos = np.minimum(np.searchsorted(self._on_keys, keys), len(self._on_keys) - 1)
        return np.where(self._on_keys[pos] == keys, self._on_ids[pos], -1)

    def onodes_by_node(self) -> tuple[np.ndarray, np.ndarray]:
        """Observation nodes sorted by history node, and ``bounds`` such that those of node h
        are ``order[bounds[h]: bounds[h + 1]]`` (cached)."""
        if getattr(self, "_by_node", None) is None:
            order = np.argsort(self.on_node, kind="stable")
            bounds = np.searchsorted(self.on_node[order], np.arange(self.n_nodes + 1))
            self._by_node = (order, bounds)
        return self._by_node

    def derived(self, key: str, build):
        """A table derived from the tree alone (a filter's level tables, a likelihood's), built
        by ``build(tree)`` on the first call with ``key`` and kept with the tree."""
        cache = self.__dict__.setdefault("_derived", {})
        if key not in cache:
            cache[key] = build(self)
        return cache[key]

    def child_table(self) -> np.ndarray:
        """``(P, |A|)``: the child ``h o a`` of every observation node, -1 where none (cached)."""
        if getattr(self, "_child_table", None) is None:
            every = np.arange(self.n_onodes, dtype=np.int64)
            self._child_table = np.stack(
                [self.children(every, a) for a in range(self.n_actions)], axis=1
            ).reshape(self.n_onodes, self.n_actions)
        return self._child_table

    def history(self, node: int) -> list[tuple[int, int]]:
        """The steps (o, a) of a node's history, from the reset point."""
        steps = []
        while node != 0:
            steps.append((int(self.obs[node]), int(self.act[node])))
            node = int(self.parent[node])
        return steps[::-1]

    # -- builders ---------------------------------------------------------------------------

    @classmethod
    def from_episodes(cls, data: EpisodeSet, max_depth: int | None = None) -> PrefixTree:
        """Count every prefix of every episode, up to ``max_depth`` steps, in one pass."""
        n_obs, n_act = data.n_observations, data.n_actions
        lengths = np.array([len(e) for e in data.episodes], dtype=np.int64)
        steps = np.concatenate([e for e in data.episodes]) if len(lengths) else np.zeros((0, 2), np.int64)
        steps = steps.astype(np.int64, copy=False)
        starts = np.concatenate([[0], np.cumsum(lengths)[:-1]]) if len(lengths) else lengths
        deepest = int(lengths.max()) if len(lengths) else 0
        if max_depth is not None:
            deepest = min(deepest, int(max_depth))

        parent, obs, act, depth, count, onode = [np.zeros(1, np.int64) for _ in range(6)]
        count[0] = len(lengths)
        parent[0] = -1
        on_node, on_obs, trials = [np.zeros(0, np.int64) for _ in range(3)]
        parents, obss, acts, depths, counts, onodes = [parent], [obs], [act], [depth], [count], [onode]
        on_nodes, on_obss, trialss = [], [], []
        n_nodes, n_onodes = 1, 0
        # Episodes still running at depth d (sorted by length, longest first, so they are a prefix).
        by_length = np.argsort(-lengths, kind="stable")
        current = np.zeros(len(lengths), dtype=np.int64)  # node of each running episode
        sorted_lengths = lengths[by_length]
        for d in range(1, deepest + 1):
            alive = int(np.searchsorted(-sorted_lengths, -d, side="right"))
            eps = by_length[:alive]
            o = steps[starts[eps] + d - 1, 0]
            a = steps[starts[eps] + d - 1, 1]
            cur = current[:alive]
            # Observation nodes (h, o) of this depth.
            on_keys, on_inv, on_cnt = np.unique(cur * n_obs + o, return_inverse=True, return_counts=True)
            on_inv = on_inv.reshape(-1)
            on_nodes.append(on_keys // n_obs)
            on_obss.append(on_keys % n_obs)
            trialss.append(on_cnt.astype(np.int64))
            on_ids = on_inv + n_onodes
            # History nodes h o a of this depth.
            keys, inv, cnt = np.unique(on_ids * n_act + a, return_inverse=True, return_counts=True)
            inv = inv.reshape(-1)
            k_on = keys // n_act
            parents.append(on_nodes[-1][k_on - n_onodes])
            obss.append(on_obss[-1][k_on - n_onodes])
            acts.append(keys % n_act)
            depths.append(np.full(len(keys), d, dtype=np.int64))
            counts.append(cnt.astype(np.int64))
            onodes.append(k_on)
            new_current = inv + n_nodes
            current[:alive] = new_current  # `current` follows the `by_length` order
            n_nodes += len(keys)
            n_onodes += len(on_keys)
        parent = np.concatenate(parents)
        obs = np.concatenate(obss)
        act = np.concatenate(acts)
        depth = np.concatenate(depths)
        count = np.concatenate(counts)
        onode = np.concatenate(onodes)
        if on_nodes:
            on_node = np.concatenate(on_nodes)
            on_obs = np.concatenate(on_obss)
            trials = np.concatenate(trialss)
        pooled_s = np.zeros((n_obs, n_act))
        np.add.at(pooled_s, (obs[1:], act[1:]), count[1:])
        pooled = normalise_rows(pooled_s)
        tr = trials[onode[1:]].astype(np.float64)
        cond = np.ones(n_nodes)
        cond[1:] = count[1:] / tr
        # Variance of a conditional frequency, smoothed toward the pooled Pr(a | o) so that a
        # frequency of 0 or 1 from a single trial is not taken as certain.
        smooth = (count[1:] + PRIOR_WEIGHT * pooled[obs[1:], act[1:]]) / (tr + PRIOR_WEIGHT)
        cond_var = np.zeros(n_nodes)
        cond_var[1:] = smooth * (1.0 - smooth) / tr
        return cls(n_obs, n_act, parent, obs, act, depth, count, onode, cond, cond_var,
                   on_node, on_obs, trials, pooled, exact=False, n_steps=int(lengths.sum()))

    @classmethod
    def from_policy(
        cls, n_observations: int, n_actions: int, depth: int,
        action_probs: Callable[[Sequence[tuple[int, int]]], np.ndarray],
    ) -> PrefixTree:
        """The complete tree of an exactly known policy, to ``depth`` steps.

        ``action_probs(history)`` returns the ``(|O|, |A|)`` table Pr(a | history, o). Every
        observation node gets weight 1; children with probability 0 are left out (they are the
        known zeros of the policy matrix, as unseen actions are for counts).
        """
        parent, obs, act, dep, cond, onode = [0], [0], [0], [0], [1.0], [0]
        on_node, on_obs = [], []
        frontier = [(0, ())]
        for d in range(1, depth + 1):
            nxt = []
            for node, hist in frontier:
                table = np.asarray(action_probs(hist), dtype=np.float64)
                for o in range(n_observations):
                    on_node.append(node)
                    on_obs.append(o)
                    on_id = len(on_node) - 1
                    for a in range(n_actions):
                        if table[o, a] <= 0.0:
                            continue
                        parent.append(node)
                        obs.append(o)
                        act.append(a)
                        dep.append(d)
                        cond.append(float(table[o, a]))
                        onode.append(on_id)
                        nxt.append((len(parent) - 1, hist + ((o, a),)))
            frontier = nxt
        n = len(parent)
        arr = lambda x: np.array(x, dtype=np.int64)  # noqa: E731
        parent_a = arr(parent)
        parent_a[0] = -1
        return cls(
            n_observations, n_actions, parent_a, arr(obs), arr(act), arr(dep), np.ones(n, np.int64),
            arr(onode), np.array(cond), np.zeros(n), arr(on_node), arr(on_obs),
            np.ones(len(on_node), np.int64), np.full((n_observations, n_actions), 1.0 / n_actions),
            exact=True,
        )
