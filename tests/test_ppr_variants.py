"""The PPR learned through a finite-memory controller (learning/ppr_variants.py)."""

from __future__ import annotations

import numpy as np
import pytest

from learning.episodes import EpisodeSet
from learning.fsc import FSCModel
from learning.ppr import PPRModel
from learning.ppr_variants import MEMORIES, ContextPPRLearner, fsc_to_ppr, modes_to_ppr


def random_fsc(rng, k=3, n_obs=4, n_act=3) -> FSCModel:
    initial = rng.dirichlet(np.ones(k), size=n_obs)
    psi = rng.dirichlet(np.ones(n_act), size=k)
    eta = rng.dirichlet(np.ones(k), size=(k, n_act, n_obs))
    return FSCModel([f"o{i}" for i in range(n_obs)], [f"a{i}" for i in range(n_act)], initial, psi, eta)


def sample_episodes(model, rng, n=30, length=12, n_obs=4):
    """Episodes of ``model`` on uniformly random observations (the world does not matter)."""
    out = []
    for _ in range(n):
        model.reset()
        steps = []
        for _ in range(length):
            o = int(rng.integers(n_obs))
            a = model.sample(o, rng)
            model.update(o, a)
            steps.append((o, a))
        out.append(np.array(steps))
    return out


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_fsc_to_ppr_predicts_what_the_controller_predicts(seed):
    rng = np.random.default_rng(seed)
    fsc = random_fsc(rng)
    ppr = fsc_to_ppr(fsc)
    assert isinstance(ppr, PPRModel)
    assert ppr.n_core_tests <= 1 + fsc.n_states * fsc.n_actions
    for episode in sample_episodes(fsc, rng):
        assert np.abs(ppr.predict_episode(episode) - fsc.predict_episode(episode)).max() < 1e-9


def test_fsc_to_ppr_of_a_reactive_controller_has_one_core_test():
    rng = np.random.default_rng(3)
    n_obs, n_act = 4, 3
    table = rng.dirichlet(np.ones(n_act), size=n_obs)
    eta = np.zeros((n_obs, n_act, n_obs, n_obs))
    eta[:, :, np.arange(n_obs), np.arange(n_obs)] = 1.0
    fsc = FSCModel(list("abcd"), list("xyz"), np.eye(n_obs), table, eta)
    ppr = fsc_to_ppr(fsc)
    assert ppr.n_core_tests == 1
    np.testing.assert_allclose(ppr.m_oa[:, :, 0], table, atol=1e-12)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_modes_to_ppr_predicts_what_the_mode_controller_predicts(seed):
    """The PPR written from the mode controller's K modes (``modes_to_ppr``) predicts what the
    same controller laid out as an FSC predicts (``ModeControllerEM.layout``, ``fsc_to_ppr``),
    with as many core tests, on the observations it was given (ids 1, 3 and 4 of a vocabulary of
    6); the other ids get zero parameters, the counting model's unseen observation."""
    from learning.baum_welch import ModeControllerEM

    rng = np.random.default_rng(seed)
    k, n_seen, n_act = 3, 3, 2
    b0 = rng.dirichlet(np.ones(k))
    pi = rng.dirichlet(np.ones(n_act), size=(k, n_seen))
    T = rng.dirichlet(np.ones(k), size=(k, n_seen, n_act))
    names = [f"o{i}" for i in range(n_seen)]
    fsc = FSCModel(names, ["x", "y"], *ModeControllerEM.layout(b0, pi.reshape(k * n_seen, n_act), T))
    ids = np.array([1, 3, 4])
    ppr = modes_to_ppr(b0, pi, T, [f"v{i}" for i in range(6)], ["x", "y"], ids)
    assert ppr.n_core_tests == fsc_to_ppr(fsc).n_core_tests
    assert all(o in ids for t in ppr.core_tests for o, _ in t)
    assert not ppr.m_oaq[[0, 2, 5]].any()
    for episode in sample_episodes(fsc, rng, n_obs=n_seen):
        mapped = np.column_stack([ids[episode[:, 0]], episode[:, 1]])
        assert np.abs(ppr.predict_episode(mapped) - fsc.predict_episode(episode)).max() < 1e-9


