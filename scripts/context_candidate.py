"""What the default learner's context candidate changes (docs/ppr.md, "The context candidate").

For each training set: the default learner without the candidate (``PPRLearner(context=False)``)
and the default (``PPRLearner()``), each learned on all the data; which model each kept (``ppr``:
the refined PPR, ``machine``: the merged histories, ``context``: the context controller's PPR),
its core tests, its RMSD on fresh episodes against the teacher's distributions and the fit's wall
seconds; then the held-out fifth's score of the choice without the candidate and of the
candidate (the controller's own score where it did not win as a controller, so its PPR was not
built; blank where no candidate was scored, fewer than ten episodes, or where the episodes were
learned in groups, one fifth per group).

    .venv/bin/python scripts/context_candidate.py [--data obstacle memory pathfinding]
"""

from __future__ import annotations

import argparse
import time


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", nargs="+", choices=("obstacle", "memory", "pathfinding"),
                        default=["obstacle", "memory", "pathfinding"])
    parser.add_argument("--repetitions", type=int, nargs="+", default=[20, 40],
                        help="pathfinding repetitions (training seed 101, 5 test traversals)")
    args = parser.parse_args(argv)
    from learning.metrics import evaluate
    from learning.ppr_learn import PPRLearner

    def kept(learner: PPRLearner) -> str:
        """What was kept; per group where the episodes were learned in groups (c+p: the
        context controller in the first group, the refined PPR in the second)."""
        if learner.groups_ is None:
            return learner.kept_
        return "+".join(g.kept_[0] for g in learner.groups_)

    def chosen_score(learner: PPRLearner) -> str:
        if learner.groups_ is not None:
            return ""  # one fifth per group: no single score
        if learner.merge_alpha_ is not None:
            return f"{learner.merge_scores_[learner.merge_alpha_]:.1f}"
        if learner.validation_scores_:
            return f"{learner.validation_scores_[learner.rank_ - 1]:.1f}"
        return ""

    def compare(label: str, data, test_episodes, test_truth) -> None:
        row = [f"{label:<26}"]
        fitted = []
        for learner in (PPRLearner(context=False), PPRLearner()):
            start = time.perf_counter()
            learner.fit(data)
            seconds = time.perf_counter() - start
            rmsd = evaluate(learner.model_, test_episodes, test_truth)["rmsd"]
            row.append(f"{kept(learner):<8} {learner.rank_:>4} {rmsd:>8.4f} {seconds:>6.1f}")
            fitted.append(learner)
        context = fitted[1].context_score_ if fitted[1].groups_ is None else None
        row.append(f"{chosen_score(fitted[0]):>9} {'' if context is None else f'{context:.1f}':>9}")
        print(" | ".join(row), flush=True)

    print(f"{'data':<26} | {'without the candidate':<28} | {'default':<28} | {'held-out fifth':>19}")
    print(f"{'':<26} | {'kept':<8} {'N':>4} {'RMSD':>8} {'fit s':>6} | {'kept':<8} {'N':>4} {'RMSD':>8} "
          f"{'fit s':>6} | {'choice':>9} {'context':>9}")
    if "obstacle" in args.data:
        from sim.rollout import obstacle_protocol
        from sim.world import GridWorld

        world = GridWorld()
        test = obstacle_protocol(3000, seed=99, world=world)
        for steps in (120, 600, 3000, 30000):
            train = obstacle_protocol(steps, seed=steps, world=world)
            compare(f"obstacle {steps}", train.data, test.data.episodes, test.distributions)
    if "memory" in args.data:
        from sim.memory_teachers import FAMILY, sample

        for name in FAMILY:
            teacher = FAMILY[name]()
            world = teacher.world()
            test = sample(teacher, 3000, seed=999, world=world)
            for steps in (1000, 3000, 30000):
                train = sample(teacher, steps, seed=steps, world=world)
                compare(f"{name} {steps}", train.data, test.data.episodes, test.distributions)
    if "pathfinding" in args.data:
        from sim.maps import load_route
        from sim.rollout import pathfinding_protocol
        from wheelchair_ppr.experiments.common import default_world
        from wheelchair_ppr.experiments.pathfinding import select

        world = default_world()
        route = load_route(world.map, world.map.path)  # the route only: no floor is scored here
        for reps in args.repetitions:
            train = pathfinding_protocol(reps, 101, world, route)
            test = pathfinding_protocol(5, 1101, world, route)
            for name in route.names():
                truth = [d for d, n in zip(test.distributions, test.data.meta["segments"]) if n == name]
                compare(f"{name}, {reps} repetitions", select(train.data, name), select(test.data, name).episodes, truth)
            compare(f"whole route, {reps} repetitions", train.data, test.data.episodes, test.distributions)
    return 0


if __name__ == "__main__":
    from wheelchair_ppr.parallel import one_blas_thread

    with one_blas_thread():  # as the command line runs: the same models on any machine
        raise SystemExit(main())
