"""The calibrated sensor model (issue 14): the batched scan, calibration, the file, the noisy grid
stream, and the learner-view floor under noise."""

import json
import math

import numpy as np
import pytest
from scipy import sparse

from learning.errors import UserInputError
from learning.floor import LearnerViewFilter
from sim.bullet.calibrate import calibrate
from sim.bullet.noise import NoiseModel
from sim.bullet.twin import BulletTwin
from sim.floor import sensor_floor
from sim.maps import parse_map
from sim.rollout import obstacle_protocol
from sim.sensor_model import (
    ObservationSampler,
    SensorModel,
    map_digest,
    read_sensor_model,
    sensed_ahead,
)
from sim.teachers import obstacle_teacher
from sim.world import OBSERVATION_MODELS, GridWorld
from wheelchair_ppr.cli import main

# one worker for the module: its calibration fixture (3 s) is then computed once, not on each
pytestmark = pytest.mark.xdist_group("sensor_model")

ROOM = "########\n#......#\n#.##...#\n#...#..#\n#......#\n########\n"


@pytest.fixture(scope="module")
def room():
    return GridWorld(parse_map(ROOM, "<room>"))


@pytest.fixture(scope="module")
def realistic(room):
    return calibrate(room.map, "realistic", samples=24, seed=3, pose_primitives=40)


def synthetic(world: GridWorld, flip: float, samples: int = 100) -> SensorModel:
    """A sensor model that reads the ideal obstacle id, or the next id with probability ``flip``."""
    true = world.observations["obstacle"]
    rows = np.arange(world.n_states)
    c = np.zeros((world.n_states, 3), dtype=np.int64)
    c[rows, true] = samples - round(flip * samples)
    c[rows, (true + 1) % 3] += round(flip * samples)
    counts = {m: sparse.csr_matrix((np.full(world.n_states, samples), (rows, world.observations[m])),
                                   shape=(world.n_states, n)) for m, n in (("neighbors", 256), ("heading-ahead", 16))}
    counts["obstacle"] = sparse.csr_matrix(c)
    return SensorModel(map_digest(world.map), world.map.path, "custom", NoiseModel().as_dict(), samples, counts)


def test_batched_scan_is_the_single_scan():
    twin = BulletTwin(parse_map(ROOM, "<room>"))
    try:
        world = GridWorld(twin.map)
        rng = np.random.default_rng(0)
        states = np.arange(world.n_states)
        poses = np.column_stack([(world.xs + 0.5) * 1.25 + 0.01 * rng.standard_normal(len(states)),
                                 (world.ys + 0.5) * 1.25 + 0.01 * rng.standard_normal(len(states)),
                                 world.headings * math.pi / 4 + 0.02 * rng.standard_normal(len(states))])
        heading, neighbors, ahead, near = twin.scanner.read_batch(poses)
        for i, p in enumerate(poses):
            r = twin.scanner.read(*p)
            assert (r.heading, r.neighbors, r.ahead, r.near) == (heading[i], neighbors[i], ahead[i], near[i])
        assert np.array_equal(neighbors, world.observations["neighbors"])
        # one noisy pose draws what the single scan draws
        noise = NoiseModel(range_sigma=0.2, dropout=0.3, pass_through=0.1, heading_sigma=0.1)
        one = [twin.scanner.read_batch(p[None], noise, np.random.default_rng(7)) for p in poses[:30]]
        single = [twin.scanner.read(*p, noise, np.random.default_rng(7)) for p in poses[:30]]
        assert [(int(b[1][0]), bool(b[2][0])) for b in one] == [(r.neighbors, r.ahead) for r in single]
    finally:
        twin.close()


def test_ideal_calibration_is_the_table(room):
    model = calibrate(room.map, "ideal", samples=3, seed=1, pose_primitives=30)
    for m in OBSERVATION_MODELS:
        assert model.agreement(room, m) == 1.0
        assert np.array_equal(model.counts[m].toarray().argmax(1), room.observations[m])
    # the reading a forward is refused on is the grid's blocked forward
    for m in OBSERVATION_MODELS:
        assert np.array_equal(sensed_ahead(m, room.n_states)[np.arange(room.n_states), room.observations[m]],
                              room.blocked)


def test_realistic_calibration(room, realistic):
    assert realistic.samples == 24 and realistic.noise_name == "realistic"
    for m in OBSERVATION_MODELS:
        assert (np.asarray(realistic.counts[m].sum(axis=1)).ravel() == 24).all()
        assert 0.8 < realistic.agreement(room, m) < 1.0  # noisy, but mostly right
    pe = realistic.meta["pose_errors"]
    assert 0 < pe["sd"]["along"] < 0.03 and pe["max"]["yaw"] < math.radians(2)
    # one seed, one calibration; another seed, other readings (small runs: the fixture's took 3 s)
    small = [calibrate(room.map, "realistic", samples=4, seed=s, pose_primitives=10) for s in (3, 3, 4)]
    assert all((small[1].counts[m] != small[0].counts[m]).nnz == 0 for m in OBSERVATION_MODELS)
    assert any((small[2].counts[m] != small[0].counts[m]).nnz > 0 for m in OBSERVATION_MODELS)
    assert small[1].meta["pose_errors"] == small[0].meta["pose_errors"] != small[2].meta["pose_errors"]


