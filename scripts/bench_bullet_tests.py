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
import atexit, json, os, time
import pybullet as pb
_step = pb.stepSimulation
_clock = [0.0, 0]
def _timed(*args, **kwargs):
    t = time.process_time()
    try:
        return _step(*args, **kwargs)
    finally:
        _clock[0] += time.process_time() - t
        _clock[1] += 1
pb.stepSimulation = _timed
def _report():
    with open(os.environ["STEPCLOCK_OUT"], "w") as f:
        json.dump({"step_cpu": _clock[0], "steps": _clock[1], "process_cpu": time.process_time()}, f)
atexit.register(_report)
'''


def run(checkout: Path) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        Path(tmp, "stepclock.py").write_text(PLUGIN)
        out = Path(tmp, "clock.json")
        tests = sorted(str(p.relative_to(checkout)) for p in (checkout / "tests").glob("test_bullet_*.py"))
        tests.append("tests/test_lockstep.py")
        env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(checkout), tmp]), STEPCLOCK_OUT=str(out))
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
    return {"wall": wall, "cpu": cpu, "step_cpu": clock["step_cpu"], "steps": clock["steps"],
            "summary": done.stdout.strip().splitlines()[-1]}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--checkout", type=Path, default=ROOT, help="the checkout whose bullet tests to run")
    p.add_argument("--before-cpu", type=float, help="CPU seconds of the tests before, for the ratio and its bound")
    a = p.parse_args(argv)
    if not (a.checkout / "tests" / "test_lockstep.py").is_file():
        p.error(f"{a.checkout}: not a wheelchair-ppr checkout (no tests/test_lockstep.py)")
    if a.before_cpu is not None and a.before_cpu <= 0:
        p.error("--before-cpu must be positive")
    r = run(a.checkout.resolve())
    rest = r["cpu"] - r["step_cpu"]
    print(f"{a.checkout}: {r['summary']}")
    print(f"wall {r['wall']:.1f} s, CPU {r['cpu']:.1f} s, stepSimulation {r['step_cpu']:.1f} s CPU "
          f"({r['steps']} calls in the test process), the rest {rest:.1f} s")
    if a.before_cpu is not None:
        print(f"against {a.before_cpu:.1f} s before: {a.before_cpu / r['cpu']:.2f}x of CPU; "
              f"with stepping free at most {a.before_cpu / rest:.2f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
