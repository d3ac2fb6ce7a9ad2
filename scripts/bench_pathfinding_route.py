"""The default PPR learner on the whole pathfinding route (one model, no --segment), per segment
against the learner-view floor (sim/floor.py), with the default without its context candidate
(``context=False``, the default before it) and Algorithm 1 (epsilon 0.9) alongside.

Two floors: ``floor`` is each segment's own filter (told which segment the episode is);
``route floor`` is the floor of one model of the whole route, which knows the segment only as far
as the history shows it (sim.floor.route_floor). No model of the whole route can beat the route
floor in expectation; the last two rows are the default's distance to each.

Targets (issue 11): within 0.02 of the floor from 20 repetitions on A..E, E -> F at most 0.05 at
20 repetitions; model file at most 20 MB. Each model is scored on ``--tests`` fresh traversals.
``--budgets`` runs the default once per context budget (``max_context_parameters``) instead of
once with its own, and ``--only-default`` leaves the two other learners out. ``--told`` adds the
default told the segment: learned on each segment's episodes alone and scored on that segment
(what a model of the whole route gives up for not being told, docs/ppr.md "Known limits").
``--controller`` adds the context controller of each group of episodes itself, before the
default converts it to a PPR cut to its budget (not a PPR: what the cut costs).

    .venv/bin/python scripts/bench_pathfinding_route.py --repetitions 20 40
    .venv/bin/python scripts/bench_pathfinding_route.py --budgets 250000 500000 --seeds 101 102 103 104 --tests 20 --only-default
    .venv/bin/python scripts/bench_pathfinding_route.py --repetitions 20 --seeds 101 102 --tests 20 --only-default --told
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np


class GroupControllers:
    """The context controller of ``ppr-context`` learned on each group of episodes (the default's
    groups, ``learning.ppr_components.observation_groups``), each episode predicted by the group
    its first observation belongs to: a policy model for ``learning.metrics.evaluate``."""

    def __init__(self, data) -> None:
        from learning.ppr_components import observation_groups
        from learning.ppr_variants import ContextPPRLearner

        self.n_actions = data.n_actions
        self.groups = [ContextPPRLearner().fit_controller(data.subset(g)) for g in observation_groups(data)]
        self.seen = [set(g.used_.tolist()) for g in self.groups]  # the observations each group shows

    def predict_episodes(self, episodes) -> list[np.ndarray]:
        out = []
        for e in episodes:
            g = next((g for g, seen in zip(self.groups, self.seen) if e[0, 0] in seen), self.groups[0])
            compact = np.column_stack([g.mapping_[e[:, 0]], e[:, 1]])
            out.append(g.controller_.predict_episode(compact))
        return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repetitions", type=int, nargs="+", default=[20, 40])
    parser.add_argument("--seeds", type=int, nargs="+", default=[101, 102])
    parser.add_argument("--tests", type=int, default=5)
    parser.add_argument("--budgets", type=int, nargs="+", default=None,
                        help="context budgets (stored parameters) to run the default with")
    parser.add_argument("--only-default", action="store_true", help="leave out context=False and Algorithm 1")
    parser.add_argument("--told", action="store_true",
                        help="also the default learned on each segment alone (told the segment)")
    parser.add_argument("--controller", action="store_true",
                        help="also each group's context controller itself, before the PPR conversion")
    args = parser.parse_args(argv)
    from learning.metrics import evaluate
    from learning.ppr_learn import PPRLearner
    from sim.floor import route_floor, segment_models
    from sim.maps import load_route
    from sim.rollout import pathfinding_protocol
    from wheelchair_ppr.experiments.common import default_world
    from wheelchair_ppr.experiments.pathfinding import segment_test, select

    world = default_world()
    route = load_route(world.map, world.map.path)
    models = segment_models(world, route)  # built once: the segment floors and the route floor
    floors = {m.name: m.filter for m in models}
    whole = route_floor(models)
    names = route.names()
    defaults = ([("default", PPRLearner)] if args.budgets is None else
                [(f"budget {b}", lambda b=b: PPRLearner(max_context_parameters=b)) for b in args.budgets])
    others = [] if args.only_default else [("no-context", lambda: PPRLearner(context=False)),
                                           ("algorithm1", lambda: PPRLearner(epsilon=0.9))]
    learners = defaults + others
    width = max(13, *(len(m) for m, _ in learners))
    print(f"{'reps':>4} {'method':<{width}} " + " ".join(f"{n:>7}" for n in names) + f" {'MB':>6} {'max MB':>6} {'s':>6}")
    for reps in args.repetitions:
        scores: dict = {}
        for seed in args.seeds:
            train = pathfinding_protocol(reps, seed, world, route)
            test = pathfinding_protocol(args.tests, seed + 1000, world, route)
            for method, make in learners:
                start = time.perf_counter()
                model = make().fit(train.data).model_
                seconds = time.perf_counter() - start
                scores.setdefault((method, "MB"), []).append(len(json.dumps(model.to_json())) / 2**20)
                scores.setdefault((method, "s"), []).append(seconds)
                for name in names:
                    eps, truth = segment_test(test, name)
                    scores.setdefault((method, name), []).append(evaluate(model, eps, truth)["rmsd"])
                    if method == learners[0][0]:
                        scores.setdefault(("floor", name), []).append(evaluate(floors[name], eps, truth)["rmsd"])
                        scores.setdefault(("route floor", name), []).append(evaluate(whole, eps, truth)["rmsd"])
            ctl = GroupControllers(train.data) if args.controller else None
            for name in names if args.controller else []:
                eps, truth = segment_test(test, name)
                scores.setdefault(("controller", name), []).append(evaluate(ctl, eps, truth)["rmsd"])
            for name in names if args.told else []:
                eps, truth = segment_test(test, name)
                told = PPRLearner().fit(select(train.data, name)).model_
                scores.setdefault(("told", name), []).append(evaluate(told, eps, truth)["rmsd"])
        extra_rows = ["told"] * args.told + ["controller"] * args.controller
        for method in [m for m, _ in learners] + extra_rows + ["floor", "route floor"]:
            cells = " ".join(f"{np.mean(scores[(method, n)]):>7.3f}" for n in names)
            extra = (f" {np.mean(scores[(method, 'MB')]):>6.2f} {np.max(scores[(method, 'MB')]):>6.2f}"
                     f" {np.mean(scores[(method, 's')]):>6.1f}" if (method, "s") in scores else "")
            print(f"{reps:>4} {method:<{width}} {cells}{extra}", flush=True)
        for method in [m for m, _ in defaults] + extra_rows:
            for floor in ("floor", "route floor"):
                cells = " ".join(f"{np.mean(scores[(method, n)]) - np.mean(scores[(floor, n)]):>+7.3f}" for n in names)
                print(f"{reps:>4} {method + ' - ' + floor:<{width}} {cells}", flush=True)
    return 0


if __name__ == "__main__":
    from wheelchair_ppr.parallel import one_blas_thread

    with one_blas_thread():  # as the command line runs: the same models on any machine
        raise SystemExit(main())
