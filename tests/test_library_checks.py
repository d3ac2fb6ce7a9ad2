"""The library checks what the command line checks: every learner's fit and EpisodeSet refuse
ids that are not whole numbers within the names, and data that is not an EpisodeSet."""

import numpy as np
import pytest

from learning.baum_welch import BaumWelch
from learning.episodes import EpisodeSet
from learning.errors import UserInputError
from learning.ppr_learn import PPRLearner
from learning.ppr_variants import ContextPPRLearner
from learning.reactive import ActionCounts

OBS, ACTS = ["clear", "near", "ahead"], ["forward", "left", "right"]
LEARNERS = {
    "ppr": lambda: PPRLearner(),
    "ppr-svd": lambda: PPRLearner(method="svd"),
    "ppr-context": lambda: ContextPPRLearner(),
    "fsc": lambda: BaumWelch(n_states=2, n_restarts=1, max_iter=5, seed=0),
    "counts": lambda: ActionCounts(),
}
GOOD = [[0, 0], [1, 1], [2, 2]]

BAD_STEPS = [
    (1.5, "observation id 1.5 is not a whole number"),
    (float("nan"), "observation id nan is not a whole number"),
    (True, "observation id True is a boolean"),
    (-1, "unknown observation id -1"),
    (3, "unknown observation id 3"),
]


@pytest.mark.parametrize("value, message", BAD_STEPS)
def test_episode_set_refuses_bad_ids_naming_episode_and_step(value, message):
    with pytest.raises(UserInputError, match=f"episode 1, step 2: {message}"):
        EpisodeSet(OBS, ACTS, [GOOD, [[0, 0], [1, 1], [value, 0]]])
    with pytest.raises(UserInputError, match="episode 0, step 1: .*action id"):
        EpisodeSet(OBS, ACTS, [[[0, 0], [0, value if value != 3 else 7]]])


def test_episode_set_keeps_whole_numbers_of_any_type_exactly():
    data = EpisodeSet(OBS, ACTS, [np.array([[0, 1], [2, 2]], dtype=np.uint8), np.array([[1.0, 2.0]]),
                                  [(np.int32(2), 0)], np.zeros((0, 2))])
    assert [e.tolist() for e in data.episodes] == [[[0, 1], [2, 2]], [[1, 2]], [[2, 0]], []]
    assert all(e.dtype == np.int64 for e in data.episodes)


@pytest.mark.parametrize("name", sorted(LEARNERS))
@pytest.mark.parametrize("bad", [None, [GOOD], "episodes.json", {"episodes": [GOOD]}])
def test_fit_refuses_what_is_not_an_episode_set(name, bad):
    with pytest.raises(UserInputError, match="expected an EpisodeSet"):
        LEARNERS[name]().fit(bad)


@pytest.mark.parametrize("name", sorted(LEARNERS))
@pytest.mark.parametrize("value, message", BAD_STEPS)
def test_fit_rechecks_episodes_changed_after_the_set_was_made(name, value, message):
    data = EpisodeSet(OBS, ACTS, [GOOD] * 4)
    data.episodes[2] = [[0, 0], [1, 1], [value, 0]]  # a list put in by hand, after the checks
    with pytest.raises(UserInputError, match=f"episode 2, step 2: {message}"):
        LEARNERS[name]().fit(data)
    data.episodes[2] = np.array([[0, 0], [1, 9]])
    with pytest.raises(UserInputError, match="episode 2, step 1: unknown action id 9"):
        LEARNERS[name]().fit(data)


@pytest.mark.parametrize("name", sorted(LEARNERS))
def test_fit_still_learns_from_good_data(name):
    rng = np.random.default_rng(0)
    episodes = [np.column_stack([rng.integers(3, size=6), rng.integers(3, size=6)]) for _ in range(30)]
    model = LEARNERS[name]().fit(EpisodeSet(OBS, ACTS, episodes)).model_
    p = model.predict(0)
    assert p.shape == (3,) and np.isclose(p.sum(), 1.0)
