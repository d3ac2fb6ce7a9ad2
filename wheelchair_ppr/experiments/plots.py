"""What the figures' plots share: styles per method, a log axis with plain numbers, a curve plot
of mean and standard-error band per method with the paper's values marked."""

from __future__ import annotations

import numpy as np

from wheelchair_ppr.experiments.tables import summarise
from wheelchair_ppr.plotting import new_figure, save_figure


def plain_log_x(ax) -> None:
    """Log-scaled x with plain numbers (1, 10, 100) rather than powers."""
    from matplotlib.ticker import ScalarFormatter  # matplotlib only where a picture is drawn

    ax.set_xscale("log")
    ax.xaxis.set_major_formatter(ScalarFormatter())
    ax.xaxis.set_minor_formatter(ScalarFormatter() if ax.get_xlim()[1] / ax.get_xlim()[0] < 30 else "")


STYLE = {
    "ppr": ("#1f77b4", "-", "PPR (default, data-driven cutoff)"),
    "ppr-eps0.9": ("#17becf", "--", "PPR, paper's epsilon = 0.9"),
    "ppr-eps0.1": ("#17becf", "--", "PPR, epsilon = 0.1"),
    "ppr-svd": ("#9467bd", ":", "PPR, spectral (svd)"),
    "ppr-context": ("#ff7f0e", "-", "PPR, context variant (counted controller, exact conversion)"),
    "fsc": ("#d62728", "-", "FSC (Baum-Welch)"),
    "oracle": ("#2ca02c", "-.", "oracle (known reactive structure)"),
    "teacher": ("#7f7f7f", "-.", "true teacher's models"),
    "floor": ("#000000", ":", "floor (exact learner-view controller)"),
}

def curve_plot(rows, metric, path, title, ylabel, logy=True, paper=(), order=None):
    fig, ax = new_figure(7, 4.5)
    summary = summarise(rows, metric)
    for method in order or sorted(summary):
        if method not in summary:
            continue
        colour, line, label = STYLE.get(method, ("#333333", "-", method))
        pts = summary[method]
        x = np.array([p[0] for p in pts], dtype=float)
        y = np.array([p[1] for p in pts])
        se = np.array([p[2] for p in pts])
        ax.plot(x, y, line, color=colour, marker="o", markersize=3, label=label)
        ax.fill_between(x, np.maximum(y - se, 1e-9 if logy else -np.inf), y + se, color=colour, alpha=0.15)
    for x, y, label, dy in paper:
        ax.plot([x], [y], marker="*", markersize=11, color="#aa7700", linestyle="none")
        ax.annotate(label, (x, y), textcoords="offset points", xytext=(8, dy), fontsize=7, color="#aa7700")
    plain_log_x(ax)
    if logy:
        ax.set_yscale("log")
    ax.set_xlabel("training size")
    ax.set_ylabel(ylabel)
    trials = max((p[3] for pts in summary.values() for p in pts), default=0)
    ax.set_title(f"{title} ({trials} trials)", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    save_figure(fig, path)