def test_the_ppr_is_saved_and_read_back(tmp_path):
    rng = np.random.default_rng(4)
    fsc = random_fsc(rng)
    data = EpisodeSet(fsc.observations, fsc.actions, sample_episodes(fsc, rng, n=40))
    model = ContextPPRLearner().fit(data).model_
    model.save(tmp_path / "m.json")
    back = PPRModel.load(tmp_path / "m.json")
    e = data.episodes[0]
    np.testing.assert_array_equal(back.predict_episode(e), model.predict_episode(e))


@pytest.mark.parametrize("memory", MEMORIES)
def test_context_learner_ppr_equals_its_controller(memory):
    rng = np.random.default_rng(5)
    fsc = random_fsc(rng)
    data = EpisodeSet(fsc.observations, fsc.actions, sample_episodes(fsc, rng, n=40))
    learner = ContextPPRLearner(orders=(1, 2), memories=(memory,))
    assert learner.fit(data) is learner
    assert learner.memory_ == memory
    _, mapping, _ = data.compact_observations()
    for episode in sample_episodes(fsc, rng, n=10):
        compact = np.column_stack([mapping[episode[:, 0]], episode[:, 1]])
        want = learner.controller_.predict_episode(compact)
        assert np.abs(learner.model_.predict_episode(episode) - want).max() < 1e-9


@pytest.mark.parametrize("memory", MEMORIES)
def test_controller_scores_a_prefix_tree_as_its_ppr_does(memory):
    """What the default learner's context candidate relies on: the controller's score of each
    held-out step equals that of its exact PPR (eq. 5 along eq. 4), unseen observations
    included."""
    from learning.counting import PrefixTree
    from learning.ppr_select import held_out_scores

    rng = np.random.default_rng(8)
    fsc = random_fsc(rng, n_obs=5)
    data = EpisodeSet(fsc.observations, fsc.actions, [e[e[:, 0] != 4] for e in sample_episodes(fsc, rng, n=40, n_obs=5)])
    learner = ContextPPRLearner(orders=(1, 2), memories=(memory,)).fit(data)
    held = PrefixTree.from_episodes(EpisodeSet(fsc.observations, fsc.actions, sample_episodes(fsc, rng, n=15, n_obs=5)))
    assert 4 in held.obs  # an observation the learner never saw
    got = learner.controller_.node_scores(held, learner.mapping_)
    want = held_out_scores(held, learner.model_.initial, learner.model_.m_oa, learner.model_.m_oaq)
    np.testing.assert_allclose(got, want, atol=1e-9)


@pytest.mark.parametrize("observations_only", [False, True])
def test_each_fold_counted_once_gives_the_counts_of_the_others(observations_only):
    """One table over every fold: the total minus a fold's own counts is what counting the other
    folds alone gives, context for context (repeated episodes counted by their copies)."""
    from learning.ppr_variants import ContextTable, _distinct

    rng = np.random.default_rng(9)
    fsc = random_fsc(rng)
    folds = [sample_episodes(fsc, rng, n=6) for _ in range(4)]
    folds[2] += folds[0][:2]  # the same episodes in two folds
    distinct, _, copies = _distinct(folds)
    table = ContextTable(distinct, 5, 3, 3, observations_only)
    rest = table.as_dict(table.counts(copies.sum(axis=1)) - table.counts(copies[:, 1]))
    alone_distinct, _, alone_copies = _distinct([folds[0] + folds[2] + folds[3]])
    alone = ContextTable(alone_distinct, 5, 3, 3, observations_only)
    want = alone.as_dict(alone.counts(alone_copies[:, 0]))
    assert rest.keys() == want.keys()
    assert all(np.array_equal(rest[c], want[c]) for c in want)
    # a context of j steps after step i is the j steps before it (their observations alone with
    # observations_only); the reset point's own below
    e = distinct[0]
    codes = (e[:, 0] if observations_only else e[:, 0] * 3 + e[:, 1]).tolist()
    i = min(3, len(e) - 1)
    assert [table.keys[g] for g in table.plain[i, : i + 1]] == [(False, tuple(codes[i - j: i])) for j in range(i + 1)]
    assert table.keys[table.start[i]] == (True, tuple(codes[:i]))


