"""Bullet world throughput by physics profile, one core, then the vector env and the robustness
walk (docs/bullet.md, "Physics profiles" and "Speed").

1. Every setting of the ``fast`` profile alone on top of ``accurate``, ``fast`` without each of
   them, and ``fast`` itself: the same random primitives from the same seed for every row, timed
   in CPU seconds of this process (the best of ``--rounds`` interleaved rounds: the machine is
   shared), as primitives per second and as a ratio to ``accurate`` in the same run; each row
   also says whether its discrete states after every primitive are the ``accurate`` row's.
   Target: ``fast`` >= 4x ``accurate``.
   Rows marked "not kept" are candidates measured and left out; "bound" is the walls taken out of
   collision altogether, a bound on what any simpler wall shape could save.
2. ``gymnasium.vector.AsyncVectorEnv`` over ``WheelchairBullet-v0`` with 1 and 2 environments
   (wall clock, with the load average beside it). Target: 2 environments >= 1.7x one.
3. The 10^4-primitive random-walk robustness check under ``--physics`` (the default profile).

    python scripts/bench_bullet.py [--speed-primitives M] [--primitives N] [--physics NAME]
"""

from __future__ import annotations

import argparse
import math
import multiprocessing
import os
import sys
import time
from dataclasses import replace

import numpy as np
import pybullet as pb

from sim.bullet.physics import PROFILES, physics_profile
from sim.bullet.primitives import StopTolerance
from sim.bullet.robustness import TILT_LIMIT, random_walk
from sim.bullet.twin import BulletTwin
from sim.rollout import obstacle_protocol
from sim.world import GridWorld


def load() -> str:
    return f"load {os.getloadavg()[0]:.2f}" if hasattr(os, "getloadavg") else "load n/a"


def grid_steps_per_second(steps: int) -> float:
    world = GridWorld()
    best = math.inf
    for _ in range(3):
        t0 = time.perf_counter()
        obstacle_protocol(steps, 0, world=world)
        best = min(best, time.perf_counter() - t0)
    return steps / best


#: fast's settings in groups, each measured alone on accurate and left out of fast
GROUPS = {
    "physics step 1/60 s": ("time_step",),
    "merged fixed links": ("merge_fixed_links",),
    "touching contacts only": ("contact_processing_threshold",),
    "early stop": ("stop_distance", "stop_heading", "stop_speed", "settle_periods"),
}


def walls_out_of_collision(twin: BulletTwin) -> None:
    """The walls collide with nothing (the scanner's rays still see them): a bound on what any
    simpler wall shape could save."""
    cid, walls = twin.world.client, twin.world.walls
    for link in range(-1, pb.getNumJoints(walls, physicsClientId=cid)):
        pb.setCollisionFilterGroupMask(walls, link, 2, 0, physicsClientId=cid)


def chair_may_sleep(twin: BulletTwin) -> None:
    cid = twin.world.client
    pb.changeDynamics(twin.chair.body, -1, activationState=pb.ACTIVATION_STATE_ENABLE_SLEEPING, physicsClientId=cid)


def candidates() -> list[tuple[str, object, object]]:
    """(label, profile, set-up): accurate, each of fast's settings alone on it, fast without each,
    fast, and the candidates measured but not kept."""
    acc, fast = PROFILES["accurate"], PROFILES["fast"]
    rows = [("accurate", acc, None), ("+ physics step 1/120 s", replace(acc, time_step=1 / 120), None)]
    rows += [(f"+ {name}", replace(acc, **{k: getattr(fast, k) for k in keys}), None) for name, keys in GROUPS.items()]
    rows += [(f"fast - {name}", replace(fast, **{k: getattr(acc, k) for k in keys}), None)
             for name, keys in GROUPS.items()]
    rows.append(("fast", fast, None))
    rows += [("not kept: + solver 5 iterations", replace(acc, solver_iterations=5), None),
             ("not kept: fast, solver 5 iterations", replace(fast, solver_iterations=5), None),
             ("not kept: fast, pyramid friction", replace(fast, cone_friction=False), None),
             ("bound: fast, walls out of collision", fast, walls_out_of_collision),
             ("not kept: fast, sleeping chair", fast, chair_may_sleep)]
    return rows


