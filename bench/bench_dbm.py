"""Benchmark: SRIV vs LS-ARX vs output-error fits (scipy least_squares), one run, same data.

Data: Table 2's linear slew (and shoulder) model, 2000 samples, binary PRBS +/-50 (clock 3),
output noise 5 % of the output's std, 20 noise realisations. Methods: SRIV (the fast
implementation), the reference SRIV (``sriv_reference``, as first written), LS-ARX, and OE fits
started from plain LS-ARX (finite-difference Jacobian, analytic Jacobian, and initial outputs
taken from the data). Accuracy = max relative parameter error per fit (median / rms / max over
realisations). Timing is interleaved for a shared machine: ``--repeat`` rounds, each round times
every method on every realisation in turn; per fit the best and the median of the rounds, the
table shows the median over realisations. Also times a structure search (fast and reference
SRIV, alternating) and an SDP fit.

    .venv/bin/python bench/bench_dbm.py [--seeds 20] [--repeat 5] [--fig7 PNG]
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares
from scipy.signal import lfilter

sys.path[:0] = [str(Path(__file__).resolve().parents[1] / "src" / "arm_dbm_model")]

from arm_dbm_model.search import candidates, structure_search  # noqa: E402
from arm_dbm_model.sriv import arx, sriv  # noqa: E402
from arm_dbm_model.sriv_reference import sriv_reference  # noqa: E402
from arm_dbm_model.synthetic import simulate, table2  # noqa: E402
from arm_dbm_model.tf import ModelError, TransferFunction  # noqa: E402


def arx_start(u: np.ndarray, y: np.ndarray, structure: tuple[int, int, int]) -> np.ndarray:
    """Plain LS-ARX parameters (equation error, numpy lstsq): the OE fits' starting point."""
    n, m, d = structure
    s = max(n, d + m - 1)
    N = y.size
    cols = [-y[s - i : N - i] for i in range(1, n + 1)] + [u[s - d - j : N - d - j] for j in range(m)]
    return np.linalg.lstsq(np.column_stack(cols), y[s:], rcond=None)[0]


def oe_fit(
    u: np.ndarray, y: np.ndarray, structure: tuple[int, int, int], ic: str = "fit"
) -> TransferFunction:
    """Output-error (prediction-error style) fit: minimise the simulation error from the ARX start.

    ``scipy.optimize.least_squares`` (Levenberg-Marquardt, MINPACK), its default finite-difference
    Jacobian. ``ic="fit"`` fits the initial outputs by linear least squares inside every residual
    evaluation (variable projection, as SRIV's statistics do: fair comparison); with
    ``ic="data"`` (first samples from the noisy data) the integrating slew keeps the initial noise
    as an offset and the fit is biased.
    """
    start = arx_start(u, y, structure)

    def res(th: np.ndarray) -> np.ndarray:
        mdl = TransferFunction.from_structure(structure, th)
        with np.errstate(all="ignore"):
            try:
                x = mdl.simulate_data(u, y, ic=ic)  # type: ignore[arg-type]
            except ModelError:  # the trial model's simulation diverges
                return np.full(y.size - mdl.start, 1e6)
        r = (y - x)[mdl.start :]
        return np.where(np.isfinite(r), r, 1e6)

    sol = least_squares(res, start, method="lm", x_scale="jac")
    return TransferFunction.from_structure(structure, sol.x)


def oe_fit_zero_ic(u: np.ndarray, y: np.ndarray, structure: tuple[int, int, int]) -> TransferFunction:
    """The leanest OE fit: the model simulated from rest by one ``lfilter`` per residual.

    What one writes first; right only when the record starts at rest at y = 0 (true of these
    synthetic records, and of deviation-form records from rest), with no initial conditions to
    estimate. Default finite-difference Jacobian, as :func:`oe_fit`.
    """
    n, m, d = structure
    s = max(n, d + m - 1)
    start = arx_start(u, y, structure)

    def res(th: np.ndarray) -> np.ndarray:
        with np.errstate(all="ignore"):
            x = lfilter(np.r_[np.zeros(d), th[n:]], np.r_[1.0, th[:n]], u)
        r = y[s:] - x[s:]
        return np.where(np.isfinite(r) & (np.abs(r) < 1e150), r, 1e6)

    sol = least_squares(res, start, method="lm", x_scale="jac")
    return TransferFunction.from_structure(structure, sol.x)


