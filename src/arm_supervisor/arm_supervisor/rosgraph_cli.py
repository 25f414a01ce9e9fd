"""Shared plumbing of the front-end's verbs: a CLI node, a settled graph view, usage errors.

``ros2 topic list`` and friends in ros2cli ask a daemon that has been watching the graph; a fresh
process sees participants arrive over its first seconds instead. So the listing verbs here spin
until the process is ``MIN_AGE`` seconds old, the graph they print has not changed for ``SETTLE``
seconds, and every node seen has its endpoints discovered (``complete``, when ``need_others``),
bounded by ``--spin-time``.

Why those numbers (docs/DESIGN.md section 3, "Listing a graph from a fresh process";
``bench/bench_discovery.py`` measures them): a fresh participant usually learns a running node's
endpoints within ~0.8 s, but in about 1 of 8 starts one node's endpoints arrive only ~1.0 s after
the process started, and in about 1 of 150 ~2.0 s: late arrivals come in one-second steps from
the start, which fits endpoint data sent before the newcomer knew its sender and re-sent on the
sender's one-second heartbeat (an explanation, not traced in Fast DDS). A quiet second alone
printed too early in 4 of 100 recorded starts, and ``topic list`` with it saw 99 of 100 (it once
lost ``/diagnostics``); a quiet second after at least 2.5 s from start printed too early in none
of the starts, and ``topic list`` saw 100 of 100.
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys
import time
from collections.abc import Callable
from typing import Any

EXIT_OK, EXIT_FAIL, EXIT_USAGE = 0, 1, 2
SETTLE = 1.0  # s the graph must stay unchanged before a listing is printed (see above)
MIN_AGE = 2.5  # s since this process joined the graph before a listing is printed (see above)
MAX_SECONDS = 86400.0


class CliError(Exception):
    """A usage or data problem reported as ``error: ...`` with exit status 2."""


class Parser(argparse.ArgumentParser):
    """argparse with exit status 2 and a one-line ``error:`` on bad usage."""

    def error(self, message: str) -> None:  # type: ignore[override]
        """Print the usage and ``error: message``; exit 2."""
        self.print_usage(sys.stderr)
        print(f"error: {message}", file=sys.stderr)
        raise SystemExit(EXIT_USAGE)


def seconds(text: str) -> float:
    """Parse a finite number of seconds in [0, MAX_SECONDS] (argparse type)."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of seconds") from None
    if not (math.isfinite(v) and 0 <= v <= MAX_SECONDS):
        raise argparse.ArgumentTypeError(
            f"{text!r}: must be a finite number of seconds in [0, {MAX_SECONDS:g}]"
        )
    return v


def positive(text: str, hi: float = 1e6) -> float:
    """Parse a finite number > 0 and <= hi (argparse type)."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(v) and 0 < v <= hi):
        raise argparse.ArgumentTypeError(f"{text!r}: must be a finite number > 0 and <= {hi:g}")
    return v


def int_in(lo: int, hi: int | None) -> Callable[[str], int]:
    """Make an argparse type: an integer in [lo, hi]."""

    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if v < lo or (hi is not None and v > hi):
            raise argparse.ArgumentTypeError(
                f"{text!r}: must be an integer >= {lo}" + (f" and <= {hi}" if hi is not None else "")
            )
        return v

    return parse


_joined: float | None = None  # time.monotonic() when this process's participant was created


def init_node(prefix: str, name: str | None = None) -> tuple[Any, Any]:
    """Initialise rclpy without its signal handlers (SIGINT/SIGTERM -> KeyboardInterrupt); a node."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    global _joined
    _joined = time.monotonic()
    rclpy.init(args=["--ros-args"], signal_handler_options=SignalHandlerOptions.NO)

    def on_term(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, on_term)
    signal.signal(signal.SIGINT, on_term)
    # ros2cli's nodes are named _ros2cli_*; a leading underscore hides this one from node lists.
    node = rclpy.create_node(name or f"_armlab_{prefix}_{os.getpid()}")
    return rclpy, node


