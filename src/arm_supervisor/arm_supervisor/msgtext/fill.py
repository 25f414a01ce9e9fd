"""Text -> message: fill a message from ``yaml.safe_load``-ed values, every field checked.

``topic pub`` and ``service call`` go through :func:`set_message_fields`: an unknown field, a wrong
type, a fixed array of the wrong length, NaN or infinity, or an integer out of range raises
:class:`MessageValueError` naming the field path. ``header: auto`` and a
``builtin_interfaces/Time`` given as ``now`` are stamped at publish time, as ros2cli does.
"""

from __future__ import annotations

import functools
import importlib
import math
from collections.abc import Callable
from typing import Any


class MessageValueError(ValueError):
    """A value that does not fit the message field it is given for (the text names the field)."""


_INT_RANGES = {
    "int8": (-(2**7), 2**7 - 1),
    "uint8": (0, 2**8 - 1),
    "int16": (-(2**15), 2**15 - 1),
    "uint16": (0, 2**16 - 1),
    "int32": (-(2**31), 2**31 - 1),
    "uint32": (0, 2**32 - 1),
    "int64": (-(2**63), 2**63 - 1),
    "uint64": (0, 2**64 - 1),
    "char": (0, 255),
}
_FLOATS = ("float", "double", "long double")


def message_class(value_type: Any) -> Any:
    """Return the Python class of a rosidl_parser ``NamespacedType`` (``pkg.msg.Name``)."""
    mod = importlib.import_module(".".join(value_type.namespaces))
    return getattr(mod, value_type.name)


def _check_basic(path: str, typename: str, v: Any) -> Any:
    if typename == "boolean":
        if not isinstance(v, bool):
            raise MessageValueError(f"{path}: expected true or false, got {v!r}")
        return v
    if typename in _FLOATS:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise MessageValueError(f"{path}: expected a number, got {v!r}")
        f = float(v)
        if not math.isfinite(f):
            raise MessageValueError(f"{path}: {v!r} is not a finite number (NaN and infinity are refused)")
        if typename == "float" and abs(f) > 3.4028234663852886e38:
            raise MessageValueError(f"{path}: {v!r} is out of range of float32")
        return f
    if typename in _INT_RANGES:
        if isinstance(v, bool) or not isinstance(v, int):
            raise MessageValueError(f"{path}: expected an integer ({typename}), got {v!r}")
        lo, hi = _INT_RANGES[typename]
        if not lo <= v <= hi:
            raise MessageValueError(f"{path}: {v} is out of range of {typename} [{lo}, {hi}]")
        return v
    if typename in ("byte", "octet"):  # rclpy holds these as bytes of length 1
        if isinstance(v, int) and not isinstance(v, bool) and 0 <= v <= 255:
            return bytes([v])
        if isinstance(v, bytes) and len(v) == 1:
            return v
        raise MessageValueError(f"{path}: expected a byte (an integer in [0, 255]), got {v!r}")
    raise MessageValueError(f"{path}: fields of type {typename} cannot be set from text")


def _check_value(
    path: str, ftype: Any, v: Any, stamps: list[Callable[[Any], None]], owner: Any, name: str
) -> Any:
    cls = type(ftype).__name__
    if cls in ("Array", "BoundedSequence", "UnboundedSequence"):
        if not isinstance(v, list):
            raise MessageValueError(f"{path}: expected a list, got {v!r}")
        if cls == "Array" and len(v) != ftype.size:
            raise MessageValueError(f"{path}: expected exactly {ftype.size} items, got {len(v)}")
        if cls == "BoundedSequence" and len(v) > ftype.maximum_size:
            raise MessageValueError(f"{path}: at most {ftype.maximum_size} items, got {len(v)}")
        return [_check_value(f"{path}[{i}]", ftype.value_type, x, stamps, None, "") for i, x in enumerate(v)]
    if cls in ("UnboundedString", "BoundedString", "UnboundedWString", "BoundedWString"):
        if not isinstance(v, str):
            raise MessageValueError(f"{path}: expected a string, got {v!r}")
        if getattr(ftype, "maximum_size", None) is not None and len(v) > ftype.maximum_size:
            raise MessageValueError(f"{path}: at most {ftype.maximum_size} characters, got {len(v)}")
        return v
    if cls == "NamespacedType":
        sub_cls = message_class(ftype)
        full = "/".join(ftype.namespaced_name())
        if full == "std_msgs/msg/Header" and v == "auto":
            sub = sub_cls()
            stamps.append(functools.partial(setattr, sub, "stamp"))
            return sub
        if full == "builtin_interfaces/msg/Time" and v == "now":
            sub = sub_cls()
            if owner is not None:
                stamps.append(functools.partial(setattr, owner, name))
            return sub
        sub = sub_cls()
        _fill(sub, v, path, stamps)
        return sub
    if hasattr(ftype, "typename"):
        return _check_basic(path, ftype.typename, v)
    raise MessageValueError(f"{path}: unsupported field type {cls}")


def _fill(msg: Any, values: Any, path: str, stamps: list[Callable[[Any], None]]) -> None:
    if values is None:
        return
    if not isinstance(values, dict):
        raise MessageValueError(
            f"{path or 'the message'}: expected a mapping of field names (e.g. '{{data: 1}}'), got {values!r}"
        )
    fields = dict(zip(msg.get_fields_and_field_types(), msg.SLOT_TYPES))
    for key, v in values.items():
        where = f"{path}.{key}" if path else str(key)
        if key not in fields:
            raise MessageValueError(
                f"{where}: {type(msg).__name__} has no field {key!r} (fields: {', '.join(fields) or 'none'})"
            )
        value = _check_value(where, fields[key], v, stamps, msg, key)
        try:
            setattr(msg, key, value)
        except (AssertionError, TypeError, ValueError) as exc:
            raise MessageValueError(
                f"{where}: {v!r} does not fit the field ({exc or 'type check'})"
            ) from None


def set_message_fields(msg: Any, values: Any) -> list[Callable[[Any], None]]:
    """Fill ``msg`` from a YAML-loaded mapping; returns setters for ``auto``/``now`` stamps.

    Raises :class:`MessageValueError` (naming the field path) for an unknown field or a value that
    does not fit; ``msg`` may be partly filled then and must be discarded.
    """
    stamps: list[Callable[[Any], None]] = []
    _fill(msg, values, "", stamps)
    return stamps


def parse_yaml_values(text: str) -> Any:
    """``yaml.safe_load`` of the values argument; MessageValueError for text that is no YAML."""
    import yaml

    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise MessageValueError(f"the values are not valid YAML: {str(exc).splitlines()[0]}") from None
