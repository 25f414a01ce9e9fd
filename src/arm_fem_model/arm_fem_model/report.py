"""Figures of docs/FEM.md: the paper move's ranges per K_m choice and the size of each erratum.

Run ``python -m arm_fem_model.report`` (prints Markdown tables). Every erratum is measured as the
largest deviation, over the paper move's 81 samples, of the wrong reading's τ from Pinocchio RNEA
(the corrected model itself agrees to ~1e-15 N m). Pure computation, no ROS.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from arm_description.params import ArmParams, load_arm
from arm_description.trajectory import Trajectory, plan_paper_move
from arm_description.urdf import generate_urdf

from . import assembly as asm
from .element import FloatArray
from .feedforward import FemFeedforward

#: name -> (description, options of assembly.inverse_dynamics_literal)
ERRATA: dict[str, tuple[str, dict[str, Any]]] = {
    "corrected": ("the corrected model (all errata applied)", {}),
    "eq6_N": ("1: eq. (6)'s N instead of Appendix (a)'s", {"shape": "eq6"}),
    "C_printed": ("3: Appendix (b) C^e as printed (no m/24, S_xy at (10,6))", {"c_variant": "printed"}),
    "C_no_factor": ("3a: Appendix (b) without the factor m/24 only", {"c_variant": "no_factor"}),
    "C_sxy": ("3b: Appendix (b) with S_xy at (10,6) only", {"c_variant": "sxy_typo"}),
    "with_H": ("4: H^e of Appendix (c) included", {"include_H": True}),
    "no_split": ("5a: whole link mass in M̄^e, link inertias I_x,I_y,I_z in the rotary term",
                 {"mass_model": "whole_mass_link_inertia"}),
    "no_split_IA": ("5b: whole link mass in M̄^e, section inertias I_A in the rotary term",
                    {"mass_model": "whole_mass_section_inertia"}),
}


def rnea_torques(arm: ArmParams, traj: Trajectory) -> FloatArray:
    """Pinocchio RNEA on the URDF (gravity (0, -g, 0)) along ``traj``."""
    import pinocchio as pin

    model = pin.buildModelFromXML(generate_urdf(arm))
    model.gravity.linear[:] = (0.0, -arm.gravity, 0.0)
    data = model.createData()
    return np.array([pin.rnea(model, data, traj.q[k], traj.qd[k], traj.qdd[k]).copy()
                     for k in range(traj.n_samples)])


def errata_effects(arm: ArmParams, traj: Trajectory) -> dict[str, FloatArray]:
    """max_k |τ_variant - τ_RNEA| per joint (N m) for every entry of :data:`ERRATA`."""
    ref = rnea_torques(arm, traj)
    out: dict[str, FloatArray] = {}
    for name, (_, opts) in ERRATA.items():
        tau = np.array([asm.inverse_dynamics_literal(traj.q[k], traj.qd[k], traj.qdd[k], arm, **opts)
                        for k in range(traj.n_samples)])
        out[name] = np.abs(tau - ref).max(axis=0)
    return out


def ranges(arm: ArmParams, traj: Trajectory, torque_constant: str) -> dict[str, Any]:
    """Per-joint [min, max] of T_q, V and u along ``traj``, and saturated-sample counts."""
    res = FemFeedforward(arm, torque_constant=torque_constant).batch(traj.q, traj.qd, traj.qdd)
    return {"torque_q": res.torque_q, "voltage": res.voltage, "u": res.u, "saturated": res.saturated}


def _fmt_range(col: FloatArray, digits: int) -> str:
    return f"{col.min():.{digits}f} .. {col.max():.{digits}f}"


def markdown(arm: ArmParams | None = None) -> str:
    """Return the tables of docs/FEM.md as Markdown text."""
    arm = load_arm() if arm is None else arm
    traj = plan_paper_move(arm)
    lines = [f"Paper move: {traj.n_samples} samples, joint-space quintic, payload {arm.payload_mass:g} kg, "
             f"V_s = {arm.supply_voltage:g} V.", ""]
    for choice in ("printed", "corrected"):
        r = ranges(arm, traj, choice)
        km = arm.with_torque_constant(choice).motors
        lines += [f"K_m {choice} ({', '.join(f'{m.K_m:g}' for m in km)} N m/A):", "",
                  "| joint | T_q (N m) | V (V) | u | saturated samples |", "|---|---|---|---|---|"]
        for j, name in enumerate(arm.joint_names):
            lines.append(f"| {name} | {_fmt_range(r['torque_q'][:, j], 3)} "
                         f"| {_fmt_range(r['voltage'][:, j], 2)} "
                         f"| {_fmt_range(r['u'][:, j], 1)} | {int(r['saturated'][:, j].sum())} |")
        lines.append("")
    eff = errata_effects(arm, traj)
    lines += ["| reading | " + " | ".join(f"max abs dτ_{n} (N m)" for n in arm.joint_names) + " |",
              "|---|" + "---|" * 4]
    for name, (desc, _) in ERRATA.items():
        lines.append(f"| {desc} | " + " | ".join(f"{x:.2e}" for x in eff[name]) + " |")
    peak = np.abs(rnea_torques(arm, traj)).max(axis=0)
    lines += ["", "Peak |τ| (RNEA) on the move: "
              + ", ".join(f"{n} {p:.3f}" for n, p in zip(arm.joint_names, peak)) + " N m.",
              f"Shoulder static share at the printed-K_m voltage peak: {_static_share(arm, traj):.1f} V."]
    return "\n".join(lines)


def _static_share(arm: ArmParams, traj: Trajectory) -> float:
    """Voltage the printed K_m needs against gravity alone at the shoulder's voltage peak."""
    from .dynamics import motor_side_torques

    r = ranges(arm, traj, "printed")
    j = arm.joint_names.index("shoulder")
    k = int(np.argmax(np.abs(r["voltage"][:, j])))
    zeros = np.zeros(4)
    tq = motor_side_torques(traj.q[k], zeros, zeros, arm)
    m = arm.motors[j]
    return float(tq[j] * m.R / (m.K_m_printed * m.r))


if __name__ == "__main__":
    print(markdown())
