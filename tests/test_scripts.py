"""The programs of scripts/ run one way, `python scripts/NAME.py`, from any folder: each at least
parses its arguments (a broken import or a stale module path fails here, not in a user's hands)."""

import subprocess
import sys
from pathlib import Path

import pytest

SCRIPTS = sorted((Path(__file__).resolve().parents[1] / "scripts").glob("*.py"))


def test_there_are_scripts():
    assert SCRIPTS


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.name)
def test_script_runs_by_path(script, tmp_path):
    result = subprocess.run([sys.executable, str(script), "--help"], cwd=tmp_path, capture_output=True,
                            text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("usage:")


@pytest.mark.parametrize("value, says", [("0.05", "P:L pairs"), ("1.5:8", "P must be in [0, 1]"),
                                         ("0.05:0", "L at least 1"), ("a:b", "P:L pairs")])
def test_em_work_cap_says_what_is_wrong_with_its_switches(value, says, tmp_path):
    script = SCRIPTS[0].parent / "em_work_cap.py"
    result = subprocess.run([sys.executable, str(script), "--switches", value], cwd=tmp_path,
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 2 and says in result.stderr and "Traceback" not in result.stderr


@pytest.mark.parametrize("args, says", [(["--modes", "0"], "--modes"), (["--sizes", "a"], "--sizes"),
                                        (["--count", "0"], "--count")])
def test_random_teachers_says_which_switch_is_wrong(args, says, tmp_path):
    script = SCRIPTS[0].parent / "random_teachers.py"
    result = subprocess.run([sys.executable, str(script), *args], cwd=tmp_path, capture_output=True,
                            text=True, timeout=120)
    assert result.returncode == 2 and says in result.stderr and "Traceback" not in result.stderr
