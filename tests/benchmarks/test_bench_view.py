"""benchmarks/bench_view.py's interval of a ratio of medians, against scipy's own bootstrap."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

_SPEC = importlib.util.spec_from_file_location(
    "bench_view", Path(__file__).resolve().parents[2] / "benchmarks" / "bench_view.py"
)
assert _SPEC is not None and _SPEC.loader is not None
_BENCH = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(_BENCH)  # a script, not a package module: loaded from its file
ratio_interval = _BENCH.ratio_interval


def test_samples_without_spread_give_the_ratio_itself() -> None:
    lo, hi = ratio_interval([2.2] * 9, [2.0] * 9)
    assert lo == pytest.approx(1.1, rel=1e-12) and hi == pytest.approx(1.1, rel=1e-12)


def test_the_interval_is_scipys_percentile_bootstrap_to_its_resampling_noise() -> None:
    rng = np.random.default_rng(7)
    base, walls = rng.normal(2.0, 0.3, 16), rng.normal(2.2, 0.3, 16)
    ref = stats.bootstrap(
        (walls, base),
        lambda w, b, axis=-1: np.median(w, axis=axis) / np.median(b, axis=axis),
        n_resamples=20000,
        method="percentile",
        vectorized=True,
        paired=False,
        random_state=np.random.default_rng(1),
    ).confidence_interval
    lo, hi = ratio_interval(list(walls), list(base))
    assert lo == pytest.approx(ref.low, abs=0.005) and hi == pytest.approx(ref.high, abs=0.005)
    assert lo < float(np.median(walls) / np.median(base)) < hi
