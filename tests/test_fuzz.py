"""Our own fuzz suite (hypothesis): every reader, every command's arguments, both envs' ``step`` and
``reset`` and the learners' ``fit``. Whatever comes in, the outcome is a success or a refusal in one
line (exit 2 in the CLI, a ``UserInputError`` in the library); never a traceback, and the inputs are
byte-identical afterwards.

Budgets: the "ci" profile of tests/conftest.py (the default: a few dozen examples per test, the same
ones every run); ``HYPOTHESIS_PROFILE=long`` for many more. The bullet env gets a quarter of the
budget (a reset is a physics world's worth of work).
"""

from __future__ import annotations

import contextlib
import copy
import hashlib
import io
import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, note, settings
from hypothesis import strategies as st

import learning.ppr as ppr
from learning.episodes import EpisodeSet, read_episodes
from learning.errors import UserInputError
from learning.fileio import read_json
from learning.models import load_model
from learning.ppr_learn import PPRLearner
from learning.reactive import ActionCounts
from sim.maps import load_map, load_route
from wheelchair_ppr import cli
from wheelchair_ppr.commands import common

# The fuzz suite's budgets: "ci", the default, keeps `make test` fast and draws the same
# examples every run; HYPOTHESIS_PROFILE=long tries many more, on demand.
settings.register_profile("ci", max_examples=20, deadline=None, derandomize=True, print_blob=True,
                          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
settings.register_profile("long", max_examples=500, deadline=None, print_blob=True,
                          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

ROOM = "#########\n#A..B..C#\n#.......#\n#D..E..F#\n#########\n"

# ------------------------------------------------------------------------------ the inputs


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """Input files every example may name (checked byte for byte after each), and a folder for
    outputs (emptied after each example)."""
    root = tmp_path_factory.mktemp("fuzz")
    f = {"root": root, "out": root / "out"}
    f["out"].mkdir()
    f["E"] = root / "E.json"
    f["P"] = root / "P.json"
    f["F"] = root / "F.json"
    quiet = io.StringIO()
    with contextlib.redirect_stdout(quiet):
        assert cli.main(["rollout", "--task", "obstacle", "--steps", "30", "--seed", "1", "--out", str(f["E"])]) == 0
        assert cli.main(["learn", str(f["E"]), "--out", str(f["P"])]) == 0
        assert cli.main(["learn", str(f["E"]), "--method", "fsc", "--states", "2", "--restarts", "1",
                         "--max-iter", "3", "--out", str(f["F"])]) == 0
        # a ppr-model of version 2 (pathfinding shows few of its observation ids: shared rows)
        f["P2"] = root / "P2.json"
        assert cli.main(["rollout", "--task", "pathfinding", "--repetitions", "1", "--seed", "1",
                         "--out", str(root / "E2.json")]) == 0
        assert cli.main(["learn", str(root / "E2.json"), "--out", str(f["P2"])]) == 0
    assert json.loads(f["P2"].read_text())["version"] == 2
    # a ppr-model of version 3: the same model with its arrays packed, as a large model's are
    f["P3"] = root / "P3.json"
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(ppr, "MAX_TEXT_NUMBERS", 0)
        ppr.PPRModel.load(f["P2"]).save(f["P3"])
    assert json.loads(f["P3"].read_text())["version"] == 3
    f["room"] = root / "room.txt"
    f["room"].write_text(ROOM)
    f["deep"] = root / "deep.json"
    f["deep"].write_text('{"format": "ppr-episodes", "version": 1, "x": ' + "[" * 5000 + "]" * 5000 + "}")
    f["bad"] = root / "bad.json"
    f["bad"].write_text("{oops")
    f["missing"] = root / "missing.json"
    f["originals"] = {p.name: p.read_bytes() for p in root.iterdir() if p.is_file()}
    return f


def snapshot(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file() and "out" not in p.relative_to(root).parts}


def clean_outputs(files, before=None) -> None:
    """Empty the output folder; put back a fixture file a command was allowed to overwrite and
    remove one it was allowed to write (``--out missing.json``)."""
    shutil.rmtree(files["out"])
    files["out"].mkdir()
    if before is not None and snapshot(files["root"]) != before:
        for p in files["root"].iterdir():
            if p.is_file() and p.name not in files["originals"]:
                p.unlink()
        for name, data in files["originals"].items():
            (files["root"] / name).write_bytes(data)


def path_pool(files, outputs: bool):
    f, out = files, files["out"]
    common_paths = [f["E"], f["P"], f["F"], f["room"], f["deep"], f["bad"], f["missing"], f["root"],
                    f["E"] / "x.json", f["root"] / "no" / "x.json", ""]
    if outputs:
        return st.sampled_from([out / "a.json", out / "a.json", out / "b.png", out / "c.csv",
                                out / "sub", *common_paths]).map(str)
    return st.sampled_from(common_paths).map(str)


NUMBERS = ["-1", "0", "1", "2", "3", "0.5", "1.5", "nan", "inf", "-inf", "1e3", "1e-9",
           "100000000000000000000", "x", "", " 2", "0x10", "٣"]


#: The file each input argument expects (drawn half of the time, so that many runs succeed).
RIGHT_INPUT = {"episodes": ["E"], "model": ["P", "F"], "normal": ["P", "F"], "abnormal": ["P"],
               "map_path": ["room"], "folder": ["out"]}
GOOD_NUMBERS = ["1", "2", "3", "0.5", "0", "1.5"]


def sane_value(files, action):
    """A value the option accepts (most command lines drawn this way succeed)."""
    dest, kind = action.dest, getattr(action.type, "__name__", "")
    if action.choices:
        return st.sampled_from(list(action.choices))
    if kind in ("output_path", "output_folder") or dest in getattr(action, "_outputs", ()):
        return st.just(str(files["out"] / f"{dest}.out"))
    if kind in ("probability", "_epsilon", "tol", "smoothing"):
        return st.sampled_from(["0.5", "0.9"])
    if kind == "cell-size":
        return st.sampled_from(["1.25", "2"])
    if action.type is not None and kind != "Path":
        return st.sampled_from(["1", "2", "3"])
    if dest == "segment":
        return st.sampled_from(["A-B", "E-F"])
    return st.sampled_from([str(files[k]) for k in RIGHT_INPUT.get(dest, ["E"])])


def option_value(files, action, sane=False):
    """A strategy for one value of an argparse action, mostly sensible, often not."""
    if sane:
        return sane_value(files, action)
    noise = st.text(max_size=4)
    if action.choices:
        return st.one_of(st.sampled_from(list(action.choices)), st.sampled_from(list(action.choices)), noise)
    dest, kind = action.dest, getattr(action.type, "__name__", "")
    if kind in ("output_path", "output_folder") or dest in getattr(action, "_outputs", ()):
        return st.one_of(st.just(str(files["out"] / "a.out")), path_pool(files, outputs=True))
    if action.type is not None and kind not in ("Path",):
        return st.one_of(st.sampled_from(GOOD_NUMBERS), st.sampled_from(NUMBERS), noise)
    if dest in ("segment",):
        return st.sampled_from(["A-B", "E-F", "Z-Z", ""])
    right = st.sampled_from([str(files[k]) for k in RIGHT_INPUT.get(dest, ["E"])])
    return st.one_of(right, path_pool(files, outputs=False))  # a positional or option naming a file


@st.composite
def command_line(draw, files, name: str):
    parser = cli.build_parser()
    sub = parser._subparsers._group_actions[0].choices[name]
    module = cli.command_module(name)
    argv = [name]
    sane = draw(st.booleans())  # every value acceptable (a success, mostly), or anything goes
    for action in sub._actions:
        if action.dest in ("help",) or action.default == "==SUPPRESS==":
            continue
        if action.dest in getattr(module, "OUTPUTS", ()):
            action._outputs = (action.dest,)
        if not action.option_strings:  # positional: almost always given
            if sane or draw(st.integers(0, 9)):
                argv.append(draw(option_value(files, action, sane)))
            continue
        if action.required and (sane or draw(st.integers(0, 9))):
            pass
        elif not draw(st.integers(0, 3 if sane else 1)) == 0:
            continue
        flag = draw(st.sampled_from(action.option_strings))
        if action.nargs == 0:
            argv.append(flag)
        elif isinstance(action.nargs, int):
            argv += [flag, *(draw(st.sampled_from(["1", "1", "0"] if sane else NUMBERS)) for _ in range(action.nargs))]
        else:
            argv += [flag, draw(option_value(files, action, sane))]
    if not sane and not draw(st.integers(0, 9)):
        argv.insert(draw(st.integers(1, len(argv))), draw(st.text(max_size=6)))
    return argv


def stubbed(monkeypatch) -> None:
    """Commands whose work is minutes of physics or experiments: their arguments and the rule for
    outputs run for real (in cli.main, before ``run``); ``run`` itself is a no-op."""
    import sim.bullet.rollout as bullet_rollout
    from sim.rollout import obstacle_protocol, pathfinding_protocol
    from wheelchair_ppr.commands import calibrate, demo, render, reproduce, validate

    for module in (calibrate, demo, render, reproduce, validate):
        monkeypatch.setattr(module, "run", lambda args: 0)

    def fake_obstacle(steps, seed, abnormal, map_path=None, episode_length=3, progress=None, **_):
        return obstacle_protocol(steps, seed, abnormal, common.load_world(map_path), episode_length)

    def fake_pathfinding(repetitions, seed, map_path=None, progress=None, **_):
        return pathfinding_protocol(repetitions, seed, *common.load_world(map_path, with_route=True))

    monkeypatch.setattr(bullet_rollout, "bullet_obstacle_protocol", fake_obstacle)
    monkeypatch.setattr(bullet_rollout, "bullet_pathfinding_protocol", fake_pathfinding)


def run_cli(argv: list[str]) -> tuple[int, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = cli.main(argv)
        except SystemExit as exc:  # argparse's own refusals
            code = exc.code
    return code, err.getvalue()


OUTPUT_FLAGS = {"--out", "--csv", "--plot", "--summary", "--picture", "--json"}


def written_here(files, argv) -> set[str]:
    """Fixture files this command line names as outputs only: those it may overwrite. A file
    named as an output and anywhere else (an input) must come out unchanged."""
    outs = [argv[i + 1] for i, a in enumerate(argv[:-1]) if a in OUTPUT_FLAGS]
    others = [a for i, a in enumerate(argv) if a not in outs or (i and argv[i - 1] not in OUTPUT_FLAGS)]
    root = files["root"]
    return {str(Path(o).relative_to(root)) for o in outs
            if o not in others and Path(o).is_relative_to(root)}


def check_outcome(files, before, argv, code, err) -> None:
    note(f"argv={argv!r} code={code} stderr={err!r}")
    event(f"exit {code}")
    assert "Traceback" not in err
    if code == 2:
        lines = err.strip("\n").split("\n")
        assert len(lines) == 1 and lines[0].startswith("wheelchair-ppr") and "error:" in lines[0], err
    else:
        assert code == 0 and err == "", err
    after = snapshot(files["root"])
    overwritten = written_here(files, argv)
    assert {k: v for k, v in after.items() if k not in overwritten} == \
        {k: v for k, v in before.items() if k not in overwritten}, "an input changed"
    assert not [p for p in files["root"].rglob("*.tmp")], "a temporary file was left"


# ------------------------------------------------------------------------- every command

CHEAP_STEPS = {"--steps", "--repetitions", "--trials", "--states", "--restarts", "--max-iter",
               "--max-length", "--max-steps", "--episode-length", "--seeds", "--runs"}
#: Counts whose default is a long run (assist: 200 runs of 200 steps, physics with --sim bullet),
#: given a small value when the drawn command line leaves them out.
CHEAP_DEFAULTS = {"assist": ("--seeds", "2")}


@pytest.mark.parametrize("name", cli.COMMANDS)
@given(data=st.data())
def test_every_command_line_is_a_success_or_one_line(files, name, data):
    before = snapshot(files["root"])
    argv = data.draw(command_line(files, name))
    # the work must stay small on success: sizes above 3 are refused by the table of limits
    # anyway (tested in test_limits.py); here they are clamped to keep the suite fast
    for i, a in enumerate(argv[:-1]):
        if a in CHEAP_STEPS and argv[i + 1].strip().isdecimal() and int(argv[i + 1]) > 3:
            argv[i + 1] = "3"
    if name in CHEAP_DEFAULTS and CHEAP_DEFAULTS[name][0] not in argv:
        argv = [argv[0], *CHEAP_DEFAULTS[name], *argv[1:]]
    try:
        with pytest.MonkeyPatch.context() as mp:
            stubbed(mp)
            code, err = run_cli(argv)
        check_outcome(files, before, argv, code, err)
    finally:
        clean_outputs(files, before)


# --------------------------------------------------------------------------- every reader

json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-3, 300) | st.floats(allow_nan=True) | st.text(max_size=5),
    lambda children: st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=6), children, max_size=4),
    max_leaves=12,
)


