"""The data-generating protocols of docs/spec.md section 6 on the grid world.

Every draw comes from one ``numpy.random.Generator`` seeded by the caller. A step draws two
uniforms, the action's (inverse CDF of the teacher's distribution) and the actuator's (success
when below ``success_prob``), so the fast reactive loop and the general teacher loop produce the
same rollout from the same seed (a test holds them to it).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from learning.episodes import EpisodeSet
from sim.core import ACTION_NAMES, N_HEADINGS
from sim.loop import GridChair, TeacherDriver, drive_steps
from sim.maps import Route, load_route
from sim.teachers import FSCTeacher, RouteTeacher, Teacher, corner_teacher, obstacle_teacher
from sim.world import GridWorld, observation_names

PROGRESS_CHUNK = 65536


@dataclass
class Rollout:
    """Episodes with what the metrics and plots need beside them."""

    data: EpisodeSet
    distributions: list[np.ndarray]  # per episode, (n, |A|): the teacher's true Pr(a) at each step
    states: list[np.ndarray]  # per episode, (n + 1,): world state indices, the last one after the last action
    info: dict = field(default_factory=dict)

    def state_triples(self, world: GridWorld) -> list[list[list[int]]]:
        """Per episode, the visited states as ``[x, y, heading]`` (for pictures and checks)."""
        return [
            np.column_stack([world.xs[st], world.ys[st], world.headings[st]]).tolist() for st in self.states
        ]


def reactive_stream(
    world: GridWorld, table: np.ndarray, observation: np.ndarray, steps: int, rng: np.random.Generator,
    start: int | None = None, progress: Callable[[int], None] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One stream of a teacher whose action depends on the current observation only.

    ``table[o]`` is Pr(a | o). Returns observations, actions and states (length ``steps + 1``).
    This loop is the speed path (see scripts/bench_grid.py): plain lists, no numpy per step.
    """
    s = int(rng.integers(world.n_states)) if start is None else int(start)
    cum = np.cumsum(table, axis=1)
    c0 = cum[:, 0].tolist()
    c1 = cum[:, 1].tolist()
    obs_of = observation.tolist()
    nxt = world.next_state.ravel().tolist()  # flat: a big map's table converts in a blink
    p = world.success_prob
    obs = [0] * steps
    acts = [0] * steps
    states = [0] * (steps + 1)
    # uniforms come in chunks (the same stream as one draw) so a long run can report progress
    for begin in range(0, steps, PROGRESS_CHUNK):
        end = min(begin + PROGRESS_CHUNK, steps)
        uniforms = rng.random(2 * (end - begin)).tolist()
        j = 0
        for i in range(begin, end):
            o = obs_of[s]
            ua = uniforms[j]
            a = 0 if ua < c0[o] else (1 if ua < c1[o] else 2)
            obs[i] = o
            acts[i] = a
            states[i] = s
            if uniforms[j + 1] < p:
                s = nxt[3 * s + a]
            j += 2
        if progress is not None:
            progress(end - begin)
    states[steps] = s
    return np.array(obs, dtype=np.int64), np.array(acts, dtype=np.int64), np.array(states, dtype=np.int64)


