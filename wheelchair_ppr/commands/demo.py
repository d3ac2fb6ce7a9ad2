"""``wheelchair-ppr demo`` (``make demo``): the main job, printing what it does as it goes.

1. a headless PyBullet rollout of the obstacle-avoidance teacher (the physics stream);
2. PPR learned from it, inspected;
3. the learned model evaluated against the true teacher, beside the Baum-Welch baseline;
4. a lockstep check of the bullet world against the ideal grid abstraction;
5. the pictures: the map with the trajectory, the chair in the flat, the lockstep report;
6. the learned PPR drives the bullet chair for a short stream (closed-loop imitation), and its picture.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from wheelchair_ppr.commands.common import limited_int, non_negative_int, output_folder

NAME = "demo"
HELP = ("the main job: a bullet rollout, PPR and FSC learned from it, evaluation, lockstep check, pictures, "
        "and the learned model driving the chair")
#: The arguments naming files the command reads and writes (the rule for outputs, in cli.py).
INPUTS = ()
OUTPUTS = ()


def step(title: str, argv: list[str]) -> None:
    from wheelchair_ppr.cli import main as cli  # the demo is one of the commands it runs through

    print(f"\n== {title}\n$ wheelchair-ppr {' '.join(argv)}", flush=True)
    t0 = time.perf_counter()
    code = cli(argv)
    if code != 0:
        sys.exit(code)
    print(f"   ({time.perf_counter() - t0:.1f} s)", flush=True)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=output_folder, default="demo-output", help="folder for the demo's files")
    parser.add_argument("--seed", type=non_negative_int, default=0)
    parser.add_argument("--steps", type=limited_int("steps"), default=600, help="primitives of the bullet rollout")
    parser.add_argument("--drive-steps", type=limited_int("steps", "drive-steps"), default=100,
                        help="primitives of the closing drive by the learned model (default 100)")


def run(args: argparse.Namespace) -> int:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    seed = str(args.seed)
    t0 = time.perf_counter()
    episodes = out / "obstacle-bullet.json"
    step(f"1. the obstacle-avoidance teacher drives the PyBullet wheelchair, {args.steps} primitives, "
         "reset points every 3 (headless)",
         ["rollout", "--sim", "bullet", "--task", "obstacle", "--steps", str(args.steps), "--seed", seed,
          "--out", str(episodes)])
    model = out / "ppr.json"
    step("2. PPR learned from the physics stream (Algorithm 1, cutoff from the data)",
         ["learn", str(episodes), "--out", str(model)])
    step("   what it learned", ["inspect", str(model)])
    baseline = out / "fsc.json"
    step("   the baseline: a 3-state controller by Baum-Welch on the same data",
         ["learn", str(episodes), "--method", "fsc", "--states", "3", "--seed", seed, "--out", str(baseline)])
    step("3. RMSD and KL against the true teacher on 20 fresh 100-step test streams",
         ["evaluate", str(model), "--task", "obstacle"])
    step("   the baseline on the same test streams", ["evaluate", str(baseline), "--task", "obstacle"])
    step("4. lockstep: bullet world against the grid abstraction, same actions and fault draws",
         ["validate", "--steps", "300", "--seed", seed, "--out", str(out / "lockstep.json")])
    step("5. pictures: the map with the trajectory",
         ["map", "--episodes", str(episodes), "--out", str(out / "map.png")])
    step("   the chair in the flat (PyBullet's software renderer)", ["render", "--seed", seed, "--out", str(out / "chair.png")])
    step(f"6. the learned PPR drives the bullet chair: {args.drive_steps} primitives, reset points every 3",
         ["drive", str(model), "--sim", "bullet", "--task", "obstacle", "--steps", str(args.drive_steps), "--seed", seed,
          "--out", str(out / "drive-bullet.json"), "--picture", str(out / "drive-bullet.png")])
    print(f"\ndemo done in {time.perf_counter() - t0:.0f} s; files in {out}/: "
          + ", ".join(sorted(p.name for p in out.iterdir())))
    return 0

