"""The ``fsc`` method of ``wheelchair-ppr learn``: Baum-Welch on a K-state controller.

``wheelchair_ppr/commands/learn.py`` calls :func:`add_fsc_arguments` on its parser and, for ``--method fsc``,
:func:`fit_fsc` with the parsed arguments (``args.seed`` included) and the episodes read.
"""

from __future__ import annotations

import argparse

from learning.baum_welch import BaumWelch
from learning.episodes import EpisodeSet
from learning.fsc import FSCModel
from wheelchair_ppr.commands.common import limited_float, limited_int

_DEFAULTS = BaumWelch()


def add_fsc_arguments(parser: argparse.ArgumentParser) -> None:
    """``--states K --restarts R --max-iter N --tol T --smoothing A`` (``--seed`` is the caller's)."""
    group = parser.add_argument_group("fsc (Baum-Welch)")
    group.add_argument("--states", type=limited_int("states"), default=_DEFAULTS.n_states, metavar="K",
                       help=f"controller states (default {_DEFAULTS.n_states})")
    group.add_argument("--restarts", type=limited_int("restarts"), default=_DEFAULTS.n_restarts, metavar="R",
                       help="random starts; the best training likelihood is kept "
                            f"(default {_DEFAULTS.n_restarts})")
    group.add_argument("--max-iter", type=limited_int("max-iter"), default=_DEFAULTS.max_iter, metavar="N",
                       help=f"EM iteration cap per start (default {_DEFAULTS.max_iter})")
    group.add_argument("--tol", type=limited_float("tol"), default=_DEFAULTS.tol, metavar="T",
                       help="stop when an iteration gains less than T in log-likelihood per step "
                            f"(default {_DEFAULTS.tol:g})")
    group.add_argument("--smoothing", type=limited_float("smoothing"), default=_DEFAULTS.smoothing, metavar="A",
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
