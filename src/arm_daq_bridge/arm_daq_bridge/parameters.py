"""The ``daq_bridge`` node's parameters: one table of names and defaults, read into :class:`Settings`.

Every knob of :class:`arm_daq_bridge.factory.Settings` is a parameter with the dataclass's default
(so the default is written once, there), except two computed from ``rate``: ``command_max_age``
(half a sample period: this sample's values only) and ``watchdog_samples`` (80 ms of samples, at
least 2: 2 at the paper's 25 Hz, 20 at 250 Hz). The node's own knobs are :data:`NODE_DEFAULTS`.
:data:`PARAMETERS` is what ``daq_bridge --help`` prints (test/test_help.py checks it against what
the node declares); :func:`read_settings` is what the node declares. Parameters with a safety
meaning are bounded where they are declared (:data:`arm_daq_bridge.factory.BOUNDS`). This module
never imports rclpy.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import fields
from typing import Any

from arm_description.bounds import check
from arm_description.cli_help import Computed

from .control import ControlConfig
from .factory import BOUNDS, Settings, control_config
from .one_bridge import DISCOVERY_WAIT

#: the default watchdog: this long without a sample's values (2 samples at 25 Hz), then neutral
WATCHDOG_S = 0.08
#: the node's own knobs (not the bridge's :class:`Settings`) and their defaults
NODE_DEFAULTS: dict[str, Any] = {
    "discovery_wait": DISCOVERY_WAIT,  # s listened for another bridge before starting
    "max_samples": 0,  # stop after this many samples (0: run until a signal)
    "status_every": 25,  # publish /arm/status every this many samples (and on each state change)
    "start_active": False,  # activate once the graph is there (a subscriber, the streams used)
    #: real time: the sample loop thread asks for SCHED_FIFO at this priority (0: no; like
    #: ros2_control's update thread), refused without the privilege (a warning, then normal)
    "realtime_priority": 50,
}
#: parameters that may change between runs (while inactive); every other one is fixed at start
RUN_PARAMETERS = ("control", "feedforward", "kp", "ki")
#: the Settings fields whose defaults are computed from ``rate``, as --help prints them
COMPUTED: dict[str, Computed] = {"command_max_age": Computed("0.5/rate"),
                                 "watchdog_samples": Computed("max(2, 0.08*rate)")}
#: the Settings fields that are parameters (``extra`` is not)
SETTINGS_FIELDS = tuple(f.name for f in fields(Settings) if f.name != "extra")


def _plain(value: Any) -> Any:
    """Return a default as a ROS parameter holds it (tuples as lists)."""
    return list(value) if isinstance(value, tuple) else value


#: every parameter of the node and its default, for ``daq_bridge --help``
PARAMETERS: dict[str, Any] = {
    **{name: COMPUTED.get(name, _plain(getattr(Settings(), name))) for name in SETTINGS_FIELDS},
    **NODE_DEFAULTS,
}


def computed_default(name: str, rate: float) -> Any:
    """Return the default of a parameter computed from ``rate`` (:data:`COMPUTED`)."""
    if name == "command_max_age":
        return 0.5 / rate
    if name == "watchdog_samples":
        return max(Settings().watchdog_samples, round(WATCHDOG_S * rate))
    raise KeyError(name)


def read_settings(declare: Callable[[str, Any], Any]) -> tuple[Settings, dict[str, Any]]:
    """Declare every parameter through ``declare(name, default) -> value``; (settings, node knobs).

    ``rate`` comes first (two defaults depend on it). Values are converted to the field's type
    (``kp``/``ki`` to floats); ``declare`` checks bounds and raises on a bad value.
    """
    d = Settings()
    rate = float(declare("rate", d.rate))
    values: dict[str, Any] = {"rate": rate}
    for name in SETTINGS_FIELDS:
        if name == "rate":
            continue
        default = computed_default(name, rate) if name in COMPUTED else getattr(d, name)
        value = declare(name, _plain(default))
        if isinstance(default, tuple):
            value = tuple(float(v) for v in value) if name in ("kp", "ki") else tuple(value)
        elif isinstance(default, bool):
            value = bool(value)
        elif isinstance(default, float):
            value = float(value)
        elif isinstance(default, int):
            value = int(value)
        elif isinstance(default, str):
            value = str(value)
        values[name] = value
    node = {name: type(default)(declare(name, default)) for name, default in NODE_DEFAULTS.items()}
    return Settings(**values), node


def run_settings(current: Settings, new: Mapping[str, Any]) -> tuple[Settings, ControlConfig]:
    """Check a change of :data:`RUN_PARAMETERS` (``ros2 param set``); (trial settings, controller config).

    Raises ValueError naming the parameters that are fixed at start, or the bad value (a bound of
    ``kp``/``ki``, an unknown ``control``/``feedforward``: BoundError, BackendConfigError).
    """
    fixed = [name for name in new if name not in RUN_PARAMETERS]
    if fixed:
        raise ValueError(f"{', '.join(fixed)}: fixed at start (restart the bridge); between runs only "
                         f"{', '.join(RUN_PARAMETERS)} may change")
    trial = Settings(control=str(new.get("control", current.control)),
                     feedforward=str(new.get("feedforward", current.feedforward)),
                     kp=tuple(float(v) for v in new.get("kp", current.kp)),
                     ki=tuple(float(v) for v in new.get("ki", current.ki)))
    for key in ("kp", "ki"):
        for v in getattr(trial, key):
            check(key, v, BOUNDS[key])
    return trial, control_config(trial)
