"""Message -> text: ``ros2 topic echo``'s layouts (YAML, flow style, CSV), rosidl_runtime_py's rules.

Truncation of long arrays and strings (``...``), ``--no-arr`` (``<array type: double[4]>``,
``<sequence type: double, length: 7>``) and ``--no-str`` (``<string length: <5>>``) as ros2cli
prints them.
"""

from __future__ import annotations

import array
import sys
from collections import OrderedDict
from typing import Any

DEFAULT_TRUNCATE = 128


def _type_name(t: Any) -> str:
    """Name of a rosidl_parser type as ros2cli prints it (``double``, ``string``, ``pkg/msg/T``)."""
    cls = type(t).__name__
    if hasattr(t, "typename"):  # BasicType
        return str(t.typename)
    if cls in ("UnboundedString", "BoundedString"):
        return "string"
    if cls in ("UnboundedWString", "BoundedWString"):
        return "wstring"
    if hasattr(t, "namespaced_name"):
        return "/".join(t.namespaced_name())
    if hasattr(t, "name"):
        return str(t.name)
    return "unknown"


def _abbreviate(value: Any, field_type: Any) -> str:
    """``--no-arr`` text of an array/sequence field, exactly rosidl_runtime_py's."""
    cls = type(field_type).__name__
    if not hasattr(field_type, "value_type"):
        return "unknown"
    vt = _type_name(field_type.value_type)
    if cls == "Array":
        return f"<array type: {vt}[{field_type.size}]>"
    if cls == "BoundedSequence":
        return f"<sequence type: {vt}[{field_type.maximum_size}], length: {len(value)}>"
    if cls == "UnboundedSequence":
        return f"<sequence type: {vt}, length: {len(value)}>"
    return "unknown"


def is_message(value: Any) -> bool:
    """Tell whether ``value`` is an instance (or class) of a generated ROS message."""
    return hasattr(value, "get_fields_and_field_types") and hasattr(value, "SLOT_TYPES")


def is_sequence(value: Any) -> bool:
    """Tell whether ``value`` is a list, tuple, array.array or numpy array (a sequence field's value)."""
    return isinstance(value, (list, tuple, array.array)) or type(value).__name__ == "ndarray"


def convert_value(
    value: Any,
    field_type: Any = None,
    truncate: int | None = None,
    no_arr: bool = False,
    no_str: bool = False,
) -> Any:
    """One field value as plain Python (rosidl_runtime_py's ``_convert_value``)."""
    if isinstance(value, bytes):
        if truncate is not None and len(value) > truncate:
            return "".join(chr(c) for c in value[:truncate]) + "..."
        return "".join(chr(c) for c in value)
    if isinstance(value, str):
        if no_str:
            return f"<string length: <{len(value)}>>"
        if truncate is not None and len(value) > truncate:
            return value[:truncate] + "..."
        return value
    if is_sequence(value):
        if no_arr and field_type is not None:
            return _abbreviate(value, field_type)
        items = list(value)
        tail: list[Any] = []
        if truncate is not None and len(items) > truncate:
            items, tail = items[:truncate], ["..."]
        return [convert_value(v, None, truncate, no_arr, no_str) for v in items] + tail
    if hasattr(value, "item") and callable(value.item) and not is_message(value):  # numpy scalar
        return value.item()
    if isinstance(value, (bool, int, float)) or value is None:
        return value
    if is_message(value):
        return message_to_ordereddict(value, truncate, no_arr, no_str)
    return value


def message_to_ordereddict(
    msg: Any, truncate: int | None = DEFAULT_TRUNCATE, no_arr: bool = False, no_str: bool = False
) -> OrderedDict[str, Any]:
    """Return a message's fields in order, nested messages as dicts (rosidl_runtime_py's layout)."""
    out: OrderedDict[str, Any] = OrderedDict()
    for name, ftype in zip(msg.get_fields_and_field_types(), msg.SLOT_TYPES):
        out[name] = convert_value(getattr(msg, name), ftype, truncate, no_arr, no_str)
    return out


def _yaml_dumper() -> Any:
    import yaml

    class _Dumper(yaml.SafeDumper):
        pass

    def rep(dumper: Any, data: Any) -> Any:
        return dumper.represent_mapping("tag:yaml.org,2002:map", list(data.items()))

    _Dumper.add_representer(OrderedDict, rep)
    return _Dumper


def to_yaml(data: Any, flow_style: bool = False) -> str:
    """YAML text of converted data in ros2cli's style (no line wrapping, unicode kept)."""
    import yaml

    text = yaml.dump(
        data,
        Dumper=_yaml_dumper(),
        allow_unicode=True,
        width=sys.maxsize,
        default_flow_style=flow_style,
        sort_keys=False,
    )
    if text.endswith("\n...\n"):  # a bare scalar: drop the document end marker
        text = text[:-4]
    return str(text)


def message_to_yaml(
    msg: Any,
    truncate: int | None = DEFAULT_TRUNCATE,
    no_arr: bool = False,
    no_str: bool = False,
    flow_style: bool = False,
) -> str:
    """YAML of a message (or of a plain value) in ``ros2 topic echo``'s layout."""
    data = (
        message_to_ordereddict(msg, truncate, no_arr, no_str)
        if is_message(msg)
        else convert_value(msg, None, truncate, no_arr, no_str)
    )
    return to_yaml(data, flow_style)


def message_to_csv(
    msg: Any, truncate: int | None = DEFAULT_TRUNCATE, no_arr: bool = False, no_str: bool = False
) -> str:
    """Comma-separated values of every (recursive) field, rosidl_runtime_py's ``message_to_csv``."""
    return ",".join(
        value_to_csv(getattr(msg, n), t, truncate, no_arr, no_str)
        for n, t in zip(msg.get_fields_and_field_types(), msg.SLOT_TYPES)
    )


def value_to_csv(
    value: Any, field_type: Any = None, truncate: int | None = DEFAULT_TRUNCATE, no_arr: bool = False,
    no_str: bool = False,
) -> str:
    """CSV text of one value: a message, a sequence (items joined by commas) or a scalar."""

    def one(val: Any, ftype: Any = None) -> str:
        if is_sequence(val):
            if no_arr and ftype is not None:
                return _abbreviate(val, ftype)
            parts: list[str] = []
            for i, v in enumerate(val):
                if truncate is not None and i >= truncate:
                    parts.append("...")
                    break
                parts.append(one(v))
            return ",".join(parts)
        if is_message(val):
            return message_to_csv(val, truncate, no_arr, no_str)
        if hasattr(val, "item") and callable(val.item):
            val = val.item()
        if no_str and isinstance(val, str):
            return f"<string length: <{len(val)}>>"
        if isinstance(val, bytes) and truncate is not None and len(val) > truncate:
            val = val[:truncate] + b"..."
        elif isinstance(val, str) and truncate is not None and len(val) > truncate:
            val = val[:truncate] + "..."
        return str(val)

    return one(value, field_type)
