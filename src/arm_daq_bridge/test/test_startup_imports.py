"""What a bridge start loads: MuJoCo only for the physics plant, and never an OpenGL backend."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

PROBE = (
    "import json, os, sys\n"
    "import {module}\n"
    "print(json.dumps({{'mujoco': 'mujoco' in sys.modules, 'glfw': 'mujoco.glfw' in sys.modules,"
    " 'gl': os.environ.get('MUJOCO_GL')}}))\n"
)


def _probe(module: str, **env: str) -> dict[str, object]:
    full = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    full.update(env)
    out = subprocess.run([sys.executable, "-c", PROBE.format(module=module)], env=full, capture_output=True,
                         text=True, timeout=120, check=True).stdout
    return json.loads(out.splitlines()[-1])


def test_building_settings_and_the_bridge_does_not_load_mujoco() -> None:
    assert _probe("arm_daq_bridge.factory")["mujoco"] is False


@pytest.mark.parametrize("given,want", [(None, "disable"), ("glfw", "glfw")])
def test_the_physics_plant_loads_mujoco_without_opengl_unless_asked(given: str | None, want: str) -> None:
    got = _probe("arm_daq_bridge.sim_physics", **({} if given is None else {"MUJOCO_GL": given}))
    assert got["mujoco"] is True and got["gl"] == want
    assert got["glfw"] is (want == "glfw")
