"""The small vocabulary every part of the simulation shares: actions and headings (docs/spec.md section 1)."""

from __future__ import annotations

from enum import IntEnum

import numpy as np


class Action(IntEnum):
    """The three motion primitives; each succeeds with probability ``success_prob``."""

    FORWARD = 0
    LEFT = 1  # heading k -> k + 1 (mod 8), counter-clockwise
    RIGHT = 2  # heading k -> k - 1 (mod 8)


ACTION_NAMES = ["forward", "left", "right"]
N_ACTIONS = 3
N_HEADINGS = 8
#: The angle between neighbouring headings (radians): heading k points at k * HEADING_ANGLE.
HEADING_ANGLE = 2 * np.pi / N_HEADINGS

#: Step (dx, dy) of heading k, k * pi/4 counter-clockwise from east.
HEADING_STEPS = np.array(
    [(1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1)], dtype=np.int64
)
#: Compass names of the headings, used in observation names.
HEADING_NAMES = ["E", "NE", "N", "NW", "W", "SW", "S", "SE"]


def turn(heading: int, action: int) -> int:
    """The heading after a successful ``action`` (forward keeps it)."""
    if action == Action.LEFT:
        return (heading + 1) % N_HEADINGS
    if action == Action.RIGHT:
        return (heading - 1) % N_HEADINGS
    return heading


def turn_toward(heading: int, target: int) -> list[float]:
    """Turn distribution (forward, left, right) that turns from ``heading`` toward ``target`` the
    shorter way; a half-turn is left or right with probability 1/2 each. Forward when aligned."""
    diff = (target - heading) % N_HEADINGS
    if diff == 0:
        return [1.0, 0.0, 0.0]
    if diff == 4:
        return [0.0, 0.5, 0.5]
    return [0.0, 1.0, 0.0] if diff < 4 else [0.0, 0.0, 1.0]
