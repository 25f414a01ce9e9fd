"""``interface``: ``ros2 interface show TYPE`` like ros2cli (``ros2 interface ...`` via tools/ros2).

::

    interface show TYPE [--all-comments | --no-comments]      (TYPE '-' reads it from stdin)

Prints the ``.msg``/``.srv``/``.action`` text installed under the package's share directory (the
package found in the ament index, as rosidl_runtime_py's ``get_interface_path``), each nested type
expanded below its field with one more tab, nested comments shown only with ``--all-comments``
(lines parsed with rosidl_adapter's parser, as ros2cli does). Exit status 2 with ros2cli's
message for a malformed or unknown type.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Iterator
from typing import Any

from .rosgraph_cli import EXIT_OK, CliError, Parser, run

SEPARATORS = ("---",)
MAX_DEPTH = 32  # nesting guard (interfaces cannot recurse, but a broken install could)


def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser of ``interface``."""
    p = Parser(
        prog="ros2 interface", description="Show information about ROS interfaces (armlab's front-end)."
    )
    sub = p.add_subparsers(dest="verb", required=True, parser_class=Parser)
    s = sub.add_parser("show", help="Output the interface definition")
    g = s.add_mutually_exclusive_group()
    g.add_argument(
        "--all-comments",
        action="store_true",
        help="Show all comments, including for nested interface definitions",
    )
    g.add_argument("--no-comments", action="store_true", help="Show no comments or whitespace")
    s.add_argument("type", help="an interface (e.g. 'std_srvs/srv/Trigger'); '-' reads it from stdin")
    return p


def package_prefix(pkg: str) -> str | None:
    """Return the prefix holding ``pkg``'s ament marker: AMENT_PREFIX_PATH, then this interpreter's."""
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p] + [sys.prefix]
    for pre in prefixes:
        if os.path.isfile(os.path.join(pre, "share", "ament_index", "resource_index", "packages", pkg)):
            return pre
    return None


def interface_path(name: str) -> str:
    """Path of ``pkg/ns/Name`` (rosidl_runtime_py.get_interface_path's rules)."""
    parts = name.split("/")
    if len(parts) < 2:
        raise CliError(f"Invalid name '{name}'. Expected at least two parts separated by '/'")
    if not all(parts):
        raise CliError(f"Invalid name '{name}'. Must not contain empty parts")
    if ".." in parts:
        raise CliError(f"Invalid name '{name}'. Must not contain '..'")
    prefix = package_prefix(parts[0])
    if not prefix:
        raise CliError(f"Unknown package '{parts[0]}'")
    path = os.path.join(prefix, "share", name)
    if len(parts[-1].rsplit(".", 1)) == 1:
        with_ext = path + "." + parts[-2]
        if os.path.exists(with_ext):
            return with_ext
        path += ".idl"
    if not os.path.exists(path):
        raise CliError(f"Could not find the interface '{path}'")
    return path


class Line:
    """One text line of an interface file, parsed like ros2cli's InterfaceTextLine."""

    def __init__(self, pkg: str, msg: str, text: str) -> None:
        """Parse ``text`` (one line) of ``pkg``'s interface ``msg``."""
        from rosidl_adapter.parser import parse_message_string

        self.text = text
        self.spec: Any = (
            None
            if text in SEPARATORS
            else parse_message_string(pkg_name=pkg, msg_name=msg, message_string=text)
        )

    def is_comment(self) -> bool:
        """Tell whether the line is a whole-line comment."""
        return bool(self.spec and self.spec.annotations.get("comment"))

    def _field(self) -> Any:
        return self.spec.fields[0] if self.spec and self.spec.fields else None

    def _constant(self) -> Any:
        return self.spec.constants[0] if self.spec and self.spec.constants else None

    def trailing_comment(self) -> str | None:
        """Return the comment after a field or constant, if any."""
        for item in (self._field(), self._constant()):
            if item is not None and item.annotations.get("comment"):
                return str(item.annotations["comment"][0])
        return None

    def nested_type(self) -> str | None:
        """``pkg/msg/Name`` of a field of message type."""
        f = self._field()
        if f is None or "/" not in str(f.type):
            return None
        t = str(f.type)
        if f.type.is_array:
            t = t[: t.find("[")]
        return t.replace("/", "/msg/")


def _lines(name: str) -> Iterator[Line]:
    parts = name.split("/")
    if len(parts) != 3:
        raise CliError(f"Invalid name '{name}'. Expected three parts separated by '/'")
    pkg, _, msg = parts
    with open(interface_path(name)) as fh:
        for raw in fh:
            yield Line(pkg, msg, raw.rstrip())


def show(name: str, comments: bool, nested_comments: bool, indent: int = 0, out: Any = None) -> None:
    """Print the interface ``name`` like ``ros2 interface show``."""
    out = out or sys.stdout
    if indent > MAX_DEPTH:
        raise CliError(f"{name}: nested deeper than {MAX_DEPTH} levels")
    for line in _lines(name):
        text = line.text
        skip = False
        if not comments:
            if not text or line.is_comment():
                skip = True
            else:
                tc = line.trailing_comment()
                if tc is not None:
                    text = text[: text.find(tc) - 1].strip()
        if not skip:
            out.write(("\t" * indent + text if text else "") + "\n")
        nested = line.nested_type()
        if nested:
            show(nested, nested_comments, nested_comments, indent + 1, out)


def cmd_show(args: argparse.Namespace) -> int:
    """``interface show``."""
    name = args.type
    if name == "-":
        if sys.stdin.isatty():
            raise CliError("expected stdin pipe")
        name = sys.stdin.readline().strip()
    if not name:
        raise CliError("the passed value is empty")
    try:
        show(name, not args.no_comments, args.all_comments)
    except (ValueError, LookupError) as exc:  # rosidl_adapter's parse errors
        raise CliError(str(exc)) from None
    return EXIT_OK


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``interface`` executable."""
    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)
    return run(cmd_show, args)


if __name__ == "__main__":
    sys.exit(main())
