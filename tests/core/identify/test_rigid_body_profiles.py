"""The rigid-body line on a modal stage's FRF, and on FRFs built as the line times a designed profile in dB: the
mass from the low band, the band grown while the points stay within ``max_error_db``, and only coherent points."""

from __future__ import annotations

import numpy as np
import pytest

from ift_ros.core.identify.rigid_body import fit_rigid_body
from ift_ros.errors import FrfError
from tests.core.identify.test_resonances import M_RB, STAGE, F, _frf, _profile_frf


def test_rigid_body_mass_from_the_low_band() -> None:
    rb = fit_rigid_body(_frf(STAGE))
    assert rb.mass_kg == pytest.approx(18.0, rel=5e-3)  # the hold adds a cos(w T/2)-like error, 1e-4 here
    assert rb.f_hi_hz < 720.0 / 2


@pytest.mark.parametrize(("step_db", "f_hi_hz"), [(0.11, 81.0), (0.09, None)])
def test_rigid_body_band_grows_while_the_points_stay_within_max_error_db(step_db: float, f_hi_hz: float | None) -> None:
    """From 100 Hz the FRF sits ``step_db`` off the line: the band (24, 36, 54, 81 Hz, ...) stops at 81 Hz when the
    step exceeds the 0.1 dB default, and grows past it when not."""
    frf = _profile_frf(np.where(F > 100.0, step_db, 0.0))
    rb = fit_rigid_body(frf)
    assert rb.f_lo_hz == 6.0
    if f_hi_hz is not None:
        assert rb.mass_kg == pytest.approx(M_RB, rel=1e-12)
        assert rb.f_hi_hz == pytest.approx(f_hi_hz, rel=1e-12)
        assert rb.rms_error_db == pytest.approx(0.0, abs=1e-9)
    else:
        assert rb.f_hi_hz > 1000.0


def test_rigid_body_uses_only_points_of_coherence_0_8_and_needs_four() -> None:
    coh = np.full(F.shape, 0.999)
    coh[F < 20.0] = 0.7999
    rb = fit_rigid_body(_profile_frf(np.zeros(F.shape), coh))
    # 80 Hz grown by half until no point lies above: 80 * 1.5^10 = 4613 Hz
    assert rb.f_lo_hz == 20.0 and rb.f_hi_hz == pytest.approx(80.0 * 1.5**10, rel=1e-12)
    few = np.full(F.shape, 0.5)
    few[:4] = 0.8
    assert fit_rigid_body(_profile_frf(np.zeros(F.shape), few)).f_lo_hz == 6.0
    few[3] = 0.79
    with pytest.raises(FrfError, match="too few coherent"):
        fit_rigid_body(_profile_frf(np.zeros(F.shape), few))
