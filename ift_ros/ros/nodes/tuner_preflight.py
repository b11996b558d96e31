"""What the tuner checks before a campaign runs or is recorded, and the initial parameters it applies first.

:func:`campaign_settings` resolves and validates the settings; :class:`Preflight` refuses what the campaign could not
do on this graph: a stage that is not active, ``feedback_parameters`` the controller does not have,
``initial_parameters`` that make no controller (or that the mode does not take), and (feedback) settings the
controller's safety gate would refuse mid-campaign. :meth:`Preflight.apply_initial` applies ``initial_parameters``
only once the FRF measured with the controller in force says they are safe. It imports no rclpy: the rig and the
gate's settings are given (a test drives it with stand-ins).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Protocol

from ift_ros.core.identify.frf import FrequencyResponse
from ift_ros.core.model.controllers import (
    FEEDBACK_RHO_NAMES,
    FEEDFORWARD_RHO_NAMES,
    ControllerParams,
    feedback_names,
)
from ift_ros.core.model.trajectories import JerkProfile
from ift_ros.core.tune.campaign import CampaignSettings
from ift_ros.core.tune.ff_tuning import check_feedforward_reference
from ift_ros.core.tune.ift import FeedbackSettings
from ift_ros.core.tune.modes import GATED_MODES, CampaignMode
from ift_ros.core.tune.precedence import Resolved, resolve
from ift_ros.core.tune.safety import campaign_within_gate, check_controller
from ift_ros.errors import InvalidParameterError, UnsafeControllerError
from ift_ros.ros import params
from ift_ros.ros import settings as settings_io
from ift_ros.ros.errors import GraphError
from ift_ros.ros.names import qualified
from ift_ros.ros.nodes.tuner_view import TunerView

STAGE_ACTIVE = "active"
"""The stage's lifecycle state (``lifecycle_msgs/msg/State`` label) in which it runs experiments."""


def campaign_settings(
    view: TunerView, req: Any, *, parameters: Mapping[str, Any] | None = None, first_experiment_id: int
) -> Resolved:
    """The campaign's settings: the scenario's, under the tuner's ``tuning.*`` ``parameters`` (flat names, from
    :func:`~ift_ros.ros.settings.settings_from_parameters`), under what the request ``req`` (a ``Tune`` request or
    action goal) names; validated by the core, with where each came from (:func:`ift_ros.core.tune.precedence.resolve`).

    A notch index the controller does not have is refused by :meth:`Preflight.check`, which knows it.

    Raises
    ------
    InvalidParameterError
        Naming the setting (``mode``, ``iterations``, ``sb_db``, ``feedback.epsilon_db``, ``feedback_parameters``,
        ...).
    """
    resolved = resolve(
        view.campaign, view.campaign_keys, parameters=parameters, request=settings_io.request_overrides(req)
    )
    return Resolved(dataclasses.replace(resolved.settings, first_experiment_id=first_experiment_id), resolved.sources)


def with_rho(
    base: ControllerParams,
    mode: str,
    rho: Sequence[float],
    names: Sequence[str] = FEEDBACK_RHO_NAMES,
    *,
    feedforward: Sequence[str] = FEEDFORWARD_RHO_NAMES,
) -> ControllerParams:
    """``base`` with the tuned vector of ``mode`` replaced by ``rho`` (``initial_parameters``; feedback: the
    parameters ``names``; feedforward: the gains ``feedforward``).

    Raises
    ------
    InvalidParameterError
        If ``rho`` has the wrong length or makes an invalid controller.
    """
    try:
        if mode == CampaignMode.FEEDBACK:
            return base.with_feedback_vector(names, rho)
        if mode == CampaignMode.FEEDFORWARD:
            return base.with_feedforward_vector(feedforward, rho)
        return base.with_ripple_theta(rho)
    except InvalidParameterError as exc:
        raise InvalidParameterError("initial_parameters", list(rho), str(exc)) from None


class _Rig(Protocol):
    def stage_state(self) -> str: ...

    def current_controller(self) -> ControllerParams: ...

    def identify_frf(self, *, experiment_id: int) -> FrequencyResponse: ...

    def apply_controller(self, params_: ControllerParams) -> None: ...


