"""The network rule (docs/DESIGN.md section 3): refusals by rosenv and by the ``ros_process`` fixture."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from arm_description.rosenv import (
    NetworkPolicyError,
    apply_defaults,
    network_env_problem,
    require_network_env,
)

ROOT = Path(__file__).resolve().parents[3]


@pytest.mark.parametrize(
    ("env", "fragment"),
    [
        ({"ROS_DOMAIN_ID": "11"}, "ROS_AUTOMATIC_DISCOVERY_RANGE=<unset>"),
        (
            {"ROS_AUTOMATIC_DISCOVERY_RANGE": "", "ROS_DOMAIN_ID": "11"},
            "ROS_AUTOMATIC_DISCOVERY_RANGE=<unset>",
        ),
        (
            {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET", "ROS_DOMAIN_ID": "11"},
            "ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET",
        ),
        (
            {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SYSTEM_DEFAULT", "ROS_DOMAIN_ID": "11"},
            "ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT",
        ),
        (
            {"ROS_AUTOMATIC_DISCOVERY_RANGE": "localhost", "ROS_DOMAIN_ID": "11"},
            "ROS_AUTOMATIC_DISCOVERY_RANGE=localhost",
        ),
        ({"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}, "ROS_DOMAIN_ID is unset"),
        ({"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_DOMAIN_ID": ""}, "ROS_DOMAIN_ID is unset"),
        (
            {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_DOMAIN_ID": "0"},
            "ROS_DOMAIN_ID=0: must be in 1..101",
        ),
        (
            {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_DOMAIN_ID": "102"},
            "ROS_DOMAIN_ID=102: must be in 1..101",
        ),
        (
            {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_DOMAIN_ID": "eleven"},
            "ROS_DOMAIN_ID='eleven': must be an integer",
        ),
    ],
)
def test_require_network_env_refuses(env: dict[str, str], fragment: str) -> None:
    problem = network_env_problem(env)
    assert problem is not None and fragment in problem
    with pytest.raises(NetworkPolicyError, match="refusing to start a ROS process") as info:
        require_network_env(env)
    assert fragment in str(info.value)


@pytest.mark.parametrize("domain", ["1", "11", "101"])
def test_require_network_env_accepts_localhost_with_a_domain(domain: str) -> None:
    env = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_DOMAIN_ID": domain}
    assert network_env_problem(env) is None
    require_network_env(env)


def test_apply_defaults_fills_only_what_is_missing() -> None:
    env: dict[str, str] = {}
    apply_defaults(env, 11)
    assert network_env_problem(env) is None
    assert env["ROS_DOMAIN_ID"] == "11"
    other = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}
    apply_defaults(other, 11)
    assert network_env_problem(other) is not None  # an explicit bad setting is not papered over


CHILD_TEST = """
import sys


def test_start_a_process(ros_process):
    proc = ros_process([sys.executable, "-c", "import sys; open(sys.argv[1], 'w').write('ran')", {marker!r}],
                       env={override!r})
    assert proc.wait(timeout=30) == 0
"""


@pytest.mark.parametrize(
    ("override", "refused", "fragment"),
    [
        ({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}, True, "ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET"),
        (
            {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SYSTEM_DEFAULT"},
            True,
            "ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT",
        ),
        ({"ROS_DOMAIN_ID": "0"}, True, "ROS_DOMAIN_ID=0"),
        ({}, False, ""),  # the control: without an override the same child starts
    ],
)
def test_ros_process_fixture_refuses_a_bad_environment(
    tmp_path: Path, override: dict[str, str], refused: bool, fragment: str
) -> None:
    marker = tmp_path / "marker.txt"
    test_file = tmp_path / "test_child.py"
    test_file.write_text(CHILD_TEST.format(marker=str(marker), override=override))
    env = dict(os.environ)
    env.update(
        {
            "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
            "ROS_DOMAIN_ID": env.get("ROS_DOMAIN_ID") or "11",
            "PYTHONPATH": str(ROOT),
        }
    )
    # Load the project's conftest.py (the harness) as a plugin, outside the project's config.
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "pytest",
            "-p",
            "conftest",
            "-q",
            "-p",
            "no:cacheprovider",
            "--rootdir",
            str(tmp_path),
            "-c",
            os.devnull,
            str(test_file),
        ],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    output = proc.stdout + proc.stderr
    if refused:
        assert proc.returncode == 1, output
        assert f"refusing to start a ROS process: {fragment}" in output
        assert not marker.exists()  # the child process never started
    else:
        assert proc.returncode == 0, output
        assert marker.read_text() == "ran"
