"""The gate every feedback controller passes before it reaches the stage: judged on the *measured* FRF only.

A parameter set is safe when the Nyquist test on the measured FRF says the loop is stable (certainly) and, when
the robustness constraint is on, ``g = max(|S|_dB - S_b) <= epsilon`` (paper 1 eq. 3 and remark 1).

**The FRF's first points.** A Welch FRF point at ``f`` averages the plant over the Hann window's main lobe,
``f +- 2`` resolution steps, which at the first points (3 to 7 steps) is a large share of ``f``: there the estimate
is off by 13-21 % on a mass-damper whose loop crosses over at 8 Hz with a 2 Hz resolution and no disturbance at
all, and by up to 45 % after a disturbance's onset (the 1 % above the tenth step), against ``scipy``'s response of
the true plant. Where the loop passes near -1 at those points that error hides its distance: a loop with
``max|S|`` 17 dB measured 10 dB and passed a 9.5 + 0.5 dB bound. So the gate takes each point below
:data:`COARSE_STEPS` steps as known only within :data:`COARSE_ERROR` of ``L``: -1 must lie outside that disk, and
with the bound on, ``|S|`` at its edge nearest -1 within ``S_b + epsilon``; else the FRF cannot certify the loop,
and the reason says what a user does (a finer FRF resolution, a loop that stays away from -1 there). A loop
whose gain is high at those points (``|L| >> 1``: a crossover well above them) is unaffected.

:func:`judge` is the gate as the controller node runs it: on its own :class:`GateSettings` when no campaign owns
the controller, and on the bound and epsilon of the campaign that owns it otherwise (a campaign whose promise is
looser than the gate's settings is refused when it claims the controller: :func:`campaign_within_gate`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ift_ros.core.declare import check_declared, setting
from ift_ros.core.identify.frf import FrequencyResponse, welch_resolution_hz
from ift_ros.core.identify.stability import StabilityVerdict, loop_stability_and_response
from ift_ros.core.model.controllers import ControllerParams, realise
from ift_ros.core.model.lti import ComplexArray
from ift_ros.core.tune.ift import SensitivityBound, bound_excess_db, constraint_g
from ift_ros.errors import InvalidParameterError


@dataclass(frozen=True)
class GateSettings:
    """The controller's own safety gate, in force when no campaign owns the controller (section ``safety`` of a
    scenario, the controller's ``safety.*`` parameters)."""

    enforce: bool = setting(True, description="judge every feedback change on the last measured FRF")
    check_bound: bool = setting(
        True, description="also require g <= epsilon_db for the bound (false: stability only, e.g. plain IFT)"
    )
    sb_db: float = setting(9.5, unit="dB", lo=0.0, hi=60.0, lo_open=True, description="the gate's bound S_b")
    epsilon_db: float = setting(0.5, unit="dB", lo=0.0, hi=20.0, description="the gate's accepted violation")

    def __post_init__(self) -> None:
        check_declared(self)

    @property
    def bound(self) -> SensitivityBound:
        return SensitivityBound(self.sb_db)


@dataclass(frozen=True)
class SafetyVerdict:
    """Whether a controller may be applied, and why not."""

    safe: bool
    g_db: float
    stability: StabilityVerdict
    reason: str = ""


COARSE_STEPS = 8
"""A Welch FRF's points below this many steps of its resolution (``f < COARSE_STEPS resolution``) are its first
ones (:func:`~ift_ros.core.identify.frf.welch_resolution_hz`)."""
COARSE_ERROR = 0.5
"""How far from the true ``L`` (relative) the gate takes an FRF's first point to be (module docstring)."""


def first_points_reason(
    frf: FrequencyResponse, c: ComplexArray, bound: SensitivityBound | None, epsilon_db: float
) -> str:
    """Why the FRF's first points cannot certify the loop of controller response ``c`` (at ``frf.f_hz``), "" when
    they can (module docstring)."""
    f = frf.f_hz
    step = welch_resolution_hz(frf)  # 0 for an FRF that is no Welch estimate: no first points to doubt
    first = np.flatnonzero(f < COARSE_STEPS * step)
    if first.size == 0:
        return ""
    loop = c[first] * frf.response[first]
    reach = np.abs(1.0 + loop) - COARSE_ERROR * np.abs(loop)
    limit = np.full(first.size, np.inf) if bound is None else bound.at(f[first]) + epsilon_db
    with np.errstate(divide="ignore"):
        worst_db = np.where(reach > 0.0, -20.0 * np.log10(np.maximum(reach, 1e-300)), np.inf)
    bad = np.flatnonzero(worst_db > limit)
    if bad.size == 0:
        return ""
    i = bad[np.argmax(worst_db[bad] - limit[bad])]
    where = (
        f"at {f[first[i]]:g} Hz ({f[first[i]] / step:.0f} steps of the FRF's {step:g} Hz) |1 + L| = "
        f"{abs(1.0 + loop[i]):.3g} with |L| = {abs(loop[i]):.3g}"
    )
    if reach[i] <= 0.0:
        what = f"-1 lies within {COARSE_ERROR:.0%} of L, the error of a Welch FRF's first points"
    else:
        what = (
            f"|S| may reach {worst_db[i]:.1f} dB > S_b + epsilon = {limit[i]:.1f} dB within {COARSE_ERROR:.0%} of L, "
            "the error of a Welch FRF's first points"
        )
    return (
        f"the FRF's first points cannot certify the loop: {where}: {what}; measure the FRF with a finer resolution "
        f"(frf.resolution_hz; these points then lie {COARSE_STEPS} or more steps up) or start from a loop that "
        f"stays away from -1 below {COARSE_STEPS * step:g} Hz"
    )


