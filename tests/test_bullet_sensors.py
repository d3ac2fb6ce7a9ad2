"""Ideal sensing equals the grid's observation tables: on hand-placed poses, on every free state
of the default map, off-centre within the stopping tolerance, and on other maps."""

import math

import numpy as np
import pytest

from sim.bullet.calibrate import observation_ids
from sim.bullet.sensors import Reading, discretise
from sim.bullet.twin import BulletTwin
from sim.maps import parse_map
from sim.world import OBSERVATION_MODELS, GridWorld

MODELS = OBSERVATION_MODELS

#: diagonal walls with free orthogonal cells, a cut corner, a one-cell pillar, a corridor end
TRICKY = """
#########
#.......#
#.#...#.#
#...#...#
#.#....##
#.......#
#########
"""


@pytest.fixture(scope="module")
def default_twin():
    twin = BulletTwin()
    yield twin
    twin.close()


def agreement(twin: BulletTwin, world: GridWorld, jitter: float = 0.0, seed: int = 0,
              batch: bool = True) -> list:
    """Every state of ``world``: the chair placed at its cell centre (``jitter`` m and up to 2
    degrees per 3 cm off), the sensor's pose read from the placed chair, and the scan's
    observations against the grid's. ``batch``: the scans of all the states in one
    ``read_batch`` (what a single ``observe`` computes, tested below), else one ``observe`` each."""
    rng = np.random.default_rng(seed)
    poses, wrong = [], []
    for s in range(world.n_states):
        x, y, k = world.state_tuple(s)
        cx, cy = twin.world.cell_centre(x, y)
        a, d = rng.uniform(0, 2 * math.pi), rng.uniform(0, jitter)
        yaw = k * math.pi / 4 + rng.uniform(-1, 1) * jitter * math.radians(2.0) / 0.03
        twin.place_pose(cx + d * math.cos(a), cy + d * math.sin(a), yaw)
        if batch:
            poses.append(twin.chair.sensor_pose())
            continue
        for model in MODELS:
            if twin.observe(model) != world.observations[model][s]:
                wrong.append((x, y, k, model))
    if batch:
        ids = observation_ids(*twin.scanner.read_batch(np.array(poses)))
        for model in MODELS:
            for s in np.flatnonzero(ids[model] != world.observations[model]):
                wrong.append((*world.state_tuple(int(s)), model))
    return wrong


def test_every_free_state_of_the_default_map(default_twin):
    world = GridWorld(default_twin.map)
    assert agreement(default_twin, world, batch=False) == []  # the twin's own path, scan by scan


def test_a_batch_of_scans_reads_what_single_scans_read(default_twin):
    """The other maps and poses below are scanned in one batch: the same readings as one scan at
    a time (200 states, off-centre; with noise the draws come per chunk: tests/test_sensor_model.py)."""
    world = GridWorld(default_twin.map)
    rng = np.random.default_rng(5)
    poses = []
    for s in rng.choice(world.n_states, 200, replace=False):
        x, y, k = world.state_tuple(int(s))
        cx, cy = default_twin.world.cell_centre(x, y)
        default_twin.place_pose(cx + rng.uniform(-0.03, 0.03), cy + rng.uniform(-0.03, 0.03), k * math.pi / 4)
        poses.append(default_twin.chair.sensor_pose())
    batch = default_twin.scanner.read_batch(np.array(poses))
    single = [default_twin.scanner.read(*p) for p in poses]
    assert [(r.heading, r.neighbors, r.ahead, r.near) for r in single] == list(zip(*(b.tolist() for b in batch)))


def test_off_centre_within_the_stopping_tolerance(default_twin):
    """3 cm and 2 degrees off: still the grid's observations."""
    world = GridWorld(default_twin.map)
    assert agreement(default_twin, world, jitter=0.03, seed=1) == []


@pytest.mark.parametrize("cell_size", [1.0, 1.525])
def test_other_cell_sizes(cell_size):
    twin = BulletTwin(cell_size=cell_size)
    try:
        assert agreement(twin, GridWorld(twin.map), jitter=0.03, seed=3) == []
    finally:
        twin.close()


