"""The FSC policy model: the filter's semantics, the vectorised likelihood, the fsc-model file."""

from __future__ import annotations

import copy
import itertools
import json

import numpy as np
import pytest

from learning.errors import UserInputError
from learning.fsc import FSCModel
from learning.policy import PolicyModel

OBS = ["clear", "near", "ahead"]
ACTS = ["forward", "left", "right"]
TEACHER_PSI = [[0.8, 0.1, 0.1], [0.1, 0.45, 0.45], [0.0, 0.5, 0.5]]


def teacher_json() -> dict:
    """The obstacle teacher as docs/spec.md section 3 and 4 write it: its state is the observation."""
    eta = np.zeros((3, 3, 3, 3))
    for o in range(3):
        eta[:, :, o, o] = 1.0
    return {
        "format": "fsc-model", "version": 1, "observations": OBS, "actions": ACTS,
        "initial": np.eye(3).tolist(), "psi": TEACHER_PSI, "eta": eta.tolist(),
        "meta": {"teacher": "obstacle"},
    }


def random_model(rng, k=3, n_obs=2, n_act=3) -> FSCModel:
    return FSCModel(
        [f"o{i}" for i in range(n_obs)], [f"a{i}" for i in range(n_act)],
        rng.dirichlet(np.ones(k), size=n_obs), rng.dirichlet(np.ones(n_act), size=k),
        rng.dirichlet(np.ones(k), size=(k, n_act, n_obs)),
    )


def brute_conditionals(m: FSCModel, episode) -> np.ndarray:
    """Pr(a_i = . | a_<i, o_<=i) by summing over every controller path (no filtering)."""
    episode = np.asarray(episode)
    out = []
    for i in range(len(episode)):
        joint = np.zeros(m.n_actions)
        for path in itertools.product(range(m.n_states), repeat=i + 1):
            p = m.initial[episode[0, 0], path[0]]
            for j in range(i):
                p *= m.psi[path[j], episode[j, 1]] * m.eta[path[j], episode[j, 1], episode[j + 1, 0], path[j + 1]]
            joint += p * m.psi[path[i]]
        out.append(joint / joint.sum())
    return np.array(out)


def test_teacher_file_loads_and_predicts_its_table(tmp_path):
    path = tmp_path / "teacher.json"
    path.write_text(json.dumps(teacher_json()))
    m = FSCModel.load(path)
    assert m.n_states == 3 and m.observations == OBS and m.actions == ACTS
    rng = np.random.default_rng(1)
    m.reset()
    for _ in range(50):  # whatever the history, the prediction is the row of the observation
        o = int(rng.integers(3))
        np.testing.assert_allclose(m.predict(o), TEACHER_PSI[o], atol=1e-15)
        m.update(o, m.sample(o, rng))


def test_teacher_written_by_the_grid_world_loads():
    import sim.teachers  # noqa: F401
    from sim.teachers import obstacle_teacher
    from sim.world import GridWorld

    m = FSCModel.from_json(obstacle_teacher(GridWorld()).to_fsc_json(), "<obstacle teacher>")
    np.testing.assert_allclose(m.psi, TEACHER_PSI)
    np.testing.assert_allclose(m.predict_episode([[2, 1], [1, 0], [0, 0]]), [TEACHER_PSI[o] for o in (2, 1, 0)])


def test_save_load_round_trip(tmp_path):
    m = random_model(np.random.default_rng(2))
    m.save(tmp_path / "m.json")
    back = FSCModel.load(tmp_path / "m.json")
    for key in ("initial", "psi", "eta"):
        np.testing.assert_array_equal(getattr(back, key), getattr(m, key))
    assert back.to_json() == m.to_json()


@pytest.mark.parametrize("seed", range(4))
def test_filter_equals_path_enumeration(seed):
    rng = np.random.default_rng(seed)
    m = random_model(rng, k=3, n_obs=2)
    episode = np.stack([rng.integers(0, 2, size=5), rng.integers(0, 3, size=5)], axis=1)
    np.testing.assert_allclose(m.predict_episode(episode), brute_conditionals(m, episode), rtol=1e-12)