class Preflight:
    """The tuner's checks of a campaign against the graph, before it is claimed or recorded.

    Parameters
    ----------
    rig : GraphRig
        The stage's state, the controller in force, the FRF and the parameter sets.
    trajectory : JerkProfile
        The tuning reference (the feedforward gains need the derivatives it has).
    namespace : str
        The graph's namespace, for the messages.
    gate_values : callable
        ``/controller``'s ``safety.*`` parameters by name (an unset one is None).
    """

    def __init__(
        self, rig: _Rig, trajectory: JerkProfile, namespace: str, gate_values: Callable[[], Mapping[str, Any]]
    ) -> None:
        self._rig, self._trajectory, self._namespace, self._gate_values = rig, trajectory, namespace, gate_values

    def check(self, settings: CampaignSettings, initial: Sequence[float] | None) -> str:
        """Refuse what the campaign could not do, ``initial`` (``initial_parameters``, None: the controller's)
        included; returns a note for the answer ("" or what is not enforced).

        Raises
        ------
        GraphError
            The stage is not active.
        InvalidParameterError
            Naming the request field or setting.
        """
        self._check_stage()
        current = self._rig.current_controller()
        names = settings.feedback.parameters
        if settings.mode == CampaignMode.FEEDBACK:
            feedback_names(names, len(current.notches))  # raises naming feedback_parameters
        if initial is not None:
            if settings.mode in (CampaignMode.COMBINED, CampaignMode.AUTOTUNE):
                raise InvalidParameterError(
                    "initial_parameters",
                    initial,
                    f"not taken in mode {settings.mode}: set /controller's parameters first",
                )
            # raises naming initial_parameters
            with_rho(current, settings.mode, initial, names, feedforward=settings.feedforward.parameters)
        if settings.mode in (CampaignMode.FEEDFORWARD, CampaignMode.COMBINED):
            check_feedforward_reference(settings.feedforward.parameters, self._trajectory)  # ff_snap needs snap
        if settings.mode == CampaignMode.RIPPLE and current.ripple is None:
            raise InvalidParameterError(
                "mode", "ripple", "needs ripple compensation on /controller (ripple_enabled: true)"
            )
        if settings.mode == CampaignMode.AUTOTUNE and not settings.feedback.constrained:
            raise InvalidParameterError(
                "constrained", False, "autotune keeps |S| <= S_b - margin on the measured FRF for every set it applies"
            )
        return self._check_gate(settings.feedback) if settings.mode in GATED_MODES else ""

    def _check_stage(self) -> None:
        """Refuse a campaign while the stage is not active (a graph still coming up: the launcher activates the
        stage once every node's services are visible), before the controller is claimed or a bag opened."""
        state = self._rig.stage_state()
        if state != STAGE_ACTIVE:
            stage = qualified(self._namespace, "stage")
            raise GraphError(
                f"{stage} is {state}, not active: a campaign starts only on an active stage (the launcher activates "
                f"it once the graph is up; else `ros2 lifecycle set {stage} activate`); nothing was claimed or recorded"
            )

    def _check_gate(self, fb: FeedbackSettings) -> str:
        """Refuse feedback settings the controller's safety gate would refuse mid-campaign (a bound looser than its
        own anywhere, plain IFT while it checks the bound); say what the campaign does not enforce."""
        gate = params.gate_from_values(self._gate_values())
        if gate.enforce and gate.check_bound:
            if not fb.constrained:
                raise InvalidParameterError(
                    "constrained",
                    False,
                    f"plain IFT would be refused by /controller's safety gate ({params.SAFETY_CHECK_BOUND} is on: "
                    f"g <= {gate.epsilon_db:g} dB for S_b = {gate.sb_db:g} dB); to run it on purpose, first "
                    f"`ros2 param set /controller {params.SAFETY_CHECK_BOUND} false` (stability is still checked)",
                )
            campaign_within_gate(fb.bound, fb.epsilon_db, gate, what="sb_db")
            return ""
        if fb.constrained:
            return ""
        checks = "checks stability only" if gate.enforce else "is off"
        return (
            f"unconstrained: plain IFT, the sensitivity bound is not enforced (the controller's safety gate {checks})"
        )

    def apply_initial(self, settings: CampaignSettings, rho: Sequence[float], experiment_id: int) -> int:
        """Apply ``initial_parameters`` ``rho``; in feedback mode only if the FRF measured (as experiment
        ``experiment_id``) with the controller in force says they are stable and (constrained) within the bound, so
        an unsafe controller never runs. Returns the next free experiment id.

        Raises
        ------
        UnsafeControllerError
            The gate refuses them on that FRF; nothing applied.
        """
        start = with_rho(
            self._rig.current_controller(),
            settings.mode,
            rho,
            settings.feedback.parameters,
            feedforward=settings.feedforward.parameters,
        )
        fb = settings.feedback
        if settings.mode == CampaignMode.FEEDBACK:
            frf = self._rig.identify_frf(experiment_id=experiment_id)
            experiment_id += 1
            verdict = check_controller(start, frf, bound=fb.bound if fb.constrained else None, epsilon_db=fb.epsilon_db)
            if not verdict.safe:
                raise UnsafeControllerError(
                    f"initial_parameters {list(rho)} refused on the FRF measured with the controller in force: "
                    f"{verdict.reason}; nothing applied"
                )
        self._rig.apply_controller(start)
        return experiment_id
