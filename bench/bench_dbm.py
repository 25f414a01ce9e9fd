"""Benchmark: SRIV vs LS-ARX vs an output-error fit (scipy least_squares), one run, same data.

Data: Table 2's linear slew (and shoulder) model, 2000 samples, binary PRBS +/-50 (clock 3),
output noise 5 % of the output's std, 20 noise realisations. Accuracy = max relative parameter
error per fit (median / rms / max over realisations); time = median wall time per fit. Also times a
structure search and an SDP fit.

    .venv/bin/python bench/bench_dbm.py [--seeds 20] [--repeat 3] [--fig7 PNG]
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src" / "arm_dbm_model"))

from arm_dbm_model.search import candidates, structure_search
from arm_dbm_model.sriv import arx, sriv
from arm_dbm_model.synthetic import simulate, table2
from arm_dbm_model.tf import ModelError, TransferFunction


def oe_fit(
    u: np.ndarray, y: np.ndarray, structure: tuple[int, int, int], ic: str = "fit"
) -> TransferFunction:
    """Output-error (prediction-error style) fit: minimise the simulation error from the ARX start.

    ``ic="fit"`` fits the initial outputs like SRIV's statistics do (fair comparison); with
    ``ic="data"`` (first samples from the noisy data) the integrating slew keeps the initial noise
    as an offset and the fit is biased.
    """
    start = arx(u, y, structure).model.theta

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


OE = "OE (least_squares)"


def timed(fn: Callable[[], TransferFunction], repeat: int) -> tuple[TransferFunction, float]:
    ts = []
    out = fn()
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t0)
    return out, float(np.median(ts))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--fig7", metavar="PNG", help="also write a Fig. 7-style figure of an SDP slew fit")
    args = ap.parse_args()
    models = table2()
    print(
        "armlab bench_dbm: 2000 samples, PRBS +/-50 clock 3, 5 % output noise;"
        f" {args.seeds} noise realisations, median of {args.repeat} timings per fit"
    )
    summary = {}
    for joint in ("slew", "shoulder"):
        true = models[joint]
        errs: dict[str, list[float]] = {"SRIV": [], "LS-ARX": [], OE: [], "OE, ICs from data": []}
        times: dict[str, list[float]] = {k: [] for k in errs}
        for seed in range(1, args.seeds + 1):
            u, y, _ = simulate(true, seed=seed)
            fits = {
                "SRIV": lambda u=u, y=y, s=true.structure: sriv(u, y, s).model,
                "LS-ARX": lambda u=u, y=y, s=true.structure: arx(u, y, s).model,
                OE: lambda u=u, y=y, s=true.structure: oe_fit(u, y, s),
                "OE, ICs from data": lambda u=u, y=y, s=true.structure: oe_fit(u, y, s, ic="data"),
            }
            for name, fn in fits.items():
                mdl, t = timed(fn, args.repeat)
                errs[name].append(float(np.max(np.abs(mdl.theta - true.theta) / np.abs(true.theta))))
                times[name].append(t)
        print(f"\n{joint} {list(true.structure)}")
        print(f"  {'method':<20} {'max rel. parameter error: median / rms / max':>46} {'time per fit':>14}")
        for name in errs:
            e = np.array(errs[name])
            rms = float(np.sqrt(np.mean(e**2)))
            print(
                f"  {name:<20} {np.median(e):20.4f} / {rms:.4f} / {e.max():.4f} "
                f"{1e3 * np.median(times[name]):11.2f} ms"
            )
        ratio = np.median(times[OE]) / np.median(times["SRIV"])
        acc = np.sqrt(np.mean(np.square(errs["SRIV"]))) <= np.sqrt(np.mean(np.square(errs[OE])))
        print(f"  {OE} time / SRIV time = {ratio:.1f}x; SRIV rms error <= OE rms error: {acc}")
        summary[joint] = (ratio, acc)
    u, y, _ = simulate(models["shoulder"], seed=1)
    cands = candidates(range(1, 4), range(1, 4), range(1, 7))
    t0 = time.perf_counter()
    sr = structure_search(u, y, cands)
    t = time.perf_counter() - t0
    print(
        f"\nstructure search (shoulder data): {len(cands)} candidates [n 1-3, m 1-3, d 1-6] in {t:.2f} s "
        f"({1e3 * t / len(cands):.1f} ms per candidate incl. statistics); chosen {list(sr.best.structure)}"
    )
    sdp_bench(args.fig7)
    return 0


def sdp_bench(fig: str | None) -> None:
    """SDP slew fit on multi-level PRBS data (5 % noise), validated on fresh data; optional figure."""
    import tempfile

    from arm_dbm_model.identify_cli import main as identify
    from arm_dbm_model.models_io import load_models
    from arm_dbm_model.prbs import prbs_multilevel
    from arm_dbm_model.sdp import sdp_fit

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
    if fig:
        with tempfile.TemporaryDirectory() as tmp:
            csv = Path(tmp) / "slew.csv"
            rows = ["u_slew,y_slew"] + [f"{a!r},{b!r}" for a, b in zip(u.tolist(), y.tolist())]
            csv.write_text("\n".join(rows) + "\n")
            identify(
                [
                    str(csv),
                    "--out",
                    str(Path(tmp) / "m.yaml"),
                    "--structure",
                    "2",
                    "1",
                    "1",
                    "--sdp",
                    "--figure",
                    fig,
                ]
            )


if __name__ == "__main__":
    sys.exit(main())
