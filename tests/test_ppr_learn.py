"""The PPR learner: counting, the estimator, exact recovery, consistency, reactive data, robustness."""

from __future__ import annotations

import itertools
from collections import Counter

import numpy as np
import pytest

from learning.counting import PrefixTree
from learning.episodes import EpisodeSet
from learning.ppr_learn import PPRLearner
from learning.ppr_select import em_controller
from learning.tree_filter import filter_states

METHODS = ["gauss-jordan", "svd"]
#: The methods in the edit-test loop: the default's in make test-fast, svd's (3 to 6 s a test)
#: in make test only, where every method runs.
FAST_LOOP_METHODS = [m if m == "gauss-jordan" else pytest.param(m, marks=pytest.mark.slow) for m in METHODS]


# -- a small world and teachers with memory, written here so the tests know their truth ---------


class MealyTeacher:
    """A controller with hidden state s: it perceives o, acts a ~ pi[s, o], moves to s' ~ T[s, o, a].

    Its exact Pr(a | h, o) is the belief over s after h (a Bayes filter, no world needed: the
    world's probabilities cancel) times pi. The rank of its policy matrix is at most its number
    of states.
    """

    def __init__(self, pi, T, b0) -> None:
        self.pi = np.asarray(pi, dtype=float)  # (K, O, A)
        self.T = np.asarray(T, dtype=float)  # (K, O, A, K)
        self.b0 = np.asarray(b0, dtype=float)

    @property
    def n_states(self) -> int:
        return len(self.b0)

    def belief(self, history) -> np.ndarray:
        b = self.b0.copy()
        for o, a in history:
            b = (b * self.pi[:, o, a]) @ self.T[:, o, a, :]
            b /= b.sum()
        return b

    def action_probs(self, history) -> np.ndarray:
        return np.einsum("s,soa->oa", self.belief(history), self.pi)


def persistence_teacher() -> MealyTeacher:
    """Remembers its last turn and keeps turning that way: observations open/wall, actions
    forward/left/right, state = side of the last turn (deterministic given the history)."""
    pi = np.zeros((2, 2, 3))
    pi[0, 0] = [0.7, 0.25, 0.05]
    pi[1, 0] = [0.7, 0.05, 0.25]
    pi[0, 1] = [0.0, 0.8, 0.2]
    pi[1, 1] = [0.0, 0.2, 0.8]
    T = np.zeros((2, 2, 3, 2))
    for s, o in itertools.product(range(2), range(2)):
        T[s, o, 0, s] = 1.0
        T[s, o, 1, 0] = 1.0
        T[s, o, 2, 1] = 1.0
    return MealyTeacher(pi, T, [1.0, 0.0])


def random_teacher(seed: int, n_states: int, n_obs: int, n_act: int) -> MealyTeacher:
    rng = np.random.default_rng(seed)
    return MealyTeacher(
        rng.dirichlet(np.ones(n_act), size=(n_states, n_obs)),
        rng.dirichlet(np.ones(n_states), size=(n_states, n_obs, n_act)),
        rng.dirichlet(np.ones(n_states)),
    )


def sample_stream(teacher: MealyTeacher, steps: int, episode_length: int, seed: int):
    """Episodes cut every ``episode_length`` steps from one stream of a small world whose next
    observation depends on the action (so the counts are biased and the estimator must correct
    it). The teacher restarts at each cut, so Pr(a | h) there is its true distribution."""
    rng = np.random.default_rng(seed)
    u = rng.random((steps, 4))
    n_act = teacher.pi.shape[2]
    cum_pi = np.cumsum(teacher.pi, axis=2)
    cum_T = np.cumsum(teacher.T, axis=3)
    cum_b0 = np.cumsum(teacher.b0)
    obs = np.empty(steps, np.int64)
    act = np.empty(steps, np.int64)
    dist = np.empty((steps, n_act))
    o = 0
    s = 0
    for i in range(steps):
        if i % episode_length == 0:
            s = int(np.searchsorted(cum_b0, u[i, 2] * cum_b0[-1]))
        a = min(int(np.searchsorted(cum_pi[s, o], u[i, 0] * cum_pi[s, o, -1])), n_act - 1)
        obs[i], act[i], dist[i] = o, a, teacher.pi[s, o]
        s = min(int(np.searchsorted(cum_T[s, o, a], u[i, 1] * cum_T[s, o, a, -1])), teacher.n_states - 1)
        p_wall = 0.4 if a == 0 else 0.15 + 0.3 * (o == 1)
        o = int(u[i, 3] < p_wall) if teacher.pi.shape[1] == 2 else 0
    cuts = range(0, steps, episode_length)
    names_o = ["open", "wall"][: teacher.pi.shape[1]]
    data = EpisodeSet(names_o, ["forward", "left", "right"][:n_act],
                      [np.stack([obs[j: j + episode_length], act[j: j + episode_length]], 1) for j in cuts])
    return data, [dist[j: j + episode_length] for j in cuts]


def rmsd(model, data: EpisodeSet, distributions) -> float:
    """docs/spec.md section 5, the model reset at each episode."""
    sq, n = 0.0, 0
    for episode, true in zip(data.episodes, distributions):
        sq += float(((model.predict_episode(episode) - true) ** 2).sum())
        n += true.size
    return float(np.sqrt(sq / n))


