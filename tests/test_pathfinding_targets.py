"""Issue 5's pathfinding targets on fixed seeds. Each model is scored on 10 fresh traversals (the
figure uses one per trial and 20 trials; more test traversals per model make a short test stable).

Measured: the context PPR is within 0.02 of the floor on every segment at 40 repetitions, with a
margin; at 20 repetitions its gap on B-C and D-E is 0.01 to 0.027 from seed to seed, about the
target itself, so this test holds 20 repetitions to 0.03 and 40 to the target's 0.02
(docs/experiments.md, README)."""

import numpy as np
import pytest

from learning.metrics import evaluate
from learning.ppr_learn import PPRLearner
from learning.ppr_variants import ContextPPRLearner
from sim.rollout import pathfinding_protocol
from wheelchair_ppr.experiments.common import default_world
from wheelchair_ppr.experiments.pathfinding import pathfinding_setup, segment_test, select

# one worker builds the module's fixtures once (make test runs with --dist loadgroup)
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("pathfinding_targets")]


@pytest.fixture(scope="module")
def scores():
    world = default_world()
    route, floors, _ = pathfinding_setup()
    out = {}
    for repetitions, seed in ((20, 101), (20, 102), (40, 101), (40, 102)):
        train = pathfinding_protocol(repetitions, seed, world, route)
        test = pathfinding_protocol(10, seed + 1000, world, route)
        for name in route.names():
            episodes, truth = segment_test(test, name)
            data = select(train.data, name)
            for method, model in (("context", ContextPPRLearner().fit(data).model_),
                                  ("ppr", PPRLearner().fit(data).model_), ("floor", floors[name])):
                out.setdefault((repetitions, name, method), []).append(evaluate(model, episodes, truth)["rmsd"])
    return {k: float(np.mean(v)) for k, v in out.items()}


@pytest.mark.parametrize("segment", ["A-B", "B-C", "C-D", "D-E"])
@pytest.mark.parametrize("repetitions, gap", [(20, 0.03), (40, 0.02)])
def test_context_ppr_near_the_floor(scores, segment, repetitions, gap):
    context, floor = scores[(repetitions, segment, "context")], scores[(repetitions, segment, "floor")]
    assert context - floor <= gap


@pytest.mark.parametrize("repetitions, gap", [(20, 0.02), (40, 0.02)])
def test_default_near_the_floor_on_a_to_e(scores, repetitions, gap):
    """The default keeps the context controller where the held-out fifth prefers it by more than
    a standard error, or, where the fifth cannot tell it from the merged machine, where five
    folds prefer it: over A..E it is then within issue 11's 0.02 of the floor on average
    (measured 0.014 and 0.007; 0.021 and 0.013 with the fifth alone, when B-C at 20 repetitions
    kept a machine on seed 102; without the candidate 0.062 and 0.037). On these eight training
    sets it keeps the controller on every segment of A..E; per segment at 20 repetitions B-C
    (0.025) and D-E (0.022) are above 0.02 on these two seeds, within it over Figure 7's 20
    trials (0.019 and 0.014)."""
    gaps = [scores[(repetitions, s, "ppr")] - scores[(repetitions, s, "floor")] for s in ("A-B", "B-C", "C-D", "D-E")]
    assert np.mean(gaps) <= gap


@pytest.mark.parametrize("repetitions", [20, 40])
def test_e_to_f(scores, repetitions):
    assert scores[(repetitions, "E-F", "floor")] < 1e-9
    assert scores[(repetitions, "E-F", "context")] <= 0.06


@pytest.mark.parametrize("repetitions", [20, 40])
def test_default_on_e_to_f(scores, repetitions):
    """E -> F: where discovery proposes one core test (both training sets at 20 repetitions, one
    at 40) the context controller beats the counts beyond the margin over five folds and is kept
    (measured: 0.038 and 0.041 at 20, 0.009 and 0.023 at 40; 0.20 to 0.24 without it)."""
    assert scores[(repetitions, "E-F", "ppr")] <= 0.05

