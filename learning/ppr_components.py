"""Episodes whose observations never meet: learned apart, written as one block-diagonal PPR
(beyond the paper; the default learner's first step, docs/ppr.md "Groups of episodes").

Two episodes are in one group when they share an observation id, directly or through other
episodes (the connected components of the episode-observation graph). An episode's first
observation then tells its group, so the counts of one group say nothing about another's
policy: one PPR per group loses nothing, and each group gets its own choices (number of core
tests, the held-out candidates, their budgets) instead of choices dominated by the largest.
The pathfinding route is the case in point: segments A..E see ``neighbors``, E -> F
``heading-ahead``.

The PPR of the groups (:func:`block_diagonal`) keeps the empty test as its first core test and
each group's other core tests in a block of their own. An observation of group k reads and
writes only group k's block: from the first step on the state is that group's own state (the
other blocks are 0), so eq. 4 and eq. 5 give exactly each group's model. An observation no
group shows takes the parameters of the group with the most steps (its own estimate for unseen
observations): the state moves into that group's block.
"""

from __future__ import annotations

import numpy as np

from learning.episodes import EpisodeSet
from learning.ppr import PPRModel


def observation_groups(data: EpisodeSet) -> list[list[int]]:
    """The indices of the episodes of each group (episodes linked by a shared observation id),
    groups in the order of their first episode; episodes without steps join the first group."""
    lengths = np.array([len(e) for e in data.episodes], dtype=np.int64)
    ids = data.steps()[:, 0]
    full = np.flatnonzero(lengths)
    first = ids[(np.cumsum(lengths) - lengths)[full]]  # each non-empty episode's first observation
    # an episode links every observation it shows to its first: the distinct links are few, so
    # the union-find runs over them, not over every step (10^6 steps: 1.8 s one episode at a time)
    n_obs = data.n_observations
    links = np.unique(np.repeat(first, lengths[full]) * n_obs + ids)
    parent = np.arange(n_obs)

    def root(o: int) -> int:
        while parent[o] != o:
            parent[o] = parent[parent[o]]
            o = int(parent[o])
        return o

    for a, b in zip((links // n_obs).tolist(), (links % n_obs).tolist()):
        ra, rb = root(a), root(b)
        if ra != rb:
            parent[max(ra, rb)] = min(ra, rb)
    roots = np.array([root(o) for o in range(n_obs)], dtype=np.int64)[first]
    _, order = np.unique(roots, return_index=True)
    out = [full[roots == roots[i]].tolist() for i in sorted(order)] or [[]]
    out[0] = sorted(out[0] + np.flatnonzero(lengths == 0).tolist())
    return out


def block_diagonal(models: list[PPRModel], groups: list[EpisodeSet]) -> PPRModel:
    """One PPR of the groups' PPRs (``models[k]`` learned on ``groups[k]``, all over one
    vocabulary): core tests ``[[]]`` then each model's others, block by block."""
    first = models[0]
    n_obs, n_act = len(first.observations), len(first.actions)
    sizes = [m.n_core_tests - 1 for m in models]
    n = 1 + sum(sizes)
    starts = np.concatenate([[1], 1 + np.cumsum(sizes)[:-1]]).astype(int)
    idx = [np.concatenate([[0], np.arange(s, s + k)]) for s, k in zip(starts, sizes)]
    owner = np.full(n_obs, int(np.argmax([g.n_steps for g in groups])))
    for k, g in enumerate(groups):
        owner[np.unique(g.steps()[:, 0])] = k
    initial = np.zeros(n)
    initial[0] = 1.0
    m_oaq = np.zeros((n_obs, n_act, n, n))
    for k, m in enumerate(models):
        initial[idx[k][1:]] = m.initial[1:]
        obs = np.flatnonzero(owner == k)
        m_oaq[np.ix_(obs, np.arange(n_act), idx[k], idx[k])] = m.m_oaq[obs]
    tests = [[]] + [t for m in models for t in m.core_tests[1:]]
    return PPRModel(first.observations, first.actions, tests, initial, m_oaq[:, :, 0].copy(), m_oaq, copy=False)
