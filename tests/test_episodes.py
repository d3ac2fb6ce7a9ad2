import json
import os

import numpy as np
import pytest

from learning import fileio
from learning.episodes import EpisodeSet, read_episodes, write_episodes
from learning.errors import UserInputError


def sample():
    return EpisodeSet(["clear", "near", "ahead"], ["forward", "left", "right"],
                      [[[0, 0], [1, 2], [0, 0]], [[2, 1]]], meta={"seed": 3})


def test_round_trip(tmp_path):
    path = tmp_path / "e.json"
    write_episodes(path, sample())
    back = read_episodes(path)
    assert back.observations == ["clear", "near", "ahead"] and back.meta == {"seed": 3}
    assert [e.tolist() for e in back.episodes] == [[[0, 0], [1, 2], [0, 0]], [[2, 1]]]
    assert back.episodes[0].dtype == np.int64 and back.n_steps == 4


def good():
    return {"format": "ppr-episodes", "version": 1, "observations": ["a", "b"], "actions": ["x", "y", "z"],
            "episodes": [[[0, 0], [1, 2]], [[1, 1]]]}


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda d: d.update(format="ppr-model"), "format is 'ppr-model', expected 'ppr-episodes'"),
        (lambda d: d.update(version=2), "version 2 is not supported"),
        (lambda d: d["episodes"][1].__setitem__(0, [2, 0]), "episode 1, step 0: unknown observation id 2"),
        (lambda d: d["episodes"][0].__setitem__(1, [1, 3]), "episode 0, step 1: unknown action id 3"),
        (lambda d: d["episodes"][0].__setitem__(1, [1]), "episode 0, step 1: expected [observation id, action id]"),
        (lambda d: d["episodes"][0].__setitem__(0, [0.5, 1]), "episode 0, step 0: expected"),
        (lambda d: d["episodes"].__setitem__(1, 7), "episode 1 is not a list"),
        (lambda d: d.update(episodes={}), "\"episodes\" must be a list"),
        (lambda d: d.update(actions=[]), "\"actions\" must be a non-empty list"),
        (lambda d: d.update(observations=["a", "a"]), "repeated names"),
    ],
)
def test_malformed_files_name_episode_and_step(tmp_path, change, message):
    obj = good()
    change(obj)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(obj))
    with pytest.raises(UserInputError) as err:
        read_episodes(path)
    assert str(err.value).startswith(str(path)) and message in str(err.value)


@pytest.mark.parametrize("text, message", [("", "empty"), ("  \n", "empty"), ("{\"format\": ", "not JSON"),
                                           ("[1, 2]", "expected a JSON object")])
def test_empty_and_not_json(tmp_path, text, message):
    path = tmp_path / "bad.json"
    path.write_text(text)
    with pytest.raises(UserInputError, match=message):
        read_episodes(path)


def test_unknown_keys_are_ignored(tmp_path):
    obj = good()
    obj["comment"] = "hello"
    path = tmp_path / "e.json"
    path.write_text(json.dumps(obj))
    assert read_episodes(path).n_steps == 3


def test_interrupted_write_keeps_the_old_file(tmp_path, monkeypatch):
    path = tmp_path / "e.json"
    write_episodes(path, sample())
    before = path.read_bytes()

    def crash(fd):
        raise KeyboardInterrupt  # as if the user pressed Ctrl-C mid-write

    monkeypatch.setattr(os, "fsync", crash)
    with pytest.raises(KeyboardInterrupt):
        write_episodes(path, EpisodeSet(["o"], ["a"], [[[0, 0]] * 1000]))
    assert path.read_bytes() == before
    assert os.listdir(tmp_path) == ["e.json"]  # no temporary file left behind


def test_write_into_missing_folder(tmp_path):
    with pytest.raises(UserInputError, match="does not exist"):
        fileio.write_json(tmp_path / "no" / "e.json", {})