def random_episodes(seed: int, n_obs: int, n_act: int, n: int, max_len: int) -> EpisodeSet:
    rng = np.random.default_rng(seed)
    eps = [np.stack([rng.integers(n_obs, size=k), rng.integers(n_act, size=k)], 1)
           for k in rng.integers(0, max_len + 1, size=n)]
    return EpisodeSet([f"o{i}" for i in range(n_obs)], [f"a{i}" for i in range(n_act)], eps)


# -- counting and the estimator --------------------------------------------------------------


def test_counts_match_brute_force():
    data = random_episodes(0, 3, 2, 300, 6)
    tree = PrefixTree.from_episodes(data)
    success, trial = Counter(), Counter()
    for e in data.episodes:
        steps = [tuple(map(int, s)) for s in e]
        for d in range(len(steps) + 1):
            success[tuple(steps[:d])] += 1
            if d < len(steps):
                trial[(tuple(steps[:d]), steps[d][0])] += 1
    assert tree.n_nodes == len(success)
    assert tree.n_onodes == len(trial)
    for node in range(tree.n_nodes):
        h = tuple(tree.history(node))
        assert tree.count[node] == success[h]
        assert tree.depth[node] == len(h)
    for p in range(tree.n_onodes):
        h = tuple(tree.history(int(tree.on_node[p])))
        assert tree.trials[p] == trial[(h, int(tree.on_obs[p]))]
    assert tree.n_steps == data.n_steps


def test_estimator_is_the_product_of_conditional_frequencies():
    data = random_episodes(1, 2, 2, 400, 5)
    tree = PrefixTree.from_episodes(data)
    eps = [[tuple(map(int, s)) for s in e] for e in data.episodes]

    def brute(h, t):  # P(h t | empty) / P(h | empty), section 5.2
        def joint(seq):
            p = 1.0
            for i in range(len(seq)):
                num = sum(1 for e in eps if e[: i + 1] == seq[: i + 1])
                den = sum(1 for e in eps if len(e) > i and e[:i] == seq[:i] and e[i][0] == seq[i][0])
                p *= num / den
            return p
        return joint(h + t) / joint(h)

    node = {tuple(tree.history(n)): n for n in range(tree.n_nodes)}
    rng = np.random.default_rng(2)
    checked = 0
    for _ in range(60):
        e = eps[rng.integers(len(eps))]
        if len(e) < 3:
            continue
        h, t = e[:1], e[1:3]
        c = node[tuple(h)]
        p = 1.0
        for step in t:
            c = node[tuple(tree.history(c)) + (step,)]
            p *= tree.cond[c]
        assert p == pytest.approx(brute(h, t), rel=1e-12)
        checked += 1
    assert checked > 20


def test_counting_scales_without_dense_tables():
    # 256 observations, long episodes: the tree holds only what occurred.
    data = random_episodes(3, 256, 3, 2000, 50)
    tree = PrefixTree.from_episodes(data)
    assert tree.n_nodes <= data.n_steps + 1
    assert tree.child_table().shape == (tree.n_onodes, 3)


# -- exact recovery from an analytic teacher ---------------------------------------------------


EXACT_TEACHERS = {
    "persistence": (persistence_teacher, 5),
    "random-3-states": (lambda: random_teacher(7, 3, 2, 2), 5),
    "one-observation": (lambda: random_teacher(11, 3, 1, 2), 7),  # needs a test of length 2
}


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("name", list(EXACT_TEACHERS))
def test_exact_policy_matrix_gives_the_teacher(name, method):
    make, depth = EXACT_TEACHERS[name]
    teacher = make()
    n_obs, n_act = teacher.pi.shape[1:]
    tree = PrefixTree.from_policy(n_obs, n_act, depth, teacher.action_probs)
    learner = PPRLearner(method=method).fit_tree(tree, [f"o{i}" for i in range(n_obs)],
                                                  [f"a{i}" for i in range(n_act)])
    assert learner.rank_ <= teacher.n_states
    if name != "persistence":
        assert learner.rank_ == teacher.n_states  # generic: the bound is reached
    if name == "one-observation":
        assert max(len(q) for q in learner.core_tests_) == 2
    model = learner.model_
    rng = np.random.default_rng(5)
    model.reset()
    b = teacher.b0.copy()
    worst = 0.0
    for _ in range(1000):  # long histories, no reset
        o = int(rng.integers(n_obs))
        truth = b @ teacher.pi[:, o, :]
        p = model.predict(o)
        worst = max(worst, float(np.abs(p - truth).max()))
        a = int(rng.choice(n_act, p=truth))
        model.update(o, a)
        b = (b * teacher.pi[:, o, a]) @ teacher.T[:, o, a, :]
        b /= b.sum()
    assert worst < 1e-9


def test_exact_persistence_teacher_model_is_linear_in_the_last_turn():
    teacher = persistence_teacher()
    tree = PrefixTree.from_policy(2, 3, 4, teacher.action_probs)
    learner = PPRLearner().fit_tree(tree, ["open", "wall"], ["forward", "left", "right"])
    assert learner.rank_ == 2
    # Filtering the tree reproduces the teacher's probabilities at every node.
    P = filter_states(tree, learner.model_.initial, learner.model_.m_oa, learner.model_.m_oaq)
    for node in range(0, tree.n_nodes, 7):
        want = teacher.action_probs(tree.history(node))
        got = np.einsum("oak,k->oa", learner.model_.m_oa, P[node])
        np.testing.assert_allclose(got, want, atol=1e-12)


