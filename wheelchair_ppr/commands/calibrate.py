"""``wheelchair-ppr calibrate``: measure a sensor model (per state, the distribution of every
observation model's id under the bullet scan with some noise) and write a ``sensor-model`` file."""

from __future__ import annotations

import argparse

import numpy as np

from learning.fileio import announce
from wheelchair_ppr.commands.common import (
    add_map_argument,
    limited_int,
    load_world,
    non_negative_int,
    output_path,
    parse_noise,
    progress_bar,
)

NAME = "calibrate"
HELP = "measure the bullet scan's observation distribution per state and write a sensor-model file"
#: The arguments naming files the command reads and writes (the rule for outputs, in cli.py).
INPUTS = ("map_path",)
OUTPUTS = ("out",)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from sim.bullet.calibrate import DEFAULT_POSE_PRIMITIVES, DEFAULT_SAMPLES

    parser.add_argument("--noise", nargs="+", default=["realistic"], metavar="NOISE",
                        help="a preset (ideal, realistic) and/or KEY=VALUE parameters (default realistic)")
    parser.add_argument("--samples", type=limited_int("samples"), default=DEFAULT_SAMPLES,
                        help=f"K, scans per state (default {DEFAULT_SAMPLES})")
    parser.add_argument("--pose-primitives", type=limited_int("pose-primitives"), default=DEFAULT_POSE_PRIMITIVES,
                        help=f"primitives of the walk that measures the pose errors (default {DEFAULT_POSE_PRIMITIVES})")
    parser.add_argument("--seed", type=non_negative_int, default=0, help="seed of every random draw (default 0)")
    parser.add_argument("--out", type=output_path, required=True, metavar="SENSOR.json")
    add_map_argument(parser)


def run(args: argparse.Namespace) -> int:
    from sim.bullet.calibrate import calibrate
    from sim.world import OBSERVATION_MODELS

    noise = parse_noise(args.noise)
    world = load_world(args.map_path)  # a bad map fails before any physics starts
    with progress_bar(world.n_states, "calibrate", unit="state") as bar:
        model = calibrate(world.map, noise, args.samples, args.seed, args.pose_primitives, progress=bar.update)
    model.save(args.out, world)
    pe = model.meta["pose_errors"]
    announce(f"wrote {args.out}: {world.n_states} states x {args.samples} scans ({model.noise_name} noise), "
          f"{model.meta['cpu_seconds']['total']:.0f} s CPU")
    print(f"pose errors ({pe['poses']} poses): sd along {1000 * pe['sd']['along']:.1f} mm, "
          f"across {1000 * pe['sd']['cross']:.1f} mm, yaw {np.degrees(pe['sd']['yaw']):.2f} deg")
    for m in OBSERVATION_MODELS:
        se = model.standard_error(m)
        print(f"{m:>13}: reads the ideal id {100 * model.agreement(world, m):.2f}% of scans; "
              f"standard error of a state's frequencies: mean {se.mean():.4f}, max {se.max():.4f} "
              f"(bound sqrt(1/(4K)) = {np.sqrt(0.25 / args.samples):.4f})")
    return 0
