"""ROS-free message conventions shared by every node, the report and the tools (docs/DESIGN.md §2).

* A *joint vector* is a message's values keyed by its joint names; :func:`joint_vector` returns them
  in :data:`~arm_description.interfaces.JOINT_NAMES` order, or raises :class:`MessageError` naming
  what is wrong (missing or repeated joints, length mismatch, NaN/inf).
* A *stamp* is an integer count of nanoseconds (``sec * 1e9 + nanosec``):
  :func:`arm_description.interfaces.stamp_to_ns`.
* A stream sample (``/arm/reference``, a feedforward, ``/arm/command``) is stamped with the time
  of the bridge sample at which it applies; the bridge takes sample k's values at t_k
  (:mod:`arm_daq_bridge.stream`).

This module knows nothing of ROS: the nodes pass it plain lists.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from .interfaces import JOINT_NAMES


class MessageError(ValueError):
    """A message that cannot be used; the text says which field and why."""


def joint_vector(names: Sequence[str], values: Sequence[float], what: str,
                 joint_names: Sequence[str] = JOINT_NAMES) -> tuple[float, ...]:
    """``values`` (given for ``names``) in ``joint_names`` order; raise :class:`MessageError`.

    An empty ``names`` means the values are already in joint order (a trajectory point has no
    names of its own; its message's ``joint_names`` are passed by the caller when present).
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
    bad = [j for j, v in zip(joint_names, out) if not math.isfinite(v)]
    if bad:
        raise MessageError(f"{what}: non-finite value for joint(s) {bad}")
    return out
