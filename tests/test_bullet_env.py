"""``WheelchairBullet-v0``: Gymnasium's checks, the info keys, reset options, seeding, render,
close, and lockstep agreement with ``WheelchairGrid-v0`` under ideal noise."""

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import sim  # noqa: F401


@pytest.mark.parametrize("model, size, render", [("obstacle", 3, True), ("neighbors", 256, False),
                                                 ("heading-ahead", 16, False)])
def test_check_env_without_warnings(model, size, render):
    """Every observation model; the picture (the same for every model) with one of them."""
    env = gym.make("WheelchairBullet-v0", observation_model=model, render_mode="rgb_array" if render else None)
    try:
        assert env.observation_space == gym.spaces.Discrete(size)
        assert env.action_space == gym.spaces.Discrete(3)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            check_env(env.unwrapped, skip_render_check=not render)
        env.reset(seed=0)
        image = env.render()
        if render:
            assert image.shape == (360, 480, 3) and image.dtype == np.uint8 and image.std() > 10
        else:
            assert image is None
    finally:
        env.close()


def test_info_reset_options_and_errors():
    env = gym.make("WheelchairBullet-v0", noise="ideal", time_step=1 / 240, cell_size=1.25).unwrapped
    try:
        obs, info = env.reset(seed=1, options={"state": [14, 15, 2]})
        assert info["state"] == [14, 15, 2]
        x, y, yaw = info["pose"]
        assert (x, y) == pytest.approx((14.5 * 1.25, 15.5 * 1.25)) and yaw == pytest.approx(math.pi / 2)
        assert all(isinstance(v, int) for v in info["state"]) and all(isinstance(v, float) for v in info["pose"])
        obs, reward, terminated, truncated, info = env.step(0)
        assert info["outcome"] in ("moved", "fault") and reward == 0.0 and not terminated and not truncated
        for bad in ([0, 0, 0], [14, 15, 8], [14, 15]):
            with pytest.raises(ValueError):
                env.reset(options={"state": bad})
        with pytest.raises(ValueError):
            env.step(3)
    finally:
        env.close()
    with pytest.raises(ValueError):
        gym.make("WheelchairBullet-v0", observation_model="sonar")
    with pytest.raises(ValueError):
        gym.make("WheelchairBullet-v0", noise="loud")


def test_close_is_idempotent():
    env = gym.make("WheelchairBullet-v0").unwrapped
    env.reset(seed=0)
    env.close()
    env.close()


def roll(env, seed, steps):
    obs, info = env.reset(seed=seed)
    out = [(obs, tuple(info["state"]))]
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        obs, _, _, _, info = env.step(int(rng.integers(3)))
        out.append((obs, tuple(info["state"])))
    return out


def test_lockstep_with_the_grid_env_under_ideal_noise():
    """Same seed: the same start, the same fault draws, the same states and observations."""
    for model in ("neighbors", "obstacle"):
        bullet = gym.make("WheelchairBullet-v0", observation_model=model).unwrapped
        grid = gym.make("WheelchairGrid-v0", observation_model=model).unwrapped
        try:
            assert roll(bullet, 8, 40) == roll(grid, 8, 40)
        finally:
            bullet.close()


def test_uniform_start_over_free_states():
    env = gym.make("WheelchairBullet-v0").unwrapped
    try:
        starts = {tuple(env.reset(seed=s)[1]["state"]) for s in range(30)}
        assert len(starts) > 25
        assert all(not env.twin.map.is_wall(x, y) for x, y, _ in starts)
    finally:
        env.close()
