"""Recorded runs as rosbag2 directories (docs/DESIGN.md section 2), without ROS.

A bag is a directory holding ``metadata.yaml`` (rosbag2 version 9, storage ``mcap``) and one
``<name>_0.mcap`` file: zstd-compressed chunks, one ``ros2msg`` schema per message type (the
``.msg`` text with its dependencies, as rosbag2's MCAP plugin writes it), one channel per topic
with the ``offered_qos_profiles`` and ``topic_type_hash`` metadata rosbag2 writes, and CDR
payloads stored exactly as they came off the wire.

* :class:`BagWriter` writes such a directory. It finishes the open chunk and flushes the file at
  least every ``flush_interval`` seconds of wall time (0.5 s by default), so a writer killed with
  SIGKILL loses at most the messages of the last interval; :func:`reindex` recovers the rest.
  ``metadata.yaml`` is written when the writer is closed.
* :func:`bag_info` / :func:`format_info` summarise a bag (``ros2 bag info``).
* :func:`read_messages` yields the raw messages in receive-time order;
  :func:`deserialize_messages` decodes them with the ``rosbags`` library.
* :func:`reindex` repairs a bag whose writer died (``ros2 bag reindex``): every complete chunk is
  recovered, a valid MCAP and metadata.yaml are rewritten, and the report says what was lost.

Errors are :class:`BagError` subclasses with messages that name the file, the byte offset and
what to do; the command-line tools print them instead of tracebacks.

Bags come from other people, so nothing in one is trusted (docs/RECORDING.md, "Bags from other
people"): every storage path must stay inside the bag directory and no symbolic link in a bag is
followed (:func:`bag_member`, ``O_NOFOLLOW``); every metadata key used is type-checked; files
are written only as fresh exclusively created temp files renamed into place; the indexes of an
MCAP file are checked against its data (``ScanResult.index_problems``: read past with a warning,
rebuilt by :func:`reindex`).
"""

from __future__ import annotations

import importlib.metadata
import json
import logging
import os
import re
import shutil
import stat
import struct
import sys
import tempfile
import time
import zlib
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from arm_description.safefile import UnsafePathError, create_exclusive, write_replace

MCAP_MAGIC = b"\x89MCAP0\r\n"
ROSBAG2_VERSION = 9
STORAGE_ID = "mcap"
DEFAULT_FLUSH_INTERVAL = 0.5  # s of wall time between forced chunk flushes
DEFAULT_CHUNK_SIZE = 1024 * 1024  # bytes (uncompressed), rosbag2's MCAP default is 768 KiB
SEPARATOR = "=" * 80 + "\n"

# MCAP opcodes (https://mcap.dev/spec).
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_ATTACHMENT, OP_ATTACHMENT_INDEX = 0x07, 0x08, 0x09, 0x0A
OP_STATISTICS, OP_METADATA, OP_METADATA_INDEX, OP_SUMMARY_OFFSET, OP_DATA_END = 0x0B, 0x0C, 0x0D, 0x0E, 0x0F
_OP_NAMES = {OP_HEADER: "Header", OP_FOOTER: "Footer", OP_SCHEMA: "Schema", OP_CHANNEL: "Channel",
             OP_MESSAGE: "Message", OP_CHUNK: "Chunk", OP_MESSAGE_INDEX: "MessageIndex",
             OP_CHUNK_INDEX: "ChunkIndex", OP_ATTACHMENT: "Attachment",
             OP_ATTACHMENT_INDEX: "AttachmentIndex", OP_STATISTICS: "Statistics",
             OP_METADATA: "Metadata", OP_METADATA_INDEX: "MetadataIndex",
             OP_SUMMARY_OFFSET: "SummaryOffset", OP_DATA_END: "DataEnd"}
_MAX_RECORD = 1 << 34  # a record longer than 16 GiB means the length field is garbage
_MAX_CHUNK = 1 << 30  # uncompressed chunk bytes armlab decompresses (a crafted header could ask for 16 GiB)
_MAX_METADATA = 64 << 20  # bytes of metadata.yaml read (armlab's are ~10 kB)

INFINITE_SEC, INFINITE_NSEC = 9223372036, 854775807  # RMW_DURATION_INFINITE as rosbag2 writes it


# --------------------------------------------------------------------------------------------
# errors


class BagError(Exception):
    """A bag cannot be read or written; the message says which file and why."""


class BagNotFoundError(BagError):
    """The bag directory or one of its files does not exist."""


class BagFormatError(BagError):
    """metadata.yaml or the storage file is not what a rosbag2 version-9 MCAP bag contains."""


class BagTruncatedError(BagError):
    """The MCAP file ends early (its writer was killed): ``reindex`` can repair it."""


class BagCorruptError(BagError):
    """Bytes inside the MCAP file are damaged (bad length, checksum or compressed data)."""


class BagUnsafePathError(BagFormatError):
    """A path inside a bag leads outside it: absolute, with ``..``, or a symbolic link.

    Bags come from other people; armlab reads, writes, renames and deletes only plain files and
    folders inside the bag directory and never follows a symbolic link found in a bag.
    """


_log = logging.getLogger(__name__)


# --------------------------------------------------------------------------------------------
# QoS profiles in rosbag2's metadata form


_HISTORY = ("system_default", "keep_last", "keep_all", "unknown")
_RELIABILITY = ("system_default", "reliable", "best_effort", "unknown", "best_available")
_DURABILITY = ("system_default", "transient_local", "volatile", "unknown", "best_available")
_LIVELINESS = ("system_default", "automatic", "", "manual_by_topic", "unknown", "best_available")


@dataclass(frozen=True)
class QosProfile:
    """One offered QoS profile as rosbag2 stores it (version 9: policies by name)."""

    history: str = "keep_last"
    depth: int = 10
    reliability: str = "reliable"
    durability: str = "volatile"
    deadline: tuple[int, int] = (0, 0)
    lifespan: tuple[int, int] = (0, 0)
    liveliness: str = "system_default"
    liveliness_lease_duration: tuple[int, int] = (0, 0)
    avoid_ros_namespace_conventions: bool = False

    def as_dict(self) -> dict[str, Any]:
        """Return the mapping rosbag2 writes, in its key order."""
        def t(v: tuple[int, int]) -> dict[str, int]:
            return {"sec": int(v[0]), "nsec": int(v[1])}

        return {"history": self.history, "depth": int(self.depth), "reliability": self.reliability,
                "durability": self.durability, "deadline": t(self.deadline), "lifespan": t(self.lifespan),
                "liveliness": self.liveliness,
                "liveliness_lease_duration": t(self.liveliness_lease_duration),
                "avoid_ros_namespace_conventions": bool(self.avoid_ros_namespace_conventions)}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> QosProfile:
        """Parse a version-8 (integer policies) or version-9 (named policies) mapping."""
        def pol(key: str, names: Sequence[str]) -> str:
            v = d.get(key, "unknown")
            if isinstance(v, bool):
                raise BagFormatError(f"QoS {key}: {v!r} is not a policy")
            if isinstance(v, int):
                return names[v] if 0 <= v < len(names) and names[v] else "unknown"
            return str(v).lower()

        def dur(key: str) -> tuple[int, int]:
            v = d.get(key) or {}
            return int(v.get("sec", 0)), int(v.get("nsec", 0))

        return cls(history=pol("history", _HISTORY), depth=int(d.get("depth", 0)),
                   reliability=pol("reliability", _RELIABILITY), durability=pol("durability", _DURABILITY),
                   deadline=dur("deadline"), lifespan=dur("lifespan"),
                   liveliness=pol("liveliness", _LIVELINESS),
                   liveliness_lease_duration=dur("liveliness_lease_duration"),
                   avoid_ros_namespace_conventions=bool(d.get("avoid_ros_namespace_conventions", False)))


