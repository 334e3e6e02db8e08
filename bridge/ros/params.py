"""One ROS parameter per field of a component's frozen config dataclass, validated on change.

A config dataclass built with ``fishaware.config.spec(default, lo, hi, doc)`` already states
each field's type, range and meaning. ``ConfigParameters`` declares from it, on a node:

- one parameter per field (nested dataclasses flatten to ``section.field``), with the field's
  doc as the description and ``lo``/``hi`` as a ``FloatingPointRange`` / ``IntegerRange``;
- fields not listed as run-time changeable are ``read_only`` (ROS refuses to set them);
- an on-set-parameters callback that rebuilds the whole dataclass through
  ``fishaware.config.from_mapping``; a value the config rejects (type, range, or a cross-field
  rule such as ``hard_min_body_lengths <= standoff_body_lengths``) is refused with the
  ``ConfigError`` message as the reason, and the node keeps its previous config.

Types that have no ROS parameter type of their own (tuples of tuples, optionals) travel as a
YAML string. The node reads ``ConfigParameters.value`` (the current, validated config) and may
register a listener that is called with each new config after it was accepted.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import typing
from collections.abc import Callable, Iterable
from enum import Enum
from typing import Any, Generic, TypeVar, get_args, get_origin

import yaml
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

from fishaware.config import ConfigError, from_mapping, to_mapping

C = TypeVar("C")

_INT_LIMIT = 2**63 - 1


@dataclasses.dataclass(frozen=True, slots=True)
class ParamField:
    """How one config field appears as a ROS parameter.

    Attributes:
        name: parameter name (``section.field`` for nested dataclasses).
        path: the keys leading to the field in the config mapping.
        ros_type: the ``rcl_interfaces/ParameterType`` value.
        as_yaml: the value travels as YAML text (types with no ROS parameter type).
        descriptor: the declared descriptor (description, range, read-only).
    """

    name: str
    path: tuple[str, ...]
    ros_type: int
    as_yaml: bool
    descriptor: ParameterDescriptor


def _ros_type(tp: Any) -> tuple[int, bool]:
    """(ParameterType, as_yaml) for a config field's annotation."""
    origin = get_origin(tp)
    if origin is typing.Literal or (isinstance(tp, type) and issubclass(tp, Enum | str)):
        return ParameterType.PARAMETER_STRING, False
    if tp is bool:
        return ParameterType.PARAMETER_BOOL, False
    if tp is int:
        return ParameterType.PARAMETER_INTEGER, False
    if tp is float:
        return ParameterType.PARAMETER_DOUBLE, False
    if origin is tuple:
        args = [a for a in get_args(tp) if a is not Ellipsis]
        if args and all(a is float for a in args):
            return ParameterType.PARAMETER_DOUBLE_ARRAY, False
        if args and all(a is int for a in args):
            return ParameterType.PARAMETER_INTEGER_ARRAY, False
        if args and all(a is str for a in args):
            return ParameterType.PARAMETER_STRING_ARRAY, False
    return ParameterType.PARAMETER_STRING, True


def _descriptor(
    f: dataclasses.Field[Any], name: str, ros_type: int, as_yaml: bool, read_only: bool
) -> ParameterDescriptor:
    doc = str(f.metadata.get("doc", ""))
    lo, hi = f.metadata.get("lo"), f.metadata.get("hi")
    text = doc
    if f.metadata.get("lo_open") and lo is not None:
        text += f" (must be > {lo})"
    if as_yaml:
        text += " (YAML text)"
    if read_only:
        text += " [fixed at start-up]"
    desc = ParameterDescriptor(
        name=name, type=ros_type, description=text, read_only=read_only, dynamic_typing=False
    )
    if lo is None and hi is None:
        return desc
    if ros_type in (ParameterType.PARAMETER_DOUBLE, ParameterType.PARAMETER_DOUBLE_ARRAY):
        desc.floating_point_range = [
            FloatingPointRange(
                from_value=-math.inf if lo is None else float(lo),
                to_value=math.inf if hi is None else float(hi),
                step=0.0,
            )
        ]
    elif ros_type in (ParameterType.PARAMETER_INTEGER, ParameterType.PARAMETER_INTEGER_ARRAY):
        lo_i = (
            -_INT_LIMIT if lo is None else math.ceil(lo) + (1 if f.metadata.get("lo_open") else 0)
        )
        hi_i = _INT_LIMIT if hi is None else math.floor(hi)
        desc.integer_range = [IntegerRange(from_value=lo_i, to_value=hi_i, step=0)]
    return desc


