"""Baum-Welch for FSCs: hmmlearn as the oracle, brute-force enumeration, monotone EM, quality."""

from __future__ import annotations

import itertools
import os

import numpy as np
import pytest
from hmmlearn import hmm  # the oracle (in the test extra)

from learning import forward_backward
from learning.baum_welch import BaumWelch, e_step_log_likelihood
from learning.episodes import EpisodeSet
from learning.errors import UserInputError
from learning.fsc import FSCModel
from learning.policy import PolicyModel


# ----------------------------------------------------------------------------- helpers
def random_data(rng, n_episodes, max_len, n_obs, n_act, min_len=1) -> EpisodeSet:
    lengths = rng.integers(min_len, max_len + 1, size=n_episodes)
    episodes = [np.stack([rng.integers(0, n_obs, n), rng.integers(0, n_act, n)], axis=1) for n in lengths]
    return EpisodeSet([f"o{i}" for i in range(n_obs)], [f"a{i}" for i in range(n_act)], episodes)


def random_params(rng, k, n_obs, n_act):
    return (
        rng.dirichlet(np.ones(k), size=n_obs),
        rng.dirichlet(np.ones(n_act), size=k),
        rng.dirichlet(np.ones(k), size=(k, n_act, n_obs)),
    )


def as_hmm_input(data: EpisodeSet):
    """hmmlearn's layout: the action symbols concatenated, one column, with the lengths."""
    episodes = [e for e in data.episodes if len(e)]
    return np.concatenate([e[:, 1] for e in episodes])[:, None], np.array([len(e) for e in episodes])


def paths(m_initial, m_psi, m_eta, episode):
    """Every controller path through ``episode`` with its joint probability with the actions."""
    k = m_psi.shape[0]
    for path in itertools.product(range(k), repeat=len(episode)):
        p = m_initial[episode[0, 0], path[0]] * m_psi[path[0], episode[0, 1]]
        for j in range(1, len(episode)):
            p *= m_eta[path[j - 1], episode[j - 1, 1], episode[j, 0], path[j]] * m_psi[path[j], episode[j, 1]]
        yield path, p


def brute_log_likelihood(params, data) -> float:
    return float(sum(np.log(sum(p for _, p in paths(*params, e))) for e in data.episodes if len(e)))


def brute_m_step(params, data):
    """One maximum-likelihood M-step from expected counts computed by enumerating paths."""
    initial, psi, eta = (np.zeros_like(x) for x in params)
    for e in data.episodes:
        if not len(e):
            continue
        weighted = list(paths(*params, e))
        z = sum(p for _, p in weighted)
        for path, p in weighted:
            w = p / z
            initial[e[0, 0], path[0]] += w
            for j, s in enumerate(path):
                psi[s, e[j, 1]] += w
                if j + 1 < len(path):
                    eta[s, e[j, 1], e[j + 1, 0], path[j + 1]] += w
    def norm(x):
        t = x.sum(axis=-1, keepdims=True)
        return np.where(t > 0, x / np.where(t > 0, t, 1), 1 / x.shape[-1])
    return norm(initial), norm(psi), norm(eta)


# ------------------------------------------------------------------- hmmlearn oracle
def hmm_case(seed, n_episodes=150, max_len=9, k=3, n_act=3):
    rng = np.random.default_rng(seed)
    data = random_data(rng, n_episodes, max_len, 1, n_act)
    start = rng.dirichlet(np.ones(k))
    trans = rng.dirichlet(np.ones(k), size=k)
    emis = rng.dirichlet(np.ones(n_act), size=k)
    return data, start, trans, emis


