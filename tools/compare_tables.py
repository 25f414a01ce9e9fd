"""Print the shipped runs' tables of docs/COMPARE.md from bags/<run>/report/metrics.json."""
import json
import sys
from pathlib import Path

J = ("slew", "shoulder", "elbow", "wrist")
CLOSER = {"fem": "FEM", "dbm": "DBM", "tie": "≈ (within 5 %)"}
HEAD = ("| joint | FEM RMSE | DBM RMSE | FEM max \\|e\\| | DBM max \\|e\\| | FEM R² | DBM R² | FEM r | DBM r "
        "| applied at ±100 | DBM at ±100 | closer |\n|---|" + "---:|" * 10 + "---|")


def f(v: float | None, p: int) -> str:
    return "—" if v is None else f"{v:.{p}f}"


for run in sys.argv[1:] or ("paper_move_physics", "paper_move_table2"):
    m = json.loads(Path(f"bags/{run}/report/metrics.json").read_text())
    mv = m["move"]
    ip, sat = mv["input_prediction"], mv["saturated_fraction"]
    print(f"#### {run} ({m['plant']['backend']})\n\n{HEAD}")
    for j in J:
        a, b = ip["fem"][j], ip["dbm"][j]
        print(f"| {j} | {f(a['rmse'], 2)} | {f(b['rmse'], 2)} | {f(a['max_abs_error'], 1)} | "
              f"{f(b['max_abs_error'], 1)} | {f(a['r2'], 2)} | {f(b['r2'], 2)} | {f(a['correlation'], 2)} | "
              f"{f(b['correlation'], 2)} | {100 * sat['applied'][j]:.0f} % | {100 * sat['dbm'][j]:.0f} % | "
              f"{CLOSER[mv['better_model'][j]]} |")
    tr, ee, end = mv["tracking"], mv["end_effector"], m["whole_run"]["end_effector"]
    rng = mv["u_range"]["applied"]
    print("\nTracking RMS over the move (deg): " + ", ".join(f"{j} {tr[j]['rms_deg']:.2f}" for j in J)
          + f"; end effector RMS {ee['rms_position_error_mm']:.1f} mm during the move, "
          f"{end['final_position_error_mm']:.1f} mm / {end['final_pitch_error_deg']:.2f}° "
          "at the end of the run. Applied input over the move (u): "
          + ", ".join(f"{j} {rng[j][0]:.1f} .. {rng[j][1]:.1f}" for j in J) + ".\n")
