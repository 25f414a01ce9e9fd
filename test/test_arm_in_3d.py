"""The arm in ROS tools: ``graph --foxglove`` watched by a real Foxglove WebSocket client, then its bag.

One real run of the whole graph (lockstep physics sim, the paper's move) with the live view on a
free loopback port. A client speaking the Foxglove WebSocket protocol (Python ``websockets`` with
the ``foxglove.sdk.v1`` subprotocol, the one foxglove-sdk's server speaks) connects while the graph
starts, receives ``serverInfo`` and the advertised channels, subscribes, fetches the URDF asset and
collects messages during the move. Then the bag of the same run must hold ``/robot_description``
(the installed URDF) and one ``/tf`` per ``/joint_states`` whose transforms compose to eq. (1)
rotated into REP 103 -- and the live /tf the client received must say the same.
"""

from __future__ import annotations

import asyncio
import json
import socket
import struct
import subprocess
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from foxglove_proto import decode_frame_transforms
from systest import exe, read_bag

from arm_description import frames
from arm_description import kinematics as kin
from arm_description.params import load_arm
from arm_description.urdf import installed_urdf_path

pytestmark = pytest.mark.ros

ARM = load_arm()
SUBPROTOCOL = "foxglove.sdk.v1"
#: channels that carry messages during a move (/arm/command is advertised too, but only identify's
#: direct input publishes it: the move's servo runs in the bridge)
WANTED = ("/tf", "/joint_states", "/arm/reference", "/arm/fem/feedforward",
          "/arm/dbm/feedforward", "/arm/status", "/robot_description")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _compose(transforms: list[tuple[str, str, Any, Any]], child: str = "tool0") -> np.ndarray:
    tree = [frames.Transform(p, c, tuple(t), tuple(q)) for p, c, t, q in transforms]
    return frames.chain_matrix(tree, child)


def _rep103_fk(theta: Any) -> np.ndarray:
    T = kin.fk_transform(np.asarray(theta, dtype=float), ARM)
    out = np.eye(4)
    out[:3, :3] = frames.R_REP103 @ T[:3, :3]
    out[:3, 3] = frames.R_REP103 @ T[:3, 3]
    return out


# ----------------------------------------------------------------------------- the client


async def _watch(port: int, proc: subprocess.Popen[Any], deadline: float) -> dict[str, Any]:
    import websockets

    ws = None
    while ws is None:
        if time.monotonic() > deadline or proc.poll() is not None:
            raise AssertionError("the live view never accepted a connection")
        try:
            ws = await websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL],
                                          max_size=None, open_timeout=2)
        except (OSError, websockets.exceptions.WebSocketException):  # not listening yet
            await asyncio.sleep(0.2)
    got: dict[str, Any] = {"subprotocol": ws.subprotocol, "server_info": None, "channels": {},
                           "messages": {}, "asset": None, "times": []}
    sub_topic: dict[int, str] = {}
    next_sub = 1
    asked_asset = False
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            try:
                frame = await asyncio.wait_for(ws.recv(), timeout=0.5)
            except TimeoutError:
                continue
            except websockets.ConnectionClosed:  # the graph ended and stopped the server
                break
            if isinstance(frame, str):
                msg = json.loads(frame)
                if msg["op"] == "serverInfo":
                    got["server_info"] = msg
                elif msg["op"] == "advertise":
                    subs = []
                    for ch in msg["channels"]:
                        got["channels"][ch["topic"]] = ch
                        if ch["topic"] in WANTED:
                            sub_topic[next_sub] = ch["topic"]
                            subs.append({"id": next_sub, "channelId": ch["id"]})
                            next_sub += 1
                    if subs:
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                    if not asked_asset:
                        await ws.send(json.dumps({"op": "fetchAsset", "requestId": 7,
                                                  "uri": "package://arm_description/urdf/armlab_arm.urdf"}))
                        asked_asset = True
                continue
            op = frame[0]
            if op == 1:  # message data: subscription id u32, log time u64, payload
                sid, = struct.unpack_from("<I", frame, 1)
                got["messages"].setdefault(sub_topic[sid], []).append(bytes(frame[13:]))
            elif op == 2:  # server time
                got["times"].append(struct.unpack_from("<Q", frame, 1)[0])
            elif op == 4:  # fetch asset response
                rid, status, elen = struct.unpack_from("<IBI", frame, 1)
                got["asset"] = (rid, status, bytes(frame[10:10 + elen]).decode(), bytes(frame[10 + elen:]))
    finally:
        await ws.close()
    return got


