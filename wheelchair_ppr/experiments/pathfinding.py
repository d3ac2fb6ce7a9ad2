"""Figure 7 (paper section 6.3): pathfinding along the route A -> B -> C -> D -> E -> F.

Per segment, the RMSD on a fresh traversal after a number of repetitions of the whole route,
beside the floor: the exact learner-view controller (paper section 5.3, ``sim.floor``).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from learning.baum_welch import BaumWelch
from learning.compact import fit_fsc_compact
from learning.episodes import EpisodeSet
from learning.metrics import evaluate
from learning.ppr_learn import PPRLearner
from learning.ppr_variants import ContextPPRLearner
from sim.floor import segment_models
from sim.maps import load_route
from sim.rollout import pathfinding_protocol
from wheelchair_ppr.experiments.common import (
    Figure,
    Plan,
    default_world,
    grid_tasks,
    rng,
    row,
    seed_of,
)
from wheelchair_ppr.experiments.plots import STYLE, plain_log_x
from wheelchair_ppr.experiments.tables import cell, summarise, value
from wheelchair_ppr.plotting import pyplot, save_figure

FULL, QUICK = Plan((1, 2, 5, 10, 20, 40), 20), Plan((2, 10), 2)
#: Pathfinding controllers are large (K = reachable states, up to 34); 2 restarts and at most 200
#: iterations keep Figure 7 within the 15-minute budget of all figures. Not tuned further.
FSC_PATHFINDING = {"n_restarts": 2, "max_iter": 200, "smoothing": 1e-3}


@lru_cache(maxsize=1)
def pathfinding_setup():
    """The route, its floor filters and the controller size the baseline is given per segment."""
    world = default_world()
    route = load_route(world.map, world.map.path)
    floors = segment_models(world, route)
    sizes = {m.name: m.accurate_states() for m in floors}
    return route, {m.name: m.filter for m in floors}, sizes


def select(data: EpisodeSet, name: str) -> EpisodeSet:
    names = data.meta["segments"]
    return EpisodeSet(data.observations, data.actions, [e for e, n in zip(data.episodes, names) if n == name])


def segment_test(test, name: str) -> tuple[list, list]:
    """The episodes of segment ``name`` in the rollout ``test`` and the teacher's distributions
    along them: the arguments of ``evaluate`` for that segment."""
    idx = [i for i, n in enumerate(test.data.meta["segments"]) if n == name]
    return [test.data.episodes[i] for i in idx], [test.distributions[i] for i in idx]


def segment_scores(size: int, trial: int, fits: dict) -> list[tuple[str, str, int, float]]:
    """Figure 7's protocol for one size and trial: ``size`` repetitions of the route from seed
    ``seed_of(7, size, trial)`` (its stream 0), one fresh traversal (its stream 1); per segment of
    that traversal, ``(segment, method, seed, rmsd)`` of each model ``fits[method](data, segment,
    seed)`` learns from the segment's training episodes, and of the floor."""
    world = default_world()
    route, floors, _ = pathfinding_setup()
    seed = seed_of(7, size, trial)
    train = pathfinding_protocol(size, rng(seed, 0), world, route)
    test = pathfinding_protocol(1, rng(seed, 1), world, route)
    out = []
    for name, episode, truth in zip(test.data.meta["segments"], test.data.episodes, test.distributions):
        data = select(train.data, name)
        models = {method: fit(data, name, seed) for method, fit in fits.items()} | {"floor": floors[name]}
        for method, model in models.items():
            out.append((name, method, seed, evaluate(model, [episode], [truth])["rmsd"]))
    return out


def pathfinding_trial(task: tuple[int, int]) -> list[dict]:
    """Figure 7: per segment, RMSD on a fresh traversal after ``size`` repetitions of the route."""
    size, trial = task
    states = pathfinding_setup()[2]
    fits = {
        "ppr": lambda d, name, seed: PPRLearner().fit(d).model_,
        "ppr-eps0.1": lambda d, name, seed: PPRLearner(epsilon=0.1).fit(d).model_,
        "ppr-context": lambda d, name, seed: ContextPPRLearner().fit(d).model_,
        "fsc": lambda d, name, seed: fit_fsc_compact(BaumWelch(n_states=states[name], seed=seed, **FSC_PATHFINDING), d),
    }
    return [row(7, method, size, trial, seed, f"rmsd_{name}", score)
            for name, method, seed, score in segment_scores(size, trial, fits)]


def plot7(rows, path) -> None:
    plt = pyplot()
    segments = sorted({r["metric"][5:] for r in rows if r["metric"].startswith("rmsd_")})
    cols = min(3, len(segments))
    nrows = math.ceil(len(segments) / cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(4 * cols, 3.3 * nrows), squeeze=False)
    for ax, seg in zip(axes.ravel(), segments):
        summary = summarise(rows, f"rmsd_{seg}")
        for method in ("ppr", "ppr-eps0.1", "ppr-context", "fsc", "floor"):
            if method not in summary:
                continue
            colour, line, label = STYLE[method]
            pts = summary[method]
            x = np.array([p[0] for p in pts], dtype=float)
            y = np.array([p[1] for p in pts])
            se = np.array([p[2] for p in pts])
            ax.plot(x, y, line, color=colour, marker="o", markersize=3, label=label)
            ax.fill_between(x, y - se, y + se, color=colour, alpha=0.15)
        ref = 0.05 if seg == "E-F" else 0.10
        ax.axhline(ref, color="#aa7700", linewidth=0.8, linestyle="--", label=f"paper ~{ref}")
        plain_log_x(ax)
        ax.set_title(f"segment {seg}", fontsize=9)
        ax.set_xlabel("repetitions")
        ax.set_ylabel("RMSD")
        ax.grid(True, which="both", alpha=0.3)
    for ax in axes.ravel()[len(segments):]:
        ax.axis("off")
    axes.ravel()[0].legend(fontsize=6)
    fig.suptitle("Figure 7: pathfinding, RMSD per segment on a fresh traversal")
    fig.tight_layout()
    save_figure(fig, path)


def table7(rows) -> list[str]:
    segments = sorted({r["metric"][5:] for r in rows if r["metric"].startswith("rmsd_")})
    sizes = sorted({r["size"] for r in rows})
    out = ["| segment | repetitions | PPR | PPR eps=0.1 | PPR context | FSC | floor | PPR - floor | context - floor |",
           "|---|---|---|---|---|---|---|---|---|"]
    for seg in segments:
        s = summarise(rows, f"rmsd_{seg}")
        for n in sizes:
            gap = value(s, "ppr", n) - value(s, "floor", n)
            gap_c = value(s, "ppr-context", n) - value(s, "floor", n)
            out.append(f"| {seg} | {n} | {cell(s, 'ppr', n)} | {cell(s, 'ppr-eps0.1', n)} | {cell(s, 'ppr-context', n)} | "
                       f"{cell(s, 'fsc', n)} | {cell(s, 'floor', n)} | {gap:+.4f} | {gap_c:+.4f} |")
    return out


FIGURE7 = Figure("7", "Figure 7: pathfinding RMSD per segment", FULL, QUICK, plot7, table7,
                 tasks=grid_tasks, trial=pathfinding_trial, cost=lambda task: float(task[0]),
                 seed=lambda task: seed_of(7, *task))
