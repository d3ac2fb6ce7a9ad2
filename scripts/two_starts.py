"""Where does the refinement's second start win, and how far behind is it where it loses? The
measurement behind ``learning.ppr_refine.ABANDON_RATIO``.

The default learner refines each PPR from two starts, the counting model after its refit and the
plain least squares before it, and keeps the one with the higher training likelihood
(``learning.ppr_refine.refine_from_two_starts``). The second is abandoned when, after
``ABANDON_AFTER`` L-BFGS iterations, its objective is still above ``ABANDON_RATIO`` times the
first start's final loss. Here every second start runs to its end (the screen switched off), and
for each one this prints what the screen would have seen: its objective after ``ABANDON_AFTER``
iterations over the first start's final loss (the ratio), whether it won, and so whether the
screen would have changed the model (a winner above the ratio) and how many iterations it saves.

The same ratio ends the rank scan (``learning.ppr_select.select_rank``): from 3 core tests on,
a first start still above ``ABANDON_RATIO`` times the smallest loss of the refined models of
fewer core tests after ``ABANDON_AFTER`` iterations stops it. Here the scan runs on, and for each
of its refinements of 3 or more core tests this prints that ratio and the iterations of both
starts an ended scan would not run. (Whether a model changes is `scripts/model_digests.py
--compare` against the checkout without the screens.)

The data sets: ``digests``, those of scripts/model_digests.py (whole routes, segments, the family
at 1000 and 3000 steps, obstacle streams); ``memory``, the memory bench's (the family at 6000 and
30,000 steps, the variants at 1000 to 10,000, two training sets each).

    .venv/bin/python scripts/two_starts.py --sets memory
    .venv/bin/python scripts/two_starts.py --sets digests --json two-starts.json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def measure(which: str) -> tuple[list[dict], list[dict]]:
    """Every second start and every rank-scan refinement of 3 or more core tests, run to its end."""
    import learning.ppr_learn as ppr_learn
    import learning.ppr_refine as ppr_refine
    import learning.ppr_select as ppr_select
    from learning.ppr_learn import PPRLearner

    sys.path.insert(0, str(Path(__file__).resolve().parent))  # its sibling, from any folder
    from model_digests import data_sets, memory_sets

    sets = (data_sets() if which == "digests"
            else ((name, data) for name, data, _scored in memory_sets()))
    after, ratio = ppr_refine.ABANDON_AFTER, ppr_refine.ABANDON_RATIO
    plain_refine, plain_two = ppr_refine.refine, ppr_refine.refine_from_two_starts
    plain_candidate = ppr_select._rank_candidate
    seconds: list[dict] = []
    scans: list[dict] = []
    state: dict = {}

    def traced(*args, **kwargs):
        kwargs.pop("abandon_above", None)  # every run to its end
        trace: list[float] = []
        out = plain_refine(*args, trace=trace, **kwargs)
        state["runs"].append((trace, out))
        return out

    def two(tree, columns, initial, m_oaq, max_history, max_iter, abandon_above=None):
        state["runs"] = []
        out = plain_two(tree, columns, initial, m_oaq, max_history, max_iter)
        (first_trace, first), *rest = state["runs"]
        if rest:
            trace, second = rest[0]
            seconds.append({"set": name, "core_tests": len(columns),
                            "ratio": trace[after - 1] / -first.train_ll if len(trace) >= after else None,
                            "won": second.train_ll > first.train_ll, "iterations": second.iterations})
        state["first"] = (first_trace, [run[1].iterations for run in state["runs"]])
        return out

    def candidate(fit_tree, columns, r, max_history, refit_iterations, refine_iterations, refine_on,
                  abandon_above=None):
        state.pop("first", None)
        out = plain_candidate(fit_tree, columns, r, max_history, refit_iterations, refine_iterations, refine_on)
        if abandon_above is not None:  # the scan's screen applies: 3 or more core tests
            trace, iterations = state["first"]
            scans.append({"set": name, "core_tests": r,
                          "ratio": trace[after - 1] / (abandon_above / ratio) if len(trace) >= after else None,
                          "iterations": sum(iterations)})
        return out

    ppr_refine.refine = traced
    ppr_select.refine_from_two_starts = ppr_learn.refine_from_two_starts = two
    ppr_select._rank_candidate = candidate
    try:
        for name, data in sets:
            start, scan_start = len(seconds), len(scans)
            PPRLearner().fit(data)
            mine, scan = seconds[start:], scans[scan_start:]
            print(f"{name:<28} second starts {len(mine):>2}, won {sum(r['won'] for r in mine):>2}, "
                  f"would be abandoned {sum(r['ratio'] is not None and r['ratio'] > ratio for r in mine):>2}; "
                  f"scan refinements of 3+ core tests {len(scan):>2}, would end the scan "
                  f"{sum(r['ratio'] is not None and r['ratio'] > ratio for r in scan):>2}", flush=True)
    finally:
        ppr_refine.refine = plain_refine
        ppr_select.refine_from_two_starts = ppr_learn.refine_from_two_starts = plain_two
        ppr_select._rank_candidate = plain_candidate
    return seconds, scans


def scan_summary(rows: list[dict], after: int, ratio: float) -> None:
    seen = [r for r in rows if r["ratio"] is not None]
    ended = [r for r in seen if r["ratio"] > ratio]
    print(f"rank-scan refinements of 3 or more core tests: {len(rows)}, {len(seen)} beyond {after} iterations; "
          f"first start over the best refined loss of fewer core tests after {after} iterations: "
          + (f"{min(r['ratio'] for r in seen):.2f} to {max(r['ratio'] for r in seen):.2f}" if seen else "none"))
    print(f"scans ended at ratio {ratio:g}: {len(ended)} refinements, {sum(r['iterations'] for r in ended)} "
          f"iterations of both starts")


def summary(rows: list[dict], after: int, ratio: float) -> None:
    seen = [r for r in rows if r["ratio"] is not None]
    won = [r for r in seen if r["won"]]
    lost = [r for r in seen if not r["won"]]
    cut = [r for r in lost if r["ratio"] > ratio]
    changed = [r for r in won if r["ratio"] > ratio]
    print(f"second starts: {len(rows)}, {len(seen)} of them beyond {after} iterations; won {len(won)}")
    if won:
        top = max(won, key=lambda r: r["ratio"])
        print(f"winners' largest ratio after {after} iterations: {top['ratio']:.3f} ({top['set']}, "
              f"{top['core_tests']} core tests)")
    if lost:
        print(f"losers' ratios: {min(r['ratio'] for r in lost):.2f} to {max(r['ratio'] for r in lost):.2f}")
    print(f"abandoned at ratio {ratio:g}: {len(cut)} losers, saving {sum(r['iterations'] - after for r in cut)} "
          f"iterations; winners abandoned (models changed): {len(changed)}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sets", choices=("digests", "memory"), default="memory")
    parser.add_argument("--json", metavar="FILE", help="also write every second start's and scan refinement's row")
    args = parser.parse_args(argv)
    import learning.ppr_refine as ppr_refine
    from learning.fileio import atomic_write_text
    from wheelchair_ppr.parallel import one_blas_thread

    after, ratio = ppr_refine.ABANDON_AFTER, ppr_refine.ABANDON_RATIO
    with one_blas_thread():
        rows, scans = measure(args.sets)
    summary(rows, after, ratio)
    scan_summary(scans, after, ratio)
    if args.json:
        atomic_write_text(args.json, json.dumps({"second_starts": rows, "scans": scans}, indent=0) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
