"""The Table 2 plant: holds at a neutral output, follows Table 2's equations exactly while driven."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from arm_daq_bridge.bridge import ns
from arm_daq_bridge.factory import PAPER_START_DEG, Settings, make_bridge
from arm_daq_bridge.sim_table2 import Table2Sim
from arm_daq_bridge.simcommon import PotModel
from arm_description.params import load_arm

ARM = load_arm()
QUIET = PotModel(noise_volts=0.0, bits=0)
TABLE2_YAML = Path(__file__).resolve().parents[2] / "arm_dbm_model/arm_dbm_model/config/table2.yaml"


class YamlModel:
    """Direct evaluation of one joint's model as written in arm_dbm_model/config/table2.yaml.

    y_k = -sum_i a_i(chi) y_{k-i} + sum_j b_j(chi) u_{k-d-j+1}, each parameter c0 + sum_r c_r chi^r
    (a plain number is a constant), chi the named lagged variable ("u[k-2]", "y[k-1]", ...).
    """

    def __init__(self, entry: dict[str, Any]) -> None:
        self.n, self.m, self.d = (int(v) for v in entry["structure"])
        self.a = entry["a"]
        self.b = entry["b"]

    @staticmethod
    def _value(p: Any, y: list[float], u: list[float]) -> float:
        if not isinstance(p, dict):
            return float(p)
        sig, lag = p["state"][0], int(p["state"].split("-")[1].rstrip("]"))
        chi = (y if sig == "y" else u)[-lag]
        return float(sum(c * chi**r for r, c in zip(p["powers"], p["coeffs"])))

    def step(self, y: list[float], u: list[float]) -> float:
        """Next output from full histories (``y[-1]`` = y_{k-1}, ``u[-1]`` = u_{k-1})."""
        out = -sum(self._value(a, y, u) * y[-i] for i, a in enumerate(self.a, start=1))
        out += sum(self._value(b, y, u) * u[-(self.d + j)] for j, b in enumerate(self.b))
        return out


def _yaml_models(kind: str) -> dict[str, YamlModel]:
    data = yaml.safe_load(TABLE2_YAML.read_text(encoding="utf-8"))
    return {name: YamlModel(data["joints"][name][kind]) for name in ARM.joint_names}


def _inactive_table2_bridge(model: str) -> Any:
    bridge = make_bridge(Settings(plant="table2", table2_model=model, pot_noise_volts=0.0))
    bridge.open()
    return bridge


@pytest.mark.parametrize("model", ["sdp", "linear"])
def test_inactive_table2_bridge_holds_every_joint_for_10_s(model: str) -> None:
    """Inactive bridge (u = 0) for 10 s at the paper's start: no joint moves more than 0.01 deg."""
    bridge = _inactive_table2_bridge(model)
    start = np.degrees(bridge.backend.theta())
    assert np.allclose(start, PAPER_START_DEG, atol=1e-9)
    worst = np.zeros(4)
    for k in range(250):
        bridge.cycle(ns(k * 0.04))
        worst = np.maximum(worst, np.abs(np.degrees(bridge.backend.theta()) - start))
    assert bridge.state.value == "inactive"
    assert np.all(worst <= 0.01), worst


@pytest.mark.parametrize("model", ["sdp", "linear"])
def test_table2_plant_follows_table2_equations_exactly_while_driven(model: str) -> None:
    """Released from rest at the paper's start, driven by non-zero u: Table 2 on the deviation."""
    y0 = np.array(PAPER_START_DEG)
    plant = Table2Sim(ARM, np.radians(y0), model=model, pot=QUIET)
    plant.open()
    ref = _yaml_models(model)
    rng = np.random.default_rng(5)
    n = 150
    u = rng.choice([-1.0, 1.0], size=(n, 4)) * rng.uniform(5.0, 60.0, size=(n, 4))  # never zero
    hist_x = {name: [0.0] * 8 for name in ARM.joint_names}  # at rest at the release angle
    hist_u = {name: [0.0] * 8 for name in ARM.joint_names}
    worst = 0.0
    for k in range(n):
        plant.write(u[k])
        for j, name in enumerate(ARM.joint_names):
            hist_u[name].append(float(u[k, j]))
            hist_x[name].append(ref[name].step(hist_x[name], hist_u[name]))
        expect = y0 + np.array([hist_x[name][-1] for name in ARM.joint_names])
        assert np.all(expect > np.degrees([lim.lower for lim in ARM.limits]))  # no end stop here
        assert np.all(expect < np.degrees([lim.upper for lim in ARM.limits]))
        worst = max(worst, float(np.max(np.abs(np.degrees(plant.theta()) - expect))))
    assert worst < 1e-9
    moved = np.array([max(abs(x) for x in hist_x[name]) for name in ARM.joint_names])
    assert np.all(moved > 2.0), moved  # the drive really moved every joint


def test_absolute_reading_would_drift_at_zero_input() -> None:
    """Why the deviation form: Table 2 read on absolute angles relaxes the elbow towards 0 deg."""
    ref = _yaml_models("sdp")["elbow"]
    y = [PAPER_START_DEG[2]] * 4
    u = [0.0] * 4
    for _ in range(25):  # 1 s with the inputs at zero
        u.append(0.0)
        y.append(ref.step(y, u))
    assert y[-1] - PAPER_START_DEG[2] > 5.0  # > 5 deg in 1 s: what the rig never did


def test_table2_plant_holds_after_the_drive_stops_and_on_neutral() -> None:
    """Set u back to 0: each joint stops once its (delayed) drive input is zero; neutral() stops at once."""
    plant = Table2Sim(ARM, np.radians(PAPER_START_DEG), model="sdp", pot=QUIET)
    plant.open()
    for _ in range(20):
        plant.write([30.0, 30.0, -30.0, 30.0])
    for _ in range(4):  # the shoulder's u_{k-4} is the last to reach zero
        plant.write([0.0] * 4)
    held = np.degrees(plant.theta())
    assert np.all(np.abs(held - PAPER_START_DEG) > 1.0)  # it moved before
    for _ in range(250):
        plant.write([0.0] * 4)
    assert np.max(np.abs(np.degrees(plant.theta()) - held)) <= 0.01
    for _ in range(5):
        plant.write([20.0, 20.0, 20.0, 20.0])
    plant.neutral()  # drops the shoulder's queued inputs
    at_neutral = np.degrees(plant.theta())
    for _ in range(10):
        plant.write([0.0] * 4)
    assert np.array_equal(np.degrees(plant.theta()), at_neutral)


def test_released_again_the_plant_starts_from_rest_at_the_held_angle() -> None:
    """A second release behaves like the first, about the new operating point (deviation form)."""
    first = Table2Sim(ARM, np.radians(PAPER_START_DEG), model="sdp", pot=QUIET)
    first.open()
    for _ in range(15):
        first.write([25.0, -20.0, 15.0, -10.0])
    for _ in range(8):
        first.write([0.0] * 4)
    second = Table2Sim(ARM, first.theta(), model="sdp", pot=QUIET)
    second.open()
    for _ in range(15):
        first.write([-10.0, 12.0, 30.0, 8.0])
        second.write([-10.0, 12.0, 30.0, 8.0])
    assert np.allclose(first.theta(), second.theta(), rtol=0, atol=math.radians(1e-9))
