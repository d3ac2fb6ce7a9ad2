"""Misuses a review of the command line found accepted or badly worded: an option the run would
ignore, a model whose names are another task's, a route file that only some commands checked, a
results CSV with holes, and "wrote FILE" printed for a file a later failure kept from appearing.
Each exits 2 with one line naming what is wrong, and no input changes."""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import re
import shutil

import pytest

from tests.conftest import learned_obstacle
from wheelchair_ppr.cli import given_options, main


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    from sim.maps import default_map_path, route_path_for

    d = tmp_path_factory.mktemp("refusals")
    learned_obstacle(d, 60, 3)
    model = json.loads((d / "M.json").read_text())
    (d / "renamed.json").write_text(json.dumps({**model, "observations": ["x", "y", "z"]}))
    (d / "swapped.json").write_text(json.dumps({**model, "actions": ["forward", "right", "left"]}))
    (d / "half.json").write_text(json.dumps({**model, "initial": [0.5] + model["initial"][1:]}))
    stream = json.loads((d / "E.json").read_text())
    (d / "no_steps.json").write_text(json.dumps({**stream, "episodes": [[], []]}))
    route = json.loads(route_path_for(default_map_path()).read_text())
    for name, edit in (("cut", None), ("from", ("from", "Q")), ("to", ("to", "A"))):
        shutil.copy(default_map_path(), d / f"{name}.txt")
        if edit is None:
            text = route_path_for(default_map_path()).read_text()[:200]
        else:
            bad = json.loads(json.dumps(route))
            bad["segments"][2][edit[0]] = edit[1]
            text = json.dumps(bad)
        (d / f"{name}.route.json").write_text(text)
    header = "figure,method,size,trial,seed,metric,value\n"
    row = "3,ppr,30,0,30003000,rmsd,0.25\n"
    for name, text in (("nan", header + row + "3,ppr,30,1,30003001,rmsd,nan\n"),
                       ("extra", header + row + "3,ppr,30,1,30003001,rmsd,0.2,7,8\n"),
                       ("short", header + row + "3,ppr,30,1\n"),
                       ("empty", header),
                       ("wrongfig", header + "4,ppr,30,0,30003000,kl,0.25\n"),
                       ("negsize", header + "3,ppr,-60,0,30003000,rmsd,0.25\n"),
                       ("unkmetric", header + "3,ppr,30,0,30003000,bogus,0.25\n")):
        (d / name).mkdir()
        (d / name / "figure3.csv").write_text(text)
    (d / "empty.json").write_text("{}")
    return d


def digest(d):
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(d.rglob("*")) if p.is_file()}


