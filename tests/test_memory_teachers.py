"""The family of teachers with memory (sim/memory_teachers.py): sampling, truth, oracle."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from learning.metrics import evaluate
from sim.memory_teachers import (
    FAMILY,
    TEACHERS,
    BeliefPolicy,
    em_controller_class,
    oracle,
    sample,
    teacher_as_fsc,
)


@pytest.mark.parametrize("name", sorted(TEACHERS))
def test_truth_is_the_teachers_filter_and_the_oracle_converges(name):
    teacher = TEACHERS[name]()
    test = sample(teacher, 600, seed=1)
    truth = BeliefPolicy(test.data.observations, test.data.actions, teacher.pi, teacher.T, teacher.b0)
    assert evaluate(truth, test.data.episodes, test.distributions)["rmsd"] < 1e-12
    assert np.allclose(teacher.pi.sum(axis=-1), 1.0) and np.allclose(teacher.T.sum(axis=-1), 1.0)
    if not name.endswith("-switch"):  # a mode that is a function of the history: truth = pi at the mode
        for e, d, m in zip(test.data.episodes, test.distributions, test.modes):
            np.testing.assert_allclose(d, teacher.pi[m, e[:, 0]])
    errors = [evaluate(oracle(teacher, sample(teacher, n, seed=n)), test.data.episodes,
                       test.distributions)["rmsd"] for n in (1000, 30_000)]
    assert errors[1] < 0.5 * errors[0]


@pytest.mark.parametrize("name", ["flip", "two-back", "three-mode"])
def test_observation_frequencies_depend_on_the_policy(name):
    """The world's next place depends on the action: the teacher's modes perceive differently."""
    s = sample(FAMILY[name](), 30_000, seed=2)
    nxt = np.concatenate([e[1:, 0] for e in s.data.episodes])
    obs = np.concatenate([e[:-1, 0] for e in s.data.episodes])
    act = np.concatenate([e[:-1, 1] for e in s.data.episodes])
    gaps = []
    for o in range(s.data.n_observations):  # Pr(o' | o, a) for each action a
        freq = [np.bincount(nxt[(obs == o) & (act == a)], minlength=s.data.n_observations)
                / max(((obs == o) & (act == a)).sum(), 1) for a in range(3)]
        gaps.append(max(np.abs(freq[0] - f).max() for f in freq[1:]))
    assert max(gaps) > 0.1


def test_random_teachers_are_seeded_and_their_memory_is_a_function_of_the_history():
    """sim.memory_teachers.random_teacher (scripts/random_teachers.py): one seed, one teacher;
    deterministic moves, so the truth is pi at the true mode, as for flip."""
    from learning.errors import UserInputError
    from sim.memory_teachers import random_teacher

    a, b, c = random_teacher(5, 3), random_teacher(5, 3), random_teacher(6, 3)
    assert np.array_equal(a.pi, b.pi) and np.array_equal(a.T, b.T) and not np.array_equal(a.pi, c.pi)
    assert np.allclose(a.pi.sum(axis=-1), 1.0) and np.array_equal(a.T.max(axis=-1), np.ones((3, 3, 3)))
    assert (a.T.argmax(axis=-1) != np.arange(3)[:, None, None]).any()  # some step moves the mode
    test = sample(a, 600, seed=1)
    for e, d, m in zip(test.data.episodes, test.distributions, test.modes):
        np.testing.assert_allclose(d, a.pi[m, e[:, 0]])
    with pytest.raises(UserInputError, match="n_modes"):
        random_teacher(0, 0)
    with pytest.raises(UserInputError, match="move"):
        random_teacher(0, 2, move=1.5)


@pytest.mark.parametrize("world, n_obs", [("ring3", 3), ("ring2", 2), ("grid", 3)])
def test_a_random_teachers_name_gives_it_back_in_every_world(world, n_obs):
    """random_teacher in each world of RANDOM_WORLDS, with its episode length and share of moves:
    the name it is given is read back by teacher_named as the same teacher (the scripts' and the
    bench's sets are named so), its observations are the world's, and a name with a part no
    teacher has is refused with the names there are."""
    from learning.errors import UserInputError
    from sim.memory_teachers import random_teacher, teacher_named

    for length, move in ((8, 0.3), (16, 0.6), (5, 0.123456789)):  # every digit of the share in the name
        a = random_teacher(10001, 3, move, length, world)
        b = teacher_named(a.name)
        assert b.name == a.name and b.episode_length == length == a.episode_length
        assert np.array_equal(a.pi, b.pi) and np.array_equal(a.T, b.T) and a.pi.shape == (3, n_obs, 3)
        data = sample(b, 160, seed=0).data
        assert data.n_observations == n_obs and {len(e) for e in data.episodes} == {length}
    assert teacher_named("random-3-4").name == "random-3-4"  # the ring of 3, 8 steps, 0.3: no suffix
    for bad in ("random-2-1-moon", "random-2-1-ring2-ring2", "random-2-1-lenx"):
        with pytest.raises(UserInputError, match="random-K-SEED"):
            teacher_named(bad)
    with pytest.raises(UserInputError, match="world"):
        random_teacher(0, 2, world="moon")


def test_sampling_is_reproducible():
    a, b = (sample(FAMILY["random-switch"](), 1200, seed=7) for _ in range(2))
    assert all(np.array_equal(x, y) for x, y in zip(a.data.episodes, b.data.episodes))
    assert a.data.n_steps == 1200


@pytest.mark.parametrize("name", sorted(TEACHERS))
def test_teacher_as_fsc_predicts_the_truth(name):
    """The teacher written as an fsc-model of modes x observations states is the truth (the start
    of the controller-class bound below)."""
    teacher = TEACHERS[name]()
    test = sample(teacher, 600, seed=3)
    fsc = teacher_as_fsc(teacher, test.data.observations, test.data.actions)
    assert evaluate(fsc, test.data.episodes, test.distributions)["rmsd"] < 1e-12


def _class_bound(name: str, steps: int) -> tuple[float, float]:
    """Means over TRIALS (the bench's seeds) of the oracle's RMSD and of the maximum-likelihood
    controller of the family's form started at the truth (scripts/memory_bound.py)."""
    teacher = FAMILY[name]()
    world = teacher.world()
    test = sample(teacher, 3000, seed=999, world=world)
    got = []
    for trial in range(TRIALS):
        train = sample(teacher, steps, seed=1000 * trial + steps, world=world)
        got.append([evaluate(m, test.data.episodes, test.distributions)["rmsd"]
                    for m in (oracle(teacher, train), em_controller_class(teacher, train.data))])
    return tuple(np.mean(got, axis=0))


@pytest.mark.slow  # the bound of the 2x target, over trials
def test_random_switch_is_over_twice_the_oracle_even_in_the_true_class_from_the_truth():
    """Why issue 11's 2x target is not met on random-switch: its mode is not a function of the
    history, so the learner's data hold less than the oracle's, which counts at the true modes.
    The maximum-likelihood controller of the family's own form, given the number of modes and
    started at the truth, is 2.42x, 2.12x, 2.08x, 2.32x the oracle at 1000, 3000, 6000, 30000
    steps (means over 6 training sets, scripts/memory_bound.py --trials 6). Here: 6000 steps,
    the bench's 2 training sets, ratio of the mean RMSDs 2.57 (3.6 and 1.9 each), asserted
    above 2. On flip, whose mode is a function of the history, the same estimator is the oracle
    (EM keeps the truth's zeros)."""
    oracle_rmsd, bound = _class_bound("random-switch", 6000)
    assert bound > 2.0 * oracle_rmsd
    oracle_rmsd, bound = _class_bound("flip", 3000)
    assert bound == pytest.approx(oracle_rmsd, rel=1e-6)


@pytest.mark.slow  # three default fits of 3000 steps and their merges, about 15 s alone
def test_a_memory_that_counts_is_found_by_the_machines_not_by_discovery_or_merging(monkeypatch):
    """second-right-flip (a variant): the mode flips on every second right turn, so the memory is
    the mode and a count of right turns, 4 states, and the two states of a mode act alike until
    the next right turn. At 3000 steps (the bench's first two sets) the teacher's own form started
    at the truth is the oracle (its moves are a function of the history), so the data allow the
    oracle's RMSD. Discovery proposes at most 2 core tests (the truth's PPR has 4) and merging
    the histories gives fewer than 4 states at every level; the machines grown by splitting
    states (tests/test_ppr_merge.py) are what the default keeps, within twice the oracle. On the
    second set that takes every machine size as a candidate against the counts
    (``EMCandidate.add_every_machine``): the fifth's own choice among them, the fewest within one
    standard error, is 2 states, which does not beat the counts over five folds, and with it
    alone the default keeps the counts at three times the oracle (docs/ppr.md, "Every machine
    size against the counts"; 2.28 times the oracle over the bench's six sets before, 1.89
    after)."""
    import learning.ppr_select as ps
    from learning.counting import PrefixTree
    from learning.ppr_learn import PPRLearner
    from learning.ppr_merge import merge_states
    from sim.memory_teachers import bench_sets

    best, bound, default = [], [], []
    for teacher, _, trial, train, test in bench_sets("second-right-flip", [3000], 2):
        def score(model, test=test):
            return evaluate(model, test.data.episodes, test.distributions)["rmsd"]

        best.append(score(oracle(teacher, train)))
        bound.append(score(em_controller_class(teacher, train.data)))
        learner = PPRLearner().fit(train.data)
        default.append(score(learner.model_))
        assert len(learner.discovered_tests_) <= 2
        assert learner.kept_ == "machine" and learner.n_states_ == 3
        tree = PrefixTree.from_episodes(train.data)
        assert max(merge_states(tree, a).n_states for a in ps.MERGE_ALPHAS) < teacher.n_states == 4
        if trial == 1:
            monkeypatch.setattr(ps.EMCandidate, "add_every_machine",  # the fifth's one machine size
                                lambda em, merged, most: em._add(merged, em.machine_modes, most))
            fifths_choice = PPRLearner().fit(train.data)
            monkeypatch.undo()
            assert fifths_choice.kept_ == "ppr" and fifths_choice.rank_ == 1
            assert score(fifths_choice.model_) > 2.5 * best[-1] and default[-1] < 2.0 * best[-1]
    assert np.mean(bound) == pytest.approx(np.mean(best), rel=1e-3)
    assert np.mean(best) < 0.03 and np.mean(default) < 2.0 * np.mean(best)


@pytest.mark.slow  # three default fits of 3000 steps, about 20 s alone
def test_the_machines_number_of_modes_is_chosen_over_five_folds_where_the_fifth_is_not_sure(monkeypatch):
    """A teacher of 2 modes drawn at random in the ring of 2 observations (``random-2-10001-ring2``,
    a kind the learner was not built on), at 3000 steps, the bench's two sets: discovery proposes 2
    core tests, and on both sets the fifth scores the EM candidate's machine of 3 modes above
    that of 2 by more than one standard error. Its choice kept 3 states, at 2.6 and 2.1 times the
    oracle's RMSD; the machine of 2 modes learned on all the episodes is the oracle's equal. Where
    the machine is kept, five folds over the numbers the fifth is not sure of
    (``EMCandidate.modes_over_folds``) choose 2: the default keeps 2 states on both sets, within
    twice the oracle as a mean over the two (docs/ppr.md, "The machine's number of modes over
    five folds"). With the fifth's choice alone (the first set) it is not."""
    import learning.ppr_select as ps
    from learning.ppr_learn import PPRLearner
    from sim.memory_teachers import bench_sets

    asked = []
    over_folds = ps.EMCandidate.modes_over_folds

    def recorded(em, *bound):
        asked.append((em.machine_modes, over_folds(em, *bound)))
        return asked[-1][1]

    best, default = [], []
    for teacher, _, trial, train, test in bench_sets("random-2-10001-ring2", [3000], 2):
        def score(model, test=test):
            return evaluate(model, test.data.episodes, test.distributions)["rmsd"]

        best.append(score(oracle(teacher, train)))
        monkeypatch.setattr(ps.EMCandidate, "modes_over_folds", recorded)
        learner = PPRLearner().fit(train.data)
        assert asked == [(3, 2)] * (trial + 1)  # the fifth's number, the folds'
        assert len(learner.discovered_tests_) == 2 and learner.kept_ == "machine" and learner.n_states_ == 2
        default.append(score(learner.model_))
        if trial == 0:
            monkeypatch.setattr(ps.EMCandidate, "modes_over_folds", lambda em, *bound: em.machine_modes)
            fifth = PPRLearner().fit(train.data)
            assert fifth.kept_ == "machine" and fifth.n_states_ == 3
            assert score(fifth.model_) > 2.0 * best[-1]
        monkeypatch.undo()
    assert np.mean(best) < 0.03 and np.mean(default) < 2.0 * np.mean(best)


@pytest.mark.slow  # two default fits of grid steps (10,000 and 3000), about 50 s alone
def test_on_the_grid_five_folds_choose_among_the_machines_the_fifth_cannot_tell_apart(monkeypatch):
    """Teachers drawn at random in the grid world, a kind the learner was not built on; on each
    set below the default was more than twice the oracle's RMSD (2.6 and 3.5 times) for a choice
    the fifth made by a few steps.

    - ``random-3-10001-grid`` at 10,000 steps, first set: the fifth put the merged machine of 3
      states 0.4 above the machine of the mode controller of 3 modes, and
      :func:`learning.ppr_select.choose` keeps the higher of machines of one size (0.0264 learned
      on all the episodes, the oracle 0.0102). Five folds (``same_size_over_folds``) choose the
      mode controller's (docs/ppr.md, "Machines of one size over five folds").
    - ``random-4-20001-grid`` at 3000 steps, second set: the fifth's one-standard-error rule kept
      the machine of 3 modes where 4's scored above it; five folds asked towards more modes too
      (``EMCandidate.modes_over_folds``) choose 4.

    Both answers are recorded from the learner's own calls; the default is then within twice
    the oracle on each."""
    import learning.ppr_learn as pl
    import learning.ppr_select as ps
    from learning.ppr_learn import PPRLearner
    from sim.memory_teachers import bench_sets

    same_size, modes = [], []
    over_folds, of_one_size = ps.EMCandidate.modes_over_folds, pl.same_size_over_folds

    def recorded_modes(em, *bound):
        modes.append((em.machine_modes, over_folds(em, *bound)))
        return modes[-1][1]

    def recorded_size(data, depth, split, merged, key):
        same_size.append((key, of_one_size(data, depth, split, merged, key)))
        return same_size[-1][1]

    monkeypatch.setattr(ps.EMCandidate, "modes_over_folds", recorded_modes)
    monkeypatch.setattr(pl, "same_size_over_folds", recorded_size)
    for name, steps, trial, answers, states in (("random-3-10001-grid", 10000, 0, same_size,
                                                 [(min(ps.MERGE_ALPHAS), ps.ModesMachine(3))]),
                                                ("random-4-20001-grid", 3000, 1, modes, [(3, 4)])):
        teacher, _, _, train, test = list(bench_sets(name, [steps], trial + 1))[trial]
        same_size.clear()
        modes.clear()
        learner = PPRLearner().fit(train.data)
        assert answers == states  # the fifth's choice, the folds'
        assert learner.kept_ == "machine" and learner.n_states_ == teacher.pi.shape[0]
        best = evaluate(oracle(teacher, train), test.data.episodes, test.distributions)["rmsd"]
        default = evaluate(learner.model_, test.data.episodes, test.distributions)["rmsd"]
        assert best < 0.03 and default < 2.0 * best


# -- the default learner on the family (docs/ppr.md, scripts/bench_memory_teachers.py) ---------

TRIALS = 2  # means over two training sets per size; the tolerances below come from those means


@functools.cache
def _learned(name: str, steps: int) -> dict:
    """Per training set (TRIALS, seeds fixed), RMSD on 3000 fresh steps of the default learner,
    the counting model alone (refine=False, merge=False, context=False) and the oracle."""
    from learning.ppr_learn import PPRLearner

    teacher = FAMILY[name]()
    world = teacher.world()
    test = sample(teacher, 3000, seed=999, world=world)
    out: dict = {}
    for trial in range(TRIALS):
        train = sample(teacher, steps, seed=1000 * trial + steps, world=world)

        def score(model, test=test):
            return evaluate(model, test.data.episodes, test.distributions)["rmsd"]

        out.setdefault("oracle", []).append(score(oracle(teacher, train)))
        out.setdefault("default", []).append(score(PPRLearner().fit(train.data).model_))
        out.setdefault("counting", []).append(
            score(PPRLearner(refine=False, merge=False, context=False).fit(train.data).model_))
    return out


@functools.cache
def _scores(name: str, steps: int, baum_welch: bool = True) -> dict:
    """Means over TRIALS of :func:`_learned`, and of Baum-Welch with the teacher's number of
    controller states (modes x observations: an fsc-model acts from its state alone, so it
    needs the current observation in its state)."""
    from learning.baum_welch import BaumWelch

    out = dict(_learned(name, steps))
    if baum_welch:
        teacher = FAMILY[name]()
        world = teacher.world()
        test = sample(teacher, 3000, seed=999, world=world)
        for trial in range(TRIALS):
            train = sample(teacher, steps, seed=1000 * trial + steps, world=world)
            bw = BaumWelch(n_states=teacher.n_states * train.data.n_observations, n_restarts=3, max_iter=300,
                           seed=trial).fit(train.data)
            out.setdefault("baum_welch", []).append(
                evaluate(bw.model_, test.data.episodes, test.distributions)["rmsd"])
    return {k: float(np.mean(v)) for k, v in out.items()}


@pytest.mark.slow
@pytest.mark.xdist_group("memory_scores")  # one worker: the fits of _scores shared
@pytest.mark.parametrize("name", sorted(FAMILY))
def test_default_beats_baum_welch_and_counting(name):
    """At 6000 steps the default is better than Baum-Welch with the teacher's states and far
    better than counting alone (measured means, default / Baum-Welch / counting: flip
    0.015 / 0.057 / 0.055, two-back 0.011 / 0.062 / 0.085, random-switch 0.026 / 0.035 / 0.052,
    three-mode 0.015 / 0.084 / 0.146, grid-flip 0.015 / 0.050 / 0.069)."""
    s = _scores(name, 6000)
    assert s["default"] <= s["baum_welch"]
    assert s["default"] <= 0.75 * s["counting"]


DETERMINISTIC = ["flip", "two-back", "three-mode", "grid-flip"]


@pytest.mark.slow
@pytest.mark.xdist_group("memory_scores")  # one worker: the fits of _scores shared
@pytest.mark.parametrize("name, steps", [(n, 3000) for n in DETERMINISTIC]
                         + [("flip", 30_000), ("grid-flip", 30_000), ("grid-flip", 1000)])
def test_deterministic_mode_teachers_within_twice_the_oracle(name, steps):
    """The issue's target on every teacher whose mode is a function of the history (measured
    means of the ratio: 1.00 to 1.60; 1.0 where the held-out fifth keeps the merged machine in
    both training sets, whose counts per state are the oracle's). grid-flip at 1000 steps, the
    one 1000-step cell with the oracle below 0.03 and a mode that is a function of the history:
    2.12 before the machine's transitions were refitted, 1.00 after. random-switch is not: its
    mode is not a function of the history (docs/ppr.md; test_ppr_merge pins why)."""
    s = _scores(name, steps, baum_welch=False)
    assert s["oracle"] < 0.03
    assert s["default"] <= 2.0 * s["oracle"]


@pytest.mark.slow  # 20 fits of 1000 steps, about 25 s
def test_a_variant_at_1000_steps_is_within_twice_the_oracle_over_twenty_training_sets():
    """grid-observation-flip at 1000 steps, the one variant cell with the oracle below 0.03
    there (a teacher written after the learner, never used to choose a default): over the
    bench's first 20 training sets (seeds 1000 k + 1000) the default's mean RMSD is 1.44 times
    the oracle's mean 0.029, 1.53 before the mode controller also started from the merged
    machine (the bench's two sets alone: 2.09, where one set's machine has two of its
    transitions wrong, likelier on its training episodes than the teacher's, and 1.1 nats the
    difference). A sixth set kept one core test at 5 times the oracle before the five
    folds decided where more core tests are within one standard error of fewer on the fifth
    (docs/ppr.md; 1.74 over the 20 before). The 2x target leaves 0.56 of room, more than three
    standard errors of the ratio over these sets (0.15 at 1.53, by the delta method)."""
    from learning.ppr_learn import PPRLearner
    from sim.memory_teachers import bench_sets

    default, best = [], []
    for teacher, _, _, train, test in bench_sets("grid-observation-flip", [1000], 20):
        def score(model, test=test):
            return evaluate(model, test.data.episodes, test.distributions)["rmsd"]

        best.append(score(oracle(teacher, train)))
        default.append(score(PPRLearner().fit(train.data).model_))
    assert np.mean(best) < 0.03
    assert np.mean(default) <= 2.0 * np.mean(best)


@pytest.mark.slow
@pytest.mark.xdist_group("memory_scores")  # one worker: the fits of _scores shared
@pytest.mark.parametrize("name", ["flip", "three-mode", "grid-flip"])
def test_ratio_to_the_oracle_does_not_grow_with_data(name):
    """flip: 1.37 at 6000 steps, 1.43 at 30000; three-mode and grid-flip 1.00 and 1.00 (means of
    2 training sets); the 10% allows for the trial-to-trial spread of a ratio of two small
    RMSDs. two-back goes from 1.00 to 1.57 (in one training set at 30000 the held-out fifth
    prefers the refined PPR by 4 nats, even to the teacher itself: the test below) and is not
    asserted (docs/ppr.md)."""
    late, early = _scores(name, 30_000, baum_welch=False), _scores(name, 6000, baum_welch=False)
    assert late["default"] / late["oracle"] <= 1.1 * early["default"] / early["oracle"]


@pytest.mark.slow
def test_two_back_choice_at_30000_is_beyond_any_held_out_criterion():
    """Why two-back's ratio grew to 1.57 at 30000 steps: in the bench's first training set the
    refined PPR of rank 3 learned on the four fifths is more likely on the held-out fifth than
    the teacher itself (-4852.1 against -4854.7 nats; the machine, which is the oracle there,
    -4856.4), so no criterion judged on that fifth can prefer the machine; on fresh steps the
    PPR is 2.3 times the oracle's RMSD (parameter variance: 54 free parameters against 16).
    Five folds can: the fifth's preference is within ONE_TEST_MARGIN standard errors, the folds
    prefer the machine, and the default keeps it (learning.ppr_select.machine_over_ppr)."""
    from learning.episodes import EpisodeSet
    from learning.ppr_learn import PPRLearner
    from learning.ppr_select import _folds

    teacher = FAMILY["two-back"]()
    world = teacher.world()
    train = sample(teacher, 30_000, seed=30_000, world=world)
    data = train.data
    fold = _folds(len(data.episodes))
    fit = EpisodeSet(data.observations, data.actions, [e for e, f in zip(data.episodes, fold) if f != 0])
    held = [e for e, f in zip(data.episodes, fold) if f == 0]
    truth = BeliefPolicy(data.observations, data.actions, teacher.pi, teacher.T, teacher.b0)
    ppr = PPRLearner(merge=False, context=False, select_rank=False, max_core_tests=3).fit(fit).model_
    default = PPRLearner().fit(data)
    assert ppr.log_likelihood(held, floor=1e-6) > truth.log_likelihood(held, floor=1e-6)
    assert default.validation_scores_[2] > max(default.merge_scores_.values())  # the fifth: rank 3's PPR
    assert default.kept_ == "machine" and default.n_states_ == 4  # five folds: two-back's four states


def test_refinement_gradient_is_the_derivative_of_the_likelihood():
    """The back-propagation through eq. 4 and eq. 5 (learning/ppr_refine.py) against central
    differences, at a model away from the optimum where clipping is not active."""
    from learning.ppr_learn import PPRLearner
    from learning.ppr_refine import TreeLikelihood

    train = sample(FAMILY["flip"](), 2000, seed=3)
    learner = PPRLearner(refine=False, merge=False, context=False).fit(train.data)
    model = learner.model_
    f = TreeLikelihood(learner.tree_)
    rng = np.random.default_rng(0)
    m = model.m_oaq + 0.01 * rng.standard_normal(model.m_oaq.shape)
    ini = model.initial.copy()
    ini[1:] = 0.4
    _, g_ini, g_m = f.loss_and_grad(ini, m)
    h = 1e-6
    for _ in range(8):
        i = tuple(int(rng.integers(n)) for n in m.shape)
        up, down = m.copy(), m.copy()
        up[i] += h
        down[i] -= h
        numeric = (f.loss_and_grad(ini, up)[0] - f.loss_and_grad(ini, down)[0]) / (2 * h)
        assert g_m[i] == pytest.approx(numeric, rel=1e-4, abs=1e-4)
    up, down = ini.copy(), ini.copy()
    up[1] += h
    down[1] -= h
    numeric = (f.loss_and_grad(up, m)[0] - f.loss_and_grad(down, m)[0]) / (2 * h)
    assert g_ini[1] == pytest.approx(numeric, rel=1e-4, abs=1e-4)


def test_refined_model_is_a_ppr_that_runs_and_is_more_likely(tmp_path):
    """The refinement returns a PPRModel (eq. 4 and 5 as they run), saved and read back
    unchanged, with a higher training likelihood than the counting model it started from."""
    from learning.ppr import PPRModel
    from learning.ppr_learn import PPRLearner

    train = sample(FAMILY["flip"](), 3000, seed=5)
    refined = PPRLearner(merge=False, context=False).fit(train.data)  # the merged histories would win here
    counted = PPRLearner(refine=False, merge=False, context=False).fit(train.data)
    assert refined.rank_ >= 2 and refined.refine_iterations_ > 0
    eps = train.data.episodes
    assert refined.model_.log_likelihood(eps) > counted.model_.log_likelihood(eps)
    path = tmp_path / "m.json"
    refined.model_.save(path)
    back = PPRModel.load(path)
    np.testing.assert_array_equal(back.predict_episode(eps[0]), refined.model_.predict_episode(eps[0]))
    assert PPRLearner(epsilon=0.9).fit(train.data).refine_iterations_ == 0  # Algorithm 1 as is


def test_a_refinement_is_abandoned_only_above_its_bound():
    """``refine``'s screen (the second start's, ``ABANDON_RATIO``): with a bound no objective
    reaches the run is the plain run bit for bit (the check changes no iterate); with a bound
    below the objective after ``ABANDON_AFTER`` iterations it is abandoned (None), and with one
    just above that objective it runs to the end."""
    from learning.ppr_learn import PPRLearner
    from learning.ppr_refine import ABANDON_AFTER, refine

    train = sample(FAMILY["flip"](), 2000, seed=3)
    learner = PPRLearner(refine=False, merge=False, context=False).fit(train.data)
    tree, m = learner.tree_, learner.model_
    assert len(m.initial) == 2
    plain = refine(tree, m.initial, m.m_oaq, max_iter=300)
    assert plain.iterations > ABANDON_AFTER
    unbounded = refine(tree, m.initial, m.m_oaq, max_iter=300, abandon_above=np.inf)
    np.testing.assert_array_equal(unbounded.m_oaq, plain.m_oaq)
    assert unbounded.train_ll == plain.train_ll and unbounded.iterations == plain.iterations
    trace: list[float] = []
    traced = refine(tree, m.initial, m.m_oaq, max_iter=300, trace=trace)
    np.testing.assert_array_equal(traced.m_oaq, plain.m_oaq)
    assert len(trace) == plain.iterations and trace == sorted(trace, reverse=True)  # L-BFGS descends
    objective = trace[ABANDON_AFTER - 1]  # the objective the check sees
    assert refine(tree, m.initial, m.m_oaq, max_iter=300, abandon_above=0.999 * objective) is None
    kept = refine(tree, m.initial, m.m_oaq, max_iter=300, abandon_above=1.001 * objective)
    np.testing.assert_array_equal(kept.m_oaq, plain.m_oaq)


@pytest.mark.heavy  # two whole-route fits and two memory fits, about 20 s
@pytest.mark.parametrize("case", ["route", "grid-flip"])
def test_refinements_far_behind_are_abandoned_and_the_model_is_the_one_without_the_screens(case, monkeypatch):
    """The two screens of the refinement: the second start (plain least squares) abandoned where
    it is far behind the first, and the rank scan ended where the first start of 3 or more core
    tests is far behind the refined models of fewer. On a whole route of 20 repetitions both act
    (the second start never wins there) and the model is the one learned without them. Where the
    second start wins (grid-flip at 6000 steps, second training set: the memory sets' winners were
    at most 1.18 times the first start's loss after 10 iterations, the bound is 1.5) it is not
    abandoned, it still wins, and the model is again the unscreened one."""
    import learning.ppr_refine as ppr_refine
    import learning.ppr_select as ppr_select
    from learning.ppr_learn import PPRLearner
    from sim.memory_teachers import bench_sets
    from sim.rollout import pathfinding_protocol

    if case == "route":
        data = pathfinding_protocol(20, seed=101).data
    else:
        data = [s[3] for s in bench_sets("grid-flip", [6000], 2)][1].data
    calls, scans_ended = [], []
    plain_refine, plain_candidate = ppr_refine.refine, ppr_select._rank_candidate

    def recorded(*args, **kwargs):
        calls.append((kwargs.get("abandon_above"), plain_refine(*args, **kwargs)))
        return calls[-1][1]

    def candidate(*args, **kwargs):
        out = plain_candidate(*args, **kwargs)
        scans_ended.append(out is None)
        return out

    monkeypatch.setattr(ppr_refine, "refine", recorded)
    monkeypatch.setattr(ppr_select, "_rank_candidate", candidate)
    screened = PPRLearner().fit(data).model_
    # a second start is the call whose bound is ABANDON_RATIO times the loss of the call before
    seconds = [(first.train_ll, out) for (_, first), (bound, out) in zip(calls, calls[1:])
               if first is not None and bound == ppr_refine.ABANDON_RATIO * max(-first.train_ll, 0.0)]
    abandoned = sum(out is None for _, out in seconds)
    second_won = sum(out is not None and out.train_ll > first for first, out in seconds)
    ended = sum(scans_ended)
    monkeypatch.setattr(ppr_refine, "ABANDON_RATIO", np.inf)
    monkeypatch.setattr(ppr_select, "ABANDON_RATIO", np.inf)
    unscreened = PPRLearner().fit(data).model_
    assert screened.core_tests == unscreened.core_tests
    np.testing.assert_array_equal(screened.m_oaq, unscreened.m_oaq)
    if case == "route":
        assert abandoned >= 1 and second_won == 0 and ended >= 1
    else:
        assert abandoned == 0 and second_won >= 1 and ended == 0


@pytest.mark.slow  # 36 fits: the rule's false-keep rate on the null family
def test_one_core_test_never_keeps_the_context_on_reactive_teachers(monkeypatch):
    """Where discovery proposes one core test the context controller is scored against the counts
    per observation and must win by ONE_TEST_MARGIN standard errors over five folds. On reactive
    teachers (the family's null: three worlds, six policies, two sizes) it never does: the
    default stays the per-observation counts, the very model of ``context=False``. In 19 of
    these 36 fits the controller scores higher on the fixed fifth (in some beyond one standard
    error, as on about one in six of Figure 3's obstacle fits), so the folds are asked; they
    refuse it every time. (With 3000 steps too, 26 of 54.)"""
    import learning.ppr_learn as ppr_learn
    from sim.memory_teachers import reactive_null

    verdicts = []
    check = ppr_learn.beats_counts_over_folds

    def recorded(*args):
        verdicts.append(check(*args))
        return verdicts[-1]

    monkeypatch.setattr(ppr_learn, "beats_counts_over_folds", recorded)
    for world, seed, steps, data in reactive_null((300, 1000)):
        default = ppr_learn.PPRLearner().fit(data)
        assert default.kept_ == "ppr" and default.rank_ == 1, (world, seed, steps, default.kept_)
        np.testing.assert_array_equal(default.model_.m_oaq, ppr_learn.PPRLearner(context=False).fit(data).model_.m_oaq)
    assert len(verdicts) >= 15 and not any(verdicts)


def test_the_mode_controller_starts_from_the_merged_machine_too():
    """grid-observation-flip at 1000 steps, the bench's 19th training set (seed 19000): EM from
    its three random starts stops at -727.3 nats and predicts at 0.0875 (the oracle 0.0324);
    from the merged machine of two states, the deterministic case of the same form, it reaches
    -711.8 and 0.0424, and the EM candidate keeps that fit. On reactive data merging gives one
    state and there is no machine start."""
    from learning.baum_welch import ModeControllerEM
    from learning.ppr_select import (
        EM_MAX_ITER,
        EM_RESTARTS,
        EM_SEED,
        EM_SMOOTHING,
        EM_TOL,
        ModesFromMachine,
        em_controller,
        machine_start,
    )
    from learning.ppr_variants import fsc_to_ppr
    from sim.rollout import obstacle_protocol

    teacher = TEACHERS["grid-observation-flip"]()
    world = teacher.world()
    train = sample(teacher, 1000, seed=19000, world=world)
    test = sample(teacher, 3000, seed=999, world=world)
    b0, pi, T = machine_start(train.data, 2)
    assert b0.shape == (2,) and pi.shape == (2 * 3, 3) and T.shape == (2, 3, 3, 2)
    for p in (b0, pi, T):
        assert (p > 0).all()
        np.testing.assert_allclose(p.sum(axis=-1), 1.0)
    random_only = ModeControllerEM(n_modes=2, n_restarts=EM_RESTARTS, max_iter=EM_MAX_ITER, tol=EM_TOL,
                                   smoothing=EM_SMOOTHING, seed=EM_SEED).fit(train.data)
    both = ModesFromMachine().fit(train.data)
    assert both.log_likelihood_ > random_only.log_likelihood_ + 10.0

    def rmsd(model):
        return evaluate(model, test.data.episodes, test.distributions)["rmsd"]

    best = rmsd(oracle(teacher, train))
    assert rmsd(fsc_to_ppr(random_only.model_)) > 2.0 * best
    assert rmsd(em_controller(train.data)[0]) < 1.5 * best
    assert machine_start(obstacle_protocol(600, 7).data, 2) is None


def test_one_core_test_keeps_memory_where_the_teacher_has_it():
    """three-mode at 1000 steps: discovery proposes one core test, yet candidates with memory
    beat the counts beyond the margin over five folds. Without the EM candidates the context
    controller is kept and predicts better than the counts; by default the machine made from the
    mode controller of three modes (the fifth's choice of its number of modes) has the largest
    five-fold gain, is kept, and predicts at the oracle's RMSD (measured: 0.0265, the same to
    1e-15; the mode controller of two modes this candidate was before, 1.5 times it)."""
    from learning.ppr_learn import PPRLearner
    from learning.ppr_select import ModesMachine

    teacher = FAMILY["three-mode"]()
    w = teacher.world()
    train = sample(teacher, 1000, seed=1000, world=w)
    data = train.data
    test = sample(teacher, 3000, seed=999, world=w)
    default, no_em, counts = PPRLearner().fit(data), PPRLearner(em=False).fit(data), PPRLearner(context=False, em=False).fit(data)
    assert counts.rank_ == 1 and no_em.kept_ == "context" and no_em.rank_ > 1
    assert default.kept_ == "machine" and default.merge_alpha_ == ModesMachine(3) and default.n_states_ == 3
    rmsd = [evaluate(m.model_, test.data.episodes, test.distributions)["rmsd"] for m in (default, no_em, counts)]
    assert rmsd[1] < 0.95 * rmsd[2] and rmsd[0] < rmsd[1]
    assert rmsd[0] < 1.05 * evaluate(oracle(teacher, train), test.data.episodes, test.distributions)["rmsd"]


def test_one_core_test_keeps_the_em_controller_where_the_mode_switches_at_random():
    """random-switch at 1000 steps (the bench's second training set): discovery proposes one core
    test, no merged machine (deterministic in the history) beats the counts by the margin, and
    EM's mode controller of two modes does, by more than the context controller (which the
    quadratic score also confirms here): kept, it predicts at 0.052 where the counts do at 0.145
    (Baum-Welch told the teacher's states: 0.074; the free FSC of 6 states this candidate was
    before: 0.084). It is seeded: a second fit gives the same model."""
    from learning.ppr_learn import PPRLearner

    teacher = FAMILY["random-switch"]()
    w = teacher.world()
    data = sample(teacher, 1000, seed=2000, world=w).data
    test = sample(teacher, 3000, seed=999, world=w)
    default = PPRLearner().fit(data)
    counts = PPRLearner(em=False, context=False, merge=False).fit(data)
    assert counts.kept_ == "ppr" and counts.rank_ == 1
    assert default.kept_ == "em"
    rmsd = [evaluate(m.model_, test.data.episodes, test.distributions)["rmsd"] for m in (default, counts)]
    assert rmsd[0] < 0.4 * rmsd[1]
    np.testing.assert_array_equal(PPRLearner().fit(data).model_.m_oaq, default.model_.m_oaq)


@pytest.mark.slow
def test_the_em_candidates_are_refused_on_the_reactive_null_at_3000_and_6000_steps():
    """The family's null (three worlds, six policies) at 3000 and 6000 steps: the EM candidates
    (the mode controller and the machine made from it, each with the number of modes the fifth
    picks) are tried on every one of these 36 sets, and the default must still be the
    per-observation counts, the model of ``context=False``, on every one."""
    import learning.ppr_select as ps
    from learning.ppr_learn import PPRLearner
    from sim.memory_teachers import reactive_null

    tried = 0
    for world, seed, steps, data in reactive_null((3000, 6000)):
        tried += ps.em_tried(data)
        default = PPRLearner().fit(data)
        assert default.kept_ == "ppr" and default.rank_ == 1, (world, seed, steps, default.kept_)
        np.testing.assert_array_equal(default.model_.m_oaq, PPRLearner(context=False).fit(data).model_.m_oaq)
    assert tried == 36


@pytest.mark.slow
@pytest.mark.parametrize("p_switch, length", [(0.02, 10), (0.05, 8)])
def test_slow_random_switches_at_3000_steps_are_learned_as_baum_welch_learns_them(monkeypatch, p_switch, length):
    """Modes that switch at random, slower than random-switch's, at 3000 steps (three training
    sets each): discovery mostly proposes one core test, and only EM's controller carries such a
    mode. Under the EM candidate's old work cap (100,000; these data are 108,000) it was never
    tried and the default kept the context controller, worse than Baum-Welch told the teacher's
    states (measured means: 0.0955 and 0.0891 against 0.0701 and 0.0604); with the cap at
    500,000 the candidate is kept and the default was Baum-Welch's equal with the free FSC of 6
    states (0.0700, 0.0603); the mode controller that replaced it, of the teacher's own form, is
    far better than Baum-Welch (0.0282 and 0.0319)."""
    import learning.ppr_select as ps
    from learning.baum_welch import BaumWelch
    from learning.ppr_learn import PPRLearner
    from sim.memory_teachers import random_switch_teacher

    teacher = random_switch_teacher(p_switch, length)
    world = teacher.world()
    test = sample(teacher, 3000, seed=999, world=world)
    got = []
    for trial in range(3):
        data = sample(teacher, 3000, seed=7000 + 1000 * trial + 3000, world=world).data
        assert ps.em_work(data, 2) > 40_000
        bw = BaumWelch(n_states=6, n_restarts=3, max_iter=300, seed=trial).fit(data)
        default = PPRLearner().fit(data)
        with monkeypatch.context() as m:
            m.setattr(ps, "EM_MAX_WORK", 40_000)  # below these data's work: never tried
            capped = PPRLearner().fit(data)
        got.append([evaluate(x, test.data.episodes, test.distributions)["rmsd"]
                    for x in (default.model_, bw.model_, capped.model_)])
    default, baum_welch, capped = np.mean(got, axis=0)
    assert default <= 0.6 * baum_welch
    assert default <= 0.8 * capped


@pytest.mark.slow
def test_the_quadratic_score_keeps_what_predicts_better_where_the_log_score_is_carried_by_steps_called_impossible():
    """Why the fifth is scored by the quadratic score (docs/ppr.md, "The held-out score"). On
    three-back at 3000 steps (a variant, never used to choose a default), second set of the
    bench: the strict level's four core tests predict the teacher better than the looser
    order's best prefix of two (RMSD 0.097 against 0.156, each learned on all the data), yet
    the log score on the fifth put them 64 nats lower, because seven held-out steps the strict
    model calls impossible (at most 1e-6, eq. 5's clipping at 0) cost it 88 nats; on the other
    steps it is ahead by 24. The quadratic score, bounded at 2 a step, ranks them as the RMSD
    does. (The default, scored so, kept a refined PPR on both sets, 0.0945 and 0.0971, 3.9 times
    the oracle's, where with the log score it kept the context controller of (o, a) steps at
    0.134 and 0.133; it now keeps contexts of observations alone, the next test.)"""
    from learning.counting import PrefixTree
    from learning.policy_matrix import columns_for
    from learning.ppr import PPRModel
    from learning.ppr_discovery import discover
    from learning.ppr_learn import PPRLearner
    from learning.ppr_select import _rank_candidate, held_out_scores, held_out_split
    from learning.tree_filter import filter_states, node_log_probs
    from sim.memory_teachers import bench_sets

    sets = list(bench_sets("three-back", [3000], 2))
    teacher, _, _, train, test = sets[1]
    data, learner = train.data, PPRLearner()
    tree, split = PrefixTree.from_episodes(data), held_out_split(data, None)
    fit_tree, val_tree = split
    loose, strict = (list(discover(tree, learner.method, None, learner.max_history, learner.max_test,
                                   learner.max_core_tests, a).core_tests) for a in (0.2, learner.alpha))
    assert strict != loose[:len(strict)] and max(len(t) for t in strict) == 3

    def on_the_fifth(tests):
        initial, m_oa, m_oaq, _, _ = _rank_candidate(fit_tree, columns_for(fit_tree, tests), len(tests),
                                                     learner.max_history, learner.refit_iterations,
                                                     learner.refine_iterations, True)
        log = node_log_probs(val_tree, m_oa, filter_states(val_tree, initial, m_oa, m_oaq), floor=1e-6)
        return log, held_out_scores(val_tree, initial, m_oa, m_oaq)

    def on_all_the_data(tests):
        initial, m_oa, m_oaq, _, _ = _rank_candidate(tree, columns_for(tree, tests), len(tests), learner.max_history,
                                                     learner.refit_iterations, learner.refine_iterations, True)
        model = PPRModel(data.observations, data.actions, [list(t) for t in tests], initial, m_oa, m_oaq)
        return evaluate(model, test.data.episodes, test.distributions)["rmsd"]

    w = val_tree.count.astype(float)
    (log_s, quad_s), (log_p, quad_p) = on_the_fifth(strict), on_the_fifth(loose[:2])
    gain = w * (log_s - log_p)
    impossible = log_s <= np.log(1e-6) + 1e-9
    assert gain.sum() < -40 and 3 <= impossible.sum() <= 12  # the log score: the prefix, by 64 nats
    assert gain[impossible].sum() < gain.sum() and gain[~impossible].sum() > 10  # ... carried by those steps
    assert float((w * (quad_s - quad_p)).sum()) > 0  # the quadratic score: the strict tests
    assert on_all_the_data(strict) < 0.8 * on_all_the_data(loose[:2])  # ... which predict better


@pytest.mark.slow
@pytest.mark.parametrize("name,steps", [("three-back", 3000), ("three-back", 10000), ("two-back", 1000)])
def test_a_memory_of_what_was_perceived_is_learned_by_contexts_of_observations_alone(name, steps):
    """Teachers whose state is the observations of the last few steps (three-back, a variant never
    used to choose a default, and two-back): the context candidate with contexts of observations
    alone, |O|^k of them for k steps of memory, is kept on both of the bench's sets and brings
    the default within twice the oracle (three-back at 3000 steps 3.89 -> 1.65 times, two-back
    at 1000 steps 3.37 -> 1.39, means over the two sets; docs/ppr.md, "Contexts of observations
    alone"), where the refined PPR of 4 core tests or the contexts of (o, a) steps, |O||A| times
    more a step back, were kept before. At 10,000 steps three-back kept the strict level's four
    core tests (a candidate since retired) at 1.81 times; the contexts are kept there now, at
    1.56 times (0.0252 and 0.0233 against the oracle's 0.0179 and 0.0132), so its ratio no longer
    grows from 3000 steps. Asserted: the issue's 2x, on the mean over the two sets. On two-back at
    1000 steps the second set keeps the machine made from the mode controller of four modes (1.80
    times the oracle against 1.53 with the contexts; mean over the two sets 1.51)."""
    from learning.ppr_learn import PPRLearner
    from sim.memory_teachers import bench_sets

    got = []
    for trial, (teacher, _, _, train, test) in enumerate(bench_sets(name, [steps], 2)):
        learner = PPRLearner().fit(train.data)
        assert learner.kept_ == ("machine" if (name, steps, trial) == ("two-back", 1000, 1) else "context")
        got.append([evaluate(m, test.data.episodes, test.distributions)["rmsd"]
                    for m in (learner.model_, oracle(teacher, train))])
    default, best = np.mean(got, axis=0)
    assert default <= 2.0 * best


def test_the_scripts_name_teachers_and_sizes_or_say_what_is_wrong():
    from learning.errors import UserInputError
    from sim.memory_teachers import family_names, step_counts

    assert family_names("flip,random-switch") == ["flip", "random-switch"]
    assert step_counts("1000,3000") == [1000, 3000]
    for bad, call in (("flip,nope", family_names), ("1000,x", step_counts), ("0", step_counts)):
        with pytest.raises(UserInputError, match="nope|integers|at least 1"):
            call(bad)


@pytest.mark.slow
def test_the_mode_controller_replaces_the_refined_ppr_where_the_mode_switches_at_random():
    """slow-switch at 3000 steps (the bench's two sets): discovery keeps two core tests and the
    refined PPR predicts at 0.035 and 0.055, 2.6 and 2.9 times the oracle, near its class's
    bound (docs/ppr.md, "The mode controller"). The mode controller of two modes is kept on both:
    on the first it beats the PPR over five folds by 3.2 standard errors, on the second five
    folds cannot tell them (0.2 standard errors) and it is the simpler. Mean over the two sets:
    0.026, 1.6 times the oracle (issue 11's 2x; 2.46 when the second kept the PPR). At 10,000
    steps it is kept on both sets too (the first's fifth had the PPR ahead by 1.1 standard
    errors, not sure enough to refuse it without the folds): 1.9 times the oracle, 2.1 when the
    first kept the PPR. On grid-flip at 1000 steps (first set), whose mode is a function of the history, the
    machine at the oracle's RMSD is kept: the mode controller is not judged against machines
    where several core tests are kept (merged on a fold's four fifths, this one lost five folds
    to it)."""
    from learning.ppr_learn import PPRLearner
    from sim.memory_teachers import bench_sets

    got = []
    for teacher, _, _, train, test in bench_sets("slow-switch", [3000], 2):
        default, without = PPRLearner().fit(train.data), PPRLearner(em=False).fit(train.data)
        assert default.kept_ == "em" and without.kept_ == "ppr" and without.rank_ == 2
        got.append([evaluate(m, test.data.episodes, test.distributions)["rmsd"]
                    for m in (default.model_, without.model_, oracle(teacher, train))])
    got = np.mean(got, axis=0)
    assert got[0] < 0.75 * got[1] and got[0] < 2.0 * got[2]
    got = []
    for teacher, _, _, train, test in bench_sets("slow-switch", [10000], 2):
        default = PPRLearner().fit(train.data)
        assert default.kept_ == "em"
        got.append([evaluate(m, test.data.episodes, test.distributions)["rmsd"]
                    for m in (default.model_, oracle(teacher, train))])
    got = np.mean(got, axis=0)
    assert got[0] < 2.0 * got[1]

    (teacher, _, _, train, test), = [s for s in bench_sets("grid-flip", [1000], 1)]
    default = PPRLearner().fit(train.data)
    assert default.kept_ == "machine"
    got = [evaluate(m, test.data.episodes, test.distributions)["rmsd"] for m in (default.model_, oracle(teacher, train))]
    assert got[0] <= 1.01 * got[1]
