"""Numeric options of ``topic`` and ``bag play``: NaN, inf, negatives and absurd sizes are usage errors.

Issue 12 (item 7): ``ros2 topic echo --timeout nan`` never returned (every comparison with NaN is
false). Every numeric option is parsed by a checking type now: exit 2 with ``error:`` naming the
value and the accepted range, before anything starts.
"""

from __future__ import annotations

import subprocess
import time
from typing import Any

import pytest

from arm_supervisor import bag_cli, topic_cli

TOPIC_BAD = [
    (["echo", "/x", f"--timeout={v}"], "finite number of seconds")
    for v in ("nan", "inf", "-inf", "-1", "1e300")
] + [
    (["list", "--spin-time", v], "finite number of seconds") for v in ("nan", "inf", "-0.5")
] + [
    (["echo", "/x", "--qos-depth", "0"], "integer >= 1"),
    (["echo", "/x", "--qos-depth", "100000000"], "<= 10000"),
    (["echo", "/x", "--count", "0"], "integer >= 1"),
    (["echo", "/x", "--count", "-5"], "integer >= 1"),
    (["echo", "/x", "--truncate-length", "-1"], "integer >= 0"),
    (["echo", "/x", "--timeout", "soon"], "not a number"),
]


@pytest.mark.parametrize(("argv", "message"), TOPIC_BAD, ids=[" ".join(a) for a, _ in TOPIC_BAD])
def test_topic_refuses_bad_numbers(argv: list[str], message: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        topic_cli.main(argv)
    err = capsys.readouterr().err
    assert exc.value.code == 2 and "error:" in err and message in err, err


BAG_BAD = [
    (["--rate", v], "") for v in ("nan", "inf", "0", "-1", "1e-9", "1e9")
] + [
    (["--clock", v], "") for v in ("0", "nan", "inf", "1e9", "-40")
] + [
    (["--delay", v], "") for v in ("nan", "-1", "1e300", "inf")
] + [
    (["--wait-timeout", v], "") for v in ("nan", "inf", "-2")
] + [
    (["--wait-for-subscribers", v], "integer in [0, 1000]") for v in ("-1", "100000")
]


@pytest.mark.parametrize(("opts", "message"), BAG_BAD, ids=[" ".join(a) for a, _ in BAG_BAD])
def test_bag_play_refuses_bad_numbers(tmp_path: Any, opts: list[str], message: str,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        bag_cli.main(["play", str(tmp_path), *opts])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and "error:" in err and opts[1] in err and "must be" in err, err
    assert message in err


@pytest.mark.parametrize("opts", [["--rate", "0.001"], ["--rate", "1000"], ["--clock", "0.5"],
                                  ["--delay", "0"], ["--wait-for-subscribers", "3"]])
def test_bag_play_accepts_the_range_ends(opts: list[str]) -> None:
    args = bag_cli.build_parser().parse_args(["play", "bag", *opts])
    assert args.verb == "play"


def test_installed_topic_echo_timeout_nan_returns_at_once(ros2_exe: Any) -> None:
    """The case of the issue, end to end: it used to wait forever."""
    t0 = time.monotonic()
    res = subprocess.run([ros2_exe("arm_supervisor", "topic"), "echo", "/nothing", "--timeout", "nan"],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and "--timeout" in res.stderr and "Traceback" not in res.stderr, res.stderr
    assert time.monotonic() - t0 < 30


@pytest.mark.ros
def test_topic_echo_finite_timeout_still_gives_up(ros_process: Any, ros2_exe: Any) -> None:
    """Control: a valid timeout ends the wait with exit 2 and the reason."""
    proc = ros_process([ros2_exe("arm_supervisor", "topic"), "echo", "/armlab_nobody_publishes",
                        "std_msgs/msg/String", "--timeout", "0.5"])
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 2 and "no message on /armlab_nobody_publishes for 0.5 s" in out, out
