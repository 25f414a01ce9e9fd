"""Bags from other people: crafted paths, planted links and malformed metadata (issue 12, item 5).

Every crafted bag lives next to an ``outside`` folder holding a real MCAP file, a secret text and
a folder of files. Each test asserts, for ``bag info``, ``bag play`` and ``bag reindex``: exit 2 with
a clear ``error:`` (or, where the planted entry is harmless now, success), and the outside folder
untouched — same names, same bytes, same link targets — and never opened, listed, renamed or
deleted. The last point is checked with a Python audit hook (``sys.addaudithook``) that records
every path the tool passes to ``open``, ``os.rename``/``os.replace``, ``os.remove``, ``os.rmdir``,
``os.listdir``/``os.scandir``, ``shutil.rmtree`` ... during the call, resolved as the call would
resolve it (a final link is not followed where the call does not follow it: ``O_NOFOLLOW``,
renames, removals).
"""

from __future__ import annotations

import os
import shutil
import stat
import struct
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import bag_samples as S
import pytest
import yaml

from arm_supervisor import bag_cli
from arm_supervisor.bag.errors import BagError, BagFormatError
from arm_supervisor.bag.info import bag_info
from arm_supervisor.bag.scan import scan_mcap
from arm_supervisor.bag.writer import BagWriter

SECRET = "root:x:0:0:SECRET-LINE-do-not-quote:/root:/bin/bash\n"

# ----------------------------------------------------------------------------- the audit hook

_EVENTS_ENTRY = {"os.rename", "os.remove", "os.rmdir", "os.mkdir", "os.link", "os.symlink", "shutil.rmtree"}
_EVENTS_FOLLOW = {"os.listdir", "os.scandir", "os.chmod", "os.chown", "os.utime", "os.truncate"}
_state = threading.local()
_RECORD: list[list[str]] = []  # the active recording (at most one)


def _resolve(path: Any, follow: bool) -> str | None:
    if isinstance(path, int) or path is None:
        return None
    try:
        p = os.fsdecode(os.fspath(path))
    except TypeError:
        return None
    if follow:
        return os.path.realpath(p)
    head, tail = os.path.split(os.path.abspath(p))
    return os.path.join(os.path.realpath(head), tail)


def _hook(event: str, args: tuple[Any, ...]) -> None:
    if not _RECORD or getattr(_state, "busy", False):
        return
    _state.busy = True
    try:
        paths: list[str | None] = []
        if event == "open":
            flags = args[2] if len(args) > 2 and isinstance(args[2], int) else 0
            paths.append(_resolve(args[0], follow=not flags & getattr(os, "O_NOFOLLOW", 0)))
        elif event in _EVENTS_ENTRY:
            paths += [_resolve(a, follow=False) for a in args[:2] if isinstance(a, (str, bytes, os.PathLike))]
        elif event in _EVENTS_FOLLOW:
            paths.append(_resolve(args[0], follow=True))
        _RECORD[-1].extend(f"{event} {p}" for p in paths if p)
    finally:
        _state.busy = False


sys.addaudithook(_hook)


@contextmanager
def touched() -> Iterator[list[str]]:
    """Record the resolved paths of every file operation in the block."""
    rec: list[str] = []
    _RECORD.append(rec)
    try:
        yield rec
    finally:
        _RECORD.remove(rec)


def snapshot(root: Path) -> dict[str, tuple[str, bytes]]:
    """Names, kinds and contents (bytes, link targets) of everything under ``root``."""
    out: dict[str, tuple[str, bytes]] = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames + filenames:
            p = Path(dirpath) / name
            st = os.lstat(p)
            rel = str(p.relative_to(root))
            if stat.S_ISLNK(st.st_mode):
                out[rel] = ("link", os.fsencode(os.readlink(p)))
            elif stat.S_ISDIR(st.st_mode):
                out[rel] = ("dir", b"")
            else:
                out[rel] = ("file", p.read_bytes())
    return out


# ----------------------------------------------------------------------------- fixtures