def test_vectorised_log_likelihood_equals_the_step_by_step_one():
    rng = np.random.default_rng(3)
    m = random_model(rng, k=3, n_obs=3)
    episodes = [
        np.stack([rng.integers(0, 3, size=n), rng.integers(0, 3, size=n)], axis=1)
        for n in rng.integers(0, 9, size=60)
    ]
    fast = m.log_likelihood(episodes)
    slow = PolicyModel.log_likelihood(m, episodes)
    assert fast == pytest.approx(slow, rel=1e-12)
    assert fast < 0


def test_zero_probabilities_give_valid_distributions_and_the_same_numbers():
    obj = teacher_json()
    m = FSCModel.from_json(obj)
    # forward is impossible in state "ahead": the step carries no information, the filter goes on
    episodes = [np.array([[2, 0], [2, 0], [0, 1]]), np.array([[0, 0], [2, 1]])]
    for e in episodes:
        p = m.predict_episode(e)
        assert np.all(p >= 0) and np.allclose(p.sum(axis=1), 1)
    assert m.log_likelihood(episodes) == pytest.approx(PolicyModel.log_likelihood(m, episodes), rel=1e-12)
    assert np.isfinite(m.log_likelihood(episodes))
    # a transition with no mass falls back to initial[o']; an all-zero belief row predicts uniform
    eta = np.zeros((2, 2, 1, 2))
    eta[0, :, 0, 0] = eta[1, :, 0, 1] = 1.0
    z = FSCModel(["o"], ["a", "b"], [[1.0, 0.0]], [[1.0, 0.0], [0.0, 1.0]], eta)
    z.reset()
    z.update(0, 1)  # impossible in state 0: belief stays on state 0
    np.testing.assert_allclose(z.predict(0), [1.0, 0.0])
    dead = FSCModel(["o"], ["a", "b"], [[1.0, 0.0]], [[1.0, 0.0], [0.0, 1.0]], np.ones((2, 2, 1, 2)) / 2)
    dead.initial = np.zeros((1, 2))  # not a valid file, but the filter must still answer
    np.testing.assert_allclose(dead.predict(0), [0.5, 0.5])


def test_out_of_range_ids_are_errors():
    m = FSCModel.from_json(teacher_json())
    with pytest.raises(ValueError):
        m.predict(3)
    with pytest.raises(ValueError):
        m.update(0, -1)


def _broken(change) -> dict:
    obj = copy.deepcopy(teacher_json())
    change(obj)
    return obj


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda o: o.update(format="ppr-model"), "format is 'ppr-model'"),
        (lambda o: o.update(version=2), "version 2"),
        (lambda o: o.pop("eta"), '"eta" is missing'),
        (lambda o: o.update(observations=["a", "a", "b"]), "repeated"),
        (lambda o: o["psi"][1].pop(), "psi"),
        (lambda o: o["initial"].pop(), "initial"),
        (lambda o: o["eta"][0][0][0].append(0.0), "eta"),
        (lambda o: o["psi"][0].__setitem__(0, 0.7), r"row psi\[0\] sums to 0.9"),
        (lambda o: o["psi"][2].__setitem__(0, -0.1), r"psi\[2, 0\] is negative"),
        (lambda o: o["initial"][1].__setitem__(1, "x"), r"initial\[1\]\[1\] must be a number"),
        (lambda o: o["initial"][1].__setitem__(1, True), "must be a number"),
        (lambda o: o["eta"][2][1][0].__setitem__(0, float("nan")), "not a finite number"),
        (lambda o: o["eta"][2][1][0].__setitem__(2, 0.5), "row eta\\[2, 1, 0\\] sums to 1.5"),
    ],
)
def test_validation_names_the_file_and_the_problem(tmp_path, change, message):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(_broken(change)))
    with pytest.raises(UserInputError, match=message) as info:
        FSCModel.load(path)
    assert str(path) in str(info.value)


def test_constructor_validates_too():
    with pytest.raises(UserInputError, match="negative"):
        FSCModel(["o"], ["a", "b"], [[1.0]], [[1.5, -0.5]], [[[[1.0]]], [[[1.0]]]])
    with pytest.raises(UserInputError, match="eta"):
        FSCModel(["o"], ["a", "b"], [[1.0]], [[0.5, 0.5]], [[[[1.0]]]])


def test_unknown_keys_are_ignored_and_rows_within_tolerance_pass():
    obj = teacher_json()
    obj["comment"] = "anything"
    obj["psi"][0] = [0.8, 0.1, 0.1 + 5e-7]
    FSCModel.from_json(obj)
