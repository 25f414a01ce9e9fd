"""Parameter defaults in one place: a node's config YAML repeats a code default only with its value.

Each node declares its parameters from one table (``PARAMETERS`` of its module, the bridge's in
``arm_daq_bridge.parameters``), which ``--help`` prints (test/test_help.py). The graph's config
files (``config/<node>.yaml``) may set a parameter on purpose (listed below with why); every other
key they hold repeats the code default and must equal it, so the two cannot drift apart. The
move's file is checked in test_graph.py (test_move_config_matches_the_node_defaults).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
import yaml

CONFIG = Path(__file__).resolve().parents[1] / "config"

#: keys the graph sets on purpose to something other than the node's default, and why
DELIBERATE: dict[str, dict[str, str]] = {
    "daq_bridge": {"timing": "the graph runs the simulated arm in lockstep",
                   "control": "the graph's moves run the bridge's joint servo"},
}


def _defaults(node: str) -> dict[str, Any]:
    if node == "daq_bridge":
        from arm_daq_bridge.parameters import PARAMETERS
    elif node == "dbm_feedforward":
        from arm_dbm_model.node import PARAMETERS
    elif node == "fem_feedforward":
        from arm_fem_model.node import help_parameters

        PARAMETERS = help_parameters()
    elif node == "recorder":
        from arm_supervisor.recorder_node import PARAMETERS
    elif node == "description_publisher":
        from arm_description.description_node import PARAMETERS
    elif node == "foxglove_bridge":
        from arm_supervisor.foxglove_node import PARAMETERS
    else:
        raise KeyError(node)
    return dict(PARAMETERS)


NODES = ("daq_bridge", "dbm_feedforward", "fem_feedforward", "recorder", "description_publisher",
         "foxglove_bridge")


def _config(node: str) -> dict[str, Any]:
    data = yaml.safe_load((CONFIG / f"{node}.yaml").read_text(encoding="utf-8"))
    return dict(data[node]["ros__parameters"])


def _problems(node: str, config: dict[str, Any]) -> list[str]:
    """List what is wrong with a config section: unknown keys, repeated defaults with another value."""
    defaults = _defaults(node)
    deliberate = DELIBERATE.get(node, {})
    out = []
    for key, value in config.items():
        if key not in defaults:
            out.append(f"{node}.yaml: {key!r} is not a parameter of {node}")
            continue
        default = defaults[key]
        same = (list(value) == list(default) if isinstance(default, (list, tuple))
                and isinstance(value, (list, tuple)) else value == default)
        if key in deliberate and same:
            out.append(f"{node}.yaml: {key} = {value!r} is listed as deliberate but equals the default")
        elif key not in deliberate and not same:
            out.append(f"{node}.yaml: {key} = {value!r}, code default {default!r}")
    return out


@pytest.mark.parametrize("node", NODES)
def test_config_repeats_code_defaults_only_with_their_values(node: str) -> None:
    assert _problems(node, _config(node)) == []


def test_a_config_value_that_differs_from_the_default_is_reported() -> None:
    """Negative control: the check can fail (a changed repeat, an unknown key, a stale deliberate one)."""
    cfg = _config("daq_bridge")
    assert _problems("daq_bridge", {**cfg, "rate": 50.0}) == [
        "daq_bridge.yaml: rate = 50.0, code default 25.0"]
    assert _problems("daq_bridge", {**cfg, "kp": [1.0, 2.0, 3.0, 4.0]})
    assert _problems("daq_bridge", {**cfg, "timing": "realtime"})
    assert _problems("recorder", {"no_such": 1}) == [
        "recorder.yaml: 'no_such' is not a parameter of recorder"]
