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
#: Rays per ``rayTestBatch`` call: PyBullet 3.2 answers one ray fewer than asked at its documented
#: maximum (MAX_RAY_INTERSECTION_BATCH_SIZE, 16384), so batches stay well below it.
RAY_BATCH = 8192
#: The corners of a cell, (x, y) offsets from its lower-left one, in the corner beams' order.
_CORNER_I = np.array([0.0, 0.0, 1.0, 1.0])
_CORNER_J = np.array([0.0, 1.0, 0.0, 1.0])
#: Scans processed together by :meth:`RangeScanner.read_batch` (their arrays stay in the cache).
SCAN_CHUNK = 64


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
        #: cells any beam sample can lie from the chair's cell, either way (the evidence grid of
        #: :meth:`free_cells_batch` spans them; one more for a floor rounding at a cell edge)
        self._reach_cells = max(WINDOW, int(math.ceil(self.samples[-1] / cs)) + 1)

    def corner_beams(self, x: float, y: float, yaw_read: float) -> np.ndarray:
        """Chair-frame angles of the lidar beams nearest the 4 corners of the cell under
        ``(x, y)``, chosen with the heading the chair believes (``yaw_read``)."""
        return self.corner_beams_batch(np.array([[x, y]]), np.array([yaw_read]))[0]

    def corner_beams_batch(self, xy: np.ndarray, yaw_read: np.ndarray) -> np.ndarray:
        """:meth:`corner_beams` of ``B`` positions ``xy`` (B, 2) at once: (B, 4)."""
        cs = self.world.cell_size
        x, y = xy[:, 0:1], xy[:, 1:2]
        a = np.arctan2((np.floor(y / cs) + _CORNER_J) * cs - y, (np.floor(x / cs) + _CORNER_I) * cs - x)
        a -= yaw_read[:, None]
        a /= BEAM_RESOLUTION
        return np.round(a, out=a) * BEAM_RESOLUTION

    def cast(self, x: float, y: float, yaw: float, beams: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Ranges (m) and whether each beam returned, for a chair at ``(x, y, yaw)``; ``beams``
        are chair-frame angles (default: the ring)."""
        beams = self.offsets if beams is None else np.asarray(beams, dtype=float)
        ranges, hit = self.cast_batch(np.array([[x, y, yaw]]), beams[None, :])
        return ranges[0], hit[0]

    def cast_batch(self, poses: np.ndarray, beams: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`cast` of ``B`` poses (B, 3) with their beams (B, n), in as few ``rayTestBatch``
        calls as PyBullet's batch limit allows: ranges and hits, (B, n)."""
        poses = np.asarray(poses, dtype=float)
        angles = poses[:, 2:3] + beams
        r = self.max_range
        b, m = angles.shape
        n = b * m
        ends = np.empty((b, m, 3))
        ends[:, :, 0] = poses[:, 0:1]
        ends[:, :, 1] = poses[:, 1:2]
        ends[:, :, 2] = self.height
        starts = ends.reshape(n, 3).tolist()
        ends[:, :, 0] += r * np.cos(angles)
        ends[:, :, 1] += r * np.sin(angles)
        ends = ends.reshape(n, 3).tolist()
        fractions = np.empty(n)
        for i in range(0, n, RAY_BATCH):
            results = pb.rayTestBatch(starts[i:i + RAY_BATCH], ends[i:i + RAY_BATCH],
                                      physicsClientId=self.world.client)
            if len(results) != min(RAY_BATCH, n - i):
                raise RuntimeError(f"rayTestBatch answered {len(results)} of {min(RAY_BATCH, n - i)} rays")
            # at the mount's height there is nothing but walls to hit (the chair has no collision
            # shape up there); PyBullet reports the walls' maximal-coordinate links as body -1
            fractions[i:i + len(results)] = [res[2] for res in results]
        fractions = fractions.reshape(angles.shape)
        return fractions * r, fractions < 1.0

    def read(
        self, x: float, y: float, yaw: float, noise: NoiseModel | None = None,
        rng: np.random.Generator | None = None,
    ) -> Reading:
        """Scan from the pose and discretise; ``noise`` (with ``rng``) perturbs the scan."""
        # one pose is one chunk of read_batch: the same draws
        heading, neighbors, ahead, near = self._read_chunk(np.array([[x, y, yaw]]), noise, rng)
        return Reading(heading=int(heading[0]), neighbors=int(neighbors[0]), ahead=bool(ahead[0]),
                       near=bool(near[0]))

    def read_batch(
        self, poses: np.ndarray, noise: NoiseModel | None = None, rng: np.random.Generator | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`read` of ``B`` poses (B, 3), each scan with its own noise draws (one pose draws
        exactly what :meth:`read` draws; the draws come per chunk of :data:`SCAN_CHUNK` poses): the
        readings' ``heading``, ``neighbors``, ``ahead`` and ``near`` as arrays of B."""
        poses = np.asarray(poses, dtype=float).reshape(-1, 3)
        parts = [self._read_chunk(poses[i:i + SCAN_CHUNK], noise, rng) for i in range(0, len(poses), SCAN_CHUNK)]
        if not parts:
            return tuple(np.zeros(0, dtype=t) for t in (np.int64, np.int64, bool, bool))
        return tuple(np.concatenate(col) for col in zip(*parts))

    def _read_chunk(self, poses: np.ndarray, noise: NoiseModel | None, rng: np.random.Generator | None):
        b = len(poses)
        noisy = noise is not None and not noise.is_ideal
        if noisy and rng is None:
            raise ValueError("a noisy scan needs a random generator")
        yaw_read = poses[:, 2].copy()
        if noisy and noise.heading_sigma > 0.0:
            yaw_read = yaw_read + noise.heading_sigma * rng.standard_normal(b)
        beams = np.empty((b, self.n_rays + 4))
        beams[:, :self.n_rays] = self.offsets
        beams[:, self.n_rays:] = self.corner_beams_batch(poses[:, :2], yaw_read)
        shape = beams.shape
        ranges, hit = self.cast_batch(poses, beams)
        valid = np.ones(shape, dtype=bool)
        if noisy:
            if noise.pass_through > 0.0:
                lost = hit & (rng.random(shape) < noise.pass_through)
                hit[lost] = False
                ranges[lost] = self.max_range
            if noise.dropout > 0.0:
                valid &= rng.random(shape) >= noise.dropout
            if noise.range_sigma > 0.0:
                ranges = ranges + noise.range_sigma * rng.standard_normal(shape)
        free = self.free_cells_batch(poses[:, :2], yaw_read, ranges, hit, valid, beams)
        heading = np.round(yaw_read / HEADING_ANGLE).astype(np.int64) % N_HEADINGS
        return discretise_batch(free, heading)

    def free_cells(
        self, x: float, y: float, yaw: float, ranges: np.ndarray, hit: np.ndarray, valid: np.ndarray,
        beams: np.ndarray,
    ) -> np.ndarray:
        """``free[WINDOW + dy, WINDOW + dx]``: the scan proves cell (cx + dx, cy + dy) free.
        ``yaw`` is the heading the chair reads the scan with."""
        return self.free_cells_batch(np.array([[x, y]]), np.array([yaw]), np.asarray(ranges)[None],
                                     np.asarray(hit)[None], np.asarray(valid)[None], np.asarray(beams)[None])[0]

    def free_cells_batch(
        self, xy: np.ndarray, yaw: np.ndarray, ranges: np.ndarray, hit: np.ndarray, valid: np.ndarray,
        beams: np.ndarray,
    ) -> np.ndarray:
        """:meth:`free_cells` of ``B`` scans: (B, 5, 5).

        Every beam sample short of its beam's reach is a point ``x + cos(angle) d`` (and ``y +
        sin``) in cell units; it proves its cell free when it lies more than ``cell_margin``
        inside the cell. The points of all beams and samples are one dense (B, beams, samples)
        array and every point's cell goes into a scratch grid of the cells any sample can reach
        (``_reach_cells`` either side), of which the 5 x 5 window is the middle: no per-point
        window test, no index arrays (the same floating-point operations per point as a
        point-by-point evaluation, so the same cells)."""
        cs = self.world.cell_size
        b = len(ranges)
        r = self._reach_cells
        size = 2 * r + 1
        e = self.cell_margin
        reach = np.where(hit, ranges - self.free_margin, self.max_range)
        reach[~valid] = 0.0
        angles = yaw[:, None] + beams  # (B, n)
        d = self.samples
        ok = d < reach[:, :, None]  # (B, n, S): the samples short of the beam's reach
        test = np.empty(ok.shape, dtype=bool)
        cells = []
        for axis, trig in ((0, np.cos), (1, np.sin)):
            g = trig(angles)[:, :, None] * d
            g += xy[:, axis, None, None]
            g /= cs  # the points' coordinate in cell units
            f = np.floor(g)  # ... their cell
            g -= f  # ... and their place inside it
            ok &= np.greater(g, e, out=test)
            ok &= np.less(g, 1 - e, out=test)
            cells.append(f)
        # flat index into the B grids: (row, column) from each grid's corner, whole numbers
        corner = np.floor(xy / cs) - r
        cell = cells[1]
        cell *= size
        cell += cells[0]
        cell += (np.arange(b) * float(size * size) - corner[:, 1] * size - corner[:, 0])[:, None, None]
        grid = np.zeros((b, size, size), dtype=bool)
        grid.reshape(-1)[cell[ok].astype(np.intp)] = True
        w = WINDOW
        return np.ascontiguousarray(grid[:, r - w:r + w + 1, r - w:r + w + 1])


def discretise(free: np.ndarray, heading: int) -> Reading:
    """The observations from the evidence window: a cell is a wall unless proven free."""
    h, neighbors, ahead, near = discretise_batch(np.asarray(free)[None], np.array([heading]))
    return Reading(heading=int(h[0]), neighbors=int(neighbors[0]), ahead=bool(ahead[0]), near=bool(near[0]))


def _window_cells(ox: int, oy: int, k: int) -> tuple[int, int, int]:
    """Flat window indices of the cells that block a forward move of heading ``k`` from offset
    ``(ox, oy)``: the target cell and, for a diagonal, the two cells whose corner it cuts (for a
    straight move the target three times, so that or-ing the three changes nothing)."""
    size = 2 * WINDOW + 1
    dx, dy = (int(v) for v in HEADING_STEPS[k])

    def at(x: int, y: int) -> int:
        return (WINDOW + y) * size + (WINDOW + x)

    target = at(ox + dx, oy + dy)
    if dx and dy:
        return target, at(ox + dx, oy), at(ox, oy + dy)
    return target, target, target


#: Per heading k: the window cell of neighbour k, and the cells that block a forward move from
#: the chair's cell (``ahead``) and from the next cell (``near``).
_NEIGHBOUR_CELLS = np.array([_window_cells(0, 0, k)[0] for k in range(N_HEADINGS)])
_AHEAD_CELLS = np.array([_window_cells(0, 0, k) for k in range(N_HEADINGS)])
_NEAR_CELLS = np.array([_window_cells(int(HEADING_STEPS[k][0]), int(HEADING_STEPS[k][1]), k)
                        for k in range(N_HEADINGS)])
_NEIGHBOUR_BITS = 1 << np.arange(N_HEADINGS, dtype=np.int64)


def discretise_batch(free: np.ndarray, heading: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`discretise` of ``B`` windows (B, 5, 5) read with ``heading`` (B,): the arrays
    ``heading``, ``neighbors``, ``ahead`` (forward blocked: the target cell is a wall, or a
    diagonal move cuts a wall corner) and ``near`` (not ahead, and forward would be blocked from
    the next cell). Table lookups into the flattened window: a single scan (the chair's every
    primitive) costs a few numpy calls, not one per heading."""
    heading = np.asarray(heading, dtype=np.int64)
    wall = ~np.asarray(free, dtype=bool).reshape(len(free), -1)
    neighbors = wall[:, _NEIGHBOUR_CELLS].astype(np.int64) @ _NEIGHBOUR_BITS
    rows = np.arange(len(free))[:, None]
    ahead = wall[rows, _AHEAD_CELLS[heading]].any(axis=1)
    near = ~ahead & wall[rows, _NEAR_CELLS[heading]].any(axis=1)
    return heading, neighbors, ahead, near
