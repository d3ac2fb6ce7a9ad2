"""Benchmark of the PPR learner: learning time and peak memory on obstacle and pathfinding data.

Each case runs in a fresh subprocess, so its peak resident memory (``ru_maxrss``) is its own: it
covers the interpreter, the simulated data and the learning. The time is that of
``PPRLearner.fit`` alone (counting, discovery, parameters, refinement). Targets (issues 3 and 11):
10^5 obstacle steps in under 2 s, 10^6 in under 20 s, pathfinding 40 repetitions in under 10 s,
peak memory under 2 GB; ``method`` "algorithm1" is ``PPRLearner(epsilon=0.9)`` (the paper's
Algorithm 1, no refinement), the baseline measured in the same run. ``step us`` and ``batch us``
are the learned model's prediction time per step along the first 20,000 training steps, one
episode and one step at a time (``predict_episode``) and every episode at once
(``predict_episodes``, what ``learning.metrics.evaluate`` runs).

    .venv/bin/python scripts/bench_ppr.py            # every case
    .venv/bin/python scripts/bench_ppr.py --quick    # the small ones
    .venv/bin/python scripts/bench_ppr.py --cases obstacle:10000 --repeat 5   # the least of five fits
    .venv/bin/python scripts/bench_ppr.py --cases pathfinding:40 --methods gauss-jordan --seeds 101 102 103
                                                     # one case over training seeds (the data's seed; default 1)
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CASES = [
    ("obstacle", 10_000), ("obstacle", 100_000), ("obstacle", 1_000_000),
    ("pathfinding", 20), ("pathfinding", 40), ("pathfinding", 200), ("pathfinding", 1000),
]
QUICK = [("obstacle", 10_000), ("obstacle", 100_000), ("pathfinding", 20), ("pathfinding", 40)]


def one(task: str, size: int, method: str, seed: int = 1, repeat: int = 1) -> dict:
    """Run in the child: make the data, learn (``repeat`` times: the least time), report."""
    import resource

    from learning.ppr_learn import PPRLearner
    from sim.rollout import obstacle_protocol, pathfinding_protocol

    data = (obstacle_protocol(size, seed=seed) if task == "obstacle" else pathfinding_protocol(size, seed=seed)).data
    rss_data = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    seconds = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        learner = (PPRLearner(epsilon=0.9) if method == "algorithm1" else PPRLearner(method=method)).fit(data)
        seconds = min(seconds, time.perf_counter() - start)
    episodes, total = [], 0
    for e in data.episodes:  # the first 20,000 steps
        if total >= 20_000:
            break
        episodes.append(e)
        total += len(e)
    model = learner.model_
    start = time.perf_counter()
    for e in episodes:
        model.predict_episode(e)
    step_us = (time.perf_counter() - start) / total * 1e6
    start = time.perf_counter()
    model.predict_episodes(episodes)
    batch_us = (time.perf_counter() - start) / total * 1e6
    return {
        "task": task, "size": size, "method": method, "seed": seed, "steps": data.n_steps,
        "episodes": len(data.episodes), "nodes": sum(g.tree_.n_nodes for g in learner.groups_ or [learner]), "core_tests": learner.rank_,
        "seconds": seconds, "model_mb": len(json.dumps(learner.model_.to_json())) / 2**20, "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "data_mb": rss_data, "step_us": step_us, "batch_us": batch_us,
    }


def case(text: str) -> tuple[str, int]:
    """``TASK:SIZE``, e.g. ``pathfinding:40`` or ``obstacle:100000``."""
    task, _, size = text.partition(":")
    if task not in ("obstacle", "pathfinding") or not size.isdigit() or int(size) < 1:
        raise argparse.ArgumentTypeError(f"expected obstacle:STEPS or pathfinding:REPETITIONS, got {text!r}")
    return task, int(size)


METHODS = ("gauss-jordan", "svd", "algorithm1")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="only the small cases")
    parser.add_argument("--cases", nargs="+", type=case, metavar="TASK:SIZE", help="these cases instead")
    parser.add_argument("--methods", nargs="+", choices=METHODS, default=list(METHODS))
    parser.add_argument("--seeds", nargs="+", type=int, default=[1], metavar="S",
                        help="training seeds of the data, each case learned on each (default 1)")
    parser.add_argument("--repeat", type=int, default=1, metavar="K",
                        help="learn each case K times in its process and report the least time: on a "
                             "shared machine single fits vary by 30%% and more (default 1)")
    parser.add_argument("--one", nargs=3, metavar=("TASK", "SIZE", "METHOD"), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.repeat < 1:
        parser.error(f"--repeat must be at least 1, got {args.repeat}")
    if args.one:
        print(json.dumps(one(args.one[0], int(args.one[1]), args.one[2], args.seeds[0], args.repeat)))
        return 0
    print(f"{'data':<22} {'seed':>5} {'method':<13} {'steps':>9} {'nodes':>9} {'core':>5} {'learn s':>8} "
          f"{'model MB':>8} {'peak MB':>8} {'(data MB)':>9} {'step us':>8} {'batch us':>8}")
    ok = True
    for task, size in args.cases or (QUICK if args.quick else CASES):
        for seed in args.seeds:
            for method in args.methods:
                proc = subprocess.run(
                    [sys.executable, __file__, "--one", task, str(size), method, "--seeds", str(seed),
                     "--repeat", str(args.repeat)],
                    capture_output=True, text=True, cwd=ROOT,
                )
                if proc.returncode != 0:
                    print(f"{task} {size} {method} seed {seed}: failed\n{proc.stderr}", file=sys.stderr)
                    return 1
                r = json.loads(proc.stdout.strip().splitlines()[-1])
                label = f"{task} {size:,}" + (" reps" if task == "pathfinding" else " steps")
                print(f"{label:<22} {seed:>5} {method:<13} {r['steps']:>9,} {r['nodes']:>9,} {r['core_tests']:>5} "
                      f"{r['seconds']:>8.2f} {r['model_mb']:>8.2f} {r['peak_mb']:>8.0f} {r['data_mb']:>9.0f} "
                      f"{r['step_us']:>8.1f} {r['batch_us']:>8.2f}", flush=True)
                if task == "obstacle":
                    limit = 2.0 if r["steps"] <= 100_000 else 20.0
                else:
                    limit = 10.0 if size <= 40 else float("inf")
                ok &= r["seconds"] < limit and r["peak_mb"] < 2048 and r["model_mb"] <= 20
    print("targets (obstacle 1e5 steps < 2 s, 1e6 < 20 s, pathfinding 40 reps < 10 s, peak < 2 GB, "
          "model <= 20 MB):", "met" if ok else "NOT met")
    return 0 if ok else 1


if __name__ == "__main__":
    from wheelchair_ppr.parallel import one_blas_thread

    with one_blas_thread():  # as the command line runs: the same models on any machine
        sys.exit(main())
