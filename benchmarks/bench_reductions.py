"""Could the tuner's decision math be independent of the BLAS kernel? BLAS against NumPy's own reductions.

Times the products the decisions are made
of (``e @ e``, ``psi @ e``, ``psi @ psi.T`` over a trace) through BLAS and through NumPy's own pairwise reductions
(``np.add.reduce(a * b)``, not BLAS), and prints a digest of each result, so that runs under different
``OPENBLAS_CORETYPE`` show which results change with the kernel (docs/reproducibility.md).

``.venv/bin/python benchmarks/bench_reductions.py`` (by hand; for a digest per kernel:
``for k in Prescott Haswell Zen SkylakeX; do OPENBLAS_CORETYPE=$k .venv/bin/python benchmarks/bench_reductions.py;
done``)
"""

from __future__ import annotations

import functools
import hashlib
import timeit
from collections.abc import Callable
from typing import Any

import numpy as np


def blas(psi: np.ndarray, e: np.ndarray) -> tuple[Any, ...]:
    return e @ e, psi @ e, psi @ psi.T


def pairwise(psi: np.ndarray, e: np.ndarray) -> tuple[Any, ...]:
    return (
        np.add.reduce(e * e),
        np.add.reduce(psi * e, axis=1),
        np.add.reduce(psi[:, None, :] * psi[None, :, :], axis=2),
    )


def digest(values: tuple[Any, ...]) -> str:
    return hashlib.sha256(b"".join(np.asarray(v, dtype=np.float64).tobytes() for v in values)).hexdigest()[:12]


def best_us(f: Callable[[], object], number: int = 100) -> float:
    return min(timeit.repeat(f, number=number, repeat=7)) / number * 1e6


def main() -> int:
    rng = np.random.default_rng(0)
    print(f"{'n':>7} {'m':>2} {'BLAS [us]':>10} {'pairwise [us]':>14} {'ratio':>6}  digest BLAS / pairwise")
    for n in (10_000, 40_000):
        for m in (2, 3, 9):
            psi, e = rng.standard_normal((m, n)), rng.standard_normal(n)
            t_b = best_us(functools.partial(blas, psi, e))
            t_p = best_us(functools.partial(pairwise, psi, e))
            print(
                f"{n:>7} {m:>2} {t_b:>10.0f} {t_p:>14.0f} {t_p / t_b:>6.1f}  "
                f"{digest(blas(psi, e))} / {digest(pairwise(psi, e))}"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