def test_the_tree_filter_runs_the_models_own_equations():
    """The learner's batched eq. 4 and 5 over every node of the prefix tree give the training
    log-likelihood that the model gives stepping through the episodes one state at a time."""
    from learning.tree_filter import training_log_likelihood

    data = sample_stream(persistence_teacher(), 3000, 10, seed=11)[0]
    learner = PPRLearner(refine=False, merge=False, context=False, select_rank=False).fit(data)
    model = learner.model_
    assert model.n_core_tests >= 2
    P = filter_states(learner.tree_, model.initial, model.m_oa, model.m_oaq)
    batched = training_log_likelihood(learner.tree_, model.m_oa, P)
    assert batched == pytest.approx(model.log_likelihood(data.episodes, floor=1e-12), rel=1e-12)


# -- sampled data ----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def persistence_test_set():
    return sample_stream(persistence_teacher(), 3000, 10, seed=999)


@pytest.mark.slow  # fits of 10^5 steps: the consistency target, not a unit
def test_consistency_rmsd_falls_with_data(persistence_test_set):
    teacher = persistence_teacher()
    test, truth = persistence_test_set
    errors, ranks = {}, {}
    for steps in (1000, 10_000, 100_000):
        data, _ = sample_stream(teacher, steps, 10, seed=steps)
        learner = PPRLearner().fit(data)
        errors[steps] = rmsd(learner.model_, test, truth)
        ranks[steps] = learner.rank_
    assert errors[1000] > errors[10_000] > errors[100_000]
    assert errors[100_000] <= 0.02
    assert ranks[100_000] == 2


@pytest.mark.slow  # fits of 10^5 steps: the consistency target, not a unit
def test_svd_discovery_is_consistent_too(persistence_test_set):
    test, truth = persistence_test_set
    data, _ = sample_stream(persistence_teacher(), 100_000, 10, seed=4)
    learner = PPRLearner(method="svd").fit(data)
    assert learner.rank_ == 2
    assert rmsd(learner.model_, test, truth) <= 0.02


def _oracle_rmsd(data: EpisodeSet, test: EpisodeSet, truth) -> float:
    counts = np.zeros((data.n_observations, data.n_actions))
    for e in data.episodes:
        np.add.at(counts, (e[:, 0], e[:, 1]), 1)
    total = counts.sum(axis=1, keepdims=True)
    table = np.where(total > 0, counts / np.maximum(total, 1), 1.0 / data.n_actions)
    sq = sum(float(((table[e[:, 0]] - t) ** 2).sum()) for e, t in zip(test.episodes, truth))
    return float(np.sqrt(sq / sum(t.size for t in truth)))


def _obstacle(steps: int, seed: int):
    import sim.rollout as rollout
    return rollout.obstacle_protocol(steps, seed=seed)


@pytest.mark.parametrize("method", FAST_LOOP_METHODS)
def test_obstacle_teacher_gives_one_core_test_and_matches_the_oracle(method):
    for steps, seeds in ((120, range(6)), (1000, range(3)), (30_000, range(2))):
        for seed in seeds:
            train = _obstacle(steps, seed)
            test = _obstacle(100, 10_000 + seed)
            learner = PPRLearner(method=method).fit(train.data)
            assert learner.rank_ == 1, (steps, seed, learner.core_tests_)
            ours = rmsd(learner.model_, test.data, test.distributions)
            assert ours <= 1.1 * _oracle_rmsd(train.data, test.data, test.distributions) + 1e-12


def test_epsilon_09_keeps_few_core_tests_on_small_data():
    ranks = [PPRLearner(epsilon=0.9).fit(_obstacle(120, seed).data).rank_ for seed in range(10)]
    assert max(ranks) <= 4
    assert PPRLearner(epsilon=0.9).fit(_obstacle(10_000, 1).data).rank_ == 1


# -- robustness ------------------------------------------------------------------------------


def _valid(p: np.ndarray, n: int) -> bool:
    return p.shape == (n,) and bool(np.all(p >= 0)) and abs(float(p.sum()) - 1.0) < 1e-12


@pytest.mark.parametrize("method", FAST_LOOP_METHODS)
def test_learned_model_survives_unseen_pairs_and_long_runs(method):
    # Observation 2 and the pair (1, 2) never occur in the data; episodes of length 1 mixed in.
    # 8000 steps give a model of memory (2 core tests) as 20,000 did, in under half the time
    data, _ = sample_stream(persistence_teacher(), 8000, 10, seed=8)
    episodes = [e[(e[:, 0] != 1) | (e[:, 1] != 2)] for e in data.episodes]
    episodes += [np.array([[0, 1]]), np.array([[1, 0]])]
    data = EpisodeSet(["open", "wall", "never"], data.actions, episodes)
    # The default keeps the mode controller here, after a scan of its numbers of modes and five
    # folds (4 to 7 s); its model is em_controller's of 2 modes, and without EM the default keeps
    # a merged machine: both forms, in a sixth of the time
    learner = PPRLearner(method=method, em=False).fit(data)
    assert learner.kept_ == "machine"
    for model in (learner.model_, em_controller(data, 2)[0]):
        assert model.n_core_tests >= 2  # a state to carry over the long run
        rng = np.random.default_rng(0)
        model.reset()
        steps = rng.integers(3, size=(10_000, 2))  # any action, possible or not
        probs, states = np.empty((len(steps), 3)), np.empty((len(steps), model.n_core_tests))
        for t, (o, a) in enumerate(steps.tolist()):  # no reset; checked at every step, below
            probs[t] = model.predict(o)
            model.update(o, a)
            states[t] = model.state
        assert all(_valid(p, 3) for p in probs)
        assert np.all(np.isfinite(states)) and np.all(states[:, 0] == 1.0)
        model.reset()
        np.testing.assert_allclose(model.predict(2), np.full(3, 1 / 3))


