"""Merged histories (learning/ppr_merge.py): the machine's PPR is exact, the merging finds the
teacher's states, and the default learner keeps it only where held-out episodes prefer it."""

from __future__ import annotations

import numpy as np
import pytest

from learning.counting import PrefixTree
from learning.episodes import EpisodeSet
from learning.ppr import PPRModel
from learning.ppr_merge import StateMachine, machine_to_ppr, merge_states, refine_transitions
from learning.tree_filter import filter_states, training_log_likelihood
from sim.memory_teachers import FAMILY, sample


def _random_machine(rng, K, n_obs, n_act, zeros=False) -> StateMachine:
    pi = rng.dirichlet(np.ones(n_act), size=(K, n_obs))
    if zeros:  # some actions impossible in some states
        pi = np.where(rng.random(pi.shape) < 0.2, 0.0, pi)
        pi[..., 0] += 1e-3
        pi /= pi.sum(axis=-1, keepdims=True)
    delta = rng.integers(K, size=(K, n_obs, n_act))
    return StateMachine(pi, delta)


@pytest.mark.parametrize("seed, K, n_obs, n_act, zeros", [
    (0, 1, 3, 3, False), (1, 2, 3, 3, False), (2, 5, 2, 3, True), (3, 7, 4, 2, False), (4, 12, 3, 4, True),
])
def test_machine_ppr_predicts_exactly_what_the_machine_predicts(seed, K, n_obs, n_act, zeros):
    """Eq. 4 and 5 of the PPR written from a machine give the machine's Pr(a | s(h), o) along
    long random histories (random machines, some with equivalent states and impossible actions)."""
    rng = np.random.default_rng(seed)
    m = _random_machine(rng, K, n_obs, n_act, zeros)
    tests, initial, m_oa, m_oaq = machine_to_ppr(m)
    assert len(tests) <= K and tests[0] == []
    model = PPRModel([f"o{i}" for i in range(n_obs)], [f"a{i}" for i in range(n_act)], tests, initial, m_oa, m_oaq)
    for _ in range(5):
        model.reset()
        s = 0
        for _ in range(60):
            o = int(rng.integers(n_obs))
            np.testing.assert_allclose(model.predict(o), m.pi[s, o], atol=1e-9)
            a = int(rng.choice(n_act, p=m.pi[s, o]))
            model.update(o, a)
            s = int(m.delta[s, o, a])


def test_equivalent_states_need_fewer_core_tests():
    """Two states that predict the same future are one PPR state: rank 1 for a machine whose
    states all share their policy."""
    rng = np.random.default_rng(5)
    pi = np.broadcast_to(rng.dirichlet(np.ones(3), size=3), (4, 3, 3)).copy()
    m = StateMachine(pi, rng.integers(4, size=(4, 3, 3)))
    assert len(machine_to_ppr(m)[0]) == 1


@pytest.mark.parametrize("name, states", [("flip", 2), ("two-back", 4), ("three-mode", 3), ("grid-flip", 2)])
def test_merging_finds_the_teachers_states(name, states):
    """From 30000 steps at the strictest level the merged machine has the teacher's number of
    modes and its Pr(a | s, o) is within 0.05 of the teacher's (up to the order of the states)."""
    teacher = FAMILY[name]()
    train = sample(teacher, 30_000, seed=11)
    machine = merge_states(PrefixTree.from_episodes(train.data), 1e-6)
    assert machine.n_states == states
    for s in range(states):  # each learned state is one of the teacher's
        err = np.abs(teacher.pi - machine.pi[s][None]).max(axis=(1, 2))
        assert err.min() < 0.05


def test_merging_of_reactive_data_is_one_state():
    """A teacher without memory: every history merges into the root, whose counts are the
    per-observation frequencies."""
    from sim.rollout import obstacle_protocol

    data = obstacle_protocol(3000, [3, 0]).data
    tree = PrefixTree.from_episodes(data)
    m = merge_states(tree, 1e-3)
    assert m.n_states == 1
    np.testing.assert_allclose(m.pi[0], tree.pooled)


