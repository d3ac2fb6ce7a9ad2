"""Learners of teacher policies from (observation, action) data: PPR, FSC (Baum-Welch), metrics.

Only numpy and scipy are used here, and nothing from ``sim``: a policy model sees ids, not worlds.

>>> from learning import PPRLearner, read_episodes, evaluate
>>> model = PPRLearner().fit(read_episodes("episodes.json")).model_   # doctest: +SKIP
"""

from __future__ import annotations

import importlib
from importlib.metadata import PackageNotFoundError, version

#: Where each public name lives: imported on first use (PEP 562), so that ``import learning`` (every
#: ``sim`` and command-line process) does not load the learners' scipy modules until one is used.
_PUBLIC = {
    "BehaviourFilter": "learning.anomaly",
    "alarms": "learning.anomaly",
    "classify": "learning.anomaly",
    "detection_delay": "learning.anomaly",
    "BaumWelch": "learning.baum_welch",
    "ModeControllerEM": "learning.baum_welch",
    "EpisodeSet": "learning.episodes",
    "read_episodes": "learning.episodes",
    "write_episodes": "learning.episodes",
    "UserInputError": "learning.errors",
    "JointModel": "learning.floor",
    "LearnerViewFilter": "learning.floor",
    "joint_model": "learning.floor",
    "FSCModel": "learning.fsc",
    "evaluate": "learning.metrics",
    "load_model": "learning.models",
    "PolicyModel": "learning.policy",
    "PPRModel": "learning.ppr",
    "PPRLearner": "learning.ppr_learn",
    "ContextPPRLearner": "learning.ppr_variants",
    "ActionCounts": "learning.reactive",
    "ReactivePolicy": "learning.reactive",
}

try:
    __version__ = version("wheelchair-ppr")
except PackageNotFoundError:  # a checkout on sys.path without an install
    __version__ = "0+unknown"

__all__ = sorted([*_PUBLIC, "__version__"])


def __getattr__(name: str):
    if name in _PUBLIC:
        value = getattr(importlib.import_module(_PUBLIC[name]), name)
        globals()[name] = value  # looked up once
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_PUBLIC))
