"""How close learners come to the noisy floor on the obstacle task (issue 14, docs/sensor-model.md).

Trains each learner on the grid read through a sensor model (default: the shipped realistic
calibration of the default map) and scores it on fresh 100-step test streams against the
teacher's true distribution, beside the floor (the learner-view controller of the noisy reading,
paper section 5.3) on the same streams. Prints, per training size, the mean RMSD of each learner
and its gap to the floor (mean of per-trial differences, with its standard error), PPR's number
of core tests, and two yardsticks of the floor itself:

* ``reactive limit``: the best predictor that sees only the current reading, E[Psi(o^T) | o^L]
  under the stream's state distribution; what counting actions per reading (ActionCounts)
  converges to. Its distance above the floor is what the history is worth;
* ``floor, position unknown``: the floor filter started at every reset from the stream's mean
  reset distribution rather than the one of the episode's own position in the stream (a learner
  that treats the episodes as exchangeable can do no better than this).

With ``--shrinkage`` it also prints the bound of shrinkage on the counting estimator: the
per-reading action counts shrunk toward the pooled action frequencies (an additive Dirichlet
prior of strength lambda), for each lambda of a grid, and the best mean gap over the grid. The
best lambda is chosen on the *truth* of the test streams, so no shrinkage strength chosen from
the data (held-out episodes, empirical Bayes) can do better than that line.

    python scripts/sensor_gap.py [--sensor SENSOR.json] [--sizes 600 3000 100000] [--trials 10]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from learning.metrics import evaluate, kl_of, rmsd_of
from learning.ppr_learn import PPRLearner
from learning.ppr_variants import ContextPPRLearner
from learning.reactive import ActionCounts, ReactivePolicy
from sim.floor import sensor_floor
from sim.rollout import obstacle_protocol
from sim.sensor_model import default_sensor, read_sensor_model
from sim.world import GridWorld

LEARNERS = {
    "ppr": lambda: PPRLearner(),
    "context": lambda: ContextPPRLearner(),
    "oracle": lambda: ActionCounts(),
}


#: Strengths of the additive prior toward the pooled action frequencies (``--shrinkage``).
SHRINKAGE = [0.0, 1.0, 3.0, 10.0, 30.0, 100.0, 300.0]


def mean_reset_floor(floor, episodes, distributions) -> dict:
    mass = floor.start.copy()
    chain_t = floor.chain.T.tocsr()
    starts = []
    for e in episodes:
        starts.append(mass / mass.sum())
        for _ in range(len(e)):
            mass = chain_t @ mass
    saved = floor.filter.initial
    floor.filter.initial = np.mean(starts, axis=0)
    try:
        predicted = np.concatenate([floor.filter.predict_episode(e) for e in episodes])
    finally:
        floor.filter.initial = saved
    true = np.concatenate(distributions)
    return {"rmsd": rmsd_of(predicted, true), "kl": kl_of(predicted, true)}


def se(x) -> float:
    x = np.asarray(x)
    return float(x.std(ddof=1) / np.sqrt(len(x))) if len(x) > 1 else 0.0


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sensor", help="a sensor-model file, or ideal / realistic (default: the shipped realistic one)")
    parser.add_argument("--sizes", type=int, nargs="+", default=[600, 3000, 100_000])
    parser.add_argument("--trials", type=int, default=10)
    parser.add_argument("--learners", nargs="+", default=list(LEARNERS), choices=list(LEARNERS))
    parser.add_argument("--seed", type=int, default=14_000)
    parser.add_argument("--shrinkage", action="store_true",
                        help="also the gap of counting shrunk toward the pooled frequencies, best strength")
    args = parser.parse_args(argv)
    world = GridWorld()
    if args.sensor in (None, "ideal", "realistic"):
        sensor = default_sensor(args.sensor or "realistic")
    else:
        sensor = read_sensor_model(args.sensor, world)
    floor = sensor_floor(world, sensor)
    reactive = ReactivePolicy(["clear", "near", "ahead"], world.action_names, floor.reactive_limit())
    print(f"sensor: {sensor.noise_name}, K = {sensor.samples}; obstacle reading right "
          f"{100 * sensor.agreement(world, 'obstacle'):.2f}% of scans")
    print("reactive limit E[Psi | o^L]:", np.round(reactive.table, 4).tolist())
    for size in args.sizes:
        t0 = time.process_time()
        res = {name: [] for name in args.learners}
        ranks, floors, reacts, mixed = [], [], [], []
        shrunk = {lam: [] for lam in SHRINKAGE}
        for trial in range(args.trials):
            seed = args.seed + 1000 * trial
            train = obstacle_protocol(size, [seed, size, 0], world=world, sensor=sensor)
            test = obstacle_protocol(100, [seed, size, 1], world=world, sensor=sensor)
            f = floor.evaluate(test.data.episodes, test.distributions)["rmsd"]
            floors.append(f)
            reacts.append(evaluate(reactive, test.data.episodes, test.distributions)["rmsd"] - f)
            mixed.append(mean_reset_floor(floor, test.data.episodes, test.distributions)["rmsd"] - f)
            if args.shrinkage:
                counts = ActionCounts().fit(train.data).counts_
                pooled = counts.sum(axis=0) / counts.sum()
                for lam in SHRINKAGE:
                    table = (counts + lam * pooled) / (counts.sum(axis=1, keepdims=True) + lam)
                    model = ReactivePolicy(train.data.observations, train.data.actions, table)
                    shrunk[lam].append(evaluate(model, test.data.episodes, test.distributions)["rmsd"] - f)
            for name in args.learners:
                learner = LEARNERS[name]().fit(train.data)
                res[name].append(evaluate(learner.model_, test.data.episodes, test.distributions)["rmsd"] - f)
                if name == "ppr":
                    ranks.append(learner.rank_)
        line = [f"{size:>7} steps, {args.trials} trials: floor {np.mean(floors):.4f} +- {se(floors):.4f}"]
        for name in args.learners:
            line.append(f"{name} gap {np.mean(res[name]):+.4f} +- {se(res[name]):.4f}")
        line.append(f"reactive limit gap {np.mean(reacts):+.4f} +- {se(reacts):.4f}")
        line.append(f"position-unknown floor gap {np.mean(mixed):+.4f}")
        if ranks:
            line.append(f"PPR core tests {np.mean(ranks):.1f} (min {min(ranks)}, max {max(ranks)})")
        if args.shrinkage:
            best = min(SHRINKAGE, key=lambda lam: np.mean(shrunk[lam]))
            line.append("shrinkage gap by lambda " + ", ".join(f"{lam:g}: {np.mean(v):+.4f}" for lam, v in shrunk.items()))
            line.append(f"best shrinkage (lambda {best:g}, chosen on the truth) gap {np.mean(shrunk[best]):+.4f} "
                        f"+- {se(shrunk[best]):.4f}")
        print("; ".join(line) + f"  [{time.process_time() - t0:.0f} s CPU]", flush=True)


if __name__ == "__main__":
    from wheelchair_ppr.parallel import one_blas_thread

    with one_blas_thread():  # as the command line runs: the same models on any machine
        main()
