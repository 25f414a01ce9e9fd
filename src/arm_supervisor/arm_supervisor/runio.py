"""Load a recorded run (a rosbag2 directory) into aligned numpy arrays, without ROS.

A run is joined sample by sample on ``header.stamp`` (docs/DESIGN.md section 2): every message computed
for reference sample k (FEM torque and feedforward, DBM feedforward, the servo's command) carries the
stamp t_k of the ``/joint_states`` message that triggered it. :func:`load_run` returns a :class:`Run`
whose arrays all have one row per ``/arm/reference`` sample, in stamp order, columns in joint order
(slew, shoulder, elbow, wrist); a value that was not recorded for a sample is NaN.

Applied-input convention (the bridge's, see ``arm_daq_bridge``): the ``effort`` of the
``/joint_states`` message stamped t_{k+1} is the u the bridge applied during [t_k, t_{k+1}), i.e.
the command stamped t_k after the bridge's own limits, watchdog and saturation. So

    applied_u[k] = effort of /joint_states(t_{k+1})      (the next sample's effort)

and ``applied_u`` of the last sample is NaN when the bag ends before t_{k+1}. This is the input the
plant really received for reference sample k, the same sample the FEM and DBM predictions and the
command are stamped with, so predictions and ``applied_u`` compare row by row.

Bad bags get a :class:`RunError` that names the bag and what is wrong: missing directory or
metadata, a truncated or corrupt MCAP file (e.g. after the recorder was SIGKILLed: repair it first),
a message that does not deserialise, a required topic with no messages, a message whose joint names
do not match. The bag is read by :func:`arm_supervisor.runbag.read_topics` (armlab's one bag
reader, once); :func:`arm_supervisor.runwrite.write_run` writes synthetic runs. This module never
imports rclpy.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from arm_description import messages
from arm_description.interfaces import (
    COMMAND,
    DBM_FEEDFORWARD,
    FEM_FEEDFORWARD,
    FEM_TORQUE,
    JOINT_NAMES,
    JOINT_STATES,
    PLANNED_TRAJECTORY,
    REFERENCE,
    STATUS,
    TOPIC_TYPES,
    resolve,
)
from arm_description.messages import (
    POINT_FIELDS,
    MessageError,
    duration_s,
    joint_order,
    joint_vector,
    reference_sample,
    stamp_ns,
    trajectory_point,
)

from .runbag import RunError, read_topics

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Topics a run must contain for :func:`load_run` (others are optional).
REQUIRED_TOPICS: tuple[str, ...] = (REFERENCE, JOINT_STATES)

#: The convention, stated once (in arm_description.messages) for reports.
APPLIED_U_CONVENTION = messages.APPLIED_U_CONVENTION


@dataclass(frozen=True)
class Planned:
    """The last ``/arm/planned_trajectory`` of a run (DH angles, rad)."""

    stamp_ns: int
    t: FloatArray  # time_from_start, s
    q: FloatArray
    qd: FloatArray
    qdd: FloatArray


@dataclass(frozen=True)
class JointStream:
    """All messages of one JointState topic, sorted by stamp (not joined to the reference)."""

    stamp_ns: IntArray
    position: FloatArray
    velocity: FloatArray
    effort: FloatArray


@dataclass(frozen=True)
class Run:
    """A recorded run joined on the reference samples' stamps (one row per reference sample)."""

    path: Path
    stamp_ns: IntArray  # header.stamp of each reference sample
    ref_q: FloatArray  # reference theta (rad)
    ref_qd: FloatArray  # reference theta dot (rad/s)
    ref_qdd: FloatArray  # reference theta double dot (rad/s^2)
    measured_q: FloatArray  # /joint_states position at t_k (rad)
    measured_qd: FloatArray  # /joint_states velocity estimate at t_k (rad/s)
    applied_u: FloatArray  # u applied during [t_k, t_k+1) (see APPLIED_U_CONVENTION)
    command_u: FloatArray  # /arm/command effort stamped t_k
    fem_u: FloatArray  # /arm/fem/feedforward effort stamped t_k
    fem_torque: FloatArray  # /arm/fem/joint_torque effort stamped t_k (motor-side T_q, N m)
    dbm_u: FloatArray  # /arm/dbm/feedforward effort stamped t_k
    joint_states: JointStream  # every /joint_states message (for identification runs)
    commands: JointStream  # every /arm/command message
    planned: Planned | None
    topic_counts: dict[str, int]
    status: dict[str, str]  # key/values of the last /arm/status message (backend, state, ...)
    metadata: dict[str, Any] = field(default_factory=dict)  # rosbag2 metadata.yaml content
    warnings: tuple[str, ...] = ()

    @property
    def n(self) -> int:
        """Return the number of reference samples."""
        return int(self.stamp_ns.shape[0])

    @property
    def t(self) -> FloatArray:
        """Seconds since the first reference sample."""
        out: FloatArray = (self.stamp_ns - self.stamp_ns[0]).astype(np.float64) * 1e-9
        return out

    def has(self, name: str) -> bool:
        """Tell whether the array ``name`` holds at least one recorded (finite) value."""
        return bool(np.isfinite(getattr(self, name)).any())

    def move_window(self) -> slice:
        """Return the samples of the planned move (the paper's 81), or all if none is found.

        The planned trajectory's positions are located inside the reference sequence; if the bag
        has no planned trajectory, the window runs from the last sample before the reference
        starts to change to the first sample after it stops changing.
        """
        return move_window(self.ref_q, self.planned)

    def move_window_problem(self) -> str:
        """Say why :meth:`move_window` is not the whole planned move ('' when it is).

        See :func:`move_window_problem`.
        """
        return move_window_problem(self.ref_q, self.planned)