@pytest.mark.slow
def test_default_keeps_the_machine_only_when_held_out_episodes_prefer_it():
    """On a deterministic-mode teacher the held-out fifth prefers the machine (its RMSD is then
    the oracle's: the same counts per state) in most training sets, or cannot tell it from the
    refined PPR (within one standard error), and then the machine, with fewer free parameters,
    is kept (``learning.ppr_select.choose``); on random-switch (a mode that is not a function of
    the history) it keeps the refined PPR or the mode controller, not a machine. ``merge=False``
    and a fixed epsilon never merge."""
    from learning.ppr_learn import PPRLearner
    from learning.ppr_select import (
        four_fifths,
        held_out_split,
        machine_scores,
        select_rank,
        within_one_se,
    )

    kept = []
    for seed in range(4):
        flip = sample(FAMILY["flip"](), 6000, seed=seed).data
        learner = PPRLearner().fit(flip)
        kept.append(learner.n_states_ == 2)
        if learner.n_states_ is not None and max(learner.merge_scores_.values()) < max(learner.validation_scores_):
            split = held_out_split(flip, None)
            machine = machine_scores(four_fifths(flip), split, learner.merge_alpha_)  # as the fifth scored it
            tests = [tuple(map(tuple, t)) for t in learner.discovered_tests_]
            ranks = select_rank(split, tests, learner.max_history, learner.refit_iterations,
                                learner.refine_iterations, True, True)
            ppr = ranks.node_scores[int(np.argmax(ranks.scores)) + 1]
            assert within_one_se(split[1].count, ppr, machine)  # the fifth cannot tell: the simpler
    assert sum(kept) >= 3
    assert PPRLearner(merge=False).fit(flip).kept_ != "machine"
    assert PPRLearner(epsilon=0.9).fit(flip).n_states_ is None
    switched = [PPRLearner().fit(sample(FAMILY["random-switch"](), 6000, seed=seed).data).kept_
                for seed in range(4)]
    assert switched.count("machine") <= 1, switched


def test_merging_cannot_learn_a_mode_that_is_not_a_function_of_the_history():
    """random-switch (the mode switches at random): the posterior over modes takes ever new
    values, no finite machine holds it, and the merged machine stays far from the oracle at
    every level (30000 steps: 16 to 21 times its RMSD at the levels tried); this is why the
    default keeps the refined PPR there and stays 2.7 to 3 times the oracle (docs/ppr.md)."""
    from learning.metrics import evaluate
    from sim.memory_teachers import oracle

    teacher = FAMILY["random-switch"]()
    train, test = sample(teacher, 30_000, seed=30_000), sample(teacher, 3000, seed=999)
    best = evaluate(oracle(teacher, train), test.data.episodes, test.distributions)["rmsd"]
    tree = PrefixTree.from_episodes(train.data)
    for alpha in (1e-2, 1e-4, 1e-6):
        tests, initial, m_oa, m_oaq = machine_to_ppr(merge_states(tree, alpha))
        model = PPRModel(train.data.observations, train.data.actions, tests, initial, m_oa, m_oaq)
        assert evaluate(model, test.data.episodes, test.distributions)["rmsd"] > 5 * best


def _log_likelihood(tree: PrefixTree, machine: StateMachine) -> float:
    """The training log-likelihood of a machine, through its exact PPR (eq. 4 and 5)."""
    _, initial, m_oa, m_oaq = machine_to_ppr(machine)
    return training_log_likelihood(tree, m_oa, filter_states(tree, initial, m_oa, m_oaq))


def _machine_episodes(m: StateMachine, rng, n: int, length: int) -> list[np.ndarray]:
    K, n_obs, n_act = m.pi.shape
    out = []
    for _ in range(n):
        s, steps = 0, []
        for _ in range(length):
            o = int(rng.integers(n_obs))
            a = int(rng.choice(n_act, p=m.pi[s, o]))
            steps.append((o, a))
            s = int(m.delta[s, o, a])
        out.append(np.array(steps))
    return out


