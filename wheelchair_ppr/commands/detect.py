"""``wheelchair-ppr detect``: the belief in normal behaviour along episodes, and the alarms."""

from __future__ import annotations

import argparse
import csv
import io

from learning.anomaly import BehaviourFilter, alarms
from learning.episodes import read_episodes
from learning.errors import UserInputError
from learning.fileio import announce, atomic_write_text
from learning.models import load_model
from wheelchair_ppr.commands.common import output_path, probability

NAME = "detect"
HELP = "anomaly detection: the two-state belief (normal, abnormal) step by step, and the alarms"
#: The arguments naming files the command reads and writes (the rule for outputs, in cli.py).
INPUTS = ("episodes", "normal", "abnormal")
OUTPUTS = ("csv",)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("episodes", metavar="EPISODES", help="ppr-episodes file (one stream, cut at reset points)")
    parser.add_argument("--normal", required=True, metavar="MODEL", help="policy model of the normal behaviour")
    parser.add_argument("--abnormal", required=True, metavar="MODEL", help="policy model of the abnormal behaviour")
    parser.add_argument("--rho", type=probability, default=0.02, help="switch probability per step (default 0.02)")
    parser.add_argument("--csv", type=output_path, metavar="FILE", help="write step, belief and alarm as CSV")
    parser.add_argument("--quiet", action="store_true", help="print only the alarms")


def run(args: argparse.Namespace) -> int:
    normal = load_model(args.normal)
    abnormal = load_model(args.abnormal)
    data = read_episodes(args.episodes)
    if data.n_steps == 0:
        raise UserInputError(f"{args.episodes}: the episodes hold no step to detect on")
    for name, model in (("--normal", normal), ("--abnormal", abnormal)):
        path = getattr(args, name.strip("-"))
        if model.n_observations != data.n_observations or model.n_actions != data.n_actions:
            raise UserInputError(
                f"{path}: the model has {model.n_observations} observations and "
                f"{model.n_actions} actions, {args.episodes} has {data.n_observations} and {data.n_actions}"
            )
        # by name too: ids matched by position would read one vocabulary as another
        for kind, mine, theirs in (("observations", model.observations, data.observations),
                                   ("actions", model.actions, data.actions)):
            if list(mine) != list(theirs):
                raise UserInputError(f"{path}: the model's {kind} {_names(mine)} are not {args.episodes}'s "
                                     f"{_names(theirs)}")
    beliefs = BehaviourFilter(normal, abnormal, rho=args.rho).run(data.episodes)
    raised = alarms(beliefs)
    if args.csv:
        buffer = io.StringIO()
        writer = csv.writer(buffer, lineterminator="\n")
        writer.writerow(["step", "p_normal", "p_abnormal", "alarm"])
        flagged = set(raised)
        for i, (pn, pa) in enumerate(beliefs):
            writer.writerow([i, f"{pn:.6f}", f"{pa:.6f}", int(i in flagged)])
        atomic_write_text(args.csv, buffer.getvalue())
    if not args.quiet:
        print("step  Pr(normal)  Pr(abnormal)")
        for i, (pn, pa) in enumerate(beliefs):
            mark = "  <- alarm" if i in raised else ""
            print(f"{i:4d}  {pn:10.4f}  {pa:12.4f}{mark}")
    print(f"alarms at steps: {', '.join(map(str, raised)) if raised else 'none'} ({len(beliefs)} steps, rho {args.rho})")
    if args.csv:
        announce(f"wrote {args.csv}")
    return 0


def _names(names) -> str:
    names = list(names)
    return "[" + ", ".join(names[:4]) + (", ..." if len(names) > 4 else "") + "]"
