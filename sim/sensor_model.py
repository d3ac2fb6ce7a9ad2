"""A calibrated sensor model: per state of a map, the distribution of each observation model's id
under the bullet scan with some noise (docs/sensor-model.md).

The file (``sensor-model``, version 1) is written by ``wheelchair-ppr calibrate``
(:mod:`sim.bullet.calibrate`); with it the grid world draws the noisy observations the chair
would read, at grid speed (:func:`sim.rollout.obstacle_protocol` with ``sensor=``), and the
learner-view floor of the obstacle task is exact (:func:`sim.floor.sensor_floor`).

The chair's reading also decides what it does: a ``forward`` its scan reads as blocked is
refused (:class:`sim.bullet.twin.BulletTwin`), and a reading is kept while the chair stands
still (after an actuator fault or a refusal). :func:`sensed_ahead` says, per observation id,
whether the reading it comes from blocks ``forward``.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass, field, fields
from functools import lru_cache
from pathlib import Path

import numpy as np
from scipy import sparse

from learning.errors import UserInputError
from learning.fileio import check_header, read_json, write_json
from sim.core import N_HEADINGS
from sim.maps import GridMap
from sim.world import OBSERVATION_MODELS, OBSERVATION_SIZES, GridWorld, observation_names

FORMAT = "sensor-model"
VERSION = 1


def map_digest(grid_map: GridMap) -> str:
    """SHA-256 of the map's walls (rows from the north, ``#`` and ``.``; waypoints do not count):
    a sensor model belongs to the walls it was calibrated on."""
    rows = ["".join("#" if w else "." for w in row) for row in grid_map.walls[::-1]]
    return hashlib.sha256(("\n".join(rows) + "\n").encode("ascii")).hexdigest()


def sensed_ahead(model: str, n_states: int) -> np.ndarray:
    """``(S, |O|)`` bool: whether a reading with observation id ``o`` of ``model``, read at world
    state ``s``, blocks ``forward`` (the twin refuses it). ``obstacle``: id 2 ("ahead");
    ``heading-ahead``: odd ids; ``neighbors``: the wall bits of the heading's cell (and, moving
    diagonally, of the two cells whose corner it cuts), read with the state's heading (the
    calibrated heading error is far below the 22.5 degrees that would change it)."""
    size = OBSERVATION_SIZES[model]
    ids = np.arange(size)
    if model == "obstacle":
        row = ids == 2
        return np.broadcast_to(row, (n_states, size)).copy()
    if model == "heading-ahead":
        return np.broadcast_to(ids % 2 == 1, (n_states, size)).copy()
    headings = np.arange(n_states) % N_HEADINGS
    out = np.zeros((n_states, size), dtype=bool)
    for k in range(N_HEADINGS):
        bits = ((ids >> k) & 1).astype(bool)
        if k % 2:
            bits = bits | ((ids >> ((k - 1) % N_HEADINGS)) & 1).astype(bool) | ((ids >> ((k + 1) % N_HEADINGS)) & 1).astype(bool)
        out[headings == k] = bits
    return out


@dataclass
class SensorModel:
    """Counts of each observation model's ids per world state, from ``samples`` scans per state.

    ``counts[model]`` is a sparse ``(S, |O|)`` integer matrix whose rows sum to ``samples``.
    ``noise`` holds the :class:`sim.bullet.noise.NoiseModel` parameters, ``meta`` what the
    calibration measured (pose errors, time, seed, cell size).
    """

    map_digest: str
    map_path: str
    noise_name: str
    noise: dict
    samples: int
    counts: dict
    meta: dict = field(default_factory=dict)

    @property
    def n_states(self) -> int:
        return int(next(iter(self.counts.values())).shape[0])

    def distribution(self, model: str) -> np.ndarray:
        """Dense ``(S, |O|)`` Pr(o | s) of ``model``: the calibrated frequencies."""
        return np.asarray(self.counts[model].toarray(), dtype=float) / self.samples

    def standard_error(self, model: str) -> np.ndarray:
        """Per state, the largest standard error sqrt(p (1 - p) / K) of its frequencies."""
        p = self.distribution(model)
        return np.sqrt(p * (1.0 - p) / self.samples).max(axis=1)

    def agreement(self, world: GridWorld, model: str) -> float:
        """Pr(the reading equals the ideal grid's observation), averaged over states."""
        p = self.distribution(model)
        return float(p[np.arange(world.n_states), world.observations[model]].mean())

    def check_world(self, world: GridWorld, where: str = "sensor model") -> None:
        """The model must belong to ``world``'s walls (its digest) and states."""
        digest = map_digest(world.map)
        if digest != self.map_digest:
            raise UserInputError(f"{where}: calibrated on another map (map digest {self.map_digest[:12]}..., "
                                 f"this map's {digest[:12]}...; calibrated on {self.map_path})")
        if self.n_states != world.n_states:
            raise UserInputError(f"{where}: {self.n_states} states, the map has {world.n_states}")

    # ------------------------------------------------------------------ file
    def to_json(self, world: GridWorld) -> dict:
        dists = {}
        for model in OBSERVATION_MODELS:
            c = sparse.csr_matrix(self.counts[model])
            dists[model] = [
                [[int(i), int(n)] for i, n in zip(c.indices[c.indptr[s]:c.indptr[s + 1]], c.data[c.indptr[s]:c.indptr[s + 1]])]
                for s in range(c.shape[0])
            ]
        return {
            "format": FORMAT,
            "version": VERSION,
            "map": {"path": self.map_path, "digest": self.map_digest, "states": self.n_states},
            "noise": {"name": self.noise_name, "parameters": dict(self.noise)},
            "samples": int(self.samples),
            "states": [list(world.state_tuple(s)) for s in range(world.n_states)],
            "observations": {m: observation_names(m) for m in OBSERVATION_MODELS},
            "distributions": dists,
            "meta": self.meta,
        }

    def save(self, path: str | os.PathLike, world: GridWorld) -> None:
        """Write the ``sensor-model`` file atomically."""
        write_json(path, self.to_json(world))


def _whole(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def read_sensor_model(path: str | os.PathLike, world: GridWorld | None = None) -> SensorModel:
    """Read and validate a ``sensor-model`` file; with ``world``, check it belongs to that map.
    Every problem is one :class:`UserInputError` line naming the file and the key."""
    from sim.bullet.noise import NoiseModel, noise_model

    obj = read_json(path)
    check_header(path, obj, FORMAT, VERSION)
    m = obj.get("map")
    if not isinstance(m, dict) or not isinstance(m.get("digest"), str) or len(m["digest"]) != 64:
        raise UserInputError(f"{path}: \"map\" must be an object with a 64-digit hex \"digest\"")
    if not _whole(m.get("states")) or m["states"] <= 0:
        raise UserInputError(f"{path}: map.states must be a positive whole number")
    n_states = m["states"]
    noise = obj.get("noise")
    if not isinstance(noise, dict) or not isinstance(noise.get("parameters"), dict) or not isinstance(noise.get("name"), str):
        raise UserInputError(f"{path}: \"noise\" must be an object with a \"name\" and \"parameters\"")
    known = {f.name for f in fields(NoiseModel)}
    if set(noise["parameters"]) != known:
        raise UserInputError(f"{path}: noise.parameters must name exactly {', '.join(sorted(known))}")
    for key, value in noise["parameters"].items():
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise UserInputError(f"{path}: noise.parameters.{key} must be a number, got {value!r}")
    try:
        noise_model(dict(noise["parameters"]))
    except ValueError as exc:
        raise UserInputError(f"{path}: noise.parameters: {exc}") from None
    k = obj.get("samples")
    if not _whole(k) or k <= 0:
        raise UserInputError(f"{path}: \"samples\" must be a positive whole number, got {k!r}")
    states = obj.get("states")
    if not isinstance(states, list) or len(states) != n_states:
        raise UserInputError(f"{path}: \"states\" must list the {n_states} states as [x, y, heading]")
    dists = obj.get("distributions")
    if not isinstance(dists, dict) or set(dists) != set(OBSERVATION_MODELS):
        raise UserInputError(f"{path}: \"distributions\" must have exactly the keys {', '.join(OBSERVATION_MODELS)}")
    counts = {}
    for model in OBSERVATION_MODELS:
        rows = dists[model]
        size = OBSERVATION_SIZES[model]
        if not isinstance(rows, list) or len(rows) != n_states:
            raise UserInputError(f"{path}: distributions.{model} must be a list of {n_states} states' [id, count] lists")
        r_idx, c_idx, vals = [], [], []
        for s, row in enumerate(rows):
            where = f"distributions.{model}[{s}]"
            if not isinstance(row, list) or not row:
                raise UserInputError(f"{path}: {where} must be a non-empty list of [id, count] pairs")
            seen = set()
            total = 0
            for pair in row:
                if not (isinstance(pair, list) and len(pair) == 2 and all(_whole(v) for v in pair)):
                    raise UserInputError(f"{path}: {where}: expected [id, count] whole numbers, got {pair!r}")
                i, n = pair
                if not 0 <= i < size:
                    raise UserInputError(f"{path}: {where}: observation id {i} out of range (the {model} model has {size})")
                if n <= 0:
                    raise UserInputError(f"{path}: {where}: count {n} of id {i} must be positive")
                if i in seen:
                    raise UserInputError(f"{path}: {where}: id {i} appears twice")
                seen.add(i)
                total += n
                r_idx.append(s)
                c_idx.append(i)
                vals.append(n)
            if total != k:
                raise UserInputError(f"{path}: {where}: counts sum to {total}, expected samples = {k}")
        counts[model] = sparse.csr_matrix((np.array(vals, dtype=np.int64), (r_idx, c_idx)), shape=(n_states, size))
    meta = obj.get("meta", {})
    if not isinstance(meta, dict):
        raise UserInputError(f"{path}: \"meta\" must be an object")
    out = SensorModel(m["digest"], str(m.get("path", "")), noise["name"], dict(noise["parameters"]), k, counts, meta)
    if world is not None:
        expected = [list(world.state_tuple(s)) for s in range(world.n_states)] if len(states) == world.n_states else None
        out.check_world(world, str(path))
        if states != expected:
            bad = next(i for i, (a, b) in enumerate(zip(states, expected)) if a != b)
            raise UserInputError(f"{path}: states[{bad}] is {states[bad]!r}, the map's state {bad} is {expected[bad]}")
    return out


#: The sensor models shipped for the default map (``wheelchair-ppr calibrate`` wrote them; the
#: command in docs/sensor-model.md regenerates them).
SHIPPED = {"realistic": "default_map.realistic.sensor.json"}


@lru_cache(maxsize=4)
def default_sensor(name: str = "realistic") -> SensorModel:
    """The sensor model of the default map under a noise preset: ``ideal`` is the grid's tables
    (one reading per state, exactly), ``realistic`` the shipped calibration."""
    world = _default_world()
    if name == "ideal":
        rows = np.arange(world.n_states)
        counts = {m: sparse.csr_matrix((np.ones(world.n_states, dtype=np.int64), (rows, world.observations[m])),
                                       shape=(world.n_states, OBSERVATION_SIZES[m])) for m in OBSERVATION_MODELS}
        from sim.bullet.noise import NoiseModel

        return SensorModel(map_digest(world.map), world.map.path, "ideal", NoiseModel().as_dict(), 1, counts)
    if name not in SHIPPED:
        raise ValueError(f"no shipped sensor model {name!r}; choose from ideal, {', '.join(SHIPPED)}")
    return read_sensor_model(Path(__file__).resolve().parent / "data" / SHIPPED[name], world)


@lru_cache(maxsize=1)
def _default_world() -> GridWorld:
    return GridWorld()


def load_sensor(spec, world: GridWorld, where: str = "sensor") -> SensorModel:
    """A :class:`SensorModel`, or the path of its file (read and checked against ``world``)."""
    if isinstance(spec, SensorModel):
        spec.check_world(world, where)
        return spec
    return read_sensor_model(spec, world)


class ObservationSampler:
    """Draws one observation model's ids from a sensor model by inverse CDF, one uniform a draw.

    ``draw(s, u)`` is the id of world state ``s`` for the uniform ``u``; ``draw_many(states,
    uniforms)`` the same for arrays (vectorised). ``ahead[s][o]`` says whether that reading
    blocks ``forward`` (:func:`sensed_ahead`)."""

    def __init__(self, sensor: SensorModel, model: str):
        c = sparse.csr_matrix(sensor.counts[model])
        c.sort_indices()
        self.model = model
        self.indptr = c.indptr
        self.ids = c.indices.astype(np.int64)
        self.cum = np.empty(len(c.data))
        for s in range(c.shape[0]):
            lo, hi = c.indptr[s], c.indptr[s + 1]
            cum = np.cumsum(c.data[lo:hi]) / float(sensor.samples)
            cum[-1] = 1.0
            self.cum[lo:hi] = cum
        self.ahead = sensed_ahead(model, c.shape[0])
        # per state, plain lists for the stream's Python loop: the ids and their upper CDF values
        # (a state read one way only draws nothing but its uniform)
        self.lists = [(self.ids[lo:hi].tolist(), self.cum[lo:hi].tolist())
                      for lo, hi in zip(self.indptr[:-1], self.indptr[1:])]

    def draw_many(self, states: np.ndarray, uniforms: np.ndarray) -> np.ndarray:
        states = np.asarray(states, dtype=np.int64)
        lo, hi = self.indptr[states], self.indptr[states + 1]
        # the first entry of the state's CDF above u: count the entries at or below u
        width = int((hi - lo).max()) if len(states) else 0
        pos = lo.copy()
        for j in range(width - 1):
            idx = np.minimum(lo + j, hi - 1)
            pos += (self.cum[idx] <= uniforms) & (lo + j < hi - 1)
        return self.ids[pos]