def _yaml_scalar(v: Any) -> str:
    """Format a scalar the way yaml-cpp emits it (plain where safe, double-quoted otherwise)."""
    if v is None:
        return "~"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    s = str(v)
    if s == "":
        return '""'
    special = {"~", "null", "true", "false", "yes", "no", "on", "off", "y", "n"}
    if (re.fullmatch(r"[A-Za-z_/][A-Za-z0-9_/.\-]*", s) and s.lower() not in special):
        return s
    return json.dumps(s)


def _yaml_lines(obj: Any, indent: int) -> list[str]:
    """Block-style YAML lines in yaml-cpp's layout (sequences indented under their key)."""
    pad = " " * indent
    out: list[str] = []
    if isinstance(obj, dict):
        for k, v in obj.items():
            if (isinstance(v, dict) and v) or (isinstance(v, list) and v):
                out.append(f"{pad}{k}:")
                out.extend(_yaml_lines(v, indent + 2))
            elif isinstance(v, (dict, list)):
                out.append(f"{pad}{k}: {'{}' if isinstance(v, dict) else '[]'}")
            else:
                out.append(f"{pad}{k}: {_yaml_scalar(v)}")
    elif isinstance(obj, list):
        for item in obj:
            sub = _yaml_lines(item, indent + 2)
            if isinstance(item, (dict, list)) and item:
                out.append(f"{pad}- {sub[0].lstrip()}")
                out.extend(sub[1:])
            else:
                out.append(f"{pad}- {_yaml_scalar(item)}")
    else:
        out.append(pad + _yaml_scalar(obj))
    return out


def _safe_yaml(text: str) -> Any:
    """``yaml.safe_load`` with libyaml's C parser where PyYAML has it (same safe constructor, ~10x faster)."""
    import yaml

    loader = yaml.CSafeLoader if getattr(yaml, "__with_libyaml__", False) else yaml.SafeLoader
    return yaml.load(text, Loader=loader)


def dump_qos_profiles(profiles: Sequence[QosProfile]) -> str:
    """Return the ``offered_qos_profiles`` channel metadata string (yaml-cpp ``YAML::Dump`` layout)."""
    if not profiles:
        return "[]"
    return "\n".join(_yaml_lines([p.as_dict() for p in profiles], 0))


def parse_qos_profiles(value: Any, *, where: str = "offered_qos_profiles") -> list[QosProfile]:
    """Parse QoS profiles from a YAML string (channel metadata, metadata v<=8) or a list (v9)."""
    import yaml

    if value in (None, "", []):
        return []
    if isinstance(value, str):
        try:
            value = _safe_yaml(value)
        except (yaml.YAMLError, RecursionError) as exc:
            raise BagFormatError(f"{where}: not valid YAML ({exc})") from None
        if value is None:
            return []
    if not isinstance(value, list) or not all(isinstance(x, dict) for x in value):
        raise BagFormatError(f"{where}: expected a list of QoS mappings, got {type(value).__name__}")
    try:
        return [QosProfile.from_dict(x) for x in value]
    except (TypeError, ValueError, AttributeError) as exc:
        raise BagFormatError(f"{where}: malformed QoS profile ({exc})") from None


# --------------------------------------------------------------------------------------------
# message definitions (ros2msg schemas) and type hashes


_PKG_TYPE = re.compile(r"^([a-zA-Z][a-zA-Z0-9_]*)/((?:msg|srv)/)?([a-zA-Z][a-zA-Z0-9_]*)$")
_MSG_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
               "int32", "uint32", "int64", "uint64", "string"}


def _share_dirs() -> list[Path]:
    """Install prefixes' share directories: AMENT_PREFIX_PATH first, then this interpreter's."""
    out: list[Path] = []
    for pre in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if pre:
            out.append(Path(pre) / "share")
    out.append(Path(sys.prefix) / "share")
    return out


def _interface_file(pkg: str, ns: str, name: str, ext: str) -> Path | None:
    for share in _share_dirs():
        cand = share / pkg / ns / f"{name}{ext}"
        if cand.is_file():
            return cand
    return None


def check_interface_type(msgtype: Any) -> None:
    """Raise :class:`BagError` unless ``msgtype`` names a message of an installed ROS interface package.

    A type name read from a bag decides which Python module a player imports; importing
    ``<pkg>.msg`` runs ``<pkg>/__init__.py`` of any installed package. Only ``pkg/msg/Name`` (or
    ``pkg/Name``) with ``pkg`` registered in the ament index as a ``rosidl_interfaces`` package is
    accepted (``share/ament_index/resource_index/rosidl_interfaces/<pkg>`` under
    ``AMENT_PREFIX_PATH`` or this interpreter's prefix).
    """
    if not isinstance(msgtype, str) or not re.fullmatch(r"[a-zA-Z][a-zA-Z0-9_]*(/msg)?/[a-zA-Z][a-zA-Z0-9_]*",
                                                        msgtype):
        raise BagError(f"message type {_short(msgtype)} is not of the form pkg/msg/Name")
    pkg = msgtype.split("/")[0]
    for share in _share_dirs():
        if (share / "ament_index" / "resource_index" / "rosidl_interfaces" / pkg).is_file():
            return
    raise BagError(f"message type {msgtype!r}: {pkg!r} is not an installed ROS interface package "
                   "(not in the ament index); not imported")


def _split_type(msgtype: str) -> tuple[str, str, str]:
    m = _PKG_TYPE.match(msgtype)
    if not m:
        raise BagError(f"message type {msgtype!r} is not of the form pkg/msg/Name")
    return m.group(1), (m.group(2) or "msg/").rstrip("/"), m.group(3)


def _msg_dependencies(text: str, pkg: str) -> list[str]:
    deps: set[str] = set()
    for m in _MSG_FIELD_TYPE.finditer(text):
        typ = m.group(1)
        if typ in _PRIMITIVES:
            continue
        deps.add(typ if "/" in typ else f"{pkg}/{typ}")
    return sorted(deps)


def _full_text_from_msg_files(msgtype: str) -> str | None:
    """rosbag2's concatenation (rosbag2_storage_mcap MessageDefinitionCache::get_full_text)."""
    seen: set[str] = set()

    def load(name: str) -> tuple[str, str]:
        pkg, ns, typ = _split_type(name)
        path = _interface_file(pkg, ns, typ, ".msg")
        if path is None:
            raise FileNotFoundError(name)
        return path.read_text(encoding="utf-8"), pkg

    def rec(name: str, depth: int) -> str:
        if depth <= 0:
            raise RecursionError(name)
        text, pkg = load(name)
        result = text
        for dep in _msg_dependencies(text, pkg):
            if dep not in seen:
                seen.add(dep)
                result += "\n" + SEPARATOR + f"MSG: {dep}\n" + rec(dep, depth - 1)
        return result

    try:
        return rec(msgtype, 50)
    except (FileNotFoundError, RecursionError, BagError):
        return None


def message_definition(msgtype: str) -> tuple[str, str]:
    """Return ``(encoding, text)`` of the schema rosbag2 stores for ``msgtype``.

    The text is built from the installed ``.msg`` files exactly like rosbag2's MCAP plugin does
    (top-level definition, then each dependency after an 80-``=`` line and ``MSG: pkg/Type``).
    Without installed ``.msg`` files it falls back to the definition generated by the rosbags
    type store (same fields, no comments).
    """
    text = _full_text_from_msg_files(msgtype)
    if text is not None:
        return "ros2msg", text
    store = _typestore()
    try:
        text, _ = store.generate_msgdef(msgtype, ros_version=2)
    except Exception as exc:  # rosbags raises its own TypesysError for unknown types
        raise BagError(f"no message definition found for {msgtype!r}: no installed .msg file "
                       f"and unknown to the rosbags type store ({exc})") from None
    return "ros2msg", text


def type_hash(msgtype: str) -> str:
    """Return the RIHS01 type description hash of ``msgtype`` ('' when it cannot be determined)."""
    try:
        pkg, ns, typ = _split_type(msgtype)
    except BagError:
        return ""
    path = _interface_file(pkg, ns, typ, ".json")
    if path is not None:
        try:
            for item in json.loads(path.read_text(encoding="utf-8")).get("type_hashes", []):
                if item.get("type_name") == msgtype:
                    return str(item["hash_string"])
        except (OSError, ValueError, KeyError):
            pass
    try:
        return str(_typestore().hash_rihs01(msgtype))
    except Exception:
        return ""