def mutate(obj, draw):
    """``obj`` with one place (a key of an object, an item of a list) replaced by a random value."""
    obj = copy.deepcopy(obj)
    node = obj
    for _ in range(draw(st.integers(0, 4))):
        if isinstance(node, dict) and node:
            key = draw(st.sampled_from(sorted(node)))
            if not isinstance(node[key], (dict, list)) or not node[key]:
                break
            node = node[key]
        elif isinstance(node, list) and node:
            i = draw(st.integers(0, len(node) - 1))
            if not isinstance(node[i], (dict, list)) or not node[i]:
                break
            node = node[i]
    if isinstance(node, dict) and node:
        key = draw(st.sampled_from(sorted(node)))
        if draw(st.integers(0, 4)):
            node[key] = draw(json_values)
        else:
            del node[key]
    elif isinstance(node, list) and node:
        node[draw(st.integers(0, len(node) - 1))] = draw(json_values)
    return obj


def damaged_bytes(data: bytes, draw) -> bytes:
    kind = draw(st.sampled_from(["cut", "flip", "insert"]))
    i = draw(st.integers(0, len(data)))
    if kind == "cut":
        return data[:i]
    if kind == "flip":
        return data[:i] + draw(st.binary(min_size=1, max_size=3)) + data[i + 3:]
    return data[:i] + draw(st.sampled_from([b"[", b"{", b"true", b"NaN", b"1e999", b"\xff", b"\"", b",", b"-1"])) + data[i:]


