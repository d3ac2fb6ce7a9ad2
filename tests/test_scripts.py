"""The programs of scripts/ run one way, `python scripts/NAME.py`, from any folder: each at least
parses its arguments (a broken import or a stale module path fails here, not in a user's hands)."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPTS = sorted((Path(__file__).resolve().parents[1] / "scripts").glob("*.py"))


def test_there_are_scripts():
    assert SCRIPTS


#: Runs each script given as ``python PATH --help`` would, one after the other in this one process
#: (a process per script was half a second each, most of it a new Python process's start): the
#: script's folder first on sys.path, its path as argv[0], its output and exit status kept.
HELP_DRIVER = """
import contextlib, io, json, os, runpy, sys, traceback
out = {}
for path in sys.argv[1:]:
    sys.argv, sys.path[0] = [path, "--help"], os.path.dirname(path)
    stdout, stderr, code = io.StringIO(), io.StringIO(), 0
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        try:
            runpy.run_path(path, run_name="__main__")
        except SystemExit as stop:
            code = stop.code if isinstance(stop.code, int) else int(stop.code is not None)
        except BaseException:
            traceback.print_exc()
            code = 1
    out[path] = [code, stdout.getvalue(), stderr.getvalue()]
print(json.dumps(out))
"""


@pytest.fixture(scope="module")
def helps(tmp_path_factory):
    """Every script's ``--help`` (exit status, stdout, stderr by path), from another folder."""
    result = subprocess.run([sys.executable, "-c", HELP_DRIVER, *map(str, SCRIPTS)],
                            cwd=tmp_path_factory.mktemp("scripts"), capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout)


@pytest.mark.xdist_group("scripts_help")
@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.name)
def test_script_runs_by_path(script, helps):
    code, stdout, stderr = helps[str(script)]
    assert code == 0, stderr
    assert stdout.startswith("usage:")


@pytest.mark.parametrize("value, says", [("0.05", "P:L pairs"), ("1.5:8", "P must be in [0, 1]"),
                                         ("0.05:0", "L at least 1"), ("a:b", "P:L pairs")])
def test_em_work_cap_says_what_is_wrong_with_its_switches(value, says, tmp_path):
    script = SCRIPTS[0].parent / "em_work_cap.py"
    result = subprocess.run([sys.executable, str(script), "--switches", value], cwd=tmp_path,
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 2 and says in result.stderr and "Traceback" not in result.stderr


@pytest.mark.parametrize("args, says", [(["--modes", "0"], "--modes"), (["--sizes", "a"], "--sizes"),
                                        (["--count", "0"], "--count"), (["--world", "moon"], "--world"),
                                        (["--length", "0"], "--length"), (["--move", "2"], "--move")])
def test_random_teachers_says_which_switch_is_wrong(args, says, tmp_path):
    script = SCRIPTS[0].parent / "random_teachers.py"
    result = subprocess.run([sys.executable, str(script), *args], cwd=tmp_path, capture_output=True,
                            text=True, timeout=120)
    assert result.returncode == 2 and says in result.stderr and "Traceback" not in result.stderr


def test_scripts_that_fit_learners_run_one_blas_thread():
    """A script that fits a learner runs it on one BLAS thread, as the command line does: with
    OpenBLAS's own threads the learners' choices can follow other last bits (another model than
    the command line's), and beside another process on a 2-core machine one default fit of
    two-back at 10,000 steps took three times as long (docs/ppr.md, "Speed")."""
    fitting = [s for s in SCRIPTS if any(word in s.read_text() for word in ("Learner", ".fit("))]
    assert len(fitting) >= 10
    unpinned = [s.name for s in fitting if "with one_blas_thread()" not in s.read_text()]
    assert not unpinned, unpinned
