"""Every entry of the experiment registry: its quick plan gives trials, one trial gives
well-formed CSV rows, and its plot and table work on them. `reproduce` and `results` walk the
same registry, so a figure that passes here runs there."""

import math

import pytest

from wheelchair_ppr.commands.reproduce import (
    COLUMNS,
    read_csv,
    tasks_for,
    wanted_figures,
    write_csv,
)
from wheelchair_ppr.experiments import FIGURES, PAPER_FIGURES

RUNNERS = sorted({f.runner for f in FIGURES.values()})


@pytest.fixture(scope="module")
def rows_by_runner():
    """One cheapest quick trial of every figure that runs trials."""
    out = {}
    for key in RUNNERS:
        fig = FIGURES[key]
        tasks = fig.tasks(fig.quick)
        assert tasks, key
        out[key] = fig.trial(min(tasks, key=fig.cost))
    return out


def test_every_figure_either_runs_trials_or_reads_another_ones():
    for key, fig in FIGURES.items():
        assert (fig.trial is None) == (fig.runs_with is not None), key
        assert FIGURES[fig.runner].trial is not None, key


@pytest.mark.slow
@pytest.mark.parametrize("key", list(FIGURES))
def test_a_trial_plots_and_tabulates(key, rows_by_runner, tmp_path):
    fig = FIGURES[key]
    rows = [r for r in rows_by_runner[fig.runner] if str(r["figure"]) == key]
    assert rows, key
    assert all(set(r) == set(COLUMNS) for r in rows)
    assert all(isinstance(r["value"], float) for r in rows)
    assert any(not math.isnan(r["value"]) for r in rows)
    csv_path = tmp_path / f"figure{key}.csv"
    write_csv(csv_path, rows)
    back = read_csv(csv_path, key)
    assert len(back) == len(rows)
    bom = tmp_path / "bom.csv"  # a spreadsheet's export starts with a byte-order mark
    bom.write_bytes(b"\xef\xbb\xbf" + csv_path.read_bytes())
    assert read_csv(bom, key) == back
    fig.plot(back, tmp_path / f"figure{key}.png")
    assert (tmp_path / f"figure{key}.png").read_bytes()[:4] == b"\x89PNG"
    assert len(fig.table(back)) > 2


def test_figure_choices():
    assert wanted_figures("all") == list(PAPER_FIGURES)
    assert wanted_figures("4") == ["3", "4"]  # the same runs write both
    assert wanted_figures("sim") == ["sim"]
    quick = tasks_for(["3", "7"], quick=True, trials=None)
    costs = [FIGURES[k].cost(t) for k, t in quick]
    assert costs == sorted(costs, reverse=True)
    assert len(tasks_for(["3"], quick=True, trials=1)) == len(FIGURES["3"].quick.sizes)
