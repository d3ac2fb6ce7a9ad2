"""``wheelchair-ppr validate``: the bullet world in lockstep with the grid world (a JSON report and a plot)."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from learning.errors import UserInputError
from learning.fileio import announce, atomic_write_text, report_json, written_in_place
from wheelchair_ppr.commands.common import (
    NOISE_PRESETS,
    add_map_argument,
    add_physics_argument,
    limited_float,
    limited_int,
    load_world,
    non_negative_int,
    output_path,
    parse_noise,
    parse_physics,
    probability,
    progress_bar,
)

NAME = "validate"
HELP = "drive the grid and bullet worlds with the same actions and fault draws; report where they differ"
#: The arguments naming files the command reads and writes (the rule for outputs, in cli.py).
INPUTS = ("map_path",)
OUTPUTS = ("out", "plot")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--steps", type=limited_int("steps"), default=1000, help="primitives (default 1000)")
    parser.add_argument("--noise", choices=NOISE_PRESETS, default="ideal", help="bullet sensors: ideal (default) or realistic")
    parser.add_argument("--seed", type=non_negative_int, default=0)
    parser.add_argument("--policy", choices=("random", "teacher"), default="random",
                        help="uniform random actions (default: every transition exercised) or the obstacle teacher")
    parser.add_argument("--success-prob", type=probability, default=0.9)
    parser.add_argument("--cell-size", type=limited_float("cell-size"), default=None, help="metres per cell (default: the bullet world's)")
    parser.add_argument("--out", type=output_path, required=True, metavar="REPORT.json")
    parser.add_argument("--plot", type=output_path, metavar="PNG", help="the picture (default: REPORT.png)")
    add_physics_argument(parser)
    add_map_argument(parser)


def finish_arguments(args: argparse.Namespace) -> None:
    if args.plot is None:
        if written_in_place(Path(args.out)):  # stdout, a device, a FIFO: no folder of the user's for REPORT.png
            raise UserInputError(f"--out {args.out}: is written through (standard output, a device or a pipe), "
                                 "so the picture needs its own name; give --plot PNG")
        try:  # the default name gets the checks a typed --plot gets
            args.plot = output_path(str(Path(args.out).with_suffix(".png")))
        except argparse.ArgumentTypeError as exc:
            raise UserInputError(f"--plot (default from --out): {exc}") from None
        if args.plot == Path(args.out):  # the default picture would be the report itself
            raise UserInputError(f"--out {args.out}: the report is JSON, and its picture would take the "
                                 "same name; give --out a .json name or the picture its own --plot")


def run(args: argparse.Namespace) -> int:
    from sim.bullet.noise import noise_name
    from sim.bullet.physics import describe, physics_name
    from sim.bullet.twin import BulletTwin
    from sim.lockstep import report, run_lockstep

    noise = parse_noise(args.noise)
    physics = parse_physics(args.physics)
    world = load_world(args.map_path, args.success_prob)
    kwargs = {} if args.cell_size is None else {"cell_size": args.cell_size}
    # the lockstep's actions and fault draws come from the seed itself; the bullet twin's own
    # actuator and noise streams from its children
    sequence = np.random.SeedSequence(args.seed)
    actuator, noise_stream = sequence.spawn(2)
    twin = BulletTwin(world.map, noise=noise, success_prob=args.success_prob, physics=physics, **kwargs)
    try:
        twin.set_generators(np.random.default_rng(actuator), np.random.default_rng(noise_stream))
        with progress_bar(args.steps, "lockstep", unit="primitive") as bar:
            run_ = run_lockstep(world, twin, args.steps, np.random.default_rng(sequence), args.policy, bar.update)
    finally:
        twin.close()
    rep = report(run_, noise_name(noise), world.map.path)
    rep.update({"seed": args.seed, "policy": args.policy, "success_prob": args.success_prob,
                "cell_size": twin.cell_size, "time_step": twin.world.time_step,
                "physics": physics_name(physics), "physics_params": describe(physics)})
    atomic_write_text(args.out, report_json(rep) + "\n")
    plot = args.plot or Path(args.out).with_suffix(".png")
    draw_report(rep, plot)  # both files appear together when the run ends (cli.main)
    print(summary(rep))
    announce(f"wrote {args.out} and {plot}")
    return 0


def summary(rep: dict) -> str:
    obs = ", ".join(f"{m} {v:.2%}" for m, v in rep["observation_agreement"].items())
    worst = min((v["p_value"] for v in rep["transitions"].values()), default=1.0)
    lines = [f"lockstep {rep['steps']} primitives, noise {rep['noise']}, physics {rep['physics']}, "
             f"map {rep['map']}",
             f"  state agreement {rep['state_agreement']:.2%}; observation agreement: {obs}",
             f"  disagreements: {len(rep['disagreements'])} steps; transition frequencies against the grid's: "
             f"smallest binomial p-value {worst:.3f}"]
    for name, d in rep["durations"].items():
        if name != "outcomes":
            lines.append(f"  {name:8s} {d['count']:6d} moves, {d['mean_s']:.2f} s mean ({d['min_s']:.2f}-{d['max_s']:.2f} s)")
    lines.append(f"  outcomes {rep['durations']['outcomes']}")
    return "\n".join(lines)


def draw_report(rep: dict, path) -> None:
    import matplotlib.pyplot as plt

    from sim.world import observation_names
    from wheelchair_ppr.plotting import save_figure

    fig, axes = plt.subplots(2, 2, figsize=(11, 8))
    ax = axes[0, 0]
    per = rep["per_step"]
    steps = np.arange(1, rep["steps"] + 1)
    ax.plot(steps, np.cumsum(per["state_agrees"]) / steps, label="state")
    for m, flags in per["observation_agrees"].items():
        ax.plot(steps, np.cumsum(flags) / steps, label=m)
    ax.set_ylim(min(0.9, ax.get_ylim()[0]), 1.005)
    ax.set_xlabel("primitive")
    ax.set_ylabel("agreement so far")
    ax.set_title(f"grid vs bullet ({rep['noise']} sensors)")
    ax.legend(fontsize=8)
    for ax, model in ((axes[0, 1], "obstacle"), (axes[1, 0], "heading-ahead")):
        m = np.array(rep["confusion"][model]["matrix"], dtype=float)
        rows = m / np.maximum(m.sum(axis=1, keepdims=True), 1)
        ax.imshow(rows, cmap="Blues", vmin=0, vmax=1)
        names = observation_names(model)
        ax.set_xticks(range(len(names)), names, rotation=90, fontsize=6 if len(names) > 3 else 8)
        ax.set_yticks(range(len(names)), names, fontsize=6 if len(names) > 3 else 8)
        ax.set_xlabel("bullet")
        ax.set_ylabel("grid")
        ax.set_title(f"{model}: confusion (row-normalised)")
        if len(names) <= 3:
            for (i, j), c in np.ndenumerate(m):
                ax.text(j, i, f"{int(c)}", ha="center", va="center", fontsize=8,
                        color="white" if rows[i, j] > 0.5 else "black")
    ax = axes[1, 1]
    d = np.array(per["duration_s"])
    a = np.array(per["action"])
    bins = np.linspace(0, max(d.max(initial=0.0), 0.1) * 1.05, 60)
    for k, name in enumerate(("forward", "left", "right")):
        sel = d[(a == k) & (d > 0)]
        if len(sel):
            ax.hist(sel, bins=bins, alpha=0.6, label=f"{name} ({len(sel)})")
    ax.set_xlabel("simulated seconds per primitive (moves only)")
    ax.set_ylabel("count")
    ax.set_title("primitive durations")
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)
