import numpy as np
import pytest

from learning.episodes import EpisodeSet
from learning.floor import LearnerViewFilter
from learning.metrics import evaluate
from learning.reactive import ActionCounts
from sim.floor import segment_models
from sim.maps import load_route
from sim.rollout import pathfinding_protocol
from sim.teachers import RouteTeacher


@pytest.fixture(scope="module")
def floor_setup(world):
    route = load_route(world.map, world.map.path)
    return route, segment_models(world, route), pathfinding_protocol(10, 99, world, route)


def test_full_view_filter_is_the_teacher(world):
    """Where the learner sees the exact state, the learner-view controller is the teacher."""
    route = load_route(world.map, world.map.path)
    teacher = RouteTeacher(world, route.segments[0][2])
    x, y = route.segments[0][2][0]
    initial = np.zeros(world.n_states)
    initial[world.state_index(x, y, 0)] = 1
    filt = LearnerViewFilter([str(i) for i in range(world.n_states)], ["f", "l", "r"], world.transition_matrices,
                             teacher.policy, np.arange(world.n_states), initial)
    from sim.rollout import teacher_steps

    o, a, d, st = teacher_steps(world, teacher, np.arange(world.n_states), world.state_index(x, y, 0),
                                np.random.default_rng(0), 500, goal_cell=route.segments[0][2][-1])
    assert np.allclose(filt.predict_episode(np.stack([o, a], 1)), d, atol=1e-12)


def test_floor_per_segment(floor_setup, world):
    route, models, test = floor_setup
    names = test.data.meta["segments"]
    train = pathfinding_protocol(100, 5, world, route)
    for m in models:
        idx = [i for i, n in enumerate(names) if n == m.name]
        episodes = [test.data.episodes[i] for i in idx]
        truth = [test.distributions[i] for i in idx]
        preds = np.concatenate([m.filter.predict_episode(e) for e in episodes])
        assert np.all(preds >= 0) and np.allclose(preds.sum(1), 1)
        floor = evaluate(m.filter, episodes, truth)["rmsd"]
        if m.name == "E-F":
            assert floor < 1e-9  # teacher and learner see the same: the teacher itself is the floor
            continue
        assert 0.05 < floor < 0.3  # the learner never sees its heading
        sub = [train.data.episodes[i] for i, n in enumerate(train.data.meta["segments"]) if n == m.name]
        reactive = ActionCounts().fit(EpisodeSet(train.data.observations, train.data.actions, sub)).model_
        assert evaluate(reactive, episodes, truth)["rmsd"] > floor


def test_arrival_distributions_are_proper(floor_setup):
    _, models, _ = floor_setup
    for m in models:
        assert m.filter.initial.sum() == pytest.approx(1.0)
        assert np.all(m.filter.initial >= 0)


def test_mixture_with_all_weight_on_one_filter_is_that_filter(floor_setup):
    """The mixture's joint states are the filters' side by side: with the whole reset mass on one
    filter, it predicts what that filter predicts, step for step."""
    from learning.floor import mixture_filter

    _, models, test = floor_setup
    names = test.data.meta["segments"]
    for k in (1, 4):
        weights = np.zeros(len(models))
        weights[k] = 1.0
        mix = mixture_filter([m.filter for m in models], weights)
        for e in [e for e, n in zip(test.data.episodes, names) if n == models[k].name][:3]:
            assert np.allclose(mix.predict_episode(e), models[k].filter.predict_episode(e), atol=1e-12)


def test_mixture_refuses_mismatched_inputs(floor_setup):
    from learning.floor import mixture_filter

    _, models, _ = floor_setup
    with pytest.raises(ValueError, match="weight"):
        mixture_filter([m.filter for m in models], [0.5, 0.5])
    with pytest.raises(ValueError, match="weight"):
        mixture_filter([m.filter for m in models[:2]], [1.5, -0.5])


def test_the_route_floor_is_the_segment_floor_after_the_first_step(floor_setup):
    """Where the whole route's floor loses to a segment's own: at the first step alone. B, C
    and D start with one observation, and the teacher's first action there differs from
    segment to segment and is certain, so once it is taken the route floor's posterior is on
    the segment (docs/ppr.md, "Episodes told apart by their first step")."""
    from sim.floor import route_floor

    route, models, test = floor_setup
    whole = route_floor(models)
    names = test.data.meta["segments"]
    firsts = {}
    for m in models:
        eps = [e for e, n in zip(test.data.episodes, names) if n == m.name]
        firsts[m.name] = {(int(e[0, 0]), int(e[0, 1])) for e in eps}
        for e in eps:
            gap = np.abs(whole.predict_episode(e) - m.filter.predict_episode(e))
            assert gap[1:].max(initial=0.0) < 1e-9, m.name
            assert (gap[0].max() > 0.5) == (m.name in ("B-C", "C-D", "D-E")), m.name
    starts = [firsts[n] for n in ("B-C", "C-D", "D-E")]
    assert len({o for s in starts for o, _ in s}) == 1  # one first observation
    assert all(len(s) == 1 for s in starts) and len({a for s in starts for _, a in s}) == 3  # three first actions


@pytest.mark.slow  # 200 traversals through two filters: the statistical pin of a target's bound
def test_one_model_of_the_whole_route_cannot_reach_the_segment_floor(world):
    """Why issue 11's whole-route target (within 0.02 of the floor on A..E, in one model without
    --segment) cannot be met on B-C, C-D and D-E by any learner: a model of the whole route is not
    told which segment an episode is, and the starts of B, C and D look alike to the chair.

    Its floor (the segments' filters as one mixture: the posterior mean of the teacher's action
    distribution given the learner's history) differs from each segment's own floor from the first
    step of every traversal there, and is the same on A-B and E-F (starts no other looks like).
    The posterior mean minimises the expected squared error summed over the steps of the three
    segments, and that minimum is above what the target allows on them together,
    sum of steps x (floor + 0.02)^2: no learner meets the target on the three at once, in
    expectation. 40 fresh traversals (measured on three test seeds: 4 to 6% above the allowance;
    per segment the excess is +0.021 to +0.030 in RMSD, per traversal +0.025 to +0.038 with
    standard errors 0.0014 to 0.0025)."""
    from sim.floor import route_floor

    route = load_route(world.map, world.map.path)
    models = segment_models(world, route)
    whole = route_floor(models)
    test = pathfinding_protocol(40, 2101, world, route)
    names = test.data.meta["segments"]
    squared, allowed = 0.0, 0.0
    for m in models:
        pairs = [(e, t) for e, t, n in zip(test.data.episodes, test.distributions, names) if n == m.name]
        eps, truth = [p[0] for p in pairs], [p[1] for p in pairs]
        if m.name in ("A-B", "E-F"):
            gap = max(np.abs(whole.predict_episode(e) - m.filter.predict_episode(e)).max() for e in eps)
            assert gap < 1e-9, m.name
            continue
        assert all(np.abs(whole.predict_episode(e)[0] - m.filter.predict_episode(e)[0]).max() > 1e-3 for e in eps)
        route_score, own = evaluate(whole, eps, truth), evaluate(m.filter, eps, truth)
        assert route_score["rmsd"] > own["rmsd"] + 0.015, m.name
        squared += route_score["steps"] * route_score["rmsd"] ** 2
        allowed += own["steps"] * (own["rmsd"] + 0.02) ** 2
    assert squared > 1.02 * allowed, (squared, allowed)
