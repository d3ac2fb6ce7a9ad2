import os

import pytest
from hypothesis import HealthCheck, settings

from sim.maps import parse_map
from sim.world import GridWorld

# The fuzz suite's budgets (tests/test_fuzz.py): "ci", the default, keeps `make test` fast and
# draws the same examples every run; HYPOTHESIS_PROFILE=long tries many more, on demand.
settings.register_profile("ci", max_examples=20, deadline=None, derandomize=True, print_blob=True,
                          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
settings.register_profile("long", max_examples=500, deadline=None, print_blob=True,
                          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


@pytest.fixture(scope="session")
def world():
    """The default flat (built once: the tables are read-only)."""
    return GridWorld()


def small_world(text: str, success_prob: float = 0.9) -> GridWorld:
    return GridWorld(parse_map(text.strip("\n") + "\n", "<test>"), success_prob)
