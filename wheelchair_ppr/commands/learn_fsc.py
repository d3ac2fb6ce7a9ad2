"""The ``fsc`` method of ``wheelchair-ppr learn``: Baum-Welch on a K-state controller.

``scripts/cmd_learn.py`` calls :func:`add_fsc_arguments` on its parser and, for ``--method fsc``,
:func:`fit_fsc` with the parsed arguments (``args.seed`` included) and the episodes read.
"""

from __future__ import annotations

import argparse
import math

from learning.baum_welch import BaumWelch
from learning.episodes import EpisodeSet
from learning.fsc import FSCModel
from wheelchair_ppr.commands.common import positive_int

_DEFAULTS = BaumWelch()


def _non_negative(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, got {text}")
    return value


def add_fsc_arguments(parser: argparse.ArgumentParser) -> None:
    """``--states K --restarts R --max-iter N --tol T --smoothing A`` (``--seed`` is the caller's)."""
    group = parser.add_argument_group("fsc (Baum-Welch)")
    group.add_argument("--states", type=positive_int, default=_DEFAULTS.n_states, metavar="K",
                       help=f"controller states (default {_DEFAULTS.n_states})")
    group.add_argument("--restarts", type=positive_int, default=_DEFAULTS.n_restarts, metavar="R",
                       help="random starts; the best training likelihood is kept "
                            f"(default {_DEFAULTS.n_restarts})")
    group.add_argument("--max-iter", type=positive_int, default=_DEFAULTS.max_iter, metavar="N",
                       help=f"EM iteration cap per start (default {_DEFAULTS.max_iter})")
    group.add_argument("--tol", type=_non_negative, default=_DEFAULTS.tol, metavar="T",
                       help="stop when an iteration gains less than T in log-likelihood per step "
                            f"(default {_DEFAULTS.tol:g})")
    group.add_argument("--smoothing", type=_non_negative, default=_DEFAULTS.smoothing, metavar="A",
                       help="add-A pseudo-counts in the M-step, 0 for maximum likelihood "
                            f"(default {_DEFAULTS.smoothing:g})")


def fit_fsc(args: argparse.Namespace, data: EpisodeSet) -> FSCModel:
    """Learn the controller the arguments describe; errors are :class:`UserInputError`."""
    learner = BaumWelch(
        n_states=args.states,
        n_restarts=args.restarts,
        max_iter=args.max_iter,
        tol=args.tol,
        smoothing=args.smoothing,
        seed=getattr(args, "seed", None),
    )
    return learner.fit(data).model_
