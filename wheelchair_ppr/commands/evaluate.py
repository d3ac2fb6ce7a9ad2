"""``wheelchair-ppr evaluate``: one model's RMSD and KL against the true teacher on fresh test data."""

from __future__ import annotations

import argparse

import numpy as np

from learning.errors import UserInputError
from learning.fileio import report_json
from learning.metrics import evaluate
from learning.models import load_model
from wheelchair_ppr.commands.common import (
    add_map_argument,
    limited_int,
    load_world,
    non_negative_int,
    refuse_options,
)

NAME = "evaluate"
HELP = "RMSD and KL of a model against the true teacher on fresh test trajectories (docs/spec.md section 5)"
#: The arguments naming files the command reads and writes (the rule for outputs, in cli.py).
INPUTS = ("model", "map_path", "sensor")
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
    parser.add_argument("--sensor", metavar="SENSOR.json",
                        help="obstacle tasks: test streams read through this calibrated sensor model, scored "
                             "beside their floor (the learner-view controller of the noisy reading)")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a line")
    add_map_argument(parser)


def run(args: argparse.Namespace) -> int:
    if args.task == "pathfinding":
        refuse_options(args, ["steps"], "is for the obstacle tasks (pathfinding tests whole traversals: --trials)")
    else:
        refuse_options(args, ["segment"], "is for --task pathfinding")
    model = load_model(args.model)
    if args.task == "pathfinding":
        if args.sensor is not None:
            raise UserInputError("--sensor is for the obstacle tasks")
        return _pathfinding(args, model, *load_world(args.map_path, with_route=True))
    world = load_world(args.map_path)
    from sim.drive import check_model
    from sim.rollout import obstacle_protocol
    from sim.world import observation_names

    # by name, not only by count: columns matched by position would score a model of another task
    check_model(model, observation_names("obstacle"), "obstacle", args.model)
    abnormal = args.task == "obstacle-abnormal"
    sensor = floor = None
    if args.sensor is not None:
        from sim.floor import sensor_floor
        from sim.sensor_model import read_sensor_model

        sensor = read_sensor_model(args.sensor, world)
        floor = sensor_floor(world, sensor, abnormal)
    scores, floors = [], []
    for trial in range(args.trials):
        test = obstacle_protocol(args.steps, args.seed + trial, abnormal, world, sensor=sensor)
        scores.append(evaluate(model, test.data.episodes, test.distributions))
        if floor is not None:
            floors.append(floor.evaluate(test.data.episodes, test.distributions))
    _report(args.task, scores, floors or None, as_json=args.json)
    return 0


def _pathfinding(args, model, world, route) -> int:
    from sim.drive import check_model
    from sim.floor import segment_models
    from sim.rollout import pathfinding_observations, pathfinding_protocol

    check_model(model, pathfinding_observations(), "pathfinding", args.model)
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
    out = {}
    for name in names:
        out[name] = _report(f"pathfinding {name}", per[name][0], per[name][1], as_json=args.json, echo=not args.json)
    if args.json:
        print(report_json({"task": "pathfinding", "segments": out}))
    return 0


def _summary(scores: list[dict], key: str) -> tuple[float, float]:
    x = np.array([s[key] for s in scores])
    return float(x.mean()), float(x.std(ddof=1) / np.sqrt(len(x))) if len(x) > 1 else 0.0


def _report(label: str, scores: list[dict], floor: list[dict] | None = None, as_json: bool = False,
            echo: bool = True) -> dict:
    """Print (and return) the means over trials with their standard errors; with a floor, its
    RMSD and the model's gap to it (the mean of the per-trial differences, on the same streams)."""
    r, r_se = _summary(scores, "rmsd")
    k, k_se = _summary(scores, "kl")
    out = {"task": label, "trials": len(scores), "steps": int(sum(s["steps"] for s in scores) // len(scores)),
           "rmsd": r, "rmsd_se": r_se, "kl": k, "kl_se": k_se}
    line = f"{label}: RMSD {r:.4f} +- {r_se:.4f}  KL {k:.4f} +- {k_se:.4f}  ({len(scores)} trials)"
    if floor:
        f, f_se = _summary(floor, "rmsd")
        fk, _ = _summary(floor, "kl")
        gap = [{"gap": s["rmsd"] - fl["rmsd"]} for s, fl in zip(scores, floor)]
        g, g_se = _summary(gap, "gap")
        out.update({"floor": f, "floor_se": f_se, "floor_kl": fk, "gap": g, "gap_se": g_se})
        line += f"  floor RMSD {f:.4f}  gap {g:+.4f} +- {g_se:.4f}"
    if as_json and echo:
        print(report_json(out))
    elif echo:
        print(line)
    return out
