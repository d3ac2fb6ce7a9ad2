import os

from wheelchair_ppr.parallel import BLAS_THREADS, RAY_WORKER_NICENESS  # loads no numpy

# One BLAS thread per test process, set before numpy loads (the variables the process pool and
# Ray workers get): make test runs two xdist workers on two cores, and OpenBLAS's own threads
# spin against the other worker's (the sensor targets ran 2 to 3 times slower; a lone process
# gains nothing from them on these small matrices).
os.environ.update(BLAS_THREADS)

import pytest  # noqa: E402 (after the BLAS variables)

from sim.maps import parse_map  # noqa: E402
from sim.world import GridWorld  # noqa: E402

# The fuzz suite's Hypothesis budgets are set in tests/test_fuzz.py, its only user: importing
# Hypothesis here cost every pytest process about 0.2 s of CPU.


@pytest.fixture(scope="session")
def world():
    """The default flat (built once: the tables are read-only)."""
    return GridWorld()


def small_world(text: str, success_prob: float = 0.9) -> GridWorld:
    return GridWorld(parse_map(text.strip("\n") + "\n", "<test>"), success_prob)


def learned_obstacle(folder, steps: int, seed: int) -> None:
    """``folder/E.json``, an obstacle stream of ``steps`` from ``seed`` written by the command
    line, and ``folder/M.json``, the default model learned from it (the inputs of the command-line
    misuse tests)."""
    import contextlib
    import io

    from wheelchair_ppr.cli import main

    with contextlib.redirect_stdout(io.StringIO()):
        assert main(["rollout", "--task", "obstacle", "--steps", str(steps), "--seed", str(seed),
                     "--out", str(folder / "E.json")]) == 0
        assert main(["learn", str(folder / "E.json"), "--out", str(folder / "M.json")]) == 0


def pytest_collection_modifyitems(items):
    """Every test that runs on the local Ray (the ``ray_cluster`` fixture, or a ``backend`` of
    "ray") is marked ``ray``: starting Ray and its workers is seconds of CPU per test, which
    `make test-fast` leaves to `make test`.

    The statistical acceptance tests (marked ``slow``, up to 150 s each) then come first, the
    rest in their order: the two workers take tests one at a time, and a long test taken last
    keeps one worker busy while the other has nothing left (the longest first is the classic
    rule for filling two machines)."""
    for item in items:
        params = getattr(getattr(item, "callspec", None), "params", {})
        if "ray_cluster" in getattr(item, "fixturenames", ()) or params.get("backend") == "ray":
            item.add_marker(pytest.mark.ray)
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)  # stable: the rest keep their order


@pytest.fixture(scope="session")
def ray_cluster():
    """A local Ray for the session's Ray tests: 2 CPUs, loopback only, no dashboard; shut down at
    the end. The tests' own task functions travel by value (Ray's workers cannot import tests/)."""
    from wheelchair_ppr.parallel import import_ray

    ray = import_ray(local=True)
    os.environ.setdefault(*RAY_WORKER_NICENESS)  # as a run's own Ray: not starved by the other test worker
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, object_store_memory=200 * 2**20)
    try:
        yield ray
    finally:
        ray.shutdown()
