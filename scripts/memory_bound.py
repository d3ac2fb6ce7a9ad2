"""How close to the oracle can a learner of a memory teacher's data come? A bound, by measurement.

The oracle of sim/memory_teachers.py counts Pr(a | s, o) at the teacher's *true* modes. A learner
sees only (o, a). Where the mode is a function of the history the two see the same thing; where
it is not (``random-switch``: the mode switches at random) the learner's data hold less than the
oracle's, and an efficient estimator's error stays above the oracle's by the missing
information. This script measures that gap with two estimators that are *given* what no learner
has, the teacher's number of states and a start at the truth (so no local optimum is in the way):

- ``controller class``: the maximum-likelihood controller of the family's own form (K modes,
  a ~ pi[s, o], s' ~ T[s, o, a, s'], pi, T and the first mode's b0 free), by
  EM started at the truth. The E-step is the baseline's forward-backward
  (``learning.forward_backward``) on the teacher written as an ``fsc-model`` of modes x
  observations states (``sim.memory_teachers.em_controller_class``); the M-step ties the transition
  counts over the next observation (the mode's move does not depend on it). The class holds
  every teacher of the family; a learner that is not told more of the teacher's structure than
  that cannot expect to do better.
- ``PPR class``: the linear PPR of the truth (exact: Algorithm 1 on the true policy matrix),
  refined on the training episodes by maximum likelihood (``learning.ppr_refine.refine``, with a
  small ridge ``--ridge`` towards the start) from there: the best of the PPRs of the truth's
  rank, the class of the default learner's refined PPR.

With ``--random-starts R`` a third column, ``from random starts``, is the controller class's
fit (the same EM, no smoothing, the same stop) started from R random starts instead of the
truth (``em_controller_class(..., random_starts=R)``, the learner's EM seed), the best of them
by likelihood kept: what it loses against ``controller class`` is EM's local optima alone.

All are scored as scripts/bench_memory_teachers.py scores the default learner (RMSD on 3000
fresh steps, the bench's training seeds, mean over ``--trials``), with the ratio to the oracle.
On the deterministic teachers EM from the truth keeps the truth's zeros, so the controller class
is the oracle there (the merged machine's case); the bound says something on ``random-switch``.

    .venv/bin/python scripts/memory_bound.py                          # random-switch and flip
    .venv/bin/python scripts/memory_bound.py --teachers random-switch --sizes 3000,30000
    .venv/bin/python scripts/memory_bound.py --teachers three-back --sizes 3000 --random-starts 10
"""

from __future__ import annotations

import argparse

import numpy as np


def truth_as_ppr(teacher):
    """The teacher's learner-view policy as a linear PPR: state x = the belief over modes, the
    test o a q succeeds from mode s with probability pi[s, o, a] * sum_s' T[s, o, a, s'] u_q(s')."""
    from learning.ppr_variants import LinearPolicy, linear_to_ppr

    pi, T = teacher.pi, teacher.T
    K, n_obs, n_act = pi.shape

    def apply_t(o: int, a: int, u: np.ndarray) -> np.ndarray:
        return pi[:, o, a] * (T[:, o, a, :] @ u)

    return linear_to_ppr(LinearPolicy(n_obs, n_act, teacher.b0, apply_t))


def bounds(teacher, train, test, ridge: float, random_starts: int = 0) -> dict[str, float]:
    """RMSD on ``test`` of the oracle and of the two estimators started at the truth, and with
    ``random_starts`` of the family's form from that many random starts."""
    from learning.counting import PrefixTree
    from learning.metrics import evaluate
    from learning.ppr import PPRModel
    from learning.ppr_refine import refine
    from sim.memory_teachers import em_controller_class, oracle

    d = train.data

    def score(model):
        return evaluate(model, test.data.episodes, test.distributions)["rmsd"]

    tests, initial, _, m_oaq = truth_as_ppr(teacher)
    r = refine(PrefixTree.from_episodes(d), initial, m_oaq, max_iter=500, ridge=ridge)
    ppr = PPRModel(d.observations, d.actions, [list(t) for t in tests], r.initial,
                   r.m_oaq[:, :, 0].copy(), r.m_oaq)
    got = {"oracle": score(oracle(teacher, train)), "controller class": score(em_controller_class(teacher, d)),
           "PPR class": score(ppr), "rank": len(tests)}
    if random_starts:
        got["from random starts"] = score(em_controller_class(teacher, d, random_starts=random_starts))
    return got


def measure(names, sizes, trials: int, ridge: float, random_starts: int = 0) -> list[dict]:
    from itertools import groupby

    from sim.memory_teachers import bench_sets

    rows = []
    for name in names:  # the sets of one size follow each other
        for steps, sets in groupby(bench_sets(name, sizes, trials), key=lambda s: s[1]):
            got = [bounds(teacher, train, test, ridge, random_starts) for teacher, _, _, train, test in sets]
            row = {"teacher": name, "steps": steps}
            row.update({k: float(np.mean([g[k] for g in got])) for k in got[0]})
            rows.append(row)
            parts = "  ".join(f"{k} {row[k]:.4f} ({row[k] / row['oracle']:.2f}x)"
                              for k in ("controller class", "PPR class", "from random starts") if k in row)
            print(f"{name:14s} {steps:6d}  oracle {row['oracle']:.4f}  {parts}", flush=True)
    return rows


def main(argv=None) -> int:
    from sim.memory_teachers import add_family_arguments, family_arguments

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    add_family_arguments(p, "random-switch,flip", "1000,3000,6000,30000", 2)
    p.add_argument("--ridge", type=float, default=1e-3,
                   help="ridge of the PPR-class refinement towards its start, the truth (small)")
    p.add_argument("--random-starts", type=int, default=0, metavar="R",
                   help="also fit the family's form from R random starts (0: not)")
    a = p.parse_args(argv)
    names, sizes, trials = family_arguments(p, a)
    if a.ridge < 0:
        p.error("--ridge must be at least 0")
    if a.random_starts < 0:
        p.error("--random-starts must be at least 0")
    measure(names, sizes, trials, a.ridge, a.random_starts)
    return 0


if __name__ == "__main__":
    from wheelchair_ppr.parallel import one_blas_thread

    with one_blas_thread():  # as the command line runs: the same models on any machine
        raise SystemExit(main())
