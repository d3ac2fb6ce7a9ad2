"""Issue 7's learning targets on a fixed seed (the 20-trial run: reproduce --figure sim)."""

import numpy as np
import pytest

from wheelchair_ppr.experiments import physics as S

pytestmark = pytest.mark.slow


def test_bullet_ideal_ppr_matches_grid_ppr_at_600_steps():
    rows = S.source_trial(600, 0)
    value = {(r["method"], r["metric"]): r["value"] for r in rows}
    assert abs(value[("ppr/grid", "rmsd")] - value[("ppr/bullet-ideal", "rmsd")]) <= 0.01
    assert abs(value[("ppr/grid", "kl")] - value[("ppr/bullet-ideal", "kl")]) <= 0.01
    assert np.isfinite(value[("ppr/bullet-realistic", "rmsd")])
    assert value[("ppr/bullet-realistic", "rmsd")] < 0.2


def test_heavy_noise_costs_accuracy():
    heavy = S.sweep_trial("heading_sigma", 0.2, 300, 0)[0]["value"]
    seed = S.seed_of(300, 0)  # the sweep's seed: the same stream but for the noise
    ideal = S.score(S.stream("grid", 300, seed, 0), S.stream("grid", 100, seed, 1), "ppr")["rmsd"]
    assert heavy > ideal
