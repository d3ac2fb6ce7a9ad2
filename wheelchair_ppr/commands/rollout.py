"""``wheelchair-ppr rollout``: a teacher's episodes under a protocol of SPEC.md section 6."""

from __future__ import annotations

import argparse

from learning.episodes import write_episodes
from learning.errors import UserInputError
from wheelchair_ppr.commands.common import (
    add_map_argument,
    load_world,
    non_negative_int,
    output_path,
    parse_noise,
    positive_int,
    probability,
    progress_bar,
)

NAME = "rollout"
HELP = "roll a teacher out in the grid (or bullet) world and write a ppr-episodes file"
TASKS = ("obstacle", "obstacle-abnormal", "pathfinding")
#: Above this many steps the visited states are left out of the file (they are for pictures).
MAX_STATES_KEPT = 200_000


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--sim", choices=("grid", "bullet"), default="grid", help="which world (default grid)")
    parser.add_argument("--task", choices=TASKS, required=True)
    size = parser.add_mutually_exclusive_group(required=True)
    size.add_argument("--steps", type=positive_int, help="stream length (obstacle tasks)")
    size.add_argument("--repetitions", type=positive_int, help="route traversals (pathfinding)")
    parser.add_argument("--seed", type=non_negative_int, default=0, help="seed of every random draw (default 0)")
    parser.add_argument("--out", type=output_path, required=True, metavar="FILE")
    parser.add_argument("--success-prob", type=probability, default=0.9)
    parser.add_argument("--episode-length", type=positive_int, default=3,
                        help="reset point every N steps of the obstacle stream (default 3)")
    parser.add_argument("--noise", default="ideal", help="bullet sensors: ideal or realistic")
    parser.add_argument("--sensor", metavar="SENSOR.json",
                        help="grid, obstacle tasks: the learner reads through this calibrated sensor model "
                             "(wheelchair-ppr calibrate) while the teacher sees the truth")
    add_map_argument(parser)


def run(args: argparse.Namespace) -> int:
    if args.task == "pathfinding" and args.repetitions is None:
        raise UserInputError("--task pathfinding takes --repetitions R, not --steps")
    if args.task != "pathfinding" and args.steps is None:
        raise UserInputError(f"--task {args.task} takes --steps N, not --repetitions")
    if args.sensor is not None and (args.sim != "grid" or args.task == "pathfinding"):
        raise UserInputError("--sensor is for --sim grid with the obstacle tasks (the bullet world reads its own scan)")
    if args.sim == "bullet":
        rollout, world = _bullet(args)
    else:
        rollout, world = _grid(args)
    data = rollout.data
    data.meta["seed"] = args.seed
    if data.n_steps <= MAX_STATES_KEPT:
        data.meta["states"] = rollout.state_triples(world)
    write_episodes(args.out, data)
    print(f"wrote {args.out}: {len(data.episodes)} episodes, {data.n_steps} steps ({args.sim}, {args.task}, seed {args.seed})")
    return 0


def _grid(args):
    from sim.maps import load_route
    from sim.rollout import obstacle_protocol, pathfinding_protocol

    world = load_world(args.map_path, args.success_prob)
    sensor = None
    if args.sensor is not None:
        from sim.sensor_model import read_sensor_model

        sensor = read_sensor_model(args.sensor, world)
    if args.task == "pathfinding":
        route = load_route(world.map, world.map.path)
        with progress_bar(args.repetitions, "rollout", unit="route") as bar:
            rollout = pathfinding_protocol(args.repetitions, args.seed, world, route, progress=bar.update)
    else:
        with progress_bar(args.steps, "rollout") as bar:
            rollout = obstacle_protocol(args.steps, args.seed, args.task == "obstacle-abnormal", world,
                                        args.episode_length, progress=bar.update, sensor=sensor)
    return rollout, world


def _bullet(args):
    from sim.bullet.rollout import bullet_obstacle_protocol, bullet_pathfinding_protocol

    noise = parse_noise(args.noise)
    world = load_world(args.map_path, args.success_prob)  # validates the map before any physics starts
    common = {"map_path": args.map_path, "noise": noise, "success_prob": args.success_prob}
    if args.task == "pathfinding":
        with progress_bar(args.repetitions, "bullet rollout", unit="route") as bar:
            rollout = bullet_pathfinding_protocol(args.repetitions, args.seed, progress=bar.update, **common)
    else:
        with progress_bar(args.steps, "bullet rollout", unit="primitive") as bar:
            rollout = bullet_obstacle_protocol(args.steps, args.seed, args.task == "obstacle-abnormal",
                                               episode_length=args.episode_length, progress=bar.update, **common)
    return rollout, world