def test_file_round_trip_and_errors(room, realistic, tmp_path):
    path = tmp_path / "s.json"
    realistic.save(path, room)
    back = read_sensor_model(path, room)
    assert all((back.counts[m] != realistic.counts[m]).nnz == 0 for m in OBSERVATION_MODELS)
    assert back.noise == realistic.noise and back.meta == realistic.meta
    good = json.loads(path.read_text())

    def broken(change, message):
        obj = json.loads(json.dumps(good))
        change(obj)
        bad = tmp_path / "bad.json"
        bad.write_text(json.dumps(obj))
        with pytest.raises(UserInputError, match=message) as err:
            read_sensor_model(bad, room)
        assert "bad.json" in str(err.value) and "\n" not in str(err.value)

    broken(lambda o: o.update(format="ppr-model"), "format")
    broken(lambda o: o.update(version=2), "version")
    broken(lambda o: o["map"].update(digest="0" * 64), "another map")
    broken(lambda o: o["noise"]["parameters"].update(dropout=3), "dropout")
    broken(lambda o: o["noise"]["parameters"].pop("dropout"), "noise.parameters")
    broken(lambda o: o.update(samples=0), "samples")
    broken(lambda o: o["distributions"].pop("neighbors"), "distributions")
    broken(lambda o: o["distributions"]["obstacle"][5].append([0, 1]), r"obstacle\[5\]")
    broken(lambda o: o["distributions"]["obstacle"][2].__setitem__(0, [7, 24]), "out of range")
    broken(lambda o: o["distributions"]["heading-ahead"].pop(), "heading-ahead")
    broken(lambda o: o["states"][3].__setitem__(0, 99), r"states\[3\]")
    other = GridWorld(parse_map(ROOM.replace("#.##", "#..#"), "<other>"))
    with pytest.raises(UserInputError, match="another map"):
        read_sensor_model(path, other)


def test_sampler_draws_the_calibrated_frequencies(room):
    model = synthetic(room, 0.3, samples=10)
    sampler = ObservationSampler(model, "obstacle")
    rng = np.random.default_rng(0)
    states = np.repeat(np.arange(room.n_states), 2000)
    ids = sampler.draw_many(states, rng.random(len(states)))
    freq = np.zeros((room.n_states, 3))
    np.add.at(freq, (states, ids), 1 / 2000)
    assert np.abs(freq - model.distribution("obstacle")).max() < 0.05


def test_noisy_stream(room, realistic):
    ideal = calibrate(room.map, "ideal", samples=2, seed=0, pose_primitives=30)
    a, b = obstacle_protocol(2000, 9, world=room), obstacle_protocol(2000, 9, world=room, sensor=ideal)
    assert all(np.array_equal(x, y) for x, y in zip(a.data.episodes, b.data.episodes))
    noisy = synthetic(room, 0.3)
    run = obstacle_protocol(60_000, 4, world=room, sensor=noisy)
    obs = np.concatenate([e[:, 0] for e in run.data.episodes])
    acts = np.concatenate([e[:, 1] for e in run.data.episodes])
    seen = run.info["teacher_observations"]
    states = np.concatenate([s[:-1] for s in run.states])
    # the teacher acts on the true observation, which is the state's
    assert np.array_equal(seen, room.observations["obstacle"][states])
    assert np.array_equal(np.concatenate(run.distributions), obstacle_teacher(room).psi[seen])
    # a reading is kept while the chair stands still: where the state stays the reading changes
    # only after a primitive ran, so repeated readings are far more common than 0.7^2 + 0.3^2
    same_state = states[1:] == states[:-1]
    assert (obs[1:][same_state] == obs[:-1][same_state]).mean() > 0.7
    # a reading is wrong 30% of the time, as calibrated
    assert abs((obs != seen).mean() - 0.3) < 0.01
    assert acts.max() == 2


def test_env_with_a_sensor(room, tmp_path):
    import gymnasium as gym

    import sim  # noqa: F401

    path = tmp_path / "s.json"
    model = synthetic(room, 0.2)
    model.save(path, room)
    (tmp_path / "room.txt").write_text(ROOM)
    env = gym.make("WheelchairGrid-v0", map_path=str(tmp_path / "room.txt"), sensor=str(path)).unwrapped
    obs, info = env.reset(seed=0)
    wrong = 0
    for _ in range(3000):
        obs, _, _, _, info = env.step(int(env.np_random.integers(3)))
        wrong += obs != info["true_observation"]
    assert 0.15 < wrong / 3000 < 0.25


