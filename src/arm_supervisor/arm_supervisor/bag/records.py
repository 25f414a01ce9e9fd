"""MCAP records (https://mcap.dev/spec): opcodes, the records armlab reads, and the chunk parser.

:class:`ScanResult` is what a pass over one file found (:func:`arm_supervisor.bag.scan.scan_mcap`
fills it); :func:`parse_records` and :func:`read_chunk` parse the records of the data section
and of a chunk into it.
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path

MCAP_MAGIC = b"\x89MCAP0\r\n"

# MCAP opcodes (https://mcap.dev/spec).
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_ATTACHMENT, OP_ATTACHMENT_INDEX = 0x07, 0x08, 0x09, 0x0A
OP_STATISTICS, OP_METADATA, OP_METADATA_INDEX, OP_SUMMARY_OFFSET, OP_DATA_END = 0x0B, 0x0C, 0x0D, 0x0E, 0x0F
OP_NAMES = {OP_HEADER: "Header", OP_FOOTER: "Footer", OP_SCHEMA: "Schema", OP_CHANNEL: "Channel",
            OP_MESSAGE: "Message", OP_CHUNK: "Chunk", OP_MESSAGE_INDEX: "MessageIndex",
            OP_CHUNK_INDEX: "ChunkIndex", OP_ATTACHMENT: "Attachment",
            OP_ATTACHMENT_INDEX: "AttachmentIndex", OP_STATISTICS: "Statistics",
            OP_METADATA: "Metadata", OP_METADATA_INDEX: "MetadataIndex",
            OP_SUMMARY_OFFSET: "SummaryOffset", OP_DATA_END: "DataEnd"}
_MAX_CHUNK = 1 << 30  # uncompressed chunk bytes armlab decompresses (a crafted header could ask for 16 GiB)


@dataclass
class Schema:
    """A Schema record: a message type's name, encoding (``ros2msg``) and definition text."""

    id: int
    name: str
    encoding: str
    data: bytes


@dataclass
class Channel:
    """A Channel record: a topic, its schema, message encoding (``cdr``) and rosbag2's metadata."""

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
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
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


class Buf:
    """A little-endian reader over ``b[p:end]`` (the fields of one record)."""

    __slots__ = ("b", "end", "p")

    def __init__(self, b: memoryview, p: int = 0, end: int | None = None) -> None:
        """Read ``b`` from ``p`` to ``end`` (its end by default)."""
        self.b, self.p, self.end = b, p, len(b) if end is None else end

    def need(self, n: int) -> None:
        """Raise ValueError unless ``n`` more bytes are left in the record."""
        if self.p + n > self.end:
            raise ValueError(f"field runs past the end of its record ({n} bytes needed)")

    def u16(self) -> int:
        """Read a uint16."""
        self.need(2)
        v = struct.unpack_from("<H", self.b, self.p)[0]
        self.p += 2
        return int(v)

    def u32(self) -> int:
        """Read a uint32."""
        self.need(4)
        v = struct.unpack_from("<I", self.b, self.p)[0]
        self.p += 4
        return int(v)

    def u64(self) -> int:
        """Read a uint64."""
        self.need(8)
        v = struct.unpack_from("<Q", self.b, self.p)[0]
        self.p += 8
        return int(v)

    def raw(self, n: int) -> bytes:
        """Read ``n`` bytes."""
        self.need(n)
        v = bytes(self.b[self.p:self.p + n])
        self.p += n
        return v

    def string(self) -> str:
        """Read a length-prefixed UTF-8 string."""
        return self.raw(self.u32()).decode("utf-8")

    def map(self) -> dict[str, str]:
        """Read a length-prefixed map<string, string>."""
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


def parse_records(res: ScanResult, body: memoryview, base: int, in_chunk: bool,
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
            raise ValueError(f"{OP_NAMES.get(op, hex(op))} record at {base + p} runs past its container")
        rb = Buf(body, p + 9, p + 9 + length)
        if op == OP_SCHEMA:
            sid = rb.u16()
            res.schemas[sid] = Schema(sid, rb.string(), rb.string(), rb.raw(rb.u32()))
        elif op == OP_CHANNEL:
            cid = rb.u16()
            sid = rb.u16()
            res.channels[cid] = Channel(cid, sid, rb.string(), rb.string(), rb.map())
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
            raise ValueError(f"unexpected {OP_NAMES.get(op, hex(op))} record inside a chunk")
        p += 9 + length
    return count


def read_chunk(res: ScanResult, body: memoryview, p: int,
               index: dict[int, list[tuple[int, int]]] | None) -> ChunkStat:
    """Parse the Chunk record whose body is ``body`` (at file offset ``p``) into ``res``.

    A chunk that does not decompress, fails its CRC or holds a broken record gets ``error`` set
    and contributes no message. Raises ValueError when the chunk header itself is cut.
    """
    rb = Buf(body)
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
            stat_.message_count = parse_records(res, memoryview(raw), 0, True, index)
        except ValueError:
            del res.messages[n_before:]
            if index is not None:
                index.clear()
            raise
    except Exception as exc:  # zstd/lz4 raise their own error types
        stat_.error = f"chunk at byte {p}: {exc}"
    return stat_


def message_index_entries(body: memoryview) -> tuple[int, list[tuple[int, int]]]:
    """Parse a MessageIndex record body: (channel id, [(log time, offset in the chunk), ...])."""
    rb = Buf(body)
    cid = rb.u16()
    n = rb.u32()
    if n % 16 or n > len(body):
        raise ValueError(f"entries length {n} is not a multiple of 16 within the record")
    entries = [(rb.u64(), rb.u64()) for _ in range(n // 16)]
    return cid, entries