def move_window_problem(ref_q: FloatArray, planned: Planned | None, tol: float = 1e-9) -> str:
    """Why the move window of a run is not the planned move found whole ('' when it is).

    :func:`move_window` falls back to where the reference moves when the planned trajectory is
    missing or is not found whole in the recorded reference (the bag ends during the move, samples
    were lost, the plan was replaced); the metrics then cover fewer (or other) samples than the
    plan. This names the case and both lengths, so that reports can say so at their top.
    """
    n = ref_q.shape[0]
    win = move_window(ref_q, planned, tol)
    got = len(range(*win.indices(n)))
    if planned is None or planned.q.shape[0] == 0:
        return (f"no /arm/planned_trajectory in the bag: the move window [{win.start}, {win.stop}) "
                f"({got} samples) is where the recorded reference moves, not a known plan")
    m = planned.q.shape[0]
    if m <= n:
        for off in range(n - m + 1):
            if np.nanmax(np.abs(ref_q[off:off + m] - planned.q)) <= tol:
                return ""
    return (f"the planned move ({m} samples) is not recorded whole: the bag has {n} reference samples "
            f"and the plan is not found in them; the move window [{win.start}, {win.stop}) ({got} "
            f"samples) is estimated from where the recorded reference moves, so the move metrics "
            f"cover {got} of the plan's {m} samples")


def move_window(ref_q: FloatArray, planned: Planned | None, tol: float = 1e-9) -> slice:
    """Locate the planned move inside a reference sequence (see :meth:`Run.move_window`)."""
    n = ref_q.shape[0]
    if planned is not None and 0 < planned.q.shape[0] <= n:
        m = planned.q.shape[0]
        for off in range(n - m + 1):
            if np.nanmax(np.abs(ref_q[off:off + m] - planned.q)) <= tol:
                return slice(off, off + m)
    if n < 2:
        return slice(0, n)
    moving = np.nonzero(np.any(np.abs(np.diff(ref_q, axis=0)) > 1e-12, axis=1))[0]
    if moving.size == 0:
        return slice(0, n)
    return slice(int(moving[0]), int(moving[-1]) + 2)


# ----------------------------------------------------------------------------- joining


