"""Every process that imports ift-ros sums with one BLAS thread (ift_ros/__init__.py), whether NumPy was loaded
before it or not: a long dot product then has the bits a one-thread OpenBLAS gives, in this process and in the
nodes it starts."""

from __future__ import annotations

import os
import subprocess
import sys

from threadpoolctl import threadpool_info

import ift_ros  # noqa: F401  (what is tested: its import)

DOT = """
import sys
if sys.argv[1] == "numpy first":
    import numpy
if sys.argv[2] == "ift_ros":
    import ift_ros
import numpy as np
rng = np.random.default_rng(0)
x, y = rng.standard_normal(50_000), rng.standard_normal(50_000)  # OpenBLAS threads a dot of more than 1e4
print(float(x @ y).hex())
"""


def _dot(order: str, imports: str, **env: str) -> str:
    e = {k: v for k, v in os.environ.items() if not k.endswith("_NUM_THREADS")} | env
    return subprocess.run(
        [sys.executable, "-c", DOT, order, imports], env=e, capture_output=True, text=True, check=True
    ).stdout.strip()


def test_this_process_runs_one_blas_thread() -> None:
    blas = [lib for lib in threadpool_info() if lib["user_api"] == "blas"]
    assert blas and all(lib["num_threads"] == 1 for lib in blas), blas


def test_a_long_dot_has_the_bits_of_one_thread_whatever_was_imported_first() -> None:
    one_thread = _dot("ift_ros first", "no", OPENBLAS_NUM_THREADS="1")  # the oracle: OpenBLAS told by its variable
    assert _dot("numpy first", "ift_ros", OPENBLAS_NUM_THREADS="2") == one_thread
    assert _dot("ift_ros first", "ift_ros", OPENBLAS_NUM_THREADS="2") == one_thread
    assert os.environ["OPENBLAS_NUM_THREADS"] == "1"  # inherited by the nodes this process starts