def profile_table(primitives: int, rounds: int, seed: int, noise: str) -> None:
    rows = candidates()
    best = {label: math.inf for label, _, _ in rows}
    reports = {}
    for _ in range(rounds):  # interleaved, so a busy spell on the machine hits every row alike
        for label, profile, setup in rows:
            twin = BulletTwin(noise=noise, seed=seed, physics=profile)
            try:
                if setup is not None:
                    setup(twin)
                rep = random_walk(twin, primitives, seed=seed)
            finally:
                twin.close()
            if rep.cpu_seconds < best[label]:
                best[label], reports[label] = rep.cpu_seconds, rep
    reference = reports["accurate"]
    print(f"profiles: {primitives} random primitives (seed {seed}, noise {noise}), best CPU time of {rounds} "
          f"interleaved rounds, {load()}")
    print(f"  {'setting':38s} {'prim/s':>7s} {'ratio':>6s} {'periods':>8s} {'steps/s':>8s} {'max pos':>8s} "
          f"{'max head':>8s} {'tilt':>5s} {'fails':>5s}  states as accurate")
    for label, _, _ in rows:
        rep = reports[label]
        pps = rep.primitives / best[label]
        periods = rep.sim_time * 60.0 / rep.primitives
        print(f"  {label:38s} {pps:7.1f} {pps * best['accurate'] / reference.primitives:5.2f}x {periods:8.1f} "
              f"{rep.physics_steps / best[label]:8,.0f} {rep.max_position_error * 100:6.2f}cm "
              f"{math.degrees(rep.max_heading_error):6.2f}deg {math.degrees(rep.max_tilt):5.2f} "
              f"{len(rep.failures):5d}  {'yes' if rep.states == reference.states else 'NO'}")
    print("  (periods: control periods of 1/60 s per primitive; steps/s: physics steps per CPU second; max pos, "
          "max head, tilt: the largest errors after a primitive and tilt during one, tolerance 3 cm, 2 deg, 10 deg)")


def _env_steps(physics: str, n_envs: int, steps: int, seed: int, vector: bool) -> tuple[float, list[float]]:
    """Wall seconds for ``steps`` steps of ``n_envs`` environments (``vector``: one
    AsyncVectorEnv, else a plain env, n_envs must be 1), and each step's wall time."""
    import gymnasium as gym

    import sim  # noqa: F401  (registers the environments)

    rng = np.random.default_rng(seed)
    if vector:
        env = gym.vector.AsyncVectorEnv([lambda: gym.make("WheelchairBullet-v0", physics=physics)] * n_envs)
        env.reset(seed=seed)
        act = lambda: rng.integers(3, size=n_envs)  # noqa: E731
    else:
        env = gym.make("WheelchairBullet-v0", physics=physics)
        env.reset(seed=seed)
        act = lambda: int(rng.integers(3))  # noqa: E731
    times = []
    try:
        start = time.perf_counter()
        for _ in range(steps):
            t0 = time.perf_counter()
            env.step(act())
            times.append(time.perf_counter() - t0)
        return time.perf_counter() - start, times
    finally:
        env.close()


def _plain_rate(args) -> float:
    physics, steps, seed = args
    seconds, _ = _env_steps(physics, 1, steps, seed, vector=False)
    return steps / seconds