@pytest.mark.parametrize("seed", range(6))
def test_refined_transitions_are_at_least_as_likely_as_the_teachers(seed):
    """Two transitions of a random 3-state machine pointed at the wrong state: re-choosing the
    transitions by likelihood climbs back to at least the true machine's training likelihood
    (measured: 4.6 to 8.2 nats above it, the counts refitted; the corrupted machine is 126 to
    891 nats below it)."""
    rng = np.random.default_rng(seed)
    K, n_obs, n_act = 3, 2, 3
    truth = StateMachine(rng.dirichlet(np.full(n_act, 0.7), size=(K, n_obs)), rng.integers(K, size=(K, n_obs, n_act)))
    episodes = _machine_episodes(truth, rng, 400, 8)
    tree = PrefixTree.from_episodes(EpisodeSet([f"o{i}" for i in range(n_obs)], [f"a{i}" for i in range(n_act)], episodes))
    delta = truth.delta.copy()
    for _ in range(2):
        s, o, a = rng.integers(K), rng.integers(n_obs), rng.integers(n_act)
        delta[s, o, a] = (delta[s, o, a] + 1) % K
    corrupted = StateMachine(truth.pi, delta)
    refined = refine_transitions(tree, corrupted)
    assert _log_likelihood(tree, corrupted) < _log_likelihood(tree, truth) - 50
    assert _log_likelihood(tree, refined) >= _log_likelihood(tree, truth)


def test_refined_transitions_fix_grid_flips_wrong_merge():
    """The bench's first 1000-step grid-flip training set: the strictest merge sends one of the
    six transitions of its 2-state machine to the wrong mode (RMSD 3x the oracle's); refined,
    the machine is the oracle's (the default learner: 2.12 -> 1.00 times the oracle there)."""
    from learning.metrics import evaluate
    from sim.memory_teachers import oracle

    teacher = FAMILY["grid-flip"]()
    world = teacher.world()
    test = sample(teacher, 3000, seed=999, world=world)
    train = sample(teacher, 1000, seed=1000, world=world)
    tree = PrefixTree.from_episodes(train.data)
    merged = merge_states(tree, 1e-6)
    refined = refine_transitions(tree, merged)

    def rmsd(machine):
        tests, initial, m_oa, m_oaq = machine_to_ppr(machine)
        model = PPRModel(train.data.observations, train.data.actions, tests, initial, m_oa, m_oaq)
        return evaluate(model, test.data.episodes, test.distributions)["rmsd"]

    best = evaluate(oracle(teacher, train), test.data.episodes, test.distributions)["rmsd"]
    assert merged.n_states == refined.n_states == 2
    assert rmsd(merged) > 2 * best
    assert rmsd(refined) == pytest.approx(best, rel=1e-6)


@pytest.mark.slow  # 10 to 20 s: a fit of 30,000 steps and five folds of it
def test_five_folds_keep_the_machine_the_fifth_put_below_the_refined_ppr():
    """Two-back at 30,000 steps (the memory bench's first set): the fifth, on which the number of
    core tests was chosen, prefers the refined PPR of 3 core tests to the machine by about 2.7
    standard errors, within ONE_TEST_MARGIN; five folds prefer the machine, which is kept and
    predicts fresh steps at the oracle's RMSD (the PPR kept before: twice it)."""
    from learning.metrics import evaluate
    from learning.ppr_learn import PPRLearner
    from sim.memory_teachers import bench_sets, oracle

    teacher, _, _, train, test = next(iter(bench_sets("two-back", [30_000], 1)))
    learner = PPRLearner().fit(train.data)
    assert learner.kept_ == "machine" and len(learner.discovered_tests_) > 1
    assert learner.validation_scores_[learner.rank_ - 1] > max(learner.merge_scores_.values())  # the fifth: the PPR
    rmsd = evaluate(learner.model_, test.data.episodes, test.distributions)["rmsd"]
    best = evaluate(oracle(teacher, train), test.data.episodes, test.distributions)["rmsd"]
    assert rmsd < 1.2 * best