@pytest.mark.parametrize("implementation", ["scaling", "log"])
@pytest.mark.parametrize("smoothing", [0.0, 0.5])
def test_tied_one_symbol_em_equals_hmmlearn(implementation, smoothing):
    data, start, trans, emis = hmm_case(seed=11)
    k, n_act = emis.shape
    oracle = hmm.CategoricalHMM(
        n_components=k, n_features=n_act, n_iter=50, tol=-np.inf, init_params="", params="ste",
        implementation=implementation, startprob_prior=1.0 + smoothing,
        transmat_prior=1.0 + smoothing, emissionprob_prior=1.0 + smoothing,
    )
    oracle.startprob_, oracle.transmat_, oracle.emissionprob_ = start.copy(), trans.copy(), emis.copy()
    x, lengths = as_hmm_input(data)
    oracle.fit(x, lengths)
    # hmmlearn's monitor records the log-likelihood of each iteration's E-step, before its M-step
    expected = np.array(oracle.monitor_.history)
    assert len(expected) == 50

    eta = np.repeat(trans[:, None, None, :], n_act, axis=1)  # (K, A, 1, K), the same for each action
    bw = BaumWelch(
        n_states=k, max_iter=50, tol=-np.inf, smoothing=smoothing, tied_transitions=True,
        init=(start[None, :], emis, eta),
    ).fit(data)
    assert bw.n_iter_ == 50 and not bw.converged_
    np.testing.assert_allclose(bw.history_, expected, rtol=1e-8, atol=0)
    m = bw.model_
    np.testing.assert_allclose(m.initial[0], oracle.startprob_, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(m.psi, oracle.emissionprob_, rtol=1e-8, atol=1e-12)
    for a in range(n_act):
        np.testing.assert_allclose(m.eta[:, a, 0, :], oracle.transmat_, rtol=1e-8, atol=1e-12)
    # the final model's likelihood is hmmlearn's score of its final parameters
    assert bw.log_likelihood_ == pytest.approx(oracle.score(x, lengths), rel=1e-10)


def test_long_episodes_equal_hmmlearn():
    """Episodes longer than the normalisation period (8 steps) and of many lengths."""
    rng = np.random.default_rng(12)
    data = random_data(rng, 40, 120, 1, 3)
    start = rng.dirichlet(np.ones(3))
    trans = rng.dirichlet(np.ones(3), size=3)
    emis = rng.dirichlet(np.ones(3), size=3)
    oracle = hmm.CategoricalHMM(n_components=3, n_features=3, n_iter=20, tol=-np.inf,
                                init_params="", params="ste")
    oracle.startprob_, oracle.transmat_, oracle.emissionprob_ = start.copy(), trans.copy(), emis.copy()
    x, lengths = as_hmm_input(data)
    oracle.fit(x, lengths)
    eta = np.repeat(trans[:, None, None, :], 3, axis=1)
    bw = BaumWelch(n_states=3, max_iter=20, tol=-np.inf, smoothing=0.0, tied_transitions=True,
                   init=(start[None, :], emis, eta)).fit(data)
    np.testing.assert_allclose(bw.history_, oracle.monitor_.history, rtol=1e-8, atol=0)
    np.testing.assert_allclose(bw.model_.psi, oracle.emissionprob_, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(bw.model_.eta[:, 1, 0], oracle.transmat_, rtol=1e-8, atol=1e-12)


def test_tiny_probabilities_take_the_careful_pass_and_stay_exact(monkeypatch):
    """Actions of probability 1e-30 in a row push the sums below 1e-200 between two
    normalisations: the E-step redoes the group normalising every step, and agrees with the
    filter's step-by-step likelihood."""
    psi = np.array([[1 - 1e-30, 1e-30], [1 - 2e-30, 2e-30]])
    initial = np.array([[0.9, 0.1]])
    eta = np.full((2, 2, 1, 2), 0.5)
    eta[:, :, 0, :] = [[0.99, 0.01], [0.01, 0.99]]
    model = FSCModel(["o"], ["a", "b"], initial, psi, eta)
    episodes = [np.array([[0, 1]] * 12), np.array([[0, 0], [0, 1], [0, 1], [0, 0]] * 6)]
    data = EpisodeSet(["o"], ["a", "b"], episodes)
    expected = PolicyModel.log_likelihood(model, episodes)
    assert expected < -1000
    periods = []
    original = forward_backward._passes

    def spy(*args):
        periods.append(args[4])
        return original(*args)

    monkeypatch.setattr(forward_backward, "_passes", spy)
    assert e_step_log_likelihood(model, data) == pytest.approx(expected, rel=1e-12)
    assert 1 in periods  # the careful pass did run
    bw = BaumWelch(n_states=2, max_iter=3, tol=-np.inf, smoothing=0.0, init=model).fit(data)
    assert bw.history_[0] == pytest.approx(expected, rel=1e-12)
    assert np.all(np.diff(bw.history_) >= 0)


def test_impossible_data_gives_minus_infinity_not_a_crash():
    model = FSCModel(["o"], ["a", "b"], [[1.0]], [[1.0, 0.0]], np.ones((1, 2, 1, 1)))
    data = EpisodeSet(["o"], ["a", "b"], [np.array([[0, 0], [0, 1]]), np.array([[0, 0]])])
    assert e_step_log_likelihood(model, data) == -np.inf
    bw = BaumWelch(n_states=1, max_iter=2, tol=-np.inf, init=model, smoothing=1.0).fit(data)
    assert np.isfinite(bw.log_likelihood_)  # the smoothed M-step makes the data possible again


def pair_hmm(initial, psi, eta, n_act):
    """The FSC over one observation symbol as an HMM whose hidden state is z_i = (s_i, a_i).

    z_1 = (s, a) with Pr = initial[0, s] psi[s, a]; (s, a) -> (s', a') with
    eta[s, a, 0, s'] psi[s', a']; z emits its action a with probability 1.
    """
    k = psi.shape[0]
    start = (initial[0][:, None] * psi).ravel()
    trans = (eta[:, :, 0, :, None] * psi[None, None, :, :]).reshape(k * n_act, k * n_act)
    emis = np.tile(np.eye(n_act), (k, 1))
    model = hmm.CategoricalHMM(n_components=k * n_act, n_features=n_act, init_params="", params="")
    model.startprob_, model.transmat_, model.emissionprob_ = start, trans, emis
    return model


@pytest.mark.parametrize("seed", [0, 1])
def test_action_dependent_e_step_equals_hmmlearn_pair_hmm(seed):
    rng = np.random.default_rng(seed)
    k, n_act = 3, 3
    data = random_data(rng, 120, 10, 1, n_act)
    params = random_params(rng, k, 1, n_act)
    x, lengths = as_hmm_input(data)
    # at a random start and after EM has moved the parameters somewhere data-shaped
    bw = BaumWelch(n_states=k, max_iter=5, tol=-np.inf, init=params).fit(data)
    for p in (params, (bw.model_.initial, bw.model_.psi, bw.model_.eta)):
        ours = e_step_log_likelihood(FSCModel(data.observations, data.actions, *p), data)
        assert ours == pytest.approx(pair_hmm(*p, n_act).score(x, lengths), rel=1e-10)
    assert bw.history_[0] == pytest.approx(pair_hmm(*params, n_act).score(x, lengths), rel=1e-10)


# ------------------------------------------------------------------------ brute force
@pytest.mark.parametrize(("seed", "k", "n_obs"), [(0, 2, 2), (1, 3, 2), (2, 3, 3), (3, 1, 2)])
def test_likelihood_and_m_step_equal_brute_force(seed, k, n_obs):
    rng = np.random.default_rng(seed)
    data = random_data(rng, 25, 5, n_obs, 3, min_len=0)
    params = random_params(rng, k, n_obs, 3)
    expected = brute_log_likelihood(params, data)
    model = FSCModel(data.observations, data.actions, *params)
    assert e_step_log_likelihood(model, data) == pytest.approx(expected, rel=1e-12)
    assert model.log_likelihood(data.episodes) == pytest.approx(expected, rel=1e-12)
    assert PolicyModel.log_likelihood(model, data.episodes) == pytest.approx(expected, rel=1e-12)
    bw = BaumWelch(n_states=k, max_iter=1, tol=-np.inf, smoothing=0.0, init=params).fit(data)
    assert bw.history_[0] == pytest.approx(expected, rel=1e-12)
    for ours, theirs in zip((bw.model_.initial, bw.model_.psi, bw.model_.eta), brute_m_step(params, data)):
        np.testing.assert_allclose(ours, theirs, rtol=1e-10, atol=1e-13)


# ---------------------------------------------------------------------- the EM loop
@pytest.mark.parametrize("tied", [False, True])
def test_likelihood_never_decreases_without_smoothing(tied):
    rng = np.random.default_rng(5)
    data = random_data(rng, 300, 6, 3, 3)
    bw = BaumWelch(n_states=3, n_restarts=3, max_iter=150, tol=-np.inf, smoothing=0.0, seed=4, tied_transitions=tied).fit(data)
    for run in bw.restarts_:
        h = np.array(run.history)
        assert len(h) == run.n_iter == 150
        assert np.all(np.diff(h) >= -1e-9 * np.abs(h[1:]))
        assert h[-1] > h[0] + 1.0  # EM did move
        assert run.log_likelihood >= h[-1] - 1e-9 * abs(h[-1])
    assert bw.history_ == bw.restarts_[bw.best_restart_].history
    if tied:
        assert np.allclose(bw.model_.eta, bw.model_.eta[:, :1])


def test_restarts_keep_the_best_and_seeds_reproduce():
    rng = np.random.default_rng(6)
    data = random_data(rng, 200, 4, 3, 3)
    a = BaumWelch(n_states=3, n_restarts=4, max_iter=60, seed=3).fit(data)
    b = BaumWelch(n_states=3, n_restarts=4, max_iter=60, seed=3).fit(data)
    c = BaumWelch(n_states=3, n_restarts=4, max_iter=60, seed=4).fit(data)
    assert len(a.restarts_) == 4
    assert a.log_likelihood_ == max(r.log_likelihood for r in a.restarts_)
    assert a.log_likelihood_ == pytest.approx(a.score(data), rel=1e-12)
    assert a.log_likelihood_ == b.log_likelihood_
    np.testing.assert_array_equal(a.model_.eta, b.model_.eta)
    assert [r.log_likelihood for r in a.restarts_] != [r.log_likelihood for r in c.restarts_]
    assert len({r.log_likelihood for r in a.restarts_}) > 1  # the starts differ


def test_tolerance_stops_early_and_constructor_args_are_kept():
    rng = np.random.default_rng(7)
    data = random_data(rng, 200, 4, 2, 3)
    bw = BaumWelch(n_states=2, n_restarts=1, max_iter=5000, tol=1e-4, smoothing=0.0, seed=0)
    bw.fit(data)
    assert bw.converged_ and bw.n_iter_ < 5000
    h = bw.history_
    assert (h[-1] - h[-2]) / data.n_steps < 1e-4 <= (h[-2] - h[-3]) / data.n_steps
    assert bw.n_steps_ == data.n_steps
    assert (bw.n_states, bw.max_iter, bw.tol, bw.seed, bw.init) == (2, 5000, 1e-4, 0, None)


def test_merging_duplicates_is_exact():
    rng = np.random.default_rng(8)
    data = random_data(rng, 600, 3, 3, 3, min_len=2)  # many repeated episodes
    args = dict(n_states=3, max_iter=30, tol=-np.inf, seed=1, n_restarts=1)
    merged = BaumWelch(**args).fit(data)
    plain = BaumWelch(merge_duplicates=False, **args).fit(data)
    np.testing.assert_allclose(merged.history_, plain.history_, rtol=1e-12)
    np.testing.assert_allclose(merged.model_.eta, plain.model_.eta, rtol=1e-9, atol=1e-12)


def test_smoothing_keeps_every_probability_positive():
    data = EpisodeSet(["o0", "o1"], ["a0", "a1", "a2"], [np.array([[0, 0], [0, 0]])] * 20)
    bw = BaumWelch(n_states=2, n_restarts=1, smoothing=1.0, seed=0).fit(data)
    for table in (bw.model_.initial, bw.model_.psi, bw.model_.eta):
        assert np.all(table > 0)


def test_bad_input_is_a_user_error():
    empty = EpisodeSet(["o"], ["a"], [np.zeros((0, 2), dtype=np.int64)])
    with pytest.raises(UserInputError, match="no steps"):
        BaumWelch().fit(empty)
    data = EpisodeSet(["o"], ["a", "b"], [np.array([[0, 1]])])
    for kwargs, message in [
        (dict(n_states=0), "states"), (dict(n_restarts=0), "restarts"),
        (dict(max_iter=0), "iteration"), (dict(smoothing=-1.0), "smoothing"),
    ]:
        with pytest.raises(UserInputError, match=message):
            BaumWelch(**kwargs).fit(data)
    with pytest.raises(UserInputError, match="action id"):
        BaumWelch().fit(EpisodeSet(["o"], ["a", "b"], [np.array([[0, 2]])]))


# --------------------------------------------------------------------------- quality
def rmsd(model: FSCModel, rollout) -> float:
    """docs/spec.md section 5, the model reset at each cut."""
    errors = [(model.predict_episode(e) - d) ** 2 for e, d in zip(rollout.data.episodes, rollout.distributions)]
    return float(np.sqrt(np.mean(np.concatenate(errors))))


def synthetic_obstacle_stream(steps, rng):
    """A reactive teacher on a made-up observation chain (no simulator): clear tends to near
    after forward, near to ahead, turns tend back to clear. Cut into 3-step episodes."""
    psi = np.array([[0.8, 0.1, 0.1], [0.1, 0.45, 0.45], [0.0, 0.5, 0.5]])
    move = np.array([  # Pr(o' | o, a): forward then turns
        [[0.7, 0.3, 0.0], [0.0, 0.2, 0.8], [0.0, 0.0, 1.0]],
        [[0.8, 0.2, 0.0], [0.6, 0.3, 0.1], [0.5, 0.3, 0.2]],
        [[0.8, 0.2, 0.0], [0.6, 0.3, 0.1], [0.5, 0.3, 0.2]],
    ])
    o = int(rng.integers(3))
    obs, acts = [], []
    for _ in range(steps):
        a = int(rng.choice(3, p=psi[o]))
        obs.append(o)
        acts.append(a)
        o = int(rng.choice(3, p=move[a, o]))
    x = np.stack([obs, acts], axis=1)
    episodes = [x[i : i + 3] for i in range(0, steps, 3)]
    return EpisodeSet(["clear", "near", "ahead"], ["forward", "left", "right"], episodes), [psi[e[:, 0]] for e in episodes]


def test_learns_a_reactive_teacher_on_synthetic_data():
    rng = np.random.default_rng(9)
    train, _ = synthetic_obstacle_stream(3000, rng)
    test, truth = synthetic_obstacle_stream(300, rng)

    class Roll:
        data, distributions = test, truth

    bw = BaumWelch(n_states=3, seed=0).fit(train)
    assert rmsd(bw.model_, Roll) < 0.035


#: The full check is 20 trials (docs/spec.md section 6), about 15 s of CPU; FSC_QUALITY_TRIALS=5 runs
#: the first few only. The seeds (1000 + trial, test streams 11000 + trial) are not the ones the
#: defaults were tuned on (5000 + trial, see docs/fsc.md).
QUALITY_TRIALS = int(os.environ.get("FSC_QUALITY_TRIALS", "20"))


@pytest.mark.slow  # 20 trials of EM with restarts: an acceptance test of the figure's number
def test_obstacle_teacher_rmsd_at_3000_steps():
    import sim.rollout as rollout
    from sim.world import GridWorld

    world = GridWorld()
    scores = []
    for trial in range(QUALITY_TRIALS):
        train = rollout.obstacle_protocol(3000, seed=1000 + trial, world=world)
        test = rollout.obstacle_protocol(100, seed=11000 + trial, world=world)
        bw = BaumWelch(n_states=3, seed=trial).fit(train.data)
        scores.append(rmsd(bw.model_, test))
    # the figure's number is the mean over the trials (measured: 0.0253, trials 0.017 to 0.036)
    assert np.mean(scores) <= 0.035, scores


# ------------------------------------------------------------------------ command line
def test_learn_fsc_arguments_and_fit():
    import argparse

    from wheelchair_ppr.commands.learn_fsc import add_fsc_arguments, fit_fsc

    parser = argparse.ArgumentParser()
    parser.add_argument("--seed", type=int, default=None)
    add_fsc_arguments(parser)
    defaults = parser.parse_args([])
    assert (defaults.states, defaults.restarts, defaults.smoothing) == (3, BaumWelch().n_restarts, BaumWelch().smoothing)
    args = parser.parse_args("--states 2 --restarts 2 --max-iter 40 --tol 1e-6 --smoothing 0.5 --seed 3".split())
    data = random_data(np.random.default_rng(13), 100, 4, 2, 3)
    model = fit_fsc(args, data)
    assert isinstance(model, FSCModel) and model.n_states == 2
    again = BaumWelch(n_states=2, n_restarts=2, max_iter=40, tol=1e-6, smoothing=0.5, seed=3).fit(data)
    np.testing.assert_array_equal(model.eta, again.model_.eta)
    for bad in (["--states", "0"], ["--restarts", "x"], ["--smoothing", "-1"], ["--tol", "nan"]):
        with pytest.raises(SystemExit) as info:
            parser.parse_args(bad)
        assert info.value.code == 2


# ------------------------------------------------------------------ the mode controller
def _mode_layout_errors(model, k: int) -> list[str]:
    """What in an FSC of k modes x observations states breaks the mode controller's form."""
    n_obs = model.initial.shape[0]
    wrong = []
    first = model.initial.reshape(n_obs, k, n_obs)
    for o in range(n_obs):
        if not np.allclose(np.delete(first[o], o, axis=1), 0.0):
            wrong.append(f"the first state has another observation than o_1 = {o}")
        if not np.allclose(first[o, :, o], first[0, :, 0]):
            wrong.append("the first mode depends on the first observation")
    eta = model.eta.reshape(k * n_obs, model.eta.shape[1], n_obs, k, n_obs)
    for o2 in range(n_obs):
        if not np.allclose(np.delete(eta[:, :, o2], o2, axis=3), 0.0):
            wrong.append(f"perceiving {o2} leads to a state of another observation")
        if not np.allclose(eta[:, :, o2, :, o2], eta[:, :, 0, :, 0]):
            wrong.append("the mode's move depends on the next observation")
    return wrong


def test_mode_controller_keeps_its_form_and_its_likelihood_never_decreases():
    """Random data, 3 observations, 2 and 3 modes: EM keeps the layout (a state's observation is
    the one perceived, the move of the mode tied over the next observation, the first mode drawn
    before the first observation) and, without smoothing, never lowers the likelihood."""
    from learning.baum_welch import ModeControllerEM

    rng = np.random.default_rng(11)
    data = random_data(rng, 300, 6, 3, 3)
    for k in (2, 3):
        em = ModeControllerEM(n_modes=k, n_restarts=2, max_iter=80, tol=-np.inf, smoothing=0.0, seed=k).fit(data)
        assert em.model_.n_states == k * 3
        assert _mode_layout_errors(em.model_, k) == []
        for run in em.restarts_:
            h = np.array(run.history)
            assert np.all(np.diff(h) >= -1e-9 * np.abs(h[1:]))
            assert h[-1] > h[0] + 1.0
        assert em.log_likelihood_ == pytest.approx(em.score(data), rel=1e-12)
    assert (em.n_modes, em.n_restarts, em.max_iter, em.smoothing, em.seed) == (3, 2, 80, 0.0, 3)


def test_the_forward_backward_over_the_modes_equals_the_one_over_the_laid_out_fsc():
    """``mode_forward_backward`` on (b0, pi, T) and ``forward_backward`` on the FSC of K |O|
    states that ``ModeControllerEM.layout`` writes: the same log-likelihood and the same expected
    counts once those of the FSC are summed as the mode controller ties them (random parameters,
    episodes of lengths 1 to 9 so that groups are padded, 4 observations, 2 and 3 modes)."""
    from learning.baum_welch import ModeControllerEM
    from learning.forward_backward import forward_backward, mode_forward_backward, prepare_groups

    rng = np.random.default_rng(21)
    n_obs, n_act = 4, 3
    data = EpisodeSet([f"o{i}" for i in range(n_obs)], [f"a{i}" for i in range(n_act)],
                      [np.column_stack([rng.integers(0, n_obs, n), rng.integers(0, n_act, n)])
                       for n in rng.integers(1, 10, 150)])
    for k in (2, 3):
        b0 = rng.dirichlet(np.ones(k))
        pi = rng.dirichlet(np.ones(n_act), size=(k, n_obs))
        T = rng.dirichlet(np.ones(k), size=(k, n_obs, n_act))
        modes = mode_forward_backward(b0, pi, T, prepare_groups(data, True, k, modes=True))
        fsc = forward_backward(*ModeControllerEM.layout(b0, pi.reshape(k * n_obs, n_act), T),
                               prepare_groups(data, True, k * n_obs))
        assert modes.log_likelihood == pytest.approx(fsc.log_likelihood, rel=1e-12)
        first = fsc.initial.reshape(n_obs, k, n_obs)
        assert np.allclose(modes.b0, sum(first[o, :, o] for o in range(n_obs)))
        assert np.allclose(modes.pi, fsc.psi.reshape(k, n_obs, n_act))
        assert np.allclose(modes.T, fsc.eta.reshape(k, n_obs, n_act, n_obs, k, n_obs).sum(axis=(3, 5)))
        assert modes.b0.sum() == pytest.approx(len(data.episodes))


@pytest.mark.parametrize("chunk", [1, 2, 3])
def test_the_runs_side_by_side_equal_each_run_alone(monkeypatch, chunk):
    """``mode_forward_backward_runs`` on three controllers at once, side by side in chunks of
    ``chunk`` runs (its cache bound lowered to give them): each run's log-likelihood and counts
    are those of the run alone (episodes of lengths 1 to 9, so groups are padded and one is of
    one step)."""
    import learning.forward_backward as fb

    rng = np.random.default_rng(8)
    n_obs, n_act, k = 3, 2, 2
    data = EpisodeSet([f"o{i}" for i in range(n_obs)], [f"a{i}" for i in range(n_act)],
                      [np.column_stack([rng.integers(0, n_obs, n), rng.integers(0, n_act, n)])
                       for n in rng.integers(1, 10, 80)])
    groups = fb.prepare_groups(data, True, k, modes=True, runs=3)
    params = [(rng.dirichlet(np.ones(k)), rng.dirichlet(np.ones(n_act), size=(k, n_obs)),
               rng.dirichlet(np.ones(k), size=(k, n_obs, n_act))) for _ in range(3)]
    alone = [fb.mode_forward_backward(*p, groups) for p in params]
    longest = max(g.obs.shape[0] * g.obs.shape[1] for g in groups)
    monkeypatch.setattr(fb, "_RUNS_ELEMENTS", chunk * longest * k * k)
    together = fb.mode_forward_backward_runs(params, groups)
    for a, b in zip(alone, together):
        assert b.log_likelihood == pytest.approx(a.log_likelihood, rel=1e-13)
        for name in ("b0", "pi", "T"):
            np.testing.assert_allclose(getattr(b, name), getattr(a, name), rtol=1e-12, atol=1e-14)
    without = fb.mode_forward_backward_runs(params, groups, stats=False)
    assert [s.log_likelihood for s in without] == pytest.approx([s.log_likelihood for s in alone], rel=1e-13)


def test_a_mode_controller_start_that_is_not_laid_out_is_a_user_error():
    from learning.baum_welch import ModeControllerEM

    rng = np.random.default_rng(3)
    data = random_data(rng, 20, 4, 2, 2)
    initial, psi, eta = ModeControllerEM.layout(np.array([0.5, 0.5]), np.full((4, 2), 0.5),
                                                np.full((2, 2, 2, 2), 0.5))
    ModeControllerEM(n_modes=2, init=(initial, psi, eta), max_iter=3).fit(data)  # laid out: fine
    eta = np.full_like(eta, 0.25)  # every state reachable whatever is perceived
    with pytest.raises(UserInputError, match="not a mode controller"):
        ModeControllerEM(n_modes=2, init=(initial, psi, eta), max_iter=3).fit(data)


def test_mode_controller_has_fewer_parameters_and_learns_a_switching_mode_better():
    """A teacher whose 2 modes switch at random (slow-switch, 3000 steps, the memory bench's two
    training sets): the mode controller of 2 modes, whose FSC has as many states as Baum-Welch is
    given here (2 x 3), predicts the teacher within 2 times the oracle where the free FSC, with the
    same starts and iterations, does not come close (measured means: 1.70x against 3.93x)."""
    from learning.baum_welch import ModeControllerEM
    from learning.compact import fit_fsc_seen
    from learning.metrics import evaluate
    from sim.memory_teachers import bench_sets, oracle

    ratios = {"modes": [], "free": []}
    for teacher, _, trial, train, test in bench_sets("slow-switch", [3000], 2):
        def score(model, test=test):
            return evaluate(model, test.data.episodes, test.distributions)["rmsd"]

        truth = score(oracle(teacher, train))
        args = dict(n_restarts=3, max_iter=100, tol=1e-5, seed=trial)
        modes = fit_fsc_seen(ModeControllerEM(n_modes=2, **args), train.data)
        free = fit_fsc_seen(BaumWelch(n_states=2 * train.data.n_observations, **args), train.data)
        assert modes.n_states == free.n_states == 6
        ratios["modes"].append(score(modes) / truth)
        ratios["free"].append(score(free) / truth)
    assert np.mean(ratios["modes"]) < 2.0
    assert np.mean(ratios["free"]) > 1.5 * np.mean(ratios["modes"])


def test_mode_controller_bad_input_is_a_user_error():
    from learning.baum_welch import ModeControllerEM

    data = EpisodeSet(["o"], ["a", "b"], [np.array([[0, 1]])])
    for kwargs, message in [(dict(n_modes=0), "modes"), (dict(n_modes=1.5), "modes"), (dict(n_restarts=0), "restarts")]:
        with pytest.raises(UserInputError, match=message):
            ModeControllerEM(**kwargs).fit(data)


def test_fit_on_the_observations_seen_gives_the_same_controller_in_the_full_vocabulary():
    """``fit_fsc_seen``: fitted on the ids that occur with no unseen id (the mode controller's
    states grow with the observations), the controller in the full vocabulary has the same
    likelihood on the data, and an id never seen gets uniform rows."""
    from learning.baum_welch import ModeControllerEM
    from learning.compact import fit_fsc_seen

    rng = np.random.default_rng(12)
    small = random_data(rng, 200, 5, 3, 3)
    to_full = np.array([0, 1, 3])  # id 2 of four never occurs
    data = EpisodeSet(["o0", "o1", "o2", "o3"], small.actions,
                      [np.column_stack([to_full[e[:, 0]], e[:, 1]]) for e in small.episodes])
    args = dict(n_modes=2, n_restarts=1, max_iter=20, seed=0)
    full = fit_fsc_seen(ModeControllerEM(**args), data)
    alone = ModeControllerEM(**args).fit(small)
    assert full.n_states == 2 * 3
    np.testing.assert_allclose(full.initial[2], 1.0 / 6)
    np.testing.assert_allclose(full.eta[:, :, 2, :], 1.0 / 6)
    assert e_step_log_likelihood(full, data) == pytest.approx(alone.log_likelihood_, rel=1e-12)


def test_prepare_groups_names_the_first_episode_with_an_id_out_of_range():
    """The ids are checked over all the steps at once; the error still names the episode (an
    empty one before it counted), and data with no step are refused."""
    from learning.forward_backward import prepare_groups

    good, empty = np.array([[0, 1], [1, 0]]), np.zeros((0, 2), np.int64)
    for bad, what in ((np.array([[0, 0], [2, 1]]), "observation"), (np.array([[1, 3]]), "action")):
        data = EpisodeSet(["x", "y"], ["a", "b"], [good, empty, good, good, good])
        data.episodes[3] = data.episodes[4] = bad  # past the set's own check: the E-step's
        with pytest.raises(UserInputError, match=f"episode 3: {what} id out of range"):
            prepare_groups(data, True, 2)
    with pytest.raises(UserInputError, match="no steps"):
        prepare_groups(EpisodeSet(["x"], ["a"], [empty]), True, 2)
