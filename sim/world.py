"""The ideal grid world (docs/spec.md sections 1 and 2) as exact, precomputed tables.

A state is ``(x, y, heading)``; its index is ``8 * cell_index + heading`` with cells in the order
of :meth:`GridMap.free_cells`. Everything a rollout, a filter or a test needs is a table lookup:
``next_state[s, a]`` (the outcome of a successful action), ``observations[model][s]``.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np
from scipy import sparse

from sim.core import ACTION_NAMES, HEADING_NAMES, HEADING_STEPS, N_ACTIONS, N_HEADINGS, Action, turn
from sim.maps import GridMap, load_map

OBSERVATION_MODELS = ("obstacle", "neighbors", "heading-ahead")
OBSERVATION_SIZES = {"obstacle": 3, "neighbors": 256, "heading-ahead": 16}
OBSTACLE_NAMES = ["clear", "near", "ahead"]


def observation_names(model: str) -> list[str]:
    """Names of the ids of an observation model, as written in episode files."""
    if model == "obstacle":
        return list(OBSTACLE_NAMES)
    if model == "neighbors":
        return [
            "walls:" + ("+".join(n for k, n in enumerate(HEADING_NAMES) if i >> k & 1) or "none")
            for i in range(256)
        ]
    if model == "heading-ahead":
        return [f"{HEADING_NAMES[i // 2]}-{'ahead' if i % 2 else 'clear'}" for i in range(16)]
    raise ValueError(f"unknown observation model {model!r}; choose from {', '.join(OBSERVATION_MODELS)}")


def check_observation_model(model: str) -> str:
    if model not in OBSERVATION_MODELS:
        raise ValueError(f"unknown observation model {model!r}; choose from {', '.join(OBSERVATION_MODELS)}")
    return model


class GridWorld:
    """The grid world of a map: states, dynamics, observations, exact model."""

    def __init__(self, grid_map: GridMap | None = None, success_prob: float = 0.9):
        if not 0.0 <= success_prob <= 1.0:
            raise ValueError(f"success_prob must be in [0, 1], got {success_prob}")
        self.map = grid_map if grid_map is not None else load_map()
        self.success_prob = float(success_prob)
        self.cells = self.map.free_cells()
        self.cell_index = {c: i for i, c in enumerate(self.cells)}
        self.n_states = N_HEADINGS * len(self.cells)
        self.n_actions = N_ACTIONS
        self.action_names = list(ACTION_NAMES)
        self._build()

    # ------------------------------------------------------------------ states
    def state_index(self, x: int, y: int, heading: int) -> int:
        cell = self.cell_index.get((int(x), int(y)))
        if cell is None or not 0 <= heading < N_HEADINGS:
            raise ValueError(f"({x}, {y}, {heading}) is not a free cell with a heading 0..7")
        return N_HEADINGS * cell + int(heading)

    def state_tuple(self, s: int) -> tuple[int, int, int]:
        x, y = self.cells[s // N_HEADINGS]
        return x, y, s % N_HEADINGS

    def _build(self) -> None:
        n = self.n_states
        xs = np.repeat([c[0] for c in self.cells], N_HEADINGS)
        ys = np.repeat([c[1] for c in self.cells], N_HEADINGS)
        ks = np.tile(np.arange(N_HEADINGS), len(self.cells))
        self.xs, self.ys, self.headings = xs, ys, ks
        blocked = np.array([self.map.forward_blocked(x, y, k) for x, y, k in zip(xs, ys, ks)])
        nxt = np.empty((n, N_ACTIONS), dtype=np.int64)
        for s in range(n):
            x, y, k = int(xs[s]), int(ys[s]), int(ks[s])
            if blocked[s]:
                nxt[s, Action.FORWARD] = s
            else:
                dx, dy = HEADING_STEPS[k]
                nxt[s, Action.FORWARD] = self.state_index(x + dx, y + dy, k)
            nxt[s, Action.LEFT] = self.state_index(x, y, turn(k, Action.LEFT))
            nxt[s, Action.RIGHT] = self.state_index(x, y, turn(k, Action.RIGHT))
        self.next_state = nxt
        self.blocked = blocked
        # near: not ahead, and forward would be blocked from the cell ahead (same heading)
        ahead_state = nxt[:, Action.FORWARD]
        near = ~blocked & blocked[ahead_state]
        obstacle = np.where(blocked, 2, np.where(near, 1, 0))
        neighbours = np.zeros(n, dtype=np.int64)
        for k, (dx, dy) in enumerate(HEADING_STEPS):
            wall = np.array([self.map.is_wall(x + dx, y + dy) for x, y in zip(xs, ys)])
            neighbours |= wall.astype(np.int64) << k
        self.observations = {
            "obstacle": obstacle.astype(np.int64),
            "neighbors": neighbours,
            "heading-ahead": (2 * ks + blocked).astype(np.int64),
        }

    # ------------------------------------------------------------------ queries
    def observe(self, s: int, model: str = "obstacle") -> int:
        return int(self.observations[model][s])

    def step_outcome(self, s: int, action: int, success: bool) -> int:
        """The next state: the action's effect when it succeeds, none otherwise."""
        return int(self.next_state[s, action]) if success else int(s)

    def sample_step(self, s: int, action: int, rng: np.random.Generator) -> int:
        return self.step_outcome(s, action, rng.random() < self.success_prob)

    @cached_property
    def transition_matrices(self) -> list[sparse.csr_matrix]:
        """``T[a]`` as sparse ``(S, S)`` matrices: T[a][s, s'] = Pr(s' | s, a)."""
        n, p = self.n_states, self.success_prob
        rows = np.arange(n)
        out = []
        for a in range(N_ACTIONS):
            m = sparse.coo_matrix((np.full(n, p), (rows, self.next_state[:, a])), shape=(n, n))
            m = m + sparse.coo_matrix((np.full(n, 1 - p), (rows, rows)), shape=(n, n))
            out.append(m.tocsr())
        return out

    def transition_tensor(self) -> np.ndarray:
        """Dense ``T[s, a, s']`` (116 MB on the default map: for small maps and tests)."""
        t = np.zeros((self.n_states, N_ACTIONS, self.n_states))
        for a, m in enumerate(self.transition_matrices):
            t[:, a, :] = m.toarray()
        return t

    def observation_names(self, model: str) -> list[str]:
        return observation_names(model)
