"""Physics profiles (issue 15): names and errors, what each setting does to the world and the chair,
profiles that do not leak into each other, the merged chair's poses, and the vector env (that the
merged chair loads silently: tests/test_bullet_determinism.py)."""

import math
from dataclasses import replace

import gymnasium as gym
import numpy as np
import pybullet as pb
import pytest

import sim  # noqa: F401  (registers the environments)
from sim.bullet.chair import SENSOR_HEIGHT, WHEEL_RADIUS
from sim.bullet.physics import (
    DEFAULT_PHYSICS,
    PROFILES,
    PhysicsProfile,
    describe,
    physics_name,
    physics_profile,
)
from sim.bullet.twin import BulletTwin
from sim.core import Action


def test_names_defaults_and_errors():
    assert DEFAULT_PHYSICS == "fast" and set(PROFILES) == {"accurate", "fast"}
    assert physics_profile(None) is PROFILES["fast"] and physics_profile("accurate") == PhysicsProfile()
    custom = replace(PROFILES["fast"], solver_iterations=20)
    assert physics_profile(custom) is custom and physics_name(custom) == "custom"
    assert physics_name("fast") == "fast" and describe(PROFILES["accurate"])["time_step"] == 1 / 240
    for bad in ("quick", 3):
        with pytest.raises(ValueError):
            physics_profile(bad)
    for bad in ({"time_step": 1 / 30}, {"time_step": 0.0}, {"solver_iterations": 0}, {"settle_periods": -1},
                {"stop_distance": 0.0}, {"solver_iterations": 2.5}):
        with pytest.raises(ValueError):
            PhysicsProfile(**bad)
    with pytest.raises(ValueError, match="physics profile"):
        gym.make("WheelchairBullet-v0", physics="quick")


@pytest.mark.parametrize("name, steps, substeps, joints", [("accurate", 1 / 240, 4, 9), ("fast", 1 / 60, 1, 2)])
def test_each_profile_builds_its_world(name, steps, substeps, joints):
    env = gym.make("WheelchairBullet-v0", physics=name).unwrapped
    try:
        world, chair = env.twin.world, env.twin.chair
        assert world.physics == PROFILES[name] and world.time_step == pytest.approx(steps)
        assert world.substeps == substeps and world.control_period == pytest.approx(1 / 60)
        assert pb.getNumJoints(chair.body, physicsClientId=world.client) == joints
        # the merged base has one friction for its shapes: the chassis's, as walls meet it unmerged
        assert pb.getDynamicsInfo(chair.body, -1, physicsClientId=world.client)[1] == 0.5
        assert chair.merged == (name == "fast")
    finally:
        env.close()
    # time_step replaces the profile's step and keeps the rest
    twin = BulletTwin(physics="fast", time_step=1 / 120)
    try:
        assert twin.world.substeps == 2 and twin.world.physics == replace(PROFILES["fast"], time_step=1 / 120)
    finally:
        twin.close()


def test_the_merged_chair_reports_the_turning_centre():
    """PyBullet reports the merged base's centre of mass (2 cm above and 6 mm behind the axle):
    placing and reading go through the inertial frame, so a placed pose reads back exactly and
    the sensor mount sits over the axle at the mast's height, as in the unmerged chair."""
    twin = BulletTwin(physics="fast")
    try:
        for x, y, yaw in [(18.125, 19.375, 0.0), (10.0, 3.3, 2.0), (5.0, 7.0, -2.9)]:
            twin.place_pose(x, y, yaw)
            assert twin.pose() == pytest.approx((x, y, yaw), abs=1e-12)
            assert twin.chair.sensor_pose() == pytest.approx((x, y, yaw), abs=1e-12)
            com = pb.getBasePositionAndOrientation(twin.chair.body, physicsClientId=twin.world.client)[0]
            assert math.hypot(com[0] - x, com[1] - y) > 0.005  # the raw position is not the pose
        (_, _, z), quat = twin.chair.base_state()
        assert z == pytest.approx(WHEEL_RADIUS) and pb.getEulerFromQuaternion(quat)[2] == pytest.approx(-2.9)
    finally:
        twin.close()


@pytest.mark.parametrize("physics", ["accurate", "fast"])
def test_sensor_mount_pose_is_the_mast_top(physics):
    """After a drive (the chair pitched a little on its casters), the sensor pose computed from the
    base frame is the mount link's own (read from PyBullet where the link exists) or the mast top."""
    twin = BulletTwin(physics=physics, seed=0)
    try:
        twin.place(14, 15, 1)
        twin.chair.drive(1.0, 0.3)
        for _ in range(40):
            twin.world.step()
        (px, py, pz), quat = twin.chair.base_state()
        rot = np.array(pb.getMatrixFromQuaternion(quat)).reshape(3, 3)
        top = np.array([px, py, pz]) + rot @ [0.0, 0.0, SENSOR_HEIGHT]
        sx, sy, syaw = twin.chair.sensor_pose()
        assert (sx, sy) == pytest.approx(tuple(top[:2]), abs=1e-9) and math.hypot(sx - px, sy - py) > 1e-4
        if not twin.chair.merged:
            link = pb.getLinkState(twin.chair.body, 8, computeForwardKinematics=1, physicsClientId=twin.world.client)
            assert (sx, sy) == pytest.approx(link[4][:2], abs=1e-5)  # PyBullet's link state is single precision
    finally:
        twin.close()


def _trajectory(physics, n=12):
    twin = BulletTwin(seed=3, physics=physics)
    try:
        twin.place(14, 15, 0)
        out = []
        for a in [Action.FORWARD, Action.LEFT, Action.FORWARD, Action.RIGHT] * (n // 4):
            o = twin.act(a, success=True)
            out.append((o.outcome, o.sim_time, twin.pose()))
        return out
    finally:
        twin.close()


def test_profiles_do_not_leak_into_each_other():
    """Engine parameters are per client: a fast world in the same process, before or alongside,
    leaves the accurate one's trajectory bit for bit as it is alone."""
    alone = _trajectory("accurate")
    fast = BulletTwin(physics="fast")
    try:
        fast.place(14, 15, 0)
        fast.act(Action.FORWARD, success=True)
        assert _trajectory("accurate") == alone
    finally:
        fast.close()
    assert _trajectory("fast") != alone


def test_async_vector_env():
    """gymnasium.vector.AsyncVectorEnv over WheelchairBullet-v0: two worker processes, each env
    seeded as gymnasium seeds them (seed, seed + 1), the same as two plain envs."""
    envs = gym.vector.AsyncVectorEnv([lambda: gym.make("WheelchairBullet-v0", observation_model="neighbors")] * 2)
    try:
        assert envs.single_observation_space == gym.spaces.Discrete(256)
        obs, infos = envs.reset(seed=7)
        rows = [(obs.copy(), infos["state"].copy())]
        for a in ([0, 1], [0, 0], [2, 0], [0, 1]):
            obs, reward, terminated, truncated, infos = envs.step(np.array(a))
            assert obs.shape == (2,) and not terminated.any() and not truncated.any()
            rows.append((obs.copy(), infos["state"].copy()))
    finally:
        envs.close()
    for i in range(2):
        env = gym.make("WheelchairBullet-v0", observation_model="neighbors")
        try:
            o, info = env.reset(seed=7 + i)
            assert o == rows[0][0][i] and list(info["state"]) == list(rows[0][1][i])
            for a, (obs_i, state_i) in zip(([0, 1], [0, 0], [2, 0], [0, 1]), rows[1:]):
                o, _, _, _, info = env.step(a[i])
                assert o == obs_i[i] and list(info["state"]) == list(state_i[i])
        finally:
            env.close()
