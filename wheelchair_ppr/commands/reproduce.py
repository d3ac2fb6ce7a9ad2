"""``wheelchair-ppr reproduce``: the paper's figures, each a CSV of every trial and a PNG."""

from __future__ import annotations

import argparse
import csv
import io
import math
import os
import sys
import time
from pathlib import Path

from learning.errors import UserInputError
from learning.fileio import MAX_FILE_BYTES, announce, atomic_write_text
from wheelchair_ppr.commands.common import LIMITS, limited_int, output_folder, progress_bar
from wheelchair_ppr.experiments import FIGURES, PAPER_FIGURES
from wheelchair_ppr.parallel import TaskFailed, add_backend_arguments, check_backend, run_tasks

NAME = "reproduce"
HELP = "run the paper's experiments (Figures 3-7) and write a CSV and a PNG per figure"
#: The arguments naming files the command reads and writes (the rule for outputs, in cli.py).
INPUTS = ()
OUTPUTS = ()
COLUMNS = ["figure", "method", "size", "trial", "seed", "metric", "value"]
CHOICES = (*FIGURES, "all")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--figure", choices=CHOICES, default="all",
                        help="3-7 or all (the paper's figures on the grid), or sim (learning from the physics stream)")
    parser.add_argument("--out", type=output_folder, required=True, metavar="DIR", help="folder for the CSVs and PNGs (created)")
    parser.add_argument("--trials", type=limited_int("trials"), help="trials per size (default 20; --quick: fewer)")
    parser.add_argument("--jobs", type=limited_int("jobs"), default=min(os.cpu_count() or 1, LIMITS["jobs"][1]),
                        help="worker processes, or the CPUs of a local Ray (default: the machine's cores)")
    add_backend_arguments(parser)
    parser.add_argument("--quick", action="store_true", help="a small version for a first look (under a minute)")


def tasks_for(keys: list[str], quick: bool, trials: int | None) -> list[tuple[str, object]]:
    """(figure key, task) of every trial the figures need, the longest first so that the pool's last
    minutes are not one slow trial."""
    out = []
    for key in keys:
        fig = FIGURES[key]
        plan = fig.plan_with_trials(fig.quick if quick else fig.full, trials)
        out.extend((key, task) for task in fig.tasks(plan))
    return sorted(out, key=lambda t: -FIGURES[t[0]].cost(t[1]))


def _run(job: tuple[str, object]) -> list[dict]:
    key, task = job
    return FIGURES[key].trial(task)


def trial_name(job: tuple[str, object]) -> str:
    """How a failed trial is named: its figure, its task and the seed its rows carry."""
    key, task = job
    return f"figure {key} trial {task!r} (seed {FIGURES[key].seed(task)})"


def write_csv(path: Path, rows: list[dict]) -> None:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=COLUMNS, lineterminator="\n")
    writer.writeheader()
    for r in sorted(rows, key=lambda r: (r["method"], r["size"], r["trial"], r["metric"])):
        writer.writerow({**r, "value": repr(r["value"])})
    atomic_write_text(path, buffer.getvalue())


def read_csv(path: Path, figure: str | None = None) -> list[dict]:
    """A figure CSV written by :func:`write_csv` (of ``figure``, when given: a row of another
    figure is refused); a malformed one is a :class:`UserInputError` naming the file, the line
    and the column. A leading byte-order mark (a spreadsheet's export) is allowed."""
    rows = []
    try:
        with open(path, "rb") as raw:  # at most one byte past the limit: a link to a device has no size
            data = raw.read(MAX_FILE_BYTES + 1)
        if len(data) > MAX_FILE_BYTES:
            raise UserInputError(f"{path}: more than the limit of {MAX_FILE_BYTES:,} bytes")
        with io.StringIO(data.decode("utf-8-sig"), newline="") as handle:
            reader = csv.DictReader(handle)
            if reader.fieldnames is None or set(COLUMNS) - set(reader.fieldnames):
                raise UserInputError(f"{path}:1: expected the columns {', '.join(COLUMNS)}")
            for r in reader:
                where = f"{path}:{reader.line_num}"
                if None in r or None in r.values():
                    raise UserInputError(f"{where}: expected {len(reader.fieldnames)} fields, as the header has")
                try:
                    rows.append({**r, "figure": int(r["figure"]) if r["figure"].isdigit() else r["figure"],
                                 "size": int(r["size"]), "trial": int(r["trial"]), "seed": int(r["seed"]),
                                 "value": float(r["value"])})
                except (TypeError, ValueError):
                    raise UserInputError(f"{where}: size, trial and seed must be whole numbers and "
                                         "value a number") from None
                if not math.isfinite(rows[-1]["value"]):
                    raise UserInputError(f"{where}: value must be a finite number, got {r['value']}")
                if rows[-1]["size"] < 1 or rows[-1]["trial"] < 0 or rows[-1]["seed"] < 0:
                    raise UserInputError(f"{where}: size must be at least 1, trial and seed at least 0")
                if figure is not None and str(rows[-1]["figure"]) != figure:
                    raise UserInputError(f"{where}: a row of figure {r['figure']} in figure {figure}'s file")
    except UnicodeDecodeError:
        raise UserInputError(f"{path}: not UTF-8 text") from None
    except csv.Error as exc:
        raise UserInputError(f"{path}: not CSV ({exc})") from None
    return rows


def wanted_figures(choice: str) -> list[str]:
    """The figures a ``--figure`` choice writes: ``all`` is the paper's; a figure that reads another's
    runs brings that one along (3 and 4 are the same runs)."""
    keys = list(PAPER_FIGURES) if choice == "all" else [choice]
    runners = {FIGURES[k].runner for k in keys}
    return [k for k in FIGURES if k in keys or FIGURES[k].runner in runners]


def run(args: argparse.Namespace) -> int:
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UserInputError(f"--out {out}: is a file, not a folder")
    check_backend(args.backend, args.address)
    wanted = wanted_figures(args.figure)
    tasks = tasks_for(sorted({FIGURES[k].runner for k in wanted}), args.quick, args.trials)
    t0 = time.perf_counter()
    # the trials' rows in task order whatever order they finish in: the same CSVs on every backend
    try:
        with progress_bar(len(tasks), "reproduce", unit="trial") as bar:
            results = run_tasks(_run, tasks, backend=args.backend, jobs=args.jobs, address=args.address,
                                progress=bar.update, name=trial_name)
    except TaskFailed as exc:
        print(f"wheelchair-ppr reproduce: error: {exc}", file=sys.stderr)
        return 1
    rows = [r for result in results for r in result]
    # written only now that every trial is in: an interrupted or failed run writes nothing
    out.mkdir(parents=True, exist_ok=True)
    for key in wanted:
        mine = [r for r in rows if str(r["figure"]) == key]
        csv_path, png_path = out / f"figure{key}.csv", out / f"figure{key}.png"
        write_csv(csv_path, mine)
        FIGURES[key].plot(mine, png_path)
        announce(f"wrote {csv_path} ({len(mine)} rows) and {png_path}")
    where = args.backend if args.backend == "local" else f"ray{' at ' + args.address if args.address else ''}"
    print(f"{len(tasks)} trials in {time.perf_counter() - t0:.0f} s with {args.jobs} jobs ({where})")
    return 0
