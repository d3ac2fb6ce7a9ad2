"""Issue 13's targets on fixed seeds (scripts/bench_drive.py prints the same figures; the measured
table is in docs/driving.md)."""

import pytest

from learning.ppr_learn import PPRLearner
from sim.rollout import obstacle_protocol
from wheelchair_ppr.experiments.driving import bullet_agreement, obstacle_imitation, shared_control

# one worker builds the module's fixtures once (make test runs with --dist loadgroup)
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("drive_targets")]


def test_obstacle_imitation_is_as_close_as_the_sampling_noise(world):
    r = obstacle_imitation(world, trials=5)
    assert r["tm_action_tv"] - r["tt_action_tv"] <= 0.03
    assert r["tm_occupancy_tv"] - r["tt_occupancy_tv"] <= 0.02
    # Figure 2's teacher never drives forward at "ahead", and neither does the model learned from it
    assert r["teacher_bumps"] == 0.0 and r["model_bumps"] == 0.0
    # the informative hazard: forwards at "near"
    assert abs(r["model_approaches"] - r["teacher_approaches"]) <= 0.1 * r["teacher_approaches"]


@pytest.mark.parametrize("takeover", ["drive", "stop"])
def test_shared_control(world, takeover):
    s = shared_control(world, 200, takeover=takeover)
    assert s["median_takeover_delay"] <= 6 and s["takeover_never"] <= 0.01 * s["seeds"]
    assert s["bumps_abnormal"] <= 0.5 * s["bumps_abnormal_unassisted"]  # both 0: see docs/driving.md
    assert s["mean_abnormal_steps_by_user"] <= 15
    assert s["approaches_abnormal"] < s["approaches_abnormal_unassisted"]
    # false takeovers are the detector's own false alarms: about as often as without assistance,
    # a third of them in the first 10 steps from the prior of 1/2
    assert abs(s["runs_with_false_takeover"] - s["runs_with_false_alarm_unassisted"]) <= 0.1
    assert s["false_takeovers_in_first_10_steps"] >= 0.2 * s["false_takeovers_per_run"] * s["seeds"]


def test_a_confident_prior_removes_the_early_false_takeovers(world):
    s = shared_control(world, 200, prior=(0.98, 0.02))
    assert s["false_takeovers_in_first_10_steps"] <= 0.05 * s["seeds"]
    # measured 6.5: the early false takeovers it removes no longer count as detections at step 75
    assert s["median_takeover_delay"] <= 8


def test_bullet_drive_is_the_grid_drive_on_1000_steps(world):
    model = PPRLearner().fit(obstacle_protocol(3000, 1, world=world).data).model_
    r = bullet_agreement(world, model, 1000)
    assert r["action_agreement"] == 1.0 and r["state_agreement"] == 1.0


@pytest.fixture(scope="module")
def reach(world):
    from wheelchair_ppr.experiments.driving import pathfinding_reach

    return pathfinding_reach(world, 40, (101,), 100)


def test_e_to_f_reach_rate(reach):
    assert reach["E-F"]["ppr"]["reach_rate"] >= 0.9
    assert abs(reach["E-F"]["ppr"]["reach_rate"] - reach["E-F"]["floor"]["reach_rate"]) <= 0.05


@pytest.mark.parametrize("segment", ["A-B", "D-E"])
def test_why_the_route_segments_miss(reach, segment):
    """The target (within 5 points of the floor) is missed on A-B and D-E; this pins why
    (docs/driving.md, training seed 101, 100 runs; B-C missed too until session 5, see below). The teacher always arrives, but the floor, the
    best prediction from the chair's view, rarely does (at most 0.6), and most of its arrivals
    come after it has left the states the training data visit (its support): it recovers with
    knowledge the data do not hold. The default PPR leaves the support in nearly every run and
    arrives less often than the floor."""
    per = reach[segment]
    floor, ppr = per["floor"], per["ppr"]
    assert per["teacher"]["reach_rate"] == 1.0 and per["teacher"]["left_support"] == 0.0
    assert floor["reach_rate"] <= 0.6  # measured 0.13 to 0.31
    assert floor["arrivals_after_leaving"] >= 0.6  # measured 0.74 to 0.92
    assert ppr["left_support"] >= 0.75  # measured 0.93 to 1.00
    assert ppr["reach_rate"] < floor["reach_rate"]


@pytest.mark.parametrize("segment", ["A-B", "B-C", "D-E"])
def test_where_it_misses_the_floor_s_advantage_is_knowledge_the_data_do_not_hold(reach, segment):
    """Told the teacher's policy and the world's transitions only at the states the training data
    visit, the floor drops to about the PPR's reach (measured A-B 0.03 against the PPR's 0.01,
    B-C 0.16 against 0.17, D-E 0.06 against 0.05): at least three quarters of the floor's lead over
    the PPR is knowledge no learner of these data has evidence for (session 5, with the kept
    machine's transitions refitted: A-B 0.03 against 0.03, B-C 0.16 against 0.19, D-E 0.06
    against 0.11)."""
    per = reach[segment]
    floor, data_world, ppr = (per[k]["reach_rate"] for k in ("floor", "floor-on-data-world", "ppr"))
    assert floor - data_world >= 0.75 * (floor - ppr)
    assert abs(data_world - ppr) <= 0.08


@pytest.mark.parametrize("segment", ["B-C", "C-D"])
def test_on_b_c_and_c_d_the_ppr_drives_as_the_floor(reach, segment):
    """On C-D the default PPR (merged histories) is within 5 points of the floor or above it
    (measured 0.53 against 0.50; three training seeds 0.42 against 0.44 in session 4,
    docs/driving.md); on B-C too on this training seed since the kept machine's transitions are
    refitted (0.19 against 0.19; 0.17 before)."""
    assert reach[segment]["ppr"]["reach_rate"] >= reach[segment]["floor"]["reach_rate"] - 0.05


@pytest.mark.parametrize("segment", ["A-B", "B-C", "C-D", "D-E", "E-F"])
def test_the_ppr_drives_as_well_as_the_data_allow(reach, segment):
    """On every segment the default PPR arrives at least as often as the floor told the
    teacher's policy and the world's transitions only where the data go, less 5 points."""
    per = reach[segment]
    assert per["ppr"]["reach_rate"] >= per["floor-on-data-world"]["reach_rate"] - 0.05
