"""Teachers with memory in small hidden worlds, each with its oracle: the test support (as in
``numpy.testing``) of the PPR learner's tests and benchmarks, numpy only.

A *teacher* here is a controller with a hidden mode s: it perceives o, acts a ~ pi[s, o] and moves
to s' ~ T[s, o, a]. A *world* has hidden states w of its own; the observation is drawn from w
(noisy and state-dependent) and the next w depends on the action, so how often each observation
is perceived depends on the policy, as in the wheelchair.

The *truth* scored by RMSD (learning.metrics) is the teacher's distribution as the learner can know
it, Pr(a | h, o) = sum_s b(s | h) pi[s, o] with b the exact Bayes filter over the modes (the world's
probabilities cancel: the observations are inputs). For a teacher whose mode is a function of the
history (every teacher here but the random switches) that is pi at the true mode.

The *oracle* is counting that knows the teacher's state function: Pr(a | s, o) counted at the true
modes of the training data, run through the exact filter of the teacher's T (``oracle``). It is
the best any learner of these data can hope for; the default PPR learner is measured against it
(tests/test_memory_teachers.py, scripts/bench_memory_teachers.py).

``FAMILY`` holds the five teachers the learner was built on; ``VARIANTS`` seven of the same kinds
with other structure, written afterwards to check that it generalises (docs/ppr.md, "Teachers it
was not built on"); ``TEACHERS`` is both, by name. ``random_teacher`` draws teachers no one wrote
(scripts/random_teachers.py).

    from sim.memory_teachers import FAMILY, TEACHERS, sample, oracle
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from learning.episodes import EpisodeSet
from learning.errors import UserInputError
from learning.policy import PolicyModel

ACTIONS = ["forward", "left", "right"]


# ------------------------------------------------------------------------------- worlds


@dataclass
class HiddenWorld:
    """A small world: start[w], emission[w, o] (noisy observations), transition[w, a, w']."""

    name: str
    observations: list[str]
    start: np.ndarray
    emission: np.ndarray
    transition: np.ndarray

    def reset(self, n: int, rng: np.random.Generator) -> np.ndarray:
        return _draw(np.broadcast_to(self.start, (n, len(self.start))), rng)

    def observe(self, w: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        return _draw(self.emission[w], rng)

    def step(self, w: np.ndarray, a: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        return _draw(self.transition[w, a], rng)


def synthetic_world(n_obs: int = 3) -> HiddenWorld:
    """Three hidden places in a ring; forward moves on (mostly), left stays, right moves back.
    Each place shows its own observation most of the time (``n_obs`` = 2: place 1 shows either
    half the time)."""
    if n_obs == 3:
        emission = np.array([[0.75, 0.15, 0.10], [0.15, 0.70, 0.15], [0.10, 0.15, 0.75]])
    elif n_obs == 2:
        emission = np.array([[0.85, 0.15], [0.5, 0.5], [0.1, 0.9]])
    else:
        raise ValueError("n_obs must be 2 or 3")
    transition = np.zeros((3, 3, 3))
    for w in range(3):
        transition[w, 0, (w + 1) % 3] += 0.8
        transition[w, 0, w] += 0.2
        transition[w, 1, w] += 0.7
        transition[w, 1, (w + 1) % 3] += 0.3
        transition[w, 2, (w - 1) % 3] += 0.6
        transition[w, 2, w] += 0.4
    names = ["low", "mid", "high"] if n_obs == 3 else ["dark", "bright"]
    return HiddenWorld(f"ring{n_obs}", names, np.full(3, 1 / 3), emission, transition)


class GridHiddenWorld:
    """The project's grid world seen through the ``obstacle`` model (sim/): actions succeed with
    the world's probability, episodes start at uniformly random states."""

    def __init__(self, world=None) -> None:
        from sim.world import GridWorld, observation_names

        self.world = world if world is not None else GridWorld()
        self.name = "grid"
        self.observations = observation_names("obstacle")
        self._obs = np.asarray(self.world.observations["obstacle"], dtype=np.int64)
        self._next = np.asarray(self.world.next_state, dtype=np.int64)

    def reset(self, n: int, rng: np.random.Generator) -> np.ndarray:
        return rng.integers(self.world.n_states, size=n)

    def observe(self, w: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        return self._obs[w]

    def step(self, w: np.ndarray, a: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        ok = rng.random(len(w)) < self.world.success_prob
        return np.where(ok, self._next[w, a], w)


def _draw(p: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One index per row of ``p`` (rows of probabilities), by inverse CDF."""
    cum = np.cumsum(p, axis=-1)
    u = rng.random(cum.shape[:-1]) * cum[..., -1]
    return np.minimum((cum < u[..., None]).sum(axis=-1), p.shape[-1] - 1)


# ------------------------------------------------------------------------------- teachers


@dataclass
class MemoryTeacher:
    """pi[s, o, a], T[s, o, a, s'], b0[s]; ``world`` builds the world it acts in."""

    name: str
    pi: np.ndarray
    T: np.ndarray
    b0: np.ndarray
    world: Callable[[], object]
    episode_length: int

    @property
    def n_states(self) -> int:
        return len(self.b0)


def _flip_T(k: int, n_obs: int, advance) -> np.ndarray:
    """Mode transitions s -> advance(s, a) (deterministic, whatever the observation)."""
    T = np.zeros((k, n_obs, 3, k))
    for s in range(k):
        for a in range(3):
            T[s, :, a, advance(s, a)] = 1.0
    return T


def flip_teacher() -> MemoryTeacher:
    """(a) 2 modes flipped by the teacher's own turns: mode 0 favours left, mode 1 right."""
    pi = np.array([
        [[0.7, 0.25, 0.05], [0.3, 0.6, 0.1], [0.1, 0.8, 0.1]],
        [[0.7, 0.05, 0.25], [0.3, 0.1, 0.6], [0.1, 0.1, 0.8]],
    ])
    T = _flip_T(2, 3, lambda s, a: s if a == 0 else 1 - s)
    return MemoryTeacher("flip", pi, T, np.array([1.0, 0.0]), synthetic_world, 6)


def two_back_teacher() -> MemoryTeacher:
    """(b) mode = the observation perceived two steps back (2 observations): state (x, y) =
    (o two back, o one back), 4 states; Pr(a | s, o) depends on x and o."""
    base = np.array([  # base[x, o]
        [[0.75, 0.2, 0.05], [0.2, 0.7, 0.1]],
        [[0.3, 0.05, 0.65], [0.1, 0.2, 0.7]],
    ])
    pi = np.zeros((4, 2, 3))
    T = np.zeros((4, 2, 3, 4))
    for x in range(2):
        for y in range(2):
            s = 2 * x + y
            pi[s] = base[x]
            for o in range(2):
                T[s, o, :, 2 * y + o] = 1.0
    return MemoryTeacher("two-back", pi, T, np.eye(4)[0], lambda: synthetic_world(2), 6)


def random_switch_teacher(p_switch: float = 0.1, episode_length: int = 6) -> MemoryTeacher:
    """(c) 2 modes that switch at random (probability ``p_switch`` per step), start at random."""
    pi = np.array([
        [[0.8, 0.15, 0.05], [0.2, 0.7, 0.1], [0.05, 0.85, 0.1]],
        [[0.3, 0.1, 0.6], [0.1, 0.2, 0.7], [0.05, 0.1, 0.85]],
    ])
    T = np.zeros((2, 3, 3, 2))
    for s in range(2):
        T[s, :, :, s] = 1 - p_switch
        T[s, :, :, 1 - s] = p_switch
    return MemoryTeacher("random-switch", pi, T, np.array([0.5, 0.5]), synthetic_world, episode_length)


def three_mode_teacher() -> MemoryTeacher:
    """(d) 3 modes, advanced by each turn (0 -> 1 -> 2 -> 0)."""
    pi = np.array([
        [[0.7, 0.25, 0.05], [0.4, 0.5, 0.1], [0.1, 0.8, 0.1]],
        [[0.7, 0.05, 0.25], [0.4, 0.1, 0.5], [0.1, 0.1, 0.8]],
        [[0.3, 0.35, 0.35], [0.8, 0.1, 0.1], [0.2, 0.4, 0.4]],
    ])
    T = _flip_T(3, 3, lambda s, a: s if a == 0 else (s + 1) % 3)
    return MemoryTeacher("three-mode", pi, T, np.eye(3)[0], synthetic_world, 8)


def grid_flip_teacher() -> MemoryTeacher:
    """(a) on the grid world (``obstacle`` observations clear / near / ahead): 2 modes flipped by
    the teacher's turns, mode 0 turns left rather than right."""
    pi = np.array([
        [[0.75, 0.2, 0.05], [0.2, 0.65, 0.15], [0.0, 0.8, 0.2]],
        [[0.75, 0.05, 0.2], [0.2, 0.15, 0.65], [0.0, 0.2, 0.8]],
    ])
    T = _flip_T(2, 3, lambda s, a: s if a == 0 else 1 - s)
    return MemoryTeacher("grid-flip", pi, T, np.array([1.0, 0.0]), GridHiddenWorld, 6)


def reactive_teacher(n_obs: int, seed: int, world: Callable[[], object] | None = None) -> MemoryTeacher:
    """The null of the family: one mode, Pr(a | o) drawn from a flat Dirichlet with ``seed``, in
    ``world`` (default: the synthetic world of ``n_obs`` observations). Counting per observation
    is its oracle; a learner that finds memory here has fitted noise."""
    pi = np.random.default_rng(seed).dirichlet(np.ones(3), size=(1, n_obs))
    return MemoryTeacher("reactive", pi, np.ones((1, n_obs, 3, 1)), np.array([1.0]),
                         world if world is not None else (lambda: synthetic_world(n_obs)), 6)


def reactive_null(sizes):
    """The family's null as the tests and scripts measure on it: reactive teachers in three worlds
    (3 and 2 observations of the synthetic world, the grid's 3), six policies each (seeds 0 to 5);
    per world, policy and size, ``(world name, seed, steps, data)``, the episodes sampled with
    seed ``100 * seed + steps``."""
    for n_obs, world in ((3, None), (2, None), (3, GridHiddenWorld)):
        for seed in range(6):
            teacher = reactive_teacher(n_obs, seed, world)
            w = teacher.world()
            for steps in sizes:
                yield (getattr(w, "name", type(w).__name__), seed, steps,
                       sample(teacher, steps, seed=100 * seed + steps, world=w).data)


#: The family, by name (factories: a grid world is built only when asked for).
FAMILY: dict[str, Callable[[], MemoryTeacher]] = {
    "flip": flip_teacher,
    "two-back": two_back_teacher,
    "random-switch": random_switch_teacher,
    "three-mode": three_mode_teacher,
    "grid-flip": grid_flip_teacher,
}


def _observation_flip(name: str, pi: np.ndarray, world) -> MemoryTeacher:
    """2 modes that flip whenever observation 2 is perceived, whatever the action (6-step
    episodes): the observation-flip teachers on either world."""
    T = np.zeros((2, 3, 3, 2))
    for s in range(2):
        for o in range(3):
            T[s, o, :, (1 - s) if o == 2 else s] = 1.0
    return MemoryTeacher(name, pi, T, np.array([1.0, 0.0]), world, 6)


def observation_flip_teacher() -> MemoryTeacher:
    """(a') 2 modes flipped by what the teacher perceives (observation 2), not by what it does."""
    return _observation_flip("observation-flip", np.array([
        [[0.7, 0.25, 0.05], [0.3, 0.6, 0.1], [0.2, 0.7, 0.1]],
        [[0.7, 0.05, 0.25], [0.3, 0.1, 0.6], [0.2, 0.1, 0.7]],
    ]), synthetic_world)


def left_flip_teacher() -> MemoryTeacher:
    """(a'') 2 modes flipped by left turns only; mode 1 goes forward far more often."""
    pi = np.array([
        [[0.5, 0.4, 0.1], [0.2, 0.6, 0.2], [0.1, 0.6, 0.3]],
        [[0.85, 0.05, 0.1], [0.6, 0.2, 0.2], [0.3, 0.3, 0.4]],
    ])
    return MemoryTeacher("left-flip", pi, _flip_T(2, 3, lambda s, a: 1 - s if a == 1 else s),
                         np.array([1.0, 0.0]), synthetic_world, 7)


def three_back_teacher() -> MemoryTeacher:
    """(b') mode = the observation perceived three steps back (2 observations): state (x, y, z),
    8 states; Pr(a | s, o) depends on x and o."""
    base = np.array([
        [[0.75, 0.2, 0.05], [0.2, 0.7, 0.1]],
        [[0.3, 0.05, 0.65], [0.1, 0.2, 0.7]],
    ])
    pi = np.zeros((8, 2, 3))
    T = np.zeros((8, 2, 3, 8))
    for s in range(8):
        pi[s] = base[s >> 2]
        for o in range(2):
            T[s, o, :, ((s << 1) & 7) | o] = 1.0
    return MemoryTeacher("three-back", pi, T, np.eye(8)[0], lambda: synthetic_world(2), 8)


def slow_switch_teacher() -> MemoryTeacher:
    """(c') random-switch's modes switching at half its rate (0.05 a step), 8-step episodes."""
    return replace(random_switch_teacher(0.05, 8), name="slow-switch")


def four_mode_teacher() -> MemoryTeacher:
    """(d') 4 modes, advanced by each turn (0 -> 1 -> 2 -> 3 -> 0)."""
    pi = np.array([
        [[0.7, 0.25, 0.05], [0.4, 0.5, 0.1], [0.1, 0.8, 0.1]],
        [[0.7, 0.05, 0.25], [0.4, 0.1, 0.5], [0.1, 0.1, 0.8]],
        [[0.3, 0.35, 0.35], [0.8, 0.1, 0.1], [0.2, 0.4, 0.4]],
        [[0.9, 0.05, 0.05], [0.1, 0.45, 0.45], [0.5, 0.25, 0.25]],
    ])
    return MemoryTeacher("four-mode", pi, _flip_T(4, 3, lambda s, a: s if a == 0 else (s + 1) % 4),
                         np.eye(4)[0], synthetic_world, 8)


def grid_observation_flip_teacher() -> MemoryTeacher:
    """(a') on the grid world: 2 modes flipped each time an obstacle is ``ahead`` (observation 2)."""
    return _observation_flip("grid-observation-flip", np.array([
        [[0.75, 0.2, 0.05], [0.2, 0.65, 0.15], [0.0, 0.8, 0.2]],
        [[0.75, 0.05, 0.2], [0.2, 0.15, 0.65], [0.0, 0.2, 0.8]],
    ]), GridHiddenWorld)


def second_right_flip_teacher() -> MemoryTeacher:
    """(a''') 2 modes flipped by every second right turn: the memory is the mode and a count of
    right turns (4 states), so the two states of a mode act alike until the next right turn."""
    pi_left = np.array([[0.6, 0.3, 0.1], [0.3, 0.5, 0.2], [0.1, 0.6, 0.3]])
    pi_right = np.array([[0.6, 0.1, 0.3], [0.3, 0.2, 0.5], [0.1, 0.3, 0.6]])

    def advance(s: int, a: int) -> int:  # s = 2 * mode + rights counted since the last flip
        if a != 2:
            return s
        mode, counted = divmod(s, 2)
        return 2 * (1 - mode) if counted else 2 * mode + 1

    return MemoryTeacher("second-right-flip", np.stack([pi_left, pi_left, pi_right, pi_right]),
                         _flip_T(4, 3, advance), np.eye(4)[0], synthetic_world, 8)


#: Teachers of the same four kinds with other structure, written after the learner was built:
#: a check that it generalises, not a target it was tuned on (docs/ppr.md, "Teachers it was not
#: built on"). The scripts take their names as they take the family's.
VARIANTS: dict[str, Callable[[], MemoryTeacher]] = {
    "observation-flip": observation_flip_teacher,
    "left-flip": left_flip_teacher,
    "three-back": three_back_teacher,
    "slow-switch": slow_switch_teacher,
    "four-mode": four_mode_teacher,
    "grid-observation-flip": grid_observation_flip_teacher,
    "second-right-flip": second_right_flip_teacher,
}
#: Every teacher by name: the family and its variants.
TEACHERS = FAMILY | VARIANTS


#: The worlds a teacher drawn at random may act in (:func:`random_teacher`), by the name its
#: own name ends with (none: ``ring3``).
RANDOM_WORLDS: dict[str, Callable[[], object]] = {
    "ring3": lambda: synthetic_world(3),
    "ring2": lambda: synthetic_world(2),
    "grid": GridHiddenWorld,
}


def random_teacher(seed: int, n_modes: int, move: float = 0.3, episode_length: int = 8,
                   world: str = "ring3") -> MemoryTeacher:
    """A teacher drawn at random, in the world ``world`` of :data:`RANDOM_WORLDS` (the synthetic
    ring of 3 or 2 observations, or the grid seen through ``obstacle``): ``n_modes`` modes,
    Pr(a | s, o) from a flat Dirichlet, and deterministic moves (its memory is a function of the
    history): after each (s, o, a) it moves, with probability ``move`` when drawn, to another mode
    drawn uniformly, else stays. Starts in mode 0. The same arguments give the same teacher, named
    as :func:`teacher_named` reads it back."""
    if n_modes < 1:
        raise UserInputError(f"n_modes must be at least 1, got {n_modes}")
    if not 0.0 <= move <= 1.0:
        raise UserInputError(f"move must be in [0, 1], got {move}")
    if episode_length < 1:
        raise UserInputError(f"episode_length must be at least 1, got {episode_length}")
    if world not in RANDOM_WORLDS:
        raise UserInputError(f"unknown world {world!r}; the worlds: {', '.join(RANDOM_WORLDS)}")
    rng = np.random.default_rng(seed)
    n_obs, n_act = len(RANDOM_WORLDS[world]().observations), len(ACTIONS)
    pi = rng.dirichlet(np.ones(n_act), size=(n_modes, n_obs))
    moves = rng.random((n_modes, n_obs, n_act)) < move
    other = (np.arange(n_modes)[:, None, None] + rng.integers(1, max(n_modes, 2), size=moves.shape)) % n_modes
    target = np.where(moves & (n_modes > 1), other, np.arange(n_modes)[:, None, None])
    T = np.eye(n_modes)[target]
    name = f"random-{n_modes}-{seed}" + "".join(
        part for part, default in ((f"-{world}", "-ring3"), (f"-len{episode_length}", "-len8"), (f"-move{float(move)!r}", "-move0.3"))
        if part != default)
    return MemoryTeacher(name, pi, T, np.eye(n_modes)[0], RANDOM_WORLDS[world], episode_length)


def _random_teacher_named(name: str) -> MemoryTeacher | None:
    """:func:`random_teacher` of a name ``random-K-SEED[-WORLD][-lenN][-moveP]``, or None."""
    parts = name.split("-")
    if len(parts) < 3 or parts[0] != "random" or not (parts[1].isdigit() and parts[2].isdigit()) or int(parts[1]) < 1:
        return None
    options: dict = {}
    for part in parts[3:]:
        try:
            if part in RANDOM_WORLDS and "world" not in options:
                options["world"] = part
            elif part.startswith("len") and "episode_length" not in options:
                options["episode_length"] = int(part[3:])
            elif part.startswith("move") and "move" not in options:
                options["move"] = float(part[4:])
            else:
                return None
        except ValueError:
            return None
    return random_teacher(int(parts[2]), int(parts[1]), **options)


def teacher_named(name: str) -> MemoryTeacher:
    """The teacher of :data:`TEACHERS` called ``name``, or the one :func:`random_teacher` names
    ``random-K-SEED`` (K modes, its seed), with ``-ring2`` or ``-grid`` after it for another world,
    ``-lenN`` for episodes of N steps and ``-moveP`` for the share of moves P; a
    :class:`UserInputError` says which names there are."""
    if name in TEACHERS:
        return TEACHERS[name]()
    teacher = _random_teacher_named(name)
    if teacher is not None:
        return teacher
    raise UserInputError(f"unknown teacher {name!r}; the family: {', '.join(FAMILY)}; its variants: "
                         f"{', '.join(VARIANTS)}; or random-K-SEED[-WORLD][-lenN][-moveP] (K modes, at "
                         f"least 1; WORLD one of {', '.join(RANDOM_WORLDS)})")


def bench_sets(name: str, sizes, trials: int):
    """The memory benchmark's sets (scripts/bench_memory_teachers.py, and the scripts that measure
    on the same ones): per size and trial, ``(teacher, steps, trial, train, test)``, the training
    sample seeded by ``1000 * trial + steps`` and one test stream of 3000 steps (seed 999), for
    the teacher :func:`teacher_named` gives (so scripts/random_teachers.py's too)."""
    teacher = teacher_named(name)
    world = teacher.world()
    test = sample(teacher, 3000, seed=999, world=world)
    for steps in sizes:
        for trial in range(trials):
            yield teacher, steps, trial, sample(teacher, steps, seed=1000 * trial + steps, world=world), test


def family_names(text: str) -> list[str]:
    """The teachers of :data:`TEACHERS` (the family and its variants) named in ``text``,
    comma-separated (the scripts' --teachers); a :class:`UserInputError` names the first unknown
    one."""
    names = text.split(",")
    unknown = [n for n in names if n not in TEACHERS]
    if unknown:
        raise UserInputError(f"unknown teacher {unknown[0]!r}; the family: {', '.join(FAMILY)}; "
                             f"its variants: {', '.join(VARIANTS)}")
    return names


def step_counts(text: str) -> list[int]:
    """Training sizes in steps, comma-separated (the scripts' --sizes), each at least 1."""
    try:
        sizes = [int(s) for s in text.split(",")]
    except ValueError:
        raise UserInputError(f"sizes must be comma-separated integers, got {text!r}") from None
    if min(sizes) < 1:
        raise UserInputError(f"sizes must be at least 1, got {text!r}")
    return sizes


def add_family_arguments(parser, teachers: str, sizes: str, trials: int) -> None:
    """--teachers, --sizes and --trials, as the scripts over the family take them."""
    parser.add_argument("--teachers", default=teachers, help=f"comma-separated names (default {teachers})")
    parser.add_argument("--sizes", default=sizes, help=f"comma-separated training steps (default {sizes})")
    parser.add_argument("--trials", type=int, default=trials, help=f"training sets per size (default {trials})")


def family_arguments(parser, args) -> tuple[list[str], list[int], int]:
    """The teachers, sizes and trials of :func:`add_family_arguments`, or the parser's one-line
    error (exit 2)."""
    try:
        names, sizes = family_names(args.teachers), step_counts(args.sizes)
    except UserInputError as e:
        parser.error(str(e))
    if args.trials < 1:
        parser.error("--trials must be at least 1")
    return names, sizes, args.trials


# ------------------------------------------------------------------------------- sampling


@dataclass
class Sample:
    """Episodes, the learner-view truth per step (``distributions``) and the teacher's true modes."""

    data: EpisodeSet
    distributions: list[np.ndarray]
    modes: list[np.ndarray]


def sample(teacher: MemoryTeacher, steps: int, seed: int, world=None) -> Sample:
    """``steps // episode_length`` episodes (at least one), each from a reset of world and teacher;
    vectorised over episodes, the loop runs over the steps of one episode."""
    world = world if world is not None else teacher.world()
    rng = np.random.default_rng(seed)
    L = teacher.episode_length
    n = max(steps // L, 1)
    K, n_act = teacher.pi.shape[0], teacher.pi.shape[2]
    obs, act, mode = (np.empty((n, L), np.int64) for _ in range(3))
    dist = np.empty((n, L, n_act))
    w = world.reset(n, rng)
    s = _draw(np.broadcast_to(teacher.b0, (n, K)), rng)
    b = np.broadcast_to(teacher.b0, (n, K)).copy()
    for t in range(L):
        o = world.observe(w, rng)
        a = _draw(teacher.pi[s, o], rng)
        obs[:, t], act[:, t], mode[:, t] = o, a, s
        dist[:, t] = np.einsum("ns,nsa->na", b, teacher.pi[:, o].transpose(1, 0, 2))
        b = _filter_step(teacher.pi, teacher.T, b, o, a)
        s = _draw(teacher.T[s, o, a], rng)
        w = world.step(w, a, rng)
    data = EpisodeSet(list(world.observations), list(ACTIONS[:n_act]),
                      [np.stack([obs[i], act[i]], axis=1) for i in range(n)],
                      meta={"teacher": teacher.name, "steps": n * L, "seed": seed})
    return Sample(data, list(dist), list(mode))


def _filter_step(pi, T, b, o, a) -> np.ndarray:
    """The Bayes filter over modes after (o, a), rows of ``b`` one per episode."""
    like = pi[:, o, a].T  # (n, K)
    nb = np.einsum("ns,nst->nt", b * like, T[:, o, a].transpose(1, 0, 2))
    tot = nb.sum(axis=1, keepdims=True)
    return np.where(tot > 0, nb / np.where(tot > 0, tot, 1.0), b)


# ------------------------------------------------------------------------------- the oracle


class BeliefPolicy(PolicyModel):
    """Pr(a | h, o) = sum_s b(s | h) pi[s, o, a] with the exact filter of T: a teacher's policy
    as the learner sees it (with the true pi it is the truth; with counted pi the oracle)."""

    def __init__(self, observations, actions, pi, T, b0) -> None:
        self.observations, self.actions = list(observations), list(actions)
        self.pi, self.T, self.b0 = np.asarray(pi, float), np.asarray(T, float), np.asarray(b0, float)
        self._b = self.b0.copy()

    def reset(self) -> None:
        self._b = self.b0.copy()

    def predict(self, observation: int) -> np.ndarray:
        return self._b @ self.pi[:, observation]

    def update(self, observation: int, action: int) -> None:
        self._b = _filter_step(self.pi, self.T, self._b[None], np.array([observation]),
                               np.array([action]))[0]

    def to_json(self) -> dict:
        raise NotImplementedError("a test oracle is not saved")


def oracle(teacher: MemoryTeacher, train: Sample) -> BeliefPolicy:
    """Counting that knows the teacher's state: Pr(a | s, o) counted at the true modes (an
    (s, o) never seen: the frequency of a after o), run through the teacher's exact filter."""
    K, n_obs, n_act = teacher.pi.shape
    counts = np.zeros((K, n_obs, n_act))
    for e, m in zip(train.data.episodes, train.modes):
        np.add.at(counts, (m, e[:, 0], e[:, 1]), 1.0)
    per_obs = counts.sum(axis=0)
    fallback = np.where(per_obs.sum(1, keepdims=True) > 0,
                        per_obs / np.maximum(per_obs.sum(1, keepdims=True), 1), 1.0 / n_act)
    tot = counts.sum(axis=2, keepdims=True)
    pi = np.where(tot > 0, counts / np.maximum(tot, 1), fallback[None])
    return BeliefPolicy(train.data.observations, train.data.actions, pi, teacher.T, teacher.b0)


def teacher_as_fsc(teacher: MemoryTeacher, observations, actions):
    """The teacher as an ``fsc-model`` of modes x observations states, (s, o) -> index s |O| + o:
    it emits pi[s, o] and moves to (s', o') with probability T[s, o, a, s'] (o' being what the
    world shows next), so its predictions are the truth's (the start of ``em_controller_class``).
    The layout is the mode controller's own (``ModeControllerEM.layout``)."""
    from learning.baum_welch import ModeControllerEM
    from learning.fsc import FSCModel

    K, n_obs, n_act = teacher.pi.shape
    initial, psi, eta = ModeControllerEM.layout(teacher.b0, teacher.pi.reshape(K * n_obs, n_act), teacher.T)
    return FSCModel(observations, actions, initial, psi, eta)


def em_controller_class(teacher, data, max_iter: int = 2000, tol: float = 1e-10, random_starts: int = 0):
    """The maximum-likelihood controller of the family's form (K modes, pi[s, o, a], T[s, o, a,
    s'] and the first mode's b0 free) on ``data``, by EM started at the teacher's own (pi, T, b0):
    the learner's mode controller (:class:`learning.baum_welch.ModeControllerEM`, no smoothing),
    started at the truth, as an ``fsc-model`` (``teacher_as_fsc``'s layout). Given the teacher's
    number of modes and a start at the truth, it is the best a learner that knows no more of the
    teacher's structure can expect (scripts/memory_bound.py). With ``random_starts`` R > 0, the
    same fit from R random starts instead (the learner's EM seed), the most likely kept: what it
    loses against the start at the truth is EM's local optima."""
    from learning.baum_welch import ModeControllerEM
    from learning.ppr_select import EM_SEED

    if random_starts:
        start = {"n_restarts": random_starts, "seed": EM_SEED}
    else:
        start = {"init": teacher_as_fsc(teacher, data.observations, data.actions)}
    return ModeControllerEM(n_modes=teacher.pi.shape[0], smoothing=0.0, max_iter=max_iter, tol=tol,
                            **start).fit(data).model_