def _reorder(names: Iterable[str], values: Iterable[float], what: str) -> FloatArray:
    """Return values in JOINT_NAMES order (:func:`arm_description.messages.joint_vector`).

    NaN is kept as recorded; a NaN row if ``values`` is empty; RunError on missing joints or a
    length mismatch.
    """
    vals = list(values)
    if not vals:
        return np.full(len(JOINT_NAMES), np.nan)
    try:
        return np.array(joint_vector(list(names), vals, what, finite=False), dtype=np.float64)
    except MessageError as exc:
        raise RunError(str(exc)) from None


def _point(names: list[str], pt: Any, what: str) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Return a trajectory point's positions, velocities, accelerations in joint order (NaN if empty)."""
    try:
        order = joint_order(names, what)
        s = trajectory_point(pt, order, len(names) or len(JOINT_NAMES), what, required=(),
                             optional=POINT_FIELDS, finite=False)
    except MessageError as exc:
        raise RunError(str(exc)) from None
    nan = np.full(len(JOINT_NAMES), np.nan)
    p, v, a = (np.array(x, dtype=np.float64) if x else nan.copy()
               for x in (s.positions, s.velocities, s.accelerations))
    return p, v, a


def _stamp(msg: Any) -> int:
    return stamp_ns(msg.header.stamp)


def _joint_stream(items: list[tuple[int, Any]], topic: str, path: Path) -> JointStream:
    rows: list[tuple[int, FloatArray, FloatArray, FloatArray]] = []
    for i, (_, msg) in enumerate(items):
        what = f"{path}: {topic} message {i}"
        names = list(msg.name)
        rows.append((
            _stamp(msg),
            _reorder(names, msg.position, what + " position"),
            _reorder(names, msg.velocity, what + " velocity"),
            _reorder(names, msg.effort, what + " effort"),
        ))
    rows.sort(key=lambda r: r[0])
    n = len(rows)
    shape = (n, len(JOINT_NAMES))
    return JointStream(
        stamp_ns=np.array([r[0] for r in rows], dtype=np.int64),
        position=np.array([r[1] for r in rows], dtype=np.float64).reshape(shape),
        velocity=np.array([r[2] for r in rows], dtype=np.float64).reshape(shape),
        effort=np.array([r[3] for r in rows], dtype=np.float64).reshape(shape),
    )


def _join(stamps: IntArray, stream: JointStream, column: str, shift: int = 0) -> FloatArray:
    """Rows of ``stream.column`` at ``stamps`` (shift=1: the row after the matching one)."""
    out = np.full((stamps.shape[0], len(JOINT_NAMES)), np.nan)
    if stream.stamp_ns.size == 0:
        return out
    data = getattr(stream, column)
    idx = np.searchsorted(stream.stamp_ns, stamps)
    last = stream.stamp_ns.size - 1
    found = (idx <= last) & (stream.stamp_ns[np.minimum(idx, last)] == stamps)
    take = idx + shift
    ok = found & (take < stream.stamp_ns.size)
    out[ok] = data[take[ok]]
    return out


def _duplicates(stream: JointStream, topic: str) -> list[str]:
    if stream.stamp_ns.size < 2:
        return []
    dup = int(np.count_nonzero(np.diff(stream.stamp_ns) == 0))
    if not dup:
        return []
    return [f"{topic}: {dup} message(s) share a stamp with the previous one (the first is used)"]


def _dedupe(stream: JointStream) -> JointStream:
    if stream.stamp_ns.size < 2:
        return stream
    keep = np.concatenate(([True], np.diff(stream.stamp_ns) != 0))
    s = stream
    return JointStream(s.stamp_ns[keep], s.position[keep], s.velocity[keep], s.effort[keep])


def _status(items: list[tuple[int, Any]]) -> dict[str, str]:
    out: dict[str, str] = {}
    for _, msg in items:
        for st in msg.status:
            for kv in st.values:
                out[str(kv.key)] = str(kv.value)
            if st.message:
                out.setdefault("message", str(st.message))
    return out


def _planned(items: list[tuple[int, Any]], path: Path, namespace: str = "/") -> Planned | None:
    if not items:
        return None
    msg = items[-1][1]
    names = list(msg.joint_names)
    pts = list(msg.points)
    if not pts:
        return None
    what = f"{path}: {resolve(PLANNED_TRAJECTORY, namespace)}"
    t = np.array([duration_s(pt.time_from_start) for pt in pts])
    rows = [_point(names, pt, what) for pt in pts]
    q, qd, qdd = (np.array([r[i] for r in rows]) for i in range(3))
    return Planned(stamp_ns=_stamp(msg), t=t, q=q, qd=qd, qdd=qdd)


