"""Errors of the ROS layer; all derive from :class:`~ift_ros.errors.IftRosError`, so nodes answer them alike."""

from __future__ import annotations

from ift_ros.errors import IftRosError


class GraphError(IftRosError):
    """A node, service or message the graph needs did not answer in time, or answered nonsense."""


class ControllerRefusedError(IftRosError):
    """The controller node refused a parameter set; the message carries its reason."""


class HostsError(IftRosError):
    """The emulated hosts (:mod:`ift_ros.ros.tools.hosts`) could not be made: not root, no ``ip``, or the kernel
    refused a network namespace or a veth pair."""


class ControllerStateError(IftRosError):
    """The controller's durable state (its last accepted set) cannot be read or used."""


class InterfaceError(IftRosError, ValueError):
    """DDS cannot be bound to the named interface (``--interface``): it is absent, has no IPv4 address, or a tunnel
    peer is reached through another interface. The graph is not opened."""
