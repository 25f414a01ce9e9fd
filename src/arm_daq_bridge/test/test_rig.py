"""The simulated rig: spec parsing, seeded draws within bounds, nominal == arm.yaml, the plant it makes.

Known truths used: arm.yaml itself (nominal), the spec's own bounds, the FE model's input u
(arm_fem_model, eq. 18-19) against MuJoCo's inverse dynamics, closed-form gravity torques, the
steady speed of eq. (19) with friction, and the geometry of a dead band.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import mujoco
import numpy as np
import pytest
import yaml

from arm_daq_bridge import rig as R
from arm_daq_bridge.backend import BackendConfigError
from arm_daq_bridge.factory import Settings, make_bridge
from arm_daq_bridge.sim_physics import PhysicsSim
from arm_daq_bridge.sim_physics_mjcf import TRANSMISSION, PhysicsConfig, build_mjcf
from arm_daq_bridge.simcommon import PotModel
from arm_description.params import load_arm

ARM = load_arm()
START = np.radians([0.0, -5.79, -62.46, -19.25])
QUIET = PotModel(noise_volts=0.0, bits=0)


def spec(**sections: object) -> R.RigSpec:
    return R.parse_spec({"format": R.SPEC_FORMAT, **sections}, "<test>", "test")


def sim_of(rig: R.Rig, theta0: np.ndarray = START, **over: object) -> PhysicsSim:
    cfg = replace(PhysicsConfig.from_rig(rig), pot=QUIET, **over)  # type: ignore[arg-type]
    return PhysicsSim(rig.arm, theta0, cfg=cfg, rig=rig)


# ----------------------------------------------------------------------------- the generator


@pytest.mark.parametrize("seed", [0, 1, 7, 12345])
def test_nominal_rig_is_arm_yaml_and_todays_plant_exactly(seed: int) -> None:
    rig = R.load_rig("nominal", seed, ARM)
    assert rig.arm == load_arm()  # every field, the source included
    assert PhysicsConfig.from_rig(rig) == PhysicsConfig()
    assert build_mjcf(rig.arm, PhysicsConfig.from_rig(rig)) == build_mjcf(load_arm())
    assert not rig.compliant
    # a spec with no deviation at all is the nominal rig too
    assert R.make_rig(spec(), seed, ARM).arm == ARM


def test_nominal_knobs_are_the_physics_defaults() -> None:
    d = PhysicsConfig()
    assert (d.coulomb, d.dead_zone, d.driver_tau, d.input_delay) == (
        R.NOMINAL_COULOMB, R.NOMINAL_DEAD_ZONE, R.NOMINAL_DRIVER_TAU, R.NOMINAL_INPUT_DELAY)
    assert (PotModel().noise_volts, PotModel().bits) == (R.NOMINAL_POT_NOISE, R.NOMINAL_POT_BITS)


def test_default_rig_is_reproducible_per_seed_and_differs_between_seeds() -> None:
    a = R.load_rig("default", 3, ARM)
    b = R.load_rig("default", 3, ARM)
    assert a.to_yaml() == b.to_yaml() and a.sha256() == b.sha256()
    texts = {R.load_rig("default", s, ARM).to_yaml() for s in range(20)}
    assert len(texts) == 20


def test_every_draw_lies_within_its_spec_bounds_and_spreads_over_them() -> None:
    sp = R.spec_for("default")
    seeds = range(60)
    rigs = [R.make_rig(sp, s, ARM) for s in seeds]
    ranged = {p: b for p, b in sp.bounds.items() if b is not None and b[0] < b[1]}
    assert len(ranged) >= 40  # the default rig deviates on most keys
    for p, b in sp.bounds.items():
        vals = [r.draws[p] for r in rigs]
        if b is None:
            assert all(v is None for v in vals), p
            continue
        lo, hi = b
        assert all(v is not None and lo <= v <= hi for v in vals), (p, b)
        if lo < hi:  # uniform: 60 draws cover most of the range
            arr = np.asarray(vals, dtype=float)
            assert arr.max() - arr.min() > 0.8 * (hi - lo), p
    for r in rigs:  # the concrete values follow from the draws (checked against arm.yaml)
        for i, (lk, nom) in enumerate(zip(r.arm.links, ARM.links)):
            j = R.JOINTS[i]
            assert lk.mass == pytest.approx(nom.mass * r.draws[f"links.mass_factor.{j}"], rel=1e-12)
            assert lk.com == pytest.approx(nom.com * r.draws[f"links.com_factor.{j}"], rel=1e-12)
            f = r.draws[f"links.inertia_factor.{j}"]
            assert (lk.inertia.x, lk.inertia.y, lk.inertia.z) == pytest.approx(
                (nom.inertia.x * f, nom.inertia.y * f, nom.inertia.z * f), rel=1e-12)
        for i, (m, nom) in enumerate(zip(r.arm.motors, ARM.motors)):
            j = R.JOINTS[i]
            kf, rf = r.draws[f"motors.K_factor.{j}"], r.draws[f"motors.R_factor.{j}"]
            assert m.K_m == pytest.approx(nom.K_m * kf) and m.K_b == pytest.approx(nom.K_b * kf)
            assert m.K_m == m.K_b  # one magnet: the corrected K_m = K_b stays so
            assert pytest.approx(nom.R * rf) == m.R
            assert (m.J_m, m.B_m, m.r) == (nom.J_m, nom.B_m, nom.r)
        lo, hi = sp.bounds["payload.mass"] or (0, 0)
        assert lo <= r.arm.payload_mass <= hi
        assert r.arm.payload_mass != ARM.payload_mass


def test_default_spec_deviations_are_the_documented_plausible_amounts() -> None:
    """The shipped spec stays within the envelope docs/DAQ.md argues (not arbitrary)."""
    b = R.spec_for("default").bounds
    for j in R.JOINTS:
        lo, hi = b[f"links.mass_factor.{j}"] or (1, 1)
        assert lo >= 0.8 and hi <= 1.2
        lo, hi = b[f"links.inertia_factor.{j}"] or (1, 1)
        assert lo >= 0.8 and hi <= 1.2
        for key in ("K_factor", "R_factor"):
            lo, hi = b[f"motors.{key}.{j}"] or (1, 1)
            assert 0.9 <= lo < 1.0 < hi <= 1.1
        lo, hi = b[f"transmission.backlash_deg.{j}"] or (0, 0)
        assert lo >= 0.05 and hi <= 0.5
    # belts (elbow, wrist) are an order of magnitude softer than the gearbox outputs
    belt = (b["transmission.stiffness.elbow"] or (0, 0))[1]
    assert belt * 4 < (b["transmission.stiffness.slew"] or (0, 0))[0]


@pytest.mark.parametrize("doc,needle", [
    ({}, "format: expected 'armlab-rig/1', got None"),
    ({"format": R.SPEC_FORMAT, "lnks": {}}, "unknown key(s) ['lnks']"),
    ({"format": R.SPEC_FORMAT, "links": {"mass": 1.0}}, "links: unknown key(s) ['mass']"),
    ({"format": R.SPEC_FORMAT, "links": {"mass_factor": {"elbo": 1.0}}},
     "links.mass_factor: unknown joint(s) ['elbo']"),
    ({"format": R.SPEC_FORMAT, "links": {"mass_factor": {"slew": 1.0}}},
     "links.mass_factor: missing joint(s) ['shoulder', 'elbow', 'wrist']"),
    ({"format": R.SPEC_FORMAT, "links": {"mass_factor": [1.2, 1.1]}},
     "links.mass_factor.slew: range [lo, hi] needs lo <= hi"),
    ({"format": R.SPEC_FORMAT, "links": {"mass_factor": -1}}, "links.mass_factor.slew: must be > 0, got -1"),
    ({"format": R.SPEC_FORMAT, "payload": {"mass": "heavy"}}, "payload.mass: must be a number or a range"),
    ({"format": R.SPEC_FORMAT, "payload": {"mass": [0.5, 0.6, 0.7]}}, "payload.mass: a range is [lo, hi]"),
    ({"format": R.SPEC_FORMAT,
      "transmission": {"coulomb": {"slew": 0.1, "shoulder": float("nan"), "elbow": 0, "wrist": 0}}},
     "transmission.coulomb.shoulder: must be finite"),
    ({"format": R.SPEC_FORMAT, "transmission": {"backlash_deg": 0.2}},
     "transmission.backlash_deg.slew: backlash needs a finite transmission.stiffness.slew"),
    ({"format": R.SPEC_FORMAT, "driver": {"input_delay": [0, 2]}},
     "driver.input_delay.slew: must be a whole number (no range)"),
    ({"format": R.SPEC_FORMAT, "driver": {"input_delay": 1.5}},
     "driver.input_delay.slew: must be a whole number"),
    ({"format": R.SPEC_FORMAT, "driver": {"dead_zone": 100}}, "driver.dead_zone.slew: must be < 100"),
    ({"format": R.SPEC_FORMAT, "pot": {"bits": 0}}, "pot.bits: must be 1..24 bits"),
    ({"format": R.SPEC_FORMAT,
      "transmission": {"stiffness": {"slew": 0, "shoulder": None, "elbow": None, "wrist": None}}},
     "transmission.stiffness.slew: must be > 0"),
    ([1, 2], "must be a mapping, got list"),
])
def test_bad_spec_names_the_key(doc: object, needle: str) -> None:
    with pytest.raises(R.RigError) as exc:
        R.parse_spec(doc, "my_rig.yaml")
    assert needle in str(exc.value) and "my_rig.yaml" in str(exc.value)


def test_bad_spec_files_and_names(tmp_path: Path) -> None:
    with pytest.raises(R.RigError, match=r"rig spec file not found: .*nope\.yaml"):
        R.spec_for(str(tmp_path / "nope.yaml"))
    bad = tmp_path / "bad.yaml"
    bad.write_text("format: armlab-rig/1\nlinks: {mass_factor: [1, \n")
    with pytest.raises(R.RigError, match=r"bad\.yaml: not valid YAML"):
        R.spec_for(str(bad))
    with pytest.raises(R.RigError, match="rig: must be 'nominal', 'default' or a rig spec file"):
        R.spec_for("")
    with pytest.raises(R.RigError, match="rig_seed: must be an integer"):
        R.make_rig(R.nominal_spec(), 1.5, ARM)  # type: ignore[arg-type]
    com = tmp_path / "com.yaml"
    com.write_text("format: armlab-rig/1\nlinks: {com_factor: {slew: 1, shoulder: 3, elbow: 1, wrist: 1}}\n")
    with pytest.raises(R.RigError, match=r"links\.com_factor\.shoulder: puts the COM beyond the link"):
        R.load_rig(str(com), 0, ARM)


def test_a_spec_file_round_trips_and_the_run_rig_reads_back(tmp_path: Path) -> None:
    f = tmp_path / "lab.yaml"
    f.write_text("format: armlab-rig/1\nname: lab\npayload: {mass: 0.61}\n"
                 "transmission: {stiffness: {slew: null, shoulder: null, elbow: 400, wrist: null}}\n")
    rig = R.load_rig(str(f), 4, ARM)
    assert rig.name == "lab" and rig.arm.payload_mass == 0.61 and rig.stiffness[2] == 400
    assert rig.compliant and math.isinf(rig.stiffness[0])
    run = tmp_path / "run"
    (run / "bag").mkdir(parents=True)
    assert R.load_run_rig(run) is None
    (run / R.RUN_RIG_FILE).write_text(rig.to_yaml())
    data = R.load_run_rig(run)
    assert data == yaml.safe_load(yaml.safe_dump(rig.to_dict()))
    assert R.load_run_rig(run / "bag") == data  # the bag directory finds its run's rig
    assert data is not None and data["arm"]["payload"]["mass"] == 0.61 and data["seed"] == 4
    (run / R.RUN_RIG_FILE).write_text("format: something-else\n")
    with pytest.raises(R.RigError, match="format: expected 'armlab-rig-concrete/1'"):
        R.load_run_rig(run)


# ----------------------------------------------------------------------------- the plant vs the FEM


def _u_inverse(rig: R.Rig, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    """Return the u the rig needs along (q, qd, qdd): inverse dynamics of its rigid model + Coulomb."""
    cfg = replace(PhysicsConfig.from_rig(rig), stiffness=(math.inf,) * 4, backlash=(0.0,) * 4)
    sim = PhysicsSim(rig.arm, q[0], cfg=cfg)
    m, d = sim.model, sim.data
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)  # friction added below in closed form
    gain = np.array([mo.gain for mo in rig.arm.motors])
    out = np.empty_like(q)
    for k in range(len(q)):
        d.qpos[:], d.qvel[:], d.qacc[:] = q[k], qd[k], qdd[k]
        mujoco.mj_inverse(m, d)
        volts = np.linalg.solve(TRANSMISSION.T @ np.diag(gain), d.qfrc_inverse)
        volts += np.asarray(rig.coulomb) * np.sign(np.round(TRANSMISSION @ qd[k], 9)) / gain
        out[k] = 100.0 * volts / rig.arm.supply_voltage
    return out


def _u_fem(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    from arm_fem_model.feedforward import FemFeedforward

    fem = FemFeedforward(load_arm())  # the arm as drawn
    return np.array([np.asarray(fem.sample(q[k], qd[k], qdd[k]).voltage) for k in range(len(q))]) \
        * 100.0 / ARM.supply_voltage


def test_nominal_plant_is_the_fem_and_the_default_rig_is_not() -> None:
    from arm_description.trajectory import plan_paper_move

    tr = plan_paper_move(ARM)
    u_fem = _u_fem(tr.q, tr.qd, tr.qdd)
    nominal = R.load_rig("nominal", 1, ARM)
    u_nom = _u_inverse(replace(nominal, coulomb=(0.0,) * 4), tr.q, tr.qd, tr.qdd)
    assert np.abs(u_nom - u_fem).max() < 1e-7  # FEM = truth on the nominal rig
    rms = []
    for seed in range(5):
        u_rig = _u_inverse(R.load_rig("default", seed, ARM), tr.q, tr.qd, tr.qdd)
        rms.append(np.sqrt(np.mean((u_rig - u_fem) ** 2, axis=0)))
    rms_a = np.array(rms)
    # plausible: every joint's needed input differs by 1..12 u RMS (a few % of the range), never 0
    assert np.all(rms_a > 1.0) and np.all(rms_a < 12.0), rms_a.round(2)


# ----------------------------------------------------------------------------- physics of the deviations


def test_default_rig_starts_in_static_equilibrium_and_holds() -> None:
    rig = R.load_rig("default", 1, ARM)
    sim = sim_of(rig)
    assert rig.compliant and len(sim.c_idx) == 4
    for _ in range(50):  # 2 s braked
        sim.write([0, 0, 0, 0])
    assert np.abs(np.degrees(sim.theta() - START)).max() < 0.01


def test_belt_compliance_gives_the_closed_form_stretch_under_gravity() -> None:
    """Arm horizontal, elbow belt unstretched, braked: the link sags until the belt holds gravity.

    Held torque on the elbow's absolute angle q3 (the wrist's own torque is the wrist belt's):
    f3 = g [m3 c3 + a3 (m4 + m_p)], so the motor-to-link angle difference is f3 / k3 + b3 / 2.
    """
    rig = R.load_rig("default", 2, ARM)
    theta0 = np.zeros(4)
    sim = sim_of(rig, theta0)
    sim.data.qpos[sim.m_q] = TRANSMISSION[sim.c_idx] @ theta0  # no stretch: not in equilibrium
    sim.data.qvel[:] = 0.0
    mujoco.mj_forward(sim.model, sim.data)
    for _ in range(75):  # 3 s, braked
        sim.write([0, 0, 0, 0])
    stretch = sim.motor_angles() - TRANSMISSION @ sim.theta()
    a = rig.arm
    _, _, m3, m4 = (lk.mass for lk in a.links)
    f3 = a.gravity * (m3 * a.links[2].com + a.a3 * (m4 + a.payload_mass))
    expect = f3 / rig.stiffness[2] + rig.backlash[2] / 2
    assert math.degrees(expect) > 0.4  # measurable: several pot LSB (0.085 deg)
    assert stretch[2] == pytest.approx(expect, rel=0.03)
    assert np.degrees(np.abs(sim.theta_dot())).max() < 0.01  # settled (the spring is damped)
    # the nominal (rigid) plant has no such difference
    nom = PhysicsSim(ARM, theta0, cfg=PhysicsConfig(pot=QUIET))
    assert np.allclose(nom.motor_angles(), TRANSMISSION @ nom.theta())


def test_backlash_is_a_reversal_dead_band() -> None:
    """Slew (no gravity load): forward then backward at steady speed; motor-link offset swaps by b."""
    sp = spec(transmission={"stiffness": {"slew": 2500, "shoulder": None, "elbow": None, "wrist": None},
                            "backlash_deg": {"slew": 0.3, "shoulder": 0, "elbow": 0, "wrist": 0},
                            "damping": {"slew": 4, "shoulder": 0, "elbow": 0, "wrist": 0}})
    rig = R.make_rig(sp, 0, ARM)
    sim = sim_of(rig, np.radians([0, 90, 0, 0]))
    offsets = []
    for u in (30.0, -30.0):
        for _ in range(40):
            sim.write([u, 0, 0, 0])
        offsets.append(sim.motor_angles()[0] - sim.theta()[0])
    band = math.degrees(offsets[0] - offsets[1])
    assert band == pytest.approx(0.3, rel=0.03)
    assert offsets[0] > 0 > offsets[1]  # the motor leads the link in the direction of motion


def test_viscous_and_coulomb_friction_set_the_steady_speed_and_the_breakaway() -> None:
    """eq. (19) at steady speed with the rig's losses: omega = (gain V - c) / (damping + viscous)."""
    rig = R.load_rig("default", 5, ARM)
    m = rig.arm.motors[0]
    dz, c, v = rig.dead_zone[0], rig.coulomb[0], rig.viscous[0]
    sim = sim_of(rig, np.radians([0, 90, 0, 0]))
    for _ in range(75):
        sim.write([50, 0, 0, 0])
    volts = (50 - dz) / (100 - dz) * rig.arm.supply_voltage
    expect = (m.gain * volts - c) / (m.damping + v)
    assert sim.theta_dot()[0] == pytest.approx(expect, rel=2e-3)
    frictionless = (m.gain * volts) / m.damping
    assert frictionless / expect > 1.02  # the losses are visible in the speed
    # breakaway: the drive must overcome c; just below it the slew does not turn, above it does
    u_break = dz + (100 - dz) * c / (m.gain * rig.arm.supply_voltage)
    for u, moves in ((0.8 * u_break, False), (1.5 * u_break, True)):
        s = sim_of(rig, np.radians([0, 90, 0, 0]))
        for _ in range(25):
            s.write([u, 0, 0, 0])
        assert (abs(math.degrees(s.theta()[0])) > 0.05) == moves, (u, math.degrees(s.theta()[0]))