def load_run(path: str | Path, require: Iterable[str] = REQUIRED_TOPICS) -> Run:
    """Read a recorded run and join it on the reference stamps (see the module docstring).

    ``require``: topics that must have at least one message (default: reference and joint states).
    Raises :class:`RunError` for every kind of bad bag.
    """
    p = Path(path)
    topics = list(TOPIC_TYPES)
    require = list(require)
    msgs, metadata = read_topics(p, [*topics, *require])
    counts: dict[str, int] = dict(metadata.pop("_counts", {}))
    present: dict[str, str] = dict(metadata.pop("_topics", {}))
    ns = str(metadata.get("_namespace", "/"))  # the recorded arm's namespace (kept in Run.metadata)

    def full(topic: str) -> str:  # the bag's name of one of armlab's topics
        return resolve(topic, ns)

    for topic in require:
        if not msgs.get(topic):
            listed = ", ".join(f"{t} ({counts.get(t, 0)})" for t in sorted(present)) or "none"
            raise RunError(f"{p}: no messages on {full(topic)} (topics in the bag with message counts: "
                           f"{listed})")
    for topic, (msgtype, _) in TOPIC_TYPES.items():
        if full(topic) in present and present[full(topic)] != msgtype:
            raise RunError(f"{p}: topic {full(topic)} has type {present[full(topic)]}, expected {msgtype}")

    warnings: list[str] = []
    # Reference samples.
    ref_rows: list[tuple[int, FloatArray, FloatArray, FloatArray]] = []
    for i, (_, msg) in enumerate(msgs.get(REFERENCE, [])):
        what = f"{p}: {full(REFERENCE)} message {i}"
        if len(msg.points) != 1:  # the shared rule's wording (arm_description.messages.reference_sample)
            try:
                reference_sample(msg.joint_names, msg.points, what)
            except MessageError as exc:
                raise RunError(str(exc)) from None
        ref_rows.append((_stamp(msg), *_point(list(msg.joint_names), msg.points[0], what)))
    ref_rows.sort(key=lambda r: r[0])
    if ref_rows:
        stamps_all = np.array([r[0] for r in ref_rows], dtype=np.int64)
        keep = np.concatenate(([True], np.diff(stamps_all) != 0))
        if not keep.all():
            warnings.append(f"{full(REFERENCE)}: {int((~keep).sum())} duplicate stamp(s) dropped")
        ref_rows = [r for r, k in zip(ref_rows, keep) if k]
    n = len(ref_rows)
    shape = (n, len(JOINT_NAMES))
    stamps = np.array([r[0] for r in ref_rows], dtype=np.int64)
    ref_q = np.array([r[1] for r in ref_rows], dtype=np.float64).reshape(shape)
    ref_qd = np.array([r[2] for r in ref_rows], dtype=np.float64).reshape(shape)
    ref_qdd = np.array([r[3] for r in ref_rows], dtype=np.float64).reshape(shape)

    streams: dict[str, JointStream] = {}
    for topic in (JOINT_STATES, COMMAND, FEM_FEEDFORWARD, FEM_TORQUE, DBM_FEEDFORWARD):
        s = _joint_stream(msgs.get(topic, []), full(topic), p)
        warnings += _duplicates(s, full(topic))
        streams[topic] = _dedupe(s)

    js = streams[JOINT_STATES]
    if js.stamp_ns.size and n:
        joined = np.isin(stamps, js.stamp_ns)
        if not joined.all():
            warnings.append(
                f"{int((~joined).sum())} of {n} reference samples have no {full(JOINT_STATES)} with the same "
                "stamp"
            )
    for topic, label in ((FEM_FEEDFORWARD, "FEM"), (DBM_FEEDFORWARD, "DBM"), (COMMAND, "command")):
        s = streams[topic]
        if s.stamp_ns.size and n:
            missing = int((~np.isin(stamps, s.stamp_ns)).sum())
            if missing:
                warnings.append(f"{label}: {missing} of {n} reference samples have no {full(topic)} message")

    return Run(
        path=p,
        stamp_ns=stamps,
        ref_q=ref_q,
        ref_qd=ref_qd,
        ref_qdd=ref_qdd,
        measured_q=_join(stamps, js, "position"),
        measured_qd=_join(stamps, js, "velocity"),
        applied_u=_join(stamps, js, "effort", shift=messages.APPLIED_U_SHIFT),
        command_u=_join(stamps, streams[COMMAND], "effort"),
        fem_u=_join(stamps, streams[FEM_FEEDFORWARD], "effort"),
        fem_torque=_join(stamps, streams[FEM_TORQUE], "effort"),
        dbm_u=_join(stamps, streams[DBM_FEEDFORWARD], "effort"),
        joint_states=js,
        commands=streams[COMMAND],
        planned=_planned(msgs.get(PLANNED_TRAJECTORY, []), p, ns),
        topic_counts=counts,
        status=_status(msgs.get(STATUS, [])),
        metadata=metadata,
        warnings=tuple(warnings),
    )


