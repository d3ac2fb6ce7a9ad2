"""The ideal grid world (docs/spec.md sections 1 and 2) as exact, precomputed tables.

A state is ``(x, y, heading)``; its index is ``8 * cell_index + heading`` with cells in the order
of :meth:`GridMap.free_cells`. Everything a rollout, a filter or a test needs is a table lookup:
``next_state[s, a]`` (the outcome of a successful action), ``observations[model][s]``.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np
from scipy import sparse

from sim.core import ACTION_NAMES, HEADING_NAMES, HEADING_STEPS, N_ACTIONS, N_HEADINGS, Action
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
        self.n_states = N_HEADINGS * self.map.n_free
        self.n_actions = N_ACTIONS
        self.action_names = list(ACTION_NAMES)
        self._build()

    # ------------------------------------------------------------------ states
    @cached_property
    def cells(self) -> list[tuple[int, int]]:
        """The free cells in the order of state indices (:meth:`GridMap.free_cells`)."""
        return self.map.free_cells()

    @cached_property
    def cell_index(self) -> dict[tuple[int, int], int]:
        return {c: i for i, c in enumerate(self.cells)}

    def state_index(self, x: int, y: int, heading: int) -> int:
        x, y, heading = int(x), int(y), int(heading)
        inside = 0 <= x < self.map.width and 0 <= y < self.map.height
        cell = int(self._cell_id[y, x]) if inside else -1
        if cell < 0 or not 0 <= heading < N_HEADINGS:
            raise ValueError(f"({x}, {y}, {heading}) is not a free cell with a heading 0..7")
        return N_HEADINGS * cell + heading

    def state_tuple(self, s: int) -> tuple[int, int, int]:
        return int(self.xs[s]), int(self.ys[s]), int(self.headings[s])

    def _build(self) -> None:
        """Every table at once with numpy, per cell and heading (state ``8 * cell + heading``)."""
        walls = self.map.walls
        height, width = walls.shape
        cell_y, cell_x = np.nonzero(~walls)  # the order of free_cells
        n_cells = len(cell_x)
        cell_id = np.full((height + 2, width + 2), -1, dtype=np.int64)  # padded: outside is wall
        cell_id[cell_y + 1, cell_x + 1] = np.arange(n_cells)
        self._cell_id = cell_id[1:-1, 1:-1]
        n = self.n_states
        ks = np.tile(np.arange(N_HEADINGS), n_cells)
        self.xs = np.repeat(cell_x.astype(np.int64), N_HEADINGS)
        self.ys = np.repeat(cell_y.astype(np.int64), N_HEADINGS)
        self.headings = ks
        # the cell one step along each heading, and whether it is a wall: (cells, 8)
        around = np.stack([cell_id[cell_y + 1 + dy, cell_x + 1 + dx] for dx, dy in HEADING_STEPS], axis=1)
        wall = around < 0
        # GridMap.forward_blocked: the target is a wall or, diagonally, a cut corner is a wall
        # (the corners of heading k are the cells east or west (heading 0 or 4) and north or
        # south (2 or 6) of the chair)
        side_x = np.where(HEADING_STEPS[:, 0] > 0, 0, 4)
        side_y = np.where(HEADING_STEPS[:, 1] > 0, 2, 6)
        diagonal = (HEADING_STEPS[:, 0] != 0) & (HEADING_STEPS[:, 1] != 0)
        blocked = (wall | (diagonal & (wall[:, side_x] | wall[:, side_y]))).ravel()
        states = np.arange(n, dtype=np.int64)
        base = states - ks
        nxt = np.empty((n, N_ACTIONS), dtype=np.int64)
        nxt[:, Action.FORWARD] = np.where(blocked, states, N_HEADINGS * around.ravel() + ks)
        nxt[:, Action.LEFT] = base + (ks + 1) % N_HEADINGS
        nxt[:, Action.RIGHT] = base + (ks - 1) % N_HEADINGS
        self.next_state = nxt
        self.blocked = blocked
        # near: not ahead, and forward would be blocked from the cell ahead (same heading)
        near = ~blocked & blocked[nxt[:, Action.FORWARD]]
        obstacle = np.where(blocked, 2, np.where(near, 1, 0))
        neighbours = (wall.astype(np.int64) << np.arange(N_HEADINGS)).sum(axis=1)
        self.observations = {
            "obstacle": obstacle.astype(np.int64),
            "neighbors": np.repeat(neighbours, N_HEADINGS),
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
