"""One backend layer for every parallel job (issue 16): the same results in task order on the
local pool, in process and on Ray; a failed task retried once, then named; Ctrl-C ends the workers."""

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from learning.errors import UserInputError
from wheelchair_ppr import parallel
from wheelchair_ppr.cli import main
from wheelchair_ppr.parallel import TaskFailed, map_tasks, run_tasks


def draw(task):
    """A seeded draw: the result depends on the task alone."""
    seed, n = task
    return np.random.default_rng(seed).random(n).tolist()


def flaky(task):
    """Fails (raises, or its process dies) on the first run of a task, then succeeds: the marker
    file in the task's folder counts the runs across processes."""
    folder, index, how = task
    marker = Path(folder) / f"{index}.ran"
    if not marker.exists():
        marker.write_text("1")
        if how == "die":
            os._exit(3)
        raise RuntimeError(f"first run of {index}")
    return index * 10


def always_fails(task):
    if task == 2:
        raise ValueError("the physics exploded")
    return task


def sleeper(task):
    folder, index = task
    (Path(folder) / f"{index}.pid").write_text(str(os.getpid()))
    time.sleep(120)
    return index


TASKS = [(seed, n) for seed, n in zip(range(7), (3, 1, 4, 1, 5, 9, 2))]
EXPECTED = [draw(t) for t in TASKS]


@pytest.mark.parametrize("jobs", [1, 2])
def test_local_results_in_task_order_with_progress(jobs):
    ticks = []
    assert run_tasks(draw, TASKS, jobs=jobs, progress=ticks.append, weight=lambda t: t[1]) == EXPECTED
    assert sorted(ticks) == sorted(n for _, n in TASKS)


def test_map_tasks_yields_every_index_once():
    got = dict(map_tasks(draw, TASKS, jobs=2))
    assert sorted(got) == list(range(len(TASKS))) and [got[i] for i in range(len(TASKS))] == EXPECTED


@pytest.mark.parametrize("jobs, how", [(1, "raise"), (2, "raise"), (2, "die")])
def test_a_failed_task_is_run_once_more(tmp_path, jobs, how):
    tasks = [(str(tmp_path), i, how if i == 1 else "raise") for i in range(4)]
    for i in (0, 2, 3):  # only task 1 fails
        (tmp_path / f"{i}.ran").write_text("1")
    assert run_tasks(flaky, tasks, jobs=jobs) == [0, 10, 20, 30]


@pytest.mark.parametrize("jobs", [1, 2])
def test_a_task_that_fails_twice_stops_the_run_and_is_named(jobs):
    with pytest.raises(TaskFailed, match=r"task #2 failed twice: ValueError: the physics exploded"):
        run_tasks(always_fails, list(range(5)), jobs=jobs, name=lambda t: f"task #{t}")


