"""Any :class:`~learning.policy.PolicyModel` as an agent of the standard Gymnasium loop.

    agent = PolicyAgent(load_model("ppr.json"), seed=0)
    obs, info = env.reset(seed=0); agent.reset()
    for _ in range(1000):
        obs, reward, terminated, truncated, info = env.step(agent.act(obs))

``act(obs)`` predicts with eq. 5, draws the action by inverse CDF from the agent's own generator
(or takes the most likely one with ``greedy``) and updates the model with the step (eq. 4);
``reset()`` goes with the env's reset. A model learned from the obstacle protocol's 3-step
episodes should also be reset every 3 steps (``reset_every=3``), as ``drive`` does. A pathfinding
model's observation ids on E -> F are the env's ``heading-ahead`` ids plus 256 (``offset=256``).
"""

from __future__ import annotations

import numpy as np

from learning.policy import PolicyModel
from sim.teachers import draw


class PolicyAgent:
    """``act(observation) -> action`` for a policy model; ``reset()`` at the env's reset."""

    def __init__(self, model: PolicyModel, seed=None, greedy: bool = False, reset_every: int | None = None,
                 offset: int = 0):
        self.model = model
        self.greedy = greedy
        self.reset_every = reset_every
        self.offset = offset
        self.rng = np.random.default_rng(seed)
        self.reset()

    def reset(self) -> None:
        self.model.reset()
        self.steps = 0

    def act(self, observation) -> int:
        if self.reset_every and self.steps and self.steps % self.reset_every == 0:
            self.model.reset()
        o = int(observation) + self.offset
        if not 0 <= o < self.model.n_observations:
            raise ValueError(f"observation {observation!r} (+ offset {self.offset}) is not one of the model's "
                             f"{self.model.n_observations} observation ids")
        p = self.model.predict(o)
        u = self.rng.random()
        a = int(np.argmax(p)) if self.greedy else draw(p, u)
        self.model.update(o, a)
        self.steps += 1
        return a
