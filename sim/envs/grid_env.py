"""``WheelchairGrid-v0``: the paper's ideal grid world as a Gymnasium environment."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sim.envs.checks import check_action, state_from_options
from sim.maps import load_map
from sim.render import render_grid
from sim.world import OBSERVATION_SIZES, GridWorld, check_observation_model


class WheelchairGridEnv(gym.Env):
    """
    ## Description

    The wheelchair of "A Predictive Model for Imitation Learning in Partially Observable
    Environments" on a grid map (the default: 20 x 20, 275 free cells, 2200 states). The state is
    the cell and one of 8 headings; the agent perceives only a discrete observation of its
    surroundings. There is no task reward: the environment is a world for teachers and learners.

    ## Action Space

    `Discrete(3)`; each action succeeds with probability `success_prob` (default 0.9) and
    otherwise has no effect.

    | Num | Action  | Effect                                                             |
    |-----|---------|--------------------------------------------------------------------|
    | 0   | forward | one cell along the heading; none if blocked (wall, or cut corner)  |
    | 1   | left    | heading k -> k + 1 (mod 8), 45 degrees counter-clockwise           |
    | 2   | right   | heading k -> k - 1 (mod 8), 45 degrees clockwise                   |

    ## Observation Space

    Chosen by `observation_model`:

    | observation_model | Space          | Observation                                              |
    |-------------------|----------------|----------------------------------------------------------|
    | `"obstacle"`      | `Discrete(3)`  | 0 clear, 1 near (obstacle after one move), 2 ahead       |
    | `"neighbors"`     | `Discrete(256)`| sum over k of 2^k [cell of heading k is a wall]          |
    | `"heading-ahead"` | `Discrete(16)` | 2 * heading + [ahead]                                    |

    ## Rewards, Termination

    Reward is always 0; the episode never terminates or truncates by itself (wrap it in a
    `TimeLimit`, or cut the stream into episodes as the protocols do).

    ## Starting State

    Uniform over the free states, drawn from `np_random`; or `reset(options={"state": [x, y, k]})`.

    ## Info

    `info["state"]` is `[x, y, heading]` after `reset` and every `step`.

    ## Arguments

    `map_path` (None: the default map), `observation_model`, `success_prob`, `render_mode`
    (`"rgb_array"`: a picture of the map and the chair), `sensor` (None: the ideal tables; a
    `sensor-model` file or `SensorModel` from `wheelchair-ppr calibrate`: the observation is the
    chair's noisy reading, drawn from the calibrated distribution of the state as the bullet
    chair reads it: kept while the chair stands still, and a `forward` the reading blocks does
    nothing; `info["true_observation"]` then holds the ideal observation). See
    docs/sensor-model.md.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(
        self,
        map_path: str | None = None,
        observation_model: str = "obstacle",
        success_prob: float = 0.9,
        render_mode: str | None = None,
        sensor=None,
    ):
        self.observation_model = check_observation_model(observation_model)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None")
        self.world = GridWorld(load_map(map_path), success_prob)
        self.render_mode = render_mode
        self.action_space = spaces.Discrete(3)
        self.observation_space = spaces.Discrete(OBSERVATION_SIZES[observation_model])
        self._obs_table = self.world.observations[observation_model]
        self._state = 0
        self._sampler = None
        if sensor is not None:
            from sim.sensor_model import ObservationSampler, load_sensor

            self._sampler = ObservationSampler(load_sensor(sensor, self.world), observation_model)
        self._reading = 0

    def _info(self) -> dict[str, Any]:
        info = {"state": list(self.world.state_tuple(self._state))}
        if self._sampler is not None:
            info["true_observation"] = int(self._obs_table[self._state])
        return info

    def _observe(self, moved: bool) -> int:
        """The ideal observation, or the sensor's reading (drawn anew when the chair moved)."""
        if self._sampler is None:
            return int(self._obs_table[self._state])
        if moved:
            self._reading = int(self._sampler.draw_many(np.array([self._state]), np.array([self.np_random.random()]))[0])
        return self._reading

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        state = state_from_options(options, self.world)
        if state is not None:
            self._state = self.world.state_index(*state)
        else:
            self._state = int(self.np_random.integers(self.world.n_states))
        return self._observe(True), self._info()

    def step(self, action):
        action = check_action(action, self.action_space)
        success = self.np_random.random() < self.world.success_prob
        if self._sampler is not None and action == 0 and self._sampler.ahead[self._state, self._reading]:
            success = False  # the chair refuses a forward its reading blocks
        self._state = self.world.step_outcome(self._state, action, success)
        return self._observe(success), 0.0, False, False, self._info()

    def render(self):
        if self.render_mode == "rgb_array":
            return render_grid(self.world.map, self.world.state_tuple(self._state))
        return None
