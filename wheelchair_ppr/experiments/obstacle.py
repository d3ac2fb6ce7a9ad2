"""Figures 3 and 4 (paper section 6.2): obstacle avoidance, RMSD and KL against the true teacher.

Figure 4 is the KL of Figure 3's runs: one trial writes rows of both.
"""

from __future__ import annotations

from learning.metrics import evaluate
from sim.rollout import obstacle_protocol
from wheelchair_ppr.experiments.common import (
    Figure,
    Plan,
    default_world,
    grid_tasks,
    obstacle_learners,
    rng,
    row,
    seed_of,
)
from wheelchair_ppr.experiments.plots import curve_plot
from wheelchair_ppr.experiments.tables import cell, summarise, value

FULL = Plan((30, 60, 120, 300, 600, 1200, 3000, 6000), 20)
QUICK = Plan((60, 300, 1200), 4)
METHODS = ["ppr", "ppr-eps0.9", "ppr-svd", "ppr-context", "fsc", "oracle"]
#: What the paper reports (read off its text; the figures themselves are not in the text).
PAPER = [(120, 0.04, "paper: PPR 0.04 at 120 steps", 8), (100, 0.04, "paper: FSC 0.04 at 100 steps", -12)]


def obstacle_trial(task: tuple[int, int]) -> list[dict]:
    """RMSD (Figure 3) and KL (Figure 4) of every learner after ``size`` training steps."""
    size, trial = task
    world = default_world()
    seed = seed_of(3, size, trial)
    train = obstacle_protocol(size, rng(seed, 0), world=world)
    test = obstacle_protocol(100, rng(seed, 1), world=world)
    out = []
    for method, fit in obstacle_learners(seed).items():
        score = evaluate(fit(train.data), test.data.episodes, test.distributions)
        out.append(row(3, method, size, trial, seed, "rmsd", score["rmsd"]))
        out.append(row(4, method, size, trial, seed, "kl", score["kl"]))
    return out


def plot3(rows, path) -> None:
    curve_plot(rows, "rmsd", path, "Figure 3: obstacle avoidance, RMSD against the true teacher",
               "RMSD", paper=PAPER, order=METHODS)


def plot4(rows, path) -> None:
    curve_plot(rows, "kl", path, "Figure 4: obstacle avoidance, KL(true || learned)", "KL divergence (nats)",
               order=METHODS)


def table3(rows) -> list[str]:
    """RMSD per size with issue 5's targets: within 10% of the oracle, at most FSC + 0.005."""
    r = summarise(rows, "rmsd")
    sizes = sorted({p[0] for pts in r.values() for p in pts})
    out = ["| steps | PPR RMSD | PPR eps=0.9 RMSD | FSC RMSD | oracle RMSD | PPR within 10% of oracle | PPR <= FSC + 0.005 |",
           "|---|---|---|---|---|---|---|"]
    for s in sizes:
        ppr, orc, fsc = value(r, "ppr", s), value(r, "oracle", s), value(r, "fsc", s)
        ok1 = "yes" if ppr <= 1.1 * orc else "**no**"
        ok2 = "yes" if ppr <= fsc + 0.005 else "**no**"
        if s < 120:
            ok1 = ok2 = "(not a target)"
        out.append(f"| {s} | {cell(r, 'ppr', s)} | {cell(r, 'ppr-eps0.9', s)} | {cell(r, 'fsc', s)} | "
                   f"{cell(r, 'oracle', s)} | {ok1} | {ok2} |")
    return out


def table4(rows) -> list[str]:
    """KL per size with issue 5's target: PPR's at most FSC's."""
    k = summarise(rows, "kl")
    sizes = sorted({p[0] for pts in k.values() for p in pts})
    out = ["| steps | PPR KL | PPR context KL | FSC KL | oracle KL | PPR KL <= FSC KL |", "|---|---|---|---|---|---|"]
    for s in sizes:
        ok = "yes" if value(k, "ppr", s) <= value(k, "fsc", s) else "**no**"
        out.append(f"| {s} | {cell(k, 'ppr', s)} | {cell(k, 'ppr-context', s)} | {cell(k, 'fsc', s)} | "
                   f"{cell(k, 'oracle', s)} | {ok} |")
    return out


FIGURE3 = Figure("3", "Figure 3: obstacle avoidance, RMSD", FULL, QUICK, plot3, table3,
                 tasks=grid_tasks, trial=obstacle_trial, cost=lambda task: task[0] / 300,
                 seed=lambda task: seed_of(3, *task))
FIGURE4 = Figure("4", "Figure 4: obstacle avoidance, KL", FULL, QUICK, plot4, table4, runs_with="3")
