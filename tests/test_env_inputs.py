"""Both envs refuse what is not an action or a start state, with the same clear message."""

import numpy as np
import pytest

from learning.errors import UserInputError
from sim.envs.grid_env import WheelchairGridEnv

BAD_ACTIONS = [True, False, np.bool_(True), 3, -1, 1.0, 1.5, "0", None, [0], np.array([0, 1])]
BAD_STATES = [
    ({"state": [1.5, 1, 0]}, "three whole numbers"),
    ({"state": [True, 1, 0]}, "three whole numbers"),
    ({"state": [1, 1]}, "three whole numbers"),
    ({"state": "x"}, "three whole numbers"),
    ({"state": "abc"}, "three whole numbers"),
    ({"state": [float("nan"), 1, 0]}, "three whole numbers"),
    ({"state": [0, 0, 0]}, "not a free cell"),
    ({"state": [1, 1, 8]}, "not a free cell"),
    ({"state": [10**30, 1, 0]}, "not a free cell"),
    ("x", "options must be a dict"),
    ([1, 1, 0], "options must be a dict"),
]


@pytest.fixture(scope="module")
def grid_env():
    env = WheelchairGridEnv()
    yield env
    env.close()


@pytest.mark.parametrize("action", BAD_ACTIONS, ids=repr)
def test_grid_step_refuses_what_is_not_an_action(grid_env, action):
    grid_env.reset(seed=0)
    with pytest.raises(UserInputError, match=r"is not in Discrete\(3\): expected one of 0 \(forward\)"):
        grid_env.step(action)


@pytest.mark.parametrize("options, message", BAD_STATES, ids=repr)
def test_grid_reset_refuses_bad_start_states(grid_env, options, message):
    with pytest.raises(UserInputError, match=message) as info:
        grid_env.reset(seed=0, options=options)
    assert "\n" not in str(info.value)


def test_grid_accepts_whole_numbers_of_any_integer_type(grid_env):
    x, y, k = grid_env.world.state_tuple(17)
    for state in ([x, y, k], (np.int64(x), np.int32(y), np.uint8(k)), np.array([x, y, k])):
        _, info = grid_env.reset(seed=0, options={"state": state})
        assert info["state"] == [x, y, k]
    for action in (0, np.int64(1), np.array(2)):
        grid_env.step(action)
    _, info = grid_env.reset(seed=0, options={})  # no state asked: a random start
    assert len(info["state"]) == 3


def test_bullet_env_refuses_the_same(grid_env):
    from sim.envs.bullet_env import WheelchairBulletEnv

    env = WheelchairBulletEnv()
    try:
        for options, message in BAD_STATES:
            with pytest.raises(UserInputError, match=message):
                env.reset(seed=0, options=options)
        x, y, k = grid_env.world.state_tuple(17)
        _, info = env.reset(seed=0, options={"state": [x, y, k]})
        assert info["state"] == [x, y, k]
        for action in (True, 3, 1.5, "0"):
            with pytest.raises(UserInputError, match=r"is not in Discrete\(3\)"):
                env.step(action)
    finally:
        env.close()