CASES = [
    # options the run would ignore
    ("rollout --task obstacle --steps 30 --noise realistic --out {d}/x.json", r"--noise is for --sim bullet"),
    ("rollout --task obstacle --steps 30 --physics accurate --out {d}/x.json", r"--physics is for --sim bullet"),
    ("rollout --task pathfinding --repetitions 1 --episode-length 4 --out {d}/x.json", r"--episode-length is for the obstacle"),
    ("drive --driver floor --task pathfinding --runs 1 --episode-length 5 --out {d}/x.json", r"--episode-length is for --task obstacle"),
    # typed on the grid, --noise is refused whatever its value (it would be ignored), as rollout does
    ("rollout --task obstacle --steps 30 --noise ideal --out {d}/x.json", r"--noise is for --sim bullet"),
    ("drive --driver teacher --task obstacle --steps 30 --noise ideal --out {d}/x.json", r"--noise is for --sim bullet"),
    ("assist --normal {d}/M.json --abnormal {d}/M.json --noise ideal --seeds 1", r"--noise is for --sim bullet"),
    ("learn {d}/E.json --states 3 --out {d}/x.json", r"--states is for --method fsc"),
    ("learn {d}/E.json --method ppr-context --smoothing 0.5 --out {d}/x.json", r"--smoothing is for --method fsc"),
    ("learn {d}/E.json --method fsc --epsilon 0.9 --out {d}/x.json", r"--epsilon is for --method ppr or ppr-svd"),
    ("learn {d}/E.json --method fsc --eps=0.9 --out {d}/x.json", r"--epsilon is for --method ppr or ppr-svd"),
    ("learn {d}/E.json --method ppr-context --max-length 2 --out {d}/x.json", r"--max-length is for --method ppr or"),
    ("evaluate {d}/M.json --task obstacle --segment A-B", r"--segment is for --task pathfinding"),
    ("evaluate {d}/M.json --task pathfinding --steps 50", r"--steps is for the obstacle tasks"),
    # names, not only counts
    ("evaluate {d}/renamed.json --task obstacle --trials 1", r"renamed.json: its 3 observations are not the obstacle task's"),
    ("evaluate {d}/swapped.json --task obstacle --trials 1", r"swapped.json: its actions .* are not"),
    ("evaluate {d}/M.json --task pathfinding --trials 1", r"M.json: its 3 observations are not the pathfinding task's"),
    ("detect {d}/E.json --normal {d}/renamed.json --abnormal {d}/M.json", r"renamed.json: the model's observations \[x, y, z\] are not"),
    ("detect {d}/E.json --normal {d}/M.json --abnormal {d}/swapped.json", r"swapped.json: the model's actions"),
    # route files: every command that reads one checks all of it
    ("map --map {d}/cut.txt --out {d}/x.png", r"cut.route.json:\d+:\d+: not JSON"),
    ("map --map {d}/from.txt --out {d}/x.png", r"from.route.json: segment 3 has \"from\": \"Q\".* must be 'C'"),
    ("rollout --task pathfinding --repetitions 1 --map {d}/from.txt --out {d}/x.json", r"segment 3 has \"from\""),
    ("drive --driver teacher --task pathfinding --runs 1 --map {d}/to.txt --out {d}/x.json", r"segment 3 has \"to\": \"A\".* must be 'D'"),
    # results CSVs with holes
    ("results {d}/nan", r"figure3.csv:3: value must be a finite number, got nan"),
    ("results {d}/extra", r"figure3.csv:3: expected 7 fields"),
    ("results {d}/short", r"figure3.csv:3: expected 7 fields"),
    ("results {d}/empty", r"figure3.csv: a header and no rows"),
    ("results {d}/wrongfig", r"figure3.csv:2: a row of figure 4 in figure 3's file"),
    ("results {d}/negsize", r"figure3.csv:2: size must be at least 1"),
    ("results {d}/unkmetric", r"figure3.csv: no row is of a metric figure 3's table reports \(the file's: bogus\)"),
    # wording
    ("drive --driver floor --task pathfinding --runs 1 --max-steps 0 --out {d}/x.json", r"\(the limit of --max-steps\)"),
    ("demo --out {d}/demo --drive-steps -1", r"\(the limit of --drive-steps\)"),
    ("calibrate --noise = --samples 1 --out {d}/x.json", r"--noise: '=' names no parameter"),
    ("calibrate --noise realistic range_sigma=1e400 --samples 1 --out {d}/x.json",
     r"--noise: noise range_sigma must be a finite number, got inf"),
    ("calibrate --noise range_sigma=1 range_sigma=2 --samples 1 --out {d}/x.json", r"--noise: range_sigma is given twice"),
    ("assist --normal {d}/M.json --abnormal {d}/M.json --sim bullet --noise bogus --seeds 1",
     r"unknown noise preset 'bogus'; choose from ideal, realistic, then KEY=VALUE"),
    ("inspect {d}/empty.json", r"empty.json: not a model file \(no \"format\" key"),
    ("learn {d}/empty.json --out {d}/x.json", r"empty.json: no \"format\" key; expected \"format\": \"ppr-episodes\""),
    ("map --map {d}/E.json --out {d}/x.png", r"E.json:1:1: this is JSON, not a map"),
    ("detect {d}/no_steps.json --normal {d}/M.json --abnormal {d}/M.json", r"no_steps.json: the episodes hold no step to detect on"),
    ("validate --out {d}/v.png", r"--out .*v.png: the report is JSON, and its picture would take the same name"),
    ("evaluate {d}/half.json --task obstacle", r"half.json: \"initial\"\[0\] is 0.5; the empty test"),
]


