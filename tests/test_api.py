"""The public API: what `learning` and `sim` export, their version, and one error type for a
user's bad input from every learner."""

from importlib.metadata import version

import numpy as np
import pytest

import learning
import sim
import wheelchair_ppr
from learning import (
    ActionCounts,
    BaumWelch,
    BehaviourFilter,
    ContextPPRLearner,
    EpisodeSet,
    ModeControllerEM,
    PPRLearner,
    ReactivePolicy,
    UserInputError,
)


def test_versions_come_from_the_package_metadata():
    assert learning.__version__ == sim.__version__ == wheelchair_ppr.__version__ == version("wheelchair-ppr")


@pytest.mark.parametrize("package", [learning, sim])
def test_every_exported_name_exists(package):
    assert package.__all__ and all(hasattr(package, name) for name in package.__all__)


EMPTY = EpisodeSet(["o"], ["a", "b"], [np.zeros((0, 2), np.int64)])


@pytest.mark.parametrize("learner", [PPRLearner(), PPRLearner(epsilon=2.0), PPRLearner(method="bogus"),
                                     ContextPPRLearner(orders=[]), BaumWelch(n_states=2),
                                     ModeControllerEM(n_modes=2)])
def test_learners_refuse_bad_input_with_user_input_error(learner):
    with pytest.raises(UserInputError):
        learner.fit(EMPTY)


def test_user_input_error_is_a_value_error():
    assert issubclass(UserInputError, ValueError)
    model = ReactivePolicy(["o"], ["a", "b"], np.array([[0.5, 0.5]]))
    with pytest.raises(UserInputError):
        BehaviourFilter(model, model, rho=1.5)
    assert ActionCounts().fit(EpisodeSet(["o"], ["a", "b"], [np.array([[0, 1]])])).model_.predict(0)[1] == 1.0


def test_importing_sim_loads_no_learner():
    """``learning`` names its exports lazily: a process that only simulates (an env, a fresh
    determinism check, a worker) does not pay for the learners' scipy.optimize import."""
    import subprocess
    import sys

    code = "import sys, sim, learning; print(sorted(m for m in sys.modules if m.startswith(('learning.ppr_learn', 'learning.baum_welch', 'scipy.optimize'))))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"
    assert learning.PPRLearner.__module__ == "learning.ppr_learn" and "PPRLearner" in dir(learning)