_TYPESTORE: Any = None


def _typestore() -> Any:
    global _TYPESTORE
    if _TYPESTORE is None:
        from rosbags.typesys import Stores, get_typestore

        _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
    return _TYPESTORE


# --------------------------------------------------------------------------------------------
# the writer


@dataclass
class _Topic:
    name: str
    msgtype: str
    channel_id: int
    qos: list[QosProfile]
    type_hash: str
    serialization_format: str = "cdr"
    count: int = 0


@dataclass(frozen=True)
class TopicInfo:
    """One topic of a bag."""

    name: str
    msgtype: str
    message_count: int
    serialization_format: str = "cdr"
    offered_qos_profiles: tuple[QosProfile, ...] = ()
    type_description_hash: str = ""


def _metadata_dict(*, files: Sequence[str], start: int, duration: int, topics: Sequence[TopicInfo],
                   file_stats: Sequence[tuple[str, int, int, int]], custom_data: Mapping[str, str] | None,
                   ros_distro: str) -> dict[str, Any]:
    total = sum(t.message_count for t in topics)
    return {"rosbag2_bagfile_information": {
        "version": ROSBAG2_VERSION,
        "storage_identifier": STORAGE_ID,
        "duration": {"nanoseconds": int(duration)},
        "starting_time": {"nanoseconds_since_epoch": int(start)},
        "message_count": int(total),
        "topics_with_message_count": [
            {"topic_metadata": {"name": t.name, "type": t.msgtype,
                                "serialization_format": t.serialization_format,
                                "offered_qos_profiles": [q.as_dict() for q in t.offered_qos_profiles],
                                "type_description_hash": t.type_description_hash},
             "message_count": int(t.message_count)} for t in topics],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": list(files),
        "files": [{"path": p, "starting_time": {"nanoseconds_since_epoch": int(s)},
                   "duration": {"nanoseconds": int(d)}, "message_count": int(n)}
                  for p, s, d, n in file_stats],
        "custom_data": dict(custom_data) if custom_data else None,
        "ros_distro": ros_distro,
    }}


def dump_metadata(meta: Mapping[str, Any]) -> str:
    """metadata.yaml text in rosbag2's (yaml-cpp) layout."""
    return "\n".join(_yaml_lines(dict(meta), 0)) + "\n"


def _library_id() -> str:
    try:
        mv = importlib.metadata.version("mcap")
    except importlib.metadata.PackageNotFoundError:  # pragma: no cover
        mv = "?"
    return f"armlab arm_supervisor.bagio (mcap-python {mv})"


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
        return _metadata_dict(files=[self.file_name], start=start, duration=duration, topics=self.topics(),
                              file_stats=[(self.file_name, start, duration, self._count)],
                              custom_data=self.custom_data, ros_distro=self.ros_distro)

    def close(self) -> Path:
        """Finish the MCAP file (summary, footer) and write metadata.yaml; returns the directory."""
        if self._closed:
            return self.path
        meta = self._metadata()
        self._mcap.add_metadata("rosbag2", {"serialized_metadata": "\n".join(
            _yaml_lines(meta["rosbag2_bagfile_information"], 0))})
        self._mcap.finish()  # type: ignore[no-untyped-call]
        self._fh.flush()
        os.fsync(self._fh.fileno())
        self._fh.close()
        self._closed = True
        _write_bag_file(self.path / "metadata.yaml", dump_metadata(meta))
        return self.path

    def _check_open(self) -> None:
        if self._closed:
            raise BagError(f"{self.path}: writer is closed")

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# --------------------------------------------------------------------------------------------
# MCAP scanning (tolerant: reports where a file ends early or is damaged)


@dataclass(frozen=True)
class RawMessage:
    """One recorded message: topic, type, receive (log) and publish time in ns, CDR bytes."""

    topic: str
    msgtype: str
    log_time: int
    publish_time: int
    data: bytes
    sequence: int = 0


@dataclass
class _Schema:
    id: int
    name: str
    encoding: str
    data: bytes


@dataclass
class _Channel:
    id: int
    schema_id: int
    topic: str
    encoding: str
    metadata: dict[str, str]


@dataclass
class ChunkStat:
    """One chunk record of an MCAP file."""

    offset: int
    compression: str
    compressed_size: int
    uncompressed_size: int
    message_count: int
    start: int
    end: int
    error: str = ""


@dataclass
class ScanResult:
    """Everything a linear pass over an MCAP file found."""

    path: Path
    size: int
    schemas: dict[int, _Schema] = field(default_factory=dict)
    channels: dict[int, _Channel] = field(default_factory=dict)
    messages: list[tuple[int, int, int, int, bytes]] = field(default_factory=list)  # cid, seq, log, pub, data
    chunks: list[ChunkStat] = field(default_factory=list)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    data_end: bool = False
    footer: bool = False
    good_bytes: int = 0  # bytes up to the end of the last complete record
    problem: str = ""  # why scanning stopped early ('' when the file is complete)
    truncated: bool = False
    lost_in_corrupt_chunks: int = 0  # messages counted by message indexes of unreadable chunks
    index_problems: list[str] = field(default_factory=list)  # indexes that disagree with intact data
    _index_offsets: dict[int, int] = field(default_factory=dict, repr=False)  # message index offset: channel

    @property
    def complete(self) -> bool:
        """Tell whether the file has its summary and footer, no damaged chunk and correct indexes."""
        return (self.footer and not self.problem and not any(c.error for c in self.chunks)
                and not self.index_problems)


class _Buf:
    __slots__ = ("b", "end", "p")

    def __init__(self, b: memoryview, p: int = 0, end: int | None = None) -> None:
        self.b, self.p, self.end = b, p, len(b) if end is None else end

    def need(self, n: int) -> None:
        if self.p + n > self.end:
            raise ValueError(f"field runs past the end of its record ({n} bytes needed)")

    def u16(self) -> int:
        self.need(2)
        v = struct.unpack_from("<H", self.b, self.p)[0]
        self.p += 2
        return int(v)

    def u32(self) -> int:
        self.need(4)
        v = struct.unpack_from("<I", self.b, self.p)[0]
        self.p += 4
        return int(v)

    def u64(self) -> int:
        self.need(8)
        v = struct.unpack_from("<Q", self.b, self.p)[0]
        self.p += 8
        return int(v)

    def raw(self, n: int) -> bytes:
        self.need(n)
        v = bytes(self.b[self.p:self.p + n])
        self.p += n
        return v

    def string(self) -> str:
        return self.raw(self.u32()).decode("utf-8")

    def map(self) -> dict[str, str]:
        n = self.u32()
        end = self.p + n
        self.need(n)
        out: dict[str, str] = {}
        while self.p < end:
            k = self.string()
            v = self.string()
            out[k] = v
        return out

    def id_map(self) -> dict[int, int]:
        """Read a length-prefixed map<uint16, uint64> (channel id -> offset or count) of an MCAP record."""
        n = self.u32()
        end = self.p + n
        self.need(n)
        out: dict[int, int] = {}
        while self.p < end:
            cid = self.u16()
            out[cid] = self.u64()
        return out


def _decompress(kind: str, data: bytes, size: int) -> bytes:
    if kind == "":
        return data
    if kind == "zstd":
        import zstandard

        return bytes(zstandard.ZstdDecompressor().decompress(data, max_output_size=size))
    if kind == "lz4":
        import lz4.frame

        return bytes(lz4.frame.decompress(data))
    raise ValueError(f"unsupported chunk compression {kind!r}")


