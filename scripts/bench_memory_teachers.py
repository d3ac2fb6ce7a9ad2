"""Benchmark of the default PPR learner on the teachers with memory (sim/memory_teachers.py).

For each teacher and size it prints the default learner's RMSD, the oracle's (counting that knows
the teacher's mode), Baum-Welch's (with the teacher's number of controller states: modes times
observations, since an ``fsc-model`` acts from its state alone), the ratio default / oracle, the
core tests kept, the model file's size and the learning time; also Algorithm 1 with the paper's
epsilon = 0.9 and the counting model alone (``refine=False, merge=False, context=False``). RMSD is
measured on 3000 fresh steps per teacher and averaged over ``--trials`` training sets.
A log-log figure of RMSD against steps goes to docs/img/memory-teachers.png.

    .venv/bin/python scripts/bench_memory_teachers.py                 # the table and the figure
    .venv/bin/python scripts/bench_memory_teachers.py --quick         # 2 teachers, 2 sizes, 1 trial
    .venv/bin/python scripts/bench_memory_teachers.py --teachers flip --json a.json   # a part
    .venv/bin/python scripts/bench_memory_teachers.py --from-json a.json b.json       # table, figure
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SIZES = [1000, 3000, 6000, 30000]


def measure(names, sizes, trials: int, with_bw: bool) -> list[dict]:
    from itertools import groupby

    from learning.baum_welch import BaumWelch
    from learning.metrics import evaluate
    from learning.ppr_learn import PPRLearner
    from sim.memory_teachers import bench_sets, oracle

    rows = []
    for name in names:  # the sets of one size follow each other
        for steps, sets in groupby(bench_sets(name, sizes, trials), key=lambda s: s[1]):
            acc: dict[str, list] = {}
            for teacher, _, trial, train, test in sets:

                def score(model, test=test):
                    return evaluate(model, test.data.episodes, test.distributions)["rmsd"]

                acc.setdefault("oracle", []).append(score(oracle(teacher, train)))
                start = time.perf_counter()
                learner = PPRLearner().fit(train.data)
                acc.setdefault("seconds", []).append(time.perf_counter() - start)
                acc.setdefault("default", []).append(score(learner.model_))
                acc.setdefault("core", []).append(learner.rank_)
                acc.setdefault("kb", []).append(len(json.dumps(learner.model_.to_json())) / 1024)
                acc.setdefault("counting", []).append(score(PPRLearner(refine=False, merge=False, context=False).fit(train.data).model_))
                acc.setdefault("algorithm1", []).append(score(PPRLearner(epsilon=0.9).fit(train.data).model_))
                if with_bw:
                    k = teacher.n_states * train.data.n_observations
                    bw = BaumWelch(n_states=k, n_restarts=3, max_iter=300, seed=trial).fit(train.data)
                    acc.setdefault("baum_welch", []).append(score(bw.model_))
            row = {"teacher": name, "steps": steps, **{key: float(np.mean(v)) for key, v in acc.items()}}
            row["ratio"] = row["default"] / row["oracle"]
            rows.append(row)
            print(_line(row), flush=True)
    return rows


HEAD = (f"{'teacher':<14} {'steps':>6} {'default':>8} {'oracle':>7} {'ratio':>6} {'BW':>7} "
        f"{'count':>7} {'alg1':>7} {'core':>5} {'KB':>6} {'learn s':>8}")


def _line(r: dict) -> str:
    bw = f"{r['baum_welch']:>7.4f}" if "baum_welch" in r else f"{'-':>7}"
    return (f"{r['teacher']:<14} {r['steps']:>6} {r['default']:>8.4f} {r['oracle']:>7.4f} {r['ratio']:>6.2f} "
            f"{bw} {r['counting']:>7.4f} {r['algorithm1']:>7.4f} {r['core']:>5.1f} {r['kb']:>6.1f} "
            f"{r['seconds']:>8.2f}")


def figure(rows: list[dict], path: Path) -> None:
    from wheelchair_ppr.plotting import new_figure, save_figure

    names = list(dict.fromkeys(r["teacher"] for r in rows))
    fig, axes = new_figure(3.2 * len(names), 3.4)
    fig.clf()
    for i, name in enumerate(names):
        ax = fig.add_subplot(1, len(names), i + 1)
        rs = [r for r in rows if r["teacher"] == name]
        steps = [r["steps"] for r in rs]
        for key, label, style in (("default", "PPR default", "o-"), ("oracle", "oracle", "k--"),
                                  ("baum_welch", "Baum-Welch", "s-"), ("counting", "counting only", "^:"),
                                  ("algorithm1", "Algorithm 1, eps 0.9", "x:")):
            if key in rs[0]:
                ax.plot(steps, [r[key] for r in rs], style, label=label, markersize=4)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("training steps")
        if i == 0:
            ax.set_ylabel("RMSD")
            ax.legend(fontsize=6)
    fig.tight_layout()
    save_figure(fig, path)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="two teachers, two sizes, one trial")
    parser.add_argument("--trials", type=int, default=3)
    parser.add_argument("--teachers", help="comma-separated names (default: the whole family)")
    parser.add_argument("--sizes", help="comma-separated training sizes (default: 1000,3000,6000,30000)")
    parser.add_argument("--no-baum-welch", action="store_true", help="skip the (slow) Baum-Welch column")
    parser.add_argument("--figure", default=str(ROOT / "docs" / "img" / "memory-teachers.png"))
    parser.add_argument("--json", help="also write the rows to this file")
    parser.add_argument("--from-json", nargs="+", metavar="FILE",
                        help="print the table and draw the figure from rows written by --json")
    args = parser.parse_args(argv)
    from sim.memory_teachers import FAMILY

    if args.from_json:
        rows = [r for f in args.from_json for r in json.loads(Path(f).read_text())]
        print(HEAD)
        for r in rows:
            print(_line(r))
        figure(rows, Path(args.figure))
        print(f"figure: {args.figure}")
        return 0
    from learning.errors import UserInputError
    from sim.memory_teachers import family_names, step_counts

    sizes, trials = (SIZES[::2], 1) if args.quick else (SIZES, args.trials)
    try:
        names = family_names(args.teachers) if args.teachers else list(FAMILY)
        if args.sizes:
            sizes = step_counts(args.sizes)
    except UserInputError as e:
        parser.error(str(e))
    if args.quick and not args.teachers:
        names = names[:2]
    print(HEAD)
    rows = measure(names, sizes, trials, not args.no_baum_welch)
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    if not args.quick:
        figure(rows, Path(args.figure))
        print(f"figure: {args.figure}")
    return 0


if __name__ == "__main__":
    from wheelchair_ppr.parallel import one_blas_thread

    with one_blas_thread():  # as the command line runs: the same models on any machine
        raise SystemExit(main())
