"""Build a bridge from plain settings (no ROS): used by the node, the tests and the bench."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from arm_description.bounds import Bound, BoundError, check_value
from arm_description.params import ArmParams, ParameterError, load_arm

from .backend import Backend, BackendConfigError
from .bridge import Bridge
from .calibration import Calibration, load_calibration, parse_calibration
from .control import ControlConfig
from .rig import DEFAULT_RIG_SEED, Rig, RigError, load_rig
from .safety import SafetyConfig
from .servo import BOUNDS as SERVO_BOUNDS
from .servo import DEFAULT_KI, DEFAULT_KP, ServoError, gains_from_parameters
from .sim_physics_mjcf import PhysicsConfig
from .simcommon import PotModel

BACKENDS = ("sim", "labjack_ue9", "nidaqmx", "composite")
PLANTS = ("physics", "table2")
TIMINGS = ("realtime", "lockstep")
#: the paper move's start pose theta (deg), docs/DESIGN.md section 4
PAPER_START_DEG = (0.0, -5.79, -62.46, -19.25)
#: the longest the bridge may go on without a valid command, or overrunning, before it reacts (s)
MAX_REACTION_S = 0.5

#: every safety-relevant knob of the bridge (node parameters of the same names; docs/DAQ.md).
#: Checked by the node when it declares them and by :func:`check` for :class:`Settings`.
BOUNDS: dict[str, Bound] = {
    "rate": Bound(2.0, 2000.0, "Hz"),
    "limit_margin_deg": Bound(0.0, 20.0, "deg"),
    "stop_time": Bound(0.0, 10.0, "s"),
    "watchdog_samples": Bound(1, 1000, "samples", integer=True),
    "overrun_limit": Bound(1, 1000, "samples", integer=True),
    "lockstep_timeout": Bound(0.0, 10.0, "s", lo_open=True),
    "physics_dt": Bound(1e-5, 0.5, "s"),
    "command_max_age": Bound(0.0, MAX_REACTION_S, "s"),
    "start_timeout": Bound(0.0, 10.0, "s", lo_open=True),
    "realtime_priority": Bound(0, 99, "(SCHED_FIFO; 0: off)", integer=True),
    "kp": SERVO_BOUNDS["kp"], "ki": SERVO_BOUNDS["ki"],
    "discovery_wait": Bound(0.1, 10.0, "s"),
    "pot_noise_volts": Bound(0.0, 0.5, "V"),
}


@dataclass
class Settings:
    """Every knob of the bridge, with the node's defaults."""

    backend: str = "sim"
    plant: str = "physics"
    table2_model: str = "sdp"
    timing: str = "realtime"
    rate: float = 25.0
    seed: int = 0
    arm_file: str = ""
    channel_map_file: str = ""
    calibration_file: str = ""
    initial_positions: tuple[float, ...] = PAPER_START_DEG
    torque_constant: str = ""
    supply_voltage: float = 0.0
    pot_noise_volts: float = 0.0007
    coulomb: tuple[float, ...] = PhysicsConfig.coulomb
    dead_zone: tuple[float, ...] = PhysicsConfig.dead_zone
    driver_tau: tuple[float, ...] = PhysicsConfig.driver_tau
    input_delay: tuple[int, ...] = PhysicsConfig.input_delay
    physics_dt: float = 0.001
    watchdog_samples: int = 2
    overrun_limit: int = 3
    limit_margin_deg: float = 2.0
    stop_time: tuple[float, ...] = SafetyConfig.stop_time
    lockstep_timeout: float = 1.0
    command_max_age: float | None = None  # s; None: half a sample period (this sample's values only)
    #: what is applied while active (arm_daq_bridge.control): servo | open_loop | direct
    control: str = "direct"
    feedforward: str = "none"  # none | fem | dbm (servo and open_loop)
    kp: tuple[float, ...] = DEFAULT_KP
    ki: tuple[float, ...] = DEFAULT_KI
    start_timeout: float = 1.0  # s: active without any stream sample this long -> watchdog
    labjack_ip: str = ""
    nidaqmx_device: str = "Dev1"
    #: simulated rig of the physics plant: nominal | default | a rig spec file (arm_daq_bridge.rig)
    rig: str = "nominal"
    rig_seed: int = DEFAULT_RIG_SEED
    extra: dict[str, Any] = field(default_factory=dict)


def _choice(key: str, value: str, options: tuple[str, ...]) -> str:
    if value not in options:
        raise BackendConfigError(f"{key}: must be one of {list(options)}, got {value!r}")
    return value