def test_ray_missing_is_one_line_exit_2(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    with pytest.raises(UserInputError, match=r"pip install 'wheelchair-ppr\[ray\]'"):
        parallel.import_ray()
    assert main(["reproduce", "--figure", "3", "--quick", "--backend", "ray", "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "needs Ray" in err[0] and "pip install" in err[0]
    assert not (tmp_path / "r").exists()


def test_address_without_ray_backend_is_a_user_error(tmp_path):
    assert main(["reproduce", "--figure", "3", "--quick", "--address", "127.0.0.1:6379",
                 "--out", str(tmp_path / "r")]) == 2


def test_reproduce_names_a_trial_that_fails_twice(monkeypatch, tmp_path, capsys):
    import dataclasses

    from wheelchair_ppr.experiments import FIGURES

    trial = FIGURES["3"].trial

    def broken(task):
        if task == (300, 0):
            raise FloatingPointError("nan in the learner")
        return trial(task)

    monkeypatch.setitem(FIGURES, "3", dataclasses.replace(FIGURES["3"], trial=broken))
    out = tmp_path / "r"
    assert main(["reproduce", "--figure", "3", "--quick", "--trials", "1", "--jobs", "1", "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert "figure 3 trial (300, 0) (seed 30030000) failed twice: FloatingPointError: nan in the learner" in err
    assert not out.exists()  # nothing written


def reproduce(out: Path, *args: str) -> dict[str, bytes]:
    assert main(["reproduce", "--figure", "3", "--quick", "--trials", "1", "--out", str(out), *args]) == 0
    return {p.name: p.read_bytes() for p in sorted(out.glob("*.csv"))}


@pytest.mark.ray
def test_a_local_ray_runs_its_workers_at_the_commands_priority():
    """Ray's workers default to nice 15; the Ray a run starts gives them the command's own
    priority, or on a shared machine the run's tasks wait for every other process (a quick sim
    figure beside two busy processes: 268-303 s against 35-37 s)."""
    code = ("import os; from wheelchair_ppr.parallel import import_ray, start_ray; start_ray(1); "
            "ray = import_ray(local=True); task = ray.remote(lambda: os.nice(0)); "
            "print(os.nice(0), ray.get(task.remote())); ray.shutdown()")
    env = {k: v for k, v in os.environ.items() if k not in ("RAY_worker_niceness", "RAY_ADDRESS")}
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    driver, worker = (int(v) for v in done.stdout.split()[-2:])
    assert worker == driver


def test_reproduce_csvs_are_byte_identical_on_every_backend(tmp_path, ray_cluster):
    serial = reproduce(tmp_path / "j1", "--jobs", "1")
    assert set(serial) == {"figure3.csv", "figure4.csv"} and serial["figure3.csv"].count(b"\n") == 19
    assert reproduce(tmp_path / "pool", "--jobs", "2") == serial
    assert reproduce(tmp_path / "ray", "--jobs", "2", "--backend", "ray") == serial


def test_ray_results_retries_and_failures(tmp_path, ray_cluster):
    ray_cluster.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    assert ray_cluster.util.get_node_ip_address() == "127.0.0.1"  # a local Ray stays on loopback
    assert run_tasks(draw, TASKS, backend="ray", jobs=2) == EXPECTED
    tasks = [(str(tmp_path), i, "die" if i == 1 else "raise") for i in range(3)]
    for i in (0, 2):
        (tmp_path / f"{i}.ran").write_text("1")
    assert run_tasks(flaky, tasks, backend="ray") == [0, 10, 20]  # the worker died, the retry ran
    with pytest.raises(TaskFailed, match=r"task #2 failed twice: .*the physics exploded"):
        run_tasks(always_fails, list(range(4)), backend="ray", name=lambda t: f"task #{t}")


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"


def wait_for_files(folder: Path, pattern: str, count: int, timeout: float = 60) -> list[Path]:
    end = time.monotonic() + timeout
    while len(found := sorted(folder.glob(pattern))) < count:
        assert time.monotonic() < end, f"{len(found)} of {count} {pattern} files"
        time.sleep(0.1)
    return found


@pytest.fixture
def python_sigint():
    """Python's own Ctrl-C handler, whatever this process inherited: a shell starts background
    jobs (a CI runner's, say) with SIGINT ignored, and Python then installs no handler."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


def default_sigint() -> None:
    """For a child process: SIGINT back to its default before exec, so Python installs its handler."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.parametrize("backend", ["local", "ray"])
def test_stopping_early_ends_the_running_tasks(tmp_path, backend, request, python_sigint):
    """What Ctrl-C does: the generator is closed, the tasks still running are cancelled (their
    worker processes end) instead of running on."""
    if backend == "ray":
        request.getfixturevalue("ray_cluster").cloudpickle.register_pickle_by_value(sys.modules[__name__])
    tasks = [(str(tmp_path), i) for i in range(4)]
    runner = map_tasks(sleeper, tasks, backend=backend, jobs=2)
    pids = []

    def interrupt():
        pids.extend(int(p.read_text()) for p in wait_for_files(tmp_path, "*.pid", 2))
        os.kill(os.getpid(), signal.SIGINT)

    timer = threading.Thread(target=interrupt)
    timer.start()
    with pytest.raises(KeyboardInterrupt):
        next(runner)
    timer.join()
    runner.close()
    end = time.monotonic() + 30
    while any(alive(p) for p in pids):
        assert time.monotonic() < end, "a worker still runs its task"
        time.sleep(0.2)


def children(pid: int) -> list[int]:
    out = []
    for entry in Path("/proc").iterdir():
        try:
            if entry.name.isdigit() and int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(entry.name))
        except OSError:
            pass
    return out


def test_ctrl_c_leaves_no_output(tmp_path):
    out = tmp_path / "r"
    process = subprocess.Popen([sys.executable, "-m", "wheelchair_ppr", "reproduce", "--figure", "3", "--quick",
                                "--jobs", "2", "--out", str(out)], stderr=subprocess.PIPE, text=True,
                               preexec_fn=default_sigint)
    end = time.monotonic() + 120
    while len(children(process.pid)) < 2:  # the pool's workers are up: trials are running
        assert process.poll() is None and time.monotonic() < end, "the pool did not start"
        time.sleep(0.2)
    time.sleep(1)
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=60)
    assert process.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err
    assert not out.exists()


REPORT_BLAS = ("def report(_):\n"
               "    import scipy.linalg\n"
               "    scipy.linalg.svd(numpy.ones((3, 3)))\n"
               "    return [(p['filepath'], p['num_threads']) for p in threadpool_info() if p['user_api'] == 'blas']\n")


@pytest.mark.parametrize("how", ["with one_blas_thread():\n    out = report(None)\n",  # the command line
                                 "out = _call_pinned(report, None)\n"])  # a Ray task on a cluster's worker
def test_one_blas_thread_holds_for_the_blas_loaded_after_it(how):
    """In a fresh process told to use two BLAS threads: numpy's BLAS (loaded before) and scipy's
    own (loaded with scipy.linalg, in the task) both run one thread, in a command
    (wheelchair_ppr.cli.main) and in a Ray worker's task alike."""
    code = ("import json, numpy\n"
            "from threadpoolctl import threadpool_info\n"
            "from wheelchair_ppr.parallel import _call_pinned, one_blas_thread\n"
            + REPORT_BLAS + how + "print(json.dumps(out))\n")
    threads = {var: "2" for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")}
    done = subprocess.run([sys.executable, "-c", code], env=os.environ | threads, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    libraries = json.loads(done.stdout)
    assert len(libraries) >= 2, libraries  # numpy's and scipy's
    assert all(n == 1 for _, n in libraries), libraries
