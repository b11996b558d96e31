"""ROS 2 parameter files, as users keep them: read (checked, with the line of every problem) and written.

The format is the one ``--ros-args --params-file`` reads and ``ros2 param dump`` writes::

    /controller:            # or controller, or /** (every node)
      ros__parameters:
        kp: 8.0e+6
        safety:
          sb_db: 9.5        # nested keys are dotted names: safety.sb_db

:func:`check_params_file` refuses, naming the line, what rcl would refuse or what would stop a node at start-up:
bad YAML, a node that is not one of the graph's, a section without ``ros__parameters``, a controller parameter that
does not exist or has the wrong type (YAML 1.1 reads ``9.0e6`` as a string, ``8000000`` as an integer, and
``kp`` is a double), a tuner ``tuning.*`` setting that does not exist or has the wrong type, and a ``campaign.*``
(the tuner sets them at run time). The launcher then passes the file to
every node as ``--params-file``: rcl itself reads it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from ift_ros.errors import IftRosError
from ift_ros.ros import params
from ift_ros.ros.settings import TUNING_PREFIX, tuning_parameters

NODE_NAMES = ("stage", "controller", "orchestrator", "tuner", "recorder")
WILDCARDS = ("**", "/**")


class ParamsFileError(IftRosError, ValueError):
    """A parameter file is malformed or sets something a node would refuse; the message names the line."""


@dataclass(frozen=True)
class ParamEntry:
    """One parameter a file sets: for ``node`` (``controller`` or ``**``), its dotted ``name``, ``value``, line."""

    node: str
    name: str
    value: Any
    line: int


def _kind(value: Any) -> str:
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int):
        return "integer"
    if isinstance(value, float):
        return "double"
    if isinstance(value, str):
        return "string"
    if isinstance(value, list):
        kinds = {_kind(v) for v in value}
        return f"{kinds.pop()}[]" if len(kinds) == 1 else ("double[]" if not value else "mixed[]")
    return type(value).__name__


_COMMON = {"scenario": "string", "use_sim_time": "bool", "start_type_description_service": "bool"}


def _controller_kinds() -> dict[str, str]:
    kinds = {s.name: s.kind for s in (*params.SPECS, *params.SAFETY_SPECS)}
    kinds.update(_COMMON)
    return kinds


def _tuner_kinds() -> dict[str, str]:
    return {p.name: p.kind for p in tuning_parameters()}


def _flatten(loader: yaml.SafeLoader, node: yaml.Node, prefix: str, where: str) -> list[tuple[str, Any, int]]:
    """``(dotted name, value, line)`` of every parameter under the mapping ``node``."""
    if not isinstance(node, yaml.MappingNode):
        raise ParamsFileError(f"{where}:{node.start_mark.line + 1}: ros__parameters must be a mapping of names")
    out: list[tuple[str, Any, int]] = []
    for key, value in node.value:
        name = f"{prefix}{loader.construct_object(key)}"
        if isinstance(value, yaml.MappingNode):
            out += _flatten(loader, value, f"{name}.", where)
        else:
            out.append((name, loader.construct_object(value, deep=True), key.start_mark.line + 1))
    return out


def read_params_file(path: Path) -> list[ParamEntry]:
    """Every parameter a ROS 2 parameter file sets, with its line.

    Raises
    ------
    ParamsFileError
        For bad YAML or a structure rcl would not read (the line and the reason).
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ParamsFileError(f"{path}: cannot read: {exc.strerror}") from exc
    loader = yaml.SafeLoader(text)
    try:
        root = loader.get_single_node()
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark
        line = f":{mark.line + 1}" if mark is not None else ""
        raise ParamsFileError(f"{path}{line}: not YAML: {exc.problem}") from exc
    finally:
        loader.dispose()
    if root is None or not isinstance(root, yaml.MappingNode):
        raise ParamsFileError(f"{path}: a parameter file is a mapping of node names (/controller:, /**:)")
    entries: list[ParamEntry] = []
    for key, section in root.value:
        node = str(loader.construct_object(key))
        line = key.start_mark.line + 1
        bare = node if node in WILDCARDS else node.lstrip("/")
        if bare not in (*NODE_NAMES, *WILDCARDS):
            raise ParamsFileError(f"{path}:{line}: {node!r} is not a node of the graph ({', '.join(NODE_NAMES)}, /**)")
        inner = dict((str(loader.construct_object(k)), v) for k, v in getattr(section, "value", []) or [])
        if not isinstance(section, yaml.MappingNode) or set(inner) != {"ros__parameters"}:
            raise ParamsFileError(f"{path}:{line}: {node}: must hold exactly one key, ros__parameters")
        for name, value, at in _flatten(loader, inner["ros__parameters"], "", str(path)):
            entries.append(ParamEntry("**" if bare in WILDCARDS else bare, name, value, at))
    return entries


def check_params_file(path: Path, *, scenario: str | None = None) -> list[ParamEntry]:
    """:func:`read_params_file`, and what the controller would refuse at start-up (names, types, the lock). With
    ``scenario`` (the launch's), a ``scenario`` line must name it: one node on another scenario than the rest would
    make a graph that does not fit together.

    Raises
    ------
    ParamsFileError
        Naming the line and the reason.
    """
    entries = read_params_file(path)
    kinds, tuner_kinds = _controller_kinds(), _tuner_kinds()
    for e in entries:
        where = f"{path}:{e.line}: {e.name}"
        if e.name == "scenario" and scenario is not None and e.value != scenario:
            raise ParamsFileError(
                f"{where}: the file says {e.value!r}, the launch {scenario!r}: launch with --scenario {e.value} "
                "or remove the line"
            )
        if (e.name == params.CAMPAIGN_ID and e.value) or e.name in params.CAMPAIGN_BOUND_NAMES:
            raise ParamsFileError(f"{where}: is set by the tuner while a campaign runs; leave it out")
        if e.name.startswith(TUNING_PREFIX) and e.node in ("tuner", "**"):
            want = tuner_kinds.get(e.name)
            if want is None:
                raise ParamsFileError(f"{where}: /tuner has no such setting ({', '.join(sorted(tuner_kinds))})")
        elif e.node != "controller" or e.name == params.CAMPAIGN_ID or e.name.startswith("qos_overrides."):
            continue  # qos_overrides.*: rclpy's own, read when a publisher or subscription is made
        else:
            want = kinds.get(e.name)
        if want is None:
            raise ParamsFileError(f"{where}: /controller has no such parameter ({', '.join(sorted(kinds))})")
        got = _kind(e.value)
        if got != want and not (want.endswith("[]") and e.value == []):
            hint = " (YAML 1.1: write 9.0e+6, with the exponent's sign, or 8000000.0)" if want == "double" else ""
            raise ParamsFileError(f"{where}: {e.value!r} is {got}; /controller's {e.name} is {want}{hint}")
    return entries


def dump_params(node: str, values: Mapping[str, Any]) -> str:
    """``values`` (dotted names) as ``ros2 param dump`` writes them for ``node``: nested mappings, block style."""
    tree: dict[str, Any] = {}
    for name in sorted(values):
        *parents, leaf = name.split(".")
        d = tree
        for part in parents:
            d = d.setdefault(part, {})
        d[leaf] = values[name]
    return yaml.dump({f"/{node.lstrip('/')}": {"ros__parameters": tree}}, default_flow_style=False, sort_keys=True)
