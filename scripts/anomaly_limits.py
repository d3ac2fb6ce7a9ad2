"""How well can anyone do on Figures 5 and 6? The anomaly protocol run with the true teacher's
own models (no learning), many times, for several switch probabilities.

    python scripts/anomaly_limits.py [--trials N]

Prints, per rho: the classification error of 100-step scenarios (Figure 5's rule, the final
belief), and on Figure 6's 200-step sequence the share of runs with no false alarm in the normal
stretches, the median detection delay and the share of runs whose belief in normal is back above
0.9 within 40 steps of the end of the abnormal stretch. These are the limits of the protocol that
docs/experiments.md compares the learners with.
"""

from __future__ import annotations

import argparse

import numpy as np

from learning.anomaly import BehaviourFilter, alarms, classify, detection_delay
from wheelchair_ppr.experiments.anomaly import END, LENGTH, ONSET, scenario
from wheelchair_ppr.experiments.common import default_world, teacher_models


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=1000)
    parser.add_argument("--rho", type=float, nargs="+", default=[0.02, 0.01, 0.005, 0.001])
    args = parser.parse_args(argv)
    world = default_world()
    normal, abnormal = teacher_models(world)
    print(f"true teacher's models, {args.trials} runs per figure and rho (seeds 0..{args.trials - 1})")
    print("   rho | Fig 5 error | Fig 6: no false alarm | median delay | back > 0.9 within 40 steps")
    for rho in args.rho:
        f = BehaviourFilter(normal, abnormal, rho=rho)
        errors = 0
        for t in range(args.trials):
            g = np.random.default_rng([5, t])
            is_abnormal = t % 2 == 1
            errors += classify(f.run(scenario(world, [(is_abnormal, 100)], g))) != int(is_abnormal)
        clean, delays, back = 0, [], 0
        for t in range(args.trials):
            g = np.random.default_rng([6, t])
            beliefs = f.run(scenario(world, [(False, ONSET), (True, END - ONSET), (False, LENGTH - END)], g))
            clean += not [i for i in alarms(beliefs) if i < ONSET or i >= END]
            d = detection_delay(beliefs, ONSET)
            delays.append(np.inf if d is None else d)
            recovered = np.nonzero(beliefs[END:, 0] > 0.9)[0]
            back += bool(len(recovered)) and recovered[0] <= 40
        print(f"{rho:6g} | {errors / args.trials:11.3f} | {clean / args.trials:21.1%} | {np.median(delays):12.0f} |"
              f" {back / args.trials:.1%}")


if __name__ == "__main__":
    from wheelchair_ppr.parallel import one_blas_thread

    with one_blas_thread():  # as the command line runs: the same models on any machine
        main()
