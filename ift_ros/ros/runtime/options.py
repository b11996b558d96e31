"""A node's own parameters, declared once from its options class.

An options class is a frozen dataclass whose fields are :func:`~ift_ros.core.declare.setting` declarations
(:mod:`ift_ros.ros.nodes.options`). :func:`declare_options` declares one ROS parameter per field, under the field's
name: its descriptor says the declaration's description, unit and rule, carries the integer or floating-point range
rclpy enforces on every set, and is read-only for a field read at start-up only. It returns :class:`Options`, whose
:attr:`~Options.current` is the validated options object in force, replaced after every accepted set, so a node
reads typed fields instead of parameters by name.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import MISSING
from typing import Any, Generic, TypeVar

from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter

from ift_ros.core.declare import Declared, Setting, declared
from ift_ros.errors import InvalidParameterError
from ift_ros.ros.params import setting_descriptor
from ift_ros.ros.runtime.parameters import declare_typed

T = TypeVar("T")


class Options(Generic[T]):
    """A node's own parameters, declared from the options class ``cls`` (see :func:`declare_options`): the options
    in force, and the callbacks that check a set against the declarations and then take it in."""

    def __init__(self, node: Node, cls: type[T], current: T) -> None:
        self._current = current
        self._fields = {d.name: d for d in declared(cls)}
        if any(not _setting(d).read_only for d in self._fields.values()):
            node.add_on_set_parameters_callback(self._on_set)
            node.add_post_set_parameters_callback(self._on_applied)

    @property
    def current(self) -> T:
        """The options in force: validated, replaced as a whole after every accepted set (a reader that keeps one
        object sees one consistent set of values)."""
        return self._current

    def _changed(self, changes: list[Parameter]) -> T | None:
        """The options ``changes`` make (None: none of them is one of ours).

        Raises
        ------
        InvalidParameterError
            Naming the first bad parameter and its rule.
        """
        ours = {p.name: p.value for p in changes if p.name in self._fields}
        if not ours:
            return None
        checked = {name: _setting(self._fields[name]).check(name, v) for name, v in ours.items()}
        return dataclasses.replace(self._current, **checked)  # type: ignore[type-var]

    def _on_set(self, changes: list[Parameter]) -> SetParametersResult:
        try:
            self._changed(changes)
        except InvalidParameterError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _on_applied(self, changes: list[Parameter]) -> None:
        options = self._changed(changes)
        if options is not None:
            self._current = options


def _setting(d: Declared) -> Setting:
    if d.setting is None:
        raise TypeError(f"{d.name}: a node's options are plain settings, not groups")
    return d.setting


def declare_options(node: Node, cls: type[T], *, defaults: Mapping[str, Any] | None = None) -> Options[T]:
    """Declare one parameter of ``node`` per declared field of the options class ``cls`` and return the options
    in force (an override from the command line or a parameter file, else the default), validated.

    Parameters
    ----------
    node : rclpy.node.Node
    cls : type
        A dataclass of :func:`~ift_ros.core.declare.setting` fields.
    defaults : mapping of str to Any, optional
        Defaults the node knows only at start-up (a path, the scenario's, the namespace's), by field name; a field
        declared without a default must be given one here.

    Raises
    ------
    InvalidParameterError
        Naming the parameter whose value at start-up is of the wrong type or breaks its declaration's rule.
    """
    defaults = dict(defaults or {})
    unknown = set(defaults) - {d.name for d in declared(cls)}
    if unknown:
        raise TypeError(f"{cls.__name__} declares no {sorted(unknown)}")
    values: dict[str, Any] = {}
    for d in declared(cls):
        s = _setting(d)
        default = defaults.get(d.name, d.default)
        if default is MISSING:
            raise TypeError(f"{cls.__name__}.{d.name}: its default is the node's; give it in defaults")
        values[d.name] = _declare(node, d.name, s, list(default) if isinstance(default, tuple) else default)
    return Options(node, cls, cls(**values))


def _declare(node: Node, name: str, s: Setting, default: Any) -> Any:
    """Declare ``name`` and return its value in force, checked against ``s``.

    Declared untyped first, so that a value of the wrong type or out of range from the command line or a file is
    read and refused by the declaration's rule, naming it (rclpy's own refusal at declaration does not carry the
    value); the descriptor that holds while the node runs is applied once the value passed."""
    full = setting_descriptor(name, s, read_only=s.read_only)
    if isinstance(default, list) and not default:  # an empty list would be declared as a byte array
        value = declare_typed(node, name, default, full)
        return s.check(name, value)
    value = node.declare_parameter(name, default, ParameterDescriptor(dynamic_typing=True)).value
    checked = s.check(name, value)
    plain = list(checked) if isinstance(checked, tuple) else checked
    given = Parameter(name, Parameter.Type(full.type), plain)  # typed: an empty list is not taken for bytes
    node.set_descriptor(name, full, alternative_value=given.get_parameter_value())
    return checked
