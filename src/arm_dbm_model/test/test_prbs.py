"""PRBS generator: maximum-length binary sequences and multi-level inputs."""

from __future__ import annotations

import numpy as np
import pytest

from arm_dbm_model.prbs import lfsr_bits, prbs_binary, prbs_multilevel


@pytest.mark.parametrize("order", [5, 7, 9])
def test_lfsr_is_maximum_length(order: int) -> None:
    period = 2**order - 1
    bits = lfsr_bits(2 * period, order, seed=3)
    assert np.array_equal(bits[:period], bits[period:])
    assert bits[:period].sum() == 2 ** (order - 1)  # one more 1 than 0 per period
    for p in range(1, period):  # no shorter period
        if np.array_equal(bits[:period], np.roll(bits[:period], p)):
            pytest.fail(f"period {p} < {period}")


def test_binary_prbs_levels_clock_seed() -> None:
    u = prbs_binary(100, amplitude=40, clock=4, offset=10, seed=5)
    assert set(np.unique(u)) == {-30.0, 50.0}
    assert np.all(u.reshape(25, 4) == u.reshape(25, 4)[:, :1])
    assert np.array_equal(u, prbs_binary(100, 40, 4, 10, seed=5))
    assert not np.array_equal(u, prbs_binary(100, 40, 4, 10, seed=6))
    with pytest.raises(ValueError, match="within"):
        prbs_binary(10, amplitude=80, offset=30)


def test_multilevel() -> None:
    u = prbs_multilevel(3000, levels=(-60, -20, 20, 60), clock=2, seed=1)
    assert set(np.unique(u)) == {-60.0, -20.0, 20.0, 60.0}
    steps = u[::2]
    assert np.all(steps[1:] != steps[:-1])  # change=True: every clock period moves
    assert np.std(u**2) > 100  # u^2 varies: SDPs in u^2 become identifiable
    with pytest.raises(ValueError, match="levels"):
        prbs_multilevel(10, levels=(0, 120))
