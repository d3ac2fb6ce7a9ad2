"""``wheelchair-ppr drive``: a learned model (or the teacher, or the floor) drives the chair.

The closed loop of :mod:`sim.drive`: the chair perceives, the driver predicts (eq. 5), an action
is drawn (or the most likely one with ``--greedy``), the world executes it, the driver updates
(eq. 4). Writes a ``ppr-episodes`` file with ``meta.states``, ``meta.driver`` and, for
pathfinding, ``meta.reached`` per run; prints a summary (``--summary FILE``: as JSON).
"""

from __future__ import annotations

import argparse

from learning.episodes import write_episodes
from learning.errors import UserInputError
from learning.fileio import announce, atomic_write_text, read_json, report_json
from wheelchair_ppr.commands.common import (
    add_map_argument,
    limited_int,
    load_world,
    non_negative_int,
    output_path,
    parse_noise,
    progress_bar,
    refuse_options,
)

NAME = "drive"
HELP = "closed-loop imitation: a policy model (or --driver teacher|floor) drives the grid or bullet chair"
#: The arguments naming files the command reads and writes (the rule for outputs, in cli.py).
INPUTS = ("model", "map_path")
OUTPUTS = ("out", "summary", "picture")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("model", metavar="MODEL", nargs="?", help="a ppr-model or fsc-model file that drives")
    parser.add_argument("--driver", choices=("teacher", "floor"),
                        help="drive with the task's teacher or the floor (section 5.3's learner-view controller) "
                             "instead of a model")
    parser.add_argument("--sim", choices=("grid", "bullet"), default="grid", help="which world (default grid)")
    parser.add_argument("--task", choices=("obstacle", "pathfinding"), required=True)
    parser.add_argument("--segment", metavar="S", help="pathfinding: the route segment to drive (e.g. E-F); "
                        "a model needs it (it is learned per segment), the teacher and the floor drive "
                        "every segment without it")
    size = parser.add_mutually_exclusive_group()
    size.add_argument("--steps", type=limited_int("steps"), help="obstacle: stream length (default 1000)")
    size.add_argument("--runs", type=limited_int("runs"), help="pathfinding: runs per segment (default 20)")
    parser.add_argument("--seed", type=non_negative_int, default=0, help="seed of every random draw (default 0)")
    parser.add_argument("--greedy", action="store_true", help="take the most likely action instead of drawing one")
    parser.add_argument("--noise", default="ideal", help="bullet sensors: ideal or realistic")
    parser.add_argument("--max-steps", type=limited_int("steps", "max-steps"), default=None,
                        help="pathfinding: step limit of a run (default 200, the protocol's)")
    parser.add_argument("--episode-length", type=limited_int("episode-length"), default=3,
                        help="obstacle: reset point every N steps (default 3, the protocol's)")
    parser.add_argument("--out", type=output_path, required=True, metavar="FILE", help="the ppr-episodes file to write")
    parser.add_argument("--summary", type=output_path, metavar="FILE", help="also write the summary as JSON")
    parser.add_argument("--picture", type=output_path, metavar="PNG",
                        help="the map with the drive (obstacle: occupancy and the first steps; pathfinding: "
                             "the runs)")
    add_map_argument(parser)


def driver_meta(args: argparse.Namespace) -> dict:
    if args.driver is not None:
        return {"kind": args.driver}
    obj = read_json(args.model)
    fmt = obj.get("format") if isinstance(obj, dict) else None
    return {"kind": "model", "file": str(args.model), "method": {"ppr-model": "ppr", "fsc-model": "fsc"}.get(fmt, fmt)}


