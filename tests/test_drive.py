"""The closed loop (sim/drive.py), its statistics, shared control and the policy adapter; the CLI
commands drive, compare-drives and assist, with their refusals of bad input."""

import json

import gymnasium as gym
import numpy as np
import pytest

from learning.episodes import read_episodes
from learning.models import load_model
from learning.ppr_learn import PPRLearner
from learning.reactive import ReactivePolicy
from sim.assist import assist_run
from sim.drive import (
    GridChair,
    ModelDriver,
    drive_obstacle,
    drive_segment,
    make_chair,
    obstacle_driver,
    route_segments,
    segment_driver,
    streams,
)
from sim.drive_stats import compare_obstacle, obstacle_stats, total_variation
from sim.envs import register_envs
from sim.envs.policy_agent import PolicyAgent
from sim.maps import load_route
from sim.rollout import obstacle_protocol
from sim.teachers import OBSTACLE_ABNORMAL, OBSTACLE_NORMAL
from sim.world import observation_names
from tests.conftest import small_world
from wheelchair_ppr.cli import main

ROOM = """
#########
#.......#
#..##...#
#.......#
#########
"""


@pytest.fixture(scope="module")
def obstacle_model(world):
    return PPRLearner().fit(obstacle_protocol(3000, 1, world=world).data).model_


@pytest.fixture(scope="module")
def segments(world):
    return route_segments(world, load_route(world.map, world.map.path))


def test_teacher_drive_is_the_rollout_of_the_same_seed(world):
    chair, rng = make_chair("grid", world, 5)
    drive = drive_obstacle(chair, obstacle_driver("teacher", world), rng, 600)
    rollout = obstacle_protocol(600, 5, world=world)
    assert all(np.array_equal(a, b) for a, b in zip(drive.data.episodes, rollout.data.episodes))
    assert all(np.array_equal(a, b) for a, b in zip(drive.states, rollout.states))


def test_the_obstacle_floor_is_the_teacher_seen_through_the_chair(world):
    # the learner sees what Figure 2's teacher sees: its floor drives exactly as it does
    drives = []
    for kind in ("teacher", "floor"):
        chair, rng = make_chair("grid", world, 9)
        drives.append(drive_obstacle(chair, obstacle_driver(kind, world), rng, 300))
    assert all(np.array_equal(a, b) for a, b in zip(drives[0].data.episodes, drives[1].data.episodes))


def test_model_drive_resets_at_the_reset_points_and_updates_with_its_actions(world):
    calls = []

    class Spy(ReactivePolicy):
        def reset(self):
            calls.append("reset")

        def update(self, o, a):
            calls.append((o, a))

    spy = Spy(observation_names("obstacle"), ["forward", "left", "right"], OBSTACLE_NORMAL)
    chair, rng = make_chair("grid", world, 2)
    drive = drive_obstacle(chair, ModelDriver(spy), rng, 7)
    steps = [tuple(int(v) for v in s) for e in drive.data.episodes for s in e]
    assert calls == ["reset", *steps[:3], "reset", *steps[3:6], "reset", steps[6]]


def test_greedy_takes_the_most_likely_action_on_the_same_stream(world, obstacle_model):
    chair, rng = make_chair("grid", world, 4)
    drive = drive_obstacle(chair, obstacle_driver("model", world, obstacle_model), rng, 200, greedy=True)
    steps = np.concatenate(drive.data.episodes)
    # forward at clear and never forward at ahead; the first state is the seed's uniform draw
    assert np.all(steps[steps[:, 0] == 0, 1] == 0) and not np.any(steps[steps[:, 0] == 2, 1] == 0)
    assert drive.states[0][0] == np.random.default_rng(np.random.SeedSequence(4)).integers(world.n_states)


def test_bumps_are_forwards_into_blocked_cells():
    world = small_world(ROOM)
    always_forward = ReactivePolicy(observation_names("obstacle"), ["forward", "left", "right"],
                                    np.tile([1.0, 0.0, 0.0], (3, 1)))
    chair, rng = make_chair("grid", world, 0)
    drive = drive_obstacle(chair, ModelDriver(always_forward), rng, 60)
    drive.data.meta["states"] = drive.state_triples(world)
    stats = obstacle_stats(drive.data, world)
    states = np.concatenate([s[:-1] for s in drive.states])
    assert stats["bumps"] == int(world.blocked[states].sum()) > 0  # it runs into the wall and stays there
    assert stats["mean_run_length"] == 60.0 and stats["turns_per_100"] == 0.0


