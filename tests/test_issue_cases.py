"""Every misuse the robustness review listed (issue 12), as a table: each gives one clear line (exit
2 naming what is wrong) or a correct result, and no input changes."""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import re

import numpy as np
import pytest

from learning.baum_welch import BaumWelch
from learning.episodes import EpisodeSet, read_episodes
from learning.errors import UserInputError
from learning.ppr_learn import PPRLearner
from learning.ppr_variants import ContextPPRLearner
from learning.reactive import ActionCounts
from tests.conftest import learned_obstacle
from wheelchair_ppr.cli import main

ROOM = "#########\n#A..B..C#\n#.......#\n#D..E..F#\n#########\n"


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    d = tmp_path_factory.mktemp("issue12")
    learned_obstacle(d, 60, 2)
    (d / "map.txt").write_text("#####\n#...#\n#...#\n#####\n")
    (d / "room.txt").write_text(ROOM)
    nested = "[" * 50_000 + "]" * 50_000
    (d / "room.route.json").write_text('{"format": "ppr-route", "version": 1, "x": ' + nested + "}")
    (d / "deep.json").write_text('{"format": "ppr-episodes", "version": 1, "x": ' + nested + "}")
    (d / "deepm.json").write_text('{"format": "ppr-model", "version": 1, "x": ' + nested + "}")
    e = json.loads((d / "E.json").read_text())
    e["meta"]["states"] = [[[1, 2]], "x"]
    (d / "badstates.json").write_text(json.dumps(e))
    e = json.loads((d / "E.json").read_text())
    e["version"] = True
    (d / "vtrue.json").write_text(json.dumps(e))
    m = json.loads((d / "M.json").read_text())  # every value scaled towards 1e308
    scale = 1e308 / max(np.abs(m["m_oaq"]).max(), np.abs(m["m_oa"]).max(), 1.0)
    m["m_oa"] = (np.array(m["m_oa"]) * scale).tolist()
    m["m_oaq"] = (np.array(m["m_oaq"]) * scale).tolist()
    (d / "huge.json").write_text(json.dumps(m))
    with open(d / "big.json", "wb") as handle:  # 200 MB, sparse
        handle.write(b'{"format": "ppr-model", "version": 1')
        handle.truncate(200 * 2**20)
    rng = np.random.default_rng(0)
    walls = rng.random((500, 500)) < 0.15
    walls[0, :] = walls[-1, :] = walls[:, 0] = walls[:, -1] = True
    (d / "big.txt").write_text("\n".join("".join("#" if w else "." for w in row) for row in walls) + "\n")
    return d


def digest(d):
    """Contents of the folder's files (the sparse 200 MB one by size and time: it is never read)."""
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() if p.stat().st_size < 2**24
            else (p.stat().st_size, p.stat().st_mtime_ns) for p in sorted(d.iterdir()) if p.is_file()}


