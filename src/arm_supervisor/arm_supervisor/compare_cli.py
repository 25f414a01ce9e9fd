"""``ros2 run arm_supervisor compare BAG``: the FEM-vs-DBM comparison report of a recorded run.

Usage::

    compare BAG [--out DIR] [--recompute] [--fem-params ARM.yaml] [--torque-constant printed|corrected]
                [--supply-voltage V] [--payload KG] [--models MODELS.yaml] [--no-figures]

Writes DIR (default ``<BAG>_report`` next to the bag): ``report.md``, ``metrics.json`` and the
figures (see :mod:`arm_supervisor.report`; ``--no-figures``: the first two only, faster). Without
``--recompute`` the predictions are the ones the FEM and DBM nodes published during the run; with it
both are recomputed offline from the bag's reference: the FEM with the arm file / K_m choice / V_s /
payload given (default: the shipped arm file), the DBM by inverting the models file given (default:
the model file matching the recorded plant, i.e. Table 2 for the ``table2`` plant and
``config/physics_models.yaml`` otherwise).

Both models' inputs are also computed along the measured path (the paper's method,
:func:`arm_supervisor.compare_predictions.measured_predictions`), with the DBM models the run
used: ``graph.json`` beside the bag names the models file and kind (``graph --models``,
``--dbm-model``); without it, the plant's default models file and linear models. ``--models`` /
``--dbm-model`` (with ``--recompute``) apply to both methods. ``summary.json`` beside the bag
gives the move's outcome: a missed goal is stated at the top of the report. A move window that is
not the whole planned move (the bag ends early, samples lost, no plan recorded) is a warning at
the top of the report, not an error: the metrics then cover the samples that were recorded.

Exit status: 0 on success, 2 for a usage or data error (unreadable or truncated bag, missing
topics, bad parameter or model file), with ``error: ...`` on stderr. No ROS process is needed.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from arm_description.interfaces import DBM_FEEDFORWARD, FEM_FEEDFORWARD, resolve
from arm_description.params import ParameterError, load_arm

from .compare import compare
from .compare_context import dbm_choice, default_models_file, physics_models_file
from .compare_metrics import CompareError
from .compare_predictions import (
    Predictions,
    measured_predictions,
    recompute_dbm,
    recompute_fem,
    recorded_predictions,
)
from .report import answer, write_report
from .runio import RunError, display_path, load_run

__all__ = ["build_parser", "default_models_file", "main", "physics_models_file", "run_compare"]


def build_parser() -> argparse.ArgumentParser:
    """Argument parser of ``compare``."""
    p = argparse.ArgumentParser(prog="compare", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("bag", help="recorded run (rosbag2 directory)")
    p.add_argument("--out", help="report folder (default: <BAG>_report next to the bag)")
    p.add_argument("--recompute", action="store_true",
                   help="recompute the FEM and DBM predictions offline from the bag's reference")
    p.add_argument("--fem-params", metavar="ARM.yaml", help="arm file for the FEM (default: the shipped one)")
    p.add_argument("--torque-constant", choices=("printed", "corrected"),
                   help="K_m choice for the FEM (default: the arm file's)")
    p.add_argument("--supply-voltage", type=float, metavar="V",
                   help="V_s for the FEM (default: the arm file's)")
    p.add_argument("--payload", type=float, metavar="KG",
                   help="payload mass for the FEM (default: the arm file's)")
    p.add_argument("--models", metavar="MODELS.yaml", help="DBM models file for --recompute "
                   "(default: Table 2 for the table2 plant, config/physics_models.yaml otherwise)")
    p.add_argument("--dbm-model", choices=("linear", "sdp"), default=None,
                   help="which part of the models file the DBM inversion uses (default: the run's, "
                   "from graph.json beside the bag, else linear)")
    p.add_argument("--no-figures", action="store_true",
                   help="write metrics.json and report.md only, no figures (most of the report's time)")
    return p


def run_compare(args: argparse.Namespace) -> tuple[Path, str]:
    """Do the work of ``compare``; returns (report.md path, answer paragraph)."""
    bag = Path(args.bag)
    arm = load_arm(args.fem_params) if args.fem_params else load_arm()
    if args.torque_constant:
        arm = arm.with_torque_constant(args.torque_constant)
    if args.supply_voltage is not None:
        arm = arm.with_supply_voltage(args.supply_voltage)
    if args.payload is not None:
        arm = arm.with_payload(args.payload)
    given = (args.fem_params, args.torque_constant, args.supply_voltage, args.payload, args.models,
             args.dbm_model)
    options = any(x is not None for x in given)
    if options and not args.recompute:
        raise CompareError("--fem-params/--torque-constant/--supply-voltage/--payload/--models/--dbm-model "
                           "only apply with --recompute")
    run = load_run(bag)
    models, kind, choice_note = dbm_choice(run, args.models, args.dbm_model)
    if args.recompute:
        fem_u, fem_tq, fem_details = recompute_fem(run, arm)
        dbm_u, dbm_details = recompute_dbm(run, models, kind)
        pred = Predictions(
            fem_u=fem_u, dbm_u=dbm_u, fem_torque=fem_tq,
            sources={"fem": f"recomputed offline (arm file {display_path(arm.source)}, K_m "
                            f"{arm.torque_constant}, V_s {arm.supply_voltage:g} V, payload "
                            f"{arm.payload_mass:g} kg)",
                     "dbm": f"recomputed offline (models file {display_path(models)}, {kind} models)"},
            details={"fem": fem_details, "dbm": dbm_details})
    else:
        pred = recorded_predictions(run)
        ns = str(run.metadata.get("_namespace", "/"))  # the recorded arm's namespace (runbag)
        missing = [resolve(t, ns) for t, ok in ((FEM_FEEDFORWARD, run.has("fem_u")),
                                                (DBM_FEEDFORWARD, run.has("dbm_u"))) if not ok]
        if missing:
            raise CompareError(f"{bag}: no messages on {' and '.join(missing)}; run with --recompute to "
                               "compute the predictions offline from the bag's reference")
    problem = ""
    try:
        measured = measured_predictions(run, arm, models, kind)
        measured.details["dbm_choice"] = choice_note
    except CompareError as exc:
        if args.models or args.dbm_model:
            raise  # asked for explicitly: the error is the user's to fix
        measured, problem = None, str(exc)  # the report says why at its top
    metrics = compare(run, arm, pred, measured, measured_problem=problem)
    out = Path(args.out) if args.out else bag.resolve().parent / f"{bag.resolve().name}_report"
    md = write_report(run, pred, metrics, arm, out, measured, figures=not args.no_figures)
    return md, answer(metrics)


def main(args: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status (0 ok, 2 usage/data error)."""
    argv = list(sys.argv[1:] if args is None else args)
    # Tolerate ROS arguments appended by ros2 run / launch.
    if "--ros-args" in argv:
        argv = argv[:argv.index("--ros-args")]
    parser = build_parser()
    ns = parser.parse_args(argv)
    try:
        md, text = run_compare(ns)
    except (RunError, CompareError, ParameterError, FileNotFoundError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130
    print(text)
    print(f"report: {md}")
    print(f"metrics: {md.parent / 'metrics.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