def test_context_learner_recovers_a_reactive_policy():
    """A reactive teacher: the held-out likelihood picks no memory, and the PPR is the table."""
    rng = np.random.default_rng(6)
    table = np.array([[0.8, 0.1, 0.1], [0.1, 0.45, 0.45], [0.0, 0.5, 0.5]])
    episodes = []
    for _ in range(2000):
        o = rng.integers(3, size=3)
        a = [int(rng.choice(3, p=table[x])) for x in o]
        episodes.append(np.column_stack([o, a]))
    data = EpisodeSet(["clear", "near", "ahead"], ["f", "l", "r"], episodes)
    learner = ContextPPRLearner().fit(data)
    assert learner.order_ == 0
    assert learner.rank_ <= 2  # the start context may differ by its smoothing only
    # after the first step (the first step has a context of its own, with a third of the data)
    got = np.array([learner.model_.predict_episode(np.array([[0, 0], [o, 0]]))[1] for o in range(3)])
    np.testing.assert_allclose(got, table, atol=0.03)


def repeating_teacher(seed: int, observations: list[str]) -> EpisodeSet:
    """300 episodes of 6 steps of a teacher that repeats its previous action (probability 0.9)
    whatever it perceives, the observations drawn uniformly from ``observations``."""
    rng = np.random.default_rng(seed)
    episodes = []
    for _ in range(300):
        a = [int(rng.integers(3))]
        for _ in range(5):
            a.append(a[-1] if rng.random() < 0.9 else int(rng.integers(3)))
        episodes.append(np.column_stack([rng.integers(len(observations), size=6), a]))
    return EpisodeSet(observations, ["a", "b", "c"], episodes)


def test_context_learner_learns_memory():
    """A teacher that repeats its previous action: one step of memory is needed and found."""
    data = repeating_teacher(7, ["o"])
    learner = ContextPPRLearner().fit(data)
    assert learner.order_ >= 1
    assert learner.rank_ >= 2
    p = learner.model_.predict_episode(np.array([[0, 1], [0, 1]]))
    assert p[1, 1] > 0.85


def window_teacher_data(seed: int, back: int, n_episodes: int, sample_seed: int, length: int = 8):
    """Episodes of a teacher whose action depends on the observation it perceived ``back`` steps
    before and on the one it perceives now (a policy drawn with ``seed``; 2 observations drawn
    with a probability that depends on the last action, so the world answers the teacher),
    sampled with ``sample_seed``, and the teacher's own distribution at each step."""
    rng = np.random.default_rng(seed)
    pi = rng.dirichlet(np.ones(3) * 0.7, size=(2, 2))  # (observation back steps ago, now)
    p_obs1 = rng.uniform(0.2, 0.8, size=3)  # Pr(o = 1 | the last action)
    rng = np.random.default_rng(sample_seed)
    episodes, truth = [], []
    for _ in range(n_episodes):
        seen, steps, dists = [0] * back, [], []
        a = 0
        for _ in range(length):
            o = int(rng.random() < p_obs1[a])
            p = pi[seen[-back], o]
            a = int(rng.choice(3, p=p))
            seen.append(o)
            steps.append((o, a))
            dists.append(p)
        episodes.append(np.array(steps))
        truth.append(np.array(dists))
    return EpisodeSet(["o0", "o1"], ["f", "l", "r"], episodes), truth


@pytest.mark.parametrize("seed,back", [(0, 2), (1, 3), (2, 3), pytest.param(3, 4, marks=pytest.mark.heavy)])
def test_a_teacher_that_remembers_what_it_perceived_is_learned_with_observations_alone(seed, back):
    """Where the teacher's memory is the observations of the last few steps, contexts of the
    observations alone are its memory, of |O|^k contexts where (o, a) steps need (|O||A|)^k:
    the cross-validation keeps them, with the teacher's depth, and they predict better than the
    contexts of whole steps learned on the same episodes."""
    data, _ = window_teacher_data(seed, back, 400, sample_seed=1)
    test, truth = window_teacher_data(seed, back, 300, sample_seed=2)
    both = ContextPPRLearner().fit(data)
    steps = ContextPPRLearner(memories=("steps",)).fit(data)
    assert both.memory_ == "observations" and both.order_ >= back
    # the teacher's distributions against the PPR's predictions (eq. 5 along eq. 4)
    def rmsd(model):
        return np.sqrt(np.mean([(model.predict_episode(e) - d) ** 2 for e, d in zip(test.episodes, truth)]))
    assert rmsd(both.model_) < 0.7 * rmsd(steps.model_)


