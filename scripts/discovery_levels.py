"""Does the number of core tests, cut as a prefix of discovery's looser order, lose a test the
teacher needs? Discovery at two levels, scored on the default learner's held-out fifth.

The default learner proposes core tests at the looser level ``candidate_alpha`` (0.2) and keeps
the prefix of that order the fixed fifth scores best (``learning.ppr_select.select_rank``). A
core test the teacher needs can come after tests the data barely support, or not at all, while
the strict level (``alpha``, 0.01) proposes it. Printed per training set (the memory bench's
seeds): each level's tests, the fifth's best score over the looser level's prefixes and the
strict level's score at its full number (each refined on the four fifths as the learner refines
them), whether the strict tests are a prefix of the looser ones, and the RMSD of the default and
of the strict level's model learned on all the data (``PPRLearner(select_rank=False,
merge=False, context=False, em=False)``), beside the oracle's. (The default once scored the
strict level's tests as one more candidate beside the prefixes; the contexts of observations
alone made it redundant, and it was retired: docs/ppr.md, "The strict level's core tests as a
candidate (retired)".)

    .venv/bin/python scripts/discovery_levels.py                         # three-back, 10,000 steps
    .venv/bin/python scripts/discovery_levels.py --teachers flip,two-back --sizes 3000
"""

from __future__ import annotations

import argparse


def measure(names, sizes, trials: int) -> None:
    from learning.counting import PrefixTree
    from learning.metrics import evaluate
    from learning.ppr_discovery import discover
    from learning.ppr_learn import PPRLearner
    from learning.ppr_select import held_out_split, select_rank
    from sim.memory_teachers import bench_sets, oracle
    from wheelchair_ppr.parallel import one_blas_thread

    base = PPRLearner()
    for name in names:
        for teacher, steps, trial, train, test in bench_sets(name, sizes, trials):
            data = train.data

            def rmsd(model, test=test):
                return evaluate(model, test.data.episodes, test.distributions)["rmsd"]

            with one_blas_thread():
                tree = PrefixTree.from_episodes(data)
                split = held_out_split(data, None)
                levels = {a: list(discover(tree, base.method, None, base.max_history, base.max_test,
                                           base.max_core_tests, a).core_tests)
                          for a in (base.alpha, base.candidate_alpha)}
                loose, strict = levels[base.candidate_alpha], levels[base.alpha]
                prefixes = select_rank(split, loose, base.max_history, base.refit_iterations,
                                       base.refine_iterations, True, True)
                whole = select_rank(split, strict, base.max_history, base.refit_iterations,
                                    base.refine_iterations, False, True)
                default = PPRLearner().fit(data)
                strict_model = PPRLearner(select_rank=False, merge=False, context=False, em=False).fit(data)
            print(f"{name} {steps} trial {trial}")
            print(f"  {base.candidate_alpha:g} level: {len(loose)} tests {loose}")
            print(f"  {base.alpha:g} level: {len(strict)} tests {strict}"
                  f" ({'a prefix' if strict == loose[:len(strict)] else 'not a prefix'} of the other)")
            print(f"  fifth: best prefix {prefixes.keep} of {len(loose)} {max(prefixes.scores):.2f}, "
                  f"the {base.alpha:g} level's {len(strict)} {whole.scores[-1]:.2f} (held-out scores)")
            print(f"  RMSD: default {rmsd(default.model_):.4f} ({default.kept_}, {default.rank_} core tests), "
                  f"{base.alpha:g} level {rmsd(strict_model.model_):.4f}, oracle {rmsd(oracle(teacher, train)):.4f}",
                  flush=True)


def main(argv=None) -> int:
    from sim.memory_teachers import add_family_arguments, family_arguments

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    add_family_arguments(p, "three-back", "10000", 2)
    a = p.parse_args(argv)
    measure(*family_arguments(p, a))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
