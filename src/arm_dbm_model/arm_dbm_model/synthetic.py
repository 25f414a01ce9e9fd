"""Synthetic identification data with known truth: Table 2 models driven by PRBS, plus output noise.

Used by the tests and bench/bench_dbm.py. This module knows nothing of ROS.
"""

from __future__ import annotations

import numpy as np

from .models_io import load_models
from .prbs import prbs_binary
from .tf import TransferFunction

N = 2000
NOISE = 0.05


def table2() -> dict[str, TransferFunction]:
    """Return the linear Table 2 models."""
    ms = load_models()
    return {j: jm.linear for j, jm in ms.joints.items() if jm.linear is not None}


def simulate(
    model: TransferFunction, seed: int = 3, clock: int = 3, amplitude: float = 50.0, noise: float = NOISE
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(u, y noisy, x noise-free): binary PRBS, output noise ``noise`` x std of the output."""
    u = prbs_binary(N, amplitude, clock=clock, seed=seed)
    x = model.simulate(u)
    rng = np.random.default_rng(seed)
    y = x + noise * np.std(x) * rng.standard_normal(N)
    return u, y, x
