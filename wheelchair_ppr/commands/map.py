"""``wheelchair-ppr map``: a picture of the map, its waypoints and route, and a trajectory."""

from __future__ import annotations

import argparse

from learning.episodes import read_episodes
from learning.errors import UserInputError
from learning.fileio import announce
from wheelchair_ppr.commands.common import add_map_argument, limited_int, output_path

NAME = "map"
HELP = "draw the map, its waypoints and route (and a trajectory from an episode file) as PNG"
#: The arguments naming files the command reads and writes (the rule for outputs, in cli.py).
INPUTS = ("map_path", "episodes")
OUTPUTS = ("out",)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=output_path, required=True, metavar="PNG")
    parser.add_argument("--episodes", metavar="FILE", help="draw the states visited in this rollout")
    parser.add_argument("--max-steps", type=limited_int("max-steps"), default=300,
                        help="draw at most this many steps of the trajectory (default 300)")
    add_map_argument(parser)


def run(args: argparse.Namespace) -> int:
    from sim.maps import load_map, load_route, missing_waypoints
    from wheelchair_ppr.plotting import draw_map, new_figure, save_figure

    grid = load_map(args.map_path)
    # a map without waypoints A..F has no route to draw; one with them must have a valid route
    route = None if missing_waypoints(grid) else load_route(grid, grid.path)
    trajectory = None
    title = f"{grid.path.split('/')[-1]}: {grid.n_free} free cells, {8 * grid.n_free} states"
    if args.episodes:
        data = read_episodes(args.episodes)
        states = data.meta.get("states")
        if not isinstance(states, list):
            raise UserInputError(f"{args.episodes}: the file records no visited states (meta.states); "
                                 "rollouts of more than 200000 steps leave them out")
        _check_states(args.episodes, states)
        trajectory = []
        for episode_states in states:
            # consecutive episodes of a stream share their boundary state
            start = 1 if trajectory and episode_states and trajectory[-1] == episode_states[0] else 0
            trajectory.extend(episode_states[start:])
        for x, y, _k in trajectory:
            if grid.is_wall(int(x), int(y)):
                raise UserInputError(f"{args.episodes}: a visited state ({x}, {y}) is a wall of {grid.path}; "
                                     "was the rollout made on another map (--map)?")
        trajectory = trajectory[: args.max_steps + 1]
        title += f"\n{args.episodes}: first {len(trajectory) - 1} steps"
    fig, ax = new_figure()
    draw_map(ax, grid, route, trajectory, title)
    save_figure(fig, args.out)
    announce(f"wrote {args.out}")
    return 0


def _check_states(path, states: list) -> None:
    """``meta.states``: per episode, a list of ``[x, y, heading]`` whole-number triples."""
    for i, episode_states in enumerate(states):
        if not isinstance(episode_states, list):
            raise UserInputError(f"{path}: meta.states[{i}] must be a list of [x, y, heading] states")
        for j, state in enumerate(episode_states):
            if not (isinstance(state, list) and len(state) == 3
                    and all(type(v) is int for v in state) and 0 <= state[2] < 8):
                raise UserInputError(f"{path}: meta.states[{i}][{j}] must be [x, y, heading] with whole "
                                     f"numbers and a heading 0..7, got {state!r}")
