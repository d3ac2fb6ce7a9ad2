"""``wheelchair-ppr evaluate``: one model's RMSD and KL against the true teacher on fresh test data."""

from __future__ import annotations

import argparse

import numpy as np

from learning.errors import UserInputError
from learning.metrics import evaluate
from learning.models import load_model
from wheelchair_ppr.commands.common import (
    add_map_argument,
    limited_int,
    load_world,
    non_negative_int,
)

NAME = "evaluate"
HELP = "RMSD and KL of a model against the true teacher on fresh test trajectories (docs/spec.md section 5)"
#: The arguments naming files the command reads and writes (the rule for outputs, in cli.py).
INPUTS = ("model", "map_path")
OUTPUTS = ()


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("model", metavar="MODEL", help="ppr-model or fsc-model file")
    parser.add_argument("--task", choices=("obstacle", "obstacle-abnormal", "pathfinding"), required=True)
    parser.add_argument("--trials", type=limited_int("trials"), default=20,
                        help="fresh test trajectories, averaged (default 20)")
    parser.add_argument("--steps", type=limited_int("steps"), default=100,
                        help="length of an obstacle test stream (default 100, the protocol's)")
    parser.add_argument("--segment", help="pathfinding: score only this segment (e.g. E-F)")
    parser.add_argument("--seed", type=non_negative_int, default=10_000, help="seed of the test data (default 10000)")
    add_map_argument(parser)


def run(args: argparse.Namespace) -> int:
    model = load_model(args.model)
    if args.task == "pathfinding":
        return _pathfinding(args, model, *load_world(args.map_path, with_route=True))
    world = load_world(args.map_path)
    from sim.rollout import obstacle_protocol

    if model.n_observations != 3 or model.n_actions != 3:
        raise UserInputError(f"{args.model}: an obstacle model has 3 observations and 3 actions, "
                             f"this one {model.n_observations} and {model.n_actions}")
    scores = []
    for trial in range(args.trials):
        test = obstacle_protocol(args.steps, args.seed + trial, args.task == "obstacle-abnormal", world)
        scores.append(evaluate(model, test.data.episodes, test.distributions))
    _report(args.task, scores)
    return 0


def _pathfinding(args, model, world, route) -> int:
    from sim.floor import segment_models
    from sim.rollout import pathfinding_observations, pathfinding_protocol

    if model.n_observations != len(pathfinding_observations()):
        raise UserInputError(f"{args.model}: a pathfinding model has {len(pathfinding_observations())} "
                             f"observations, this one {model.n_observations}")
    floors = {m.name: m.filter for m in segment_models(world, route)}
    names = [args.segment] if args.segment else route.names()
    if args.segment and args.segment not in floors:
        raise UserInputError(f"--segment {args.segment}: the route has {', '.join(route.names())}")
    per = {n: ([], []) for n in names}
    for trial in range(args.trials):
        test = pathfinding_protocol(1, args.seed + trial, world, route)
        for name, e, d in zip(test.data.meta["segments"], test.data.episodes, test.distributions):
            if name in per:
                per[name][0].append(evaluate(model, [e], [d]))
                per[name][1].append(evaluate(floors[name], [e], [d]))
    for name in names:
        _report(f"pathfinding {name}", per[name][0], per[name][1])
    return 0


def _report(label: str, scores: list[dict], floor: list[dict] | None = None) -> None:
    r = np.array([s["rmsd"] for s in scores])
    k = np.array([s["kl"] for s in scores])
    se = lambda x: x.std(ddof=1) / np.sqrt(len(x)) if len(x) > 1 else 0.0  # noqa: E731
    line = f"{label}: RMSD {r.mean():.4f} +- {se(r):.4f}  KL {k.mean():.4f} +- {se(k):.4f}  ({len(r)} trials)"
    if floor:
        f = np.array([s["rmsd"] for s in floor])
        line += f"  floor RMSD {f.mean():.4f}"
    print(line)
