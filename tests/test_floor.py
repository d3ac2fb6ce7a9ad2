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
