"""Issue 13's targets, measured: the learned policy drives the chair.

    python scripts/bench_drive.py [--quick]

Prints (1) obstacle imitation: PPR learned from 3000 protocol steps drives 5000 steps in the grid;
the total variation of its action frequencies per observation and of its cell occupancy against
a teacher drive, beside teacher-against-teacher (the sampling noise), and bumps; (2) pathfinding:
reach rate per segment of the teacher, the floor (section 5.3) and the default PPR learner
and the context PPR, trained on 40 repetitions, beside the floor told only what the training data
show (the teacher's policy, and the world's transitions, only at the states the data visit) and
where each driver's runs went relative to the data's support; (3) shared control over 200 seeds,
both takeovers; (4) the bullet drive against the grid drive of the same seed, 1000 steps, ideal
sensors. ``--quick`` makes every part smaller (a smoke run, not the targets).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from learning.ppr_learn import PPRLearner
from learning.ppr_variants import ContextPPRLearner
from sim.rollout import obstacle_protocol
from wheelchair_ppr.experiments.common import default_world
from wheelchair_ppr.experiments.driving import (
    bullet_agreement,
    obstacle_imitation,
    own_action_floor_reach,
    pathfinding_reach,
    pathfinding_rmsd,
    shared_control,
)


def _fmt(value, spec: str = ".2f") -> str:
    return "-" if value is None else format(value, spec)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--pictures", metavar="DIR", help="also draw the reach rates per segment and driver there "
                        "(drive-reach.png, as in docs/img/)")
    parser.add_argument("--skip", nargs="*", default=[], choices=["obstacle", "pathfinding", "assist", "bullet"])
    parser.add_argument("--rmsd-trials", type=int, default=0, metavar="N",
                        help="also the pathfinding RMSD per segment of the default PPR and the floor at 40 "
                             "repetitions, Figure 7's protocol, trials 0..N-1 (about a minute each)")
    args = parser.parse_args(argv)
    if args.rmsd_trials < 0:
        parser.error(f"--rmsd-trials must be at least 0, got {args.rmsd_trials}")
    if args.pictures:
        # made before the long runs: a missing folder must not cost the measurements
        try:
            Path(args.pictures).mkdir(parents=True, exist_ok=True)
        except OSError as e:
            parser.error(f"--pictures {args.pictures}: {e.strerror}")
    world = default_world()
    q = args.quick
    if "obstacle" not in args.skip:
        t0 = time.perf_counter()
        r = obstacle_imitation(world, trials=2 if q else 5, steps=1000 if q else 5000)
        print(f"\n1. obstacle imitation, {r['trials']} trials (PPR from 3000 steps, {1000 if q else 5000} driven steps, grid)"
              f"  [{time.perf_counter() - t0:.0f} s]")
        print(f"   action-per-observation TV: model {r['tm_action_tv']:.4f}, teacher-against-teacher {r['tt_action_tv']:.4f}"
              f"  -> +{r['tm_action_tv'] - r['tt_action_tv']:.4f} (target <= +0.03)")
        print(f"   occupancy TV:              model {r['tm_occupancy_tv']:.4f}, teacher-against-teacher {r['tt_occupancy_tv']:.4f}"
              f"  -> {r['tm_occupancy_tv'] - r['tt_occupancy_tv']:+.4f} (target <= +0.02)")
        print(f"   bumps per 100 steps: model {r['model_bumps']:.3f}, teacher {r['teacher_bumps']:.3f} (target within 10%)")
        print(f"   approaches per 100: model {r['model_approaches']:.2f}, teacher {r['teacher_approaches']:.2f}; "
              f"run length between turns: model {r['model_run_length']:.2f}, teacher {r['teacher_run_length']:.2f}")
        r = obstacle_imitation(world, trials=2 if q else 5, steps=1000 if q else 5000, method="fsc")
        print(f"   beside it, a 3-state FSC by Baum-Welch on the same data: action TV {r['tm_action_tv']:.4f}, "
              f"occupancy TV {r['tm_occupancy_tv']:.4f}, bumps per 100 {r['model_bumps']:.3f}, "
              f"approaches per 100 {r['model_approaches']:.2f}")
    if "pathfinding" not in args.skip:
        t0 = time.perf_counter()
        runs = 30 if q else 100
        seeds = (101,) if q else (101, 102, 103)
        r = pathfinding_reach(world, 40, seeds, runs, {"ppr": lambda d: PPRLearner().fit(d),
                                                        "ppr-context": lambda d: ContextPPRLearner().fit(d)})
        print(f"\n2. pathfinding reach rate, 40 repetitions, {len(seeds)} training seeds x {runs} runs per segment, "
              f"200-step limit  [{time.perf_counter() - t0:.0f} s]")
        print("   segment | teacher | floor | ppr (default) | ppr - floor | ppr-context | median steps floor / ppr"
              " | on route floor / ppr")
        for name, per in r.items():
            f, p, c, t = per["floor"], per["ppr"], per["ppr-context"], per["teacher"]
            med = "/".join("-" if x["median_steps_to_goal"] is None else f"{x['median_steps_to_goal']:.0f}" for x in (f, p))
            print(f"   {name:7s} | {t['reach_rate']:7.2f} | {f['reach_rate']:5.2f} | {p['reach_rate']:13.2f} | "
                  f"{100 * (p['reach_rate'] - f['reach_rate']):+8.0f} pt | {c['reach_rate']:11.2f} | {med:>10s} | "
                  f"{f['on_route_fraction']:.2f} / {p['on_route_fraction']:.2f}")
        print("   targets: ppr within 5 points of the floor on every segment; E-F >= 0.90")
        print("   the floor told only what the data show: floor-on-data, the teacher's policy only at the states the"
              " training data visit;\n   floor-on-data-world, the world's transitions too (off those states the chair"
              " may go anywhere)")
        print("   segment | floor-on-data | - floor | floor-on-data-world | - floor")
        for name, per in r.items():
            f, d, w = (per[k]["reach_rate"] for k in ("floor", "floor-on-data", "floor-on-data-world"))
            print(f"   {name:7s} | {d:13.2f} | {100 * (d - f):+4.0f} pt | {w:19.2f} | {100 * (w - f):+4.0f} pt")
        print("   where the runs went (support = the states the teacher acted in, per training seed):")
        print("   segment | driver        | reach | left support | reach, never left (runs) | reach after leaving"
              " | arrivals after leaving | median first step off")
        for name, per in r.items():
            for kind in ("floor", "floor-on-data", "floor-on-data-world", "ppr", "ppr-context"):
                x = per[kind]
                print(f"   {name:7s} | {kind:13s} | {x['reach_rate']:5.2f} | {x['left_support']:12.2f} | "
                      f"{_fmt(x['reach_never_left']):>6s} ({x['runs_never_left']:3d})         | "
                      f"{_fmt(x['reach_after_leaving']):>19s} | {_fmt(x['arrivals_after_leaving']):>22s} | "
                      f"{_fmt(x['median_first_off_support'], '.0f'):>5s}")
        own = own_action_floor_reach(world, runs, tuple(range(len(seeds))))
        print("   the floor taking its own actions as interventions (no Psi factor in its update): "
              + ", ".join(f"{name} {rate:.2f}" for name, rate in own.items()))
        if args.pictures:
            from wheelchair_ppr.plotting import reach_rate_bars

            rates = {k: {name: per[k]["reach_rate"] for name, per in r.items()}
                     for k in ("teacher", "floor", "floor-on-data", "floor-on-data-world", "ppr", "ppr-context")}
            reach_rate_bars(rates, Path(args.pictures) / "drive-reach.png",
                            f"reach rate per segment, 40 repetitions, {len(seeds)} x {runs} runs, 200-step limit")
    if args.rmsd_trials:
        t0 = time.perf_counter()
        r = pathfinding_rmsd(40, args.rmsd_trials)
        print(f"\n2b. pathfinding RMSD at 40 repetitions, Figure 7's protocol, {args.rmsd_trials} trials (mean +- se)"
              f"  [{time.perf_counter() - t0:.0f} s]")
        for name, per in r.items():
            print(f"   {name:7s} | ppr {per['ppr']['mean']:.4f} +- {per['ppr']['se']:.4f} | "
                  f"floor {per['floor']['mean']:.4f} +- {per['floor']['se']:.4f} | "
                  f"ppr - floor {per['ppr']['mean'] - per['floor']['mean']:+.4f}")
    if "assist" not in args.skip:
        seeds = 40 if q else 200
        for takeover in ("drive", "stop"):
            t0 = time.perf_counter()
            s = shared_control(world, seeds, takeover=takeover)
            print(f"\n3. shared control, --takeover {takeover}, {seeds} seeds, PPR models from 3000 steps each, rho 0.02"
                  f"  [{time.perf_counter() - t0:.0f} s]")
            print(f"   median takeover delay {s['median_takeover_delay']:.1f} (target <= 6); abnormal user drove "
                  f"{s['mean_abnormal_steps_by_user']:.1f} of 50 steps")
            print(f"   bumps in the abnormal stretch: {s['bumps_abnormal']} assisted, {s['bumps_abnormal_unassisted']} "
                  f"unassisted; approaches {s['approaches_abnormal']} / {s['approaches_abnormal_unassisted']}")
            print(f"   false takeovers: {s['false_takeovers_per_run']:.2f} per run, in {s['runs_with_false_takeover']:.0%} of "
                  f"runs ({s['false_takeovers_in_first_10_steps']} in the first 10 steps), {s['false_takeover_steps_per_run']:.1f}"
                  f" chair steps per run; unassisted, the detector alarms falsely in "
                  f"{s['runs_with_false_alarm_unassisted']:.0%} of runs")
        s = shared_control(world, seeds, takeover="drive", prior=(0.98, 0.02))
        print(f"   with the detector's prior Pr(normal) 0.98 (--prior-normal 0.98), drive: delay {s['median_takeover_delay']:.1f}, "
              f"false takeovers in {s['runs_with_false_takeover']:.0%} of runs "
              f"({s['false_takeovers_in_first_10_steps']} in the first 10 steps)")
    if "bullet" not in args.skip:
        t0 = time.perf_counter()
        steps = 200 if q else 1000
        model = PPRLearner().fit(obstacle_protocol(3000, 1, world=world).data).model_
        r = bullet_agreement(world, model, steps)
        print(f"\n4. bullet drive against grid drive, same seed, ideal sensors, {steps} steps  [{time.perf_counter() - t0:.0f} s]")
        print(f"   action agreement {r['action_agreement']:.4f}, state agreement {r['state_agreement']:.4f}, "
              f"first difference at step {r['first_difference']}")


if __name__ == "__main__":
    from wheelchair_ppr.parallel import one_blas_thread

    with one_blas_thread():  # as the command line runs: the same models on any machine
        main()
