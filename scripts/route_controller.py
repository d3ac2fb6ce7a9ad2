"""The context controller of one model of the whole pathfinding route, against the route floor:
what it predicts itself, what its PPR cut to a number of core tests keeps, and what was tried to
do better (docs/ppr.md, "Known limits": pathfinding, one model of the whole route).

The default learner's model of the route holds, for the segments A..E (the largest group of
episodes, ``learning.ppr_components.observation_groups``), the context controller of
``ContextPPRLearner`` converted to a PPR cut at the core tests its share of the context budget
allows (80 to 86 at 20 repetitions). This script learns that controller on that group and scores,
per segment A..E on fresh traversals, RMSD above the route floor (``sim.floor.route_floor``):

- ``controller``: its own predictions (not a PPR: what any conversion could at best keep);
- ``cut``: its PPR cut at ``--core-tests`` by the learner's conversion (``ContextPPRLearner.to_ppr``:
  ``linear_to_ppr`` with the controller's states weighted by how often the training episodes
  are in them, so that the core tests' pivot and the least squares of the tests left out
  favour the states where the chair most often is);
- with ``--unweighted``, ``unweighted cut``: the same conversion with every state alike (the
  learner's before 2026-12-24);
- with ``--one-controller``, ``one controller`` and ``one controller cut``: the controller of
  all the episodes without the first-step split (``first_steps=False``, the learner's before
  2026-12-24; docs/ppr.md, "Episodes told apart by their first step") and its cut;
- with ``--orders K ...``, ``order K``: the controller with its memory fixed at K steps (its own
  cross-validation still chooses the rest);
- with ``--refine R ...``, ``refined (ridge R)``: the cut PPR refined by maximum likelihood on the
  group's training episodes (``learning.ppr_refine.refine``, ridge R towards the cut, 100
  iterations at most).

Rows per training seed, then the means over seeds with their standard errors, and each row's
mean change against ``cut`` with its standard error (paired: the same training sets and test
traversals).

    .venv/bin/python scripts/route_controller.py --seeds 101 102 103 --unweighted --one-controller
    .venv/bin/python scripts/route_controller.py --repetitions 20 --seeds $(seq 101 120) --one-controller
    .venv/bin/python scripts/route_controller.py --seeds 101 --refine 30 300 3000
    .venv/bin/python scripts/route_controller.py --map MAP.txt --seeds 1 2 3 4 5 6 --one-controller
"""

from __future__ import annotations

import argparse

import numpy as np


class ControllerPolicy:
    """A fitted ``ContextPPRLearner``'s controller as a policy model for ``learning.metrics.evaluate``."""

    def __init__(self, learner, n_actions: int) -> None:
        self.learner, self.n_actions = learner, n_actions

    def predict_episodes(self, episodes) -> list[np.ndarray]:
        ctl, mapping = self.learner.controller_, self.learner.mapping_
        return [ctl.predict_episode(np.column_stack([mapping[e[:, 0]], e[:, 1]])) for e in episodes]


