"""Would the context controller win the default learner's held-out fifth? (docs/ppr.md, "Known
limits": a lead for the default learner, measured, not built.)

For each training set: the default learner (``PPRLearner()``) and the context controller of
``ContextPPRLearner`` are each learned on the four fifths the default learns on, and scored on
the fixed fifth it holds out (log-likelihood, probabilities floored at 1e-6, as the default's own
comparisons); then each is learned on all the data and scored on fresh episodes (RMSD against
the teacher's distributions). The controller is scored as itself, not as a PPR.

    .venv/bin/python scripts/context_candidate.py [--data obstacle memory pathfinding]
"""

from __future__ import annotations

import argparse

import numpy as np


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", nargs="+", choices=("obstacle", "memory", "pathfinding"),
                        default=["obstacle", "memory", "pathfinding"])
    args = parser.parse_args(argv)
    from learning.episodes import EpisodeSet
    from learning.metrics import evaluate, rmsd_of
    from learning.ppr_learn import PPRLearner
    from learning.ppr_merge import HELD_OUT_FLOOR
    from learning.ppr_select import _folds
    from learning.ppr_variants import ContextPPRLearner

    def controller(data: EpisodeSet):
        learner = ContextPPRLearner(max_core_tests=1).fit(data)  # the controller; its PPR is not used
        _, mapping, _ = data.compact_observations()
        return learner, lambda e: learner.controller_.predict_episode(np.column_stack([mapping[e[:, 0]], e[:, 1]]))

    def compare(label: str, data: EpisodeSet, test_episodes, test_truth) -> None:
        fold = _folds(len(data.episodes))
        fit = EpisodeSet(data.observations, data.actions, [e for e, f in zip(data.episodes, fold) if f != 0])
        held = [e for e, f in zip(data.episodes, fold) if f == 0 and len(e)]
        default_fifth = PPRLearner().fit(fit).model_.log_likelihood(held, floor=HELD_OUT_FLOOR)
        _, predict = controller(fit)
        per_step = np.concatenate([np.log(np.maximum(predict(e)[np.arange(len(e)), e[:, 1]], HELD_OUT_FLOOR))
                                   for e in held])
        context_fifth = float(per_step.sum())
        full = PPRLearner().fit(data)
        kept = f"machine of {full.n_states_}" if full.merge_alpha_ is not None else f"{full.rank_} core tests"
        learner, predict_all = controller(data)
        context_rmsd = rmsd_of(np.concatenate([predict_all(e) for e in test_episodes]), np.concatenate(test_truth))
        default_rmsd = evaluate(full.model_, test_episodes, test_truth)["rmsd"]
        print(f"{label:<28} {kept:<16} {default_fifth:>9.1f} {default_rmsd:>8.4f} | order {learner.order_:<2} "
              f"{context_fifth:>9.1f} {context_rmsd:>8.4f} | {context_fifth - default_fifth:>+8.1f}", flush=True)

    print(f"{'data':<28} {'default keeps':<16} {'fifth':>9} {'RMSD':>8} | {'context':<8} {'fifth':>9} {'RMSD':>8} | "
          f"{'gain':>8}")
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
        for reps in (20, 40):
            train = pathfinding_protocol(reps, 101, world, route)
            test = pathfinding_protocol(5, 1101, world, route)
            for name in route.names():
                truth = [d for d, n in zip(test.distributions, test.data.meta["segments"]) if n == name]
                compare(f"{name}, {reps} repetitions", select(train.data, name), select(test.data, name).episodes, truth)
            compare(f"whole route, {reps} repetitions", train.data, test.data.episodes, test.distributions)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
