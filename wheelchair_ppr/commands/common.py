"""What several commands share: argument types, the world from ``--map``, progress bars."""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
from pathlib import Path

from tqdm import tqdm

from learning.errors import UserInputError
from learning.fileio import write_target, written_in_place

#: The stated limits of the command line, checked when the arguments are parsed (the message
#: gives the limit); the README's "Limits" section lists them. Option name -> (smallest,
#: largest) accepted value, both included. The readers' own limits (file size, nesting depth,
#: map size) live with the readers and are listed here too, in :data:`READER_LIMITS`.
LIMITS: dict[str, tuple[float, float]] = {
    "seed": (0, 2**63 - 1),  # any non-negative 64-bit seed
    "steps": (1, 10_000_000),  # a rollout's, a test stream's or a lockstep run's primitives
    "repetitions": (1, 100_000),  # route traversals of a pathfinding rollout
    "trials": (1, 10_000),  # test trajectories of evaluate, trials per size of reproduce
    "episode-length": (1, 10_000_000),
    "max-steps": (0, 10_000_000),  # map: steps of the trajectory drawn
    "max-length": (1, 64),  # PPR: longest history and test
    "states": (1, 100),  # FSC controller states (the eta table is K x |A| x |O| x K)
    "restarts": (1, 1_000),
    "max-iter": (1, 1_000_000),
    "tol": (0.0, 1e6),
    "smoothing": (0.0, 1e6),
    "width": (1, 4096),  # render: image pixels (PyBullet's software renderer)
    "height": (1, 4096),
    "jobs": (1, 256),
    "workers": (1, 256),  # rollout: processes or Ray CPUs of a blocked stream
    "block-episodes": (1, 10_000_000),
    "runs": (1, 100_000),  # drive: pathfinding runs per segment
    "seeds": (1, 100_000),  # assist: runs, one seed each
    "samples": (1, 100_000),  # calibrate: scans per state
    "pose-primitives": (1, 1_000_000),  # calibrate: the walk that measures the pose errors
    "cell-size": (1.0, 10.0),  # validate: metres per cell (the chair turns in a cell of 1 m)
}
#: The noise presets of the bullet world (sim.bullet.noise.PRESETS; a test keeps them equal).
NOISE_PRESETS = ("ideal", "realistic")


def reader_limits() -> dict[str, int]:
    """The readers' limits, checked before a file is parsed."""
    from learning.fileio import MAX_DEPTH, MAX_FILE_BYTES
    from sim.maps import MAX_MAP_BYTES, MAX_MAP_SIDE

    return {"file bytes": MAX_FILE_BYTES, "nesting depth": MAX_DEPTH, "map side": MAX_MAP_SIDE,
            "map bytes": MAX_MAP_BYTES}


def limited_int(name: str, option: str | None = None):
    """An argument type: a whole number within ``LIMITS[name]``, for the option ``--option``
    (default ``--name``; the option the message names where two share one limit)."""
    low, high = LIMITS[name]
    option = name if option is None else option

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(
                f"expected a whole number from {low} to {high:,} (the limit of --{option}), got {value}"
            )
        return value

    parse.__name__ = name
    return parse


def limited_float(name: str):
    """An argument type: a finite number within ``LIMITS[name]``."""
    low, high = LIMITS[name]

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        if not (math.isfinite(value) and low <= value <= high):
            raise argparse.ArgumentTypeError(
                f"expected a finite number from {low:g} to {high:g} (the limit of --{name}), got {text}"
            )
        return value

    parse.__name__ = name
    return parse


def positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {value}")
    return value


def non_negative_int(text: str) -> int:
    """A seed: a whole number from 0 to 2**63 - 1."""
    return limited_int("seed")(text)