def check_controller(
    params: ControllerParams,
    frf: FrequencyResponse,
    *,
    bound: SensitivityBound | None = None,
    epsilon_db: float = 0.5,
) -> SafetyVerdict:
    """Judge ``params`` against the measured ``frf``; ``bound=None`` checks stability only."""
    stab, c = loop_stability_and_response(realise(params), frf)  # C(e^jw) computed once for both checks
    g = constraint_g(params, frf, bound, c) if bound is not None else float("nan")
    if not stab.certain:
        return SafetyVerdict(False, g, stab, f"stability cannot be certified on the measured FRF: {stab.reason}")
    if not stab.stable:
        return SafetyVerdict(False, g, stab, f"unstable on the measured FRF: {stab.reason}")
    first = first_points_reason(frf, c, bound, epsilon_db)
    if first:
        return SafetyVerdict(False, g, stab, f"stability cannot be certified on the measured FRF: {first}")
    if bound is not None and g > epsilon_db:
        return SafetyVerdict(
            False,
            g,
            stab,
            f"violates the sensitivity bound on the measured FRF: g = {g:.3f} dB > epsilon = {epsilon_db} dB",
        )
    return SafetyVerdict(True, g, stab, "")


FEEDBACK_FIELDS = ("kp", "fd_hz", "fi_hz", "lowpass", "notches")
"""The fields of :class:`~ift_ros.core.model.controllers.ControllerParams` the feedback loop is made of."""


def feedback_part(p: ControllerParams) -> tuple[object, ...]:
    """What of ``p`` the feedback loop is made of (a set that changes it passes the gate)."""
    return (*(getattr(p, name) for name in FEEDBACK_FIELDS), p.ts_s, p.notch_gain)


def judge(
    current: ControllerParams,
    candidate: ControllerParams,
    frf: FrequencyResponse | None,
    gate: GateSettings,
    *,
    campaign_bound: SensitivityBound | None = None,
    campaign_epsilon_db: float | None = None,
) -> SafetyVerdict | None:
    """The controller's gate on ``candidate`` replacing ``current``; None when the gate does not act (it is off,
    no FRF was measured yet, or the feedback loop is unchanged).

    The bound is the campaign's (``campaign_bound``, ``campaign_epsilon_db``) while a campaign owns the controller,
    else the gate's own; ``gate.check_bound`` off judges stability only.
    """
    if not gate.enforce or frf is None or feedback_part(candidate) == feedback_part(current):
        return None
    if not gate.check_bound:
        return check_controller(candidate, frf, bound=None)
    if campaign_bound is not None:
        eps = gate.epsilon_db if campaign_epsilon_db is None else campaign_epsilon_db
        return check_controller(candidate, frf, bound=campaign_bound, epsilon_db=eps)
    return check_controller(candidate, frf, bound=gate.bound, epsilon_db=gate.epsilon_db)


def campaign_within_gate(bound: SensitivityBound, epsilon_db: float, gate: GateSettings, *, what: str) -> None:
    """Refuse a campaign whose bound allows more than the gate does (``S_b + epsilon`` above the gate's anywhere).

    Raises
    ------
    InvalidParameterError
        Naming ``what`` (``sb_db``), both settings and where the campaign's is looser.
    """
    if not gate.enforce or not gate.check_bound:
        return
    excess, f_hz = bound_excess_db(bound, epsilon_db, gate.bound, gate.epsilon_db)
    if excess > 1e-9:
        at = f" at {f_hz:g} Hz" if bound.is_curve else ""
        raise InvalidParameterError(
            what,
            bound.plain(),
            f"with epsilon_db={epsilon_db:g} it allows max|S| up to {excess:.3g} dB more{at} than the controller's "
            f"safety gate accepts (S_b + epsilon must stay <= {gate.sb_db + gate.epsilon_db:g} dB: safety.sb_db "
            f"{gate.sb_db:g} + safety.epsilon_db {gate.epsilon_db:g}); tighten the campaign's bound or raise "
            "the gate's",
        )