@pytest.fixture
def faked_folds(monkeypatch):
    """``learning.ppr_select.OtherFolds`` replaced by what five folds would sum to (the fixture's
    ``verdict``, set by the test), without learning them; the fixed fifth's gains they were asked
    with are in its ``asked``."""
    import learning.ppr_select as sel

    class Folds:
        verdict: tuple[float, float] = (0.0, 1.0)
        asked: list = []

        def __init__(self, *args):
            pass

        def gain(self, first, node_scores_of):
            Folds.asked.append(first)
            return Folds.verdict

    monkeypatch.setattr(sel, "OtherFolds", Folds)
    return Folds


def test_the_machine_is_judged_over_folds_only_where_the_fifth_is_not_sure(faked_folds):
    """:func:`machine_over_ppr`: beyond ONE_TEST_MARGIN standard errors on the fifth the PPR is
    kept and no fold is run; within it the five folds' sums decide, the machine (the simpler)
    kept where it is within one standard error of the PPR or above it."""
    import learning.ppr_select as sel

    data = sample(FAMILY["flip"](), 1000, seed=3).data
    split = sel.held_out_split(data, None)
    n = len(split[1].count)
    merged = sel.MergeCandidates()
    merged.scores, merged.node_scores, merged.sizes = {0.01: -1.0}, {0.01: np.zeros(n)}, {0.01: 2}
    tests = [((0, 0),), ((1, 0),)]
    asked = faked_folds.asked
    faked_folds.verdict = (100.0, 1.0)  # the five folds' sum of the PPR's gain over the machine, its variance
    assert sel.machine_over_ppr(data, None, split, np.ones(n), merged, tests, None, 20, 300, True) is None
    assert asked == []  # the PPR ahead at every node by a whole point: the fifth is sure
    ppr = np.random.default_rng(0).normal(0.0, 0.1, n)  # as often ahead as behind: not sure
    total, var = sel._gain(split[1].count, ppr, merged.node_scores[0.01])
    assert abs(total) < sel.ONE_TEST_MARGIN * np.sqrt(var)
    assert sel.machine_over_ppr(data, None, split, ppr, merged, tests, None, 20, 300, True) is None
    assert len(asked) == 1  # ... the folds ran, and their sums keep the PPR (ahead by 100 SE)
    faked_folds.verdict = (0.5, 1.0)  # the PPR ahead by half a standard error over five folds: the simpler
    assert sel.machine_over_ppr(data, None, split, ppr, merged, tests, None, 20, 300, True) == 0.01


def _fold_scores_by_key(monkeypatch, sel, per_key):
    """``machine_scores`` replaced: each candidate key's held-out scores on a fold are its entry of
    ``per_key`` (a constant per node); the keys asked are returned in a list."""
    asked = []

    def scores(fit, split, key):
        asked.append(key)
        return np.full(len(split[1].count), per_key[key])

    monkeypatch.setattr(sel, "machine_scores", scores)
    return asked


def _machine(n_states: int) -> StateMachine:
    return StateMachine(np.full((n_states, 1, 1), 1.0), np.zeros((n_states, 1, 1), dtype=int))


def test_the_folds_choose_the_number_of_modes_towards_more_where_the_fifth_scores_more_above(monkeypatch):
    """:meth:`EMCandidate.modes_over_folds`: a number of more modes joins the folds only where its
    machine scored above the fifth's choice on the fifth (and fits ``max_core_tests``); the folds'
    sums then pick the fewest within one standard error of the best."""
    import learning.ppr_select as sel

    data = sample(FAMILY["flip"](), 1000, seed=3).data
    split = sel.held_out_split(data, None)
    n = len(split[1].count)
    noise = np.random.default_rng(4).normal(0.0, 0.01, n)
    em = sel.EMCandidate.__new__(sel.EMCandidate)  # its machines' scores on the fifth, without EM
    em.data, em.val_tree, em.depth, em.machine_modes = data, split[1], None, 2
    em.machines = {2: (_machine(2), noise), 3: (_machine(3), noise + 0.001), 4: (_machine(4), noise - 0.05)}
    asked = _fold_scores_by_key(monkeypatch, sel, {sel.ModesMachine(2): -0.5, sel.ModesMachine(3): 0.0})
    assert em.modes_over_folds() == 3  # 3 a point per node ahead on four folds
    assert set(asked) == {sel.ModesMachine(2), sel.ModesMachine(3)}  # 4, below on the fifth, not asked
    asked.clear()
    assert em.modes_over_folds(max_core_tests=2) == 2 and asked == []  # 3 states are too many
    em.machines[3] = (_machine(3), noise - 0.001)  # below the choice on the fifth: no fold is run
    assert em.modes_over_folds() == 2 and asked == []


