"""Write a rosbag2 directory (version 9, MCAP with zstd chunks) through the ``mcap`` library.

:class:`BagWriter` finishes the open chunk and flushes the file at least every ``flush_interval``
seconds of wall time (0.5 s by default), so a writer killed with SIGKILL loses at most the
messages of the last interval; :func:`arm_supervisor.bag.reindex.reindex` recovers the rest.
``metadata.yaml`` is written when the writer is closed.
"""

from __future__ import annotations

import importlib.metadata
import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .errors import BagError
from .files import write_bag_file
from .metadata import TopicInfo, dump_metadata, metadata_dict
from .msgdefs import message_definition, type_hash
from .qos import QosProfile, dump_qos_profiles
from .yamlfmt import yaml_lines

DEFAULT_FLUSH_INTERVAL = 0.5  # s of wall time between forced chunk flushes
DEFAULT_CHUNK_SIZE = 1024 * 1024  # bytes (uncompressed), rosbag2's MCAP default is 768 KiB


@dataclass
class _Topic:
    name: str
    msgtype: str
    channel_id: int
    qos: list[QosProfile]
    type_hash: str
    serialization_format: str = "cdr"
    count: int = 0


#: the writer's name in the MCAP header: kept from when the writer was ``arm_supervisor/bagio.py``,
#: so that a bag written now is byte for byte what the same messages gave then
LIBRARY_NAME = "armlab arm_supervisor.bagio"


def _library_id() -> str:
    try:
        mv = importlib.metadata.version("mcap")
    except importlib.metadata.PackageNotFoundError:  # pragma: no cover
        mv = "?"
    return f"{LIBRARY_NAME} (mcap-python {mv})"