def test_hand_placed_poses_on_a_tricky_map():
    grid_map = parse_map(TRICKY.strip("\n") + "\n", "<tricky>")
    world = GridWorld(grid_map)
    twin = BulletTwin(grid_map)
    try:
        # diagonal into a wall, cut corners both sides, a wall ahead, a cut corner one move on
        cases = [(1, 1, 1), (3, 2, 3), (3, 3, 7), (5, 3, 5), (5, 4, 0), (7, 3, 6), (5, 2, 1), (3, 4, 0)]
        expected_obstacle = [2, 2, 2, 2, 2, 2, 1, 0]
        for (x, y, k), want in zip(cases, expected_obstacle):
            assert world.observations["obstacle"][world.state_index(x, y, k)] == want
        for x, y, k in cases:
            s = world.state_index(x, y, k)
            twin.place(x, y, k)
            for model in MODELS:
                assert twin.observe(model) == world.observations[model][s], (x, y, k, model)
        assert agreement(twin, world) == []
    finally:
        twin.close()


def test_explicit_reading_of_one_pose(default_twin):
    """Waypoint A (1, 18), the north-west room's corner, facing east: walls NE, N, NW, W, SW."""
    default_twin.place(1, 18, 0)
    r = default_twin.reading()
    assert r.neighbors == (1 << 1) | (1 << 2) | (1 << 3) | (1 << 4) | (1 << 5)
    assert (r.obstacle, r.heading_ahead) == (0, 0)
    default_twin.place(1, 18, 2)  # facing north: the wall is right ahead
    assert default_twin.observe("obstacle") == 2 and default_twin.observe("heading-ahead") == 5


def test_random_maps():
    rng = np.random.default_rng(7)
    for trial in range(2):
        walls = rng.random((12, 12)) < 0.25
        walls[0] = walls[-1] = walls[:, 0] = walls[:, -1] = True
        text = "\n".join("".join("#" if walls[11 - i, j] else "." for j in range(12)) for i in range(12))
        grid_map = parse_map(text + "\n", f"<random {trial}>")
        world = GridWorld(grid_map)
        twin = BulletTwin(grid_map)
        try:
            assert agreement(twin, world, jitter=0.03, seed=trial) == []
        finally:
            twin.close()


def test_a_free_diagonal_between_two_walls_is_seen():
    """Walls meeting only at a corner: the ring cannot see the free diagonal cell behind them,
    the corner beam sees it through the gap of the walls' set-backs (docs/bullet.md)."""
    grid_map = parse_map("#####\n#.#.#\n##..#\n#...#\n#####\n", "<pinch>")
    world = GridWorld(grid_map)
    twin = BulletTwin(grid_map)
    try:
        # SE of (1, 3) is the free cell (2, 2), between the walls (2, 3) and (1, 2)
        twin.place(1, 3, 0)
        truth = int(world.observations["neighbors"][world.state_index(1, 3, 0)])
        assert not truth >> 7 & 1 and twin.observe("neighbors") == truth
        x, y, yaw = twin.pose()
        ranges, hit = twin.scanner.cast(x, y, yaw)  # the ring alone, without the corner beams
        free = twin.scanner.free_cells(x, y, yaw, ranges, hit, np.ones(len(ranges), bool),
                                       twin.scanner.offsets)
        assert not free[2 - 1, 2 + 1]
        assert agreement(twin, world) == []
        assert agreement(twin, world, jitter=0.03, seed=2) == []
    finally:
        twin.close()


def test_discretise_rules():
    free = np.ones((5, 5), dtype=bool)
    assert discretise(free, 1) == Reading(1, 0, False, False)
    free[2 + 1, 2 + 0] = False  # the cell north of the chair is a wall
    r = discretise(free, 1)
    assert r.neighbors == 1 << 2 and r.ahead and r.obstacle == 2  # NE cuts the N corner
    r = discretise(free, 0)
    assert not r.ahead and not r.near and r.obstacle == 0
    free[:] = True
    free[2 + 2, 2 + 1] = False  # (1, 2): cut corner from (1, 1) heading NE
    r = discretise(free, 1)
    assert (r.ahead, r.near, r.obstacle, r.heading_ahead) == (False, True, 1, 2)