@pytest.mark.parametrize("method", METHODS)
def test_episodes_of_length_one(method):
    data = random_episodes(4, 3, 3, 500, 1)
    learner = PPRLearner(method=method).fit(data)
    assert learner.rank_ == 1  # nothing after a first step: nothing to be a state of
    model = learner.model_
    for o in range(3):
        model.reset()
        assert _valid(model.predict(o), 3)


def test_learner_refuses_bad_arguments_and_empty_data():
    data = random_episodes(5, 2, 2, 10, 3)
    for bad in (dict(method="qr"), dict(epsilon=0.0), dict(epsilon=1.5), dict(max_test=0),
                dict(alpha=1.0)):
        with pytest.raises(ValueError):
            PPRLearner(**bad).fit(data)
    with pytest.raises(ValueError, match="no step"):
        PPRLearner().fit(EpisodeSet(["o"], ["a"], [np.zeros((0, 2), np.int64)]))


def test_constructor_keeps_its_arguments_and_fit_returns_self():
    learner = PPRLearner(method="svd", epsilon=0.5, max_history=4, max_test=3, alpha=0.05)
    assert (learner.method, learner.epsilon, learner.max_history, learner.max_test, learner.alpha) == (
        "svd", 0.5, 4, 3, 0.05)
    data = random_episodes(6, 2, 2, 50, 4)
    assert learner.fit(data) is learner
    assert learner.model_.core_tests[0] == []
    assert learner.rank_ == len(learner.core_tests_)


def test_limits_on_history_and_test_length():
    """``max_history`` and ``max_test`` bound what is counted: the prefix tree's depth and the
    tests discovery proposes. two-back at 1000 steps: discovery alone finds a core test of two
    steps, so the bound of one step binds. (A controller written as a PPR, the default's other
    candidates, has the core tests its states need: the docstring says so.)"""
    from sim.memory_teachers import TEACHERS, sample

    teacher = TEACHERS["two-back"]()
    data = sample(teacher, 1000, seed=1000, world=teacher.world()).data
    counting = dict(merge=False, context=False, refine=False, em=False)
    assert max(map(len, PPRLearner(**counting).fit(data).core_tests_)) == 2
    bounded = [PPRLearner(max_history=3, max_test=1, **counting).fit(data),
               PPRLearner(max_history=3, max_test=1).fit(data)]
    for learner in bounded:
        assert max(map(len, learner.discovered_tests_)) == 1
        assert learner.tree_.depth.max() <= 4
    assert max(map(len, bounded[0].core_tests_)) == 1  # the counting learner's model: a discovered prefix


def test_corner_teacher_of_pathfinding_is_learned():
    """E -> F: a 2-phase teacher whose phase test (one observation) cannot follow most steps; the
    refit must carry the phase through them from the steps that do follow."""
    import sim.rollout as rollout

    def corner(rep: int, seed: int):
        r = rollout.pathfinding_protocol(rep, seed=seed)
        keep = [i for i, name in enumerate(r.data.meta["segments"]) if name == "E-F"]
        data = EpisodeSet(r.data.observations, r.data.actions, [r.data.episodes[i] for i in keep])
        return data, [r.distributions[i] for i in keep]

    train, _ = corner(150, 1)
    test, truth = corner(20, 999)
    learner = PPRLearner().fit(train)
    assert learner.rank_ == 2
    assert rmsd(learner.model_, test, truth) <= 0.05


def test_rank_is_cut_to_what_held_out_episodes_support():
    """Pathfinding from 20 repetitions: discovery finds many core tests that the data cannot fit;
    the held-out fifth keeps the number that predicts best, and the route is predicted better."""
    import sim.rollout as rollout
    train = rollout.pathfinding_protocol(20, seed=20).data
    tests = [rollout.pathfinding_protocol(1, seed=100 + i) for i in range(3)]
    # without the refinement, the merged histories, the context candidate and the groups of
    # episodes (they are not what is tested here); the uncut learner proposes at the level the
    # cut one proposes at, so both see the same tests
    cut = PPRLearner(refine=False, merge=False, context=False, groups=False).fit(train)
    uncut = PPRLearner(select_rank=False, refine=False, merge=False, context=False, groups=False,
                       alpha=cut.candidate_alpha).fit(train)
    assert len(cut.discovered_tests_) == uncut.rank_ > cut.rank_
    assert cut.rank_ == int(np.argmax(cut.validation_scores_)) + 1
    assert cut.core_tests_ == cut.discovered_tests_[: cut.rank_]
    err = [np.mean([rmsd(m.model_, t.data, t.distributions) for t in tests]) for m in (cut, uncut)]
    assert err[0] < err[1]
    # a fixed epsilon is Algorithm 1 as the paper runs it: nothing is cut
    fixed = PPRLearner(epsilon=0.9).fit(train)
    assert fixed.rank_ == len(fixed.discovered_tests_) and fixed.validation_scores_ == []


