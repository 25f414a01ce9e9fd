"""Feedforward planner (node logic) and the offline feedforward_sequence."""

from __future__ import annotations

import numpy as np
import pytest

from arm_dbm_model.feedforward import FeedforwardPlanner, feedforward_sequence
from arm_dbm_model.inversion import simulate_inputs
from arm_dbm_model.models_io import load_models

JOINTS = ["slew", "shoulder", "elbow", "wrist"]
N = 81
S = np.linspace(0, 1, N)
Q0 = np.radians([0.0, -5.8, -62.5, -19.2])
Q1 = np.radians([-90.0, 76.7, -32.9, -47.7])
Q = Q0 + np.outer(10 * S**3 - 15 * S**4 + 6 * S**5, Q1 - Q0)
T = 0.04 * np.arange(N)


def test_plan_table_tracks_after_delay() -> None:
    ms = load_models()
    pl = FeedforwardPlanner(ms)
    tab = pl.set_plan(JOINTS, T, Q)
    assert set(tab.methods.values()) == {"exact"}
    for c, j in enumerate(JOINTS):
        mdl = ms.model(j)
        d = mdl.structure[2]
        y = simulate_inputs(mdl, tab.u[:, c], tab.positions_deg[0, c])
        target = np.r_[tab.positions_deg[:, c], np.full(tab.u.shape[0] - N, tab.positions_deg[-1, c])]
        assert np.max(np.abs(y[d + 1 :] - target[d + 1 :])) < 1e-9
        assert tab.u[0, c] == 0.0  # deviation form: at rest at the start, no holding input


def test_lookup_rules() -> None:
    pl = FeedforwardPlanner(load_models())
    u, why = pl.lookup(JOINTS, 0.0, Q[0], [0.0] * 4)
    assert u is not None and why == ""  # no plan, stationary: the holding input
    u, why = pl.lookup(JOINTS, 0.4, Q[10], [0.1] * 4)
    assert u is None and "no planned trajectory" in why
    pl.set_plan(JOINTS, T, Q)
    for k in (0, 0, 1, 2):
        u, why = pl.lookup(JOINTS, T[k], Q[k])
        assert u is not None, why
    u, why = pl.lookup(JOINTS, 0.05, Q[1])
    assert u is None and "not a sample" in why
    u, why = pl.lookup(JOINTS, T[5], Q[40])
    assert u is None and "does not match the plan" in why
    u, why = pl.lookup(JOINTS, T[5], [np.nan] * 4)
    assert u is None and "NaN" in why
    u, why = pl.lookup(["slew"], T[5], Q[5][:1])
    assert u is None and "lacks joints" in why
    # the goal hold walks through the tail to the holding input (0 for the integrating slew)
    last = None
    for _ in range(40):
        last, _why = pl.lookup(JOINTS, T[-1], Q[-1])
    assert last is not None and last[0] == pytest.approx(0.0, abs=1e-9)


def test_feedforward_sequence_matches_the_node_logic() -> None:
    hold = 10
    ref = np.degrees(np.vstack([np.repeat(Q[:1], hold, axis=0), Q, np.repeat(Q[-1:], 25, axis=0)]))
    u, info = feedforward_sequence(ref, dt=0.04)
    assert info["move_start_index"] == hold + 1
    pl = FeedforwardPlanner(load_models())
    pl.set_plan(JOINTS, T, Q)
    seq = [0] * hold + list(range(N)) + [N - 1] * 25
    node_u = np.array([pl.lookup(JOINTS, T[k], Q[k])[0] for k in seq])
    assert np.allclose(u, node_u, atol=1e-9)
    ua, _ = feedforward_sequence(ref, dt=0.04, anticipate=True)
    assert not np.allclose(ua[hold - 4 : hold], u[hold - 4 : hold])  # sees the move coming
