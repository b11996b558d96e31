"""The tuner's ``tuning.*`` parameters: one per campaign setting (:func:`~ift_ros.ros.settings.tuning_parameters`),
declared from the setting's declaration and starting from the scenario's value. A value that makes invalid campaign
settings is refused by name, at start-up (a ``--params-file``'s stops the node) and in a set; an accepted set
applies from the next campaign.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter

from ift_ros.core.tune.precedence import resolve
from ift_ros.errors import IftRosError
from ift_ros.ros import params
from ift_ros.ros import settings as settings_io
from ift_ros.ros.nodes.tuner_view import TunerView
from ift_ros.ros.runtime import declare_typed


class TuningParameters:
    """Declares ``node``'s ``tuning.*`` parameters for the scenario ``view`` and checks every set of them.

    Raises
    ------
    InvalidParameterError
        At construction, naming the setting a start-up value makes invalid.
    """

    def __init__(self, node: Node, view: TunerView) -> None:
        self._node, self._view = node, view
        start = settings_io.tuning_parameter_values(view.campaign)
        for tp in settings_io.tuning_parameters():
            spec = params.ParamSpec(tp.name, tp.kind, tp.setting)
            declare_typed(node, tp.name, start[tp.name], params.descriptor(spec, ts_s=view.ts_s))
        self.values()  # a --params-file's values are checked here: a bad one stops the node at start
        node.add_on_set_parameters_callback(self._on_set)

    def values(self, changes: Sequence[Parameter] = ()) -> dict[str, Any]:
        """The campaign settings the ``tuning.*`` parameters say (flat names), with ``changes`` applied; checked by
        resolving them over the scenario.

        Raises
        ------
        InvalidParameterError
            Naming the setting.
        """
        names = [tp.name for tp in settings_io.tuning_parameters()]
        values = {n: self._node.get_parameter(n).value for n in names}
        values.update({p.name: p.value for p in changes if p.name in values})
        flat = settings_io.settings_from_parameters(values)
        resolve(self._view.campaign, self._view.campaign_keys, parameters=flat)
        return flat

    def _on_set(self, changes: list[Parameter]) -> SetParametersResult:
        """Refuse a ``tuning.*`` set that makes invalid campaign settings (it applies from the next campaign)."""
        if not any(p.name.startswith(settings_io.TUNING_PREFIX) for p in changes):
            return SetParametersResult(successful=True)
        try:
            self.values(changes)
        except (IftRosError, TypeError, ValueError) as exc:
            named = ", ".join(p.name for p in changes if p.name.startswith(settings_io.TUNING_PREFIX))
            return SetParametersResult(successful=False, reason=f"{named}: {exc}")
        return SetParametersResult(successful=True)
