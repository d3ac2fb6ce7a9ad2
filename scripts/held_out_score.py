"""The default learner's held-out score against the log score it used before: which predicts better?

Every choice of the default learner (how many core tests, a merged machine, the EM or the context
controller) sums a score per step of held-out episodes. It is the quadratic score
(``learning.metrics.quadratic_score``, ``learning.ppr_select.held_out_scores``); before, it was
the log-likelihood of the action taken, floored at 1e-6. This script runs the default learner as
it is and with the log score put back in its two places (``held_out_scores`` and the context
controller's scores, ``learning.ppr_select._controller``), everything else the same, on the
memory bench's training sets (``sim.memory_teachers.bench_sets``, RMSD on the bench's 3000 test
steps) and, with ``--null``, on reactive obstacle streams whose model should be the counts per
observation (``learning.reactive.ActionCounts``).

    .venv/bin/python scripts/held_out_score.py                                   # family and variants, 1000 and 3000
    .venv/bin/python scripts/held_out_score.py --teachers three-back --sizes 3000
    .venv/bin/python scripts/held_out_score.py --null --streams 400               # 600-step obstacle streams
"""

from __future__ import annotations

import argparse
import contextlib

import numpy as np


@contextlib.contextmanager
def log_score():
    """The learner with its held-out score replaced by the log score (floored at 1e-6)."""
    import learning.ppr_select as ps
    from learning.tree_filter import filter_states, node_log_probs

    def held_out_log(val_tree, initial, m_oa, m_oaq):
        return node_log_probs(val_tree, m_oa, filter_states(val_tree, initial, m_oa, m_oaq), floor=1e-6)

    def controller_log(fit, val_tree):
        learner = ps.ContextPPRLearner().fit_controller(fit)
        p = learner.controller_.node_predictions(val_tree, learner.mapping_)
        out = np.log(np.maximum(p[np.arange(val_tree.n_nodes), val_tree.act], 1e-6))
        out[0] = 0.0
        return learner, out

    saved = ps.held_out_scores, ps._controller
    ps.held_out_scores, ps._controller = held_out_log, controller_log
    try:
        yield
    finally:
        ps.held_out_scores, ps._controller = saved


def memory(names, sizes, trials: int) -> None:
    from collections import defaultdict

    from learning.metrics import evaluate
    from learning.ppr_learn import PPRLearner
    from sim.memory_teachers import bench_sets, oracle
    from wheelchair_ppr.parallel import one_blas_thread

    means: dict = defaultdict(lambda: np.zeros(3))
    moved = [0, 0]
    print(f"{'set':<30} {'log score':>9} {'kept':<12} {'quadratic':>9} {'kept':<12} {'oracle':>7}")
    for name in names:
        for teacher, steps, trial, train, test in bench_sets(name, sizes, trials):
            def rmsd(model, test=test):
                return evaluate(model, test.data.episodes, test.distributions)["rmsd"]

            with one_blas_thread():
                with log_score():
                    before = PPRLearner().fit(train.data)
                after = PPRLearner().fit(train.data)
            row = np.array([rmsd(before.model_), rmsd(after.model_), rmsd(oracle(teacher, train))])
            means[(name, steps)] += row / trials
            mark = ""
            if abs(row[1] - row[0]) > 0.002:
                better = row[1] < row[0]
                moved[0 if better else 1] += 1
                mark = "better" if better else "worse"
            print(f"{f'{name} {steps} trial {trial}':<30} {row[0]:>9.4f} {f'{before.kept_}/{before.rank_}':<12} "
                  f"{row[1]:>9.4f} {f'{after.kept_}/{after.rank_}':<12} {row[2]:>7.4f} {mark}", flush=True)
    print(f"\nby more than 0.002: {moved[0]} sets better with the quadratic score, {moved[1]} worse")
    print(f"{'teacher':<22} {'steps':>6} {'log score':>9} {'ratio':>6} {'quadratic':>9} {'ratio':>6} {'oracle':>7}")
    for (name, steps), (b, a, o) in means.items():
        print(f"{name:<22} {steps:>6} {b:>9.4f} {b / o:>6.2f} {a:>9.4f} {a / o:>6.2f} {o:>7.4f}")


def null(streams: int, steps: int) -> None:
    from learning.metrics import evaluate
    from learning.ppr_learn import PPRLearner
    from learning.reactive import ActionCounts
    from sim.rollout import obstacle_protocol
    from sim.world import GridWorld
    from wheelchair_ppr.parallel import one_blas_thread

    world = GridWorld()
    test = obstacle_protocol(3000, 12345, world=world)
    wrong = {"log score": 0, "quadratic": 0}
    first = 800600130  # the sim figure's seeds at 600 steps run from 80060013 * 10
    for seed in range(first, first + streams):
        train = obstacle_protocol(steps, seed, world=world)
        with one_blas_thread():
            with log_score():
                before = PPRLearner().fit(train.data)
            after = PPRLearner().fit(train.data)
            counts = ActionCounts().fit(train.data).model_
        for label, learner in (("log score", before), ("quadratic", after)):
            if not (learner.kept_ == "ppr" and learner.rank_ == 1):
                wrong[label] += 1
                r = evaluate(learner.model_, test.data.episodes, test.distributions)["rmsd"]
                o = evaluate(counts, test.data.episodes, test.distributions)["rmsd"]
                print(f"seed {seed} {label}: {learner.kept_}/{learner.rank_}, RMSD {r:.4f}, the counts {o:.4f}",
                      flush=True)
    print(f"{streams} reactive obstacle streams of {steps} steps, models other than the counts: "
          + ", ".join(f"{k} {v}" for k, v in wrong.items()))


def main(argv=None) -> int:
    from sim.memory_teachers import TEACHERS, add_family_arguments, family_arguments

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    add_family_arguments(p, ",".join(TEACHERS), "1000,3000", 2)
    p.add_argument("--null", action="store_true", help="reactive obstacle streams instead of the memory teachers")
    p.add_argument("--streams", type=int, default=400, help="with --null: how many streams (seeds)")
    p.add_argument("--steps", type=int, default=600, help="with --null: steps per stream")
    a = p.parse_args(argv)
    if a.null:
        null(a.streams, a.steps)
    else:
        memory(*family_arguments(p, a))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
