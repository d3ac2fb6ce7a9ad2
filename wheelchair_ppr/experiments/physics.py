"""Learning from the physics stream (``reproduce --figure sim``). The obstacle protocol on grid data, bullet data with
ideal sensors and bullet data with realistic sensor noise, from the same seeds; then RMSD against
the noise level.

In the bullet runs the user (the teacher) sees the room with their own eyes, so acts on the true
observation of the chair's discrete state, while the episodes record what the chair's scan reads:
with noisy sensors the learner sees something other than what the teacher saw. Training and test
streams come from the same world; each model is scored against the teacher's true distribution
along a fresh 100-step test stream (docs/spec.md, "Metrics").
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass

import matplotlib.pyplot as plt
import numpy as np

from learning.metrics import evaluate
from learning.ppr_learn import PPRLearner
from learning.reactive import ActionCounts
from sim.bullet.rollout import bullet_obstacle_protocol
from sim.rollout import obstacle_protocol
from wheelchair_ppr.experiments.common import Figure, default_world, row
from wheelchair_ppr.experiments.plots import plain_log_x
from wheelchair_ppr.experiments.tables import cell, summarise, value
from wheelchair_ppr.plotting import save_figure

FIGURE = "sim"
SOURCES = ("grid", "bullet-ideal", "bullet-realistic")
#: The noise sweep: one parameter raised at a time from ideal sensors (docs/experiments.md).
SWEEP = {
    "range_sigma": (0.05, 0.1, 0.2, 0.3),
    "dropout": (0.2, 0.4, 0.6, 0.8),
    "heading_sigma": (0.05, 0.1, 0.15, 0.2),
}


@dataclass(frozen=True)
class SimPlan:
    sizes: tuple[int, ...]
    trials: int
    sweep_trials: int
    sweep_size: int = 600
    sweep_levels: int = 4  # the first levels of each parameter's list

    def with_trials(self, trials: int | None) -> SimPlan:
        if trials is None:
            return self
        return SimPlan(self.sizes, trials, min(trials, self.sweep_trials), self.sweep_size, self.sweep_levels)


FULL = SimPlan((120, 300, 600), 20, 5)
QUICK = SimPlan((120,), 2, 1, sweep_size=120, sweep_levels=1)


def seed_of(size: int, trial: int) -> int:
    return 8 * 10**7 + size * 100 + trial


def stream(source: str, steps: int, seed: int, purpose: int, noise=None):
    """Training (purpose 0) or test (purpose 1) stream of one source, the same seed for all."""
    s = seed * 10 + purpose  # one integer seed: the bullet rollout draws exactly as the grid's does
    if source == "grid":
        return obstacle_protocol(steps, s, world=default_world())
    if noise is None:
        noise = "ideal" if source == "bullet-ideal" else "realistic"
    return bullet_obstacle_protocol(steps, s, noise=noise, teacher_sees="true")


def score(train, test, method: str):
    fit = {"ppr": lambda d: PPRLearner().fit(d).model_, "oracle": lambda d: ActionCounts().fit(d).model_}[method]
    return evaluate(fit(train.data), test.data.episodes, test.distributions)


def source_trial(size: int, trial: int) -> list[dict]:
    """RMSD and KL of PPR (and the counting oracle) learned from each source."""
    seed = seed_of(size, trial)
    out = []
    for source in SOURCES:
        train, test = stream(source, size, seed, 0), stream(source, 100, seed, 1)
        for method in ("ppr", "oracle"):
            s = score(train, test, method)
            out.append(row(FIGURE, f"{method}/{source}", size, trial, seed, "rmsd", s["rmsd"]))
            out.append(row(FIGURE, f"{method}/{source}", size, trial, seed, "kl", s["kl"]))
    return out


def sweep_trial(parameter: str, level: float, size: int, trial: int) -> list[dict]:
    """RMSD of PPR after ``size`` steps with one noise parameter at ``level``."""
    seed = seed_of(size, trial)
    noise = {parameter: level}
    train = stream("bullet", size, seed, 0, noise)
    test = stream("bullet", 100, seed, 1, noise)
    s = score(train, test, "ppr")
    return [row(FIGURE, f"ppr/{parameter}={level:g}", size, trial, seed, "rmsd", s["rmsd"])]


def tasks(plan: SimPlan):
    out = [("source", size, trial) for size in plan.sizes for trial in range(plan.trials)]
    out += [("sweep", (p, level, plan.sweep_size), trial) for p, levels in SWEEP.items()
            for level in levels[: plan.sweep_levels] for trial in range(plan.sweep_trials)]
    return out


def run_task(task) -> list[dict]:
    kind, arg, trial = task
    return source_trial(arg, trial) if kind == "source" else sweep_trial(*arg, trial)


def task_cost(task) -> float:
    """Bullet primitives a task rolls out: a source trial streams ideal and realistic sensors,
    a sweep trial one noise level (training and test streams in both)."""
    kind, arg, _ = task
    return 2.0 * (arg + 100) if kind == "source" else float(arg[2] + 100)


def task_seed(task) -> int:
    kind, arg, trial = task
    return seed_of(arg if kind == "source" else arg[2], trial)


def plot_sim(rows, path) -> None:
    """Learning from the physics stream: RMSD and KL by source and size (top); RMSD against each
    noise parameter raised alone from ideal sensors (bottom)."""
    fig, axes = plt.subplots(2, 3, figsize=(14, 8))
    colours = {"grid": "#2ca02c", "bullet-ideal": "#1f77b4", "bullet-realistic": "#d62728"}
    for ax, metric in zip(axes[0, :2], ("rmsd", "kl")):
        summary = summarise([r for r in rows if r["method"].startswith("ppr/") and "=" not in r["method"]], metric)
        for source, colour in colours.items():
            pts = summary.get(f"ppr/{source}")
            if not pts:
                continue
            x = np.array([p[0] for p in pts], dtype=float)
            y = np.array([p[1] for p in pts])
            se = np.array([p[2] for p in pts])
            line = "--" if source == "bullet-ideal" else "-"
            ax.plot(x, y, line, color=colour, marker="o", markersize=3, label=f"PPR from {source}")
            ax.fill_between(x, np.maximum(y - se, 1e-9), y + se, color=colour, alpha=0.15)
        plain_log_x(ax)
        ax.set_yscale("log")
        ax.set_xlabel("training steps")
        ax.set_ylabel(metric.upper())
        trials = max((p[3] for pts in summary.values() for p in pts), default=0)
        ax.set_title(f"obstacle task: {metric.upper()} by data source ({trials} trials)", fontsize=10)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    axes[0, 2].axis("off")
    axes[0, 2].text(0, 0.9, "grid and bullet-ideal coincide: with ideal sensors the\n"
                    "bullet rollout is the grid rollout of the same seed.\n\n"
                    "bullet-realistic: the user sees the room, the chair's\n"
                    "scan is noisy (2 cm range, 5% drop-outs, 0.2% through\n"
                    "glass, 2 degrees heading, friction 0.4-0.9).",
                    fontsize=9, va="top", family="monospace")
    sweep = defaultdict(list)
    for r in rows:
        if "=" in r["method"]:
            name, level = r["method"].split("/", 1)[1].split("=")
            sweep[name].append((float(level), r["value"]))
    sweep_size = max((r["size"] for r in rows if "=" in r["method"]), default=0)
    base = [r["value"] for r in rows
            if r["method"] == "ppr/bullet-ideal" and r["metric"] == "rmsd" and r["size"] == sweep_size]
    units = {"range_sigma": "range noise sigma (m)", "dropout": "drop-out probability",
             "heading_sigma": "heading noise sigma (rad)"}
    for ax, name in zip(axes[1], ("range_sigma", "dropout", "heading_sigma")):
        pts = ([(0.0, v) for v in base] if base else []) + sweep.get(name, [])
        if not pts:
            ax.axis("off")
            continue
        levels = sorted({lv for lv, _ in pts})
        vals = [[v for lv, v in pts if lv == level] for level in levels]
        means = np.array([np.mean(v) for v in vals])
        se = np.array([np.std(v, ddof=1) / np.sqrt(len(v)) if len(v) > 1 else 0.0 for v in vals])
        ax.plot(levels, means, "-o", color="#d62728", markersize=4)
        ax.fill_between(levels, means - se, means + se, color="#d62728", alpha=0.15)
        ax.set_xlabel(units.get(name, name))
        ax.set_ylabel(f"PPR RMSD at {sweep_size} steps")
        ax.set_title(f"{name} alone (0: ideal sensors)", fontsize=10)
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    save_figure(fig, path)


def table_sim(rows) -> list[str]:
    r, k = summarise(rows, "rmsd"), summarise(rows, "kl")
    sizes = sorted({p[0] for m, pts in r.items() if "=" not in m for p in pts})
    out = ["| steps | PPR RMSD from grid | from bullet-ideal | from bullet-realistic | ideal - grid | KL grid | KL bullet-realistic |",
           "|---|---|---|---|---|---|---|"]
    for n in sizes:
        gap = value(r, "ppr/bullet-ideal", n) - value(r, "ppr/grid", n)
        out.append(f"| {n} | {cell(r, 'ppr/grid', n)} | {cell(r, 'ppr/bullet-ideal', n)} | "
                   f"{cell(r, 'ppr/bullet-realistic', n)} | {gap:+.4f} | {cell(k, 'ppr/grid', n)} | "
                   f"{cell(k, 'ppr/bullet-realistic', n)} |")
    sweep = sorted((m.split("/", 1)[1], pts) for m, pts in r.items() if "=" in m)
    if sweep:
        out += ["", "| noise (alone, from ideal) | PPR RMSD | trials |", "|---|---|---|"]
        for name, pts in sweep:
            for size, mean, se, n in pts:
                out.append(f"| {name} | {mean:.4f} +- {se:.4f} | {n} (at {size} steps) |")
    return out


FIGURE_SIM = Figure("sim", "Learning from the physics stream", FULL, QUICK, plot_sim, table_sim,
                    tasks=tasks, trial=run_task, cost=task_cost, seed=task_seed)
