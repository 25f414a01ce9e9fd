"""The move supervisor's logic without ROS: plan, check, sequence the samples, summarise.

The paper's supervisor is open loop in the sense of section 2: it decides the joints' reference
trajectories (here a pose-to-pose plan of :mod:`arm_description.trajectory`, by default the move
of section 6) and streams them; the joint servo closes the loop per joint.

* :func:`plan_move` turns a :class:`MoveRequest` into a :class:`~arm_description.trajectory.Trajectory`
  and refuses anything unreachable, outside the joint position/speed limits, or faster than the
  motors can go at full input (no-load speed of eq. (19) at the supply voltage, times a margin),
  before anything moves.
* :class:`MoveSequencer` maps the stamp of each ``/joint_states`` sample onto the run's timeline
  (hold the start, the move, hold the goal) and gives the single reference point to publish for
  it; it records the measured angles for the summary.
* :func:`summarise` computes the tracking RMS and maximum error per joint over the move and the
  end-effector position and pitch error at the goal (FK of eq. (1) of the last measured angles).

This module knows nothing of ROS.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from arm_description import kinematics as kin
from arm_description.params import ArmParams
from arm_description.trajectory import (
    LAWS,
    PAPER_DURATION,
    PAPER_GOAL,
    PAPER_START,
    SPACES,
    PlanError,
    Trajectory,
    check_trajectory,
    plan_pose_move,
)
from arm_description.trajectory_file import TrajectoryFileError, load_trajectory

FloatArray = NDArray[np.float64]

#: Fraction of the motor's no-load speed at full input a plan may ask of a joint (the rest is
#: left for gravity, friction and the tracking loop).
DEFAULT_SPEED_MARGIN = 0.9


@dataclass(frozen=True)
class MoveRequest:
    """What to move: two poses (m, rad), a duration (s), a time law, elbow branch and path space.

    ``trajectory_file`` (a planned-trajectory CSV of :mod:`arm_description.trajectory_file`) replaces
    the poses when given.
    """

    start_xyz: tuple[float, float, float] = PAPER_START.xyz
    start_pitch: float = PAPER_START.pitch
    goal_xyz: tuple[float, float, float] = PAPER_GOAL.xyz
    goal_pitch: float = PAPER_GOAL.pitch
    duration: float = PAPER_DURATION
    law: str = "quintic"
    elbow: str = "up"
    space: str = "joint"
    trajectory_file: str = ""
    speed_margin: float = DEFAULT_SPEED_MARGIN

    @property
    def is_paper_move(self) -> bool:
        """Tell whether this is the paper's move of section 6."""
        return (not self.trajectory_file and self.start_xyz == PAPER_START.xyz
                and self.goal_xyz == PAPER_GOAL.xyz and self.start_pitch == PAPER_START.pitch
                and self.goal_pitch == PAPER_GOAL.pitch and self.duration == PAPER_DURATION)

    def describe(self) -> str:
        """One line for the log."""
        if self.trajectory_file:
            return f"trajectory file {self.trajectory_file}"
        s, g = self.start_xyz, self.goal_xyz
        return (f"({s[0]:g}, {s[1]:g}, {s[2]:g}) m pitch {math.degrees(self.start_pitch):g} deg -> "
                f"({g[0]:g}, {g[1]:g}, {g[2]:g}) m pitch {math.degrees(self.goal_pitch):g} deg in "
                f"{self.duration:g} s, {self.law} in {self.space} space, elbow {self.elbow}"
                + (" (the paper's move, section 6)" if self.is_paper_move else ""))


def no_load_speeds(arm: ArmParams) -> FloatArray:
    """Steady motor-side speed at full input per joint (rad/s): V_s (K_m/R) r / ((B_m + K_b K_m/R) r^2).

    From eq. (19) with T_q = 0 and q'' = 0; the speeds are of the absolute link angles q that the
    motors drive (docs/DESIGN.md section 2).
    """
    return np.array([arm.supply_voltage * m.gain / m.damping for m in arm.motors], dtype=np.float64)


def check_motor_speeds(traj: Trajectory, arm: ArmParams, margin: float = DEFAULT_SPEED_MARGIN) -> None:
    """Raise :class:`PlanError` if a motor must turn faster than ``margin`` x its no-load speed."""
    if not math.isfinite(margin) or not 0.0 < margin <= 1.0:
        raise PlanError(f"speed_margin: must be in (0, 1], got {margin!r}")
    rates = np.abs(kin.motor_rates(traj.qd))
    limit = margin * no_load_speeds(arm)
    for j, name in enumerate(arm.joint_names):
        k = int(np.argmax(rates[:, j]))
        if rates[k, j] > limit[j]:
            t = float(traj.t[k] - traj.t[0])
            raise PlanError(
                f"joint {name!r}: its motor would have to turn at {math.degrees(rates[k, j]):.1f} deg/s at "
                f"t = {t:g} s, above {margin:g} x its no-load speed at full input "
                f"({math.degrees(no_load_speeds(arm)[j]):.1f} deg/s at V_s = {arm.supply_voltage:g} V); "
                "use a longer duration",
                kind="velocity", joint=name, time=t, amount=float(rates[k, j] - limit[j]),
            )