def _parse_records(res: ScanResult, body: memoryview, base: int, in_chunk: bool,
                   index: dict[int, list[tuple[int, int]]] | None = None) -> int:
    """Parse schema/channel/message records of ``body``; returns the number of messages.

    With ``index``, each message's ``(log_time, offset in body)`` is appended under its channel
    (what a correct message index of the chunk must list).
    """
    p, n, count = 0, len(body), 0
    while p < n:
        if p + 9 > n:
            raise ValueError(f"record header cut at byte {base + p}")
        op = body[p]
        length = struct.unpack_from("<Q", body, p + 1)[0]
        if p + 9 + length > n:
            raise ValueError(f"{_OP_NAMES.get(op, hex(op))} record at {base + p} runs past its container")
        rb = _Buf(body, p + 9, p + 9 + length)
        if op == OP_SCHEMA:
            sid = rb.u16()
            res.schemas[sid] = _Schema(sid, rb.string(), rb.string(), rb.raw(rb.u32()))
        elif op == OP_CHANNEL:
            cid = rb.u16()
            sid = rb.u16()
            res.channels[cid] = _Channel(cid, sid, rb.string(), rb.string(), rb.map())
        elif op == OP_MESSAGE:
            cid = rb.u16()
            seq = rb.u32()
            log = rb.u64()
            pub = rb.u64()
            res.messages.append((cid, seq, log, pub, bytes(body[rb.p:p + 9 + length])))
            if index is not None:
                index.setdefault(cid, []).append((log, p))
            count += 1
        elif in_chunk:
            raise ValueError(f"unexpected {_OP_NAMES.get(op, hex(op))} record inside a chunk")
        p += 9 + length
    return count


def _read_plain_file(path: Path, max_bytes: int | None = None) -> bytes:
    """Read a regular file without following a symbolic link (``O_NOFOLLOW``, then ``fstat``).

    A link, a FIFO or a device is refused before a byte is read (a FIFO would block, a link may
    point anywhere); so is a file longer than ``max_bytes``.
    """
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0)
                     | getattr(os, "O_CLOEXEC", 0))
    except OSError as exc:
        if os.path.islink(path):
            raise BagUnsafePathError(f"{path}: is a symbolic link; armlab does not follow links inside "
                                     "a bag (replace the link by the file)") from None
        raise BagNotFoundError(f"{path}: cannot read ({exc.strerror})") from None
    with os.fdopen(fd, "rb") as fh:
        st = os.fstat(fh.fileno())
        if not stat.S_ISREG(st.st_mode):
            raise BagFormatError(f"{path}: not a regular file")
        if max_bytes is not None and st.st_size > max_bytes:
            raise BagFormatError(f"{path}: {st.st_size} bytes, more than the {max_bytes} armlab reads")
        try:
            return fh.read()
        except OSError as exc:
            raise BagNotFoundError(f"{path}: cannot read ({exc.strerror})") from None


def _read_chunk(res: ScanResult, body: memoryview, p: int,
                index: dict[int, list[tuple[int, int]]] | None) -> ChunkStat:
    """Parse the Chunk record whose body is ``body`` (at file offset ``p``) into ``res``.

    A chunk that does not decompress, fails its CRC or holds a broken record gets ``error`` set
    and contributes no message. Raises ValueError when the chunk header itself is cut.
    """
    rb = _Buf(body)
    start, stop, usize, crc = rb.u64(), rb.u64(), rb.u64(), rb.u32()
    comp = rb.string()
    csize = rb.u64()
    cdata = rb.raw(csize)
    stat_ = ChunkStat(p, comp, csize, usize, 0, start, stop)
    res.chunks.append(stat_)
    try:
        if usize > _MAX_CHUNK:
            raise ValueError(f"uncompressed size {usize} exceeds armlab's limit of {_MAX_CHUNK} bytes "
                             "per chunk")
        raw = _decompress(comp, cdata, usize)
        if len(raw) != usize:
            raise ValueError(f"decompressed to {len(raw)} bytes, header says {usize}")
        if crc and zlib.crc32(raw) != crc:
            raise ValueError("checksum mismatch")
        n_before = len(res.messages)
        try:
            stat_.message_count = _parse_records(res, memoryview(raw), 0, True, index)
        except ValueError:
            del res.messages[n_before:]
            if index is not None:
                index.clear()
            raise
    except Exception as exc:  # zstd/lz4 raise their own error types
        stat_.error = f"chunk at byte {p}: {exc}"
    return stat_


