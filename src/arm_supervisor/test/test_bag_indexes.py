"""Damaged indexes, truncated and bit-flipped files: the reader never lies, reindex rebuilds indexes.

The MCAP files are real ones (written through the ``mcap`` library by
:class:`arm_supervisor.bag.writer.BagWriter`, and the recorded bags that ship in ``bags/``). The
indexes are checked independently of armlab's reader with the ``mcap`` library's own stream reader:
every message index entry must point at a message record of its channel with its log time inside
the decompressed chunk.
"""

from __future__ import annotations

import contextlib
import logging
import random
import shutil
import struct
from pathlib import Path
from typing import Any

import bag_samples as S
import pytest
from rosbags.rosbag2 import Reader

from arm_supervisor import bag_cli
from arm_supervisor.bag.errors import BagError
from arm_supervisor.bag.info import bag_info
from arm_supervisor.bag.reader import read_messages
from arm_supervisor.bag.reindex import reindex
from arm_supervisor.bag.scan import scan_mcap

ROOT = Path(__file__).resolve().parents[3]
SHIPPED = sorted(p for p in (ROOT / "bags").glob("*/bag") if (p / "metadata.yaml").is_file())
TOPICS = {"/joint_states": 300, "/arm/reference": 300, "/arm/status": 100}
SMALL = {"/joint_states": 100, "/arm/reference": 100}  # for the sweeps (many files)


def independent_index_problem(path: Path) -> str:
    """'' if the mcap library reads every record and every message index agrees with its chunk."""
    import zstandard
    from mcap.records import Chunk, MessageIndex
    from mcap.stream_reader import StreamReader

    chunk: bytes | None = None
    try:
        with path.open("rb") as fh:
            for rec in StreamReader(fh, emit_chunks=True, validate_crcs=True).records:
                if isinstance(rec, Chunk):
                    assert rec.compression == "zstd"
                    chunk = zstandard.ZstdDecompressor().decompress(
                        rec.data, max_output_size=rec.uncompressed_size)
                elif isinstance(rec, MessageIndex) and chunk is not None:
                    for ts, off in rec.records:
                        if off + 23 > len(chunk) or chunk[off] != 0x05:
                            return f"entry at {off} is not a message"
                        cid = struct.unpack_from("<H", chunk, off + 9)[0]
                        log = struct.unpack_from("<Q", chunk, off + 15)[0]
                        if (cid, log) != (rec.channel_id, ts):
                            return f"entry at {off} disagrees"
    except Exception as exc:  # the mcap library raises several types on damaged files
        return f"{type(exc).__name__}: {exc}"
    return ""


def _records(data: bytes, opcode: int) -> list[tuple[int, int]]:
    """(offset, length) of the data-section records with ``opcode``."""
    pos, out = 8, []
    while pos + 9 <= len(data):
        op, length = data[pos], int.from_bytes(data[pos + 1:pos + 9], "little")
        if op == opcode:
            out.append((pos, length))
        if op == 0x0F:
            break
        pos += 9 + length
    return out


def damage_index(mcap: Path, how: str, which: int = 4) -> None:
    """Damage the ``which``-th message index record of ``mcap`` by bytes."""
    data = bytearray(mcap.read_bytes())
    pos, length = _records(bytes(data), 0x07)[which]
    if how == "entries":  # offsets and times of the entries
        for i in range(pos + 9 + 6 + 3, min(pos + 9 + length, pos + 9 + 6 + 40)):
            data[i] ^= 0xA5
    elif how == "length-huge":
        data[pos + 1:pos + 9] = struct.pack("<Q", 10**12)
    elif how == "length-short":
        data[pos + 1:pos + 9] = struct.pack("<Q", length - 37)
    elif how == "opcode":
        data[pos] = 0x77
    elif how == "garbage64":  # what the tester did: 64 garbage bytes over the record
        data[pos:pos + 64] = bytes((i * 37 + 11) % 256 for i in range(64))
    else:
        raise ValueError(how)
    mcap.write_bytes(bytes(data))


