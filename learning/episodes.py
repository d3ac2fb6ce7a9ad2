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
        self.episodes = [np.asarray(e, dtype=np.int64).reshape(-1, 2) for e in self.episodes]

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
        used = np.unique(self.steps()[:, 0])
        mapping = np.full(self.n_observations, len(used), dtype=np.int64)
        mapping[used] = np.arange(len(used))
        return used, mapping, [np.column_stack([mapping[e[:, 0]], e[:, 1]]) for e in self.episodes]

    def to_json(self) -> dict[str, Any]:
        return {
            **header(FORMAT, VERSION, self.observations, self.actions),
            "episodes": [e.tolist() for e in self.episodes],
            "meta": self.meta,
        }


def write_episodes(path: str | os.PathLike, data: EpisodeSet) -> None:
    """Write atomically (temporary file, then rename)."""
    write_json(path, data.to_json())


def read_episodes(path: str | os.PathLike) -> EpisodeSet:
    """Read and validate a ``ppr-episodes`` file; errors name the episode and step."""
    obj = read_json(path)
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
