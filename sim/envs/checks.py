"""What both envs check in ``step`` and ``reset`` (one place, one wording)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from learning.errors import UserInputError
from sim.core import ACTION_NAMES


def check_action(action: Any, space) -> int:
    """A whole-number action of ``space`` (a ``Discrete``); a bool is not an action."""
    if isinstance(action, (bool, np.bool_)) or not space.contains(action):
        choices = ", ".join(f"{i} ({name})" for i, name in enumerate(ACTION_NAMES))
        raise UserInputError(f"action {action!r} is not in Discrete({space.n}): expected one of {choices}")
    return int(action)


def state_from_options(options: Any, world) -> tuple[int, int, int] | None:
    """``reset(options={"state": [x, y, heading]})``: the start state asked for, checked against the
    map (whole numbers only: 1.5 and True are refused, never truncated), or None."""
    if options is None:
        return None
    if not isinstance(options, Mapping):
        raise UserInputError(f"options must be a dict such as {{'state': [x, y, heading]}} or None, "
                             f"got {options!r:.60}")
    state = options.get("state")
    if state is None:
        return None
    values = state.tolist() if isinstance(state, np.ndarray) else state
    if (
        isinstance(values, (str, bytes))
        or not isinstance(values, (list, tuple))
        or len(values) != 3
        or not all(isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_)) for v in values)
    ):
        raise UserInputError(f"options['state'] must be [x, y, heading], three whole numbers, got {state!r:.60}")
    x, y, k = (int(v) for v in values)
    try:
        world.state_index(x, y, k)
    except ValueError:
        raise UserInputError(f"options['state'] {[x, y, k]}: not a free cell of {world.map.path} "
                             "with a heading 0..7") from None
    return x, y, k
