"""The bag of a recorded run, read once and deserialised, without ROS.

:func:`read_topics` reads a run's bag through armlab's one bag reader
(:func:`arm_supervisor.bag.reader.load_bag`): ``metadata.yaml`` with every key checked, then one
pass over each MCAP file (:func:`arm_supervisor.bag.scan.scan_mcap`) under the run loader's policy
:func:`_run_scan`, which refuses a truncated file, a damaged record or chunk, and indexes that
disagree with the data. The messages are decoded by the ``rosbags`` type store from the bag's own
schemas. Every problem is a :class:`RunError` naming the bag (and the file, topic, message index).
:mod:`arm_supervisor.runio` joins the messages into arrays.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

from arm_description.interfaces import InterfaceNameError, bag_namespace, resolve

from .bag.errors import BagError
from .bag.reader import LoadedBag, load_bag
from .bag.records import ScanResult
from .bag.scan import scan_mcap

#: How to fix a truncated bag (the recorder's repair command).
REPAIR_HINT = "repair it first with `ros2 bag reindex BAG` (or `ros2 run arm_supervisor bag reindex BAG`)"


class RunError(ValueError):
    """A bag cannot be read as a run; the message names the bag and the problem."""


def _run_scan(f: Path, bag: Path) -> ScanResult:
    """Scan a storage file for the run loader: complete, every record, chunk and index intact.

    The indexes too (stricter than ``bag info``, which reads past them with a warning): a run
    whose indexes disagree with its data is not what its recorder wrote. A truncated file, a bad
    record, a chunk whose CRC or decompression fails, or a wrong index raises :class:`RunError`
    naming the file.
    """
    try:
        res = scan_mcap(f)
    except BagError as exc:
        raise RunError(f"{f}: the bag is truncated or corrupt ({exc}); {REPAIR_HINT}") from None
    bad = [c.error for c in res.chunks if c.error]
    if res.truncated or res.problem or bad:
        what = res.problem or bad[0]
        raise RunError(f"{f}: the bag is {'truncated' if res.truncated else 'corrupt'} ({what}); "
                       f"{REPAIR_HINT}")
    if res.index_problems:
        raise RunError(f"{f}: the bag is corrupt ({res.index_problems[0]}); {REPAIR_HINT}")
    return res


def _load(path: Path) -> LoadedBag:
    """Load the bag through armlab's one bag reader (:func:`arm_supervisor.bag.reader.load_bag`)."""
    if not path.exists():
        raise RunError(f"bag not found: {path}")
    if path.is_dir() and not (path / "metadata.yaml").is_file():
        raise RunError(
            f"{path}: not a rosbag2 directory (metadata.yaml missing); if the recorder was killed, "
            f"{REPAIR_HINT}"
        )
    try:
        return load_bag(path, scan=_run_scan)
    except BagError as exc:
        raise RunError(f"{path}: cannot open the bag ({type(exc).__name__}: {exc}); it may be "
                       f"truncated or corrupt ({REPAIR_HINT})") from None


def read_topics(
    path: str | Path, topics: Iterable[str]
) -> tuple[dict[str, list[tuple[int, Any]]], dict[str, Any]]:
    """Deserialise every message of ``topics``: {topic: [(log time ns, msg), ...]}, metadata.

    A relative name of ``topics`` (armlab's own, :mod:`arm_description.interfaces`: ``joint_states``,
    ``arm/reference``) is the recorded arm's topic: resolved in the bag's namespace, found from its
    topic names (:func:`arm_description.interfaces.bag_namespace`: ``/joint_states`` in a default
    graph's bag, ``/arm1/joint_states`` under ``graph --namespace arm1``); the result is keyed by
    the names as given. Absolute names are taken as they are. ``metadata["_namespace"]`` is that
    namespace, ``metadata["_topics"]`` and ``["_counts"]`` the bag's own (absolute) names.

    The bag is read once, by armlab's bag reader (metadata.yaml checked, one pass over each MCAP
    file with chunk CRCs and indexes checked, :func:`_run_scan`); messages are decoded by the
    ``rosbags`` type store from the bag's own schemas. Every message of the bag is deserialised
    (also of topics not asked for), so a corrupt payload anywhere is reported. Raises
    :class:`RunError` naming the topic and message index.
    """
    p = Path(path)
    loaded = _load(p)
    present = {str(t["topic_metadata"]["name"]): str(t["topic_metadata"]["type"])
               for t in loaded.metadata["topics_with_message_count"]}
    try:
        namespace = bag_namespace(present)
    except InterfaceNameError as exc:
        raise RunError(f"{p}: {exc}") from None
    asked = {t: resolve(t, namespace) for t in topics}
    wanted: dict[str, list[str]] = {}
    for t, full in asked.items():
        wanted.setdefault(full, []).append(t)
    out: dict[str, list[tuple[int, Any]]] = {t: [] for t in asked}
    counts: dict[str, int] = {}
    try:
        msgs = loaded.messages()
        store = loaded.typestore()
    except BagError as exc:
        raise RunError(f"{p}: cannot open the bag ({type(exc).__name__}: {exc}); it may be "
                       f"truncated or corrupt ({REPAIR_HINT})") from None
    for raw in msgs:
        i = counts.get(raw.topic, 0)
        counts[raw.topic] = i + 1
        try:
            msg = store.deserialize_cdr(raw.data, raw.msgtype)
        except Exception as exc:
            raise RunError(
                f"{p}: message {i} on {raw.topic} ({raw.msgtype}, log time {raw.log_time} ns) does "
                f"not deserialise: {type(exc).__name__}: {exc}"
            ) from None
        for t in wanted.get(raw.topic, ()):
            out[t].append((raw.log_time, msg))
    metadata = dict(loaded.metadata)
    metadata["_topics"] = present
    metadata["_counts"] = counts
    metadata["_namespace"] = namespace
    return out, metadata
