"""The gate every feedback controller passes before it reaches the stage: judged on the *measured* FRF only.

A parameter set is safe when the Nyquist test on the measured FRF says the loop is stable (certainly) and, when
the robustness constraint is on, ``g = max(|S|_dB - S_b) <= epsilon`` (paper 1 eq. 3 and remark 1).
"""

from __future__ import annotations

from dataclasses import dataclass

from ift_ros.core.controllers import ControllerParams, realise
from ift_ros.core.frf import FrequencyResponse
from ift_ros.core.ift import SensitivityBound, constraint_g
from ift_ros.core.stability import StabilityVerdict, loop_stability_and_response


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