def test_brake_engage_lag_lets_the_joint_coast() -> None:
    base = spec(driver={"tau": 0, "brake_engage": {"slew": 0.0, "shoulder": 0, "elbow": 0, "wrist": 0}})
    lag = spec(driver={"tau": 0, "brake_engage": {"slew": 0.04, "shoulder": 0, "elbow": 0, "wrist": 0}})
    coast = []
    for sp in (base, lag):
        sim = sim_of(R.make_rig(sp, 0, ARM), np.radians([0, 90, 0, 0]))
        for _ in range(25):
            sim.write([50, 0, 0, 0])
        w = sim.theta_dot()[0]
        th = sim.theta()[0]
        for _ in range(5):
            sim.write([0, 0, 0, 0])
        coast.append(sim.theta()[0] - th)
    # without a lag the brake stops it at once (the friction constraint: within a few ms); with 40 ms
    # it coasts on, slowed by the motor damping (time constant ~15 ms), but less than w * 40 ms
    assert coast[0] < 0.005 * w
    assert 3 * coast[0] < coast[1] - coast[0] < w * 0.04


def test_default_rig_is_stable_under_random_inputs_at_1ms() -> None:
    rig = R.load_rig("default", 9, ARM)
    sim = sim_of(rig, np.radians([0, 45, -60, 0]))
    rng = np.random.default_rng(0)
    u = np.zeros(4)
    worst = 0.0
    for k in range(500):  # 20 s of PRBS-like steps
        if k % 5 == 0:
            u = rng.choice([-25.0, 0.0, 25.0], size=4)
        sim.write(u)
        th = sim.theta()
        assert np.all(np.isfinite(th)) and np.all(np.isfinite(sim.theta_dot()))
        lim_ok = [ARM.limits[j].lower - 0.2 <= th[j] <= ARM.limits[j].upper + 0.2 for j in range(4)]
        assert all(lim_ok)
        worst = max(worst, float(np.abs(sim.motor_angles() - TRANSMISSION @ th).max()))
    assert math.degrees(worst) < 5.0  # the springs never run away