def test_total_variation_and_the_comparison():
    assert total_variation([1, 0], [0, 3]) == 1.0 and total_variation([2, 2], [1, 1]) == 0.0
    a = {"action_counts": [[8, 1, 1], [0, 0, 0]], "occupancy": [1, 1, 0]}
    b = {"action_counts": [[4, 3, 3], [1, 1, 1]], "occupancy": [0, 1, 1]}
    out = compare_obstacle(a, b)
    assert out["action_tv_per_observation"] == [pytest.approx(0.4), None]
    assert out["action_tv"] == pytest.approx(0.4) and out["occupancy_tv"] == pytest.approx(0.5)


def test_pathfinding_runs_end_at_the_goal_or_the_limit(world, segments):
    for segment in (segments[0], segments[-1]):
        chair, rng = make_chair("grid", world, 3)
        drive = drive_segment(chair, segment_driver("teacher", segment), segment, rng, 5, max_steps=200)
        goal = world.cell_index[segment.cells[-1]]
        assert drive.reached == [True] * 5  # the teacher always arrives
        for states in drive.states:
            assert states[-1] // 8 == goal and not np.any(states[:-1] // 8 == goal)
    # a driver that never moves ends at the limit, not reached
    still = ReactivePolicy(segments[0].floor.observations, ["forward", "left", "right"],
                           np.tile([0.0, 1.0, 0.0], (272, 1)))
    chair, rng = make_chair("grid", world, 3)
    drive = drive_segment(chair, ModelDriver(still), segments[0], rng, 2, max_steps=17)
    assert drive.reached == [False, False] and [len(e) for e in drive.data.episodes] == [17, 17]


