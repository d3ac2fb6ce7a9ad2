"""The protocols of docs/spec.md section 6 in the bullet world, writing the grid's episode format.

The draws mirror :mod:`sim.rollout` step for step (one uniform for the action by inverse CDF,
one for the actuator; the start state as the grid draws it), so with the ``ideal`` noise a bullet
rollout reproduces the grid rollout of the same seed, episode for episode. Noise draws come from
a child stream of the seed and never shift those.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from learning.episodes import EpisodeSet
from sim.bullet.noise import noise_model, noise_name
from sim.bullet.physics import PhysicsProfile, describe, physics_name
from sim.bullet.twin import BulletTwin
from sim.bullet.world import DEFAULT_CELL_SIZE
from sim.core import ACTION_NAMES, N_HEADINGS
from sim.loop import BulletChair, TeacherDriver, drive_steps
from sim.maps import load_map, load_route
from sim.rollout import (
    HEADING_AHEAD_OFFSET,
    Rollout,
    cut,
    pathfinding_observations,
    segment_teachers,
)
from sim.teachers import FSCTeacher, Teacher, obstacle_teacher, pick_state
from sim.world import GridWorld, observation_names


class SensedFSCTeacher(Teacher):
    """An :class:`FSCTeacher` fed the chair's sensed observation instead of the grid's table
    (the FSC semantics unchanged: z_1 ~ initial[o_1], a ~ psi[z], z' ~ eta[z, a, o'])."""

    def __init__(self, teacher: FSCTeacher, twin: BulletTwin):
        self.teacher = teacher
        self.twin = twin
        self.z = 0

    def _observe(self) -> int:
        return self.twin.observe(self.teacher.observation_model)

    def start(self, state: int, rng: np.random.Generator) -> None:
        self.z = pick_state(self.teacher.initial[self._observe()], rng)

    def distribution(self, state: int) -> np.ndarray:
        return self.teacher.psi[self.z]

    def advance(self, action: int, next_state: int, rng: np.random.Generator) -> None:
        self.z = pick_state(self.teacher.eta[self.z, action, self._observe()], rng)


def _teacher_steps(twin: BulletTwin, world: GridWorld, teacher: Teacher, observe: Callable[[], int], s: int,
                   rng: np.random.Generator, max_steps: int, success_prob: float, goal: int | None = None,
                   progress: Callable[[int], None] | None = None):
    """The bullet twin of :func:`sim.rollout.teacher_steps`: the teacher acts from where the chair
    stands (state ``s``) for ``max_steps`` primitives or until the chair is in cell ``goal``, through
    the one step loop (:func:`sim.loop.drive_steps`: action by inverse CDF, then the actuator).
    Returns observations, actions, the teacher's distributions and the states (one more than steps)."""
    if success_prob != world.success_prob:
        raise ValueError(f"success_prob {success_prob} differs from the world's {world.success_prob}")
    chair = BulletChair(world, twin=twin)
    if chair.state() != s:
        raise ValueError(f"the chair stands at state {chair.state()}, not at the start state {s}")
    run = drive_steps(chair, TeacherDriver(teacher), observe, rng, max_steps, goal_cell=goal, progress=progress)
    return run.observations, run.actions, run.distributions, run.states


def _meta(twin: BulletTwin, world: GridWorld) -> dict:
    return {"sim": "bullet", "map": world.map.path, "success_prob": world.success_prob,
            "noise": noise_name(twin.noise), "noise_params": twin.noise.as_dict(),
            "cell_size": twin.cell_size, "time_step": twin.world.time_step,
            "physics": physics_name(twin.world.physics), "physics_params": describe(twin.world.physics)}


def _twin_and_world(map_path, noise, success_prob, cell_size, time_step, seed, physics, with_route=False):
    grid_map = load_map(map_path)
    route = load_route(grid_map, grid_map.path) if with_route else None  # before anything is built
    world = GridWorld(grid_map, success_prob)
    sequence = np.random.SeedSequence(seed)
    rng = np.random.default_rng(sequence)  # the grid protocols' stream
    noise_rng = np.random.default_rng(sequence.spawn(1)[0])
    twin = BulletTwin(grid_map, cell_size=cell_size, time_step=time_step, noise=noise_model(noise),
                      success_prob=success_prob, physics=physics)
    twin.set_generators(rng, noise_rng)
    return (twin, world, rng, route) if with_route else (twin, world, rng)


