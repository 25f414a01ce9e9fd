"""ROS-free message conventions shared by every node, the report and the tools (docs/DESIGN.md §2).

* A *joint vector* is a message's values keyed by its joint names; :func:`joint_vector` returns them
  in :data:`~arm_description.interfaces.JOINT_NAMES` order, or raises :class:`MessageError` naming
  what is wrong (missing or repeated joints, length mismatch, NaN/inf).
* A *reference sample* (``/arm/reference``, trajectory_msgs/JointTrajectory) is exactly one
  trajectory point whose positions, velocities and accelerations (DH angles θ of eq. (1), rad,
  rad/s, rad/s²) are joint vectors keyed by the message's ``joint_names``:
  :func:`reference_sample` returns a :class:`ReferenceSample` in joint order, or raises
  :class:`MessageError` naming the field and the joint. The same rule reads each point of
  ``/arm/planned_trajectory`` (:func:`trajectory_point`).
* A *stamp* is an integer count of nanoseconds (``sec * 1e9 + nanosec``): :func:`stamp_ns` of a
  ``builtin_interfaces/Time`` (:func:`arm_description.interfaces.stamp_to_ns` of the two numbers);
  a *duration* (``time_from_start``) is seconds, :func:`duration_s`.
* A stream sample (``/arm/reference``, a feedforward, ``/arm/command``) is stamped with the time
  of the bridge sample at which it applies; the bridge takes sample k's values at t_k
  (:mod:`arm_daq_bridge.stream`).
* The *applied-input convention* (:data:`APPLIED_U_CONVENTION`): the ``effort`` of the
  ``/joint_states`` message stamped t_(k+1) is the u the bridge applied during [t_k, t_(k+1)), the
  input for the sample stamped t_k (:data:`APPLIED_U_SHIFT` samples later). Reports and the
  identification read recorded runs this way (``arm_supervisor.runio``).

:class:`MessageError` is the one error type of all of them. This module knows nothing of ROS: the
nodes pass it plain lists and message objects (rclpy's or rosbags', read by attribute).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, NamedTuple

from .interfaces import JOINT_NAMES, stamp_to_ns

#: the fields of a trajectory point, each a joint vector
POINT_FIELDS: tuple[str, ...] = ("positions", "velocities", "accelerations")
#: The applied-input convention, stated once for reports.
APPLIED_U_CONVENTION = (
    "applied u[k] = effort of /joint_states stamped t_(k+1): the input the bridge applied during "
    "[t_k, t_(k+1)) (its servo's output for the reference stamped t_k, or the command stamped t_k)"
)
#: the /joint_states message whose effort is the input applied for sample k is this many samples later
APPLIED_U_SHIFT = 1


class MessageError(ValueError):
    """A message that cannot be used; the text says which field and why."""


def joint_vector(names: Sequence[str], values: Sequence[float], what: str,
                 joint_names: Sequence[str] = JOINT_NAMES, finite: bool = True) -> tuple[float, ...]:
    """``values`` (given for ``names``) in ``joint_names`` order; raise :class:`MessageError`.

    An empty ``names`` means the values are already in joint order (a trajectory point has no
    names of its own; its message's ``joint_names`` are passed by the caller when present).
    ``finite=False`` keeps NaN and infinity (a recorded run is read as it was recorded).
    """
    names = list(names)
    values = list(values)
    if names:
        if len(names) != len(values):
            raise MessageError(f"{what}: {len(names)} names but {len(values)} values")
        if len(set(names)) != len(names):
            raise MessageError(f"{what}: repeated joint names {names}")
        index = {n: i for i, n in enumerate(names)}
        missing = [j for j in joint_names if j not in index]
        if missing:
            raise MessageError(f"{what}: joint(s) {missing} missing (got {names})")
        try:
            out = tuple(float(values[index[j]]) for j in joint_names)
        except (TypeError, ValueError) as exc:
            raise MessageError(f"{what}: values must be numbers ({exc})") from None
    else:
        if len(values) != len(joint_names):
            raise MessageError(f"{what}: expected {len(joint_names)} values, got {len(values)}")
        try:
            out = tuple(float(v) for v in values)
        except (TypeError, ValueError) as exc:
            raise MessageError(f"{what}: values must be numbers ({exc})") from None
    bad = [j for j, v in zip(joint_names, out) if not math.isfinite(v)] if finite else []
    if bad:
        raise MessageError(f"{what}: non-finite value for joint(s) {bad}")
    return out


def stamp_ns(stamp: Any) -> int:
    """Integer nanoseconds of a ``builtin_interfaces/Time`` (anything with ``sec`` and ``nanosec``)."""
    return stamp_to_ns(stamp.sec, stamp.nanosec)


def duration_s(d: Any) -> float:
    """Seconds of a ``builtin_interfaces/Duration`` (``sec`` + ``nanosec`` 1e-9; missing ones count 0)."""
    return float(getattr(d, "sec", 0)) + float(getattr(d, "nanosec", 0)) * 1e-9


class ReferenceSample(NamedTuple):
    """One reference sample in joint order: θ (rad), θ̇ (rad/s), θ̈ (rad/s²), ``time_from_start`` (s).

    A field the message left empty (allowed only where the caller did not require it) is ``()``.
    """

    positions: tuple[float, ...]
    velocities: tuple[float, ...]
    accelerations: tuple[float, ...]
    time_from_start: float = 0.0


def joint_order(names: Sequence[str], what: str,
                joint_names: Sequence[str] = JOINT_NAMES) -> list[int] | None:
    """Index in ``names`` of each of ``joint_names``; None when ``names`` is empty or already in order.

    Other names beside the joints are ignored; a joint missing or a name repeated raises
    :class:`MessageError` (``<what>: joint_names: ...``).
    """
    order = list(joint_names)
    if not names or list(names) == order:
        return None
    names = [str(n) for n in names]
    expected = f"{what}: joint_names: expected the joints {order}, each once"
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise MessageError(f"{expected}: {repeated} repeated (got {names})")
    missing = [j for j in order if j not in names]
    if missing:
        raise MessageError(f"{expected}: joint(s) {missing} missing (got {names})")
    return [names.index(j) for j in order]


def _point_field(point: Any, field: str, size: int, order: list[int] | None, what: str,
                 required: bool, finite: bool, joint_names: Sequence[str]) -> tuple[float, ...]:
    try:
        vals = [float(x) for x in getattr(point, field, ())]
    except (TypeError, ValueError) as exc:
        raise MessageError(f"{what}: point.{field}: values must be numbers ({exc})") from None
    if not vals and not required:
        return ()
    if len(vals) != size:
        raise MessageError(f"{what}: point.{field}: expected {size} values (one per joint name), "
                           f"got {len(vals)}")
    out = tuple(vals) if order is None else tuple(vals[i] for i in order)
    if finite and not all(map(math.isfinite, out)):
        j, x = next((j, x) for j, x in zip(joint_names, out) if not math.isfinite(x))
        raise MessageError(f"{what}: point.{field}[{j}]: must be finite, got non-finite {x!r}")
    return out


def trajectory_point(point: Any, order: list[int] | None, size: int, what: str,
                     required: Sequence[str] = POINT_FIELDS, optional: Sequence[str] = (),
                     finite: bool = True, joint_names: Sequence[str] = JOINT_NAMES) -> ReferenceSample:
    """One trajectory point's fields in joint order (``order`` and ``size`` from :func:`joint_order`).

    The fields in ``required`` must hold one value per joint name; those in ``optional`` may be
    empty and are checked like the others when they are not; the rest are not read (``()``).
    ``finite``: NaN or infinity is refused (a recorded run is read as it is, with ``finite=False``).
    """
    t = duration_s(getattr(point, "time_from_start", None))
    wanted = [f in required or f in optional for f in POINT_FIELDS]
    if order is None and finite:  # the common case, quickly: names in joint order, values fine
        try:
            fast = [tuple(map(float, getattr(point, f, ()))) if w else ()
                    for f, w in zip(POINT_FIELDS, wanted)]
        except (TypeError, ValueError):
            fast = None
        if (fast is not None and all(len(v) == size or (not v and f not in required)
                                     for f, v in zip(POINT_FIELDS, fast))
                and math.isfinite(sum(map(sum, fast)))):
            return ReferenceSample(fast[0], fast[1], fast[2], t)
    # the rest (reordering), or naming what is wrong (a finite sum that overflows passes here)
    vals = [_point_field(point, f, size, order, what, f in required, finite, joint_names) if w else ()
            for f, w in zip(POINT_FIELDS, wanted)]
    return ReferenceSample(vals[0], vals[1], vals[2], t)


def reference_sample(joint_names: Sequence[str], points: Sequence[Any], what: str = "reference",
                     required: Sequence[str] = POINT_FIELDS, optional: Sequence[str] = (),
                     finite: bool = True, joints: Sequence[str] = JOINT_NAMES) -> ReferenceSample:
    """Return a ``/arm/reference`` message's one point (``joint_names``, ``points``) in joint order.

    Raises :class:`MessageError` naming the problem: not exactly one point, a joint missing or
    repeated, a field in ``required`` (or a non-empty one in ``optional``) of the wrong length, a
    NaN or infinity (``finite``). Fields in neither are not read.
    """
    if len(points) != 1:
        n = len(points)  # (the wording of both the bridge's and the FEM's refusals before)
        raise MessageError(f"{what}: expected exactly one trajectory point, got {n} (one point per sample, "
                           f"got {n})")
    order = joint_order(joint_names, what, joints)
    size = len(joint_names) if len(joint_names) else len(joints)
    return trajectory_point(points[0], order, size, what, required, optional, finite, joints)
