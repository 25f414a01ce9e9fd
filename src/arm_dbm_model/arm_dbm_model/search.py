"""Structure search over ``[n, m, d]`` ranges with SRIV (section 5: choosing the triad {n, m, d}).

Every candidate is estimated by :func:`arm_dbm_model.sriv.sriv`; the ranked table lists R_T^2,
YIC, AIC and the parameter standard errors.

The default selection rule (section 5's R_T^2 and YIC, made relative): among the admissible
candidates (finite YIC; the converged ones if any converged; no real pole outside radius
``max_pole`` = 1.001, no complex pole beyond 1 + :data:`arm_dbm_model.opinput.POLE_TOL`) keep those
whose response-error variance
sigma^2 is within a factor ``1 + kappa`` (default kappa = 0.02) of the smallest (sigma^2 / var(y)
= 1 - R_T^2; below :data:`EXACT_FLOOR` = 1e-9 of var(y) every fit counts as exact, for noise-free
data), then take the most negative YIC among them. YIC alone rewards a poorer fit with very
well-defined parameters (at 5 % noise it prefers [1 1 4] for the slew over the true [2 1 1]);
R_T^2 alone always favours the largest model. The tolerance is relative because the noise level
sets the scale: the earlier absolute rule (R_T^2 within 0.002 of the best) admitted, at 1 % output
noise where the true model's 1 - R_T^2 is 1e-4, models with ~20x its residual variance, and the
search then picked wrong structures for the slew, elbow and wrist (issue 13: elbow 2/20 and 0/20
right at 1 % / 5 % noise; with the relative rule all four Table 2 models are found, test_search.py).
The ranking of the table follows the same rule: candidates inside the tolerance first (by YIC),
then the rest by sigma^2.

Only admissible candidates are ever chosen. When none is admissible the search raises
:class:`NoAdmissibleError` (the CLI prints it naming the joint, exit 2) instead of returning the
"best" of the unstable ones: on the default simulated rig (seed 1) an earlier version chose a
shoulder [3 2 5] with complex poles of modulus 1.95, whose simulation then diverged. A candidate
whose estimation fails (singular system, a simulation that diverges: ``ModelError``) is skipped
and listed under the table as failed, with the reason. ``exo`` may be a function of the
candidate's delay d (the state-dependent input offset u_g(q) at lag d,
:func:`arm_dbm_model.opinput.gravity_regressors`), so that every candidate is fitted with the
regressors it is then used with (an earlier version searched with lag 1 and refitted the chosen
structure at its own lag, and the refit could diverge).

This module knows nothing of ROS.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .opinput import POLE_TOL
from .sriv import DataError, SrivResult, as_experiments, sriv, to_form

#: Default relative tolerance kappa of the selection rule (sigma^2 within (1 + kappa) of the best).
KAPPA = 0.02
#: Residual variances below this fraction of var(y) count as exact (noise-free data: rounding).
EXACT_FLOOR = 1e-9
#: Largest admissible pole magnitude (an estimated integrator lands a hair either side of 1).
MAX_POLE = 1.001


class NoAdmissibleError(ValueError):
    """No candidate structure is admissible (every one unstable, unconverged or failed)."""


@dataclass(frozen=True)
class SearchResult:
    """Ranked candidates (best first) and the chosen one."""

    ranked: list[SrivResult]
    best: SrivResult
    kappa: float
    failed: list[tuple[tuple[int, int, int], str]]

    def rule(self) -> str:
        """Return the selection rule in words, with kappa (printed under the table)."""
        return (f"rule: among admissible candidates (finite YIC, real poles within {MAX_POLE:g}, complex "
                f"ones within 1 + {POLE_TOL:g}; the converged ones if any converged) keep those with "
                f"residual variance sigma^2 <= (1 + kappa) x the smallest, kappa = {self.kappa:g}; "
                "then the most negative YIC")

    def table(self, top: int | None = None) -> str:
        """Human-readable ranked table."""
        lines = [
            f"{'rank':>4}  {'[n m d]':<9} {'R_T^2':>8} {'YIC':>9} {'AIC':>9}  parameters (standard error)"
        ]
        for i, r in enumerate(self.ranked[: top or len(self.ranked)], 1):
            n, m, d = r.structure
            par = "  ".join(f"{v:.5g}({s:.2g})" for v, s in zip(r.model.theta, r.se))
            why = inadmissible_reason(r)
            mark = " *" if r is self.best else (f"  (inadmissible: {why})" if why else "")
            if not r.converged:
                mark += "  (not converged)"
            lines.append(f"{i:>4}  [{n} {m} {d}]{'':<3} {r.rt2:8.4f} {r.yic:9.3f} {r.aic:9.3f}  {par}{mark}")
        for s, why in self.failed:
            lines.append(f"   -  [{s[0]} {s[1]} {s[2]}]    skipped, its estimation failed: {why}")
        lines.append(self.rule())
        return "\n".join(lines)


def candidates(
    n_range: Iterable[int] = range(1, 4),
    m_range: Iterable[int] = range(1, 4),
    d_range: Iterable[int] = range(1, 7),
) -> list[tuple[int, int, int]]:
    """All triads of the given ranges."""
    return [(n, m, d) for n in n_range for m in m_range for d in d_range]


def inadmissible_reason(r: SrivResult, max_pole: float = MAX_POLE) -> str:
    """Why ``r`` is not admissible ('' when it is): unconverged, non-finite statistics, unstable.

    Admissible: finite statistics, no real pole beyond ``max_pole`` and no growing
    oscillation (complex poles beyond 1 + :data:`arm_dbm_model.opinput.POLE_TOL`; no joint has
    one); a real pole just above 1 is an estimated integrator.
    """
    if not (math.isfinite(r.yic) and math.isfinite(r.rt2)):
        return "non-finite R_T^2 or YIC"
    p = r.model.poles()
    if p.size:
        cplx = np.abs(np.imag(p)) > 1e-12
        if np.any(cplx & (np.abs(p) > 1.0 + POLE_TOL)):
            return f"complex poles of modulus {float(np.max(np.abs(p[cplx]))):.4g} (beyond 1 + {POLE_TOL:g})"
        if np.max(np.abs(p)) > max_pole:
            return f"a pole of modulus {float(np.max(np.abs(p))):.6g} (beyond {max_pole:g})"
    return ""


def _admissible(r: SrivResult, max_pole: float) -> bool:
    """Tell whether :func:`inadmissible_reason` finds nothing."""
    return not inadmissible_reason(r, max_pole)


def structure_search(
    u: ArrayLike | Sequence[ArrayLike],
    y: ArrayLike | Sequence[ArrayLike],
    structures: Sequence[tuple[int, int, int]] | None = None,
    sample_time: float = 0.04,
    kappa: float = KAPPA,
    max_pole: float = MAX_POLE,
    form: str = "deviation",
    offset: bool | None = None,
    exo: Sequence[ArrayLike] | Callable[[int], Sequence[ArrayLike] | None] | None = None,
) -> SearchResult:
    """Estimate every structure and pick one by the documented rule (module docstring).

    ``form``: ``deviation`` (default: y - y0 per experiment) or ``absolute`` (see :func:`sriv.to_form`);
    ``offset``/``exo`` as in :func:`arm_dbm_model.sriv.sriv` (default: the offset in deviation form);
    ``exo`` may be a function of the candidate's delay d. Raises :class:`NoAdmissibleError` when no
    candidate is admissible.
    """
    if not (math.isfinite(kappa) and kappa >= 0):
        raise ValueError(f"kappa: must be finite and >= 0, got {kappa}")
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
                sriv([e.u for e in exps], [e.y for e in exps], s, sample_time=sample_time, form=form,
                     offset=offset, exo=exo(int(s[2])) if callable(exo) else exo)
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
    stable = [r for r in results if _admissible(r, max_pole)]
    # Converged ones first; SRIV's 1e-7 relative-change criterion is often missed on records of a
    # nonlinear plant (the iterations cycle at the 1e-6 level), so stable unconverged candidates
    # are the pool when no stable one converged (the table marks them).
    ok = [r for r in stable if r.converged] or stable
    if not ok:
        results.sort(key=lambda r: -r.rt2 if math.isfinite(r.rt2) else math.inf)
        why = "; ".join(f"{list(r.structure)}: {inadmissible_reason(r, max_pole)}" for r in results[:5])
        raise NoAdmissibleError(
            f"no admissible structure among {len(cands)} candidates ({len(failed)} failed; "
            f"best by R_T^2: {why})")
    pool = ok
    # sigma^2 relative to var(y) (= 1 - R_T^2: the same var(y) for every candidate up to the few
    # start samples), with a floor for noise-free data, where sigma^2 is rounding.
    best_s2 = min(1.0 - r.rt2 for r in pool)
    inside = [r for r in pool if 1.0 - r.rt2 <= (1.0 + kappa) * best_s2 + EXACT_FLOOR]
    inside.sort(key=lambda r: (r.yic, -r.rt2))
    rest = [r for r in results if not any(r is q for q in inside)]
    rest.sort(key=lambda r: (-_admissible(r, max_pole), -r.rt2))
    ranked = inside + rest
    return SearchResult(ranked, inside[0], kappa, failed)
