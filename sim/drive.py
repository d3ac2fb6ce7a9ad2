"""Closed-loop driving: a teacher, the floor or a learned policy model drives the chair.

At each step the chair perceives its observation (the learner's observation model of the task),
the driver gives its action distribution (a :class:`~learning.policy.PolicyModel` predicts with
eq. 5), an action is drawn by inverse CDF from one uniform of the run's generator (or the most
likely action with ``greedy``; the uniform is drawn all the same, so the stream does not shift),
the world executes it with a second uniform as the actuator draw (grid world, or the bullet twin's
motion primitive) and the driver takes in what it did (eq. 4 for a model).

Those are the draws of :mod:`sim.rollout` and :mod:`sim.bullet.rollout` in the same order, so the
teacher driving the obstacle stream reproduces ``rollout --task obstacle`` of the same seed, and a
bullet drive with ideal sensors reproduces the grid drive of the same seed (the lockstep
guarantee, docs/bullet.md).

Obstacle: one stream of ``steps`` steps from a uniformly random free state, with a reset point
every ``episode_length`` steps (the driver restarts, the world goes on), as the protocol.
Pathfinding: ``runs`` runs of one route segment, each from a start state drawn from the segment's
exact start distribution (where the teacher's traversal arrives from the segments before it; A
with the route's start heading for A -> B) and ending in the goal cell or at ``max_steps``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from learning.episodes import EpisodeSet
from learning.errors import UserInputError
from learning.policy import PolicyModel
from learning.reactive import ReactivePolicy
from sim.core import ACTION_NAMES, N_HEADINGS, Action
from sim.maps import Route
from sim.rollout import HEADING_AHEAD_OFFSET, cut, pathfinding_observations, segment_teachers
from sim.teachers import FSCTeacher, Teacher, draw, obstacle_teacher
from sim.world import GridWorld, observation_names

#: The protocol's step cap of a pathfinding run (the E -> F teacher's, section 6.3).
MAX_STEPS = 200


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

    def __init__(self, world: GridWorld, noise="ideal", noise_rng: np.random.Generator | None = None, **twin_options):
        from sim.bullet.twin import BulletTwin

        self.world = world
        self.twin = BulletTwin(world.map, noise=noise, success_prob=world.success_prob, **twin_options)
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


@dataclass
class Drive:
    """A drive as episodes (obstacle: the stream's pieces; pathfinding: one per run), with the
    states per episode, the driver's distributions and per run whether it reached its goal."""

    data: EpisodeSet
    states: list[np.ndarray]
    distributions: list[np.ndarray]
    bumps: list[np.ndarray]
    reached: list[bool] = field(default_factory=list)

    def state_triples(self, world: GridWorld) -> list[list[list[int]]]:
        cells = np.array(world.cells)
        return [np.column_stack([cells[st // N_HEADINGS], st % N_HEADINGS]).tolist() for st in self.states]


# ---------------------------------------------------------------------------------------- obstacle
def check_model(model: PolicyModel, observations: list[str], task: str, where: str = "model") -> None:
    """A model drives a task only if it names the task's observations and the three actions."""
    if list(model.observations) != list(observations):
        raise UserInputError(
            f"{where}: its {len(model.observations)} observations are not the {task} task's "
            f"{len(observations)} ({', '.join(observations[:3])}{', ...' if len(observations) > 3 else ''})")
    if list(model.actions) != list(ACTION_NAMES):
        raise UserInputError(f"{where}: its actions {model.actions} are not {ACTION_NAMES}")


def obstacle_driver(kind: str, world: GridWorld, model: PolicyModel | None = None, chair=None) -> Driver:
    """The obstacle task's three drivers: Figure 2's teacher (fed the chair's scan in the bullet
    world, as the bullet rollout does), the floor (that teacher seen through the learner's
    observation: here the same ``obstacle`` observation, so the reactive policy of its psi) and a
    model."""
    teacher = obstacle_teacher(world)
    if kind == "teacher":
        if chair is not None and chair.sim == "bullet":
            from sim.bullet.rollout import SensedFSCTeacher

            return TeacherDriver(SensedFSCTeacher(teacher, chair.twin))
        return TeacherDriver(teacher)
    if kind == "floor":
        return ModelDriver(ReactivePolicy(observation_names("obstacle"), list(ACTION_NAMES), teacher.psi))
    if model is None:
        raise ValueError("the model driver needs a model")
    check_model(model, observation_names("obstacle"), "obstacle")
    return ModelDriver(model)


def drive_obstacle(chair, driver: Driver, rng: np.random.Generator, steps: int, greedy: bool = False,
                   episode_length: int = 3, progress: Callable[[int], None] | None = None) -> Drive:
    """The obstacle protocol driven: one stream from a uniformly random free state (the grid's
    draw), cut into episodes of ``episode_length`` at the reset points."""
    world = chair.world
    chair.place(int(rng.integers(world.n_states)))
    run = drive_steps(chair, driver, lambda: chair.observe("obstacle"), rng, steps, greedy,
                      reset_every=episode_length, progress=progress)
    pieces = cut(steps, episode_length)
    data = EpisodeSet(observation_names("obstacle"), list(ACTION_NAMES),
                      [np.stack([run.observations[sl], run.actions[sl]], axis=1) for sl in pieces],
                      meta={"task": "obstacle", "steps": steps, "episode_length": episode_length})
    return Drive(data, [run.states[sl.start: sl.stop + 1] for sl in pieces],
                 [run.distributions[sl] for sl in pieces], [run.bumps[sl] for sl in pieces])


# ---------------------------------------------------------------------------------------- pathfinding
@dataclass
class Segment:
    """One route segment as the drive needs it: the teacher, the learner's observation model
    and id offset, the goal cell, the route's cells and the exact start distribution over world
    states; the floor filter is built on demand (it is the slow part)."""

    name: str
    teacher: Teacher
    observation_model: str
    offset: int
    cells: list[tuple[int, int]]
    start: np.ndarray
    floor: PolicyModel | None = None


def route_segments(world: GridWorld, route: Route) -> list[Segment]:
    """The segments in route order, with the floor filters of sim/floor.py (section 5.3) and each
    segment's start distribution (the world-state marginal of the floor's reset distribution)."""
    from sim.floor import segment_models

    floors = segment_models(world, route)
    out = []
    for (name, teacher, _, _), (_, _, cells), floor in zip(segment_teachers(world, route), route.segments, floors):
        heading_ahead = isinstance(teacher, FSCTeacher)
        start = np.bincount(floor.world_of, weights=floor.filter.initial, minlength=world.n_states)
        out.append(Segment(name, teacher, "heading-ahead" if heading_ahead else "neighbors",
                           HEADING_AHEAD_OFFSET if heading_ahead else 0, list(cells), start / start.sum(),
                           floor.filter))
    return out


def segment_driver(kind: str, segment: Segment, model: PolicyModel | None = None, chair=None) -> Driver:
    if kind == "teacher":
        if chair is not None and chair.sim == "bullet" and isinstance(segment.teacher, FSCTeacher):
            from sim.bullet.rollout import SensedFSCTeacher

            return TeacherDriver(SensedFSCTeacher(segment.teacher, chair.twin))
        return TeacherDriver(segment.teacher)
    if kind == "floor":
        return ModelDriver(segment.floor)
    if model is None:
        raise ValueError("the model driver needs a model")
    check_model(model, pathfinding_observations(), "pathfinding")
    return ModelDriver(model)


def drive_segment(chair, driver: Driver, segment: Segment, rng: np.random.Generator, runs: int,
                  greedy: bool = False, max_steps: int = MAX_STEPS,
                  progress: Callable[[int], None] | None = None) -> Drive:
    """``runs`` runs of one segment: each starts at a state drawn (one uniform, inverse CDF) from
    the segment's start distribution and ends in the goal cell or after ``max_steps`` steps."""
    world = chair.world
    goal = world.cell_index[segment.cells[-1]]
    episodes, states, dists, bumps, reached = [], [], [], [], []
    for _ in range(runs):
        chair.place(draw(segment.start, rng.random()))
        run = drive_steps(chair, driver, lambda: chair.observe(segment.observation_model, segment.offset), rng,
                          max_steps, greedy, goal_cell=goal)
        episodes.append(np.stack([run.observations, run.actions], axis=1))
        states.append(run.states)
        dists.append(run.distributions)
        bumps.append(run.bumps)
        reached.append(bool(run.states[-1] // N_HEADINGS == goal))
        if progress is not None:
            progress(1)
    data = EpisodeSet(pathfinding_observations(), list(ACTION_NAMES), episodes,
                      meta={"task": "pathfinding", "runs": runs, "segments": [segment.name] * runs,
                            "max_steps": max_steps})
    return Drive(data, states, dists, bumps, reached)


def join(drives: list[Drive]) -> Drive:
    """Several segments' drives as one (episodes in order; meta.segments concatenated)."""
    first = drives[0]
    meta = {**first.data.meta, "runs": sum(d.data.meta["runs"] for d in drives),
            "segments": [n for d in drives for n in d.data.meta["segments"]]}
    data = EpisodeSet(first.data.observations, first.data.actions, [e for d in drives for e in d.data.episodes], meta)
    return Drive(data, [s for d in drives for s in d.states], [p for d in drives for p in d.distributions],
                 [b for d in drives for b in d.bumps], [r for d in drives for r in d.reached])
