"""How much of the suite's bullet tests is physics: their CPU time, and the part spent in
``pybullet.stepSimulation`` (issue 15's "bullet tests 2x faster" target, docs/bullet.md).

Runs ``pytest tests/test_bullet_*.py tests/test_lockstep.py -p no:xdist`` of a checkout in a
subprocess with a plugin that times every ``stepSimulation`` call by process CPU, and prints the
total CPU (the test process and its children), the stepping CPU, and the most the ratio to
``--before`` could be with stepping free (Amdahl's bound: the rest is what no physics setting
touches). ``--checkout`` runs another checkout's tests with this environment (that checkout
first on ``PYTHONPATH``): the one before the physics profiles, for the before/after ratio.

    .venv/bin/python scripts/bench_bullet_tests.py                       # this checkout
    .venv/bin/python scripts/bench_bullet_tests.py --checkout ../old      # another one
    .venv/bin/python scripts/bench_bullet_tests.py --before-cpu 38.6      # the bound against it
    .venv/bin/python scripts/bench_bullet_tests.py --before ../old --rounds 2 --breakdown
                                      # both in one session, best of 2 each, and where the CPU goes
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

PLUGIN = '''
import atexit, json, os, resource, time
import pybullet as pb
_clock = {}
def _timed(owner, name, key):
    inner = getattr(owner, name, None)
    if inner is None:  # another checkout may not have it
        return
    def timed(*args, **kwargs):
        t = time.process_time()
        try:
            return inner(*args, **kwargs)
        finally:
            c = _clock.setdefault(key, [0.0, 0])
            c[0] += time.process_time() - t
            c[1] += 1
    setattr(owner, name, timed)
_timed(pb, "stepSimulation", "step")
if os.environ.get("STEPCLOCK_BREAKDOWN"):
    import sim.bullet.chair, sim.bullet.primitives, sim.bullet.sensors, sim.bullet.world
    _timed(pb, "rayTestBatch", "rays")
    _timed(pb, "getCameraImage", "camera")
    _timed(sim.bullet.sensors.RangeScanner, "_read_chunk", "scans")
    _timed(sim.bullet.primitives.MotionController, "_run", "primitives")
    _timed(sim.bullet.world.BulletWorld, "__init__", "world")
    _timed(sim.bullet.chair.Chair, "__init__", "chair")
def pytest_collection_finish(session):
    _clock["startup"] = [time.process_time(), 1]
def _report():
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    _clock["children"] = [children.ru_utime + children.ru_stime, 0]
    _clock["process"] = [time.process_time(), 1]
    with open(os.environ["STEPCLOCK_OUT"], "w") as f:
        json.dump(_clock, f)
atexit.register(_report)
'''

#: The breakdown's rows: (label, how it is computed from the timed calls), in the order printed.
BREAKDOWN = [
    ("start-up: Python, pytest, imports, collection", lambda c: c["startup"]),
    ("stepSimulation (physics; nearly all of it inside the primitives)", lambda c: c["step"]),
    ("rayTestBatch (the scans' ray casts)", lambda c: c["rays"]),
    ("scans less their ray casts (numpy: beams, evidence window, observations)", lambda c: c["scans"] - c["rays"]),
    ("primitives' controllers less stepSimulation (Python per control period)", lambda c: c["primitives"] - c["step"]),
    ("building worlds and chairs (connect, walls, URDF)", lambda c: c["world"] + c["chair"]),
    ("getCameraImage (render tests)", lambda c: c["camera"]),
    ("subprocesses (fresh-process tests)", lambda c: c["children"]),
    ("everything else in the test process (tests' own code, twins, envs, figures)",
     lambda c: c["process"] - sum(c[k] for k in ("startup", "scans", "primitives", "world", "chair", "camera"))),
]


def run(checkout: Path, breakdown: bool = False) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        Path(tmp, "stepclock.py").write_text(PLUGIN)
        out = Path(tmp, "clock.json")
        tests = sorted(str(p.relative_to(checkout)) for p in (checkout / "tests").glob("test_bullet_*.py"))
        tests.append("tests/test_lockstep.py")
        env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(checkout), tmp]), STEPCLOCK_OUT=str(out))
        if breakdown:
            env["STEPCLOCK_BREAKDOWN"] = "1"
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        start = time.perf_counter()
        done = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:xdist", "-p", "no:cacheprovider",
                               "-p", "stepclock", *tests], cwd=checkout, env=env, capture_output=True, text=True)
        wall = time.perf_counter() - start
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        if done.returncode != 0:
            raise SystemExit(f"the tests failed in {checkout}:\n{done.stdout[-2000:]}")
        clock = json.loads(out.read_text())
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"wall": wall, "cpu": cpu, "step_cpu": clock["step"][0], "steps": clock["step"][1],
            "clock": {k: v[0] for k, v in clock.items()}, "summary": done.stdout.strip().splitlines()[-1]}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--checkout", type=Path, default=ROOT, help="the checkout whose bullet tests to run")
    p.add_argument("--before", type=Path, help="a checkout to run in the same session (interleaved), for the ratio")
    p.add_argument("--before-cpu", type=float, help="CPU seconds of the tests before, for the ratio and its bound")
    p.add_argument("--rounds", type=int, default=1, help="runs of each checkout; the least CPU of them is reported")
    p.add_argument("--breakdown", action="store_true",
                   help="one more run of --checkout with its parts timed by process CPU (the timers cost a little)")
    a = p.parse_args(argv)
    for c in [a.checkout] + ([a.before] if a.before else []):
        if not (c / "tests" / "test_lockstep.py").is_file():
            p.error(f"{c}: not a wheelchair-ppr checkout (no tests/test_lockstep.py)")
    if a.before_cpu is not None and a.before_cpu <= 0:
        p.error("--before-cpu must be positive")
    if a.before is not None and a.before_cpu is not None:
        p.error("give --before or --before-cpu, not both")
    if a.rounds < 1:
        p.error("--rounds must be at least 1")
    runs = {a.checkout: [], **({a.before: []} if a.before else {})}
    for _ in range(a.rounds):  # interleaved: both checkouts see the same load
        for c in runs:
            runs[c].append(run(c.resolve()))
    best = {c: min(rs, key=lambda r: r["cpu"]) for c, rs in runs.items()}
    for c, r in best.items():
        rest = r["cpu"] - r["step_cpu"]
        cpus = ", ".join(f"{x['cpu']:.1f}" for x in runs[c])
        print(f"{c}: {r['summary']}")
        print(f"wall {r['wall']:.1f} s, CPU {r['cpu']:.1f} s (least of {cpus}), stepSimulation {r['step_cpu']:.1f} s CPU "
              f"({r['steps']} calls in the test process), the rest {rest:.1f} s")
    before_cpu = best[a.before]["cpu"] if a.before else a.before_cpu
    if before_cpu is not None:
        r = best[a.checkout]
        rest = r["cpu"] - r["step_cpu"]
        print(f"against {before_cpu:.1f} s before: {before_cpu / r['cpu']:.2f}x of CPU; "
              f"with stepping free at most {before_cpu / rest:.2f}x")
    if a.breakdown:
        r = run(a.checkout.resolve(), breakdown=True)
        c = r["clock"]
        for key in ("rays", "camera", "scans", "primitives", "world", "chair"):
            c.setdefault(key, 0.0)
        print(f"breakdown (one more run, process CPU; {r['cpu']:.1f} s in all):")
        for label, part in BREAKDOWN:
            print(f"  {label:78s} {part(c):5.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