@pytest.mark.parametrize("bad, message", [((1, 0, 5), "episode 1, step 0: unknown observation id 5"),
                                          ((2, 1, -1), "episode 2, step 1: unknown action id -1")])
def test_generated_int64_episodes_are_checked_at_once_and_errors_still_name_the_step(bad, message):
    """The generators' int64 arrays take the one-check path; a bad id among them still gets the
    per-episode message."""
    episodes = [np.zeros((3, 2), dtype=np.int64) for _ in range(4)]
    ok = EpisodeSet(["a", "b"], ["x", "y"], episodes)
    assert ok.n_steps == 12 and all(e.dtype == np.int64 for e in ok.episodes)
    i, j, value = bad
    episodes[i][j, 0 if "observation" in message else 1] = value
    with pytest.raises(UserInputError, match=message):
        EpisodeSet(["a", "b"], ["x", "y"], episodes)


@pytest.mark.parametrize("change, message", [
    (lambda e: e.__setitem__((2, 1), 7), "episode 1, step 2: unknown action id 7"),
    (lambda e: e.__setitem__((0, 0), -3), "episode 1, step 0: unknown observation id -3"),
])
def test_fit_check_refuses_episodes_changed_after_construction(change, message):
    """``check_episode_set`` (every fit's first step) takes the same one-check path as the
    constructor, so an id changed in place since the set was made is still caught and named."""
    from learning.episodes import check_episode_set

    data = EpisodeSet(["a", "b"], ["x", "y"], [np.zeros((3, 2), dtype=np.int64) for _ in range(3)])
    assert check_episode_set(data) is data
    change(data.episodes[1])
    with pytest.raises(UserInputError, match=message):
        check_episode_set(data)


def test_compact_observations_maps_every_step_and_keeps_episode_bounds():
    episodes = [np.array([[4, 0], [1, 1]]), np.zeros((0, 2), np.int64), np.array([[1, 0]]), np.array([[4, 1]] * 3)]
    data = EpisodeSet([f"o{i}" for i in range(6)], ["x", "y"], episodes)
    used, mapping, compact = data.compact_observations()
    assert used.tolist() == [1, 4] and mapping.tolist() == [2, 0, 2, 2, 1, 2]
    assert [c.tolist() for c in compact] == [[[1, 0], [0, 1]], [], [[0, 0]], [[1, 1]] * 3]


def test_subsets_and_the_seen_observations_equal_the_sets_made_and_checked_anew():
    """``subset`` and ``over_seen_observations`` skip the check of each episode (their episodes
    were checked when the set was made): what they give equals the set built by the checking
    constructor from the same episodes, names and meta."""
    episodes = [np.array([[4, 0], [1, 1]]), np.zeros((0, 2), np.int64), np.array([[1, 0]]), np.array([[4, 1]] * 3)]
    data = EpisodeSet([f"o{i}" for i in range(6)], ["x", "y"], episodes, {"source": "test"})

    def same(a: EpisodeSet, b: EpisodeSet) -> bool:
        return ((a.observations, a.actions, a.meta) == (b.observations, b.actions, b.meta)
                and len(a.episodes) == len(b.episodes)
                and all(x.dtype == y.dtype and np.array_equal(x, y) for x, y in zip(a.episodes, b.episodes)))

    part = data.subset([3, 0])
    assert same(part, EpisodeSet(data.observations, data.actions, [episodes[3].copy(), episodes[0].copy()]))
    assert part.episodes[0] is data.episodes[3]
    seen, used = data.over_seen_observations()
    assert used.tolist() == [1, 4]
    assert same(seen, EpisodeSet(["o1", "o4"], ["x", "y"], [[[1, 0], [0, 1]], [], [[0, 0]], [[1, 1]] * 3],
                                 {"source": "test"}))
    with pytest.raises(UserInputError, match="observations"):  # no step: no names, the usual error
        EpisodeSet(["o0"], ["x"], [np.zeros((0, 2), np.int64)]).over_seen_observations()
