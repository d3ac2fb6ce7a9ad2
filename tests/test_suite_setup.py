"""How the suite runs: tests/conftest.py sets one BLAS thread per test process before numpy
loads. make test runs two xdist workers on two cores; with OpenBLAS's own threads on top, the
statistical tests ran 2 to 3 times slower (tests/test_sensor_targets.py: 137 s against 66 s)."""

import os

import numpy as np
from threadpoolctl import threadpool_info


def test_each_test_process_runs_one_blas_thread():
    assert os.environ.get("OPENBLAS_NUM_THREADS") == "1"
    np.ones((2, 2)) @ np.ones((2, 2))  # the BLAS is loaded by now
    blas = [p for p in threadpool_info() if p.get("user_api") == "blas"]
    assert blas, "numpy's BLAS is not visible to threadpoolctl"
    assert all(p["num_threads"] == 1 for p in blas), blas
