"""Read a bag: its checked metadata.yaml and one pass over each storage file.

:func:`load_bag` is the one way a bag is loaded in armlab: ``metadata.yaml`` through
:func:`arm_supervisor.bag.metadata.load_metadata`, each storage file it lists through
:func:`arm_supervisor.bag.scan.scan_mcap` (once), then :meth:`LoadedBag.messages` gives the raw
messages in receive-time order and :meth:`LoadedBag.typestore` the ``rosbags`` type store that
decodes them from the bag's own schemas. :func:`read_messages`, :func:`deserialize_messages`,
``bag info``, ``bag play`` and the run loader (:mod:`arm_supervisor.runio`) all use it.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .errors import BagCorruptError, BagFormatError, BagTruncatedError
from .files import resolve_bag
from .metadata import load_metadata, storage_files
from .records import ScanResult
from .scan import scan_mcap

_log = logging.getLogger(__name__)


@dataclass(frozen=True)
class RawMessage:
    """One recorded message: topic, type, receive (log) and publish time in ns, CDR bytes."""

    topic: str
    msgtype: str
    log_time: int
    publish_time: int
    data: bytes
    sequence: int = 0


def checked_scan(path: Path, bag: Path) -> ScanResult:
    """Scan ``path`` (a storage file of ``bag``); raise unless every record and chunk is intact.

    A truncated file raises :class:`BagTruncatedError`, damaged data :class:`BagCorruptError`
    (both say how to repair the bag). Indexes that disagree with intact data are logged as a
    warning: every message was read and checked, only readers that use the indexes would fail.
    """
    res = scan_mcap(path)
    bad = [c.error for c in res.chunks if c.error]
    if res.truncated:
        raise BagTruncatedError(f"{path}: truncated: {res.problem} (the writer was killed?); "
                                f"`ros2 bag reindex {bag}` recovers every complete chunk")
    if res.problem:
        raise BagCorruptError(f"{path}: {res.problem}")
    if bad:
        raise BagCorruptError(f"{path}: {bad[0]}" + (f" (and {len(bad) - 1} more damaged chunks)"
                                                     if len(bad) > 1 else ""))
    if res.index_problems:
        _log.warning("warning: %s: %s; every message was read and checked (chunk CRCs%s), the data are "
                     "intact; readers that use the indexes (rosbags, rosbag2) may not be: "
                     "`ros2 bag reindex %s` rebuilds them", path, res.index_problems[0],
                     ", statistics" if res.footer else "", bag)
    return res


#: a scan policy: (storage file, bag directory) -> the scan, or an exception
ScanPolicy = Callable[[Path, Path], ScanResult]


@dataclass(frozen=True)
class LoadedBag:
    """A bag read once: its directory, checked ``rosbag2_bagfile_information``, one scan per storage file."""

    path: Path
    metadata: dict[str, Any]
    scans: tuple[ScanResult, ...]

    def messages(self, topics: Iterable[str] | None = None) -> list[RawMessage]:
        """Raw messages of the bag (only of ``topics`` if given), in receive-time (log time) order."""
        want = set(topics) if topics is not None else None
        msgs: list[RawMessage] = []
        for res in self.scans:
            for cid, seq, log, pub, data in res.messages:
                ch = res.channels.get(cid)
                if ch is None:
                    raise BagCorruptError(f"{res.path}: message on unknown channel id {cid}")
                if want is not None and ch.topic not in want:
                    continue
                name = res.schemas[ch.schema_id].name if ch.schema_id in res.schemas else ""
                msgs.append(RawMessage(ch.topic, name, log, pub, data, seq))
        msgs.sort(key=lambda m: m.log_time)
        return msgs

    def typestore(self) -> Any:
        """Build the ``rosbags`` type store of this bag: ROS 2 Jazzy plus the bag's ``ros2msg`` schemas.

        Raises :class:`BagFormatError` naming the file and the schema when one cannot be parsed.
        """
        from rosbags.typesys import Stores, get_types_from_msg, get_typestore

        store = get_typestore(Stores.ROS2_JAZZY)
        for res in self.scans:
            for s in res.schemas.values():
                if s.encoding == "ros2msg" and s.data:
                    try:
                        store.register(get_types_from_msg(s.data.decode("utf-8"), s.name))
                    except Exception as exc:
                        raise BagFormatError(f"{res.path}: schema {s.name!r} cannot be parsed ({exc})"
                                             ) from None
        return store


def load_bag(bag: str | os.PathLike[str], scan: ScanPolicy = checked_scan) -> LoadedBag:
    """Load a bag (a directory, or a file inside one): metadata checked, each storage file scanned once.

    ``scan`` decides what a storage file's defects mean (default :func:`checked_scan`: raise on
    truncated or damaged data, warn on wrong indexes). Raises :class:`BagError` subclasses.
    """
    d = resolve_bag(bag)
    info = load_metadata(d)
    return LoadedBag(d, info, tuple(scan(f, d) for f in storage_files(d, info)))


def read_messages(bag: str | os.PathLike[str], topics: Iterable[str] | None = None) -> Iterator[RawMessage]:
    """Yield the bag's raw messages in receive-time (log time) order, optionally only ``topics``."""
    yield from load_bag(bag).messages(topics)


def deserialize_messages(bag: str | os.PathLike[str],
                         topics: Iterable[str] | None = None) -> Iterator[tuple[RawMessage, Any]]:
    """Yield ``(raw, message)`` pairs, the message decoded by ``rosbags`` from the bag's schemas."""
    loaded = load_bag(bag)
    msgs = loaded.messages(topics)
    store = loaded.typestore()
    for raw in msgs:
        try:
            yield raw, store.deserialize_cdr(raw.data, raw.msgtype)
        except Exception as exc:
            raise BagCorruptError(f"{loaded.path}: message on {raw.topic} at t={raw.log_time} does not "
                                  f"deserialise as {raw.msgtype} ({exc})") from None
