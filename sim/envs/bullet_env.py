"""``WheelchairBullet-v0``: the grid world's PyBullet twin as a Gymnasium environment."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sim.bullet.physics import PhysicsProfile
from sim.bullet.twin import BulletTwin
from sim.bullet.world import DEFAULT_CELL_SIZE
from sim.envs.checks import check_action, state_from_options
from sim.maps import load_map
from sim.world import OBSERVATION_SIZES, GridWorld, check_observation_model


class WheelchairBulletEnv(gym.Env):
    """
    ## Description

    The wheelchair of `WheelchairGrid-v0` as a physics simulation (docs/bullet.md): a powered
    mid-wheel-drive chair (urdf/wheelchair.urdf) in a flat built from the same map file,
    `cell_size` metres per cell. Each action is a closed-loop motion primitive on the drive
    wheels; each observation is the chair's ray scan discretised into the grid's observation
    model. With the `"ideal"` noise preset the discrete states and observations are the grid's.

    ## Action Space

    `Discrete(3)`, as in the grid; each action succeeds with probability `success_prob`
    (an actuator fault otherwise: the primitive does nothing).

    | Num | Action  | Primitive                                                                 |
    |-----|---------|---------------------------------------------------------------------------|
    | 0   | forward | drive to the next cell centre; refused (no effect) if the scan reads it blocked |
    | 1   | left    | turn in place by 45 degrees counter-clockwise                              |
    | 2   | right   | turn in place by 45 degrees clockwise                                      |

    ## Observation Space

    As `WheelchairGrid-v0`, chosen by `observation_model`: `"obstacle"` (`Discrete(3)`),
    `"neighbors"` (`Discrete(256)`, walls of the 8 cells around in the world frame) or
    `"heading-ahead"` (`Discrete(16)`), read from the scan.

    ## Rewards, Termination

    Reward is always 0; the episode never terminates or truncates by itself.

    ## Starting State

    Uniform over the free states, drawn from `np_random` (the same draw as the grid env's, so
    both envs start alike from one seed); or `reset(options={"state": [x, y, k]})`.

    ## Info

    `info["state"]` is `[x, y, heading]` read from the pose, `info["pose"]` is
    `[x_m, y_m, yaw_rad]`; after a step also `info["outcome"]` (`moved`, `fault`, `refused`,
    `timeout`) and `info["sim_time"]` (simulated seconds of the primitive).

    ## Arguments

    `map_path` (None: the default map), `observation_model`, `success_prob`, `render_mode`
    (`"rgb_array"`: the chair in the flat, software-rendered), `noise` (`"ideal"`,
    `"realistic"` or a dict of parameters of `sim.bullet.noise.NoiseModel`), `physics`
    (`"fast"`, the default, or `"accurate"`, the reference; a profile of `sim.bullet.physics`),
    `time_step` (replaces the profile's physics step: 1/60 s for `fast`, 1/240 s for
    `accurate`), `cell_size` (m, default 1.25).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(
        self,
        map_path: str | None = None,
        observation_model: str = "obstacle",
        success_prob: float = 0.9,
        render_mode: str | None = None,
        noise: str | dict | None = "ideal",
        time_step: float | None = None,
        cell_size: float = DEFAULT_CELL_SIZE,
        physics: str | PhysicsProfile | None = None,
    ):
        self.observation_model = check_observation_model(observation_model)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None")
        grid_map = load_map(map_path)
        self.world = GridWorld(grid_map, success_prob)  # state indexing for the uniform start
        self.twin = BulletTwin(grid_map, cell_size=cell_size, time_step=time_step, noise=noise,
                               success_prob=success_prob, physics=physics)
        self.render_mode = render_mode
        self.action_space = spaces.Discrete(3)
        self.observation_space = spaces.Discrete(OBSERVATION_SIZES[observation_model])
        self._noise_rng: np.random.Generator | None = None
        self._closed = False

    def _info(self) -> dict[str, Any]:
        return {"state": list(self.twin.state()), "pose": [float(v) for v in self.twin.pose()]}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None or self._noise_rng is None:
            # a child stream of the seed: noise draws never shift the start and fault draws
            seed_seq = getattr(self.np_random.bit_generator, "seed_seq", None)
            if seed_seq is not None:
                self._noise_rng = np.random.default_rng(seed_seq.spawn(1)[0])
            else:  # a generator set by hand without a seed sequence: draw a seed from it
                self._noise_rng = np.random.default_rng(int(self.np_random.integers(2**63)))
        state = state_from_options(options, self.world)  # checked before anything moves
        self.twin.set_generators(self.np_random, self._noise_rng)
        if state is not None:
            x, y, k = state
        else:
            x, y, k = self.world.state_tuple(int(self.np_random.integers(self.world.n_states)))
        self.twin.place(x, y, k)
        return self.twin.observe(self.observation_model), self._info()

    def step(self, action):
        action = check_action(action, self.action_space)
        success = bool(self.np_random.random() < self.twin.success_prob)
        outcome = self.twin.act(action, success)
        info = self._info()
        info["outcome"] = outcome.outcome
        info["sim_time"] = outcome.sim_time
        return self.twin.observe(self.observation_model), 0.0, False, False, info

    def render(self):
        if self.render_mode == "rgb_array":
            from sim.bullet.render import render_chair

            return render_chair(self.twin)
        return None

    def close(self):
        if not self._closed:
            self._closed = True
            self.twin.close()
        super().close()