@pytest.fixture
def world(tmp_path: Path) -> dict[str, Path]:
    """Make a good bag, and an outside folder with an MCAP file, a secret and a folder of files."""
    S.write_bag(tmp_path / "good", {"/joint_states": 30, "/arm/reference": 30}, chunk_size=4096)
    outside = tmp_path / "outside"
    outside.mkdir()
    shutil.copy(tmp_path / "good" / "good_0.mcap", outside / "victim.mcap")
    (outside / "passwd").write_text(SECRET)
    (outside / "folder").mkdir()
    for i in range(3):
        (outside / "folder" / f"precious_{i}.txt").write_text(f"precious {i}\n")
    bag = tmp_path / "bag"
    bag.mkdir()
    shutil.copy(tmp_path / "good" / "good_0.mcap", bag / "bag_0.mcap")
    shutil.copy(tmp_path / "good" / "metadata.yaml", bag / "metadata.yaml")
    _set_files(bag, ["bag_0.mcap"])
    return {"bag": bag, "outside": outside, "tmp": tmp_path}


def _meta(bag: Path) -> dict[str, Any]:
    return yaml.safe_load((bag / "metadata.yaml").read_text())


def _set_files(bag: Path, files: list[Any]) -> None:
    doc = _meta(bag)
    doc["rosbag2_bagfile_information"]["relative_file_paths"] = files
    (bag / "metadata.yaml").write_text(yaml.safe_dump(doc, sort_keys=False))


def _no_ros(monkeypatch: pytest.MonkeyPatch) -> None:
    """``bag play`` must fail before it starts ROS here; make sure it could not start it anyway."""
    import rclpy

    def refuse(*_a: Any, **_k: Any) -> None:
        raise AssertionError("bag play got as far as rclpy.init on a crafted bag")

    monkeypatch.setattr(rclpy, "init", refuse)


def run_tool(verb: str, bag: Path, capsys: pytest.CaptureFixture[str]) -> tuple[int, str, list[str]]:
    """Run ``bag VERB BAG`` in-process; returns (exit status, stdout+stderr, touched paths)."""
    args = [verb, str(bag)] + (["--rate", "1000"] if verb == "play" else [])
    with touched() as rec:
        code = bag_cli.main(args)
    out = capsys.readouterr()
    return code, out.out + out.err, rec


def assert_outside_untouched(outside: Path, before: dict[str, tuple[str, bytes]], rec: list[str]) -> None:
    assert snapshot(outside) == before, "a file outside the bag was changed, renamed or deleted"
    real = os.path.realpath(outside)
    hits = [r for r in rec if r.split(" ", 1)[1] == real or r.split(" ", 1)[1].startswith(real + os.sep)]
    assert not hits, f"the tool touched paths outside the bag: {hits}"


VERBS = ("info", "play", "reindex")


# ----------------------------------------------------------------------------- crafted storage paths


