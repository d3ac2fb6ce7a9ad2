"""The bullet twin of the grid world: the chair in the flat, acting and sensing at the level of
the grid's discrete states and observations (docs/bullet.md).

:meth:`BulletTwin.act` runs one grid action as a motion primitive, with the grid's semantics:
with probability ``1 - success_prob`` an actuator fault makes it do nothing (the caller may pass
the draw, so that a grid world and a bullet world can share fault draws); a ``forward`` that the
chair's own scan reads as blocked is refused (shared-control collision avoidance) and does
nothing either. The discrete state is read from the continuous pose.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.bullet.chair import Chair
from sim.bullet.noise import NoiseModel, noise_model
from sim.bullet.physics import PhysicsProfile
from sim.bullet.primitives import MotionController, MotionLimits
from sim.bullet.sensors import RangeScanner, Reading
from sim.bullet.world import DEFAULT_CELL_SIZE, BulletWorld
from sim.core import HEADING_ANGLE, HEADING_STEPS, N_HEADINGS, Action, turn
from sim.maps import GridMap, load_map


@dataclass(frozen=True)
class PrimitiveOutcome:
    """What one action did: ``moved``, ``fault`` (actuator fault: nothing), ``refused`` (a
    forward toward an obstacle: nothing), ``timeout`` (the controller gave up, at its time-out
    or stuck; a forward then returns to its start pose), and the simulated seconds it took."""

    action: int
    outcome: str
    sim_time: float
    max_tilt: float = 0.0  # largest tilt from upright during the primitive (rad)


class BulletTwin:
    """A chair in a flat built from ``grid_map``; ``seed`` seeds the actuator-fault and noise
    draws unless :meth:`set_generators` supplies generators. ``physics`` is a profile of
    :mod:`sim.bullet.physics` (None: the default, ``fast``); ``time_step``, when given, replaces
    its physics step."""

    def __init__(
        self,
        grid_map: GridMap | None = None,
        cell_size: float = DEFAULT_CELL_SIZE,
        time_step: float | None = None,
        noise: str | dict | NoiseModel | None = "ideal",
        success_prob: float = 0.9,
        limits: MotionLimits | None = None,
        gui: bool = False,
        seed: int | None = None,
        physics: str | PhysicsProfile | None = None,
    ):
        if not 0.0 <= success_prob <= 1.0:
            raise ValueError(f"success_prob must be in [0, 1], got {success_prob}")
        self.map = grid_map if grid_map is not None else load_map()
        self.noise = noise_model(noise)
        self.success_prob = float(success_prob)
        self.world = BulletWorld(self.map, cell_size, time_step, gui=gui, physics=physics)
        self.chair = Chair(self.world)
        self.controller = MotionController(self.world, self.chair, limits)
        self.scanner = RangeScanner(self.world)
        seeds = np.random.SeedSequence(seed).spawn(2)
        self.actuator_rng = np.random.default_rng(seeds[0])
        self.noise_rng = np.random.default_rng(seeds[1])
        self._reading: Reading | None = None
        self.sim_time = 0.0
        self.primitives = 0

    def set_generators(self, actuator_rng: np.random.Generator, noise_rng: np.random.Generator) -> None:
        self.actuator_rng = actuator_rng
        self.noise_rng = noise_rng

    # ------------------------------------------------------------------ state
    @property
    def cell_size(self) -> float:
        return self.world.cell_size

    def place(self, x: int, y: int, heading: int) -> None:
        """Put the chair at rest on the centre of free cell ``(x, y)`` facing ``heading``."""
        if self.map.is_wall(int(x), int(y)) or not 0 <= int(heading) < N_HEADINGS:
            raise ValueError(f"({x}, {y}, {heading}) is not a free cell with a heading 0..7")
        cx, cy = self.world.cell_centre(int(x), int(y))
        self.place_pose(cx, cy, int(heading) * HEADING_ANGLE)

    def place_pose(self, x_m: float, y_m: float, yaw: float) -> None:
        """Put the chair at rest at any pose (tests place it off-centre)."""
        self.chair.place(x_m, y_m, yaw)
        self._reading = None

    def pose(self) -> tuple[float, float, float]:
        """``(x_m, y_m, yaw_rad)``."""
        return self.chair.pose()

    def state(self) -> tuple[int, int, int]:
        """The discrete state read from the pose: the cell under the turning centre and the
        nearest of the 8 headings."""
        x, y, yaw = self.chair.pose()
        cx, cy = self.world.cell_of(x, y)
        return cx, cy, int(round(yaw / HEADING_ANGLE)) % N_HEADINGS

    # ------------------------------------------------------------------ sensing
    def reading(self) -> Reading:
        """The chair's scan of where it stands, discretised (kept until the chair moves)."""
        if self._reading is None:
            x, y, yaw = self.chair.sensor_pose()
            self._reading = self.scanner.read(x, y, yaw, self.noise, self.noise_rng)
        return self._reading

    def observe(self, model: str = "obstacle") -> int:
        return self.reading().observation(model)

    # ------------------------------------------------------------------ acting
    def act(self, action: int, success: bool | None = None) -> PrimitiveOutcome:
        """Run ``action``; ``success`` is the actuator draw (None: draw it from
        ``actuator_rng`` as the grid does, uniform < success_prob)."""
        action = int(action)
        if action not in (Action.FORWARD, Action.LEFT, Action.RIGHT):
            raise ValueError(f"action must be 0, 1 or 2, got {action}")
        if success is None:
            success = bool(self.actuator_rng.random() < self.success_prob)
        self.primitives += 1
        if not success:
            return PrimitiveOutcome(action, "fault", 0.0)
        x, y, k = self.state()
        if action == Action.FORWARD and self.reading().ahead:
            return PrimitiveOutcome(action, "refused", 0.0)
        if self.noise.varies_friction:
            self.chair.set_wheel_friction(
                float(self.noise_rng.uniform(self.noise.wheel_friction_min, self.noise.wheel_friction_max))
            )
        start = self.world.cell_centre(x, y)
        if action == Action.FORWARD:
            dx, dy = (int(v) for v in HEADING_STEPS[k])
            target = self.world.cell_centre(x + dx, y + dy)
            result = self.controller.drive_to(target[0], target[1], k * HEADING_ANGLE)
            elapsed, tilt = result.sim_time, result.max_tilt
            if not result.reached:
                back = self.controller.return_to(start[0], start[1], k * HEADING_ANGLE)
                elapsed, tilt = elapsed + back.sim_time, max(tilt, back.max_tilt)
        else:
            result = self.controller.turn_to(start[0], start[1], turn(k, action) * HEADING_ANGLE)
            elapsed, tilt = result.sim_time, result.max_tilt
        self._reading = None
        self.sim_time += elapsed
        return PrimitiveOutcome(action, "moved" if result.reached else "timeout", elapsed, tilt)

    def close(self) -> None:
        self.world.close()
