"""Noisy grid streams: steps per second of the obstacle task read through a calibrated sensor model.

Target (issue 14): at least 100,000 steps per second on one core. Prints the grid-with-sensor
stream (:func:`sim.rollout.sensed_stream`: the teacher on the true observation, the learner's
reading drawn by inverse CDF from the calibrated distribution) beside the plain reactive loop of
the ideal grid measured in the same run, and the vectorised draw alone.

    python scripts/bench_sensor.py --sensor SENSOR.json [--steps N] [--repeats R]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from sim.rollout import obstacle_protocol
from sim.sensor_model import ObservationSampler, read_sensor_model
from sim.world import GridWorld


def best_of(repeats: int, fn) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.process_time()
        fn()
        times.append(time.process_time() - t0)
    return min(times)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sensor", required=True)
    parser.add_argument("--steps", type=int, default=1_000_000)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    world = GridWorld()
    sensor = read_sensor_model(args.sensor, world)
    n = args.steps
    plain = best_of(args.repeats, lambda: obstacle_protocol(n, 0, world=world))
    noisy = best_of(args.repeats, lambda: obstacle_protocol(n, 0, world=world, sensor=sensor))
    sampler = ObservationSampler(sensor, "obstacle")
    rng = np.random.default_rng(0)
    states = rng.integers(world.n_states, size=n)
    uniforms = rng.random(n)
    draws = best_of(args.repeats, lambda: sampler.draw_many(states, uniforms))
    print(f"{n} steps, best of {args.repeats}, CPU time of this process")
    print(f"grid with sensor ({sensor.noise_name}): {n / noisy:12,.0f} steps/s   (target >= 100,000)")
    print(f"ideal grid, same run:    {n / plain:12,.0f} steps/s   (the sensor stream takes {noisy / plain:.2f}x its time)")
    print(f"vectorised draws alone:  {n / draws:12,.0f} draws/s")


if __name__ == "__main__":
    main()
