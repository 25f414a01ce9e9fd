"""``graph``/``identify`` --rig and --rig-seed: passed through to the bridge, recorded, bad input exit 2."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path
from typing import Any

import pytest
import yaml

from arm_daq_bridge import rig as R
from arm_description.params import load_arm
from arm_supervisor import graph, graph_cli, identify_config

BAD_SPEC = "format: armlab-rig/1\ntransmission: {coulomb: {slew: 0.1, shoulder: -3, elbow: 0, wrist: 0}}\n"


def _specs(argv: list[str], tmp_path: Path) -> tuple[dict[str, list[str]], dict[str, Any]]:
    ns, unknown = graph.argument_parser().parse_known_args(argv)
    specs, info = graph.build_specs(ns, unknown, tmp_path / "out", dict(os.environ))
    return {s.name: list(s.argv) for s in specs}, info


def _params(argv: list[str]) -> dict[str, Any]:
    """Return the parameters the graph generated for a node (its last --params-file)."""
    files = [argv[i + 1] for i, a in enumerate(argv) if a == "--params-file"]
    doc = yaml.safe_load(Path(files[-1]).read_text(encoding="utf-8"))
    return dict(next(iter(doc.values()))["ros__parameters"])


def test_graph_default_is_the_default_rig_with_the_documented_seed(tmp_path: Path) -> None:
    by, info = _specs([], tmp_path)
    bridge = _params(by["daq_bridge"])
    assert bridge["rig"] == "default" and bridge["rig_seed"] == R.DEFAULT_RIG_SEED
    assert R.DEFAULT_RIG_SEED == 1
    expect = R.load_rig("default", 1, load_arm())
    assert info["rig"]["name"] == "default" and info["rig"]["seed"] == 1
    assert info["rig"]["yaml"] == expect.to_yaml() and info["rig"]["sha256"] == expect.sha256()


def test_graph_rig_options_reach_the_bridge(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    by, info = _specs(["--rig", "nominal", "--rig-seed", "5"], tmp_path)
    assert _params(by["daq_bridge"])["rig"] == "nominal" and _params(by["daq_bridge"])["rig_seed"] == 5
    assert yaml.safe_load(info["rig"]["yaml"])["arm"]["payload"]["mass"] == 0.5
    spec = tmp_path / "lab.yaml"
    spec.write_text("format: armlab-rig/1\nname: lab\npayload: {mass: 0.7}\n")
    monkeypatch.chdir(tmp_path)
    by, info = _specs(["--rig", "lab.yaml"], tmp_path)
    assert _params(by["daq_bridge"])["rig"] == str(spec.resolve())  # absolute: the bridge may run elsewhere
    assert info["rig"]["name"] == "lab"
    by, info = _specs(["--plant", "table2"], tmp_path)  # the rig is a physics-plant thing
    assert "rig" not in _params(by["daq_bridge"]) and info["rig"] is None


@pytest.mark.parametrize("argv,needle", [
    (["--rig", "BAD"], "transmission.coulomb.shoulder: must be >= 0, got -3"),
    (["--rig", "/no/such/rig.yaml"], "rig spec file not found: /no/such/rig.yaml"),
    (["--plant", "table2", "--rig", "default"],
     "--rig/--rig-seed: the rig is simulated by --plant physics only"),
])
def test_graph_bad_rig_exits_2_before_anything_starts(
        tmp_path: Path, argv: list[str], needle: str, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(BAD_SPEC)
    argv = [str(bad) if a == "BAD" else a for a in argv]
    out = tmp_path / "run"
    assert graph_cli.main(["--out", str(out), *argv]) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err
    assert not out.exists()  # nothing started, nothing written: the arm never moved


def test_identify_passes_the_rig_to_the_bridge_it_starts(tmp_path: Path) -> None:
    cfg, _ = identify_config.build_config(["--plant", "physics", "--out", str(tmp_path / "id")])
    assert (cfg.rig, cfg.rig_seed) == ("default", R.DEFAULT_RIG_SEED)
    assert cfg.rig_yaml == R.load_rig("default", 1, load_arm()).to_yaml()
    cfg, _ = identify_config.build_config(["--plant", "physics", "--rig", "nominal", "--rig-seed", "3",
                                           "--out", str(tmp_path / "id")])
    assert (cfg.rig, cfg.rig_seed) == ("nominal", 3)
    cfg, _ = identify_config.build_config(["--plant", "table2", "--out", str(tmp_path / "id")])
    assert cfg.rig == ""
    bad = tmp_path / "bad.yaml"
    bad.write_text(BAD_SPEC)
    with pytest.raises(identify_config.UsageError, match=r"transmission\.coulomb\.shoulder: must be >= 0"):
        identify_config.build_config(["--plant", "physics", "--rig", str(bad)])
    with pytest.raises(identify_config.UsageError, match="--plant physics only"):
        identify_config.build_config(["--rig", "default"])


def test_identify_bad_rig_exits_2(tmp_path: Path, ros_env: dict[str, str]) -> None:
    from systest import exe

    bad = tmp_path / "bad.yaml"
    bad.write_text(BAD_SPEC)
    res = subprocess.run([exe("arm_supervisor", "identify"), "--plant", "physics", "--rig", str(bad),
                          "--out", str(tmp_path / "id")],
                         env=ros_env, capture_output=True, text=True, timeout=60)
    assert res.returncode == 2, res.stderr
    assert "error: identify:" in res.stderr and "transmission.coulomb.shoulder" in res.stderr
    assert "Traceback" not in res.stderr and not (tmp_path / "id").exists()
