"""A campaign's hold on ``/controller``: its ``campaign.id``, ``campaign.owner`` and the bound it promised, set and
cleared in one ``set_parameters_atomically`` call each, for :class:`~ift_ros.ros.nodes.graph_rig.GraphRig`.

While a campaign holds it, the controller refuses any set of its parameters that does not name the campaign, and its
gate judges every set on the promised bound besides its own ``safety.*``. The claim names this process
(``campaign.owner``): a lock whose owner stops beating is dropped. A controller that restarts comes back without the
lock; :meth:`ControllerClaim.restarted` tells it, :meth:`ControllerClaim.renew` sets the lock again. It has no node of
its own: the caller, the client and the controller's liveness are given.
"""

from __future__ import annotations

from typing import Any

from rcl_interfaces.srv import SetParametersAtomically
from rclpy.parameter import Parameter

from ift_ros.core.tune.ift import SensitivityBound
from ift_ros.ros import params
from ift_ros.ros.errors import ControllerRefusedError
from ift_ros.ros.runtime import INSTANCE, Caller, Peer


class ControllerClaim:
    """One campaign's claim of the controller at a time.

    Parameters
    ----------
    caller : Caller
        Makes the calls.
    client : client
        The controller's ``set_parameters_atomically``.
    controller : Peer
        The controller's liveness (its instance, gone or not).

    Attributes
    ----------
    campaign_id : str
        The campaign that holds the controller ("" when none does).
    instance : str
        The controller instance it holds ("" when not known).
    """

    def __init__(self, caller: Caller, client: Any, controller: Peer) -> None:
        self._caller, self._client, self._controller = caller, client, controller
        self.campaign_id = ""
        self.instance = ""
        self._promise: tuple[SensitivityBound | None, float] = (None, 0.0)  # the claim's bound and epsilon

    def claim(self, campaign_id: str, bound: SensitivityBound | None, epsilon_db: float, *, timeout_s: float) -> None:
        """Take the controller for ``campaign_id`` and the bound it promised (``bound``, ``epsilon_db`` dB), within
        ``timeout_s`` (s).

        Raises
        ------
        ControllerRefusedError
            With the controller's reason.
        GraphError
            If the controller does not answer.
        """
        self._send(campaign_id, bound, epsilon_db, timeout_s)
        self.campaign_id = campaign_id
        self._promise = (bound, epsilon_db)
        self.instance = self._controller.current()

    def release(self, *, timeout_s: float) -> None:
        """Give the controller back (``campaign.id`` and its bound cleared); nothing when no campaign holds it. A
        controller gone meanwhile is only let go: the restarted one starts without the lock.

        Raises
        ------
        IftRosError
            When the controller does not answer or refuses; no campaign holds it any more all the same.
        """
        if not self.campaign_id:
            return
        gone, self.campaign_id = self._controller.gone, ""
        if not gone:
            self._send("", None, 0.0, timeout_s)

    def restarted(self) -> bool:
        """Whether the controller the campaign holds restarted (another instance beats); the claim then holds the new
        instance, which runs without the lock until :meth:`renew`."""
        instance = self._controller.current()
        if not self.campaign_id or not self.instance or not instance or instance == self.instance:
            return False
        self.instance = instance
        return True

    def lost(self) -> bool:
        """Whether a campaign holds the controller and the instance it holds is gone or replaced."""
        moved = self._controller.gone or self._controller.current() != self.instance
        return bool(self.campaign_id and self.instance and moved)

    def renew(self, *, timeout_s: float) -> None:
        """Set the lock again on a restarted controller, with the bound the campaign promised (raises as
        :meth:`claim`)."""
        self._send(self.campaign_id, *self._promise, timeout_s)

    def _send(self, campaign_id: str, bound: SensitivityBound | None, epsilon_db: float, timeout_s: float) -> None:
        owner = INSTANCE if campaign_id else ""  # the claim names this process: a lock it cannot watch is dropped
        msgs = params.to_parameter_msgs(params.campaign_bound_values(bound, epsilon_db))
        req = SetParametersAtomically.Request(
            parameters=[
                *msgs,
                Parameter(params.CAMPAIGN_ID, value=campaign_id).to_parameter_msg(),
                Parameter(params.CAMPAIGN_OWNER, value=owner).to_parameter_msg(),
            ]
        )
        result = self._caller.call(self._client, req, timeout_s, peer=self._controller).result
        if not result.successful:
            raise ControllerRefusedError(
                f"the controller refused {params.CAMPAIGN_ID}={campaign_id!r}: {result.reason}"
            )
