"""The closed loop of one drive: a driver acts in a chair, step by step (docs/driving.md).

At each step the chair perceives its observation, the driver gives its action distribution, an
action is drawn by inverse CDF from one uniform of the run's generator (or the most likely action
with ``greedy``; the uniform is drawn all the same, so the stream does not shift), the world
executes it with a second uniform as the actuator draw and the driver takes in what it did. This
is the one step loop of the project: the teachers' protocols (:func:`sim.rollout.teacher_steps`,
the bullet protocols) run their teachers through it, and ``drive`` runs models and the floor.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from learning.errors import UserInputError
from learning.policy import PolicyModel
from sim.core import ACTION_NAMES, N_HEADINGS, Action
from sim.teachers import Teacher, draw
from sim.world import GridWorld


# ---------------------------------------------------------------------------------------- drivers
class Driver:
    """What drives: ``start`` at each reset point, ``distribution`` of the action now, ``advance``
    with the action taken. Both the world state and the chair's observation are passed; a teacher
    looks at the state (through its own perception), a learner only at the observation."""

    def start(self, state: int, observation: int, rng: np.random.Generator) -> None:
        raise NotImplementedError

    def distribution(self, state: int, observation: int) -> np.ndarray:
        raise NotImplementedError

    def advance(self, observation: int, action: int, next_state: int, rng: np.random.Generator) -> None:
        raise NotImplementedError


class ModelDriver(Driver):
    """A policy model drives: reset at a reset point, eq. 5 to act, eq. 4 with what it did."""

    def __init__(self, model: PolicyModel):
        self.model = model

    def start(self, state, observation, rng):
        self.model.reset()

    def distribution(self, state, observation):
        return np.asarray(self.model.predict(int(observation)), dtype=float)

    def advance(self, observation, action, next_state, rng):
        self.model.update(int(observation), int(action))


class TeacherDriver(Driver):
    """A teacher of :mod:`sim.teachers` drives, on the world state through its own perception."""

    def __init__(self, teacher: Teacher):
        self.teacher = teacher

    def start(self, state, observation, rng):
        self.teacher.start(state, rng)

    def distribution(self, state, observation):
        return np.asarray(self.teacher.distribution(state), dtype=float)

    def advance(self, observation, action, next_state, rng):
        self.teacher.advance(action, next_state, rng)


# ---------------------------------------------------------------------------------------- chairs
class GridChair:
    """The ideal grid world as the world a driver acts in."""

    sim = "grid"

    def __init__(self, world: GridWorld):
        self.world = world
        self.s = 0

    def use_stream(self, rng: np.random.Generator, noise_rng: np.random.Generator | None = None) -> None:
        pass  # the grid draws nothing of its own

    def place(self, s: int) -> None:
        self.s = int(s)

    def state(self) -> int:
        return self.s

    def observe(self, model: str, offset: int = 0) -> int:
        return int(self.world.observations[model][self.s]) + offset

    def act(self, action: int, success: bool) -> None:
        self.s = self.world.step_outcome(self.s, action, success)

    def close(self) -> None:
        pass


class BulletChair:
    """The bullet twin (sim/bullet/twin.py) as the world a driver acts in: each action a motion
    primitive, each observation the chair's scan, the state read from the pose."""

    sim = "bullet"

    def __init__(self, world: GridWorld, noise="ideal", noise_rng: np.random.Generator | None = None, twin=None,
                 **twin_options):
        from sim.bullet.twin import BulletTwin

        self.world = world
        # a twin given is used as it is (its generators too); otherwise a new one on the world's map
        self.twin = twin if twin is not None else BulletTwin(world.map, noise=noise, success_prob=world.success_prob,
                                                             **twin_options)
        self._noise_rng = noise_rng if noise_rng is not None else np.random.default_rng(0)

    def use_stream(self, rng: np.random.Generator, noise_rng: np.random.Generator | None = None) -> None:
        # the actuator draw is passed to act(); the twin's own generator is never used for it
        if noise_rng is not None:
            self._noise_rng = noise_rng
        self.twin.set_generators(rng, self._noise_rng)

    def place(self, s: int) -> None:
        self.twin.place(*self.world.state_tuple(int(s)))

    def state(self) -> int:
        x, y, k = self.twin.state()
        if self.world.map.is_wall(x, y):
            raise RuntimeError(f"the chair's pose {self.twin.pose()} is in wall cell ({x}, {y})")
        return self.world.state_index(x, y, k)

    def observe(self, model: str, offset: int = 0) -> int:
        return self.twin.observe(model) + offset

    def act(self, action: int, success: bool) -> None:
        self.twin.act(action, success)

    def close(self) -> None:
        self.twin.close()


def streams(seed) -> tuple[np.random.Generator, np.random.Generator]:
    """The run's generator (the grid protocols' stream from ``seed``) and the bullet's sensor-noise
    generator (a child stream of it, as sim/bullet/rollout.py does: noise never shifts the run)."""
    sequence = np.random.SeedSequence(seed)
    return np.random.default_rng(sequence), np.random.default_rng(sequence.spawn(1)[0])


def make_chair(sim: str, world: GridWorld, seed, noise="ideal"):
    """The chair of ``sim`` and the run's generator from ``seed`` (:func:`streams`)."""
    rng, noise_rng = streams(seed)
    if sim == "grid":
        return GridChair(world), rng
    if sim != "bullet":
        raise UserInputError(f"unknown sim {sim!r}; choose grid or bullet")
    chair = BulletChair(world, noise=noise, noise_rng=noise_rng)
    chair.use_stream(rng)
    return chair, rng


# ---------------------------------------------------------------------------------------- the loop
@dataclass
class DriveSteps:
    """One run or one stream: the observations, actions, the driver's distributions, the states
    (one more than steps) and per step whether the driver chose forward into a blocked cell."""

    observations: np.ndarray
    actions: np.ndarray
    distributions: np.ndarray
    states: np.ndarray
    bumps: np.ndarray


def drive_steps(chair, driver: Driver, observe: Callable[[], int], rng: np.random.Generator, max_steps: int,
                greedy: bool = False, goal_cell: int | None = None, reset_every: int | None = None,
                progress: Callable[[int], None] | None = None) -> DriveSteps:
    """The closed loop from where the chair stands, for ``max_steps`` steps or until the chair is in
    ``goal_cell`` (a cell index); the driver restarts every ``reset_every`` steps."""
    world = chair.world
    s = chair.state()
    obs, acts, dists, states, bumps = [], [], [], [s], []
    for i in range(max_steps):
        if goal_cell is not None and s // N_HEADINGS == goal_cell:
            break
        o = observe()
        if i == 0 or (reset_every and i % reset_every == 0):
            driver.start(s, o, rng)
        p = driver.distribution(s, o)
        u = rng.random()
        a = int(np.argmax(p)) if greedy else draw(p, u)
        obs.append(o)
        acts.append(a)
        dists.append(p)
        bumps.append(bool(a == Action.FORWARD and world.blocked[s]))
        chair.act(a, bool(rng.random() < world.success_prob))
        s = chair.state()
        states.append(s)
        driver.advance(o, a, s, rng)
        if progress is not None:
            progress(1)
    return DriveSteps(np.array(obs, np.int64), np.array(acts, np.int64),
                      np.array(dists, dtype=float).reshape(-1, len(ACTION_NAMES)),
                      np.array(states, np.int64), np.array(bumps, bool))
