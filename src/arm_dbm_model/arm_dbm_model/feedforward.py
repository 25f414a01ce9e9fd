"""DBM feedforward: the input u that the inverted DBM predicts for a planned move (section 6).

Shared by the ``dbm_feedforward`` node and offline tools (the supervisor's comparison).

Timing rule (documented in docs/DBM.md). u_k acts on y_{k+d}, so the input of a sample must know
the plan d samples ahead. The supervisor holds the start (references equal to the plan's first
point with ``time_from_start`` 0), streams the plan, then holds the goal (``time_from_start`` =
duration). Plan sample 0 cannot be told apart from the start hold, so plan sample 0 gets the
input of the start hold, and from plan sample 1 on the inverse makes the model reach
``plan[k+d]``: the target is the plan with samples 1..d clamped to the start (the model output
then equals the plan from sample d+1 on). The inverse runs past the plan's end with the goal
held, so repeated goal-hold references walk on through that tail to the input that holds the
goal.

Deviation form (the models file's ``form``, default ``deviation``): the inverse runs on
x_k = plan_k - plan_0 from rest (x = 0, u = 0 before the move), so the start hold gets u = 0
(the brake holds the arm) and the goal hold the model's own holding input
u = A(1) (plan_end - plan_0) / B(1) (0 for an integrator). The table is computed once per plan
(:meth:`FeedforwardPlanner.set_plan`; the linear inverse is one convolution and one ``lfilter``).

Input operating point (a linear model with ``u0``, and ``u_g`` when gravity-aware;
:mod:`arm_dbm_model.opinput`): the deviation inverse w is computed as above and the operating
input along the plan is added, ``u_k = w_k + u0 + (A(1)/B(1)) (y_start - y0) + u_g(q_k)``: the
start hold gets the input that holds the start, the goal hold the one that holds the goal, and the
bounded inverse's limits are ±100 minus that operating input. Without ``u0`` (Table 2) it is 0.

Per joint the exact inverse is used when the model is minimum-phase and the result stays within
+/-100; otherwise the bounded least-squares inverse (:func:`inversion.bounded_inverse`).

This module knows nothing of ROS.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .inversion import U_LIMIT, bounded_inverse, invert_linear, invert_sdp
from .models_io import ModelSet, load_models
from .opinput import OperatingInput
from .sdp import SDPModel
from .tf import ModelError, TransferFunction

FloatArray = NDArray[np.float64]

#: Extra samples the inverse runs past the end of the plan (the goal-hold tail).
TAIL = 25


def clamp_start(target: FloatArray, d: int, s0: int = 0) -> FloatArray:
    """``target`` with samples s0+1..s0+d set to target[s0] (no anticipation before s0+1)."""
    t = np.array(target, dtype=np.float64)
    t[s0 + 1 : s0 + 1 + d] = t[s0]
    return t


#: Cap on the SDP bounded inverse's residual evaluations in the planner (docs/DBM.md, measured).
SDP_BOUNDED_NFEV = 3


def invert_joint(
    model: TransferFunction | SDPModel,
    target: ArrayLike,
    form: str = "deviation",
    rest: int | None = None,
    offset: ArrayLike | None = None,
) -> tuple[FloatArray, str]:
    """Inverse of one joint's model on ``target`` (deg), at rest at target[0] before it.

    Returns (u, method); method names which inverse was used (exact / bounded). In deviation
    form the bounded inverse keeps the first ``rest`` deviation inputs at 0 (default 1: plan
    sample 0, the start hold; the exact inverse is 0 there by itself because the target is
    clamped). ``offset``: the input operating point per sample (linear models; module docstring),
    added to the deviation inverse; the bounds of the bounded inverse are shifted by it.
    """
    tgt = np.asarray(target, dtype=np.float64)
    if rest is None:
        rest = 1 if form == "deviation" else 0
    if isinstance(model, TransferFunction):
        off = np.zeros(tgt.size) if offset is None else np.asarray(offset, dtype=np.float64)
        if model.is_minimum_phase():
            u = invert_linear(model, tgt, form=form) + off
            if np.all(np.abs(u) <= U_LIMIT):
                return u, "exact"
        if offset is None:
            return bounded_inverse(model, tgt, form=form, rest=rest).u, "bounded"
        lo, hi = -U_LIMIT - off, U_LIMIT - off
        if np.any(lo >= hi) or np.any(np.abs(off) >= U_LIMIT):
            raise ModelError(f"the input operating point reaches ±{U_LIMIT:g} along the move "
                             f"(max |u_op| = {np.max(np.abs(off)):.1f}): nothing is left for the move")
        w = bounded_inverse(model, tgt, form=form, rest=rest, bounds=(lo, hi)).u
        return w + off, "bounded"
    res = invert_sdp(model, tgt, form=form)
    if not res.saturated.any() and np.all(np.isfinite(res.u)):
        return res.u, "sdp-exact"
    return bounded_inverse(model, tgt, form=form, max_nfev=SDP_BOUNDED_NFEV, rest=rest).u, "sdp-bounded"


@dataclass
class PlanTable:
    """Feedforward inputs of one plan: ``u[k, j]`` for plan samples k = 0..N-1+TAIL."""

    joints: tuple[str, ...]
    times: FloatArray  # time_from_start of the plan samples, s
    positions_deg: FloatArray  # [N, J]
    u: FloatArray  # [N + TAIL, J]
    methods: dict[str, str]


@dataclass
class FeedforwardPlanner:
    """Looks up the feedforward for each reference sample (see the module docstring)."""

    models: ModelSet
    kind: str = "linear"
    joints: tuple[str, ...] = ()
    position_tol_deg: float = 0.05
    plan: PlanTable | None = None
    last_index: int = -1
    _models: dict[str, TransferFunction | SDPModel] = field(default_factory=dict)
    _ops: dict[str, OperatingInput] = field(default_factory=dict)

    def __post_init__(self) -> None:
        """Pick the models of the requested kind."""
        if self.kind not in ("linear", "sdp"):
            raise ModelError(f"model: expected 'linear' or 'sdp', got {self.kind!r}")
        names = self.joints or tuple(self.models.joints)
        self.joints = tuple(names)
        for j in self.joints:
            try:
                self._models[j] = self.models.model(j, self.kind)
            except KeyError as exc:
                raise ModelError(str(exc.args[0])) from None
            op = self.models.operating_input(j, self.kind) if self.models.form == "deviation" else None
            if op is not None:
                missing = [a for a in op.angles if a not in self.joints]
                if missing:
                    raise ModelError(
                        f"joint {j!r}: u_g needs the angles of {missing}, not among {list(self.joints)}")
                self._ops[j] = op

    @property
    def dt(self) -> float:
        """Sample time of the models."""
        return self.models.sample_time

    def set_plan(self, joint_names: Sequence[str], times: ArrayLike, positions_rad: ArrayLike) -> PlanTable:
        """Compute the table for a plan (positions in rad, converted to degrees here)."""
        t = np.asarray(times, dtype=np.float64).ravel()
        q = np.asarray(positions_rad, dtype=np.float64)
        if q.ndim != 2 or q.shape[0] != t.size or q.shape[1] != len(joint_names):
            raise ModelError(
                f"plan: positions shape {q.shape} does not match {t.size} samples x {len(joint_names)} joints"
            )
        if t.size < 2:
            raise ModelError(f"plan: needs at least 2 samples, got {t.size}")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(q))):
            raise ModelError("plan: contains NaN or infinite values")
        steps = np.diff(t)
        if np.max(np.abs(steps - self.dt)) > 0.25 * self.dt:
            raise ModelError(
                f"plan: samples are not spaced by the models' sample time {self.dt:g} s "
                f"(steps {steps.min():.4g}..{steps.max():.4g} s)"
            )
        missing = [j for j in self.joints if j not in joint_names]
        if missing:
            raise ModelError(f"plan: joints {missing} missing (plan has {list(joint_names)})")
        deg = np.degrees(q[:, [list(joint_names).index(j) for j in self.joints]])
        try:  # the angles the models describe (DH angles, or the motors' absolute angles)
            ydeg = self.models.to_model_coordinates(deg, self.joints)
        except KeyError as exc:
            raise ModelError(f"plan: {exc.args[0]}") from None
        N = t.size
        u = np.zeros((N + TAIL, len(self.joints)))
        methods = {}
        q_all = {j: np.concatenate([ydeg[:, c], np.full(TAIL, ydeg[-1, c])])
                 for c, j in enumerate(self.joints)}
        for c, j in enumerate(self.joints):
            mdl = self._models[j]
            target = clamp_start(q_all[j], mdl.structure[2])
            op = self._ops.get(j)
            offset = op.along(q_all[j], q_all) if op is not None else None
            u[:, c], methods[j] = invert_joint(mdl, target, self.models.form, offset=offset)
        self.plan = PlanTable(self.joints, t, deg, np.clip(u, -U_LIMIT, U_LIMIT), methods)
        self.last_index = -1
        return self.plan

    def hold_input(self, positions_deg: FloatArray) -> FloatArray:
        """Return the constant inputs that hold the given positions.

        Deviation form: 0 (at rest, the brake holds it), or the input operating point that holds
        them for a model with ``u0`` (:meth:`arm_dbm_model.opinput.OperatingInput.hold`).
        """
        out = np.zeros(len(self.joints))
        if self.models.form == "deviation":
            if self._ops:
                q = self.models.to_model_coordinates(
                    np.asarray(positions_deg, dtype=np.float64)[None, :], self.joints)[0]
                qd = {j: float(q[c]) for c, j in enumerate(self.joints)}
                for c, j in enumerate(self.joints):
                    if j in self._ops:
                        out[c] = self._ops[j].hold(qd[j], qd)
            return np.clip(out, -U_LIMIT, U_LIMIT)
        positions_deg = self.models.to_model_coordinates(
            np.asarray(positions_deg, dtype=np.float64)[None, :], self.joints
        )[0]
        for c, j in enumerate(self.joints):
            mdl = self._models[j]
            lin = mdl.linearised() if isinstance(mdl, SDPModel) else mdl
            out[c] = lin.steady_input(float(positions_deg[c])) if not lin.is_integrator() else 0.0
            if isinstance(mdl, SDPModel):
                u_full, _ = invert_joint(mdl, np.full(mdl.start + 4, float(positions_deg[c])), "absolute")
                out[c] = float(u_full[-1])
        return np.clip(out, -U_LIMIT, U_LIMIT)

    def lookup(
        self,
        joint_names: Sequence[str],
        time_from_start: float,
        positions_rad: Sequence[float],
        velocities: Sequence[float] = (),
    ) -> tuple[FloatArray | None, str]:
        """Feedforward of one reference sample: (u for :attr:`joints`, '') or (None, reason)."""
        names = list(joint_names)
        missing = [j for j in self.joints if j not in names]
        if missing:
            return None, f"reference lacks joints {missing} (has {names})"
        pos = (
            np.array([float(positions_rad[names.index(j)]) for j in self.joints])
            if len(positions_rad) == len(names)
            else None
        )
        if pos is None:
            return None, f"reference has {len(positions_rad)} positions for {len(names)} joint names"
        if not np.all(np.isfinite(pos)) or not math.isfinite(time_from_start):
            return None, "reference contains NaN or infinite values"
        deg = np.degrees(pos)
        vel = (
            np.array([float(velocities[names.index(j)]) for j in self.joints])
            if len(velocities) == len(names)
            else np.zeros(len(self.joints))
        )
        if not np.all(np.isfinite(vel)):
            return None, "reference velocities contain NaN or infinite values"
        if self.plan is None:
            if np.all(np.abs(vel) < 1e-9):
                return self.hold_input(deg), ""
            return None, "no planned trajectory received yet and the reference is moving"
        p = self.plan
        N = p.times.size
        i = round((time_from_start - p.times[0]) / self.dt)
        if i < 0 or i >= N or abs(time_from_start - p.times[i]) > 0.25 * self.dt:
            return None, (
                f"time_from_start {time_from_start:.4f} s is not a sample of the planned trajectory "
                f"({p.times[0]:.3f}..{p.times[-1]:.3f} s every {self.dt:g} s)"
            )
        err = np.abs(deg - p.positions_deg[i])
        if np.max(err) > self.position_tol_deg:
            c = int(np.argmax(err))
            return None, (
                f"reference does not match the plan at t = {p.times[i]:.3f} s: joint "
                f"{self.joints[c]!r} is {deg[c]:.4f} deg, the plan has {p.positions_deg[i, c]:.4f} deg"
            )
        if i == N - 1 and self.last_index >= N - 1:
            i = min(self.last_index + 1, p.u.shape[0] - 1)  # goal hold: walk on through the tail
        elif i == 0:
            i = 0  # start hold (or plan sample 0): the start-hold input (0 in deviation form)
        self.last_index = i
        return p.u[i].copy(), ""


def feedforward_sequence(
    ref_deg: ArrayLike,
    models_file: str | Path | None = None,
    dt: float = 0.04,
    model: str = "linear",
    joints: Sequence[str] | None = None,
    anticipate: bool = False,
) -> tuple[FloatArray, dict[str, Any]]:
    """Offline DBM inputs for a reference sequence ``ref_deg`` [N, J] (degrees, joint order ``joints``).

    With ``anticipate=False`` (default) this reproduces the node: no input before the first
    moving sample knows the move is coming (samples s0+1..s0+d of the target are clamped to the
    start, s0 the last sample before the reference first moves).
    """
    ms = load_models(models_file)
    ref = np.asarray(ref_deg, dtype=np.float64)
    names = tuple(joints) if joints is not None else tuple(ms.joints)[: ref.shape[1]]
    if ref.ndim != 2 or ref.shape[1] != len(names):
        raise ModelError(f"ref_deg: expected shape [N, {len(names)}], got {ref.shape}")
    if abs(dt - ms.sample_time) > 0.25 * ms.sample_time:
        raise ModelError(f"dt {dt:g} s differs from the models' sample time {ms.sample_time:g} s")
    try:  # the angles the models describe (DH angles, or the motors' absolute angles)
        ref = ms.to_model_coordinates(ref, names)
    except KeyError as exc:
        raise ModelError(f"ref_deg: {exc.args[0]}") from None
    moving = np.flatnonzero(np.any(np.abs(ref - ref[0]) > 1e-9, axis=1))
    s0 = int(moving[0]) - 1 if moving.size else ref.shape[0]
    u = np.zeros_like(ref)
    methods = {}
    q_all = {j: ref[:, c] for c, j in enumerate(names)}
    for c, j in enumerate(names):
        mdl = ms.model(j, model)
        target = ref[:, c] if anticipate or not moving.size else clamp_start(ref[:, c], mdl.structure[2], s0)
        op = ms.operating_input(j, model) if ms.form == "deviation" else None
        if op is not None and any(a not in q_all for a in op.angles):
            raise ModelError(f"joint {j!r}: u_g needs the angles of {list(op.angles)}, have {list(names)}")
        u[:, c], methods[j] = invert_joint(
            mdl, target, ms.form, rest=s0 + 1 if moving.size and ms.form == "deviation" else None,
            offset=op.along(ref[:, c], q_all) if op is not None else None,
        )
    return np.clip(u, -U_LIMIT, U_LIMIT), {
        "model": model,
        "form": ms.form,
        "coordinates": ms.coordinates,
        "methods": methods,
        "joints": list(names),
        "models_file": str(models_file) if models_file else "table2 (default)",
        "move_start_index": s0 + 1 if moving.size else None,
    }
