"""Matplotlib pictures shared by the commands (headless: the Agg backend, PNG bytes out)."""

from __future__ import annotations

import io

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from learning.fileio import atomic_write_bytes  # noqa: E402

SEGMENT_COLOURS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd"]


def save_figure(fig, path) -> None:
    """Render to memory, then write atomically: no half-written picture on an interruption."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=120, bbox_inches="tight")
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
    return plt.subplots(figsize=(width, height))
