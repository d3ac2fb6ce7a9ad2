"""Fit a controller on the observations that occur, then give it back in the full vocabulary.

Pathfinding episodes live in a vocabulary of 272 observation ids of which one segment sees about
ten; Baum-Welch's transition table is K x |A| x |O| x K, so it is fitted on the ids that occur plus
one "unseen" id, and the unseen id's rows are copied to every id the data never showed. The model
is the same one EM would find on the full vocabulary (the rows of ids with no data get no mass
either way), at a fraction of the cost.
"""

from __future__ import annotations

import numpy as np

from learning.episodes import EpisodeSet
from learning.fsc import FSCModel

UNSEEN = "<unseen>"


def compact(data: EpisodeSet) -> tuple[EpisodeSet, np.ndarray]:
    """The episodes over the used ids (then one unseen id), and the map full id -> compact id."""
    used, mapping, episodes = data.compact_observations()
    names = [data.observations[i] for i in used] + [UNSEEN]
    return EpisodeSet(names, data.actions, episodes, dict(data.meta)), mapping


def fit_fsc_compact(learner, data: EpisodeSet) -> FSCModel:
    """``learner.fit`` on the compact episodes; the controller in ``data``'s vocabulary."""
    small, mapping = compact(data)
    model = learner.fit(small).model_
    return FSCModel(data.observations, data.actions, model.initial[mapping], model.psi, model.eta[:, :, mapping, :])


def fit_fsc_seen(learner, data: EpisodeSet) -> FSCModel:
    """``learner.fit`` on the episodes over the ids that occur, with no unseen id; the controller
    in ``data``'s vocabulary, where an id the data never show gets uniform rows (what the unseen
    id's rows are when no step has it). For a learner whose states grow with the observations it
    is fitted on (the mode controller has K states per observation: an unseen id would add K
    states that no step reaches, and EM's work grows with the square of the states)."""
    if len(np.unique(data.steps()[:, 0])) == data.n_observations:
        return learner.fit(data).model_  # every id occurs: nothing to compact
    small, used = data.over_seen_observations()
    model = learner.fit(small).model_
    seen = np.zeros(data.n_observations, bool)
    seen[used] = True
    at = np.zeros(data.n_observations, np.int64)
    at[used] = np.arange(len(used))
    uniform = 1.0 / model.n_states
    initial = np.where(seen[:, None], model.initial[at], uniform)
    eta = np.where(seen[None, None, :, None], model.eta[:, :, at, :], uniform)
    return FSCModel(data.observations, data.actions, initial, model.psi, eta)