def test_segment_start_distribution_is_where_the_teacher_arrives(segments, world):
    a, b = route_segments(world, load_route(world.map, world.map.path))[:2]
    assert a.start.max() == 1.0  # A with the route's start heading
    cells = {world.cells[s // 8] for s in np.nonzero(b.start)[0]}
    assert cells == {a.cells[-1]} and b.start.sum() == pytest.approx(1.0)


def test_the_floor_on_the_data_support(world, segments):
    """floor_on_support keeps the teacher's policy (and with world=True the world's transitions)
    only at the states the training data visit: with every state in the support it is the floor,
    prediction for prediction; off the support it predicts uniformly; visited_states marks the
    states the teacher acted in."""
    from sim.floor import floor_on_support, visited_states
    from sim.rollout import pathfinding_protocol

    segment = segments[0]
    train = pathfinding_protocol(3, 5, world)
    first = [st for st, n in zip(train.states, train.data.meta["segments"]) if n == "A-B"]
    support = visited_states(first, world.n_states)
    assert support.sum() == len({int(s) for st in first for s in st[:-1]}) and not support[first[0][-1]]
    episode = [e for e, n in zip(train.data.episodes, train.data.meta["segments"]) if n == "A-B"][0]
    everywhere = np.ones(world.n_states, dtype=bool)
    exact = segment.floor.predict_episode(episode)
    for on_world in (False, True):
        full = floor_on_support(segment.floor, segment.world_of, everywhere, world=on_world)
        assert np.allclose(full.predict_episode(episode), exact, atol=1e-12)
        nowhere = floor_on_support(segment.floor, segment.world_of, ~everywhere, world=on_world)
        assert np.allclose(nowhere.predict_episode(episode), 1.0 / 3)
    # on the support of that very episode the teacher's own steps are predicted as the floor does
    own = floor_on_support(segment.floor, segment.world_of, visited_states(first[:1], world.n_states))
    assert np.allclose(own.predict_episode(episode), exact, atol=1e-12)


def test_the_data_world_floor_loses_track_off_the_support(world, segments):
    """With world=True the belief mass on a state off the support goes anywhere: one step off it,
    the belief is spread over every joint state, so the next prediction is the floor's prediction
    from the states that show the observation, not from where the chair went."""
    from sim.floor import floor_on_support

    segment = segments[0]
    start = int(np.argmax(segment.start))
    support = np.zeros(world.n_states, dtype=bool)
    support[start] = True
    exact = floor_on_support(segment.floor, segment.world_of, support)
    lost = floor_on_support(segment.floor, segment.world_of, support, world=True)
    o = int(world.observations["neighbors"][start])
    for f in (exact, lost):
        f.reset()
        f.update(o, 1)  # a left turn at the start: turned (off the support) or failed (still there)
        assert np.count_nonzero(f.belief) == 2
        f.update(o, 1)  # the teacher goes forward at the start, so the belief is on the turned state
    assert np.count_nonzero(exact.belief) == 2  # turned twice, or once
    assert np.count_nonzero(lost.belief) == world.n_states and lost.belief.sum() == pytest.approx(1.0)


def test_support_stats_counts_where_the_runs_went():
    from wheelchair_ppr.experiments.driving import support_stats

    support = np.array([True, True, False, True])
    runs = [np.array([0, 1, 3]), np.array([0, 2, 1, 3]), np.array([1, 1, 2]), np.array([0, 1])]
    out = support_stats([(runs[:2], [True, True], support), (runs[2:], [False, False], support)])
    # run 2 acts at state 2 at step 1; run 3 only ends there (the state after its last action)
    assert out["left_support"] == 0.25 and out["runs_never_left"] == 3
    assert out["reach_never_left"] == pytest.approx(1 / 3) and out["reach_after_leaving"] == 1.0
    assert out["arrivals_after_leaving"] == 0.5 and out["median_first_off_support"] == 1.0


def test_bullet_drive_agrees_with_the_grid_drive(world, obstacle_model):
    drives = []
    for sim in ("grid", "bullet"):
        chair, rng = make_chair(sim, world, 21)
        try:
            drives.append(drive_obstacle(chair, obstacle_driver("model", world, obstacle_model, chair), rng, 60))
        finally:
            chair.close()
    assert all(np.array_equal(a, b) for a, b in zip(drives[0].data.episodes, drives[1].data.episodes))
    assert all(np.array_equal(a, b) for a, b in zip(drives[0].states, drives[1].states))


def test_policy_agent_runs_the_gymnasium_loop_on_both_envs(tmp_path, obstacle_model):
    register_envs()
    obstacle_model.save(tmp_path / "m.json")
    finals = []
    for env_id in ("WheelchairGrid-v0", "WheelchairBullet-v0"):
        env = gym.make(env_id)
        agent = PolicyAgent(load_model(tmp_path / "m.json"), seed=0, reset_every=3)
        obs, info = env.reset(seed=0)
        agent.reset()
        for _ in range(40):
            obs, reward, terminated, truncated, info = env.step(agent.act(obs))
        finals.append(info["state"])
        env.close()
    assert finals[0] == finals[1]  # ideal sensors: the bullet env is the grid env
    with pytest.raises(ValueError, match="observation"):
        PolicyAgent(obstacle_model).act(7)


def test_assist_takes_over_from_the_abnormal_user_and_hands_back(world):
    normal = ReactivePolicy(observation_names("obstacle"), ["forward", "left", "right"], OBSTACLE_NORMAL)
    abnormal = ReactivePolicy(observation_names("obstacle"), ["forward", "left", "right"], OBSTACLE_ABNORMAL)
    runs = {}
    for mode in ("drive", "stop", "none"):
        rng, _ = streams([13, 1])
        runs[mode] = assist_run(GridChair(world), normal, abnormal, rng, mode, prior=(0.98, 0.02))
    none, drive, stop = runs["none"], runs["drive"], runs["stop"]
    assert not none.chair_drives.any() and np.array_equal(none.executed, none.user_actions)
    first = drive.takeovers()[0]
    # the same draws up to the first takeover; then the chair's own action, or none at all
    assert np.array_equal(drive.user_actions[:first + 1], none.user_actions[:first + 1])
    assert np.array_equal(drive.executed[:first], none.executed[:first])
    assert np.all(stop.executed[stop.chair_drives] == -1) and np.all(stop.executed[~stop.chair_drives] >= 0)
    for run in (drive, stop):
        on = run.chair_drives
        # the chair takes over when Pr(abnormal) > 1/2 and hands back only above 0.9
        for t in range(1, len(on)):
            if on[t] and not on[t - 1]:
                assert run.belief[t, 1] > 0.5
            if on[t - 1] and not on[t]:
                assert run.belief[t, 0] > 0.9
        assert run.summary()["takeover_delay"] is not None


# ---------------------------------------------------------------------------------------- the CLI
@pytest.fixture(scope="module")
def model_files(tmp_path_factory, obstacle_model):
    folder = tmp_path_factory.mktemp("models")
    obstacle_model.save(folder / "normal.json")
    abnormal = PPRLearner().fit(obstacle_protocol(3000, 2, abnormal=True).data).model_
    abnormal.save(folder / "abnormal.json")
    assert main(["rollout", "--task", "pathfinding", "--repetitions", "5", "--seed", "1", "--out",
                 str(folder / "pf.json")]) == 0
    assert main(["learn", str(folder / "pf.json"), "--segment", "E-F", "--out", str(folder / "ef.json")]) == 0
    return folder


def test_cli_drive_and_compare(tmp_path, model_files, capsys):
    m, t = tmp_path / "m.json", tmp_path / "t.json"
    assert main(["drive", str(model_files / "normal.json"), "--task", "obstacle", "--steps", "300", "--seed", "2",
                 "--out", str(m), "--summary", str(tmp_path / "s.json"), "--picture", str(tmp_path / "m.png")]) == 0
    assert main(["drive", "--driver", "teacher", "--task", "obstacle", "--steps", "300", "--seed", "3",
                 "--out", str(t)]) == 0
    data = read_episodes(m)
    assert data.meta["driver"] == {"kind": "model", "file": str(model_files / "normal.json"), "method": "ppr"}
    assert len(data.meta["states"]) == len(data.episodes) == 100 and data.n_steps == 300
    summary = json.loads((tmp_path / "s.json").read_text())
    assert summary["steps"] == 300 and set(summary["action_frequencies"]) <= {"clear", "near", "ahead"}
    assert (tmp_path / "m.png").stat().st_size > 1000
    capsys.readouterr()
    assert main(["compare-drives", str(t), str(m), "--json", str(tmp_path / "c.json"),
                 "--picture", str(tmp_path / "c.png")]) == 0
    assert "occupancy total variation" in capsys.readouterr().out
    c = json.loads((tmp_path / "c.json").read_text())
    assert 0 <= c["action_tv"] <= 1 and 0 <= c["occupancy_tv"] <= 1 and c["a"]["driver"]["kind"] == "teacher"


@pytest.mark.parametrize("edit, says", [(lambda o: o["meta"].update(driver="ppr"), 'meta.driver must be an object (as drive writes it), got "ppr"'),
                                        (lambda o: o["meta"].update(driver=None), "got null"),
                                        (lambda o: o.update(episodes=[]), "holds no episode"),
                                        (lambda o: o.update(episodes=[[] for _ in o["episodes"]],
                                                            meta={**o["meta"], "states": [s[:1] for s in o["meta"]["states"]]}),
                                         "holds no episode")])
def test_compare_drives_says_what_is_wrong_with_a_drive_file(tmp_path, capsys, edit, says):
    good, bad = tmp_path / "t.json", tmp_path / "bad.json"
    assert main(["drive", "--driver", "teacher", "--task", "obstacle", "--steps", "30", "--seed", "3",
                 "--out", str(good)]) == 0
    obj = json.loads(good.read_text())
    edit(obj)
    bad.write_text(json.dumps(obj))
    capsys.readouterr()
    assert main(["compare-drives", str(good), str(bad)]) == 2
    err = capsys.readouterr().err
    assert f"{bad}: " in err and says in err and "Traceback" not in err


def test_cli_drive_pathfinding(tmp_path, model_files):
    out = tmp_path / "ef.json"
    assert main(["drive", str(model_files / "ef.json"), "--task", "pathfinding", "--segment", "E-F", "--runs", "4",
                 "--out", str(out), "--picture", str(tmp_path / "ef.png")]) == 0
    data = read_episodes(out)
    assert data.meta["segments"] == ["E-F"] * 4 and len(data.meta["reached"]) == 4
    floor = tmp_path / "floor.json"
    assert main(["drive", "--driver", "floor", "--task", "pathfinding", "--runs", "1", "--max-steps", "30",
                 "--out", str(floor)]) == 0
    data = read_episodes(floor)
    assert data.meta["segments"] == ["A-B", "B-C", "C-D", "D-E", "E-F"] and max(len(e) for e in data.episodes) <= 30
    assert main(["compare-drives", str(out), str(floor)]) == 0


def test_cli_assist(tmp_path, model_files, capsys):
    assert main(["assist", "--normal", str(model_files / "normal.json"), "--abnormal", str(model_files / "abnormal.json"),
                 "--seeds", "5", "--json", str(tmp_path / "a.json"), "--picture", str(tmp_path / "a.png")]) == 0
    out = json.loads((tmp_path / "a.json").read_text())
    assert out["summary"]["seeds"] == 5 and len(out["runs"]) == 5
    assert "median takeover delay" in capsys.readouterr().out


@pytest.mark.parametrize("argv, message", [
    (["drive", "{ef}", "--task", "obstacle", "--out", "{out}"], "not the obstacle task's"),
    (["drive", "{normal}", "--task", "pathfinding", "--segment", "E-F", "--out", "{out}"], "not the pathfinding task's"),
    (["drive", "{ef}", "--task", "pathfinding", "--out", "{out}"], "give --segment"),
    (["drive", "--driver", "floor", "--task", "pathfinding", "--segment", "X-Y", "--out", "{out}"], "not a segment"),
    (["drive", "--driver", "teacher", "--task", "pathfinding", "--map", "{room}", "--out", "{out}"], "waypoints"),
    (["drive", "{normal}", "--driver", "teacher", "--task", "obstacle", "--out", "{out}"], "either a MODEL"),
    (["drive", "--driver", "teacher", "--task", "obstacle", "--runs", "3", "--out", "{out}"], "--steps"),
    (["drive", "--driver", "teacher", "--task", "obstacle", "--noise", "realistic", "--out", "{out}"], "--sim bullet"),
    (["assist", "--normal", "{ef}", "--abnormal", "{normal}", "--seeds", "1"], "not the obstacle task's"),
    (["compare-drives", "{normal}", "{normal}"], "ppr-episodes"),
    (["drive", "{normal}", "--task", "obstacle", "--out", "{normal}"], "would be overwritten"),
])
def test_bad_input_exits_2_with_one_line(tmp_path, model_files, capsys, argv, message):
    room = tmp_path / "room.txt"
    room.write_text(ROOM.strip("\n") + "\n")
    values = {"ef": model_files / "ef.json", "normal": model_files / "normal.json", "out": tmp_path / "x.json",
              "room": room}
    assert main([a.format(**values) for a in argv]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err and "Traceback" not in err
    assert not (tmp_path / "x.json").exists()
    load_model(model_files / "normal.json")  # never overwritten


def test_bullet_assist_is_the_grid_assist(world):
    from sim.drive import BulletChair

    normal = ReactivePolicy(observation_names("obstacle"), ["forward", "left", "right"], OBSTACLE_NORMAL)
    abnormal = ReactivePolicy(observation_names("obstacle"), ["forward", "left", "right"], OBSTACLE_ABNORMAL)
    runs = []
    for chair in (GridChair(world), BulletChair(world)):
        try:
            rng, noise_rng = streams([13, 4])
            chair.use_stream(rng, noise_rng)
            runs.append(assist_run(chair, normal, abnormal, rng, "drive", onset=10, end=25, length=40))
        finally:
            chair.close()
    assert np.array_equal(runs[0].executed, runs[1].executed) and np.array_equal(runs[0].states, runs[1].states)
    assert np.array_equal(runs[0].chair_drives, runs[1].chair_drives)


def test_bullet_pathfinding_drive_is_the_grid_drive(world, segments):
    segment = segments[-1]  # E -> F: the corner teacher reads the chair's scan in the bullet world
    drives = []
    for sim in ("grid", "bullet"):
        chair, rng = make_chair(sim, world, 8)
        try:
            drives.append(drive_segment(chair, segment_driver("teacher", segment, chair=chair), segment, rng, 2))
        finally:
            chair.close()
    assert drives[0].reached == drives[1].reached == [True, True]
    assert all(np.array_equal(a, b) for a, b in zip(drives[0].data.episodes, drives[1].data.episodes))
