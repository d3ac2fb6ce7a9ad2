"""Anomaly detection (docs/spec.md section 6, the paper's eq. 1 on two states).

A two-state belief over {normal, abnormal}: the behaviour switches with probability ``rho`` per
step, and each state's likelihood of the action taken is its own policy model's prediction. Both
models follow the whole history (each resets at the reset points of the stream); the belief does
not reset.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from learning.errors import UserInputError
from learning.policy import PolicyModel

NORMAL, ABNORMAL = 0, 1


class BehaviourFilter:
    """Streaming: ``step(o, a)`` returns the belief ``[Pr(normal), Pr(abnormal)]`` after the step."""

    def __init__(self, normal: PolicyModel, abnormal: PolicyModel, rho: float = 0.02,
                 prior: Sequence[float] = (0.5, 0.5), likelihood_floor: float = 1e-6):
        if not 0.0 <= rho <= 1.0:
            raise UserInputError(f"rho must be in [0, 1], got {rho}")
        self.models = (normal, abnormal)
        self.rho = float(rho)
        self.prior = np.asarray(prior, dtype=float)
        # a model that gives an action probability 0 would make its state impossible for good;
        # flooring keeps one surprising step from being final evidence
        self.likelihood_floor = likelihood_floor
        self.switch = np.array([[1 - rho, rho], [rho, 1 - rho]])
        self.reset()

    def reset(self) -> None:
        """Back to the prior belief, both models at a reset point."""
        self.belief = self.prior.copy()
        self._started = False
        self.reset_models()

    def reset_models(self) -> None:
        """A reset point of the stream: the policy models restart, the belief goes on."""
        for m in self.models:
            m.reset()

    def step(self, observation: int, action: int) -> np.ndarray:
        likelihood = np.array([max(float(m.predict(observation)[action]), self.likelihood_floor)
                               for m in self.models])
        for m in self.models:
            m.update(observation, action)
        prior = self.belief @ self.switch if self._started else self.belief
        self._started = True
        posterior = prior * likelihood
        self.belief = posterior / posterior.sum()
        return self.belief.copy()

    def run(self, episodes: Sequence[np.ndarray]) -> np.ndarray:
        """Beliefs after every step of a stream cut into ``episodes``, ``(L, 2)``, from the prior."""
        self.reset()
        out = []
        for episode in episodes:
            self.reset_models()
            for o, a in np.asarray(episode, dtype=np.int64).reshape(-1, 2):
                out.append(self.step(int(o), int(a)))
        return np.array(out).reshape(-1, 2)


def alarms(beliefs: np.ndarray) -> list[int]:
    """Steps where Pr(abnormal) first exceeds 1/2 (each crossing from at most 1/2)."""
    above = np.asarray(beliefs)[:, ABNORMAL] > 0.5
    return [i for i in range(len(above)) if above[i] and (i == 0 or not above[i - 1])]


def detection_delay(beliefs: np.ndarray, onset: int) -> int | None:
    """First step >= ``onset`` where Pr(abnormal) > 1/2, minus ``onset``; None if never."""
    hits = np.nonzero(np.asarray(beliefs)[onset:, ABNORMAL] > 0.5)[0]
    return int(hits[0]) if len(hits) else None


def classify(beliefs: np.ndarray) -> int:
    """The scenario's class from the final belief (ties count as normal)."""
    return ABNORMAL if beliefs[-1, ABNORMAL] > 0.5 else NORMAL
