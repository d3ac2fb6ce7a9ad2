"""``wheelchair-ppr results``: the README's results tables, from the CSVs ``reproduce`` wrote."""

from __future__ import annotations

import argparse

from learning.errors import UserInputError
from wheelchair_ppr.commands.common import input_folder
from wheelchair_ppr.commands.reproduce import read_csv
from wheelchair_ppr.experiments import FIGURES

NAME = "results"
HELP = "print the results tables (Markdown) of the figures whose CSVs a folder holds"
#: The arguments naming files the command reads and writes (the rule for outputs, in cli.py).
INPUTS = ("folder",)
OUTPUTS = ()


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("folder", type=input_folder, help="the --out folder of reproduce")


def run(args: argparse.Namespace) -> int:
    if not args.folder.is_dir():
        raise UserInputError(f"{args.folder}: not a folder")
    printed = 0
    for key, fig in FIGURES.items():
        path = args.folder / f"figure{key}.csv"
        if not path.exists():
            continue
        rows = read_csv(path, key)
        if not rows:
            raise UserInputError(f"{path}: a header and no rows")
        lines = fig.table(rows)
        if len(lines) <= 2:
            metrics = ", ".join(sorted({r["metric"] for r in rows}))
            raise UserInputError(f"{path}: no row is of a metric figure {key}'s table reports (the file's: {metrics})")
        print(f"#### {fig.title}\n")
        print("\n".join(lines))
        print()
        printed += 1
    if not printed:
        raise UserInputError(f"{args.folder}: no figure CSVs (run `wheelchair-ppr reproduce --out {args.folder}` first)")
    return 0
