"""The fast stepping of a compliant / lagged physics plant against the per-step reference loop.

``PhysicsSim(stepping="reference")`` is the plain per-step Python loop (brakes, coupling, one
MuJoCo step: the executable specification); ``native`` (compiled coupling and MuJoCo's C
``mj_step`` in one compiled loop), ``kernel`` (compiled coupling, ``mj_step`` from Python) and
``python`` (the no-numba fallback: brake switches scheduled per sample, Python coupling) must give
the same trajectories to round-off, on inputs whose reversals and zero stretches make the
backlash open and close and the brakes switch, in the middle of samples and across samples.
The coupling kernel itself is checked against the formula of the module docstring, written here
again in numpy.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from arm_daq_bridge import rig as R
from arm_daq_bridge import sim_physics_kernel as K
from arm_daq_bridge.backend import BackendConfigError
from arm_daq_bridge.sim_physics import (
    STEPPINGS,
    TRANSMISSION,
    PhysicsConfig,
    PhysicsSim,
    resolve_stepping,
)
from arm_daq_bridge.simcommon import PotModel
from arm_description.params import load_arm

ARM = load_arm()
START = np.radians([0.0, -5.79, -62.46, -19.25])
FAST = ("native", "kernel", "python")


def prbs_with_stops(n: int, seed: int) -> np.ndarray:
    """±60 with random sign flips per joint, every joint at 0 for 4 of every 37 samples (brakes)."""
    rng = np.random.default_rng(seed)
    u = np.zeros((n, 4))
    cur = np.full(4, 60.0)
    for k in range(n):
        cur = np.where(rng.random(4) < 0.15, -cur, cur)
        u[k] = cur
    u[(np.arange(n) % 37) < 4] = 0.0
    u[(np.arange(n) % 53) == 20, 2] = 0.0  # one joint alone stops now and then
    return u


def run(sim: PhysicsSim, u: np.ndarray) -> dict[str, np.ndarray]:
    """Trajectories per sample: link angles, motor angles, rates, brake states."""
    sim.open()
    out: dict[str, list[np.ndarray]] = {"theta": [], "motor": [], "rate": [], "braked": [], "volts": []}
    for row in u:
        out["volts"].append(sim.read())
        sim.write(row)
        out["theta"].append(sim.theta())
        out["motor"].append(sim.motor_angles())
        out["rate"].append(sim.theta_dot())
        out["braked"].append(np.array(sim.braked, dtype=float))
    return {k: np.array(v) for k, v in out.items()}


def default_rig_sim(seed: int, stepping: str) -> PhysicsSim:
    rig = R.load_rig("default", seed, ARM)
    return PhysicsSim(rig.arm, START, seed=seed, cfg=PhysicsConfig.from_rig(rig), rig=rig, stepping=stepping)


def assert_same(fast: dict[str, np.ndarray], ref: dict[str, np.ndarray]) -> None:
    np.testing.assert_allclose(fast["theta"], ref["theta"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(fast["motor"], ref["motor"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(fast["rate"], ref["rate"], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(fast["braked"], ref["braked"])
    np.testing.assert_array_equal(fast["volts"], ref["volts"])


@pytest.mark.parametrize("seed", [1, 4])
def test_default_rig_fast_steppings_equal_the_reference(seed: int) -> None:
    u = prbs_with_stops(300, seed)
    ref_sim = default_rig_sim(seed, "reference")
    ref = run(ref_sim, u)
    # the input exercises what the fast paths reschedule: on every joint the teeth cross the
    # backlash (pushing on one side, then on the other) and the brakes switch both ways
    half = ref_sim.h_c
    stretch = ref["motor"] - ref["theta"] @ TRANSMISSION.T
    for i in range(4):
        side = np.sign(stretch[:, i]) * (np.abs(stretch[:, i]) > half[i])
        side = side[side != 0]
        assert np.mean(side > 0) > 0.05 and np.mean(side < 0) > 0.05, i
        assert np.count_nonzero(np.diff(side)) >= 6, i
        sw = np.diff(ref["braked"][:, i])
        assert (sw > 0).sum() >= 5 and (sw < 0).sum() >= 5, i
    assert np.ptp(ref["theta"], axis=0).min() > math.radians(2.0)  # the arm moves
    for mode in FAST:
        if mode == "native" and not K.native_step():
            continue  # pragma: no cover - the mujoco wheel ships its C library
        assert_same(run(default_rig_sim(seed, mode), u), ref)


def test_mixed_rig_with_long_brake_lags_equals_the_reference() -> None:
    # two compliant joints (one without backlash), two rigid ones on tendons; brake lags longer
    # than a sample (the timers carry over), zero and between-step values
    cfg = PhysicsConfig(stiffness=(math.inf, 2500.0, 350.0, math.inf), coupling_damping=(0.0, 8.0, 1.5, 0.0),
                        backlash=(0.0, 0.0, math.radians(0.15), 0.0), viscous=(0.3, 0.4, 0.3, 0.03),
                        brake_engage=(0.1, 0.03, 0.0, 0.0555), brake_release=(0.015, 0.0, 0.07, 0.0205),
                        pot=PotModel(noise_volts=0.001))
    u = prbs_with_stops(250, 7)
    ref = run(PhysicsSim(ARM, START, seed=3, cfg=cfg, stepping="reference"), u)
    sw = np.abs(np.diff(ref["braked"], axis=0)).sum(axis=0)
    assert (sw >= 4).all(), sw
    for mode in FAST:
        if mode == "native" and not K.native_step():
            continue  # pragma: no cover
        assert_same(run(PhysicsSim(ARM, START, seed=3, cfg=cfg, stepping=mode), u), ref)


def test_rigid_rig_with_brake_lags_steps_in_stretches_like_the_reference() -> None:
    # no compliant joint: between two brake switches one multi-step mj_step
    cfg = PhysicsConfig(brake_engage=(0.1, 0.03, 0.012, 0.0555), brake_release=(0.015, 0.0, 0.07, 0.02))
    u = prbs_with_stops(200, 9)
    ref = run(PhysicsSim(ARM, START, seed=2, cfg=cfg, stepping="reference"), u)
    assert np.abs(np.diff(ref["braked"], axis=0)).sum() >= 20
    for mode in FAST:
        fast_sim = PhysicsSim(ARM, START, seed=2, cfg=cfg, stepping=mode)
        assert fast_sim.fine
        assert_same(run(fast_sim, u), ref)


def test_reset_gives_the_same_run_again() -> None:
    u = prbs_with_stops(80, 5)
    sim = default_rig_sim(1, "auto")
    first = run(sim, u)
    sim.reset_state()
    assert_same(run(sim, u), first)


def coupling_by_formula(sim: PhysicsSim) -> np.ndarray:
    """qfrc_applied of the coupling, from the module docstring's formula (numpy, per joint)."""
    th, thd = sim.theta(), sim.theta_dot()
    q, qd = TRANSMISSION @ th, TRANSMISSION @ thd
    frc = np.zeros(sim.model.nv)
    f_q = np.zeros(4)
    for n, i in enumerate(sim.c_idx):
        L = sim.data.qpos[sim.m_q[n]] - q[i]
        Ld = sim.data.qvel[sim.m_v[n]] - qd[i]
        b2 = sim.h_c[n]
        e = L - np.clip(L, -b2, b2)
        if e == 0.0:
            continue
        f = sim.k_c[n] * e + sim.d_c[n] * Ld
        if b2 > 0:
            f = max(f, 0.0) if e > 0 else min(f, 0.0)
        frc[sim.m_v[n]] = -f
        f_q[i] = f
    frc[sim.th_v] += TRANSMISSION.T @ f_q
    return frc