def run(args: argparse.Namespace) -> int:
    from learning.models import load_model
    from sim.drive import (
        MAX_STEPS,
        check_model,
        drive_obstacle,
        drive_segment,
        join,
        make_chair,
        obstacle_driver,
        route_segments,
        segment_driver,
    )
    from sim.drive_stats import obstacle_stats, pathfinding_stats
    from sim.maps import load_route
    from sim.rollout import pathfinding_observations
    from sim.world import observation_names

    if (args.model is None) == (args.driver is None):
        raise UserInputError("give either a MODEL file or --driver teacher|floor")
    if args.task == "obstacle":
        if args.runs is not None or args.segment is not None or args.max_steps is not None:
            raise UserInputError("--task obstacle takes --steps N; --runs, --segment and --max-steps are for pathfinding")
    elif args.steps is not None:
        raise UserInputError("--task pathfinding takes --runs R (runs per segment), not --steps")
    else:
        refuse_options(args, ["episode_length"], "is for --task obstacle (a pathfinding run ends at the goal)")
    noise = parse_noise(args.noise) if args.sim == "bullet" else None
    if args.sim == "grid":  # typed, even as "ideal", it would be ignored: refused as rollout does
        refuse_options(args, ["noise"], "is for --sim bullet (the grid world is ideal)")
    model = load_model(args.model) if args.model is not None else None
    kind = args.driver or "model"
    world = load_world(args.map_path)
    meta = {"sim": args.sim, "map": world.map.path, "success_prob": world.success_prob, "seed": args.seed,
            "greedy": args.greedy, "driver": driver_meta(args)}
    if args.task == "obstacle":
        if model is not None:
            check_model(model, observation_names("obstacle"), "obstacle", args.model)
        steps = args.steps or 1000
        chair, rng = make_chair(args.sim, world, args.seed, noise)
        try:
            driver = obstacle_driver(kind, world, model, chair)
            with progress_bar(steps, f"drive ({args.sim})", unit="step") as bar:
                drive = drive_obstacle(chair, driver, rng, steps, args.greedy, args.episode_length, bar.update)
        finally:
            chair.close()
        route = None
    else:
        if model is not None:
            check_model(model, pathfinding_observations(), "pathfinding", args.model)
            if args.segment is None:
                raise UserInputError("a model drives one route segment: give --segment (e.g. --segment E-F)")
        route = load_route(world.map, world.map.path)
        segments = route_segments(world, route)
        if args.segment is not None:
            names = [s.name for s in segments]
            if args.segment not in names:
                raise UserInputError(f"--segment {args.segment!r} is not a segment of the route; choose from "
                                     f"{', '.join(names)}")
            segments = [s for s in segments if s.name == args.segment]
        runs = args.runs or 20
        max_steps = args.max_steps or MAX_STEPS
        chair, rng = make_chair(args.sim, world, args.seed, noise)
        try:
            drives = []
            with progress_bar(runs * len(segments), f"drive ({args.sim})", unit="run") as bar:
                for segment in segments:
                    drives.append(drive_segment(chair, segment_driver(kind, segment, model, chair), segment, rng,
                                                runs, args.greedy, max_steps, bar.update))
        finally:
            chair.close()
        drive = join(drives)
        meta["reached"] = drive.reached
    data = drive.data
    data.meta.update(meta)
    if noise is not None:
        from sim.bullet.noise import noise_name

        data.meta["noise"] = noise_name(noise)
    data.meta["states"] = drive.state_triples(world)
    write_episodes(args.out, data)
    if args.task == "obstacle":
        stats = obstacle_stats(data, world, str(args.out))
        summary = {"task": "obstacle", "driver": meta["driver"], "sim": args.sim, "seed": args.seed,
                   **{k: v for k, v in stats.items() if k not in ("action_counts", "occupancy")},
                   "action_frequencies": _frequencies(stats["action_counts"], data.observations, data.actions)}
        print(f"{summary['steps']} steps driven by {_who(meta['driver'])} ({args.sim}, seed {args.seed})")
        print(f"  bumps per 100 steps {summary['bumps_per_100']:.2f}, approaches per 100 {summary['approaches_per_100']:.2f}, "
              f"mean run length between turns {summary['mean_run_length']:.2f}")
        for name, row in summary["action_frequencies"].items():
            print(f"  {name:6s} " + "  ".join(f"{a} {p:.3f}" for a, p in row.items()))
    else:
        per = pathfinding_stats(data, world, route, str(args.out))
        summary = {"task": "pathfinding", "driver": meta["driver"], "sim": args.sim, "seed": args.seed,
                   "max_steps": max_steps, "segments": per}
        print(f"{len(data.episodes)} runs driven by {_who(meta['driver'])} ({args.sim}, seed {args.seed})")
        print("  segment  runs  reach rate  median steps to goal  on route")
        for name, row in per.items():
            med = "-" if row["median_steps_to_goal"] is None else f"{row['median_steps_to_goal']:.0f}"
            print(f"  {name:7s}  {row['runs']:4d}  {row['reach_rate']:10.2f}  {med:>20s}  {row['on_route_fraction']:8.2f}")
    announce(f"wrote {args.out}")
    if args.summary:
        atomic_write_text(args.summary, report_json(summary, indent=1) + "\n")
        announce(f"wrote {args.summary}")
    if args.picture:
        from wheelchair_ppr.plotting import drive_picture

        drive_picture(world.map, route, data, args.picture, f"{_who(meta['driver'])} drives ({args.sim}, seed {args.seed})")
        announce(f"wrote {args.picture}")
    return 0


def _who(driver: dict) -> str:
    return f"{driver['method']} model {driver['file']}" if driver["kind"] == "model" else f"the {driver['kind']}"


def _frequencies(counts, observations, actions) -> dict:
    out = {}
    for name, row in zip(observations, counts):
        total = sum(row)
        if total:
            out[name] = {a: c / total for a, c in zip(actions, row)}
    return out
