"""/tf and /tf_static synthesised from /joint_states into a real MCAP bag (arm_supervisor.tfbag)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from bag_samples import STORE, joint_state
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from arm_description import frames
from arm_description import kinematics as kin
from arm_description.params import load_arm
from arm_supervisor import tfbag
from arm_supervisor.bag.msgdefs import SEPARATOR, message_definition
from arm_supervisor.bag.writer import BagWriter

ARM = load_arm()
N = 60


def _cdr(msg: Any) -> bytes:
    return bytes(STORE.serialize_cdr(msg, "sensor_msgs/msg/JointState"))


def _matrix(tr: Any) -> np.ndarray:
    t, r = tr.transform.translation, tr.transform.rotation
    return frames.Transform(tr.header.frame_id, tr.child_frame_id, (t.x, t.y, t.z),
                            (r.x, r.y, r.z, r.w)).matrix()


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("tf") / "bag"
    w = BagWriter(out)
    w.add_topic("/joint_states", "sensor_msgs/msg/JointState")
    synth = tfbag.TfSynthesizer(w, ARM)
    for k in range(N):
        data = _cdr(joint_state(k))
        w.write("/joint_states", 1000 + k, data)
        assert synth.on_message("/joint_states", 1000 + k, data, 1000 + k)
    bad = joint_state(0)
    bad.name = ["slew", "shoulder", "elbow"]
    bad.position = np.array([0.0, 0.0, 0.0])
    w.write("/joint_states", 2000, _cdr(bad))
    assert not synth.on_message("/joint_states", 2000, _cdr(bad))
    assert not synth.on_message("/joint_states", 2001, b"\x00\x01garbage")
    assert not synth.on_message("/arm/command", 2002, _cdr(joint_state(1)))
    assert (synth.written, synth.skipped) == (N, 2) and synth.last_problem
    w.close()
    return out


def test_schema_is_rosbag2s_concatenation() -> None:
    enc, text = tfbag.tfmessage_definition()
    ts_enc, ts_text = message_definition("geometry_msgs/msg/TransformStamped")
    assert (enc, ts_enc) == ("ros2msg", "ros2msg")
    assert text == ("geometry_msgs/TransformStamped[] transforms\n\n" + SEPARATOR
                    + "MSG: geometry_msgs/TransformStamped\n" + ts_text)
    # depth first, each level's dependencies in sorted order (rosbag2 keeps them in a std::set)
    assert [ln for ln in text.splitlines() if ln.startswith("MSG: ")] == [
        "MSG: geometry_msgs/TransformStamped", "MSG: geometry_msgs/Transform",
        "MSG: geometry_msgs/Quaternion", "MSG: geometry_msgs/Vector3", "MSG: std_msgs/Header",
        "MSG: builtin_interfaces/Time"]
    assert get_typestore(Stores.ROS2_JAZZY).hash_rihs01(tfbag.TFMESSAGE) == tfbag.TFMESSAGE_HASH


def test_tf_in_the_bag_equals_eq1_for_every_joint_state(bag: Path) -> None:
    got: dict[str, list[Any]] = {}
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        for conn, t, raw in reader.messages():
            got.setdefault(conn.topic, []).append((t, reader.deserialize(raw, conn.msgtype)))
    assert len(got["/tf"]) == N and len(got["/tf_static"]) == 1
    static = got["/tf_static"][0][1].transforms
    assert {(s.header.frame_id, s.child_frame_id) for s in static} == {
        ("base_link", "paper_world"), ("wrist_link", "payload"), ("payload", "tool0")}
    for k, ((t, tf), (tj, js)) in enumerate(zip(got["/tf"], got["/joint_states"])):
        assert t == tj == 1000 + k
        assert all(tr.header.stamp == js.header.stamp for tr in tf.transforms)
        by_child = {tr.child_frame_id: tr for tr in [*static, *tf.transforms]}
        assert set(by_child) == set(frames.frame_names(ARM)[1:])
        # compose base_link -> tool0 from the bag's own transforms; compare with eq. (1) rotated
        m = np.eye(4)
        frame = "tool0"
        while frame != "base_link":
            tr = by_child[frame]
            m = _matrix(tr) @ m
            frame = tr.header.frame_id
        expected = kin.fk_transform(js.position, ARM)
        np.testing.assert_allclose(m[:3, :3], frames.R_REP103 @ expected[:3, :3], atol=1e-12)
        np.testing.assert_allclose(m[:3, 3], frames.R_REP103 @ expected[:3, 3], atol=1e-12)


def test_tf_decodes_from_the_bags_own_schema_alone(bag: Path) -> None:
    """What a Foxglove-style decoder does: types from the MCAP schema only (no tf2_msgs installed)."""
    from mcap.reader import make_reader

    with open(next(bag.glob("*.mcap")), "rb") as f:  # the mcap library's reader, not armlab's
        msgs = [(s, c, m) for s, c, m in make_reader(f).iter_messages() if c.topic == "/tf"]
    assert len(msgs) == N
    schema = msgs[0][0]
    assert (schema.name, schema.encoding, msgs[0][1].message_encoding) == (tfbag.TFMESSAGE, "ros2msg", "cdr")
    text = schema.data.decode()
    store = get_typestore(Stores.EMPTY)
    sections = text.split("\n" + SEPARATOR)
    types = dict(get_types_from_msg(sections[0], tfbag.TFMESSAGE))
    for sec in sections[1:]:
        head, _, body = sec.partition("\n")
        pkg, name = head.removeprefix("MSG: ").split("/")
        types.update(get_types_from_msg(body, f"{pkg}/msg/{name}"))
    store.register(types)
    first = store.deserialize_cdr(msgs[5][2].data, tfbag.TFMESSAGE)
    assert [t.child_frame_id for t in first.transforms] == ["slew_link", "shoulder_link", "elbow_link",
                                                            "wrist_link"]
    q = first.transforms[0].transform.rotation  # slew 0.05 rad about +Y of paper_world
    assert (q.x, q.y, q.z, q.w) == pytest.approx((0.0, math.sin(0.025), 0.0, math.cos(0.025)))


def test_metadata_carries_rosbag2s_qos_and_hash_for_tf(bag: Path) -> None:
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    topics = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
    for name, durability, count in (("/tf", "volatile", N), ("/tf_static", "transient_local", 1)):
        md = topics[name]["topic_metadata"]
        assert md["type"] == "tf2_msgs/msg/TFMessage" and md["serialization_format"] == "cdr"
        assert md["type_description_hash"] == tfbag.TFMESSAGE_HASH
        assert topics[name]["message_count"] == count
        (qos,) = md["offered_qos_profiles"]
        assert (qos["history"], qos["depth"], qos["reliability"], qos["durability"], qos["liveliness"]) == (
            "unknown", 0, "reliable", durability, "automatic")
        assert qos["deadline"] == {"sec": 9223372036, "nsec": 854775807}
