"""Structure search over ``[n, m, d]`` ranges with SRIV (section 5: choosing the triad {n, m, d}).

Every candidate is estimated by :func:`arm_dbm_model.sriv.sriv`; the ranked table lists R_T^2,
YIC, AIC and the parameter standard errors.

The default selection rule (DESIGN.md section 5): keep the candidates whose R_T^2 lies within
``rt2_tol`` (default 0.002) of the best R_T^2 and that are admissible (converged, finite YIC,
no pole outside radius ``max_pole`` = 1.001), then take the most negative YIC among them. YIC alone
rewards a poorer fit with very well-defined parameters (at 5 % noise it prefers [1 1 4] for the
slew over the true [2 1 1]); R_T^2 alone always favours the largest model. Fit first, then
parametric efficiency, picks the true order on Table-2 data. The ranking of the table follows
the same rule: candidates inside the tolerance first (by YIC), then the rest by R_T^2.

This module knows nothing of ROS.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .sriv import DataError, SrivResult, as_experiments, sriv, to_form

#: Default R_T^2 tolerance of the selection rule.
RT2_TOL = 0.002
#: Largest admissible pole magnitude (an estimated integrator lands a hair either side of 1).
MAX_POLE = 1.001


@dataclass(frozen=True)
class SearchResult:
    """Ranked candidates (best first) and the chosen one."""

    ranked: list[SrivResult]
    best: SrivResult
    rt2_tol: float
    failed: list[tuple[tuple[int, int, int], str]]

    def table(self, top: int | None = None) -> str:
        """Human-readable ranked table."""
        lines = [
            f"{'rank':>4}  {'[n m d]':<9} {'R_T^2':>8} {'YIC':>9} {'AIC':>9}  parameters (standard error)"
        ]
        for i, r in enumerate(self.ranked[: top or len(self.ranked)], 1):
            n, m, d = r.structure
            par = "  ".join(f"{v:.5g}({s:.2g})" for v, s in zip(r.model.theta, r.se))
            mark = " *" if r is self.best else ""
            lines.append(f"{i:>4}  [{n} {m} {d}]{'':<3} {r.rt2:8.4f} {r.yic:9.3f} {r.aic:9.3f}  {par}{mark}")
        for s, why in self.failed:
            lines.append(f"   -  [{s[0]} {s[1]} {s[2]}]    failed: {why}")
        return "\n".join(lines)


def candidates(
    n_range: Iterable[int] = range(1, 4),
    m_range: Iterable[int] = range(1, 4),
    d_range: Iterable[int] = range(1, 7),
) -> list[tuple[int, int, int]]:
    """All triads of the given ranges."""
    return [(n, m, d) for n in n_range for m in m_range for d in d_range]


def _admissible(r: SrivResult, max_pole: float) -> bool:
    p = r.model.poles()
    return bool(
        r.converged
        and math.isfinite(r.yic)
        and math.isfinite(r.rt2)
        and (p.size == 0 or np.max(np.abs(p)) <= max_pole)
    )


def structure_search(
    u: ArrayLike | Sequence[ArrayLike],
    y: ArrayLike | Sequence[ArrayLike],
    structures: Sequence[tuple[int, int, int]] | None = None,
    sample_time: float = 0.04,
    rt2_tol: float = RT2_TOL,
    max_pole: float = MAX_POLE,
    form: str = "deviation",
) -> SearchResult:
    """Estimate every structure and pick one by the documented rule (module docstring).

    ``form``: ``deviation`` (default: y - y0 per experiment) or ``absolute`` (see :func:`sriv.to_form`).
    """
    exps = as_experiments(u, y)
    to_form(exps, form)  # validates ``form`` before the loop
    cands = list(structures) if structures is not None else candidates()
    if not cands:
        raise ValueError("no candidate structures")
    results: list[SrivResult] = []
    failed: list[tuple[tuple[int, int, int], str]] = []
    first_data_error: DataError | None = None
    for s in cands:
        try:
            results.append(
                sriv([e.u for e in exps], [e.y for e in exps], s, sample_time=sample_time, form=form)
            )
        except DataError as exc:
            first_data_error = first_data_error or exc
            failed.append((tuple(s), str(exc)))  # type: ignore[arg-type]
        except (np.linalg.LinAlgError, ValueError) as exc:
            failed.append((tuple(s), str(exc)))  # type: ignore[arg-type]
    if not results:
        if first_data_error is not None:
            raise first_data_error
        raise ValueError("every candidate structure failed: " + "; ".join(f"{s}: {w}" for s, w in failed))
    ok = [r for r in results if _admissible(r, max_pole)]
    pool = ok or results
    best_rt2 = max(r.rt2 for r in pool)
    inside = [r for r in pool if r.rt2 >= best_rt2 - rt2_tol]
    inside.sort(key=lambda r: (r.yic, -r.rt2))
    rest = [r for r in results if not any(r is q for q in inside)]
    rest.sort(key=lambda r: (-_admissible(r, max_pole), -r.rt2))
    ranked = inside + rest
    return SearchResult(ranked, inside[0], rt2_tol, failed)
