"""How a drive went, and how close two drives are (``drive --summary``, ``compare-drives``).

Everything is computed from a drive's ``ppr-episodes`` file: the episodes, ``meta.states`` (the
visited ``[x, y, heading]``, one more per episode than steps) and ``meta.segments`` /
``meta.reached`` for pathfinding, with the world of ``meta.map``.

Definitions (docs/driving.md):

- a *bump* is a ``forward`` chosen where forward is blocked (the bullet chair refuses it; the grid
  leaves the chair where it is), counted whatever the actuator draw;
- an *approach* is a ``forward`` chosen at observation ``near`` (the chair drives up to the
  obstacle);
- the *run length between turns* is the mean length of the maximal runs of ``forward`` actions
  of the stream (a reset point does not end a run: the world goes on);
- the *total variation* of action frequencies is 1/2 sum_a |f_A(a | o) - f_B(a | o)| per
  observation, averaged over observations weighted by how often the two drives saw each;
  occupancy is the distribution of the steps over cells.
"""

from __future__ import annotations

import numpy as np

from learning.episodes import EpisodeSet
from learning.errors import UserInputError
from sim.core import N_HEADINGS, Action
from sim.maps import Route
from sim.world import GridWorld

NEAR = 1


def _states(data: EpisodeSet, world: GridWorld, where: str) -> list[np.ndarray]:
    raw = data.meta.get("states")
    if not isinstance(raw, list) or len(raw) != len(data.episodes):
        raise UserInputError(f"{where}: needs meta.states, the visited states per episode (written by drive)")
    out = []
    for i, (episode, states) in enumerate(zip(data.episodes, raw)):
        if not isinstance(states, list) or len(states) != len(episode) + 1:
            raise UserInputError(f"{where}: meta.states[{i}] must list {len(episode) + 1} [x, y, heading] states")
        try:
            out.append(np.array([world.state_index(*s) for s in states], dtype=np.int64))
        except (TypeError, ValueError):
            raise UserInputError(f"{where}: meta.states[{i}] holds a state that is not a free cell of "
                                 f"{world.map.path} with a heading 0..7") from None
    return out


def obstacle_stats(data: EpisodeSet, world: GridWorld, where: str = "drive") -> dict:
    """Counts of one obstacle drive: actions per observation, steps per cell, bumps, approaches,
    forward runs."""
    states = _states(data, world, where)
    steps = np.concatenate([e for e in data.episodes] or [np.zeros((0, 2), np.int64)])
    visited = np.concatenate([st[:-1] for st in states] or [np.zeros(0, np.int64)])
    counts = np.zeros((data.n_observations, data.n_actions))
    np.add.at(counts, (steps[:, 0], steps[:, 1]), 1.0)
    occupancy = np.bincount(visited // N_HEADINGS, minlength=len(world.cells)).astype(float)
    forward = steps[:, 1] == Action.FORWARD
    bumps = int(np.sum(forward & world.blocked[visited]))
    approaches = int(np.sum(forward & (steps[:, 0] == NEAR)))
    edges = np.diff(np.concatenate([[0], forward.astype(np.int8), [0]]))
    runs = np.nonzero(edges == -1)[0] - np.nonzero(edges == 1)[0]
    n = len(steps)
    return {
        "steps": int(n),
        "action_counts": counts.tolist(),
        "occupancy": occupancy.tolist(),
        "bumps": bumps,
        "bumps_per_100": 100.0 * bumps / n if n else 0.0,
        "approaches_per_100": 100.0 * approaches / n if n else 0.0,
        "turns_per_100": 100.0 * float(np.sum(~forward)) / n if n else 0.0,
        "mean_run_length": float(runs.mean()) if len(runs) else 0.0,
    }


def pathfinding_stats(data: EpisodeSet, world: GridWorld, route: Route, where: str = "drive") -> dict:
    """Per segment: runs, reach rate, median steps to the goal over the runs that reached it, and
    the fraction of steps spent on the route's cells of the segment (the teacher's cells)."""
    states = _states(data, world, where)
    names = data.meta.get("segments")
    reached = data.meta.get("reached")
    if not isinstance(names, list) or len(names) != len(data.episodes):
        raise UserInputError(f"{where}: needs meta.segments naming each run's segment")
    if not isinstance(reached, list) or len(reached) != len(data.episodes):
        raise UserInputError(f"{where}: needs meta.reached, one true/false per run")
    chains = {f"{a}-{b}": {world.cell_index[c] for c in cells} for a, b, cells in route.segments}
    out = {}
    for name in dict.fromkeys(names):
        if name not in chains:
            raise UserInputError(f"{where}: segment {name!r} is not a segment of the route of {world.map.path}")
        idx = [i for i, n in enumerate(names) if n == name]
        hit = [bool(reached[i]) for i in idx]
        lengths = [len(data.episodes[i]) for i in idx if reached[i]]
        cells = np.concatenate([states[i][:-1] // N_HEADINGS for i in idx])
        on_route = np.isin(cells, list(chains[name])).mean() if len(cells) else 1.0
        out[name] = {"runs": len(idx), "reach_rate": float(np.mean(hit)),
                     "median_steps_to_goal": float(np.median(lengths)) if lengths else None,
                     "on_route_fraction": float(on_route), "steps": int(len(cells))}
    return out


def total_variation(p: np.ndarray, q: np.ndarray) -> float:
    p, q = np.asarray(p, dtype=float), np.asarray(q, dtype=float)
    p = p / p.sum() if p.sum() > 0 else p
    q = q / q.sum() if q.sum() > 0 else q
    return min(0.5 * float(np.abs(p - q).sum()), 1.0)  # rounding must not put it above 1


def compare_obstacle(a: dict, b: dict) -> dict:
    """Total variation between two obstacle drives' action frequencies per observation (and
    their weighted mean) and between their occupancy distributions."""
    ca, cb = np.array(a["action_counts"]), np.array(b["action_counts"])
    na, nb = ca.sum(axis=1), cb.sum(axis=1)
    per_obs = [total_variation(ca[o], cb[o]) if na[o] > 0 and nb[o] > 0 else None for o in range(len(ca))]
    weight = na / max(na.sum(), 1) + nb / max(nb.sum(), 1)
    both = np.array([v is not None for v in per_obs])
    mean = float(np.sum(weight[both] * np.array([v for v in per_obs if v is not None])) / weight[both].sum()) \
        if both.any() else None
    return {"action_tv_per_observation": per_obs, "action_tv": mean,
            "occupancy_tv": total_variation(a["occupancy"], b["occupancy"])}
