"""``metadata.yaml`` of a rosbag2 bag (version 9, storage ``mcap``): written, and read with every key checked.

A bag's metadata is not trusted: every key armlab uses is type-checked and every storage path must
stay inside the bag (:func:`arm_supervisor.bag.files.bag_member`).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from arm_description.yamlload import safe_yaml

from .errors import BagFormatError, BagNotFoundError, short_repr
from .files import bag_member, read_plain_file, resolve_bag
from .qos import QosProfile, parse_qos_profiles
from .yamlfmt import yaml_lines

ROSBAG2_VERSION = 9
STORAGE_ID = "mcap"
_MAX_METADATA = 64 << 20  # bytes of metadata.yaml read (armlab's are ~10 kB)


@dataclass(frozen=True)
class TopicInfo:
    """One topic of a bag."""

    name: str
    msgtype: str
    message_count: int
    serialization_format: str = "cdr"
    offered_qos_profiles: tuple[QosProfile, ...] = ()
    type_description_hash: str = ""


def metadata_dict(*, files: Sequence[str], start: int, duration: int, topics: Sequence[TopicInfo],
                  file_stats: Sequence[tuple[str, int, int, int]], custom_data: Mapping[str, str] | None,
                  ros_distro: str) -> dict[str, Any]:
    """Return the ``metadata.yaml`` mapping rosbag2 version 9 writes, in its key order."""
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
    return "\n".join(yaml_lines(dict(meta), 0)) + "\n"


def _type_name(v: Any) -> str:
    names = {"str": "a string", "int": "an integer", "bool": "a boolean", "list": "a list",
             "dict": "a mapping", "NoneType": "empty", "float": "a number"}
    return names.get(type(v).__name__, type(v).__name__)


def _check_key(mpath: Path, where: str, v: Any, types: tuple[type, ...], *, optional: bool = False) -> None:
    if optional and v is None:
        return
    if (isinstance(v, bool) and bool not in types) or not isinstance(v, types):
        want = " or ".join(_type_name(t()) for t in types)
        raise BagFormatError(f"{mpath}: {where}: expected {want}, got {_type_name(v)} {short_repr(v)}")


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
        raise BagFormatError(f"{mpath}: version {short_repr(v)} unsupported (1..{ROSBAG2_VERSION})")
    if info["storage_identifier"] != STORAGE_ID:
        raise BagFormatError(f"{mpath}: storage_identifier {short_repr(info['storage_identifier'])}: only "
                             "'mcap' bags are supported here")
    if info.get("compression_mode") not in (None, "", "none", "NONE"):
        raise BagFormatError(f"{mpath}: compression_mode {short_repr(info['compression_mode'])} "
                             "(file/message compression) is not supported; chunk compression inside MCAP is")
    files = info["relative_file_paths"]
    if not isinstance(files, list) or not files:
        raise BagFormatError(f"{mpath}: relative_file_paths must be a non-empty list, got "
                             f"{_type_name(files)} {short_repr(files)}")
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
            raise BagFormatError(f"{mpath}: {where}: topic {short_repr(tm['name'])} is listed twice")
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
    raw = read_plain_file(mpath, _MAX_METADATA)
    try:
        doc = safe_yaml(raw.decode("utf-8"))
    except (UnicodeDecodeError, yaml.YAMLError, RecursionError) as exc:
        raise BagFormatError(f"{mpath}: not valid YAML ({exc})") from None
    info = doc.get("rosbag2_bagfile_information") if isinstance(doc, dict) else None
    if not isinstance(info, dict):
        raise BagFormatError(f"{mpath}: key 'rosbag2_bagfile_information' missing")
    _check_metadata(d, info)
    return info


def storage_files(d: Path, info: Mapping[str, Any]) -> list[Path]:
    """Return the storage files ``relative_file_paths`` lists, each checked by :func:`bag_member`."""
    return [bag_member(d, f, where=f"relative_file_paths[{i}]")
            for i, f in enumerate(info["relative_file_paths"])]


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
