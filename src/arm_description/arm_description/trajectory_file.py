"""The planned-trajectory file: a :class:`~arm_description.trajectory.Trajectory` as CSV text.

:func:`save_trajectory` / :func:`load_trajectory` (the FEM offline tool reads the file): a CSV text
file whose first line names the format (:data:`FILE_FORMAT`)::

    # format: armlab-trajectory/1
    # units: time s, position rad, velocity rad/s, acceleration rad/s^2 (DH angles of eq. (1))
    # <key>: <value>            (optional metadata lines, e.g. space, law, elbow)
    time,slew_position,slew_velocity,slew_acceleration,shoulder_position,...,wrist_acceleration
    0.0,0.0,0.0,0.0,...

One header row, then one row per sample: 13 numbers (time, then position/velocity/acceleration of
slew, shoulder, elbow, wrist). Time starts anywhere but increases strictly; every value finite.

This module knows nothing of ROS.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .params import JOINT_NAMES
from .trajectory import Trajectory

FILE_FORMAT = "armlab-trajectory/1"


class TrajectoryFileError(ValueError):
    """A planned-trajectory file is malformed; the message names the file, line and value."""


def column_names(joint_names: Sequence[str] = JOINT_NAMES) -> list[str]:
    """Header row of the planned-trajectory file."""
    cols = ["time"]
    for name in joint_names:
        cols += [f"{name}_position", f"{name}_velocity", f"{name}_acceleration"]
    return cols


def dumps_trajectory(traj: Trajectory) -> str:
    """Serialise ``traj`` to the planned-trajectory CSV text (see the module docstring)."""
    buf = io.StringIO()
    buf.write(f"# format: {FILE_FORMAT}\n")
    buf.write("# units: time s, position rad, velocity rad/s, acceleration rad/s^2 "
              "(DH angles of eq. (1))\n")
    for key, value in traj.meta.items():
        text = str(value).replace("\n", " ")
        buf.write(f"# {key}: {text}\n")
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(column_names(traj.joint_names))
    for k in range(traj.n_samples):
        row = [repr(float(traj.t[k]))]
        for j in range(4):
            row += [repr(float(traj.q[k, j])), repr(float(traj.qd[k, j])), repr(float(traj.qdd[k, j]))]
        writer.writerow(row)
    return buf.getvalue()


def save_trajectory(traj: Trajectory, path: str | Path) -> Path:
    """Write ``traj`` as a planned-trajectory CSV file (exact float round trip); return the path."""
    p = Path(path)
    p.write_text(dumps_trajectory(traj), encoding="utf-8")
    return p


def loads_trajectory(text: str, source: str = "<string>") -> Trajectory:
    """Parse planned-trajectory CSV text; raise :class:`TrajectoryFileError` naming line and value."""
    meta: dict[str, Any] = {}
    fmt: str | None = None
    header: list[str] | None = None
    rows: list[list[float]] = []
    expected = column_names(JOINT_NAMES)
    for lineno, line in enumerate(text.splitlines(), start=1):
        stripped = line.strip()
        if not stripped:
            continue
        if stripped.startswith("#"):
            body = stripped[1:].strip()
            if ":" in body:
                key, _, value = body.partition(":")
                key, value = key.strip(), value.strip()
                if key == "format":
                    fmt = value
                elif key != "units":
                    meta[key] = value
            continue
        cells = next(csv.reader([stripped]))
        cells = [c.strip() for c in cells]
        if header is None:
            if fmt != FILE_FORMAT:
                raise TrajectoryFileError(
                    f"{source}: line {lineno}: expected a '# format: {FILE_FORMAT}' line before the "
                    f"header, got format {fmt!r}"
                )
            if cells != expected:
                missing = [c for c in expected if c not in cells]
                extra = [c for c in cells if c not in expected]
                raise TrajectoryFileError(
                    f"{source}: line {lineno}: header must be {','.join(expected)}; "
                    f"missing {missing}, unexpected {extra}" if (missing or extra) else
                    f"{source}: line {lineno}: header columns out of order, expected {','.join(expected)}"
                )
            header = cells
            continue
        if len(cells) != len(expected):
            raise TrajectoryFileError(
                f"{source}: line {lineno}: expected {len(expected)} values, got {len(cells)}"
            )
        values: list[float] = []
        for col, cell in zip(expected, cells):
            try:
                v = float(cell)
            except ValueError:
                raise TrajectoryFileError(
                    f"{source}: line {lineno}, column {col}: not a number: {cell!r}"
                ) from None
            if not math.isfinite(v):
                raise TrajectoryFileError(
                    f"{source}: line {lineno}, column {col}: must be finite, got {cell!r}"
                )
            values.append(v)
        if rows and values[0] <= rows[-1][0]:
            raise TrajectoryFileError(
                f"{source}: line {lineno}, column time: {values[0]!r} does not increase "
                f"(previous {rows[-1][0]!r})"
            )
        rows.append(values)
    if header is None:
        raise TrajectoryFileError(f"{source}: no header row; expected {','.join(expected)}")
    if not rows:
        raise TrajectoryFileError(f"{source}: no samples after the header")
    data = np.array(rows, dtype=np.float64)
    return Trajectory(t=data[:, 0], q=data[:, 1::3], qd=data[:, 2::3], qdd=data[:, 3::3],
                      joint_names=JOINT_NAMES, meta=meta)


def load_trajectory(path: str | Path) -> Trajectory:
    """Read a planned-trajectory CSV file; raise :class:`TrajectoryFileError` if it is malformed."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise TrajectoryFileError(f"trajectory file not found: {p}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise TrajectoryFileError(f"trajectory file {p} cannot be read: {exc}") from None
    return loads_trajectory(text, source=str(p))
