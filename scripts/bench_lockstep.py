"""Issue 7's agreement target at full size: 10^4 lockstep primitives with ideal sensors on the
default map and on other valid maps (a hand-made corridor map and random maps).

    python scripts/bench_lockstep.py [--steps N] [--maps K] [--physics NAME]

Prints the state and observation agreement of each map and the time taken; target >= 99.9%
(issue 7), and 100.00% under the ``fast`` physics profile (issue 15).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from sim.bullet.physics import DEFAULT_PHYSICS, PROFILES
from sim.bullet.twin import BulletTwin
from sim.lockstep import report, run_lockstep
from sim.maps import load_map, parse_map, random_map_text
from sim.world import GridWorld

CORRIDORS = "##########\n#....#...#\n#.##.#.#.#\n#.#....#.#\n#...##...#\n##########\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=10_000)
    parser.add_argument("--maps", type=int, default=2, help="random maps besides the default and corridor maps")
    parser.add_argument("--noise", default="ideal")
    parser.add_argument("--physics", default=DEFAULT_PHYSICS, choices=sorted(PROFILES))
    args = parser.parse_args(argv)
    maps = [("default", load_map()), ("corridors", parse_map(CORRIDORS, "corridors"))]
    maps += [(f"random-{s}", parse_map(random_map_text(s, 16, 12), f"random-{s}")) for s in range(1, args.maps + 1)]
    worst = 1.0
    print(f"lockstep, {args.steps} primitives per map, noise {args.noise}, physics {args.physics}, "
          f"uniform random actions, load {os.getloadavg()[0]:.2f}")
    for i, (name, grid) in enumerate(maps):
        world = GridWorld(grid)
        twin = BulletTwin(grid, noise=args.noise, seed=i, physics=args.physics)
        t0 = time.perf_counter()
        try:
            run = run_lockstep(world, twin, args.steps, np.random.default_rng(i))
        finally:
            twin.close()
        rep = report(run, args.noise, name)
        dt = time.perf_counter() - t0
        agreements = [rep["state_agreement"], *rep["observation_agreement"].values()]
        worst = min(worst, *agreements)
        obs = "  ".join(f"{m} {v:.4%}" for m, v in rep["observation_agreement"].items())
        print(f"  {name:10s} {grid.n_free:3d} free cells: state {rep['state_agreement']:.4%}  {obs}  "
              f"({len(rep['disagreements'])} disagreements, {dt:.0f} s, {args.steps / dt:.0f} primitives/s)")
    print(f"worst agreement {worst:.4%}  target >= 99.9%: {'PASS' if worst >= 0.999 else 'FAIL'}")
    return 0 if worst >= 0.999 else 1


if __name__ == "__main__":
    raise SystemExit(main())