def test_pots_noise_and_quantisation_come_from_the_rig() -> None:
    rig = R.load_rig("default", 1, ARM)
    cfg = PhysicsConfig.from_rig(rig)
    assert cfg.pot.noise_volts == rig.pot_noise_volts and cfg.pot.bits == 12
    lo, hi = R.spec_for("default").bounds["pot.noise_volts"] or (0, 0)
    assert R.NOMINAL_POT_NOISE < lo <= rig.pot_noise_volts <= hi
    sim = PhysicsSim(rig.arm, START, cfg=cfg, seed=3)
    v = np.array([sim.read() for _ in range(400)])
    lsb = 5.0 / 4096
    assert np.allclose(v / lsb, np.round(v / lsb))
    assert np.std(v[:, 0]) == pytest.approx(rig.pot_noise_volts, rel=0.15)


# ----------------------------------------------------------------------------- the bridge's settings


def test_bridge_settings_select_the_rig_and_keep_the_fem_arm() -> None:
    b = make_bridge(Settings(rig="default", rig_seed=4))
    backend = b.backend
    assert isinstance(backend, PhysicsSim) and backend.rig is not None
    assert backend.rig.to_yaml() == R.load_rig("default", 4, replace(ARM, sample_time=0.04)).to_yaml()
    assert backend.arm.links != ARM.links  # the plant runs the rig's arm ...
    assert b.arm.links == ARM.links        # ... the bridge (limits, status) keeps the arm as drawn
    nom = make_bridge(Settings()).backend
    assert isinstance(nom, PhysicsSim) and nom.rig is not None and nom.rig.name == "nominal"
    assert nom.cfg == PhysicsConfig(pot=PotModel(noise_volts=0.0007))


@pytest.mark.parametrize("settings,needle", [
    (Settings(rig="default", coulomb=(1.0, 1.0, 1.0, 1.0)), "coulomb: the rig 'default' sets it"),
    (Settings(rig="default", pot_noise_volts=0.01), "pot_noise_volts: the rig 'default' sets it"),
    (Settings(rig="default", plant="table2"), "rig: 'default' simulates the physics plant only"),
    (Settings(rig="/no/such/rig.yaml"), "rig spec file not found: /no/such/rig.yaml"),
    (Settings(rig=""), "rig: must be 'nominal', 'default' or a rig spec file"),
])
def test_bad_rig_settings_are_refused_naming_the_key(settings: Settings, needle: str) -> None:
    with pytest.raises(BackendConfigError) as exc:
        make_bridge(settings)
    assert needle in str(exc.value)
