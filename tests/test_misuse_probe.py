"""Misuses a probe of every command found (2026-12-22) that ended in a traceback, wrote something
other than what was asked, or lost a file: each now exits 2 with one line (or does what the name
says), and nothing is left behind. docs/input-checks.md lists them with the older checks."""

from __future__ import annotations

import contextlib
import io
import json
import os
import stat
import subprocess
import sys

import pytest

from learning.fileio import report_json
from tests.conftest import learned_obstacle
from wheelchair_ppr.cli import main


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    d = tmp_path_factory.mktemp("probe")
    learned_obstacle(d, 300, 4)
    return d


def refused(capsys, argv, *words):
    """``argv`` exits 2 with one line on stderr holding each of ``words`` (a refusal while the
    options are read is argparse's exit)."""
    try:
        code = main(argv)
    except SystemExit as exc:
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and all(w in err[0] for w in words), err
    return err[0]


def test_a_number_too_long_to_convert_is_the_files_fault(folder, tmp_path, capsys):
    stream = json.loads((folder / "E.json").read_text())
    text = json.dumps({**stream, "episodes": [[[12345, 0]]]}).replace("12345", "9" * 5000)
    (tmp_path / "big.json").write_text(text)
    refused(capsys, ["learn", str(tmp_path / "big.json"), "--out", str(tmp_path / "o.json")],
            "big.json", "number too long")
    assert not (tmp_path / "o.json").exists()


def test_a_device_is_read_only_up_to_the_limit(tmp_path, capsys):
    """A map or a results CSV that is a device (/dev/zero) has no size to check first: the
    readers take at most one byte past their limit (it had read until memory ran out)."""
    refused(capsys, ["map", "--map", "/dev/zero", "--out", str(tmp_path / "m.png")], "/dev/zero", "limit")
    (tmp_path / "r").mkdir()
    os.symlink("/dev/zero", tmp_path / "r" / "figure3.csv")
    refused(capsys, ["results", str(tmp_path / "r")], "figure3.csv", "limit")


def test_empty_folder_names_are_refused_not_taken_for_the_current_folder(folder, tmp_path, capsys, monkeypatch):
    """`demo --out ""` had written (over) its files in the current folder."""
    monkeypatch.chdir(tmp_path)
    refused(capsys, ["demo", "--out", ""], "--out", "empty folder name")
    refused(capsys, ["reproduce", "--quick", "--figure", "3", "--out", ""], "--out", "empty folder name")
    refused(capsys, ["results", ""], "empty folder name")
    assert os.listdir(tmp_path) == []


def test_output_names_the_system_cannot_take_are_refused_before_the_run(folder, tmp_path, capsys):
    e = str(folder / "E.json")
    refused(capsys, ["learn", e, "--out", str(tmp_path / ("a" * 260 + ".json"))], "--out", "too long")
    refused(capsys, ["learn", e, "--out", str(tmp_path / "new") + "/"], "names a folder")
    os.symlink("loop.json", tmp_path / "loop.json")  # it had been replaced by a file
    refused(capsys, ["learn", e, "--out", str(tmp_path / "loop.json")], "loops back")
    assert os.path.islink(tmp_path / "loop.json")
    (tmp_path / "loop.json").unlink()
    # a legal name near the limit: its temporary file's name is cut so that the write succeeds
    name = "c" * 250 + ".json"
    with contextlib.redirect_stdout(io.StringIO()):
        assert main(["learn", e, "--out", str(tmp_path / name)]) == 0
    assert os.listdir(tmp_path) == [name]


def test_a_read_only_output_is_refused_and_a_replaced_file_keeps_its_mode(folder, tmp_path, capsys, monkeypatch):
    e = str(folder / "E.json")
    private = tmp_path / "private.json"
    private.write_text("{}")
    private.chmod(0o600)
    with contextlib.redirect_stdout(io.StringIO()):
        assert main(["learn", e, "--out", str(private)]) == 0
    assert stat.S_IMODE(private.stat().st_mode) == 0o600  # it had come back 0644, readable by all
    assert json.loads(private.read_text())["format"] == "ppr-model"
    # a file the user may not write (for root, whom the shell's > lets write it, none is: the
    # permission check is os.access's, here answering as it does for another user)
    locked = tmp_path / "locked.json"
    locked.write_text("{}")
    locked.chmod(0o444)
    import wheelchair_ppr.commands.common as common

    real = os.access
    monkeypatch.setattr(common.os, "access", lambda p, mode: False if str(p) == str(locked) else real(p, mode))
    refused(capsys, ["learn", e, "--out", str(locked)], "read-only")
    assert locked.read_text() == "{}"


