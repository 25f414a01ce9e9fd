"""The bridge node's ROS-free parts: its parameter table, the one-bridge rule, the status content.

The node (test_node.py, test_help.py) runs them for real; here each rule is checked on its own
against values written out independently (the dataclass's defaults, a fake clock and graph).
"""

from __future__ import annotations

import math
from dataclasses import fields
from types import SimpleNamespace
from typing import Any

import pytest

from arm_daq_bridge.backend import BackendConfigError
from arm_daq_bridge.bridge import Counters
from arm_daq_bridge.factory import Settings, make_bridge
from arm_daq_bridge.one_bridge import (
    NAME_WAIT,
    SILENT_PEER_WAIT,
    UNNAMED,
    OtherBridge,
    StartInterrupted,
    describe_publishers,
    wait_alone,
)
from arm_daq_bridge.parameters import NODE_DEFAULTS, PARAMETERS, read_settings, run_settings
from arm_daq_bridge.safety import State
from arm_daq_bridge.status import status_report
from arm_description.bounds import BoundError
from arm_description.cli_help import Computed


def test_every_setting_is_a_parameter_with_the_dataclass_default() -> None:
    d = Settings()
    names = [f.name for f in fields(Settings) if f.name != "extra"]
    assert set(PARAMETERS) == set(names) | set(NODE_DEFAULTS)
    for name in names:
        if name in ("command_max_age", "watchdog_samples"):
            assert isinstance(PARAMETERS[name], Computed)
            continue
        value = getattr(d, name)
        assert PARAMETERS[name] == (list(value) if isinstance(value, tuple) else value), name


@pytest.mark.parametrize("rate,max_age,watchdog", [(25.0, 0.02, 2), (250.0, 0.002, 20), (2.0, 0.25, 2)])
def test_read_settings_declares_rate_first_and_computes_two_defaults(rate: float, max_age: float,
                                                                     watchdog: int) -> None:
    declared: list[tuple[str, Any]] = []

    def declare(name: str, default: Any) -> Any:
        declared.append((name, default))
        return rate if name == "rate" else default

    s, node = read_settings(declare)
    assert declared[0][0] == "rate"
    assert {n for n, _ in declared} == set(PARAMETERS)
    assert s.command_max_age == pytest.approx(max_age) and s.watchdog_samples == watchdog
    assert s.kp == Settings().kp and isinstance(s.kp, tuple) and isinstance(s.initial_positions, tuple)
    assert node == NODE_DEFAULTS


def test_read_settings_converts_to_the_fields_types() -> None:
    given = {"rate": 50, "seed": 3.0, "kp": [1, 2, 3, 4], "start_active": 1, "backend": "sim"}
    s, node = read_settings(lambda name, default: given.get(name, default))
    assert s.rate == 50.0 and isinstance(s.rate, float)
    assert s.seed == 3 and isinstance(s.seed, int)
    assert s.kp == (1.0, 2.0, 3.0, 4.0) and all(isinstance(v, float) for v in s.kp)
    assert node["start_active"] is True


def test_run_settings_takes_the_run_parameters_only_and_checks_them() -> None:
    trial, cfg = run_settings(Settings(), {"control": "servo", "kp": [10.0, 20.0, 30.0, 40.0]})
    assert trial.control == "servo" and trial.kp == (10.0, 20.0, 30.0, 40.0)
    assert cfg.control == "servo"
    with pytest.raises(ValueError, match=r"rate: fixed at start .* only control, feedforward, kp, ki"):
        run_settings(Settings(), {"rate": 50.0})
    with pytest.raises(BoundError, match="kp"):
        run_settings(Settings(), {"kp": [1e9, 0.0, 0.0, 0.0]})
    with pytest.raises((BackendConfigError, ValueError), match="control"):
        run_settings(Settings(), {"control": "teleport"})


class Clock:
    """A clock that advances 0.1 s per reading."""

    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        self.t += 0.1
        return self.t


def _info(name: str, ns: str = "/") -> Any:
    return SimpleNamespace(node_name=name, node_namespace=ns)


def test_alone_returns_after_the_discovery_wait() -> None:
    clock, spins = Clock(), []
    wait_alone(lambda: spins.append(1), lambda: [], [], 1.0, clock=clock)
    assert 1.0 <= clock.t <= 1.3 and len(spins) >= 5


def test_a_message_from_another_bridge_refuses_at_the_end_of_the_wait() -> None:
    others = describe_publishers({"/joint_states": [_info("daq_bridge")], "/arm/status": []})
    assert others == ["/joint_states has 1 publisher(s) (/daq_bridge)"]
    clock = Clock()
    with pytest.raises(OtherBridge, match=r"a message arrived on /joint_states \(/joint_states has 1"):
        wait_alone(lambda: None, lambda: others, ["/joint_states"], 1.0, clock=clock)
    assert 1.0 <= clock.t <= 1.3


