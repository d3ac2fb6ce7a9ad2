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
from sim.core import ACTION_NAMES, N_HEADINGS
from sim.loop import (
    BulletChair,
    Driver,
    DriveSteps,
    GridChair,
    ModelDriver,
    TeacherDriver,
    drive_steps,
    make_chair,
    streams,
)
from sim.maps import Route
from sim.rollout import HEADING_AHEAD_OFFSET, cut, pathfinding_observations, segment_teachers
from sim.teachers import FSCTeacher, Teacher, draw, obstacle_teacher
from sim.world import GridWorld, observation_names

#: The protocol's step cap of a pathfinding run (the E -> F teacher's, section 6.3).
MAX_STEPS = 200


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
    world_of: np.ndarray | None = None  # the floor's joint state -> world state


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
                           floor.filter, floor.world_of))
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


__all__ = [
    "BulletChair", "Drive", "DriveSteps", "Driver", "GridChair", "MAX_STEPS", "ModelDriver", "Segment", "TeacherDriver",
    "check_model", "drive_obstacle", "drive_segment", "drive_steps", "join", "make_chair", "obstacle_driver",
    "route_segments", "segment_driver", "streams",
]
