"""The PPR model: eq. 5 and eq. 4 as docs/spec.md section 4 fixes them, and the ppr-model file."""

from __future__ import annotations

import json

import numpy as np
import pytest

from learning.errors import UserInputError
from learning.ppr import PPRModel

OBS = ["clear", "near", "ahead"]
ACTS = ["forward", "left", "right"]


def two_test_model() -> PPRModel:
    """A hand-made 2-core-test model (q1 = <near, left>) with easy numbers."""
    m_oa = np.zeros((3, 3, 2))
    m_oa[0] = [[0.8, 0.0], [0.1, 0.0], [0.1, 0.0]]
    m_oa[1] = [[0.1, 0.0], [0.0, 1.0], [0.9, -1.0]]
    m_oa[2] = [[0.0, 0.0], [0.5, 0.0], [0.5, 0.0]]
    m_oaq = np.zeros((3, 3, 2, 2))
    m_oaq[:, :, 0] = m_oa
    m_oaq[:, :, 1] = 0.5 * m_oa  # Pr(o a q1 | h) = Pr(o a | h) / 2
    m_oaq[1, 1, 1] = [0.0, 0.9]  # after <near, left> the agent keeps left with 0.9
    return PPRModel(OBS, ACTS, [[], [(1, 1)]], [1.0, 0.5], m_oa, m_oaq)


def test_predict_and_update_follow_the_equations():
    model = two_test_model()
    np.testing.assert_allclose(model.predict(0), [0.8, 0.1, 0.1])
    np.testing.assert_allclose(model.predict(1), [0.1, 0.5, 0.4])
    model.update(1, 1)  # p' = (m_oaq p) / (m_oa . p) = [0.5, 0.45] / 0.5
    np.testing.assert_allclose(model.state, [1.0, 0.9])
    np.testing.assert_allclose(model.predict(1), [0.1, 0.9, 0.0])
    model.update(0, 0)
    np.testing.assert_allclose(model.state, [1.0, 0.5])
    model.reset()
    np.testing.assert_allclose(model.state, [1.0, 0.5])


def test_negative_predictions_are_clipped_and_zero_sums_give_uniform():
    model = two_test_model()
    model.m_oa[1, 2] = [0.2, -1.0]  # raw r = 0.2 - 0.5 < 0
    np.testing.assert_allclose(model.predict(1), np.array([0.1, 0.5, 0.0]) / 0.6)
    model.m_oa[2] = 0.0
    np.testing.assert_allclose(model.predict(2), np.full(3, 1 / 3))


def test_vanishing_denominator_falls_back_to_initial_and_state_is_clipped():
    model = two_test_model()
    model.update(2, 0)  # Pr(ahead, forward) = 0: back to the initial state
    np.testing.assert_allclose(model.state, model.initial)
    model.m_oaq[0, 0, 1] = [5.0, 5.0]  # p1' would be 7.5 / 0.8: clipped to 1
    model.update(0, 0)
    np.testing.assert_allclose(model.state, [1.0, 1.0])
    model.m_oaq[0, 0, 1] = -1.0  # p1' would be -2 / 0.8: clipped to 0
    model.update(0, 0)
    np.testing.assert_allclose(model.state, [1.0, 0.0])


def test_any_parameters_keep_predictions_valid_over_long_runs():
    rng = np.random.default_rng(0)
    for trial in range(5):
        n = 3
        m_oa = rng.normal(size=(3, 3, n))
        m_oaq = rng.normal(size=(3, 3, n, n)) * (10.0 if trial % 2 else 1.0)
        m_oaq[:, :, 0] = m_oa
        m_oa[0, 0] = 0.0  # a pair with a zero denominator
        m_oaq[0, 0, 0] = 0.0
        model = PPRModel(OBS, ACTS, [[], [(0, 1)], [(1, 2)]], [1.0, 0.3, 0.6], m_oa, m_oaq)
        steps = rng.integers(3, size=(10_000, 2))
        probs, states = np.empty((len(steps), 3)), np.empty((len(steps), n))
        for t, (o, a) in enumerate(steps.tolist()):  # no reset; checked at every step, below
            probs[t] = model.predict(o)
            model.update(o, a)
            states[t] = model.state
        assert np.all(probs >= 0) and np.all(np.abs(probs.sum(axis=1) - 1) < 1e-12)
        assert np.all(np.isfinite(states)) and np.all((states >= 0) & (states <= 1)) and np.all(states[:, 0] == 1)


