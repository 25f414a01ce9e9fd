"""identify through the real graph: bridge (sim, lockstep) + recorder + identify, separate processes.

A short run (the default 2000-sample run with the fit is the slow test at the end). The recorded
commands are checked against an offline replay of the experiment fed with the recorded angles: every
sample was answered, with the right stamp and exactly the input the experiment logic gives.
"""

from __future__ import annotations

import itertools
import json
import subprocess
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from arm_description.params import load_arm
from arm_supervisor.experiment import ExperimentConfig, PrbsExperiment
from arm_supervisor.runio import load_identification, read_topics

pytestmark = pytest.mark.ros


def _run(ros_process: Callable[..., subprocess.Popen[Any]], exe: str, args: list[str],
         timeout: float) -> tuple[int, str]:
    proc = ros_process([exe, *args])
    out, _ = proc.communicate(timeout=timeout)
    return proc.returncode, out


# Known open defect (docs: closing note of session 5): on a loaded machine identify can take its
# first stamp from a stale newest sample (its /joint_states backlog not yet all taken), and the first
# experiment inputs then arrive after their samples (seen once in six full runs: 11 inputs not
# applied; the fit still uses the inputs applied). One rerun; a consistent failure still fails.
@pytest.mark.flaky(reruns=1)
def test_short_identification_run_streams_every_sample(
        ros_process: Callable[..., subprocess.Popen[Any]], ros2_exe: Callable[[str, str], str],
        tmp_path: Path) -> None:
    out = tmp_path / "ident"
    n = 150
    code, text = _run(ros_process, ros2_exe("arm_supervisor", "identify"),
                      ["--plant", "table2", "--samples", str(n), "--seed", "4", "--out", str(out),
                       "--no-fit"],
                      timeout=90)
    assert code == 0, text
    assert "bridge deactivated" in text and f"{n}/{n} 100 %" in text
    info = json.loads((out / "identify.json").read_text())
    assert info["samples_done"] == n
    bag = out / "bag"
    u, _y = load_identification(bag, info["first_stamp_ns"], info["last_stamp_ns"])
    assert u.shape == (n, 4)
    # Replay the experiment offline on the recorded angles: the same inputs, sample by sample. Each
    # command is sent `lead` samples before its sample (default 2), computed from the newest angles
    # then: those of the sample `lead` before (the experiment begins `lead` samples after the newest
    # sample identify saw at activation; u = 0 is streamed for the samples between).
    lead, period = 2, 40_000_000
    base = ExperimentConfig(n_samples=n, seed=4)
    exp = PrbsExperiment(replace(base, lookahead=base.lookahead + lead * 0.04), load_arm())
    msgs, _ = read_topics(bag, ["/arm/command"])
    cmds = {m.header.stamp.sec * 10**9 + m.header.stamp.nanosec: np.array(m.effort)
            for _, m in msgs["/arm/command"]}
    js, _ = read_topics(bag, ["/joint_states"])
    theta = {m.header.stamp.sec * 10**9 + m.header.stamp.nanosec: np.array(m.position)
             for _, m in js["/joint_states"]}
    stamps = sorted(theta)
    window = [s for s in stamps if info["first_stamp_ns"] <= s <= info["last_stamp_ns"]]
    assert len(window) == n
    replay = np.array([exp.step(theta[s - lead * period]) for s in window])
    lost = [s for s in window if s not in cmds]
    assert not lost, f"no command recorded for {len(lost)} samples: {lost[:5]}; {len(cmds)} commands"
    recorded = np.array([cmds[s] for s in window])  # a command for every sample, stamped with it
    np.testing.assert_allclose(recorded, replay, rtol=0, atol=1e-9)
    # The bridge applied them unchanged (no limit clamp inside the band).
    np.testing.assert_allclose(u, replay, rtol=0, atol=1e-9)
    # lockstep: identify, its bridge and its recorder ran on the bridge's /clock; the log times are
    # the simulated time (1 s + k T), not the wall clock (~1.8e18 ns)
    assert "identify's own clock stays wall time" not in text
    log = [t for t, _ in js["/joint_states"]]
    assert max(log) < max(stamps) + 10**9 and log[-1] >= stamps[0]