def unweighted_cut(learner, data, core_tests: int):
    """The controller as a PPR of at most ``core_tests`` core tests, every state alike in the
    conversion."""
    from learning.ppr_variants import _expand, linear_to_ppr

    tests, initial, m_oa, m_oaq = linear_to_ppr(learner.controller_.to_linear(), learner.tol, core_tests)
    return _expand(tests, initial, m_oa, m_oaq, learner.used_, learner.mapping_, data.observations, data.actions)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repetitions", type=int, default=20)
    parser.add_argument("--seeds", type=int, nargs="+", default=[101, 102, 103])
    parser.add_argument("--tests", type=int, default=20, help="test traversals per training seed")
    parser.add_argument("--core-tests", type=int, default=80, help="the cut (the default's A..E block: 80 to 86)")
    parser.add_argument("--map", default=None, help="a map file with waypoints A..F (default: the project's map)")
    parser.add_argument("--unweighted", action="store_true", help="also the cut with every state alike")
    parser.add_argument("--one-controller", action="store_true",
                        help="also the controller without the first-step split, and its cut")
    parser.add_argument("--orders", type=int, nargs="*", default=[], help="also the controller of each fixed order")
    parser.add_argument("--refine", type=float, nargs="*", default=[], help="also the cut refined with each ridge")
    args = parser.parse_args(argv)
    if args.core_tests < 1 or args.tests < 1 or args.repetitions < 1:
        parser.error("--core-tests, --tests and --repetitions must be at least 1")
    from learning.counting import PrefixTree
    from learning.metrics import evaluate
    from learning.ppr import PPRModel
    from learning.ppr_components import observation_groups
    from learning.ppr_refine import refine
    from learning.ppr_variants import ContextPPRLearner
    from sim.floor import route_floor, segment_models
    from sim.rollout import pathfinding_protocol
    from wheelchair_ppr.commands.common import load_world
    from wheelchair_ppr.experiments.pathfinding import segment_test

    world, route = load_world(args.map, with_route=True)  # None: the shipped map
    whole = route_floor(segment_models(world, route))
    names = route.names()[:-1]  # A..E; E -> F is a group of its own
    rows: dict[str, list[list[float]]] = {}
    print(f"{args.repetitions} repetitions, {args.tests} test traversals per seed; RMSD above the route floor")
    print(f"{'seed':>5} {'model':<26} " + " ".join(f"{n:>7}" for n in names) + "  notes")
    for seed in args.seeds:
        train = pathfinding_protocol(args.repetitions, seed, world, route)
        test = pathfinding_protocol(args.tests, seed + 1000, world, route)
        tests = [segment_test(test, n) for n in names]
        floor = [evaluate(whole, *t)["rmsd"] for t in tests]
        group = train.data.subset(observation_groups(train.data)[0])  # the group of the first episode, A -> B's
        learner = ContextPPRLearner().fit_controller(group)
        cut = learner.to_ppr(group.observations, group.actions, args.core_tests)
        split = f"split by {len(learner.first_step_classes_)} first steps, " if learner.first_step_classes_ else ""
        models = [("controller", ControllerPolicy(learner, group.n_actions),
                   f"{split}order {learner.order_}, {learner.n_states_} states"),
                  ("cut", cut, f"{cut.n_core_tests} core tests")]
        if args.unweighted:
            models.append(("unweighted cut", unweighted_cut(learner, group, args.core_tests), ""))
        if args.one_controller:
            one = ContextPPRLearner(first_steps=False).fit_controller(group)
            models += [("one controller", ControllerPolicy(one, group.n_actions), f"{one.n_states_} states"),
                       ("one controller cut", one.to_ppr(group.observations, group.actions, args.core_tests), "")]
        for k in args.orders:
            fixed = ContextPPRLearner(orders=(k,)).fit_controller(group)
            models.append((f"order {k}", ControllerPolicy(fixed, group.n_actions), f"{fixed.n_states_} states"))
        tree = PrefixTree.from_episodes(group) if args.refine else None
        for ridge in args.refine:
            fit = refine(tree, cut.initial, cut.m_oaq, max_iter=100, ridge=ridge)
            models.append((f"refined (ridge {ridge:g})",
                           PPRModel(cut.observations, cut.actions, cut.core_tests, fit.initial,
                                    fit.m_oaq[:, :, 0].copy(), fit.m_oaq), f"training log-likelihood {fit.train_ll:.1f}"))
        for label, model, notes in models:
            above = [evaluate(model, *t)["rmsd"] - f for t, f in zip(tests, floor)]
            rows.setdefault(label, []).append(above)
            print(f"{seed:>5} {label:<26} " + " ".join(f"{x:>+7.4f}" for x in above) + f"  {notes}", flush=True)
    n = len(args.seeds)
    for label, values in rows.items():
        v = np.array(values)
        se = v.std(axis=0, ddof=1) / np.sqrt(n) if n > 1 else np.full(len(names), np.nan)
        print(f"{'mean':>5} {label:<26} " + " ".join(f"{m:>+7.4f}" for m in v.mean(axis=0))
              + "  (" + " ".join(f"{s:.4f}" for s in se) + f"; {n} seeds)")
    for label, values in rows.items():
        if label == "cut":
            continue
        d = np.array(values) - np.array(rows["cut"])
        se = d.std(axis=0, ddof=1) / np.sqrt(n) if n > 1 else np.full(len(names), np.nan)
        print(f"{'':>5} {label + ' - cut':<26} " + " ".join(f"{m:>+7.4f}" for m in d.mean(axis=0))
              + "  (" + " ".join(f"{s:.4f}" for s in se) + ")")
    return 0


if __name__ == "__main__":
    from wheelchair_ppr.parallel import one_blas_thread

    with one_blas_thread():  # as the command line runs: the same models on any machine
        raise SystemExit(main())
