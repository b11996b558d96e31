"""What the tuner answers of a campaign that ran: the parameters it names with their final values, and the answer's
message (how it stopped, the settings it promised with their sources, what it did not enforce).

Plain functions of the core's results, no rclpy; :func:`ift_ros.ros.convert.result_to_response` writes them into the
``Tune`` response.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ift_ros.core.model.controllers import feedforward_names
from ift_ros.core.model.lti import FloatArray
from ift_ros.core.tune.autotune import AutotuneResult, refined_names, rho_named
from ift_ros.core.tune.campaign import CampaignSettings, rho_of
from ift_ros.core.tune.modes import GATED_MODES, CampaignMode
from ift_ros.core.tune.precedence import Resolved
from ift_ros.core.tune.tuning import CampaignResult

FEEDBACK_REPORTED = (
    "feedback.sb_db",
    "feedback.epsilon_db",
    "feedback.alpha_m2",
    "feedback.gamma0",
    "feedback.frf_margin_db",
)
"""The feedback settings a campaign's answer names with their sources."""
AUTOTUNE_REPORTED = ("feedback.sb_db", "feedback.epsilon_db", "placement.margin_db")
"""What an autotune campaign's answer names with their sources (it keeps ``|S| <= S_b - margin`` on the FRF)."""


def with_promise(resolved: Resolved, note: str) -> str:
    """``note`` (what the campaign does not enforce, or "") after the settings a gated campaign promises, with their
    sources (:data:`FEEDBACK_REPORTED`, :data:`AUTOTUNE_REPORTED`); ``note`` alone in another mode."""
    mode = resolved.settings.mode
    if mode not in GATED_MODES:
        return note
    promise = resolved.line(AUTOTUNE_REPORTED if mode == CampaignMode.AUTOTUNE else FEEDBACK_REPORTED)
    return f"{promise}; {note}" if note else promise


def final_parameters(result: CampaignResult, settings: CampaignSettings) -> tuple[list[str], FloatArray]:
    """The parameters the answer names and their final values: the result's own names, else the mode's (feedback:
    ``settings.feedback.parameters``; feedforward: its gains; combined: both; autotune: what it refined), shape
    (len(names),)."""
    names = settings.feedback.parameters
    ff_names = feedforward_names(settings.feedforward.parameters)
    defaults: dict[str, tuple[str, ...]] = {
        CampaignMode.FEEDBACK: tuple(names),
        CampaignMode.FEEDFORWARD: ff_names,
        CampaignMode.COMBINED: ff_names + tuple(names),
        CampaignMode.AUTOTUNE: refined_names(len(result.final.notches)),
    }
    named = list(result.parameter_names or defaults.get(result.mode, ()))
    if result.mode == CampaignMode.AUTOTUNE:  # the final set's own: autotune ends on the best set it measured
        return named, rho_named(result.final, tuple(named))
    if result.mode == CampaignMode.COMBINED and result.steps:  # its vector follows its parts' order
        return named, result.rho_history[-1]
    return named, rho_of(result.final, result.mode, names, feedforward=ff_names)


def summary(
    result: CampaignResult,
    names: Sequence[str],
    values: Sequence[float],
    *,
    mode: str,
    elapsed_s: float,
    notch_gain: str,
    autotune: AutotuneResult | None,
    note: str,
) -> str:
    """The answer's message: how the campaign stopped, its iterations in ``elapsed_s`` (s), the final ``values`` of
    ``names`` (rounded to 6 decimals), in feedback ``mode`` the notch gain reading (eq. (30)), an autotune's account,
    and ``note``."""
    final = dict(zip(names, np.round(values, 6).tolist(), strict=True))
    line = f"{result.stopped}: {len(result.steps)} iterations in {elapsed_s:.2f} s, final {final}"
    line += f"; eq. (30) notch gain read {notch_gain}" if mode == CampaignMode.FEEDBACK else ""
    line += f"; {autotune.summary()}" if autotune is not None else ""
    return line + (f"; {note}" if note else "")