def sensed_stream(
    world: GridWorld, table: np.ndarray, teacher_observation: np.ndarray, sampler, steps: int,
    rng: np.random.Generator, noise_rng: np.random.Generator, start: int | None = None,
    progress: Callable[[int], None] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`reactive_stream` with the chair's noisy reading: the teacher acts on the true
    ``teacher_observation`` of the state, the learner's observation is drawn from the calibrated
    distribution of the state (``sampler``, a :class:`sim.sensor_model.ObservationSampler`) as
    the bullet twin reads it: a reading is kept while the chair stands still (an actuator fault,
    or a ``forward`` refused because the reading blocks it) and drawn anew after every primitive
    that ran. ``rng`` draws exactly what :func:`reactive_stream` draws (so a sensor model of ideal
    sensors gives its stream); the readings' uniforms come from ``noise_rng``. Returns the
    learner's observations, the teacher's observations, actions and states (``steps + 1``)."""
    s = int(rng.integers(world.n_states)) if start is None else int(start)
    cum = np.cumsum(table, axis=1)
    c0 = cum[:, 0].tolist()
    c1 = cum[:, 1].tolist()
    true_of = np.asarray(teacher_observation).tolist()
    nxt = world.next_state.tolist()
    lists = sampler.lists
    blocks = sampler.ahead.tolist()
    p = world.success_prob
    obs = [0] * steps
    true = [0] * steps
    acts = [0] * steps
    states = [0] * (steps + 1)
    o = -1
    for begin in range(0, steps, PROGRESS_CHUNK):
        end = min(begin + PROGRESS_CHUNK, steps)
        uniforms = rng.random(2 * (end - begin)).tolist()
        readings = noise_rng.random(end - begin).tolist()
        j = 0
        for i in range(begin, end):
            if o < 0:  # a new reading, by inverse CDF of the state's calibrated distribution
                ids, cdf = lists[s]
                u = readings[i - begin]
                k = 0
                while cdf[k] <= u and k < len(cdf) - 1:
                    k += 1
                o = ids[k]
            t = true_of[s]
            ua = uniforms[j]
            a = 0 if ua < c0[t] else (1 if ua < c1[t] else 2)
            obs[i] = o
            true[i] = t
            acts[i] = a
            states[i] = s
            if uniforms[j + 1] < p and not (a == 0 and blocks[s][o]):
                s = nxt[s][a]
                o = -1
            j += 2
        if progress is not None:
            progress(end - begin)
    states[steps] = s
    return (np.array(obs, dtype=np.int64), np.array(true, dtype=np.int64), np.array(acts, dtype=np.int64),
            np.array(states, dtype=np.int64))


def teacher_steps(
    world: GridWorld, teacher: Teacher, observation: np.ndarray, start: int, rng: np.random.Generator,
    max_steps: int, goal_cell: tuple[int, int] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Run any teacher from ``start`` for ``max_steps`` steps or until it reaches ``goal_cell``,
    through the one step loop (:func:`sim.loop.drive_steps`).

    Returns observations, actions, true distributions and states (one more state than steps).
    """
    chair = GridChair(world)
    chair.place(start)
    goal = None if goal_cell is None else world.cell_index[goal_cell]
    run = drive_steps(chair, TeacherDriver(teacher), lambda: int(observation[chair.s]), rng, max_steps,
                      goal_cell=goal)
    return run.observations, run.actions, run.distributions, run.states


def cut(n: int, length: int) -> list[slice]:
    """Reset points every ``length`` steps of a stream of ``n`` (the last piece may be shorter)."""
    return [slice(i, min(i + length, n)) for i in range(0, n, length)]


def obstacle_protocol(
    steps: int, seed: int | np.random.Generator | None = None, abnormal: bool = False,
    world: GridWorld | None = None, episode_length: int = 3,
    progress: Callable[[int], None] | None = None, sensor=None,
) -> Rollout:
    """Figures 3 to 5: one stream of ``steps`` steps from a uniformly random free state, cut into
    episodes of ``episode_length`` steps (the world itself goes on).

    With ``sensor`` (a :class:`sim.sensor_model.SensorModel` or its file) the episodes record the
    chair's noisy ``obstacle`` reading drawn from the calibrated model while the teacher acts on
    the true observation (the bullet experiments' ``teacher_sees="true"``; :func:`sensed_stream`);
    the readings' draws come from the seed's first child stream, as in the bullet world."""
    world = world if world is not None else GridWorld()
    rng = np.random.default_rng(seed)
    teacher = obstacle_teacher(world, abnormal)
    meta = {"task": "obstacle-abnormal" if abnormal else "obstacle", "steps": steps,
            "episode_length": episode_length, "sim": "grid", "map": world.map.path,
            "success_prob": world.success_prob}
    info = {}
    if sensor is None:
        obs, acts, states = reactive_stream(world, teacher.psi, world.observations["obstacle"], steps, rng,
                                             progress=progress)
        true = teacher.psi[obs]
    else:
        from sim.sensor_model import ObservationSampler, load_sensor

        sensor = load_sensor(sensor, world)
        noise_rng = np.random.default_rng(rng.bit_generator.seed_seq.spawn(1)[0])
        obs, seen, acts, states = sensed_stream(world, teacher.psi, world.observations["obstacle"],
                                                ObservationSampler(sensor, "obstacle"), steps, rng, noise_rng,
                                                progress=progress)
        true = teacher.psi[seen]
        meta.update({"noise": sensor.noise_name, "noise_params": dict(sensor.noise), "teacher_sees": "true",
                     "sensor_samples": sensor.samples})
        info["teacher_observations"] = seen
    pieces = cut(steps, episode_length)
    both = np.stack([obs, acts], axis=1).astype(np.int64, copy=False)  # episodes are row slices of it
    data = EpisodeSet(observation_names("obstacle"), list(ACTION_NAMES), [both[sl] for sl in pieces], meta=meta)
    return Rollout(
        data, [true[sl] for sl in pieces], [states[sl.start: sl.stop + 1] for sl in pieces], info=info
    )


#: Pathfinding episodes share one vocabulary: the 256 ``neighbors`` ids, then the 16 ``heading-ahead``
#: ids shifted by 256 (the E -> F segment). See docs/grid-world.md.
HEADING_AHEAD_OFFSET = 256


def pathfinding_observations() -> list[str]:
    return observation_names("neighbors") + observation_names("heading-ahead")


def segment_teachers(world: GridWorld, route: Route) -> list[tuple[str, Teacher, np.ndarray, int]]:
    """Per segment: its name, its teacher, the learner's observation ids per state, and the step
    cap (the route teacher always arrives; the E -> F teacher is held to 200 steps)."""
    out = []
    for a, b, cells in route.segments:
        if b == "F":
            out.append((f"{a}-{b}", corner_teacher(world),
                        world.observations["heading-ahead"] + HEADING_AHEAD_OFFSET, 200))
        else:
            cap = 50 * len(cells)  # never reached: every step turns toward or moves along the chain
            out.append((f"{a}-{b}", RouteTeacher(world, cells), world.observations["neighbors"], cap))
    return out


def pathfinding_protocol(
    repetitions: int, seed: int | np.random.Generator | None = None, world: GridWorld | None = None,
    route: Route | None = None, progress: Callable[[int], None] | None = None,
) -> Rollout:
    """Figure 7: ``repetitions`` traversals A -> B -> ... -> F, each segment one episode. A
    traversal starts at A with the route's start heading; each segment starts where the last one
    arrived (so the first actions are often turns)."""
    world = world if world is not None else GridWorld()
    route = route if route is not None else load_route(world.map, world.map.path)
    rng = np.random.default_rng(seed)
    teachers = segment_teachers(world, route)
    episodes, dists, states, names = [], [], [], []
    reached = []
    for _ in range(repetitions):
        x, y = route.segments[0][2][0]
        s = world.state_index(x, y, route.start_heading)
        for (name, teacher, observation, cap), (_, _, cells) in zip(teachers, route.segments):
            o, a, d, st = teacher_steps(world, teacher, observation, s, rng, cap, goal_cell=cells[-1])
            episodes.append(np.stack([o, a], axis=1))
            dists.append(d)
            states.append(st)
            names.append(name)
            s = int(st[-1])
            reached.append(bool(world.cells[s // N_HEADINGS] == cells[-1]))
        if progress is not None:
            progress(1)
    data = EpisodeSet(
        pathfinding_observations(), list(ACTION_NAMES), episodes,
        meta={"task": "pathfinding", "repetitions": repetitions, "segments": names, "sim": "grid",
              "map": world.map.path, "success_prob": world.success_prob,
              "start_heading": route.start_heading},
    )
    return Rollout(data, dists, states, info={"reached": reached})


#: Blocked streams (docs/physics-stream.md, "Blocked streams"): whole episodes (obstacle tasks) or
#: whole traversals (pathfinding) per block. Part of a blocked stream's definition: the same seed
#: and block size give the same file on any number of workers.
BLOCK_EPISODES = 100
BLOCK_REPETITIONS = 1


def block_sizes(total: int, per_block: int) -> list[int]:
    """The units (steps or traversals) of each block of a blocked stream: ``per_block`` each, the
    last block the rest."""
    if per_block <= 0:
        raise ValueError(f"a block holds at least one unit, got {per_block}")
    return [min(per_block, total - start) for start in range(0, total, per_block)]


def block_seed(seed: int, index: int) -> list[int]:
    """The random state block ``index`` of a blocked stream starts from: ``SeedSequence([seed,
    index])``, whichever worker rolls it out."""
    return [int(seed), int(index)]


def merge_blocks(parts: list[Rollout], per_block: int) -> Rollout:
    """Block rollouts, in block order, as one rollout: the episodes one after another, counts and
    simulated time added up, per-episode lists of ``meta`` and ``info`` joined."""
    if not parts:
        raise ValueError("no block to merge")
    meta = dict(parts[0].data.meta)
    for key, value in meta.items():
        values = [p.data.meta[key] for p in parts]
        if key in ("steps", "repetitions", "sim_time"):
            meta[key] = sum(values)
        elif isinstance(value, list) and key == "segments":
            meta[key] = [v for vs in values for v in vs]
    unit = "repetitions" if meta.get("task") == "pathfinding" else "episodes"
    meta["blocks"] = {"count": len(parts), unit: per_block, "seeds": "SeedSequence([seed, block])"}
    first = parts[0].data
    data = EpisodeSet(first.observations, first.actions, [e for p in parts for e in p.data.episodes], meta=meta)
    info = {key: [v for p in parts for v in p.info[key]] for key in parts[0].info}
    return Rollout(data, [d for p in parts for d in p.distributions], [s for p in parts for s in p.states], info)


__all__ = [
    "FSCTeacher", "Rollout", "obstacle_protocol", "pathfinding_protocol", "reactive_stream",
    "sensed_stream", "teacher_steps", "segment_teachers", "pathfinding_observations", "HEADING_AHEAD_OFFSET",
    "BLOCK_EPISODES", "BLOCK_REPETITIONS", "block_sizes", "block_seed", "merge_blocks",
]
