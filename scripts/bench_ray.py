"""The backends of issue 16 measured in one run, printed as one table (docs/ray.md):

0. the cores 1 and 2 busy processes obtain side by side (on an idle 2-core machine 1 and 2; on
   a shared one the ceiling of every speed-up below);
1. the time to start a local Ray (2 CPUs) and the scheduling overhead per task (no-op tasks,
   Ray and the local pool; target under 20 ms);
2. ``reproduce --figure sim --quick`` with ``--jobs 1``, the local pool on 2 jobs and Ray on
   2 CPUs (targets: Ray at least 1.7 times ``--jobs 1``, the local pool at least as fast as
   Ray), the CSVs compared byte for byte; then the CPU seconds of its parts (imports, each trial,
   the plot) and the speed-up those parts allow on 2 idle cores;
3. a realistic-noise bullet rollout of ``--primitives`` (default 10^4) on 1 and 2 workers of the
   local pool and on 2 Ray CPUs (target: 2 workers at least 1.8 times the primitives per second
   of 1), the files compared byte for byte.

The machine may be shared: beside every figure are the 1-minute load average and the cores the
run obtained (CPU seconds of this process and all its descendants, Ray's workers included and
its daemons left out, sampled every half second, over the wall seconds). A speed-up cannot exceed the cores obtained:
on a loaded machine that column says why a target was missed. Each command runs as a user runs
it, in a fresh ``wheelchair-ppr`` process (imports counted); the Ray runs join the local Ray this
benchmark starts first (its start-up is a figure of its own). The ratios are of runs made in this
one run: each command runs ``--rounds`` times (default 2), the configurations interleaved, and
the fastest round of each counts (every round's wall seconds are printed beside it; one slow
spell of a shared machine had made a single ``--jobs 1`` run take 18.8 s where it takes 10.3 to 12.2).

    python scripts/bench_ray.py [--rounds R] [--primitives N] [--trials T] [--tasks M] [--skip-reproduce] [--skip-rollout]
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from wheelchair_ppr.parallel import RAY_LOOPBACK, import_ray, run_tasks, start_ray


def noop(task):
    return task


def spin(seconds: float) -> float:
    """Busy for ``seconds`` of wall clock; returns the CPU seconds the process obtained."""
    t0, c0 = time.perf_counter(), time.process_time()
    while time.perf_counter() - t0 < seconds:
        pass
    return time.process_time() - c0


def cores_available(table: Table, seconds: float = 5.0) -> None:
    """The ceiling of any speed-up here: the cores 1 and 2 busy processes obtain side by side."""
    one = sum(run_tasks(spin, [seconds], jobs=2)) / seconds
    two = sum(run_tasks(spin, [seconds, seconds], jobs=2)) / seconds
    table.add("cores obtained by 1 / 2 busy processes", f"{one:.2f} / {two:.2f}: 2 workers can be at most "
              f"{two / one:.2f}x 1 here", ">= 1.8x (idle: 2x)", yes(two / one >= 1.8))


def load() -> str:
    return f"{os.getloadavg()[0]:.2f}"


TICK = os.sysconf("SC_CLK_TCK")


#: Ray's own daemons (started by this benchmark, so its descendants) are not any run's work.
RAY_DAEMONS = ("gcs_server", "raylet", "dashboard", "monitor.py", "ray::DashboardAgent", "ray::RuntimeEnvAgent")


def _is_ray_daemon(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as handle:
            command = handle.read(400).decode(errors="replace")
    except OSError:
        return False
    return any(name in command for name in RAY_DAEMONS)


def tree_ticks() -> dict[int, int]:
    """pid -> CPU ticks (utime + stime) of this process and every live descendant (Linux /proc),
    Ray's daemons left out (its workers counted)."""
    stats = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as handle:
                    fields = handle.read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            stats[int(entry)] = (int(fields[1]), int(fields[11]) + int(fields[12]))
    tree, grew = {os.getpid()}, True
    while grew:
        grew = False
        for pid, (ppid, _) in stats.items():
            if ppid in tree and pid not in tree:
                tree.add(pid)
                grew = True
    return {pid: stats[pid][1] for pid in tree if pid in stats and not _is_ray_daemon(pid)}


