"""Motion primitives: accuracy, refusal, actuator faults (seeded or supplied), time-out and the
random-walk robustness check."""

import math

import pytest

from sim.bullet.primitives import MotionLimits, StopTolerance, wrap
from sim.bullet.robustness import TILT_LIMIT, random_walk
from sim.bullet.twin import BulletTwin
from sim.core import HEADING_STEPS, Action

TOL = StopTolerance()
#: the north-east room: every heading is free two cells around (14, 15)
OPEN = (14, 15)


@pytest.fixture()
def twin():
    t = BulletTwin(seed=0)
    yield t
    t.close()


def pose_error(twin, x, y, k):
    px, py, yaw = twin.pose()
    cx, cy = twin.world.cell_centre(x, y)
    return math.hypot(px - cx, py - cy), abs(wrap(yaw - k * math.pi / 4))


@pytest.fixture(scope="module", params=["accurate", "fast"])
def profile_twin(request):
    """A twin per physics profile: the reference and the default."""
    t = BulletTwin(seed=0, physics=request.param)
    yield t
    t.close()


def within_band(twin, d, h) -> bool:
    """Within the profile's own stopping band (along the line it drives, the cross-track error
    adds a few millimetres: 1 cm and 0.5 degree for accurate, 2 cm and 1.5 degrees for fast)."""
    phys = twin.world.physics
    return d < phys.stop_distance and h < phys.stop_heading


def test_forward_reaches_the_next_cell_centre(profile_twin):
    twin = profile_twin
    x, y = OPEN
    for k in range(8):
        twin.place(x, y, k)
        out = twin.act(Action.FORWARD, success=True)
        dx, dy = HEADING_STEPS[k]
        assert out.outcome == "moved" and twin.state() == (x + dx, y + dy, k)
        d, h = pose_error(twin, x + dx, y + dy, k)
        assert within_band(twin, d, h), (k, d, math.degrees(h))
        # a realistic chair: 1.25 m (or 1.77 m) at <= 1.2 m/s and 1 m/s^2 takes 2.2 to 3 s (the
        # fast profile stops up to 2 cm short or past, passing at < 0.1 m/s: 2.1 s)
        assert 2.1 <= out.sim_time <= 3.0
        assert out.max_tilt < math.radians(2.0)


@pytest.mark.parametrize("action, dk", [(Action.LEFT, 1), (Action.RIGHT, -1)])
def test_turns_by_45_degrees_in_place(profile_twin, action, dk):
    twin = profile_twin
    x, y = OPEN
    for k in range(8):
        twin.place(x, y, k)
        out = twin.act(action, success=True)
        assert out.outcome == "moved" and twin.state() == (x, y, (k + dk) % 8)
        d, h = pose_error(twin, x, y, (k + dk) % 8)
        assert within_band(twin, d, h), (k, d, math.degrees(h))
        assert 0.9 <= out.sim_time <= 1.6


def test_refused_forward_does_nothing_whatever_the_draw(twin):
    twin.place(1, 18, 2)  # waypoint A facing the north wall
    before = twin.pose()
    out = twin.act(Action.FORWARD, success=True)
    assert out.outcome == "refused" and out.sim_time == 0.0 and twin.pose() == before
    twin.place(2, 13, 3)  # the scan's `ahead` is the grid's rule here too
    world_blocked = twin.map.forward_blocked(2, 13, 3)
    assert twin.reading().ahead == world_blocked


def test_diagonal_rule_refuses_a_cut_corner():
    from sim.maps import parse_map

    grid_map = parse_map("#####\n#...#\n#.#.#\n#...#\n#####\n", "<corner>")
    t = BulletTwin(grid_map)
    try:
        t.place(1, 1, 1)  # NE to (2, 2) is the wall; and from (1, 3) SE cuts past it
        assert t.act(Action.FORWARD, success=True).outcome == "refused"
        t.place(3, 1, 3)
        assert t.act(Action.FORWARD, success=True).outcome == "refused"
        t.place(1, 2, 1)  # NE to (2, 3) cuts past the wall (2, 2)
        assert grid_map.forward_blocked(1, 2, 1)
        assert t.act(Action.FORWARD, success=True).outcome == "refused"
        assert t.state() == (1, 2, 1)
    finally:
        t.close()


