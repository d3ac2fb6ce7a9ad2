"""What the EM candidate's work cap (``learning.ppr_select.EM_MAX_WORK``) costs and buys, on modes
that switch at random.

Where discovery proposes one core test, the default learner tries the EM controller as a
candidate only if EM's work, the steps of the distinct episodes times (modes + 2) squared
(``em_work``, at two modes), is at most the cap: above it the candidate is never fitted, and a mode that
switches at random, which only a belief over modes carries, is lost. This script fits the
default with each ``--caps`` value on teachers of random-switch's form (2 modes switching with
probability P a step, episodes of L steps: ``--switches P:L,...``) and prints, per teacher and
size, the mean over ``--trials`` training sets of each cap's RMSD, fit time and choices, beside
Baum-Welch told the teacher's 6 states (3 restarts, 300 iterations, seeded by the trial) and the
oracle. The training sets are seeded by ``7000 + 1000 x trial + steps``, the test is 3000 fresh
steps (seed 999), each fit on one BLAS thread.

    .venv/bin/python scripts/em_work_cap.py                                    # docs/ppr.md's table
    .venv/bin/python scripts/em_work_cap.py --switches 0.05:8 --sizes 3000 --trials 2
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import numpy as np


def switches(text: str) -> list[tuple[float, int]]:
    """``P:L,...`` as (probability, episode length) pairs, or a UserInputError saying which is wrong."""
    from learning.errors import UserInputError

    out = []
    for part in text.split(","):
        try:
            p, length = part.split(":")
            p, length = float(p), int(length)
        except ValueError:
            raise UserInputError(f"--switches takes P:L pairs such as 0.05:8, got {part!r}") from None
        if not 0.0 <= p <= 1.0 or length < 1:
            raise UserInputError(f"--switches: P must be in [0, 1] and L at least 1, got {part!r}")
        out.append((p, length))
    return out


def measure(pairs, sizes, trials: int, caps) -> list[dict]:
    import learning.ppr_select as ps
    from learning.baum_welch import BaumWelch
    from learning.metrics import evaluate
    from learning.ppr_learn import PPRLearner
    from sim.memory_teachers import oracle, random_switch_teacher, sample
    from wheelchair_ppr.parallel import one_blas_thread

    rows = []
    default_cap = ps.EM_MAX_WORK
    for p_switch, length in pairs:
        teacher = replace(random_switch_teacher(p_switch, length), name=f"switch {p_switch:g}:{length}")
        world = teacher.world()
        test = sample(teacher, 3000, seed=999, world=world)

        def rmsd(model, test=test):
            return evaluate(model, test.data.episodes, test.distributions)["rmsd"]

        for steps in sizes:
            got = {c: ([], [], []) for c in caps}
            bw, orc, work = [], [], []
            for trial in range(trials):
                train = sample(teacher, steps, seed=7000 + 1000 * trial + steps, world=world)
                work.append(ps.em_work(train.data, 2))
                with one_blas_thread():
                    for cap in caps:
                        ps.EM_MAX_WORK = cap
                        try:
                            start = time.perf_counter()
                            fit = PPRLearner().fit(train.data)
                            seconds = time.perf_counter() - start
                        finally:
                            ps.EM_MAX_WORK = default_cap
                        got[cap][0].append(rmsd(fit.model_))
                        got[cap][1].append(seconds)
                        got[cap][2].append(fit.kept_)
                    bw.append(rmsd(BaumWelch(n_states=6, n_restarts=3, max_iter=300, seed=trial)
                                   .fit(train.data).model_))
                orc.append(rmsd(oracle(teacher, train)))
            row = {"teacher": teacher.name, "steps": steps, "em_work": float(np.mean(work)),
                   "baum_welch": float(np.mean(bw)), "oracle": float(np.mean(orc))}
            for cap in caps:
                row[f"rmsd@{cap}"] = float(np.mean(got[cap][0]))
                row[f"seconds@{cap}"] = float(np.mean(got[cap][1]))
                row[f"kept@{cap}"] = "/".join(got[cap][2])
            rows.append(row)
            cells = "  ".join(f"cap {cap:>9,d}: {row[f'rmsd@{cap}']:.4f} {row[f'seconds@{cap}']:5.2f} s "
                              f"({row[f'kept@{cap}']})" for cap in caps)
            print(f"{teacher.name:14s} {steps:6d}  work {row['em_work']:9,.0f}  {cells}  "
                  f"Baum-Welch {row['baum_welch']:.4f}  oracle {row['oracle']:.4f}", flush=True)
    return rows


def main(argv=None) -> int:
    from learning.errors import UserInputError
    from sim.memory_teachers import step_counts

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--switches", default="0.02:10,0.05:8,0.1:6,0.2:6",
                   help="P:L pairs, the switch probability a step and the episode length")
    p.add_argument("--sizes", default="3000,6000,10000", help="comma-separated training steps")
    p.add_argument("--trials", type=int, default=3, help="training sets per size")
    p.add_argument("--caps", default="40000,1000000", help="comma-separated values of EM_MAX_WORK")
    a = p.parse_args(argv)
    try:
        pairs, sizes, caps = switches(a.switches), step_counts(a.sizes), step_counts(a.caps)
    except UserInputError as e:
        p.error(str(e))
    if a.trials < 1:
        p.error("--trials must be at least 1")
    measure(pairs, sizes, a.trials, caps)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
