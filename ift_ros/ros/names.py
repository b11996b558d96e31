"""Names of the graph under a namespace: ``/NS/stage`` ... ``/NS/recorder``, every topic and service under ``/NS``.

A graph is put under a namespace by the launcher (``--namespace NS``), which gives every node the ROS arguments of
:func:`namespace_arguments`: ``__ns`` for the nodes, and a remapping of ``/parameter_events``, which rclpy
publishes on an absolute name, to ``/NS/parameter_events`` (so two graphs on one domain do not mix their
parameter events, and a bag holds only its graph's topics). ``/rosout`` stays global: it is the log, never
recorded. Without a namespace every name is as it always was (``/stage/trace``, ``/parameter_events``).

The nodes use relative names (``stage/run_experiment``, ``~/trace``), which the namespace prefixes; what must be
absolute (a bag's expected publishers, a recorded topic) is built here.
"""

from __future__ import annotations

import re

from ift_ros.errors import InvalidParameterError

GRAPH_NODES = ("stage", "controller", "orchestrator", "tuner", "recorder")
"""The graph's node names (relative to its namespace)."""

PARAMETER_EVENTS = "parameter_events"
"""rclpy publishes every node's parameter changes on ``/parameter_events``; a namespaced graph's on ``/NS/...``."""

GRAPH_ROOTS = (*GRAPH_NODES, PARAMETER_EVENTS)
"""The first name part after the namespace of every topic a graph publishes."""

_PART = r"[A-Za-z][A-Za-z0-9_]*"
_NAMESPACE_RE = re.compile(rf"^/?{_PART}(/{_PART})*$")


def normalize_namespace(namespace: str) -> str:
    """``namespace`` as an absolute ROS namespace: ``""`` or ``"/"`` -> ``"/"``, ``"x"`` -> ``"/x"``,
    ``"/lab/x/"`` -> ``"/lab/x"``.

    Raises
    ------
    InvalidParameterError
        For a name ROS 2 refuses: each part must start with a letter and hold only letters, digits and ``_``
        (no ``~``, ``{}``, ``//``, no part starting with a digit or ``_``).
    """
    ns = namespace.strip()
    if ns in ("", "/"):
        return "/"
    ns = ns.rstrip("/")
    if not _NAMESPACE_RE.match(ns):
        raise InvalidParameterError(
            "namespace",
            namespace,
            "must be a ROS name: parts of letters, digits and _ separated by /, each starting with a letter",
        )
    if ns.strip("/").split("/")[0] in GRAPH_ROOTS:
        raise InvalidParameterError(
            "namespace", namespace, f"must not start with a graph name {GRAPH_ROOTS} (its topics would be ambiguous)"
        )
    return ns if ns.startswith("/") else f"/{ns}"


def qualified(namespace: str, name: str) -> str:
    """The absolute name of ``name`` (relative, e.g. ``stage`` or ``tuner/tune``) under ``namespace``."""
    ns = normalize_namespace(namespace)
    rel = name.strip("/")
    return f"/{rel}" if ns == "/" else f"{ns}/{rel}"


def namespace_arguments(namespace: str) -> list[str]:
    """The ROS arguments that put a node process under ``namespace`` (none for the root namespace)."""
    ns = normalize_namespace(namespace)
    if ns == "/":
        return []
    return ["-r", f"__ns:={ns}", "-r", f"/{PARAMETER_EVENTS}:={qualified(ns, PARAMETER_EVENTS)}"]


def namespace_of(topic: str) -> str:
    """The graph namespace a topic belongs to: what precedes its first :data:`GRAPH_ROOTS` part (``"/"`` for
    ``/stage/trace``, ``"/x"`` for ``/x/stage/trace``); ``""`` when no part is a graph name (``/rosout``)."""
    parts = topic.strip("/").split("/")
    for i, part in enumerate(parts):
        if part in GRAPH_ROOTS and i < len(parts) - (0 if part == PARAMETER_EVENTS else 1):
            return "/" + "/".join(parts[:i]) if i else "/"
    return ""


def relative_to(namespace: str, topic: str) -> str:
    """``topic`` without ``namespace`` (``/x/stage/trace`` -> ``stage/trace``).

    Raises
    ------
    InvalidParameterError
        If ``topic`` is not under ``namespace``.
    """
    ns = normalize_namespace(namespace)
    prefix = "/" if ns == "/" else f"{ns}/"
    if not topic.startswith(prefix):
        raise InvalidParameterError("topic", topic, f"must lie under the namespace {ns}")
    return topic[len(prefix) :]


def under(namespace: str, topic: str) -> bool:
    """True when ``topic`` lies under ``namespace`` (every topic does under ``/``)."""
    ns = normalize_namespace(namespace)
    return ns == "/" or topic.startswith(f"{ns}/")