def plan_move(request: MoveRequest, arm: ArmParams) -> Trajectory:
    """Plan ``request`` at ``arm.sample_time``; raise :class:`PlanError` naming what is wrong."""
    if request.law not in LAWS:
        raise PlanError(f"time_law: must be one of {sorted(LAWS)}, got {request.law!r}")
    if request.space not in SPACES:
        raise PlanError(f"space: must be one of {list(SPACES)}, got {request.space!r}")
    if request.trajectory_file:
        try:
            traj = load_trajectory(request.trajectory_file)
        except TrajectoryFileError as exc:
            raise PlanError(str(exc)) from exc
        if traj.n_samples > 1 and abs(traj.dt - arm.sample_time) > 1e-9:
            raise PlanError(f"{request.trajectory_file}: sample interval {traj.dt:g} s differs from the "
                            f"arm's sample time {arm.sample_time:g} s")
        check_trajectory(traj, arm)
    else:
        traj = plan_pose_move(request.start_xyz, request.start_pitch, request.goal_xyz, request.goal_pitch,
                              request.duration, arm.sample_time, arm, elbow=request.elbow,
                              law=request.law, space=request.space)
    check_motor_speeds(traj, arm, request.speed_margin)
    return traj


def start_error(measured: FloatArray, planned_start: FloatArray) -> tuple[int, float]:
    """Index and size (rad) of the largest |measured - planned start| over the joints."""
    diff = np.abs(np.asarray(measured, dtype=float) - np.asarray(planned_start, dtype=float))
    j = int(np.argmax(diff))
    return j, float(diff[j])


@dataclass(frozen=True)
class ReferencePoint:
    """The single reference of one sample (rad, rad/s, rad/s^2) and its place in the run."""

    index: int
    phase: str  # "hold_start" | "move" | "hold_goal"
    positions: FloatArray
    velocities: FloatArray
    accelerations: FloatArray
    time_from_start: float  # s into the planned move (0 while holding the start, T while holding the goal)


@dataclass
class MoveSequencer:
    """The run's timeline in samples: ``hold_start`` samples, the N planned samples, ``hold_goal`` samples.

    :meth:`on_sample` is called with each ``/joint_states`` stamp (ns) and measured angles; the
    first call fixes the origin. The index of a sample is its stamp offset in sample times, so a
    sample the supervisor did not see (real-time mode) keeps the time law in step with the arm.
    """

    trajectory: Trajectory
    dt: float
    hold_start: int = 0
    hold_goal: int = 0
    origin_ns: int | None = None
    last_index: int = -1
    skipped: int = 0
    stamps: list[int] = field(default_factory=list)
    indices: list[int] = field(default_factory=list)
    measured: list[FloatArray] = field(default_factory=list)
    next_due: int = 0  # the next run sample whose reference is to be streamed

    def __post_init__(self) -> None:
        """Check the sample counts."""
        if self.hold_start < 0 or self.hold_goal < 0:
            raise ValueError(f"hold samples must be >= 0, got {self.hold_start}, {self.hold_goal}")
        if not math.isfinite(self.dt) or self.dt <= 0.0:
            raise ValueError(f"dt must be > 0, got {self.dt!r}")

    @property
    def n_move(self) -> int:
        """Planned samples N."""
        return self.trajectory.n_samples

    @property
    def total(self) -> int:
        """Return the number of samples in the whole run."""
        return self.hold_start + self.n_move + self.hold_goal

    @property
    def done(self) -> bool:
        """Tell whether the last sample of the run has had its reference."""
        return self.last_index >= self.total - 1

    def point(self, index: int) -> ReferencePoint:
        """Return the reference of run sample ``index`` (clamped to the run)."""
        i = min(max(index, 0), self.total - 1)
        k = i - self.hold_start
        tr = self.trajectory
        zero = np.zeros(4)
        if k < 0:
            return ReferencePoint(i, "hold_start", tr.q[0].copy(), zero, zero.copy(), 0.0)
        if k >= self.n_move:
            return ReferencePoint(i, "hold_goal", tr.q[-1].copy(), zero, zero.copy(), tr.duration)
        return ReferencePoint(i, "move", tr.q[k].copy(), tr.qd[k].copy(), tr.qdd[k].copy(),
                              float(tr.t[k] - tr.t[0]))

    @property
    def period_ns(self) -> int:
        """Return the sample period in integer nanoseconds (the bridge's stamps are k * period)."""
        return round(self.dt * 1e9)

    def stamp_of(self, index: int) -> int:
        """Return the stamp of run sample ``index`` (the origin must be set)."""
        if self.origin_ns is None:
            raise ValueError("the run's origin is not set")
        return self.origin_ns + index * self.period_ns

    def due(self, until_ns: int, limit: int | None = None) -> list[tuple[int, ReferencePoint]]:
        """Return (stamp, reference) of the run samples stamped up to ``until_ns`` not yet returned.

        The references are streamed ahead of the bridge (docs/DESIGN.md section 7): each is stamped
        with the sample at which it applies. At most ``limit`` (all if None), the earliest first.
        """
        out: list[tuple[int, ReferencePoint]] = []
        while (self.next_due < self.total and self.stamp_of(self.next_due) <= until_ns
               and (limit is None or len(out) < limit)):
            out.append((self.stamp_of(self.next_due), self.point(self.next_due)))
            self.next_due += 1
        return out

    def on_sample(self, stamp_ns: int, measured: FloatArray) -> ReferencePoint | None:
        """Record the measured angles of the sample stamped ``stamp_ns``; return that sample's reference.

        None for an old or duplicate stamp, a stamp before the origin, or when the run is done.
        """
        if self.origin_ns is None:
            self.origin_ns = stamp_ns
        index = round((stamp_ns - self.origin_ns) / (self.dt * 1e9))
        if index <= self.last_index or index < 0 or self.done:
            return None
        if index > self.last_index + 1:
            self.skipped += index - self.last_index - 1
        index = min(index, self.total - 1)
        self.last_index = index
        self.stamps.append(stamp_ns)
        self.indices.append(index)
        self.measured.append(np.asarray(measured, dtype=float).copy())
        return self.point(index)

    @property
    def progress(self) -> float:
        """Fraction of the run done, 0..1."""
        return (self.last_index + 1) / self.total


