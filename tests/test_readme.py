"""The README's promises run as tests: the Python API snippet, and the Quickstart's two commands
as Makefile targets that do what the README says."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")


def section(title: str) -> str:
    match = re.search(rf"^## {re.escape(title)}\n(.*?)(?=^## )", README, re.S | re.M)
    assert match, f"README has no section {title!r}"
    return match.group(1)


def code_blocks(text: str, language: str) -> list[str]:
    return re.findall(rf"```{language}\n(.*?)```", text, re.S)


def test_api_snippets_run(tmp_path):
    """The learning snippet, then the driving one on the model it saved."""
    learn, drive = code_blocks(section("The Python API"), "python")
    result = subprocess.run([sys.executable, "-c", learn + "\n" + drive + "\nprint('drove', info['state'])"],
                            cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert [line.split()[0] for line in lines] == ["PPR", "FSC", "drove"]
    assert "rmsd" in lines[0] and (tmp_path / "ppr.json").exists()
    from learning import PPRModel, load_model

    assert isinstance(load_model(tmp_path / "ppr.json"), PPRModel)


def test_quickstart_is_two_make_targets_that_exist():
    (block,) = code_blocks(section("Quickstart"), "sh")
    commands = [line.split("#")[0].strip() for line in block.splitlines() if line.strip()]
    assert commands == ["make demo", "make test"]
    makefile = (ROOT / "Makefile").read_text(encoding="utf-8")
    demo = re.search(r"^demo:.*\n\t(.*)$", makefile, re.M).group(1)
    test = re.search(r"^test:.*\n((?:\t.*\n)+)", makefile, re.M).group(1)
    assert "wheelchair-ppr demo" in demo
    assert "pytest" in test and "not slow" not in test  # the whole suite, slow tests included
    assert "make test" in (ROOT / ".ci" / "run").read_text(encoding="utf-8")


@pytest.mark.slow
def test_demo_runs_end_to_end(tmp_path):
    """What `make demo` runs, shortened: every step succeeds and writes its files."""
    from wheelchair_ppr.cli import main

    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--steps", "60"]) == 0
    for name in ("obstacle-bullet.json", "ppr.json", "fsc.json", "lockstep.json", "map.png", "chair.png"):
        assert (out / name).stat().st_size > 0, name
