"""Issue 5's targets on fixed seeds, with fewer trials than the full figures (`reproduce` runs those)."""

import numpy as np
import pytest

from wheelchair_ppr.experiments.anomaly import classification_trial, sequence_trial
from wheelchair_ppr.experiments.obstacle import obstacle_trial
from wheelchair_ppr.experiments.tables import summarise

# one worker builds the module's fixtures once (make test runs with --dist loadgroup)
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("experiments")]


@pytest.fixture(scope="module")
def obstacle_rows():
    rows = []
    for size in (120, 600, 3000):
        for trial in range(6):
            rows.extend(obstacle_trial((size, trial)))
    return rows


def test_obstacle_ppr_near_oracle_and_not_worse_than_fsc(obstacle_rows):
    rmsd = summarise([r for r in obstacle_rows if r["figure"] == 3], "rmsd")
    kl = summarise([r for r in obstacle_rows if r["figure"] == 4], "kl")
    mean = lambda s, m: {p[0]: p[1] for p in s[m]}  # noqa: E731
    ppr, oracle, fsc = mean(rmsd, "ppr"), mean(rmsd, "oracle"), mean(rmsd, "fsc")
    for size in (120, 600, 3000):
        assert ppr[size] <= 1.10 * oracle[size]
        assert ppr[size] <= fsc[size] + 0.005
        assert mean(kl, "ppr")[size] <= mean(kl, "fsc")[size]
    assert ppr[3000] < ppr[600] < ppr[120]


def test_trials_are_reproducible():
    assert obstacle_trial((120, 3)) == obstacle_trial((120, 3))
    assert obstacle_trial((120, 3)) != obstacle_trial((120, 4))


def test_anomaly_sequence_delay():
    rows = [r for t in range(10) for r in sequence_trial((3000, t))]
    for method in ("ppr", "fsc"):
        delays = [r["value"] for r in rows if r["method"] == method and r["metric"] == "detection_delay"]
        assert np.nanmedian(delays) <= 8
        back = [r["value"] for r in rows if r["method"] == method and r["metric"] == "recovery_steps"]
        assert np.mean(np.nan_to_num(back, nan=1e9) <= 40) >= 0.8


def test_false_alarms_are_the_protocols_not_the_learners():
    """Why issue 5's false-alarm target cannot hold: with the true teacher's own models, the
    belief crosses 1/2 in a normal stretch in most 200-step sequences (rho = 0.02, b_0 = 1/2)."""
    rows = [r for t in range(10) for r in sequence_trial((300, t))]
    false = [r["value"] for r in rows if r["method"] == "teacher" and r["metric"] == "false_alarm"]
    assert np.mean(false) >= 0.5
    learned = [r["value"] for r in rows if r["method"] == "ppr" and r["metric"] == "false_alarm"]
    assert abs(np.mean(learned) - np.mean(false)) <= 0.3


def test_classification_error_matches_the_true_models():
    rows = [r for t in range(4) for r in classification_trial((600, t))]
    err = summarise(rows, "error_rate")
    assert err["ppr"][0][1] <= err["teacher"][0][1] + 0.05
