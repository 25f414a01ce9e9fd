"""The data types of :func:`arm_dbm_model.identification.identify` and the checks of its inputs.

:class:`Series` (the input: per joint u and y, the sample time, the samples to skip),
:class:`IdentifyOptions` (structure search ranges, the selection rule's kappa, the coordinates,
deviation/absolute form, offset, u_g(q) and integrator joints, SDP, the eq. 19 check; the options of
``dbm_identify``), :class:`JointFit` (one joint's fit and statistics) and :class:`Identification`
(the models file's :class:`~arm_dbm_model.models_io.ModelSet`, the fits, the sanity flags and the
text). :func:`check_inputs`, :func:`check_joints` and :func:`check_series` raise
:class:`IdentificationError` with a message naming the option or joint.

This module knows nothing of ROS.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from arm_description.interfaces import JOINT_NAMES

from .models_io import COORDINATES, DEFAULT_COORDINATES, JointModels, ModelSet
from .opinput import OperatingInput
from .sdp_estimation import SDPResult
from .search import KAPPA, SearchResult
from .sriv import FORMS, SrivResult

FloatArray = np.ndarray[Any, np.dtype[np.float64]]
#: How a caller spells an option in error messages (field name -> e.g. ``--max-n``).
Namer = Callable[[str], str]

MIN_SAMPLES = 50
#: Largest n and m (``structure``, ``max_n``, ``max_m``) and delay (samples) accepted: the
#: paper's models have n <= 2, m = 1, d <= 4 and its search goes to [3, 3, 6].
MAX_ORDER = 10
MAX_DELAY = 50
#: ``provenance.tool`` of the models files written from an :class:`Identification`.
TOOL = "dbm_identify (arm_dbm_model)"


class IdentificationError(ValueError):
    """Bad options or data: the message names the option, joint or sample."""


@dataclass(frozen=True)
class Series:
    """The identification data.

    ``joints``: per joint ``(u, y)``, u the applied normalized input of sample k and y the measured
    angle in degrees (DH joint angle; ``coordinates='motor'`` converts), equal lengths. ``skip``:
    leave out the first samples (the transient from the release pose into the excitation band).
    ``source``: the models file's ``provenance.source``.
    """

    joints: Mapping[str, tuple[ArrayLike, ArrayLike]]
    sample_time: float = 0.04
    skip: int = 0
    source: str = ""


@dataclass(frozen=True)
class IdentifyOptions:
    """How to identify (the options of ``dbm_identify``, same defaults).

    ``structure``: a fixed ``(n, m, d)`` instead of the search over n in 1..max_n, m in 1..max_m,
    d in min_delay..max_delay (selection: residual variance within (1 + kappa) of the best, then
    the most negative YIC). ``form``: ``deviation`` (y - y0, with the ``offset`` nuisance
    parameter giving u0) or ``absolute``. ``gravity``: joints with u_g(q); ``integrator``: joints
    with a pole fixed at z = 1. ``sdp``: also Table 2's SDP layout. ``speed_check``: the eq. 19
    step-speed check with the motor constants of ``arm_file`` (default: shipped). ``top``: rows
    of the ranked table in the text.
    """

    structure: tuple[int, int, int] | None = None
    max_n: int = 3
    max_m: int = 3
    min_delay: int = 1
    max_delay: int = 6
    kappa: float = KAPPA
    coordinates: str = DEFAULT_COORDINATES
    form: str = "deviation"
    offset: bool = True
    gravity: tuple[str, ...] = ()
    integrator: tuple[str, ...] = ()
    sdp: bool = False
    speed_check: bool = True
    arm_file: str = ""
    top: int = 10

    @property
    def use_offset(self) -> bool:
        """Tell whether the offset is estimated (deviation form only)."""
        return self.form == "deviation" and self.offset


@dataclass
class JointFit:
    """One joint's identification: the data fitted, the estimate, its statistics and checks.

    ``u``/``y``: the samples fitted (after ``skip``, y in the model's coordinates); ``y0``: the
    operating point subtracted (0 in absolute form); ``result``: the linear SRIV estimate (R_T^2,
    YIC, AIC, standard errors); ``search``: the ranked structures (None for a fixed structure);
    ``models``: what the models file holds for the joint (``linear_stats``: rt2, yic, u0, checks,
    flags); ``flags``: the sanity checks that failed; ``simulated``/``label``: the model output
    (deviation) the figure draws, the SDP model's when fitted.
    """

    joint: str
    u: FloatArray
    y: FloatArray
    y0: float
    result: SrivResult
    search: SearchResult | None
    models: JointModels
    operating: OperatingInput | None
    flags: list[str]
    checks: dict[str, float]
    gravity_angles: list[str]
    integrator: bool
    simulated: FloatArray
    label: str
    sdp: SDPResult | None = None
    sdp_warnings: list[str] = field(default_factory=list)

    @property
    def rt2(self) -> float:
        """Return R_T^2 of the linear model on the angle record (the models file's ``rt2``)."""
        return float(self.models.linear_stats["rt2"])

    @property
    def yic(self) -> float:
        """Return the YIC of the linear estimate."""
        return float(self.result.yic)


@dataclass
class Identification:
    """The result of :func:`arm_dbm_model.identification.identify`."""

    models: ModelSet
    joints: dict[str, JointFit]
    lines: list[str]
    sample_time: float

    @property
    def text(self) -> str:
        """Return the text rendering (what ``dbm_identify`` prints): ranked tables, chosen models, checks."""
        return "\n".join(self.lines)

    @property
    def flags(self) -> list[str]:
        """Return every joint's failed sanity checks (also in the models file's ``flags``)."""
        return [f for fit in self.joints.values() for f in fit.flags]

    @property
    def unstable(self) -> list[str]:
        """Return the flags that report a pole outside the unit circle."""
        return [f for f in self.flags if "unstable" in f]

    @property
    def warnings(self) -> list[str]:
        """Return the sanity flags and the SDP fit's warnings."""
        return self.flags + [w for fit in self.joints.values() for w in fit.sdp_warnings]


def check_inputs(opts: IdentifyOptions, sample_time: float, skip: int, name: Namer = str) -> None:
    """Bounds of the numeric options and the combinations that cannot work (before any data)."""
    if not (math.isfinite(sample_time) and sample_time > 0):
        raise IdentificationError(f"{name('sample_time')}: must be > 0, got {sample_time}")
    if opts.structure is not None:
        n, m, d = opts.structure
        if not (0 <= n <= MAX_ORDER and 1 <= m <= MAX_ORDER and 0 <= d <= MAX_DELAY):
            raise IdentificationError(
                f"{name('structure')} {n} {m} {d}: need 0 <= n <= {MAX_ORDER}, 1 <= m <= {MAX_ORDER}, "
                f"0 <= d <= {MAX_DELAY} (the paper's models are [2 1 1] .. [1 1 4])"
            )
    for key, v, lo, hi in (("max_n", opts.max_n, 1, MAX_ORDER), ("max_m", opts.max_m, 1, MAX_ORDER),
                           ("max_delay", opts.max_delay, 0, MAX_DELAY), ("top", opts.top, 1, 10_000)):
        if not lo <= v <= hi:
            raise IdentificationError(f"{name(key)} {v}: must lie in {lo}..{hi}")
    if not 0 <= opts.min_delay <= opts.max_delay:
        raise IdentificationError(
            f"{name('min_delay')} {opts.min_delay}: must lie in 0..{name('max_delay')} ({opts.max_delay})")
    if not (math.isfinite(opts.kappa) and 0 <= opts.kappa <= 10):
        raise IdentificationError(f"{name('kappa')} {opts.kappa}: must lie in 0..10")
    if skip < 0:
        raise IdentificationError(f"{name('skip')}: must be >= 0, got {skip}")
    if opts.form not in FORMS:
        raise IdentificationError(f"{name('form')}: expected one of {list(FORMS)}, got {opts.form!r}")
    if opts.coordinates not in COORDINATES:
        raise IdentificationError(
            f"{name('coordinates')}: expected one of {list(COORDINATES)}, got {opts.coordinates!r}")
    if opts.gravity and opts.form == "absolute":
        raise IdentificationError(f"{name('gravity')} needs the deviation form (not {name('absolute')})")
    if opts.gravity and not opts.offset:
        raise IdentificationError(
            f"{name('gravity')} needs the offset (not {name('no_offset')}): u_g comes with a constant u0")
    if opts.integrator and opts.form == "absolute":
        raise IdentificationError(f"{name('integrator')} needs the deviation form (not {name('absolute')})")


def check_joints(names: Sequence[str], where: str) -> None:
    """Refuse joint names that are not the arm's, listing the valid ones."""
    if not names:
        raise IdentificationError(f"{where}: no joint names given (valid names: {', '.join(JOINT_NAMES)})")
    bad = [j for j in names if j not in JOINT_NAMES]
    if bad:
        raise IdentificationError(
            f"{where}: {', '.join(repr(j) for j in bad)} not a joint of the arm "
            f"(valid names: {', '.join(JOINT_NAMES)})"
        )


def check_series(joint: str, u: FloatArray, y: FloatArray) -> None:
    """Precise errors for unusable series."""
    if u.size != y.size:
        raise IdentificationError(f"joint {joint!r}: u has {u.size} samples but y has {y.size}")
    if u.size < MIN_SAMPLES:
        raise IdentificationError(
            f"joint {joint!r}: too short: {u.size} samples (need at least {MIN_SAMPLES})")
    for label, arr in (("u", u), ("y", y)):
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            raise IdentificationError(
                f"joint {joint!r}: {label} is NaN or infinite at sample {int(bad[0])} "
                f"({bad.size} bad samples)")
    if np.ptp(u) == 0:
        raise IdentificationError(
            f"joint {joint!r}: constant input (u = {u[0]:g} in every sample): nothing to identify"
        )
    if np.ptp(y) == 0:
        raise IdentificationError(f"joint {joint!r}: constant output (y = {y[0]:g} deg in every sample)")
