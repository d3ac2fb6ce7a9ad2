"""Readers: size and nesting bounded before parsing, the format checked from the first bytes,
booleans never numbers; a model with huge values keeps a finite state (NaN guarded at the source)."""

import json

import numpy as np
import pytest

from learning.episodes import read_episodes
from learning.errors import UserInputError
from learning.fileio import MAX_DEPTH, MAX_FILE_BYTES, nesting_depth, read_json
from learning.ppr import PPRModel
from sim.maps import MAX_MAP_SIDE, MapError, load_map, load_route, parse_map
from wheelchair_ppr.cli import main


def cli(argv, capsys):
    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:
        code = exc.code
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return code, err


def one_line(err):
    return len(err.strip().splitlines()) == 1


def reference_depth(text: str) -> int:
    depth = deepest = 0
    in_string = escaped = False
    for ch in text:
        if in_string:
            if escaped:
                escaped = False
            elif ch == "\\":
                escaped = True
            elif ch == '"':
                in_string = False
        elif ch == '"':
            in_string = True
        elif ch in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif ch in "]}":
            depth -= 1
    return deepest


@pytest.mark.parametrize("text", ['[]', '{"a": "[[[[", "b": [[1], {"c": "\\\\"}]}', '["\\"[[[", [[]]]',
                                  '["\\\\\\"", [["x\\\\"], [[]]]]', "1", '"[{"'])
@pytest.mark.parametrize("chunk", [1, 2, 3, 7, 1 << 20])
def test_nesting_depth_matches_a_plain_scan(text, chunk):
    depth, _ = nesting_depth(text.encode(), 10**6, chunk=chunk)
    assert depth == reference_depth(text)


def test_deep_json_is_refused_before_parsing(tmp_path, capsys):
    deep = tmp_path / "deep.json"
    deep.write_text('{"format": "ppr-episodes", "version": 1, "x": ' + "[" * 50_000 + "]" * 50_000 + "}")
    with pytest.raises(UserInputError, match=f"nested more than {MAX_DEPTH} deep"):
        read_json(deep)
    room = tmp_path / "room.txt"
    room.write_text("########\n#A.B.C.#\n#D.E.F.#\n########\n")
    (tmp_path / "room.route.json").write_text("[" * 50_000 + "]" * 50_000)
    model = tmp_path / "m.json"
    assert main(["rollout", "--task", "obstacle", "--steps", "30", "--out", str(tmp_path / "e.json")]) == 0
    assert main(["learn", str(tmp_path / "e.json"), "--out", str(model)]) == 0
    for argv in (["learn", deep, "--out", tmp_path / "x.json"], ["inspect", deep],
                 ["evaluate", deep, "--task", "obstacle"],
                 ["detect", deep, "--normal", model, "--abnormal", model],
                 ["detect", tmp_path / "e.json", "--normal", deep, "--abnormal", model],
                 ["rollout", "--task", "pathfinding", "--repetitions", "1", "--map", room, "--out", tmp_path / "x.json"]):
        code, err = cli(argv, capsys)
        assert code == 2 and one_line(err) and "deep" in err, (argv, err)


def test_a_file_over_the_size_limit_is_refused_before_reading(tmp_path):
    big = tmp_path / "big.json"
    with open(big, "wb") as handle:  # sparse: 200 MB on paper, nothing on disk
        handle.write(b'{"format": "ppr-episodes"')
        handle.truncate(200 * 2**20)
    with pytest.raises(UserInputError, match=f"more than the limit of {MAX_FILE_BYTES:,}"):
        read_episodes(big)


def test_the_format_is_checked_from_the_first_bytes(tmp_path):
    wrong = tmp_path / "wrong.json"
    with open(wrong, "wb") as handle:  # a model file, and below the limit: the head says so
        handle.write(b'{"format": "ppr-model", "version": 1, "m_oa": [')
        handle.truncate(100 * 2**20)
    with pytest.raises(UserInputError, match="format is 'ppr-model', expected 'ppr-episodes'"):
        read_episodes(wrong)
    listed = tmp_path / "list.json"
    listed.write_text("[1, 2, 3]")
    with pytest.raises(UserInputError, match="expected a JSON object"):
        read_episodes(listed)


def test_booleans_are_never_numbers(tmp_path):
    path = tmp_path / "e.json"
    path.write_text(json.dumps({"format": "ppr-episodes", "version": True, "observations": ["o"],
                                "actions": ["a"], "episodes": []}))
    with pytest.raises(UserInputError, match="version True is not supported"):
        read_episodes(path)
    path.write_text(json.dumps({"format": "ppr-episodes", "version": 1.0, "observations": ["o"],
                                "actions": ["a"], "episodes": []}))
    with pytest.raises(UserInputError, match="version 1.0 is not supported"):
        read_episodes(path)
    room = tmp_path / "room.txt"
    room.write_text("########\n#A.B.C.#\n#D.E.F.#\n########\n")
    route = tmp_path / "room.route.json"
    for bad in ({"format": "ppr-route", "version": True, "start_heading": 0, "segments": []},
                {"format": "ppr-route", "version": 1, "start_heading": True, "segments": []},
                {"format": "ppr-route", "version": 1, "start_heading": 0,
                 "segments": [{"cells": [[1, 1], [True, 1]]}] * 5}):
        route.write_text(json.dumps(bad))
        with pytest.raises(MapError):
            load_route(load_map(room), room)


def test_maps_over_the_size_limit_are_refused(tmp_path):
    side = MAX_MAP_SIDE + 1
    text = "\n".join(["#" * side] + ["#" + "." * (side - 2) + "#"] * (side - 2) + ["#" * side]) + "\n"
    with pytest.raises(MapError, match=f"more than the limit of {MAX_MAP_SIDE} x {MAX_MAP_SIDE}"):
        parse_map(text, "big.txt")
    path = tmp_path / "big.txt"
    path.write_text(text)
    with pytest.raises(MapError, match="bytes, more than the limit"):
        load_map(path)


def test_huge_model_values_keep_predictions_and_state_finite():
    n = 2
    m_oa = np.full((1, 2, n), 1e308)
    m_oa[0, 1] = [1e308, -1e308]
    m_oaq = np.full((1, 2, n, n), 1e308)
    m_oaq[:, :, 0, :] = m_oa
    model = PPRModel(["o"], ["a", "b"], [[], [(0, 0)]], [1.0, 1.0], m_oa, m_oaq)
    for _ in range(5):
        p = model.predict(0)
        assert np.all(np.isfinite(p)) and np.isclose(p.sum(), 1.0) and np.all(p >= 0)
        model.update(0, 0)
        assert np.all(np.isfinite(model.state))
        model.update(0, 1)
        assert np.all(np.isfinite(model.state))