def test_log_likelihood_and_sampling():
    model = two_test_model()
    episode = np.array([[1, 1], [1, 1], [0, 0]])
    expected = np.log(0.5) + np.log(0.9) + np.log(0.8)
    assert model.log_likelihood([episode]) == pytest.approx(expected)
    rng = np.random.default_rng(1)
    model.reset()
    draws = [model.sample(0, rng) for _ in range(2000)]
    assert abs(np.mean(np.array(draws) == 0) - 0.8) < 0.04


def test_out_of_range_ids_are_errors():
    model = two_test_model()
    with pytest.raises(ValueError):
        model.predict(3)
    with pytest.raises(ValueError):
        model.update(0, 5)


def _assert_read_back_exactly(tmp_path, model: PPRModel, seed: int) -> None:
    """``model`` saved and loaded holds bit-identical arrays and predicts the same."""
    path = tmp_path / "m.json"
    model.save(path)
    back = PPRModel.load(path)
    assert back.core_tests == model.core_tests
    for arr in ("initial", "m_oa", "m_oaq"):
        assert np.array_equal(getattr(back, arr), getattr(model, arr))
    episode = np.random.default_rng(seed).integers(3, size=(300, 2))
    assert np.array_equal(back.predict_episode(episode), model.predict_episode(episode))


def test_file_round_trip_predicts_exactly_the_same(tmp_path):
    rng = np.random.default_rng(2)
    m_oa = rng.random((3, 3, 2)) / 3
    m_oaq = rng.random((3, 3, 2, 2)) / 3
    m_oaq[:, :, 0] = m_oa
    model = PPRModel(OBS, ACTS, [[], [(2, 1)]], [1.0, 0.123456789012345678], m_oa, m_oaq)
    _assert_read_back_exactly(tmp_path, model, 2)


def _good() -> dict:
    return two_test_model().to_json()


BAD = [
    (lambda o: o.update(format="ppr-episodes"), "format"),
    (lambda o: o.update(version=4), "version"),
    (lambda o: o.update(version=2), "version 2"),  # a version-1 body under version 2: no observation_rows
    (lambda o: o.update(version=3), "version 3"),
    (lambda o: o.pop("m_oa"), "m_oa"),
    (lambda o: o.update(core_tests=[[[0, 0]], []]), "core test 0"),
    (lambda o: o.update(core_tests=[[], [[7, 0]]]), "out of range"),
    (lambda o: o.update(core_tests=[[], [[1, 1]], [[1, 1]]]), "core_tests"),
    (lambda o: o.update(core_tests=[[], [[1, "x"]]]), "core test 1"),
    (lambda o: o.update(initial=[1.0]), "initial"),
    (lambda o: o.update(initial=[0.5, 0.5]), "initial"),
    (lambda o: o.update(initial=[1.0, 1.5]), "initial"),
    (lambda o: o["m_oa"][0].pop(), "m_oa"),
    (lambda o: o["m_oa"][0][0].__setitem__(1, "a"), "m_oa"),
    (lambda o: o["m_oaq"][2][2][1].__setitem__(0, float("nan")), "m_oaq"),
    (lambda o: o["m_oaq"][1][0][0].__setitem__(0, 0.7), "m_oaq"),
    (lambda o: o.update(actions=["forward", "forward", "right"]), "actions"),
]


def _assert_refused(tmp_path, obj: dict, spoil, word: str) -> None:
    """``obj`` spoiled and written is refused in one line naming the file and ``word``."""
    spoil(obj)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(obj))  # NaN is written as the token NaN, which json reads back
    with pytest.raises(UserInputError) as info:
        PPRModel.load(path)
    message = str(info.value)
    assert str(path) in message and word in message and "\n" not in message


@pytest.mark.parametrize("spoil, word", BAD)
def test_malformed_model_files_are_rejected_with_the_file_and_key(tmp_path, spoil, word):
    obj = _good()
    _assert_refused(tmp_path, obj, spoil, word)


def _shared_model() -> PPRModel:
    """Observations 1 and 3 share their parameters (as the ones a learner never saw do)."""
    rng = np.random.default_rng(5)
    m_oaq = rng.random((4, 3, 2, 2)) / 3
    m_oaq[3] = m_oaq[1]
    return PPRModel(OBS + ["far"], ACTS, [[], [(2, 1)]], [1.0, 0.25], m_oaq[:, :, 0], m_oaq)


def test_shared_observations_are_written_once_as_version_2(tmp_path):
    """Version 2 when observations share their parameters: each distinct block once, read back
    bit for bit; a model without shared rows stays version 1 (what older readers read)."""
    model = _shared_model()
    obj = model.to_json()
    assert obj["version"] == 2 and obj["observation_rows"] == [0, 1, 2, 1]
    assert len(obj["m_oa"]) == len(obj["m_oaq"]) == 3
    _assert_read_back_exactly(tmp_path, model, 0)
    assert two_test_model().to_json()["version"] == 1


