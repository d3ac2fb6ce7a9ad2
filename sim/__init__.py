"""The wheelchair's worlds: the ideal grid abstraction and its PyBullet twin.

Importing ``sim`` registers the Gymnasium environments ``WheelchairGrid-v0`` and
``WheelchairBullet-v0``. The PyBullet world itself is in :mod:`sim.bullet` (imported on demand:
it loads PyBullet).
"""

from __future__ import annotations

from learning import __version__
from sim.envs import register_envs
from sim.floor import SegmentModel, segment_models
from sim.maps import GridMap, MapError, Route, load_map, load_route, parse_map
from sim.rollout import Rollout, obstacle_protocol, pathfinding_protocol
from sim.teachers import FSCTeacher, RouteTeacher, Teacher, corner_teacher, obstacle_teacher
from sim.world import GridWorld, observation_names

register_envs()

__all__ = [
    "FSCTeacher",
    "GridMap",
    "GridWorld",
    "MapError",
    "Route",
    "Rollout",
    "RouteTeacher",
    "SegmentModel",
    "Teacher",
    "__version__",
    "corner_teacher",
    "load_map",
    "load_route",
    "obstacle_protocol",
    "obstacle_teacher",
    "observation_names",
    "parse_map",
    "pathfinding_protocol",
    "segment_models",
]