@dataclass(frozen=True)
class Summary:
    """The end-of-run figures (angles in degrees, positions in mm)."""

    joint_names: tuple[str, ...]
    samples_seen: int
    samples_total: int
    samples_skipped: int
    move_samples: int
    tracking_rms_deg: tuple[float, ...]
    tracking_max_deg: tuple[float, ...]
    final_joint_error_deg: tuple[float, ...]
    goal_position_error_mm: float
    goal_pitch_error_deg: float
    final_position: tuple[float, float, float]
    goal_position: tuple[float, float, float]
    completed: bool
    failure: str = ""
    #: What the bag of the run must hold (:func:`arm_supervisor.bagcheck.check_stamps`): the stamp of
    #: run sample 0, the sample time T, the run indices k (stamp t_0 + k T) the supervisor answered as
    #: inclusive ranges, and the indices of the planned move.
    origin_stamp_ns: int | None = None
    sample_time: float = math.nan
    sample_ranges: tuple[tuple[int, int], ...] = ()
    move_range: tuple[int, int] | None = None

    def within(self, position_mm: float, pitch_deg: float) -> bool:
        """Tell whether the run completed and ended within the given goal tolerances."""
        return (self.completed and self.goal_position_error_mm <= position_mm
                and abs(self.goal_pitch_error_deg) <= pitch_deg)

    def as_dict(self) -> dict[str, Any]:
        """JSON-friendly form."""
        return {
            "joint_names": list(self.joint_names),
            "samples_seen": self.samples_seen, "samples_total": self.samples_total,
            "samples_skipped": self.samples_skipped, "move_samples": self.move_samples,
            "tracking_rms_deg": dict(zip(self.joint_names, self.tracking_rms_deg)),
            "tracking_max_deg": dict(zip(self.joint_names, self.tracking_max_deg)),
            "final_joint_error_deg": dict(zip(self.joint_names, self.final_joint_error_deg)),
            "goal_position_error_mm": self.goal_position_error_mm,
            "goal_pitch_error_deg": self.goal_pitch_error_deg,
            "final_position_m": list(self.final_position), "goal_position_m": list(self.goal_position),
            "completed": self.completed, "failure": self.failure,
            "origin_stamp_ns": self.origin_stamp_ns, "sample_time_s": self.sample_time,
            "sample_ranges": [list(r) for r in self.sample_ranges],
            "move_range": list(self.move_range) if self.move_range is not None else None,
        }

    def text(self) -> str:
        """Human-readable table."""
        lines = [f"samples: {self.samples_seen}/{self.samples_total} (move {self.move_samples}, "
                 f"skipped {self.samples_skipped})"
                 + ("" if self.completed else f"  INCOMPLETE: {self.failure}"),
                 f"{'joint':<10}{'rms err [deg]':>15}{'max err [deg]':>15}{'final err [deg]':>17}"]
        for j, name in enumerate(self.joint_names):
            lines.append(f"{name:<10}{self.tracking_rms_deg[j]:>15.3f}{self.tracking_max_deg[j]:>15.3f}"
                         f"{self.final_joint_error_deg[j]:>17.4f}")
        fp, gp = self.final_position, self.goal_position
        lines.append(f"end effector at ({fp[0]:.4f}, {fp[1]:.4f}, {fp[2]:.4f}) m, goal "
                     f"({gp[0]:.4f}, {gp[1]:.4f}, {gp[2]:.4f}) m: position error "
                     f"{self.goal_position_error_mm:.2f} mm, "
                     f"pitch error {self.goal_pitch_error_deg:+.3f} deg")
        return "\n".join(lines)