class Run:
    """Wall seconds and CPU seconds of one measured piece. The CPU seconds are of this process and
    all its descendants, sampled every 0.5 s while the piece runs (Ray's raylet does not collect
    its workers' times when they exit, so the kernel's totals for reaped children would miss
    them): a process that exits loses at most its last half second."""

    def __init__(self):
        self.wall = self.cpu = 0.0

    @property
    def cores(self) -> float:
        return self.cpu / self.wall if self.wall else 0.0

    def _sample(self) -> None:
        for pid, ticks in tree_ticks().items():
            self._last[pid] = ticks

    def _watch(self) -> None:
        while not self._stop.wait(0.5):
            self._sample()

    def __enter__(self):
        self._first = tree_ticks()
        self._last = dict(self._first)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._watch, daemon=True)
        self._thread.start()
        self._t = time.perf_counter()
        return self

    def __exit__(self, *exc):
        self.wall = time.perf_counter() - self._t
        self._stop.set()
        self._thread.join()
        self._sample()
        self.cpu = sum(t - self._first.get(pid, 0) for pid, t in self._last.items()) / TICK


def quiet(argv: list[str], ray_address: str | None = None) -> Run:
    """One command, as a user runs it: a fresh ``wheelchair-ppr`` process (its imports counted),
    output swallowed; with ``ray_address`` it joins the Ray this benchmark started. A failure
    stops the benchmark."""
    env = dict(os.environ)
    env.pop("RAY_ADDRESS", None)
    if ray_address is not None:
        env["RAY_ADDRESS"] = ray_address
        env.setdefault(*RAY_LOOPBACK)  # the driver on the loopback node the benchmark started
    with Run() as run:
        done = subprocess.run([sys.executable, "-m", "wheelchair_ppr", *argv], env=env, capture_output=True, text=True)
    if done.returncode != 0:
        sys.exit(f"wheelchair-ppr {' '.join(argv)} exited {done.returncode}: {done.stderr.strip()[-2000:]}")
    return run


def csvs(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.glob("*.csv"))}


class Table:
    def __init__(self):
        self.rows: list[tuple[str, ...]] = []

    def add(self, what: str, value: str, target: str = "", met: str = "", run: Run | None = None) -> None:
        cores = f"{run.cores:.2f}" if run is not None else ""
        self.rows.append((what, value, target, met, load(), cores))
        print(f"  {what}: {value}  (load {self.rows[-1][-2]}, cores {cores or '-'})", file=sys.stderr, flush=True)

    def print(self) -> None:
        head = ("measurement", "figure", "target", "met", "load (1 min)", "cores obtained")
        widths = [max(len(r[i]) for r in [head, *self.rows]) for i in range(6)]
        for r in [head, tuple("-" * w for w in widths), *self.rows]:
            print("| " + " | ".join(c.ljust(w) for c, w in zip(r, widths)) + " |")


def lpt(costs: list[float], workers: int) -> float:
    """The makespan of longest-first scheduling (what the pool and Ray do with tasks submitted
    longest first) of ``costs`` on ``workers``."""
    loads = [0.0] * workers
    for c in sorted(costs, reverse=True):
        loads[loads.index(min(loads))] += c
    return max(loads)


