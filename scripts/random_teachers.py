"""The default PPR learner on teachers with memory that no one wrote: drawn at random
(``sim.memory_teachers.random_teacher``), against their oracles.

The family and its variants were written by hand, so a learner could fit their kinds and fail on
the next one (second-right-flip did; docs/ppr.md, "A memory that counts"). Here each teacher has
``--modes`` modes, Pr(a | s, o) from a flat Dirichlet and deterministic moves drawn at random
(its memory is a function of the history, so the oracle is what the data allow a learner told
the modes), by default in the synthetic world of 3 observations, 8-step episodes, 30% of the
(mode, observation, action) moving the mode (``--world``, ``--length``, ``--move`` change them:
other kinds of teacher than the learner was built on); teacher k of a number of modes is drawn
with seed ``--first-seed + k``. Per teacher and size: the default's RMSD on 3000
fresh steps, the oracle's and the per-observation counts' (``refine=False, merge=False,
context=False``: the learner without memory), means over ``--trials`` training sets (seeds
1000 trial + steps), the ratio default / oracle and what the default kept. Then, per size, how
many teachers meet issue 11's 2x where their oracle is below 0.03, and the worst.

    .venv/bin/python scripts/random_teachers.py                            # 2..4 modes, 3000 steps
    .venv/bin/python scripts/random_teachers.py --modes 4 --count 10 --sizes 3000,10000
    .venv/bin/python scripts/random_teachers.py --modes 2,3 --count 2 --first-seed 10000 --world ring2
"""

from __future__ import annotations

import argparse

import numpy as np


def main(argv: list[str] | None = None) -> int:
    from learning.errors import UserInputError
    from sim.memory_teachers import RANDOM_WORLDS, step_counts

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--modes", default="2,3,4", help="comma-separated numbers of modes (default 2,3,4)")
    parser.add_argument("--count", type=int, default=5, help="teachers per number of modes (default 5)")
    parser.add_argument("--first-seed", type=int, default=0, help="seed of each number's first teacher")
    parser.add_argument("--sizes", default="3000", help="comma-separated training steps (default 3000)")
    parser.add_argument("--trials", type=int, default=2, help="training sets per teacher and size (default 2)")
    parser.add_argument("--world", default="ring3", choices=list(RANDOM_WORLDS),
                        help="the world the teachers act in: the synthetic ring of 3 or 2 observations, or the "
                             "grid seen through obstacle (default ring3)")
    parser.add_argument("--length", type=int, default=8, help="steps per episode (default 8)")
    parser.add_argument("--move", type=float, default=0.3,
                        help="share of (mode, observation, action) that move the mode (default 0.3)")
    args = parser.parse_args(argv)
    parsed = []
    for flag, text in (("--modes", args.modes), ("--sizes", args.sizes)):
        try:
            parsed.append(step_counts(text))
        except UserInputError as e:  # step_counts speaks of sizes; say which switch is wrong
            parser.error(f"{flag}: {e}")
    modes, sizes = parsed
    if args.count < 1 or args.trials < 1 or args.length < 1:
        parser.error("--count, --trials and --length must be at least 1")
    if not 0.0 <= args.move <= 1.0:
        parser.error(f"--move must be in [0, 1], got {args.move}")
    from learning.metrics import evaluate
    from learning.ppr_learn import PPRLearner
    from sim.memory_teachers import bench_sets, oracle, random_teacher

    def score(model, test):
        return evaluate(model, test.data.episodes, test.distributions)["rmsd"]

    print(f"{'teacher':<24} {'steps':>6} {'default':>8} {'oracle':>8} {'counts':>8} {'ratio':>6}  kept")
    rows = []
    for k in modes:
        for i in range(args.count):
            # the memory bench's sets of the teacher random_teacher names so: per size, the trials
            name = random_teacher(args.first_seed + i, k, args.move, args.length, args.world).name
            sets = bench_sets(name, sizes, args.trials)
            for steps in sizes:
                got, kept = [], []
                for teacher, _, _, train, test in (next(sets) for _ in range(args.trials)):
                    learner = PPRLearner().fit(train.data)
                    counts = PPRLearner(refine=False, merge=False, context=False).fit(train.data)
                    got.append([score(learner.model_, test), score(oracle(teacher, train), test),
                                score(counts.model_, test)])
                    kept.append(f"{learner.kept_} {learner.rank_}")
                default, best, plain = np.mean(got, axis=0)
                rows.append((steps, default / best, best))
                print(f"{teacher.name:<24} {steps:>6} {default:>8.4f} {best:>8.4f} {plain:>8.4f} "
                      f"{default / best:>6.2f}  {', '.join(kept)}", flush=True)
    for steps in sizes:
        ratios = [(r, b) for s, r, b in rows if s == steps]
        judged = [r for r, b in ratios if b < 0.03]
        worst = max(judged) if judged else float("nan")
        print(f"{steps} steps: {sum(r <= 2.0 for r in judged)} of {len(judged)} teachers with the oracle "
              f"below 0.03 within 2x (worst {worst:.2f}); median ratio over all {len(ratios)} "
              f"{np.median([r for r, _ in ratios]):.2f}")
    return 0


if __name__ == "__main__":
    from wheelchair_ppr.parallel import one_blas_thread

    with one_blas_thread():  # as the command line runs: the same models on any machine
        raise SystemExit(main())
