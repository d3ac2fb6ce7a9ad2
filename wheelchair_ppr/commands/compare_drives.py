"""``wheelchair-ppr compare-drives``: how close two drives are (docs/driving.md).

Obstacle: the total variation between the drives' action frequencies per observation and
between their cell-occupancy distributions, bumps and approaches per 100 steps, the mean run
length between turns. Pathfinding: per segment, reach rate, median steps to the goal and the
fraction of steps on the teacher's route cells. Two teacher drives of the same size with
different seeds give the yardstick: the sampling noise of these figures.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from learning.episodes import read_episodes
from learning.errors import UserInputError
from learning.fileio import announce, atomic_write_text, report_json
from wheelchair_ppr.commands.common import load_world, output_path

NAME = "compare-drives"
HELP = "compare two drives (written by drive): action and occupancy total variation, bumps, reach rates"
#: The arguments naming files the command reads and writes (the rule for outputs, in cli.py).
INPUTS = ("a", "b")
OUTPUTS = ("json", "picture")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("a", metavar="A.json", help="a drive's ppr-episodes file")
    parser.add_argument("b", metavar="B.json", help="another drive's file, of the same task and map")
    parser.add_argument("--json", type=output_path, metavar="FILE", help="also write the comparison as JSON")
    parser.add_argument("--picture", type=output_path, metavar="PNG",
                        help="the two drives side by side (occupancy maps, or pathfinding runs)")


def compare_files(path_a, path_b) -> dict:
    """The comparison of two drive files as a JSON-ready dict (``compare-drives --json``)."""
    from sim.drive_stats import compare_obstacle, obstacle_stats, pathfinding_stats
    from sim.maps import load_route

    a, b = read_episodes(path_a), read_episodes(path_b)
    for path, data in ((path_a, a), (path_b, b)):
        if "driver" not in data.meta or "states" not in data.meta:
            raise UserInputError(f"{path}: not a drive (no meta.driver and meta.states); write it with drive")
        if not isinstance(data.meta["driver"], dict):
            got = json.dumps(data.meta["driver"])
            raise UserInputError(f"{path}: meta.driver must be an object (as drive writes it), got {got[:40]}")
        if data.n_steps == 0:  # no episode, or only empty ones
            raise UserInputError(f"{path}: the drive holds no episode with a step to compare")
    if a.meta.get("task") != b.meta.get("task"):
        raise UserInputError(f"{path_a} is a {a.meta.get('task')!r} drive, {path_b} a {b.meta.get('task')!r} drive")
    if not _same_map(a.meta.get("map"), b.meta.get("map"), with_route=a.meta.get("task") == "pathfinding"):
        raise UserInputError(f"{path_a} and {path_b} were driven on different maps")
    world = load_world(a.meta.get("map"))
    out = {"task": a.meta["task"], "a": {"file": str(path_a), "driver": a.meta["driver"], "sim": a.meta.get("sim"),
                                         "seed": a.meta.get("seed")},
           "b": {"file": str(path_b), "driver": b.meta["driver"], "sim": b.meta.get("sim"), "seed": b.meta.get("seed")}}
    if a.meta["task"] == "obstacle":
        sa, sb = obstacle_stats(a, world, str(path_a)), obstacle_stats(b, world, str(path_b))
        out.update(compare_obstacle(sa, sb))
        for key, stats in (("a", sa), ("b", sb)):
            out[key].update({k: v for k, v in stats.items() if k not in ("action_counts", "occupancy")})
    else:
        route = load_route(world.map, world.map.path)
        out["a"]["segments"] = pathfinding_stats(a, world, route, str(path_a))
        out["b"]["segments"] = pathfinding_stats(b, world, route, str(path_b))
    return out


def _same_map(map_a, map_b, with_route: bool) -> bool:
    """Whether two drives' ``meta.map`` name the same map: the same text, or files that hold the
    same walls and waypoints (and, for pathfinding, the same route) however they were spelled
    (./map.txt, a link, a copy)."""
    if map_a == map_b:
        return True
    try:
        worlds = [load_world(m, with_route=with_route) for m in (map_a, map_b)]
    except UserInputError:  # one of them cannot be read here: only the names can tell
        return False
    if with_route:
        (world_a, route_a), (world_b, route_b) = worlds
        if route_a != route_b:
            return False
    else:
        world_a, world_b = worlds
    return (np.array_equal(world_a.map.walls, world_b.map.walls)
            and world_a.map.waypoints == world_b.map.waypoints)


def run(args: argparse.Namespace) -> int:
    out = compare_files(args.a, args.b)
    a, b = out["a"], out["b"]
    print(f"A: {args.a} ({_who(a)}, {a['sim']}, seed {a['seed']})")
    print(f"B: {args.b} ({_who(b)}, {b['sim']}, seed {b['seed']})")
    if out["task"] == "obstacle":
        print(f"  action-per-observation total variation  {out['action_tv']:.4f}  (per observation: "
              + ", ".join("-" if v is None else f"{v:.4f}" for v in out["action_tv_per_observation"]) + ")")
        print(f"  occupancy total variation               {out['occupancy_tv']:.4f}")
        print("                          A         B")
        for key, label in (("steps", "steps"), ("bumps_per_100", "bumps per 100"),
                           ("approaches_per_100", "approaches per 100"),
                           ("turns_per_100", "turns per 100"), ("mean_run_length", "run length between turns")):
            print(f"  {label:22s} {a[key]:8.3f}  {b[key]:8.3f}")
    else:
        print("  segment  reach A  reach B  median steps A  median steps B  on route A  on route B")
        for name in dict.fromkeys([*a["segments"], *b["segments"]]):
            ra, rb = a["segments"].get(name), b["segments"].get(name)
            print(f"  {name:7s}  {_f(ra, 'reach_rate')}  {_f(rb, 'reach_rate')}  {_f(ra, 'median_steps_to_goal', 14)}"
                  f"  {_f(rb, 'median_steps_to_goal', 14)}  {_f(ra, 'on_route_fraction', 10)}  {_f(rb, 'on_route_fraction', 10)}")
    if args.json:
        atomic_write_text(args.json, report_json(out, indent=1) + "\n")
        announce(f"wrote {args.json}")
    if args.picture:
        from sim.maps import load_map, load_route
        from wheelchair_ppr.plotting import compare_picture

        grid = load_map(a.get("map") or read_episodes(args.a).meta.get("map"))
        route = load_route(grid, grid.path) if out["task"] == "pathfinding" else None
        compare_picture(grid, route, [read_episodes(args.a), read_episodes(args.b)],
                        [f"A: {_who(a)}", f"B: {_who(b)}"], args.picture, f"{out['task']}: A against B")
        announce(f"wrote {args.picture}")
    return 0


def _who(side: dict) -> str:
    d = side["driver"]
    return f"{d.get('method')} model" if d.get("kind") == "model" else str(d.get("kind"))


def _f(row, key, width=7) -> str:
    if row is None or row.get(key) is None:
        return "-".rjust(width)
    v = row[key]
    return f"{v:{width}.0f}" if key == "median_steps_to_goal" else f"{v:{width}.2f}"