def test_pictures_are_written_in_the_format_their_name_says(folder, tmp_path, capsys):
    """They were PNG whatever their name (`--picture run.svg`); a name whose ending is no picture
    format (run.v1, a date) still gets PNG, as before."""
    m = str(folder / "M.json")
    with contextlib.redirect_stdout(io.StringIO()):
        assert main(["drive", m, "--task", "obstacle", "--steps", "30", "--out", str(tmp_path / "d.json"),
                     "--picture", str(tmp_path / "d.svg")]) == 0
        assert main(["map", "--out", str(tmp_path / "map.pdf")]) == 0
        assert main(["map", "--out", str(tmp_path / "map.jpg")]) == 0
        assert main(["map", "--out", str(tmp_path / "map.2026-12-22")]) == 0
    assert (tmp_path / "d.svg").read_bytes().startswith(b"<?xml")
    assert (tmp_path / "map.pdf").read_bytes().startswith(b"%PDF")
    assert (tmp_path / "map.jpg").read_bytes().startswith(b"\xff\xd8")
    assert (tmp_path / "map.2026-12-22").read_bytes().startswith(b"\x89PNG")


def test_validate_gives_its_default_picture_name_the_checks_of_a_typed_one(tmp_path):
    """`validate --out /dev/stdout` had made /dev/stdout.png: a regular file in /dev, as root.
    (A fresh process: under pytest's capture this process's stdout is a file, not a pipe.)"""
    proc = subprocess.run([sys.executable, "-m", "wheelchair_ppr", "validate", "--steps", "5", "--out", "/dev/stdout"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=120)
    err = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(err) == 1 and "--plot" in err[0], proc.stderr
    assert not os.path.exists("/dev/stdout.png")


def test_names_must_be_printable(folder, tmp_path, capsys):
    """A lone surrogate made `inspect` end in a UnicodeEncodeError; an escape sequence in a name
    was printed raw to the terminal. Other Unicode is text like any (a no-break space)."""
    model = json.loads((folder / "M.json").read_text())
    for i, bad in enumerate(["\ud800", "a\x1b[31mred", "two\nlines", "", "  "]):
        path = tmp_path / f"m{i}.json"
        path.write_text(json.dumps({**model, "observations": ["clear", bad, "ahead"]}))
        refused(capsys, ["inspect", str(path)], f"m{i}.json", "observations", "printable")
    (tmp_path / "ok.json").write_text(json.dumps({**model, "observations": ["clear", "near\u00a0by", "ahead"]}))
    with contextlib.redirect_stdout(io.StringIO()):
        assert main(["inspect", str(tmp_path / "ok.json")]) == 0


def test_reports_never_hold_infinity_or_nan():
    """A median delay over runs with no alarm is infinite: JSON has no such number, so null."""
    text = report_json({"median_takeover_delay": float("inf"), "x": [float("nan"), 1.5], "n": 3})
    assert json.loads(text, parse_constant=lambda c: pytest.fail(f"non-standard {c}")) == {
        "median_takeover_delay": None, "x": [None, 1.5], "n": 3}


def test_a_drive_compares_with_one_made_on_the_same_map_spelled_otherwise(folder, tmp_path, capsys, monkeypatch):
    from sim.maps import default_map_path

    (tmp_path / "maps").mkdir()
    (tmp_path / "maps" / "flat.txt").write_bytes(default_map_path().read_bytes())
    os.symlink(tmp_path / "maps" / "flat.txt", tmp_path / "link.txt")
    monkeypatch.chdir(tmp_path)
    m = str(folder / "M.json")
    with contextlib.redirect_stdout(io.StringIO()):
        for out, where in (("a.json", "maps/flat.txt"), ("b.json", "./maps/flat.txt"), ("c.json", "link.txt")):
            assert main(["drive", m, "--task", "obstacle", "--steps", "40", "--map", where, "--out", out]) == 0
        assert main(["compare-drives", "a.json", "b.json"]) == 0
        assert main(["compare-drives", "a.json", "c.json"]) == 0
    other = (tmp_path / "maps" / "other.txt")
    other.write_text(default_map_path().read_text().replace("#.", "##", 1))
    with contextlib.redirect_stdout(io.StringIO()):
        assert main(["drive", m, "--task", "obstacle", "--steps", "40", "--map", str(other), "--out", "d.json"]) == 0
    refused(capsys, ["compare-drives", "a.json", "d.json"], "different maps")


@pytest.mark.parametrize("closed", ["1", "2"])
def test_a_command_started_with_stdout_or_stderr_closed_runs(tmp_path, closed):
    """`rollout ... >&-` ended in an AttributeError from the bullet package's import (sys.stdout
    None), `2>&-` in one from the progress bar."""
    script = (f"import os, sys; os.close({closed}); "
              "os.execv(sys.executable, [sys.executable, '-m', 'wheelchair_ppr', 'rollout', '--sim', 'bullet', "
              "'--task', 'obstacle', '--steps', '4', '--out', 'o.json'])")
    proc = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, capture_output=True, timeout=120)
    assert proc.returncode == 0, proc.stderr.decode()
    assert json.loads((tmp_path / "o.json").read_text())["format"] == "ppr-episodes"
    assert b"Traceback" not in proc.stderr + proc.stdout