def test_a_reactive_teacher_keeps_one_core_test_when_the_second_is_noise():
    """A 600-step obstacle stream (one of 400 seeds searched) where discovery proposes a second
    core test that the held-out fifth prefers (by 0.2, within one standard error) and the five
    folds prefer too, by 2.2, within their one standard error of about 7: the one-standard-error
    rule over the five folds keeps one, and the model is the per-observation oracle. The second
    test's model has 7 times the oracle's RMSD on a fresh stream (before the rule, kept)."""
    from learning.metrics import evaluate
    from learning.reactive import ActionCounts
    from sim.rollout import obstacle_protocol
    from sim.world import GridWorld

    world = GridWorld()
    train = obstacle_protocol(600, 800600497, world=world)
    test = obstacle_protocol(300, 800600498, world=world)
    learner = PPRLearner().fit(train.data)
    assert len(learner.validation_scores_) >= 2  # the second test was proposed and scored
    assert learner.validation_scores_[1] > learner.validation_scores_[0]  # the fifth alone: two
    assert learner.cross_validation_scores_[1] > learner.cross_validation_scores_[0]  # five folds' sums too
    assert learner.rank_ == 1  # ... within one standard error of one: one
    ppr = evaluate(learner.model_, test.data.episodes, test.distributions)["rmsd"]
    oracle = evaluate(ActionCounts().fit(train.data).model_, test.data.episodes, test.distributions)["rmsd"]
    assert ppr == pytest.approx(oracle, abs=1e-9)
    two = PPRLearner(select_rank=False, merge=False, context=False, em=False, alpha=0.2).fit(train.data)
    assert two.rank_ == 2 and evaluate(two.model_, test.data.episodes, test.distributions)["rmsd"] > 3 * oracle


def test_a_kept_count_model_faces_the_machines_over_five_folds_as_where_one_test_is_proposed():
    """A 600-step obstacle stream (one of 400 seeds searched) where discovery proposes three core
    tests and the folds keep one: the merged machine of 3 states then scored higher than the
    counts on the fifth, and the fifth alone kept it, at 7 times the counts' RMSD. Kept counts
    are now the choice to beat as where one test is proposed: what the fifth prefers to them must
    beat them over five folds by ONE_TEST_MARGIN standard errors, and the counts stay. Over the
    400 seeds (scripts/held_out_score.py --null): 0 sets kept anything but the counts, against 1
    with the log score and no such rule."""
    from learning.metrics import evaluate
    from learning.reactive import ActionCounts
    from sim.rollout import obstacle_protocol
    from sim.world import GridWorld

    world = GridWorld()
    train = obstacle_protocol(600, 800600496, world=world)
    test = obstacle_protocol(300, 800600498, world=world)
    learner = PPRLearner().fit(train.data)
    assert len(learner.discovered_tests_) >= 2 and learner.cross_validation_scores_
    assert learner.kept_ == "ppr" and learner.rank_ == 1
    assert max(learner.merge_scores_.values()) > learner.validation_scores_[0]  # the machine won the fifth
    ppr = evaluate(learner.model_, test.data.episodes, test.distributions)["rmsd"]
    oracle = evaluate(ActionCounts().fit(train.data).model_, test.data.episodes, test.distributions)["rmsd"]
    assert ppr == pytest.approx(oracle, abs=1e-9)


@pytest.mark.slow  # 14 s: two fits of a route segment; make test-fast stays under 90 s
def test_the_folds_over_ranks_wait_until_the_context_controller_could_lose(monkeypatch):
    """B -> C at 20 repetitions (Figure 7's trial 1): the fifth cannot tell two numbers of core
    tests apart, and the context controller beats the choice of each. The folds are then not
    run, and the model is bit for bit the one the folds-first order gives."""
    import learning.ppr_learn as ppr_learn
    from learning.ppr_select import select_rank
    from sim.rollout import pathfinding_protocol
    from wheelchair_ppr.experiments.common import default_world, rng, seed_of
    from wheelchair_ppr.experiments.pathfinding import pathfinding_setup, select

    route = pathfinding_setup()[0]
    data = select(pathfinding_protocol(20, rng(seed_of(7, 20, 1), 0), default_world(), route).data, "B-C")
    waited = PPRLearner().fit(data)

    def folds_first(*args, **kwargs):
        return select_rank(*args, **(kwargs | {"cross_validate": True}))

    monkeypatch.setattr(ppr_learn, "select_rank", folds_first)
    first = PPRLearner().fit(data)
    assert first.cross_validation_scores_, "the fifth was expected to be unsure"
    assert waited.cross_validation_scores_ == []
    assert waited.kept_ == first.kept_ == "context"
    assert waited.model_.core_tests == first.model_.core_tests
    for name in ("initial", "m_oa", "m_oaq"):
        assert np.array_equal(getattr(waited.model_, name), getattr(first.model_, name)), name


@pytest.mark.heavy
@pytest.mark.parametrize("name, steps, seed", [("grid-flip", 1000, 1000), ("grid-observation-flip", 1000, 6000)])
def test_five_folds_keep_a_real_second_core_test_the_fifth_cannot_tell(name, steps, seed):
    """Teachers with memory where the fifth cannot tell one core test from two. grid-flip (the
    memory bench's first set at 1000 steps): the fifth prefers two by less than one standard
    error, the five folds by 45, beyond theirs, and the model keeps the memory (the machine of
    two states: the oracle's RMSD, 0.027; the counts per observation give 0.175). With the log
    score the fifth could not tell on flip and random-switch sets instead; the quadratic score
    tells them. grid-observation-flip (the bench's sixth set at 1000 steps, a variant): the fifth
    prefers *one* by 4.9, within its standard error of 5.5, and kept it (RMSD 0.148, the oracle
    0.0285) until the folds ran where a larger number is within one standard error too; they
    prefer two by 20.7, and the machine of two states is the oracle's."""
    from learning.metrics import evaluate
    from sim.memory_teachers import TEACHERS, oracle, sample

    teacher = TEACHERS[name]()
    world = teacher.world()
    test = sample(teacher, 3000, seed=999, world=world)
    train = sample(teacher, steps, seed=seed, world=world)
    learner = PPRLearner().fit(train.data)
    assert learner.cross_validation_scores_, "the fifth was expected to be unsure"
    assert learner.cross_validation_scores_[1] > learner.cross_validation_scores_[0]
    assert learner.rank_ == 2
    ppr = evaluate(learner.model_, test.data.episodes, test.distributions)["rmsd"]
    best = evaluate(oracle(teacher, train), test.data.episodes, test.distributions)["rmsd"]
    assert ppr < 4.0 * best and ppr < 0.05


