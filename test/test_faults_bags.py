"""Fault tests: truncated, corrupt and incomplete bags given to replay, compare and identify.

The bags are copies of the recorded runs that ship in ``bags/`` (the paper's move on the physics
sim, and the 2000-sample identification run), damaged in four ways:

* ``truncated``: the MCAP file cut at 60 % of its length (a writer that died: no summary, no footer);
* ``corrupt``: 64 bytes in the middle of the largest chunk overwritten with garbage (damaged data);
* ``empty``: the MCAP file has 0 bytes;
* ``no-metadata``: ``metadata.yaml`` is missing.

Expected for ``bag play`` (replay), ``compare`` and ``dbm_identify`` on each: exit status 2, an
``error: ...`` line on stderr that names the bag file, no Python traceback, nothing published or
written (``compare``/``dbm_identify`` write no output file). As a control each tool first succeeds
on the undamaged copy. ``bag reindex`` is the documented repair of a truncated bag: after it the
truncated copy is readable (with fewer messages, none invented).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path
from typing import Any

import pytest
from systest import exe

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[1]
MOVE_BAG = ROOT / "bags" / "paper_move_physics" / "bag"
IDENT_BAG = ROOT / "bags" / "identify_physics" / "bag"
DAMAGES = ("truncated", "corrupt", "empty", "no-metadata")
TOOLS = ("play", "compare", "identify")


def _middle_of_largest_chunk(data: bytes) -> int:
    """Byte offset of the middle of the largest Chunk record's payload (the recorded messages).

    Garbage there damages recorded data; garbage in an index record between chunks would not
    (readers that scan the chunks in order do not need the indexes).
    """
    pos, best, best_len = 8, -1, 0
    while pos + 9 <= len(data):
        op = data[pos]
        length = int.from_bytes(data[pos + 1 : pos + 9], "little")
        if op == 0x06 and length > best_len:
            best, best_len = pos + 9, length
        if op == 0x0F or length > len(data):  # DataEnd: the summary follows
            break
        pos += 9 + length
    assert best > 0 and best_len > 200, "no chunk found in the MCAP file"
    return best + best_len // 2


def damage(src: Path, dst: Path, how: str) -> Path:
    """Copy the bag directory ``src`` to ``dst`` and damage it ``how``; return the mcap file."""
    shutil.copytree(src, dst)
    mcap = next(dst.glob("*.mcap"))
    data = mcap.read_bytes()
    if how == "truncated":
        mcap.write_bytes(data[: int(len(data) * 0.6)])
    elif how == "corrupt":
        mid = _middle_of_largest_chunk(data)
        mcap.write_bytes(data[:mid] + bytes((i * 37 + 11) % 256 for i in range(64)) + data[mid + 64 :])
    elif how == "empty":
        mcap.write_bytes(b"")
    elif how == "no-metadata":
        (dst / "metadata.yaml").unlink()
    elif how != "intact":
        raise ValueError(how)
    return mcap


def _command(tool: str, bag: Path, out: Path) -> list[str]:
    if tool == "play":
        return [exe("arm_supervisor", "bag"), "play", str(bag), "--rate", "20"]
    if tool == "compare":
        return [exe("arm_supervisor", "compare"), str(bag), "--out", str(out)]
    # the options `identify` fitted the shipped run with (identify.json): motor coordinates, the
    # trim phase skipped, the gravity term and the pole fixed at 1 on the gravity-loaded joints
    info = json.loads((IDENT_BAG.parent / "identify.json").read_text(encoding="utf-8"))
    joints = ",".join(info["gravity_joints"])
    return [exe("arm_dbm_model", "dbm_identify"), str(bag), "--out", str(out), "--coordinates", "motor",
            "--skip", str(int(info["fit_start"])), "--gravity", joints, "--integrator", joints]


@pytest.fixture(scope="module")
def outcomes(
    tmp_path_factory: pytest.TempPathFactory,
) -> dict[tuple[str, str], tuple[int | None, str, Path, Path]]:
    """Run every (tool, damage) pair and the intact controls at once."""
    from arm_description.rosenv import network_env_problem

    for bag in (MOVE_BAG, IDENT_BAG):
        assert (bag / "metadata.yaml").is_file(), f"shipped bag {bag} missing (bags/make_bags.sh makes it)"
    env = dict(os.environ)
    problem = network_env_problem(env)
    if problem is not None:
        pytest.fail(f"refusing to start a ROS process: {problem}", pytrace=False)
    env.update({"PYTHONUNBUFFERED": "1", "MPLBACKEND": "Agg"})
    tmp = tmp_path_factory.mktemp("bags")
    procs = {}
    for tool in TOOLS:
        for how in ("intact", *DAMAGES):
            src = IDENT_BAG if tool == "identify" else MOVE_BAG
            bag = tmp / f"{tool}-{how}" / "bag"
            bag.parent.mkdir()
            mcap = damage(src, bag, how)
            out = bag.parent / ("models.yaml" if tool == "identify" else "report")
            procs[(tool, how)] = (
                subprocess.Popen(
                    _command(tool, bag, out),
                    env=env,
                    stdout=subprocess.PIPE,
                    stderr=subprocess.PIPE,
                    text=True,
                    start_new_session=True,
                ),
                mcap,
                out,
            )
    results: dict[tuple[str, str], tuple[int | None, str, Path, Path]] = {}
    for key, (p, mcap, out) in procs.items():
        try:
            so, se = p.communicate(timeout=120)
        except subprocess.TimeoutExpired:
            p.kill()
            so, se = p.communicate()
            results[key] = (None, so + se, mcap, out)
            continue
        results[key] = (p.returncode, se + "\n--stdout--\n" + so, mcap, out)
    return results


@pytest.mark.parametrize("tool", TOOLS)
def test_tool_accepts_the_intact_bag(tool: str, outcomes: dict[Any, Any]) -> None:
    """Control: the undamaged copy works (so the errors below are about the damage)."""
    code, text, _mcap, _out = outcomes[(tool, "intact")]
    assert code == 0, text[-3000:]


@pytest.mark.parametrize("how", DAMAGES)
@pytest.mark.parametrize("tool", TOOLS)
def test_damaged_bag_gives_a_precise_error_and_exit_2(tool: str, how: str, outcomes: dict[Any, Any]) -> None:
    """Expected: exit 2, ``error:`` naming the bag's file, no traceback, no output written."""
    code, text, mcap, out = outcomes[(tool, how)]
    assert code is not None, f"{tool} hung on a {how} bag:\n{text[-2000:]}"
    assert "Traceback" not in text, text[-3000:]
    assert code == 2, f"{tool} on a {how} bag: exit {code}\n{text[-3000:]}"
    err = text.split("--stdout--")[0]
    assert "error:" in err, text[-2000:]
    named = mcap.name if how != "no-metadata" else "metadata.yaml"
    assert named in err or str(mcap.parent) in err, f"the error does not name the bag/file:\n{err[-2000:]}"
    assert not out.exists(), f"{tool} wrote {out} from a {how} bag"


def test_reindex_repairs_the_truncated_bag_without_inventing_messages(tmp_path: Path) -> None:
    """Expected: ``bag reindex`` makes the truncated bag readable; a prefix of the original survives."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    bag = tmp_path / "bag"
    damage(MOVE_BAG, bag, "truncated")
    res = subprocess.run(
        [exe("arm_supervisor", "bag"), "reindex", str(bag)], capture_output=True, text=True, timeout=60
    )
    assert res.returncode == 0, res.stdout + res.stderr
    store = get_typestore(Stores.ROS2_JAZZY)

    def stamps(path: Path) -> list[tuple[str, int]]:
        with AnyReader([path], default_typestore=store) as reader:
            return [(c.topic, t) for c, t, _ in reader.messages()]

    full, repaired = stamps(MOVE_BAG), stamps(bag)
    assert 0 < len(repaired) < len(full)
    assert set(repaired) <= set(full)
