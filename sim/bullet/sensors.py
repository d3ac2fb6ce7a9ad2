"""The chair's range scanner and how its scan becomes the grid's observations (docs/bullet.md).

The scanner is a 360-degree lidar of 0.25-degree resolution on the sensor mount, on the turning
axis; ``rayTestBatch`` casts the beams the chair reads: a ring of ``n_rays`` evenly spaced beams
(offset by half a spacing, so none runs along a heading at an ideal pose) and, for each corner of
the cell the chair stands in, the beam nearest the corner's direction.

A scan is read as *free-space evidence*: every point of a beam short of its return (less a
margin) lies in free space; the wall boxes fill every wall cell but for a thin set-back at faces
toward free cells (:func:`sim.bullet.world.wall_boxes`), so a point in free space well inside a
cell (not within ``cell_margin`` of its edges) proves that cell free. A cell of the 5 x 5 window
around the chair is a wall unless the scan proves it free. This sidesteps the fragile geometry of
a beam aimed at a diagonal neighbour (it runs exactly through the corner shared by four cells):
no beam's reading depends on where exactly it meets a corner, and every cell the observations
need is crossed through its interior by several beams whenever it matters. The one cell the ring
cannot see, a free diagonal neighbour between two orthogonal walls, the corner beam sees through
the gap the walls' set-backs leave where they meet.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pybullet as pb

from sim.bullet.chair import SENSOR_HEIGHT, WHEEL_RADIUS
from sim.bullet.noise import NoiseModel
from sim.bullet.world import BulletWorld
from sim.core import HEADING_ANGLE, HEADING_STEPS, N_HEADINGS

#: Angular resolution of the lidar (rad): the corner beams are its beams nearest the corners.
BEAM_RESOLUTION = math.radians(0.25)
#: Cells either side of the chair's cell in the evidence window (the observations need 2).
WINDOW = 2


@dataclass(frozen=True)
class Reading:
    """The discrete observations of one scan (docs/spec.md section 2), in the world frame."""

    heading: int  # the heading the chair read its scan with
    neighbors: int  # sum over k of 2^k [cell of heading k is a wall]
    ahead: bool  # forward is blocked (target wall, or a cut corner)
    near: bool  # not ahead, and forward would be blocked from the next cell

    @property
    def obstacle(self) -> int:
        return 2 if self.ahead else (1 if self.near else 0)

    @property
    def heading_ahead(self) -> int:
        return 2 * self.heading + int(self.ahead)

    def observation(self, model: str) -> int:
        if model == "obstacle":
            return self.obstacle
        if model == "neighbors":
            return self.neighbors
        if model == "heading-ahead":
            return self.heading_ahead
        raise ValueError(f"unknown observation model {model!r}")


class RangeScanner:
    """``n_rays`` horizontal rays of ``max_range_cells`` cells from the sensor mount."""

    def __init__(
        self,
        world: BulletWorld,
        n_rays: int = 72,
        max_range_cells: float = 3.0,
        free_margin: float = 0.10,
        sample_step_cells: float = 0.05,
        cell_margin: float = 0.10,
    ):
        cs = world.cell_size
        self.world = world
        self.n_rays = int(n_rays)
        self.max_range = max_range_cells * cs
        #: evidence stops this far (m) short of a return: 5 sigma of the realistic range noise
        self.free_margin = float(free_margin)
        #: chair-frame ray angles, offset by half a spacing so none runs along a heading
        self.offsets = (np.arange(self.n_rays) + 0.5) * (2.0 * math.pi / self.n_rays)
        self.samples = (np.arange(int(math.ceil(max_range_cells / sample_step_cells))) + 0.5) * (
            sample_step_cells * cs
        )
        self.height = WHEEL_RADIUS + SENSOR_HEIGHT
        #: a point closer than this (in cells) to a cell's edge proves nothing: a heading error of
        #: 2 degrees misplaces a point 3.75 m away by 0.1 cell
        self.cell_margin = float(cell_margin)

    def corner_beams(self, x: float, y: float, yaw_read: float) -> np.ndarray:
        """Chair-frame angles of the lidar beams nearest the 4 corners of the cell under
        ``(x, y)``, chosen with the heading the chair believes (``yaw_read``)."""
        cs = self.world.cell_size
        cx, cy = math.floor(x / cs), math.floor(y / cs)
        out = []
        for i in (0, 1):
            for j in (0, 1):
                a = math.atan2((cy + j) * cs - y, (cx + i) * cs - x) - yaw_read
                out.append(round(a / BEAM_RESOLUTION) * BEAM_RESOLUTION)
        return np.array(out)

    def cast(self, x: float, y: float, yaw: float, beams: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Ranges (m) and whether each beam returned, for a chair at ``(x, y, yaw)``; ``beams``
        are chair-frame angles (default: the ring)."""
        angles = yaw + (self.offsets if beams is None else beams)
        r, z = self.max_range, self.height
        starts = [[x, y, z]] * len(angles)
        ends = [[x + r * math.cos(a), y + r * math.sin(a), z] for a in angles.tolist()]
        results = pb.rayTestBatch(starts, ends, physicsClientId=self.world.client)
        # at the mount's height there is nothing but walls to hit (the chair has no collision
        # shape up there); PyBullet reports the walls' maximal-coordinate links as body -1
        fractions = np.array([res[2] for res in results])
        hit = fractions < 1.0
        ranges = fractions * r
        return ranges, hit

    def read(
        self, x: float, y: float, yaw: float, noise: NoiseModel | None = None,
        rng: np.random.Generator | None = None,
    ) -> Reading:
        """Scan from the pose and discretise; ``noise`` (with ``rng``) perturbs the scan."""
        noisy = noise is not None and not noise.is_ideal
        if noisy and rng is None:
            raise ValueError("a noisy scan needs a random generator")
        yaw_read = yaw
        if noisy and noise.heading_sigma > 0.0:
            yaw_read = yaw + noise.heading_sigma * float(rng.standard_normal())
        beams = np.concatenate([self.offsets, self.corner_beams(x, y, yaw_read)])
        n = len(beams)
        ranges, hit = self.cast(x, y, yaw, beams)
        valid = np.ones(n, dtype=bool)
        if noisy:
            if noise.pass_through > 0.0:
                lost = hit & (rng.random(n) < noise.pass_through)
                hit[lost] = False
                ranges[lost] = self.max_range
            if noise.dropout > 0.0:
                valid &= rng.random(n) >= noise.dropout
            if noise.range_sigma > 0.0:
                ranges = ranges + noise.range_sigma * rng.standard_normal(n)
        free = self.free_cells(x, y, yaw_read, ranges, hit, valid, beams)
        heading = int(round(yaw_read / HEADING_ANGLE)) % N_HEADINGS
        return discretise(free, heading)

    def free_cells(
        self, x: float, y: float, yaw: float, ranges: np.ndarray, hit: np.ndarray, valid: np.ndarray,
        beams: np.ndarray,
    ) -> np.ndarray:
        """``free[WINDOW + dy, WINDOW + dx]``: the scan proves cell (cx + dx, cy + dy) free.
        ``yaw`` is the heading the chair reads the scan with."""
        cs = self.world.cell_size
        reach = np.where(hit, ranges - self.free_margin, self.max_range)
        reach[~valid] = 0.0
        angles = yaw + beams
        use = self.samples[None, :] < reach[:, None]
        gx = ((x + np.cos(angles)[:, None] * self.samples[None, :]) / cs)[use]
        gy = ((y + np.sin(angles)[:, None] * self.samples[None, :]) / cs)[use]
        fx, fy = np.floor(gx), np.floor(gy)
        e = self.cell_margin
        inner = (gx - fx > e) & (gx - fx < 1 - e) & (gy - fy > e) & (gy - fy < 1 - e)
        cx, cy = math.floor(x / cs), math.floor(y / cs)
        dx = fx[inner].astype(np.int64) - cx + WINDOW
        dy = fy[inner].astype(np.int64) - cy + WINDOW
        size = 2 * WINDOW + 1
        keep = (dx >= 0) & (dx < size) & (dy >= 0) & (dy < size)
        free = np.zeros((size, size), dtype=bool)
        free[dy[keep], dx[keep]] = True
        return free


def discretise(free: np.ndarray, heading: int) -> Reading:
    """The observations from the evidence window: a cell is a wall unless proven free."""

    def wall(dx: int, dy: int) -> bool:
        return not free[WINDOW + dy, WINDOW + dx]

    def blocked(ox: int, oy: int, k: int) -> bool:
        dx, dy = (int(v) for v in HEADING_STEPS[k])
        if wall(ox + dx, oy + dy):
            return True
        return bool(dx and dy and (wall(ox + dx, oy) or wall(ox, oy + dy)))

    neighbors = 0
    for k, (dx, dy) in enumerate(HEADING_STEPS):
        if wall(int(dx), int(dy)):
            neighbors |= 1 << k
    ahead = blocked(0, 0, heading)
    dx, dy = (int(v) for v in HEADING_STEPS[heading])
    near = (not ahead) and blocked(dx, dy, heading)
    return Reading(heading=heading, neighbors=neighbors, ahead=ahead, near=near)