def oe_fit_jac(u: np.ndarray, y: np.ndarray, structure: tuple[int, int, int]) -> TransferFunction:
    """The OE fit of :func:`oe_fit` (fitted initial outputs) with an analytic Jacobian.

    Sensitivities of the simulated output: dx/da_i = -(1/A) x_{k-i}, dx/db_j = (1/A) u_{k-d-j+1};
    the initial-output coefficients are projected out (Kaufman's variable-projection Jacobian:
    the sensitivities minus their projection on the free responses of 1/A).
    """
    n, m, d = structure
    s = max(n, d + m - 1)
    N = y.size
    start = arx_start(u, y, structure)
    cache: dict[bytes, np.ndarray] = {}

    def sim(th: np.ndarray) -> np.ndarray:
        key = th.tobytes()
        if key not in cache:
            cache.clear()
            mdl = TransferFunction.from_structure(structure, th)
            with np.errstate(all="ignore"):
                try:
                    cache[key] = mdl.simulate_data(u, y)
                except ModelError:
                    cache[key] = np.full(N, np.nan)
        return cache[key]

    def res(th: np.ndarray) -> np.ndarray:
        r = (y - sim(th))[s:]
        return np.where(np.isfinite(r), r, 1e6)

    def jac(th: np.ndarray) -> np.ndarray:
        x = sim(th)
        rows = np.zeros((n + m + 1, N + n + 1))  # zero padding: causal filter, changes nothing
        for i in range(1, n + 1):
            rows[i - 1, i:N] = -x[: N - i]
        for j in range(m):
            rows[n + j, d + j : N] = u[: N - d - j]
        rows[n + m, 0] = 1.0  # impulse: the free responses of 1/A
        with np.errstate(all="ignore"):
            filt = lfilter([1.0], np.r_[1.0, th[:n]], rows, axis=1)
        sens = filt[: n + m, s:N].T
        g = filt[n + m]
        free = np.column_stack([g[1 + j + s : 1 + j + N] for j in range(n)])
        if not (np.all(np.isfinite(sens)) and np.all(np.isfinite(free))):
            return np.zeros((N - s, n + m))
        q, _ = np.linalg.qr(free)
        return -(sens - q @ (q.T @ sens))

    sol = least_squares(res, start, jac=jac, method="lm", x_scale="jac")
    return TransferFunction.from_structure(structure, sol.x)


OE = "OE (least_squares)"
OE_JAC = "OE, analytic Jacobian"
OE_ZERO = "OE, zero ICs (lfilter)"
SRIV_REF = "SRIV, reference"
SRIV_DEV = "SRIV, deviation form"


def _best_and_median(ts: list[float]) -> tuple[float, float]:
    return float(np.min(ts)), float(np.median(ts))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--repeat", type=int, default=5, help="timed rounds (round-robin over methods and seeds)")
    ap.add_argument("--fig7", metavar="PNG", help="also write a Fig. 7-style figure of an SDP slew fit")
    args = ap.parse_args()
    models = table2()
    print(
        "armlab bench_dbm: 2000 samples, PRBS +/-50 clock 3, 5 % output noise;"
        f" {args.seeds} noise realisations; {args.repeat} timed rounds, round-robin (every round times"
        " every method on every realisation in turn); per fit: best and median of the rounds;"
        " table: median over realisations"
    )
    for joint in ("slew", "shoulder"):
        true = models[joint]
        data = [simulate(true, seed=seed)[:2] for seed in range(1, args.seeds + 1)]
        s = true.structure
        fits: dict[str, Callable[[np.ndarray, np.ndarray], TransferFunction]] = {
            # Every method fits the same absolute data (the records start from rest at 0).
            "SRIV": lambda u, y, s=s: sriv(u, y, s, form="absolute").model,
            SRIV_REF: lambda u, y, s=s: sriv_reference(u, y, s, form="absolute").model,
            SRIV_DEV: lambda u, y, s=s: sriv(u, y, s).model,
            "LS-ARX": lambda u, y, s=s: arx(u, y, s, form="absolute").model,
            OE: lambda u, y, s=s: oe_fit(u, y, s),
            OE_JAC: lambda u, y, s=s: oe_fit_jac(u, y, s),
            OE_ZERO: lambda u, y, s=s: oe_fit_zero_ic(u, y, s),
            "OE, ICs from data": lambda u, y, s=s: oe_fit(u, y, s, ic="data"),
        }
        errs = {k: [] for k in fits}  # type: dict[str, list[float]]
        times = {k: [[] for _ in data] for k in fits}  # type: dict[str, list[list[float]]]
        for name, fn in fits.items():  # accuracy (and a warm-up call)
            for u, y in data:
                mdl = fn(u, y)
                errs[name].append(float(np.max(np.abs(mdl.theta - true.theta) / np.abs(true.theta))))
        for _ in range(args.repeat):
            for i, (u, y) in enumerate(data):
                for name, fn in fits.items():
                    t0 = time.perf_counter()
                    fn(u, y)
                    times[name][i].append(time.perf_counter() - t0)
        best = {k: np.array([_best_and_median(t)[0] for t in v]) for k, v in times.items()}
        med = {k: np.array([_best_and_median(t)[1] for t in v]) for k, v in times.items()}
        print(f"\n{joint} {list(s)}")
        print(
            f"  {'method':<20} {'max rel. parameter error: median / rms / max':>46}"
            f" {'time per fit: best / median':>30}"
        )
        for name in fits:
            e = np.array(errs[name])
            rms = float(np.sqrt(np.mean(e**2)))
            print(
                f"  {name:<20} {np.median(e):20.4f} / {rms:.4f} / {e.max():.4f} "
                f"{1e3 * np.median(best[name]):13.2f} / {1e3 * np.median(med[name]):.2f} ms"
            )
        for other in (OE, OE_JAC, OE_ZERO, SRIV_REF):
            r_best = float(np.median(best[other] / best["SRIV"]))
            r_med = float(np.median(med[other] / med["SRIV"]))
            print(
                f"  {other} time / SRIV time (median over realisations):"
                f" {r_best:.1f}x best, {r_med:.1f}x median"
            )
        acc = np.sqrt(np.mean(np.square(errs["SRIV"]))) <= np.sqrt(np.mean(np.square(errs[OE])))
        print(f"  SRIV rms error <= OE rms error: {acc}")
    search_bench(models, args.repeat)
    sdp_bench(args.fig7)
    return 0