def test_machines_of_one_size_the_fifth_cannot_tell_apart_are_chosen_over_five_folds(monkeypatch):
    """:func:`same_size_over_folds`: the kept machine's rivals are the candidates of as many states
    not more than one standard error below it on the fifth; the highest five-fold sum is kept,
    and with no rival no fold is run."""
    import learning.ppr_select as sel

    data = sample(FAMILY["flip"](), 1000, seed=3).data
    split = sel.held_out_split(data, None)
    n = len(split[1].count)
    rng = np.random.default_rng(5)
    merged = sel.MergeCandidates()
    for key, states, offset in ((1e-6, 3, 0.0), (1e-2, 3, 0.0), (sel.ModesMachine(3), 3, -0.05),
                                (1e-3, 4, 0.01)):  # as often ahead as behind, or a point behind
        merged.node_scores[key], merged.sizes[key] = rng.normal(offset, 0.01, n), states
    count, lp = split[1].count, merged.node_scores
    assert sel.within_one_se(count, lp[1e-6], lp[1e-2]) and not sel.within_one_se(count, lp[1e-6], lp[sel.ModesMachine(3)])
    asked = _fold_scores_by_key(monkeypatch, sel, {1e-6: -0.5, 1e-2: 0.0})
    assert sel.same_size_over_folds(data, None, split, merged, 1e-6) == 1e-2
    assert set(asked) == {1e-6, 1e-2}  # the 3-mode machine far below, the 4-state one another size
    asked.clear()
    assert sel.same_size_over_folds(data, None, split, merged, 1e-3) == 1e-3 and asked == []


def test_the_mode_controller_is_kept_by_the_one_standard_error_rule_over_five_folds(faked_folds):
    """:func:`em_beats_choice`: where the fixed fifth finds the mode controller worse than the
    choice (the refined PPR or the context controller) by more than ONE_TEST_MARGIN standard
    errors, no fold is run; otherwise the five folds' sums decide by :func:`choose`'s rule: the mode controller
    is kept where it is ahead by more than one standard error, or where it has fewer free
    parameters than the choice and is not behind by more than one."""
    import learning.ppr_select as sel

    data = sample(FAMILY["flip"](), 1000, seed=3).data
    split = sel.held_out_split(data, None)
    n = len(split[1].count)
    em = np.random.default_rng(1).normal(0.0, 0.1, n)
    candidate = sel.EMCandidate.__new__(sel.EMCandidate)  # its scores on the fifth, without EM
    candidate.data, candidate.val_tree, candidate.n_modes, candidate.scores = data, split[1], 2, em
    asked = faked_folds.asked
    n_obs, n_act = split[1].n_observations, split[1].n_actions
    modes = candidate.free_parameters()
    ppr = sel.free_parameters(n_obs, n_act, ppr_rank=2)
    assert modes == 2 * n_obs * (n_act - 1) + 2 * n_obs * n_act + 1 < ppr  # simpler than 2 core tests

    def kept(choice_scores, parameters):
        return sel.em_beats_choice(candidate, None, choice_scores, None, parameters)

    faked_folds.verdict = (100.0, 1.0)
    assert not kept(em + 1.0, ppr) and asked == []  # the choice a whole point ahead at every node
    close = np.random.default_rng(2).normal(0.0, 0.1, n)  # as often ahead as behind
    for total, simpler_kept, larger_kept in ((2.0, True, True), (0.5, True, False), (-0.5, True, False),
                                             (-2.0, False, False)):
        faked_folds.verdict = (total, 1.0)  # the mode controller's gain over the choice in standard errors
        assert kept(close, ppr) is simpler_kept
        assert kept(close, modes - 1) is larger_kept  # a choice with fewer parameters than it
    assert len(asked) == 8
    w = split[1].count.astype(float)
    g0, var = sel._gain(split[1].count, em, close)
    behind = close + (g0 + 2.0 * np.sqrt(var)) / w.sum()  # the fifth: behind by 2 standard errors
    assert sel._gain(split[1].count, em, behind)[0] == pytest.approx(-2.0 * np.sqrt(var))
    faked_folds.verdict = (0.5, 1.0)
    assert kept(behind, ppr) and len(asked) == 9  # not sure on the fifth: the folds decide