def test_fault_does_nothing_and_draws_are_seeded():
    a, b = BulletTwin(seed=3, success_prob=0.5), BulletTwin(seed=3, success_prob=0.5)
    try:
        for t in (a, b):
            t.place(*OPEN, 0)
        outcomes = []
        for _ in range(12):
            before = a.pose()
            oa, ob = a.act(Action.LEFT), b.act(Action.LEFT)
            assert oa.outcome == ob.outcome
            if oa.outcome == "fault":
                assert a.pose() == before and oa.sim_time == 0.0
            outcomes.append(oa.outcome)
        assert "fault" in outcomes and "moved" in outcomes
    finally:
        a.close()
        b.close()


def test_supplied_fault_draw_overrides_the_generator(twin):
    twin.place(*OPEN, 0)
    before = twin.pose()
    assert twin.act(Action.FORWARD, success=False).outcome == "fault"
    assert twin.pose() == before
    twin_zero = BulletTwin(success_prob=0.0)
    try:
        twin_zero.place(*OPEN, 0)
        assert twin_zero.act(Action.LEFT, success=True).outcome == "moved"
        assert twin_zero.act(Action.LEFT).outcome == "fault"
    finally:
        twin_zero.close()


def test_time_out_returns_to_the_start_cell():
    """Motors too weak to move the chair: the forward gives up and the state is unchanged."""
    t = BulletTwin(limits=MotionLimits(max_speed=0.05))  # 1.25 m would take 25 s > time-out
    try:
        t.place(*OPEN, 0)
        out = t.act(Action.FORWARD, success=True)
        assert out.outcome == "timeout" and t.state() == (*OPEN, 0)
    finally:
        t.close()


def test_bad_action_and_bad_place(twin):
    with pytest.raises(ValueError):
        twin.act(3)
    with pytest.raises(ValueError):
        twin.place(0, 0, 0)
    with pytest.raises(ValueError):
        twin.place(*OPEN, 8)


@pytest.mark.parametrize("physics, primitives", [("fast", 400), ("accurate", 40)])
def test_random_walk_robustness(physics, primitives):
    """10^4 primitives: scripts/bench_bullet.py."""
    twin = BulletTwin(seed=0, physics=physics)
    try:
        report = random_walk(twin, primitives, seed=11)
    finally:
        twin.close()
    assert report.ok, report.failures[:5]
    assert report.max_position_error < TOL.position and report.max_heading_error < TOL.heading
    assert report.max_tilt < TILT_LIMIT
    assert set(report.outcomes) <= {"moved", "fault", "refused"}
    assert report.outcomes["moved"] > 0.6 * primitives
    assert len(report.states) == primitives


def test_a_forward_the_scan_wrongly_clears_meets_the_wall_and_returns():
    """Every beam through the walls (pass_through 1): the chair drives into the wall, gives up
    (stuck, or at the time-out) and returns to its start pose; the state is unchanged, as for a
    refusal."""
    t = BulletTwin(noise={"pass_through": 1.0}, seed=0)
    try:
        for start in [(1, 18, 2), (1, 18, 3), (2, 13, 5)]:
            t.place(*start)
            assert t.reading().ahead is False  # the blinded scan sees no wall
            out = t.act(Action.FORWARD, success=True)
            assert out.outcome == "timeout" and t.state() == start
            d, h = pose_error(t, *start)
            assert d < TOL.position and h < TOL.heading
            assert out.sim_time < 16.0  # at most the 8 s time-out and the way back
    finally:
        t.close()
