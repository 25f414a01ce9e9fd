"""``--filter EXPR``: a Python expression over the message ``m``, checked against a whitelist first.

Only attribute access, indexing, comparisons, boolean logic, arithmetic and a few builtins such as
``len`` pass the ``ast`` check; the expression is never a plain ``eval`` of user text.
"""

from __future__ import annotations

import ast
from collections.abc import Callable
from typing import Any


class FilterError(ValueError):
    """A ``--filter`` expression outside the allowed subset, or one that failed on a message."""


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
