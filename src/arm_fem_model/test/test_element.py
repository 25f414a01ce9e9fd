"""The element of Appendices (a)-(d): closed forms against their definitions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from arm_fem_model import assembly as asm
from arm_fem_model import element as el


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(7)


def test_mass_matrix_closed_form_equals_quadrature(rng: np.random.Generator) -> None:
    """Appendix (a): M̄^e = m ∫ NᵀN dξ (Gauss-Legendre, exact for the quadratic integrand)."""
    for _ in range(20):
        ell = rng.normal(size=3) * 0.2
        m = rng.uniform(0.1, 2.0)
        closed = el.mass_matrix_bar(m, ell)
        quad = el.mass_matrix_by_quadrature(m, ell)
        assert np.allclose(closed, quad, rtol=0, atol=1e-15 * max(1.0, m))
        assert np.allclose(closed, closed.T, rtol=0, atol=0)


def test_quadrature_by_rectangle_rule_too(rng: np.random.Generator) -> None:
    """An independent quadrature (midpoint rule, 4000 points) agrees to its own accuracy."""
    ell = rng.normal(size=3) * 0.2
    xs = (np.arange(4000) + 0.5) / 4000
    acc = sum(el.shape_function(x, ell).T @ el.shape_function(x, ell) for x in xs) / 4000
    assert np.abs(1.3 * acc - el.mass_matrix_bar(1.3, ell)).max() < 1e-8


def test_eq6_shape_function_is_wrong(rng: np.random.Generator) -> None:
    """Erratum 1: eq. (6) as printed gives another M̄^e; it does not produce v_A + ω × ξ l."""
    ell = np.array([0.1, 0.2, 0.05])
    eq6 = el.mass_matrix_by_quadrature(1.0, ell, eq6=True)
    assert np.abs(eq6 - el.mass_matrix_bar(1.0, ell)).max() > 1e-3
    # Appendix N reproduces the rigid velocity field: with v_B = v_A + ω × l and ω at both ends
    w = rng.normal(size=3)
    va = rng.normal(size=3)
    ud = np.concatenate([va, w, va + np.cross(w, ell), w])
    for xi in (0.0, 0.3, 1.0):
        assert np.allclose(el.shape_function(xi, ell) @ ud, va + np.cross(w, xi * ell), atol=1e-15)
    assert not np.allclose(el.shape_function_eq6(0.3, ell) @ ud, va + np.cross(w, 0.3 * ell), atol=1e-6)


def test_gyro_matrix_is_time_derivative(rng: np.random.Generator) -> None:
    """Appendix (b) corrected: C̄^e = dM̄^e/dt (central difference along l(t) = l + t v)."""
    for _ in range(20):
        ell = rng.normal(size=3) * 0.2
        v = rng.normal(size=3)
        m = rng.uniform(0.1, 2.0)
        h = 1e-5
        fd = (el.mass_matrix_bar(m, ell + h * v) - el.mass_matrix_bar(m, ell - h * v)) / (2 * h)
        assert np.abs(el.gyro_matrix_bar(m, ell, v) - fd).max() < 1e-9
    printed = el.gyro_matrix_bar(1.0, ell, v, printed=True)
    assert np.abs(printed - el.gyro_matrix_bar(1.0, ell, v)).max() > 1e-2  # missing m/24 and S_xy


def test_printed_typo_alone(rng: np.random.Generator) -> None:
    """The (10, 6) entry is the only structural typo: printed/24*m differs there and only there."""
    ell = rng.normal(size=3)
    v = rng.normal(size=3)
    diff = el.gyro_matrix_bar(24.0, ell, v, printed=True) - el.gyro_matrix_bar(24.0, ell, v)
    nz = np.argwhere(np.abs(diff) > 1e-12)
    assert nz.tolist() == [[9, 5]]


def test_rotary_gyro_is_time_derivative(rng: np.random.Generator) -> None:
    """Ṙ D̄ Rᵀ + R D̄ Ṙᵀ = d/dt (R D̄ Rᵀ) for R(t) = expm([ω]× t) R0."""
    from scipy.linalg import expm

    w = rng.normal(size=3)
    wx = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    r0 = expm(np.array([[0, -0.3, 0.2], [0.3, 0, -0.1], [-0.2, 0.1, 0]]))
    d = (0.01, 0.004, 0.006)
    h = 1e-5
    fd = (el.rotary_matrix(expm(wx * h) @ r0, d) - el.rotary_matrix(expm(-wx * h) @ r0, d)) / (2 * h)
    assert np.abs(el.rotary_gyro_matrix(r0, wx @ r0, d) - fd).max() < 1e-10


def test_dynamic_equivalence_solves_a1_to_a6(arm) -> None:  # type: ignore[no-untyped-def]
    """Appendix (d): residuals vanish; link 4's m_p1 is slightly negative (docs/DESIGN.md §4)."""
    eqs = asm.equivalent_links(arm)
    for eq in eqs:
        assert np.abs(eq.residuals()).max() < 1e-15
    assert -0.01 < eqs[2].mass_b < -0.008
    # the equivalent body's inertia about the COM equals the original (x along, y, z across)
    for eq in eqs:
        ell, lc = eq.length, eq.com
        axial = (eq.rod_mass * (ell**2 / 12 + (ell / 2 - lc) ** 2)
                 + eq.mass_a * lc**2 + eq.mass_b * (ell - lc) ** 2)
        assert math.isclose(eq.section[0], eq.inertia[0], rel_tol=1e-14)
        assert math.isclose(axial + eq.section[1], eq.inertia[1], rel_tol=1e-13)
        assert math.isclose(axial + eq.section[2], eq.inertia[2], rel_tol=1e-13)


