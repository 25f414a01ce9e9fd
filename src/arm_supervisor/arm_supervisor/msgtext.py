"""Messages as text and text as messages, the ROS-free half of the ``ros2`` front-end's verbs.

What rosidl_runtime_py does for ros2cli (it is on no registry here), from the message classes'
own ``get_fields_and_field_types()`` and ``SLOT_TYPES``:

* :func:`message_to_ordereddict`, :func:`message_to_yaml`, :func:`message_to_csv` — the layouts
  of ``ros2 topic echo`` (block or ``--flow-style`` YAML, ``--csv``), with ros2cli's truncation,
  ``--no-arr`` (``<array type: double[4]>``, ``<sequence type: double, length: 7>``) and
  ``--no-str`` (``<string length: <5>>``) forms.
* :func:`set_message_fields` — fill a message from ``yaml.safe_load``-ed text (``topic pub``,
  ``service call``), checked: an unknown field, a wrong type, a fixed array of the wrong length,
  NaN or infinity, or an integer out of range raises :class:`MessageValueError` naming the field
  path. ``header: auto`` and a ``builtin_interfaces/Time`` given as ``now`` are stamped at publish
  time, as ros2cli does.
* :func:`compile_filter` — ``--filter EXPR`` with ``m`` bound to the message, evaluated only after
  an ``ast`` whitelist (attribute access, indexing, comparison, boolean logic, arithmetic, a few
  builtins such as ``len``); never a plain ``eval`` of user text.
* :class:`HzStats` — ``ros2 topic hz``'s rate statistics over a window of arrival times.
"""

from __future__ import annotations

import array
import ast
import functools
import importlib
import math
import sys
from collections import OrderedDict
from collections.abc import Callable
from typing import Any

DEFAULT_TRUNCATE = 128


class MessageValueError(ValueError):
    """A value that does not fit the message field it is given for (the text names the field)."""


class FilterError(ValueError):
    """A ``--filter`` expression outside the allowed subset, or one that failed on a message."""


# ---------------------------------------------------------------------------------------------
# message -> text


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


def _is_seq(value: Any) -> bool:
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
    if _is_seq(value):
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
        if _is_seq(val):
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


# ---------------------------------------------------------------------------------------------
# text -> message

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


# ---------------------------------------------------------------------------------------------
# --filter

_SAFE_CALLS: dict[str, Callable[..., Any]] = {
    "len": len,
    "abs": abs,
    "min": min,
    "max": max,
    "round": round,
    "int": int,
    "float": float,
    "str": str,
    "bool": bool,
    "sum": sum,
    "any": any,
    "all": all,
}
_ALLOWED_NODES = (
    ast.Expression,
    ast.BoolOp,
    ast.And,
    ast.Or,
    ast.UnaryOp,
    ast.Not,
    ast.USub,
    ast.UAdd,
    ast.BinOp,
    ast.Add,
    ast.Sub,
    ast.Mult,
    ast.Div,
    ast.FloorDiv,
    ast.Mod,
    ast.Compare,
    ast.Eq,
    ast.NotEq,
    ast.Lt,
    ast.LtE,
    ast.Gt,
    ast.GtE,
    ast.In,
    ast.NotIn,
    ast.Is,
    ast.IsNot,
    ast.Attribute,
    ast.Subscript,
    ast.Slice,
    ast.Name,
    ast.Load,
    ast.Constant,
    ast.Tuple,
    ast.List,
    ast.IfExp,
    ast.Call,
)
MAX_FILTER_LEN = 1000


