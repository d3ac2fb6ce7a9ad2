"""Issue 11's target for one model of the whole pathfinding route (no segment named), at 20 and
40 repetitions. Its own module (not tests/test_pathfinding_targets.py): `make test` keeps a
module's costly fixtures on one worker, and the two modules' fixtures can then run side by side;
the two fixtures here are each computed only where a test asks for it."""

import json

import numpy as np
import pytest

from learning.metrics import evaluate
from learning.ppr_learn import PPRLearner
from sim.rollout import pathfinding_protocol
from wheelchair_ppr.experiments.common import default_world
from wheelchair_ppr.experiments.pathfinding import segment_test

pytestmark = pytest.mark.slow


def _gaps_above_the_route_floor(repetitions: int, seeds) -> tuple[dict[str, float], list[int]]:
    """The default learner on the whole route (one model, no segment named) for each training
    seed, each scored on 20 fresh traversals (seed + 1000) against the route floor (the best any
    model of the whole route can do: sim.floor.route_floor): the mean gaps per segment, and the
    model files' sizes in bytes. What `scripts/bench_pathfinding_route.py --tests 20
    --only-default` prints per seed."""
    from sim.floor import route_floor, segment_models
    from sim.maps import load_route

    world = default_world()
    route = load_route(world.map, world.map.path)
    floor = route_floor(segment_models(world, route))
    gaps, sizes = {}, []
    for seed in seeds:
        train = pathfinding_protocol(repetitions, seed, world, route)
        test = pathfinding_protocol(20, seed + 1000, world, route)
        model = PPRLearner().fit(train.data).model_
        sizes.append(len(json.dumps(model.to_json())))
        for name in route.names():
            episodes, truth = segment_test(test, name)
            gaps.setdefault(name, []).append(evaluate(model, episodes, truth)["rmsd"]
                                             - evaluate(floor, episodes, truth)["rmsd"])
    return {k: float(np.mean(v)) for k, v in gaps.items()}, sizes


@pytest.fixture(scope="module")
def at_40_repetitions():
    """Training seeds 101 to 104."""
    return _gaps_above_the_route_floor(40, (101, 102, 103, 104))


@pytest.fixture(scope="module")
def at_20_repetitions():
    """Training seeds 101 to 120: at 20 repetitions a segment's gap varies by about 0.008 (D-E)
    to 0.02 (E -> F) from one training set to the next, so four would not tell the target."""
    return _gaps_above_the_route_floor(20, range(101, 121))


def _assert_the_target(gaps: dict[str, float], sizes: list[int]) -> None:
    for name in ("A-B", "B-C", "C-D", "D-E"):
        assert gaps[name] <= 0.02, (name, gaps)
    assert gaps["E-F"] <= 0.05, gaps
    assert max(sizes) <= 20 * 2**20


def test_one_model_of_the_whole_route_at_40_repetitions(at_40_repetitions):
    """Issue 11's target in one model of the whole route at 40 repetitions, as means over four
    training sets: within 0.02 of the route floor on each of A..E, E -> F at most 0.05 above it,
    and model files of at most 20 MB. Measured: +0.002, +0.011, -0.002, +0.009 and E -> F 0.033,
    files 10.3 to 13.1 MB packed (the context budget of 1,500,000, 2026-12-24; +0.002, +0.013,
    -0.001, +0.014 and 0.033 at the budget of 500,000; at 250,000 D-E was +0.032: docs/ppr.md,
    "The context budget")."""
    _assert_the_target(*at_40_repetitions)


def test_one_model_of_the_whole_route_at_20_repetitions(at_20_repetitions):
    """The same target at 20 repetitions, as means over twenty training sets. Measured: +0.005,
    +0.014, +0.002, +0.017 and E -> F 0.038, files 6.5 to 10.6 MB (2026-12-24). The tolerance is
    the target itself: the standard errors of the means over the twenty sets are 0.0012 to 0.0017
    on A..E and 0.004 on E -> F, and the nearest, D-E, is 0.0026 under 0.02; at the budget of
    500,000 D-E was +0.0225 (docs/ppr.md, "Packed files and a larger context budget")."""
    _assert_the_target(*at_20_repetitions)
