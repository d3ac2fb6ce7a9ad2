"""The teachers of the paper's experiments (docs/spec.md section 3).

A teacher acts on the world state through its own perception: the FSC teachers see one of the
observation models and keep a controller state; the route teacher sees the exact state. Every
teacher reports its true action distribution at each step (the metrics need it).
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from learning.probability import draw
from sim.core import ACTION_NAMES, HEADING_STEPS, N_ACTIONS, Action, turn_toward
from sim.world import GridWorld, observation_names

#: Figure 2 of the paper: rows clear, near, ahead; columns forward, left, right.
OBSTACLE_NORMAL = np.array([[0.8, 0.1, 0.1], [0.1, 0.45, 0.45], [0.0, 0.5, 0.5]])
OBSTACLE_ABNORMAL = np.array([[1 / 3, 1 / 3, 1 / 3], [1 / 3, 1 / 3, 1 / 3], [0.0, 0.5, 0.5]])


def pick_state(p: np.ndarray, rng: np.random.Generator) -> int:
    """A controller's next state from the row ``p``: a deterministic row draws nothing, so
    deterministic controllers keep the random stream of the fast paths."""
    k = int(np.argmax(p))
    return k if p[k] == 1.0 else draw(p, rng.random())


class Teacher(ABC):
    """A policy acting on world states; ``start`` at each reset point."""

    @abstractmethod
    def start(self, state: int, rng: np.random.Generator) -> None: ...

    @abstractmethod
    def distribution(self, state: int) -> np.ndarray:
        """The true Pr(a) the teacher acts with now, at world state ``state``."""

    @abstractmethod
    def advance(self, action: int, next_state: int, rng: np.random.Generator) -> None:
        """Update the teacher's memory after ``action`` took the world to ``next_state``."""


class FSCTeacher(Teacher):
    """A finite-state controller over one observation model, in the ``fsc-model`` semantics:
    z_1 ~ initial[o_1], a_i ~ psi[z_i], z_{i+1} ~ eta[z_i, a_i, o_{i+1}]."""

    def __init__(self, world: GridWorld, observation_model: str, initial, psi, eta, name: str = "fsc"):
        self.world = world
        self.observation_model = observation_model
        self.initial = np.asarray(initial, dtype=float)
        self.psi = np.asarray(psi, dtype=float)
        self.eta = np.asarray(eta, dtype=float)
        self.name = name
        self._obs = world.observations[observation_model]
        self.z = 0

    def start(self, state: int, rng: np.random.Generator) -> None:
        self.z = pick_state(self.initial[self._obs[state]], rng)

    def distribution(self, state: int) -> np.ndarray:
        return self.psi[self.z]

    def advance(self, action: int, next_state: int, rng: np.random.Generator) -> None:
        self.z = pick_state(self.eta[self.z, action, self._obs[next_state]], rng)

    @property
    def n_states(self) -> int:
        return len(self.psi)

    def to_fsc_json(self) -> dict:
        """This controller as an ``fsc-model`` file (docs/spec.md section 4)."""
        return {
            "format": "fsc-model",
            "version": 1,
            "observations": observation_names(self.observation_model),
            "actions": list(ACTION_NAMES),
            "initial": self.initial.tolist(),
            "psi": self.psi.tolist(),
            "eta": self.eta.tolist(),
            "meta": {"teacher": self.name},
        }


def obstacle_teacher(world: GridWorld, abnormal: bool = False) -> FSCTeacher:
    """Figure 2's controller: its state is the current ``obstacle`` observation."""
    psi = OBSTACLE_ABNORMAL if abnormal else OBSTACLE_NORMAL
    eta = np.zeros((3, N_ACTIONS, 3, 3))
    for o in range(3):
        eta[:, :, o, o] = 1.0
    name = "obstacle-abnormal" if abnormal else "obstacle"
    return FSCTeacher(world, "obstacle", np.eye(3), psi, eta, name=name)


#: The E -> F teacher's two phases and the heading each one drives toward.
PHASE_HEADINGS = (2, 0)  # phase 0 "north", phase 1 "east"


def corner_teacher(world: GridWorld, p_switch: float = 0.2) -> FSCTeacher:
    """The E -> F teacher: a controller with memory on ``heading-ahead`` (16 observations).

    It drives north, then east, then north... toward a room's north-east corner: in its phase it
    turns toward the phase's heading (the shorter way) and goes forward; when that way is blocked
    it switches phase, and while clear it also switches early with probability ``p_switch``, so it
    takes different paths. The phase is memory that the observation does not show (heading north
    and clear: forward or switch in phase north, but turn right in phase east), so its policy
    matrix has rank >= 2. Controller state z = 16 * phase + current observation.
    """
    n_obs = 16
    k_states = 2 * n_obs
    psi = np.zeros((k_states, N_ACTIONS))
    switches = np.zeros((k_states, N_ACTIONS), dtype=bool)
    for phase, target in enumerate(PHASE_HEADINGS):
        # the turn that leaves the phase's heading toward the other phase's heading
        switch_action = Action.RIGHT if phase == 0 else Action.LEFT
        for o in range(n_obs):
            k, ahead = divmod(o, 2)
            z = phase * n_obs + o
            if k != target:
                psi[z] = turn_toward(k, target)
            elif ahead:
                psi[z, switch_action] = 1.0
                switches[z, switch_action] = True
            else:
                psi[z, Action.FORWARD] = 1.0 - p_switch
                psi[z, switch_action] = p_switch
                switches[z, switch_action] = True
    initial = np.zeros((n_obs, k_states))
    initial[np.arange(n_obs), np.arange(n_obs)] = 1.0  # start in phase north
    eta = np.zeros((k_states, N_ACTIONS, n_obs, k_states))
    for z in range(k_states):
        phase = z // n_obs
        for a in range(N_ACTIONS):
            new_phase = 1 - phase if switches[z, a] else phase
            eta[z, a, np.arange(n_obs), new_phase * n_obs + np.arange(n_obs)] = 1.0
    return FSCTeacher(world, "heading-ahead", initial, psi, eta, name="corner")


class RouteTeacher(Teacher):
    """Section 6.3's teacher on one route segment: it sees the exact state and goes forward when
    its heading points at the next cell of the chain, otherwise turns toward it the shorter way."""

    def __init__(self, world: GridWorld, cells: list[tuple[int, int]]):
        self.world = world
        self.cells = list(cells)
        # off the chain the teacher never is; a uniform row keeps the table total
        table = np.full((world.n_states, N_ACTIONS), 1.0 / N_ACTIONS)
        for (x0, y0), (x1, y1) in zip(self.cells, self.cells[1:]):
            target = _heading_of(x1 - x0, y1 - y0)
            for k in range(8):
                table[world.state_index(x0, y0, k)] = turn_toward(k, target)
        self.policy = table

    def start(self, state: int, rng: np.random.Generator) -> None:
        pass

    def distribution(self, state: int) -> np.ndarray:
        return self.policy[state]

    def advance(self, action: int, next_state: int, rng: np.random.Generator) -> None:
        pass


def _heading_of(dx: int, dy: int) -> int:
    for k, (hx, hy) in enumerate(HEADING_STEPS):
        if (hx, hy) == (dx, dy):
            return k
    raise ValueError(f"({dx}, {dy}) is not one move")