def _messages(bag: Path) -> list[tuple[str, int, bytes]]:
    return [(m.topic, m.log_time, m.data) for m in read_messages(bag)]


HOWS = ("entries", "length-huge", "length-short", "opcode", "garbage64")


@pytest.mark.parametrize("how", HOWS)
def test_a_bad_message_index_is_read_past_with_a_warning_and_reindex_rebuilds_it(
        tmp_path: Path, how: str, capsys: pytest.CaptureFixture[str]) -> None:
    """Expected: every message read (same bytes, same order) with a warning naming the fix.

    ``bag info`` exit 0; ``reindex`` rewrites the file (nothing lost) and the mcap library then
    finds correct indexes; a second reindex has nothing to do.
    """
    written = S.write_bag(tmp_path / "run", TOPICS, chunk_size=16 * 1024)
    bag, mcap = tmp_path / "run", tmp_path / "run" / "run_0.mcap"
    expected = sorted((s, t, d) for t, v in written.items() for s, d in v)
    expected = [(t, s, d) for s, t, d in expected]
    assert _messages(bag) == expected and independent_index_problem(mcap) == ""
    damage_index(mcap, how)
    if how not in ("opcode", "length-short"):  # the mcap library skips unknown opcodes (MCAP spec)
        assert independent_index_problem(mcap) != ""  # the damage is real
    seen: list[str] = []
    handler = logging.Handler(logging.WARNING)
    handler.emit = lambda r: seen.append(r.getMessage())  # type: ignore[method-assign]
    logging.getLogger("arm_supervisor.bag").addHandler(handler)
    try:
        assert _messages(bag) == expected
    finally:
        logging.getLogger("arm_supervisor.bag").removeHandler(handler)
    assert any("reindex" in m and "intact" in m for m in seen), seen
    assert bag_cli.main(["info", str(bag)]) == 0
    io = capsys.readouterr()
    assert "Messages:          700" in io.out and "warning:" in io.err and "reindex" in io.err
    report = reindex(bag)
    assert report.repaired and report.messages == 700 and "lost: nothing" in report.summary()
    assert report.backup is not None and report.backup.read_bytes() != mcap.read_bytes()
    assert independent_index_problem(mcap) == ""
    res = scan_mcap(mcap)
    assert res.complete and not res.index_problems
    assert _messages(bag) == expected
    with Reader(bag) as r:  # rosbags too
        assert r.message_count == 700
    assert not reindex(bag).repaired