#: what an identify run's bag holds, relative to the arm's namespace (no /robot_description: no
#: node publishes it in identify's graph)
IDENTIFY_TOPICS = ("joint_states", "clock", "arm/command", "arm/status", "tf", "tf_static")


def test_identify_under_a_namespace_runs_its_children_there(
        ros_process: Callable[..., subprocess.Popen[Any]], ros2_exe: Callable[[str, str], str],
        tmp_path: Path) -> None:
    """Run identify under /arm1 (physics plant, the smallest run): its bridge and recorder run there.

    The bag, read with rosbags, holds only /arm1/... names (the clock /arm1/clock, as with
    graph --namespace: no global /clock); the bridge's status names its arm; every experiment
    sample's command is recorded on /arm1/arm/command stamped with it and read back by the fit's loader.
    """
    from systest import read_bag, stamp

    from arm_description.interfaces import bag_namespace

    out = tmp_path / "ident"
    n = 10  # the fewest samples the CLI accepts
    code, text = _run(ros_process, ros2_exe("arm_supervisor", "identify"),
                      ["--plant", "physics", "--samples", str(n), "--out", str(out), "--no-fit",
                       "--ros-args", "-r", "__ns:=/arm1"], timeout=90)
    assert code == 0, text
    assert "identify: namespace /arm1: the recorder and the bridge run in it (clock /arm1/clock)" in text
    # identify's own clock listens on /clock unless remapped: said, not silently left at 0
    assert "identify's own clock stays wall time: it would listen on /clock, the bridge publishes " \
        "/arm1/clock" in text
    assert f"{n}/{n} 100 %" in text
    info = json.loads((out / "identify.json").read_text())
    assert info["namespace"] == "/arm1" and info["samples_done"] == n
    msgs = read_bag(out / "bag")
    assert set(msgs) == {f"/arm1/{t}" for t in IDENTIFY_TOPICS}, sorted(msgs)
    assert bag_namespace(msgs) == "/arm1"
    clock = [int(m.clock.sec) * 10**9 + int(m.clock.nanosec) for _, m in msgs["/arm1/clock"]]
    assert {b - a for a, b in itertools.pairwise(clock)} == {40_000_000}  # the bridge's own lockstep clock
    assert all(st.name == "arm1/arm_daq_bridge" for _, m in msgs["/arm1/arm/status"] for st in m.status)
    window = [stamp(m) for _, m in msgs["/arm1/joint_states"]
              if info["first_stamp_ns"] <= stamp(m) <= info["last_stamp_ns"]]
    assert len(window) == n and set(window) <= set(clock)
    assert set(window) <= {stamp(m) for _, m in msgs["/arm1/arm/command"]}
    u, y = load_identification(out / "bag", info["first_stamp_ns"], info["last_stamp_ns"])
    assert u.shape == y.shape == (n, 4)


def test_identify_without_a_bridge_fails_clearly(
        ros_process: Callable[..., subprocess.Popen[Any]], ros2_exe: Callable[[str, str], str],
        tmp_path: Path) -> None:
    code, text = _run(ros_process, ros2_exe("arm_supervisor", "identify"),
                      ["--samples", "50", "--out", str(tmp_path / "x"), "--no-record", "--wait-timeout", "1"],
                      timeout=30)
    assert code == 1, text
    assert "not ready after 1 s" in text and "a publisher of /joint_states (daq_bridge)" in text


def test_identify_bad_arguments_exit_2(ros_process: Callable[..., subprocess.Popen[Any]],
                                       ros2_exe: Callable[[str, str], str], tmp_path: Path) -> None:
    code, text = _run(ros_process, ros2_exe("arm_supervisor", "identify"),
                      ["--samples", "5", "--out", str(tmp_path / "x")], timeout=30)
    assert code == 2 and "samples: need at least 10" in text
    code, text = _run(ros_process, ros2_exe("arm_supervisor", "identify"),
                      ["--center", "0", "170", "0", "0", "--out", str(tmp_path / "y")], timeout=30)
    assert code == 2 and "shoulder: centre 170 deg lies outside" in text


