"""The resonances' bands pinned one by one: the half-power band's edges, and the debiased FRF's bands and labels."""

from __future__ import annotations

import numpy as np
import pytest

from ift_ros.core.identify import resonances
from ift_ros.core.identify.frf import FrequencyResponse
from ift_ros.core.identify.modal_fit import ModeFit
from ift_ros.core.identify.resonances import Resonance, debiased_frf

# --- the half-power band's edges ---


LEVEL = 10.0 - 3.0103  # 3 dB below a 10 dB peak
FALL = (LEVEL - 5.0) / 3.0  # where the level is crossed between points at 5 and 8 dB, in bins from the 5 dB one


@pytest.mark.parametrize(
    ("mag_db", "peak", "edges"),
    [
        # flanks that stay within 3 dB of the peak: the band runs to the FRF's first and last points
        ([9.0, 9.0, 10.0, 9.0, 9.0], 2, (0, 4)),
        # a point exactly at the level is the edge, though the flank rises again beyond it
        ([0.0, 9.0, LEVEL, 9.0, 10.0, 9.0, LEVEL, 9.0, 0.0], 4, (2, 6)),
        # flanks falling 10, 9, 8, 5, 0 dB: crossed between the 8 and 5 dB points
        ([0.0, 5.0, 8.0, 9.0, 10.0, 9.0, 8.0, 5.0, 0.0], 4, (1 + FALL, 7 - FALL)),
        # a peak on the first point: its band starts there; 10 to 0 dB in the next bin
        ([10.0, 0.0, 0.0, 0.0, 0.0], 0, (0, 1 - LEVEL / 10.0)),
    ],
)
def test_half_power_edges_by_hand(mag_db: list[float], peak: int, edges: tuple[float, float]) -> None:
    """The band's edges, in bins from the first point of a 2 Hz grid that starts at 100 Hz."""
    f = 100.0 + 2.0 * np.arange(len(mag_db))
    lo, hi = resonances._half_power(f, np.array(mag_db), peak)
    assert (lo, hi) == pytest.approx((100.0 + 2.0 * edges[0], 100.0 + 2.0 * edges[1]), abs=1e-12)


# --- the debiased FRF ---


def _fit(f_lo_hz: float, f_hi_hz: float) -> ModeFit:
    f_r = 0.5 * (f_lo_hz + f_hi_hz)
    return ModeFit(f_r, 0.02, complex(-1e-3, 0.0), (0j, 0j), f_r, f_lo_hz, f_hi_hz, 0.01)


def _fitted(*bands: tuple[float, float]) -> list[Resonance]:
    return [Resonance(0.5 * (a + b), 0.02, 20.0, 100.0, 0.99, 10, True, fit=_fit(a, b)) for a, b in bands]


F_D = np.arange(6.0, 2000.0, 2.0)
MEASURED = FrequencyResponse(
    F_D, -1.0 / (18.0 * (2 * np.pi * F_D) ** 2) + 0j, np.full(F_D.shape, 0.999), "Welch", "plant m/N", 7
)


def _count(frf: FrequencyResponse, lo: float, hi: float) -> int:
    return int(np.count_nonzero((frf.f_hz >= lo) & (frf.f_hz <= hi)))


@pytest.mark.parametrize(
    ("bands", "counts"),
    [
        # two bands apart: both replaced, 20 bins of 2 Hz at four points per bin
        (((700.0, 740.0), (900.0, 940.0)), ((700.0, 740.0, 81), (900.0, 940.0, 81))),
        # one that starts where the band before it ends overlaps it and is left out: 742 to 780 Hz as measured
        (((700.0, 740.0), (740.0, 780.0)), ((700.0, 740.0, 81), (742.0, 780.0, 20))),
        # one left out does not end the bands after it
        (
            ((700.0, 740.0), (720.0, 760.0), (900.0, 940.0)),
            ((700.0, 740.0, 81), (742.0, 760.0, 10), (900.0, 940.0, 81)),
        ),
    ],
)
def test_debiased_frf_replaces_each_band_that_overlaps_none_before_it(
    bands: tuple[tuple[float, float], ...], counts: tuple[tuple[float, float, int], ...]
) -> None:
    out = debiased_frf(MEASURED, _fitted(*bands))
    assert [_count(out, lo, hi) for lo, hi, _ in counts] == [n for _, _, n in counts]
    assert np.all(np.diff(out.f_hz) > 0)


def test_debiased_frf_keeps_the_measured_frfs_quantity_and_experiment() -> None:
    out = debiased_frf(MEASURED, _fitted((700.0, 740.0)))
    assert (out.quantity, out.experiment_id) == ("plant m/N", 7)
    assert out.method == "Welch; resonances fitted through the Welch kernel"
