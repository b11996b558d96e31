"""The gate every feedback controller passes before it reaches the stage: judged on the *measured* FRF only.

A parameter set is safe when the Nyquist test on the measured FRF says the loop is stable (certainly) and, when
the robustness constraint is on, ``g = max(|S|_dB - S_b) <= epsilon`` (paper 1 eq. 3 and remark 1).

:func:`judge` is the gate as the controller node runs it: on its own :class:`GateSettings` when no campaign owns
the controller, and on the bound and epsilon of the campaign that owns it otherwise (a campaign whose promise is
looser than the gate's settings is refused when it claims the controller: :func:`campaign_within_gate`).
"""

from __future__ import annotations

from dataclasses import dataclass

from ift_ros.core.declare import check_declared, setting
from ift_ros.core.identify.frf import FrequencyResponse
from ift_ros.core.identify.stability import StabilityVerdict, loop_stability_and_response
from ift_ros.core.model.controllers import ControllerParams, realise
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