def load_identification(path: str | Path, start_ns: int | None = None,
                        stop_ns: int | None = None) -> tuple[FloatArray, FloatArray]:
    """Input/output data of an identification run: (u [N, 4], y [N, 4] in degrees).

    y_k is the ``/joint_states`` position at t_k, u_k the input applied during [t_k, t_k+1) (the
    effort of the next ``/joint_states``, :data:`APPLIED_U_CONVENTION`), for the samples with
    start_ns <= t_k <= stop_ns (default: all that have a next sample). Raises :class:`RunError`
    when the bag has no usable samples in the window or a value is not finite.
    """
    p = Path(path)
    msgs, meta = read_topics(p, [JOINT_STATES])
    topic = resolve(JOINT_STATES, str(meta["_namespace"]))  # /joint_states or /NS/joint_states
    if not msgs[JOINT_STATES]:
        raise RunError(f"{p}: no messages on {topic}")
    js = _dedupe(_joint_stream(msgs[JOINT_STATES], topic, p))
    shift = messages.APPLIED_U_SHIFT
    idx = np.arange(js.stamp_ns.size - shift)  # every sample that has a next one
    sel = np.ones(idx.size, dtype=bool)
    if start_ns is not None:
        sel &= js.stamp_ns[idx] >= int(start_ns)
    if stop_ns is not None:
        sel &= js.stamp_ns[idx] <= int(stop_ns)
    idx = idx[sel]
    if idx.size == 0:
        raise RunError(f"{p}: no {topic} samples (with a following sample) in the window "
                       f"[{start_ns}, {stop_ns}] ns")
    y = np.degrees(js.position[idx])
    u = js.effort[idx + shift]
    for name, arr in (("position", y), ("effort", u)):
        bad = ~np.isfinite(arr)
        if bad.any():
            k, j = np.argwhere(bad)[0]
            raise RunError(f"{p}: {topic} {name} of joint {JOINT_NAMES[j]} is not finite at "
                           f"window sample {int(k)} (stamp {int(js.stamp_ns[idx[k]])} ns)")
    return u, y


def display_path(path: str | Path) -> str:
    """Return a path fit for reports that ship (no machine paths).

    From the last ``arm_*`` package directory on when there is one (``arm_description/config/
    arm.yaml``, wherever the package is installed), else relative to the working directory when
    inside it, else the file name.
    """
    text = str(path)
    if not text or text.startswith("<"):
        return text
    p = Path(text)
    parts = p.parts
    for i in range(len(parts) - 2, -1, -1):
        if parts[i].startswith("arm_"):
            return str(Path(*parts[i:]))
    try:
        return str(p.resolve().relative_to(Path.cwd().resolve()))
    except (ValueError, OSError):
        return p.name


def finite_or_none(x: float) -> float | None:
    """JSON-friendly float: None for NaN/inf."""
    return float(x) if math.isfinite(x) else None
