"""One error hierarchy for ift-ros.

Every error the project raises on purpose derives from :class:`IftRosError`. Nodes catch it and turn it into a
``success: false`` reply carrying ``str(error)``; nothing else in the graph has to know the subclasses.
"""

from __future__ import annotations


class IftRosError(Exception):
    """Base class of every error ift-ros raises on purpose."""


class InvalidParameterError(IftRosError, ValueError):
    """A parameter value is out of its allowed range; the message names the parameter and the range."""

    def __init__(self, name: str, value: object, allowed: str) -> None:
        self.name = name
        self.value = value
        self.allowed = allowed
        super().__init__(f"{name}={value!r} is invalid: {allowed}")


class ScenarioError(IftRosError, ValueError):
    """A scenario file is missing, malformed, or describes an impossible testbed."""


class UnsafeControllerError(IftRosError):
    """A controller was refused because the measured FRF says it violates the robustness constraint."""


class ExperimentAbortedError(IftRosError):
    """An experiment was aborted (interlock, timeout, missing node) and produced no usable data."""


class TuningError(IftRosError):
    """A tuning campaign cannot continue (singular Hessian, no safe candidate, bad configuration)."""


class FrfError(IftRosError, ValueError):
    """A frequency-response estimate or FRF data set is unusable (too few points, non-finite values)."""


class BagError(IftRosError):
    """A bag cannot be written, read or repaired (missing type, corrupt file, wrong layout)."""


class CampaignCancelledError(IftRosError):
    """A campaign was cancelled: raised by an executor instead of starting the call asked for (nothing ran)."""