def test_a_gain_within_one_standard_error_does_not_keep_the_context_candidate():
    """The context candidate's rule (learning.ppr_select._beats): a higher held-out likelihood is
    not enough, it must be higher by more than one standard error of the per-step difference."""
    from learning.ppr_select import _beats

    counts = np.ones(201)
    best = np.log(np.linspace(0.2, 0.9, 201))
    noisy = best + 0.02 + 0.5 * (-1.0) ** np.arange(201)  # +4.5 nats in total, one standard error ~7
    assert (noisy - best).sum() > 4 and not _beats(counts, noisy, best)
    assert _beats(counts, best + 0.05, best)  # the same gain on every step: far beyond its error
    assert not _beats(counts, best - 0.05, best)


@pytest.mark.slow
@pytest.mark.parametrize("segment", ["A-B", "C-D"])
def test_the_context_candidate_is_kept_on_pathfinding_and_predicts_better(segment):
    """On a pathfinding segment from 20 repetitions, the fifth prefers the context controller
    beyond its standard error; the default keeps it, learned on all the episodes and written as
    a PPR within the parameter budget, and it predicts fresh traversals better than the default
    without it. On the same data the controller is what ContextPPRLearner learns."""
    from learning.metrics import evaluate
    from learning.ppr_select import context_core_tests
    from learning.ppr_variants import ContextPPRLearner
    from sim.rollout import pathfinding_protocol
    from wheelchair_ppr.experiments.pathfinding import segment_test, select

    data = select(pathfinding_protocol(20, seed=7).data, segment)
    test = pathfinding_protocol(5, seed=1007)
    episodes, truth = segment_test(test, segment)
    default = PPRLearner().fit(data)
    without = PPRLearner(context=False).fit(data)
    assert default.kept_ == "context" and without.kept_ != "context"
    assert default.context_score_ > without.merge_scores_.get(without.merge_alpha_, -np.inf)
    assert default.rank_ <= context_core_tests(data)
    assert evaluate(default.model_, episodes, truth)["rmsd"] < evaluate(without.model_, episodes, truth)["rmsd"]
    alone = ContextPPRLearner(max_core_tests=context_core_tests(data)).fit(data).model_
    np.testing.assert_array_equal(alone.m_oaq, default.model_.m_oaq)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [102])
def test_where_the_fifth_cannot_tell_the_context_from_the_machine_five_folds_decide(seed):
    """B -> C from 20 repetitions, one of ten training sets (seeds 101 to 110) where the default
    kept the merged machine: the fifth (4 or 5 episodes) puts the context controller within one
    standard error of the machine, five folds prefer the controller, and the default keeps it.
    On fresh traversals it predicts 2 to 3 times better (measured with the log score: RMSD above
    the floor 0.026 against 0.086). Seed 103 was the second such set; with the quadratic score
    the fifth itself tells the controller is better (by 1.8 standard errors)."""
    from learning.metrics import evaluate
    from learning.ppr_select import (
        _controller,
        _gain,
        _undecided,
        beats_machine_over_folds,
        four_fifths,
        held_out_split,
        merge_candidates,
    )
    from sim.rollout import pathfinding_protocol
    from wheelchair_ppr.experiments.common import default_world
    from wheelchair_ppr.experiments.pathfinding import pathfinding_setup, segment_test, select

    world = default_world()
    route, floors, _ = pathfinding_setup()
    data = select(pathfinding_protocol(20, seed, world, route).data, "B-C")
    without = PPRLearner(context=False).fit(data)
    assert without.kept_ == "machine"
    split = held_out_split(data, None)
    machine = merge_candidates(split, without.max_core_tests).node_scores[without.merge_alpha_]
    context = _controller(four_fifths(data), split[1])[1]
    fifth = _gain(split[1].count, context, machine)
    assert _undecided(fifth)
    assert beats_machine_over_folds(data, None, without.merge_alpha_, fifth)
    default = PPRLearner().fit(data)
    assert default.kept_ == "context"
    episodes, truth = segment_test(pathfinding_protocol(10, seed + 1000, world, route), "B-C")
    floor = evaluate(floors["B-C"], episodes, truth)["rmsd"]
    gaps = [evaluate(m.model_, episodes, truth)["rmsd"] - floor for m in (default, without)]
    assert gaps[0] < 0.6 * gaps[1]


