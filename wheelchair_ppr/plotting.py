"""Matplotlib pictures shared by the commands (headless: the Agg backend, PNG bytes out)."""

from __future__ import annotations

import io
from pathlib import Path

from learning.fileio import atomic_write_bytes

SEGMENT_COLOURS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd"]


def pyplot():
    """``matplotlib.pyplot`` on the headless Agg backend, imported on first use: a process that
    only computes (a worker running trials, a learner) never pays matplotlib's import."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


#: The picture formats written by the name's ending (matplotlib's writers; Pillow's, which
#: matplotlib requires, for JPEG, TIFF and WebP). A name with another ending or none (run.v1,
#: /dev/stdout) gets PNG.
PICTURE_FORMATS = ("png", "svg", "svgz", "pdf", "eps", "ps", "jpg", "jpeg", "tif", "tiff", "webp")


def picture_format(path) -> str:
    """The format a picture named ``path`` is written in (:data:`PICTURE_FORMATS`)."""
    kind = Path(path).suffix.lower().lstrip(".")
    return kind if kind in PICTURE_FORMATS else "png"


def save_figure(fig, path, tight: bool = True) -> None:
    """Render to memory, then write atomically: no half-written picture on an interruption.
    ``tight=False`` for a figure laid out already (``fig.tight_layout()``, nothing outside its
    axes): the tight bounding box costs a second draw (about half a second for six panels)."""
    plt = pyplot()
    buffer = io.BytesIO()
    fig.savefig(buffer, format=picture_format(path), dpi=120, bbox_inches="tight" if tight else None)
    plt.close(fig)
    atomic_write_bytes(path, buffer.getvalue())


def draw_map(ax, grid, route=None, trajectory=None, title: str | None = None) -> None:
    """Walls, waypoints, the route's segments and optionally a trajectory of [x, y, k] states."""
    ax.imshow(grid.walls, origin="lower", cmap="Greys", vmin=0, vmax=1.25,
              extent=(0, grid.width, 0, grid.height), interpolation="nearest")
    ax.set_xticks(range(0, grid.width + 1, 5))
    ax.set_yticks(range(0, grid.height + 1, 5))
    ax.set_aspect("equal")
    ax.grid(True, color="#dddddd", linewidth=0.3)
    if route is not None:
        for i, (a, b, cells) in enumerate(route.segments):
            xs = [c[0] + 0.5 for c in cells]
            ys = [c[1] + 0.5 for c in cells]
            ax.plot(xs, ys, "-", color=SEGMENT_COLOURS[i % 5], linewidth=2, alpha=0.8, label=f"route {a}-{b}")
    if trajectory is not None and len(trajectory):
        xs = [s[0] + 0.5 for s in trajectory]
        ys = [s[1] + 0.5 for s in trajectory]
        ax.plot(xs, ys, "-", color="#444444", linewidth=0.8, alpha=0.7, label="trajectory")
        ax.plot(xs[0], ys[0], "o", color="green", markersize=6, label="start")
        ax.plot(xs[-1], ys[-1], "s", color="red", markersize=6, label="end")
    for name, (x, y) in sorted(grid.waypoints.items()):
        ax.text(x + 0.5, y + 0.5, name, ha="center", va="center", fontsize=9, fontweight="bold",
                color="white", bbox={"boxstyle": "circle,pad=0.2", "fc": "black", "ec": "none"})
    if title:
        ax.set_title(title)
    if route is not None or trajectory is not None:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, frameon=False)


def new_figure(width: float = 7.0, height: float = 5.5):
    plt = pyplot()
    return plt.subplots(figsize=(width, height))


# ------------------------------------------------------------------ drives (docs/driving.md)
def _trajectory(states_per_episode) -> list:
    """Consecutive episodes of a stream share their boundary state: one trajectory."""
    out: list = []
    for states in states_per_episode:
        start = 1 if out and states and out[-1] == states[0] else 0
        out.extend(states[start:])
    return out


def draw_occupancy(ax, grid, data, title: str | None = None) -> None:
    """A heat map of the share of a drive's steps per cell, over the walls."""
    plt = pyplot()
    import numpy as np

    counts = np.zeros((grid.height, grid.width))
    for states in data.meta["states"]:
        for x, y, _k in states[:-1]:
            counts[y, x] += 1
    share = counts / max(counts.sum(), 1)
    masked = np.ma.masked_where(grid.walls | (counts == 0), share)
    ax.imshow(grid.walls, origin="lower", cmap="Greys", vmin=0, vmax=1.25,
              extent=(0, grid.width, 0, grid.height), interpolation="nearest")
    image = ax.imshow(masked, origin="lower", cmap="viridis", extent=(0, grid.width, 0, grid.height),
                      interpolation="nearest")
    ax.set_aspect("equal")
    ax.set_xticks(range(0, grid.width + 1, 5))
    ax.set_yticks(range(0, grid.height + 1, 5))
    plt.colorbar(image, ax=ax, fraction=0.046, pad=0.02, label="share of steps")
    if title:
        ax.set_title(title, fontsize=9)