def _nan4() -> tuple[float, ...]:
    return (math.nan,) * 4


def summarise(seq: MoveSequencer, arm: ArmParams, completed: bool, failure: str = "") -> Summary:
    """Tracking RMS/max per joint over the move's samples and the goal error from FK (eq. 1)."""
    goal_xyz, goal_pitch = kin.fk(seq.trajectory.q[-1], arm)
    names = tuple(arm.joint_names)
    bag = _bag_keys(seq)
    if not seq.measured:
        return Summary(names, 0, seq.total, seq.skipped, 0, _nan4(), _nan4(), _nan4(), math.nan, math.nan,
                       (math.nan, math.nan, math.nan),
                       (float(goal_xyz[0]), float(goal_xyz[1]), float(goal_xyz[2])), completed, failure,
                       **bag)
    idx = np.array(seq.indices)
    meas = np.array(seq.measured)
    ref = np.array([seq.point(int(i)).positions for i in idx])
    err = np.degrees(ref - meas)
    in_move = (idx >= seq.hold_start) & (idx < seq.hold_start + seq.n_move)
    e = err[in_move] if np.any(in_move) else np.full((1, 4), math.nan)
    rms = tuple(float(v) for v in np.sqrt(np.mean(e**2, axis=0)))
    mx = tuple(float(v) for v in np.max(np.abs(e), axis=0))
    final = meas[-1]
    xyz, pitch = kin.fk(final, arm)
    pos_err = float(np.linalg.norm(xyz - goal_xyz)) * 1000.0
    pitch_err = math.degrees(float(pitch) - float(goal_pitch))
    final_err = tuple(float(v) for v in np.degrees(seq.trajectory.q[-1] - final))
    return Summary(names, len(seq.indices), seq.total, seq.skipped, int(np.sum(in_move)), rms, mx, final_err,
                   pos_err, pitch_err, (float(xyz[0]), float(xyz[1]), float(xyz[2])),
                   (float(goal_xyz[0]), float(goal_xyz[1]), float(goal_xyz[2])), completed, failure, **bag)


def _bag_keys(seq: MoveSequencer) -> dict[str, Any]:
    """Return the Summary fields that say which samples the run's bag must hold (as on_sample maps)."""
    ranges: list[tuple[int, int]] = []
    origin = seq.origin_ns
    if origin is not None:
        for s in sorted({round((st - origin) / (seq.dt * 1e9)) for st in seq.stamps}):
            if ranges and s == ranges[-1][1] + 1:
                ranges[-1] = (ranges[-1][0], s)
            else:
                ranges.append((s, s))
    return {"origin_stamp_ns": origin, "sample_time": float(seq.dt), "sample_ranges": tuple(ranges),
            "move_range": (seq.hold_start, seq.hold_start + seq.n_move - 1)}


def strict_json(obj: Any) -> Any:
    """``obj`` with every NaN/inf float replaced by None, so that it is strict JSON (RFC 8259)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: strict_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [strict_json(v) for v in obj]
    if isinstance(obj, np.generic):
        return strict_json(obj.item())
    return obj


def write_summary(summary: Summary, path: str | Path, extra: dict[str, Any] | None = None) -> Path:
    """Write the summary as strict JSON (plus ``extra`` keys); return the path.

    A value that is not a finite number (e.g. the tracking error of a run that saw no sample) is
    written as ``null``: the file parses with any JSON reader. Raises ``OSError`` when the file
    cannot be written (the caller says so and fails).
    """
    import json

    p = Path(path)
    data = summary.as_dict()
    data.update(extra or {})
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(strict_json(data), indent=2, allow_nan=False) + "\n", encoding="utf-8")
    return p
