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


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="step", required=True)
    b = sub.add_parser("bullet", help="the slow bullet runs")
    b.add_argument("--steps", type=int, default=60_000)
    b.add_argument("--seed", type=int, default=14)
    b.add_argument("--trials", type=int, default=20)
    b.add_argument("--size", type=int, default=600)
    b.add_argument("--out", required=True)
    args = parser.parse_args(argv)
    if args.step == "bullet":
        _bullet(args)


if __name__ == "__main__":
    main()