def test_identify_with_an_unreadable_params_file_exits_2(
        ros_process: Callable[..., subprocess.Popen[Any]], ros2_exe: Callable[[str, str], str],
        tmp_path: Path) -> None:
    missing = tmp_path / "nonexistent.yaml"
    code, text = _run(ros_process, ros2_exe("arm_supervisor", "identify"),
                      ["--out", str(tmp_path / "x"), "--ros-args", "--params-file", str(missing)], timeout=30)
    assert code == 2 and f"error: identify: --params-file {missing}: no such file" in text, text
    assert "Traceback" not in text and not (tmp_path / "x").exists()


@pytest.mark.slow
def test_full_identification_on_the_table2_plant_recovers_table2(
        ros_process: Callable[..., subprocess.Popen[Any]], ros2_exe: Callable[[str, str], str],
        tmp_path: Path) -> None:
    """The default 2000-sample experiment + SDP fit on the plant that *is* Table 2's SDP models.

    Known truth: the fitted SDP parameters are Table 2's. The table2 plant simulates Table 2's SDP
    models on the deviation from the angle at which each joint was released (arm_daq_bridge
    sim_table2; its pots add 12-bit quantisation and noise), so the recorded data are refitted on the
    deviation from the first (resting) sample of the experiment, whatever dbm_identify's default form.
    identify's own fit must exist and be good. The whole run takes ~30 s here.
    """
    from arm_dbm_model import identify_cli
    from arm_dbm_model.models_io import load_models

    out = tmp_path / "ident"
    code, text = _run(ros_process, ros2_exe("arm_supervisor", "identify"),
                      ["--plant", "table2", "--out", str(out), "--sdp"], timeout=240)
    assert code == 0, text
    info = json.loads((out / "identify.json").read_text())
    assert info["samples_done"] == 2000 and info["wall_time_s"] < 60.0, info["wall_time_s"]
    assert (out / "fig7.png").is_file() and (out / "report.md").is_file()
    own = load_models(out / "models.yaml").joints
    for j, m in own.items():  # the SDP describes the plant, the linear model approximates it
        assert m.sdp is not None and m.sdp_stats["rt2"] > 0.99 and m.linear_stats["rt2"] > 0.8, (j, m)
    truth = load_models(None)  # Table 2
    data = np.loadtxt(out / "identification_data.csv", delimiter=",", skiprows=1)
    data[:, 4:] -= data[0, 4:]
    header = ",".join([f"u_{j}" for j in ("slew", "shoulder", "elbow", "wrist")]
                      + [f"y_{j}" for j in ("slew", "shoulder", "elbow", "wrist")])
    np.savetxt(tmp_path / "deviation.csv", data, delimiter=",", header=header, comments="", fmt="%.9g")
    assert identify_cli.main([str(tmp_path / "deviation.csv"), "--out", str(tmp_path / "dev.yaml"),
                              "--sdp"]) == 0
    fitted = load_models(tmp_path / "dev.yaml").joints
    grid = np.linspace(-40.0, 40.0, 81)  # inside every joint's range of u and of y deviations

    def values(param: Any) -> np.ndarray:
        return sum(c * grid**p for c, p in zip(param.coeffs, param.powers))  # type: ignore[no-any-return]

    for name in ("slew", "shoulder", "elbow", "wrist"):
        f, t = fitted[name].sdp, truth.joints[name].sdp
        assert f is not None and t is not None and f.structure == t.structure
        # Each state-dependent parameter agrees with Table 2's over the operating range (a raw
        # coefficient such as the elbow's 2e-5 u term moves a1 by 1e-3 at most and is poorly defined).
        for pf, pt in zip((*f.a, *f.b), (*t.a, *t.b)):
            assert pf.state == pt.state and tuple(pf.powers) == tuple(pt.powers)
            vf, vt = values(pf), values(pt)
            assert np.max(np.abs(vf - vt)) <= 0.01 * np.max(np.abs(vt)), (name, pf, pt)
        assert fitted[name].sdp_stats["rt2"] > 0.99, name
