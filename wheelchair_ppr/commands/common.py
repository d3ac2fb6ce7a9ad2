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


def non_negative_int(text: str) -> int:
    """A seed or a count that may be 0."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {value}")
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


def parse_noise(text):
    """``--noise``: a preset name of the bullet world's noise model, and/or ``KEY=VALUE`` terms
    that change its parameters (``realistic dropout=0.1``, ``range_sigma=0.05``: from ideal);
    one string, or the list of an ``nargs="+"`` option. A bad name or value is the user's."""
    from sim.bullet.noise import noise_model

    terms = text.replace(",", " ").split() if isinstance(text, str) else [t for part in text for t in part.replace(",", " ").split()]
    if not terms:
        raise UserInputError("--noise: expected a preset name or KEY=VALUE terms")
    spec: dict = {}
    for i, term in enumerate(terms):
        if "=" not in term:
            if i != 0:
                raise UserInputError(f"--noise: the preset name ({term!r}) must come first, before KEY=VALUE terms")
            spec["preset"] = term
            continue
        key, _, value = term.partition("=")
        try:
            spec[key] = float(value)
        except ValueError:
            raise UserInputError(f"--noise: {key} must be a number, got {value!r}") from None
    try:
        if list(spec) == ["preset"]:
            return noise_model(spec["preset"])
        return noise_model(spec)
    except ValueError as exc:
        raise UserInputError(f"--noise: {exc}") from None
