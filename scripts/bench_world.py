"""A big map ready to use: parse + GridWorld tables, and a short rollout on it, one core.

Target (issue 12): a 500 x 500 map ready in under 2 s (it took 106 s for a 200-step rollout when
the world was built cell by cell in Python). The baseline, measured in the same run, is that
cell-by-cell build (``GridMap.forward_blocked`` and a dict lookup per state), timed on the first
``--baseline-states`` states and scaled linearly to the whole map (it is one loop over states).

    python scripts/bench_world.py [--side 500] [--steps 200] [--baseline-states 100000]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from sim.core import HEADING_STEPS
from sim.maps import parse_map, random_map_text
from sim.rollout import obstacle_protocol
from sim.world import GridWorld


def cell_by_cell(world: GridWorld, n: int) -> None:
    """The old build's per-state loop (blocked flags and forward targets) over ``n`` states."""
    grid, index = world.map, world.cell_index
    for s in range(n):
        x, y, k = world.state_tuple(s)
        if not grid.forward_blocked(x, y, k):
            dx, dy = HEADING_STEPS[k]
            index[(x + int(dx), y + int(dy))]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--side", type=int, default=500)
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--baseline-states", type=int, default=100_000)
    args = parser.parse_args()
    text = random_map_text(0, args.side, args.side, density=0.15)
    t0 = time.perf_counter()
    grid = parse_map(text, "<bench>")
    t1 = time.perf_counter()
    world = GridWorld(grid)
    t2 = time.perf_counter()
    rollout = obstacle_protocol(args.steps, 0, world=world)
    t3 = time.perf_counter()
    n = min(args.baseline_states, world.n_states)
    world.cell_index  # noqa: B018  (built outside the timing, as the old __init__ did)
    t4 = time.perf_counter()
    cell_by_cell(world, n)
    baseline = (time.perf_counter() - t4) * world.n_states / n
    assert rollout.data.n_steps == args.steps and np.all(world.next_state >= 0)
    print(f"{args.side} x {args.side} map, {world.n_states:,} states")
    print(f"  parse {t1 - t0:.2f} s, tables {t2 - t1:.2f} s, ready {t2 - t0:.2f} s; "
          f"{args.steps}-step rollout {t3 - t2:.2f} s")
    print(f"  cell-by-cell build (baseline, {n:,} states timed, scaled): {baseline:.1f} s; "
          f"speed-up {baseline / (t2 - t1):.0f}x")


if __name__ == "__main__":
    main()