def config_fields(
    cls: type[Any], runtime: Iterable[str] = (), prefix: str = "", path: tuple[str, ...] = ()
) -> list[ParamField]:
    """The parameters a config dataclass declares (nested dataclasses flatten with ``.``).

    Args:
        cls: the frozen config dataclass.
        runtime: field key paths (``field`` or ``section.field``) that may change at run time.
        prefix: parameter name prefix.
        path: key path for this level (used in recursion).
    """
    runtime = set(runtime)
    hints = typing.get_type_hints(cls)
    out: list[ParamField] = []
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        name = f"{prefix}{f.name}"
        if isinstance(tp, type) and dataclasses.is_dataclass(tp):
            out += config_fields(tp, runtime, f"{name}.", (*path, f.name))
            continue
        ros_type, as_yaml = _ros_type(tp)
        key = ".".join((*path, f.name))
        desc = _descriptor(f, name, ros_type, as_yaml, read_only=key not in runtime)
        out.append(ParamField(name, (*path, f.name), ros_type, as_yaml, desc))
    return out


def _lookup(mapping: Any, path: tuple[str, ...]) -> Any:
    for key in path:
        mapping = mapping[key]
    return mapping


def _assign(mapping: dict[str, Any], path: tuple[str, ...], value: Any) -> None:
    for key in path[:-1]:
        mapping = mapping[key]
    mapping[path[-1]] = value


def _to_ros(field: ParamField, value: Any) -> Any:
    if field.as_yaml:
        return yaml.safe_dump(value, default_flow_style=True).strip()
    if field.ros_type == ParameterType.PARAMETER_DOUBLE_ARRAY:
        return [float(v) for v in value]
    if field.ros_type == ParameterType.PARAMETER_DOUBLE:
        return float(value)
    return list(value) if isinstance(value, list | tuple) else value


def _from_ros(field: ParamField, value: Any) -> Any:
    if field.as_yaml:
        return yaml.safe_load(value) if isinstance(value, str) else value
    if isinstance(value, list | tuple) or hasattr(value, "tolist"):
        return list(value.tolist() if hasattr(value, "tolist") else value)
    return value


class ConfigParameters(Generic[C]):
    """A config dataclass mirrored as validated ROS parameters on one node.

    Args:
        node: the node that declares the parameters.
        cls: the frozen config dataclass type.
        initial: the config to start from (from the config file or defaults).
        runtime: names of the parameters that may change while the node runs; all others are
            read-only.
        section: the config file's section name, used in error messages.
        prefix: parameter name prefix (``""`` or e.g. ``"tracker."``) when a node holds
            several configs.
    """

    def __init__(
        self,
        node: Node,
        cls: type[C],
        initial: C,
        runtime: Iterable[str] = (),
        section: str = "",
        prefix: str = "",
    ) -> None:
        self.cls = cls
        self.section = section
        self.prefix = prefix
        self._lock = threading.Lock()
        self._value = initial
        self._listeners: list[Callable[[C], None]] = []
        runtime = set(runtime)
        self.fields = {f.name: f for f in config_fields(cls, runtime, prefix)}
        unknown = runtime - {".".join(f.path) for f in self.fields.values()}
        if unknown:
            raise ValueError(
                f"{cls.__name__}: run-time parameters {sorted(unknown)} are not config fields"
            )
        mapping = to_mapping(initial)
        for name, f in self.fields.items():
            node.declare_parameter(name, _to_ros(f, _lookup(mapping, f.path)), f.descriptor)
        # Values given on the command line / in a params file were applied at declaration
        # without our callback: validate them once now, as a whole.
        declared = {name: node.get_parameter(name).value for name in self.fields}
        self._value = self._build(declared, to_mapping(initial))
        self._pending: C | None = None
        node.add_on_set_parameters_callback(self._on_set)
        node.add_post_set_parameters_callback(self._after_set)

    @property
    def value(self) -> C:
        """The current, validated config."""
        with self._lock:
            return self._value

    @property
    def runtime_names(self) -> list[str]:
        """The parameters that may change at run time."""
        return [n for n, f in self.fields.items() if not f.descriptor.read_only]

    def on_change(self, listener: Callable[[C], None]) -> None:
        """Call ``listener(new_config)`` after each accepted change."""
        self._listeners.append(listener)

    def _build(self, values: dict[str, Any], base: dict[str, Any]) -> C:
        mapping = base
        for name, value in values.items():
            _assign(mapping, self.fields[name].path, _from_ros(self.fields[name], value))
        source = f"ROS parameters of {self.section or self.cls.__name__}"
        return from_mapping(self.cls, mapping, source, self.section)

    def _on_set(self, params: list[Parameter]) -> SetParametersResult:
        mine = {p.name: p.value for p in params if p.name in self.fields}
        if not mine:
            return SetParametersResult(successful=True)
        try:
            with self._lock:
                candidate = self._build(mine, to_mapping(self._value))
        except (ConfigError, yaml.YAMLError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self._pending = candidate
        return SetParametersResult(successful=True)

    def _after_set(self, params: list[Parameter]) -> None:
        if self._pending is None or not any(p.name in self.fields for p in params):
            return
        with self._lock:
            self._value, self._pending = self._pending, None
            value = self._value
        for listener in self._listeners:
            listener(value)
