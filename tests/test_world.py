import numpy as np
import pytest

from sim.core import Action
from tests.conftest import small_world

# y = 3 is the top line. The wall at (3, 2) makes cut corners for diagonal moves around it.
SMALL = """
######
#....#
#..#.#
#....#
######
"""


def test_state_indexing_round_trip(world):
    for s in range(0, world.n_states, 37):
        assert world.state_index(*world.state_tuple(s)) == s
    assert world.n_states == 2200
    with pytest.raises(ValueError):
        world.state_index(0, 0, 0)


def test_forward_turns_and_blocking():
    w = small_world(SMALL)
    s = w.state_index(1, 1, 0)
    assert w.state_tuple(w.next_state[s, Action.FORWARD]) == (2, 1, 0)
    assert w.state_tuple(w.next_state[s, Action.LEFT]) == (1, 1, 1)
    assert w.state_tuple(w.next_state[s, Action.RIGHT]) == (1, 1, 7)
    # into the west wall: no effect
    s = w.state_index(1, 1, 4)
    assert w.next_state[s, Action.FORWARD] == s
    # diagonal NE from (2, 1) targets (3, 2), a wall
    s = w.state_index(2, 1, 1)
    assert w.next_state[s, Action.FORWARD] == s
    # diagonal NE from (2, 2): target (3, 3) is free but (3, 2) is a wall -> a cut corner, blocked
    s = w.state_index(2, 2, 1)
    assert w.next_state[s, Action.FORWARD] == s
    # diagonal NW from (4, 1): target (3, 2) wall
    assert w.next_state[w.state_index(4, 1, 3), Action.FORWARD] == w.state_index(4, 1, 3)
    # diagonal SE from (2, 3): (3, 3) free, (2, 2) free, target (3, 2) wall
    assert w.next_state[w.state_index(2, 3, 7), Action.FORWARD] == w.state_index(2, 3, 7)
    # a free diagonal
    s = w.state_index(1, 1, 1)
    assert w.state_tuple(w.next_state[s, Action.FORWARD]) == (2, 2, 1)


def test_observation_rules():
    w = small_world(SMALL)
    obstacle = w.observations["obstacle"]
    assert obstacle[w.state_index(1, 1, 4)] == 2  # wall ahead
    assert obstacle[w.state_index(3, 1, 0)] == 1  # (4, 1) then the wall
    assert obstacle[w.state_index(1, 1, 0)] == 0  # (2, 1), (3, 1), (4, 1): clear after one move
    assert obstacle[w.state_index(1, 2, 0)] == 1  # (2, 2) then the wall (3, 2)
    assert obstacle[w.state_index(2, 2, 1)] == 2  # cut corner counts as ahead
    neighbors = w.observations["neighbors"]
    # around (2, 2): E (3, 2) wall -> bit 0; the others free
    assert neighbors[w.state_index(2, 2, 5)] == 1
    # around (1, 1): E free, NE free, N free, NW wall, W wall, SW wall, S wall, SE wall
    assert neighbors[w.state_index(1, 1, 0)] == sum(1 << k for k in (3, 4, 5, 6, 7))
    assert len({neighbors[w.state_index(1, 1, k)] for k in range(8)}) == 1  # heading-free
    ha = w.observations["heading-ahead"]
    assert ha[w.state_index(1, 1, 4)] == 2 * 4 + 1
    assert ha[w.state_index(1, 1, 0)] == 0


def test_transition_probabilities(world):
    for a, m in enumerate(world.transition_matrices):
        rows = np.asarray(m.sum(axis=1)).ravel()
        assert np.allclose(rows, 1.0)
        s = world.state_index(10, 10, 0)
        t = world.next_state[s, a]
        if t != s:
            assert m[s, t] == pytest.approx(0.9) and m[s, s] == pytest.approx(0.1)


def test_success_probability_is_sampled():
    w = small_world(SMALL, success_prob=0.7)
    rng = np.random.default_rng(0)
    s = w.state_index(1, 1, 0)
    moved = np.mean([w.sample_step(s, Action.LEFT, rng) != s for _ in range(20000)])
    assert moved == pytest.approx(0.7, abs=0.015)


def test_default_map_observation_counts(world):
    for model, size in (("obstacle", 3), ("neighbors", 256), ("heading-ahead", 16)):
        o = world.observations[model]
        assert o.min() >= 0 and o.max() < size
    assert set(np.unique(world.observations["heading-ahead"])) == set(range(16))


@pytest.mark.parametrize("seed", range(6))
def test_tables_built_with_numpy_match_the_map_cell_by_cell(seed):
    from sim.core import HEADING_STEPS, turn
    from sim.maps import parse_map, random_map_text
    from sim.world import GridWorld

    grid = parse_map(random_map_text(seed, width=9 + seed, height=7 + seed % 3, density=0.3), "<random>")
    world = GridWorld(grid)
    assert world.cells == grid.free_cells()
    for s in range(world.n_states):
        x, y, k = world.state_tuple(s)
        assert world.state_index(x, y, k) == s and world.cells[s // 8] == (x, y)
        blocked = grid.forward_blocked(x, y, k)
        dx, dy = (int(v) for v in HEADING_STEPS[k])
        ahead = s if blocked else world.state_index(x + dx, y + dy, k)
        assert world.next_state[s].tolist() == [ahead, world.state_index(x, y, turn(k, 1)),
                                                world.state_index(x, y, turn(k, 2))]
        near = not blocked and grid.forward_blocked(x + dx, y + dy, k)
        assert world.observe(s, "obstacle") == (2 if blocked else 1 if near else 0)
        walls = sum(grid.is_wall(x + int(hx), y + int(hy)) << j for j, (hx, hy) in enumerate(HEADING_STEPS))
        assert world.observe(s, "neighbors") == walls
        assert world.observe(s, "heading-ahead") == 2 * k + blocked
