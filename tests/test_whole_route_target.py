"""Issue 11's target for one model of the whole pathfinding route (no segment named), on four
training sets. Its own module (not tests/test_pathfinding_targets.py): `make test` keeps a
module's costly fixtures on one worker, and the two modules' fixtures can then run side by side."""

import numpy as np
import pytest

from learning.metrics import evaluate
from learning.ppr_learn import PPRLearner
from sim.rollout import pathfinding_protocol
from wheelchair_ppr.experiments.common import default_world
from wheelchair_ppr.experiments.pathfinding import segment_test

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def whole_route():
    """The default learner on the whole route (one model, no segment named), 40 repetitions,
    training seeds 101 to 104, each scored on 20 fresh traversals against the route floor (the
    best any model of the whole route can do: sim.floor.route_floor)."""
    import json

    from sim.floor import route_floor, segment_models
    from sim.maps import load_route

    world = default_world()
    route = load_route(world.map, world.map.path)
    floor = route_floor(segment_models(world, route))
    gaps, sizes = {}, []
    for seed in (101, 102, 103, 104):
        train = pathfinding_protocol(40, seed, world, route)
        test = pathfinding_protocol(20, seed + 1000, world, route)
        model = PPRLearner().fit(train.data).model_
        sizes.append(len(json.dumps(model.to_json())))
        for name in route.names():
            episodes, truth = segment_test(test, name)
            gaps.setdefault(name, []).append(evaluate(model, episodes, truth)["rmsd"]
                                             - evaluate(floor, episodes, truth)["rmsd"])
    return {k: float(np.mean(v)) for k, v in gaps.items()}, sizes


def test_one_model_of_the_whole_route_at_40_repetitions(whole_route):
    """Issue 11's target in one model of the whole route at 40 repetitions, as means over four
    training sets: within 0.02 of the route floor on each of A..E, E -> F at most 0.05 above it,
    and model files of at most 20 MB. Measured: 0.002, 0.013, -0.001, 0.014 and E -> F 0.033, files
    12.3 to 16.0 MB (with the first-step split, 2026-12-24; 0.006, 0.017, 0.012, 0.014 before it;
    with the context budget of 250,000 D-E was 0.032: docs/ppr.md, "The context budget")."""
    gaps, sizes = whole_route
    for name in ("A-B", "B-C", "C-D", "D-E"):
        assert gaps[name] <= 0.02, (name, gaps)
    assert gaps["E-F"] <= 0.05, gaps
    assert max(sizes) <= 20 * 2**20
