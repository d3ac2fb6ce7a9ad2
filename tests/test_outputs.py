"""The one rule for outputs (cli.main): never an input, never twice, all or nothing, no temp file left."""

import os
import signal
import subprocess
import sys
import textwrap

import pytest

from learning.errors import UserInputError
from learning.fileio import atomic_write_text, deferred_writes
from wheelchair_ppr.cli import main


def run(argv, capsys):
    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:
        code = exc.code
    return code, capsys.readouterr().err


@pytest.fixture
def episodes(tmp_path):
    path = tmp_path / "E.json"
    assert main(["rollout", "--task", "obstacle", "--steps", "30", "--out", str(path)]) == 0
    return path


def test_an_output_naming_an_input_is_refused_before_any_work(tmp_path, episodes, capsys):
    before = episodes.read_bytes()
    link = tmp_path / "link.json"
    link.symlink_to(episodes)
    room = tmp_path / "M.txt"
    room.write_text("#####\n#...#\n#####\n")
    cases = [
        ["learn", episodes, "--out", episodes],
        ["learn", episodes, "--method", "fsc", "--out", tmp_path / "." / "E.json"],
        ["learn", episodes, "--out", link],
        ["detect", episodes, "--normal", "n.json", "--abnormal", "a.json", "--csv", episodes],
        ["map", "--episodes", episodes, "--out", episodes],
        ["rollout", "--map", room, "--task", "obstacle", "--steps", "5", "--out", room],
        ["rollout", "--map", room, "--task", "obstacle", "--steps", "5", "--out", tmp_path / "M.route.json"],
        ["validate", "--out", tmp_path / "R.json", "--plot", tmp_path / "R.json"],
        ["validate", "--out", tmp_path / "R.png"],
    ]
    for argv in cases:
        code, err = run(argv, capsys)
        assert code == 2, argv
        assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
        assert "overwritten" in err or "its own file" in err or "would take the same name" in err, err
    assert episodes.read_bytes() == before
    assert room.read_text() == "#####\n#...#\n#####\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["E.json", "M.txt", "link.json"]


@pytest.mark.parametrize("target", ["file", "under-file"])
def test_output_folders_must_be_folders(tmp_path, episodes, capsys, target):
    out = episodes if target == "file" else episodes / "figures"
    code, err = run(["reproduce", "--out", out, "--quick"], capsys)
    assert code == 2 and "is a file, not a folder" in err and len(err.strip().splitlines()) == 1


def test_outputs_appear_together_or_not_at_all(tmp_path):
    a, b = tmp_path / "a.txt", tmp_path / "b.txt"
    with pytest.raises(UserInputError, match="b.txt"):
        with deferred_writes():
            atomic_write_text(a, "one")
            assert not a.exists()  # staged, not yet in place
            atomic_write_text(b, "two")
            raise UserInputError("b.txt: the plot failed")
    assert sorted(os.listdir(tmp_path)) == []
    with deferred_writes():
        atomic_write_text(a, "one")
        atomic_write_text(b, "two")
    assert a.read_text() == "one" and b.read_text() == "two"
    assert sorted(os.listdir(tmp_path)) == ["a.txt", "b.txt"]


def test_write_errors_name_the_users_path(tmp_path):
    target = tmp_path / "folder"
    target.mkdir()
    with pytest.raises(UserInputError) as info:
        atomic_write_text(target, "x")  # rename onto a folder fails
    assert str(info.value).startswith(f"{target}: cannot write") and ".tmp" not in str(info.value)
    assert os.listdir(tmp_path) == ["folder"]


def test_an_output_through_a_link_writes_its_target_and_keeps_the_link(tmp_path):
    target, link, dangling = tmp_path / "t.json", tmp_path / "l.json", tmp_path / "d.json"
    target.write_text("old")
    link.symlink_to(target)
    dangling.symlink_to(tmp_path / "new.json")
    atomic_write_text(link, "x")
    atomic_write_text(dangling, "y")
    assert link.is_symlink() and target.read_text() == "x"
    assert dangling.is_symlink() and (tmp_path / "new.json").read_text() == "y"