@pytest.mark.parametrize("argv, pattern", CASES, ids=[c[0].replace("{d}/", "")[:60] for c in CASES])
def test_refused_with_one_line(folder, argv, pattern):
    before = digest(folder)
    out, err = io.StringIO(), io.StringIO()
    words = [w.replace("{d}", str(folder)) for w in argv.split()]
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            got = main(words)
        except SystemExit as exc:
            got = exc.code
    err = err.getvalue()
    assert got == 2, (got, err, out.getvalue())
    assert len(err.strip().splitlines()) == 1 and err.startswith("wheelchair-ppr "), err
    assert re.search(pattern, err), err
    assert digest(folder) == before  # no input changed, no output left


def test_an_empty_file_name_is_named_as_such(folder):
    err = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        assert main(["learn", "", "--out", str(folder / "x.json")]) == 2
        with pytest.raises(SystemExit) as info:  # argparse's own refusal of an option's value
            main(["learn", str(folder / "E.json"), "--out", ""])
    assert info.value.code == 2
    assert "episodes: an empty file name" in err.getvalue()
    assert "argument --out: an empty file name" in err.getvalue()


def test_no_wrote_line_for_an_output_a_later_failure_kept_back(folder, monkeypatch):
    """drive writes its episodes, then its summary, then its picture: when the picture fails,
    none of the three appears and none is reported written."""
    import wheelchair_ppr.plotting as plotting
    from learning.errors import UserInputError

    def broken(*args, **kwargs):
        raise UserInputError("x.png: cannot write the file (No space left on device)")

    monkeypatch.setattr(plotting, "drive_picture", broken)
    out, err = io.StringIO(), io.StringIO()
    outputs = [folder / "d.json", folder / "s.json", folder / "x.png"]
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(["drive", str(folder / "M.json"), "--task", "obstacle", "--steps", "30",
                     "--out", str(outputs[0]), "--summary", str(outputs[1]), "--picture", str(outputs[2])])
    assert code == 2 and "cannot write the file" in err.getvalue()
    assert "wrote" not in out.getvalue() and "30 steps driven by" in out.getvalue()
    assert not any(p.exists() for p in outputs)
    # and when all succeed, each is reported once it is in place
    monkeypatch.undo()
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        assert main(["drive", str(folder / "M.json"), "--task", "obstacle", "--steps", "30",
                     "--out", str(outputs[0]), "--summary", str(outputs[1])]) == 0
    assert out.getvalue().splitlines()[-2:] == [f"wrote {outputs[0]}", f"wrote {outputs[1]}"]
    for p in outputs[:2]:
        p.unlink()


def test_given_options_reads_what_argparse_reads():
    from wheelchair_ppr.cli import build_parser

    parser = build_parser("learn")
    command = parser._subparsers._group_actions[0].choices["learn"]
    assert given_options(command, ["learn", "E.json", "--out", "m.json"]) == {"out"}
    assert given_options(command, ["learn", "E.json", "--eps=0.9", "--states", "3", "--out", "m.json"]) == \
        {"epsilon", "states", "out"}
    assert given_options(command, ["learn", "--", "--states"]) == set()  # after --, a value


def test_announce_waits_for_its_own_block_only(tmp_path, capsys):
    """A line is printed when the block that wrote the file has put it in place: at once outside
    any block, at the end of the innermost one (a demo's step inside the demo), never on failure."""
    from learning.fileio import announce, atomic_write_text, deferred_writes

    announce("outside")
    assert capsys.readouterr().out == "outside\n"
    with deferred_writes():
        with deferred_writes():
            atomic_write_text(tmp_path / "a.txt", "a")
            announce("wrote a")
            assert capsys.readouterr().out == "" and not (tmp_path / "a.txt").exists()
        assert capsys.readouterr().out == "wrote a\n" and (tmp_path / "a.txt").exists()
        with pytest.raises(RuntimeError), deferred_writes():
            atomic_write_text(tmp_path / "b.txt", "b")
            announce("wrote b")
            raise RuntimeError
    assert capsys.readouterr().out == "" and not (tmp_path / "b.txt").exists()