def compile_filter(expr: str) -> Callable[[Any], bool]:
    """Check ``expr`` against the whitelist and return ``m -> bool(expr)``; FilterError otherwise."""
    if len(expr) > MAX_FILTER_LEN:
        raise FilterError(f"--filter: expression longer than {MAX_FILTER_LEN} characters")
    try:
        tree = ast.parse(expr, mode="eval")
    except SyntaxError as exc:
        raise FilterError(f"--filter {expr!r}: not a Python expression ({exc.msg})") from None
    for node in ast.walk(tree):
        if not isinstance(node, _ALLOWED_NODES):
            raise FilterError(
                f"--filter {expr!r}: {type(node).__name__} is not allowed (only attribute "
                "access, indexing, comparisons, and/or/not, + - * / // % and "
                f"{', '.join(sorted(_SAFE_CALLS))})"
            )
        if isinstance(node, ast.Attribute) and node.attr.startswith("_"):
            raise FilterError(
                f"--filter {expr!r}: attribute {node.attr!r} is not allowed (no names starting with '_')"
            )
        if isinstance(node, ast.Name) and node.id != "m" and node.id not in _SAFE_CALLS:
            raise FilterError(f"--filter {expr!r}: unknown name {node.id!r} (the message is 'm')")
        if isinstance(node, ast.Call) and (
            not isinstance(node.func, ast.Name) or node.func.id not in _SAFE_CALLS or node.keywords
        ):
            raise FilterError(
                f"--filter {expr!r}: only calls of {', '.join(sorted(_SAFE_CALLS))} "
                "with positional arguments are allowed"
            )
        if isinstance(node, ast.Constant) and isinstance(node.value, (str, bytes)) and len(node.value) > 256:
            raise FilterError(f"--filter {expr!r}: string constants are limited to 256 characters")
        if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Mult):
            for side in (node.left, node.right):
                big_int = (
                    isinstance(side, ast.Constant) and isinstance(side.value, int) and abs(side.value) > 10**6
                )
                seq = isinstance(side, (ast.List, ast.Tuple)) or (
                    isinstance(side, ast.Constant) and isinstance(side.value, (str, bytes))
                )
                if big_int or seq:
                    raise FilterError(
                        f"--filter {expr!r}: repetition of sequences and factors above 1e6 are not allowed"
                    )
    code = compile(tree, "<filter>", "eval")
    env = {"__builtins__": {}, **_SAFE_CALLS}

    def fn(m: Any) -> bool:
        try:
            return bool(eval(code, dict(env), {"m": m}))
        except Exception as exc:  # a field the message lacks, a type error ...
            raise FilterError(f"--filter {expr!r} failed on a message: {type(exc).__name__}: {exc}") from None

    return fn


# ---------------------------------------------------------------------------------------------
# hz


class HzStats:
    """``ros2 topic hz``'s statistics: intervals between arrivals over a window of messages."""

    def __init__(self, window: int = 10000) -> None:
        """Keep at most ``window`` intervals (the oldest are dropped)."""
        self.window = window
        self.last: int | None = None
        self.times: list[int] = []

    def add(self, t_ns: int) -> None:
        """Record an arrival at ``t_ns`` (ns); a time going backwards restarts the statistics."""
        if self.last is None or t_ns < self.last:
            self.times = []
        else:
            self.times.append(t_ns - self.last)
            if len(self.times) > self.window:
                self.times.pop(0)
        self.last = t_ns

    def stats(self) -> tuple[float, float, float, float, int] | None:
        """(rate Hz, min s, max s, std dev s, window) or None before two arrivals."""
        n = len(self.times)
        if n == 0:
            return None
        mean = sum(self.times) / n
        rate = 1e9 / mean if mean > 0 else 0.0
        std = math.sqrt(sum((x - mean) ** 2 for x in self.times) / n)
        return rate, min(self.times) * 1e-9, max(self.times) * 1e-9, std * 1e-9, n

    def text(self) -> str | None:
        """Return the two lines ros2cli prints (``average rate: ...`` and the tab-indented details)."""
        s = self.stats()
        if s is None:
            return None
        rate, lo, hi, std, n = s
        return f"average rate: {rate:.3f}\n\tmin: {lo:.3f}s max: {hi:.3f}s std dev: {std:.5f}s window: {n}"
