"""The random-walk robustness check of the bullet world (issue 6; docs/bullet.md).

After every primitive of a walk of uniformly random actions (with actuator faults): the chair is
on a free cell, its pose is finite and within the stopping tolerance of that cell's centre and
heading, it touches no wall, and it never tilted past the tip-over limit during the primitive.
Time-outs are counted among the outcomes (none happen with ideal sensing; with noise, a forward
the scan wrongly cleared meets the wall, gives up and returns to its start).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import pybullet as pb

from sim.bullet.primitives import StopTolerance, wrap
from sim.bullet.twin import BulletTwin

TILT_LIMIT = math.radians(10.0)


@dataclass
class WalkReport:
    primitives: int = 0
    seconds: float = 0.0  # wall-clock
    cpu_seconds: float = 0.0  # this process's CPU time (the one-core figure on a shared machine)
    sim_time: float = 0.0  # simulated
    physics_steps: int = 0
    max_position_error: float = 0.0  # m
    max_heading_error: float = 0.0  # rad
    max_tilt: float = 0.0  # rad
    outcomes: dict = field(default_factory=dict)
    failures: list = field(default_factory=list)  # (primitive, what) of every broken invariant
    states: list = field(default_factory=list)  # the discrete state after every checked primitive

    @property
    def ok(self) -> bool:
        return not self.failures

    @property
    def primitives_per_second(self) -> float:
        return self.primitives / self.seconds if self.seconds else 0.0

    @property
    def real_time_factor(self) -> float:
        return self.sim_time / self.seconds if self.seconds else 0.0

    @property
    def cpu_primitives_per_second(self) -> float:
        return self.primitives / self.cpu_seconds if self.cpu_seconds else 0.0

    @property
    def cpu_real_time_factor(self) -> float:
        return self.sim_time / self.cpu_seconds if self.cpu_seconds else 0.0


def random_walk(
    twin: BulletTwin, primitives: int, seed: int = 0, tolerance: StopTolerance | None = None,
    check: bool = True,
) -> WalkReport:
    """Drive ``twin`` from a random free state with random actions; ``check`` tests the
    invariants after every primitive (the timing then includes the checks, a few percent)."""
    tol = tolerance if tolerance is not None else StopTolerance()
    rng = np.random.default_rng(seed)
    cells = twin.map.free_cells()
    x, y = cells[int(rng.integers(len(cells)))]
    twin.place(x, y, int(rng.integers(8)))
    report = WalkReport()
    steps0, sim0 = twin.world.physics_steps, twin.sim_time
    cid, chair, floor = twin.world.client, twin.chair.body, twin.world.floor
    start, cpu_start = time.perf_counter(), time.process_time()
    for i in range(primitives):
        outcome = twin.act(int(rng.integers(3)), bool(rng.random() < twin.success_prob))
        report.outcomes[outcome.outcome] = report.outcomes.get(outcome.outcome, 0) + 1
        if not check:
            continue
        px, py, yaw = twin.pose()
        if not all(math.isfinite(v) for v in (px, py, yaw)):
            report.failures.append((i, "NaN pose"))
            break
        cx, cy, k = twin.state()
        report.states.append((cx, cy, k))
        if twin.map.is_wall(cx, cy):
            report.failures.append((i, f"in wall cell ({cx}, {cy})"))
        centre = twin.world.cell_centre(cx, cy)
        d = math.hypot(px - centre[0], py - centre[1])
        h = abs(wrap(yaw - k * math.pi / 4))
        report.max_position_error = max(report.max_position_error, d)
        report.max_heading_error = max(report.max_heading_error, h)
        report.max_tilt = max(report.max_tilt, outcome.max_tilt)
        if d > tol.position or h > tol.heading:
            report.failures.append((i, f"pose {px:.3f} {py:.3f} {yaw:.4f} off state ({cx}, {cy}, {k})"))
        if outcome.max_tilt > TILT_LIMIT:
            report.failures.append((i, f"tilted {math.degrees(outcome.max_tilt):.1f} degrees"))
        if any(c[2] != floor for c in pb.getContactPoints(bodyA=chair, physicsClientId=cid)):
            report.failures.append((i, "touches a wall"))
    report.seconds = time.perf_counter() - start
    report.cpu_seconds = time.process_time() - cpu_start
    report.primitives = primitives
    report.sim_time = twin.sim_time - sim0
    report.physics_steps = twin.world.physics_steps - steps0
    return report
