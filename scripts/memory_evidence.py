"""Where discovery proposes one core test on a memory teacher's data, how strong is the evidence
for memory that the default learner can see? A measurement of the one-core-test rule's limit.

Where discovery proposes one core test, the default keeps the per-observation counts unless a
candidate with memory (a merged machine, the context controller) beats them over five folds by
``learning.ppr_select.ONE_TEST_MARGIN`` standard errors of the summed per-step difference (3.0:
on 256 reactive training sets the context controller reached 2.75 by chance, docs/ppr.md). This
script asks how far the best candidates anyone could offer get on those same five folds
(``learning.ppr_select``'s folds, each learned on its four fifths and scored on its fifth):

- ``controller class``: the maximum-likelihood controller of the teacher's own form, given its
  number of modes and started at the truth (``sim.memory_teachers.em_controller_class``, as in
  scripts/memory_bound.py): more than any learner is told;
- ``Baum-Welch``: the baseline of scripts/bench_memory_teachers.py, with the teacher's modes x
  observations states (3 restarts, seeded by the trial), also told the number of states.

Each is written as a PPR (``learning.ppr_variants.fsc_to_ppr``, exact) and scored by eq. 5 along
eq. 4, as the learner scores its candidates. Printed per training set (the bench's seeds): the
number of core tests discovery proposes, the default's RMSD and choice, and each candidate's
five-fold gain over the counts (the learner's held-out score, the quadratic score summed over
the steps) and in standard errors. A gain below the margin is one the
one-core-test rule cannot accept without accepting memory on reactive data by chance as often.

``--null`` measures that chance: the learner's own EM candidates (``learning.ppr_select.EMCandidate``:
the mode controller with the number of modes the fixed fifth picks, and the machine made from
it) on the family's null, reactive teachers whose counts per observation are their oracle (three
worlds, six policies, the ``--sizes``; the sets of ``tests/test_memory_teachers.py``), their
five-fold gains over the counts in standard errors.

    .venv/bin/python scripts/memory_evidence.py                          # random-switch, 1000 steps
    .venv/bin/python scripts/memory_evidence.py --teachers random-switch,three-mode --trials 4
    .venv/bin/python scripts/memory_evidence.py --null --sizes 300,1000   # the chance gains
"""

from __future__ import annotations

import argparse

import numpy as np


def five_fold_gain(data, candidate) -> tuple[float, float]:
    """A candidate's held-out gain over the per-observation counts summed over the learner's five
    folds, and its standard error: ``candidate(episodes)`` learns a PPR on a fold's four fifths."""
    from learning.counting import PrefixTree
    from learning.ppr_learn import PPRLearner
    from learning.ppr_select import _fold_sets, _folds, _gain, held_out_scores

    fold = _folds(len(data.episodes))
    total = var = 0.0
    for k in range(5):
        sets = _fold_sets(data, fold, k)
        if sets is None:
            continue
        fit, held = sets
        val = PrefixTree.from_episodes(held)
        counts = PPRLearner(refine=False, merge=False, context=False, select_rank=False,
                            max_core_tests=1).fit(fit).model_
        model = candidate(fit)
        g, v = _gain(val.count, held_out_scores(val, model.initial, model.m_oa, model.m_oaq),
                     held_out_scores(val, counts.initial, counts.m_oa, counts.m_oaq))
        total, var = total + g, var + v
    return total, float(np.sqrt(var))


def measure(names, sizes, trials: int) -> list[dict]:
    from learning.baum_welch import BaumWelch
    from learning.metrics import evaluate
    from learning.ppr_learn import PPRLearner
    from learning.ppr_select import ONE_TEST_MARGIN
    from learning.ppr_variants import fsc_to_ppr
    from sim.memory_teachers import bench_sets, em_controller_class, oracle

    rows = []
    for name in names:
        for teacher, steps, trial, train, test in bench_sets(name, sizes, trials):
            n_states = teacher.n_states * train.data.n_observations

            def score(model, test=test):
                return evaluate(model, test.data.episodes, test.distributions)["rmsd"]

            learner = PPRLearner().fit(train.data)
            candidates = {
                "controller class": lambda fit, teacher=teacher: fsc_to_ppr(em_controller_class(teacher, fit)),
                "Baum-Welch": lambda fit, t=trial, k=n_states: fsc_to_ppr(
                    BaumWelch(n_states=k, n_restarts=3, max_iter=300, seed=t).fit(fit).model_),
            }
            row = {"teacher": name, "steps": steps, "trial": trial,
                   "proposed": len(learner.discovered_tests_), "kept": learner.kept_,
                   "default": score(learner.model_), "oracle": score(oracle(teacher, train))}
            for label, cand in candidates.items():
                gain, se = five_fold_gain(train.data, cand)
                row[label] = (gain, se)
            rows.append(row)
            parts = "  ".join(f"{k} {row[k][0]:+7.2f} = {row[k][0] / row[k][1]:4.2f} se"
                              for k in candidates)
            print(f"{name:14s} {steps:6d} trial {trial}: proposed {row['proposed']:2d}, default "
                  f"{row['default']:.4f} ({row['kept']}), oracle {row['oracle']:.4f};  {parts}"
                  f"  (margin {ONE_TEST_MARGIN:.1f} se)", flush=True)
    return rows


def null_gains(sizes) -> list[float]:
    """The learner's EM candidates' five-fold gains over the counts, in standard errors, on the
    reactive null: the larger of the mode controller's and its machine's per set."""
    from learning.counting import PrefixTree
    from learning.ppr import PPRModel
    from learning.ppr_merge import machine_to_ppr
    from learning.ppr_select import (
        EMCandidate,
        ModesMachine,
        em_controller,
        em_tried,
        held_out_split,
    )
    from sim.memory_teachers import reactive_null

    def machine(fit, k):
        tests, initial, m_oa, m_oaq = machine_to_ppr(ModesMachine(k).learn(fit, PrefixTree.from_episodes(fit)))
        return PPRModel(fit.observations, fit.actions, tests, initial, m_oa, m_oaq)

    out = []
    for world, seed, steps, data in reactive_null(sizes):
        if not em_tried(data):
            continue
        em = EMCandidate(data, held_out_split(data, None))
        gain, se = five_fold_gain(data, lambda fit, k=em.n_modes: em_controller(fit, k)[0])
        m_gain, m_se = five_fold_gain(data, lambda fit, k=em.machine_modes: machine(fit, k))
        out.append(max(gain / se, m_gain / m_se))
        print(f"reactive {world:>8s} policy {seed} {steps:6d} steps: mode controller ({em.n_modes} modes) "
              f"{gain:+7.2f} = {gain / se:5.2f} se; its machine ({em.machine_modes} modes) "
              f"{m_gain:+7.2f} = {m_gain / m_se:5.2f} se", flush=True)
    print(f"largest of {len(out)}: {max(out):.2f} se; above 2: {sum(g > 2 for g in out)}; "
          f"above 3: {sum(g > 3 for g in out)}")
    return out


def main(argv=None) -> int:
    from sim.memory_teachers import add_family_arguments, family_arguments

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    add_family_arguments(p, "random-switch", "1000", 4)
    p.add_argument("--null", action="store_true",
                   help="the EM candidate's chance gains on the reactive null instead of the teachers")
    a = p.parse_args(argv)
    names, sizes, trials = family_arguments(p, a)
    if a.null:
        null_gains(sizes)
    else:
        measure(names, sizes, trials)
    return 0


if __name__ == "__main__":
    from wheelchair_ppr.parallel import one_blas_thread

    with one_blas_thread():  # as the command line runs: the same models on any machine
        raise SystemExit(main())
