"""Pseudo-random test inputs for identification experiments (section 5: PRBS on all joints).

* :func:`prbs_binary`: a maximum-length binary sequence from a Fibonacci LFSR (period 2^order - 1
  bits), each bit held for ``clock`` samples, mapped to ``offset +/- amplitude``. The ``seed``
  selects the non-zero initial register state, so equal seeds give equal sequences.
* :func:`prbs_multilevel`: each clock period takes one of the given ``levels`` at random
  (numpy Generator with ``seed``), never repeating the previous level when ``change=True``. A
  multi-level input is what SDP identification needs: with a binary PRBS u^2 is constant and an
  SDP in u^2 cannot be told apart from a constant parameter (docs/DESIGN.md section 5).

Inputs are clipped to the normalized range [-100, 100]; levels outside it are refused.

This module knows nothing of ROS.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

U_LIMIT = 100.0

#: Feedback taps (1-based register positions) of maximum-length LFSRs, by register order.
LFSR_TAPS: dict[int, tuple[int, ...]] = {
    3: (3, 2),
    4: (4, 3),
    5: (5, 3),
    6: (6, 5),
    7: (7, 6),
    8: (8, 6, 5, 4),
    9: (9, 5),
    10: (10, 7),
    11: (11, 9),
    12: (12, 11, 10, 4),
    13: (13, 12, 11, 8),
    14: (14, 13, 12, 2),
    15: (15, 14),
    16: (16, 15, 13, 4),
    17: (17, 14),
    18: (18, 11),
}


def _check(n_samples: int, clock: int) -> None:
    if int(n_samples) < 1:
        raise ValueError(f"n_samples: must be >= 1, got {n_samples}")
    if int(clock) < 1:
        raise ValueError(f"clock: samples per bit must be >= 1, got {clock}")


def lfsr_bits(n_bits: int, order: int = 9, seed: int = 1) -> NDArray[np.int8]:
    """``n_bits`` bits (0/1) of the maximum-length LFSR of ``order``; ``seed`` picks the start state."""
    if order not in LFSR_TAPS:
        raise ValueError(f"order: supported LFSR orders are {sorted(LFSR_TAPS)}, got {order}")
    period = (1 << order) - 1
    state = (int(seed) % period) + 1  # 1..period, never the all-zero state
    taps = LFSR_TAPS[order]
    out = np.empty(n_bits, dtype=np.int8)
    for i in range(n_bits):
        out[i] = state & 1
        fb = 0
        for t in taps:
            fb ^= (state >> (order - t)) & 1
        state = (state >> 1) | (fb << (order - 1))
    return out


def prbs_binary(
    n_samples: int,
    amplitude: float = 50.0,
    clock: int = 1,
    offset: float = 0.0,
    order: int = 9,
    seed: int = 1,
) -> NDArray[np.float64]:
    """Binary PRBS of ``n_samples``: ``offset +/- amplitude``, each bit held ``clock`` samples."""
    _check(n_samples, clock)
    if abs(offset) + abs(amplitude) > U_LIMIT:
        raise ValueError(
            f"offset +/- amplitude must stay within +/-{U_LIMIT:g}, got {offset} +/- {amplitude}"
        )
    n_bits = -(-int(n_samples) // int(clock))
    bits = lfsr_bits(n_bits, order, seed)
    u = offset + amplitude * (2.0 * bits.astype(np.float64) - 1.0)
    return np.repeat(u, int(clock))[: int(n_samples)]


def prbs_multilevel(
    n_samples: int,
    levels: Sequence[float] = (-75, -50, -25, 25, 50, 75),
    clock: int = 1,
    seed: int = 1,
    change: bool = True,
) -> NDArray[np.float64]:
    """Multi-level pseudo-random sequence over ``levels``, one level per clock period."""
    _check(n_samples, clock)
    lv = np.asarray(levels, dtype=np.float64)
    if lv.size < 2:
        raise ValueError(f"levels: need at least two levels, got {list(lv)}")
    if np.any(np.abs(lv) > U_LIMIT) or not np.all(np.isfinite(lv)):
        raise ValueError(f"levels: must be finite and within +/-{U_LIMIT:g}, got {list(lv)}")
    rng = np.random.default_rng(seed)
    n_bits = -(-int(n_samples) // int(clock))
    idx = np.empty(n_bits, dtype=np.int64)
    prev = -1
    for i in range(n_bits):
        if change and prev >= 0:
            j = int(rng.integers(lv.size - 1))
            j = j + 1 if j >= prev else j
        else:
            j = int(rng.integers(lv.size))
        idx[i] = j
        prev = j
    return np.repeat(lv[idx], int(clock))[: int(n_samples)]
