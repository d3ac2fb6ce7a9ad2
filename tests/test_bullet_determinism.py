"""The same seed gives the same continuous trajectory, bit for bit, in two processes (a fresh one
and the test process, after whatever ran in it before); and a fresh process prints nothing of
PyBullet's (its banner at import, the default profile's merged chair's per-link messages at load)."""

import contextlib
import io
import subprocess
import sys

SCRIPT = """
import gymnasium as gym
import sim  # noqa: F401
for seed, noise in [(5, "ideal"), (6, "ideal"), (5, "realistic")]:
    env = gym.make("WheelchairBullet-v0", noise=noise).unwrapped
    obs, info = env.reset(seed=seed)
    rows = [info["pose"]]
    for a in [0, 0, 1, 0, 2, 0, 0, 1, 1, 0, 0, 2, 0, 0, 0, 1, 0, 0, 2, 0]:
        obs, _, _, _, info = env.step(a)
        rows.append(info["pose"] + [obs])
    env.close()
    print(seed, noise, repr([[float(v).hex() for v in row] for row in rows]))
"""


def parse(stdout: str) -> dict:
    """(seed, noise) -> the trajectory as text."""
    lines = [ln.split(" ", 2) for ln in stdout.strip().splitlines()]
    assert all(seed.isdigit() for seed, _, _ in lines), stdout[:300]
    return {(int(seed), noise): rows for seed, noise, rows in lines}


def fresh_process() -> dict:
    out = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stderr == ""  # no banner, no "merge ... into chassis!" lines
    return parse(out.stdout)


def this_process() -> dict:
    """The same script here: its own environments, with this process's state (other worlds,
    other PyBullet clients, a different hash seed) around them."""
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        exec(SCRIPT, {"__name__": "determinism_script"})
    return parse(printed.getvalue())


def test_same_seed_same_trajectory_in_two_processes():
    """Ideal and realistic noise: the two processes agree bit for bit; another seed differs."""
    first, second = fresh_process(), this_process()
    assert set(first) == {(5, "ideal"), (6, "ideal"), (5, "realistic")}
    assert first == second
    assert first[(6, "ideal")] != first[(5, "ideal")] and first[(5, "realistic")] != first[(5, "ideal")]
