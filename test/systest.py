"""Helpers shared by the system and fault tests of ``test/`` (importable: pyproject's pythonpath).

``exe`` resolves an installed executable the way ``ros2 run`` does (the graph's own
:func:`arm_supervisor.graph.find_executable`); ``read_bag`` reads a bag with rosbags, independently
of armlab's own reader (``arm_supervisor.bag``), so that the tests check the files, not the code
that wrote them.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest


def exe(pkg: str, name: str) -> str:
    """Return ``<prefix>/lib/<pkg>/<name>`` from AMENT_PREFIX_PATH; fail the test if not installed."""
    from arm_supervisor.graph import GraphError, find_executable

    try:
        return find_executable(pkg, name)
    except GraphError as exc:
        pytest.fail(f"{exc} (run the tests through `make test`, which builds and sources the workspace)",
                    pytrace=False)


def read_bag(bag: Path) -> dict[str, list[tuple[int, Any]]]:
    """Every message of the bag, deserialised with rosbags: topic -> [(log time ns, message)]."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    out: dict[str, list[tuple[int, Any]]] = {}
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        for conn, t, raw in reader.messages():
            out.setdefault(conn.topic, []).append((t, reader.deserialize(raw, conn.msgtype)))
    return out


def stamp(msg: Any) -> int:
    """Header stamp (ns)."""
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
