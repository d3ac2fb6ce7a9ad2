"""Calibrating a sensor model (:mod:`sim.sensor_model`) on the bullet world (docs/sensor-model.md).

Two measurements, both seeded:

1. **Where the primitives leave the chair.** A walk of random primitives (with the noise's wheel
   slip and actuator faults) records, after every primitive that ran, the sensor mount's error
   from its state's cell centre and heading, in the chair's frame (along the heading, across it,
   and the yaw error). A reading is taken where the last primitive that ran left the chair, so
   this pool is the distribution of the pose a state is read from.
2. **What the scan reads there.** For every state, ``samples`` poses drawn from that pool
   (rotated into the state's heading) are scanned with the noise, without stepping the physics:
   the scan needs only the pose, and the chair has no collision shape at the mount's height.
   The counts of every observation model's ids are the sensor model.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from sim.bullet.noise import noise_model, noise_name
from sim.bullet.primitives import wrap
from sim.bullet.twin import BulletTwin
from sim.bullet.world import DEFAULT_CELL_SIZE
from sim.core import N_HEADINGS
from sim.maps import GridMap, load_map
from sim.sensor_model import SensorModel, map_digest
from sim.world import OBSERVATION_MODELS, OBSERVATION_SIZES, GridWorld

#: Default scans per state: 2200 states x 100 scans of the default map fit the 5-minute budget on
#: one core of a loaded machine (docs/sensor-model.md), and a frequency's standard error is at most
#: sqrt(1 / (4 * 100)) = 0.05.
DEFAULT_SAMPLES = 100
#: Primitives of the pose-error walk.
DEFAULT_POSE_PRIMITIVES = 300
HEADING_ANGLE = math.pi / 4


def pose_errors(twin: BulletTwin, primitives: int, rng: np.random.Generator) -> np.ndarray:
    """``(N, 3)``: ``(along, cross, yaw)`` error of the sensor mount after every primitive of a
    random walk that ran (moved, or timed out and came back), in metres and radians."""
    cells = twin.map.free_cells()
    x, y = cells[int(rng.integers(len(cells)))]
    twin.place(x, y, int(rng.integers(N_HEADINGS)))
    out = []
    for _ in range(primitives):
        outcome = twin.act(int(rng.integers(3)), bool(rng.random() < twin.success_prob))
        if outcome.outcome not in ("moved", "timeout"):
            continue
        cx, cy, k = twin.state()
        mx, my, yaw = twin.chair.sensor_pose()
        ox, oy = twin.world.cell_centre(cx, cy)
        h = k * HEADING_ANGLE
        dx, dy = mx - ox, my - oy
        out.append((math.cos(h) * dx + math.sin(h) * dy, -math.sin(h) * dx + math.cos(h) * dy, wrap(yaw - h)))
    if not out:
        raise RuntimeError("no primitive of the pose-error walk ran (success_prob 0?)")
    return np.array(out)


def perturbed_poses(world: GridWorld, cell_size: float, states: np.ndarray, errors: np.ndarray) -> np.ndarray:
    """World poses ``(n, 3)`` of ``states`` displaced by chair-frame ``errors`` ``(n, 3)``."""
    x = (world.xs[states] + 0.5) * cell_size
    y = (world.ys[states] + 0.5) * cell_size
    h = world.headings[states] * HEADING_ANGLE
    c, s = np.cos(h), np.sin(h)
    along, cross, dyaw = errors[:, 0], errors[:, 1], errors[:, 2]
    return np.column_stack([x + c * along - s * cross, y + s * along + c * cross, h + dyaw])


def observation_ids(heading: np.ndarray, neighbors: np.ndarray, ahead: np.ndarray, near: np.ndarray) -> dict:
    """The ids of every observation model from readings' arrays (as :class:`Reading` does)."""
    return {
        "obstacle": np.where(ahead, 2, np.where(near, 1, 0)),
        "neighbors": np.asarray(neighbors, dtype=np.int64),
        "heading-ahead": 2 * np.asarray(heading, dtype=np.int64) + ahead.astype(np.int64),
    }


def calibrate(
    grid_map: GridMap | None = None, noise="realistic", samples: int = DEFAULT_SAMPLES, seed: int = 0,
    pose_primitives: int = DEFAULT_POSE_PRIMITIVES, cell_size: float = DEFAULT_CELL_SIZE,
    success_prob: float = 0.9, progress: Callable[[int], None] | None = None, states_per_batch: int = 16,
) -> SensorModel:
    """Measure the sensor model of ``grid_map`` under ``noise`` (module docstring): ``samples``
    scans per state from poses the primitives leave. ``progress(n)`` is called per ``n`` states."""
    if samples <= 0:
        raise ValueError(f"samples must be positive, got {samples}")
    grid_map = grid_map if grid_map is not None else load_map()
    noise = noise_model(noise)
    world = GridWorld(grid_map, success_prob)
    walk_seq, pose_seq, scan_seq, twin_seq = np.random.SeedSequence(seed).spawn(4)
    cpu0, wall0 = time.process_time(), time.perf_counter()
    twin = BulletTwin(grid_map, cell_size=cell_size, noise=noise, success_prob=success_prob)
    try:
        twin.set_generators(*(np.random.default_rng(s) for s in twin_seq.spawn(2)))
        errors = pose_errors(twin, pose_primitives, np.random.default_rng(walk_seq))
        cpu_walk = time.process_time() - cpu0
        pose_rng, scan_rng = np.random.default_rng(pose_seq), np.random.default_rng(scan_seq)
        counts = {m: np.zeros((world.n_states, OBSERVATION_SIZES[m]), dtype=np.int64) for m in OBSERVATION_MODELS}
        for lo in range(0, world.n_states, states_per_batch):
            states = np.repeat(np.arange(lo, min(lo + states_per_batch, world.n_states)), samples)
            picked = errors[pose_rng.integers(len(errors), size=len(states))]
            poses = perturbed_poses(world, cell_size, states, picked)
            ids = observation_ids(*twin.scanner.read_batch(poses, noise, scan_rng))
            for m in OBSERVATION_MODELS:
                np.add.at(counts[m], (states, ids[m]), 1)
            if progress is not None:
                progress(len(states) // samples)
    finally:
        twin.close()
    from scipy import sparse

    meta = {
        "seed": int(seed), "cell_size": float(cell_size), "success_prob": float(success_prob),
        "pose_errors": {
            "primitives": int(pose_primitives), "poses": int(len(errors)),
            "sd": {"along": float(errors[:, 0].std()), "cross": float(errors[:, 1].std()), "yaw": float(errors[:, 2].std())},
            "max": {"along": float(np.abs(errors[:, 0]).max()), "cross": float(np.abs(errors[:, 1]).max()),
                    "yaw": float(np.abs(errors[:, 2]).max())},
        },
        "cpu_seconds": {"walk": round(cpu_walk, 2), "total": round(time.process_time() - cpu0, 2)},
        "wall_seconds": round(time.perf_counter() - wall0, 2),
    }
    return SensorModel(map_digest(grid_map), grid_map.path, noise_name(noise), noise.as_dict(), int(samples),
                       {m: sparse.csr_matrix(c) for m, c in counts.items()}, meta)
