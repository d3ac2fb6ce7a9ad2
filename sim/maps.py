"""Map files (docs/spec.md section 1) and the preferred route kept with a map.

A map file is plain text, one line per row, the first line the north-most row: ``#`` a wall,
``.`` a free cell, ``A``..``Z`` a free cell that is a named waypoint. Cells are ``(x, y)`` with
``x`` the column from the west and ``y`` the row from the south.
"""

from __future__ import annotations

import json
import os
from collections import deque
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from learning.errors import UserInputError
from learning.fileio import read_json
from sim.core import HEADING_STEPS

ROUTE_FORMAT = "ppr-route"
ROUTE_WAYPOINTS = "ABCDEF"
#: The widest and tallest map read (cells), and the largest map file (bytes).
MAX_MAP_SIDE = 1000
MAX_MAP_BYTES = (MAX_MAP_SIDE + 2) * MAX_MAP_SIDE


class MapError(UserInputError):
    """A map or route file is malformed; the message names the file, line and column."""


def default_map_path() -> Path:
    return Path(__file__).resolve().parent / "data" / "default_map.txt"


@dataclass(frozen=True)
class GridMap:
    """A parsed map: ``walls[y, x]`` is True for a wall; waypoints by letter."""

    walls: np.ndarray
    waypoints: dict[str, tuple[int, int]]
    path: str

    @property
    def width(self) -> int:
        return int(self.walls.shape[1])

    @property
    def height(self) -> int:
        return int(self.walls.shape[0])

    def is_wall(self, x: int, y: int) -> bool:
        """Outside the map counts as wall (the border is walls anyway)."""
        if not (0 <= x < self.width and 0 <= y < self.height):
            return True
        return bool(self.walls[y, x])

    def free_cells(self) -> list[tuple[int, int]]:
        """Free cells in row-major order from the south-west: the order of state indices."""
        ys, xs = np.nonzero(~self.walls)
        return [(int(x), int(y)) for y, x in zip(ys, xs)]

    @property
    def n_free(self) -> int:
        return int((~self.walls).sum())

    def forward_blocked(self, x: int, y: int, heading: int) -> bool:
        """Forward has no effect: the target is a wall or, diagonally, a cut corner is a wall."""
        dx, dy = HEADING_STEPS[heading]
        if self.is_wall(x + dx, y + dy):
            return True
        return bool(dx and dy and (self.is_wall(x + dx, y) or self.is_wall(x, y + dy)))


def parse_map(text: str, path: str = "<map>", required_waypoints: str = "") -> GridMap:
    """Parse map text; errors name ``path:line:column``."""
    lines = text.splitlines()
    while lines and not lines[-1].strip():
        lines.pop()
    if not lines:
        raise MapError(f"{path}: the map is empty")
    if text.lstrip().startswith(("{", "[")):
        raise MapError(f"{path}:1:1: this is JSON, not a map (a map is rows of '#' walls, '.' free cells "
                       "and waypoint letters; docs/grid-world.md)")
    width = len(lines[0])
    if width < 3 or len(lines) < 3:
        raise MapError(f"{path}:1:1: a map needs at least 3 rows and 3 columns")
    height = len(lines)
    if width > MAX_MAP_SIDE or height > MAX_MAP_SIDE:
        raise MapError(f"{path}: the map is {width} x {height} cells, more than the limit of "
                       f"{MAX_MAP_SIDE} x {MAX_MAP_SIDE}")
    walls = np.zeros((height, width), dtype=bool)
    waypoints: dict[str, tuple[int, int]] = {}
    for i, line in enumerate(lines):
        lineno = i + 1
        if len(line) != width:
            raise MapError(
                f"{path}:{lineno}:{min(len(line), width) + 1}: the map is not rectangular "
                f"(line {lineno} has {len(line)} columns, line 1 has {width})"
            )
        y = height - 1 - i
        for x, char in enumerate(line):
            col = x + 1
            if char == "#":
                walls[y, x] = True
            elif char == ".":
                pass
            elif "A" <= char <= "Z":
                if char in waypoints:
                    px, py = waypoints[char]
                    raise MapError(
                        f"{path}:{lineno}:{col}: waypoint {char} appears twice "
                        f"(first at line {height - py}, column {px + 1})"
                    )
                waypoints[char] = (x, y)
            else:
                raise MapError(f"{path}:{lineno}:{col}: unknown character {char!r} (use # . or A-Z)")
            on_border = i in (0, height - 1) or x in (0, width - 1)
            if on_border and char != "#":
                raise MapError(f"{path}:{lineno}:{col}: the map is not enclosed by walls ({char!r} on the border)")
    if not (~walls).any():
        raise MapError(f"{path}: the map has no free cell")
    missing = [w for w in required_waypoints if w not in waypoints]
    if missing:
        raise MapError(f"{path}: missing waypoint{'s' if len(missing) > 1 else ''} {', '.join(missing)}")
    return GridMap(walls=walls, waypoints=waypoints, path=path)