@pytest.mark.parametrize("verb", VERBS)
@pytest.mark.parametrize("case", ["absolute", "dotdot", "symlinked-storage", "symlinked-subfolder"])
def test_storage_paths_outside_the_bag_are_refused(world: dict[str, Path], case: str, verb: str,
                                                   capsys: pytest.CaptureFixture[str],
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    """Expected: exit 2, an error naming the entry and why; outside files not read, not changed."""
    bag, outside = world["bag"], world["outside"]
    if case == "absolute":
        _set_files(bag, [str(outside / "victim.mcap")])
        why = "is an absolute path"
    elif case == "dotdot":
        _set_files(bag, ["../outside/victim.mcap"])
        why = "climbs out of the bag with '..'"
    elif case == "symlinked-storage":
        (bag / "bag_0.mcap").unlink()
        (bag / "bag_0.mcap").symlink_to(outside / "victim.mcap")
        why = "symbolic link"
    else:
        (bag / "sub").symlink_to(outside)
        _set_files(bag, ["sub/victim.mcap"])
        why = "leads outside the bag through a symbolic link"
    _no_ros(monkeypatch)
    before = snapshot(outside)
    code, text, rec = run_tool(verb, bag, capsys)
    assert code == 2, text
    assert text.startswith("error: ") and why in text and "Traceback" not in text, text
    assert_outside_untouched(outside, before, rec)


@pytest.mark.parametrize("verb", VERBS)
@pytest.mark.parametrize("case", ["absolute", "symlink", "symlinked-metadata"])
def test_info_never_quotes_an_outside_file(world: dict[str, Path], case: str, verb: str,
                                           capsys: pytest.CaptureFixture[str],
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    """A bag pointing at /etc/passwd-like text: refused before a byte of it is read or printed."""
    bag, outside = world["bag"], world["outside"]
    if case == "absolute":
        _set_files(bag, [str(outside / "passwd")])
    elif case == "symlink":
        (bag / "bag_0.mcap").unlink()
        (bag / "bag_0.mcap").symlink_to(outside / "passwd")
    else:
        (bag / "metadata.yaml").unlink()
        (bag / "metadata.yaml").symlink_to(outside / "passwd")
    _no_ros(monkeypatch)
    before = snapshot(outside)
    code, text, rec = run_tool(verb, bag, capsys)
    assert code == 2, text
    assert "SECRET" not in text and "root:x" not in text, text
    assert_outside_untouched(outside, before, rec)


def test_not_an_mcap_file_inside_the_bag_is_not_quoted(world: dict[str, Path],
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    """Even a file in the bag (a hard link could be anything) is named, its bytes never printed."""
    bag = world["bag"]
    (bag / "bag_0.mcap").write_text(SECRET)
    code, text, _rec = run_tool("info", bag, capsys)
    assert code == 2 and "not an MCAP file" in text and "root:x" not in text, text


def test_a_fifo_as_storage_file_is_refused_without_blocking(world: dict[str, Path],
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    bag = world["bag"]
    (bag / "bag_0.mcap").unlink()
    os.mkfifo(bag / "bag_0.mcap")
    code, text, _rec = run_tool("info", bag, capsys)
    assert code == 2 and "not a regular file" in text, text
    with pytest.raises(BagFormatError, match="not a regular file"):
        scan_mcap(bag / "bag_0.mcap")


def test_oversized_claims_are_refused_before_memory_is_taken(
        world: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    """A chunk header claiming 16 GiB of messages, a metadata.yaml of 65 MiB (sparse): exit 2."""
    bag = world["bag"]
    mcap = bag / "bag_0.mcap"
    data = bytearray(mcap.read_bytes())
    chunk = scan_mcap(mcap).chunks[0].offset
    data[chunk + 9 + 16:chunk + 9 + 24] = struct.pack("<Q", 1 << 34)  # uncompressed_size
    mcap.write_bytes(bytes(data))
    code, text, _rec = run_tool("info", bag, capsys)
    assert code == 2 and "exceeds armlab's limit" in text, text
    meta = bag / "metadata.yaml"
    with meta.open("r+b") as fh:
        fh.truncate(65 << 20)
    code, text, _rec = run_tool("info", bag, capsys)
    assert code == 2 and "more than the" in text and "metadata.yaml" in text, text


def test_reindex_refuses_a_symlinked_mcap_when_metadata_is_missing(
        world: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    """Without metadata.yaml reindex looks for ``*.mcap``; a link among them is refused, not followed."""
    bag, outside = world["bag"], world["outside"]
    (bag / "metadata.yaml").unlink()
    (bag / "bag_0.mcap").unlink()
    victim = outside / "victim.mcap"
    victim.write_bytes(victim.read_bytes()[:-300])  # truncated: a naive reindex would rewrite it
    (bag / "bag_0.mcap").symlink_to(victim)
    before = snapshot(outside)
    code, text, rec = run_tool("reindex", bag, capsys)
    assert code == 2 and "symbolic link" in text, text
    assert_outside_untouched(outside, before, rec)


# ----------------------------------------------------------------------------- planted temp names


def _truncate(bag: Path) -> None:
    f = bag / "bag_0.mcap"
    f.write_bytes(f.read_bytes()[:-400])


@pytest.mark.parametrize("damaged", [True, False], ids=["truncated", "complete"])
@pytest.mark.parametrize("plant", ["reindex-folder", "metadata-tmp", "orig-backup", "metadata-tmp-dangling"])
def test_planted_temp_names_are_never_followed(world: dict[str, Path], plant: str, damaged: bool,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    """Links planted under the names reindex used to write are never followed.

    Names: ``.<bag>.reindex``, ``metadata.yaml.tmp``, ``<file>.orig``. Reindex works (exit 0),
    writes nothing through them, deletes nothing outside, and leaves no work folder or temp file.
    """
    bag, outside = world["bag"], world["outside"]
    if damaged:
        _truncate(bag)
    if plant == "reindex-folder":
        (bag / ".bag.reindex").symlink_to(outside / "folder")
    elif plant == "metadata-tmp":
        (bag / "metadata.yaml.tmp").symlink_to(outside / "passwd")
    elif plant == "metadata-tmp-dangling":
        (bag / "metadata.yaml.tmp").symlink_to(outside / "created-through-the-link")
    else:
        (bag / "bag_0.mcap.orig").symlink_to(outside / "passwd")
    entries = set(os.listdir(bag))
    before = snapshot(outside)
    code, text, rec = run_tool("reindex", bag, capsys)
    assert code == 0, text
    assert_outside_untouched(outside, before, rec)
    after = set(os.listdir(bag))
    new = after - entries
    assert new <= {"bag_0.mcap.orig", "bag_0.mcap.orig1"}, f"left behind: {new}"
    assert entries <= after  # the planted entries are not removed either (they are the user's to judge)
    assert bool(new) == damaged  # a backup only when the file was rewritten
    n = bag_info(bag).message_count
    assert n == 60  # the cut removed only the summary: every chunk is recovered


def test_calibrate_out_is_not_written_through_planted_links(tmp_path: Path,
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    """``calibrate --out`` is never written through a link.

    A ``--out`` that is a link: refused (exit 2), target untouched; a link planted at the old temp
    name ``<out>.tmp``: not followed, ``--out`` written.
    """
    from arm_daq_bridge.calibrate_cli import main
    from arm_daq_bridge.calibration import load_calibration

    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "bashrc").write_text("precious\n")
    work = tmp_path / "work"
    work.mkdir()
    names = ("slew", "shoulder", "elbow", "wrist")
    (work / "p.yaml").write_text(yaml.safe_dump({"joints": {n: [[1.0, -60.0], [4.0, 60.0]] for n in names}}))
    (work / "c.yaml").symlink_to(outside / "bashrc")
    before = snapshot(outside)
    with touched() as rec:
        assert main(["--poses", str(work / "p.yaml"), "--out", str(work / "c.yaml")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: --out ") and "symbolic link" in err, err
    assert_outside_untouched(outside, before, rec)
    assert os.path.islink(work / "c.yaml")
    (work / "c.yaml").unlink()
    (work / "c.yaml.tmp").symlink_to(outside / "bashrc")
    with touched() as rec:
        assert main(["--poses", str(work / "p.yaml"), "--out", str(work / "c.yaml")]) == 0
    assert_outside_untouched(outside, before, rec)
    assert load_calibration(work / "c.yaml").joints[0].gain > 0
    assert sorted(os.listdir(work)) == ["c.yaml", "c.yaml.tmp", "p.yaml"]  # no work folder left
    assert main(["--poses", str(work / "p.yaml"), "--out", str(tmp_path / "nodir" / "c.yaml")]) == 2
    assert "cannot write there" in capsys.readouterr().err


# ----------------------------------------------------------------------------- malformed metadata.yaml


def _topic(doc: dict[str, Any], i: int = 0) -> dict[str, Any]:
    return doc["rosbag2_bagfile_information"]["topics_with_message_count"][i]  # type: ignore[no-any-return]


def _info(doc: dict[str, Any]) -> dict[str, Any]:
    return doc["rosbag2_bagfile_information"]  # type: ignore[no-any-return]


MALFORMED = {
    "topics-not-a-list": (lambda d: _info(d).update(topics_with_message_count=5),
                          "topics_with_message_count"),
    "topics-mapping": (lambda d: _info(d).update(topics_with_message_count={"a": 1}),
                       "topics_with_message_count"),
    "topic-entry-int": (lambda d: _info(d)["topics_with_message_count"].__setitem__(0, 7),
                        "topics_with_message_count[0]"),
    "topic-metadata-missing": (lambda d: _topic(d).pop("topic_metadata"), "'topic_metadata' missing"),
    "topic-metadata-string": (lambda d: _topic(d).update(topic_metadata="x"),
                              "topics_with_message_count[0].topic_metadata"),
    "name-missing": (lambda d: _topic(d)["topic_metadata"].pop("name"), "key 'name' missing"),
    "name-int": (lambda d: _topic(d)["topic_metadata"].update(name=5), "topic_metadata.name"),
    "type-list": (lambda d: _topic(d)["topic_metadata"].update(type=["a"]), "topic_metadata.type"),
    "count-string": (lambda d: _topic(d).update(message_count="many"), "[0].message_count"),
    "count-negative": (lambda d: _topic(d).update(message_count=-3), "[0].message_count: -3 is negative"),
    "count-bool": (lambda d: _topic(d).update(message_count=True), "[0].message_count"),
    "count-missing": (lambda d: _topic(d).pop("message_count"), "key 'message_count' missing"),
    "qos-int": (lambda d: _topic(d)["topic_metadata"].update(offered_qos_profiles=5), "offered_qos_profiles"),
    "qos-bad-depth": (lambda d: _topic(d)["topic_metadata"].update(offered_qos_profiles=[{"depth": "deep"}]),
                      "offered_qos_profiles"),
    "qos-bad-yaml": (lambda d: _topic(d)["topic_metadata"].update(offered_qos_profiles="{[{"),
                     "offered_qos_profiles"),
    "duplicate-topic": (lambda d: _info(d)["topics_with_message_count"].append(_topic(d)), "listed twice"),
    "files-string": (lambda d: _info(d).update(relative_file_paths="bag_0.mcap"), "relative_file_paths"),
    "files-int-entry": (lambda d: _info(d).update(relative_file_paths=[5]), "relative_file_paths[0]"),
    "files-empty": (lambda d: _info(d).update(relative_file_paths=[]), "relative_file_paths"),
    "version-string": (lambda d: _info(d).update(version="9"), "version"),
    "version-bool": (lambda d: _info(d).update(version=True), "version"),
    "total-count-string": (lambda d: _info(d).update(message_count="x"), "message_count"),
    "duration-int": (lambda d: _info(d).update(duration=5), "duration"),
    "start-string": (lambda d: _info(d).update(starting_time={"nanoseconds_since_epoch": "x"}),
                     "starting_time"),
    "distro-list": (lambda d: _info(d).update(ros_distro=[1]), "ros_distro"),
    "info-list": (lambda d: d.update(rosbag2_bagfile_information=[1]), "rosbag2_bagfile_information"),
    "document-list": (lambda d: (d.clear(), d.update(rosbag2_bagfile_information="x")),
                      "rosbag2_bagfile_information"),
}


@pytest.mark.parametrize("verb", ("info", "play"))
@pytest.mark.parametrize("case", sorted(MALFORMED))
def test_malformed_metadata_names_the_key(world: dict[str, Path], case: str, verb: str,
                                          capsys: pytest.CaptureFixture[str],
                                          monkeypatch: pytest.MonkeyPatch) -> None:
    """Expected: exit 2, one ``error:`` line naming metadata.yaml and the key; no traceback."""
    bag = world["bag"]
    doc = _meta(bag)
    mutate, key = MALFORMED[case]
    mutate(doc)
    (bag / "metadata.yaml").write_text(yaml.safe_dump(doc, sort_keys=False))
    _no_ros(monkeypatch)
    code, text, _rec = run_tool(verb, bag, capsys)
    assert code == 2, text
    assert text.startswith("error: ") and "metadata.yaml" in text and key in text, text


def test_installed_bag_info_on_malformed_topics_has_no_traceback(
        world: dict[str, Path], ros2_exe: Any) -> None:
    import subprocess

    bag = world["bag"]
    doc = _meta(bag)
    _topic(doc)["topic_metadata"] = "garbage"
    (bag / "metadata.yaml").write_text(yaml.safe_dump(doc))
    for verb in ("info", "play"):
        res = subprocess.run([ros2_exe("arm_supervisor", "bag"), verb, str(bag)], capture_output=True,
                             text=True, timeout=60)
        assert res.returncode == 2 and "Traceback" not in res.stderr, res.stderr
        assert "topics_with_message_count[0].topic_metadata" in res.stderr


@pytest.mark.parametrize("msgtype", ["antigravity/msg/X", "os/path/join", "this/Zen"])
def test_play_does_not_import_a_type_named_by_the_bag(world: dict[str, Path], msgtype: str,
                                                      capsys: pytest.CaptureFixture[str],
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    """A crafted type name decides what ``play`` imports: only installed ROS interface packages."""
    bag = world["bag"]
    doc = _meta(bag)
    for i in range(2):
        _topic(doc, i)["topic_metadata"]["type"] = msgtype
    (bag / "metadata.yaml").write_text(yaml.safe_dump(doc, sort_keys=False))
    _no_ros(monkeypatch)
    for mod in ("antigravity", "this"):
        monkeypatch.delitem(sys.modules, mod, raising=False)
    code, text, _rec = run_tool("play", bag, capsys)
    assert code == 2 and "nothing to play" in text, text
    assert "skipping" in text and ("not imported" in text or "not of the form" in text), text
    assert "antigravity" not in sys.modules and "this" not in sys.modules


def test_writer_refuses_a_dangling_link_as_its_bag_folder(tmp_path: Path) -> None:
    """``bag record -o DIR`` where DIR is a planted link to a folder that does not exist yet."""
    (tmp_path / "run").symlink_to(tmp_path / "elsewhere")
    with pytest.raises(BagError, match="exists already"):
        BagWriter(tmp_path / "run")
    assert not (tmp_path / "elsewhere").exists()
