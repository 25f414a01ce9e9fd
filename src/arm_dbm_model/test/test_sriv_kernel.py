"""The compiled SRIV kernel (``sriv_kernel``), piece by piece, against numpy/scipy and the reference.

These run the numba-compiled functions themselves (no mocks): every piece against the library
call it replaces, then whole fits against :func:`sriv_reference` on cases that exercise the
layout (several records of unequal length, the longest not first) and the fallbacks.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import lfilter

from arm_dbm_model import sriv as sriv_module
from arm_dbm_model import sriv_common
from arm_dbm_model import sriv_kernel as K
from arm_dbm_model.sriv import sriv, stabilise
from arm_dbm_model.sriv_reference import sriv_reference
from arm_dbm_model.synthetic import simulate, table2
from arm_dbm_model.tf import BASIS_RANK_TOL, TransferFunction

MODELS = table2()
RNG = np.random.default_rng(7)


def test_numba_is_there() -> None:
    # numba is a requirement (requirements.txt); without it sriv silently runs the reference.
    assert K.available()
    assert sriv_common.kernel() is K


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5])
def test_stabilise_den_matches_stabilise(n: int) -> None:
    moved = 0
    for _ in range(60):
        mags = RNG.uniform(0.2, 1.3, n)
        roots = mags * RNG.choice([-1.0, 1.0], n) + 0j  # real roots of either sign ...
        if n >= 2:  # ... and a conjugate pair
            roots[:2] = mags[0] * np.exp(1j * RNG.uniform(0, np.pi) * np.array([1, -1]))
        a = np.real(np.poly(roots))[1:]
        den, ok = K.stabilise_den(a, 0.999)
        assert ok
        np.testing.assert_allclose(den, stabilise(a, 0.999), rtol=1e-9, atol=1e-11)
        assert np.all(np.abs(np.roots(den)) <= 0.999 + 1e-6)  # roots moved to 0.999 may coincide
        moved += bool(np.any(np.abs(roots) > 0.999))
    assert moved > 10


def test_poly_roots_against_numpy() -> None:
    for n in (3, 4, 6):
        for _ in range(20):
            a = RNG.standard_normal(n)
            r, ok = K.poly_roots(a)
            assert ok
            want = np.roots(np.r_[1.0, a])
            got = np.array(sorted(r, key=lambda z: (round(z.real, 6), z.imag)))
            want = np.array(sorted(want, key=lambda z: (round(z.real, 6), z.imag)))
            np.testing.assert_allclose(got, want, rtol=1e-8, atol=1e-10)
    r, ok = K.poly_roots(np.array([-3.0, 3.0, -1.0]))  # (z - 1)^3: linear convergence, still close
    assert np.max(np.abs(r - 1.0)) < 1e-4


def test_order_three_with_a_root_to_move_agrees_with_the_reference() -> None:
    # A third-order plant with an integrator: the estimates put a root at ~1 +- noise, so the
    # prefilter needs a root moved (the kernel's Aberth roots against numpy's eigenvalues).
    # With n = 3 and a pole at 1 the iteration is ill-conditioned (it wanders at the 1e-7
    # tolerance; measured differences ~1e-6 relative), so the check is against the standard
    # errors, on two records where both implementations converge.
    a = np.real(np.poly([1.0, 0.3, -0.5]))[1:]
    true = TransferFunction(tuple(a), (0.05,), 1)
    moved = 0
    for seed in (1, 2):
        u, y, _ = simulate(true, seed=seed)
        fast = sriv(u, y, true.structure, form="absolute")
        ref = sriv_reference(u, y, true.structure, form="absolute")
        assert fast.converged and ref.converged
        assert np.all(np.abs(fast.model.theta - ref.model.theta) < 1e-2 * ref.se)
        assert fast.rt2 == pytest.approx(ref.rt2, rel=1e-6)
        moved += any(np.max(np.abs(np.roots(np.r_[1.0, h[:3]]))) > 0.999 for h in ref.history[:-1])
    assert moved  # the case is exercised


FILTERS = [
    ([1, -0.995], [0.0335], 4),
    ([1, -1.8, 0.8], [0.01, 0.004], 1),
    ([1, -1.2, 0.5, -0.1], [0.2], 0),
    ([1, -0.5], [1.0, 0.3, 0.1], 2),
]


@pytest.mark.parametrize(("den", "b", "d"), FILTERS)
def test_prefilter_equals_lfilter(den: list[float], b: list[float], d: int) -> None:
    N = 300
    y, u = RNG.standard_normal(N), RNG.standard_normal(N)
    den_a, b_a = np.array(den, float), np.array(b, float)
    out = [np.empty(N) for _ in range(4)]
    K.prefilter(den_a, b_a, d, y, u, *out)
    ys, us, xs, g = out
    imp = np.zeros(N)
    imp[0] = 1.0
    num = np.r_[np.zeros(d), b_a]
    np.testing.assert_allclose(ys, lfilter([1.0], den_a, y), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(us, lfilter([1.0], den_a, u), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(xs, lfilter(num, den_a, us), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(g, lfilter([1.0], den_a, imp), rtol=1e-12, atol=1e-14)
    # forced(): the same numerator filter, with an input shorter than the output (zero padding)
    long_out = np.empty(N + 5)
    K.forced(den_a, b_a, d, u, long_out)
    np.testing.assert_allclose(long_out, lfilter(num, den_a, np.r_[u, np.zeros(5)]), rtol=1e-12, atol=1e-12)


def test_gram_and_solve() -> None:
    Z = RNG.standard_normal((7, 500))
    G = np.empty((7, 7))
    K.gram(Z, G)
    np.testing.assert_allclose(G, Z @ Z.T, rtol=1e-12)
    a, b = RNG.standard_normal((5, 5)), RNG.standard_normal(5)
    x, ok = K._solve(a, b)
    assert ok
    np.testing.assert_allclose(x, np.linalg.solve(a, b), rtol=1e-10)
    a[3] = a[1]  # exactly singular
    _, ok = K._solve(a, b)
    assert not ok
    a[3, 0] = np.nan
    _, ok = K._solve(a, b)
    assert not ok


def test_finite_and_constant_scans() -> None:
    x = np.arange(5.0)
    assert K.all_finite(x) and not K.is_constant(x)
    assert K.is_constant(np.full(4, 2.5)) and K.is_constant(np.zeros(0))
    for bad in (np.nan, np.inf, -np.inf):
        x[3] = bad
        assert not K.all_finite(x)


@pytest.mark.parametrize("joint", ["slew", "shoulder", "elbow"])
def test_response_error_equals_simulate_data(joint: str) -> None:
    true = MODELS[joint]
    u1, y1, _ = simulate(true, seed=5)
    u2, y2, _ = simulate(true, seed=6)
    recs = [(u1[:700], y1[:700] + 3.0), (u2, y2)]  # unequal lengths, the longest last
    lens = np.array([r[0].size for r in recs], dtype=np.int64)
    r, status = K.response_error(
        np.concatenate([r[1] for r in recs]), np.concatenate([r[0] for r in recs]), lens,
        np.array(true.a), np.array(true.b), true.delay, BASIS_RANK_TOL, np.zeros(0),
    )
    assert status == 0
    want = np.concatenate([(yy - true.simulate_data(uu, yy))[true.start:] for uu, yy in recs])
    np.testing.assert_allclose(r, want, rtol=1e-9, atol=1e-9 * np.max(np.abs(want)))


def test_response_error_flags_a_diverging_model() -> None:
    u, y, _ = simulate(MODELS["shoulder"], seed=1)
    lens = np.array([u.size], dtype=np.int64)
    _, status = K.response_error(y, u, lens, np.array([-1.5]), np.array([1.0]), 4, BASIS_RANK_TOL,
                                 np.zeros(0))
    assert status == 1
    unstable = TransferFunction((-1.5,), (1.0,), 4)
    res = sriv_module._stats(unstable, sriv_module.as_experiments(u, y), np.eye(2))
    assert res[0] == np.inf and res[1] == -np.inf


def test_several_records_longest_last_equal_reference() -> None:
    true = MODELS["shoulder"]
    u1, y1, _ = simulate(true, seed=1)
    u2, y2, _ = simulate(true, seed=2)
    args = ([u1[:900], u2, u1[900:]], [y1[:900], y2 + 5.0, y1[900:]])
    fast = sriv(*args, true.structure)
    ref = sriv_reference(*args, true.structure)
    assert fast.iterations == ref.iterations and fast.converged
    np.testing.assert_allclose(fast.model.theta, ref.model.theta, rtol=1e-9)
    np.testing.assert_allclose(fast.covariance, ref.covariance, rtol=1e-7)
    assert fast.rt2 == pytest.approx(ref.rt2, rel=1e-9) and fast.yic == pytest.approx(ref.yic, rel=1e-7)
    assert fast.y0 == ref.y0 and fast.n_samples == ref.n_samples


def test_without_numba_sriv_runs_the_reference(monkeypatch: pytest.MonkeyPatch) -> None:
    true = MODELS["slew"]
    u, y, _ = simulate(true, seed=2)
    compiled = sriv(u, y, true.structure)
    monkeypatch.setattr(sriv_common, "_kernel_module", False)
    assert sriv_common.kernel() is None
    plain = sriv(u, y, true.structure)
    ref = sriv_reference(u, y, true.structure)
    np.testing.assert_array_equal(plain.model.theta, ref.model.theta)  # it is the reference
    np.testing.assert_allclose(plain.model.theta, compiled.model.theta, rtol=2e-6)
    with pytest.raises(sriv_module.DataError, match="not finite at sample 3"):
        sriv(u[:10], np.r_[y[:3], np.nan, y[4:10]], true.structure)


def test_singular_system_falls_back_to_the_reference() -> None:
    # An input that is non-zero only in the first sample leaves every u-regressor zero once the
    # 4-sample delay has passed it: the IV system is exactly singular. The kernel says so and
    # sriv() returns what the reference (least-squares fallbacks) returns.
    N = 200
    u = np.zeros(N)
    u[0] = 50.0
    y = np.cumsum(RNG.standard_normal(N)) * 0.1
    *_, ok = K.iterate(y, u, np.array([N], dtype=np.int64), 1, 1, 4, 1, 0.999, 1e-7, 30,
                          np.zeros((0, N)))
    assert not ok
    fast = sriv(u, y, (1, 1, 4), form="absolute")
    ref = sriv_reference(u, y, (1, 1, 4), form="absolute")
    np.testing.assert_array_equal(fast.model.theta, ref.model.theta)


def test_dependent_free_responses_use_numpy_statistics() -> None:
    # A = 1 + 0 z^-1 + 0 z^-2: the free responses of 1/A vanish after the start, so the basis is
    # dependent; the kernel says so (status 2) and _stats takes simulate_data's lstsq path.
    u, y, _ = simulate(MODELS["wrist"], seed=2)
    mdl = TransferFunction((0.0, 0.0), (0.5,), 1)
    _, status = K.response_error(y, u, np.array([u.size], dtype=np.int64), np.zeros(2), np.array([0.5]), 1,
                                 BASIS_RANK_TOL, np.zeros(0))
    assert status == 2
    exps = sriv_module.as_experiments(u, y)
    sigma2 = sriv_module._stats(mdl, exps, np.eye(3))[0]
    assert sigma2 == pytest.approx(np.var(y[mdl.start:] - mdl.simulate_data(u, y)[mdl.start:]), rel=1e-12)


def test_warm_up_compiles_every_kernel_sriv_uses() -> None:
    # make build runs warm_up so that the first dbm_identify does not compile (~20 s).
    assert K.warm_up() >= 0.0
    for fn in (K.fit, K.iterate, K.statistics, K.response_error, K.prefilter, K.gram, K.all_finite,
               K.is_constant):
        assert fn.signatures, fn  # compiled (or loaded from the cache) for the types sriv passes


def test_offsets_and_exogenous_regressors_equal_the_reference(monkeypatch: pytest.MonkeyPatch) -> None:
    # Two experiments with their own offsets and a shared exogenous regressor (as u_g's cos q).
    true = MODELS["wrist"]
    u1, y1, _ = simulate(true, seed=1)
    u2, y2, _ = simulate(true, seed=2)
    exo = [np.cos(np.radians(y1))[None, :], np.cos(np.radians(y2))[None, :]]
    args = ([u1, u2], [y1 + 3.0, y2 - 7.0])
    fast = sriv(*args, true.structure, exo=exo)
    ref = sriv_reference(*args, true.structure, exo=exo)
    np.testing.assert_allclose(fast.model.theta, ref.model.theta, rtol=1e-6)
    np.testing.assert_allclose(fast.offset, ref.offset, rtol=1e-5, atol=1e-9)
    np.testing.assert_allclose(fast.exo_coef, ref.exo_coef, rtol=1e-5, atol=1e-9)
    assert fast.sigma2 == pytest.approx(ref.sigma2, rel=1e-6) and len(fast.exo_se) == 1
    # the numpy statistics with the exogenous term equal the kernel's
    exps, _ = sriv_module.to_form(sriv_module.as_experiments(*args), "deviation")
    X = sriv_module.exo_matrix(exps, True, exo)
    w = np.array(list(fast.offset) + list(fast.exo_coef)) @ X
    s2 = sriv_module._stats(fast.model, exps, np.eye(true.n + true.m), compiled=False, w=w)[0]
    assert s2 == pytest.approx(fast.sigma2, rel=1e-9)
    monkeypatch.setattr(sriv_common, "_kernel_module", False)
    plain = sriv(*args, true.structure, exo=exo)
    np.testing.assert_array_equal(plain.model.theta, ref.model.theta)
    with pytest.raises(sriv_module.DataError, match="exo: experiment 1 needs shape"):
        sriv(*args, true.structure, exo=[exo[0], exo[1][:, :10]])
    with pytest.raises(sriv_module.DataError, match="one regressor block per experiment"):
        sriv(*args, true.structure, exo=exo[:1])