def test_the_context_controller_is_judged_against_the_refined_ppr_over_folds_where_the_fifth_is_not_sure(
        monkeypatch, faked_folds):
    """:meth:`ContextCandidate.over_ppr`: beyond ONE_TEST_MARGIN standard errors on the fifth,
    either way, the fifth's verdict stands (None) and no fold is run; within it the five folds'
    sums decide by :func:`choose`'s rule for the larger model: the controller is kept where it is
    ahead by more than one standard error (its cut PPR then not behind the refined PPR on the
    fifth by more than one), refused otherwise."""
    import learning.ppr_select as sel

    data = sample(FAMILY["flip"](), 1000, seed=3).data
    split = sel.held_out_split(data, None)
    n = len(split[1].count)
    controller = np.random.default_rng(1).normal(0.0, 0.1, n)
    candidate = sel.ContextCandidate(data, split[1])
    monkeypatch.setattr(candidate, "controller", lambda: (None, controller))
    cut = {"scores": controller}
    monkeypatch.setattr(candidate, "ppr_scores", lambda: cut["scores"])
    asked = faked_folds.asked
    faked_folds.verdict = (100.0, 1.0)  # the controller's five-fold gain over the PPR, its variance
    assert candidate.over_ppr(controller + 1.0, None) is None  # the PPR a point ahead at every node
    assert candidate.over_ppr(controller - 1.0, None) is None  # ... or behind: the fifth is sure
    assert asked == []
    close = np.random.default_rng(2).normal(0.0, 0.1, n)  # as often ahead as behind
    for total, kept in ((2.0, True), (1.0, False), (0.5, False), (-2.0, False)):
        faked_folds.verdict = (total, 1.0)
        lp, keep = candidate.over_ppr(close, None)
        assert keep is kept
        assert lp is controller  # the controller's scores, or its cut PPR's (here the same)
    assert len(asked) == 4
    cut["scores"] = close - 1.0  # the cut PPR a point behind the refined PPR at every node
    faked_folds.verdict = (2.0, 1.0)
    assert candidate.over_ppr(close, None)[1] is False


def test_the_machine_made_from_a_mode_controller_is_its_likeliest_moves_from_its_likeliest_first_mode():
    """``machine_of_modes`` on a teacher's own (b0, T) (random-3-2, whose deterministic moves no
    refinement changes on 3000 steps): the teacher's machine, with state 0 its first mode, even
    when that mode is not mode 0 (the modes renamed), and its actions counted on the episodes;
    moves given as probabilities (mixed with uniform ones) give the same machine."""
    from learning.counting import PrefixTree
    from learning.ppr_merge import machine_log_likelihood, machine_of_modes
    from sim.memory_teachers import random_teacher

    teacher = random_teacher(2, 3)
    data = sample(teacher, 3000, seed=4, world=teacher.world()).data
    tree = PrefixTree.from_episodes(data)
    truth = teacher.T.argmax(axis=3)
    machine = machine_of_modes(tree, teacher.b0, teacher.T)
    np.testing.assert_array_equal(machine.delta, truth)
    assert machine.pi.shape == teacher.pi.shape and np.abs(machine.pi - teacher.pi).max() < 0.15
    perm = np.array([1, 2, 0])  # mode i of the controller is the teacher's perm[i]: its first is 2
    T = 0.8 * teacher.T[perm][:, :, :, perm] + 0.2 / 3
    other = machine_of_modes(tree, np.array([0.1, 0.1, 0.8]), T)
    np.testing.assert_array_equal(other.delta, truth)  # state 0 its first mode, the others in order
    assert machine_log_likelihood(tree, other) == pytest.approx(machine_log_likelihood(tree, machine))


