"""The crossover scan's hints are each family member's |S| verdict: the design's closed-form shortcut says, for every
member of the PID family, what python-control's rebuild of that member says on the FRF (``|S| <= S_b - margin`` to
1e-9 dB at every point), and cannot-be-built where a member cannot be built."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from ift_ros.core.identify.rigid_body import fit_rigid_body
from ift_ros.core.model.controllers import ControllerParams
from ift_ros.core.tune import placement
from ift_ros.core.tune.ift import SensitivityBound
from ift_ros.core.tune.placement import design_loop, pid_family
from ift_ros.errors import IftRosError
from tests.core.tune.test_placement_design import BOUND, F_DESIGN, FRF, NYQ, SETTINGS, START, _record, _s_db, _sb

MASS = fit_rigid_body(FRF).mass_kg

CLOSE_DB = 1e-6
"""Members whose largest excess lies this close to the threshold are left out: two rebuilds of one loop agree to
~1e-9 dB, not to the last bit."""


def _members() -> list[tuple[float, ControllerParams | None]]:
    out: list[tuple[float, ControllerParams | None]] = []
    for fc in np.geomspace(5.0, 0.2 * NYQ, 60):
        try:
            out.append((float(fc), pid_family(float(fc), MASS, START, (), SETTINGS.lowpass_zeta)))
        except IftRosError:
            out.append((float(fc), None))
    return out


def _overs(shift_db: float) -> list[float | None]:
    """Each member's largest ``|S| - (S_b - margin)`` (dB) under ``BOUND`` raised by ``shift_db``."""
    limit = _sb(FRF.f_hz) + shift_db - SETTINGS.margin_db
    return [None if m is None else float(np.max(_s_db(m) - limit)) for _, m in _members()]


def _shift() -> float:
    """The shift of ``BOUND`` that puts the passing member with the largest excess 0.1 dB inside the limit: a
    verdict a 5 % error in |S| would flip."""
    overs = [o for o in _overs(0.0) if o is not None and o <= 0.0]
    return max(overs) + 0.1


def _scan_inputs(monkeypatch: pytest.MonkeyPatch, shift_db: float) -> dict[str, Any]:
    """The grid and the hints the design's scan is given under ``BOUND`` raised by ``shift_db`` (the scan itself
    runs as it is)."""
    seen: dict[str, Any] = {}
    scan = placement._crossover_scan

    def spy(grid: Any, member: Any, passes: Any, hint: Any) -> ControllerParams | None:
        first = next(c for fc in grid if (c := member(fc)) is not None)
        seen.update(grid=list(grid), hints=hint(first))
        return scan(grid, member, passes, hint)

    monkeypatch.setattr(placement, "_crossover_scan", spy)
    bound = SensitivityBound(tuple((f, v + shift_db) for f, v in BOUND.sb_db))  # type: ignore[union-attr]
    assert design_loop(FRF, fit_rigid_body(FRF), START, (), bound, SETTINGS, f_design_hz=F_DESIGN) is not None
    return seen


@pytest.mark.parametrize("shifted", [False, True])
def test_each_hint_is_its_members_verdict(monkeypatch: pytest.MonkeyPatch, shifted: bool) -> None:
    shift = _shift() if shifted else 0.0
    seen = _scan_inputs(monkeypatch, shift)
    grid, hints = seen["grid"], seen["hints"]
    assert len(hints) == len(grid) == 60
    judged = {True: 0, False: 0}
    overs = _overs(shift)
    if shifted:
        assert any(o is not None and -0.11 < o < -0.09 for o in overs)
    for fc, h, over in zip(grid, hints, overs, strict=True):
        if over is None:
            assert h is None, fc
            continue
        if abs(over - 1e-9) < CLOSE_DB:
            continue
        assert h is (over <= 1e-9), (fc, over, h)
        judged[over <= 1e-9] += 1
    assert judged[True] >= 5 and judged[False] >= 5  # both verdicts are met, and most members are judged
    # the members whose low-pass the family caps at 0.45 Nyquist (crossovers above 450 Hz) are built and hinted
    assert any(fc > 0.09 * NYQ for fc in grid) and all(
        h is not None for fc, h in zip(grid, hints, strict=True) if fc > 0.09 * NYQ
    )


def test_the_bound_is_a_curve_here() -> None:
    assert BOUND.is_curve and float(np.ptp(_sb(FRF.f_hz))) > 1.0


def test_the_jacobians_are_the_clipped_points_outside_the_box_and_the_true_ones_on_its_edges(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Beyond a bound the design holds the bound's value (the clip), so a parameter past it has no slope there; on
    the bound itself (and inside) the slope is the loop's own, the same as just inside."""
    seen = _record(monkeypatch)
    assert design_loop(FRF, fit_rigid_body(FRF), START, (), BOUND, SETTINGS, f_design_hz=F_DESIGN) is not None
    (_, x0), kw = seen.calls[0], seen.kw[0]
    jac, (con,) = kw["jac"], kw["constraints"]
    b = kw["bounds"]
    for j, edge in ((0, b.ub[0]), (3, b.ub[3]), (1, b.lb[1]), (2, b.lb[2])):
        on = x0.copy()
        on[j] = edge
        past = on.copy()
        past[j] = edge + (5.0 if edge == b.ub[j] else -5.0)
        inward = on.copy()
        inward[j] = edge + (-1e-7 if edge == b.ub[j] else 1e-7)
        assert jac(past)[j] == 0.0 and np.all(con.jac(past)[:, j] == 0.0)
        g_on, g_in = jac(on)[j], jac(inward)[j]
        assert g_on != 0.0 and g_on == pytest.approx(g_in, rel=1e-4)
        col = con.jac(inward)[:, j]
        np.testing.assert_allclose(con.jac(on)[:, j], col, rtol=0.0, atol=1e-4 * float(np.max(np.abs(col))))
        others = [k for k in range(4) if k != j]
        np.testing.assert_allclose(jac(past)[others], jac(on)[others], rtol=1e-12)
