"""The interface every policy model shares (PPR, FSC, and the teachers written as FSCs).

A policy model is a filter over the history of one episode: ``reset()`` at a reset point,
``predict(o)`` gives Pr(a | h, o) for the observation just perceived, and ``update(o, a)`` adds the
step to the history. Everything else (likelihoods, whole-episode predictions, sampling) is built on
those three here, once.
"""

from __future__ import annotations

import os
from abc import ABC, abstractmethod
from collections.abc import Iterable

import numpy as np

from learning.fileio import write_json
from learning.probability import draw


class PolicyModel(ABC):
    """Pr(action | history, observation) for a policy over ids ``0..n-1``."""

    observations: list[str]
    actions: list[str]

    @property
    def n_observations(self) -> int:
        return len(self.observations)

    @property
    def n_actions(self) -> int:
        return len(self.actions)

    @abstractmethod
    def reset(self) -> None:
        """Go back to the state of the empty history (a reset point)."""

    @abstractmethod
    def predict(self, observation: int) -> np.ndarray:
        """Pr(a | h, o) over the actions: non-negative, summing to 1."""

    @abstractmethod
    def update(self, observation: int, action: int) -> None:
        """Append the step (o, a) to the history."""

    @abstractmethod
    def to_json(self) -> dict:
        """The model as its JSON file's object (``ppr-model`` or ``fsc-model``, docs/spec.md section 4)."""

    def save(self, path: str | os.PathLike) -> None:
        """Write the model's JSON file atomically."""
        write_json(path, self.to_json())

    def sample(self, observation: int, rng: np.random.Generator) -> int:
        """Draw an action for ``observation`` (the caller then calls :meth:`update`)."""
        return draw(self.predict(observation), rng.random())

    def predict_episode(self, episode: np.ndarray) -> np.ndarray:
        """Predictions ``(n, |A|)`` along one episode, from a reset."""
        episode = np.asarray(episode, dtype=np.int64).reshape(-1, 2)
        out = np.empty((len(episode), self.n_actions))
        self.reset()
        for i, (o, a) in enumerate(episode):
            out[i] = self.predict(int(o))
            self.update(int(o), int(a))
        return out

    def predict_episodes(self, episodes: Iterable[np.ndarray]) -> list[np.ndarray]:
        """:meth:`predict_episode` of each episode, each from a reset (a model may run them all at
        once: :class:`~learning.ppr.PPRModel` does)."""
        return [self.predict_episode(e) for e in episodes]

    def log_likelihood(self, episodes: Iterable[np.ndarray], floor: float = 1e-300) -> float:
        """Sum over episodes and steps of log Pr(a_i | h_i, o_i); each episode starts at a reset.

        Probabilities are floored at ``floor`` so that an impossible action gives a large but
        finite penalty rather than ``-inf``.
        """
        episodes = [np.asarray(e, dtype=np.int64).reshape(-1, 2) for e in episodes]
        episodes = [e for e in episodes if len(e)]
        total = 0.0
        for episode, p in zip(episodes, self.predict_episodes(episodes)):
            total += float(np.log(np.maximum(p[np.arange(len(episode)), episode[:, 1]], floor)).sum())
        return total