def test_coupling_kernel_is_the_spring_damper_with_dead_band() -> None:
    sim = default_rig_sim(2, "kernel")
    rng = np.random.default_rng(0)
    cases = {"inside": 0, "pushing": 0, "clipped": 0}
    for _ in range(300):
        # motor angles around q = T theta: inside the dead band, beyond it, with the damping
        # opposing the spring (clipped: the teeth separate) or not
        sim.data.qpos[sim.th_q] = START + rng.normal(0, 0.2, 4)
        sim.data.qvel[:] = rng.normal(0, 0.5, sim.model.nv)
        q = TRANSMISSION @ sim.theta()
        sim.data.qpos[sim.m_q] = q[sim.c_idx] + rng.uniform(-3, 3, len(sim.c_idx)) * sim.h_c
        sim.data.qfrc_applied[:] = 7.0  # overwritten everywhere
        K.couple(sim._qpos, sim._qvel, sim._qfrc, sim._links, sim._rows, sim._comp, sim._par)
        want = coupling_by_formula(sim)
        np.testing.assert_allclose(sim.data.qfrc_applied, want, rtol=1e-12, atol=1e-12)
        motor = -want[sim.m_v]
        L = sim.data.qpos[sim.m_q] - q[sim.c_idx]
        cases["inside"] += int(np.sum(np.abs(L) <= sim.h_c))
        cases["pushing"] += int(np.sum(motor * L > 0))
        cases["clipped"] += int(np.sum((np.abs(L) > sim.h_c) & (motor == 0)))
        # and the reference computes the same
        sim._couple()
        np.testing.assert_allclose(sim.data.qfrc_applied, want, rtol=1e-12, atol=1e-12)
    assert min(cases.values()) > 30, cases


