"""Every ``ros2 ...`` line of the README works as written with the stock CLI.

The ``ros2`` CLI is not installable here, so what it does with a line is done by hand, as it does it: a
``param set`` value is parsed with PyYAML's ``safe_load`` (YAML 1.1: ``9.0e6`` is a string there, ``9.0e+6`` a
double) and must have the type the node declared; a ``service call`` or ``action send_goal`` request is YAML whose
keys must be fields of the request (or goal) and whose values must fit them. Every name a line uses (node,
parameter, service, action, topic) and its interface type is one the graph's nodes really have."""

from __future__ import annotations

import importlib
import re
import shlex
import time
from pathlib import Path
from typing import Any

import pytest
import yaml
from rclpy.parameter import Parameter

pytestmark = pytest.mark.ros

README = Path(__file__).resolve().parents[2] / "README.md"
TYPE_OF_YAML = {
    bool: Parameter.Type.BOOL,
    int: Parameter.Type.INTEGER,
    float: Parameter.Type.DOUBLE,
    str: Parameter.Type.STRING,
}


def ros2_lines() -> list[list[str]]:
    """Every ``ros2`` command of the README: lines of its code blocks, and inline code spans, split like a shell
    (a span naming just the verb in prose, like ``ros2 param set``, is no command)."""
    text = README.read_text()
    found: list[str] = []
    for block in re.findall(r"```(?:bash|sh)?\n(.*?)```", text, flags=re.S):
        found += [ln.split("  #")[0].strip() for ln in block.splitlines() if ln.strip().startswith("ros2 ")]
    found += re.findall(r"`(ros2 [^`]+)`", text.replace("\n  ", " ").replace("\n", " "))
    return [cmd for cmd in map(shlex.split, found) if len(cmd) > 3]


def _node_classes() -> dict[str, Any]:
    from ift_ros.ros.nodes.controller import ControllerNode
    from ift_ros.ros.nodes.orchestrator import OrchestratorNode
    from ift_ros.ros.nodes.recorder import RecorderNode
    from ift_ros.ros.nodes.stage import StageNode
    from ift_ros.ros.nodes.tuner import TunerNode

    return {
        "/controller": ControllerNode,
        "/stage": StageNode,
        "/orchestrator": OrchestratorNode,
        "/tuner": TunerNode,
        "/recorder": RecorderNode,
    }


def _interface(name: str) -> Any:
    pkg, kind, cls = name.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), cls)


def _fill(msg: Any, fields: dict[str, Any]) -> None:
    """Set ``fields`` on ``msg`` as ros2cli's ``set_message_fields`` does; rosidl's setters check the types."""
    for key, value in fields.items():
        assert key in msg.get_fields_and_field_types(), f"{key!r} is not a field of {type(msg).__name__}"
        if isinstance(value, dict):
            _fill(getattr(msg, key), value)
        else:
            setattr(msg, key, value)


def test_the_readme_has_ros2_lines_of_each_kind() -> None:
    verbs = {tuple(cmd[1:3]) for cmd in ros2_lines()}
    assert {("param", "set"), ("service", "call"), ("param", "get")} <= verbs, verbs


def test_every_param_set_value_has_the_declared_type(ros_context: object) -> None:
    classes = _node_classes()
    sets = [cmd for cmd in ros2_lines() if cmd[1:3] == ["param", "set"]]
    assert sets
    nodes: dict[str, Any] = {}
    try:
        for cmd in sets:
            # a namespace (launch.py --namespace x: /x/controller) changes no declaration
            node_name, param, text = "/" + cmd[3].rsplit("/", 1)[-1], cmd[4], cmd[5]
            assert node_name in classes, f"{' '.join(cmd)}: no such node"
            node = nodes.get(node_name) or classes[node_name](context=ros_context)
            nodes[node_name] = node
            assert node.has_parameter(param), f"{' '.join(cmd)}: {node_name} has no parameter {param}"
            declared = node.get_parameter(param).type_
            value = yaml.safe_load(text)
            parsed = TYPE_OF_YAML.get(type(value), Parameter.Type.NOT_SET)
            assert parsed == declared, (
                f"{' '.join(cmd)}: the CLI reads {text!r} as {parsed.name}, {param} is {declared.name}"
            )
    finally:
        for node in nodes.values():
            node.destroy_node()


