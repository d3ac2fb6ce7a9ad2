"""Issue 14's targets on fixed seeds: the shipped sensor model against the bullet world, and how
close the learners come to the noisy floor (the long runs: scripts/sensor_agreement.py and
scripts/sensor_gap.py, docs/sensor-model.md)."""

import numpy as np
import pytest

from learning.metrics import evaluate
from learning.ppr_learn import PPRLearner
from learning.reactive import ActionCounts, ReactivePolicy
from sim.floor import sensor_floor
from sim.rollout import obstacle_protocol
from sim.sensor_model import default_sensor
from sim.teachers import OBSTACLE_NORMAL

pytestmark = pytest.mark.slow


def test_bullet_readings_follow_the_shipped_model(world):
    from sim.bullet.rollout import bullet_obstacle_protocol

    run = bullet_obstacle_protocol(1500, 3, noise="realistic", teacher_sees="true")
    obs = np.concatenate([e[:, 0] for e in run.data.episodes])
    states = np.concatenate([s[:-1] for s in run.states])
    model = default_sensor("realistic").distribution("obstacle")
    true = world.observations["obstacle"][states]
    for t in range(3):
        at = true == t
        if at.sum() < 50:
            continue
        seen = np.bincount(obs[at], minlength=3) / at.sum()
        expected = model[states[at]].mean(axis=0)
        assert 0.5 * np.abs(seen - expected).sum() <= 0.01, (t, seen, expected)
    misread = (obs != true).sum()
    expected = (1 - model[states, true]).sum()
    assert abs(misread - expected) <= 3 * np.sqrt(expected) + 3


def _gaps(sensor, size: int, trials: int, seed: int):
    floor = sensor_floor(sensor_world(), sensor)
    out = {"ppr": [], "oracle": [], "floor": []}
    for trial in range(trials):
        train = obstacle_protocol(size, [seed, trial, 0], world=sensor_world(), sensor=sensor)
        test = obstacle_protocol(100, [seed, trial, 1], world=sensor_world(), sensor=sensor)
        f = floor.evaluate(test.data.episodes, test.distributions)["rmsd"]
        out["floor"].append(f)
        out["ppr"].append(evaluate(PPRLearner().fit(train.data).model_, test.data.episodes, test.distributions)["rmsd"] - f)
        out["oracle"].append(evaluate(ActionCounts().fit(train.data).model_, test.data.episodes,
                                      test.distributions)["rmsd"] - f)
    return {k: np.array(v) for k, v in out.items()}


_WORLD = []


def sensor_world():
    if not _WORLD:
        from sim.world import GridWorld

        _WORLD.append(GridWorld())
    return _WORLD[0]


def test_the_gap_at_3000_steps_is_the_counts_sampling_error():
    """Why PPR misses 0.005 at 3000 steps on realistic noise: not the noise and not the learner.

    With ideal sensors (floor 0) PPR's RMSD at n steps is the sampling error of the counts of a
    reactive table, sqrt(sum_o (1 - sum_a Psi[o, a]^2) / (3 n)) = 0.0126 at 3000; on realistic
    noise PPR does exactly as well as the counting oracle that knows the teacher is reactive, the
    best reactive predictor of the noisy reading is within 0.001 of the floor (the history is worth
    next to nothing: the rank PPR needs does not grow), and the gap shrinks as 1/sqrt(n).

    Trials: 30 per size. The last check has 2.5 standard errors of room with 30 (four times the
    data at 0.0022 +- 0.0007 against 0.7 times 0.0060 +- 0.0007) as with 60 (0.0018 +- 0.0005
    against 0.7 times 0.0049 +- 0.0006), at half the suite's longest test."""
    n = 3000
    bound = np.sqrt((1 - (OBSTACLE_NORMAL ** 2).sum(axis=1)).sum() / (3 * n))
    ideal = _gaps(default_sensor("ideal"), n, 30, 7)
    assert np.allclose(ideal["floor"], 0.0, atol=1e-9)
    assert 0.85 * bound < ideal["ppr"].mean() < 1.1 * bound
    noisy = _gaps(default_sensor("realistic"), n, 30, 8)
    assert abs(noisy["ppr"].mean() - noisy["oracle"].mean()) < 0.001
    # the counts' error is there under noise too (the gap is below it: RMSDs do not add)
    assert 0.3 * bound < noisy["oracle"].mean() < bound
    floor = sensor_floor(sensor_world(), default_sensor("realistic"))
    limit = ReactivePolicy(["c", "n", "a"], ["f", "l", "r"], floor.reactive_limit())
    worth = []
    for trial in range(60):
        test = obstacle_protocol(100, [8, trial, 1], world=sensor_world(), sensor=default_sensor("realistic"))
        worth.append(evaluate(limit, test.data.episodes, test.distributions)["rmsd"]
                     - floor.evaluate(test.data.episodes, test.distributions)["rmsd"])
    assert abs(np.mean(worth)) < 0.001
    four = _gaps(default_sensor("realistic"), 4 * n, 30, 8)
    assert four["ppr"].mean() < 0.7 * noisy["ppr"].mean()


def test_ppr_reaches_the_floor_at_1e5_steps():
    gaps = _gaps(default_sensor("realistic"), 100_000, 8, 9)
    assert gaps["ppr"].mean() < 0.002


def test_heavy_noise_gives_the_teacher_memory_and_ppr_the_rank_to_follow():
    """Where the reading is often wrong (80% of beams lost), the teacher looks as if it had memory:
    the best reactive predictor of the reading is well above the floor, the counting oracle with
    it, while PPR takes more core tests and comes close to the floor."""
    from sim.bullet.calibrate import calibrate
    from sim.maps import parse_map
    from sim.world import GridWorld

    room = GridWorld(parse_map("##########\n#........#\n#.##..#..#\n#...#....#\n#......#.#\n#..#.....#\n"
                               "##########\n", "<room>"))
    sensor = calibrate(room.map, {"dropout": 0.8}, samples=20, seed=1, pose_primitives=40)
    floor = sensor_floor(room, sensor)
    limit = ReactivePolicy(["c", "n", "a"], ["f", "l", "r"], floor.reactive_limit())
    gaps = {"ppr": [], "oracle": [], "reactive": [], "rank": []}
    for trial in range(8):
        train = obstacle_protocol(20_000, [5, trial, 0], world=room, sensor=sensor)
        test = obstacle_protocol(100, [5, trial, 1], world=room, sensor=sensor)
        f = floor.evaluate(test.data.episodes, test.distributions)["rmsd"]
        learner = PPRLearner().fit(train.data)
        gaps["rank"].append(learner.rank_)
        gaps["ppr"].append(evaluate(learner.model_, test.data.episodes, test.distributions)["rmsd"] - f)
        gaps["oracle"].append(evaluate(ActionCounts().fit(train.data).model_, test.data.episodes,
                                       test.distributions)["rmsd"] - f)
        gaps["reactive"].append(evaluate(limit, test.data.episodes, test.distributions)["rmsd"] - f)
    mean = {k: float(np.mean(v)) for k, v in gaps.items()}
    assert mean["reactive"] > 0.005 and mean["oracle"] > 0.005
    assert mean["rank"] >= 2
    assert mean["ppr"] < 0.5 * mean["oracle"]
