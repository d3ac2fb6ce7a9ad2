"""Groups of episodes whose observations never meet (learning/ppr_components.py): found, learned
apart, and written as one block-diagonal PPR that runs each group's model exactly."""

from __future__ import annotations

import numpy as np
import pytest

from learning.episodes import EpisodeSet
from learning.ppr import PPRModel
from learning.ppr_components import block_diagonal, observation_groups
from learning.ppr_learn import PPRLearner
from sim.memory_teachers import FAMILY, sample


def _union(steps: int, seed: int):
    """flip (observations 0..2) and three-mode (its observations moved to 3..5) in one set."""
    parts = []
    for k, name in enumerate(("flip", "three-mode")):
        teacher = FAMILY[name]()
        parts.append(sample(teacher, steps, seed=seed + k, world=teacher.world()).data)
    moved = [np.column_stack([e[:, 0] + 3, e[:, 1]]) for e in parts[1].episodes]
    names = [f"a{i}" for i in range(3)] + [f"b{i}" for i in range(3)]
    return EpisodeSet(names, parts[0].actions, parts[0].episodes + moved), len(parts[0].episodes)


def test_groups_are_the_components_of_shared_observations():
    e = [np.array(x, dtype=np.int64).reshape(-1, 2) for x in
         ([[0, 0], [1, 1]], [[2, 0]], [[1, 0], [3, 2]], [[4, 1]], [], [[3, 0], [3, 1]])]
    data = EpisodeSet([f"o{i}" for i in range(6)], ["x", "y", "z"], e)
    assert observation_groups(data) == [[0, 2, 4, 5], [1], [3]]
    one = EpisodeSet(["o"], ["x"], [np.zeros((2, 2), np.int64), np.zeros((0, 2), np.int64)])
    assert observation_groups(one) == [[0, 1]]


def test_block_diagonal_ppr_runs_each_groups_model_exactly(tmp_path):
    data, n_first = _union(900, 3)
    groups = observation_groups(data)
    assert groups == [list(range(n_first)), list(range(n_first, len(data.episodes)))]
    learner = PPRLearner().fit(data)
    alone = learner.groups_  # each learned on its group alone (the learner is deterministic)
    assert learner.kept_ == "groups" and [a.n_steps_ for a in alone] == [data.subset(g).n_steps for g in groups]
    assert max(a.rank_ for a in alone) > 1 and learner.rank_ == 1 + sum(a.rank_ - 1 for a in alone)
    test, _ = _union(300, 99)
    for k, part in enumerate(observation_groups(test)):
        episodes = [test.episodes[i] for i in part]
        ours, theirs = learner.model_.predict_episodes(episodes), alone[k].model_.predict_episodes(episodes)
        for a, b in zip(ours, theirs):
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
    path = tmp_path / "m.json"
    learner.model_.save(path)
    back = PPRModel.load(path)
    np.testing.assert_allclose(back.predict_episodes(test.episodes[:5])[0],
                               learner.model_.predict_episodes(test.episodes[:5])[0], atol=1e-12)


def test_an_observation_no_group_shows_reads_the_largest_groups_block():
    data, n_first = _union(600, 5)
    vocab = EpisodeSet(data.observations + ["never"], data.actions, data.episodes)
    sets = [vocab.subset(g) for g in observation_groups(vocab)]
    # the blocks' rule does not depend on the learner: the counting one (a model of 2 core tests
    # and one of 1 here) in a third of the default's time
    models = [PPRLearner(merge=False, context=False, em=False).fit(d).model_ for d in sets]
    assert sorted(m.n_core_tests for m in models) == [1, 2]
    big = int(np.argmax([d.n_steps for d in sets]))
    combined = block_diagonal(models, sets)
    np.testing.assert_allclose(combined.predict(6), models[big].predict(6), atol=1e-12)
    probs = combined.predict_episodes([np.array([[6, 0], [0, 1], [6, 2], [4, 0]])])[0]
    assert np.isfinite(probs).all() and np.allclose(probs.sum(axis=1), 1.0)


@pytest.mark.parametrize("kwargs", [pytest.param({"groups": False}, marks=pytest.mark.heavy), {"epsilon": 0.9}])
def test_one_model_without_groups_and_for_algorithm_1(kwargs):
    """``groups=False``, and the paper's Algorithm 1 (a fixed epsilon) as is, learn one PPR of
    all the episodes."""
    data, _ = _union(600, 7)
    learner = PPRLearner(**kwargs).fit(data)
    assert learner.groups_ is None and learner.kept_ != "groups"



def test_the_groups_share_one_context_budget_by_their_steps():
    """The model of all the groups keeps to one context budget: the smaller group's learner gets
    the share of it its steps are, the larger what the smaller did not use, and a context PPR is
    cut to its share (three traversals of the whole route: A..E keep the context controller, cut
    here to 16 core tests; E -> F's model takes less than its share)."""
    from learning.errors import UserInputError
    from learning.ppr_select import context_core_tests, context_parameters
    from sim.rollout import pathfinding_protocol

    data = pathfinding_protocol(3, seed=0).data
    # on three traversals the cut controller's score on the fifth is not monotone in its core
    # tests (kept cut at 16 and 24, not at 17 or 19): a budget where it is kept, so the cut is seen
    learner = PPRLearner(max_context_parameters=17_000).fit(data)
    parts = [data.subset(g) for g in observation_groups(data)]
    shares = [g.max_context_parameters for g in learner.groups_]
    used = [min(b, context_parameters(d, g.rank_)) for b, d, g in zip(shares, parts, learner.groups_)]
    assert len(parts) == 2
    small, large = sorted(range(2), key=lambda k: parts[k].n_steps)
    assert shares[small] == 17_000 * parts[small].n_steps // data.n_steps
    assert used[small] < shares[small]  # so the larger group gets more than its steps' share
    assert shares[large] == 17_000 - used[small]
    assert sum(used) <= 17_000
    kept = [(g, d) for g, d in zip(learner.groups_, parts) if g.kept_ == "context"]
    assert kept
    for g, d in kept:
        assert g.rank_ == context_core_tests(d, g.max_context_parameters)  # the cut binds
        assert (len(np.unique(d.steps()[:, 0])) + 1) * len(d.actions) * g.rank_ ** 2 <= g.max_context_parameters
    assert PPRLearner().fit(data).rank_ > learner.rank_  # the default's budget cuts less
    with pytest.raises(UserInputError, match="max_context_parameters"):
        PPRLearner(max_context_parameters=0).fit(data)