@pytest.mark.parametrize("bag", SHIPPED, ids=[p.parent.name for p in SHIPPED])
def test_shipped_recorded_bag_with_a_garbage_message_index(tmp_path: Path, bag: Path) -> None:
    """A bag recorded by armlab's recorder (0.5 s chunks): 64 garbage bytes over a message index."""
    copy = tmp_path / "bag"
    shutil.copytree(bag, copy)
    mcap = next(copy.glob("*.mcap"))
    original = _messages(bag)
    # the middle one of the message indexes the 64 bytes fit in (a topic with one message in the
    # chunk has a shorter index: the garbage would run into the next record, another fault)
    indexes = _records(mcap.read_bytes(), 0x07)
    fits = [i for i, (_pos, length) in enumerate(indexes) if 9 + length >= 64]
    damage_index(mcap, "garbage64", which=fits[len(fits) // 2])
    assert independent_index_problem(mcap) != ""
    assert _messages(copy) == original
    report = reindex(copy)
    assert report.repaired and report.messages == len(original)
    assert independent_index_problem(mcap) == "" and _messages(copy) == original


@pytest.mark.parametrize("bag", SHIPPED, ids=[p.parent.name for p in SHIPPED])
def test_intact_bags_have_no_index_problems(bag: Path) -> None:
    """The index checks invent nothing: the shipped recordings and fresh bags pass them."""
    res = scan_mcap(next(bag.glob("*.mcap")))
    assert res.complete and not res.index_problems and len(res.messages) > 1000


def test_index_check_of_fresh_bags(tmp_path: Path) -> None:
    for i, size in enumerate((1024, 16 * 1024, 1 << 20)):
        S.write_bag(tmp_path / f"b{i}", TOPICS, chunk_size=size)
        res = scan_mcap(tmp_path / f"b{i}" / f"b{i}_0.mcap")
        assert res.complete and not res.index_problems and len(res.messages) == 700


def _no_invention(got: list[tuple[str, int, bytes]], expected: list[tuple[str, int, bytes]]) -> None:
    assert set(got) <= set(expected), "a message that was never written"
    assert got == sorted(got, key=lambda m: m[1])


def test_truncated_at_any_byte_is_a_clear_error_and_reindex_recovers_a_prefix(tmp_path: Path) -> None:
    """A partly written MCAP (cut anywhere) is a clear error, and reindex recovers a prefix.

    Cut in the magic, a record header, a chunk, the summary: ``bag info`` and the reader raise a
    BagError (truncated/corrupt, naming the file) and nothing else; ``reindex`` recovers exactly
    the chunks completed before the cut, or says nothing is recoverable.
    """
    written = S.write_bag(tmp_path / "full", SMALL, chunk_size=4 * 1024)
    expected = sorted(((t, s, d) for t, v in written.items() for s, d in v), key=lambda m: m[1])
    blob = (tmp_path / "full" / "full_0.mcap").read_bytes()
    full = scan_mcap(tmp_path / "full" / "full_0.mcap")
    cuts = sorted(set(range(1, 40, 3)) | set(range(40, len(blob) - 1, len(blob) // 37))
                  | {c.offset + d for c in full.chunks for d in (0, 9, 40)} | {len(blob) - 1, len(blob) - 30})
    recovered = []
    for i, cut in enumerate(cuts):
        dead = tmp_path / f"cut{i}"
        dead.mkdir()
        (dead / f"cut{i}_0.mcap").write_bytes(blob[:cut])
        shutil.copy(tmp_path / "full" / "metadata.yaml", dead / "metadata.yaml")
        meta = (dead / "metadata.yaml").read_text().replace("full_0.mcap", f"cut{i}_0.mcap")
        (dead / "metadata.yaml").write_text(meta)
        with pytest.raises(BagError) as exc:
            bag_info(dead)
        assert f"cut{i}_0.mcap" in str(exc.value)
        with pytest.raises(BagError):
            list(read_messages(dead))
        try:
            report = reindex(dead)
        except BagError as e:
            assert "nothing recoverable" in str(e) or "empty" in str(e) or "magic" in str(e), str(e)
            continue
        got = _messages(dead)
        assert got == expected[:len(got)] and report.messages == len(got)
        done = sum(c.message_count for c in full.chunks
                   if c.offset + 9 + 8 * 3 + 4 + 4 + len(c.compression) + 8 + c.compressed_size <= cut)
        assert len(got) == done, f"cut at {cut}: {len(got)} recovered, {done} in complete chunks"
        recovered.append(len(got))
    assert recovered and max(recovered) == 200 and len(recovered) < len(cuts)


def test_random_byte_damage_never_gives_a_traceback_or_an_invented_message(tmp_path: Path) -> None:
    """200 seeds, 1-8 random bytes overwritten anywhere in the file: no traceback, nothing invented.

    ``bag_info``, the reader and ``reindex`` either succeed or raise a BagError. The reader
    returns every message unchanged or refuses (never a partial bag); what reindex recovers was
    written, in order.
    """
    written = S.write_bag(tmp_path / "full", SMALL, chunk_size=4 * 1024)
    expected = sorted(((t, s, d) for t, v in written.items() for s, d in v), key=lambda m: m[1])
    blob = (tmp_path / "full" / "full_0.mcap").read_bytes()
    meta = (tmp_path / "full" / "metadata.yaml").read_text()
    outcomes: dict[str, int] = {}
    for seed in range(200):
        rng = random.Random(seed)
        data = bytearray(blob)
        for _ in range(rng.randint(1, 8)):
            data[rng.randrange(len(data))] = rng.randrange(256)
        d = tmp_path / "d"
        if d.exists():
            shutil.rmtree(d)
        d.mkdir()
        (d / "d_0.mcap").write_bytes(bytes(data))
        (d / "metadata.yaml").write_text(meta.replace("full_0.mcap", "d_0.mcap"))
        kind: Any
        try:
            got = _messages(d)
            assert got == expected, f"seed {seed}: the reader returned a partial or altered bag"
            kind = "read"
        except BagError:
            kind = "refused"
        with contextlib.suppress(BagError):
            bag_info(d)
        try:
            reindex(d)
            _no_invention(_messages(d), expected)
        except BagError:
            kind += "+reindex-refused"
        outcomes[kind] = outcomes.get(kind, 0) + 1
    assert sum(outcomes.values()) == 200, outcomes
    assert outcomes.get("read", 0) >= 10 and outcomes.get("refused", 0) >= 50, outcomes  # both paths


def _summary_records(data: bytes) -> tuple[int, dict[int, list[int]]]:
    """(footer offset, {opcode: [offsets]}) of the summary section."""
    foot = len(data) - 8 - 29
    start = struct.unpack_from("<Q", data, foot + 9)[0]
    out: dict[int, list[int]] = {}
    pos = start
    while pos < foot:
        out.setdefault(data[pos], []).append(pos)
        pos += 9 + int.from_bytes(data[pos + 1:pos + 9], "little")
    return foot, out


@pytest.mark.parametrize("how", ["summary-byte", "chunk-index-time", "chunk-index-offset",
                                 "statistics-count"])
def test_a_damaged_summary_is_read_past_and_rebuilt(
        tmp_path: Path, how: str, capsys: pytest.CaptureFixture[str]) -> None:
    """A damaged summary is read past with a warning and rebuilt by reindex.

    Damage: a byte under the summary CRC; with the CRC switched off, a chunk index's time or
    offset, or the statistics' message count. The data are read in full, ``reindex`` rebuilds
    the summary, and the mcap library's indexed reader then reads every message.
    """
    from mcap.reader import make_reader

    written = S.write_bag(tmp_path / "run", TOPICS, chunk_size=16 * 1024)
    bag, mcap = tmp_path / "run", tmp_path / "run" / "run_0.mcap"
    expected = sorted(((t, s, d) for t, v in written.items() for s, d in v), key=lambda m: m[1])
    data = bytearray(mcap.read_bytes())
    foot, recs = _summary_records(bytes(data))
    if how == "summary-byte":
        data[recs[0x08][1] + 9 + 3] ^= 0xFF  # in a chunk index's start time; the CRC catches it
    else:
        data[foot + 9 + 16:foot + 9 + 20] = bytes(4)  # summary_crc = 0: "not computed"
        if how == "chunk-index-time":
            data[recs[0x08][1] + 9 + 3] ^= 0xFF
        elif how == "chunk-index-offset":
            off = recs[0x08][1] + 9 + 16
            data[off:off + 8] = struct.pack("<Q", struct.unpack_from("<Q", data, off)[0] + 5)
        else:
            off = recs[0x0B][0] + 9
            data[off:off + 8] = struct.pack("<Q", 699)
    mcap.write_bytes(bytes(data))
    res = scan_mcap(mcap)
    assert res.index_problems and not res.problem, res.index_problems
    assert [(m.topic, m.log_time, m.data) for m in read_messages(bag)] == expected
    assert bag_cli.main(["info", str(bag)]) == 0 and "warning:" in capsys.readouterr().err
    report = reindex(bag)
    assert report.repaired and report.messages == 700 and "indexes rebuilt" in report.summary()
    assert not scan_mcap(mcap).index_problems
    with mcap.open("rb") as fh:
        reader = make_reader(fh)
        assert reader.get_summary().statistics.message_count == 700
        assert sum(1 for _ in reader.iter_messages()) == 700
