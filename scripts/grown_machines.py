"""Does the search for a machine find the most likely one? The measurement behind
``learning.ppr_merge.SPLITS_PER_STATE`` and ``GROWN_WIDTH``.

A teacher whose memory is a function of the history is a deterministic machine, and the default
learner keeps a machine candidate of K states: the most likely of EM's mode controllers made
deterministic and the machine grown by splitting states (``learning.ppr_merge.grown_machines``).
The search's target here is the teacher's own machine with its transitions refined on the
training episodes (``refine_transitions`` from the truth, the actions counted): a machine at
least that likely is what the search should find. For each training set this prints, in nats
against that target (0 or more: reached), the best of

- ``random R``: R random moves, each refined by hard EM (``refine_many``),
- ``EM``: the mode controller of K modes (``ModesFromMachine``: EM from its random starts and
  the merged machine's) made deterministic, run by run (``machine_of_modes``),
- ``grown S/W``: the machine grown a state at a time, S random splits of each state, the W most
  likely machines of each size kept (``grown_machines``),

and, per search, how many sets reached the target and the search's seconds. The teachers are
those of ``sim.memory_teachers`` (the family and the variants, the memory bench's training
sets) and the teachers drawn at random, named ``random-K-SEED`` (scripts/random_teachers.py's
training sets). K is the teacher's number of modes. A likelier machine than the target is not
always a better predictor: on a small set the likelihood can prefer other moves (docs/ppr.md,
"Machines grown by splitting states").

    .venv/bin/python scripts/grown_machines.py
    .venv/bin/python scripts/grown_machines.py --teachers second-right-flip --sizes 3000 --trials 6 --searches 20/1 20/3 40/3
"""

from __future__ import annotations

import argparse
import time

import numpy as np

DEFAULT_TEACHERS = ("second-right-flip,random-4-0,random-4-1,random-4-3,random-4-4,random-3-2,random-3-4,"
                    "three-mode,four-mode")


def searches_of(texts: list[str]) -> list[tuple[int, int]]:
    """``S/W`` pairs: splits per state and machines kept per size, both at least 1."""
    from learning.errors import UserInputError

    out = []
    for text in texts:
        parts = text.split("/")
        if len(parts) != 2 or not all(p.isdigit() and int(p) >= 1 for p in parts):
            raise UserInputError(f"--searches: {text!r} is not S/W (splits per state, machines kept; both at least 1)")
        out.append((int(parts[0]), int(parts[1])))
    return out


def measure(teachers: list[str], sizes: list[int], trials: int, random_starts: int,
            searches: list[tuple[int, int]]) -> dict:
    from learning.counting import PrefixTree
    from learning.ppr_merge import (
        StateMachine,
        grown_machines,
        machine_log_likelihood,
        machine_of_modes,
        refine_many,
        refine_transitions,
    )
    from learning.ppr_select import ModesFromMachine
    from sim.memory_teachers import bench_sets

    names = [f"random {random_starts}", "EM"] + [f"grown {s}/{w}" for s, w in searches]
    totals = {n: [0, 0, 0.0] for n in names}  # reached, sets, seconds
    print(f"{'teacher':<18} {'steps':>6} {'set':>3} " + " ".join(f"{n:>12}" for n in names))
    for name in teachers:
        for teacher, steps, trial, train, _ in bench_sets(name, sizes, trials):
            tree = PrefixTree.from_episodes(train.data)
            K, n_obs, n_act = teacher.pi.shape
            target = machine_log_likelihood(
                tree, refine_transitions(tree, StateMachine(teacher.pi, teacher.T.argmax(axis=3))))
            got = {}
            t0 = time.perf_counter()
            starts = np.random.default_rng(0).integers(K, size=(random_starts, K, n_obs, n_act))
            best = max(machine_log_likelihood(tree, m) for m in refine_many(tree, starts))
            got[names[0]] = (best, time.perf_counter() - t0)
            t0 = time.perf_counter()
            em = ModesFromMachine(K).fit(train.data)
            best = max(machine_log_likelihood(tree, machine_of_modes(tree, b0, T)) for b0, _, T in em.runs_)
            got[names[1]] = (best, time.perf_counter() - t0)
            for (s, w), n in zip(searches, names[2:]):
                t0 = time.perf_counter()
                found = grown_machines(tree, K, n_splits=s, width=w)
                ll = machine_log_likelihood(tree, found[0]) if found else -np.inf
                got[n] = (ll, time.perf_counter() - t0)
            for n, (ll, t) in got.items():
                totals[n][0] += bool(ll >= target - 1e-6)
                totals[n][1] += 1
                totals[n][2] += t
            print(f"{name:<18} {steps:>6} {trial:>3} " + " ".join(f"{got[n][0] - target:>+12.1f}" for n in names),
                  flush=True)
    for n, (reached, sets, seconds) in totals.items():
        print(f"{n:<14} reached the teacher's refined machine on {reached} of {sets} sets, {seconds:.1f} s in all")
    return totals


def main(argv: list[str] | None = None) -> int:
    from learning.errors import UserInputError
    from sim.memory_teachers import step_counts, teacher_named

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--teachers", default=DEFAULT_TEACHERS, help="comma-separated names (family, variants, random-K-SEED)")
    p.add_argument("--sizes", default="3000", help="comma-separated training steps (default 3000)")
    p.add_argument("--trials", type=int, default=4, help="training sets per teacher and size (default 4)")
    p.add_argument("--random-starts", type=int, default=100, help="random starts of hard EM (default 100)")
    p.add_argument("--searches", nargs="+", default=["20/1", "20/3"], metavar="S/W",
                   help="grown searches: splits per state / machines kept per size (default 20/1 20/3)")
    a = p.parse_args(argv)
    if a.trials < 1 or a.random_starts < 1:
        p.error("--trials and --random-starts must be at least 1")
    try:
        sizes = step_counts(a.sizes)
        searches = searches_of(a.searches)
        teachers = [t.strip() for t in a.teachers.split(",") if t.strip()]
        for t in teachers:  # every name checked before the first fit
            teacher_named(t)
    except UserInputError as e:
        p.error(str(e))
    measure(teachers, sizes, a.trials, a.random_starts, searches)
    return 0


if __name__ == "__main__":
    from wheelchair_ppr.parallel import one_blas_thread

    with one_blas_thread():  # as the command line runs: the same models on any machine
        raise SystemExit(main())
