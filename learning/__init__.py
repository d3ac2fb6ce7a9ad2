"""Learners of teacher policies from (observation, action) data: PPR, FSC (Baum-Welch), metrics.

Only numpy and scipy are used here, and nothing from ``sim``: a policy model sees ids, not worlds.

>>> from learning import PPRLearner, read_episodes, evaluate
>>> model = PPRLearner().fit(read_episodes("episodes.json")).model_   # doctest: +SKIP
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

from learning.anomaly import BehaviourFilter, alarms, classify, detection_delay
from learning.baum_welch import BaumWelch
from learning.episodes import EpisodeSet, read_episodes, write_episodes
from learning.errors import UserInputError
from learning.floor import JointModel, LearnerViewFilter, joint_model
from learning.fsc import FSCModel
from learning.metrics import evaluate
from learning.models import load_model
from learning.policy import PolicyModel
from learning.ppr import PPRModel
from learning.ppr_learn import PPRLearner
from learning.ppr_variants import ContextPPRLearner
from learning.reactive import ActionCounts, ReactivePolicy

try:
    __version__ = version("wheelchair-ppr")
except PackageNotFoundError:  # a checkout on sys.path without an install
    __version__ = "0+unknown"

__all__ = [
    "ActionCounts",
    "BaumWelch",
    "BehaviourFilter",
    "ContextPPRLearner",
    "EpisodeSet",
    "FSCModel",
    "JointModel",
    "LearnerViewFilter",
    "PPRLearner",
    "PPRModel",
    "PolicyModel",
    "ReactivePolicy",
    "UserInputError",
    "__version__",
    "alarms",
    "classify",
    "detection_delay",
    "evaluate",
    "joint_model",
    "load_model",
    "read_episodes",
    "write_episodes",
]
