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
    """An output file whose folder exists and is writable (checked before any work is done)."""
    path = Path(text)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        if _under_a_file(folder):
            raise argparse.ArgumentTypeError(f"{text}: {_under_a_file(folder)} is a file, not a folder")
        raise argparse.ArgumentTypeError(f"{text}: folder {folder} does not exist")
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{text}: is a folder, not a file")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise argparse.ArgumentTypeError(f"{text}: folder {folder} is not writable")
    return path


def output_folder(text: str) -> Path:
    """An output folder: an existing folder, or one that can be made (no file in the way)."""
    path = Path(text)
    if path.exists() and not path.is_dir():
        raise argparse.ArgumentTypeError(f"{text}: is a file, not a folder")
    blocker = _under_a_file(path)
    if blocker:
        raise argparse.ArgumentTypeError(f"{text}: {blocker} is a file, not a folder")
    existing = next((p for p in (path, *path.parents) if p.exists()), Path("."))
    if not os.access(existing, os.W_OK | os.X_OK):
        raise argparse.ArgumentTypeError(f"{text}: folder {existing} is not writable")
    return path


def _under_a_file(path: Path) -> Path | None:
    """The first of ``path``'s parents (or ``path`` itself) that is a file, if any."""
    for p in reversed((path, *path.parents)):
        if p.exists() and not p.is_dir():
            return p
    return None


def map_files(map_path: str | os.PathLike | None) -> list[Path]:
    """The files ``--map`` reads: the map and the route kept beside it."""
    from sim.maps import default_map_path, route_path_for

    path = default_map_path() if map_path is None else Path(map_path)
    return [path, route_path_for(path)]


def _same_file(a: Path, b: Path) -> bool:
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
        return a.resolve() == b.resolve()
    except (OSError, RuntimeError):  # a symlink loop, a path too long: compare the text
        return os.path.abspath(a) == os.path.abspath(b)


def check_paths(inputs: list[tuple[str, Path]], outputs: list[tuple[str, Path]]) -> None:
    """The one rule for outputs, applied before any work: an output is never one of the inputs,
    nor another output of the same run. ``inputs`` and ``outputs`` are (option, path) pairs."""
    for i, (name, out) in enumerate(outputs):
        for in_name, src in inputs:
            if _same_file(out, src):
                raise UserInputError(f"{name} {out}: is the input {in_name} ({src}); it would be "
                                     "overwritten, choose another output file")
        for other_name, other in outputs[:i]:
            if _same_file(out, other):
                raise UserInputError(f"{name} {out}: is also {other_name}; give each output its own file")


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