READERS = {
    "episodes": lambda path: read_episodes(path),
    "model": lambda path: load_model(path),
    "json": lambda path: read_json(path, ("ppr-episodes",)),
}


@pytest.mark.parametrize("reader", sorted(READERS))
@pytest.mark.parametrize("source", ["E", "P", "P2", "P3", "F"])
@given(data=st.data())
def test_every_reader_reads_or_refuses_in_one_line(files, reader, source, data):
    original = files["originals"][files[source].name]
    obj = json.loads(original)
    how = data.draw(st.sampled_from(["mutate", "bytes", "random"]))
    if how == "mutate":
        raw = json.dumps(mutate(obj, data.draw)).encode()
    elif how == "bytes":
        raw = damaged_bytes(original, data.draw)
    else:
        raw = json.dumps(data.draw(json_values)).encode()
    path = files["out"] / "input.json"
    path.write_bytes(raw)
    try:
        READERS[reader](path)
        event("read")
    except UserInputError as exc:
        event("refused")
        assert "\n" not in str(exc) and str(path) in str(exc), str(exc)
    assert path.read_bytes() == raw


@given(st.data())
def test_map_and_route_files_read_or_refuse_in_one_line(tmp_path_factory, data):
    folder = tmp_path_factory.mktemp("maps")
    text = data.draw(st.one_of(
        st.text(alphabet="#.ABCDEFZ?\n ", max_size=60),
        st.just(ROOM).map(lambda t: t),
    ))
    if data.draw(st.booleans()):  # a good map with one character changed
        i = data.draw(st.integers(0, len(ROOM) - 1))
        text = ROOM[:i] + data.draw(st.sampled_from(list("#.AZ\n?é"))) + ROOM[i + 1:]
    path = folder / "m.txt"
    path.write_text(text, encoding="utf-8")
    route = {"format": "ppr-route", "version": 1, "start_heading": 0,
             "segments": [{"cells": [[1, 1], [2, 1]]}] * 5}
    has_route = data.draw(st.booleans())
    if has_route:
        (folder / "m.route.json").write_text(json.dumps(mutate(route, data.draw)))
    try:
        grid = load_map(path)
        load_route(grid, path)
    except UserInputError as exc:
        assert "\n" not in str(exc), str(exc)
    assert path.read_text(encoding="utf-8") == text


