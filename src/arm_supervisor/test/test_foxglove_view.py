"""The live view without ROS: a real foxglove-sdk server and a real WebSocket client (foxglove.sdk.v1)."""

from __future__ import annotations

import asyncio
import json
import socket
import struct
from pathlib import Path
from typing import Any

import pytest
from bag_samples import STORE, joint_state
from foxglove_proto import decode_frame_transforms

from arm_description.interfaces import DESCRIPTION_TOPIC_TYPES, ROBOT_DESCRIPTION, TOPIC_TYPES
from arm_supervisor.foxglove_view import LiveView, LiveViewError, check_host, package_asset, view_topics

TOPICS = view_topics(TOPIC_TYPES, [(ROBOT_DESCRIPTION, DESCRIPTION_TOPIC_TYPES[ROBOT_DESCRIPTION][0])])


def test_topics_are_every_armlab_topic_but_clock_plus_the_description() -> None:
    assert "/clock" not in TOPICS and TOPICS["/robot_description"] == "std_msgs/msg/String"
    assert {"/joint_states", "/arm/reference", "/arm/command", "/arm/fem/feedforward", "/arm/dbm/feedforward",
            "/arm/status"} <= set(TOPICS)


@pytest.mark.parametrize("host", ["10.0.0.1", "0.0.0.0", "192.168.1.2", "::", "example.org"])
def test_only_loopback_is_served(host: str) -> None:
    with pytest.raises(LiveViewError, match=repr(host)):
        LiveView({}, host=host, port=0)


def test_loopback_hosts_are_accepted() -> None:
    assert [check_host(h) for h in ("127.0.0.1", "127.0.0.2", "::1", "localhost")]


def test_a_port_in_use_or_out_of_range_is_a_clear_error() -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        with pytest.raises(LiveViewError, match=f"127.0.0.1:{port}.*in use"):
            LiveView({}, port=port)
    with pytest.raises(LiveViewError, match="port 70000"):
        LiveView({}, port=70000)


def test_package_assets_come_from_share_only(tmp_path: Path) -> None:
    share = tmp_path / "share" / "pkg"
    (share / "urdf").mkdir(parents=True)
    (share / "urdf" / "a.urdf").write_text("<robot/>")
    (tmp_path / "secret").write_text("no")
    env = {"AMENT_PREFIX_PATH": str(tmp_path)}
    assert package_asset("package://pkg/urdf/a.urdf", env) == b"<robot/>"
    assert package_asset("package://pkg/../../secret", env) is None
    assert package_asset("package://pkg/urdf/missing", env) is None
    assert package_asset("file:///etc/passwd", env) is None
    assert package_asset("package://other/x", env) is None


async def _client(view: LiveView, feed: Any) -> dict[str, Any]:
    import websockets

    got: dict[str, Any] = {"tf": [], "js": [], "time": []}
    async with websockets.connect(view.url(), subprotocols=["foxglove.sdk.v1"]) as ws:
        info = json.loads(await ws.recv())
        adv = json.loads(await ws.recv())
        got["info"], got["channels"] = info, {c["topic"]: c for c in adv["channels"]}
        ids = {got["channels"]["/tf"]["id"]: "tf", got["channels"]["/joint_states"]["id"]: "js"}
        subs = [{"id": cid, "channelId": cid} for cid in ids]
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
        await asyncio.sleep(0.3)  # the server registers the subscription
        feed()
        while len(got["tf"]) < 3 or len(got["js"]) < 3:
            frame = await asyncio.wait_for(ws.recv(), 5)
            if isinstance(frame, bytes) and frame[0] == 1:
                got[ids[struct.unpack_from("<I", frame, 1)[0]]].append(frame[13:])
            elif isinstance(frame, bytes) and frame[0] == 2:
                got["time"].append(struct.unpack_from("<Q", frame, 1)[0])
    return got


def test_joint_states_become_frame_transforms_for_a_real_client() -> None:
    view = LiveView(TOPICS, port=0)
    try:
        def feed() -> None:
            bad = joint_state(9)
            bad.name = ["slew"]
            bad.position = bad.position[:1]
            view.feed("/joint_states", bytes(STORE.serialize_cdr(bad, "sensor_msgs/msg/JointState")))
            for k in range(3):
                view.feed("/joint_states", bytes(STORE.serialize_cdr(joint_state(k),
                                                                     "sensor_msgs/msg/JointState")))
            view.feed("/joint_states", bytes(STORE.serialize_cdr(joint_state(3),
                                                                 "sensor_msgs/msg/JointState")))

        got = asyncio.run(_client(view, feed))
    finally:
        view.close()
    assert got["info"]["op"] == "serverInfo"
    assert got["channels"]["/tf"]["schemaName"] == "foxglove.FrameTransforms"
    assert view.skipped == 1 and view.tf_messages == 4
    js0 = STORE.deserialize_cdr(got["js"][1], "sensor_msgs/msg/JointState")  # [0] is the bad one
    assert list(js0.position) == list(joint_state(0).position)
    tfs = decode_frame_transforms(got["tf"][0])
    slew = next(t for t in tfs if t["child"] == "slew_link")
    assert slew["parent"] == "paper_world" and slew["q"] == (0.0, 0.0, 0.0, 1.0)  # θ1 = 0 at k = 0
    assert got["time"][:3] == sorted(got["time"][:3])


def test_robot_description_is_resent_for_late_subscribers(monkeypatch: pytest.MonkeyPatch) -> None:
    """The protocol has no latching: a client subscribing after the URDF was fed still gets it."""
    import websockets

    from arm_supervisor import foxglove_view

    monkeypatch.setattr(foxglove_view, "DESCRIPTION_RESEND", 0.05)
    text = "<robot name='x'/>"
    data = bytes(STORE.serialize_cdr(STORE.types["std_msgs/msg/String"](data=text), "std_msgs/msg/String"))
    view = LiveView(TOPICS, port=0)

    async def client() -> bytes:
        async with websockets.connect(view.url(), subprotocols=["foxglove.sdk.v1"]) as ws:
            await ws.recv()
            adv = {c["topic"]: c["id"] for c in json.loads(await ws.recv())["channels"]}
            await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                {"id": 1, "channelId": adv["/robot_description"]}]}))
            while True:
                view.tick()
                try:
                    frame = await asyncio.wait_for(ws.recv(), 0.1)
                except TimeoutError:
                    continue
                if isinstance(frame, bytes) and frame[0] == 1:
                    return bytes(frame[13:])

    try:
        view.feed("/robot_description", data)  # before any client: lost without the re-send
        got = asyncio.run(asyncio.wait_for(client(), 10))
    finally:
        view.close()
    assert STORE.deserialize_cdr(got, "std_msgs/msg/String").data == text
