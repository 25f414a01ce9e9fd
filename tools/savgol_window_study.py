"""Why the measured-path smoother is Savitzky-Golay 11 samples, order 3 (docs/COMPARE.md).

Usage (from the repository root, after `make build` and sourcing the workspace)::

    .venv/bin/python tools/savgol_window_study.py [BAG MODELS KIND]

1. Known truth: the paper's move (held 10 samples before, 50 after) read through the simulated pots
   (arm_daq_bridge PotModel: noise 0.7 mV and 12-bit quantisation, i.e. ~0.05 deg and 0.085 deg
   steps), 20 seeds. The FEM input on the smoothed path (at t_k + dt/2) against the FEM input on the
   exact path: mean RMSE over the move per joint, for each window and order.
2. With a recorded run (BAG, a DBM MODELS file and KIND linear|sdp): the DBM inverse along the
   measured path against the applied input, per window (order 3) and unsmoothed.
"""

from __future__ import annotations

import sys

import numpy as np

from arm_daq_bridge.simcommon import POT_SUPPLY, PotModel
from arm_dbm_model.feedforward import feedforward_sequence
from arm_description.interfaces import JOINT_NAMES
from arm_description.params import load_arm
from arm_description.trajectory import plan_paper_move
from arm_fem_model.feedforward import FemFeedforward
from arm_supervisor.compare_predictions import half_sample, smooth_path

CASES = [(5, 2), (7, 2), (7, 3), (9, 2), (9, 3), (11, 2), (11, 3), (11, 4), (13, 3), (15, 3), (21, 3)]


def known_truth() -> None:
    arm = load_arm()
    plan = plan_paper_move(arm)
    ff = FemFeedforward(arm)

    def pad(a: np.ndarray, zero: bool) -> np.ndarray:
        return np.vstack([np.repeat(a[:1] * (0 if zero else 1), 10, 0), a,
                          np.repeat(a[-1:] * (0 if zero else 1), 50, 0)])

    q, qd, qdd = pad(plan.q, False), pad(plan.qd, True), pad(plan.qdd, True)
    truth = ff.batch(half_sample(q), half_sample(qd), half_sample(qdd)).u
    pot = PotModel()
    res: dict[tuple[int, int], list[np.ndarray]] = {}
    for seed in range(20):
        rng = np.random.default_rng(seed)
        qm = (np.array([pot.volts(row, rng) for row in q]) - POT_SUPPLY / 2) / pot.volts_per_rad
        for w, p in CASES:
            s, sd, sdd, _ = smooth_path(qm, arm.sample_time, w, p)
            u = ff.batch(half_sample(s), half_sample(sd), half_sample(sdd)).u
            e = (u - truth)[10:91]
            res.setdefault((w, p), []).append(np.sqrt(np.mean(e**2, axis=0)))
    print("FEM on the smoothed pot readings vs the exact path, paper's move, 20 seeds (RMSE, u):")
    print("| window | order | " + " | ".join(JOINT_NAMES) + " |\n|---:|---:|" + "---:|" * 4)
    for (w, p), v in res.items():
        print(f"| {w} | {p} | " + " | ".join(f"{x:.2f}" for x in np.mean(v, axis=0)) + " |")


def recorded(bag: str, models: str, kind: str) -> None:
    from arm_supervisor.runio import load_run

    run = load_run(bag)
    win = run.move_window()
    dt = float(np.median(np.diff(run.stamp_ns))) * 1e-9

    def rmse(u: np.ndarray) -> str:
        e = (u - run.applied_u)[win]
        return " | ".join(f"{np.sqrt(np.nanmean(e[:, j] ** 2)):.2f}" for j in range(4))

    print(f"\nDBM ({kind}) along the measured path of {bag} vs the applied input (RMSE over the move, u):")
    print("| window | " + " | ".join(JOINT_NAMES) + " |\n|---|" + "---:|" * 4)
    raw, _ = feedforward_sequence(np.degrees(run.measured_q), models, dt=dt, model=kind, joints=JOINT_NAMES,
                                  anticipate=True)
    print(f"| unsmoothed | {rmse(raw)} |")
    for w in (5, 7, 9, 11, 13, 15, 21):
        s, _, _, _ = smooth_path(run.measured_q, dt, w, 3)
        u, _ = feedforward_sequence(np.degrees(s), models, dt=dt, model=kind, joints=JOINT_NAMES,
                                    anticipate=True)
        print(f"| {w} | {rmse(u)} |")


if __name__ == "__main__":
    known_truth()
    if len(sys.argv) == 4:
        recorded(*sys.argv[1:])