def _vec(key: str, value: Any, n: int = 4) -> tuple[float, ...]:
    vals = tuple(float(v) for v in value)
    if len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise BackendConfigError(f"{key}: need {n} finite numbers, got {list(value)}")
    return vals


def load_arm_for(s: Settings) -> ArmParams:
    """Return the arm with the chosen torque constant, supply voltage and sample time."""
    try:
        arm = load_arm(s.arm_file or None)
        if s.torque_constant:
            arm = arm.with_torque_constant(s.torque_constant)
        if s.supply_voltage:
            arm = arm.with_supply_voltage(s.supply_voltage)
    except ParameterError as exc:
        raise BackendConfigError(str(exc)) from None
    _bounded("rate", s.rate)
    return replace(arm, sample_time=1.0 / s.rate)


def _bounded(key: str, value: Any) -> None:
    try:
        check_value(key, value, BOUNDS)
    except BoundError as exc:
        raise BackendConfigError(str(exc)) from None


def check(s: Settings) -> None:
    """Validate the choices and bounds (raises BackendConfigError naming the key and the range)."""
    for key in ("rate", "limit_margin_deg", "stop_time", "watchdog_samples", "overrun_limit",
                "lockstep_timeout", "physics_dt", "pot_noise_volts", "start_timeout", "kp", "ki"):
        _bounded(key, getattr(s, key))
    control_config(s)
    if s.command_max_age is not None:
        _bounded("command_max_age", s.command_max_age)
    period = 1.0 / s.rate
    for key in ("watchdog_samples", "overrun_limit"):
        n = int(getattr(s, key))
        if n * period > MAX_REACTION_S + 1e-12:
            raise BackendConfigError(
                f"{key}: {n} samples at {s.rate:g} Hz is {n * period:g} s; at most {MAX_REACTION_S:g} s "
                f"(here at most {max(0, math.floor(MAX_REACTION_S * s.rate + 1e-9))} samples)")
    if s.backend == "sim" and s.plant == "physics" and s.physics_dt > period + 1e-12:
        raise BackendConfigError(
            f"physics_dt: must be <= the sample period {period:g} s, got {s.physics_dt!r}")
    _choice("backend", s.backend, BACKENDS)
    _choice("plant", s.plant, PLANTS)
    _choice("timing", s.timing, TIMINGS)
    _vec("initial_positions", s.initial_positions)
    for key in ("coulomb", "dead_zone", "driver_tau", "stop_time"):
        if any(v < 0 for v in _vec(key, getattr(s, key))):
            raise BackendConfigError(f"{key}: values must be >= 0, got {list(getattr(s, key))}")
    if any(int(v) != v or v < 0 for v in _vec("input_delay", s.input_delay)):
        raise BackendConfigError(
            f"input_delay: need 4 whole numbers of samples >= 0, got {list(s.input_delay)}")
    if s.timing == "lockstep" and s.backend != "sim":
        raise BackendConfigError(f"timing: lockstep needs the simulated backend, got backend {s.backend!r}")
    if not isinstance(s.rig, str) or not s.rig:
        raise BackendConfigError(f"rig: must be 'nominal', 'default' or a rig spec file, got {s.rig!r}")
    if s.rig != "nominal" and (s.backend != "sim" or s.plant != "physics"):
        raise BackendConfigError(f"rig: {s.rig!r} simulates the physics plant only (backend sim, plant "
                                 f"physics), got backend {s.backend!r}, plant {s.plant!r}")
    if not (math.isfinite(s.pot_noise_volts) and s.pot_noise_volts >= 0):
        raise BackendConfigError(f"pot_noise_volts: must be >= 0, got {s.pot_noise_volts!r}")


