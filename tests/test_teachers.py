import numpy as np
import pytest

from sim.core import N_HEADINGS
from sim.maps import load_route
from sim.rollout import teacher_steps
from sim.teachers import (
    OBSTACLE_ABNORMAL,
    OBSTACLE_NORMAL,
    RouteTeacher,
    corner_teacher,
    obstacle_teacher,
)


def test_obstacle_tables_are_figure_2():
    assert OBSTACLE_NORMAL.tolist() == [[0.8, 0.1, 0.1], [0.1, 0.45, 0.45], [0.0, 0.5, 0.5]]
    assert np.allclose(OBSTACLE_ABNORMAL, [[1 / 3] * 3, [1 / 3] * 3, [0, 0.5, 0.5]])


@pytest.mark.parametrize("abnormal", [False, True])
def test_obstacle_teacher_is_reactive_and_writes_fsc(world, abnormal):
    teacher = obstacle_teacher(world, abnormal)
    rng = np.random.default_rng(0)
    obs = world.observations["obstacle"]
    o, a, d, st = teacher_steps(world, teacher, obs, 5, rng, 500)
    table = OBSTACLE_ABNORMAL if abnormal else OBSTACLE_NORMAL
    assert np.array_equal(d, table[o])
    assert not np.any(a[o == 2] == 0)  # never forward into an obstacle
    fsc = teacher.to_fsc_json()
    assert fsc["format"] == "fsc-model" and fsc["observations"] == ["clear", "near", "ahead"]
    eta = np.array(fsc["eta"])
    assert eta.shape == (3, 3, 3, 3) and np.allclose(eta.sum(-1), 1)
    assert np.allclose(np.array(fsc["psi"]), table)


def test_route_teacher_follows_the_chain(world):
    route = load_route(world.map, world.map.path)
    rng = np.random.default_rng(3)
    for _, _, cells in route.segments[:4]:
        teacher = RouteTeacher(world, cells)
        x, y = cells[0]
        for k in range(8):
            o, a, d, st = teacher_steps(world, teacher, world.observations["neighbors"],
                                        world.state_index(x, y, k), rng, 1000, goal_cell=cells[-1])
            visited = [world.cells[s // N_HEADINGS] for s in st]
            assert visited[-1] == cells[-1]
            assert set(visited) <= set(cells)
            assert np.allclose(d.sum(1), 1) and np.all(d[np.arange(len(a)), a] > 0)
    # a half-turn is left or right with probability 1/2 each
    teacher = RouteTeacher(world, route.segments[0][2])
    x, y = route.segments[0][2][0]
    heading_to_next = 0  # A -> (2, 18) is east
    assert teacher.distribution(world.state_index(x, y, (heading_to_next + 4) % 8)).tolist() == [0, 0.5, 0.5]
    assert teacher.distribution(world.state_index(x, y, 2)).tolist() == [0, 0, 1]
    assert teacher.distribution(world.state_index(x, y, 0)).tolist() == [1, 0, 0]


def test_corner_teacher_reaches_f(world):
    route = load_route(world.map, world.map.path)
    e, f = route.segments[-1][2][0], route.segments[-1][2][-1]
    teacher = corner_teacher(world)
    rng = np.random.default_rng(7)
    runs, reached, paths = 200, 0, set()
    for i in range(runs):
        start = world.state_index(*e, i % 8)
        o, a, d, st = teacher_steps(world, teacher, world.observations["heading-ahead"], start, rng, 200,
                                    goal_cell=f)
        reached += world.cells[st[-1] // N_HEADINGS] == f
        paths.add(tuple(dict.fromkeys(world.cells[s // N_HEADINGS] for s in st)))
    assert reached / runs >= 0.95
    assert len(paths) > 5  # it takes different paths


def test_corner_teacher_policy_has_rank_two(world):
    """Two histories that end in the same observation (north, clear) but differ in the teacher's
    phase give independent rows on the tests (N-clear, forward) and (N-clear, right)."""
    teacher = corner_teacher(world)
    n_clear = 2 * 2 + 0

    def row(history):
        z = int(np.argmax(teacher.initial[history[0][0] if history else n_clear]))
        for (_o, a), (o_next, _) in zip(history, history[1:] + [(n_clear, None)]):
            z = int(np.argmax(teacher.eta[z, a, o_next]))
        return teacher.psi[z][[0, 2]]  # Pr(forward), Pr(right) on the observation north-clear

    empty = row([])
    switched = row([(n_clear, 2)])  # it chose to switch to east, but the turn failed
    matrix = np.array([empty, switched])
    assert np.linalg.matrix_rank(matrix, tol=1e-9) == 2
    assert empty.tolist() == [0.8, 0.2] and switched.tolist() == [0.0, 1.0]
    fsc = teacher.to_fsc_json()
    assert np.array(fsc["eta"]).shape == (32, 3, 16, 32)