# --------------------------------------------------------------------------- the learners

ids = st.one_of(st.integers(-2, 4), st.floats(allow_nan=True, allow_infinity=True), st.booleans(),
                st.sampled_from([1.0, 2.0, np.int64(1), np.uint8(2), np.float64(1.5)]), st.text(max_size=2), st.none())
episode = st.one_of(
    st.lists(st.tuples(ids, ids).map(list), max_size=5),
    st.lists(st.tuples(st.integers(0, 2), st.integers(0, 2)).map(list), min_size=1, max_size=6).map(np.array),
    st.sampled_from([None, "x", 3, [[0]], [[0, 1, 2]], np.zeros((2, 3)), np.array([[True, False]])]),
)


@given(st.lists(episode, max_size=5), st.sampled_from(["counts", "ppr"]))
def test_episode_sets_and_fit_take_whole_ids_or_refuse(episodes, learner):
    def whole(v):
        return (isinstance(v, (int, np.integer)) and not isinstance(v, bool)) or (
            isinstance(v, (float, np.floating)) and np.isfinite(v) and float(v).is_integer())

    try:
        data = EpisodeSet(["a", "b", "c"], ["x", "y", "z"], episodes)
    except UserInputError as exc:
        assert "\n" not in str(exc)
        return
    for raw, kept in zip(episodes, data.episodes):
        steps = np.asarray(raw).tolist() if isinstance(raw, np.ndarray) else raw
        assert kept.dtype == np.int64 and kept.shape == (len(steps), 2)
        assert all(whole(v) for s in steps for v in s) and kept.tolist() == [[int(v) for v in s] for s in steps]
    fit = ActionCounts() if learner == "counts" else PPRLearner(max_test=2)
    try:
        fit.fit(data)
    except ValueError as exc:  # only the one refusal of good ids: nothing to learn from
        assert data.n_steps == 0 and "no step" in str(exc)