def load_map(path: str | os.PathLike | None = None, required_waypoints: str = "") -> GridMap:
    """Load a map file; ``None`` is the default map shipped with the package."""
    path = default_map_path() if path is None else Path(path)
    try:
        with open(path, "rb") as handle:  # at most one byte past the limit: a device (/dev/zero) has no size
            data = handle.read(MAX_MAP_BYTES + 1)
        if len(data) > MAX_MAP_BYTES:
            has = f"{path.stat().st_size:,} bytes, more" if path.is_file() else "more bytes"
            raise MapError(f"{path}: the map file has {has} than the limit of "
                           f"{MAX_MAP_BYTES:,} (a {MAX_MAP_SIDE} x {MAX_MAP_SIDE} map)")
        text = data.decode("utf-8")
    except FileNotFoundError:
        raise MapError(f"{path}: no such map file") from None
    except IsADirectoryError:
        raise MapError(f"{path}: is a folder, not a map file") from None
    except UnicodeDecodeError:
        raise MapError(f"{path}: not a text file") from None
    except OSError as exc:
        raise MapError(f"{path}: cannot read the map file ({exc.strerror or exc})") from None
    return parse_map(text, str(path), required_waypoints)


# --------------------------------------------------------------------------- routes


@dataclass(frozen=True)
class Route:
    """The teacher's preferred route: one chain of cells per segment, and the start heading at A."""

    segments: list[tuple[str, str, list[tuple[int, int]]]]
    start_heading: int

    def names(self) -> list[str]:
        return [f"{a}-{b}" for a, b, _ in self.segments]


def route_path_for(map_path: str | os.PathLike) -> Path:
    """Where a map's route lives: ``name.route.json`` beside ``name.txt``."""
    p = Path(map_path)
    return p.with_name(p.stem + ".route.json")


def forward_neighbours(grid: GridMap, x: int, y: int) -> list[tuple[int, int]]:
    """Cells one forward move away from (x, y), whatever the heading (diagonal rule included)."""
    out = []
    for k, (dx, dy) in enumerate(HEADING_STEPS):
        if not grid.forward_blocked(x, y, k):
            out.append((x + int(dx), y + int(dy)))
    return out


def shortest_chain(grid: GridMap, start: tuple[int, int], goal: tuple[int, int]) -> list[tuple[int, int]]:
    """A shortest chain of forward moves from ``start`` to ``goal`` (breadth-first search)."""
    previous: dict[tuple[int, int], tuple[int, int] | None] = {start: None}
    queue = deque([start])
    while queue:
        cell = queue.popleft()
        if cell == goal:
            break
        for nxt in forward_neighbours(grid, *cell):
            if nxt not in previous:
                previous[nxt] = cell
                queue.append(nxt)
    if goal not in previous:
        raise MapError(f"{grid.path}: waypoint cell {goal} cannot be reached from {start}")
    chain = [goal]
    while chain[-1] != start:
        chain.append(previous[chain[-1]])  # type: ignore[arg-type]
    return chain[::-1]


