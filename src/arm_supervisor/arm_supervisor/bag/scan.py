"""Scan an MCAP file record by record, tolerating a missing tail and damaged chunks; check its indexes.

:func:`scan_mcap` is armlab's one MCAP reader: the bag reader (:mod:`arm_supervisor.bag.reader`),
``bag info``, ``bag reindex``, the recorder's read-back check and the run loader all read through
it. The data are found by a linear pass; the indexes (message indexes, chunk indexes, statistics,
summary CRC) are checked against them (``ScanResult.index_problems``).
"""

from __future__ import annotations

import os
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path

from .errors import BagFormatError, BagTruncatedError
from .files import read_plain_file
from .records import (
    MCAP_MAGIC,
    OP_CHANNEL,
    OP_CHUNK,
    OP_CHUNK_INDEX,
    OP_DATA_END,
    OP_FOOTER,
    OP_HEADER,
    OP_MESSAGE,
    OP_MESSAGE_INDEX,
    OP_METADATA,
    OP_METADATA_INDEX,
    OP_NAMES,
    OP_SCHEMA,
    OP_STATISTICS,
    Buf,
    ChunkStat,
    ScanResult,
    message_index_entries,
    parse_records,
    read_chunk,
)

_MAX_RECORD = 1 << 34  # a record longer than 16 GiB means the length field is garbage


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
            rb = Buf(body)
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
            parse_records(res, mv[a:b], a, False)
        for off, *_ in sorted(s.chunk_indexes):
            if blob[off] != OP_CHUNK:
                return None
            length = struct.unpack_from("<Q", blob, off + 1)[0]
            if off + 9 + length > s.start:
                return None
            read_chunk(res, mv[off + 9:off + 9 + length], off, None)
        for off in s.metadata_offsets:
            if blob[off] == OP_METADATA:
                length = struct.unpack_from("<Q", blob, off + 1)[0]
                rb = Buf(mv, off + 9, off + 9 + length)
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
    blob = read_plain_file(path)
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
        if op not in OP_NAMES or length > _MAX_RECORD:
            res.problem = (f"damaged data at byte {p}: opcode 0x{op:02x}, length {length} is not a valid "
                           "MCAP record (the rest of the file cannot be parsed)")
            break
        end = p + 9 + length
        if end > n:
            res.truncated = True
            res.problem = (f"file ends inside a {OP_NAMES[op]} record at byte {p} "
                           f"({n - p} of {9 + length} bytes present)")
            break
        body = mv[p + 9:end]
        try:
            if op == OP_CHUNK:
                idx: dict[int, list[tuple[int, int]]] = {}
                pending_chunk = read_chunk(res, body, p, idx)
                if not pending_chunk.error:
                    found[p] = idx
            elif op == OP_MESSAGE_INDEX:
                if pending_chunk is not None and pending_chunk.error:
                    rb = Buf(body)
                    rb.u16()
                    lost = rb.u32() // 16
                    pending_chunk.message_count += lost
                    res.lost_in_corrupt_chunks += lost
                elif pending_chunk is not None:
                    try:
                        cid, entries = message_index_entries(body)
                        res._index_offsets[p] = cid
                        index_records.setdefault(pending_chunk.offset, []).append((cid, entries))
                    except ValueError:
                        index_records.setdefault(pending_chunk.offset, []).append((-1, None))
            elif op in (OP_SCHEMA, OP_CHANNEL, OP_MESSAGE) and res.data_end:
                # the summary repeats schemas and channels: it may add, never replace, what the
                # data section defined (a damaged summary must not override intact records)
                extra = ScanResult(res.path, 0)
                parse_records(extra, mv[p:end], p, False)
                for sid, sch in extra.schemas.items():
                    res.schemas.setdefault(sid, sch)
                for cid, ch in extra.channels.items():
                    res.channels.setdefault(cid, ch)
            elif op in (OP_SCHEMA, OP_CHANNEL, OP_MESSAGE):
                pending_chunk = None
                parse_records(res, mv[p:end], p, False)
            elif op == OP_METADATA:
                rb = Buf(body)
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
            res.problem = f"damaged {OP_NAMES[op]} record at byte {p}: {exc}"
            break
        p = end
        res.good_bytes = p
    _check_chunk_indexes(res, found, index_records)
    if not res.problem and not res.footer:
        res.truncated = True
        res.problem = "file ends without its summary and footer"
