"""The changes others make to ``/controller``'s parameters while a campaign holds it, for the campaign's answer.

A campaign's own sets name its ``campaign.id`` (:meth:`~ift_ros.ros.nodes.graph_rig.GraphRig.claim`); any other
change of the controller's parameters heard on the parameter events meanwhile is someone else's (ROS 2 parameter
events do not name who set them). :class:`ControllerChanges` is given the events; it has no node of its own.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from rclpy.parameter import parameter_value_to_python

from ift_ros.ros import params


class ControllerChanges:
    """What others changed of ``controller``'s parameters during the campaign that ``campaign`` names.

    Parameters
    ----------
    controller : str
        The controller's fully qualified name (``/controller``, ``/x/controller``).
    campaign : callable
        The id of the campaign that holds the controller now ("" when none does).
    """

    def __init__(self, controller: str, campaign: Callable[[], str]) -> None:
        self._controller, self._campaign = controller, campaign
        self.changes: list[str] = []
        """``name=value`` of each change of another, in the order heard."""

    def clear(self) -> None:
        """Forget the changes heard (a campaign begins)."""
        self.changes = []

    def on_event(self, m: Any) -> None:
        """Note a change in ``m`` (an ``rcl_interfaces/msg/ParameterEvent``) of the controller's parameters that is
        not the campaign's own: nothing while no campaign holds it, nor for an event that names ``campaign.id`` (the
        claim and its release) or a controller parameter (:data:`~ift_ros.ros.params.NAMES`: the lock lets only the
        campaign's own sets of them through)."""
        if m.node != self._controller or not self._campaign():
            return
        changed = [*m.new_parameters, *m.changed_parameters]
        names = {p.name for p in changed}
        if params.CAMPAIGN_ID in names or names & set(params.NAMES):  # the campaign's own, or its lock
            return
        for p in changed:
            self.changes.append(f"{p.name}={parameter_value_to_python(p.value)!r}")

    def sentence(self) -> str:
        """What the answer says of the changes heard ("" when none)."""
        if not self.changes:
            return ""
        return (
            "; /controller was changed during the campaign, not by it: "
            + ", ".join(self.changes)
            + " (ROS 2 parameter events do not name who set them)"
        )