def probability(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number in [0, 1], got {text!r}") from None
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a number in [0, 1], got {text}")
    return value


#: The most bytes a file's name may have (POSIX file systems: 255).
NAME_MAX_BYTES = 255


def output_path(text: str) -> Path:
    """An output file whose folder exists and is writable (checked before any work is done)."""
    if not text:
        raise argparse.ArgumentTypeError("an empty file name")
    if text.endswith(("/", os.sep)):  # Path would drop the slash and write a file of that name
        raise argparse.ArgumentTypeError(f"{text}: names a folder (it ends in /); give a file name")
    try:
        return _checked_output(text, Path(text))
    except OSError as exc:  # a folder that cannot be searched, a path the system refuses
        raise argparse.ArgumentTypeError(f"{text}: {exc.strerror or exc}") from None


def _checked_output(text: str, path: Path) -> Path:
    if written_in_place(path):  # stdout, a device or a FIFO: written through, its folder not touched
        if not os.access(path, os.W_OK):
            raise argparse.ArgumentTypeError(f"{text}: is not writable")
        return path
    if len(path.name.encode("utf-8", "surrogateescape")) > NAME_MAX_BYTES:
        raise argparse.ArgumentTypeError(f"{text}: the file name has more than {NAME_MAX_BYTES} bytes")
    if path.is_symlink():
        try:
            path.resolve(strict=True)
        except FileNotFoundError:
            pass  # a dangling link: its target is made, as the shell's > makes it
        except (RuntimeError, OSError):  # the link leads back to itself: no file to write
            raise argparse.ArgumentTypeError(f"{text}: is a link that loops back to itself") from None
    # for a link, the folder its target is written in (/dev/stdout > file.json: the file's, not /dev)
    where = write_target(path)
    folder = where.parent if str(where.parent) else Path(".")
    if not folder.is_dir():
        if where is not path:
            raise argparse.ArgumentTypeError(f"{text}: links to {where}, whose folder does not exist")
        if _under_a_file(folder):
            raise argparse.ArgumentTypeError(f"{text}: {_under_a_file(folder)} is a file, not a folder")
        raise argparse.ArgumentTypeError(f"{text}: folder {folder} does not exist")
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{text}: is a folder, not a file")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise argparse.ArgumentTypeError(f"{text}: folder {folder} is not writable")
    if where.is_file() and not os.access(where, os.W_OK):
        # the rename would replace it all the same; the shell's > refuses a read-only file, so do we
        raise argparse.ArgumentTypeError(f"{text}: the file is read-only; make it writable or choose another name")
    problem = _cannot_create_in(folder)
    if problem:
        raise argparse.ArgumentTypeError(f"{text}: cannot write in folder {folder} ({problem})")
    return path


def _cannot_create_in(folder: Path) -> str | None:
    """Why a file cannot be made in ``folder`` (None if it can), found by making one and removing
    it, as the atomic writer will: the permission bits do not tell a read-only file system, a
    folder such as /proc, or a link's target folder, and a run should not end on that."""
    try:
        fd, name = tempfile.mkstemp(prefix=".wheelchair-ppr-", suffix=".probe", dir=folder)
    except OSError as exc:
        return exc.strerror or str(exc)
    os.close(fd)
    os.unlink(name)
    return None


def input_folder(text: str) -> Path:
    """A folder to read: named (an empty name would be the current folder, which nobody typed)."""
    if not text:
        raise argparse.ArgumentTypeError("an empty folder name")
    return Path(text)


def output_folder(text: str) -> Path:
    """An output folder: an existing folder, or one that can be made (no file in the way)."""
    if not text:  # Path("") is the current folder: its files would be written over
        raise argparse.ArgumentTypeError("an empty folder name")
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
    return [path, route_path_for(path)] if path.name else [path]  # "" or "/": no file, no route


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


def load_world(map_path: str | os.PathLike | None, success_prob: float = 0.9, with_route: bool = False):
    """The grid world of ``--map``; with ``with_route``, ``(world, route)``, the waypoints and the
    route checked before the world is built (a big map without waypoints fails at once)."""
    from sim.maps import load_map, load_route
    from sim.world import GridWorld

    grid = load_map(map_path)
    route = load_route(grid, grid.path) if with_route else None
    world = GridWorld(grid, success_prob)
    return (world, route) if with_route else world


def progress_bar(total: int | None, desc: str, unit: str = "step"):
    """A tqdm bar on stderr that stays out of the way when the run is short or not a terminal
    (``total`` None: a count of stages and the time, no end known)."""
    return tqdm(total=total, desc=desc, unit=unit, unit_scale=True, leave=False,
                disable=True if sys.stderr is None else None, mininterval=0.5,  # None: started with 2>&-
                bar_format=None if total is not None else "{desc} [{elapsed}]")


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
        if not key:
            raise UserInputError(f"--noise: {term!r} names no parameter (KEY=VALUE, e.g. dropout=0.1)")
        if key in spec:
            raise UserInputError(f"--noise: {key} is given twice")
        try:
            spec[key] = float(value)
        except ValueError:
            raise UserInputError(f"--noise: {key} must be a number, got {value!r}") from None
    try:
        if list(spec) == ["preset"]:
            return noise_model(spec["preset"])
        return noise_model(spec)
    except ValueError as exc:  # the API's wording names a dict, which the command line spells KEY=VALUE
        raise UserInputError(f"--noise: {str(exc).replace(' or pass a dict', ', then KEY=VALUE terms if any')}") from None


def add_physics_argument(parser: argparse.ArgumentParser) -> None:
    """``--physics NAME``: the bullet physics profile (docs/bullet.md), a choice checked at parse time."""
    from sim.bullet.physics import DEFAULT_PHYSICS, PROFILES

    parser.add_argument("--physics", choices=tuple(PROFILES), default=DEFAULT_PHYSICS,
                        help=f"bullet physics profile (default {DEFAULT_PHYSICS}; docs/bullet.md)")


def parse_physics(name: str):
    """The profile of a ``--physics`` name (already one of the choices)."""
    from sim.bullet.physics import physics_profile

    return physics_profile(name)


def refuse_options(args: argparse.Namespace, dests: list[str] | tuple[str, ...], why: str) -> None:
    """Refuse an option the user typed that this run would ignore (``args._given``, filled by
    the command line; a caller building ``args`` itself is never refused): one line naming it and
    ``why``."""
    given = getattr(args, "_given", set())
    for dest in dests:
        if dest in given:
            option = next((a.option_strings[-1] for a in args._parser._actions if a.dest == dest), f"--{dest}")
            raise UserInputError(f"{option} {why}")
