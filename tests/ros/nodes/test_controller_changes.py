"""Others' changes of /controller during a campaign, from hand-made parameter events: only a change of another
parameter, on the campaign's controller, while a campaign holds it, is named; the sentence is written out here."""

from __future__ import annotations

import pytest
from rcl_interfaces.msg import Parameter, ParameterEvent, ParameterType, ParameterValue

from ift_ros.ros.nodes.controller_changes import ControllerChanges

pytestmark = pytest.mark.ros


def _value(v: float | str) -> ParameterValue:
    if isinstance(v, str):
        return ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=v)
    return ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=v)


def _event(node: str, **values: float | str) -> ParameterEvent:
    """``node``'s event changing ``values`` (``safety__sb_db`` for ``safety.sb_db``)."""
    changed = [Parameter(name=n.replace("__", "."), value=_value(v)) for n, v in values.items()]
    return ParameterEvent(node=node, changed_parameters=changed)


def test_only_anothers_change_during_a_campaign_is_named() -> None:
    campaign = [""]
    changes = ControllerChanges("/x/controller", lambda: campaign[0])
    changes.on_event(_event("/x/controller", safety__sb_db=8.0))  # no campaign holds it
    campaign[0] = "c1"
    changes.on_event(_event("/controller", safety__sb_db=8.0))  # another graph's controller
    changes.on_event(_event("/x/controller", kp=9e6))  # a controller parameter: only the campaign's pass the lock
    changes.on_event(_event("/x/controller", campaign__id="c1", campaign__epsilon_db=0.5))  # the claim
    assert changes.sentence() == ""
    changes.on_event(_event("/x/controller", safety__sb_db=8.0, safety__epsilon_db=1.0))
    assert changes.changes == ["safety.sb_db=8.0", "safety.epsilon_db=1.0"]
    assert changes.sentence() == (
        "; /controller was changed during the campaign, not by it: safety.sb_db=8.0, safety.epsilon_db=1.0 "
        "(ROS 2 parameter events do not name who set them)"
    )
    changes.clear()
    assert changes.sentence() == ""