def vector_table(physics: str, steps: int, seed: int) -> None:
    print(f"vector env: WheelchairBullet-v0(physics={physics!r}), {steps} steps per env, random actions, "
          f"wall clock on {os.cpu_count()} cores shared with other work")
    plain = _plain_rate((physics, steps, seed))
    print(f"  plain env           : {plain:7.1f} steps/s  ({load()})")
    one, times = _env_steps(physics, 1, steps, seed, vector=True)
    one_rate = steps / one
    print(f"  AsyncVectorEnv, 1 env : {one_rate:7.1f} steps/s  ({load()})")
    two, _ = _env_steps(physics, 2, steps, seed, vector=True)
    two_rate = 2 * steps / two
    print(f"  AsyncVectorEnv, 2 envs: {two_rate:7.1f} steps/s  ({load()})  = {two_rate / one_rate:.2f}x one env "
          f"(target 1.7x)")
    # a vector step waits for the slower env: pairs of the 1-env step times bound the gain
    t = np.array(times[: len(times) // 2 * 2]).reshape(-1, 2)
    bound = 2.0 * t.mean() / t.max(axis=1).mean()
    print(f"  bound of lockstep stepping with 2 free cores: 2 x mean step / mean of the slower of two = {bound:.2f}x "
          f"(primitives differ: faults and refusals 0 s, turns ~1.2 s, forwards ~2.3-2.8 s simulated)")
    with multiprocessing.get_context("fork").Pool(2) as pool:
        rates = pool.map(_plain_rate, [(physics, steps, seed), (physics, steps, seed + 1)])
    print(f"  2 plain envs in 2 processes, no lockstep: {sum(rates):7.1f} steps/s = {sum(rates) / plain:.2f}x one "
          f"({load()}; what the cores give when no env waits for another)")


def robustness(physics: str, primitives: int, seed: int, noise: str) -> bool:
    twin = BulletTwin(noise=noise, seed=seed, physics=physics)
    try:
        report = random_walk(twin, primitives, seed=seed + 1)
    finally:
        twin.close()
    tol = StopTolerance()
    print(f"robustness ({physics}, noise {noise}): {report.primitives} primitives in {report.seconds:.1f} s "
          f"({report.primitives_per_second:.1f}/s with checks, {load()}), outcomes {report.outcomes}")
    print(f"  max position error {report.max_position_error * 100:.2f} cm (tolerance {tol.position * 100:.0f} cm), "
          f"max heading error {math.degrees(report.max_heading_error):.2f} deg "
          f"(tolerance {math.degrees(tol.heading):.0f} deg), max tilt "
          f"{math.degrees(report.max_tilt):.2f} deg (limit {math.degrees(TILT_LIMIT):.0f} deg)")
    for i, what in report.failures[:10]:
        print(f"  FAIL at primitive {i}: {what}")
    print("robustness: " + ("PASS" if report.ok else f"FAIL ({len(report.failures)} broken invariants)"))
    return report.ok


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--speed-primitives", type=int, default=400, help="primitives per profile row (0: skip)")
    parser.add_argument("--rounds", type=int, default=2, help="interleaved timing rounds (the best counts)")
    parser.add_argument("--vector-steps", type=int, default=300, help="steps per env of the vector env runs (0: skip)")
    parser.add_argument("--primitives", type=int, default=10_000, help="robustness walk length (0: skip)")
    parser.add_argument("--physics", default="fast", help="profile of the vector env and robustness runs")
    parser.add_argument("--noise", default="ideal")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    try:
        physics_profile(args.physics)
    except ValueError as exc:
        print(f"bench_bullet: {exc}", file=sys.stderr)
        return 2

    print(f"machine: {os.cpu_count()} cores, {load()} (other processes slow the wall clock)")
    grid = grid_steps_per_second(200_000)
    print(f"grid world: {grid:,.0f} steps/s (obstacle stream, wall clock)")
    if args.speed_primitives:
        profile_table(args.speed_primitives, args.rounds, args.seed, args.noise)
    if args.vector_steps:
        vector_table(args.physics, args.vector_steps, args.seed)
    ok = robustness(args.physics, args.primitives, args.seed, args.noise) if args.primitives else True
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