def test_dynamic_equivalence_rejects_zero_length() -> None:
    with pytest.raises(ValueError, match="length"):
        el.dynamic_equivalence(1.0, 0.0, 0.0, (1.0, 1.0, 1.0))


def test_centripetal_matrix_structure(rng: np.random.Generator) -> None:
    """H^e U = [-ω×(ω×l), 0, ω×(ω×l), 0] (Appendix (c) as printed)."""
    w = rng.normal(size=3)
    ua, ub = rng.normal(size=3), rng.normal(size=3)
    u = np.concatenate([ua, rng.normal(size=3), ub, rng.normal(size=3)])
    hu = el.centripetal_matrix(w) @ u
    wwl = np.cross(w, np.cross(w, ub - ua))
    assert np.allclose(hu, np.concatenate([-wwl, np.zeros(3), wwl, np.zeros(3)]), atol=1e-14)


def _skew(w: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def test_element_mass_matrix_gives_the_rigid_link_kinetic_energy(  # type: ignore[no-untyped-def]
        arm, rng: np.random.Generator) -> None:
    """Eq. (10) with erratum 5: ½ U̇ᵀ M^e U̇ is the real link's kinetic energy in any rigid motion.

    The reference is the rigid body of the link's own data (mass m, COM at l_c along the link,
    inertia diag(I_x, I_y, I_z) about the COM in the link frame) plus the payload at node B:
    T = ½ m |v_A + ω × c|² + ½ ωᵀ R I Rᵀ ω + ½ m_p |v_A + ω × l|². The whole-mass reading
    (``split=False``) must miss it.
    """
    from scipy.linalg import expm

    payload = 0.35
    worst_whole = 0.0
    for eq in asm.equivalent_links(arm):
        for _ in range(10):
            rot = expm(_skew(rng.normal(size=3)))
            ell = rot @ np.array([eq.length, 0.0, 0.0])
            com = rot @ np.array([eq.com, 0.0, 0.0])
            va, w = rng.normal(size=3), rng.normal(size=3)
            vb = va + np.cross(w, ell)
            ud = np.concatenate([va, w, vb, w])
            inertia = rot @ np.diag(eq.inertia) @ rot.T
            vc = va + np.cross(w, com)
            t_ref = 0.5 * eq.mass * vc @ vc + 0.5 * w @ inertia @ w + 0.5 * payload * vb @ vb
            t = 0.5 * ud @ el.element_mass_matrix(eq, ell, rot, payload=payload) @ ud
            assert t == pytest.approx(t_ref, rel=1e-12)
            whole = 0.5 * ud @ el.element_mass_matrix(eq, ell, rot, payload=payload, split=False) @ ud
            worst_whole = max(worst_whole, abs(whole - t_ref) / t_ref)
    assert worst_whole > 1e-2


@pytest.mark.parametrize("split", [True, False])
def test_element_gyro_matrix_is_time_derivative_of_element_mass_matrix(  # type: ignore[no-untyped-def]
        arm, rng: np.random.Generator, split: bool) -> None:
    """C^e = dM^e/dt for the whole element (Appendix (b)), central difference along a rigid rotation.

    R(t) = expm([ω]× t) R0 and l(t) = R(t) l0, so v = ω × l and Ṙ = [ω]× R; the printed C̄^e fails.
    """
    from scipy.linalg import expm

    h = 1e-6
    for eq in asm.equivalent_links(arm):
        w = rng.normal(size=3)
        wx = _skew(w)
        r0 = expm(_skew(rng.normal(size=3)))
        l0 = r0 @ np.array([eq.length, 0.0, 0.0])

        rotated = [expm(wx * t) for t in (h, -h)]
        m_plus, m_minus = (el.element_mass_matrix(eq, q @ l0, q @ r0, payload=0.2, split=split)
                           for q in rotated)
        fd = (m_plus - m_minus) / (2 * h)
        c = el.element_gyro_matrix(eq, l0, np.cross(w, l0), r0, wx @ r0, split=split)
        assert np.abs(c - fd).max() < 1e-7 * max(1.0, np.abs(fd).max())
        printed = el.element_gyro_matrix(eq, l0, np.cross(w, l0), r0, wx @ r0, split=split, printed=True)
        assert np.abs(printed - fd).max() > 1e-2 * np.abs(fd).max()


def test_element_functions_reject_a_vector_that_is_not_3d() -> None:
    with pytest.raises(ValueError, match=r"expected a 3-vector, got shape \(2,\)"):
        el.mass_matrix_bar(1.0, [0.1, 0.2])
    with pytest.raises(ValueError, match="3-vector"):
        el.shape_function(0.5, np.zeros((3, 1)))