def test_a_teacher_that_remembers_its_own_action_keeps_contexts_of_whole_steps():
    """The other side: a teacher that repeats its last action (the observation tells nothing)
    needs the action in its context, and the cross-validation does not drop it."""
    learner = ContextPPRLearner().fit(repeating_teacher(11, ["o0", "o1"]))
    assert learner.memory_ == "steps" and learner.order_ >= 1


def test_unseen_observations_predict_uniform_and_parameters_are_stored():
    data = EpisodeSet(["a", "b", "c"], ["x", "y"], [np.array([[0, 0], [1, 1], [0, 0]])] * 3)
    learner = ContextPPRLearner(orders=(0, 1), smoothings=(0.5,), folds=3)
    assert learner.orders == (0, 1) and learner.smoothings == (0.5,) and learner.folds == 3
    model = learner.fit(data).model_
    np.testing.assert_allclose(model.predict_episode(np.array([[2, 0]]))[0], [0.5, 0.5])
    with pytest.raises(ValueError):
        ContextPPRLearner(folds=1).fit(data)
    with pytest.raises(ValueError, match="memories"):
        ContextPPRLearner(memories=("actions",)).fit(data)
    with pytest.raises(ValueError):
        ContextPPRLearner().fit(EpisodeSet(["a"], ["x"], []))


def task_teacher_data(seed: int, n_episodes: int = 80, length: int = 30, told: bool = True):
    """Episodes of a teacher that draws a task (0 or 1) at each reset and shows it by its first
    action, at observation 3, which only the reset point shows; then observations 0 and 1
    (probability 0.45 each) and 2 (0.1). At 0 and 1 it acts o (probability 0.9, else one of the
    other two), at 2 its task's action (2 for task 0, 0 for task 1, probability 0.9) where
    ``told``, else 2 whatever its task. With each step's true distribution."""
    rng = np.random.default_rng(seed)
    episodes, truth = [], []
    for _ in range(n_episodes):
        task = int(rng.integers(2))
        steps, dists = [(3, task)], [np.eye(3)[task] * 0.5 + np.array([0.25, 0.25, 0.0])]
        for _ in range(length - 1):
            o = int(rng.choice(3, p=[0.45, 0.45, 0.1]))
            want = o if o < 2 else (2 if task == 0 or not told else 0)
            p = np.full(3, 0.05)
            p[want] = 0.9
            steps.append((o, int(rng.choice(3, p=p))))
            dists.append(p)
        episodes.append(np.array(steps))
        truth.append(np.array(dists))
    return EpisodeSet(["left", "right", "door", "dock"], ["a", "b", "c"], episodes), truth