@pytest.mark.slow
@pytest.mark.parametrize("seed", [107])
def test_where_one_core_test_is_proposed_a_machine_confirmed_over_five_folds_is_kept(seed):
    """E -> F from 20 repetitions, a training set (of seeds 101 to 120) where discovery proposes
    one core test and the merged machine beats the counts over five folds by more than
    ONE_TEST_MARGIN standard errors and by more than the context controller does: the default
    keeps the machine of 2 states (the corner teacher's two phases). Without the machines
    (``merge=False``, the rule before) it keeps the controller, which predicts about twice as
    badly on fresh traversals (measured RMSD 0.016 against 0.032). On seed 108 the log score
    kept the machine too (0.018); with the quadratic score the controller's five-fold gain is
    the larger and it is kept (0.037): docs/ppr.md, "The held-out score"."""
    from learning.metrics import evaluate
    from learning.ppr_select import (
        _controller,
        _gain,
        four_fifths,
        held_out_split,
        machine_over_counts,
        merge_candidates,
        one_test_folds,
        one_test_scores,
    )
    from sim.rollout import pathfinding_protocol
    from wheelchair_ppr.experiments.common import default_world
    from wheelchair_ppr.experiments.pathfinding import pathfinding_setup, segment_test, select

    world = default_world()
    route = pathfinding_setup()[0]
    data = select(pathfinding_protocol(20, seed, world, route).data, "E-F")
    default = PPRLearner().fit(data)
    assert len(default.discovered_tests_) == 1
    assert default.kept_ == "machine" and default.n_states_ == 2
    # the machine's five-fold gain over the counts is beyond the margin and beyond the controller's
    split = held_out_split(data, None)
    counts = one_test_scores(split, [()], None, default.refit_iterations)
    folds = one_test_folds(data, None, [()], None, default.refit_iterations)
    alpha, machine_gain = machine_over_counts(split[1], counts, merge_candidates(split, default.max_core_tests), folds)
    assert alpha == default.merge_alpha_
    first = _gain(split[1].count, _controller(four_fifths(data), split[1])[1], counts)
    context_gain = folds.gain(first, lambda fit, sp: _controller(fit, sp[1])[1])[0]
    assert 0 < context_gain < machine_gain
    before = PPRLearner(merge=False).fit(data)
    assert before.kept_ == "context"
    episodes, truth = segment_test(pathfinding_protocol(20, seed + 1000, world, route), "E-F")
    rmsd = [evaluate(m.model_, episodes, truth)["rmsd"] for m in (default, before)]
    assert rmsd[0] < 0.7 * rmsd[1]


def test_where_one_core_test_is_proposed_the_fifth_only_screens():
    """The context candidate's rule where one core test is proposed (ContextCandidate.decide with
    ``over_folds``): a higher score on the fifth is enough to go on to the five folds, which
    decide; elsewhere the fifth must be beaten by more than one standard error. The fifth of a
    small set can refuse by chance what the folds confirm (E -> F at 20 repetitions with the log
    score: +6.4 nats, 0.6 standard errors on the fifth, confirmed beyond three over five folds).
    Scores per node are given here, the controller's and its PPR's, so the rule alone is tested."""
    from types import SimpleNamespace

    from learning.ppr_select import ContextCandidate, within_one_se

    n = 201
    val = SimpleNamespace(count=np.ones(n))
    best = -np.linspace(0.2, 0.9, n)
    higher = best + 0.02 + 0.5 * (-1.0) ** np.arange(n)  # +4 in all, one standard error about 7
    assert higher.sum() > best.sum() and within_one_se(val.count, higher, best)

    def candidate(controller_scores):
        c = ContextCandidate(None, val)
        c._controller, c._ppr_scores = (None, controller_scores), controller_scores
        return c

    assert candidate(higher).decide(best)[1] is False  # not beyond one standard error
    assert candidate(higher).decide(best, over_folds=lambda gain: True)[1] is True  # screened, confirmed
    assert candidate(higher).decide(best, over_folds=lambda gain: False)[1] is False  # the folds refuse
    asked = []
    lower = best - 0.02
    assert candidate(lower).decide(best, over_folds=lambda gain: asked.append(gain) or True)[1] is False
    assert asked == []  # lower on the fifth: the folds are not asked


