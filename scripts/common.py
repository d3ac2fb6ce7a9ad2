"""What several commands share: argument types, the world from ``--map``, progress bars."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from tqdm import tqdm

from learning.errors import UserInputError


def positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {value}")
    return value


def probability(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number in [0, 1], got {text!r}") from None
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a number in [0, 1], got {value}")
    return value


def output_path(text: str) -> Path:
    """An output file whose folder exists (checked before any work is done)."""
    path = Path(text)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise argparse.ArgumentTypeError(f"{text}: folder {folder} does not exist")
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{text}: is a folder, not a file")
    return path


def add_map_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--map", dest="map_path", metavar="PATH", default=None,
                        help="map file (default: the flat shipped with the package)")


def load_world(map_path: str | os.PathLike | None, success_prob: float = 0.9):
    from sim.maps import load_map
    from sim.world import GridWorld

    return GridWorld(load_map(map_path), success_prob)


def progress_bar(total: int, desc: str, unit: str = "step"):
    """A tqdm bar on stderr that stays out of the way when the run is short or not a terminal."""
    return tqdm(total=total, desc=desc, unit=unit, unit_scale=True, leave=False,
                disable=None, mininterval=0.5)


def require(condition: bool, message: str) -> None:
    if not condition:
        raise UserInputError(message)


def parse_noise(text: str):
    """``--noise``: a preset name of the bullet world's noise model; a bad name is the user's."""
    from sim.bullet.noise import noise_model

    try:
        return noise_model(text)
    except ValueError as exc:
        raise UserInputError(f"--noise: {exc}") from None


def add_physics_argument(parser: argparse.ArgumentParser) -> None:
    from sim.bullet.physics import DEFAULT_PHYSICS, PROFILES

    parser.add_argument("--physics", default=DEFAULT_PHYSICS, metavar="NAME",
                        help=f"bullet physics profile: {' or '.join(PROFILES)} (default {DEFAULT_PHYSICS}; "
                             "docs/bullet.md)")


def parse_physics(text: str):
    """``--physics``: a profile name of the bullet world; a bad name is the user's."""
    from sim.bullet.physics import physics_profile

    try:
        return physics_profile(text)
    except ValueError as exc:
        raise UserInputError(f"--physics: {exc}") from None