def bullet_obstacle_protocol(
    steps: int, seed: int | None = None, abnormal: bool = False, map_path=None,
    noise: str | dict = "ideal", success_prob: float = 0.9, cell_size: float = DEFAULT_CELL_SIZE,
    time_step: float | None = None, episode_length: int = 3,
    progress: Callable[[int], None] | None = None, teacher_sees: str = "sensed",
    physics: str | PhysicsProfile | None = None,
) -> Rollout:
    """Figures 3 to 5 in the bullet world: one stream of ``steps`` primitives from a uniformly
    random free state, cut into episodes of ``episode_length``. The observation recorded is the
    scan's ``obstacle`` reading. Figure 2's teacher acts on that reading (``teacher_sees="sensed"``,
    a user who drives by what the chair shows) or on the true observation of the chair's discrete
    state (``"true"``, a user who sees the room with their own eyes while the chair's sensors are
    noisy); with ideal sensors the two are the same. ``physics`` names the physics profile (None:
    the default); ``time_step``, when given, replaces its physics step."""
    if teacher_sees not in ("sensed", "true"):
        raise ValueError(f"teacher_sees must be 'sensed' or 'true', got {teacher_sees!r}")
    twin, world, rng = _twin_and_world(map_path, noise, success_prob, cell_size, time_step, seed, physics)
    try:
        base = obstacle_teacher(world, abnormal)
        teacher = SensedFSCTeacher(base, twin) if teacher_sees == "sensed" else base
        s = int(rng.integers(world.n_states))
        twin.place(*world.state_tuple(s))
        obs_a, acts_a, dists_a, states_a = _teacher_steps(
            twin, world, teacher, lambda: twin.observe("obstacle"), s, rng, steps, success_prob, progress=progress)
        pieces = cut(steps, episode_length)
        meta = {"task": "obstacle-abnormal" if abnormal else "obstacle", "steps": steps,
                "episode_length": episode_length, **_meta(twin, world), "sim_time": twin.sim_time,
                "teacher_sees": teacher_sees}
        data = EpisodeSet(observation_names("obstacle"), list(ACTION_NAMES),
                          [np.stack([obs_a[sl], acts_a[sl]], axis=1) for sl in pieces], meta=meta)
        return Rollout(data, [dists_a[sl] for sl in pieces],
                       [states_a[sl.start: sl.stop + 1] for sl in pieces])
    finally:
        twin.close()


def bullet_pathfinding_protocol(
    repetitions: int, seed: int | None = None, map_path=None, noise: str | dict = "ideal",
    success_prob: float = 0.9, cell_size: float = DEFAULT_CELL_SIZE,
    time_step: float | None = None, progress: Callable[[int], None] | None = None,
    physics: str | PhysicsProfile | None = None,
) -> Rollout:
    """Figure 7 in the bullet world: the route teacher sees the exact state read from the pose;
    the learner (and the E -> F teacher) see the scan's ``neighbors`` / ``heading-ahead``.
    ``physics`` and ``time_step`` as for :func:`bullet_obstacle_protocol`."""
    twin, world, rng, route = _twin_and_world(map_path, noise, success_prob, cell_size, time_step, seed,
                                              physics, with_route=True)
    try:
        segments = []
        for name, teacher, _, cap in segment_teachers(world, route):
            if isinstance(teacher, FSCTeacher):
                segments.append((name, SensedFSCTeacher(teacher, twin), "heading-ahead", HEADING_AHEAD_OFFSET, cap))
            else:
                segments.append((name, teacher, "neighbors", 0, cap))
        episodes, dists, states, names, reached = [], [], [], [], []
        for _ in range(repetitions):
            x, y = route.segments[0][2][0]
            twin.place(x, y, route.start_heading)
            s = world.state_index(x, y, route.start_heading)
            for (name, teacher, model, offset, cap), (_, _, cells) in zip(segments, route.segments):
                goal = world.cell_index[cells[-1]]
                o, a, d, st = _teacher_steps(twin, world, teacher, lambda m=model, k=offset: twin.observe(m) + k,
                                             s, rng, cap, success_prob, goal=goal)
                s = int(st[-1])
                episodes.append(np.stack([o, a], axis=1))
                dists.append(d)
                states.append(st)
                names.append(name)
                reached.append(bool(s // N_HEADINGS == goal))
            if progress is not None:
                progress(1)
        data = EpisodeSet(
            pathfinding_observations(), list(ACTION_NAMES), episodes,
            meta={"task": "pathfinding", "repetitions": repetitions, "segments": names,
                  **_meta(twin, world), "start_heading": route.start_heading, "sim_time": twin.sim_time},
        )
        return Rollout(data, dists, states, info={"reached": reached})
    finally:
        twin.close()
