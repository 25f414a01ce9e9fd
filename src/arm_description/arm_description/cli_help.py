"""``--help`` for every armlab executable: usage, options and ROS parameters, before anything starts.

A node's ``main()`` calls it first, before ``rclpy.init`` and before any file or folder is
created::

    if wants_help(args):
        return print_help("daq_bridge", __doc__, parameters=PARAMETERS, bounds=BOUNDS)

:func:`wants_help` looks only at the user's arguments (``-h`` / ``--help`` outside the
``--ros-args ... [--]`` sections, as rclpy splits them); :func:`print_help` prints the text of
:func:`help_text` on stdout and returns exit status 0. The text is the usage line (or an argparse
parser's own help, for executables that take options), the module docstring with its reST markup
removed, and the ROS parameters with their defaults and, where the node bounds them
(:class:`arm_description.bounds.Bound`), their allowed range. ``test/test_help.py`` runs every
console script with ``--help`` and checks the listed parameters against what each node declares.
This module imports no ROS.
"""

from __future__ import annotations

import re
import sys
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Protocol, TextIO

from .bounds import Bound

HELP_FLAGS = ("-h", "--help")
EXIT_HELP = 0
#: words YAML reads as booleans or null: a string default spelled so is quoted
_YAML_WORDS = frozenset({"true", "false", "yes", "no", "on", "off", "null", "~", "y", "n"})
#: the heading of the parameter table (the test finds the table by it)
PARAMETERS_HEADING = "ROS parameters (--ros-args -p NAME:=VALUE, or --params-file FILE):"


class Computed(str):
    """A default that the node computes at start-up (printed as is, not as a value), e.g. ``1/rate``."""


class _Parser(Protocol):
    def format_help(self) -> str: ...


def user_args(args: Sequence[str] | None = None) -> list[str]:
    """Return the user's arguments: ``args`` (default ``sys.argv[1:]``) outside ``--ros-args`` sections.

    A ``--ros-args`` section ends at ``--`` (rclpy's rule); tokens after it are the user's again.
    """
    tokens = list(sys.argv[1:] if args is None else args)
    out: list[str] = []
    in_ros = False
    for token in tokens:
        if token == "--ros-args":
            in_ros = True
        elif in_ros and token == "--":
            in_ros = False
        elif not in_ros:
            out.append(token)
    return out


def wants_help(args: Sequence[str] | None = None) -> bool:
    """Return True if ``-h`` or ``--help`` is among the user's arguments (see :func:`user_args`)."""
    return any(token in HELP_FLAGS for token in user_args(args))


def plain(doc: str | None) -> str:
    """Return a docstring as terminal text: dedented, reST roles and literals unwrapped."""
    import inspect

    text = inspect.cleandoc(doc or "")
    text = re.sub(r":[a-z]+:`~?([^`]+)`", r"\1", text)  # :mod:`x.y` -> x.y
    return text.replace("``", "")


def format_value(value: Any) -> str:
    """Return a parameter value as one writes it after ``-p NAME:=`` (YAML: true, 2.0, [a, b], '')."""
    if isinstance(value, Computed):
        return str(value)
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        text = repr(value)
        mantissa, e, exponent = text.partition("e")
        if e and "." not in mantissa:  # 1e-05 -> 1.0e-05: a float to YAML 1.1 as well as to rcl
            text = f"{mantissa}.0e{exponent}"
        return text
    if isinstance(value, str):
        yaml_scalar = value.lower() in _YAML_WORDS or re.fullmatch(r"[-+.\d][-+.\deE_]*", value)
        if value and not yaml_scalar and not re.search(r"[\s,:\[\]{}#&*!|>%@`'\"]", value):
            return value
        return "'" + value.replace("'", "''") + "'"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(format_value(v) for v in value) + "]"
    return str(value)


def parameter_table(parameters: Mapping[str, Any], bounds: Mapping[str, Bound] | None = None,
                    notes: Mapping[str, str] | None = None) -> str:
    """Return the parameter table: one line per parameter, ``name  default  [range]  note``.

    Columns are separated by at least two spaces (values and notes never hold two in a row).
    """
    bounds = bounds or {}
    notes = notes or {}
    names = list(parameters)
    width = max((len(n) for n in names), default=0)
    values = {n: format_value(parameters[n]) for n in names}
    vwidth = min(max((len(v) for v in values.values()), default=0), 32)
    lines = [PARAMETERS_HEADING]
    for name in names:
        cells = [f"  {name:<{width}}", f"{values[name]:<{vwidth}}"]
        if name in bounds:
            cells.append(f"in {bounds[name].describe()}")
        if notes.get(name):
            cells.append(" ".join(notes[name].split()))
        lines.append("  ".join(cells).rstrip())
    return "\n".join(lines)


def help_text(prog: str, doc: str | None, *, parser: _Parser | None = None,
              parameters: Mapping[str, Any] | Callable[[], Mapping[str, Any]] | None = None,
              bounds: Mapping[str, Bound] | None = None, notes: Mapping[str, str] | None = None) -> str:
    """Return the ``--help`` text of ``prog``.

    With ``parser`` (argparse), its help comes first (usage, description, options); else a usage
    line for a node (ROS arguments only) and ``doc`` (the module docstring). ``parameters`` (name ->
    default, or a function returning that, for defaults read from a file) adds the parameter table.
    """
    if parser is not None:
        parts = [parser.format_help().rstrip()]
    else:
        synopsis = f"usage: {prog} [-h]"
        if parameters is not None:
            synopsis += " [--ros-args [-p NAME:=VALUE ...] [--params-file FILE]]"
        parts = [synopsis, plain(doc)]
    if parameters is not None:
        table = parameters() if callable(parameters) else parameters
        parts.append(parameter_table(table, bounds, notes))
    return "\n\n".join(p for p in parts if p) + "\n"


def print_help(prog: str, doc: str | None, *, file: TextIO | None = None, **kw: Any) -> int:
    """Print :func:`help_text` (stdout by default); return the exit status of ``--help`` (0)."""
    out = sys.stdout if file is None else file
    out.write(help_text(prog, doc, **kw))
    out.flush()
    return EXIT_HELP