# --------------------------------------------------------------------------- both envs

actions = st.one_of(st.integers(-3, 5), st.booleans(), st.floats(), st.text(max_size=2), st.none(),
                    st.lists(st.integers(0, 2), max_size=2), st.sampled_from([np.int64(1), np.array(2), np.bool_(True)]))
coords = st.one_of(st.integers(-2, 22), st.floats(allow_nan=True), st.booleans(), st.text(max_size=1),
                   st.sampled_from([np.int64(3), 10**40]))
options = st.one_of(
    st.none(), st.text(max_size=3), st.lists(st.integers(0, 5), max_size=3),
    st.fixed_dictionaries({"state": st.one_of(st.lists(coords, max_size=4), st.text(max_size=3), st.none(),
                                              st.tuples(st.integers(1, 18), st.integers(1, 18), st.integers(-1, 8)).map(list))}),
    st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
)


def is_action(a) -> bool:
    return isinstance(a, (int, np.integer)) and not isinstance(a, (bool, np.bool_)) and 0 <= a < 3 or (
        isinstance(a, np.ndarray) and a.shape == () and a.dtype.kind in "iu" and 0 <= a < 3)


def env_case(env, opts, acts) -> None:
    try:
        _, info = env.reset(seed=0, options=opts)
    except UserInputError as exc:
        event("reset refused")
        assert "\n" not in str(exc)
        state = opts.get("state") if isinstance(opts, dict) else None
        assert not isinstance(opts, dict) or state is not None
        return
    event("reset")
    if isinstance(opts, dict) and isinstance(opts.get("state"), list):
        event("reset at the state asked for")
        assert info["state"] == [int(v) for v in opts["state"]]
        assert all(type(v) is int or isinstance(v, np.integer) for v in opts["state"])
    for a in acts:
        try:
            env.step(a)
            event("step")
            assert is_action(a), a
        except UserInputError as exc:
            assert not is_action(a) and "\n" not in str(exc)


@pytest.fixture(scope="module")
def grid_env():
    from sim.envs.grid_env import WheelchairGridEnv

    env = WheelchairGridEnv()
    yield env
    env.close()


@pytest.fixture(scope="module")
def bullet_env():
    from sim.envs.bullet_env import WheelchairBulletEnv

    env = WheelchairBulletEnv()
    yield env
    env.close()


@given(options, st.lists(actions, max_size=6))
def test_grid_env_steps_or_refuses(grid_env, opts, acts):
    env_case(grid_env, opts, acts)


@settings(max_examples=max(3, settings.default.max_examples // 4))
@given(options, st.lists(actions, max_size=2))
def test_bullet_env_steps_or_refuses(bullet_env, opts, acts):
    env_case(bullet_env, opts, acts)


cells = st.sampled_from(["3", "4", "5", "6", "7", "sim", "ppr", "fsc", "oracle", "rmsd", "kl", "error", "0", "1",
                         "-1", "1.5", "nan", "inf", "x", "", "100000000000000000000", '"a,b"'])


@given(st.lists(st.lists(cells, min_size=6, max_size=8), max_size=6), st.booleans(), st.sampled_from(["3", "5", "7", "sim"]))
def test_results_reads_figure_csvs_or_refuses_in_one_line(tmp_path_factory, rows, header, figure):
    folder = tmp_path_factory.mktemp("results")
    from wheelchair_ppr.commands.reproduce import COLUMNS

    text = (",".join(COLUMNS) + "\n" if header else "") + "".join(",".join(r) + "\n" for r in rows)
    (folder / f"figure{figure}.csv").write_text(text)
    code, err = run_cli(["results", str(folder)])
    note(f"{text!r} -> {code} {err!r}")
    assert "Traceback" not in err
    assert (code == 0 and err == "") or (code == 2 and len(err.strip().splitlines()) == 1), err
    assert (folder / f"figure{figure}.csv").read_text() == text
