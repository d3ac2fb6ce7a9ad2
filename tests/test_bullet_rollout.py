"""Bullet rollouts write the grid's episode format and, with ideal noise, the grid's episodes;
the render command saves a PNG."""

import subprocess
import sys

import numpy as np
import pytest

from learning.episodes import read_episodes
from sim.bullet.rollout import bullet_obstacle_protocol, bullet_pathfinding_protocol
from sim.rollout import obstacle_protocol, pathfinding_protocol
from wheelchair_ppr.cli import main


def same_episodes(a, b):
    return len(a) == len(b) and all(x.shape == y.shape and (x == y).all() for x, y in zip(a, b))


@pytest.mark.parametrize("physics, steps", [("fast", 90), ("accurate", 30)])
def test_obstacle_rollout_equals_the_grid_one_under_ideal_noise(physics, steps):
    calls = []
    bullet = bullet_obstacle_protocol(steps, seed=4, abnormal=True, progress=calls.append, physics=physics)
    grid = obstacle_protocol(steps, 4, abnormal=True)
    assert same_episodes(bullet.data.episodes, grid.data.episodes)
    assert same_episodes(bullet.states, grid.states)
    assert all(np.allclose(a, b) for a, b in zip(bullet.distributions, grid.distributions))
    assert bullet.data.observations == grid.data.observations and bullet.data.actions == grid.data.actions
    meta = bullet.data.meta
    assert meta["sim"] == "bullet" and meta["noise"] == "ideal" and meta["task"] == "obstacle-abnormal"
    assert meta["sim_time"] > 0 and sum(calls) == steps
    assert meta["physics"] == physics and meta["physics_params"]["time_step"] == meta["time_step"]


def test_rollout_command_takes_a_physics_profile(tmp_path, capsys):
    out = tmp_path / "e.json"
    assert main(["rollout", "--sim", "bullet", "--task", "obstacle", "--steps", "6", "--physics", "accurate",
                 "--out", str(out)]) == 0
    meta = read_episodes(out).meta
    assert meta["physics"] == "accurate" and meta["time_step"] == 1 / 240 and meta["physics_params"]["settle_periods"] == 2
    capsys.readouterr()
    with pytest.raises(SystemExit) as refused:  # an unknown profile is refused as the arguments are parsed
        main(["rollout", "--sim", "bullet", "--task", "obstacle", "--steps", "6", "--physics", "quick",
              "--out", str(out)])
    assert refused.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--physics: invalid choice: 'quick'" in err[0]


def test_realistic_rollout_writes_the_same_format():
    rollout = bullet_obstacle_protocol(60, seed=4, noise="realistic")
    assert rollout.data.n_steps == 60 and rollout.data.meta["noise"] == "realistic"
    assert rollout.data.observations == ["clear", "near", "ahead"] and len(rollout.data.episodes) == 20


def test_pathfinding_rollout_equals_the_grid_one_under_ideal_noise():
    bullet = bullet_pathfinding_protocol(1, seed=2)
    grid = pathfinding_protocol(1, 2)
    assert same_episodes(bullet.data.episodes, grid.data.episodes)
    assert bullet.info["reached"] == [True] * 5
    assert bullet.data.meta["segments"] == grid.data.meta["segments"]


def test_render_command_writes_a_png(tmp_path):
    out = tmp_path / "chair.png"
    assert main(["render", "--out", str(out), "--state", "6", "14", "3", "--width", "160", "--height", "120"]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["render", "--out", str(tmp_path / "a.png"), "--seed", "3", "--width", "64", "--height", "48"]) == 0


def test_render_command_user_mistakes_exit_2(tmp_path, capsys):
    # one run in a fresh process (what a user sees, PyBullet's banner and all), the others in this one
    result = subprocess.run([sys.executable, "-m", "wheelchair_ppr", "render", "--out",
                             str(tmp_path / "x.png"), "--state", "0", "0", "0"], capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 2
    lines = [ln for ln in result.stderr.splitlines() if not ln.startswith("pybullet build time")]
    assert len(lines) == 1 and "not a free cell" in lines[0]
    assert main(["render", "--out", str(tmp_path / "x.png"), "--state", "6", "14", "9"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "not a free cell" in lines[0]
    with pytest.raises(SystemExit) as stop:
        main(["render", "--out", str(tmp_path / "no" / "x.png")])
    assert stop.value.code == 2 and len(capsys.readouterr().err.strip().splitlines()) == 1
