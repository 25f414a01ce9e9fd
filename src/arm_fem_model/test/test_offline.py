"""``fem_offline``: planned-trajectory files and MCAP bags in, CSV out; errors are precise."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np

from arm_description.interfaces import JOINT_NAMES, REFERENCE, resolve
from arm_description.trajectory_file import save_trajectory
from arm_fem_model import offline
from arm_fem_model.feedforward import FemFeedforward


def read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    with path.open(encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array(rows[1:], dtype=float)


def write_bag(path: Path, samples: list[tuple[int, list[str], list[Any]]],
              topic: str = resolve(REFERENCE)) -> Path:
    """Write a rosbag2 (version 9, MCAP) with JointTrajectory messages: (stamp_ns, names, points)."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    T = ts.types
    msgtype = "trajectory_msgs/msg/JointTrajectory"
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection(topic, msgtype, typestore=ts)
        for stamp, names, points in samples:
            pts = [T["trajectory_msgs/msg/JointTrajectoryPoint"](
                positions=np.array(p[0], dtype=np.float64), velocities=np.array(p[1], dtype=np.float64),
                accelerations=np.array(p[2], dtype=np.float64), effort=np.array([], dtype=np.float64),
                time_from_start=T["builtin_interfaces/msg/Duration"](sec=0, nanosec=0)) for p in points]
            msg = T[msgtype](
                header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](
                    sec=stamp // 1_000_000_000, nanosec=stamp % 1_000_000_000), frame_id=""),
                joint_names=names, points=pts)
            writer.write(conn, stamp, ts.serialize_cdr(msg, msgtype))
    return path


def test_columns() -> None:
    cols = offline.columns()
    assert cols[0] == "time" and len(cols) == 13
    assert cols[1:5] == [f"tq_{n}" for n in JOINT_NAMES] and cols[-1] == "u_wrist"


def test_planned_trajectory_file(  # type: ignore[no-untyped-def]
        arm, paper_move, tmp_path: Path, capsys) -> None:
    src = save_trajectory(paper_move, tmp_path / "move.csv")
    out = tmp_path / "fem.csv"
    assert offline.run([str(src), "--out", str(out), "--torque-constant", "printed"]) == 0
    header, data = read_csv(out)
    assert header == offline.columns() and data.shape == (81, 13)
    ref = FemFeedforward(arm, torque_constant="printed").batch(paper_move.q, paper_move.qd, paper_move.qdd)
    assert np.array_equal(data[:, 0], paper_move.t)
    assert np.allclose(data[:, 1:5], ref.torque_q, rtol=0, atol=0)
    assert np.allclose(data[:, 5:9], ref.voltage, rtol=0, atol=0)
    assert np.allclose(data[:, 9:13], ref.u, rtol=0, atol=0)
    meta = json.loads(offline.meta_path(out).read_text())
    assert meta["torque_constant"] == "printed" and meta["supply_voltage"] == 12.0
    assert meta["samples"] == 81 and meta["saturated_samples"]["shoulder"] > 0
    assert "saturated samples per joint" in capsys.readouterr().out


