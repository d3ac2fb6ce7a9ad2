"""Every parallel job of the command line in one place: a local process pool or Ray.

:func:`map_tasks` runs ``fn(task)`` for every task and yields ``(index, result)`` as tasks finish;
:func:`run_tasks` returns the results in task order. A task's result depends on the task alone
(every random draw is seeded from it), so merging the results in task order gives the same output
on every backend and with any number of workers (docs/ray.md).

Backends:

- ``local`` with ``jobs == 1``: in this process, one task after another.
- ``local`` with ``jobs > 1``: a pool of spawned worker processes, one BLAS thread each.
- ``ray``: one Ray task per task, on a local Ray started for the run (``jobs`` CPUs, loopback
  only, no dashboard) or on the cluster at ``address`` (or ``RAY_ADDRESS``).

A task that raises, or whose worker process dies, is run once more; a second failure stops the
run with :class:`TaskFailed`, which names the task. Ctrl-C cancels the tasks still running
(``ray.cancel`` on Ray, the worker processes ended on the pool) and re-raises
:class:`KeyboardInterrupt`: the callers write their outputs only after the last task.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import signal
import sys
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from typing import Any

from learning.errors import UserInputError

BACKENDS = ("local", "ray")
#: One BLAS thread per worker: the workers already fill the cores, and threaded BLAS on small
#: matrices stalls a loaded machine. Spawned workers read these at numpy's import.
BLAS_THREADS = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def _limit_blas():
    """One BLAS thread from here on: threadpoolctl's limit on the libraries loaded already, and
    the variables that one loaded later reads at its load (scipy's own OpenBLAS comes with
    scipy.linalg). Returns the limit (``restore_original_limits()`` undoes it)."""
    from threadpoolctl import threadpool_limits

    os.environ.update(BLAS_THREADS)
    return threadpool_limits(limits=1, user_api="blas")


def _default_blas_variables() -> None:
    """The BLAS variables for processes started from here (pool workers, a local Ray's), unless
    the caller set them."""
    for var, value in BLAS_THREADS.items():
        os.environ.setdefault(var, value)


@contextmanager
def one_blas_thread():
    """The block runs numpy's and scipy's BLAS on one thread, as every worker does: a threaded
    BLAS sums in another order, and the learners' discrete choices (core tests, held-out picks)
    follow the last bits, so a model or a CSV would depend on the machine's cores and on
    ``--jobs``. The variables are restored after the block."""
    saved = {var: os.environ.get(var) for var in BLAS_THREADS}
    try:
        with _limit_blas():  # threadpoolctl's limit restores the libraries' threads on exit
            yield
    finally:
        for var, value in saved.items():
            if value is None:
                os.environ.pop(var, None)
            else:
                os.environ[var] = value


#: Read by Ray at its import: a Ray started here listens on loopback only (Ray's own switch for a
#: one-machine Ray; a cluster is joined with --address or RAY_ADDRESS instead).
RAY_LOOPBACK = ("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
#: Read by the raylet a local Ray starts: its workers run at the command's own priority. Ray's
#: default is nice 15 (so that they yield to its daemons), and then on a shared machine a run's
#: tasks yield to every other process: `reproduce --figure sim --quick` beside two busy processes
#: took 268-303 s on Ray against 35-37 s at nice 0 and 20-22 s on the local pool (docs/ray.md).
#: A cluster keeps its own setting; RAY_worker_niceness set by the user wins.
RAY_WORKER_NICENESS = ("RAY_worker_niceness", "0")
INSTALL_RAY = "--backend ray needs Ray, which is not installed: pip install 'wheelchair-ppr[ray]' (or pip install 'ray>=2.9')"


class TaskFailed(RuntimeError):
    """A task failed on its retry too; ``str()`` names it and says why."""

    def __init__(self, name: str, cause: str):
        super().__init__(f"{name} failed twice: {cause}")
        self.name = name
        self.cause = cause


def add_backend_arguments(parser) -> None:
    """``--backend`` and ``--address``, as every parallel command takes them."""
    parser.add_argument("--backend", choices=BACKENDS, default="local",
                        help="local: a process pool on this machine (default); ray: Ray tasks (pip install 'wheelchair-ppr[ray]')")
    parser.add_argument("--address", metavar="ADDR", default=None,
                        help="with --backend ray: the Ray cluster to join (default: $RAY_ADDRESS, else a local Ray with --jobs or --workers CPUs)")


def import_ray(local: bool = False):
    """The ``ray`` module, or a :class:`UserInputError` saying how to install it. ``local``: the
    Ray this process may start is for this machine alone (loopback), when ray is imported first here."""
    if local and "ray" not in sys.modules:
        os.environ.setdefault(*RAY_LOOPBACK)
    try:
        import ray
    except ImportError:
        raise UserInputError(INSTALL_RAY) from None
    return ray


#: Seconds to wait for a Ray head's port to answer before saying it cannot be reached (ray.init
#: itself retries an unreachable address for minutes, printing only its client's time-outs).
RAY_CONNECT_SECONDS = 10.0


def ray_address(address: str | None) -> str | None:
    """The Ray cluster a run joins: ``--address``, else ``$RAY_ADDRESS``; None for a local Ray."""
    return address or os.environ.get("RAY_ADDRESS") or None


def check_backend(backend: str, address: str | None) -> None:
    """Fail before any work when the backend cannot run (Ray missing, --address without Ray, a
    HOST:PORT address whose port does not answer)."""
    if backend not in BACKENDS:
        raise UserInputError(f"--backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    if backend == "ray":
        address = ray_address(address)
        if address is not None:
            check_ray_address(address)
        import_ray(local=address is None)
    elif address is not None:
        raise UserInputError("--address is for --backend ray")


def check_ray_address(address: str, seconds: float = RAY_CONNECT_SECONDS) -> None:
    """A ``HOST:PORT`` (or ``ray://HOST:PORT``) address must answer on its port; ``auto`` and
    other forms are left to Ray."""
    import socket

    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not host or not port.isdigit():
        return
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=seconds).close()
    except OSError as exc:
        raise UserInputError(f"cannot reach the Ray head at {address} ({exc.strerror or exc}); "
                             "is the cluster started (ray start --head)?") from None


def start_ray(jobs: int, address: str | None = None) -> bool:
    """Start (or join) Ray for a run unless it is running already; True when this call started it
    (the caller then shuts it down). A local Ray gets ``jobs`` CPUs on loopback, no dashboard,
    and workers at this process's priority (``RAY_WORKER_NICENESS``)."""
    address = ray_address(address)
    ray = import_ray(local=address is None)
    if ray.is_initialized():
        return False
    # No runtime_env: a job-wide one makes Ray start new workers for it instead of using the ones
    # it starts with (a first pair of tasks 0.9 s against 0.13 s, and ray.init 3.5 s against
    # 2.7 s, measured on this machine); each task pins its own BLAS instead (_call_pinned)
    options: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False,
                               "logging_level": logging.WARNING}
    try:
        if address is None:
            os.environ.setdefault(*RAY_WORKER_NICENESS)
            _default_blas_variables()  # the local Ray's workers start with them
            ray.init(num_cpus=jobs, **options)
        else:
            ray.init(address=address, **options)
    except (ConnectionError, ValueError, RuntimeError) as exc:
        where = f"the Ray cluster at {address}" if address else "a local Ray"
        raise UserInputError(f"cannot start {where}: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}") from None
    return True


def map_tasks(fn: Callable[[Any], Any], tasks: Sequence, backend: str = "local", jobs: int = 1,
              address: str | None = None, progress: Callable[[int], Any] | None = None,
              weight: Callable[[Any], int] = lambda task: 1, name: Callable[[Any], str] = repr,
              retries: int = 1) -> Iterator[tuple[int, Any]]:
    """Yield ``(index, fn(tasks[index]))`` for every task, in the order the tasks finish.

    Parameters
    ----------
    fn : callable
        A module-level function (workers import it by name), ``task -> result``.
    tasks : sequence
        Picklable tasks, submitted in this order.
    backend : {"local", "ray"}
    jobs : int
        Worker processes of the local pool (1: in this process), or CPUs of a local Ray.
    address : str, optional
        The Ray cluster to join (``--backend ray``); default ``$RAY_ADDRESS``, else a local Ray.
    progress : callable, optional
        Called with ``weight(task)`` as each task finishes (a tqdm bar's ``update``).
    name : callable
        ``task -> str`` for the error of a task that failed twice.
    retries : int
        Runs of a failed task after its first (default 1).
    """
    check_backend(backend, address)
    if backend == "ray":
        runner = _ray(fn, tasks, jobs, address, name, retries)
    elif jobs == 1:
        runner = _serial(fn, tasks, name, retries)
    else:
        runner = _pool(fn, tasks, jobs, name, retries)
    try:
        for index, result in runner:
            if progress is not None:
                progress(weight(tasks[index]))
            yield index, result
    finally:
        runner.close()


def run_tasks(fn: Callable[[Any], Any], tasks: Sequence, **options) -> list:
    """``[fn(task) for task in tasks]`` through :func:`map_tasks`: results in task order."""
    results: list = [None] * len(tasks)
    for index, result in map_tasks(fn, tasks, **options):
        results[index] = result
    return results


def _describe(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[-1]}" if text else type(exc).__name__


def _serial(fn, tasks, name, retries) -> Iterator[tuple[int, Any]]:
    for index, task in enumerate(tasks):
        for attempt in range(retries + 1):
            try:
                result = fn(task)
                break
            except Exception as exc:
                if attempt == retries:
                    raise TaskFailed(name(task), _describe(exc)) from exc
        yield index, result


def _ignore_sigint() -> None:
    # the parent handles Ctrl-C (the terminal sends it to the whole process group) and ends the workers
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _pool(fn, tasks, jobs, name, retries) -> Iterator[tuple[int, Any]]:
    _default_blas_variables()
    context = multiprocessing.get_context("spawn")

    def new_pool() -> ProcessPoolExecutor:
        return ProcessPoolExecutor(max_workers=jobs, mp_context=context, initializer=_ignore_sigint)

    pool = new_pool()
    failures = [0] * len(tasks)
    pending = {pool.submit(fn, task): index for index, task in enumerate(tasks)}
    finished = False
    try:
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            retry, broken = [], False
            for future in done:
                index = pending.pop(future)
                try:
                    result = future.result()
                except BrokenProcessPool as exc:
                    # a worker died (a crash, the kernel's OOM killer): the pool fails every task
                    # it held; each is charged one failure, the survivors run again in a new pool
                    broken = True
                    failures[index] += 1
                    if failures[index] > retries:
                        raise TaskFailed(name(tasks[index]), "its worker process died (or one running beside it did)") from exc
                    retry.append(index)
                except Exception as exc:
                    failures[index] += 1
                    if failures[index] > retries:
                        raise TaskFailed(name(tasks[index]), _describe(exc)) from exc
                    retry.append(index)
                else:
                    yield index, result
            if broken:  # the tasks the broken pool still held fail the same way
                for index in [pending.pop(f) for f in list(pending)]:
                    failures[index] += 1
                    if failures[index] > retries:
                        raise TaskFailed(name(tasks[index]), "its worker process died (or one running beside it did)")
                    retry.append(index)
                pool.shutdown(wait=True)
                pool = new_pool()
            for index in sorted(retry):
                pending[pool.submit(fn, tasks[index])] = index
        finished = True
    finally:
        if finished:
            pool.shutdown(wait=True)
        else:  # Ctrl-C, a failed task, or the caller stopped reading: end the workers now
            processes = list((getattr(pool, "_processes", None) or {}).values())  # gone after shutdown
            manager = getattr(pool, "_executor_manager_thread", None)
            for process in processes:
                process.terminate()
            pool.shutdown(wait=False, cancel_futures=True)
            for process in processes:
                process.join(5)
                if process.is_alive():
                    process.kill()
                    process.join(5)
            # The pool's manager thread closes its wake-up pipe once it sees the workers gone; the
            # interpreter's exit hook writes to that pipe without a lock (CPython 3.11), so an exit
            # while the thread is still closing prints a traceback. Wait for the thread here.
            if manager is not None:
                manager.join(10)


_BLAS_PINNED = False


def _call_pinned(fn, task):
    """``fn(task)`` on a Ray worker, whose BLAS is put on one thread at its first task: a cluster's
    workers start with the cluster's environment, not the command's."""
    global _BLAS_PINNED
    if not _BLAS_PINNED:
        _limit_blas()  # kept for the worker's life
        _BLAS_PINNED = True
    return fn(task)


def _ray(fn, tasks, jobs, address, name, retries) -> Iterator[tuple[int, Any]]:
    ray = import_ray()
    started = start_ray(jobs, address)
    remote = ray.remote(num_cpus=1, max_retries=0)(_call_pinned)  # retries are ours, the same on every backend
    failures = [0] * len(tasks)
    pending = {}
    try:
        pending = {remote.remote(fn, task): index for index, task in enumerate(tasks)}
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                index = pending.pop(ref)
                try:
                    result = ray.get(ref)
                except Exception as exc:
                    failures[index] += 1
                    if failures[index] > retries:
                        raise TaskFailed(name(tasks[index]), _describe(getattr(exc, "cause", None) or exc)) from None
                    pending[remote.remote(fn, tasks[index])] = index
                    continue
                yield index, result
    finally:
        for ref in pending:  # Ctrl-C, a failed task, or the caller stopped reading
            ray.cancel(ref, force=True)
        if started:
            ray.shutdown()
