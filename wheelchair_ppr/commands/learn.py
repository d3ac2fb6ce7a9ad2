"""``wheelchair-ppr learn``: a policy model from a ``ppr-episodes`` file.

Methods are entries of :data:`METHODS` (name -> ``fit(args, data) -> model``); a method with
options of its own adds them through :data:`METHOD_ARGUMENTS` (functions ``(parser) -> None``),
so a new learner is two lines here and a module of its own.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

from learning.episodes import EpisodeSet, read_episodes
from learning.errors import UserInputError
from learning.fileio import announce
from learning.policy import PolicyModel
from learning.ppr_learn import PPRLearner
from wheelchair_ppr.commands.common import (
    limited_int,
    non_negative_int,
    output_path,
    progress_bar,
    refuse_options,
)

NAME = "learn"
HELP = "learn a policy model (PPR by default) from a ppr-episodes file"
#: The arguments naming files the command reads and writes (the rule for outputs, in cli.py).
INPUTS = ("episodes",)
OUTPUTS = ("out",)


def _epsilon(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number in (0, 1], got {text!r}") from None
    if not (math.isfinite(value) and 0.0 < value <= 1.0):
        raise argparse.ArgumentTypeError(f"expected a number in (0, 1], got {text}")
    return value


def _ppr(method: str) -> Callable[[argparse.Namespace, EpisodeSet], PolicyModel]:
    def fit(args: argparse.Namespace, data: EpisodeSet) -> PolicyModel:
        max_test = args.max_length if args.max_length is not None else PPRLearner().max_test
        learner = PPRLearner(method=method, epsilon=args.epsilon, max_history=args.max_length,
                             max_test=max_test)
        with progress_bar(None, "learning", unit="stage") as bar:  # on a terminal: the stage under way
            learner.fit(data, lambda stage: _stage(bar, stage))
        # for the summary line: which of the default's candidates the held-out episodes chose
        if learner.kept_ == "groups":
            args.kept = (f"{len(learner.groups_)} groups of episodes whose observations never meet, one "
                         f"block each: " + "; ".join(_kept(g) for g in learner.groups_))
        elif learner.kept_ != "ppr":
            args.kept = _kept(learner)
        return learner.model_

    return fit


def _stage(bar, stage: str) -> None:
    bar.set_description_str(f"learning: {stage}", refresh=False)
    bar.update(1)


def _kept(learner: PPRLearner) -> str:
    """What the held-out episodes chose, in words."""
    if learner.kept_ == "machine":
        return f"merged histories, a machine of {learner.n_states_} states"
    if learner.kept_ == "context":
        k = learner.context_first_steps_
        return f"the context controller, one for each of {k} first steps" if k else "the context controller"
    if learner.kept_ == "em":
        return f"a stochastic controller of {learner.n_states_} states learned by EM"
    return f"{learner.rank_} core tests"


def _add_ppr_arguments(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("ppr, ppr-svd")
    group.add_argument("--epsilon", type=_epsilon, default=None, metavar="E",
                       help="fixed pivot cutoff of core-test discovery, as in the paper (0.9 in its "
                            "section 6.2; no refinement then: the paper's Algorithm 1 as is); default: "
                            "a cutoff from the sampling noise of the counts")
    group.add_argument("--max-length", type=limited_int("max-length"), default=None, metavar="K",
                       help="longest history and test used (default: every history, tests up to "
                            f"{PPRLearner().max_test} steps)")


#: name -> fit(args, data) -> model
METHODS: dict[str, Callable[[argparse.Namespace, EpisodeSet], PolicyModel]] = {
    "ppr": _ppr("gauss-jordan"),
    "ppr-svd": _ppr("svd"),
}
#: Functions adding the options of a method to the parser.
METHOD_ARGUMENTS: list[Callable[[argparse.ArgumentParser], None]] = [_add_ppr_arguments]

def _ppr_context(args: argparse.Namespace, data: EpisodeSet) -> PolicyModel:
    from learning.ppr_variants import ContextPPRLearner

    return ContextPPRLearner().fit(data).model_


METHODS["ppr-context"] = _ppr_context

from wheelchair_ppr.commands.learn_fsc import add_fsc_arguments, fit_fsc  # noqa: E402  (Baum-Welch's own module)

METHODS["fsc"] = fit_fsc
METHOD_ARGUMENTS.append(add_fsc_arguments)


#: The options of the ppr and fsc groups, and those each built-in method would ignore (refused
#: when typed; a method registered later reads whichever it likes).
PPR_OPTIONS = ("epsilon", "max_length")
FSC_OPTIONS = ("states", "restarts", "max_iter", "tol", "smoothing")
IGNORED_OPTIONS = {"ppr": FSC_OPTIONS, "ppr-svd": FSC_OPTIONS, "ppr-context": PPR_OPTIONS + FSC_OPTIONS,
                   "fsc": PPR_OPTIONS}


def add_method_arguments(parser: argparse.ArgumentParser) -> None:
    for add in METHOD_ARGUMENTS:
        add(parser)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("episodes", metavar="EPISODES", help="a ppr-episodes file")
    parser.add_argument("--out", type=output_path, required=True, metavar="MODEL",
                        help="the model file to write (written only if learning succeeds)")
    parser.add_argument("--method", choices=sorted(METHODS), default="ppr",
                        help="ppr: Algorithm 1 with Gauss-Jordan discovery, then a maximum-likelihood "
                             "refinement or a machine of merged histories, whichever predicts held-out "
                             "episodes better (default; with --epsilon, Algorithm 1 alone); ppr-svd: "
                             "core tests from the singular values of the policy matrix; ppr-context: a "
                             "finite-memory controller counted from the data, converted exactly to a PPR "
                             "(docs/ppr-variants.md); fsc: Baum-Welch on a finite-state controller")
    parser.add_argument("--seed", type=non_negative_int, default=0,
                        help="seed of any random draw (PPR learning draws none; default 0)")
    parser.add_argument("--segment", metavar="NAME",
                        help="learn from the episodes of one route segment only (pathfinding files name "
                             "each episode's segment in meta.segments, e.g. E-F)")
    add_method_arguments(parser)


def run(args: argparse.Namespace) -> int:
    ignored = IGNORED_OPTIONS.get(args.method, ())
    refuse_options(args, [d for d in FSC_OPTIONS if d in ignored], "is for --method fsc")
    refuse_options(args, [d for d in PPR_OPTIONS if d in ignored], "is for --method ppr or ppr-svd")
    data = read_episodes(args.episodes)
    if args.segment is not None:
        data = _one_segment(args.episodes, data, args.segment)
    if data.n_steps == 0:
        raise UserInputError(f"{args.episodes}: the episodes hold no step to learn from")
    try:
        model = METHODS[args.method](args, data)
    except ValueError as exc:  # a learner's refusal of its input: the user's to fix
        if isinstance(exc, UserInputError):
            raise
        raise UserInputError(f"{args.episodes}: {exc}") from None
    model.save(args.out)  # only now: a failed run leaves no file behind
    if getattr(model, "n_core_tests", None) is not None:
        what = f"{model.n_core_tests} core test{'s' if model.n_core_tests != 1 else ''}"
    elif getattr(model, "n_states", None) is not None:
        what = f"{model.n_states} controller states"
    else:
        what = type(model).__name__
    if getattr(args, "kept", None):
        what += f" ({args.kept}, chosen on held-out episodes)"
    announce(f"wrote {args.out}: {args.method} model, {what}, from {len(data.episodes)} episodes "
          f"({data.n_steps} steps)")
    return 0


def _one_segment(path, data: EpisodeSet, name: str) -> EpisodeSet:
    names = data.meta.get("segments")
    if not isinstance(names, list) or len(names) != len(data.episodes):
        raise UserInputError(f"{path}: --segment needs meta.segments naming each episode's segment "
                             "(written by rollout --task pathfinding)")
    if name not in names:
        raise UserInputError(f"{path}: no episode of segment {name!r}; the file has {', '.join(dict.fromkeys(names))}")
    keep = [e for e, n in zip(data.episodes, names) if n == name]
    return EpisodeSet(data.observations, data.actions, keep, {**data.meta, "segments": [name] * len(keep)})
