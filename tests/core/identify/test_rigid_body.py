"""The rigid-body line's band pinned on FRFs built so that its edge is known by construction.

The fit (``fit_rigid_body``) starts on ``[f0, 4 f0]`` and grows the band's top ``hi`` by 1.5 while the points in
``(hi, 1.5 hi]`` stay within ``max_error_db`` of the line, in at most 12 rounds (the last band fitted tops at
``4 * 1.5^11``). On a 1 Hz grid from 1 Hz the tops are
``4 * 1.5^k`` Hz: 4, 6, 9, 13.5, ... Each FRF below is an exact rigid body ``1 / (m w^2)`` with chosen points scaled
off it, so the band's edge, the mass and the RMS follow from that construction alone.
"""

from __future__ import annotations

import numpy as np
import pytest

from ift_ros.core.identify.frf import FrequencyResponse
from ift_ros.core.identify.rigid_body import fit_rigid_body

MASS_KG = 7.0
F = np.arange(1.0, 1001.0)
"""A 1 Hz grid, 1..1000 Hz."""


def rigid(f_hz: np.ndarray, mass_kg: float = MASS_KG) -> np.ndarray:
    return np.asarray(1.0 / (mass_kg * (2.0 * np.pi * f_hz) ** 2))


def frf(
    offset_db: dict[float, float] | None = None, *, f_hz: np.ndarray = F, mass_kg: float = MASS_KG
) -> FrequencyResponse:
    """The rigid body with the points ``offset_db`` keys scaled off it by their values (dB); coherence 1."""
    mag = rigid(f_hz, mass_kg)
    for f, db in (offset_db or {}).items():
        mag[f_hz == f] *= 10.0 ** (db / 20.0)
    return FrequencyResponse(f_hz, mag + 0j, np.ones(len(f_hz)))


def test_a_pure_rigid_body_is_fitted_in_twelve_rounds() -> None:
    """No point leaves the line: the band stops after its 12 rounds, at ``4 * 1.5^11`` Hz."""
    rb = fit_rigid_body(frf())
    assert rb.f_lo_hz == 1.0
    assert rb.f_hi_hz == pytest.approx(4.0 * 1.5**11, rel=1e-12)
    assert rb.mass_kg == pytest.approx(MASS_KG, rel=1e-12)
    assert rb.rms_error_db == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize(("first_off_hz", "hi_hz"), [(10.0, 9.0), (100.0, 4.0 * 1.5**7)])
def test_the_band_ends_below_the_first_point_off_the_line(first_off_hz: float, hi_hz: float) -> None:
    """Every point from ``first_off_hz`` on is 1 dB off: the band's top is the last ``4 * 1.5^k`` whose next
    interval ``(hi, 1.5 hi]`` holds no such point (``(9, 13.5]`` holds 10 Hz; ``(68.3, 102.5]`` holds 100 Hz)."""
    off = {float(f): 1.0 for f in F if f >= first_off_hz}
    rb = fit_rigid_body(frf(off))
    assert rb.f_hi_hz == pytest.approx(hi_hz, rel=1e-12)
    assert rb.mass_kg == pytest.approx(MASS_KG, rel=1e-12)


def test_a_point_at_the_band_top_is_fitted_not_checked() -> None:
    """The point at ``hi`` itself belongs to the fitted band, not to the next interval: 4 Hz 1 dB off (the median
    ignores it) does not stop the band at 4 Hz, and the band runs its 12 rounds."""
    rb = fit_rigid_body(frf({4.0: 1.0}))
    assert rb.f_hi_hz == pytest.approx(4.0 * 1.5**11, rel=1e-12)


def test_the_next_interval_includes_its_top() -> None:
    """9 Hz, the top of ``(6, 9]``, 1 dB off: the band stops at 6 Hz."""
    rb = fit_rigid_body(frf({9.0: 1.0}))
    assert rb.f_hi_hz == 6.0


def test_the_error_bound_is_in_db_of_the_magnitude() -> None:
    """A point 0.098 dB off stays within the 0.1 dB bound; 0.102 dB ends the band below it."""
    assert fit_rigid_body(frf({10.0: 0.098})).f_hi_hz == pytest.approx(4.0 * 1.5**11, rel=1e-12)
    assert fit_rigid_body(frf({10.0: 0.102})).f_hi_hz == 9.0
    assert fit_rigid_body(frf({10.0: 0.102}), max_error_db=0.11).f_hi_hz == pytest.approx(4.0 * 1.5**11, rel=1e-12)


def test_the_rms_error_is_over_the_band_including_its_top() -> None:
    """The band ends at 9 Hz (10 Hz on is 1 dB off); 9 Hz is 0.05 dB off and the median mass is exact, so the RMS
    over the 9 points 1..9 Hz is ``0.05 / 3`` dB."""
    off = {float(f): 1.0 for f in F if f >= 10.0} | {9.0: 0.05}
    rb = fit_rigid_body(frf(off))
    assert rb.f_hi_hz == 9.0
    assert rb.rms_error_db == pytest.approx(0.05 / 3.0, rel=1e-9)


def test_too_few_points_in_the_first_band_grow_it_until_four() -> None:
    """Coherent points at 1, 3, 5, 7, 8, ... Hz: ``[1, 4]`` and ``[1, 6]`` hold fewer than 4, ``[1, 9]`` holds 5;
    the fit starts there and, the line being exact, runs on: a skipped band counts as one of the 12 rounds, so
    the top is ``9 * 1.5^9 = 4 * 1.5^11``."""
    f = np.concatenate([[1.0, 3.0, 5.0], np.arange(7.0, 1001.0)])
    rb = fit_rigid_body(frf(f_hz=f))
    assert rb.f_hi_hz == pytest.approx(4.0 * 1.5**11, rel=1e-12)
    assert rb.mass_kg == pytest.approx(MASS_KG, rel=1e-12)


def test_a_light_stage_is_fitted() -> None:
    """A 0.4 kg stage: a mass below 1 kg is a mass."""
    rb = fit_rigid_body(frf(mass_kg=0.4))
    assert rb.mass_kg == pytest.approx(0.4, rel=1e-12)


def test_the_first_band_counts_its_top_point() -> None:
    """Coherent points 1..4 Hz are the four the first band ``[1, 4]`` needs (its top point included); 5 Hz on is
    1 dB off, so the band stops there at once."""
    off = {float(f): 1.0 for f in F if f >= 5.0}
    assert fit_rigid_body(frf(off)).f_hi_hz == 4.0


def test_a_point_exactly_at_the_error_bound_is_within_it() -> None:
    """10 Hz 0.5 dB off; the bound set to that point's error from the line fitted on 1..9 Hz (the median mass,
    reckoned here as the docstring defines it): "within" includes the bound, and the band runs on."""
    data = frf({10.0: 0.5})
    f, mag = data.f_hz, np.abs(data.response)
    band = f <= 9.0
    w9 = 2.0 * np.pi * f[band]
    m9 = float(np.median(1.0 / (mag[band] * w9 * w9)))
    w10 = 2.0 * np.pi * f[f == 10.0]
    err = float(np.max(np.abs(20.0 * np.log10(mag[f == 10.0] / (1.0 / (m9 * w10 * w10))))))
    assert err == pytest.approx(0.5, abs=1e-9)
    assert fit_rigid_body(data, max_error_db=err).f_hi_hz == pytest.approx(4.0 * 1.5**11, rel=1e-12)
    assert fit_rigid_body(data, max_error_db=np.nextafter(err, 0.0)).f_hi_hz == 9.0
