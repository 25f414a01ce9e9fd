"""The identification experiment keeps every joint inside its soft limits on both simulated plants.

The plants are the bridge's own plant classes (arm_daq_bridge.sim_table2 / sim_physics), driven
here ROS-free sample by sample exactly as the bridge does (read pots -> input -> write, which
advances the plant by one sample).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from arm_daq_bridge.sim_physics import PhysicsSim
from arm_daq_bridge.sim_table2 import Table2Sim
from arm_description.interfaces import JOINT_NAMES
from arm_description.params import load_arm
from arm_supervisor.experiment import (
    DEFAULT_EXCITATION,
    ExperimentConfig,
    ExperimentError,
    JointExcitation,
    PrbsExperiment,
    balanced_multilevel,
    gravity_offsets,
)

ARM = load_arm()
START = np.radians([0.0, -5.79, -62.46, -19.25])  # the paper's start pose (elbow up)
SOFT_LO = np.degrees([lim.lower for lim in ARM.limits])
SOFT_HI = np.degrees([lim.upper for lim in ARM.limits])


def _pot_to_theta(sim: Table2Sim | PhysicsSim) -> tuple[np.ndarray, np.ndarray]:
    cal = sim.pot.calibration()
    gain = np.array([cal[n]["gain"] for n in JOINT_NAMES])
    off = np.array([cal[n]["offset"] for n in JOINT_NAMES])
    return gain, off


def _drive(sim: Table2Sim | PhysicsSim, source) -> np.ndarray:  # type: ignore[no-untyped-def]
    """Run ``source(theta_measured) -> u`` on the plant; returns the true angles (deg) per sample."""
    sim.open()
    gain, off = _pot_to_theta(sim)
    out = []
    for _ in range(2000):
        u = source(gain * sim.read() + off)
        if u is None:
            break
        sim.write(u)
        out.append(np.degrees(sim.theta()))
    return np.array(out)


@pytest.mark.parametrize("plant", ["table2", "physics"])
def test_prbs_stays_inside_the_soft_limits(plant: str) -> None:
    sim = Table2Sim(ARM, START, seed=5) if plant == "table2" else PhysicsSim(ARM, START, seed=5)
    cfg = ExperimentConfig(n_samples=2000, seed=11)
    if plant == "physics":  # identify's default: hold gravity at the band centre
        cfg = cfg.with_offsets(list(gravity_offsets(cfg, ARM)))
    exp = PrbsExperiment(cfg, ARM)
    theta = _drive(sim, lambda th: None if exp.done else exp.step(th))
    assert theta.shape == (2000, 4)
    # Inside the soft limits with the margin's worth of room to spare (half of it at least), and
    # within a stopping distance of the band.
    assert np.all(theta.min(axis=0) > SOFT_LO + 5.0), theta.min(axis=0)
    assert np.all(theta.max(axis=0) < SOFT_HI - 5.0), theta.max(axis=0)
    assert np.all(theta.min(axis=0) > exp.lo - 15.0) and np.all(theta.max(axis=0) < exp.hi + 15.0)
    u = np.array(exp.log.u)
    assert np.all(np.abs(u) <= 100.0)
    summary = exp.summary()
    for j, name in enumerate(JOINT_NAMES):
        s = summary[name]
        assert isinstance(s, dict)
        # The joint really moves (an experiment that holds still identifies nothing) ...
        assert theta[:, j].max() - theta[:, j].min() > 20.0, (name, s)
        # ... and the guard acts near the band edges only, not most of the time (the table2 elbow,
        # whose SDP gain depends on the sign of u, needs it most: about 30 %).
        assert s["guard_fraction"] < 0.4, (name, s)
    # The PRBS part is multi-level: every configured magnitude occurs on every joint.
    for j, ex in enumerate(DEFAULT_EXCITATION):
        used = set(np.round(np.abs(exp.prbs[:, j]), 9))
        assert used == set(np.abs(np.asarray(ex.levels, dtype=float))), (j, used)


def test_balanced_blocks_sum_to_zero_and_keep_every_level() -> None:
    levels = (-60, -40, -20, 20, 40, 60)
    seq = balanced_multilevel(2000, levels, 4, seed=3, block=8)
    assert seq.shape == (2000,)
    per_block = 4 * 8
    sums = [seq[i:i + per_block].sum() for i in range(0, 2000 - per_block + 1, per_block)]
    assert np.allclose(sums, 0.0)
    assert set(np.abs(seq)) == {20.0, 40.0, 60.0}
    raw = balanced_multilevel(2000, levels, 4, seed=3, block=0)
    assert abs(np.cumsum(raw)).max() > abs(np.cumsum(seq)).max()  # balancing bounds the drift


@pytest.mark.parametrize("block", [0, 8])
def test_without_the_guard_the_joints_leave_the_band(block: int) -> None:
    """Negative control: the same PRBS open loop, unbalanced (block 0) or balanced, on the table2 plant."""
    sim = Table2Sim(ARM, START, seed=5)
    seqs = np.stack([balanced_multilevel(2000, ex.levels, ex.clock, 11 + 7919 * j, block)
                     for j, ex in enumerate(DEFAULT_EXCITATION)], axis=1)
    it = iter(seqs)
    theta = _drive(sim, lambda th: next(it, None))
    exp = PrbsExperiment(ExperimentConfig(seed=11), ARM)
    beyond = np.maximum(exp.lo - theta.min(axis=0), theta.max(axis=0) - exp.hi)
    assert beyond.max() > 25.0, beyond
    if block == 0:  # unbalanced, the random walk reaches the soft limits
        assert ((theta.min(axis=0) < SOFT_LO) | (theta.max(axis=0) > SOFT_HI)).any()


def test_same_seed_same_inputs_and_joints_are_uncorrelated() -> None:
    a = PrbsExperiment(ExperimentConfig(seed=3), ARM).prbs
    b = PrbsExperiment(ExperimentConfig(seed=3), ARM).prbs
    c = PrbsExperiment(ExperimentConfig(seed=4), ARM).prbs
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    corr = np.corrcoef(a.T)
    assert np.max(np.abs(corr - np.eye(4))) < 0.15


def test_guard_reverses_towards_the_band() -> None:
    exp = PrbsExperiment(ExperimentConfig(n_samples=20), ARM)
    hi = exp.hi.copy()
    th = np.radians(hi + 1.0)  # every joint beyond its upper band edge
    u = exp.step(th)
    assert np.all(u < 0.0)
    exp2 = PrbsExperiment(ExperimentConfig(n_samples=20), ARM)
    u2 = exp2.step(np.radians(exp2.lo - 1.0))
    assert np.all(u2 > 0.0)


@pytest.mark.parametrize(("change", "match"), [
    ({"n_samples": 3}, "samples: need at least 10"),
    ({"center_deg": (0.0, 175.0, 0.0, 0.0)}, r"shoulder: centre 175 deg lies outside"),
    ({"joints": (JointExcitation(levels=(-50, 50)), *DEFAULT_EXCITATION[1:])},
     "slew.levels: need at least two different magnitudes"),
    ({"joints": (JointExcitation(levels=(-150, 50, 20)), *DEFAULT_EXCITATION[1:])}, r"slew.levels: .*±100"),
    ({"lookahead": -1.0}, "lookahead"),
    ({"joints": DEFAULT_EXCITATION[:3]}, "need 4 excitations"),
])
def test_bad_configuration_is_rejected(change: dict[str, object], match: str) -> None:
    from dataclasses import replace

    with pytest.raises(ExperimentError, match=match):
        PrbsExperiment(replace(ExperimentConfig(), **change), ARM)  # type: ignore[arg-type]


def test_nan_measurement_is_rejected() -> None:
    exp = PrbsExperiment(ExperimentConfig(n_samples=20), ARM)
    with pytest.raises(ExperimentError, match="finite"):
        exp.step([0.0, math.nan, 0.0, 0.0])


def _physics_record(seed: int = 5) -> tuple[PrbsExperiment, np.ndarray, np.ndarray]:
    """Run the default identification experiment on the physics plant, ROS-free: (exp, u, deg)."""
    sim = PhysicsSim(ARM, START, seed=seed)
    cfg = ExperimentConfig(n_samples=2000, seed=1)
    cfg = cfg.with_offsets(list(gravity_offsets(cfg, ARM)))
    exp = PrbsExperiment(cfg, ARM)
    _drive(sim, lambda th: None if exp.done else exp.step(th))
    return exp, np.array(exp.log.u), np.array(exp.log.theta)


def test_fit_start_leaves_out_the_release_transient() -> None:
    exp, _, th = _physics_record()
    k = exp.fit_start(settle=10)
    # The paper's start pose has the shoulder at -5.8 deg, below its band: the record starts later,
    # and from there on the joints have all been inside their bands.
    assert 10 < k < 300
    entered = (th >= exp.lo) & (th <= exp.hi)
    assert not entered[: k - 10].all(axis=1).all()
    assert all(entered[: k - 9, j].any() for j in range(4))
    assert not entered[: k - 11, :].any(axis=0).all()  # one joint entered only at k - 10
    empty = PrbsExperiment(ExperimentConfig(n_samples=20), ARM)
    assert empty.fit_start() == 0


def test_physics_identification_gives_models_that_hold_and_do_not_saturate(tmp_path) -> None:
    """Identify on the physics plant end to end without ROS; the paper's move does not saturate.

    The experiment, dbm_identify with the operating point and u_g(q), then the DBM feedforward of
    the paper's move (issue 13: the elbow's DBM sat at +100 for 99 % of the move).
    """
    from arm_dbm_model.feedforward import feedforward_sequence
    from arm_dbm_model.identify_cli import main as dbm_identify
    from arm_dbm_model.models_io import load_models
    from arm_description.trajectory import plan_paper_move

    exp, u, th = _physics_record()
    csv = tmp_path / "d.csv"
    header = ",".join([f"u_{j}" for j in JOINT_NAMES] + [f"y_{j}" for j in JOINT_NAMES])
    np.savetxt(csv, np.hstack([u, th]), delimiter=",", header=header, comments="", fmt="%.9g")
    out = tmp_path / "m.yaml"
    rc = dbm_identify([str(csv), "--out", str(out), "--coordinates", "motor", "--skip", str(exp.fit_start()),
                       "--gravity", "shoulder,elbow,wrist"])
    assert rc == 0
    ms = load_models(out)
    for j in JOINT_NAMES:
        stats = ms.joints[j].linear_stats
        assert stats["rt2"] > 0.99, (j, stats["rt2"])
        assert "u0" in stats and abs(stats["checks"]["speed_ratio"] - 1.0) < 0.3, (j, stats["checks"])
    # The holding input the models predict at the band centre against the experiment's gravity
    # offset there (the FE model's, which on today's nominal plant is the plant's).
    centre = np.array(exp.center)
    q = ms.to_model_coordinates(centre[None, :], JOINT_NAMES)[0]
    qd = dict(zip(JOINT_NAMES, q))
    for c, j in enumerate(JOINT_NAMES[1:], 1):
        op = ms.operating_input(j)
        assert op is not None and op.terms
        assert op.hold(float(q[c]), qd) == pytest.approx(exp.offset[c], abs=3.0), j
    plan = plan_paper_move(ARM)
    ref = np.degrees(np.asarray(plan.q))
    u_dbm, _ = feedforward_sequence(ref, out, ARM.sample_time, joints=JOINT_NAMES)
    sat = np.mean(np.abs(u_dbm) >= 99.999, axis=0)
    assert np.all(sat <= 0.05), sat


def _rig_record(trim: int, rig_seed: int = 1) -> tuple[PrbsExperiment, object]:
    """Run the default experiment (FE model's gravity offsets) on the default rig's plant, ROS-free."""
    from arm_daq_bridge import rig as R
    from arm_daq_bridge.sim_physics import PhysicsConfig

    rig = R.load_rig("default", rig_seed, ARM)
    sim = PhysicsSim(rig.arm, START, seed=0, cfg=PhysicsConfig.from_rig(rig), rig=rig)
    cfg = ExperimentConfig(n_samples=2000, seed=1, trim_samples=trim)
    cfg = cfg.with_offsets(list(gravity_offsets(cfg, ARM)))
    exp = PrbsExperiment(cfg, ARM)
    _drive(sim, lambda th: None if exp.done else exp.step(th))
    return exp, rig


def test_trim_phase_measures_the_rigs_holding_input_and_the_shoulder_covers_its_band() -> None:
    """Check the trim phase against the default rig's own holding input (issue 13 follow-up).

    On the default rig the FE model's offset let the shoulder sag to its band's lower edge; the trim
    phase measures the rig's holding input (its gravity, from the rig's true arm through the FE
    model, plus the Coulomb friction it was lifted against) and the band is covered.
    """
    plain, _ = _rig_record(0)
    trimmed, rig = _rig_record(200)
    sh = JOINT_NAMES.index("shoulder")
    assert np.array(plain.log.theta)[:, sh].max() < 40.0  # measured 33.0 of the 0..70 deg band
    th = np.array(trimmed.log.theta)[200:, sh]
    assert th.max() > 60.0 and th.min() < 10.0
    assert trimmed.trimmed_offset is not None
    m = rig.arm.motors[sh]  # type: ignore[attr-defined]
    # N m at the joint per unit u at stall (eq. 19)
    per_u = m.K_m / m.R * rig.arm.supply_voltage / 100.0 * m.r  # type: ignore[attr-defined]
    truth = gravity_offsets(trimmed.cfg, rig.arm)[sh] + rig.coulomb[sh] / per_u  # type: ignore[attr-defined]
    assert trimmed.trimmed_offset[sh] == pytest.approx(truth, abs=2.0)
    assert trimmed.fit_start() >= 200
    # from sample 200 on the input is the PRBS about the trimmed offset (guard aside)
    u = np.array(trimmed.log.u)[200:, sh]
    g = np.array(trimmed.log.guard)[200:, sh]
    p = trimmed.prbs[200:, sh]
    free = ~g & (np.abs(trimmed.trimmed_offset[sh] + p) < 100.0)
    np.testing.assert_allclose(u[free], trimmed.trimmed_offset[sh] + p[free], atol=1e-9)


def test_trim_samples_is_validated() -> None:
    with pytest.raises(ExperimentError, match="trim_samples"):
        PrbsExperiment(ExperimentConfig(n_samples=100, trim_samples=100), ARM)
    with pytest.raises(ExperimentError, match="trim_ki"):
        PrbsExperiment(ExperimentConfig(n_samples=100, trim_ki=-1.0), ARM)