def test_mcap_bag(arm, paper_move, tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    names = list(JOINT_NAMES)
    base = 1_700_000_000_000_000_000
    samples: list[tuple[int, list[str], list[Any]]] = []
    for k in range(0, 81, 4):
        samples.append((base + k * 40_000_000, names,
                        [(paper_move.q[k].tolist(), paper_move.qd[k].tolist(), paper_move.qdd[k].tolist())]))
    bad = (base + 17 * 40_000_000, names, [([0.0, float("nan"), 0.0, 0.0], [0.0] * 4, [0.0] * 4)])
    samples.insert(5, bad)
    bag = write_bag(tmp_path / "run", samples)
    out = tmp_path / "fem.csv"
    assert offline.run([str(bag), "--out", str(out), "--supply-voltage", "24", "--payload-mass", "0.2"]) == 0
    err = capsys.readouterr().err
    assert "message 5" in err and "must be finite" in err
    _header, data = read_csv(out)
    good = [s for s in samples if s is not bad]
    assert data.shape == (len(good), 13)
    assert np.allclose(data[:, 0], [s[0] * 1e-9 for s in good], rtol=0, atol=1e-6)
    ff = FemFeedforward(arm, supply_voltage=24.0, payload_mass=0.2)
    for row, (_, _, pts) in zip(data, good):
        s = ff.sample(*pts[0])
        assert np.allclose(row[1:5], s.torque_q, rtol=1e-13, atol=1e-13)
        assert np.allclose(row[5:9], s.voltage, rtol=1e-13, atol=1e-12)
        assert np.allclose(row[9:13], s.u, rtol=1e-13, atol=1e-11)
    # the bare .mcap file inside the bag directory reads the same
    mcap = next(bag.glob("*.mcap"))
    out2 = tmp_path / "fem2.csv"
    args = ["--supply-voltage", "24", "--payload-mass", "0.2"]
    assert offline.run([str(mcap), "--out", str(out2), *args]) == 0
    assert np.array_equal(read_csv(out2)[1], data)
    meta = json.loads(offline.meta_path(out).read_text())
    assert meta["input_kind"] == "rosbag2" and meta["skipped"] == 1 and meta["payload_mass"] == 0.2


def test_errors(arm, paper_move, tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    out = str(tmp_path / "o.csv")

    def fails(args: list[str], *needles: str) -> None:
        assert offline.run([*args, "--out", out]) == 2
        err = capsys.readouterr().err
        assert err.startswith("error: ")
        for n in needles:
            assert n in err, (n, err)

    fails([str(tmp_path / "nothing")], "no such file")
    junk = tmp_path / "junk.txt"
    junk.write_text("hello\n")
    fails([str(junk)], "unknown input")
    traj = save_trajectory(paper_move, tmp_path / "t.csv")
    lines = traj.read_text().splitlines()
    broken = tmp_path / "broken.csv"
    broken.write_text("\n".join([*lines[:10], lines[10][:len(lines[10]) // 2]]) + "\n")
    fails([str(broken)], "broken.csv", "line")
    names = list(JOINT_NAMES)
    pts = [(paper_move.q[0].tolist(), paper_move.qd[0].tolist(), paper_move.qdd[0].tolist())]
    bag = write_bag(tmp_path / "bag", [(k * 40_000_000, names, pts) for k in range(200)])
    mcap = next(bag.glob("*.mcap"))
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) // 2])
    fails([str(bag)], "cannot read the bag")
    other = write_bag(tmp_path / "other", [(0, names, pts)], topic="/something_else")
    fails([str(other)], "no messages on /arm/reference", "/something_else")
    allbad = write_bag(tmp_path / "allbad", [(0, ["a", "b", "c", "d"], pts)])
    fails([str(allbad)], "no usable", "joint_names")
    (tmp_path / "emptydir").mkdir()
    fails([str(tmp_path / "emptydir")], "no metadata.yaml")
    fails([str(traj), "--torque-constant", "printed", "--supply-voltage", "-3"], "supply_voltage")
    assert offline.run([str(traj), "--out", str(tmp_path / "no" / "dir" / "o.csv")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_installed_tool_runs_without_ros(  # type: ignore[no-untyped-def]
        ros2_exe, paper_move, tmp_path: Path) -> None:
    """The installed console script, in a plain environment (no ROS process anywhere)."""
    exe = ros2_exe("arm_fem_model", "fem_offline")
    src = save_trajectory(paper_move, tmp_path / "move.csv")
    res = subprocess.run([exe, str(src), "--out", str(tmp_path / "x.csv")], capture_output=True, text=True,
                         timeout=60)
    assert res.returncode == 0, res.stderr
    assert read_csv(tmp_path / "x.csv")[1].shape == (81, 13)
    res = subprocess.run([exe, str(tmp_path / "missing.mcap"), "--out", str(tmp_path / "y.csv")],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and res.stderr.startswith("error: ") and "Traceback" not in res.stderr


def test_maths_modules_do_not_import_rclpy() -> None:
    code = ("import sys; sys.modules['rclpy'] = None\n"
            "import arm_fem_model.element, arm_fem_model.assembly, arm_fem_model.dynamics\n"
            "import arm_fem_model.motor, arm_fem_model.feedforward, arm_fem_model.reference\n"
            "import arm_fem_model.offline\n"
            "print('ok')\n")
    root = Path(__file__).resolve().parents[3]
    env_path = [str(root / "src" / "arm_fem_model"), str(root / "src" / "arm_description")]
    import os

    env = dict(os.environ, PYTHONPATH=os.pathsep.join([*env_path, os.environ.get("PYTHONPATH", "")]))
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=60)
    assert res.returncode == 0 and res.stdout.strip() == "ok", res.stderr
