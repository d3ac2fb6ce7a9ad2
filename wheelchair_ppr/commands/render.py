"""``wheelchair-ppr render``: a picture of the PyBullet chair in the flat (no display needed)."""

from __future__ import annotations

import argparse
import io

import numpy as np

from learning.errors import UserInputError
from learning.fileio import announce, atomic_write_bytes
from wheelchair_ppr.commands.common import (
    add_map_argument,
    limited_int,
    non_negative_int,
    output_path,
)
from wheelchair_ppr.plotting import picture_format, pyplot

NAME = "render"
HELP = "save a PNG picture of the bullet wheelchair in the map"
#: The arguments naming files the command reads and writes (the rule for outputs, in cli.py).
INPUTS = ("map_path",)
OUTPUTS = ("out",)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=output_path, required=True, metavar="FILE", help="picture file to write (PNG; .svg, .pdf, .jpg ... by the name)")
    parser.add_argument("--state", type=int, nargs=3, metavar=("X", "Y", "K"),
                        help="cell and heading 0..7 (default: a random free state from --seed)")
    parser.add_argument("--seed", type=non_negative_int, default=0, help="seed of the random state (default 0)")
    parser.add_argument("--width", type=limited_int("width"), default=640)
    parser.add_argument("--height", type=limited_int("height"), default=480)
    add_map_argument(parser)


def picture_bytes(image: np.ndarray, kind: str = "png") -> bytes:
    """The camera image as a file of format ``kind`` (:func:`wheelchair_ppr.plotting.picture_format`)."""
    if kind in ("jpg", "jpeg") and image.ndim == 3 and image.shape[2] == 4:
        image = image[..., :3]  # JPEG has no alpha channel
    buffer = io.BytesIO()
    pyplot().imsave(buffer, image, format=kind)
    return buffer.getvalue()


def run(args: argparse.Namespace) -> int:
    from sim.bullet.render import render_chair
    from sim.bullet.twin import BulletTwin
    from sim.maps import load_map
    from sim.world import GridWorld

    grid_map = load_map(args.map_path)
    world = GridWorld(grid_map)
    if args.state is not None:
        x, y, k = args.state
        if grid_map.is_wall(x, y) or not 0 <= k < 8:
            raise UserInputError(f"--state {x} {y} {k}: not a free cell of {grid_map.path} with a heading 0..7")
    else:
        x, y, k = world.state_tuple(int(np.random.default_rng(args.seed).integers(world.n_states)))
    twin = BulletTwin(grid_map)
    try:
        twin.place(x, y, k)
        image = render_chair(twin, args.width, args.height)
    finally:
        twin.close()
    atomic_write_bytes(args.out, picture_bytes(image, picture_format(args.out)))
    announce(f"wrote {args.out}: the chair at state ({x}, {y}, {k}), {args.width} x {args.height}")
    return 0