# (argv with {d} for the folder, the expected exit code, a regex the one stderr line (exit 2) or
# the stdout (exit 0) must match)
CLI_CASES = [
    # an output naming an input
    ("learn {d}/E.json --out {d}/E.json", 2, r"--out .*E.json: is the input EPISODES"),
    ("learn {d}/E.json --method fsc --out {d}/E.json", 2, r"is the input EPISODES"),
    ("detect {d}/E.json --normal {d}/M.json --abnormal {d}/M.json --csv {d}/E.json", 2, r"--csv .*is the input EPISODES"),
    ("detect {d}/E.json --normal {d}/M.json --abnormal {d}/M.json --csv {d}/M.json", 2, r"is the input --normal"),
    ("map --episodes {d}/E.json --out {d}/E.json", 2, r"is the input --episodes"),
    ("rollout --map {d}/map.txt --task obstacle --steps 5 --out {d}/map.txt", 2, r"is the input --map"),
    ("validate --out {d}/R.json --plot {d}/R.json", 2, r"--plot .*R.json: is also --out"),
    # seeds
    ("rollout --task obstacle --steps 5 --seed -1 --out {d}/x.json", 2, r"argument --seed: .*from 0 to"),
    ("render --seed -1 --out {d}/x.png", 2, r"argument --seed: "),
    ("evaluate {d}/M.json --task obstacle --seed -1", 2, r"argument --seed: "),
    ("validate --seed -1 --out {d}/x.json", 2, r"argument --seed: "),
    ("learn {d}/E.json --method fsc --seed -1 --out {d}/x.json", 2, r"argument --seed: "),
    # numbers
    ("validate --cell-size 0 --out {d}/x.json", 2, r"--cell-size: .*from 1 to 10"),
    ("validate --cell-size -1 --out {d}/x.json", 2, r"--cell-size: .*from 1 to 10"),
    ("validate --cell-size nan --out {d}/x.json", 2, r"--cell-size: .*got nan"),
    ("validate --cell-size 0.1 --out {d}/x.json", 2, r"--cell-size: .*got 0.1"),
    ("map --max-steps -1 --out {d}/x.png", 2, r"--max-steps: .*from 0 to"),
    ("rollout --task obstacle --steps 5 --noise bogus --out {d}/x.json", 2, r"--noise: invalid choice: 'bogus'"),
    ("rollout --sim grid --task obstacle --steps 5 --noise bogus --out {d}/x.json", 2, r"invalid choice"),
    # reproduce --out
    ("reproduce --quick --out {d}/E.json", 2, r"E.json: is a file, not a folder"),
    ("reproduce --quick --out {d}/E.json/figures", 2, r"E.json is a file, not a folder"),
    # huge sizes
    ("rollout --task obstacle --steps 1000000000 --out {d}/x.json", 2, r"limit of --steps"),
    ("rollout --task obstacle --steps 100000000000000000000 --out {d}/x.json", 2, r"limit of --steps"),
    ("evaluate {d}/M.json --task obstacle --steps 1000000000", 2, r"limit of --steps"),
    ("evaluate {d}/M.json --task obstacle --steps 100000000000000000000", 2, r"limit of --steps"),
    ("validate --steps 1000000000 --out {d}/x.json", 2, r"limit of --steps"),
    ("validate --steps 100000000000000000000 --out {d}/x.json", 2, r"limit of --steps"),
    ("learn {d}/E.json --method fsc --states 1000000 --out {d}/x.json", 2, r"from 1 to 100 \(the limit of --states\)"),
    ("render --width 100000 --height 100000 --out {d}/x.png", 2, r"limit of --width"),
    ("rollout --task pathfinding --repetitions 1000000000 --out {d}/x.json", 2, r"limit of --repetitions"),
    # JSON nested 50,000 deep
    ("learn {d}/deep.json --out {d}/x.json", 2, r"deep.json: lists and objects nested more than 64 deep"),
    ("inspect {d}/deepm.json", 2, r"nested more than 64 deep"),
    ("evaluate {d}/deepm.json --task obstacle", 2, r"nested more than 64 deep"),
    ("detect {d}/deep.json --normal {d}/M.json --abnormal {d}/M.json", 2, r"nested more than 64 deep"),
    ("detect {d}/E.json --normal {d}/deepm.json --abnormal {d}/M.json", 2, r"nested more than 64 deep"),
    ("rollout --task pathfinding --repetitions 1 --map {d}/room.txt --out {d}/x.json", 2, r"room.route.json: .*64 deep"),
    # readers
    ("map --episodes {d}/badstates.json --out {d}/x.png", 2, r"meta.states\[0\]\[0\] must be \[x, y, heading\]"),
    ("learn {d}/vtrue.json --out {d}/x.json", 2, r"version True is not supported"),
    ("learn {d}/big.json --out {d}/x.json", 2, r"209,715,200 bytes, more than the limit"),
    # a model with values near 1e308: finite results, not "RMSD nan" and "alarms: none"
    ("evaluate {d}/huge.json --task obstacle --trials 2 --steps 30", 0, r"^obstacle: RMSD \d+\.\d+ \+- \d"),
    ("detect {d}/E.json --normal {d}/huge.json --abnormal {d}/M.json --quiet", 0, r"^alarms at steps: .*\(60 steps"),
    # big maps: ready at once; without waypoints, refused before anything is built
    ("rollout --map {d}/big.txt --task obstacle --steps 200 --out {d}/x.json", 0, r"wrote .*200 steps"),
    ("rollout --map {d}/big.txt --task pathfinding --repetitions 1 --out {d}/x.json", 2, r"needs waypoints A..F"),
]


@pytest.mark.parametrize("argv, code, pattern", CLI_CASES, ids=[c[0].replace("{d}/", "")[:60] for c in CLI_CASES])
def test_issue_case_on_the_command_line(folder, argv, code, pattern):
    before = digest(folder)
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            got = main(argv.replace("{d}", str(folder)).split())
        except SystemExit as exc:
            got = exc.code
    err = err.getvalue()
    assert got == code, (got, err)
    assert "Traceback" not in err and "nan" not in out.getvalue().lower()
    if code == 2:
        assert len(err.strip().splitlines()) == 1 and err.startswith("wheelchair-ppr "), err
        assert re.search(pattern, err), err
    else:
        assert err == "" and re.search(pattern, out.getvalue(), re.M), out.getvalue()
    (folder / "x.json").unlink(missing_ok=True)
    assert digest(folder) == before