def make_backend(s: Settings, arm: ArmParams) -> tuple[Backend, PotModel | None]:
    """Return the backend object (not yet opened) and, for simulations, its pot model."""
    theta0 = np.radians(np.asarray(s.initial_positions, dtype=float))
    if s.backend == "sim":
        pot = PotModel(noise_volts=s.pot_noise_volts)
        if s.plant == "physics":
            from .sim_physics import PhysicsSim  # MuJoCo: loaded only for the plant that needs it

            rig = make_rig_for(s, arm)
            if rig.name != "nominal":
                return PhysicsSim(rig.arm, theta0, seed=s.seed,
                                  cfg=PhysicsConfig.from_rig(rig, physics_dt=s.physics_dt), rig=rig), pot
            cfg = PhysicsConfig(physics_dt=s.physics_dt, coulomb=tuple(s.coulomb),
                                dead_zone=tuple(s.dead_zone),
                                driver_tau=tuple(s.driver_tau),
                                input_delay=tuple(int(v) for v in s.input_delay), pot=pot)
            return PhysicsSim(arm, theta0, seed=s.seed, cfg=cfg, rig=rig), pot
        from .sim_table2 import Table2Sim, find_table2_file, load_linear_file

        path = find_table2_file()
        linear = load_linear_file(path) if path else None
        return Table2Sim(arm, theta0, seed=s.seed, model=s.table2_model, pot=pot, linear=linear), pot
    from .composite import ChannelMap, CompositeBackend, default_channel_map, load_channel_map

    if s.channel_map_file:
        cmap = load_channel_map(s.channel_map_file)
    elif s.backend == "composite":
        raise BackendConfigError("channel_map_file: required for backend 'composite'")
    else:
        cmap = default_channel_map(s.backend)
    cmap = ChannelMap(cmap.joints, labjack_ip=s.labjack_ip or cmap.labjack_ip,
                      nidaqmx_device=s.nidaqmx_device or cmap.nidaqmx_device,
                      supply_channel=cmap.supply_channel,
                      labjack_immediate_writes=cmap.labjack_immediate_writes,
                      labjack_watchdog_timeout=cmap.labjack_watchdog_timeout)
    if s.backend != "composite":
        devices = {j.device for j in cmap.joints}
        if devices != {s.backend}:
            raise BackendConfigError(
                f"channel map routes joints to {sorted(devices)}, but backend is {s.backend!r}; "
                "use backend 'composite' for more than one board")
    return CompositeBackend(cmap), None


#: plant knobs a non-nominal rig sets itself (a parameter that differs from its default is refused)
RIG_KNOBS = ("coulomb", "dead_zone", "driver_tau", "input_delay", "pot_noise_volts")


def make_rig_for(s: Settings, arm: ArmParams) -> Rig:
    """Return the concrete rig of the settings (``rig``, ``rig_seed``) drawn around ``arm``.

    ``nominal``: the arm as drawn with the plant knobs of the parameters (today's plant, tunable).
    Any other rig sets those knobs itself; a knob parameter changed from its default is an error
    (which value would win would be a guess).
    """
    try:
        rig = load_rig(s.rig, s.rig_seed, arm)
    except RigError as exc:
        raise BackendConfigError(str(exc)) from None
    if rig.name != "nominal":
        d = Settings()
        for key in RIG_KNOBS:
            given, default = getattr(s, key), getattr(d, key)
            if isinstance(default, tuple):
                given, default = tuple(float(v) for v in given), tuple(float(v) for v in default)
            if given != default:
                raise BackendConfigError(
                    f"{key}: the rig {rig.name!r} sets it; use rig:=nominal to tune it by parameter, or "
                    f"put it in a rig spec file (got {getattr(s, key)!r})")
    return rig


def make_calibration(s: Settings, pot: PotModel | None) -> Calibration:
    """Calibration file if given; the simulated pots' exact calibration for the sim; else an error."""
    if s.calibration_file:
        return load_calibration(s.calibration_file)
    if pot is not None:
        return parse_calibration({"joints": pot.calibration()}, "<simulated pots>")
    return load_calibration(nominal_calibration_path())


def nominal_calibration_path() -> str:
    """Return the shipped nominal calibration (350 deg pots centred at 2.5 V); calibrate the rig instead."""
    cand = Path(__file__).resolve().parent / "config" / "calibration_nominal.yaml"
    if cand.is_file():
        return str(cand)
    try:
        from ament_index_python.packages import get_package_share_directory

        share = Path(get_package_share_directory("arm_daq_bridge"))
        return str(share / "config" / "calibration_nominal.yaml")
    except Exception:
        raise BackendConfigError(
            "calibration_file: not given and the nominal calibration is not installed") from None


def make_bridge(s: Settings) -> Bridge:
    """Validate the settings and build the (unopened) bridge."""
    check(s)
    arm = load_arm_for(s)
    backend, pot = make_backend(s, arm)
    cal = make_calibration(s, pot)
    safety = SafetyConfig(watchdog_samples=int(s.watchdog_samples), overrun_limit=int(s.overrun_limit),
                          limit_margin=math.radians(s.limit_margin_deg), stop_time=tuple(s.stop_time))
    return Bridge(backend, cal, arm, safety, command_max_age=s.command_max_age, control=control_config(s),
                  start_timeout=s.start_timeout)


def control_config(s: Settings) -> ControlConfig:
    """Return the controller's choice and gains of the settings (BackendConfigError naming the key)."""
    try:
        gains = gains_from_parameters({"kp": list(s.kp), "ki": list(s.ki)}, 4)
        return ControlConfig(control=str(s.control), feedforward=str(s.feedforward), gains=gains)
    except ServoError as exc:
        raise BackendConfigError(str(exc)) from None