def _reactive_stream(n_obs: int, steps: int, length: int, seed: int) -> EpisodeSet:
    """A reactive teacher (Pr(a | o) from a flat Dirichlet) over episodes of ``length`` steps."""
    rng = np.random.default_rng(seed)
    pi = rng.dirichlet(np.ones(3), size=n_obs)
    episodes = []
    for _ in range(steps // length):
        o = rng.integers(n_obs, size=length)
        a = (pi[o].cumsum(axis=1) > rng.random((length, 1))).argmax(axis=1)
        episodes.append(np.column_stack([o, a]))
    return EpisodeSet([f"o{i}" for i in range(n_obs)], ["a", "b", "c"], episodes)


def test_em_work_counts_a_repeated_episode_once():
    from learning.ppr_select import em_work

    e, f = np.array([[0, 1], [1, 2]]), np.array([[1, 0], [0, 0], [1, 1]])
    data = EpisodeSet(["x", "y"], ["a", "b", "c"], [e, f, e.copy(), e.copy()])
    assert em_work(data, 4) == (2 + 3) * (4 + 2) ** 2


def test_the_em_candidate_tries_the_numbers_of_modes_within_its_states_and_its_work():
    """``em_mode_counts``: from 2 modes up to EM_MAX_MODES, while the FSC has at most EM_MAX_STATES
    states (3 observations: 4 modes) and EM's work is within EM_MAX_WORK: 30,000 distinct steps
    allow 3 modes (25 x 30,000 = 750,000), not 4 (36 x 30,000); none with 7 observations (14
    states at 2 modes) or in episodes of one step."""
    import learning.ppr_select as ps

    assert ps.em_mode_counts(_reactive_stream(3, 3000, 8, seed=1)) == [2, 3, 4]
    assert ps.em_mode_counts(_reactive_stream(3, 30_000, 8, seed=1)) == [2, 3]
    assert ps.em_mode_counts(_reactive_stream(7, 400, 2, seed=3)) == []
    assert ps.em_mode_counts(_reactive_stream(3, 400, 1, seed=3)) == []


@pytest.mark.parametrize("n_obs, length, steps, reason", [(7, 2, 400, "states"), (6, 100, 6000, "work")])
def test_the_em_candidate_is_not_tried_beyond_its_states_or_its_work(monkeypatch, n_obs, length, steps, reason):
    """Where one core test is proposed, EM is skipped with more than EM_MAX_STATES states (7
    observations seen: 14) or more than EM_MAX_WORK (here lowered to 50,000: 100-step episodes
    over 6 observations at 6000 steps are 6000 x 16 = 96,000), where it would cost seconds to be
    refused."""
    import learning.ppr_select as ps

    if reason == "work":
        monkeypatch.setattr(ps, "EM_MAX_WORK", 50_000)
    data = _reactive_stream(n_obs, steps, length, seed=3)
    assert (ps.em_states(data, 2) > ps.EM_MAX_STATES) == (reason == "states")
    assert (ps.em_work(data, 2) > ps.EM_MAX_WORK) == (reason == "work")
    assert not ps.em_tried(data)

    def never(fit, n_modes=2):
        raise AssertionError("the EM candidate was learned")

    monkeypatch.setattr(ps, "em_controller", never)
    learner = PPRLearner().fit(data)
    assert len(learner.discovered_tests_) == 1 and learner.kept_ == "ppr"


@pytest.mark.slow
def test_a_refit_that_predicts_its_own_episodes_worse_than_the_judged_model_is_not_kept(monkeypatch):
    """B -> C at 40 repetitions (Figure 7's trial 1): the fifth judges the refined PPR of 5 core
    tests learned on four fifths (RMSD 0.22 on fresh traversals), but the refinement on all the
    episodes, from the same starts, ends in a worse optimum (0.41, its quadratic score on the
    fifth -102 against the judged model's -28 though the fifth is now its own training data).
    A refit that predicts its own episodes worse than the judged model by more than one standard
    error is not kept. (Since five folds judge the machine against the refined PPR where the
    fifth is not sure, the default keeps the machine of 6 states there, 0.203 on these traversals
    against the judged PPR's 0.224; the safeguard is pinned with that judgement off.)"""
    import learning.ppr_learn as ppr_learn
    from learning.metrics import evaluate
    from sim.rollout import pathfinding_protocol
    from wheelchair_ppr.experiments.common import default_world, rng, seed_of
    from wheelchair_ppr.experiments.pathfinding import pathfinding_setup, segment_test, select

    world = default_world()
    route = pathfinding_setup()[0]
    data = select(pathfinding_protocol(40, rng(seed_of(7, 40, 1), 0), world, route).data, "B-C")
    episodes, truth = segment_test(pathfinding_protocol(20, 99, world, route), "B-C")
    machine = PPRLearner().fit(data)
    monkeypatch.setattr(ppr_learn, "machine_over_ppr", lambda *args, **kwargs: None)
    default = PPRLearner().fit(data)
    assert default.kept_ == "ppr" and default.judged_model_kept_
    assert machine.kept_ == "machine"
    assert evaluate(machine.model_, episodes, truth)["rmsd"] < evaluate(default.model_, episodes, truth)["rmsd"]
    monkeypatch.setattr(ppr_learn, "_in_sample_worse", lambda tree, judged, refit: False)
    refit = PPRLearner().fit(data)
    assert refit.rank_ == default.rank_ and not refit.judged_model_kept_
    rmsd = [evaluate(m.model_, episodes, truth)["rmsd"] for m in (default, refit)]
    assert rmsd[0] < 0.7 * rmsd[1]


def test_progress_is_told_each_stage_and_changes_nothing():
    """``fit(data, progress)`` reports the stages of a long fit (the command line's bar) and
    learns the same model; nothing of it stays on the learner, which pickles as before."""
    import pickle

    from sim.rollout import pathfinding_protocol

    data = pathfinding_protocol(6, seed=0).data
    stages: list[str] = []
    told = PPRLearner(refine=False, context=False).fit(data, stages.append)
    plain = PPRLearner(refine=False, context=False).fit(data)
    assert np.array_equal(told.model_.m_oaq, plain.model_.m_oaq) and told.model_.core_tests == plain.model_.core_tests
    assert stages[0].startswith("group 1 of 2: ") and any("core test" in s for s in stages)
    assert stages[-1].startswith("group 2 of 2: the final fit on all episodes")
    assert not hasattr(told, "_progress")
    pickle.dumps(told)


def test_the_mode_controller_does_not_win_by_its_prior_on_a_small_reactive_stream(monkeypatch):
    """The abnormal obstacle teacher's 60 steps of Figure 5, trial 19 (a reactive teacher): with
    the baseline's add-one smoothing in its M-step, the mode controller beat the unsmoothed counts
    over five folds by 3.2 standard errors, by shrinking tiny counts, and was kept; with
    EM_SMOOTHING the counts are kept."""
    import learning.ppr_select as ps
    from sim.rollout import obstacle_protocol
    from wheelchair_ppr.experiments.common import default_world, rng, seed_of

    data = obstacle_protocol(60, rng(seed_of(5, 60, 19), 2), abnormal=True, world=default_world()).data
    assert PPRLearner().fit(data).kept_ == "ppr"
    monkeypatch.setattr(ps, "EM_SMOOTHING", 1.0)
    assert PPRLearner().fit(data).kept_ == "em"
