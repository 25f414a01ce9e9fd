"""runio: a recorded run read back from real MCAP bags, joined by stamp, and every kind of bad bag."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from arm_description.interfaces import JOINT_STATES, REFERENCE, resolve, topic_types
from arm_supervisor.runio import APPLIED_U_CONVENTION, Planned, RunError, load_run, move_window
from arm_supervisor.runwrite import write_run

# the names of a default graph's bag (/joint_states, /arm/reference)
JOINT_STATES, REFERENCE = resolve(JOINT_STATES), resolve(REFERENCE)
TOPIC_TYPES = topic_types()

T0 = 1_700_000_000_000_000_000
DT = 40_000_000


def _arrays(n: int = 30, seed: int = 1) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {name: rng.normal(size=(n, 4)) for name in
            ("ref_q", "ref_qd", "ref_qdd", "measured_q", "applied_u", "command_u", "fem_u", "fem_torque",
             "dbm_u")}


def _stamps(n: int) -> np.ndarray:
    return T0 + np.arange(n, dtype=np.int64) * DT


def test_round_trip_joins_every_array_by_stamp(tmp_path: Path) -> None:
    a = _arrays()
    n = a["ref_q"].shape[0]
    write_run(tmp_path / "bag", _stamps(n), **a, status={"backend": "sim", "plant": "table2"})
    run = load_run(tmp_path / "bag")
    assert run.n == n
    np.testing.assert_array_equal(run.stamp_ns, _stamps(n))
    for name, arr in a.items():
        np.testing.assert_array_equal(getattr(run, name), arr, err_msg=name)
    np.testing.assert_allclose(run.t, np.arange(n) * 0.04, atol=1e-12)
    assert run.status == {"backend": "sim", "plant": "table2"}
    assert run.topic_counts[JOINT_STATES] == n + 1 and run.topic_counts[REFERENCE] == n
    assert run.warnings == ()
    assert "t_(k+1)" in APPLIED_U_CONVENTION


def test_applied_u_is_the_next_joint_states_effort(tmp_path: Path) -> None:
    """The effort of /joint_states(t_k+1) is the input applied for sample k (the bridge's convention)."""
    n = 5
    ref = np.zeros((n, 4))
    applied = np.arange(n * 4, dtype=float).reshape(n, 4) + 1.0
    write_run(tmp_path / "bag", _stamps(n), ref, applied_u=applied)
    run = load_run(tmp_path / "bag")
    # Raw stream: message 0 carries zeros, message k+1 carries applied[k].
    np.testing.assert_array_equal(run.joint_states.effort[0], np.zeros(4))
    np.testing.assert_array_equal(run.joint_states.effort[1:], applied)
    np.testing.assert_array_equal(run.applied_u, applied)


def test_last_sample_without_next_state_is_nan_and_missing_topics_are_nan(tmp_path: Path) -> None:
    n = 6
    a = _arrays(n)
    bag = write_run(tmp_path / "bag", _stamps(n), a["ref_q"], applied_u=a["applied_u"])
    # Drop the last /joint_states by rewriting the bag without it.
    cut = tmp_path / "cut"
    _copy_bag(bag, cut, skip=lambda topic, i, count: topic == JOINT_STATES and i == count - 1)
    run = load_run(cut)
    assert np.isnan(run.applied_u[-1]).all()
    np.testing.assert_array_equal(run.applied_u[:-1], a["applied_u"][:-1])
    assert np.isnan(run.fem_u).all() and np.isnan(run.dbm_u).all() and np.isnan(run.command_u).all()
    assert not run.has("fem_u") and run.has("applied_u")


def test_joint_order_follows_names_not_position(tmp_path: Path) -> None:
    ts = get_typestore(Stores.ROS2_JAZZY)
    JS = ts.types["sensor_msgs/msg/JointState"]
    JT = ts.types["trajectory_msgs/msg/JointTrajectory"]
    JP = ts.types["trajectory_msgs/msg/JointTrajectoryPoint"]
    H = ts.types["std_msgs/msg/Header"]
    Time = ts.types["builtin_interfaces/msg/Time"]
    Dur = ts.types["builtin_interfaces/msg/Duration"]
    names = ["wrist", "elbow", "shoulder", "slew"]
    f = np.float64
    with Writer(tmp_path / "bag", version=9, storage_plugin=StoragePlugin.MCAP) as w:
        cj = w.add_connection(JOINT_STATES, TOPIC_TYPES[JOINT_STATES][0], typestore=ts)
        cr = w.add_connection(REFERENCE, TOPIC_TYPES[REFERENCE][0], typestore=ts)
        for k in range(3):
            ns = T0 + k * DT
            h = H(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id="")
            js = JS(header=h, name=names, position=np.array([4, 3, 2, 1], dtype=f) + k,
                    velocity=np.zeros(0, f), effort=np.array([40, 30, 20, 10], dtype=f))
            w.write(cj, ns, ts.serialize_cdr(js, JS.__msgtype__))
            pt = JP(positions=np.array([0.4, 0.3, 0.2, 0.1]), velocities=np.zeros(4),
                    accelerations=np.zeros(4), effort=np.zeros(0, f), time_from_start=Dur(sec=0, nanosec=0))
            w.write(cr, ns, ts.serialize_cdr(JT(header=h, joint_names=names, points=[pt]), JT.__msgtype__))
    run = load_run(tmp_path / "bag")
    np.testing.assert_array_equal(run.ref_q[0], [0.1, 0.2, 0.3, 0.4])
    np.testing.assert_array_equal(run.measured_q[1], [2, 3, 4, 5])
    np.testing.assert_array_equal(run.applied_u[0], [10, 20, 30, 40])
    assert np.isnan(run.measured_qd).all()  # empty velocity arrays become NaN


def test_move_window_finds_the_planned_move_or_the_motion() -> None:
    n = 40
    s = np.clip((np.arange(n) - 5) / 20, 0, 1)
    q = np.outer(s * s * (3 - 2 * s), [1.0, -0.5, 0.2, 0.1])
    assert move_window(q, None) == slice(5, 26)
    planned = Planned(stamp_ns=0, t=np.arange(21) * 0.04, q=q[5:26], qd=q[5:26] * 0, qdd=q[5:26] * 0)
    assert move_window(q, planned) == slice(5, 26)
    assert move_window(np.zeros((7, 4)), None) == slice(0, 7)


# ----------------------------------------------------------------------------- bad bags


def _copy_bag(src: Path, dst: Path, skip=None, mangle=None) -> Path:  # type: ignore[no-untyped-def]
    """Copy a bag message by message (skip / mangle selected messages' raw bytes)."""
    from rosbags.rosbag2 import Reader

    counts: dict[str, int] = {}
    with Reader(src) as r:
        for c in r.connections:
            counts[c.topic] = c.msgcount
        seen: dict[str, int] = {}
        with Writer(dst, version=9, storage_plugin=StoragePlugin.MCAP) as w:
            conns = {c.id: w.add_connection(c.topic, c.msgtype, typestore=get_typestore(Stores.ROS2_JAZZY))
                     for c in r.connections}
            for c, t, raw in r.messages():
                i = seen.get(c.topic, 0)
                seen[c.topic] = i + 1
                if skip and skip(c.topic, i, counts[c.topic]):
                    continue
                data = mangle(c.topic, i, bytes(raw)) if mangle else bytes(raw)
                w.write(conns[c.id], t, data)
    return dst


@pytest.fixture
def good_bag(tmp_path: Path) -> Path:
    a = _arrays(200)
    return write_run(tmp_path / "good", _stamps(200), **a)


def _mcap(bag: Path) -> Path:
    (f,) = bag.glob("*.mcap")
    return f


def test_missing_bag_and_missing_metadata(tmp_path: Path, good_bag: Path) -> None:
    with pytest.raises(RunError, match="bag not found"):
        load_run(tmp_path / "nope")
    (good_bag / "metadata.yaml").unlink()
    with pytest.raises(RunError, match=r"metadata\.yaml missing.*repair"):
        load_run(good_bag)


@pytest.mark.parametrize("how", ["half", "tail", "empty"])
def test_truncated_bag_is_a_precise_error(tmp_path: Path, good_bag: Path, how: str) -> None:
    f = _mcap(good_bag)
    data = f.read_bytes()
    cut = {"half": data[: len(data) // 2], "tail": data[:-20], "empty": b""}[how]
    f.write_bytes(cut)
    with pytest.raises(RunError, match=r"good\.mcap: .*truncated.*repair it first") as info:
        load_run(good_bag)
    assert str(good_bag) in str(info.value)


def test_corrupt_chunk_is_a_precise_error(good_bag: Path) -> None:
    f = _mcap(good_bag)
    data = bytearray(f.read_bytes())
    mid = len(data) // 2
    data[mid:mid + 300] = bytes(b ^ 0xFF for b in data[mid:mid + 300])
    f.write_bytes(bytes(data))
    with pytest.raises(RunError, match=r"good\.mcap: the bag is corrupt \(chunk at byte"):
        load_run(good_bag)


def test_undeserialisable_message_names_topic_and_index(tmp_path: Path, good_bag: Path) -> None:
    bad = _copy_bag(good_bag, tmp_path / "bad",
                    mangle=lambda topic, i, raw: raw[:10] if topic == REFERENCE and i == 7 else raw)
    with pytest.raises(RunError, match=r"message 7 on /arm/reference .* does not deserialise"):
        load_run(bad)


def test_missing_required_topic_lists_what_is_there(tmp_path: Path, good_bag: Path) -> None:
    bad = _copy_bag(good_bag, tmp_path / "noref", skip=lambda topic, i, n: topic == REFERENCE)
    with pytest.raises(RunError,
                       match=r"no messages on /arm/reference \(topics in the bag.*/joint_states \(201\)"):
        load_run(bad)


def test_wrong_joint_names_are_rejected(tmp_path: Path) -> None:
    ts = get_typestore(Stores.ROS2_JAZZY)
    JS = ts.types["sensor_msgs/msg/JointState"]
    H = ts.types["std_msgs/msg/Header"]
    Time = ts.types["builtin_interfaces/msg/Time"]
    a = _arrays(3)
    bag = write_run(tmp_path / "bag", _stamps(3), a["ref_q"])
    wrong = JS(header=H(stamp=Time(sec=1, nanosec=0), frame_id=""), name=["a", "b", "c", "d"],
               position=np.zeros(4), velocity=np.zeros(4), effort=np.zeros(4))
    raw = bytes(ts.serialize_cdr(wrong, JS.__msgtype__))
    bad = _copy_bag(bag, tmp_path / "bad",
                    mangle=lambda topic, i, r: raw if topic == JOINT_STATES and i == 1 else r)
    with pytest.raises(RunError, match=r"/joint_states message \d+ position: joint\(s\) \['slew'"):
        load_run(bad)


def test_copied_good_bag_still_loads(tmp_path: Path, good_bag: Path) -> None:
    """Negative control for the fault tests above: the copy machinery itself loses nothing."""
    copy = _copy_bag(good_bag, tmp_path / "copy")
    a, b = load_run(good_bag), load_run(copy)
    np.testing.assert_array_equal(a.applied_u, b.applied_u)
    shutil.rmtree(copy)


@pytest.mark.parametrize(("path", "shown"), [
    ("/opt/x/install/arm_description/lib/python3.11/site-packages/arm_description/config/arm.yaml",
     "arm_description/config/arm.yaml"),
    ("/home/u/ws/install/arm_dbm_model/share/arm_dbm_model/config/table2.yaml",
     "arm_dbm_model/config/table2.yaml"),
    ("/somewhere/else/models.yaml", "models.yaml"),
    ("<dict>", "<dict>"),
])
def test_display_path_hides_machine_paths(path: str, shown: str) -> None:
    from arm_supervisor.runio import display_path

    assert display_path(path) == shown


def test_damaged_message_index_is_detected(good_bag: Path) -> None:
    """Garbage in a MessageIndex record (between chunks, data intact) is reported, not ignored."""
    import struct

    from arm_supervisor.bag.scan import scan_mcap

    f = _mcap(good_bag)
    data = bytearray(f.read_bytes())
    chunk = scan_mcap(f).chunks[0]
    (length,) = struct.unpack_from("<Q", data, chunk.offset + 1)
    index = chunk.offset + 9 + length
    assert data[index] == 0x07  # a MessageIndex record follows the chunk
    entries = index + 9 + 2 + 4
    data[entries:entries + 16] = bytes((i * 37 + 11) % 256 for i in range(16))
    f.write_bytes(bytes(data))
    with pytest.raises(RunError, match=r"good\.mcap: the bag is corrupt \(message index of channel"):
        load_run(good_bag)


def test_a_run_is_read_once_by_the_one_bag_reader(good_bag: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """load_run reads each MCAP file in one pass of armlab's scanner: no rosbags or mcap reader runs.

    Before the bag package, a run was read three times (scan_mcap, the mcap library's stream reader
    for the message indexes, rosbags' AnyReader); any of them now would fail this test.
    """
    import mcap.reader
    import mcap.stream_reader
    import rosbags.highlevel
    import rosbags.rosbag2

    from arm_supervisor import runbag

    def refuse(*_a: object, **_k: object) -> None:
        raise AssertionError("a second MCAP reader was used")

    for cls in (rosbags.highlevel.AnyReader, rosbags.rosbag2.Reader, mcap.stream_reader.StreamReader):
        monkeypatch.setattr(cls, "__init__", refuse)
    monkeypatch.setattr(mcap.reader, "make_reader", refuse)
    scanned: list[Path] = []
    real = runbag.scan_mcap

    def counting(path: Path) -> object:
        scanned.append(Path(path))
        return real(path)

    monkeypatch.setattr(runbag, "scan_mcap", counting)
    run = load_run(good_bag)
    assert run.n == 200 and run.topic_counts[JOINT_STATES] == 201
    assert scanned == [_mcap(good_bag)]