class BagWriter:
    """Write a rosbag2 (version 9, MCAP, zstd chunks) directory.

    Use as a context manager or call :meth:`close`. ``path`` is the bag directory; it must not
    exist yet (its parents are created). The storage file is ``<dirname>_0.mcap``.
    """

    def __init__(self, path: str | os.PathLike[str], *, flush_interval: float = DEFAULT_FLUSH_INTERVAL,
                 chunk_size: int = DEFAULT_CHUNK_SIZE, compression: str = "zstd",
                 ros_distro: str | None = None, custom_data: Mapping[str, str] | None = None,
                 fsync: bool = False) -> None:
        from mcap.writer import CompressionType, Writer

        self.path = Path(path)
        if os.path.lexists(self.path):  # also a (dangling) symbolic link: never written through
            raise BagError(f"{self.path}: exists already; a bag is never overwritten")
        comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE,
                "": CompressionType.NONE}.get(compression)
        if comp is None:
            raise BagError(f"compression {compression!r}: expected zstd, lz4 or none")
        if not flush_interval > 0:
            raise BagError(f"flush_interval {flush_interval!r}: must be > 0 s")
        self.path.mkdir(parents=True)
        self.file_name = f"{self.path.name}_0.mcap"
        self.flush_interval = float(flush_interval)
        self.fsync = fsync
        self.ros_distro = ros_distro or os.environ.get("ROS_DISTRO", "jazzy")
        self.custom_data = dict(custom_data or {})
        self._fh = open(self.path / self.file_name, "xb")  # noqa: SIM115 (closed in close())
        self._mcap = Writer(self._fh, chunk_size=chunk_size, compression=comp)
        self._mcap.start(profile="ros2", library=_library_id())
        self._schemas: dict[str, int] = {}
        self._topics: dict[str, _Topic] = {}
        self._start = 2**63 - 1
        self._end = 0
        self._count = 0
        self._last_flush = time.monotonic()
        self._unflushed = 0
        self.flushes = 0
        self._closed = False

    # -- topics and messages --------------------------------------------------------------

    def add_topic(self, topic: str, msgtype: str, *, offered_qos_profiles: Sequence[QosProfile] = (),
                  type_description_hash: str | None = None, msgdef: tuple[str, str] | None = None,
                  serialization_format: str = "cdr") -> int:
        """Register a topic (schema + channel) and return its channel id."""
        self._check_open()
        if topic in self._topics:
            raise BagError(f"topic {topic!r} was added twice")
        if msgtype not in self._schemas:
            encoding, text = msgdef or message_definition(msgtype)
            self._schemas[msgtype] = self._mcap.register_schema(msgtype, encoding, text.encode("utf-8"))
        thash = type_hash(msgtype) if type_description_hash is None else type_description_hash
        qos = list(offered_qos_profiles)
        cid = self._mcap.register_channel(
            topic, serialization_format, self._schemas[msgtype],
            {"offered_qos_profiles": dump_qos_profiles(qos), "topic_type_hash": thash})
        self._topics[topic] = _Topic(topic, msgtype, cid, qos, thash, serialization_format)
        return cid

    def has_topic(self, topic: str) -> bool:
        """Whether ``topic`` has been added."""
        return topic in self._topics

    def write(self, topic: str, log_time: int, data: bytes, publish_time: int | None = None,
              sequence: int = 0) -> None:
        """Append one serialized message (``log_time``/``publish_time`` in ns since the epoch)."""
        self._check_open()
        t = self._topics.get(topic)
        if t is None:
            raise BagError(f"topic {topic!r} was not added before writing to it")
        log_time = int(log_time)
        self._mcap.add_message(t.channel_id, log_time, bytes(data),
                               int(publish_time) if publish_time is not None else log_time, int(sequence))
        t.count += 1
        self._count += 1
        self._unflushed += 1
        if log_time < self._start:
            self._start = log_time
        if log_time > self._end:
            self._end = log_time
        self.maybe_flush()

    def maybe_flush(self) -> bool:
        """Flush when ``flush_interval`` has passed since the last flush; True if it did."""
        if self._closed or not self._unflushed:
            return False
        if time.monotonic() - self._last_flush < self.flush_interval:
            return False
        self.flush()
        return True

    def flush(self) -> None:
        """Finish the open chunk and hand everything written so far to the OS."""
        self._check_open()
        self._mcap.flush()  # type: ignore[no-untyped-call]
        self._fh.flush()
        if self.fsync:
            os.fsync(self._fh.fileno())
        self._last_flush = time.monotonic()
        self._unflushed = 0
        self.flushes += 1

    # -- summary and closing --------------------------------------------------------------

    @property
    def message_count(self) -> int:
        """Messages written so far."""
        return self._count

    def topics(self) -> list[TopicInfo]:
        """Return the topics written so far, with their counts."""
        return [TopicInfo(t.name, t.msgtype, t.count, t.serialization_format, tuple(t.qos), t.type_hash)
                for t in self._topics.values()]

    def _metadata(self) -> dict[str, Any]:
        start = self._start if self._count else 0
        duration = self._end - self._start if self._count else 0
        return metadata_dict(files=[self.file_name], start=start, duration=duration, topics=self.topics(),
                             file_stats=[(self.file_name, start, duration, self._count)],
                             custom_data=self.custom_data, ros_distro=self.ros_distro)

    def close(self) -> Path:
        """Finish the MCAP file (summary, footer) and write metadata.yaml; returns the directory."""
        if self._closed:
            return self.path
        meta = self._metadata()
        self._mcap.add_metadata("rosbag2", {"serialized_metadata": "\n".join(
            yaml_lines(meta["rosbag2_bagfile_information"], 0))})
        self._mcap.finish()  # type: ignore[no-untyped-call]
        self._fh.flush()
        os.fsync(self._fh.fileno())
        self._fh.close()
        self._closed = True
        write_bag_file(self.path / "metadata.yaml", dump_metadata(meta))
        return self.path

    def _check_open(self) -> None:
        if self._closed:
            raise BagError(f"{self.path}: writer is closed")

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
