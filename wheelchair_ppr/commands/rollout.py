"""``wheelchair-ppr rollout``: a teacher's episodes under a protocol of docs/spec.md section 6."""

from __future__ import annotations

import argparse
import os
import sys

from learning.episodes import write_episodes
from learning.errors import UserInputError
from learning.fileio import announce
from sim.rollout import BLOCK_EPISODES, BLOCK_REPETITIONS, block_seed, block_sizes, merge_blocks
from wheelchair_ppr.commands.common import (
    NOISE_PRESETS,
    add_map_argument,
    add_physics_argument,
    limited_int,
    load_world,
    non_negative_int,
    output_path,
    parse_noise,
    parse_physics,
    probability,
    progress_bar,
    refuse_options,
)
from wheelchair_ppr.parallel import TaskFailed, add_backend_arguments, check_backend, map_tasks

NAME = "rollout"
HELP = "roll a teacher out in the grid (or bullet) world and write a ppr-episodes file"
#: The arguments naming files the command reads and writes (the rule for outputs, in cli.py).
INPUTS = ("map_path", "sensor")
OUTPUTS = ("out",)
TASKS = ("obstacle", "obstacle-abnormal", "pathfinding")
#: Above this many steps the visited states are left out of the file (they are for pictures).
MAX_STATES_KEPT = 200_000


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--sim", choices=("grid", "bullet"), default="grid", help="which world (default grid)")
    parser.add_argument("--task", choices=TASKS, required=True)
    size = parser.add_mutually_exclusive_group(required=True)
    size.add_argument("--steps", type=limited_int("steps"), help="stream length (obstacle tasks)")
    size.add_argument("--repetitions", type=limited_int("repetitions"), help="route traversals (pathfinding)")
    parser.add_argument("--seed", type=non_negative_int, default=0, help="seed of every random draw (default 0)")
    parser.add_argument("--out", type=output_path, required=True, metavar="FILE")
    parser.add_argument("--success-prob", type=probability, default=0.9)
    parser.add_argument("--episode-length", type=limited_int("episode-length"), default=3,
                        help="reset point every N steps of the obstacle stream (default 3)")
    parser.add_argument("--noise", choices=NOISE_PRESETS, default="ideal", help="bullet sensors: ideal or realistic")
    add_physics_argument(parser)
    parser.add_argument("--sensor", metavar="SENSOR.json",
                        help="grid, obstacle tasks: the learner reads through this calibrated sensor model "
                             "(wheelchair-ppr calibrate) while the teacher sees the truth")
    add_map_argument(parser)
    parser.add_argument("--workers", type=limited_int("workers"), default=None,
                        help="roll a blocked stream out on N workers (processes, or Ray CPUs); the file "
                             "does not depend on N (docs/physics-stream.md, 'Blocked streams')")
    parser.add_argument("--block-episodes", type=limited_int("block-episodes"), default=None, metavar="K",
                        help=f"a blocked stream: K episodes per block (pathfinding: K traversals; default "
                             f"{BLOCK_EPISODES}, pathfinding {BLOCK_REPETITIONS}); implied by --workers or --backend ray")
    add_backend_arguments(parser)


def run(args: argparse.Namespace) -> int:
    if args.task == "pathfinding" and args.repetitions is None:
        raise UserInputError("--task pathfinding takes --repetitions R, not --steps")
    if args.task != "pathfinding" and args.steps is None:
        raise UserInputError(f"--task {args.task} takes --steps N, not --repetitions")
    if args.sim == "grid":
        refuse_options(args, ["noise", "physics"], "is for --sim bullet (the grid world is ideal and has no physics)")
    if args.task == "pathfinding":
        refuse_options(args, ["episode_length"], "is for the obstacle tasks (a pathfinding episode is one "
                                                 "segment's traversal)")
    if args.sensor is not None and (args.sim != "grid" or args.task == "pathfinding"):
        raise UserInputError("--sensor is for --sim grid with the obstacle tasks (the bullet world reads its own scan)")
    check_backend(args.backend, args.address)
    if args.workers is not None or args.block_episodes is not None or args.backend != "local":
        try:
            rollout, world = _blocked(args)
        except TaskFailed as exc:
            print(f"wheelchair-ppr rollout: error: {exc}", file=sys.stderr)
            return 1
    elif args.sim == "bullet":
        rollout, world = _bullet(args)
    else:
        rollout, world = _grid(args)
    data = rollout.data
    data.meta["seed"] = args.seed
    if data.n_steps <= MAX_STATES_KEPT:
        data.meta["states"] = rollout.state_triples(world)
    write_episodes(args.out, data)
    announce(f"wrote {args.out}: {len(data.episodes)} episodes, {data.n_steps} steps ({args.sim}, {args.task}, seed {args.seed})")
    for line in unreached_segments(data.meta.get("segments"), rollout.info.get("reached")):
        announce(line)
    return 0


