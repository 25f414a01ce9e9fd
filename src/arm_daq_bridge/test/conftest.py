"""Test set-up of arm_daq_bridge: make ``fake_devices`` (next to the tests) importable.

pytest runs with ``--import-mode=importlib``, which puts no test directory on ``sys.path``;
test_hardware.py imports the fake UE9 server and the fake NI-DAQmx library from fake_devices.py.
"""

from __future__ import annotations

import sys
from pathlib import Path

_HERE = str(Path(__file__).resolve().parent)
if _HERE not in sys.path:
    sys.path.insert(0, _HERE)
