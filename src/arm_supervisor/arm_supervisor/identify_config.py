"""The ``identify`` experiment's configuration (ROS-free): command-line options -> :class:`IdentifyConfig`.

:func:`build_config` validates every option (a bad one raises
:class:`arm_supervisor.bridge_client.UsageError`, :class:`arm_description.params.ParameterError` or
:class:`arm_supervisor.experiment.ExperimentError` naming it: exit 2) and derives the experiment
(:class:`arm_supervisor.experiment.ExperimentConfig`): the gravity offset and its trim phase, the
guard's look-ahead grown by the command lead, the rig of the simulated bridge.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

from arm_description.interfaces import JOINT_NAMES
from arm_description.params import ArmParams, load_arm

from .bridge_client import UsageError
from .experiment import ExperimentConfig, gravity_offsets
from .namespaces import out_dir_name

#: Joints whose gravity-holding input at the band centre exceeds this (u) get the u_g(q) model.
GRAVITY_MIN_U = 0.5
#: Samples of the experiment's trim phase when the gravity offset is on (arm_supervisor.experiment,
#: point 5: the holding input measured on the arm itself; 8 s at 0.04 s, left out of the fit).
TRIM_SAMPLES = 200
PLANTS = ("physics", "table2")


@dataclass(frozen=True)
class IdentifyConfig:
    """Everything ``identify`` needs."""

    experiment: ExperimentConfig
    out: Path
    models_out: Path
    plant: str | None = None
    bridge_seed: int = 0
    record: bool = True
    fit: bool = True
    sdp: bool = False
    coordinates: str = "motor"
    gravity_joints: tuple[str, ...] = ()
    fit_from_band: bool = True
    wait_timeout: float = 30.0
    joint_state_timeout: float = 2.0
    service_timeout: float = 5.0
    settle: float = 0.3  # s between "graph ready" and activation when recording
    command_lead: int = 2  # samples: each command is sent this many samples before it applies
    arm_file: str = ""
    rig: str = ""  # the bridge's rig parameter (physics plant), its seed and the concrete rig.yaml text
    rig_seed: int = 1
    rig_yaml: str = ""


def argument_parser() -> argparse.ArgumentParser:
    """Arguments of ``identify``."""
    ap = argparse.ArgumentParser(prog="identify", description="PRBS identification experiment (section 5): "
                                 "excite all joints, record, identify the DBM models.")
    ap.add_argument("--samples", type=int, default=2000, help="experiment samples (default 2000)")
    ap.add_argument("--seed", type=int, default=1, help="PRBS seed (default 1)")
    ap.add_argument("--out", help="output folder (default runs/identify_<UTC timestamp>, "
                    "runs/identify_<UTC timestamp>_NS under a namespace)")
    ap.add_argument("--models-out", metavar="FILE", help="models file to write (default OUT/models.yaml)")
    ap.add_argument("--plant", choices=PLANTS, help="start a simulated bridge with this plant (lockstep)")
    ap.add_argument("--rig", metavar="default|nominal|PATH", default=None,
                    help="simulated rig of --plant physics (default: default, seed 1; docs/DAQ.md)")
    ap.add_argument("--rig-seed", type=int, default=None, metavar="N", help="seed of the rig (default 1)")
    ap.add_argument("--bridge-seed", type=int, default=0, help="simulation seed of the started bridge")
    ap.add_argument("--center", type=float, nargs=4, metavar="DEG",
                    help="centre of the excitation bands, DH angles in degrees")
    ap.add_argument("--lookahead", type=float, help="guard look-ahead in seconds (default 0.3)")
    ap.add_argument("--margin", type=float, help="distance kept from the soft limits, deg (default 10)")
    ap.add_argument("--gravity-offset", choices=("auto", "on", "off"), default="auto",
                    help="add the FE model's gravity-holding input at the band centre to every joint's "
                    "PRBS (auto: on, except for --plant table2, whose models have no gravity)")
    ap.add_argument("--gravity-model", choices=("auto", "on", "off"), default="auto",
                    help="fit the state-dependent input offset u_g(q) for the joints that get a gravity "
                    "offset (auto: when the gravity offset is on)")
    ap.add_argument("--fit-from", choices=("auto", "band", "start"), default="auto",
                    help="fit from where every joint entered its band (band) or from the first sample "
                    "(start); auto: band when the gravity offset is on, else start (Table 2's deviations are "
                    "from the release angle)")
    ap.add_argument("--no-record", action="store_true", help="do not start the recorder (and do not fit)")
    ap.add_argument("--no-fit", action="store_true", help="do not run dbm_identify afterwards")
    ap.add_argument("--sdp", action="store_true", help="also fit SDP models (dbm_identify --sdp)")
    ap.add_argument("--coordinates", choices=("auto", "joint", "motor"), default="auto",
                    help="angles the models describe (dbm_identify --coordinates; auto: joint for --plant "
                    "table2, whose models are Table 2's per-joint angles, else motor: the belt-driven "
                    "elbow and wrist motors drive absolute link angles)")
    ap.add_argument("--wait-timeout", type=float, default=30.0, help="seconds to wait for the graph")
    ap.add_argument("--joint-state-timeout", type=float, default=2.0,
                    help="fail when /joint_states stop for this long (s)")
    ap.add_argument("--arm-file", default="", help="arm parameter file (default: the shipped one)")
    ap.add_argument("--command-lead", type=int, default=2, metavar="N",
                    help="send each command N samples before the sample it applies at (default 2, 1..50)")
    return ap


def build_config(
    argv: Sequence[str], now: _dt.datetime | None = None, namespace: str = "/"
) -> tuple[IdentifyConfig, ArmParams]:
    """Parse and validate the arguments (raises UsageError / ParameterError / ExperimentError).

    ``namespace``: the node's; the default output folder carries it (``runs/identify_<UTC>_arm1``)
    so that identifications of two arms started in the same second do not share a folder.
    """
    ap = argument_parser()
    try:
        ns = ap.parse_args(list(argv))
    except SystemExit as exc:
        if exc.code == 0:  # --help: printed, nothing else to do (exit 0)
            raise
        raise UsageError("bad arguments (see above)") from exc
    arm = load_arm(ns.arm_file or None)
    exp = replace(ExperimentConfig(), n_samples=int(ns.samples), seed=int(ns.seed),
                  sample_time=arm.sample_time)
    if ns.center is not None:
        exp = replace(exp, center_deg=tuple(float(v) for v in ns.center))
    if ns.lookahead is not None:
        exp = replace(exp, lookahead=float(ns.lookahead))
    if ns.margin is not None:
        exp = replace(exp, margin_deg=float(ns.margin))
    lead = int(ns.command_lead)
    if not 1 <= lead <= 50:
        raise UsageError(f"--command-lead: must be 1..50 samples, got {lead}")
    # the guard sees the angles `lead` samples before its input applies: it looks that much further
    exp = replace(exp, lookahead=float(exp.lookahead) + lead * arm.sample_time)
    exp.validated(arm)
    gravity = ns.gravity_offset == "on" or (ns.gravity_offset == "auto" and ns.plant != "table2")
    gravity_joints: tuple[str, ...] = ()
    if gravity:
        offsets = [float(v) for v in gravity_offsets(exp, arm)]
        trim = min(TRIM_SAMPLES, int(exp.n_samples) // 4)
        exp = replace(exp.with_offsets(offsets), trim_samples=trim)
        if ns.gravity_model != "off":
            gravity_joints = tuple(j for j, o in zip(JOINT_NAMES, offsets) if abs(o) > GRAVITY_MIN_U)
    elif ns.gravity_model == "on":
        gravity_joints = tuple(j for j, o in zip(JOINT_NAMES, gravity_offsets(exp, arm))
                               if abs(o) > GRAVITY_MIN_U)
    for name in ("wait_timeout", "joint_state_timeout"):
        v = float(getattr(ns, name))
        if not (math.isfinite(v) and v > 0):
            raise UsageError(f"--{name.replace('_', '-')}: must be > 0, got {v}")
    now = now or _dt.datetime.now(_dt.UTC)
    stamp = f"identify_{now.strftime('%Y%m%dT%H%M%SZ')}"
    out = Path(ns.out) if ns.out else Path("runs") / out_dir_name(stamp, namespace)
    if (out / "bag").exists() and not ns.no_record:
        raise UsageError(f"{out / 'bag'} already exists; choose another --out")
    models_out = Path(ns.models_out) if ns.models_out else out / "models.yaml"
    rig, rig_seed, rig_yaml = "", 1, ""
    if ns.plant == "physics":  # the rig the started bridge simulates (written to OUT/rig.yaml)
        from arm_daq_bridge.rig import RigError, rig_for_run
        try:
            concrete, rig = rig_for_run(ns.rig, ns.rig_seed)
        except RigError as exc:
            raise UsageError(str(exc)) from None
        rig_seed, rig_yaml = concrete.seed, concrete.to_yaml()
    elif ns.rig is not None or ns.rig_seed is not None:
        raise UsageError(
            f"--rig/--rig-seed: the rig is simulated by --plant physics only, got --plant {ns.plant}")
    cfg = IdentifyConfig(
        rig=rig, rig_seed=rig_seed, rig_yaml=rig_yaml,
        experiment=exp, out=out, models_out=models_out, plant=ns.plant, bridge_seed=int(ns.bridge_seed),
        record=not ns.no_record, fit=not (ns.no_fit or ns.no_record), sdp=bool(ns.sdp),
        coordinates=(("joint" if ns.plant == "table2" else "motor") if ns.coordinates == "auto"
                     else str(ns.coordinates)),
        gravity_joints=gravity_joints,
        fit_from_band=ns.fit_from == "band" or (ns.fit_from == "auto" and gravity),
        wait_timeout=float(ns.wait_timeout), joint_state_timeout=float(ns.joint_state_timeout),
        arm_file=str(ns.arm_file), command_lead=lead)
    return cfg, arm