def test_every_request_parses_into_its_type() -> None:
    calls = [cmd for cmd in ros2_lines() if cmd[1:3] in (["service", "call"], ["action", "send_goal"])]
    assert calls
    for cmd in calls:
        kind, type_name, text = cmd[2], cmd[4], cmd[5] if len(cmd) > 5 else "{}"
        iface = _interface(type_name)
        msg = iface.Request() if kind == "call" else iface.Goal()
        fields = yaml.safe_load(text)
        assert isinstance(fields, dict), f"{' '.join(cmd)}: the request is not a YAML mapping"
        _fill(msg, fields)


def _graph_names(nodes: dict[str, Any]) -> dict[str, dict[str, str]]:
    """The services, actions and topics the nodes offer, name -> ``pkg/kind/Type``, read from the nodes and the
    graph (action servers are known to the graph only)."""
    from rclpy.action.graph import get_action_server_names_and_types_by_node

    def type_name(t: Any) -> str:
        pkg, kind = t.__module__.split(".")[:2]
        return f"{pkg}/{kind}/{t.__name__}"

    names: dict[str, dict[str, str]] = {"service": {}, "action": {}, "topic": {}}
    for node in nodes.values():
        names["service"].update({s.service_name: type_name(s.srv_type) for s in node.services})
        names["topic"].update({p.topic_name: type_name(p.msg_type) for p in node.publishers})
    tuner = nodes["/tuner"]
    deadline = time.monotonic() + 10.0  # the local graph knows a local action server at once; bounded all the same
    while not (found := get_action_server_names_and_types_by_node(tuner, tuner.get_name(), "/")):
        assert time.monotonic() < deadline, "the tuner's action server is not in the graph"
        time.sleep(0.05)
    names["action"].update({n: t[0] for n, t in found})
    return names


def test_every_name_is_one_the_graph_has(ros_context: object) -> None:
    """``ros2 service call /tuner/cancle ...`` or ``ros2 param get /tuner/tuner ...`` would fail on a user's install:
    each line's node, parameter, service, action and topic exists with the line's type (a ``/x/`` line is
    checked without its namespace, which renames but adds nothing)."""
    from ift_ros.ros.names import relative_to

    nodes = {name: cls(context=ros_context) for name, cls in _node_classes().items()}
    try:
        names = _graph_names(nodes)
        checked = 0
        for cmd in ros2_lines():
            line = " ".join(cmd)
            kind, verb, target = cmd[1], cmd[2], cmd[3]
            name = "/" + relative_to("/x", target) if target.startswith("/x/") else target
            if kind == "param":
                assert name in nodes, f"{line}: no node {name} (nodes: {sorted(nodes)})"
                if verb in ("get", "set"):
                    assert nodes[name].has_parameter(cmd[4]), f"{line}: {name} has no parameter {cmd[4]}"
            elif (kind, verb) in (("service", "call"), ("action", "send_goal")):
                offered = names["service" if kind == "service" else "action"]
                assert name in offered, f"{line}: no {kind} {name} (the graph's: {sorted(offered)})"
                assert offered[name] == cmd[4], f"{line}: {name} is a {offered[name]}"
            elif (kind, verb) == ("topic", "echo"):
                assert name in names["topic"], f"{line}: no topic {name} (the graph's: {sorted(names['topic'])})"
            else:
                continue
            checked += 1
        assert checked >= 10, checked
    finally:
        for node in nodes.values():
            node.destroy_node()


def test_namespaced_lines_are_the_plain_ones_under_the_namespace() -> None:
    """A line with ``/x/...`` names (a graph started with ``--namespace x``) is a plain line of the README with the
    prefix: it names a service, action, node or topic the graph has."""
    from ift_ros.ros.names import relative_to

    plain = {" ".join(cmd) for cmd in ros2_lines()}
    namespaced = [cmd for cmd in ros2_lines() if cmd[3].startswith("/x/")]
    assert namespaced, "the README shows the namespace prefix"
    for cmd in namespaced:
        unprefixed = [cmd[0], cmd[1], cmd[2], "/" + relative_to("/x", cmd[3]), *cmd[4:]]
        assert " ".join(unprefixed) in plain, " ".join(cmd)


def test_yaml_1_1_reads_an_exponent_without_sign_as_a_string() -> None:
    """The control: what the README must avoid is what the CLI refuses."""
    assert isinstance(yaml.safe_load("9.0e6"), str) and yaml.safe_load("9.0e+6") == 9.0e6
