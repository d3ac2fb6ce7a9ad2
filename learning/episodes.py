"""Episodes of (observation, action) pairs and the ``ppr-episodes`` file format (docs/spec.md section 4).

In memory an episode is an ``int64`` array of shape ``(n, 2)``: column 0 the observation id
perceived just before the action, column 1 the action id. Every episode starts at a reset point.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from learning.errors import UserInputError
from learning.fileio import check_header, check_names, check_step, header, read_json, write_json

FORMAT = "ppr-episodes"
VERSION = 1


@dataclass
class EpisodeSet:
    """Episodes with the names of their observation and action ids."""

    observations: list[str]
    actions: list[str]
    episodes: list[np.ndarray]
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        _check_names(self.observations, "observations")
        _check_names(self.actions, "actions")
        if isinstance(self.episodes, (str, bytes, dict, np.ndarray)) or not hasattr(self.episodes, "__iter__"):
            raise UserInputError(f"episodes must be a list of (n, 2) arrays of [observation id, action id] "
                                 f"steps, got {type(self.episodes).__name__}")
        episodes = list(self.episodes)
        if episodes and _all_int_steps(episodes) and _ids_in_range(episodes, self.n_observations, self.n_actions):
            self.episodes = episodes  # the generators' arrays: one range check over every step
        else:  # per episode, so that an error names the episode and the step
            self.episodes = [_steps(e, i, self.n_observations, self.n_actions) for i, e in enumerate(episodes)]

    @property
    def n_observations(self) -> int:
        return len(self.observations)

    @property
    def n_actions(self) -> int:
        return len(self.actions)

    @property
    def n_steps(self) -> int:
        return int(sum(len(e) for e in self.episodes))

    def steps(self) -> np.ndarray:
        """Every step of every episode, ``(n_steps, 2)``."""
        return np.concatenate([e for e in self.episodes if len(e)] or [np.zeros((0, 2), np.int64)])

    def compact_observations(self) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
        """The observation ids that occur (sorted), the map full id -> compact id (ids that never
        occur -> ``len(used)``, one shared "unseen" id), and the episodes over compact ids.

        Pathfinding uses about ten of its 272 ids per segment; learners whose tables grow with
        the vocabulary fit on the compact one."""
        steps = self.steps()
        used = np.unique(steps[:, 0])
        mapping = np.full(self.n_observations, len(used), dtype=np.int64)
        mapping[used] = np.arange(len(used))
        steps[:, 0] = mapping[steps[:, 0]]
        # one gather over every step, then views per episode (a 10^6-step stream of 3-step
        # episodes: 0.05 s, against 1.5 s episode by episode)
        ends = np.cumsum([len(e) for e in self.episodes])[:-1]
        return used, mapping, np.split(steps, ends) if len(self.episodes) else []

    def subset(self, indices) -> EpisodeSet:
        """The episodes at ``indices``, in that order, with this set's names (no ``meta``: its
        per-episode lists, such as pathfinding's ``segments``, would no longer line up). They
        are not checked again: they were when this set was made, and a check of a 10^6-step
        stream of 3-step episodes is a loop over 333,000 arrays (0.26 s; the learner's folds
        make a dozen subsets)."""
        return _checked(self.observations, self.actions, [self.episodes[i] for i in indices], {})

    def over_seen_observations(self) -> tuple[EpisodeSet, np.ndarray]:
        """The episodes over the observation ids they show, numbered in order (no unseen id),
        with those ids' names and this set's meta, not checked again (:meth:`subset`); and
        those ids."""
        used, _, episodes = self.compact_observations()
        if not len(used):
            return EpisodeSet([], self.actions, episodes, dict(self.meta)), used  # no names: the usual error
        return _checked([self.observations[i] for i in used], self.actions, episodes, dict(self.meta)), used

    def to_json(self) -> dict[str, Any]:
        return {
            **header(FORMAT, VERSION, self.observations, self.actions),
            "episodes": [e.tolist() for e in self.episodes],
            "meta": self.meta,
        }


def _checked(observations: list[str], actions: list[str], episodes: list[np.ndarray], meta: dict) -> EpisodeSet:
    """An :class:`EpisodeSet` of episodes already checked (``int64`` ``(n, 2)`` arrays of ids
    within the names), made without checking them again."""
    out = object.__new__(EpisodeSet)
    out.observations, out.actions, out.episodes, out.meta = observations, actions, episodes, meta
    return out


def _check_names(names: Any, key: str) -> None:
    if not isinstance(names, (list, tuple)) or not names or not all(isinstance(n, str) for n in names):
        raise UserInputError(f"{key} must be a non-empty list of names, got {names!r:.80}")


_COLUMNS = ("observation", "action")


def _all_int_steps(episodes: list) -> bool:
    return all(type(e) is np.ndarray and e.dtype == np.int64 and e.ndim == 2 and e.shape[1] == 2 for e in episodes)


def _ids_in_range(episodes: list[np.ndarray], n_obs: int, n_act: int) -> bool:
    """Every id of these ``int64`` ``(n, 2)`` arrays within the names (checked at once: a
    10^6-step stream of 3-step episodes costs 1.5 s to check one episode at a time)."""
    steps = np.concatenate(episodes)
    if not len(steps):
        return True
    low, high = steps.min(axis=0), steps.max(axis=0)
    return bool(low.min() >= 0 and high[0] < n_obs and high[1] < n_act)


def _steps(raw: Any, i: int, n_obs: int, n_act: int) -> np.ndarray:
    """Episode ``i`` as an ``int64`` array of shape ``(n, 2)``: ids whole numbers (bools, NaN and
    1.5 refused, never truncated) within the names; errors name the episode and step."""
    if isinstance(raw, np.ndarray):
        if raw.dtype == np.int64 and raw.ndim == 2 and raw.shape[1] == 2:
            arr = raw
        elif raw.size == 0 and raw.ndim <= 2 and (raw.ndim < 2 or raw.shape[1] == 2):
            return np.zeros((0, 2), dtype=np.int64)
        elif raw.ndim != 2 or raw.shape[1] != 2:
            raise UserInputError(f"episode {i}: expected (n, 2) [observation id, action id] steps, "
                                 f"got an array of shape {raw.shape}")
        else:
            arr = _whole_array(raw, i)
    elif isinstance(raw, (list, tuple)):
        arr = _whole_list(raw, i)
    else:
        raise UserInputError(f"episode {i}: expected a list of [observation id, action id] steps, "
                             f"got {type(raw).__name__}")
    for col, size in ((0, n_obs), (1, n_act)):
        bad = np.flatnonzero((arr[:, col] < 0) | (arr[:, col] >= size))
        if len(bad):
            j = int(bad[0])
            raise UserInputError(f"episode {i}, step {j}: unknown {_COLUMNS[col]} id {int(arr[j, col])} "
                                 f"(out of range 0..{size - 1}: there are {size} {_COLUMNS[col]} names)")
    return arr


def _whole_array(arr: np.ndarray, i: int) -> np.ndarray:
    kind = arr.dtype.kind
    if kind in "iu":
        if kind == "u" and arr.max() > np.iinfo(np.int64).max:
            j = int(np.argmax(arr.max(axis=1)))
            raise UserInputError(f"episode {i}, step {j}: id {arr[j].tolist()} is too large")
        return arr.astype(np.int64)
    if kind == "f":
        with np.errstate(invalid="ignore"):
            ok = np.isfinite(arr) & (arr == np.round(arr)) & (np.abs(arr) < 2**62)
        if not ok.all():
            j, c = (int(v) for v in np.argwhere(~ok)[0])
            raise UserInputError(f"episode {i}, step {j}: {_COLUMNS[c]} id {float(arr[j, c])!r} is not a whole number")
        return arr.astype(np.int64)
    if kind == "O":
        return _whole_list(arr.tolist(), i)
    raise UserInputError(f"episode {i}, step 0: ids must be whole numbers, got "
                         f"{'booleans' if kind == 'b' else arr.dtype.name} ({arr[0].tolist()!r})")


def _whole_list(steps: list | tuple, i: int) -> np.ndarray:
    out = np.empty((len(steps), 2), dtype=np.int64)
    for j, step in enumerate(steps):
        if isinstance(step, np.ndarray):
            step = step.tolist()
        if not isinstance(step, (list, tuple)) or len(step) != 2:
            raise UserInputError(f"episode {i}, step {j}: expected [observation id, action id], got {step!r:.60}")
        for c, v in enumerate(step):
            if isinstance(v, (bool, np.bool_)):
                raise UserInputError(f"episode {i}, step {j}: {_COLUMNS[c]} id {v!r} is a boolean, not a whole number")
            if isinstance(v, (int, np.integer)):
                value = int(v)
            elif isinstance(v, (float, np.floating)) and np.isfinite(v) and float(v).is_integer():
                value = int(v)
            else:
                raise UserInputError(f"episode {i}, step {j}: {_COLUMNS[c]} id {v!r:.40} is not a whole number")
            if not -(2**62) < value < 2**62:
                raise UserInputError(f"episode {i}, step {j}: {_COLUMNS[c]} id {value} is out of range")
            out[j, c] = value
    return out


def check_episode_set(data: Any) -> EpisodeSet:
    """What every learner's ``fit`` checks first: ``data`` is an :class:`EpisodeSet` whose
    episodes (possibly changed since it was made) are ``(n, 2)`` whole-number ids within the
    names; a :class:`UserInputError` naming the episode and step otherwise."""
    if not isinstance(data, EpisodeSet):
        raise UserInputError(
            f"expected an EpisodeSet (learning.episodes: observation and action names and a list of "
            f"episodes), got {type(data).__name__}; read a file with read_episodes(path)"
        )
    _check_names(data.observations, "observations")
    _check_names(data.actions, "actions")
    if not isinstance(data.episodes, list):
        raise UserInputError(f"EpisodeSet.episodes must be a list, got {type(data.episodes).__name__}")
    if not (data.episodes and _all_int_steps(data.episodes)
            and _ids_in_range(data.episodes, data.n_observations, data.n_actions)):
        data.episodes = [
            _steps(e, i, data.n_observations, data.n_actions) for i, e in enumerate(data.episodes)
        ]
    return data


def write_episodes(path: str | os.PathLike, data: EpisodeSet) -> None:
    """Write atomically (temporary file, then rename)."""
    write_json(path, data.to_json())


def read_episodes(path: str | os.PathLike) -> EpisodeSet:
    """Read and validate a ``ppr-episodes`` file; errors name the episode and step."""
    obj = read_json(path, (FORMAT,))
    return episodes_from_json(obj, path)


def episodes_from_json(obj: Any, path: str | os.PathLike = "<episodes>") -> EpisodeSet:
    check_header(path, obj, FORMAT, VERSION)
    observations = check_names(path, obj, "observations")
    actions = check_names(path, obj, "actions")
    raw = obj.get("episodes")
    if not isinstance(raw, list):
        raise UserInputError(f"{path}: \"episodes\" must be a list of episodes")
    n_obs, n_act = len(observations), len(actions)
    episodes = []
    for i, episode in enumerate(raw):
        if not isinstance(episode, list):
            raise UserInputError(f"{path}: episode {i} is not a list of [observation, action] steps")
        for j, step in enumerate(episode):
            check_step(path, f"episode {i}, step {j}", step, n_obs, n_act)
        episodes.append(np.array(episode, dtype=np.int64).reshape(-1, 2))
    meta = obj.get("meta", {})
    if not isinstance(meta, dict):
        raise UserInputError(f"{path}: \"meta\" must be an object")
    return EpisodeSet(observations, actions, episodes, meta)
