"""Learning from the physics stream (``reproduce --figure sim``). The obstacle protocol on grid data, bullet data with
ideal sensors and bullet data with realistic sensor noise, from the same seeds; then RMSD against
the noise level.

In the bullet runs the user (the teacher) sees the room with their own eyes, so acts on the true
observation of the chair's discrete state, while the episodes record what the chair's scan reads:
with noisy sensors the learner sees something other than what the teacher saw. Training and test
streams come from the same world; each model is scored against the teacher's true distribution
along a fresh 100-step test stream (docs/spec.md, "Metrics").

The noise sweep runs at grid speed (docs/sensor-model.md): at each noise level a sensor model is
calibrated on the bullet world, the obstacle stream is drawn through it, and PPR is scored beside
the floor at that level (the learner-view controller of the noisy reading, paper section 5.3)
and its gap to it, at up to 10^5 training steps. The source ``grid-realistic`` is the grid read
through the shipped realistic sensor model: the bullet-realistic stream at grid speed, with its
exact floor.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass

import numpy as np

from learning.metrics import evaluate
from learning.ppr_learn import PPRLearner
from learning.reactive import ActionCounts
from sim.bullet.calibrate import calibrate
from sim.bullet.rollout import bullet_obstacle_protocol
from sim.floor import sensor_floor
from sim.rollout import obstacle_protocol
from sim.sensor_model import default_sensor
from wheelchair_ppr.experiments.common import Figure, default_world, row
from wheelchair_ppr.experiments.plots import plain_log_x
from wheelchair_ppr.experiments.tables import cell, summarise, value
from wheelchair_ppr.plotting import pyplot, save_figure

FIGURE = "sim"
SOURCES = ("grid", "bullet-ideal", "bullet-realistic", "grid-realistic")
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
    sweep_sizes: tuple[int, ...] = (600, 3000, 100_000)
    sweep_levels: int = 4  # the first levels of each parameter's list
    sweep_samples: int = 50  # K of each sweep level's calibration
    sweep_pose_primitives: int = 300  # primitives of its pose-error walk

    def with_trials(self, trials: int | None) -> SimPlan:
        if trials is None:
            return self
        return SimPlan(self.sizes, trials, min(trials, self.sweep_trials), self.sweep_sizes, self.sweep_levels,
                       self.sweep_samples, self.sweep_pose_primitives)


FULL = SimPlan((120, 300, 600, 3000), 20, 5)
QUICK = SimPlan((120,), 2, 1, sweep_sizes=(120,), sweep_levels=1, sweep_samples=2, sweep_pose_primitives=40)


def seed_of(size: int, trial: int) -> int:
    return 8 * 10**7 + size * 100 + trial


def stream(source: str, steps: int, seed: int, purpose: int, noise=None, sensor=None):
    """Training (purpose 0) or test (purpose 1) stream of one source, the same seed for all;
    ``sensor``: the grid read through that sensor model."""
    s = seed * 10 + purpose  # one integer seed: the bullet rollout draws exactly as the grid's does
    if source == "grid":
        return obstacle_protocol(steps, s, world=default_world(), sensor=sensor)
    if source == "grid-realistic":
        return obstacle_protocol(steps, s, world=default_world(), sensor=default_sensor("realistic"))
    if noise is None:
        noise = "ideal" if source == "bullet-ideal" else "realistic"
    return bullet_obstacle_protocol(steps, s, noise=noise, teacher_sees="true")


def score(train, test, method: str):
    fit = {"ppr": lambda d: PPRLearner().fit(d).model_, "oracle": lambda d: ActionCounts().fit(d).model_}[method]
    return evaluate(fit(train.data), test.data.episodes, test.distributions)


def source_trial(size: int, trial: int, sources: tuple[str, ...] = SOURCES) -> list[dict]:
    """RMSD and KL of PPR (and the counting oracle) learned from each of ``sources``; the floor of
    the grid-realistic source. Bullet sources run up to 600 steps (the physics costs). A source's
    rows depend on the size, the trial and the source alone, so the sweep runs one task per source
    (finer tasks balance the workers) and gives the same rows as one task per trial."""
    seed = seed_of(size, trial)
    out = []
    for source in sources:
        if source.startswith("bullet") and size > 600:
            continue
        train, test = stream(source, size, seed, 0), stream(source, 100, seed, 1)
        for method in ("ppr", "oracle"):
            s = score(train, test, method)
            out.append(row(FIGURE, f"{method}/{source}", size, trial, seed, "rmsd", s["rmsd"]))
            out.append(row(FIGURE, f"{method}/{source}", size, trial, seed, "kl", s["kl"]))
        if source == "grid-realistic":
            f = _floor("realistic").evaluate(test.data.episodes, test.distributions)
            out.append(row(FIGURE, f"floor/{source}", size, trial, seed, "rmsd", f["rmsd"]))
            out.append(row(FIGURE, f"floor/{source}", size, trial, seed, "kl", f["kl"]))
    return out


_FLOORS: dict = {}


def _floor(name: str):
    if name not in _FLOORS:
        _FLOORS[name] = sensor_floor(default_world(), default_sensor(name))
    return _FLOORS[name]


def sweep_trial(parameter: str, level: float, sizes: tuple[int, ...], trials: int, samples: int,
                pose_primitives: int = 300) -> list[dict]:
    """One noise level: calibrate its sensor model (K = ``samples``), then per size and trial
    PPR's RMSD from the grid read through it, the floor's on the same test stream and the gap."""
    world = default_world()
    sensor = calibrate(world.map, {parameter: level}, samples=samples, seed=int(round(level * 1000)),
                       pose_primitives=pose_primitives)
    floor = sensor_floor(world, sensor)
    name = f"{parameter}={level:g}"
    out = []
    for size in sizes:
        for trial in range(trials):
            seed = seed_of(size, trial)
            train = stream("grid", size, seed, 0, sensor=sensor)
            test = stream("grid", 100, seed, 1, sensor=sensor)
            ppr = score(train, test, "ppr")["rmsd"]
            f = floor.evaluate(test.data.episodes, test.distributions)["rmsd"]
            out.append(row(FIGURE, f"ppr/{name}", size, trial, seed, "rmsd", ppr))
            out.append(row(FIGURE, f"floor/{name}", size, trial, seed, "rmsd", f))
            out.append(row(FIGURE, f"gap/{name}", size, trial, seed, "rmsd", ppr - f))
    return out


def tasks(plan: SimPlan):
    out = [("source", (size, source), trial) for size in plan.sizes for trial in range(plan.trials)
           for source in SOURCES if not (source.startswith("bullet") and size > 600)]
    out += [("sweep", (p, level, plan.sweep_sizes, plan.sweep_trials, plan.sweep_samples, plan.sweep_pose_primitives), 0)
            for p, levels in SWEEP.items() for level in levels[: plan.sweep_levels]]
    return out


def run_task(task) -> list[dict]:
    kind, arg, trial = task
    return source_trial(arg[0], trial, (arg[1],)) if kind == "source" else sweep_trial(*arg)


def _cost(task) -> float:
    """Relative CPU cost of a task (about milliseconds on one core, measured per part with
    ``python scripts/bench_ray.py``): a bullet primitive about 6.5 ms (training and test stream),
    a calibration about 0.9 s per scan of every state (K), a grid step and its learning about
    0.01 ms. Only the order matters: the longest tasks are submitted first."""
    if task[0] == "source":
        size, source = task[1]
        return 6.5 * (size + 100) if source.startswith("bullet") else 10.0 + 0.01 * size
    _, _, sizes, trials, samples, _ = task[1]
    return 900.0 * samples + 0.01 * trials * sum(sizes)


def task_seed(task) -> int | None:
    """The seed a source trial's rows carry; a sweep task (one noise level, many sizes and
    trials) has none of its own."""
    kind, arg, trial = task
    return seed_of(arg[0], trial) if kind == "source" else None


def plot_sim(rows, path) -> None:
    """Learning from the physics stream: RMSD and KL by source and size, with the realistic
    floor (top); PPR's RMSD and the floor against each noise parameter raised alone from ideal
    sensors, per training size (bottom)."""
    plt = pyplot()
    fig, axes = plt.subplots(2, 3, figsize=(15, 8.5))
    colours = {"grid": "#2ca02c", "bullet-ideal": "#1f77b4", "bullet-realistic": "#d62728",
               "grid-realistic": "#ff7f0e"}
    sourced = [r for r in rows if "=" not in r["method"]]
    for ax, metric in zip(axes[0, :2], ("rmsd", "kl")):
        summary = summarise(sourced, metric)
        for source, colour in colours.items():
            for method, style in ((f"ppr/{source}", "-"), (f"floor/{source}", ":")):
                pts = summary.get(method)
                if not pts:
                    continue
                x = np.array([p[0] for p in pts], dtype=float)
                y = np.array([p[1] for p in pts])
                se = np.array([p[2] for p in pts])
                line = "--" if source == "bullet-ideal" else style
                label = f"PPR from {source}" if method.startswith("ppr") else f"floor of {source}"
                ax.plot(x, y, line, color=colour, marker="o", markersize=3, label=label)
                ax.fill_between(x, np.maximum(y - se, 1e-9), y + se, color=colour, alpha=0.15)
        plain_log_x(ax)
        ax.set_yscale("log")
        ax.set_xlabel("training steps")
        ax.set_ylabel(metric.upper())
        trials = max((p[3] for pts in summary.values() for p in pts), default=0)
        ax.set_title(f"obstacle task: {metric.upper()} by data source ({trials} trials)", fontsize=10)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    ax = axes[0, 2]
    gaps = _gaps(sourced, "grid-realistic")
    for method, colour in (("ppr", "#ff7f0e"), ("oracle", "#7f7f7f")):
        pts = gaps.get(method)
        if pts:
            ax.errorbar([p[0] for p in pts], [p[1] for p in pts], yerr=[p[2] for p in pts], color=colour,
                        marker="o", markersize=3, capsize=2, label=f"{method} - floor")
    ax.axhline(0.005, color="k", lw=0.8, ls="--", label="target 0.005 at 3000")
    ax.axhline(0.0, color="k", lw=0.5)
    if gaps:
        plain_log_x(ax)
    ax.set_xlabel("training steps")
    ax.set_ylabel("RMSD gap to the floor")
    ax.set_title("realistic noise (grid read through the sensor model)", fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    sweep = defaultdict(lambda: defaultdict(list))  # name -> (kind, size) -> [(level, value)]
    for r in rows:
        if "=" in r["method"] and r["metric"] == "rmsd":
            kind, rest = r["method"].split("/", 1)
            name, level = rest.split("=")
            sweep[name][(kind, r["size"])].append((float(level), r["value"]))
    units = {"range_sigma": "range noise sigma (m)", "dropout": "drop-out probability",
             "heading_sigma": "heading noise sigma (rad)"}
    sizes = sorted({size for d in sweep.values() for _, size in d})
    shades = plt.cm.Reds(np.linspace(0.45, 0.95, max(len(sizes), 1)))
    for ax, name in zip(axes[1], ("range_sigma", "dropout", "heading_sigma")):
        if name not in sweep:
            ax.axis("off")
            continue
        for size, shade in zip(sizes, shades):
            for kind, style in (("ppr", "-o"), ("floor", ":x")):
                pts = sweep[name].get((kind, size), [])
                if not pts:
                    continue
                levels = sorted({lv for lv, _ in pts})
                means = [np.mean([v for lv, v in pts if lv == level]) for level in levels]
                colour = shade if kind == "ppr" else "k"
                label = f"PPR, {size} steps" if kind == "ppr" else ("floor" if size == sizes[-1] else None)
                ax.plot(levels, means, style, color=colour, markersize=3, label=label)
        ax.set_xlabel(units.get(name, name))
        ax.set_ylabel("RMSD (100-step test streams)")
        ax.set_title(f"{name} alone: PPR and the floor", fontsize=10)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path, tight=False)


def _gaps(rows, source: str) -> dict:
    """method -> [(size, mean gap to the floor, standard error, trials)], from per-trial pairs."""
    by = defaultdict(dict)
    for r in rows:
        if r["metric"] == "rmsd" and r["method"].endswith(f"/{source}"):
            by[(r["size"], r["trial"])][r["method"].split("/", 1)[0]] = r["value"]
    out = {}
    for method in ("ppr", "oracle"):
        per = defaultdict(list)
        for (size, _), v in by.items():
            if method in v and "floor" in v:
                per[size].append(v[method] - v["floor"])
        out[method] = [(size, float(np.mean(g)), float(np.std(g, ddof=1) / np.sqrt(len(g))) if len(g) > 1 else 0.0,
                        len(g)) for size, g in sorted(per.items())]
    return {m: pts for m, pts in out.items() if pts}


def table_sim(rows) -> list[str]:
    sourced = [r for r in rows if "=" not in r["method"]]
    r, k = summarise(sourced, "rmsd"), summarise(sourced, "kl")
    sizes = sorted({p[0] for pts in r.values() for p in pts})
    gaps = _gaps(sourced, "grid-realistic")
    gap = {size: (mean, se) for size, mean, se, _ in gaps.get("ppr", [])}
    out = ["| steps | PPR RMSD from grid | from bullet-ideal | from bullet-realistic | from grid-realistic | "
           "floor (realistic) | PPR - floor | ideal - grid | KL grid | KL bullet-realistic |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    for n in sizes:
        d = value(r, "ppr/bullet-ideal", n) - value(r, "ppr/grid", n)  # nan where bullet did not run
        g = f"{gap[n][0]:+.4f} +- {gap[n][1]:.4f}" if n in gap else "-"
        out.append(f"| {n} | {cell(r, 'ppr/grid', n)} | {cell(r, 'ppr/bullet-ideal', n)} | "
                   f"{cell(r, 'ppr/bullet-realistic', n)} | {cell(r, 'ppr/grid-realistic', n)} | "
                   f"{cell(r, 'floor/grid-realistic', n)} | {g} | {f'{d:+.4f}' if np.isfinite(d) else '-'} | {cell(k, 'ppr/grid', n)} | "
                   f"{cell(k, 'ppr/bullet-realistic', n)} |")
    swept = [x for x in rows if "=" in x["method"]]
    s = summarise(swept, "rmsd")
    names = sorted({m.split("/", 1)[1] for m in s})
    if names:
        out += ["", "| noise (alone, from ideal) | steps | PPR RMSD | floor | PPR - floor | trials |",
                "|---|---|---|---|---|---|"]
        for name in names:
            for size, mean, se, n in s.get(f"ppr/{name}", []):
                out.append(f"| {name} | {size} | {mean:.4f} +- {se:.4f} | {cell(s, f'floor/{name}', size)} | "
                           f"{cell(s, f'gap/{name}', size)} | {n} |")
    return out


FIGURE_SIM = Figure("sim", "Learning from the physics stream", FULL, QUICK, plot_sim, table_sim,
                    tasks=tasks, trial=run_task, cost=_cost, seed=task_seed)
