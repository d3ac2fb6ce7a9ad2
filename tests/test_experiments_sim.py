"""Issue 7's learning targets on a fixed seed (the 20-trial run: reproduce --figure sim), and the
sweep's floor (issue 14)."""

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
    # the grid read through the realistic sensor model has a floor below its learners
    assert 0 < value[("floor/grid-realistic", "rmsd")] < value[("ppr/grid-realistic", "rmsd")]


def test_heavy_noise_raises_the_floor_and_costs_accuracy():
    rows = S.sweep_trial("heading_sigma", 0.2, (300,), 2, 4)
    value = {(r["method"], r["trial"]): r["value"] for r in rows}
    for trial in range(2):
        seed = S.seed_of(300, trial)  # the sweep's seed: the same stream but for the noise
        ideal = S.score(S.stream("grid", 300, seed, 0), S.stream("grid", 100, seed, 1), "ppr")["rmsd"]
        assert value[("ppr/heading_sigma=0.2", trial)] > ideal
        assert value[("floor/heading_sigma=0.2", trial)] > 0.01
        assert value[("gap/heading_sigma=0.2", trial)] == pytest.approx(
            value[("ppr/heading_sigma=0.2", trial)] - value[("floor/heading_sigma=0.2", trial)])