def test_a_task_the_first_step_shows_gets_a_controller_of_its_own():
    """Contexts of a few steps forget the task the first action showed; the first-step split
    keeps it (a controller per first step), the folds prefer it, and its PPR is still exact."""
    from learning.metrics import evaluate

    data, _ = task_teacher_data(0)
    test, truth = task_teacher_data(100)
    split = ContextPPRLearner().fit(data)
    one = ContextPPRLearner(first_steps=False).fit(data)
    assert split.first_step_classes_ == [3 * 3 + 0, 3 * 3 + 1]  # (dock, a) and (dock, b)
    gain, var = split.first_step_gain_
    assert gain > np.sqrt(var)
    assert one.first_step_classes_ == [] and one.first_step_gain_ is None
    rmsd_split = evaluate(split.model_, test.episodes, truth)["rmsd"]
    rmsd_one = evaluate(one.model_, test.episodes, truth)["rmsd"]
    assert rmsd_split < 0.6 * rmsd_one, (rmsd_split, rmsd_one)
    mapping = split.mapping_
    for episode in test.episodes[:10]:
        compact = np.column_stack([mapping[episode[:, 0]], episode[:, 1]])
        want = split.controller_.predict_episode(compact)
        assert np.abs(split.model_.predict_episode(episode) - want).max() < 1e-8
        # the first step is predicted as by the one controller of all the episodes
        np.testing.assert_allclose(want[0], one.controller_.predict_episode(compact)[0], atol=1e-12)
    assert split.visits_.sum() == data.n_steps


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_a_first_step_that_tells_nothing_keeps_one_controller(seed):
    """The same first steps, but the task never changes what the teacher does: the folds find
    no gain beyond one standard error, and one controller is kept."""
    data, _ = task_teacher_data(seed, told=False)
    learner = ContextPPRLearner().fit(data)
    assert learner.first_step_gain_ is not None  # two first steps began enough episodes
    assert learner.first_step_classes_ == []
    gain, var = learner.first_step_gain_
    assert not gain > np.sqrt(var)


def test_a_weighted_conversion_that_is_not_cut_is_exact():
    """The visit weights of a cut conversion change which tests are kept, not what an exact
    conversion predicts: with a cap at or above the rank the weighted PPR equals the controller."""
    from learning.ppr_variants import LinearPolicy, _expand, linear_to_ppr

    rng = np.random.default_rng(11)
    fsc = random_fsc(rng)
    data = EpisodeSet(fsc.observations, fsc.actions, sample_episodes(fsc, rng, n=40))
    learner = ContextPPRLearner(orders=(1, 2), first_steps=False).fit(data)
    lin = learner.controller_.to_linear()
    w = learner.visits_ + 1.0
    weighted = LinearPolicy(lin.n_obs, lin.n_act, lin.x0, lin.apply_t, scale=np.sqrt(w / w.min()))
    model = _expand(*linear_to_ppr(weighted, learner.tol, learner.rank_ + 5), learner.used_, learner.mapping_,
                    data.observations, data.actions)
    assert model.n_core_tests == learner.rank_
    for episode in sample_episodes(fsc, rng, n=10):
        assert np.abs(model.predict_episode(episode) - learner.model_.predict_episode(episode)).max() < 1e-8
    with pytest.raises(ValueError, match="basis or a scale"):
        LinearPolicy(lin.n_obs, lin.n_act, lin.x0, lin.apply_t, np.eye(len(w)), scale=w)


def test_the_route_segments_get_a_controller_per_first_step(world):
    """One model of the whole route: the A..E group's controller splits by the four first steps
    (each segment's certain first action, at B, C and D from one observation) and predicts
    fresh traversals better than the one controller whose six steps forget the segment (means
    over A..E and two training seeds: -0.006 measured; docs/ppr.md, "Episodes told apart by
    their first step")."""
    from learning.metrics import rmsd_of
    from learning.ppr_components import observation_groups
    from sim.maps import load_route
    from sim.rollout import pathfinding_protocol
    from wheelchair_ppr.experiments.pathfinding import segment_test

    route = load_route(world.map, world.map.path)
    gains = []
    for seed in (102, 104):
        train = pathfinding_protocol(20, seed, world, route)
        test = pathfinding_protocol(20, seed + 1000, world, route)
        group = max((train.data.subset(g) for g in observation_groups(train.data)), key=lambda d: d.n_steps)
        split = ContextPPRLearner().fit_controller(group)
        one = ContextPPRLearner(first_steps=False).fit_controller(group)
        assert len(split.first_step_classes_) == 4
        assert split.n_states_ < one.n_states_ / 2
        for name in route.names()[:-1]:
            episodes, truth = segment_test(test, name)
            truth = np.concatenate(truth)
            rmsd = [rmsd_of(np.concatenate([ctl.controller_.predict_episode(
                np.column_stack([ctl.mapping_[e[:, 0]], e[:, 1]])) for e in episodes]), truth) for ctl in (split, one)]
            gains.append(rmsd[0] - rmsd[1])
    assert np.mean(gains) < -0.002, gains
