"""The controller's realisations as the tuner hears them on ``/controller/realisation`` (latched), for
:class:`~ift_ros.ros.nodes.graph_rig.GraphRig`.

Each realisation carries the controller's version and its parameters. :class:`Realisations` keeps the newest version
heard with its parameters (a realisation of an older or the same version changes nothing: a restarted controller
repeats its last one), and the newest message of any version. The parameters of the set the rig sent last are not
parsed (and validated) again when a realisation shows them, on the campaign's critical path. It has no node of its
own: the rig's subscription gives it the messages, its caller takes them in the waiting thread.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol

from ift_ros.core.model.controllers import ControllerParams
from ift_ros.errors import IftRosError
from ift_ros.ros import convert
from ift_ros.ros.errors import GraphError


class _Caller(Protocol):
    def spin_until(self, done: Callable[[], bool], timeout_s: float, *, drain: bool = False) -> bool: ...


class _Logger(Protocol):
    def error(self, message: str) -> Any: ...


class Realisations:
    """The newest controller version heard, with its parameters.

    Parameters
    ----------
    caller : Caller
        Takes the realisations in the calling thread (``spin_until``, :class:`~ift_ros.ros.runtime.Caller`).
    logger : logger
        Says when a realisation cannot be used.

    Attributes
    ----------
    latest : tuple of (int, ControllerParams) or None
        The newest version heard and its parameters (None before the first).
    """

    def __init__(self, caller: _Caller, logger: _Logger) -> None:
        self._caller, self._log = caller, logger
        self.latest: tuple[int, ControllerParams] | None = None
        self._stamp: tuple[int, int] = (0, 0)  # the latest's
        self._newest: Any = None  # the newest message heard, whatever its version
        self._sent: tuple[Any, ControllerParams] | None = None  # the last set sent, as a message and as built

    def on_message(self, m: Any) -> None:
        """Take a ``ControllerRealisation`` message (the subscription's callback)."""
        self._newest = m
        if self.latest is not None and m.version <= self.latest[0]:
            return
        sent = self._sent
        if sent is not None and m.params == sent[0] and convert.realises(m, sent[1]):
            p = sent[1]
        else:
            try:
                p = convert.realised_params_from_msg(m)
            except IftRosError as exc:
                self._log.error(f"unusable controller realisation {m.version}: {exc}")
                return
        self.take(m, p)

    def take(self, m: Any, p: ControllerParams) -> None:
        """Hold ``m``'s version, with its parameters ``p``, as the latest."""
        self.latest, self._stamp = (int(m.version), p), (m.stamp.sec, m.stamp.nanosec)

    def sending(self, m: Any, p: ControllerParams) -> None:
        """Note the set about to be sent: its parameters ``p`` and their message ``m`` (``ControllerParams``)."""
        self._sent = (m, p)

    def wait(
        self, pred: Callable[[int, ControllerParams], bool], timeout_s: float, what: str
    ) -> tuple[int, ControllerParams]:
        """Take realisations in this thread until the latest satisfies ``pred(version, params)``; returns it.

        Raises
        ------
        GraphError
            Naming ``what``, when none does within ``timeout_s`` (s).
        """
        if not self._caller.spin_until(lambda: self.latest is not None and pred(*self.latest), timeout_s, drain=True):
            raise GraphError(f"{what}: /controller/realisation did not show it within {timeout_s:g} s")
        assert self.latest is not None
        return self.latest

    def wait_newer(self, timeout_s: float) -> Any | None:
        """Take realisations in this thread until a message stamped after the latest comes, whatever its version (a
        restarted controller repeats its own); it, or None after ``timeout_s`` (s)."""
        before = self._stamp

        def shown() -> bool:
            m = self._newest
            return m is not None and (m.stamp.sec, m.stamp.nanosec) > before

        return self._newest if self._caller.spin_until(shown, timeout_s, drain=True) else None