def test_a_device_output_needs_only_the_device_writable(monkeypatch):
    """A user who may not write in /dev (anyone but root) had `--out /dev/null` refused for the
    folder; a device is written through, its folder never touched."""
    import argparse

    import wheelchair_ppr.commands.common as common

    real = os.access
    monkeypatch.setattr(common.os, "access", lambda p, mode: False if str(p) == "/dev" else real(p, mode))
    assert common.output_path("/dev/null") == common.Path("/dev/null")
    with pytest.raises(argparse.ArgumentTypeError, match="folder /dev is not writable"):
        common.output_path("/dev/new-file.json")


def _command(*argv: str) -> list[str]:
    return [sys.executable, "-m", "wheelchair_ppr", *argv]


def test_an_output_that_is_stdout_is_written_through_it(tmp_path):
    """`--out /dev/stdout > file` and `>> file`: written through the descriptor (the rename had
    replaced the file, so `>>` lost what it held); `--out /dev/null > /dev/null` stays quiet."""
    log = tmp_path / "log.json"
    log.write_text("before\n")
    with open(log, "ab") as handle:
        proc = subprocess.run(_command("rollout", "--task", "obstacle", "--steps", "20", "--out", "/dev/stdout"),
                              stdout=handle, stderr=subprocess.PIPE, cwd=tmp_path, timeout=120)
    assert proc.returncode == 0, proc.stderr
    head, body = log.read_text().split("\n", 1)
    assert head == "before" and json.loads(body)["format"] == "ppr-episodes"
    assert b"wrote /dev/stdout" in proc.stderr
    with open(os.devnull, "wb") as null:
        proc = subprocess.run(_command("rollout", "--task", "obstacle", "--steps", "20", "--out", "/dev/null"),
                              stdout=null, stderr=subprocess.PIPE, cwd=tmp_path, timeout=120)
    assert proc.returncode == 0 and proc.stderr == b""


def test_a_hang_up_the_parent_ignores_is_ignored(tmp_path):
    """`nohup wheelchair-ppr ...`: SIGHUP set to be ignored stays ignored, so the run outlives
    the terminal (catching it had ended such runs with 129)."""
    import signal

    script = ("import signal, sys; signal.signal(signal.SIGHUP, signal.SIG_IGN); "
              "from wheelchair_ppr.commands import rollout as r; from learning.episodes import write_episodes; "
              "import time\n"
              "def slow(path, data):\n    print('staged', flush=True); time.sleep(1); write_episodes(path, data)\n"
              "r.write_episodes = slow\n"
              "from wheelchair_ppr.cli import main\n"
              "sys.exit(main(['rollout', '--task', 'obstacle', '--steps', '20', '--out', 'o.json']))")
    proc = subprocess.Popen([sys.executable, "-c", script], cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert proc.stdout.readline().strip() == b"staged"
    proc.send_signal(signal.SIGHUP)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    assert json.loads((tmp_path / "o.json").read_text())["format"] == "ppr-episodes"