def test_filter_with_an_observation_matrix(room):
    """Pr(o | j) as a one-hot matrix is the deterministic filter; drawn afresh at every step, the
    matrix filter over world states equals the filter over (state, reading) pairs."""
    teacher = obstacle_teacher(room)
    t = room.transition_matrices
    psi = teacher.psi[room.observations["obstacle"]]
    start = np.full(room.n_states, 1 / room.n_states)
    ids = room.observations["obstacle"]
    one_hot = np.eye(3)[ids]
    a = LearnerViewFilter(["c", "n", "a"], ["f", "l", "r"], t, psi, ids, start)
    b = LearnerViewFilter(["c", "n", "a"], ["f", "l", "r"], t, psi, one_hot, start)
    run = obstacle_protocol(300, 1, world=room)
    for e in run.data.episodes:
        assert np.allclose(a.predict_episode(e), b.predict_episode(e))
    noisy = synthetic(room, 0.25).distribution("obstacle")
    c = LearnerViewFilter(["c", "n", "a"], ["f", "l", "r"], t, psi, noisy, start)
    n, k = room.n_states, 3
    pair = [sparse.kron(m, np.ones((k, 1))) @ sparse.kron(sparse.eye(n), np.ones((1, k))) @ sparse.diags(noisy.ravel())
            for m in t]
    d = LearnerViewFilter(["c", "n", "a"], ["f", "l", "r"], pair, np.repeat(psi, k, axis=0),
                          np.tile(np.arange(k), n), (start[:, None] * noisy).ravel())
    rng = np.random.default_rng(2)
    episode = np.column_stack([rng.integers(3, size=12), rng.integers(1, 3, size=12)])
    assert np.allclose(c.predict_episode(episode), d.predict_episode(episode))
    with pytest.raises(ValueError, match="observation"):
        LearnerViewFilter(["c"], ["f"], t, psi, np.ones((n, 2)), start)


def test_sensor_floor(room):
    from learning.metrics import evaluate
    from learning.reactive import ActionCounts

    ideal = synthetic(room, 0.0)
    test = obstacle_protocol(100, 2, world=room, sensor=ideal)
    assert sensor_floor(room, ideal).evaluate(test.data.episodes, test.distributions)["rmsd"] < 1e-9
    noisy = synthetic(room, 0.2)
    floor = sensor_floor(room, noisy)
    gaps = []
    for trial in range(5):
        train = obstacle_protocol(20_000, 100 + trial, world=room, sensor=noisy)
        test = obstacle_protocol(100, 200 + trial, world=room, sensor=noisy)
        f = floor.evaluate(test.data.episodes, test.distributions)["rmsd"]
        oracle = evaluate(ActionCounts().fit(train.data).model_, test.data.episodes, test.distributions)["rmsd"]
        gaps.append(oracle - f)
        assert f > 0.05
    assert np.mean(gaps) > 0.005  # the noisy reading is no longer the teacher's: counting it is not enough


def test_cli_calibrate_rollout_evaluate(tmp_path, capsys):
    (tmp_path / "room.txt").write_text(ROOM)
    room = ["--map", str(tmp_path / "room.txt")]
    sensor = tmp_path / "s.json"
    assert main(["calibrate", "--noise", "realistic", "dropout=0.2", "--samples", "8", "--pose-primitives", "20",
                 "--out", str(sensor), *room]) == 0
    out = capsys.readouterr().out
    assert "standard error" in out and "obstacle" in out
    model = read_sensor_model(sensor)
    assert model.noise["dropout"] == 0.2 and model.noise["range_sigma"] == 0.02 and model.samples == 8
    episodes = tmp_path / "e.json"
    assert main(["rollout", "--task", "obstacle", "--steps", "300", "--sensor", str(sensor), "--out", str(episodes),
                 *room]) == 0
    ppr = tmp_path / "m.json"
    assert main(["learn", str(episodes), "--out", str(ppr)]) == 0
    capsys.readouterr()
    assert main(["evaluate", str(ppr), "--task", "obstacle", "--trials", "3", "--sensor", str(sensor), "--json",
                 *room]) == 0
    report = json.loads(capsys.readouterr().out)
    assert {"rmsd", "kl", "trials", "floor", "gap"} <= set(report) and report["trials"] == 3
    assert report["gap"] == pytest.approx(report["rmsd"] - report["floor"])
    assert main(["rollout", "--task", "obstacle", "--steps", "30", "--sensor", str(sensor), "--out",
                 str(tmp_path / "x.json")]) == 2  # calibrated on another map
    assert "another map" in capsys.readouterr().err
    assert main(["calibrate", "--noise", "realistic", "loud=1", "--out", str(tmp_path / "y.json"), *room]) == 2
    assert "unknown noise parameter loud" in capsys.readouterr().err