def import_cpu(module: str) -> float:
    """CPU seconds of a fresh Python that imports ``module`` (what every worker pays first)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    subprocess.run([sys.executable, "-c", f"import {module}"], check=True, capture_output=True)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def parts(table: Table, trials_option: int | None) -> None:
    """Where ``reproduce --figure sim --quick`` spends its CPU, and the speed-up those parts allow
    on 2 idle cores (Amdahl): the command's imports and the plot are serial, each worker imports
    the package before its first trial, and the trials are placed longest first."""
    from wheelchair_ppr.experiments import FIGURES

    fig = FIGURES["sim"]
    command = import_cpu("wheelchair_ppr.commands.reproduce")
    worker = command  # a worker imports the same modules to run a trial
    trials, rows = [], []
    plan = fig.plan_with_trials(fig.quick, trials_option)
    for task in sorted(fig.tasks(plan), key=lambda t: -fig.cost(t)):
        t0 = time.process_time()
        rows.extend(fig.trial(task))
        trials.append(time.process_time() - t0)
    t0 = time.process_time()
    fig.plot(rows, Path(tempfile.mkdtemp(prefix="bench-ray-plot-")) / "figuresim.png")
    plot = time.process_time() - t0
    serial = command + sum(trials) + plot
    two = command + worker + lpt(trials, 2) + plot
    shown = ", ".join(f"{t:.1f}" for t in trials[:8]) + (", ..." if len(trials) > 8 else "")
    table.add("  its CPU: imports, trials, plot", f"{command:.1f} s + [{shown}] = {sum(trials):.1f} s + {plot:.1f} s")
    table.add("  speed-up those parts allow on 2 idle cores", f"{serial / two:.2f}x (trials alone {sum(trials) / lpt(trials, 2):.2f}x)",
              ">= 1.7x", yes(serial / two >= 1.7))


def rounds(count: int, commands: dict) -> dict[str, list[Run]]:
    """Each command ``count`` times, interleaved (all once, then all again, ...), so that a slow
    spell of a shared machine falls on every configuration alike rather than on one."""
    runs: dict[str, list[Run]] = {name: [] for name in commands}
    for r in range(count):
        for name, command in commands.items():
            runs[name].append(command(r))
    return runs


def backends(count: int, base: list[str], workers: str, stem: Path, suffix: str, address: str) -> dict[str, list[Run]]:
    """``base`` on 1 worker (``workers`` is the command's option for them), 2 of the local pool
    and 2 Ray CPUs, each ``count`` times (:func:`rounds`); the outputs ``{stem}-{one|pool|ray}-{round}{suffix}``."""
    configurations = {"one": ([workers, "1"], None), "pool": ([workers, "2"], None),
                      "ray": ([workers, "2", "--backend", "ray"], address)}
    return rounds(count, {name: (lambda r, name=name, extra=extra, at=at:
                                 quiet([*base, *extra, "--out", f"{stem}-{name}-{r}{suffix}"], at))
                          for name, (extra, at) in configurations.items()})


def fastest(runs: list[Run]) -> Run:
    """The round with the least wall time: what the configuration costs when nothing else runs
    (the other rounds' excess is the machine's, not the command's; as ``timeit`` takes the least)."""
    return min(runs, key=lambda run: run.wall)


def walls(runs: list[Run]) -> str:
    return "" if len(runs) < 2 else "; rounds " + ", ".join(f"{run.wall:.1f}" for run in runs)


def yes(ok: bool) -> str:
    return "yes" if ok else "**no**"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--primitives", type=int, default=10_000, help="bullet rollout length (default 10^4)")
    parser.add_argument("--tasks", type=int, default=400, help="no-op tasks for the overhead (default 400)")
    parser.add_argument("--trials", type=int, default=None,
                        help="reproduce --trials T on the quick figure (default: the quick figure as it is)")
    parser.add_argument("--rounds", type=int, default=2,
                        help="runs of each timed command, interleaved; the fastest counts (default 2)")
    parser.add_argument("--skip-reproduce", action="store_true")
    parser.add_argument("--skip-rollout", action="store_true")
    args = parser.parse_args(argv)
    if args.rounds < 1:
        parser.error(f"--rounds must be at least 1, got {args.rounds}")
    ray = import_ray(local=True)
    print(f"machine: {os.cpu_count()} cores, load average {' '.join(f'{x:.2f}' for x in os.getloadavg())} "
          f"at the start; Ray {ray.__version__}, Python {sys.version.split()[0]}", flush=True)
    table = Table()
    work = Path(tempfile.mkdtemp(prefix="bench-ray-"))
    cores_available(table)

    with Run() as start:
        start_ray(2)
    ray_start = start.wall
    address = ray.get_runtime_context().gcs_address
    table.add("start a local Ray (2 CPUs)", f"{ray_start:.1f} s")
    run_tasks(noop, list(range(8)), backend="ray", jobs=2)  # the workers up
    with Run() as over:
        run_tasks(noop, list(range(args.tasks)), backend="ray", jobs=2)
    per_task = over.wall / args.tasks
    table.add(f"Ray overhead per task ({args.tasks} no-op tasks)", f"{1000 * per_task:.2f} ms", "< 20 ms",
              yes(per_task < 0.020))
    with Run() as over:
        run_tasks(noop, list(range(args.tasks)), jobs=2)
    table.add(f"local pool, {args.tasks} no-op tasks incl. starting 2 workers", f"{over.wall:.2f} s "
              f"({1000 * over.wall / args.tasks:.2f} ms per task)")

    if not args.skip_reproduce:
        base = ["reproduce", "--figure", "sim", "--quick", *(["--trials", str(args.trials)] if args.trials else [])]
        runs = backends(args.rounds, base, "--jobs", work / "figure", "", address)
        r1, rp, rr = fastest(runs["one"]), fastest(runs["pool"]), fastest(runs["ray"])
        serial, pool, on_ray = r1.wall, rp.wall, rr.wall
        table.add(f"{' '.join(base)}, --jobs 1", f"{serial:.1f} s ({r1.cpu:.1f} CPU s{walls(runs['one'])})", run=r1)
        table.add("  local pool, --jobs 2", f"{pool:.1f} s ({rp.cpu:.1f} CPU s{walls(runs['pool'])}) = "
                  f"{serial / pool:.2f}x --jobs 1", run=rp)
        table.add("  Ray, 2 CPUs (the Ray started above)", f"{on_ray:.1f} s ({rr.cpu:.1f} CPU s{walls(runs['ray'])}) = "
                  f"{serial / on_ray:.2f}x --jobs 1", ">= 1.7x", yes(serial / on_ray >= 1.7), run=rr)
        table.add("  Ray, counting its start", f"{on_ray + ray_start:.1f} s = {serial / (on_ray + ray_start):.2f}x --jobs 1")
        table.add("  local pool against Ray", f"{on_ray / pool:.2f}x Ray's speed", ">= 1x", yes(pool <= on_ray))
        outputs = [csvs(work / f"figure-{c}-{r}") for r in range(args.rounds) for c in runs]
        same = outputs[0] != {} and all(o == outputs[0] for o in outputs)
        table.add("  CSVs byte-identical (jobs 1, pool, Ray; every round)", yes(same), "yes", yes(same))
        parts(table, args.trials)

    if not args.skip_rollout:
        n = args.primitives
        base = ["rollout", "--sim", "bullet", "--task", "obstacle", "--steps", str(n), "--seed", "0",
                "--noise", "realistic"]
        runs = backends(args.rounds, base, "--workers", work / "rollout", ".json", address)
        r1, r2, rr = fastest(runs["one"]), fastest(runs["pool"]), fastest(runs["ray"])
        one, two, on_ray = r1.wall, r2.wall, rr.wall
        table.add(f"bullet rollout, {n} primitives realistic, 1 worker",
                  f"{one:.1f} s ({r1.cpu:.1f} CPU s{walls(runs['one'])}), {n / one:.1f} primitives/s", run=r1)
        table.add("  2 workers, local pool", f"{two:.1f} s ({r2.cpu:.1f} CPU s{walls(runs['pool'])}), {n / two:.1f} primitives/s"
                  f" = {one / two:.2f}x", ">= 1.8x", yes(one / two >= 1.8), run=r2)
        table.add("  2 workers, Ray", f"{on_ray:.1f} s ({rr.cpu:.1f} CPU s{walls(runs['ray'])}), {n / on_ray:.1f} primitives/s"
                  f" = {one / on_ray:.2f}x", ">= 1.8x", yes(one / on_ray >= 1.8), run=rr)
        # Amdahl for this command: the parent's start-up is serial, each worker starts up (imports the
        # package) before its first block, and the blocks split evenly over the two workers.
        start = import_cpu("wheelchair_ppr.commands.rollout")
        worker = import_cpu("sim.bullet.rollout")
        bound = one / (start + worker + (one - start) / 2)
        table.add("  speed-up its serial parts allow on 2 idle cores",
                  f"{bound:.2f}x (start-up {start:.1f} s, a worker's {worker:.1f} s, blocks {one - start:.1f} s)",
                  ">= 1.8x", yes(bound >= 1.8))
        files = [(work / f"rollout-{c}-{r}.json").read_bytes() for r in range(args.rounds) for c in runs]
        same = all(f == files[0] for f in files)
        table.add("  files byte-identical (1, 2 workers, Ray; every round)", yes(same), "yes", yes(same))

    ray.shutdown()
    print()
    table.print()
    print(f"\n(outputs in {work}; command: python scripts/bench_ray.py{' ' + ' '.join(argv or sys.argv[1:]) if (argv or sys.argv[1:]) else ''})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
