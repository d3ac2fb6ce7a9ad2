"""Digests of the default PPR learner's models on a fixed collection of data sets, to check that a
change meant to be exact (a speed-up) leaves every model bit for bit as it was.

Run it in two checkouts (each with its own code first on ``PYTHONPATH``), then compare:

    PYTHONPATH=../before python scripts/model_digests.py --out before.json
    python scripts/model_digests.py --out after.json
    python scripts/model_digests.py --compare before.json after.json

The fits run on one BLAS thread, as the command line's do: with this machine's two threads, 35
of the 64 models (the pathfinding ones and two others) had other bits than with one, for the
same code. (A checkout older than this rule needs ``OPENBLAS_NUM_THREADS=1`` in its run.)

The data sets (64): the whole pathfinding route at 40 repetitions on training seeds 101 to 110
and at 20 on 101 to 108; the segments B-C, D-E and E-F alone at 20 and 40 repetitions on seeds
201 to 204; every memory teacher of ``sim.memory_teachers.FAMILY`` at 1000 and 3000 steps, two
trials each (the seeds of ``bench_memory_teachers.py``); obstacle streams of 600 and 3000 steps.
``--sets memory`` fits the memory bench's sets instead (76: the family at 1000, 3000, 6000 and
30,000 steps, the variants of ``sim.memory_teachers.VARIANTS`` at 1000, 3000 and 10,000 steps, two
training sets each, as ``bench_memory_teachers.py`` draws them; the family's 20 at 1000 and 3000
steps are the 64's too), and beside each digest writes the model's RMSD on the bench's test
stream and the oracle's, which ``--compare`` prints where a model changed: a change meant to
improve the learner shows there what it moved.

A digest hashes the model's initial, m_oa, m_oaq and core tests; beside it are what each group
kept and the fit's wall seconds.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time

import numpy as np


def memory_sets(family_sizes=(6000, 30000)):
    """(name, training episodes, (test sample, teacher, training sample)) of the memory bench's
    sets: the family at ``family_sizes`` (by default those beyond :func:`data_sets`), the
    variants at 1000 to 10,000 steps, two training sets each."""
    from sim.memory_teachers import FAMILY, VARIANTS, bench_sets

    plan = [(n, list(family_sizes)) for n in FAMILY] + [(n, [1000, 3000, 10000]) for n in VARIANTS]
    for name, sizes in plan:
        for teacher, steps, trial, train, test in bench_sets(name, sizes, 2):
            yield f"{name}-{steps}-{trial}", train.data, (test, teacher, train)


def data_sets():
    from sim.memory_teachers import FAMILY, sample
    from sim.rollout import obstacle_protocol, pathfinding_protocol
    from wheelchair_ppr.experiments.pathfinding import select

    for reps, seeds in ((40, range(101, 111)), (20, range(101, 109))):
        for s in seeds:
            yield f"route{reps}-{s}", pathfinding_protocol(reps, seed=s).data
    for reps in (20, 40):
        for s in range(201, 205):
            data = pathfinding_protocol(reps, seed=s).data
            for segment in ("B-C", "D-E", "E-F"):
                yield f"{segment}-{reps}-{s}", select(data, segment)
    for name in FAMILY:
        teacher = FAMILY[name]()
        world = teacher.world()
        for steps in (1000, 3000):
            for trial in range(2):
                yield f"{name}-{steps}-{trial}", sample(teacher, steps, seed=1000 * trial + steps, world=world).data
    for steps in (600, 3000):
        yield f"obstacle-{steps}", obstacle_protocol(steps, seed=7).data


def digests(out: str, which: str = "digests") -> None:
    from learning.fileio import atomic_write_text
    from learning.metrics import evaluate
    from learning.ppr_learn import PPRLearner
    from sim.memory_teachers import oracle

    rows = {}
    sets = (memory_sets((1000, 3000, 6000, 30000)) if which == "memory"
            else ((name, data, None) for name, data in data_sets()))
    for name, data, scored in sets:
        start = time.perf_counter()
        learner = PPRLearner().fit(data)
        h = hashlib.sha256()
        for array in (learner.model_.initial, learner.model_.m_oa, learner.model_.m_oaq):
            h.update(np.ascontiguousarray(array).tobytes())
        h.update(json.dumps(learner.model_.core_tests).encode())
        kept = learner.kept_ if learner.groups_ is None else [g.kept_ for g in learner.groups_]
        rows[name] = {"digest": h.hexdigest(), "kept": kept, "seconds": round(time.perf_counter() - start, 2)}
        line = f"{name:<20} {rows[name]['digest'][:16]} {str(kept):<24} {rows[name]['seconds']:>7.2f} s"
        if scored is not None:
            test, teacher, train = scored

            def rmsd(model, test=test):
                return evaluate(model, test.data.episodes, test.distributions)["rmsd"]

            rows[name] |= {"rmsd": rmsd(learner.model_), "oracle": rmsd(oracle(teacher, train))}
            line += f"  RMSD {rows[name]['rmsd']:.4f} (oracle {rows[name]['oracle']:.4f})"
        print(line, flush=True)
    atomic_write_text(out, json.dumps(rows, indent=1) + "\n")


def compare(first: str, second: str) -> int:
    a, b = (json.load(open(p)) for p in (first, second))
    names = [n for n in a if n in b]
    differ = [n for n in names if a[n]["digest"] != b[n]["digest"]]
    for n in names:
        mark = "DIFFERS" if n in differ else ""
        if mark and "rmsd" in a[n] and "rmsd" in b[n]:
            mark += (f"  RMSD {a[n]['rmsd']:.4f} -> {b[n]['rmsd']:.4f} (oracle {b[n]['oracle']:.4f}), "
                     f"kept {a[n]['kept']} -> {b[n]['kept']}")
        print(f"{n:<20} {a[n]['seconds']:>7.2f} -> {b[n]['seconds']:>7.2f} s  {mark}")
    print(f"{len(names)} sets in both ({len(a)} and {len(b)} in the files); {len(differ)} models differ; "
          f"{sum(a[n]['seconds'] for n in names):.1f} -> {sum(b[n]['seconds'] for n in names):.1f} s in all")
    return 1 if differ else 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument("--out", metavar="FILE", help="fit every data set and write the digests")
    group.add_argument("--compare", nargs=2, metavar=("BEFORE", "AFTER"), help="compare two digest files")
    parser.add_argument("--sets", choices=("digests", "memory"), default="digests",
                        help="the 64 data sets (default) or the memory bench's 76, with RMSDs")
    args = parser.parse_args(argv)
    if args.compare:
        return compare(*args.compare)
    from wheelchair_ppr.parallel import one_blas_thread

    with one_blas_thread():
        digests(args.out, args.sets)
    return 0


if __name__ == "__main__":
    sys.exit(main())
