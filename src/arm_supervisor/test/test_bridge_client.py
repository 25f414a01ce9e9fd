"""BridgeClient (the supervisor's side of the bridge conversation) against real rclpy nodes in-process."""

from __future__ import annotations

from typing import Any

import pytest

from arm_description.interfaces import ACTIVATED_FROM, activated_from
from arm_supervisor.bridge_client import (
    BridgeClient,
    RunFailure,
    after_activation,
    matched_counts,
    status_values,
)

pytestmark = pytest.mark.ros


def _status(state: str, control: str = "servo") -> Any:
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    msg = DiagnosticArray()
    msg.status = [DiagnosticStatus(values=[KeyValue(key="state", value=state.upper()),
                                           KeyValue(key="control", value=control)])]
    return msg


def test_status_values_and_the_failure_rule() -> None:
    assert status_values(_status("Active")) == {"state": "active", "control": "servo"}
    assert status_values(object()) == {}


@pytest.mark.parametrize("message,first", [
    ("active" + ACTIVATED_FROM.format(stamp=2_280_000_000), 2_280_000_000),
    ("active", None), ("already active", None), ("", None), ("active; streams from stamp -4 ns", None),
    ("active; streams from stamp 12 ns and more", None)])
def test_the_activation_answer_names_the_first_stream_sample(message: str, first: int | None) -> None:
    assert activated_from(message) == first
    newest, period = 2_000_000_000, 40_000_000
    start = after_activation(newest, message, period)
    # a stream starts after the newest sample seen, or just before the bridge's first if that is later
    assert start == (newest if first is None else max(newest, first - period))
    assert after_activation(3_000_000_000, message, period) == 3_000_000_000  # never earlier than seen


def test_matched_counts_reads_the_recorders_report() -> None:
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    msg = DiagnosticArray(status=[DiagnosticStatus(values=[
        KeyValue(key="/joint_states", value="1"), KeyValue(key="/arm/dbm/feedforward", value="0"),
        KeyValue(key="/odd", value="n/a")])])
    assert matched_counts(msg) == {"/joint_states": 1, "/arm/dbm/feedforward": 0}
    assert matched_counts(object()) == {}


def test_client_follows_status_calls_services_and_counts_bridges(rclpy_context: Any) -> None:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState
    from std_srvs.srv import Trigger

    from arm_description.ros_common import control_qos

    bridge = rclpy.create_node("daq_bridge", context=rclpy_context)
    calls: list[str] = []

    def serve(name: str) -> Any:
        def cb(_req: Any, resp: Any) -> Any:
            calls.append(name)
            resp.success, resp.message = True, name
            return resp
        return cb

    me = rclpy.create_node("supervisor_under_test", context=rclpy_context)
    states: list[str] = []
    client = BridgeClient(me, service_timeout=5.0, on_state=states.append)
    client.executor.add_node(bridge)
    try:
        assert len(client.services_missing()) == 2
        with pytest.raises(RunFailure, match=r"not ready after 0.3 s; missing: the service /arm/activate"):
            client.wait_ready(client.services_missing, timeout=0.3, settle=0.0)
        bridge.create_service(Trigger, "/arm/activate", serve("activate"))
        bridge.create_service(Trigger, "/arm/deactivate", serve("deactivate"))
        status = bridge.create_publisher(DiagnosticArray, "/arm/status", control_qos())
        js = bridge.create_publisher(JointState, "/joint_states", control_qos())

        def missing() -> list[str]:
            status.publish(_status("inactive"))  # the bridge publishes its status periodically too
            return client.services_missing() + ([] if client.state else ["a status"])

        client.wait_ready(missing, timeout=10.0, settle=0.1)
        assert client.activate() == (True, "activate") and client.deactivate() == (True, "deactivate")
        assert calls == ["activate", "deactivate"] and client.state == "inactive"
        assert client.control == "servo" and states == ["inactive"]
        client.update({"state": "watchdog"})
        assert client.failure == ""  # not watching: no run is on
        client.watching = True
        client.run_end_ns = 5_000_000_000  # the run's last sample
        client.update({"state": "watchdog", "reason": "lockstep timeout: no reference for the sample"},
                      5_040_000_000)  # one sample after it: the stream ran out after the run
        assert client.failure == "" and client.after_run.startswith(
            "the bridge went to 'watchdog' at 5.040 s, after the run's last sample (5.000 s): "
            "lockstep timeout")
        client.update({"state": "watchdog"}, 5_000_000_000)  # at the run's last sample: a failure
        assert client.failure == "the bridge reports 'watchdog' on /arm/status"
        client.failure = ""
        client.update({"state": "estop"}, 9_000_000_000)  # an e-stop fails a run even after its end
        assert client.failure == "the bridge reports 'estop' on /arm/status"
        assert states == ["inactive", "watchdog", "estop"]  # state changes, each once
        assert js is not None and client.extra_bridges() == []
        other = rclpy.create_node("second_bridge", context=rclpy_context)
        other.create_publisher(JointState, "/joint_states", control_qos())
        client.executor.add_node(other)
        client.spin(0.5)
        assert any("/joint_states has 2 publishers" in x for x in client.extra_bridges())
        with pytest.raises(RunFailure, match="more than one bridge"):
            client.wait_ready(lambda: [], timeout=5.0, settle=0.0)
        other.destroy_node()
    finally:
        client.executor.shutdown(timeout_sec=0)
        bridge.destroy_node()
        me.destroy_node()


def test_catch_up_takes_the_queued_joint_states_first(rclpy_context: Any) -> None:
    """Before the first stamps are chosen, every joint state already published has been taken.

    A burst of 200 samples is published with nobody spinning (a client behind a loaded bridge);
    after catch_up the newest sample seen is the last one published, and it returns half a period
    after the queue ran dry, well before its limit.
    """
    import time

    import rclpy
    from sensor_msgs.msg import JointState

    from arm_description.ros_common import control_qos, joint_state

    bridge = rclpy.create_node("daq_bridge", context=rclpy_context)
    me = rclpy.create_node("client_catching_up", context=rclpy_context)
    client = BridgeClient(me, service_timeout=5.0)
    seen: list[int] = []
    me.create_subscription(JointState, "/joint_states",
                           lambda m: seen.append(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec),
                           control_qos())
    pub = bridge.create_publisher(JointState, "/joint_states", control_qos())
    try:
        end = time.monotonic() + 10
        while pub.get_subscription_count() < 1 and time.monotonic() < end:
            client.spin(0.05)
        for k in range(1, 201):
            pub.publish(joint_state(["slew", "shoulder", "elbow", "wrist"], k * 40_000_000, [0.0] * 4))
        time.sleep(0.2)  # delivered to the reader's queue, not taken yet
        assert len(seen) < 200
        t0 = time.monotonic()
        client.catch_up(lambda: seen[-1] if seen else None, period=0.04, limit=5.0)
        took = time.monotonic() - t0
        assert seen and seen[-1] == 200 * 40_000_000, (len(seen), seen[-1:])
        assert took < 2.0, took
        t0 = time.monotonic()
        client.catch_up(lambda: seen[-1], period=0.04, limit=5.0)  # nothing queued: half a period
        assert time.monotonic() - t0 < 0.5
    finally:
        client.executor.shutdown(timeout_sec=0)
        bridge.destroy_node()
        me.destroy_node()
