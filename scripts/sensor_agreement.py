"""The calibrated sensor model against the bullet world it was calibrated on (docs/sensor-model.md).

Two checks of issue 14, in two steps so that the slow bullet runs are made once:

    python scripts/sensor_agreement.py bullet --steps 60000 --trials 20 --out RUN.npz
    python scripts/sensor_agreement.py compare --run RUN.npz --sensor SENSOR.json

``bullet`` runs (1) one long obstacle stream of the bullet world with realistic noise (the user
sees the room: ``teacher_sees="true"``) and keeps its states and observations, and (2) the sim
figure's bullet-realistic trials at 600 steps (its seeds) and keeps PPR's RMSD of each.
``compare`` prints the total-variation distance between the observation frequencies of every
state the long run visited and the sensor model's distribution (the worst over states visited at
least 100 times), and PPR's RMSD at 600 steps from grid-with-sensor streams of the same seeds
beside the bullet ones, each with its standard error.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from learning.metrics import evaluate
from learning.ppr_learn import PPRLearner


def _bullet(args) -> None:
    from sim.bullet.rollout import bullet_obstacle_protocol
    from wheelchair_ppr.experiments.physics import seed_of, stream

    t0 = time.process_time()
    run = bullet_obstacle_protocol(args.steps, args.seed, noise="realistic", teacher_sees="true")
    obs = np.concatenate([e[:, 0] for e in run.data.episodes])
    states = np.concatenate([st[:-1] for st in run.states])
    print(f"long run: {args.steps} primitives in {time.process_time() - t0:.0f} s CPU")
    rmsd = []
    for trial in range(args.trials):
        seed = seed_of(args.size, trial)
        train, test = stream("bullet-realistic", args.size, seed, 0), stream("bullet-realistic", 100, seed, 1)
        rmsd.append(evaluate(PPRLearner().fit(train.data).model_, test.data.episodes, test.distributions)["rmsd"])
        print(f"trial {trial}: PPR RMSD {rmsd[-1]:.4f}", flush=True)
    np.savez(args.out, obs=obs, states=states, seed=args.seed, rmsd=np.array(rmsd), size=args.size)
    print(f"wrote {args.out}")


def _compare(args) -> None:
    from sim.floor import sensor_floor
    from sim.rollout import obstacle_protocol
    from sim.sensor_model import read_sensor_model
    from sim.world import GridWorld
    from wheelchair_ppr.experiments.physics import seed_of

    world = GridWorld()
    sensor = read_sensor_model(args.sensor, world)
    run = np.load(args.run)
    obs, states = run["obs"], run["states"]
    model = sensor.distribution("obstacle")
    visits = np.bincount(states, minlength=world.n_states)
    freq = np.zeros_like(model)
    np.add.at(freq, (states, obs), 1.0)
    seen = visits > 0
    freq[seen] /= visits[seen, None]
    tv = 0.5 * np.abs(freq - model).sum(axis=1)
    often = visits >= args.min_visits
    worst = int(np.argmax(np.where(often, tv, -1)))
    print(f"bullet run: {len(obs)} primitives (seed {int(run['seed'])}), {int(seen.sum())} states visited, "
          f"{int(often.sum())} at least {args.min_visits} times")
    print(f"TV(bullet frequencies, sensor model) on those: worst {tv[worst]:.4f} (state {worst}, "
          f"{world.state_tuple(worst)}, {int(visits[worst])} visits), mean {tv[often].mean():.4f}; target worst <= 0.05")
    print(f"agreement with the ideal id: bullet {np.mean(obs == world.observations['obstacle'][states]):.4f}, "
          f"sensor model along the same states {model[states, world.observations['obstacle'][states]].mean():.4f}")
    size = int(run["size"])
    bullet = run["rmsd"]
    grid, floors = [], []
    floor = sensor_floor(world, sensor)
    for trial in range(len(bullet)):
        seed = seed_of(size, trial)
        train = obstacle_protocol(size, seed * 10, world=world, sensor=sensor)
        test = obstacle_protocol(100, seed * 10 + 1, world=world, sensor=sensor)
        grid.append(evaluate(PPRLearner().fit(train.data).model_, test.data.episodes, test.distributions)["rmsd"])
        floors.append(floor.evaluate(test.data.episodes, test.distributions)["rmsd"])
    grid = np.array(grid)

    def se(x):
        return float(np.std(x, ddof=1) / np.sqrt(len(x)))

    diff = grid.mean() - bullet.mean()
    print(f"PPR RMSD at {size} steps ({len(bullet)} trials, the sim figure's seeds): bullet-realistic "
          f"{bullet.mean():.4f} +- {se(bullet):.4f}, grid with sensor {grid.mean():.4f} +- {se(grid):.4f}; "
          f"difference {diff:+.4f} +- {np.hypot(se(bullet), se(grid)):.4f}; floor {np.mean(floors):.4f}")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="step", required=True)
    b = sub.add_parser("bullet", help="the slow bullet runs")
    b.add_argument("--steps", type=int, default=60_000)
    b.add_argument("--seed", type=int, default=14)
    b.add_argument("--trials", type=int, default=20)
    b.add_argument("--size", type=int, default=600)
    b.add_argument("--out", required=True)
    c = sub.add_parser("compare", help="the sensor model against the bullet runs")
    c.add_argument("--run", required=True)
    c.add_argument("--sensor", required=True)
    c.add_argument("--min-visits", type=int, default=100)
    args = parser.parse_args(argv)
    if args.step == "bullet":
        _bullet(args)
    else:
        _compare(args)


if __name__ == "__main__":
    from wheelchair_ppr.parallel import one_blas_thread

    with one_blas_thread():  # as the command line runs: the same models on any machine
        main()
