"""The known-structure estimator: a reactive policy learned by counting actions per observation.

It is what one would fit knowing that the teacher is reactive (its action depends on the current
observation only), so on the obstacle task it is the statistical limit no learner can beat; the
experiments draw it as the "oracle" curve. Unseen observations predict the uniform distribution.
"""

from __future__ import annotations

import numpy as np

from learning.episodes import EpisodeSet, check_episode_set
from learning.fileio import header
from learning.policy import PolicyModel
from learning.probability import normalise_rows


class ReactivePolicy(PolicyModel):
    """Pr(a | h, o) = table[o]: no memory."""

    def __init__(self, observations: list[str], actions: list[str], table):
        self.observations = list(observations)
        self.actions = list(actions)
        self.table = np.asarray(table, dtype=float)

    def reset(self) -> None:
        pass

    def predict(self, observation: int) -> np.ndarray:
        return self.table[observation]

    def update(self, observation: int, action: int) -> None:
        pass

    def predict_episode(self, episode: np.ndarray) -> np.ndarray:
        return self.table[np.asarray(episode, dtype=np.int64).reshape(-1, 2)[:, 0]]

    def to_json(self) -> dict:
        # a reactive policy is an FSC whose state is the observation
        n_o, n_a = self.table.shape
        eta = np.zeros((n_o, n_a, n_o, n_o))
        eta[:, :, np.arange(n_o), np.arange(n_o)] = 1.0
        return {**header("fsc-model", 1, self.observations, self.actions), "initial": np.eye(n_o).tolist(),
                "psi": self.table.tolist(), "eta": eta.tolist()}


class ActionCounts:
    """Estimator: ``fit(data)`` counts actions per observation (add ``smoothing`` to each count)."""

    def __init__(self, smoothing: float = 0.0):
        self.smoothing = smoothing

    def fit(self, data: EpisodeSet) -> ActionCounts:
        check_episode_set(data)
        steps = data.steps()
        counts = np.zeros((data.n_observations, data.n_actions))
        np.add.at(counts, (steps[:, 0], steps[:, 1]), 1.0)
        counts += self.smoothing
        table = normalise_rows(counts)
        self.counts_ = counts
        self.model_ = ReactivePolicy(data.observations, data.actions, table)
        return self