def test_stepping_is_checked_and_settable() -> None:
    assert resolve_stepping("reference") == "reference" and resolve_stepping("python") == "python"
    assert resolve_stepping("auto") in STEPPINGS[1:]
    assert K.available()  # numba is a requirement (requirements.txt)
    with pytest.raises(BackendConfigError, match=r"stepping: must be one of .*got 'fastest'"):
        PhysicsSim(ARM, START, stepping="fastest")
    sim = default_rig_sim(1, "reference")
    with pytest.raises(BackendConfigError, match=r"stepping: must be one of .*got 'numba'"):
        sim.stepping = "numba"
    assert sim.stepping == "reference"
    u = prbs_with_stops(50, 3)
    ref = run(sim, u)
    sim.reset_state()
    sim.stepping = "auto"  # switched after construction: resolved and loaded then
    assert sim.stepping == ("native" if K.native_step() else "kernel")
    assert_same(run(sim, u), ref)


def test_without_numba_the_plant_runs_the_python_coupling(tmp_path: Path) -> None:
    # a fresh interpreter in which numba cannot be imported: the kernel module says so, auto
    # picks the Python coupling, and the default rig's run equals the reference of this process
    u = prbs_with_stops(60, 11)
    ref = run(default_rig_sim(1, "reference"), u)
    np.save(tmp_path / "u.npy", u)
    script = textwrap.dedent(f"""
        import sys
        sys.modules["numba"] = None
        import numpy as np
        from arm_daq_bridge import rig as R, sim_physics_kernel as K
        from arm_daq_bridge.sim_physics import PhysicsConfig, PhysicsSim
        from arm_description.params import load_arm
        assert not K.available() and not K.native_step()
        arm = load_arm()
        rig = R.load_rig("default", 1, arm)
        sim = PhysicsSim(rig.arm, np.radians([0.0, -5.79, -62.46, -19.25]), seed=1,
                         cfg=PhysicsConfig.from_rig(rig), rig=rig)
        assert sim.stepping == "python", sim.stepping
        nominal = PhysicsSim(arm, np.radians([0.0, -5.79, -62.46, -19.25]))  # no whole steps: no kernel
        nominal.write([30.0, 0.0, 0.0, 0.0])
        sim.open()
        out = []
        for row in np.load({str(tmp_path / "u.npy")!r}):
            sim.write(row)
            out.append(sim.motor_angles().tolist() + sim.theta().tolist())
        np.save({str(tmp_path / "out.npy")!r}, np.array(out))
    """)
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120,
                          env=os.environ.copy())
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = np.load(tmp_path / "out.npy")
    np.testing.assert_allclose(out, np.c_[ref["motor"], ref["theta"]], rtol=0, atol=1e-12)