@pytest.mark.parametrize("where", ["dangling link", "proc", "link into proc"])
def test_an_output_that_cannot_be_made_is_refused_before_the_run(tmp_path, capsys, where):
    """The permission bits do not tell everything (as root they say yes to /proc): the folder the
    file will be made in is tried at parse time, so a drive never ends on its second output."""
    if "proc" in where and not os.path.isdir("/proc/self"):
        pytest.skip("no /proc on this system")  # the dangling link case runs everywhere
    summary = tmp_path / "s.json"
    if where == "proc":
        summary, folder = "/proc/wheelchair-ppr-summary.json", "cannot write in folder /proc"
    elif where == "link into proc":
        summary.symlink_to("/proc/wheelchair-ppr-summary.json")
        folder = "cannot write in folder /proc"
    else:
        summary.symlink_to(tmp_path / "no" / "s.json")
        folder = "whose folder does not exist"
    code, err = run(["drive", "--driver", "teacher", "--sim", "grid", "--task", "obstacle", "--steps", "50",
                     "--out", tmp_path / "d.json", "--summary", summary], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1 and folder in err, err
    assert "steps driven" not in capsys.readouterr().out  # refused before the drive, not after it
    assert not (tmp_path / "d.json").exists() and not [n for n in os.listdir(tmp_path) if n.endswith(".probe")]


def test_dev_stdout_is_written_through_when_it_is_a_pipe(tmp_path):
    """/dev/stdout links to a pipe that realpath cannot name: it is written in place, as a device."""
    if not os.path.exists("/dev/stdout"):
        pytest.skip("no /dev/stdout on this system")
    out = subprocess.run([sys.executable, "-m", "wheelchair_ppr", "rollout", "--task", "obstacle", "--steps", "5",
                          "--out", "/dev/stdout"], capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert out.returncode == 0, out.stderr
    # the stream is the file and nothing else (it was followed by the "wrote" line, which broke
    # `... --out /dev/stdout | program`): the command's own lines go to stderr
    assert main(["rollout", "--task", "obstacle", "--steps", "5", "--out", str(tmp_path / "e.json")]) == 0
    assert out.stdout == (tmp_path / "e.json").read_text()
    assert "wrote /dev/stdout" in out.stderr


def test_a_reader_that_goes_away_ends_the_command_quietly(tmp_path):
    """`wheelchair-ppr ... | head`: the pipe closes before the command's output is written; it
    ends with SIGPIPE's status 141 and no traceback, and leaves no file behind."""
    for out in (["--out", "/dev/stdout"], ["--out", "e.json"]):  # the file itself, or the "wrote" line
        proc = subprocess.Popen([sys.executable, "-m", "wheelchair_ppr", "rollout", "--task", "obstacle",
                                 "--steps", "2000", *out], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                cwd=tmp_path)
        proc.stdout.close()  # the reader is gone before the first byte
        err = proc.stderr.read().decode()
        assert proc.wait(timeout=120) == 141, err
        assert err == ""
    assert [n for n in os.listdir(tmp_path) if n != "e.json"] == []


def test_an_output_to_a_fifo_is_written_through_not_replaced(tmp_path):
    """As for /dev/null: a rename would put a file where the device was (as root, /dev/null
    itself). A FIFO stands for the device here, read by a thread."""
    import stat
    import threading

    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    got = []
    reader = threading.Thread(target=lambda: got.append(fifo.read_bytes()))
    reader.start()
    atomic_write_text(fifo, "model")
    reader.join(timeout=10)
    assert got == [b"model"] and stat.S_ISFIFO(os.stat(fifo).st_mode)
    assert sorted(os.listdir(tmp_path)) == ["pipe"]


@pytest.mark.parametrize("signum, words", [(signal.SIGTERM, "terminated"),
                                           (signal.SIGHUP, "hung up (the terminal closed)"),
                                           (signal.SIGQUIT, "quit")])
def test_an_ending_signal_during_a_run_leaves_no_temporary_file(tmp_path, signum, words):
    """SIGTERM, SIGHUP (the terminal closed) and SIGQUIT (Ctrl-\\) end the run as Ctrl-C does: the
    staged file is removed, the status is 128 + the signal's number (SIGHUP and SIGQUIT had left
    the temporary file behind)."""
    out = tmp_path / "o.json"
    script = textwrap.dedent(f"""
        import sys, time
        import wheelchair_ppr.commands.rollout as rollout
        from learning.episodes import write_episodes

        def slow(path, data):
            write_episodes(path, data)  # staged: its temporary file exists now
            print("staged", flush=True)
            time.sleep(60)

        rollout.write_episodes = slow
        from wheelchair_ppr.cli import main
        sys.exit(main(["rollout", "--task", "obstacle", "--steps", "20", "--out", {str(out)!r}]))
    """)
    # the signal's default disposition in the child, whatever this run inherited: under `nohup`
    # SIGHUP arrives ignored, and an inherited "ignore" is kept on purpose (the test below)
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, preexec_fn=lambda: signal.signal(signum, signal.SIG_DFL))
    assert proc.stdout.readline().strip() == "staged"
    assert any(p.name.endswith(".tmp") for p in tmp_path.iterdir())
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 128 + signum
    assert err.strip().splitlines() == [f"wheelchair-ppr rollout: {words}"]
    assert list(tmp_path.iterdir()) == []
