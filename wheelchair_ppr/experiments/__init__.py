"""The experiment registry: one :class:`Figure` per figure of the paper, and the physics stream.

``wheelchair-ppr reproduce``, ``wheelchair-ppr results`` and the tests walk :data:`FIGURES`;
no figure is a special case.
"""

from __future__ import annotations

from wheelchair_ppr.experiments.anomaly import FIGURE5, FIGURE6
from wheelchair_ppr.experiments.common import Figure, Plan
from wheelchair_ppr.experiments.obstacle import FIGURE3, FIGURE4
from wheelchair_ppr.experiments.pathfinding import FIGURE7
from wheelchair_ppr.experiments.physics import FIGURE_SIM

#: key -> Figure, in the order ``reproduce --figure all`` runs and the results table prints them.
FIGURES: dict[str, Figure] = {f.key: f for f in (FIGURE3, FIGURE4, FIGURE5, FIGURE6, FIGURE7, FIGURE_SIM)}
#: What ``--figure all`` means: the paper's figures (the physics stream is its own, slower run).
PAPER_FIGURES = ("3", "4", "5", "6", "7")

__all__ = ["FIGURES", "PAPER_FIGURES", "Figure", "Plan"]
