"""The link element of section 4 and Appendices (a)-(d), corrected by the errata of docs/DESIGN.md §4.

One link is a 2-node spatial element with 12 DOFs (eq. 5)::

    U = [U1..U3  node A position | U4..U6  link angular velocity at A (quasi-velocity)
         U7..U9  node B position | U10..U12 link angular velocity at B]

with l = U_B - U_A = [l_x, l_y, l_z] (world frame) and v = dl/dt. In the code the paper's l is
spelled ``ell`` (a lone ``l`` reads like ``1``); its components keep the paper's names lx, ly, lz.

* :func:`shape_function` is the N of Appendix (a) (the average of the two expressions of eq. (3),
  hence the factor 1/2). :func:`shape_function_eq6` is eq. (6) as printed, which misplaces
  l_x/l_y/l_z in rows 1-2 (erratum 1); it is kept only to measure that erratum.
* :func:`mass_matrix_bar` is the closed form M̄^e = m ∫ NᵀN dξ of Appendix (a).
* :func:`rotary_matrix` is the rotary term R D̄_A Rᵀ of eq. (9)-(10) with the section inertias
  (m_l/A) D̄_A = diag(I_Ax, I_Ay, I_Az) of eq. (15).
* :func:`dynamic_equivalence` solves A.1-A.6 in closed form (erratum 5: the rod mass m_l goes into
  M̄^e, m_p0 and m_p1 are point masses at A and B, I_A enters the rotary term).
* :func:`gyro_matrix_bar` is C̄^e = dM̄^e/dt of Appendix (b) with its missing factor m/24 and the
  entry (row 10, column 6) read as S_xz (erratum 3); ``printed=True`` reproduces the printed
  matrix for measurement. :func:`rotary_gyro_matrix` is the rotary part Ṙ D̄ Rᵀ + R D̄ Ṙᵀ.
* :func:`centripetal_matrix` is H^e of Appendix (c) as printed. It must not be used (erratum 4):
  the angular DOFs are quasi-velocities, and with C^e = dM^e/dt and H^e = 0 the element is exact.
  It is kept for the negative control only.

This module is pure numpy and knows nothing of ROS.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class EquivalentLink:
    """The homogeneous link of Fig. 6 that is dynamically equivalent to a real link (A.1-A.6).

    ``rod_mass`` m_l is spread uniformly along the link (it goes into M̄^e), ``mass_a`` m_p0 and
    ``mass_b`` m_p1 are point masses at the proximal node A and the distal node B, and
    ``section`` = (I_Ax, I_Ay, I_Az) are the section inertias of eq. (15) in the link frame
    (x along the link). ``length``, ``mass``, ``com`` and ``inertia`` are the original data.
    """

    length: float
    mass: float
    com: float
    inertia: tuple[float, float, float]
    rod_mass: float
    mass_a: float
    mass_b: float
    section: tuple[float, float, float]

    def residuals(self) -> FloatArray:
        """Residuals of A.1-A.6 (all zero for an exact solution), for checking."""
        ell, lc, m = self.length, self.com, self.mass
        ml, m0, m1 = self.rod_mass, self.mass_a, self.mass_b
        iax, iay, iaz = self.section
        ix, iy, iz = self.inertia
        spread = ml * (ell**2 / 12.0 + (ell / 2.0 - lc) ** 2) + m0 * lc**2 + m1 * (ell - lc) ** 2
        return np.array([
            ml + m0 + m1 - m,                     # A.1
            ml * ell / 2.0 + m1 * ell - m * lc,   # A.2
            iax - ix,                             # A.3
            spread + iay - iy,                    # A.4
            spread + iaz - iz,                    # A.5
            iax - (iay + iaz),                    # A.6
        ], dtype=np.float64)


def dynamic_equivalence(mass: float, length: float, com: float,
                        inertia: tuple[float, float, float]) -> EquivalentLink:
    """Solve the dynamic equivalence A.1-A.6 of Appendix (d) in closed form.

    A.3 + A.6 and A.4 - A.5 give the section inertias I_Ay = (I_x + I_y - I_z)/2 and
    I_Az = (I_x - I_y + I_z)/2, I_Ax = I_x. The remaining second moment about the COM,
    K = I_y - I_Ay = (I_y + I_z - I_x)/2, must come from the masses on the axis; with A.1 and
    A.2 that is linear in (m_l, m_p0, m_p1): the second moment about A is
    m_l l²/3 + m_p1 l² = K + m l_c², and l·A.2 reads m_l l²/2 + m_p1 l² = m l_c l, hence
    m_l = 6 (m l_c (l - l_c) - K) / l², m_p1 = (m l_c - m_l l/2) / l, m_p0 = m - m_l - m_p1.
    A point mass may come out negative (link 4: m_p1 ≈ -0.009 kg); the equivalence is still exact.
    """
    if length <= 0.0:
        raise ValueError(f"dynamic_equivalence: link length must be > 0, got {length!r}")
    ix, iy, iz = (float(v) for v in inertia)
    iay = 0.5 * (ix + iy - iz)
    iaz = 0.5 * (ix - iy + iz)
    k = 0.5 * (iy + iz - ix)
    ml = 6.0 * (mass * com * (length - com) - k) / length**2
    m1 = (mass * com - ml * length / 2.0) / length
    m0 = mass - ml - m1
    return EquivalentLink(length=float(length), mass=float(mass), com=float(com),
                          inertia=(ix, iy, iz), rod_mass=ml, mass_a=m0, mass_b=m1,
                          section=(ix, iay, iaz))


def _l3(ell: ArrayLike) -> tuple[float, float, float]:
    arr = np.asarray(ell, dtype=np.float64)
    if arr.shape != (3,):
        raise ValueError(f"expected a 3-vector, got shape {arr.shape}")
    return float(arr[0]), float(arr[1]), float(arr[2])


def shape_function(xi: float, ell: ArrayLike) -> FloatArray:
    """Shape function N (3x12) of Appendix (a) at ξ ∈ [0, 1]: v_P = N U̇ (eq. 5)."""
    lx, ly, lz = _l3(ell)
    x = float(xi)
    return 0.5 * np.array([
        [1, 0, 0, 0, x * lz, -x * ly, 1, 0, 0, 0, (x - 1) * lz, (1 - x) * ly],
        [0, 1, 0, -x * lz, 0, x * lx, 0, 1, 0, (1 - x) * lz, 0, (x - 1) * lx],
        [0, 0, 1, x * ly, -x * lx, 0, 0, 0, 1, (x - 1) * ly, (1 - x) * lx, 0],
    ], dtype=np.float64)


def shape_function_eq6(xi: float, ell: ArrayLike) -> FloatArray:
    """Shape function N of eq. (6) exactly as printed (rows 1-2 wrong; erratum 1)."""
    lx, ly, _lz = _l3(ell)
    x = float(xi)
    return 0.5 * np.array([
        [1, 0, 0, 0, x * lx, -x * ly, 1, 0, 0, 0, (x - 1) * lx, (1 - x) * ly],
        [0, 1, 0, -x * lx, 0, x * ly, 0, 1, 0, (1 - x) * lx, 0, (x - 1) * ly],
        [0, 0, 1, x * ly, -x * lx, 0, 0, 0, 1, (x - 1) * ly, (1 - x) * lx, 0],
    ], dtype=np.float64)


def mass_matrix_bar(m: float, ell: ArrayLike) -> FloatArray:
    """Closed-form M̄^e = m ∫₀¹ NᵀN dξ of Appendix (a), entry by entry as printed."""
    lx, ly, lz = _l3(ell)
    xx, yy, zz = ly * ly + lz * lz, lx * lx + lz * lz, lx * lx + ly * ly
    xy, xz, yz = lx * ly, lx * lz, ly * lz
    a = [
        [6, 0, 0, 0, 3 * lz, -3 * ly, 6, 0, 0, 0, -3 * lz, 3 * ly],
        [0, 6, 0, -3 * lz, 0, 3 * lx, 0, 6, 0, 3 * lz, 0, -3 * lx],
        [0, 0, 6, 3 * ly, -3 * lx, 0, 0, 0, 6, -3 * ly, 3 * lx, 0],
        [0, -3 * lz, 3 * ly, 2 * xx, -2 * xy, -2 * xz, 0, -3 * lz, 3 * ly, -xx, xy, xz],
        [3 * lz, 0, -3 * lx, -2 * xy, 2 * yy, -2 * yz, 3 * lz, 0, -3 * lx, xy, -yy, yz],
        [-3 * ly, 3 * lx, 0, -2 * xz, -2 * yz, 2 * zz, -3 * ly, 3 * lx, 0, xz, yz, -zz],
        [6, 0, 0, 0, 3 * lz, -3 * ly, 6, 0, 0, 0, -3 * lz, 3 * ly],
        [0, 6, 0, -3 * lz, 0, 3 * lx, 0, 6, 0, 3 * lz, 0, -3 * lx],
        [0, 0, 6, 3 * ly, -3 * lx, 0, 0, 0, 6, -3 * ly, 3 * lx, 0],
        [0, 3 * lz, -3 * ly, -xx, xy, xz, 0, 3 * lz, -3 * ly, 2 * xx, -2 * xy, -2 * xz],
        [-3 * lz, 0, 3 * lx, xy, -yy, yz, -3 * lz, 0, 3 * lx, -2 * xy, 2 * yy, -2 * yz],
        [3 * ly, -3 * lx, 0, xz, yz, -zz, 3 * ly, -3 * lx, 0, -2 * xz, -2 * yz, 2 * zz],
    ]
    return (float(m) / 24.0) * np.array(a, dtype=np.float64)


def mass_matrix_by_quadrature(m: float, ell: ArrayLike, eq6: bool = False, order: int = 8) -> FloatArray:
    """M̄^e = m ∫₀¹ NᵀN dξ by Gauss-Legendre quadrature (exact for order >= 2: NᵀN is quadratic)."""
    nodes, weights = np.polynomial.legendre.leggauss(order)
    shape = shape_function_eq6 if eq6 else shape_function
    out = np.zeros((12, 12), dtype=np.float64)
    for x, w in zip(nodes, weights):
        n = shape(0.5 * (x + 1.0), ell)
        out += 0.5 * w * (n.T @ n)
    result: FloatArray = float(m) * out
    return result


def gyro_matrix_bar(m: float, ell: ArrayLike, v: ArrayLike, printed: bool = False, *,
                    no_factor: bool = False, sxy_typo: bool = False) -> FloatArray:
    """Return C̄^e = dM̄^e/dt of Appendix (b) for link vector ``ell`` (l) and its rate ``v`` = dl/dt.

    Corrected (default): multiplied by m/24 and entry (10, 6) = S_xz (erratum 3).
    ``printed=True`` returns the matrix exactly as printed: no factor, S_xy at (10, 6);
    ``no_factor`` / ``sxy_typo`` apply one of the two misprints alone (for measuring them).
    """
    no_factor = no_factor or printed
    sxy_typo = sxy_typo or printed
    lx, ly, lz = _l3(ell)
    vx, vy, vz = _l3(v)
    sxx = ly * vy + lz * vz
    syy = lx * vx + lz * vz
    szz = lx * vx + ly * vy
    sxy = lx * vy + ly * vx
    sxz = lx * vz + lz * vx
    syz = ly * vz + lz * vy
    s106 = sxy if sxy_typo else sxz
    c = [
        [0, 0, 0, 0, 3 * vz, -3 * vy, 0, 0, 0, 0, -3 * vz, 3 * vy],
        [0, 0, 0, -3 * vz, 0, 3 * vx, 0, 0, 0, 3 * vz, 0, -3 * vx],
        [0, 0, 0, 3 * vy, -3 * vx, 0, 0, 0, 0, -3 * vy, 3 * vx, 0],
        [0, -3 * vz, 3 * vy, 4 * sxx, -2 * sxy, -2 * sxz, 0, -3 * vz, 3 * vy, -2 * sxx, sxy, sxz],
        [3 * vz, 0, -3 * vx, -2 * sxy, 4 * syy, -2 * syz, 3 * vz, 0, -3 * vx, sxy, -2 * syy, syz],
        [-3 * vy, 3 * vx, 0, -2 * sxz, -2 * syz, 4 * szz, -3 * vy, 3 * vx, 0, sxz, syz, -2 * szz],
        [0, 0, 0, 0, 3 * vz, -3 * vy, 0, 0, 0, 0, -3 * vz, 3 * vy],
        [0, 0, 0, -3 * vz, 0, 3 * vx, 0, 0, 0, 3 * vz, 0, -3 * vx],
        [0, 0, 0, 3 * vy, -3 * vx, 0, 0, 0, 0, -3 * vy, 3 * vx, 0],
        [0, 3 * vz, -3 * vy, -2 * sxx, sxy, s106, 0, 3 * vz, -3 * vy, 4 * sxx, -2 * sxy, -2 * sxz],
        [-3 * vz, 0, 3 * vx, sxy, -2 * syy, syz, -3 * vz, 0, 3 * vx, -2 * sxy, 4 * syy, -2 * syz],
        [3 * vy, -3 * vx, 0, sxz, syz, -2 * szz, 3 * vy, -3 * vx, 0, -2 * sxz, -2 * syz, 4 * szz],
    ]
    factor = 1.0 if no_factor else float(m) / 24.0
    return factor * np.array(c, dtype=np.float64)


def rotary_matrix(rot: ArrayLike, section: tuple[float, float, float]) -> FloatArray:
    """Rotary term R D̄_A Rᵀ (3x3, world frame) with (m_l/A) D̄_A = diag(section) (eq. 15)."""
    r = np.asarray(rot, dtype=np.float64)
    out: FloatArray = (r * np.asarray(section, dtype=np.float64)) @ r.T
    return out


def rotary_gyro_matrix(rot: ArrayLike, rot_dot: ArrayLike, section: tuple[float, float, float]) -> FloatArray:
    """Rotary part of C^e, Ṙ D̄_A Rᵀ + R D̄_A Ṙᵀ (Appendix (b), second matrix)."""
    r = np.asarray(rot, dtype=np.float64)
    rd = np.asarray(rot_dot, dtype=np.float64)
    d = np.asarray(section, dtype=np.float64)
    out: FloatArray = (rd * d) @ r.T + (r * d) @ rd.T
    return out


def point_mass_matrix(mass_a: float, mass_b: float) -> FloatArray:
    """Point masses at node A (DOFs 1-3) and node B (DOFs 7-9); M_p^e of eq. (10) is the B part."""
    out = np.zeros((12, 12), dtype=np.float64)
    out[0:3, 0:3] = mass_a * np.eye(3)
    out[6:9, 6:9] = mass_b * np.eye(3)
    return out


def element_mass_matrix(eq: EquivalentLink, ell: ArrayLike, rot: ArrayLike, payload: float = 0.0,
                        split: bool = True) -> FloatArray:
    """Element mass matrix M^e = M̄^e + rotary term + point masses (eq. 10, erratum 5).

    ``split=True`` (correct): M̄^e with the rod mass m_l, m_p0 at A, m_p1 (+ payload) at B, and the
    section inertias I_A in the rotary term. ``split=False`` reproduces the reading that puts the
    whole link mass into M̄^e and the link's own inertias (I_x, I_y, I_z) into the rotary term
    (for measuring erratum 5 only).
    """
    out = np.zeros((12, 12), dtype=np.float64)
    if split:
        out += mass_matrix_bar(eq.rod_mass, ell)
        out += point_mass_matrix(eq.mass_a, eq.mass_b + payload)
        out[3:6, 3:6] += rotary_matrix(rot, eq.section)
    else:
        out += mass_matrix_bar(eq.mass, ell)
        out += point_mass_matrix(0.0, payload)
        out[3:6, 3:6] += rotary_matrix(rot, eq.inertia)
    return out


def element_gyro_matrix(eq: EquivalentLink, ell: ArrayLike, v: ArrayLike, rot: ArrayLike,
                        rot_dot: ArrayLike, split: bool = True, printed: bool = False) -> FloatArray:
    """Element C^e = dM^e/dt (Appendix (b), corrected unless ``printed``); point masses add nothing."""
    out = np.zeros((12, 12), dtype=np.float64)
    m = eq.rod_mass if split else eq.mass
    out += gyro_matrix_bar(m, ell, v, printed=printed)
    out[3:6, 3:6] += rotary_gyro_matrix(rot, rot_dot, eq.section if split else eq.inertia)
    return out


def centripetal_matrix(omega: ArrayLike) -> FloatArray:
    """H^e of Appendix (c) as printed (ω = [U̇4, U̇5, U̇6]); erratum 4: do not use.

    Its only non-zero blocks couple the node positions: rows/columns 1-3 and 7-9 carry
    ±W with W = ωωᵀ - |ω|² I = [ω]ײ, so H^e U = [-ω×(ω×l), 0, ω×(ω×l), 0].
    """
    w4, w5, w6 = _l3(omega)
    w = np.array([
        [-(w5**2 + w6**2), w4 * w5, w4 * w6],
        [w4 * w5, -(w4**2 + w6**2), w5 * w6],
        [w4 * w6, w5 * w6, -(w4**2 + w5**2)],
    ], dtype=np.float64)
    out = np.zeros((12, 12), dtype=np.float64)
    out[0:3, 0:3] = w
    out[0:3, 6:9] = -w
    out[6:9, 0:3] = -w
    out[6:9, 6:9] = w
    return out
