"""dbm_identify on CSV and on a real MCAP rosbag2 written here with rosbags; bad-data errors."""

from __future__ import annotations

import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from arm_dbm_model.identify_cli import main
from arm_dbm_model.models_io import load_models
from arm_dbm_model.synthetic import simulate, table2

MODELS = table2()


def write_csv(path: Path, series: dict[str, tuple[np.ndarray, np.ndarray]]) -> None:
    names = list(series)
    n = len(next(iter(series.values()))[0])
    lines = ["t," + ",".join(f"u_{j},y_{j}" for j in names)]
    for k in range(n):
        lines.append(
            f"{0.04 * k:.2f},"
            + ",".join(f"{float(series[j][0][k])!r},{float(series[j][1][k])!r}" for j in names)
        )
    path.write_text("\n".join(lines) + "\n")


def test_csv_fixed_and_search(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    u1, y1, _ = simulate(MODELS["slew"])
    u2, y2, _ = simulate(MODELS["shoulder"])
    csv = tmp_path / "data.csv"
    write_csv(csv, {"slew": (u1, y1), "shoulder": (u2, y2)})
    out = tmp_path / "m.yaml"
    fig = tmp_path / "fig7.png"
    assert (
        main(
            [
                str(csv),
                "--out",
                str(out),
                "--structure",
                "2",
                "1",
                "1",
                "--joints",
                "slew",
                "--figure",
                str(fig),
                "--no-offset",  # the data are about y0 = 0 with no input offset: the earlier fit
            ]
        )
        == 0
    )
    ms = load_models(out)
    est = ms.joints["slew"].linear
    assert est is not None and np.max(np.abs(est.theta - MODELS["slew"].theta) / 0.0107) < 0.05
    assert fig.stat().st_size > 10_000
    assert (
        main(
            [
                str(csv),
                "--out",
                str(out),
                "--joints",
                "shoulder",
                "--max-n",
                "2",
                "--max-m",
                "2",
                "--absolute",
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "chosen: [1, 1, 4]" in text and "R_T^2" in text
    assert load_models(out).joints["shoulder"].linear.structure == (1, 1, 4)  # type: ignore[union-attr]


def write_bag(path: Path, u: np.ndarray, y_deg: np.ndarray) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    JointState = ts.types["sensor_msgs/msg/JointState"]
    Header = ts.types["std_msgs/msg/Header"]
    Time = ts.types["builtin_interfaces/msg/Time"]
    names = ["slew", "shoulder", "elbow", "wrist"]
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection("/joint_states", JointState.__msgtype__, typestore=ts)
        for k in range(u.size + 1):
            ns = 1_000_000_000 + 40_000_000 * k
            # effort of message k = the input applied during the previous interval (u_{k-1})
            eff = u[k - 1] if k > 0 else 0.0
            pos = np.radians(y_deg[k]) if k < y_deg.size else np.radians(y_deg[-1])
            msg = JointState(
                header=Header(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id=""),
                name=names,
                position=np.array([pos, 0.0, 0.0, 0.0]),
                velocity=np.zeros(4),
                effort=np.array([eff, 0.0, 0.0, 0.0]),
            )
            w.write(conn, ns, ts.serialize_cdr(msg, JointState.__msgtype__))


def test_mcap_bag(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    true = MODELS["slew"]
    u, y, _ = simulate(true)
    bag = tmp_path / "run"
    write_bag(bag, u, y)
    assert (bag / "metadata.yaml").is_file() and list(bag.glob("*.mcap"))
    out = tmp_path / "m.yaml"
    assert main([str(bag), "--out", str(out), "--joints", "slew", "--structure", "2", "1", "1"]) == 0
    est = load_models(out).joints["slew"].linear
    assert est is not None
    assert np.max(np.abs(est.theta - true.theta) / np.abs(true.theta)) < 0.02
    # the other joints are constant: a precise error, and nothing written
    out2 = tmp_path / "m2.yaml"
    assert main([str(bag), "--out", str(out2)]) == 2
    assert "constant input" in capsys.readouterr().err and not out2.exists()


@pytest.mark.parametrize(
    "case, match",
    [
        ("short", "too short: 20 samples"),
        ("nan", "y is NaN or infinite at sample 7"),
        ("constant", "constant input"),
        ("missing", "missing column 'y_slew'"),
        ("text", "not a number"),
    ],
)
def test_bad_csv(tmp_path: Path, capsys: pytest.CaptureFixture[str], case: str, match: str) -> None:
    u = np.r_[np.ones(100), -np.ones(100)]
    y = np.cumsum(u)
    p = tmp_path / "d.csv"
    if case == "short":
        write_csv(p, {"slew": (u[:20], y[:20])})
    elif case == "nan":
        y[7] = np.nan
        write_csv(p, {"slew": (u, y)})
    elif case == "constant":
        write_csv(p, {"slew": (np.ones(200), y)})
    elif case == "missing":
        p.write_text("u_slew,y_shoulder\n1,2\n")
    else:
        p.write_text("u_slew,y_slew\n1,abc\n")
    args = [str(p), "--out", str(tmp_path / "o.yaml")] + (["--joints", "slew"] if case == "missing" else [])
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and match in err


def test_unreadable_bag(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = tmp_path / "broken"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: {version: 9}\n")
    assert main([str(bag), "--out", str(tmp_path / "o.yaml")]) == 2
    assert "cannot read the bag" in capsys.readouterr().err
    assert main([str(tmp_path / "nope"), "--out", str(tmp_path / "o.yaml")]) == 2


def test_csv_sdp(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from arm_dbm_model.prbs import prbs_multilevel

    true = load_models().joints["slew"].sdp
    assert true is not None
    u = prbs_multilevel(1500, clock=3, seed=4)
    x = true.simulate(u)
    y = x + 0.05 * np.std(x) * np.random.default_rng(4).standard_normal(x.size)
    csv = tmp_path / "ml.csv"
    write_csv(csv, {"slew": (u, y)})
    out = tmp_path / "m.yaml"
    assert main([str(csv), "--out", str(out), "--structure", "2", "1", "1", "--sdp"]) == 0
    est = load_models(out).joints["slew"]
    assert est.sdp is not None and est.sdp_stats["rt2"] > 0.99
    assert est.sdp.b[0].coeffs[1] == pytest.approx(-5.18e-7, rel=0.2)
    # binary PRBS: the SDP is refused with the reason
    ub, yb, _ = simulate(MODELS["slew"])
    write_csv(csv, {"slew": (ub, yb)})
    assert main([str(csv), "--out", str(tmp_path / "b.yaml"), "--structure", "2", "1", "1", "--sdp"]) == 2
    err = capsys.readouterr().err
    assert "condition number" in err and "binary PRBS" in err and not (tmp_path / "b.yaml").exists()


def test_min_delay_out_of_range_is_a_usage_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """--min-delay above --max-delay is refused with a message naming both options."""
    csv = tmp_path / "d.csv"
    rng = np.random.default_rng(0)
    u = rng.choice([-50.0, 50.0], 300)
    y = np.cumsum(0.05 * u)
    csv.write_text("u_slew,y_slew\n" + "\n".join(f"{a},{b}" for a, b in zip(u, y)) + "\n")
    code = main([str(csv), "--out", str(tmp_path / "m.yaml"), "--min-delay", "5", "--max-delay", "2"])
    assert code == 2
    assert "--min-delay 5" in capsys.readouterr().err
    assert not (tmp_path / "m.yaml").exists()


def _slew_csv(tmp_path: Path) -> Path:
    u, y, _ = simulate(MODELS["slew"])
    csv = tmp_path / "d.csv"
    write_csv(csv, {"slew": (u, y)})
    return csv


@pytest.mark.parametrize(
    "args, match",
    [
        (["--structure", "50", "50", "50"], "--structure 50 50 50: need 0 <= n <= 10"),
        (["--structure", "0", "0", "0"], "--structure 0 0 0: need"),
        (["--structure", "-1", "1", "1"], "--structure -1 1 1: need"),
        (["--structure", "2", "1", "-3"], "--structure 2 1 -3: need"),
        (["--structure", "2", "1", "400"], "0 <= d <= 50"),
        (["--max-n", "0"], "--max-n 0: must lie in 1..10"),
        (["--max-m", "-2"], "--max-m -2: must lie in 1..10"),
        (["--max-delay", "1000"], "--max-delay 1000: must lie in 0..50"),
        (["--top", "0"], "--top 0: must lie in 1.."),
        (["--kappa", "nan"], "--kappa nan: must lie in 0..10"),
        (["--skip", "-1"], "--skip: must be >= 0"),
        (["--dt", "0"], "--dt: must be > 0"),
    ],
)
def test_absurd_numeric_options_are_usage_errors(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], match: str
) -> None:
    """Expected: exit 2, one ``error:`` line naming the option and its bounds, nothing written."""
    out = tmp_path / "m.yaml"
    assert main([str(_slew_csv(tmp_path)), "--out", str(out), *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and match in err and "Traceback" not in err
    assert not out.exists()


def test_structure_50_50_50_exits_2_without_a_traceback(tmp_path: Path, ros2_exe: Any) -> None:
    """The installed executable, as the issue ran it: a raw traceback before, exit 2 and one line now."""
    out = tmp_path / "m.yaml"
    res = subprocess.run(
        [ros2_exe("arm_dbm_model", "dbm_identify"), str(_slew_csv(tmp_path)), "--out", str(out),
         "--structure", "50", "50", "50"],
        capture_output=True, text=True, timeout=120,
    )
    assert res.returncode == 2, res.stderr
    assert "Traceback" not in res.stderr and res.stderr.startswith("error: --structure 50 50 50")
    assert not out.exists()


@pytest.mark.parametrize("joints", ["wirst", "slew,wirst", ","])
def test_joints_that_are_not_the_arms_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], joints: str
) -> None:
    out = tmp_path / "m.yaml"
    assert main([str(_slew_csv(tmp_path)), "--out", str(out), "--joints", joints]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: --joints: ") and "valid names: slew, shoulder, elbow, wrist" in err
    assert ("'wirst' not a joint of the arm" in err) == ("wirst" in joints)
    assert not out.exists()


def test_a_joint_column_that_is_not_the_arms_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A CSV whose header names ``wirst``: refused, not written as a model of a joint that does not exist."""
    u, y, _ = simulate(MODELS["wrist"])
    csv = tmp_path / "typo.csv"
    write_csv(csv, {"wirst": (u, y)})
    out = tmp_path / "m.yaml"
    assert main([str(csv), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "the data: 'wirst' not a joint of the arm (valid names: slew, shoulder, elbow, wrist)" in err
    assert not out.exists()


def test_cli_flags_an_unstable_model_and_a_wrong_speed(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from arm_dbm_model.opinput import eq19_speed
    from arm_dbm_model.tf import TransferFunction
    from arm_description.params import load_arm

    arm = load_arm()
    motor = arm.motors[list(arm.joint_names).index("slew")]
    v19 = eq19_speed(motor.gain, motor.damping, arm.supply_voltage)
    # An integrator whose speed is 2.9x below eq. 19 (issue 13's elbow), and an unstable model.
    slow = TransferFunction((-1.5, 0.5), (0.5 * v19 / 2.9 * 0.04,), 1)
    unstable = TransferFunction((-1.01,), (0.01,), 1)
    from arm_dbm_model.prbs import prbs_binary

    series = {}
    rng = np.random.default_rng(4)
    for name, mdl in (("slew", slow), ("elbow", unstable)):
        u = prbs_binary(400, 50.0, clock=3, seed=4)
        series[name] = (u, mdl.simulate(u) + 0.01 * rng.standard_normal(400))
    csv = tmp_path / "d.csv"
    write_csv(csv, series)
    out = tmp_path / "m.yaml"
    assert main([str(csv), "--out", str(out), "--structure", "2", "1", "1", "--joints", "slew"]) == 0
    flags = load_models(out).joints["slew"].linear_stats["flags"]
    assert len(flags) == 1 and "eq. 19" in flags[0] and "-66 %" in flags[0]
    assert "warning: slew: step-test speed" in capsys.readouterr().err
    assert main([str(csv), "--out", str(out), "--structure", "1", "1", "1", "--joints", "elbow"]) == 0
    ms = load_models(out)
    flags = ms.joints["elbow"].linear_stats["flags"]
    assert any("unstable model: a real pole of modulus 1.01" in f for f in flags)
    assert ms.joints["elbow"].linear_stats["checks"]["max_pole"] == pytest.approx(1.01, abs=1e-3)
    out.unlink()
    rc = main([str(csv), "--out", str(out), "--structure", "1", "1", "1", "--joints", "elbow", "--strict"])
    assert rc == 3 and not out.exists()
    assert "--strict: not writing" in capsys.readouterr().err


def test_cli_gravity_and_skip(tmp_path: Path) -> None:
    import sys as _sys

    _sys.path.insert(0, str(Path(__file__).parent))
    from test_opinput import G_COS, TRUE, record  # known truth: u_op = 2 + 12 cos q - 3 sin q

    u, y = record(3)
    csv = tmp_path / "g.csv"
    write_csv(csv, {"elbow": (np.r_[np.zeros(30), u], np.r_[np.full(30, y[0] - 40.0), y])})  # 30 junk samples
    out = tmp_path / "m.yaml"
    assert main([str(csv), "--out", str(out), "--gravity", "elbow", "--skip", "30"]) == 0
    ms = load_models(out)
    assert ms.joints["elbow"].linear.structure == TRUE.structure  # type: ignore[union-attr]
    op = ms.operating_input("elbow")
    assert op is not None and {t.fn: t.coeff for t in op.terms}["cos"] == pytest.approx(G_COS, rel=0.05)
    assert main([str(csv), "--out", str(out), "--gravity", "wrist"]) == 2
    assert main([str(csv), "--out", str(out), "--gravity", "elbow", "--absolute"]) == 2
    assert main([str(csv), "--out", str(out), "--kappa", "-1"]) == 2
