"""Test set-up of arm_supervisor: make the helpers next to the tests importable.

pytest runs with ``--import-mode=importlib``, which puts no test directory on ``sys.path``;
several tests import ``rostest_util`` (output and spin helpers for live-graph tests) and
``bag_samples`` (sample messages and bags) from this directory.
"""

from __future__ import annotations

import sys
from pathlib import Path

_HERE = str(Path(__file__).resolve().parent)
if _HERE not in sys.path:
    sys.path.insert(0, _HERE)
