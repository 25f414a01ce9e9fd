"""The figures of docs/FEM.md come from arm_fem_model.report; check they are what the docs claim."""

from __future__ import annotations

import numpy as np

from arm_fem_model import report


def test_errata_effects_and_tables(arm, paper_move) -> None:  # type: ignore[no-untyped-def]
    traj = paper_move
    eff = report.errata_effects(arm, traj)
    assert eff["corrected"].max() < 1e-12
    for name in ("eq6_N", "C_printed", "C_no_factor", "with_H", "no_split", "no_split_IA"):
        assert eff[name].max() > 1e-3, name
    assert 0.2 < eff["no_split"].max() < 1.0  # docs/DESIGN.md §4: "~0.4 N m"
    assert eff["C_sxy"][0] < 1e-12 < eff["C_sxy"].max()  # the typo only matters off the slew axis
    text = report.markdown(arm)
    assert "K_m printed" in text and "K_m corrected" in text and "| shoulder |" in text
    assert np.isfinite(report._static_share(arm, traj))
