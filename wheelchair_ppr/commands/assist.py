"""``wheelchair-ppr assist``: shared control, the chair takes over from an abnormal user.

The user follows the normal obstacle teacher and turns abnormal from step 75 to 125 (Figure 6);
the two-state detector runs online on the chair's observations and the user's actions; on an
alarm (Pr(abnormal) > 1/2) the chair drives with the normal model (``--takeover drive``) or stops
(``--takeover stop``) until Pr(normal) is back above 0.9. Over ``--seeds`` runs, each beside the
unassisted user on the same random stream (sim/assist.py).
"""

from __future__ import annotations

import argparse

from learning.fileio import announce, atomic_write_text, report_json
from wheelchair_ppr.commands.common import (
    add_map_argument,
    limited_int,
    load_world,
    non_negative_int,
    output_path,
    parse_noise,
    probability,
    progress_bar,
    refuse_options,
)

NAME = "assist"
HELP = "shared control: the chair watches its user and takes over when the behaviour turns abnormal"
#: The arguments naming files the command reads and writes (the rule for outputs, in cli.py).
INPUTS = ("normal", "abnormal", "map_path")
OUTPUTS = ("json", "picture")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--normal", required=True, metavar="MODEL", help="policy model of the normal user (obstacle task)")
    parser.add_argument("--abnormal", required=True, metavar="MODEL", help="policy model of the abnormal user")
    parser.add_argument("--rho", type=probability, default=0.02, help="the detector's switch probability per step (default 0.02)")
    parser.add_argument("--prior-normal", type=probability, default=0.5,
                        help="the detector's Pr(normal) before the first step (default 0.5, Figure 6's)")
    parser.add_argument("--takeover", choices=("drive", "stop"), default="drive",
                        help="on an alarm the chair drives with the normal model (default) or stands still")
    parser.add_argument("--sim", choices=("grid", "bullet"), default="grid", help="which world (default grid)")
    parser.add_argument("--noise", default="ideal", help="bullet sensors: ideal or realistic")
    parser.add_argument("--seeds", type=limited_int("seeds"), default=200, help="runs, one seed each (default 200)")
    parser.add_argument("--seed", type=non_negative_int, default=0, help="run i uses the seed (SEED, i) (default 0)")
    parser.add_argument("--json", type=output_path, metavar="FILE", help="write the summary and every run's figures")
    parser.add_argument("--picture", type=output_path, metavar="PNG", help="the timeline of the first run")
    add_map_argument(parser)


def run(args: argparse.Namespace) -> int:
    from learning.models import load_model
    from sim.assist import END, ONSET, assist_run, assist_trials, summarise
    from sim.drive import BulletChair, GridChair, check_model, streams
    from sim.world import observation_names

    normal, abnormal = load_model(args.normal), load_model(args.abnormal)
    for path, model in ((args.normal, normal), (args.abnormal, abnormal)):
        check_model(model, observation_names("obstacle"), "obstacle", path)
    if args.sim == "grid":  # typed, even as "ideal", it would be ignored: refused as rollout does
        refuse_options(args, ["noise"], "is for --sim bullet (the grid world is ideal)")
    world = load_world(args.map_path)
    chair = GridChair(world) if args.sim == "grid" else BulletChair(world, noise=parse_noise(args.noise))
    prior = (args.prior_normal, 1.0 - args.prior_normal)
    seeds = [(args.seed, i) for i in range(args.seeds)]
    try:
        with progress_bar(args.seeds, f"assist ({args.sim})", unit="run") as bar:
            rows = assist_trials(chair, normal, abnormal, seeds, args.takeover, args.rho, progress=bar.update,
                                 prior=prior)
        first = None
        if args.picture:
            rng, noise_rng = streams(seeds[0])
            chair.use_stream(rng, noise_rng)
            first = assist_run(chair, normal, abnormal, rng, args.takeover, args.rho, prior=prior)
    finally:
        chair.close()
    s = summarise(rows)
    print(f"shared control over {s['seeds']} runs ({args.sim}, --takeover {args.takeover}, rho {args.rho}, "
          f"prior Pr(normal) {args.prior_normal}); abnormal user from step {ONSET} to {END}")
    print(f"  median takeover delay           {s['median_takeover_delay']:.1f} steps (never: {s['takeover_never']} runs)")
    print(f"  steps driven by the abnormal user {s['mean_abnormal_steps_by_user']:.1f} of {END - ONSET} per run")
    print(f"  bumps in the abnormal stretch    {s['bumps_abnormal']} assisted, {s['bumps_abnormal_unassisted']} unassisted")
    print(f"  approaches in the abnormal stretch {s['approaches_abnormal']} assisted, "
          f"{s['approaches_abnormal_unassisted']} unassisted")
    print(f"  false takeovers (normal stretches) {s['false_takeovers_per_run']:.2f} per run, in "
          f"{s['runs_with_false_takeover']:.0%} of runs ({s['false_takeovers_in_first_10_steps']} in the first 10 steps), "
          f"{s['false_takeover_steps_per_run']:.1f} steps per run")
    print(f"  the detector's false alarms without assistance: in {s['runs_with_false_alarm_unassisted']:.0%} of runs")
    print(f"  median steps after step {END} until handed back   {s['median_hand_back_steps']:.0f}")
    if args.json:
        out = {"normal": str(args.normal), "abnormal": str(args.abnormal), "rho": args.rho, "prior_normal": args.prior_normal,
               "takeover": args.takeover, "sim": args.sim, "seed": args.seed, "summary": s,
               "runs": [{**r, "seed": list(r["seed"])} for r in rows]}
        atomic_write_text(args.json, report_json(out, indent=1) + "\n")
        announce(f"wrote {args.json}")
    if first is not None:
        from wheelchair_ppr.plotting import assist_timeline

        assist_timeline(first, args.picture, f"shared control, --takeover {args.takeover} (run {seeds[0]})", ONSET, END)
        announce(f"wrote {args.picture}")
    return 0
