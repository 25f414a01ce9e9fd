#!/usr/bin/env python3
"""Benchmark of the FE inverse dynamics (issue 3 item 3), measured next to Pinocchio RNEA in one run.

Prints, per sample, the best of ``--repeat`` round-robin timing rounds (all cases timed in each round):

* Pinocchio RNEA (``pin.rnea``, C++), the reference;
* the node's per-sample computation: ``FemFeedforward.sample`` (torques + voltages + u, one
  reference sample, plain floats) — target <= 100 µs;
* the model alone on floats (``dynamics.inverse_dynamics_floats``) and through the validating
  public API (``dynamics.inverse_dynamics`` with [4] arrays);
* the vectorised batch ``FemFeedforward.batch`` over the paper move (81 samples) and over a long
  trajectory (``--long`` samples) — target <= 10 µs per sample;
* the literal 39 x 39 assembly (``assembly.inverse_dynamics_literal``), for reference;

each with its ratio to RNEA. Usage:
``python bench/bench_fem.py [--repeat 25] [--long 20000] [--json] [--strict]`` (``--strict``: exit 1
when a target is missed; by default the table says PASS/FAIL and the exit status is 0).
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import timeit
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
for pkg in ("arm_description", "arm_fem_model"):
    sys.path.insert(0, str(ROOT / "src" / pkg))

from arm_description.params import load_arm  # noqa: E402
from arm_description.trajectory import plan_joint_quintic, plan_paper_move  # noqa: E402
from arm_description.urdf import generate_urdf  # noqa: E402
from arm_fem_model import assembly, dynamics  # noqa: E402
from arm_fem_model.feedforward import FemFeedforward  # noqa: E402

PER_SAMPLE_TARGET_US = 100.0
BATCH_TARGET_US = 10.0


def measure(cases: dict[str, tuple[Callable[[], Any], int, int]], repeat: int) -> dict[str, float]:
    """Best per-sample time (µs) of each case; cases = name -> (fn, calls per timing, samples per call).

    The cases are timed round-robin (one timing of each case per round, ``repeat`` rounds) and
    the minimum is kept, so every figure, and hence every ratio, sees the same machine conditions.
    """
    best = {name: float("inf") for name in cases}
    for fn, _, _ in cases.values():
        fn()  # warm up
    for _ in range(repeat):
        for name, (fn, number, per) in cases.items():
            t = timeit.timeit(fn, number=number) / number / per * 1e6
            best[name] = min(best[name], t)
    return best


def run(repeat: int, long_n: int) -> dict[str, Any]:
    """Measure everything; return the figures (µs per sample)."""
    import pinocchio as pin

    arm = load_arm()
    move = plan_paper_move(arm)
    model = pin.buildModelFromXML(generate_urdf(arm))
    model.gravity.linear[:] = (0.0, -arm.gravity, 0.0)
    data = model.createData()
    ff = FemFeedforward(arm)
    fm = ff.model
    k = 40
    q, qd, qdd = move.q[k].copy(), move.qd[k].copy(), move.qdd[k].copy()
    th, w, al = q.tolist(), qd.tolist(), qdd.tolist()
    long_traj = plan_joint_quintic(move.q[0], move.q[-1], 0.04 * (long_n - 1), 0.04, arm)
    n_move = move.n_samples

    def rnea_move() -> None:
        for i in range(n_move):
            pin.rnea(model, data, move.q[i], move.qd[i], move.qdd[i])

    cases: dict[str, tuple[Callable[[], Any], int, int]] = {
        "rnea": (lambda: pin.rnea(model, data, q, qd, qdd), 2000, 1),
        "rnea_loop_move": (rnea_move, 20, n_move),
        "node_sample": (lambda: ff.sample(th, w, al), 500, 1),
        "model_floats": (lambda: dynamics.inverse_dynamics_floats(th, w, al, fm), 500, 1),
        "api_single": (lambda: dynamics.inverse_dynamics(q, qd, qdd, fm), 500, 1),
        "batch_move": (lambda: ff.batch(move.q, move.qd, move.qdd), 30, n_move),
        "batch_long": (lambda: ff.batch(long_traj.q, long_traj.qd, long_traj.qdd), 1, long_traj.n_samples),
        "literal_39x39": (lambda: assembly.inverse_dynamics_literal(q, qd, qdd, arm), 5, 1),
    }
    res: dict[str, Any] = dict(measure(cases, repeat))
    # sanity: the timed code computes the right thing
    err = np.abs(dynamics.inverse_dynamics(q, qd, qdd, fm) - pin.rnea(model, data, q, qd, qdd)).max()
    res["check_max_abs_err_vs_rnea"] = float(err)
    res["long_n"] = long_traj.n_samples
    res["repeat"] = repeat
    res["python"] = platform.python_version()
    res["numpy"] = np.__version__
    res["pinocchio"] = pin.__version__
    return res


def report(res: dict[str, Any]) -> str:
    """Human-readable table with ratios to RNEA and the targets."""
    r = res["rnea"]
    rows = [
        ("Pinocchio RNEA, one sample", "rnea", None),
        ("Pinocchio RNEA, Python loop over the move", "rnea_loop_move", None),
        ("node per-sample: FemFeedforward.sample (τ, V, u)", "node_sample", PER_SAMPLE_TARGET_US),
        ("FE model alone, floats (inverse_dynamics_floats)", "model_floats", None),
        ("FE public API, one sample (validating)", "api_single", None),
        ("vectorised batch, paper move (81 samples)", "batch_move", BATCH_TARGET_US),
        (f"vectorised batch, {res['long_n']} samples", "batch_long", BATCH_TARGET_US),
        ("literal 39x39 assembly, one sample", "literal_39x39", None),
    ]
    out = [f"bench_fem: Python {res['python']}, numpy {res['numpy']}, pinocchio {res['pinocchio']}, "
           f"best of {res['repeat']} round-robin rounds", "",
           f"{'what':<52} {'µs/sample':>10} {'x RNEA':>8}  target"]
    for label, key, target in rows:
        val = res[key]
        tgt = "" if target is None else f"<= {target:g} µs: {'PASS' if val <= target else 'FAIL'}"
        out.append(f"{label:<52} {val:>10.2f} {val / r:>8.1f}  {tgt}")
    out.append("")
    out.append(f"check: max |τ_FE - τ_RNEA| at the timed state = {res['check_max_abs_err_vs_rnea']:.1e} N m")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    """Command-line entry."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--repeat", type=int, default=25, help="timing rounds (best is reported)")
    p.add_argument("--long", type=int, default=20000, help="samples of the long batch")
    p.add_argument("--json", action="store_true", help="print JSON instead of the table")
    p.add_argument("--strict", action="store_true", help="exit 1 if a target is missed")
    args = p.parse_args(argv)
    if args.repeat < 1 or args.long < 2:
        print("error: --repeat must be >= 1 and --long >= 2", file=sys.stderr)
        return 2
    res = run(args.repeat, args.long)
    print(json.dumps(res, indent=2) if args.json else report(res))
    missed = (res["node_sample"] > PER_SAMPLE_TARGET_US or res["batch_move"] > BATCH_TARGET_US
              or res["batch_long"] > BATCH_TARGET_US)
    return 1 if (args.strict and missed) else 0


if __name__ == "__main__":
    sys.exit(main())
