"""Copy the plain dicts of ``bridge.ros.convert`` into rclpy message objects.

``convert`` keeps the NED/FRD -> ENU/FLU mathematics free of rclpy (the MCAP recorder uses the
same dicts). Here a dict shaped like a message (field names as in the ``.msg`` file) becomes the
message: nested messages recurse, sequences of messages build their element type from the
field's type string, and ``byte``/``octet`` fields get ``bytes`` as rclpy requires.
"""

from __future__ import annotations

import importlib
from functools import cache
from typing import Any

import numpy as np


@cache
def message_class(type_name: str) -> type[Any]:
    """The rclpy message class for ``pkg/Name`` or ``pkg/msg/Name``.

    Raises:
        ValueError: the name does not have the form ``pkg/Name``, naming what was found.
    """
    parts = type_name.split("/")
    if len(parts) not in (2, 3) or not all(parts):
        raise ValueError(f"message type: expected 'pkg/Name', found {type_name!r}")
    module = importlib.import_module(f"{parts[0]}.msg")
    return getattr(module, parts[-1])  # type: ignore[no-any-return]


def _element_type(field_type: str) -> str | None:
    """``pkg/Name`` of a sequence/array field's message element, None for primitive elements."""
    base = field_type
    if base.startswith("sequence<"):
        base = base[len("sequence<") : -1].split(",")[0]
    elif "[" in base:
        base = base.split("[", 1)[0]
    return base if "/" in base else None


def _is_byte(field_type: str) -> bool:
    return field_type in ("octet", "byte")


def fill_message(msg: Any, values: dict[str, Any]) -> Any:
    """Set the fields of ``msg`` from ``values`` (recursively) and return ``msg``.

    Args:
        msg: an rclpy message instance.
        values: a dict shaped like the message, e.g. from ``bridge.ros.convert``.

    Raises:
        ValueError: a key that is not a field of the message, naming the type, key and fields.
    """
    types = msg.get_fields_and_field_types()
    for key, value in values.items():
        ftype = types.get(key)
        if ftype is None:
            raise ValueError(
                f"{type(msg).__module__}.{type(msg).__name__}: expected one of the fields "
                f"{', '.join(types)}, found {key!r}"
            )
        if isinstance(value, dict):
            fill_message(getattr(msg, key), value)
            continue
        if _is_byte(ftype):
            value = bytes([int(value)]) if isinstance(value, int | np.integer) else bytes(value)
        elif isinstance(value, list | tuple) and value and isinstance(value[0], dict):
            elem = _element_type(ftype)
            if elem is None:
                raise ValueError(
                    f"{type(msg).__name__}.{key}: expected primitive values for {ftype}, "
                    "found mappings"
                )
            cls = message_class(elem)
            value = [fill_message(cls(), v) for v in value]
        setattr(msg, key, value)
    return msg


def to_message(type_name: str, values: dict[str, Any]) -> Any:
    """A new message of ``type_name`` (``pkg/Name``) filled from ``values``."""
    return fill_message(message_class(type_name)(), values)
