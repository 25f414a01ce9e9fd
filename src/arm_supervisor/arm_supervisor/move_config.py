"""The ``move`` supervisor's configuration (ROS-free): parameters, command-line options, bounds.

:func:`build_config` merges the ROS parameters (:data:`PARAMETERS`, the node's defaults; the same
keys as ``config/move.yaml``) with the command-line options (each overrides its parameter) into a
validated :class:`MoveConfig`; a malformed or out-of-range value raises
:class:`arm_supervisor.bridge_client.UsageError` naming the key and the range (``move`` exits 2).
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass
from typing import Any

from arm_description.bounds import Bound
from arm_description.interfaces import MODEL_TOPICS

from .bridge_client import UsageError
from .supervisor import MoveRequest


@dataclass(frozen=True)
class MoveConfig:
    """Everything the run needs besides the plan."""

    request: MoveRequest
    from_current: bool = False
    hold_start: float = 0.4
    hold_goal: float = 2.0
    wait_timeout: float = 30.0
    joint_state_timeout: float = 1.0
    service_timeout: float = 5.0
    start_tolerance_deg: float = 2.0
    goal_tolerance_mm: float = 5.0
    goal_tolerance_deg: float = 0.5
    models: tuple[str, ...] = ("fem", "dbm")
    wait_for_recorder: bool = False
    wait_for_nodes: tuple[str, ...] = ()
    summary_file: str = ""
    arm_file: str = ""
    progress_every: float = 0.1  # fraction of the run between progress lines
    plan_settle: float = 0.1  # s between publishing the plan and the first reference
    #: s to wait once the graph looks ready (discovery between the other nodes: the recorder must have
    #: matched every model node before a lockstep run is streamed at once; with 0.3 s a bag once
    #: lacked every /arm/dbm/feedforward message)
    settle: float = 1.0
    linger: float = 0.3  # s to stay alive after the run so reliable deliveries complete
    model_timeout: float = 10.0  # s after the run to wait for the model nodes' last answers
    lookahead: float = 0.5  # s: each reference is published this long before the sample it applies at
    #: s between the newest /joint_states at activation and the run's first sample (at least 2 samples)
    lead: float = 0.05
    probe_interval: float = 2.0  # s between start-reference probes of the model nodes (one is the rule:
    # a second probe sample shifts the reference sequence the offline DBM recompute inverts)


# ---------------------------------------------------------------------------- parameters + arguments

PARAMETERS: dict[str, Any] = {
    "start_xyz": [0.3, 0.02, 0.0], "start_pitch_deg": -87.5,
    "goal_xyz": [0.0, 0.73, 0.35], "goal_pitch_deg": -4.0,
    "duration": 3.2, "time_law": "quintic", "elbow": "up", "space": "joint",
    "trajectory_file": "", "from_current": False, "speed_margin": 0.9,
    "hold_start": 0.4, "hold_goal": 2.0, "wait_timeout": 30.0, "joint_state_timeout": 1.0,
    "service_timeout": 5.0, "start_tolerance_deg": 2.0, "goal_tolerance_mm": 5.0,
    "goal_tolerance_deg": 0.5, "models": ["fem", "dbm"], "wait_for_recorder": False,
    "wait_for_nodes": [""], "summary_file": "", "arm_file": "", "lookahead": 0.5,
}


def argument_parser() -> argparse.ArgumentParser:
    """Build the command-line options parser (each option overrides its ROS parameter)."""
    ap = argparse.ArgumentParser(prog="move", description="Plan and run a pose-to-pose move (default: the "
                                 "paper's move of section 6) through the running graph.")
    ap.add_argument("--start", nargs=3, type=float, metavar=("X", "Y", "Z"), help="start position (m)")
    ap.add_argument("--start-pitch", type=float, metavar="DEG", help="start pitch (deg)")
    ap.add_argument("--goal", nargs=3, type=float, metavar=("X", "Y", "Z"), help="goal position (m)")
    ap.add_argument("--goal-pitch", type=float, metavar="DEG", help="goal pitch (deg)")
    ap.add_argument("--duration", type=float, metavar="S", help="move duration (s)")
    ap.add_argument("--law", choices=("cubic", "quintic", "septic"), help="time law")
    ap.add_argument("--elbow", choices=("up", "down"), help="elbow branch")
    ap.add_argument("--space", choices=("joint", "task"), help="interpolate in joint or task space")
    ap.add_argument("--trajectory", metavar="FILE", help="planned-trajectory CSV file instead of poses")
    ap.add_argument("--from-current", action="store_true", default=None,
                    help="start from the measured pose instead of --start")
    ap.add_argument("--hold-start", type=float, metavar="S", help="hold the start this long (s)")
    ap.add_argument("--hold-goal", type=float, metavar="S", help="hold the goal this long (s)")
    ap.add_argument("--wait-timeout", type=float, metavar="S", help="how long to wait for the graph (s)")
    ap.add_argument("--lookahead", type=float, metavar="S",
                    help="stream each reference this long before its sample (s, default 0.5)")
    ap.add_argument("--summary", metavar="FILE", help="write the summary as JSON here")
    return ap


#: upper bounds of the move's numbers (parameters and the arguments that override them): a duration
#: of 1e9 s would plan 2.5e10 samples (186 GiB); timeouts of hours leave a dead graph unnoticed
BOUNDS: dict[str, Bound] = {
    "duration": Bound(0.0, 600.0, "s", lo_open=True),
    "hold_start": Bound(0.0, 600.0, "s"), "hold_goal": Bound(0.0, 600.0, "s"),
    "wait_timeout": Bound(0.0, 3600.0, "s", lo_open=True),
    "joint_state_timeout": Bound(0.0, 10.0, "s", lo_open=True),
    "service_timeout": Bound(0.0, 60.0, "s", lo_open=True),
    "start_tolerance_deg": Bound(0.0, 20.0, "deg", lo_open=True),
    "goal_tolerance_mm": Bound(0.0, 1000.0, "mm", lo_open=True),
    "goal_tolerance_deg": Bound(0.0, 180.0, "deg", lo_open=True),
    "speed_margin": Bound(0.0, 1.0, "of the motors' no-load speed", lo_open=True),
    "lookahead": Bound(0.0, 600.0, "s", lo_open=True),
}


def _finite(name: str, value: Any, positive: bool = False, nonneg: bool = False) -> float:
    """Return ``value`` as a float: finite, > 0 / >= 0 if asked, inside ``BOUNDS[name]`` if listed."""
    bound = BOUNDS.get(name)
    within = f", in {bound.describe()}" if bound is not None else ""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise UsageError(f"{name}: expected a number{within}, got {value!r}") from None
    bad = not math.isfinite(v) or (positive and v <= 0.0) or (nonneg and v < 0.0)
    if bad or (bound is not None and not bound.contains(v)):
        need = "> 0" if positive else ">= 0" if nonneg else "finite"
        raise UsageError(f"{name}: must be {need}{within}, got {value!r}")
    return v


def _xyz(name: str, value: Any) -> tuple[float, float, float]:
    vals = list(value)
    if len(vals) != 3:
        raise UsageError(f"{name}: expected 3 coordinates (m), got {vals!r}")
    x, y, z = (_finite(f"{name}[{i}]", v) for i, v in enumerate(vals))
    return (x, y, z)


def build_config(params: dict[str, Any], argv: list[str]) -> MoveConfig:
    """Merge ROS parameters and command-line arguments into a validated :class:`MoveConfig`."""
    ap = argument_parser()
    try:
        ns = ap.parse_args(argv)
    except SystemExit as exc:
        raise UsageError("bad command-line arguments (see --help above)") from exc
    p = dict(params)
    overrides = {"start": "start_xyz", "start_pitch": "start_pitch_deg", "goal": "goal_xyz",
                 "goal_pitch": "goal_pitch_deg", "duration": "duration", "law": "time_law", "elbow": "elbow",
                 "space": "space", "trajectory": "trajectory_file", "from_current": "from_current",
                 "hold_start": "hold_start", "hold_goal": "hold_goal", "wait_timeout": "wait_timeout",
                 "lookahead": "lookahead", "summary": "summary_file"}
    for attr, key in overrides.items():
        v = getattr(ns, attr)
        if v is not None:
            p[key] = v
    models = tuple(m for m in (str(x) for x in p["models"]) if m)
    for m in models:
        if m not in MODEL_TOPICS:
            raise UsageError(f"models: each entry must be one of {sorted(MODEL_TOPICS)}, got {m!r}")
    request = MoveRequest(
        start_xyz=_xyz("start_xyz", p["start_xyz"]),
        start_pitch=math.radians(_finite("start_pitch_deg", p["start_pitch_deg"])),
        goal_xyz=_xyz("goal_xyz", p["goal_xyz"]),
        goal_pitch=math.radians(_finite("goal_pitch_deg", p["goal_pitch_deg"])),
        duration=_finite("duration", p["duration"], positive=True),
        law=str(p["time_law"]), elbow=str(p["elbow"]), space=str(p["space"]),
        trajectory_file=str(p["trajectory_file"]),
        speed_margin=_finite("speed_margin", p["speed_margin"], positive=True),
    )
    return MoveConfig(
        request=request, from_current=bool(p["from_current"]),
        hold_start=_finite("hold_start", p["hold_start"], nonneg=True),
        hold_goal=_finite("hold_goal", p["hold_goal"], nonneg=True),
        wait_timeout=_finite("wait_timeout", p["wait_timeout"], positive=True),
        joint_state_timeout=_finite("joint_state_timeout", p["joint_state_timeout"], positive=True),
        service_timeout=_finite("service_timeout", p["service_timeout"], positive=True),
        start_tolerance_deg=_finite("start_tolerance_deg", p["start_tolerance_deg"], positive=True),
        goal_tolerance_mm=_finite("goal_tolerance_mm", p["goal_tolerance_mm"], positive=True),
        goal_tolerance_deg=_finite("goal_tolerance_deg", p["goal_tolerance_deg"], positive=True),
        models=models, wait_for_recorder=bool(p["wait_for_recorder"]),
        wait_for_nodes=tuple(n for n in (str(x) for x in p["wait_for_nodes"]) if n),
        summary_file=str(p["summary_file"]), arm_file=str(p["arm_file"]),
        lookahead=_finite("lookahead", p["lookahead"], positive=True),
    )
