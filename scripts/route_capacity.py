"""How many core tests one PPR of the whole pathfinding route needs, and what that costs in file
size (docs/ppr.md, "Known limits": pathfinding, one model of the whole route).

Two controllers that predict the route well are written as linear PPRs by the exact conversion
of learning.ppr_variants (Algorithm 1 on the exact policy matrix, with pivoting), in full and cut
to a number of core tests:

- the context controller of ``ContextPPRLearner`` learned on the route's training episodes (its
  own predictions first, then as a PPR of at most N core tests);
- the route floor (``sim.floor.route_floor``, the best any model of the route can do), on its
  reachable joint states.

For each: RMSD per segment on fresh traversals, the ppr-model JSON size, seconds.

First, the bound (``--bound-seeds``, 40 traversals each): per segment, the route floor's RMSD
above the segment's own floor, and on B-C, C-D and D-E together the route floor's squared error
summed over their steps against what "within 0.02 of the segment floor" allows there.

    .venv/bin/python scripts/route_capacity.py [--repetitions 20] [--seed 101] [--tests 5]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
from scipy import sparse


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repetitions", type=int, default=20)
    parser.add_argument("--seed", type=int, default=101)
    parser.add_argument("--tests", type=int, default=5)
    parser.add_argument("--context-caps", type=int, nargs="*", default=[20, 40, 80])
    parser.add_argument("--floor-caps", type=int, nargs="*", default=[40, 80, 160, 1000])
    parser.add_argument("--bound-seeds", type=int, nargs="*", default=[2101, 2102, 2103])
    parser.add_argument("--bound-traversals", type=int, default=40)
    args = parser.parse_args(argv)
    from learning.floor import JointModel, LearnerViewFilter, mixture_filter
    from learning.metrics import evaluate, rmsd_of
    from learning.ppr_variants import ContextPPRLearner, LinearPolicy, _expand, linear_to_ppr
    from sim.floor import route_floor, segment_models
    from sim.maps import load_route
    from sim.rollout import pathfinding_protocol
    from wheelchair_ppr.experiments.common import default_world

    world = default_world()
    route = load_route(world.map, world.map.path)
    models = segment_models(world, route)
    names = [m.name for m in models]
    whole = route_floor(models)
    for seed in args.bound_seeds:
        sample = pathfinding_protocol(args.bound_traversals, seed, world, route)
        excess, squared, allowed = [], 0.0, 0.0
        for m in models:
            idx = [i for i, s in enumerate(sample.data.meta["segments"]) if s == m.name]
            eps, truth = [sample.data.episodes[i] for i in idx], [sample.distributions[i] for i in idx]
            r, own = evaluate(whole, eps, truth), evaluate(m.filter, eps, truth)
            excess.append(f"{m.name} {r['rmsd'] - own['rmsd']:+.4f}")
            if m.name in ("B-C", "C-D", "D-E"):
                squared += r["steps"] * r["rmsd"] ** 2
                allowed += own["steps"] * (own["rmsd"] + 0.02) ** 2
        print(f"bound, test seed {seed}, {args.bound_traversals} traversals: route floor - segment floor "
              f"{', '.join(excess)}; B-C..D-E squared error {squared:.1f} against {allowed:.1f} allowed "
              f"({squared / allowed:.3f}x)", flush=True)
    train = pathfinding_protocol(args.repetitions, args.seed, world, route)
    test = pathfinding_protocol(args.tests, args.seed + 1000, world, route)
    by_segment = {n: [i for i, s in enumerate(test.data.meta["segments"]) if s == n] for n in names}

    def scores(model) -> list[float]:
        return [evaluate(model, [test.data.episodes[i] for i in idx], [test.distributions[i] for i in idx])["rmsd"]
                for idx in by_segment.values()]

    def row(label: str, values: list[float], extra: str = "") -> None:
        print(f"{label:<34} " + " ".join(f"{v:>6.3f}" for v in values) + f"  {extra}", flush=True)

    print(f"whole route, {args.repetitions} repetitions, training seed {args.seed}, {args.tests} test traversals")
    print(f"{'':<34} " + " ".join(f"{n:>6}" for n in names))
    row("segment floor", [evaluate(m.filter, [test.data.episodes[i] for i in by_segment[m.name]],
                                   [test.distributions[i] for i in by_segment[m.name]])["rmsd"] for m in models])
    row("route floor", scores(whole))

    # the context controller: its own predictions, then as PPRs of at most N core tests
    used, mapping, _ = train.data.compact_observations()
    start = time.perf_counter()
    learner = ContextPPRLearner(max_core_tests=1).fit(train.data)
    ctl = learner.controller_
    own = []
    for idx in by_segment.values():
        eps = [test.data.episodes[i] for i in idx]
        predicted = np.concatenate([ctl.predict_episode(np.column_stack([mapping[e[:, 0]], e[:, 1]])) for e in eps])
        own.append(rmsd_of(predicted, np.concatenate([test.distributions[i] for i in idx])))
    row(f"context controller ({len(ctl.states)} states)", own,
        f"order {learner.order_}, {time.perf_counter() - start:.1f} s")
    for cap in args.context_caps:  # the learner's own conversion, cut at ``cap`` core tests
        start = time.perf_counter()
        model = _expand(*linear_to_ppr(ctl.to_linear(), max_core_tests=cap), used, mapping, train.data.observations,
                        train.data.actions)
        size = len(json.dumps(model.to_json())) / 2**20
        row(f"  as a PPR of {len(model.core_tests)} core tests", scores(model),
            f"{size:.1f} MB, {time.perf_counter() - start:.1f} s")

    # the route floor as a linear policy on its reachable joint states: those before the goal
    # cell, and those one step on (an episode's last step is taken in the goal cell)
    restricted = []
    for m in models:
        f = m.filter
        before = m.reachable()
        chain = JointModel(f.transitions, f.policy, f.observation, m.world_of, 1).chain()
        keep = np.nonzero(before | (chain.T @ before.astype(float) > 0))[0]
        restricted.append(LearnerViewFilter(f.observations, f.actions,
                                            [sparse.csr_matrix(t)[keep][:, keep] for t in f.transitions],
                                            f.policy[keep], f.observation[keep], f.initial[keep]))
    print(f"route floor's reachable joint states: {' + '.join(str(len(f.policy)) for f in restricted)} "
          f"= {sum(len(f.policy) for f in restricted)}")
    mixed = mixture_filter(restricted, np.full(len(restricted), 1.0 / len(restricted)))  # as route_floor
    seen = np.unique(mixed.observation)
    compact = np.searchsorted(seen, mixed.observation)
    masks = [(compact == o).astype(float) for o in range(len(seen) + 1)]  # the last: never seen

    def apply_t(o: int, a: int, u: np.ndarray) -> np.ndarray:  # A_oa' u = [o(j) = o] Psi(j, a) (T_a u)(j)
        return masks[o] * mixed.policy[:, a] * (mixed.transitions[a] @ u)

    linear = LinearPolicy(len(seen) + 1, len(mixed.actions), mixed.initial, apply_t)
    full_map = np.full(len(mixed.observations), len(seen), dtype=np.int64)
    full_map[seen] = np.arange(len(seen))
    for cap in args.floor_caps:
        start = time.perf_counter()
        tests, initial, m_oa, m_oaq = linear_to_ppr(linear, max_core_tests=cap)
        model = _expand(tests, initial, m_oa, m_oaq, seen, full_map, mixed.observations, mixed.actions)
        size = len(json.dumps(model.to_json())) / 2**20
        exact = " (its rank: exact)" if len(tests) < cap else ""
        row(f"route floor as {len(tests)} core tests{exact}", scores(model),
            f"{size:.1f} MB, {time.perf_counter() - start:.1f} s")
        if len(tests) < cap:
            break
    return 0


if __name__ == "__main__":
    from wheelchair_ppr.parallel import one_blas_thread

    with one_blas_thread():  # as the command line runs: the same models on any machine
        raise SystemExit(main())