def test_refined_together_each_start_follows_its_own_path(monkeypatch):
    """``refine_many`` runs the starts side by side, drops a start whose moves equal an earlier
    one's and copies its result: each start's machine is the one ``refine_transitions`` gives it
    alone, bit for bit, including starts that lose a state and repeated starts, and the same
    where the starts are taken a few at a time (``REFINE_ELEMENTS``)."""
    import learning.ppr_merge as ppr_merge
    from learning.ppr_merge import refine_many

    rng = np.random.default_rng(5)
    truth = _random_machine(rng, 3, 2, 3)
    episodes = _machine_episodes(truth, rng, 300, 8)
    tree = PrefixTree.from_episodes(EpisodeSet(["o0", "o1"], ["a0", "a1", "a2"], episodes))
    starts = rng.integers(4, size=(24, 4, 2, 3))
    starts[5] = starts[2]  # the same start twice
    starts[9] = starts[2]
    together = refine_many(tree, starts)
    alone = [refine_transitions(tree, StateMachine(np.zeros((4, 2, 3)), d)) for d in starts]
    assert len(together) == len(starts)
    assert {m.n_states for m in alone} >= {3, 4}  # some starts lose a state
    monkeypatch.setattr(ppr_merge, "REFINE_ELEMENTS", 5 * 4 * tree.n_nodes)  # five starts at a time
    in_chunks = refine_many(tree, starts)
    for a, b, c in zip(alone, together, in_chunks):
        np.testing.assert_array_equal(a.delta, b.delta)
        np.testing.assert_array_equal(a.pi, b.pi)
        np.testing.assert_array_equal(a.delta, c.delta)
        np.testing.assert_array_equal(a.pi, c.pi)


def test_machines_renamed_have_one_canonical_form():
    """Two machines that differ only in their states' names have the same canonical moves, and
    a machine with other moves has other ones."""
    from learning.ppr_merge import _canonical

    rng = np.random.default_rng(6)
    delta = rng.integers(4, size=(4, 3, 3))
    delta[0, 0, :] = [1, 2, 3]  # every state reached from state 0
    perm = np.array([0, 3, 1, 2])  # state 0 stays the first
    renamed = np.empty_like(delta)
    renamed[perm] = perm[delta]
    assert not np.array_equal(renamed, delta)
    np.testing.assert_array_equal(_canonical(renamed), _canonical(delta))
    other = delta.copy()
    other[2, 1, 1] = (other[2, 1, 1] + 1) % 4
    assert not np.array_equal(_canonical(other), _canonical(delta))


def test_a_grown_machine_reaches_the_likelihood_hard_em_from_random_starts_does_not():
    """second-right-flip at 3000 steps, the memory bench's first two sets: the teacher's machine of
    4 states (its transitions refined on the episodes) is more likely than what a hundred random
    starts of hard EM, or EM's mode controller of 4 modes made deterministic, reach; the machine
    grown a state at a time by splitting states reaches its likelihood (docs/ppr.md, "Machines
    grown by splitting states")."""
    from learning.ppr_merge import (
        grown_machines,
        machine_log_likelihood,
        machine_of_modes,
        refine_many,
    )
    from learning.ppr_select import ModesFromMachine
    from sim.memory_teachers import bench_sets

    for teacher, _, _, train, _ in bench_sets("second-right-flip", [3000], 2):
        tree = PrefixTree.from_episodes(train.data)
        K, n_obs, n_act = teacher.pi.shape
        target = machine_log_likelihood(tree, refine_transitions(tree, StateMachine(teacher.pi, teacher.T.argmax(axis=3))))
        rng = np.random.default_rng(0)
        random_best = max(machine_log_likelihood(tree, m) for m in refine_many(tree, rng.integers(K, size=(100, K, n_obs, n_act))))
        em = ModesFromMachine(K).fit(train.data)
        em_best = max(machine_log_likelihood(tree, machine_of_modes(tree, b0, T)) for b0, _, T in em.runs_)
        grown = grown_machines(tree, K)[0]
        assert grown.n_states == K
        assert random_best < target - 1.0 and em_best < target - 1.0
        assert machine_log_likelihood(tree, grown) >= target - 1e-6