def test_validate_writes_neither_file_when_the_plot_fails(folder, monkeypatch):
    import wheelchair_ppr.commands.validate as validate

    def broken(rep, path):
        raise UserInputError(f"{path}: cannot write the file (No space left on device)")

    monkeypatch.setattr(validate, "draw_report", broken)
    err = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        code = main(["validate", "--steps", "3", "--out", str(folder / "R.json"), "--plot", str(folder / "R.png")])
    assert code == 2 and "R.png: cannot write the file" in err.getvalue()
    assert not (folder / "R.json").exists() and not (folder / "R.png").exists()
    assert not list(folder.glob(".*.tmp"))


OBS, ACTS = ["clear", "near", "ahead"], ["forward", "left", "right"]
GOOD = np.array([[0, 0], [1, 1], [2, 2]])


def fit_with(learner, step):
    data = EpisodeSet(OBS, ACTS, [GOOD] * 3)
    data.episodes[1] = np.array([[0, 0], step], dtype=object if any(isinstance(v, float) for v in step) else None)
    return learner.fit(data)


LIBRARY_CASES = [
    ("ppr: observation beyond the names", lambda: fit_with(PPRLearner(), [5, 0]), "episode 1, step 1: unknown observation id 5"),
    ("ppr-svd: observation beyond the names", lambda: fit_with(PPRLearner(method="svd"), [5, 0]), "unknown observation id 5"),
    ("ppr: action -1", lambda: fit_with(PPRLearner(), [0, -1]), "episode 1, step 1: unknown action id -1"),
    ("ppr-svd: action -1", lambda: fit_with(PPRLearner(method="svd"), [0, -1]), "unknown action id -1"),
    ("context: observation beyond the names", lambda: fit_with(ContextPPRLearner(), [3, 0]), "unknown observation id 3"),
    ("context: action -1", lambda: fit_with(ContextPPRLearner(), [0, -1]), "unknown action id -1"),
    ("ppr: NaN id", lambda: fit_with(PPRLearner(), [float("nan"), 0]), "observation id nan is not a whole number"),
    ("fsc: NaN id", lambda: fit_with(BaumWelch(n_restarts=1), [0, float("nan")]), "action id nan is not a whole number"),
    ("EpisodeSet: 1.5 refused", lambda: EpisodeSet(OBS, ACTS, [[[1.5, 0]]]), "episode 0, step 0: observation id 1.5 is not a whole number"),
    ("EpisodeSet: True refused", lambda: EpisodeSet(OBS, ACTS, [[[0, True]]]), "action id True is a boolean"),
    ("fit(list)", lambda: PPRLearner().fit([[[0, 0]]]), "expected an EpisodeSet"),
    ("fit(None)", lambda: PPRLearner().fit(None), "expected an EpisodeSet"),
    ("context fit(None)", lambda: ContextPPRLearner().fit(None), "expected an EpisodeSet"),
    ("fsc fit(list)", lambda: BaumWelch().fit([GOOD]), "expected an EpisodeSet"),
    ("counts fit(None)", lambda: ActionCounts().fit(None), "expected an EpisodeSet"),
]


def _env_cases():
    def grid(fn):
        def run():
            from sim.envs.grid_env import WheelchairGridEnv

            env = WheelchairGridEnv()
            env.reset(seed=0)
            return fn(env)
        return run

    return [
        ("grid step(True)", grid(lambda e: e.step(True)), r"action True is not in Discrete\(3\)"),
        ("grid state [1.5, 1, 0]", grid(lambda e: e.reset(options={"state": [1.5, 1, 0]})), "three whole numbers, got \\[1.5, 1, 0\\]"),
        ("grid state [True, 1, 0]", grid(lambda e: e.reset(options={"state": [True, 1, 0]})), "three whole numbers"),
        ("grid options 'x'", grid(lambda e: e.reset(options="x")), "options must be a dict"),
        ("grid state [1, 1]", grid(lambda e: e.reset(options={"state": [1, 1]})), r"must be \[x, y, heading\], three whole numbers, got \[1, 1\]"),
        ("grid state 'x'", grid(lambda e: e.reset(options={"state": "x"})), r"must be \[x, y, heading\], three whole numbers, got 'x'"),
    ]


@pytest.mark.parametrize("name, call, message", LIBRARY_CASES + _env_cases(), ids=lambda v: v if isinstance(v, str) else "")
def test_issue_case_in_python(name, call, message):
    with pytest.raises(UserInputError, match=message) as info:
        call()
    assert "\n" not in str(info.value)


def test_read_episodes_of_a_file_the_cli_reads(folder):
    assert read_episodes(folder / "E.json").n_steps == 60