def search_bench(models: dict[str, TransferFunction], repeat: int) -> None:
    """Structure search (54 candidates) with the fast SRIV and with the reference, round-robin."""
    cands = candidates(range(1, 4), range(1, 4), range(1, 7))
    for joint in ("shoulder", "slew"):
        u, y, _ = simulate(models[joint], seed=1)
        t_fast: list[float] = []
        t_ref: list[float] = []
        chosen = structure_search(u, y, cands).best.structure
        for _ in range(repeat):
            t0 = time.perf_counter()
            structure_search(u, y, cands)
            t_fast.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            for c in cands:  # what the search spends its time on, with the reference estimator
                sriv_reference(u, y, c)
            t_ref.append(time.perf_counter() - t0)
        print(
            f"\nstructure search ({joint} data): {len(cands)} candidates [n 1-3, m 1-3, d 1-6] in"
            f" {min(t_fast):.3f} s best / {np.median(t_fast):.3f} s median"
            f" ({1e3 * min(t_fast) / len(cands):.1f} ms per candidate incl. statistics);"
            f" chosen {list(chosen)};"
            f" with the reference SRIV {min(t_ref):.3f} s best / {np.median(t_ref):.3f} s median"
            f" ({min(t_ref) / min(t_fast):.1f}x)"
        )


def sdp_bench(fig: str | None) -> None:
    """SDP slew fit on multi-level PRBS data (5 % noise), validated on fresh data; optional figure."""
    from arm_dbm_model.identification import IdentifyOptions, Series, identify, write_figure
    from arm_dbm_model.models_io import load_models
    from arm_dbm_model.prbs import prbs_multilevel
    from arm_dbm_model.sdp_estimation import sdp_fit

    true = load_models().joints["slew"].sdp
    assert true is not None
    u = prbs_multilevel(2000, clock=3, seed=1)
    x = true.simulate(u)
    y = x + 0.05 * np.std(x) * np.random.default_rng(1).standard_normal(x.size)
    t0 = time.perf_counter()
    res = sdp_fit(u, y, (2, 1, 1), ["u[k-1]:0,2", "u[k-1]:0,1"], ["u[k-1]:0,2"])
    t = time.perf_counter() - t0
    uv = prbs_multilevel(2000, clock=3, seed=11)
    xv = true.simulate(uv)
    rt2v = 1 - np.var(xv - res.model.simulate(uv)) / np.var(xv)
    print(
        f"\nSDP slew (multi-level PRBS, 5 % noise): fit {t:.2f} s, R_T^2 {res.rt2:.4f} (estimation), "
        f"{rt2v:.6f} (fresh validation vs noise-free), condition {res.condition:.3g}"
    )
    if fig:  # what dbm_identify --structure 2 1 1 --sdp --figure does, as the function
        fitted = identify(Series({"slew": (u, y)}), IdentifyOptions(structure=(2, 1, 1), sdp=True))
        write_figure(fitted, fig)


if __name__ == "__main__":
    sys.exit(main())
