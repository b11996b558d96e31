"""One error hierarchy for ift-ros.

Every error the project raises on purpose derives from :class:`IftRosError`. Nodes catch it and turn it into a
``success: false`` reply carrying ``str(error)``; nothing else in the graph has to know the subclasses.
"""

from __future__ import annotations


class IftRosError(Exception):
    """Base class of every error ift-ros raises on purpose."""


def is_interrupt(exc: BaseException | None) -> bool:
    """Whether ``exc`` is a Ctrl-C: a ``KeyboardInterrupt``, or an exception it directly caused (``__cause__``; an
    error raised while one was being handled is not one).

    Why the second case: a Ctrl-C raises ``KeyboardInterrupt`` wherever Python code runs, also inside rclpy's C++
    layer while pybind11 converts a value for it (a message being built). pybind11 then raises ``TypeError: Unable to
    convert function return value to a Python type!`` with the ``KeyboardInterrupt`` as its cause; taken for
    anything else, a second Ctrl-C of ``ift-ros tune`` would end it with a traceback and code 1 instead of 130.
    """
    seen: set[int] = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__
    return False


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