def draw_runs(ax, grid, route, data, title: str | None = None, max_runs: int = 30) -> None:
    """Pathfinding runs over the map and the route: each run a thin line, red where it ended
    without reaching its goal."""
    draw_map(ax, grid, route, None, title)
    reached = data.meta.get("reached", [True] * len(data.episodes))
    for states, ok in list(zip(data.meta["states"], reached))[:max_runs]:
        xs = [s[0] + 0.5 for s in states]
        ys = [s[1] + 0.5 for s in states]
        ax.plot(xs, ys, "-", color="#333333" if ok else "#cc0000", linewidth=0.6, alpha=0.35)


def drive_picture(grid, route, data, path, title: str) -> None:
    """One drive: obstacle, its occupancy beside its first 300 steps; pathfinding, its runs."""
    plt = pyplot()
    if data.meta.get("task") == "pathfinding":
        fig, ax = new_figure(7, 5.5)
        draw_runs(ax, grid, route, data, title + "\n(red: runs that did not reach the goal)")
    else:
        fig, axes = plt.subplots(1, 2, figsize=(12, 4.8))
        fig.subplots_adjust(wspace=0.45)
        draw_occupancy(axes[0], grid, data, "occupancy")
        trajectory = _trajectory(data.meta["states"])[:301]
        draw_map(axes[1], grid, None, trajectory, f"the first {len(trajectory) - 1} steps")
        fig.suptitle(title)
    save_figure(fig, path)


def compare_picture(grid, route, drives: list, labels: list[str], path, title: str) -> None:
    """Two (or more) drives side by side: occupancy maps (obstacle) or runs (pathfinding)."""
    plt = pyplot()
    fig, axes = plt.subplots(1, len(drives), figsize=(5.6 * len(drives), 4.8), squeeze=False)
    for ax, data, label in zip(axes[0], drives, labels):
        if data.meta.get("task") == "pathfinding":
            draw_runs(ax, grid, route, data, label)
            ax.get_legend().remove() if ax.get_legend() else None
        else:
            draw_occupancy(ax, grid, data, label)
    fig.suptitle(title)
    save_figure(fig, path)


def reach_rate_bars(rates: dict, path, title: str) -> None:
    """Reach rate per segment (x) and driver (bars): ``rates[driver][segment] = rate``."""
    import numpy as np

    plt = pyplot()

    drivers = list(rates)
    segments = list(next(iter(rates.values())))
    fig, ax = new_figure(8.5, 3.8)
    width = 0.8 / len(drivers)
    colours = plt.get_cmap("tab10")  # ten distinct colours: more drivers than segments may be drawn
    for i, name in enumerate(drivers):
        xs = np.arange(len(segments)) + (i - (len(drivers) - 1) / 2) * width
        ax.bar(xs, [rates[name][s] for s in segments], width, label=name, color=colours(i % 10))
    ax.set_xticks(range(len(segments)))
    ax.set_xticklabels(segments)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("reach rate")
    ax.set_xlabel("segment")
    ax.set_title(title)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))  # beside the bars, never over them
    ax.grid(True, axis="y", alpha=0.3)
    save_figure(fig, path)


def assist_timeline(run, path, title: str, onset: int, end: int) -> None:
    """One shared-control run: the belief in normal behaviour, who drives, the executed approaches
    of the user and the bumps (a forward at ``near`` / into a blocked cell)."""
    plt = pyplot()
    import numpy as np

    fig, (ax, bx) = plt.subplots(2, 1, figsize=(8, 4.6), sharex=True, gridspec_kw={"height_ratios": [3, 1]})
    steps = np.arange(len(run.belief))
    ax.plot(steps, run.belief[:, 0], "-", color="#1f77b4", label="belief in normal")
    ax.axvspan(onset, end, color="#ffcc99", alpha=0.35, label=f"abnormal user (steps {onset}-{end})")
    ax.axhline(0.5, color="#555555", linewidth=0.6, linestyle=":")
    ax.axhline(0.9, color="#2ca02c", linewidth=0.6, linestyle=":", label="hand back above 0.9")
    chair = np.asarray(run.chair_drives, dtype=bool)
    ax.fill_between(steps, 0, 1, where=chair, color="#d62728", alpha=0.15, step="post", label="chair drives")
    ax.set_ylim(0, 1.02)
    ax.set_ylabel("Pr(normal)")
    ax.legend(fontsize=7, loc="lower left")
    ax.set_title(title, fontsize=10)
    bx.step(steps, chair.astype(int), where="post", color="#d62728")
    approach = np.nonzero(run.approaches & ~chair)[0]
    bx.plot(approach, np.full(len(approach), 0.5), "v", color="#ff7f0e", markersize=4, label="user's approach")
    bumps = np.nonzero(run.bumps)[0]
    bx.plot(bumps, np.full(len(bumps), 0.5), "x", color="black", markersize=5, label="bump")
    bx.set_yticks([0, 1])
    bx.set_yticklabels(["user", "chair"])
    bx.set_xlabel("step")
    bx.legend(fontsize=7, loc="upper right", ncol=2)
    save_figure(fig, path)