def _message_index_entries(body: memoryview) -> tuple[int, list[tuple[int, int]]]:
    rb = _Buf(body)
    cid = rb.u16()
    n = rb.u32()
    if n % 16 or n > len(body):
        raise ValueError(f"entries length {n} is not a multiple of 16 within the record")
    entries = [(rb.u64(), rb.u64()) for _ in range(n // 16)]
    return cid, entries


def _check_chunk_indexes(res: ScanResult, found: dict[int, dict[int, list[tuple[int, int]]]],
                         index_records: dict[int, list[tuple[int, list[tuple[int, int]] | None]]]) -> None:
    """Compare each chunk's message index records with the messages the chunk holds."""
    for off, msgs in found.items():
        recs = index_records.get(off, [])
        if not recs:
            continue  # a writer may leave message indexes out (MCAP spec); not a fault
        listed: dict[int, list[tuple[int, int]]] = {}
        for cid, entries in recs:
            if entries is None:
                res.index_problems.append(f"a message index record after the chunk at byte {off} "
                                          "cannot be parsed")
                return
            listed[cid] = sorted(entries)
        for cid in sorted(set(msgs) | set(listed)):
            if sorted(msgs.get(cid, [])) != listed.get(cid, []):
                res.index_problems.append(
                    f"message index of channel {cid} after the chunk at byte {off} lists "
                    f"{len(listed.get(cid, []))} entries that do not match the chunk's "
                    f"{len(msgs.get(cid, []))} messages")
                return


def _read_summary(res: ScanResult, blob: bytes) -> _Summary | None:
    """Parse the footer and the summary section of a complete file (None if there is none).

    A summary whose CRC fails or whose records do not parse is reported in
    ``res.index_problems`` and None is returned.
    """
    n = len(blob)
    foot = n - 8 - 29
    if n < 8 + 29 + 8 or blob[n - 8:] != MCAP_MAGIC or blob[foot] != OP_FOOTER:
        return None
    summary_start, _offset_start, crc = struct.unpack_from("<QQI", blob, foot + 9)
    if summary_start == 0:
        return None
    if not 8 <= summary_start <= foot:
        res.index_problems.append(f"footer: summary start {summary_start} is outside the file")
        return None
    if crc and zlib.crc32(blob[summary_start:foot + 9 + 16]) != crc:
        res.index_problems.append("summary section: CRC mismatch (the summary is damaged)")
        return None
    s = _Summary(summary_start)
    mv = memoryview(blob)
    p = summary_start
    try:
        while p < foot:
            op = blob[p]
            length = struct.unpack_from("<Q", blob, p + 1)[0]
            end = p + 9 + length
            if end > foot:
                raise ValueError(f"record at byte {p} runs past the footer")
            body = mv[p + 9:end]
            rb = _Buf(body)
            if op == OP_CHUNK_INDEX:
                t0, t1, off, clen = rb.u64(), rb.u64(), rb.u64(), rb.u64()
                idx = rb.id_map()
                rb.u64()  # message_index_length
                comp = rb.string()
                s.chunk_indexes.append((off, clen, t0, t1, comp, idx))
            elif op == OP_STATISTICS:
                count = rb.u64()
                rb.u16()
                rb.u32()
                rb.u32()
                rb.u32()
                chunk_count = rb.u32()
                rb.u64()
                rb.u64()
                s.statistics = (count, chunk_count, rb.id_map())
            elif op == OP_METADATA_INDEX:
                s.metadata_offsets.append(rb.u64())
            elif op in (OP_SCHEMA, OP_CHANNEL):
                s.records.append((p, end))
            p = end
    except (ValueError, struct.error) as exc:
        res.index_problems.append(f"summary section: {exc}")
        return None
    return s


@dataclass
class _Summary:
    start: int
    chunk_indexes: list[tuple[int, int, int, int, str, dict[int, int]]] = field(default_factory=list)
    statistics: tuple[int, int, dict[int, int]] | None = None
    metadata_offsets: list[int] = field(default_factory=list)
    records: list[tuple[int, int]] = field(default_factory=list)  # schema/channel records (start, end)


def _check_summary(res: ScanResult, s: _Summary, index_offsets: dict[int, int]) -> None:
    """Compare the summary's chunk indexes and statistics with what the scan found."""
    chunks = {c.offset: c for c in res.chunks}
    listed = {ci[0] for ci in s.chunk_indexes}
    if s.chunk_indexes and listed != set(chunks):
        res.index_problems.append(f"chunk index lists {len(listed)} chunks, the file holds {len(chunks)} "
                                  f"({len(listed - set(chunks))} listed offsets are not chunks)")
        return
    for off, _clen, t0, t1, comp, idx in s.chunk_indexes:
        c = chunks[off]
        if (c.compression, c.start, c.end) != (comp, t0, t1):
            res.index_problems.append(f"chunk index of the chunk at byte {off} disagrees with the chunk")
            return
        for cid, ioff in idx.items():
            if index_offsets.get(ioff) != cid:
                res.index_problems.append(f"chunk index of the chunk at byte {off}: message index of "
                                          f"channel {cid} is not at byte {ioff}")
                return
    if s.statistics is not None and not any(c.error for c in res.chunks):
        count, chunk_count, per = s.statistics
        have: dict[int, int] = {}
        for cid, *_ in res.messages:
            have[cid] = have.get(cid, 0) + 1
        if count != len(res.messages) or chunk_count != len(res.chunks) or (
                per and {k: v for k, v in per.items() if v} != have):
            res.index_problems.append(f"statistics list {count} messages in {chunk_count} chunks, the file "
                                      f"holds {len(res.messages)} in {len(res.chunks)}")


def _scan_by_chunk_index(path: Path, blob: bytes, s: _Summary) -> ScanResult | None:
    """Read a complete file through its summary (schemas, channels, chunk indexes, metadata).

    The way back when the linear scan lost its way (a damaged record between chunks); returns
    None unless every indexed chunk header is where the index says and the message count agrees
    with the statistics (so nothing was lost or invented by skipping the damaged bytes).
    """
    if not s.chunk_indexes or s.statistics is None:
        return None
    res = ScanResult(path, len(blob))
    mv = memoryview(blob)
    try:
        for a, b in s.records:
            _parse_records(res, mv[a:b], a, False)
        for off, *_ in sorted(s.chunk_indexes):
            if blob[off] != OP_CHUNK:
                return None
            length = struct.unpack_from("<Q", blob, off + 1)[0]
            if off + 9 + length > s.start:
                return None
            _read_chunk(res, mv[off + 9:off + 9 + length], off, None)
        for off in s.metadata_offsets:
            if blob[off] == OP_METADATA:
                length = struct.unpack_from("<Q", blob, off + 1)[0]
                rb = _Buf(mv, off + 9, off + 9 + length)
                name = rb.string()
                res.metadata[name] = rb.map()
    except (ValueError, IndexError, struct.error, UnicodeDecodeError):
        return None
    if any(c.error for c in res.chunks) or s.statistics[0] != len(res.messages):
        return None
    res.data_end = res.footer = True
    res.good_bytes = len(blob)
    return res


def scan_mcap(path: str | os.PathLike[str]) -> ScanResult:
    """Read an MCAP file record by record, tolerating a missing tail and damaged chunks.

    The data are read by a linear pass (the indexes are not needed to find them). The indexes are
    checked against the data: each chunk's message index records, the summary's chunk indexes
    and statistics, the summary CRC; disagreements go to ``index_problems`` (the data are intact,
    ``reindex`` rebuilds the indexes). When the linear pass hits damaged bytes between chunks
    (e.g. a message index record with a garbage length) and the file has an intact summary, the
    chunks are read through the summary's chunk index instead, provided the statistics' message
    count then agrees; that is reported in ``index_problems`` too.
    """
    path = Path(path)
    blob = _read_plain_file(path)
    res = ScanResult(path, len(blob))
    if len(blob) == 0:
        raise BagTruncatedError(f"{path}: file is empty (the recorder died before writing anything)")
    if blob[:8] != MCAP_MAGIC[:min(8, len(blob))]:
        # the bytes are not quoted: a file that is not an MCAP file may be anything
        raise BagFormatError(f"{path}: not an MCAP file (it does not start with the MCAP magic)")
    if len(blob) < 8:
        raise BagTruncatedError(f"{path}: file ends inside the MCAP magic ({len(blob)} bytes)")
    _linear_scan(res, blob)
    summary = _read_summary(res, blob) if res.footer or res.problem else None
    if res.footer and summary is not None:
        _check_summary(res, summary, res._index_offsets)
    if summary is not None and (res.problem or res.index_problems):
        alt = _scan_by_chunk_index(path, blob, summary)
        if alt is not None and (res.problem or len(alt.messages) != len(res.messages)
                                or any(c.error for c in res.chunks)):
            why = res.problem or (res.index_problems[0] if res.index_problems else "")
            alt.index_problems = [f"the linear scan found {why}; the data were read through the summary's "
                                  "chunk index instead (all chunks intact, message count as in the "
                                  "statistics)"]
            return alt
    return res


def _linear_scan(res: ScanResult, blob: bytes) -> None:
    mv = memoryview(blob)
    p, n = 8, len(blob)
    res.good_bytes = 8
    pending_chunk: ChunkStat | None = None
    found: dict[int, dict[int, list[tuple[int, int]]]] = {}
    index_records: dict[int, list[tuple[int, list[tuple[int, int]] | None]]] = {}
    while p < n:
        if p + 9 > n:
            res.truncated, res.problem = True, f"file ends inside a record header at byte {p}"
            break
        op = blob[p]
        length = struct.unpack_from("<Q", blob, p + 1)[0]
        if op not in _OP_NAMES or length > _MAX_RECORD:
            res.problem = (f"damaged data at byte {p}: opcode 0x{op:02x}, length {length} is not a valid "
                           "MCAP record (the rest of the file cannot be parsed)")
            break
        end = p + 9 + length
        if end > n:
            res.truncated = True
            res.problem = (f"file ends inside a {_OP_NAMES[op]} record at byte {p} "
                           f"({n - p} of {9 + length} bytes present)")
            break
        body = mv[p + 9:end]
        try:
            if op == OP_CHUNK:
                idx: dict[int, list[tuple[int, int]]] = {}
                pending_chunk = _read_chunk(res, body, p, idx)
                if not pending_chunk.error:
                    found[p] = idx
            elif op == OP_MESSAGE_INDEX:
                if pending_chunk is not None and pending_chunk.error:
                    rb = _Buf(body)
                    rb.u16()
                    lost = rb.u32() // 16
                    pending_chunk.message_count += lost
                    res.lost_in_corrupt_chunks += lost
                elif pending_chunk is not None:
                    try:
                        cid, entries = _message_index_entries(body)
                        res._index_offsets[p] = cid
                        index_records.setdefault(pending_chunk.offset, []).append((cid, entries))
                    except ValueError:
                        index_records.setdefault(pending_chunk.offset, []).append((-1, None))
            elif op in (OP_SCHEMA, OP_CHANNEL, OP_MESSAGE) and res.data_end:
                # the summary repeats schemas and channels: it may add, never replace, what the
                # data section defined (a damaged summary must not override intact records)
                extra = ScanResult(res.path, 0)
                _parse_records(extra, mv[p:end], p, False)
                for sid, sch in extra.schemas.items():
                    res.schemas.setdefault(sid, sch)
                for cid, ch in extra.channels.items():
                    res.channels.setdefault(cid, ch)
            elif op in (OP_SCHEMA, OP_CHANNEL, OP_MESSAGE):
                pending_chunk = None
                _parse_records(res, mv[p:end], p, False)
            elif op == OP_METADATA:
                rb = _Buf(body)
                name = rb.string()
                res.metadata[name] = rb.map()
            elif op == OP_DATA_END:
                res.data_end = True
            elif op == OP_FOOTER:
                if end == n - 8 and blob[n - 8:] == MCAP_MAGIC:
                    res.footer = True
                    res.good_bytes = n
                    break
                res.problem = f"footer at byte {p} is not followed by the closing magic"
                break
            elif op == OP_HEADER and p != 8:
                res.problem = f"second MCAP header at byte {p}"
                break
        except (ValueError, UnicodeDecodeError) as exc:
            res.problem = f"damaged {_OP_NAMES[op]} record at byte {p}: {exc}"
            break
        p = end
        res.good_bytes = p
    _check_chunk_indexes(res, found, index_records)
    if not res.problem and not res.footer:
        res.truncated = True
        res.problem = "file ends without its summary and footer"


# --------------------------------------------------------------------------------------------
# reading and inspecting bags


def resolve_bag(path: str | os.PathLike[str]) -> Path:
    """Return the bag directory of ``path`` (a bag directory, or a file inside one)."""
    p = Path(path)
    if not p.exists():
        raise BagNotFoundError(f"{p}: no such bag directory")
    if p.is_file():
        p = p.parent
    return p


def _short(v: Any) -> str:
    """``repr`` of a metadata value, cut to 60 characters (a crafted value may be huge)."""
    r = repr(v)
    return r if len(r) <= 60 else r[:57] + "..."


def _type_name(v: Any) -> str:
    names = {"str": "a string", "int": "an integer", "bool": "a boolean", "list": "a list",
             "dict": "a mapping", "NoneType": "empty", "float": "a number"}
    return names.get(type(v).__name__, type(v).__name__)


def bag_member(d: Path, rel: Any, *, where: str = "relative_file_paths") -> Path:
    """Return ``d / rel`` after checking it stays inside the bag directory ``d``.

    A bag's own list of its files is not trusted: ``rel`` must be a relative path without ``..``
    that resolves (``os.path.realpath``) inside ``d``, and the file must be a regular file that is
    not a symbolic link (links in a bag are refused outright, also when they point inside).
    Raises :class:`BagUnsafePathError`, :class:`BagFormatError` or :class:`BagNotFoundError`;
    nothing outside ``d`` is opened to find out.
    """
    mpath = d / "metadata.yaml"
    if not isinstance(rel, str) or not rel or "\x00" in rel:
        raise BagFormatError(f"{mpath}: {where}: {_short(rel)} is not a file name")
    if os.path.isabs(rel):
        raise BagUnsafePathError(f"{mpath}: {where}: {_short(rel)} is an absolute path; a bag's files "
                                 "must be inside its directory (refused, nothing read)")
    if ".." in Path(rel).parts:
        raise BagUnsafePathError(f"{mpath}: {where}: {_short(rel)} climbs out of the bag with '..' "
                                 "(refused, nothing read)")
    p = d / rel
    real_d = os.path.realpath(d)
    real_p = os.path.realpath(p)
    if os.path.commonpath([real_d, real_p]) != real_d:
        raise BagUnsafePathError(f"{mpath}: {where}: {_short(rel)} leads outside the bag through a "
                                 "symbolic link (refused, nothing read)")
    try:
        st = os.lstat(p)
    except FileNotFoundError:
        raise BagNotFoundError(f"{p}: listed in metadata.yaml but missing") from None
    except OSError as exc:
        raise BagNotFoundError(f"{p}: cannot read ({exc.strerror})") from None
    if stat.S_ISLNK(st.st_mode):
        raise BagUnsafePathError(f"{p}: is a symbolic link; armlab does not follow links inside a bag "
                                 "(replace the link by the file)")
    if not stat.S_ISREG(st.st_mode):
        raise BagFormatError(f"{p}: listed in metadata.yaml but not a regular file")
    return p


def _check_key(mpath: Path, where: str, v: Any, types: tuple[type, ...], *, optional: bool = False) -> None:
    if optional and v is None:
        return
    if (isinstance(v, bool) and bool not in types) or not isinstance(v, types):
        want = " or ".join(_type_name(t()) for t in types)
        raise BagFormatError(f"{mpath}: {where}: expected {want}, got {_type_name(v)} {_short(v)}")


def _check_count(mpath: Path, where: str, v: Any) -> None:
    _check_key(mpath, where, v, (int,))
    if v < 0:
        raise BagFormatError(f"{mpath}: {where}: {v} is negative")


def _check_metadata(d: Path, info: dict[str, Any]) -> None:
    """Check the keys of ``rosbag2_bagfile_information`` that armlab uses (types and ranges)."""
    mpath = d / "metadata.yaml"
    for key in ("version", "storage_identifier", "relative_file_paths", "topics_with_message_count"):
        if key not in info:
            raise BagFormatError(f"{mpath}: key '{key}' missing")
    v = info["version"]
    if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= ROSBAG2_VERSION:
        raise BagFormatError(f"{mpath}: version {_short(v)} unsupported (1..{ROSBAG2_VERSION})")
    if info["storage_identifier"] != STORAGE_ID:
        raise BagFormatError(f"{mpath}: storage_identifier {_short(info['storage_identifier'])}: only "
                             "'mcap' bags are supported here")
    if info.get("compression_mode") not in (None, "", "none", "NONE"):
        raise BagFormatError(f"{mpath}: compression_mode {_short(info['compression_mode'])} (file/message "
                             "compression) is not supported; chunk compression inside MCAP is")
    files = info["relative_file_paths"]
    if not isinstance(files, list) or not files:
        raise BagFormatError(f"{mpath}: relative_file_paths must be a non-empty list, got "
                             f"{_type_name(files)} {_short(files)}")
    for i, f in enumerate(files):
        bag_member(d, f, where=f"relative_file_paths[{i}]")
    if "message_count" in info:
        _check_count(mpath, "message_count", info["message_count"])
    _check_key(mpath, "ros_distro", info.get("ros_distro"), (str,), optional=True)
    for key, sub in (("duration", "nanoseconds"), ("starting_time", "nanoseconds_since_epoch")):
        if info.get(key) is not None:
            _check_key(mpath, key, info[key], (dict,))
            if sub in info[key]:
                _check_key(mpath, f"{key}.{sub}", info[key][sub], (int,))
    topics = info["topics_with_message_count"]
    _check_key(mpath, "topics_with_message_count", topics, (list,))
    seen: set[str] = set()
    for i, t in enumerate(topics):
        where = f"topics_with_message_count[{i}]"
        _check_key(mpath, where, t, (dict,))
        if "topic_metadata" not in t:
            raise BagFormatError(f"{mpath}: {where}: key 'topic_metadata' missing")
        tm = t["topic_metadata"]
        _check_key(mpath, f"{where}.topic_metadata", tm, (dict,))
        for key in ("name", "type"):
            if key not in tm:
                raise BagFormatError(f"{mpath}: {where}.topic_metadata: key '{key}' missing")
            _check_key(mpath, f"{where}.topic_metadata.{key}", tm[key], (str,))
        for key in ("serialization_format", "type_description_hash"):
            _check_key(mpath, f"{where}.topic_metadata.{key}", tm.get(key), (str,), optional=True)
        if "message_count" not in t:
            raise BagFormatError(f"{mpath}: {where}: key 'message_count' missing")
        _check_count(mpath, f"{where}.message_count", t["message_count"])
        if tm["name"] in seen:
            raise BagFormatError(f"{mpath}: {where}: topic {_short(tm['name'])} is listed twice")
        seen.add(tm["name"])
        parse_qos_profiles(tm.get("offered_qos_profiles"),
                           where=f"{mpath}: {where}.topic_metadata.offered_qos_profiles")


def load_metadata(bag: str | os.PathLike[str]) -> dict[str, Any]:
    """Parse and check ``metadata.yaml`` of a bag; returns ``rosbag2_bagfile_information``.

    Every key armlab uses is checked for its type (a clear :class:`BagFormatError` naming the
    key otherwise) and every storage path must stay inside the bag (:func:`bag_member`).
    A ``metadata.yaml`` that is a symbolic link is refused (:class:`BagUnsafePathError`).
    """
    import yaml

    d = resolve_bag(bag)
    mpath = d / "metadata.yaml"
    if not os.path.lexists(mpath):
        raise BagNotFoundError(f"{mpath}: missing (the recording was not finalised; "
                               f"run `ros2 bag reindex {d}` to repair it)")
    raw = _read_plain_file(mpath, _MAX_METADATA)
    try:
        doc = _safe_yaml(raw.decode("utf-8"))
    except (UnicodeDecodeError, yaml.YAMLError, RecursionError) as exc:
        raise BagFormatError(f"{mpath}: not valid YAML ({exc})") from None
    info = doc.get("rosbag2_bagfile_information") if isinstance(doc, dict) else None
    if not isinstance(info, dict):
        raise BagFormatError(f"{mpath}: key 'rosbag2_bagfile_information' missing")
    _check_metadata(d, info)
    return info


def _storage_files(d: Path, info: Mapping[str, Any]) -> list[Path]:
    return [bag_member(d, f, where=f"relative_file_paths[{i}]")
            for i, f in enumerate(info["relative_file_paths"])]


def _checked_scan(path: Path, bag: Path) -> ScanResult:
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
    d = resolve_bag(bag)
    info = load_metadata(d)
    files = _storage_files(d, info)
    meta_topics = {str(t["topic_metadata"]["name"]): t for t in info["topics_with_message_count"]}
    counts: dict[str, int] = {}
    start, end, total = 2**63 - 1, 0, 0
    chunks: list[ChunkStat] = []
    types: dict[str, str] = {}
    for f in files:
        res = _checked_scan(f, d)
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
                   _plain_files_size(d),
                   start if total else 0, end if total else 0, total, tuple(topics),
                   "/".join(comps) if comps else "none", len(chunks),
                   sum(c.compressed_size for c in chunks), sum(c.uncompressed_size for c in chunks),
                   str(info.get("ros_distro") or ""))


def _plain_files_size(d: Path) -> int:
    """Bytes of the regular files directly in ``d`` (symbolic links are not followed)."""
    total = 0
    with os.scandir(d) as it:
        for e in it:
            if e.is_file(follow_symlinks=False):
                total += e.stat(follow_symlinks=False).st_size
    return total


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


def _scan_bag(bag: str | os.PathLike[str], topics: Iterable[str] | None
              ) -> tuple[Path, list[ScanResult], list[RawMessage]]:
    """Check and scan every storage file once: (bag dir, scans, raw messages in log-time order)."""
    d = resolve_bag(bag)
    info = load_metadata(d)
    want = set(topics) if topics is not None else None
    scans: list[ScanResult] = []
    msgs: list[RawMessage] = []
    for f in _storage_files(d, info):
        res = _checked_scan(f, d)
        scans.append(res)
        for cid, seq, log, pub, data in res.messages:
            ch = res.channels.get(cid)
            if ch is None:
                raise BagCorruptError(f"{f}: message on unknown channel id {cid}")
            if want is not None and ch.topic not in want:
                continue
            name = res.schemas[ch.schema_id].name if ch.schema_id in res.schemas else ""
            msgs.append(RawMessage(ch.topic, name, log, pub, data, seq))
    msgs.sort(key=lambda m: m.log_time)
    return d, scans, msgs


def read_messages(bag: str | os.PathLike[str], topics: Iterable[str] | None = None) -> Iterator[RawMessage]:
    """Yield the bag's raw messages in receive-time (log time) order, optionally only ``topics``."""
    yield from _scan_bag(bag, topics)[2]


def bag_topics(bag: str | os.PathLike[str]) -> list[TopicInfo]:
    """Topics listed in metadata.yaml (name, type, count, QoS, hash)."""
    d = resolve_bag(bag)
    info = load_metadata(d)
    out = []
    for t in info["topics_with_message_count"]:
        tm = t["topic_metadata"]
        out.append(TopicInfo(str(tm["name"]), str(tm["type"]), int(t.get("message_count", 0)),
                             str(tm.get("serialization_format", "cdr")),
                             tuple(parse_qos_profiles(tm.get("offered_qos_profiles"))),
                             str(tm.get("type_description_hash", ""))))
    return out


def deserialize_messages(bag: str | os.PathLike[str],
                         topics: Iterable[str] | None = None) -> Iterator[tuple[RawMessage, Any]]:
    """Yield ``(raw, message)`` pairs, the message decoded by ``rosbags`` from the bag's schemas."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    d, scans, msgs = _scan_bag(bag, topics)
    for res in scans:
        for s in res.schemas.values():
            if s.encoding == "ros2msg" and s.data:
                try:
                    store.register(get_types_from_msg(s.data.decode("utf-8"), s.name))
                except Exception as exc:
                    raise BagFormatError(f"{res.path}: schema {s.name!r} cannot be parsed ({exc})") from None
    for raw in msgs:
        try:
            yield raw, store.deserialize_cdr(raw.data, raw.msgtype)
        except Exception as exc:
            raise BagCorruptError(f"{d}: message on {raw.topic} at t={raw.log_time} does not "
                                  f"deserialise as {raw.msgtype} ({exc})") from None


# --------------------------------------------------------------------------------------------
# repair


@dataclass(frozen=True)
class ReindexReport:
    """What :func:`reindex` found and did."""

    path: Path
    repaired: bool  # the storage file was rewritten
    messages: int  # messages in the repaired bag
    topics: tuple[TopicInfo, ...]
    start: int
    end: int
    lost_chunks: int  # damaged chunks dropped
    lost_messages_known: int  # messages of dropped chunks (from their message indexes)
    lost_bytes: int  # bytes after the last complete record (the partial tail)
    problem: str  # what was wrong ('' if nothing)
    backup: Path | None  # where the original storage file was kept

    def summary(self) -> str:
        """One paragraph for the terminal."""
        if not self.repaired:
            head = f"{self.path}: storage file is complete; metadata.yaml regenerated"
        else:
            head = f"{self.path}: repaired ({self.problem})"
        lines = [head,
                 f"  recovered {self.messages} messages on {len(self.topics)} topics, "
                 f"{(self.end - self.start) / 1e9 if self.messages else 0.0:.3f} s of recording"]
        for t in self.topics:
            lines.append(f"    {t.name}: {t.message_count}")
        if self.repaired and not (self.lost_bytes or self.lost_chunks or self.lost_messages_known):
            lines.append("  lost: nothing (every message of the original is in the rewritten file)")
        elif self.repaired:
            lines.append(f"  lost: {self.lost_bytes} bytes of unfinished tail (messages after the last "
                         f"flushed chunk), {self.lost_chunks} damaged chunks"
                         + (f" holding {self.lost_messages_known} messages" if self.lost_chunks else ""))
        if self.backup is not None:
            lines.append(f"  original kept as {self.backup.name}")
        return "\n".join(lines)


def _find_storage(d: Path) -> Path:
    """Return the storage file to repair: the one metadata.yaml lists, else the single ``*.mcap``.

    A listed path that leads outside the bag, or a symbolic link among the candidates, is an
    error (:class:`BagUnsafePathError`), not a reason to look elsewhere.
    """
    if os.path.lexists(d / "metadata.yaml"):
        try:
            info = load_metadata(d)
            files = _storage_files(d, info)
            if len(files) == 1:
                return files[0]
        except BagUnsafePathError:
            raise
        except BagError:
            pass
    cands = []
    for p in sorted(d.glob("*.mcap")):
        st = os.lstat(p)
        if stat.S_ISLNK(st.st_mode):
            raise BagUnsafePathError(f"{p}: is a symbolic link; armlab does not follow links inside a bag "
                                     "(replace the link by the file)")
        if stat.S_ISREG(st.st_mode):
            cands.append(p)
    if not cands:
        raise BagNotFoundError(f"{d}: no .mcap file to reindex")
    if len(cands) > 1:
        named = d / f"{d.name}_0.mcap"
        if named in cands:
            return named
        raise BagFormatError(f"{d}: several .mcap files ({', '.join(p.name for p in cands)}); "
                             "split bags are not supported by this reindex")
    return cands[0]


def _keep_original(storage: Path) -> Path:
    """Keep ``storage`` as ``<name>.orig`` (``.orig1``, ...) under a name that did not exist.

    A hard link is made (``os.link`` fails on any existing entry, a symbolic link included, and
    never follows one), so the original stays in place until the repaired file replaces it.
    Where hard links are not supported the file is copied into an exclusively created file.
    """
    n = 0
    while True:
        backup = storage.with_name(storage.name + (".orig" if n == 0 else f".orig{n}"))
        n += 1
        if os.path.lexists(backup):
            continue
        try:
            os.link(storage, backup, follow_symlinks=False)
            return backup
        except FileExistsError:
            continue
        except OSError:
            break
    fd, tmp = create_exclusive(storage.parent, f".{storage.name}.orig.")
    with os.fdopen(fd, "wb") as fh:
        fh.write(_read_plain_file(storage))
    while True:
        backup = storage.with_name(storage.name + (".orig" if n == 0 else f".orig{n}"))
        n += 1
        if not os.path.lexists(backup):
            os.replace(tmp, backup)
            return backup


def reindex(bag: str | os.PathLike[str], *, keep_backup: bool = True) -> ReindexReport:
    """Repair a bag directory (``ros2 bag reindex``).

    A complete storage file only gets a fresh metadata.yaml. A truncated one (writer killed:
    no summary, no footer, the last chunk cut), one with damaged chunks, or one whose indexes
    (message indexes, chunk indexes, statistics) disagree with its data is rewritten from every
    complete record, keeping schemas, channels with their QoS metadata, and each message's
    bytes and timestamps; the damaged original is kept as ``<file>.orig`` unless ``keep_backup``
    is False. Raises :class:`BagError` when nothing at all can be recovered.

    Nothing outside the bag directory is read or written: the storage path must pass
    :func:`bag_member`, the work folder is a fresh ``tempfile.mkdtemp`` inside the bag, and
    metadata.yaml is written to an exclusively created temp file renamed over it.
    """
    d = resolve_bag(bag)
    if not d.is_dir():
        raise BagNotFoundError(f"{d}: not a directory")
    storage = _find_storage(d)
    rel = storage.relative_to(d).as_posix()
    meta_path = d / "metadata.yaml"
    if os.path.islink(meta_path):
        raise BagUnsafePathError(f"{meta_path}: is a symbolic link; armlab does not follow or replace "
                                 "links inside a bag (remove it; reindex writes a new metadata.yaml)")
    res = scan_mcap(storage)
    damaged = [c for c in res.chunks if c.error]
    if res.problem == "" and res.footer and not damaged and not res.index_problems:
        topics, start, end = _topics_of(res)
        _write_metadata_for(d, rel, res, topics, start, end)
        return ReindexReport(d, False, len(res.messages), tuple(topics), start, end, 0, 0, 0, "", None)
    if not res.channels and not res.messages:
        raise BagCorruptError(f"{storage}: nothing recoverable ({res.problem or 'damaged chunks'}): "
                              "no complete channel or message record")
    problems = []
    if res.problem:
        problems.append(res.problem)
    if damaged:
        problems.append(f"{len(damaged)} damaged chunks")
    if res.index_problems:
        more = len(res.index_problems) - 1
        problems.append(f"indexes rebuilt: {res.index_problems[0]}" + (f" (and {more} more)" if more else ""))
    problem = "; ".join(problems)
    tmpdir = Path(tempfile.mkdtemp(prefix=f".{d.name}.reindex-", dir=storage.parent))
    try:
        w = BagWriter(tmpdir / "bag")
        for ch in sorted(res.channels.values(), key=lambda c: c.id):
            sch = res.schemas.get(ch.schema_id)
            if sch is None:
                continue
            w.add_topic(ch.topic, sch.name, offered_qos_profiles=parse_qos_profiles(
                ch.metadata.get("offered_qos_profiles", ""), where=f"{storage}: channel {ch.topic}"),
                type_description_hash=ch.metadata.get("topic_type_hash", ""),
                msgdef=(sch.encoding, sch.data.decode("utf-8", errors="replace")),
                serialization_format=ch.encoding)
        skipped = 0
        for cid, seq, log, pub, data in res.messages:
            mch = res.channels.get(cid)
            if mch is None or not w.has_topic(mch.topic):
                skipped += 1
                continue
            w.write(mch.topic, log, data, pub, seq)
        w.close()
        backup = _keep_original(storage) if keep_backup else None
        os.replace(tmpdir / "bag" / w.file_name, storage)
    finally:
        shutil.rmtree(tmpdir, ignore_errors=True)
    res2 = scan_mcap(storage)
    topics, start, end = _topics_of(res2)
    _write_metadata_for(d, rel, res2, topics, start, end)
    lost_known = res.lost_in_corrupt_chunks + skipped
    return ReindexReport(d, True, len(res2.messages), tuple(topics), start, end, len(damaged), lost_known,
                         res.size - res.good_bytes, problem, backup)


def _topics_of(res: ScanResult) -> tuple[list[TopicInfo], int, int]:
    counts: dict[int, int] = {}
    start, end = 2**63 - 1, 0
    for cid, _s, log, _p, _d in res.messages:
        counts[cid] = counts.get(cid, 0) + 1
        start, end = min(start, log), max(end, log)
    topics = []
    for ch in sorted(res.channels.values(), key=lambda c: c.id):
        sch = res.schemas.get(ch.schema_id)
        topics.append(TopicInfo(ch.topic, sch.name if sch else "", counts.get(ch.id, 0), ch.encoding,
                                tuple(parse_qos_profiles(ch.metadata.get("offered_qos_profiles", ""))),
                                ch.metadata.get("topic_type_hash", "")))
    if not res.messages:
        start = end = 0
    return topics, start, end


def _write_metadata_for(d: Path, fname: str, res: ScanResult, topics: Sequence[TopicInfo],
                        start: int, end: int) -> None:
    custom: dict[str, str] | None = None
    distro = os.environ.get("ROS_DISTRO", "jazzy")
    old = res.metadata.get("rosbag2", {}).get("serialized_metadata")
    if old:
        import yaml

        try:
            prev = _safe_yaml(old)
            if isinstance(prev, dict):
                cd = prev.get("custom_data")
                if isinstance(cd, dict) and cd:  # anything else is dropped, not trusted
                    custom = {str(k): str(v) for k, v in cd.items()}
                if isinstance(prev.get("ros_distro"), str) and prev["ros_distro"]:
                    distro = prev["ros_distro"]
        except (yaml.YAMLError, RecursionError):
            pass
    meta = _metadata_dict(files=[fname], start=start, duration=end - start, topics=topics,
                          file_stats=[(fname, start, end - start, len(res.messages))], custom_data=custom,
                          ros_distro=distro)
    _write_bag_file(d / "metadata.yaml", dump_metadata(meta))


def _write_bag_file(path: Path, text: str) -> None:
    """Write a file of a bag through an exclusively created temp file renamed over it.

    The temp file gets a fresh random name (``O_CREAT | O_EXCL | O_NOFOLLOW``), so an entry
    planted under the old fixed name ``metadata.yaml.tmp`` (or any other) is never opened, and
    the rename replaces a symbolic link ``metadata.yaml`` instead of writing through it.
    """
    try:
        write_replace(path, text, refuse_symlink=True, what="bag file")
    except UnsafePathError as exc:
        raise BagUnsafePathError(str(exc)) from None


__all__ = [
    "BagCorruptError", "BagError", "BagFormatError", "BagInfo", "BagNotFoundError", "BagTruncatedError",
    "BagUnsafePathError", "BagWriter", "QosProfile", "RawMessage", "ReindexReport", "ScanResult",
    "TopicInfo", "bag_info", "bag_member", "bag_topics", "check_interface_type", "deserialize_messages",
    "dump_metadata", "dump_qos_profiles", "format_info", "load_metadata", "message_definition",
    "parse_qos_profiles", "read_messages", "reindex", "scan_mcap", "type_hash",
]