def test_learned_pathfinding_model_file_is_smaller_and_the_same(tmp_path):
    """A pathfinding segment shows a few of the 272 observation ids; the rows of the others are
    one shared block, so the file holds a few blocks instead of 272 and reads back the same."""
    from learning.ppr_learn import PPRLearner
    from sim.rollout import pathfinding_protocol

    # the file's encoding, not which candidate wins, is under test: without the context candidate
    # and the refinement the fit takes half a second (with the refinement 19 s) and the model (two
    # groups of episodes, 9 core tests) keeps version 1's copy small enough to write and read back
    data = pathfinding_protocol(6, seed=0).data
    model = PPRLearner(context=False, refine=False).fit(data).model_
    assert model.n_core_tests >= 2
    obj = model.to_json()
    assert obj["version"] == 2 and len(obj["m_oaq"]) < model.n_observations / 4
    v1 = {**obj, "version": 1, "m_oa": model.m_oa.tolist(), "m_oaq": model.m_oaq.tolist()}
    del v1["observation_rows"]
    assert len(json.dumps(obj["m_oaq"])) < len(json.dumps(v1["m_oaq"])) / 4
    back = PPRModel.from_json(json.loads(json.dumps(obj)))
    same = PPRModel.from_json(json.loads(json.dumps(v1)))  # version 1 still reads
    for e in data.episodes[:5]:
        assert np.array_equal(back.predict_episode(e), model.predict_episode(e))
        assert np.array_equal(same.predict_episode(e), model.predict_episode(e))


BAD_V2 = [
    (lambda o: o.pop("observation_rows"), "observation_rows"),
    (lambda o: o.update(observation_rows=[0, 1, 2]), "list of 4"),
    (lambda o: o["observation_rows"].__setitem__(3, 7), "row 7"),
    (lambda o: o["observation_rows"].__setitem__(0, -1), "observation_rows\"[0]"),
    (lambda o: o["observation_rows"].__setitem__(1, True), "observation_rows\"[1]"),
    (lambda o: o["observation_rows"].__setitem__(1, 1.0), "observation_rows\"[1]"),
    (lambda o: o["m_oa"].pop(), "row 2"),
    (lambda o: o["m_oaq"].pop(), "m_oaq"),
    (lambda o: o["m_oaq"][1][0][0].__setitem__(0, 0.7), "m_oaq\"[1][0][0]"),
]


@pytest.mark.parametrize("spoil, word", BAD_V2)
def test_malformed_version_2_files_are_rejected_with_the_file_and_key(tmp_path, spoil, word):
    obj = _shared_model().to_json()
    _assert_refused(tmp_path, obj, spoil, word)


