"""graph's decisions without ROS (arm_supervisor.graph_checks): arguments, domain check, outcome.

The outcome is checked on real bags written with the recorder's writer and summaries from the
supervisor's own sequencer (as test_bagcheck.py), and the real comparison when the bag allows it.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest
from bag_samples import DT, SAMPLES, T0, cdr

from arm_description.params import load_arm
from arm_supervisor.bag.writer import BagWriter
from arm_supervisor.graph_checks import (
    ChildOutcome,
    busy_message,
    check_move_args,
    discovery_profile,
    domain_wait_problem,
    endpoint_pid16,
    foreign_endpoints,
    outcome,
    split_argv,
)
from arm_supervisor.supervisor import MoveRequest, MoveSequencer, plan_move, summarise, write_summary

ARM = load_arm()


def test_split_argv_drops_ros_arguments_and_splits_at_the_double_dash() -> None:
    assert split_argv(["--plant", "table2", "--", "--duration", "4"]) == (["--plant", "table2"],
                                                                          ["--duration", "4"])
    assert split_argv(["--out", "x", "--ros-args", "-r", "a:=b"]) == (["--out", "x"], [])
    assert split_argv([]) == ([], [])


def test_move_args_are_parsed_by_moves_parser(capsys: pytest.CaptureFixture[str]) -> None:
    assert check_move_args(["--duration", "4", "--goal", "0", "0.7", "0.3"]) is None
    assert check_move_args(["--no-such-option"]) == 2
    assert "unrecognized arguments: --no-such-option" in capsys.readouterr().err
    assert check_move_args(["--help"]) == 0
    assert capsys.readouterr().out.startswith("usage: graph --")


def test_domain_wait_bounds() -> None:
    assert all(domain_wait_problem(ok) == "" for ok in (1.5, 0.1, 30.0))
    for bad in (0.05, 31.0, math.nan, math.inf):
        assert domain_wait_problem(bad).startswith("--domain-check-wait: must be in [0.1, 30] s")


def test_discovery_profile_only_for_fast_dds_and_when_unset(tmp_path: Path) -> None:
    prof = tmp_path / "p.xml"
    assert discovery_profile({}, prof)["FASTRTPS_DEFAULT_PROFILES_FILE"] == str(prof)
    assert discovery_profile({"FASTRTPS_DEFAULT_PROFILES_FILE": "mine"}, prof) == {
        "FASTRTPS_DEFAULT_PROFILES_FILE": "mine"}
    assert "FASTRTPS_DEFAULT_PROFILES_FILE" not in discovery_profile(
        {"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"}, prof)
    assert discovery_profile({"A": "1"}, None) == {"A": "1"}


def _info(name: str, pid: int | None, ns: str = "/") -> Any:
    gid = bytes([0x01, 0x0F, 0x7F, 0x01]) + ((pid or 0) & 0xFFFF).to_bytes(2, "little") + bytes(10)
    if pid is None:
        gid = bytes([0x01, 0x10]) + bytes(14)  # another vendor: no pid in the GID
    return SimpleNamespace(node_name=name, node_namespace=ns, endpoint_gid=list(gid))


def test_endpoint_pid_is_read_from_a_fast_dds_gid() -> None:
    assert endpoint_pid16(bytes.fromhex("010f7f01de40") + bytes(10)) == 16606  # measured (0x40de)
    assert endpoint_pid16(bytes.fromhex("01107f01de40")) is None and endpoint_pid16(b"\x01") is None


def test_foreign_endpoints_leave_out_the_graphs_own_children() -> None:
    infos = [_info("daq_bridge", 70000 + 5), _info("daq_bridge", 1234, "/lab"), _info("recorder", 99),
             _info("daq_bridge", None)]
    own = {70000 + 5}  # the low 16 bits are what the GID carries
    assert foreign_endpoints(infos, own, bridge_only=True) == ["/lab/daq_bridge", "/daq_bridge"]
    everyone = foreign_endpoints(infos, own, bridge_only=False)
    assert everyone == ["/lab/daq_bridge", "/recorder", "/daq_bridge"]
    assert busy_message([], "7") == ""
    msg = busy_message(["/lab/daq_bridge", "/lab/daq_bridge", "/daq_bridge"], "7")
    assert msg == ("another arm is already running on ROS_DOMAIN_ID=7 (node /daq_bridge, "
                   "node /lab/daq_bridge); stop it first or use another ROS_DOMAIN_ID")
    assert "ROS_DOMAIN_ID=?" in busy_message(["/x"], None)


# ------------------------------------------------------------------ the outcome


def _run_folder(tmp_path: Path, js: range | list[int], finalise: bool = True,
                models: dict[str, range] | None = None) -> Path:
    out = tmp_path / "out"
    seq = MoveSequencer(plan_move(MoveRequest(), ARM), ARM.sample_time, 10, 50)
    for k in range(seq.total):
        seq.on_sample(T0 + k * DT, seq.point(k).positions)
    write_summary(summarise(seq, ARM, completed=True), out / "summary.json",
                  {"models": list(models)} if models is not None else None)
    w = BagWriter(out / "bag")
    for m, ks in (models or {}).items():
        topic = f"/arm/{m}/feedforward"
        w.add_topic(topic, SAMPLES[topic][0])
        for k in ks:
            w.write(topic, T0 + k * DT, cdr(topic, k))
    w.add_topic("/joint_states", SAMPLES["/joint_states"][0])
    w.add_topic("/arm/reference", SAMPLES["/arm/reference"][0])
    for k in js:
        w.write("/joint_states", T0 + k * DT, cdr("/joint_states", k))
    for k in range(seq.total):
        w.write("/arm/reference", T0 + k * DT, cdr("/arm/reference", k))
    if finalise:
        w.close()
    return out


MOVE_OK = [ChildOutcome("recorder", 0, False), ChildOutcome("move", 0, False)]


def test_a_complete_bag_keeps_exit_0(tmp_path: Path) -> None:
    out = _run_folder(tmp_path, range(141))
    said: list[str] = []
    assert outcome(0, "", MOVE_OK, out, False, said.append) == 0
    assert said[0] == f"bag: {out / 'bag'}" and said[1] == f"summary: {out / 'summary.json'}"
    assert said[2].startswith("bag complete: all 141 samples of the run (81 of the planned move)")
    assert said[-1] == "done"


def test_model_outputs_cut_short_fail_the_run(tmp_path: Path) -> None:
    whole = _run_folder(tmp_path / "a", range(141), models={"fem": range(141), "dbm": range(141)})
    said: list[str] = []
    assert outcome(0, "", MOVE_OK, whole, False, said.append) == 0
    assert said[2].endswith("have their /arm/reference, /joint_states, /arm/fem/feedforward and "
                            "/arm/dbm/feedforward")
    short = _run_folder(tmp_path / "b", range(141), models={"fem": range(141), "dbm": range(100)})
    said = []
    assert outcome(0, "", MOVE_OK, short, False, said.append) == 1
    assert said[2].startswith("bag incomplete: /arm/dbm/feedforward answers 100 of 141 samples")
    assert said[-1].startswith("FAILED (bag incomplete: /arm/dbm/feedforward answers 100 of 141 samples")


def test_an_incomplete_bag_fails_the_run(tmp_path: Path) -> None:
    out = _run_folder(tmp_path, [k for k in range(141) if k != 30])
    said: list[str] = []
    assert outcome(0, "", MOVE_OK, out, False, said.append) == 1
    assert said[2].startswith("bag incomplete: 140 of 141 samples")
    assert said[-1].startswith("FAILED (bag incomplete: 140 of 141 samples") and said[-1].endswith("exit 1")


def test_outside_the_goal_tolerance_is_the_moves_exit_3(tmp_path: Path) -> None:
    out = _run_folder(tmp_path, range(141))
    children = [ChildOutcome("recorder", 0, False), ChildOutcome("move", 3, True)]
    said: list[str] = []
    assert outcome(1, "move failed with exit status 3", children, out, False, said.append) == 3
    other_failed = [ChildOutcome("recorder", -9, True), ChildOutcome("move", 3, True)]
    assert outcome(1, "recorder exited", other_failed, out, False, said.append) == 1


def test_no_bag_or_an_unfinished_one_is_said(tmp_path: Path) -> None:
    said: list[str] = []
    (tmp_path / "empty").mkdir()
    assert outcome(1, "daq_bridge exited with status -9", MOVE_OK, tmp_path / "empty", True, said.append) == 1
    assert said == ["no bag was written", "FAILED (daq_bridge exited with status -9), exit 1"]
    out = _run_folder(tmp_path, range(141), finalise=False)
    (out / "bag" / "metadata.yaml").unlink(missing_ok=True)
    said.clear()
    outcome(1, "", MOVE_OK, out, True, said.append)
    assert said[0] == f"bag: {out / 'bag'} (not finalised: repair it with `ros2 bag reindex {out / 'bag'}`)"


def test_a_summary_that_is_not_json_is_a_bag_problem(tmp_path: Path) -> None:
    out = _run_folder(tmp_path, range(141))
    (out / "summary.json").write_text("[1, 2]")
    said: list[str] = []
    assert outcome(0, "", MOVE_OK, out, False, said.append) == 1
    assert said[2].startswith(f"cannot check the bag against {out / 'summary.json'}: not a JSON object")


def test_a_comparison_that_fails_does_not_hide_the_bag(tmp_path: Path) -> None:
    out = _run_folder(tmp_path, range(141))
    said: list[str] = []
    assert outcome(0, "", MOVE_OK, out, True, said.append) == 0
    # this bag has no FEM/DBM outputs nor a plan: the comparison says why, the run's status stays
    assert any(s.startswith("comparison failed: ") for s in said), said
    assert said[-1] == "done"
    assert json.loads((out / "summary.json").read_text())["completed"]