def check_route(grid: GridMap, route: Route, where: str) -> None:
    for a, b, cells in route.segments:
        name = f"{a}-{b}"
        if cells[0] != grid.waypoints[a] or cells[-1] != grid.waypoints[b]:
            raise MapError(f"{where}: segment {name} must run from waypoint {a} to waypoint {b}")
        if len(set(cells)) != len(cells):
            raise MapError(f"{where}: segment {name} visits a cell twice")
        for i, (c0, c1) in enumerate(zip(cells, cells[1:])):
            if grid.is_wall(*c1) or c1 not in forward_neighbours(grid, *c0):
                raise MapError(
                    f"{where}: segment {name}, cell {i + 1} {list(c1)} is not one forward move from {list(c0)}"
                )


def missing_waypoints(grid: GridMap) -> list[str]:
    """The route's waypoints A..F the map does not mark: a map lacking any has no route."""
    return [w for w in ROUTE_WAYPOINTS if w not in grid.waypoints]


def load_route(grid: GridMap, map_path: str | os.PathLike | None = None) -> Route:
    """The route kept with the map, or, for a map without a route file, shortest chains
    between consecutive waypoints A..F (documented in docs/grid-world.md)."""
    missing = missing_waypoints(grid)
    if missing:
        raise MapError(f"{grid.path}: pathfinding needs waypoints A..F; missing {', '.join(missing)}")
    path = route_path_for(map_path if map_path is not None else default_map_path())
    if not path.exists():
        segments = [
            (a, b, shortest_chain(grid, grid.waypoints[a], grid.waypoints[b]))
            for a, b in zip(ROUTE_WAYPOINTS, ROUTE_WAYPOINTS[1:])
        ]
        return Route(segments, start_heading=0)
    try:
        obj = read_json(path, (ROUTE_FORMAT,))
    except UserInputError as exc:
        raise MapError(str(exc)) from None
    if not isinstance(obj, dict) or obj.get("format") != ROUTE_FORMAT or type(obj.get("version")) is not int \
            or obj.get("version") != 1:
        raise MapError(f"{path}: expected format {ROUTE_FORMAT!r} version 1")
    heading = obj.get("start_heading", 0)
    if type(heading) is not int or not 0 <= heading < 8:
        raise MapError(f"{path}: start_heading must be an integer 0..7")
    raw = obj.get("segments")
    if not isinstance(raw, list) or len(raw) != len(ROUTE_WAYPOINTS) - 1:
        raise MapError(f"{path}: \"segments\" must list the 5 segments A-B .. E-F")
    segments = []
    for i, seg in enumerate(raw):
        a, b = ROUTE_WAYPOINTS[i], ROUTE_WAYPOINTS[i + 1]
        cells = seg.get("cells") if isinstance(seg, dict) else None
        if not isinstance(cells, list) or len(cells) < 2 or not all(
            isinstance(c, list) and len(c) == 2 and all(type(v) is int for v in c) for c in cells
        ):
            raise MapError(f"{path}: segment {a}-{b} needs \"cells\", a list of [x, y] pairs")
        for key, want in (("from", a), ("to", b)):
            if key in seg and seg[key] != want:
                raise MapError(f"{path}: segment {i + 1} has \"{key}\": {json.dumps(seg[key])}; the segments are "
                               f"A-B, B-C, C-D, D-E, E-F in that order, so it must be {want!r}")
        segments.append((a, b, [(int(c[0]), int(c[1])) for c in cells]))
    route = Route(segments, start_heading=heading)
    check_route(grid, route, str(path))
    return route


def random_map_text(seed: int, width: int = 12, height: int = 10, density: float = 0.22) -> str:
    """A random enclosed map (walls with probability ``density``), for checks that must hold on
    any valid map, not only the default one."""
    rng = np.random.default_rng(seed)
    walls = rng.random((height, width)) < density
    walls[0, :] = walls[-1, :] = walls[:, 0] = walls[:, -1] = True
    if walls.all():
        walls[1, 1] = False
    return "\n".join("".join("#" if w else "." for w in row) for row in walls) + "\n"
