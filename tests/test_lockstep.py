"""The bullet world, discretised, is the grid world (issue 7; 10^4 steps: scripts/bench_lockstep.py)."""

import json

import numpy as np
import pytest

from sim.bullet.twin import BulletTwin
from sim.lockstep import report, run_lockstep
from sim.maps import parse_map, random_map_text
from sim.world import GridWorld
from wheelchair_ppr.cli import main


def lockstep(text: str | None, steps: int, seed: int, noise="ideal") -> dict:
    world = GridWorld(parse_map(text, "<test>") if text else None)
    twin = BulletTwin(world.map, noise=noise, seed=seed)
    try:
        run = run_lockstep(world, twin, steps, np.random.default_rng(seed))
    finally:
        twin.close()
    return report(run, noise, "<test>")


CORRIDORS = """
##########
#....#...#
#.##.#.#.#
#.#....#.#
#...##...#
##########
"""


@pytest.mark.parametrize("text, seed", [(None, 0), (CORRIDORS, 1), (random_map_text(5), 2), (random_map_text(9), 3)])
def test_ideal_lockstep_agrees(text, seed):
    rep = lockstep(text.strip("\n") + "\n" if text else None, 250, seed)
    assert rep["state_agreement"] >= 0.999
    assert all(v >= 0.999 for v in rep["observation_agreement"].values())
    assert rep["disagreements"] == []
    for name, t in rep["transitions"].items():
        assert t["p_value"] > 0.001, name
        if name == "forward/blocked":
            assert t["moved"] == 0


def test_realistic_noise_shows_in_the_report():
    rep = lockstep(None, 250, 4, noise="realistic")
    assert rep["observation_agreement"]["neighbors"] < 1.0
    bad = [d for d in rep["disagreements"] if "neighbors" in d["observations"]]
    assert bad and {"step", "pose", "grid_state", "bullet_state"} <= set(bad[0])


def test_validate_command(tmp_path, capsys):
    out = tmp_path / "report.json"
    assert main(["validate", "--steps", "60", "--seed", "3", "--out", str(out)]) == 0
    rep = json.loads(out.read_text())
    assert rep["steps"] == 60 and rep["noise"] == "ideal" and rep["map"].endswith("default_map.txt")
    assert set(rep["observation_agreement"]) == {"obstacle", "neighbors", "heading-ahead"}
    assert 0.0 <= rep["state_agreement"] <= 1.0 and isinstance(rep["disagreements"], list)
    assert len(rep["per_step"]["state_agrees"]) == 60
    assert (tmp_path / "report.png").read_bytes()[:4] == b"\x89PNG"
    assert "state agreement" in capsys.readouterr().out
    with pytest.raises(SystemExit) as info:  # a choice of the parser: refused before any work
        main(["validate", "--steps", "5", "--noise", "foggy", "--out", str(tmp_path / "r.json")])
    assert info.value.code == 2 and "invalid choice: 'foggy'" in capsys.readouterr().err
