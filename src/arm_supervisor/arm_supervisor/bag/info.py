"""What ``ros2 bag info`` prints: a bag summarised from metadata.yaml and a full pass over its storage."""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path

from .errors import BagCorruptError, BagFormatError
from .files import plain_files_size
from .metadata import TopicInfo
from .qos import parse_qos_profiles
from .reader import LoadedBag, load_bag
from .records import ChunkStat


@dataclass(frozen=True)
class BagInfo:
    """What ``ros2 bag info`` prints."""

    path: Path
    files: tuple[Path, ...]
    version: int
    storage: str
    size: int
    start: int
    end: int
    message_count: int
    topics: tuple[TopicInfo, ...]
    chunk_compression: str
    chunk_count: int
    compressed_bytes: int
    uncompressed_bytes: int
    ros_distro: str = ""

    @property
    def duration(self) -> int:
        """Duration in ns (last minus first receive time, as rosbag2 counts it)."""
        return max(0, self.end - self.start)


def bag_info(bag: str | os.PathLike[str]) -> BagInfo:
    """Summarise a bag from metadata.yaml and a full pass over its MCAP file(s).

    Raises a :class:`BagError` subclass naming the file when anything is missing, truncated,
    damaged, or when metadata.yaml disagrees with the storage file (stale metadata).
    """
    return summarise(load_bag(bag))


def summarise(loaded: LoadedBag) -> BagInfo:
    """Summarise a loaded bag (see :func:`bag_info`); raises :class:`BagFormatError` for stale metadata."""
    d, info = loaded.path, loaded.metadata
    files = [res.path for res in loaded.scans]
    meta_topics = {str(t["topic_metadata"]["name"]): t for t in info["topics_with_message_count"]}
    counts: dict[str, int] = {}
    start, end, total = 2**63 - 1, 0, 0
    chunks: list[ChunkStat] = []
    types: dict[str, str] = {}
    for res in loaded.scans:
        f = res.path
        chunks += res.chunks
        for cid, _seq, log, _pub, _data in res.messages:
            ch = res.channels.get(cid)
            if ch is None:
                raise BagCorruptError(f"{f}: message on unknown channel id {cid}")
            counts[ch.topic] = counts.get(ch.topic, 0) + 1
            start, end, total = min(start, log), max(end, log), total + 1
        for ch in res.channels.values():
            types[ch.topic] = res.schemas[ch.schema_id].name if ch.schema_id in res.schemas else ""
    stale = [(name, int(t.get("message_count", -1)), counts.get(name, 0)) for name, t in meta_topics.items()
             if int(t.get("message_count", -1)) != counts.get(name, 0)]
    if stale or int(info.get("message_count", total)) != total:
        detail = ", ".join(f"{n}: {a} listed, {b} stored" for n, a, b in stale[:3])
        raise BagFormatError(f"{d / 'metadata.yaml'}: stale: message counts disagree with the storage "
                             f"file ({detail or 'total differs'}); run `ros2 bag reindex {d}`")
    topics = []
    for name, t in meta_topics.items():
        tm = t["topic_metadata"]
        qos = parse_qos_profiles(tm.get("offered_qos_profiles"), where=f"{d / 'metadata.yaml'}: topic {name}")
        topics.append(TopicInfo(name, str(tm.get("type", types.get(name, ""))), counts.get(name, 0),
                                str(tm.get("serialization_format", "cdr")), tuple(qos),
                                str(tm.get("type_description_hash", ""))))
    comps = sorted({c.compression or "none" for c in chunks})
    return BagInfo(d, tuple(files), int(info["version"]), str(info["storage_identifier"]),
                   plain_files_size(d),
                   start if total else 0, end if total else 0, total, tuple(topics),
                   "/".join(comps) if comps else "none", len(chunks),
                   sum(c.compressed_size for c in chunks), sum(c.uncompressed_size for c in chunks),
                   str(info.get("ros_distro") or ""))


def _fmt_size(n: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:.1f} {unit}" if unit != "B" else f"{int(n)} B"
        n /= 1024
    return f"{n:.1f} GiB"  # pragma: no cover


def _fmt_time(ns: int) -> str:
    t = time.strftime("%b %d %Y %H:%M:%S", time.gmtime(ns // 1_000_000_000))
    return f"{t}.{(ns % 1_000_000_000) // 1_000_000:03d} UTC ({ns / 1e9:.9f})"


def format_info(info: BagInfo) -> str:
    """Human-readable summary in the layout of ``ros2 bag info``."""
    ratio = (f" (ratio {info.uncompressed_bytes / info.compressed_bytes:.2f})"
             if info.compressed_bytes else "")
    lines = [
        f"Files:             {', '.join(p.name for p in info.files)}",
        f"Bag size:          {_fmt_size(info.size)}",
        f"Storage id:        {info.storage} (rosbag2 metadata version {info.version})",
        f"ROS Distro:        {info.ros_distro or 'unknown'}",
        f"Duration:          {info.duration / 1e9:.9f}s",
        f"Start:             {_fmt_time(info.start)}",
        f"End:               {_fmt_time(info.end)}",
        f"Messages:          {info.message_count}",
        f"Chunks:            {info.chunk_count}, compression {info.chunk_compression}, "
        f"{_fmt_size(info.uncompressed_bytes)} of messages in {_fmt_size(info.compressed_bytes)}{ratio}",
    ]
    width = max((len(t.name) for t in info.topics), default=0)
    for i, t in enumerate(info.topics):
        head = "Topic information: " if i == 0 else " " * 19
        lines.append(f"{head}Topic: {t.name:<{width}} | Type: {t.msgtype} | Count: {t.message_count} | "
                     f"Serialization Format: {t.serialization_format}")
    if not info.topics:
        lines.append("Topic information: (none)")
    return "\n".join(lines)
