"""The application layer of wheelchair-ppr: the ``wheelchair-ppr`` command line, the experiment
registry (:mod:`wheelchair_ppr.experiments`) and the figures.

The library is in two packages beside this one: :mod:`sim` (the worlds, teachers, protocols and
environments) and :mod:`learning` (the learners and models, numpy and scipy only).
"""

from __future__ import annotations

from learning import __version__

__all__ = ["__version__"]