def shutdown(rclpy: Any, node: Any) -> None:
    """Destroy the node and shut rclpy down (ignoring a second Ctrl-C meanwhile)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        node.destroy_node()
    finally:
        rclpy.try_shutdown()


def other_nodes(node: Any) -> set[str]:
    """Full names of the nodes in the graph, this one excluded."""
    me = node.get_fully_qualified_name()
    return {full_name(n, ns) for n, ns in node.get_node_names_and_namespaces()} - {me}


def full_name(name: str, ns: str) -> str:
    """``/ns/name`` from a name and its namespace."""
    return ns + ("" if ns.endswith("/") else "/") + name


def settled(
    node: Any,
    snapshot: Callable[[], Any],
    timeout: float,
    need_others: bool = True,
    settle: float = SETTLE,
    min_age: float = MIN_AGE,
) -> Any:
    """Poll ``snapshot()`` until it is unchanged for ``settle`` s (and another node is seen).

    Not before the process has been in the graph for ``min_age`` s (from :func:`init_node`).
    Gives up after ``timeout`` s and returns the last snapshot either way.
    """
    start = time.monotonic()
    joined = start if _joined is None else _joined
    last = snapshot()
    since = start
    while True:
        time.sleep(0.05)
        now = time.monotonic()
        cur = snapshot()
        if cur != last:
            last, since = cur, now
        others = not need_others or complete(node)
        old_enough = now - joined >= min_age
        if (others and old_enough and now - since >= settle) or now - start >= timeout:
            return last


def complete(node: Any) -> bool:
    """Another node is seen, and every node seen has its endpoints discovered too.

    A node's name arrives (ros_discovery_info) separately from its endpoints (DDS endpoint
    discovery); every rcl node publishes at least ``/rosout`` or ``/parameter_events``, so a node
    without any discovered publisher is still being discovered.
    """
    names = [
        (n, ns)
        for n, ns in node.get_node_names_and_namespaces()
        if full_name(n, ns) != node.get_fully_qualified_name()
    ]
    if not names:
        return False
    for n, ns in names:
        try:
            if not node.get_publisher_names_and_types_by_node(n, ns):
                return False
        except Exception:  # the node left meanwhile (NodeNameNonExistentError)
            return False
    return True


def wait_for(cond: Callable[[], bool], timeout: float) -> bool:
    """Poll ``cond`` every 50 ms until it holds or ``timeout`` s passed."""
    end = time.monotonic() + timeout
    while True:
        if cond():
            return True
        if time.monotonic() >= end:
            return False
        time.sleep(0.05)


def absolute(name: str) -> str:
    """Make a node, topic or service name absolute: ``foo`` becomes ``/foo``."""
    return name if name.startswith("/") else "/" + name


def is_hidden(name: str) -> bool:
    """Tell whether a name is hidden (ROS's rule: a part starts with ``_``)."""
    return any(p.startswith("_") for p in name.split("/"))


def run(handler: Callable[[argparse.Namespace], int], args: argparse.Namespace) -> int:
    """Run a verb: CliError -> ``error:`` and 2; Ctrl-C and a closed pipe -> 0."""
    try:
        return handler(args)
    except CliError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except (KeyboardInterrupt, BrokenPipeError):
        return EXIT_OK


_TYPE_RE = r"[A-Za-z][A-Za-z0-9_]*/(?:{ns}/)?[A-Za-z][A-Za-z0-9_]*"


def interface_class(name: str, ns: str = "msg") -> Any:
    """Return the class of ``pkg/msg/Name`` (or ``pkg/srv/Name`` for ``ns='srv'``; ``pkg/Name`` too).

    Only packages of the ament index's ``rosidl_interfaces`` are imported (a type name from the
    graph or the command line never picks an arbitrary module). CliError names what is wrong.
    """
    import importlib
    import re

    from .bag.msgdefs import share_dirs

    kind = {"msg": "message", "srv": "service"}[ns]
    if not re.fullmatch(_TYPE_RE.format(ns=ns), name or ""):
        raise CliError(f"The passed {kind} type is invalid: {name!r} is not of the form pkg/{ns}/Name")
    parts = name.split("/")
    pkg, base = parts[0], parts[-1]
    if not any(
        (s / "ament_index" / "resource_index" / "rosidl_interfaces" / pkg).is_file() for s in share_dirs()
    ):
        raise CliError(
            f"The passed {kind} type is invalid: {name!r} is not installed (no ROS interface "
            f"package {pkg!r} in the ament index)"
        )
    try:
        cls = getattr(importlib.import_module(f"{pkg}.{ns}"), base)
    except (ImportError, AttributeError):
        raise CliError(f"The passed {kind} type is invalid: {name!r} is not installed") from None
    ok = hasattr(cls, "Request") and hasattr(cls, "Response") if ns == "srv" else hasattr(cls, "SLOT_TYPES")
    if not ok:
        raise CliError(f"The passed {kind} type is invalid: {name!r} is not a {kind}")
    return cls
