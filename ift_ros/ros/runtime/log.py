"""A node's log lines on the hot path, without rclpy's per-line inspection of the caller.

rclpy's logger resolves the calling frame with ``inspect`` and ``os.path.realpath`` on every line (its filters
are keyed by the caller): measured here, 0.43 ms per stage experiment for its one log line, a quarter of the
simulation. :class:`FastLog` passes the same fields (function, file, line) to the same rcutils call, so lines
look the same on the console and on ``/rosout``; it supports no filters (``once``, ``throttle``).
"""

from __future__ import annotations

import sys

from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.impl.logging_severity import LoggingSeverity
from rclpy.node import Node


class FastLog:
    """``info``/``warning``/``error``/``debug`` for ``node``'s logger (see the module docstring)."""

    def __init__(self, node: Node) -> None:
        self.name: str = node.get_logger().name

    def _log(self, severity: LoggingSeverity, message: str) -> None:
        if not _rclpy.rclpy_logging_logger_is_enabled_for(self.name, severity):
            return
        frame = sys._getframe(2)
        code = frame.f_code
        _rclpy.rclpy_logging_rcutils_log(severity, self.name, message, code.co_name, code.co_filename, frame.f_lineno)

    def debug(self, message: str) -> None:
        self._log(LoggingSeverity.DEBUG, message)

    def info(self, message: str) -> None:
        self._log(LoggingSeverity.INFO, message)

    def warning(self, message: str) -> None:
        self._log(LoggingSeverity.WARN, message)

    def error(self, message: str) -> None:
        self._log(LoggingSeverity.ERROR, message)