@pytest.fixture(scope="module")
def live_run(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """One graph run with --foxglove and a client watching it (shared by the checks below)."""
    import contextlib
    import os
    import signal

    from arm_description.rosenv import network_env_problem

    env = dict(os.environ)
    problem = network_env_problem(env)
    if problem is not None:
        pytest.fail(f"refusing to start a ROS process: {problem}", pytrace=False)
    env.update({"PYTHONUNBUFFERED": "1", "MPLBACKEND": "Agg"})
    out = tmp_path_factory.mktemp("live") / "run"
    port = _free_port()
    log = out.parent / "graph.txt"
    with open(log, "w") as f:
        proc = subprocess.Popen([exe("arm_supervisor", "graph"), "--out", str(out), "--no-compare",
                                 "--foxglove", "--foxglove-port", str(port)],
                                env=env, stdout=f, stderr=subprocess.STDOUT, text=True,
                                start_new_session=True)
        try:
            got = asyncio.run(_watch(port, proc, time.monotonic() + 150))
            proc.wait(timeout=60)
        finally:
            if proc.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
    got.update({"out": out, "returncode": proc.returncode, "text": log.read_text(), "port": port})
    return got


def test_graph_with_foxglove_runs_the_move(live_run: dict[str, Any]) -> None:
    text = live_run["text"]
    assert live_run["returncode"] == 0, text[-5000:]
    assert f"foxglove: serving ws://localhost:{live_run['port']}" in text
    assert "[graph] foxglove_bridge: exit 0 after SIGINT" in text, text[-3000:]
    assert "[graph] description_publisher: exit 0 after SIGINT" in text, text[-3000:]


def test_client_gets_server_info_channels_and_messages_during_the_move(live_run: dict[str, Any]) -> None:
    assert live_run["subprotocol"] == SUBPROTOCOL
    info = live_run["server_info"]
    assert info is not None and info["name"] == "armlab" and "time" in info["capabilities"]
    chans = live_run["channels"]
    assert chans["/tf"]["schemaName"] == "foxglove.FrameTransforms" and chans["/tf"]["encoding"] == "protobuf"
    for topic, typ in (("/joint_states", "sensor_msgs/msg/JointState"),
                       ("/arm/reference", "trajectory_msgs/msg/JointTrajectory"),
                       ("/arm/command", "sensor_msgs/msg/JointState"),
                       ("/arm/fem/feedforward", "sensor_msgs/msg/JointState"),
                       ("/arm/dbm/feedforward", "sensor_msgs/msg/JointState"),
                       ("/arm/status", "diagnostic_msgs/msg/DiagnosticArray"),
                       ("/robot_description", "std_msgs/msg/String")):
        assert (chans[topic]["schemaName"], chans[topic]["encoding"], chans[topic]["schemaEncoding"]) == (
            typ, "cdr", "ros2msg"), topic
    msgs = live_run["messages"]
    for topic in WANTED:
        assert msgs.get(topic), f"no {topic} message reached the client"
    assert len(msgs["/joint_states"]) >= 81 and len(msgs["/tf"]) >= 81  # the move has 81 samples
    assert len(live_run["times"]) >= 81 and live_run["times"] == sorted(live_run["times"])


def test_live_transforms_are_eq1_of_the_live_joint_states(live_run: dict[str, Any]) -> None:
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    joints = {}
    for raw in live_run["messages"]["/joint_states"]:
        js = store.deserialize_cdr(raw, "sensor_msgs/msg/JointState")
        joints[(js.header.stamp.sec, js.header.stamp.nanosec)] = dict(zip(js.name, js.position))
    positions = [tuple(j.values()) for j in joints.values()]
    assert len(set(positions)) > 20, "the arm did not move while the client watched"
    checked = 0
    for raw in live_run["messages"]["/tf"]:
        tfs = decode_frame_transforms(raw)
        assert {t["child"] for t in tfs} == set(frames.frame_names(ARM)[1:])
        stamp = tfs[0]["stamp"]
        if stamp not in joints:
            continue
        theta = [joints[stamp][n] for n in ("slew", "shoulder", "elbow", "wrist")]
        m = _compose([(t["parent"], t["child"], t["t"], t["q"]) for t in tfs])
        np.testing.assert_allclose(m, _rep103_fk(theta), atol=1e-9)
        checked += 1
    assert checked >= 0.9 * len(live_run["messages"]["/tf"])


def test_urdf_served_as_asset_and_channel(live_run: dict[str, Any]) -> None:
    from rosbags.typesys import Stores, get_typestore

    urdf = installed_urdf_path()
    assert urdf is not None
    assert live_run["asset"] == (7, 0, "", urdf.read_bytes())
    store = get_typestore(Stores.ROS2_JAZZY)
    desc = store.deserialize_cdr(live_run["messages"]["/robot_description"][0], "std_msgs/msg/String")
    assert desc.data == urdf.read_text()


def test_bag_holds_robot_description_and_tf_equal_to_fk(live_run: dict[str, Any]) -> None:
    msgs = read_bag(live_run["out"] / "bag")
    urdf = installed_urdf_path()
    assert urdf is not None
    (_, desc), = msgs["/robot_description"]
    assert desc.data == urdf.read_text()
    (_, static), = msgs["/tf_static"]
    assert len(msgs["/tf"]) == len(msgs["/joint_states"]) >= 81
    for (t_tf, tf), (t_js, js) in zip(msgs["/tf"], msgs["/joint_states"]):
        assert t_tf == t_js
        assert all(tr.header.stamp == js.header.stamp for tr in tf.transforms)
        parts = [(tr.header.frame_id, tr.child_frame_id,
                  (tr.transform.translation.x, tr.transform.translation.y, tr.transform.translation.z),
                  (tr.transform.rotation.x, tr.transform.rotation.y, tr.transform.rotation.z,
                   tr.transform.rotation.w)) for tr in [*static.transforms, *tf.transforms]]
        theta = [dict(zip(js.name, js.position))[n] for n in ("slew", "shoulder", "elbow", "wrist")]
        np.testing.assert_allclose(_compose(parts), _rep103_fk(theta), atol=1e-9)
    meta = (live_run["out"] / "bag" / "metadata.yaml").read_text()
    assert "name: /tf\n        type: tf2_msgs/msg/TFMessage" in meta
    assert "name: /robot_description\n        type: std_msgs/msg/String" in meta


@pytest.mark.parametrize("args, message", [
    (["-p", "host:=10.0.0.1"], "host '10.0.0.1': the live view serves loopback only"),
    (["-p", "port:=70000"], "port 70000: must lie in 0..65535"),
    (["-p", "port:=eight"], "port"),
])
def test_bridge_refuses_bad_parameters_with_exit_2(ros_process: Any, ros2_exe: Any, args: list[str],
                                                   message: str) -> None:
    proc = ros_process([ros2_exe("arm_supervisor", "foxglove_bridge"), "--ros-args", *args])
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 2, out
    assert f"error: foxglove_bridge: {message}" in out or (message == "port" and "error:" in out), out
    assert "Traceback" not in out


def test_description_publisher_refuses_a_missing_file(ros_process: Any, ros2_exe: Any,
                                                      tmp_path: Path) -> None:
    proc = ros_process([ros2_exe("arm_description", "description_publisher"), "--ros-args",
                        "-p", f"urdf_file:={tmp_path / 'none.urdf'}"])
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 2, out
    assert "error: description_publisher: parameter urdf_file" in out and "cannot be read" in out, out
