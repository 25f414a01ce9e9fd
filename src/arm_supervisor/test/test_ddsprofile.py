"""The Fast DDS profile: the shipped file, the two-host variant, the CLI, tools/ros_env.sh.

What the profile does to real processes' sockets is tested in ``test/test_dds_interfaces.py``.
"""

from __future__ import annotations

import os
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from arm_supervisor.ddsprofile import NS, ProfileError, allowed_addresses, main, profile_xml

ROOT = Path(__file__).resolve().parents[3]
SHIPPED = ROOT / "src" / "arm_supervisor" / "config" / "fastdds_discovery.xml"


def test_shipped_file_is_the_generated_loopback_profile() -> None:
    text = SHIPPED.read_text()
    assert text == profile_xml(), "config/fastdds_discovery.xml differs from ddsprofile.profile_xml()"
    assert allowed_addresses(text) == ["127.0.0.1"]
    root = ET.fromstring(text.split("?>", 1)[1])
    part = root.find(f"{NS}participant")
    rtps = root.find(f"{NS}participant/{NS}rtps")
    assert part is not None and rtps is not None and part.get("is_default_profile") == "true"
    # the builtin transports (every interface) are off; the one user transport is the allowlisted UDPv4
    assert rtps.findtext(f"{NS}useBuiltinTransports") == "false"
    ids = [e.text for e in rtps.iter(f"{NS}transport_id")]
    descs = root.findall(f"{NS}transport_descriptors/{NS}transport_descriptor")
    assert len(descs) == 1 and descs[0].findtext(f"{NS}type") == "UDPv4"
    assert ids == [descs[0].findtext(f"{NS}transport_id")]
    # the discovery timing the graph relies on is kept
    assert rtps.findtext(f".//{NS}leaseAnnouncement/{NS}nanosec") == "500000000"


def test_two_host_profile_adds_the_given_addresses_once() -> None:
    text = profile_xml(["192.168.10.20", " 192.168.10.20", "10.0.0.5"])
    assert allowed_addresses(text) == ["127.0.0.1", "192.168.10.20", "10.0.0.5"]
    assert "loopback and 192.168.10.20, 10.0.0.5" in text


@pytest.mark.parametrize("bad", ["eth0", "0.0.0.0", "224.0.0.1", "300.1.1.1", "", "255.255.255.255"])
def test_bad_interface_addresses_are_refused(bad: str) -> None:
    with pytest.raises(ProfileError, match="--interface"):
        profile_xml([bad])


def test_cli_writes_prints_and_refuses(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "p.xml"
    assert main(["--interface", "10.200.0.1", "--out", str(out)]) == 0
    assert allowed_addresses(out.read_text()) == ["127.0.0.1", "10.200.0.1"]
    assert "export FASTRTPS_DEFAULT_PROFILES_FILE=" in capsys.readouterr().out
    assert main([]) == 0 and capsys.readouterr().out == profile_xml()
    assert main(["--interface", "eth0", "--out", str(tmp_path / "q.xml")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: dds_profile: --interface 'eth0': not an IPv4 address")
    assert not (tmp_path / "q.xml").exists()
    assert main(["--out", str(tmp_path / "no" / "dir.xml")]) == 2
    assert "cannot write" in capsys.readouterr().err
    assert [p.name for p in tmp_path.iterdir()] == ["p.xml"]  # no temporary file left behind


def _ros_env(env: dict[str, str]) -> dict[str, str]:
    script = f"source {ROOT / 'tools' / 'ros_env.sh'} && env -0"
    res = subprocess.run(["bash", "-c", script], env=env, capture_output=True, text=True, timeout=30,
                         cwd="/")
    assert res.returncode == 0, res.stderr
    return dict(kv.split("=", 1) for kv in res.stdout.split("\0") if "=" in kv)


def test_ros_env_exports_the_shipped_profile_and_keeps_one_already_set() -> None:
    base = {"PATH": os.environ.get("PATH", "/usr/bin:/bin"), "HOME": "/tmp"}
    got = _ros_env(base)
    assert Path(got["FASTRTPS_DEFAULT_PROFILES_FILE"]) == SHIPPED  # from any working directory
    assert got["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert _ros_env({**base, "FASTRTPS_DEFAULT_PROFILES_FILE": "/x/two_host.xml"})[
        "FASTRTPS_DEFAULT_PROFILES_FILE"] == "/x/two_host.xml"
    cyclone = _ros_env({**base, "RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"})
    assert "FASTRTPS_DEFAULT_PROFILES_FILE" not in cyclone