def test_a_silent_publisher_is_waited_for_then_refused_and_warned_about_once() -> None:
    clock, warnings = Clock(), []
    others = describe_publishers({"/arm/status": [_info(*PENDING), _info("b", "/x/")]}, own=1)
    assert others == [f"/arm/status has 2 publisher(s) (/x/b, {UNNAMED})"]
    with pytest.raises(OtherBridge, match=r"silent for \d+ s"):
        wait_alone(lambda: None, lambda: others, [], 1.0, warn=warnings.append, clock=clock)
    assert clock.t >= 1.0 + SILENT_PEER_WAIT and len(warnings) == 1 and "waiting up to" in warnings[0]
    # one that leaves the graph in time: started
    left = iter([others] * 30)
    wait_alone(lambda: None, lambda: next(left, []), [], 1.0, clock=Clock())


#: what rmw_dds_common (jazzy, graph_cache.cpp) reports as the node of an endpoint whose node it does not
#: know: a ROS participant whose node list has not arrived; a participant it does not know as a ROS one
PENDING = ("_NODE_NAME_UNKNOWN_", "_NODE_NAMESPACE_UNKNOWN_")
BARE = ("_CREATED_BY_BARE_DDS_APP_", "_CREATED_BY_BARE_DDS_APP_")


def test_an_endpoint_without_its_nodes_name_is_not_named_after_the_placeholder() -> None:
    for name, ns in (PENDING, BARE, ("", "/")):
        lines = describe_publishers({"joint_states": [_info(name, ns)]})
        assert lines == [f"joint_states has 1 publisher(s) ({UNNAMED})"], (name, ns)
    # a real node's name that merely contains the words is still its name
    assert describe_publishers({"joint_states": [_info("x_UNKNOWN_y", "/arm2")]}) == [
        "joint_states has 1 publisher(s) (/arm2/x_UNKNOWN_y)"]


def _graph_naming_at(t_named: float, clock: Clock) -> Any:
    """Return the other publishers as the graph lists them: unnamed until ``t_named`` s, then named."""
    def others() -> list[str]:
        info = _info(*PENDING) if clock.t < t_named else _info("daq_bridge", "/arm2")
        return describe_publishers({"joint_states": [info], "arm/status": []})
    return others


def test_the_refusal_waits_for_the_other_bridges_name() -> None:
    """A bridge listed unnamed at the end of the discovery wait: the refusal names it once known."""
    for heard in (["joint_states"], []):  # a message arrived / a silent publisher (the warning)
        clock, warnings = Clock(), []
        with pytest.raises(OtherBridge) as exc:
            wait_alone(lambda: None, _graph_naming_at(1.6, clock), list(heard), 1.0,
                       warn=warnings.append, clock=clock)
        text = str(exc.value) + " ".join(warnings)
        assert "/arm2/daq_bridge" in text and UNNAMED not in text and "_UNKNOWN_" not in text, text
        if heard:
            assert 1.6 <= clock.t <= 1.8, clock.t  # not a moment longer than the name took
            assert ("a message arrived on joint_states "
                    "(joint_states has 1 publisher(s) (/arm2/daq_bridge))") in text
        else:
            assert len(warnings) == 1 and warnings[0].startswith("joint_states has 1 publisher(s) (/arm2/")


def test_a_bridge_never_named_is_refused_as_such_after_the_name_wait() -> None:
    clock = Clock()
    with pytest.raises(OtherBridge) as exc:
        wait_alone(lambda: None, _graph_naming_at(1e9, clock), ["joint_states"], 1.0, clock=clock)
    assert 1.0 + NAME_WAIT <= clock.t <= 1.0 + NAME_WAIT + 0.3, clock.t
    assert f"(joint_states has 1 publisher(s) ({UNNAMED}))" in str(exc.value)
    assert "_UNKNOWN_" not in str(exc.value)
    # its message arrived but the publisher has left by the end of the wait: said so, not "()"
    with pytest.raises(OtherBridge, match=r"a message arrived on joint_states \(its publisher has left"):
        wait_alone(lambda: None, lambda: [], ["joint_states"], 1.0, clock=Clock())


def test_a_stop_request_interrupts_the_wait() -> None:
    stop = SimpleNamespace(is_set=lambda: True)
    with pytest.raises(StartInterrupted):
        wait_alone(lambda: None, lambda: [], [], 10.0, stop=stop, clock=Clock())


def test_status_levels_and_values() -> None:
    bridge = make_bridge(Settings(plant="table2"))
    settings = Settings(plant="table2")
    c = Counters(samples=7, bad_commands=1, last_limits=["elbow"])
    level, msg, values = status_report(bridge, State.ACTIVE, c, "", settings, [40.0, 41.0], [], 2, "",
                                       {"rig": "nominal"})
    assert (level, msg) == ("OK", "active")
    assert values["samples"] == "7" and values["bad_commands"] == "1" and values["limits"] == "elbow"
    assert values["period_max_ms"] == "41.000" and values["io_max_ms"] == "0.000"  # no I/O times yet
    assert values["overruns"] == "2" and values["rig"] == "nominal" and values["rate_hz"] == "25"
    assert status_report(bridge, State.ESTOP, c, "why", settings, [], [], 0, "")[:2] == (
        "ERROR", "estop: why")
    assert status_report(bridge, State.WATCHDOG, c, "late", settings, [], [], 0, "")[:2] == (
        "WARN", "watchdog: late")
    level, msg, values = status_report(bridge, State.INACTIVE, c, "", settings, [], [], 0, "no board")
    assert (level, msg, values["error"]) == ("ERROR", "inactive: no board", "no board")
    assert not math.isnan(float(values["period_p99_ms"]))
