"""FE inverse dynamics, fast path: the 39-DOF model of :mod:`.assembly` without forming matrices.

Public API::

    inverse_dynamics(theta, theta_d, theta_dd, arm, include_H=False) -> tau      # N m, DH-conjugate
    motor_side_torques(theta, theta_d, theta_dd, arm, include_H=False) -> T_q    # [τ1, τ2-τ3, τ3-τ4, τ4]

Both take one sample (arrays of shape [4]) or a batch ([N, 4] each, vectorised) and ``arm`` as an
:class:`~arm_description.params.ArmParams` or a precomputed :class:`FemModel` (faster: no lookup).

What is computed is exactly Q = M Ü + C U̇ - M g (eq. 13, errata applied) and τ = Jᵀ Q (eq. 14):

* Per element, every block row of M^e Ü and C^e U̇ is evaluated from the closed forms of
  Appendices (a)-(b). With L = [l]× (so L x = l × x) the corrected matrices are::

      M̄^e = m_l/24 [[ 6I, -3L,  6I,  3L],      C̄^e = dM̄^e/dt: the same with L -> L̇ = [v]×
                    [ 3L, -2L², 3L,  L²],                       and L² -> L̇L + LL̇
                    [ 6I, -3L,  6I,  3L],
                    [-3L,  L², -3L, -2L²]]

  plus the point masses m_p0 (node A), m_p1 + payload (node B) and the rotary term
  R D̄_A Rᵀ on the rotA block, whose C part applied to ω is Ṙ D̄ Rᵀ ω + R D̄ Ṙᵀ ω = ω × (R D̄ Rᵀ ω)
  (Ṙ = [ω]× R; the second term is R D̄ Rᵀ (ω × ω) = 0).
* τ = Jᵀ Q is accumulated from the tip: with F_k the force on node k, N_i the summed moment on the
  two rotational DOF triples of link i and l_j the vector of link j, the moment about joint j's
  axis point is M_j = M_{j+1} + l_j × (Σ_{k>=j} F_k) + N_j and τ_j = a_j · M_j, which is the sum of
  J_iᵀ and J_ωiᵀ blocks of eq. (14) in another order of summation.

The same code runs on Python floats (one sample; ~15-30 µs) and on numpy arrays of shape [3, N]
(the three moving links side by side, N samples; a few µs per sample). It works in the slew
link's basis (see the comment above :func:`link_kinematics`), where the known zeros drop out.
Tests compare it with the literal 39 x 39 assembly, Pinocchio RNEA and MuJoCo ``mj_inverse``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from arm_description.params import ArmParams

from .assembly import equivalent_links
from .element import FloatArray

#: A scalar or an array of samples; the element code below is written once for both.
Num = Any
Vec = tuple[Num, Num, Num]


@dataclass(frozen=True)
class FemModel:
    """Precomputed constants of the FE model of one arm (links 2-4 after dynamic equivalence)."""

    arm: ArmParams
    d: float
    gravity: float
    lengths: tuple[float, float, float]
    rod_mass: tuple[float, float, float]
    mass_a: tuple[float, float, float]
    mass_b: tuple[float, float, float]  # m_p1, plus the payload on link 4
    section: tuple[tuple[float, float, float], ...]  # (I_Ax, I_Ay, I_Az) per link
    slew_iy: float
    # [3, 1] column arrays of the same constants, for the vectorised path
    col_lengths: FloatArray
    col_rod_mass: FloatArray
    col_mass_a: FloatArray
    col_mass_b: FloatArray
    col_section: tuple[FloatArray, FloatArray, FloatArray]

    @classmethod
    def from_arm(cls, arm: ArmParams) -> FemModel:
        """Build the constants of ``arm`` (dynamic equivalence solved once)."""
        eqs = equivalent_links(arm)
        lengths = (arm.a2, arm.a3, arm.a4)
        rod = tuple(e.rod_mass for e in eqs)
        ma = tuple(e.mass_a for e in eqs)
        mb = (eqs[0].mass_b, eqs[1].mass_b, eqs[2].mass_b + arm.payload_mass)
        sec = tuple(e.section for e in eqs)

        def col(vals: tuple[float, ...]) -> FloatArray:
            return np.array(vals, dtype=np.float64).reshape(3, 1)

        return cls(
            arm=arm, d=arm.d, gravity=arm.gravity, lengths=lengths,
            rod_mass=(rod[0], rod[1], rod[2]), mass_a=(ma[0], ma[1], ma[2]), mass_b=mb,
            section=sec, slew_iy=arm.links[0].inertia.y,
            col_lengths=col(lengths), col_rod_mass=col(rod),
            col_mass_a=col(ma), col_mass_b=col(mb),
            col_section=(col(tuple(s[0] for s in sec)), col(tuple(s[1] for s in sec)),
                         col(tuple(s[2] for s in sec))),
        )


@lru_cache(maxsize=32)
def fem_model(arm: ArmParams) -> FemModel:
    """Return the cached :class:`FemModel` of ``arm``."""
    return FemModel.from_arm(arm)


def _as_model(arm: ArmParams | FemModel) -> FemModel:
    return arm if isinstance(arm, FemModel) else fem_model(arm)


# ----------------------------------------------------------------------------- the element
#
# All vectors below are world vectors written in the basis of the slew link (the world basis
# turned by θ1 about Y). The element's equations are basis-independent (cross and dot products,
# R D̄ Rᵀ), gravity (0, -g, 0) keeps its components, and in this basis the link frame is
# e_x = (cφ, sφ, 0), e_y = (-sφ, cφ, 0), e_z = (0, 0, 1) (φ = θ2 + ... + θi), so l = a (cφ, sφ, 0),
# ω = (0, θ̇1, φ̇) and α = (φ̇ θ̇1, θ̈1, φ̈): the known zeros are simply left out of the arithmetic.
# Joint axes: slew = e_Y = (0, 1, 0), the others e_z = (0, 0, 1).


def link_kinematics(length: Num, cp: Num, sp: Num, wy: Num, wz: Num, ax: Num, ay: Num,
                    az: Num) -> tuple[Num, Num, Vec, Vec]:
    """Return l = (l_x, l_y, 0), v = ω × l and l̈ = α × l + ω × v of one link (slew basis)."""
    lx = length * cp
    ly = length * sp
    v: Vec = (-wz * ly, wz * lx, -wy * lx)
    ldd: Vec = (-az * ly + wy * v[2] - wz * v[1], az * lx + wz * v[0], ax * ly - ay * lx - wy * v[0])
    return lx, ly, v, ldd


def element_forces(m_rod: Num, mass_a: Num, mass_b: Num, ix: Num, iy: Num, iz: Num,
                   lx: Num, ly: Num, v: Vec, cp: Num, sp: Num, wy: Num, wz: Num, ax: Num, ay: Num, az: Num,
                   aa: Vec, ab: Vec, grav: float, include_H: bool) -> tuple[Vec, Vec, Vec]:
    """Q^e = M^e Ü + C^e U̇ - M^e g (+ H^e U) of one element: (F_A, F_B, N_A + N_B), slew basis.

    U̇ = [v_A, ω, v_B, ω], Ü = [a_A, α, a_B, α], g^e = [g, 0, g, 0] (the paper: ω = [U̇4..6] =
    [U̇10..12]). Summing the block rows of the module docstring (rows 1-3 equal rows 7-9; the two
    rotational rows are projected by the same J_ω, so only their sum matters):

    * rows 1-3:  m_l/24 [6 a_A - 3 l×α + 6 a_B + 3 l×α  +  (-3 v×ω + 3 v×ω)  -  12 g]
      = m_l/4 (a_A + a_B - 2 g), plus the point mass m_p0 (a_A - g) at A and m_p1 (a_B - g) at B;
    * rows 4-6 + rows 10-12: the L a_A, L a_B, L̇ v_A, L̇ v_B and L g terms cancel in pairs, the L²
      terms add up to -2: m_l/24 [-2 L² α - 2 (L̇L + LL̇) ω]
      = -m_l/12 [l×(l×α) + v×(l×ω) + l×(v×ω)], plus the rotary term on rotA,
      (R D̄_A Rᵀ) α + (Ṙ D̄_A Rᵀ + R D̄_A Ṙᵀ) ω = (R D̄_A Rᵀ) α + ω × (R D̄_A Rᵀ ω),
      with R D̄_A Rᵀ x = Σ_k I_Ak e_k (e_k·x).

    The literal 12 x 12 products are in :mod:`.assembly`; the tests check both agree to rounding.
    """
    vx, vy, vz = v
    # p = l × α, q = l × (l × α)
    p0, p1, p2 = ly * az, -lx * az, lx * ay - ly * ax
    q0, q1, q2 = ly * p2, -lx * p2, lx * p1 - ly * p0
    # r = l × ω, t = v × (l × ω)
    r0, r1, r2 = ly * wz, -lx * wz, lx * wy
    t0, t1, t2 = vy * r2 - vz * r1, vz * r0 - vx * r2, vx * r1 - vy * r0
    # u = v × ω, o = l × (v × ω)
    u0, u1, u2 = vy * wz - vz * wy, -vx * wz, vx * wy
    o0, o1, o2 = ly * u2, -lx * u2, lx * u1 - ly * u0
    # rotary term: I_x (e_x·α), I_y (e_y·α); R D̄ Rᵀ ω
    ea = ix * (cp * ax + sp * ay)
    fa = iy * (cp * ay - sp * ax)
    iw0 = (ix - iy) * sp * cp * wy
    iw1 = (ix * sp * sp + iy * cp * cp) * wy
    iw2 = iz * wz
    cn = -m_rod / 12.0
    n: Vec = (cn * (q0 + t0 + o0) + ea * cp - fa * sp + (wy * iw2 - wz * iw1),
              cn * (q1 + t1 + o1) + ea * sp + fa * cp + wz * iw0,
              cn * (q2 + t2 + o2) + iz * az - wy * iw0)
    cf = m_rod / 4.0  # g = (0, -grav, 0)
    f0 = cf * (aa[0] + ab[0])
    f1 = cf * (aa[1] + ab[1] + 2.0 * grav)
    f2 = cf * (aa[2] + ab[2])
    f_a: Vec = (f0 + mass_a * aa[0], f1 + mass_a * (aa[1] + grav), f2 + mass_a * aa[2])
    f_b: Vec = (f0 + mass_b * ab[0], f1 + mass_b * (ab[1] + grav), f2 + mass_b * ab[2])
    if include_H:  # Appendix (c) as printed: H^e U = [-ω×(ω×l), 0, ω×(ω×l), 0]  (erratum 4)
        h0, h1, h2 = wy * r2 - wz * r1, wz * r0, -wy * r0  # ω × (l × ω) = -ω × (ω × l)
        f_a = (f_a[0] + h0, f_a[1] + h1, f_a[2] + h2)
        f_b = (f_b[0] - h0, f_b[1] - h1, f_b[2] - h2)
    return f_a, f_b, n


# ----------------------------------------------------------------------------- one sample, floats


def _tau_scalar(model: FemModel, th: list[float], w: list[float], al: list[float],
                include_H: bool) -> tuple[float, float, float, float]:
    wy, ay = w[0], al[0]
    grav = model.gravity
    aa: Vec = (0.0, 0.0, 0.0)  # node 1 (shoulder) is fixed
    phi = phid = phidd = 0.0
    links: list[tuple[Num, Num, Vec, Vec, Vec]] = []  # (l_x, l_y, F_A, F_B, N) per moving link
    for i in range(3):
        phi += th[i + 1]
        phid += w[i + 1]
        phidd += al[i + 1]
        cp, sp = math.cos(phi), math.sin(phi)
        ax = phid * wy
        lx, ly, v, ldd = link_kinematics(model.lengths[i], cp, sp, wy, phid, ax, ay, phidd)
        ab: Vec = (aa[0] + ldd[0], aa[1] + ldd[1], aa[2] + ldd[2])
        sec = model.section[i]
        f_a, f_b, n = element_forces(model.rod_mass[i], model.mass_a[i], model.mass_b[i], sec[0], sec[1],
                                     sec[2], lx, ly, v, cp, sp, wy, phid, ax, ay, phidd, aa, ab, grav,
                                     include_H)
        links.append((lx, ly, f_a, f_b, n))
        aa = ab
    # τ = Jᵀ Q accumulated from the tip. Node k+2 carries F_B of link k and F_A of link k+1
    # (0-based moving links k = 0, 1, 2 = links 2, 3, 4); node 1 is fixed (J = 0 there).
    tau = [0.0, 0.0, 0.0, 0.0]
    fx = fy = fz = 0.0   # Σ of the forces on the nodes beyond the current joint
    mx = my = mz = 0.0   # moment of everything beyond, about the current joint's axis point
    for i in (2, 1, 0):
        lx, ly, _, f_b, n = links[i]
        fx += f_b[0]
        fy += f_b[1]
        fz += f_b[2]
        if i < 2:
            f_next = links[i + 1][2]
            fx += f_next[0]
            fy += f_next[1]
            fz += f_next[2]
        # M += l × ΣF + N with l = (l_x, l_y, 0)
        mx += ly * fz + n[0]
        my += -lx * fz + n[1]
        mz += lx * fy - ly * fx + n[2]
        tau[i + 1] = mz  # axis e_z
    # slew: moments about the Y axis (node 1 lies on it); link 1's rotary term adds I_1y θ̈1.
    tau[0] = my + model.slew_iy * ay
    return tau[0], tau[1], tau[2], tau[3]


# ----------------------------------------------------------------------------- batch, numpy [3, N]


def _tau_batch(model: FemModel, th: FloatArray, w: FloatArray, al: FloatArray,
               include_H: bool) -> FloatArray:
    wy, ay = w[:, 0], al[:, 0]
    phi = np.cumsum(th[:, 1:], axis=1).T       # [3, N]: links 2, 3, 4
    phid = np.cumsum(w[:, 1:], axis=1).T
    phidd = np.cumsum(al[:, 1:], axis=1).T
    cp, sp = np.cos(phi), np.sin(phi)
    ax = phid * wy
    lx, ly, v, ldd = link_kinematics(model.col_lengths, cp, sp, wy, phid, ax, ay, phidd)
    # node B acceleration = cumulative sum over the links (node 1 fixed); node A = node B - l̈
    ab: Vec = (np.cumsum(ldd[0], axis=0), np.cumsum(ldd[1], axis=0), np.cumsum(ldd[2], axis=0))
    aa: Vec = (ab[0] - ldd[0], ab[1] - ldd[1], ab[2] - ldd[2])
    sec = model.col_section
    f_a, f_b, n = element_forces(model.col_rod_mass, model.col_mass_a, model.col_mass_b, sec[0], sec[1],
                                 sec[2], lx, ly, v, cp, sp, wy, phid, ax, ay, phidd, aa, ab,
                                 model.gravity, include_H)
    out = np.empty((th.shape[0], 4), dtype=np.float64)
    fx = fy = fz = mx = my = mz = np.zeros(th.shape[0])
    for i in (2, 1, 0):
        fx = fx + f_b[0][i]
        fy = fy + f_b[1][i]
        fz = fz + f_b[2][i]
        if i < 2:
            fx = fx + f_a[0][i + 1]
            fy = fy + f_a[1][i + 1]
            fz = fz + f_a[2][i + 1]
        mx = mx + ly[i] * fz + n[0][i]
        my = my - lx[i] * fz + n[1][i]
        mz = mz + lx[i] * fy - ly[i] * fx + n[2][i]
        out[:, i + 1] = mz
    out[:, 0] = my + model.slew_iy * ay
    return out


# ----------------------------------------------------------------------------- public API


def _check(name: str, x: ArrayLike) -> FloatArray:
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim not in (1, 2) or arr.shape[-1] != 4:
        raise ValueError(f"{name}: expected shape [4] or [N, 4], got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: values must be finite, got non-finite entries")
    return arr


def inverse_dynamics(theta: ArrayLike, theta_d: ArrayLike, theta_dd: ArrayLike,
                     arm: ArmParams | FemModel, include_H: bool = False) -> FloatArray:
    """Joint torques τ (N m, conjugate to the DH angles) of the FE model, eq. (13)-(14).

    One sample: arrays of shape [4] -> [4]. Batch: [N, 4] each -> [N, 4] (vectorised).
    ``include_H=True`` adds Appendix (c)'s H^e U, which is wrong (erratum 4; negative control).
    """
    th = _check("theta", theta)
    w = _check("theta_d", theta_d)
    al = _check("theta_dd", theta_dd)
    if not th.shape == w.shape == al.shape:
        raise ValueError(f"theta, theta_d, theta_dd: shapes differ: {th.shape}, {w.shape}, {al.shape}")
    model = _as_model(arm)
    if th.ndim == 1:
        return np.array(_tau_scalar(model, th.tolist(), w.tolist(), al.tolist(), include_H))
    return _tau_batch(model, th, w, al, include_H)


def inverse_dynamics_floats(theta: list[float], theta_d: list[float], theta_dd: list[float],
                            model: FemModel, include_H: bool = False) -> tuple[float, float, float, float]:
    """One sample on plain Python floats (no validation; the node's hot path)."""
    return _tau_scalar(model, theta, theta_d, theta_dd, include_H)


def inverse_dynamics_batch(theta: FloatArray, theta_d: FloatArray, theta_dd: FloatArray, model: FemModel,
                           include_H: bool = False) -> FloatArray:
    """Batch of [N, 4] float64 arrays without validation (callers that validated already)."""
    return _tau_batch(model, theta, theta_d, theta_dd, include_H)


def motor_side_torques(theta: ArrayLike, theta_d: ArrayLike, theta_dd: ArrayLike,
                       arm: ArmParams | FemModel, include_H: bool = False) -> FloatArray:
    """Motor-side torques T_q = [τ1, τ2-τ3, τ3-τ4, τ4] (N m) via arm_description.kinematics."""
    from arm_description.kinematics import motor_torques

    return motor_torques(inverse_dynamics(theta, theta_d, theta_dd, arm, include_H=include_H))
