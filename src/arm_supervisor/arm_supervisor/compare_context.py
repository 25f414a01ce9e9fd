"""What a comparison learns about a run beyond its bag: the DBM models to use, the files beside it.

``graph`` writes ``graph.json`` (what ran, the DBM models file and kind) and ``summary.json`` (the
move's outcome) beside the bag, the bridge of a physics-sim run ``rig.yaml``:
:func:`dbm_choice` picks the DBM models file and kind (given, the run's, or the plant's default),
:func:`move_outcome` reads the outcome, :func:`run_rig` the simulated rig. This module never
imports rclpy.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from .compare_metrics import CompareError
from .runio import Run, display_path

#: DBM model kind for a run that does not say which one its DBM node used (no graph.json beside
#: the bag): the node's default (``config/dbm_feedforward.yaml`` ``model: linear``), which every
#: bag recorded before ``graph --dbm-model`` existed used.
DEFAULT_DBM_KIND = "linear"


def physics_models_file() -> Path:
    """Return the shipped models identified from the physics sim (``config/physics_models.yaml``).

    Looked up in the installed share directory first (``share/arm_supervisor/config``), then in
    the source tree (``src/arm_supervisor/config``).
    """
    rel = Path("config") / "physics_models.yaml"
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix and (Path(prefix) / "share" / "arm_supervisor" / rel).is_file():
            return Path(prefix) / "share" / "arm_supervisor" / rel
    src = Path(__file__).resolve().parent.parent / rel
    if src.is_file():
        return src
    raise CompareError("the physics-sim models file config/physics_models.yaml of arm_supervisor was not "
                       "found; pass --models FILE (or run `identify --plant physics`)")


def default_models_file(run: Run) -> Path:
    """Return the models file matching the run's plant (Table 2 for ``table2``, else the physics models)."""
    plant = run.status.get("plant", "")
    if plant == "table2" or "table2" in run.status.get("backend", ""):
        from arm_dbm_model.models_io import default_models_path

        return Path(default_models_path())
    return physics_models_file()


def run_rig(run: Run, warnings: list[str]) -> dict[str, Any] | None:
    """Return the simulated rig the run's bridge ran (``rig.yaml`` beside the bag), None if none.

    The plant of a physics-sim run is a rig that differs from the nominal arm the FEM uses
    (arm_daq_bridge.rig); the report names it with its seed and deviations. An unreadable rig
    file is a warning, not a failure of the comparison.
    """
    from arm_daq_bridge.rig import RigError, load_run_rig

    try:
        data = load_run_rig(Path(run.path))
    except RigError as exc:
        warnings.append(f"the run's rig.yaml could not be read: {exc}")
        return None
    if data is None:
        return None
    keep = ("name", "seed", "spec", "spec_digest", "deviations")
    return {k: data[k] for k in keep if k in data}


def run_folder_file(run: Run, name: str) -> dict[str, Any]:
    """Return the JSON file ``name`` of the run folder (``<run>/bag`` -> ``<run>/name``), {} if absent.

    ``graph`` writes ``graph.json`` (what ran, the DBM models file and kind) and ``summary.json``
    (the move's outcome) beside the bag. A file that is not valid JSON raises :class:`CompareError`.
    """
    path = Path(run.path).parent / name
    if not path.is_file():
        return {}
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise CompareError(f"{path}: not readable as JSON ({exc})") from None
    return data if isinstance(data, dict) else {}


def dbm_choice(run: Run, models: str | Path | None = None, kind: str | None = None) -> tuple[Path, str, str]:
    """Return the DBM models file and kind to use for ``run``: (file, kind, where they come from).

    Each is, in order: given here (the CLI's ``--models`` / ``--dbm-model``); what the run's DBM node
    used (``graph.json`` beside the bag: ``dbm_models``, ``dbm_model``; a file that no longer exists
    is skipped with a note); the plant's default (:func:`default_models_file`,
    :data:`DEFAULT_DBM_KIND`).
    """
    info = run_folder_file(run, "graph.json")
    notes = []
    if models is not None:
        path, m_note = Path(models), "given"
    else:
        rec = info.get("dbm_models")
        if isinstance(rec, str) and rec and Path(rec).is_file():
            path, m_note = Path(rec), "the run's (graph.json)"
        else:
            path, m_note = default_models_file(run), "the plant's default"
            if isinstance(rec, str) and rec:
                notes.append(f"graph.json names {display_path(rec)}, which is not here")
    if kind is not None:
        k, k_note = kind, "given"
    elif info.get("dbm_model") in ("linear", "sdp"):
        k, k_note = str(info["dbm_model"]), "the run's (graph.json)"
    else:
        k, k_note = DEFAULT_DBM_KIND, "default (the run does not say)"
    note = f"models file {display_path(path)} ({m_note}), {k} models ({k_note})"
    if notes:
        note += "; " + "; ".join(notes)
    return path, k, note


def move_outcome(summary: dict[str, Any]) -> dict[str, Any]:
    """Return the move's outcome from its summary (``summary.json``): completed, goal reached, how far.

    ``goal_missed`` is True when the move completed outside its goal tolerance (the supervisor's
    exit status 3), ``failed`` when it did not complete (exit 1). {} for an empty summary.
    """
    if not summary:
        return {}
    keys = ("completed", "failure", "within_tolerance", "goal_position_error_mm", "goal_pitch_error_deg",
            "goal_tolerance_mm", "goal_tolerance_deg", "final_joint_error_deg")
    out = {k: summary[k] for k in keys if k in summary}
    out["failed"] = summary.get("completed") is False
    out["goal_missed"] = summary.get("completed") is True and summary.get("within_tolerance") is False
    return out