def unreached_segments(segments, reached) -> list[str]:
    """A note per segment whose teacher did not reach the segment's last cell in some traversals
    (each is then held to its segment's cap of steps): on a map of the user's, the E -> F teacher
    ends only where F is the north-east corner of its room (docs/grid-world.md)."""
    if not segments or not reached:
        return []
    out = []
    for name in dict.fromkeys(segments):
        got = [r for n, r in zip(segments, reached) if n == name]
        if not all(got):
            out.append(f"note: the {name} teacher did not reach the segment's last cell in {len(got) - sum(got)} "
                       f"of {len(got)} traversals (each held to its cap of steps; docs/grid-world.md)")
    return out


def _grid(args):
    from sim.rollout import obstacle_protocol, pathfinding_protocol

    if args.task == "pathfinding":
        world, route = load_world(args.map_path, args.success_prob, with_route=True)
        with progress_bar(args.repetitions, "rollout", unit="route") as bar:
            rollout = pathfinding_protocol(args.repetitions, args.seed, world, route, progress=bar.update)
    else:
        world = load_world(args.map_path, args.success_prob)
        sensor = None
        if args.sensor is not None:
            from sim.sensor_model import read_sensor_model

            sensor = read_sensor_model(args.sensor, world)
        with progress_bar(args.steps, "rollout") as bar:
            rollout = obstacle_protocol(args.steps, args.seed, args.task == "obstacle-abnormal", world,
                                        args.episode_length, progress=bar.update, sensor=sensor)
    return rollout, world


def _bullet(args):
    from sim.bullet.rollout import bullet_obstacle_protocol, bullet_pathfinding_protocol

    noise = parse_noise(args.noise)
    physics = parse_physics(args.physics)
    # validates the map (and the route) before any physics starts
    world = load_world(args.map_path, args.success_prob, with_route=args.task == "pathfinding")
    world = world[0] if isinstance(world, tuple) else world
    common = {"map_path": args.map_path, "noise": noise, "success_prob": args.success_prob, "physics": physics}
    if args.task == "pathfinding":
        with progress_bar(args.repetitions, "bullet rollout", unit="route") as bar:
            rollout = bullet_pathfinding_protocol(args.repetitions, args.seed, progress=bar.update, **common)
    else:
        with progress_bar(args.steps, "bullet rollout", unit="primitive") as bar:
            rollout = bullet_obstacle_protocol(args.steps, args.seed, args.task == "obstacle-abnormal",
                                               episode_length=args.episode_length, progress=bar.update, **common)
    return rollout, world


def roll_block(block: tuple) -> object:
    """One block of a blocked stream (a worker's task): the protocol run for the block's steps or
    traversals from the block's own seeded random state."""
    sim, task, units, seed, options = block
    noise, map_path, success_prob, episode_length = (options[k] for k in ("noise", "map_path", "success_prob",
                                                                           "episode_length"))
    if sim == "bullet":
        from sim.bullet.rollout import bullet_obstacle_protocol, bullet_pathfinding_protocol

        common = {"map_path": map_path, "noise": noise, "success_prob": success_prob}
        if task == "pathfinding":
            return bullet_pathfinding_protocol(units, seed, **common)
        return bullet_obstacle_protocol(units, seed, task == "obstacle-abnormal", episode_length=episode_length,
                                        **common)
    from sim.maps import load_route
    from sim.rollout import obstacle_protocol, pathfinding_protocol

    world = load_world(map_path, success_prob)
    if task == "pathfinding":
        return pathfinding_protocol(units, seed, world, load_route(world.map, world.map.path))
    return obstacle_protocol(units, seed, task == "obstacle-abnormal", world, episode_length)


def _blocked(args):
    """A blocked stream: blocks of whole episodes (traversals), block i from SeedSequence([seed, i]),
    rolled out on ``--workers`` and merged in block order."""
    if args.sim == "bullet":
        parse_noise(args.noise)
    world = load_world(args.map_path, args.success_prob)  # a bad map is the user's before any worker starts
    pathfinding = args.task == "pathfinding"
    per_block = args.block_episodes or (BLOCK_REPETITIONS if pathfinding else BLOCK_EPISODES)
    total, unit = (args.repetitions, 1) if pathfinding else (args.steps, args.episode_length)
    options = {"noise": args.noise, "map_path": args.map_path, "success_prob": args.success_prob,
               "episode_length": args.episode_length}
    blocks = [(args.sim, args.task, units, block_seed(args.seed, i), options)
              for i, units in enumerate(block_sizes(total, per_block * unit))]
    parts: list = [None] * len(blocks)
    with progress_bar(total, f"{args.sim} rollout", unit="route" if pathfinding else "step") as bar:
        for index, part in map_tasks(roll_block, blocks, backend=args.backend,
                                     jobs=args.workers or (os.cpu_count() or 1 if args.backend == "ray" else 1),
                                     address=args.address, progress=bar.update, weight=lambda b: b[2],
                                     name=lambda b: f"block with seed {b[3]} ({b[2]} {'traversals' if pathfinding else 'steps'})"):
            parts[index] = part
    return merge_blocks(parts, per_block), world
