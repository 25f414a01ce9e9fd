"""The literal 39-DOF assembly of section 4 (eq. 13-14) with the element of :mod:`.element`.

Global DOFs (docs/DESIGN.md §4 item 6; 1-based in the paper, 0-based here)::

    node0 trans 1-3 | link1 rotA 4-6 | node1 trans 7-9 | link1 rotB 10-12 |
    link2 rotA 13-15 | node2 trans 16-18 | link2 rotB 19-21 | link3 rotA 22-24 |
    node3 trans 25-27 | link3 rotB 28-30 | link4 rotA 31-33 | node4 trans 34-36 | link4 rotB 37-39

Element i (link i) connects node i-1 (A) to node i (B). Node 0 is the slew axis on the table,
node 1 the shoulder (0, d, 0), nodes 2-4 the elbow, wrist and end effector (the positions of
eq. (1)). The rotational DOFs of link i carry its angular velocity ω_i (quasi-velocities), twice.

Link 1 (the slew column) is the paper's degenerate element: section 6 gives l = 0 for it, so
M̄^e holds m_1 at the (fixed) nodes 0 and 1 and the rotary term holds diag(I_1x, I_1y, I_1z) in
the slew frame; its nodes lie on the slew axis and never move, so only I_1y reaches a torque.
Links 2-4 use the dynamic equivalence of Appendix (d); the payload is a point mass at node 4.

Global equation (13) with the errata: Q = M Ü + C U̇ - M g with C = dM/dt and H = 0, and the joint
torques of eq. (14), τ = Jᵀ Q with J = ∂U̇/∂θ̇ (39 x 4). τ is conjugate to the DH angles θ.

This is the reference implementation: it forms the 39 x 39 matrices exactly as the paper does.
:mod:`.dynamics` evaluates the same products without forming them (the fast path).
Pure numpy, no ROS.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray

from arm_description.params import ArmParams

from . import element as el
from .element import EquivalentLink, FloatArray

NDOF = 39
SHAPES = ("appendix", "eq6")


def node_dofs(k: int) -> slice:
    """Return the translational DOFs (0-based slice) of node k = 0..4."""
    start = 0 if k == 0 else 6 + 9 * (k - 1)
    return slice(start, start + 3)


def rot_dofs(i: int, end: str) -> slice:
    """Return the rotational DOFs (0-based slice) of link i = 1..4 at end 'A' or 'B'."""
    start = (3 if end == "A" else 9) + 9 * (i - 1)
    return slice(start, start + 3)


def element_dofs(i: int) -> NDArray[np.intp]:
    """Return the 12 global DOF indices (0-based) of element i = 1..4, in element order."""
    idx: list[int] = []
    for s in (node_dofs(i - 1), rot_dofs(i, "A"), node_dofs(i), rot_dofs(i, "B")):
        idx.extend(range(s.start, s.stop))
    return np.array(idx, dtype=np.intp)


def gravity_vector(g: float) -> FloatArray:
    """Return the 39-vector g of eq. (13): -g on the Y DOF of every node (2, 8, 17, 26, 35, 1-based)."""
    out = np.zeros(NDOF, dtype=np.float64)
    for k in range(5):
        out[node_dofs(k).start + 1] = -g
    return out


@lru_cache(maxsize=32)
def equivalent_links(arm: ArmParams) -> tuple[EquivalentLink, EquivalentLink, EquivalentLink]:
    """Dynamic equivalence (Appendix (d)) of links 2, 3, 4 of ``arm``."""
    lengths = (arm.a2, arm.a3, arm.a4)
    out = []
    for link, length in zip(arm.links[1:], lengths):
        out.append(el.dynamic_equivalence(link.mass, length, link.com,
                                          (link.inertia.x, link.inertia.y, link.inertia.z)))
    return out[0], out[1], out[2]


def _skew(w: FloatArray) -> FloatArray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]], dtype=np.float64)


def _rot_y(a: float) -> FloatArray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]], dtype=np.float64)


def _rot_z(a: float) -> FloatArray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]], dtype=np.float64)


@dataclass(frozen=True)
class ArmKinematics:
    """Nodal kinematics of one state: everything the 39-DOF model needs.

    ``nodes`` [5, 3] node positions; ``omega``/``alpha`` [4, 3] link angular velocity and
    acceleration; ``rot``/``rot_dot`` [4, 3, 3] link rotation matrices (x along the link, z the
    joint axis) and their rates; ``J`` [39, 4] = ∂U̇/∂θ̇; ``U`` [39] (positions on node DOFs,
    zero on the rotational ones, which have no position), ``Ud`` = J θ̇, ``Udd`` = J θ̈ + J̇ θ̇.
    """

    nodes: FloatArray
    omega: FloatArray
    alpha: FloatArray
    rot: FloatArray
    rot_dot: FloatArray
    J: FloatArray
    U: FloatArray
    Ud: FloatArray
    Udd: FloatArray

    def link_vector(self, i: int) -> FloatArray:
        """Return l = U_B - U_A of link i (l = 0 for link 1, as section 6 lists)."""
        if i == 1:
            return np.zeros(3, dtype=np.float64)
        out: FloatArray = self.nodes[i] - self.nodes[i - 1]
        return out

    def link_rate(self, i: int) -> FloatArray:
        """Return v = dl/dt of link i."""
        if i == 1:
            return np.zeros(3, dtype=np.float64)
        sl = node_dofs(i)
        sa = node_dofs(i - 1)
        out: FloatArray = self.Ud[sl] - self.Ud[sa]
        return out


def arm_kinematics(theta: ArrayLike, theta_d: ArrayLike, theta_dd: ArrayLike,
                   arm: ArmParams) -> ArmKinematics:
    """Node positions, link rotations, J = ∂U̇/∂θ̇ and the nodal velocities/accelerations."""
    th = np.asarray(theta, dtype=np.float64)
    w = np.asarray(theta_d, dtype=np.float64)
    al = np.asarray(theta_dd, dtype=np.float64)
    t1 = float(th[0])
    ey = np.array([0.0, 1.0, 0.0])
    z = np.array([math.sin(t1), 0.0, math.cos(t1)])
    axes = [ey, z, z, z]
    lengths = (arm.a2, arm.a3, arm.a4)
    nodes = np.zeros((5, 3))
    nodes[1] = (0.0, arm.d, 0.0)
    rot = np.zeros((4, 3, 3))
    rot[0] = _rot_y(t1)
    omega = np.zeros((4, 3))
    alpha = np.zeros((4, 3))
    omega[0] = w[0] * ey
    alpha[0] = al[0] * ey
    phi = phid = phidd = 0.0
    for i in range(1, 4):
        phi += float(th[i])
        phid += float(w[i])
        phidd += float(al[i])
        rot[i] = rot[0] @ _rot_z(phi)
        nodes[i + 1] = nodes[i] + lengths[i - 1] * rot[i][:, 0]
        omega[i] = w[0] * ey + phid * z
        # dz/dt = ω1 e_Y x z
        alpha[i] = al[0] * ey + phidd * z + phid * np.cross(w[0] * ey, z)
    rot_dot = np.einsum("kij,kjl->kil", np.array([_skew(o) for o in omega]), rot)

    # J: node k is moved by joint j (axis a_j through node j-1 for j >= 2, the slew axis for j = 1).
    J = np.zeros((NDOF, 4))
    origins = [np.zeros(3), nodes[1], nodes[2], nodes[3]]
    for k in range(5):
        for j in range(4):
            moves = (j == 0) or (k >= j + 1)
            if moves:
                J[node_dofs(k), j] = np.cross(axes[j], nodes[k] - origins[j])
    for i in range(1, 5):
        for j in range(i):
            J[rot_dofs(i, "A"), j] = axes[j]
            J[rot_dofs(i, "B"), j] = axes[j]
    Ud = J @ w
    # Nodal accelerations: a_B = a_A + α x l + ω x (ω x l); angular: α_i.
    Udd = J @ al
    Udd[:] = 0.0
    acc = np.zeros((5, 3))
    for i in range(1, 4):
        l_vec = nodes[i + 1] - nodes[i]
        acc[i + 1] = acc[i] + np.cross(alpha[i], l_vec) + np.cross(omega[i], np.cross(omega[i], l_vec))
    for k in range(5):
        Udd[node_dofs(k)] = acc[k]
    for i in range(1, 5):
        Udd[rot_dofs(i, "A")] = alpha[i - 1]
        Udd[rot_dofs(i, "B")] = alpha[i - 1]
    U = np.zeros(NDOF)
    for k in range(5):
        U[node_dofs(k)] = nodes[k]
    return ArmKinematics(nodes=nodes, omega=omega, alpha=alpha, rot=rot, rot_dot=rot_dot,
                         J=J, U=U, Ud=Ud, Udd=Udd)


def _mass_bar(m: float, ell: FloatArray, shape: str) -> FloatArray:
    if shape == "appendix":
        return el.mass_matrix_bar(m, ell)
    return el.mass_matrix_by_quadrature(m, ell, eq6=True)


C_VARIANTS = ("corrected", "printed", "no_factor", "sxy_typo")
MASS_MODELS = ("split", "whole_mass_link_inertia", "whole_mass_section_inertia")


def _gyro_bar(m: float, ell: FloatArray, v: FloatArray, shape: str, c_variant: str) -> FloatArray:
    if shape == "appendix":
        return el.gyro_matrix_bar(m, ell, v, printed=c_variant == "printed",
                                  no_factor=c_variant == "no_factor", sxy_typo=c_variant == "sxy_typo")
    # M̄ of eq. (6) is quadratic in l, so a central difference along v is its exact time derivative.
    h = 1e-3
    out: FloatArray = (_mass_bar(m, ell + h * v, shape) - _mass_bar(m, ell - h * v, shape)) / (2.0 * h)
    return out


@dataclass(frozen=True)
class GlobalSystem:
    """The assembled global system of one state: M, C, H (39 x 39), g (39) and the kinematics."""

    M: FloatArray
    C: FloatArray
    H: FloatArray
    g: FloatArray
    kin: ArmKinematics


def assemble(theta: ArrayLike, theta_d: ArrayLike, theta_dd: ArrayLike, arm: ArmParams, *,
             split: bool = True, shape: str = "appendix", c_printed: bool = False,
             c_variant: str | None = None, mass_model: str | None = None) -> GlobalSystem:
    """Assemble the 39 x 39 M, C = dM/dt and H of eq. (13) for one state.

    Options exist only to measure the errata (defaults = the corrected model):

    * ``mass_model`` (erratum 5): ``'split'`` (A.1-A.6: m_l in M̄^e, m_p0/m_p1 at the nodes, I_A
      in the rotary term), ``'whole_mass_link_inertia'`` (the whole m in M̄^e, the link's own
      I_x, I_y, I_z in the rotary term; ``split=False`` selects it), ``'whole_mass_section_inertia'``
      (the whole m in M̄^e, the I_A of A.1-A.6 in the rotary term);
    * ``shape='eq6'`` (erratum 1): eq. (6)'s shape function;
    * ``c_variant`` (erratum 3): ``'printed'`` (``c_printed=True``), ``'no_factor'``,
      ``'sxy_typo'``.

    H is always assembled from Appendix (c); whether it is used is up to
    :func:`generalised_forces` (erratum 4).
    """
    if shape not in SHAPES:
        raise ValueError(f"shape: must be one of {list(SHAPES)}, got {shape!r}")
    c_variant = c_variant or ("printed" if c_printed else "corrected")
    if c_variant not in C_VARIANTS:
        raise ValueError(f"c_variant: must be one of {list(C_VARIANTS)}, got {c_variant!r}")
    mass_model = mass_model or ("split" if split else "whole_mass_link_inertia")
    if mass_model not in MASS_MODELS:
        raise ValueError(f"mass_model: must be one of {list(MASS_MODELS)}, got {mass_model!r}")
    split = mass_model == "split"
    kin = arm_kinematics(theta, theta_d, theta_dd, arm)
    M = np.zeros((NDOF, NDOF))
    C = np.zeros((NDOF, NDOF))
    H = np.zeros((NDOF, NDOF))
    eqs = equivalent_links(arm)
    slew = arm.links[0]
    for i in range(1, 5):
        idx = element_dofs(i)
        ix = np.ix_(idx, idx)
        l_vec = kin.link_vector(i)
        v_vec = kin.link_rate(i)
        rot = kin.rot[i - 1]
        rot_dot = kin.rot_dot[i - 1]
        if i == 1:
            section = (slew.inertia.x, slew.inertia.y, slew.inertia.z)
            me = _mass_bar(slew.mass, l_vec, shape)
            me[3:6, 3:6] += el.rotary_matrix(rot, section)
            ce = _gyro_bar(slew.mass, l_vec, v_vec, shape, c_variant)
            ce[3:6, 3:6] += el.rotary_gyro_matrix(rot, rot_dot, section)
        else:
            eq = eqs[i - 2]
            payload = arm.payload_mass if i == 4 else 0.0
            m_rod = eq.rod_mass if split else eq.mass
            sec = eq.inertia if mass_model == "whole_mass_link_inertia" else eq.section
            me = _mass_bar(m_rod, l_vec, shape)
            me += el.point_mass_matrix(eq.mass_a if split else 0.0, (eq.mass_b if split else 0.0) + payload)
            me[3:6, 3:6] += el.rotary_matrix(rot, sec)
            ce = _gyro_bar(m_rod, l_vec, v_vec, shape, c_variant)
            ce[3:6, 3:6] += el.rotary_gyro_matrix(rot, rot_dot, sec)
        M[ix] += me
        C[ix] += ce
        H[ix] += el.centripetal_matrix(kin.omega[i - 1])
    return GlobalSystem(M=M, C=C, H=H, g=gravity_vector(arm.gravity), kin=kin)


def generalised_forces(system: GlobalSystem, include_H: bool = False) -> FloatArray:
    """Q = M Ü + C U̇ - M g (eq. 13 with the errata); ``include_H`` adds H U (the wrong variant)."""
    k = system.kin
    q: FloatArray = system.M @ k.Udd + system.C @ k.Ud - system.M @ system.g
    if include_H:
        q = q + system.H @ k.U
    return q


def joint_torques(system: GlobalSystem, q: FloatArray) -> FloatArray:
    """Eq. (14): τ = Jᵀ Q (the sum over J_iᵀ, J_ωiᵀ blocks of the paper); τ conjugate to θ."""
    out: FloatArray = system.kin.J.T @ q
    return out


def inverse_dynamics_literal(theta: ArrayLike, theta_d: ArrayLike, theta_dd: ArrayLike, arm: ArmParams,
                             include_H: bool = False, *, split: bool = True, shape: str = "appendix",
                             c_printed: bool = False, c_variant: str | None = None,
                             mass_model: str | None = None) -> FloatArray:
    """τ (DH-conjugate, N m) of one state by the literal 39 x 39 assembly (options: :func:`assemble`)."""
    system = assemble(theta, theta_d, theta_dd, arm, split=split, shape=shape, c_printed=c_printed,
                      c_variant=c_variant, mass_model=mass_model)
    return joint_torques(system, generalised_forces(system, include_H=include_H))


def joint_mass_matrix(theta: ArrayLike, arm: ArmParams) -> FloatArray:
    """Jᵀ M J (4 x 4): the joint-space mass matrix of the FE model (compare with CRBA)."""
    zero = np.zeros(4)
    system = assemble(theta, zero, zero, arm)
    out: FloatArray = system.kin.J.T @ system.M @ system.kin.J
    return out


def kinetic_energy(theta: ArrayLike, theta_d: ArrayLike, arm: ArmParams) -> float:
    """½ U̇ᵀ M U̇ (eq. 10 summed over the elements)."""
    system = assemble(theta, theta_d, np.zeros(4), arm)
    ud = system.kin.Ud
    return 0.5 * float(ud @ system.M @ ud)