def _packed_model() -> PPRModel:
    """A model of 20 core tests whose m_oaq is mostly zeros, as the block-diagonal one of groups
    of episodes learned apart is: 3 x 3 x 20 x 20 = 3600 numbers."""
    rng = np.random.default_rng(7)
    n = 20
    m_oaq = np.zeros((3, 3, n, n))
    m_oaq[:, :, :, :6] = rng.random((3, 3, n, 6)) / 6
    m_oaq[1, 2, 4, 3] = 1e-300  # the tiniest and the largest numbers come back bit for bit
    m_oaq[2, 0, 5, 1] = 1e300
    tests = [[]] + [[(i % 3, i // 3 % 3)] * (1 + i // 9) for i in range(n - 1)]
    return PPRModel(OBS, ACTS, tests, np.linspace(1.0, 0.1, n), m_oaq[:, :, 0], m_oaq)


def test_large_arrays_are_packed_as_version_3_and_read_back_exactly(tmp_path, monkeypatch):
    """Past ``MAX_TEXT_NUMBERS`` an array is packed (float64 bytes, shuffled, zlib, base64): the
    model reads back bit for bit and predicts the same, in a fraction of the text's bytes."""
    import learning.ppr as ppr

    model = _packed_model()
    text = model.to_json()
    assert text["version"] == 1 and isinstance(text["m_oaq"], list)  # 3600 numbers: text
    monkeypatch.setattr(ppr, "MAX_TEXT_NUMBERS", 200)
    obj = model.to_json()
    assert obj["version"] == 3 and obj["observation_rows"] == [0, 1, 2]
    assert obj["m_oaq"]["encoding"] == "float64-shuffle-zlib-base64" and obj["m_oaq"]["shape"] == [3, 3, 20, 20]
    assert isinstance(obj["m_oa"], list)  # 180 numbers: text still
    assert len(json.dumps(obj["m_oaq"])) < len(json.dumps(text["m_oaq"])) / 2
    _assert_read_back_exactly(tmp_path, model, 1)
    monkeypatch.setattr(ppr, "MAX_TEXT_NUMBERS", 10)  # m_oa packed too
    obj = model.to_json()
    assert isinstance(obj["m_oa"], dict)
    back = PPRModel.from_json(json.loads(json.dumps(obj)))
    assert np.array_equal(back.m_oaq, model.m_oaq) and np.array_equal(back.m_oa, model.m_oa)


def _repacked(o: dict, key: str, array: np.ndarray) -> None:
    from learning.fileio import pack_array

    o[key] = pack_array(array)


def _zlib_of(raw: bytes, tail: bytes = b"") -> str:
    import base64
    import zlib

    return base64.b64encode(zlib.compress(raw) + tail).decode()


def _cut_off(data: str) -> str:
    """Packed ``data`` whose zlib stream lost its last 20 bytes (still whole base64)."""
    import base64

    return base64.b64encode(base64.b64decode(data)[:-20]).decode()


BAD_V3 = [
    (lambda o: o["m_oaq"].update(encoding="float32-zlib"), "encoding 'float32-zlib'"),
    (lambda o: o["m_oaq"].pop("data"), "packed array"),
    (lambda o: o["m_oaq"].update(extra=1), "packed array"),
    (lambda o: o["m_oaq"].update(shape=[3, 3, 20]), "got the shape [3, 3, 20]"),
    (lambda o: o["m_oaq"].update(shape=[3, 3, 20, 20.0]), "got the shape"),
    (lambda o: o["m_oaq"].update(data=17), "base64 text"),
    (lambda o: o["m_oaq"].update(data="not base64!"), "not base64"),
    (lambda o: o["m_oaq"].update(data="AAAA"), "not zlib"),
    (lambda o: o["m_oaq"].update(data=_zlib_of(bytes(8 * 3599))), "not the 28,800 of the 3,600 numbers"),
    (lambda o: o["m_oaq"].update(data=_zlib_of(bytes(8 * 3601))), "more than the 3,600 numbers"),
    (lambda o: o["m_oaq"].update(data=_cut_off(o["m_oaq"]["data"])), "cut off"),
    (lambda o: o["m_oaq"].update(data=_zlib_of(bytes(8 * 3600), b"tail")), "bytes after its zlib stream"),
    (lambda o: o["m_oaq"].update(data=o["m_oaq"]["data"][:-2]), "not base64"),
    (lambda o: _repacked(o, "m_oaq", np.where(np.arange(3600).reshape(3, 3, 20, 20) == 1234, np.inf,
                                              np.asarray(_packed_model().m_oaq))), "m_oaq[1][0][1][14]"),
    (lambda o: o["m_oaq"].update(data=_zlib_of(bytes(8))), "m_oaq"),
    (lambda o: o.update(version=2), "m_oaq"),  # a packed array is version 3's alone
    (lambda o: _repacked(o, "m_oa", np.asarray(_packed_model().m_oa)[:2]), "row 2"),  # packed, a row short
    (lambda o: o.update(m_oa={"shape": "x"}), "m_oa"),
]


@pytest.mark.parametrize("spoil, word", BAD_V3)
def test_malformed_version_3_files_are_rejected_with_the_file_and_key(tmp_path, monkeypatch, spoil, word):
    import learning.ppr as ppr

    monkeypatch.setattr(ppr, "MAX_TEXT_NUMBERS", 200)
    obj = _packed_model().to_json()
    _assert_refused(tmp_path, obj, spoil, word)


def test_a_packed_array_may_not_claim_more_numbers_than_a_file_holds(tmp_path):
    """A zlib stream of zeros is tiny whatever its length: the shape is checked against the file
    limit before anything is unpacked, so a small file cannot take the memory of a huge one."""
    from learning.fileio import MAX_PACKED_NUMBERS, unpack_array

    side = int(np.sqrt(MAX_PACKED_NUMBERS / 9)) + 1
    raw = {"encoding": "float64-shuffle-zlib-base64", "shape": [3, 3, side, side], "data": _zlib_of(bytes(8))}
    with pytest.raises(UserInputError, match="more than a project file may hold"):
        unpack_array(tmp_path / "m.json", raw, "m_oaq", (3, 3, side, side), "R x |A| x N x N")


def test_unreadable_model_files(tmp_path):
    with pytest.raises(UserInputError, match="no such file"):
        PPRModel.load(tmp_path / "missing.json")
    (tmp_path / "x.json").write_text("{not json")
    with pytest.raises(UserInputError, match="not JSON"):
        PPRModel.load(tmp_path / "x.json")


def test_m_oaq_row_0_must_be_m_oa():
    """Eq. 4's denominator m_oa . p is row 0 of m_oaq p (one kernel, learning.ppr.eq4_update)."""
    model = two_test_model()
    m_oaq = model.m_oaq.copy()
    m_oaq[1, 2, 0, 1] += 1e-3
    with pytest.raises(ValueError, match="m_oaq"):
        PPRModel(OBS, ACTS, model.core_tests, model.initial, model.m_oa, m_oaq)


def test_the_batched_equations_are_the_models_steps():
    """eq5_predict and eq4_update over a batch of states give, row for row and to the bit, what
    the model's predict and update give one state at a time (including the clipped, the
    impossible and the overflowing steps)."""
    from learning.ppr import eq4_update, eq5_predict

    rng = np.random.default_rng(3)
    n = 3
    m_oa = rng.normal(size=(3, 3, n))
    m_oaq = rng.normal(size=(3, 3, n, n)) * 3.0
    m_oaq[:, :, 0] = m_oa
    m_oa[0, 0] = m_oaq[0, 0, 0] = 0.0  # a zero denominator
    m_oa[1, 2] = m_oaq[1, 2, 0] = 1e308  # an overflow
    model = PPRModel(OBS, ACTS, [[], [(0, 1)], [(1, 2)]], [1.0, 0.3, 0.6], m_oa, m_oaq)
    states, obs, act, want_p, want_next = [], [], [], [], []
    for _ in range(300):
        o, a = int(rng.integers(3)), int(rng.integers(3))
        states.append(model.state)
        obs.append(o)
        act.append(a)
        want_p.append(model.predict(o))
        model.update(o, a)
        want_next.append(model.state)
    S, o, a = np.array(states), np.array(obs), np.array(act)
    np.testing.assert_array_equal(eq5_predict(model.m_oa[o], S), np.array(want_p))
    np.testing.assert_array_equal(eq4_update(model.m_oaq[o, a], S, model.initial), np.array(want_next))


def test_predict_episodes_runs_all_episodes_at_once_with_the_same_numbers():
    """The batched predictions over many episodes of different lengths (empty ones too) are,
    to the bit, the step-by-step ones, and the log-likelihood built on them is unchanged."""
    from learning.policy import PolicyModel

    rng = np.random.default_rng(8)
    n = 3
    m_oa = rng.normal(size=(3, 3, n))
    m_oaq = rng.normal(size=(3, 3, n, n)) * 2.0
    m_oaq[:, :, 0] = m_oa
    model = PPRModel(OBS, ACTS, [[], [(0, 1)], [(1, 2)]], [1.0, 0.3, 0.6], m_oa, m_oaq)
    episodes = [rng.integers(0, 3, size=(int(L), 2)) for L in rng.integers(0, 40, size=60)]
    batched = model.predict_episodes(episodes)
    assert [len(p) for p in batched] == [len(e) for e in episodes]
    for e, p in zip(episodes, batched):
        np.testing.assert_array_equal(p, model.predict_episode(e))
    expected = sum(float(np.log(np.maximum(model.predict_episode(e)[np.arange(len(e)), e[:, 1]], 1e-300)).sum())
                   for e in episodes if len(e))
    assert PolicyModel.log_likelihood(model, episodes) == expected
    with pytest.raises(ValueError, match="observation id 3"):
        model.predict_episodes([np.array([[0, 0], [3, 1]])])
    with pytest.raises(ValueError, match="action id -1"):
        model.predict_episodes([np.array([[0, -1]])])


def test_the_model_copies_its_arrays_unless_told_not_to():
    """By default a model owns copies (a caller's later change does not reach it); with
    ``copy=False`` it takes the float64 arrays it is given, as the learners give theirs."""
    source = two_test_model()
    m_oa, m_oaq = source.m_oa.copy(), source.m_oaq.copy()
    owned = PPRModel(OBS, ACTS, source.core_tests, source.initial, m_oa, m_oaq)
    taken = PPRModel(OBS, ACTS, source.core_tests, source.initial, m_oa, m_oaq, copy=False)
    assert taken.m_oaq is m_oaq and taken.m_oa is m_oa
    m_oaq[0, 0, 1, 1] = 0.25
    assert owned.m_oaq[0, 0, 1, 1] == source.m_oaq[0, 0, 1, 1] != 0.25
