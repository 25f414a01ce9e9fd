"""Repair a bag whose writer died (``ros2 bag reindex``)."""

from __future__ import annotations

import os
import shutil
import stat
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from arm_description.safefile import create_exclusive
from arm_description.yamlload import safe_yaml

from .errors import BagCorruptError, BagError, BagFormatError, BagNotFoundError, BagUnsafePathError
from .files import read_plain_file, resolve_bag, write_bag_file
from .metadata import TopicInfo, dump_metadata, load_metadata, metadata_dict, storage_files
from .qos import parse_qos_profiles
from .records import ScanResult
from .scan import scan_mcap
from .writer import BagWriter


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
            files = storage_files(d, info)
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
        fh.write(read_plain_file(storage))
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
            prev = safe_yaml(old)
            if isinstance(prev, dict):
                cd = prev.get("custom_data")
                if isinstance(cd, dict) and cd:  # anything else is dropped, not trusted
                    custom = {str(k): str(v) for k, v in cd.items()}
                if isinstance(prev.get("ros_distro"), str) and prev["ros_distro"]:
                    distro = prev["ros_distro"]
        except (yaml.YAMLError, RecursionError):
            pass
    meta = metadata_dict(files=[fname], start=start, duration=end - start, topics=topics,
                         file_stats=[(fname, start, end - start, len(res.messages))], custom_data=custom,
                         ros_distro=distro)
    write_bag_file(d / "metadata.yaml", dump_metadata(meta))
