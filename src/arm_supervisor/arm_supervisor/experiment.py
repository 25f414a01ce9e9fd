"""The identification experiment of section 5: a multi-level PRBS on all four joints at once.

Section 5 of Sayed et al. (2018) applies a PRBS to all joints simultaneously and identifies the
transfer functions of Table 2 (and their SDP versions, eq. 16-17) from the recorded angles. Three
things the paper leaves open are needed on a real arm, and are decided here:

1. **Multi-level.** A binary PRBS makes u^2 constant, so an SDP in u (Table 2's slew, elbow and
   wrist models) cannot be identified (docs/DESIGN.md section 5). Each joint gets its own
   :func:`arm_dbm_model.prbs.prbs_multilevel` sequence (own seed, so the joints' inputs are
   uncorrelated), levels of both signs and several magnitudes, held for ``clock`` samples.

2. **Balanced.** An open-loop PRBS on an integrating joint (the slew, and every joint of the
   physics plant) random-walks away. Each block of ``balance_block`` clock periods ends with the
   mirror image of its first half (same magnitudes, opposite signs, shuffled), so every block sums
   to zero and the drift stays bounded while the input stays pseudo-random and multi-level.

3. **Keeping every joint inside its soft limits: a position-aware guard.** The input of joint j at
   sample k is

       u_k = clip(o_j + b_k + p_k, -100, 100)

   with p_k the balanced PRBS value, o_j a constant open-loop offset (``offset``: ``identify`` sets
   the gravity-holding input of the FE model at the band centre, so that the shoulder does not just
   fall on the real arm and on the physics plant) and b_k an optional slow outer loop (PI on the
   distance from the band centre, ``kp``/``ki``, off by default: it makes the experiment closed-loop
   and then the structure search finds non-causal δ = 0 fits). With the predicted angle
   θ̂ = θ_k + θ̇_k·T_look (θ̇ from the last two measured angles, T_look = ``lookahead`` seconds,
   which covers the input delay and the stopping distance) outside the band [lo_j, hi_j], the
   input is forced back towards the band: θ̂ > hi: u_k = min(u_k, -|p_k|); θ̂ < lo:
   u_k = max(u_k, +|p_k|). The band is c_j ± ``band_deg`` intersected with the soft limits shrunk
   by ``margin_deg``.

4. **The transient from the release pose is not identification data.** The arm starts at its
   release pose, usually outside the bands (the paper's start pose has the shoulder at -5.8 deg,
   below the shoulder's band), and the guard drives it into the band first: closed-loop, and for
   a joint with gravity a large excursion of the holding input. :meth:`PrbsExperiment.fit_start`
   is the first sample from which every joint has been inside its band (plus ``settle``
   samples); ``identify`` fits from there (``dbm_identify --skip``). The gravity offset o_j stays
   (a real arm needs it not to fall); the fit estimates the input operating point (u0 and, for the
   joints with gravity, u_g(q): arm_dbm_model.opinput), so u is in deviation form too.

5. **The holding input is the arm's, not the drawing's: a trim phase.** The FE model's holding
   input o_j is the drawn arm's; a real arm (and the default simulated rig: heavier links, a real
   payload, gearbox friction) needs more or less. With o_j off by a few u the balanced PRBS, which
   sums to zero about o_j, drifts the joint to a band edge and keeps it there: on the default rig
   (seed 1) the shoulder never got above 31 deg of its 0..70 deg band and the guard was on 19 % of
   the time, so cos/sin of its angle (the u_g(q) regressors) were collinear with the angle itself
   and every gravity-aware fit diverged. With ``trim_samples`` = T > 0 the first T samples hold
   every joint at its band centre with a PI (``trim_kp`` u/deg, ``trim_ki`` u/(deg s), no PRBS);
   at sample T each joint's offset becomes o_j + the PI's integral term (the input that held it
   there), the PI is switched off, and the open-loop PRBS starts. The trim is closed-loop, so it
   is never identification data: :meth:`PrbsExperiment.fit_start` is at least T.

The guard makes the experiment closed-loop near the band edges only; the fraction of guarded
samples is reported per joint (``guard_fraction``). Measured on the simulated plants (2000 samples,
3 seeds): 0-10 % on most joints, about 20 % on the table2 shoulder (Table 2's shoulder model decays
towards 0 deg, the lower band edge) and 30 % on the table2 elbow (its SDP gain depends on the sign
of u, so it drifts one way). Even so the structure search on the table2 plant recovers Table 2's
structures ([2 1 1] slew, [1 1 4]/[2 2 4] shoulder, [2 1 2] elbow, [2 1 1] wrist) and the SDP fit
Table 2's coefficients.

This module knows nothing of ROS; :mod:`arm_supervisor.identify_run` streams it to the bridge.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from arm_dbm_model.prbs import prbs_multilevel
from arm_description.interfaces import JOINT_NAMES, U_LIMIT
from arm_description.params import ArmParams

FloatArray = NDArray[np.float64]


class ExperimentError(ValueError):
    """An identification experiment is configured impossibly; the message names the value."""


@dataclass(frozen=True)
class JointExcitation:
    """Excitation of one joint: PRBS levels (u), clock (samples per level), band, outer loop."""

    levels: tuple[float, ...] = (-60.0, -40.0, -20.0, 20.0, 40.0, 60.0)
    clock: int = 4
    band_deg: float = 40.0  # half-width of the allowed band around the centre
    kp: float = 0.0  # optional outer loop, u per degree from the centre (off by default)
    ki: float = 0.0  # optional outer loop, u per degree-second (off by default)
    bias_limit: float = 60.0  # |b_k| <= this (u)
    offset: float = 0.0  # constant open-loop input added to b_k (u), e.g. the gravity-holding input


#: Defaults per joint (slew, shoulder, elbow, wrist). The shoulder's Table 2 model has a
#: 4-sample delay, so its level is held longer; the wrist is the fastest joint (Table 2: about
#: 4 deg/s per unit of u), so it gets smaller levels, a shorter clock and a slower outer loop.
DEFAULT_EXCITATION: tuple[JointExcitation, ...] = (
    JointExcitation(levels=(-60, -40, -20, 20, 40, 60), clock=4, band_deg=60.0),
    JointExcitation(levels=(-50, -35, -20, 20, 35, 50), clock=8, band_deg=35.0),
    JointExcitation(levels=(-60, -40, -20, 20, 40, 60), clock=4, band_deg=35.0),
    JointExcitation(levels=(-40, -25, -10, 10, 25, 40), clock=3, band_deg=45.0),
)

#: Default centre of the bands (DH angles, deg): mid-workspace, elbow up, clear of every limit.
DEFAULT_CENTER_DEG: tuple[float, ...] = (-45.0, 35.0, -50.0, -30.0)


@dataclass(frozen=True)
class ExperimentConfig:
    """The whole experiment: samples, seed, per-joint excitation, guard settings."""

    n_samples: int = 2000
    seed: int = 1
    sample_time: float = 0.04
    lookahead: float = 0.3  # s
    margin_deg: float = 10.0  # distance kept from the soft limits
    balance_block: int = 8  # clock periods per zero-sum block of the PRBS (0: not balanced)
    center_deg: tuple[float, ...] = DEFAULT_CENTER_DEG
    joints: tuple[JointExcitation, ...] = DEFAULT_EXCITATION
    trim_samples: int = 0  # samples of the trim phase (module docstring, 5; 0: no trim)
    trim_kp: float = 2.0  # u per degree from the band centre (trim phase)
    trim_ki: float = 2.0  # u per degree-second (trim phase)

    def validated(self, arm: ArmParams) -> ExperimentConfig:
        """Return self after checking every value against ``arm`` (raises ExperimentError)."""
        if int(self.n_samples) < 10:
            raise ExperimentError(f"samples: need at least 10, got {self.n_samples}")
        if not (math.isfinite(self.sample_time) and self.sample_time > 0):
            raise ExperimentError(f"sample_time: must be > 0, got {self.sample_time}")
        if not (math.isfinite(self.lookahead) and self.lookahead >= 0):
            raise ExperimentError(f"lookahead: must be >= 0 s, got {self.lookahead}")
        if int(self.balance_block) < 0 or int(self.balance_block) % 2:
            raise ExperimentError(f"balance_block: must be an even number >= 0, got {self.balance_block}")
        if not 0 <= int(self.trim_samples) < int(self.n_samples):
            raise ExperimentError(
                f"trim_samples: must lie in 0..samples - 1 ({int(self.n_samples) - 1}), "
                f"got {self.trim_samples}")
        for key in ("trim_kp", "trim_ki"):
            v = float(getattr(self, key))
            if not (math.isfinite(v) and v >= 0):
                raise ExperimentError(f"{key}: must be finite and >= 0, got {v}")
        if not (math.isfinite(self.margin_deg) and self.margin_deg >= 0):
            raise ExperimentError(f"margin_deg: must be >= 0, got {self.margin_deg}")
        if len(self.center_deg) != len(JOINT_NAMES) or not all(math.isfinite(c) for c in self.center_deg):
            raise ExperimentError(
                f"center_deg: need {len(JOINT_NAMES)} finite angles, got {list(self.center_deg)}")
        if len(self.joints) != len(JOINT_NAMES):
            raise ExperimentError(f"joints: need {len(JOINT_NAMES)} excitations, got {len(self.joints)}")
        for name, ex, c, lim in zip(JOINT_NAMES, self.joints, self.center_deg, arm.limits):
            lv = np.asarray(ex.levels, dtype=float)
            if lv.size < 2 or not np.all(np.isfinite(lv)) or np.any(np.abs(lv) > U_LIMIT):
                raise ExperimentError(
                    f"{name}.levels: need >= 2 finite levels within ±100, got {list(ex.levels)}")
            if np.unique(np.abs(lv)).size < 2:
                raise ExperimentError(
                    f"{name}.levels: need at least two different magnitudes (a binary PRBS cannot identify "
                    f"the SDPs), got {list(ex.levels)}")
            if int(ex.clock) < 1:
                raise ExperimentError(f"{name}.clock: must be >= 1 sample, got {ex.clock}")
            if not (math.isfinite(ex.band_deg) and ex.band_deg > 0):
                raise ExperimentError(f"{name}.band_deg: must be > 0, got {ex.band_deg}")
            if not (math.isfinite(ex.offset) and abs(ex.offset) <= U_LIMIT):
                raise ExperimentError(f"{name}.offset: must be finite and within ±100, got {ex.offset}")
            for key in ("kp", "ki", "bias_limit"):
                v = float(getattr(ex, key))
                if not (math.isfinite(v) and v >= 0):
                    raise ExperimentError(f"{name}.{key}: must be finite and >= 0, got {v}")
            lo = math.degrees(lim.lower) + self.margin_deg
            hi = math.degrees(lim.upper) - self.margin_deg
            if not lo < c < hi:
                raise ExperimentError(
                    f"{name}: centre {c:g} deg lies outside the soft limits shrunk by the margin "
                    f"[{lo:g}, {hi:g}] deg")
        return self

    def with_offsets(self, offsets: Sequence[float]) -> ExperimentConfig:
        """Copy with a constant open-loop offset per joint (u), e.g. the gravity-holding input."""
        if len(offsets) != len(self.joints):
            raise ExperimentError(f"offsets: need {len(self.joints)} values, got {list(offsets)}")
        joints = tuple(replace(ex, offset=float(o)) for ex, o in zip(self.joints, offsets))
        return replace(self, joints=joints)

    def with_samples(self, n: int) -> ExperimentConfig:
        """Copy with another number of samples."""
        return replace(self, n_samples=int(n))


def gravity_offsets(config: ExperimentConfig, arm: ArmParams) -> FloatArray:
    """Return the input that holds the arm at the band centre against gravity (FE model, eq. 19)."""
    from arm_fem_model.feedforward import FemFeedforward

    centre = np.radians(np.asarray(config.center_deg, dtype=float))
    sample = FemFeedforward(arm).sample(list(centre), [0.0] * 4, [0.0] * 4)
    return np.asarray(sample.u, dtype=float)


def balanced_multilevel(n: int, levels: Sequence[float], clock: int, seed: int, block: int) -> FloatArray:
    """Multi-level PRBS of :func:`arm_dbm_model.prbs.prbs_multilevel`, balanced per block.

    With ``block`` = 2b > 0 clock periods per block, the last b periods of each block replay the
    first b with opposite signs, in a seeded random order: every block sums to zero, so an
    integrating joint does not random-walk away (the open-loop drift the guard would otherwise
    have to catch), while the input keeps all its levels and stays pseudo-random. ``block`` 0
    leaves the sequence as generated.
    """
    clock = int(clock)
    periods = -(-int(n) // clock)
    seq = prbs_multilevel(periods, tuple(float(v) for v in levels), 1, seed=seed)
    if block > 0:
        half = block // 2
        rng = np.random.default_rng(seed + 104729)
        for start in range(0, periods - block + 1, block):
            first = seq[start:start + half]
            seq[start + half:start + 2 * half] = -first[rng.permutation(half)]
    return np.repeat(seq, clock)[: int(n)]


@dataclass
class ExperimentLog:
    """What the experiment did, sample by sample (inputs, measured angles, guard activity)."""

    u: list[FloatArray] = field(default_factory=list)
    theta: list[FloatArray] = field(default_factory=list)
    guard: list[NDArray[np.bool_]] = field(default_factory=list)


class PrbsExperiment:
    """Balanced multi-level PRBS with a position-aware guard (module docstring); one call per sample."""

    def __init__(self, config: ExperimentConfig, arm: ArmParams) -> None:
        """Build the PRBS sequences and the bands."""
        self.cfg = config.validated(arm)
        n = int(self.cfg.n_samples)
        self.prbs = np.stack([
            balanced_multilevel(n, ex.levels, int(ex.clock), self.cfg.seed + 7919 * j,
                                int(self.cfg.balance_block))
            for j, ex in enumerate(self.cfg.joints)], axis=1)
        self.center = np.asarray(self.cfg.center_deg, dtype=float)
        half = np.array([ex.band_deg for ex in self.cfg.joints])
        soft_lo = np.array([math.degrees(lim.lower) for lim in arm.limits]) + self.cfg.margin_deg
        soft_hi = np.array([math.degrees(lim.upper) for lim in arm.limits]) - self.cfg.margin_deg
        self.lo = np.maximum(self.center - half, soft_lo)
        self.hi = np.minimum(self.center + half, soft_hi)
        self.kp = np.array([ex.kp for ex in self.cfg.joints])
        self.ki = np.array([ex.ki for ex in self.cfg.joints])
        self.bias_limit = np.array([ex.bias_limit for ex in self.cfg.joints])
        self.offset = np.array([ex.offset for ex in self.cfg.joints])
        self.integral = np.zeros(len(JOINT_NAMES))
        self.trim_integral = np.zeros(len(JOINT_NAMES))
        self.trimmed_offset: FloatArray | None = None  # the offsets after the trim phase
        self.prev: FloatArray | None = None
        self.k = 0
        self.log = ExperimentLog()

    @property
    def n_samples(self) -> int:
        """Return the number of samples of the experiment."""
        return int(self.cfg.n_samples)

    @property
    def done(self) -> bool:
        """Tell whether every sample's input has been produced."""
        return self.k >= self.n_samples

    def step(self, theta: Sequence[float] | FloatArray) -> FloatArray:
        """Input u (4 values in ±100) for the current sample, given the measured DH angles (rad)."""
        if self.done:
            raise ExperimentError(f"the experiment has {self.n_samples} samples; no sample {self.k}")
        th = np.degrees(np.asarray(theta, dtype=float))
        if th.shape != (len(JOINT_NAMES),) or not np.all(np.isfinite(th)):
            raise ExperimentError(
                f"measured angles must be {len(JOINT_NAMES)} finite values, got {list(theta)}")
        dt = self.cfg.sample_time
        vel = np.zeros_like(th) if self.prev is None else (th - self.prev) / dt
        self.prev = th
        err = self.center - th
        trim = int(self.cfg.trim_samples)
        if self.k < trim:  # trim phase: PI hold at the band centre, no PRBS (module docstring, 5)
            lim = U_LIMIT - np.abs(self.offset)
            pi_unclipped = self.cfg.trim_kp * err + self.cfg.trim_ki * self.trim_integral
            grow = ~((np.abs(pi_unclipped) >= lim) & (np.sign(err) == np.sign(pi_unclipped)))
            self.trim_integral = np.where(grow, self.trim_integral + err * dt, self.trim_integral)
            pi = np.clip(self.cfg.trim_kp * err + self.cfg.trim_ki * self.trim_integral, -lim, lim)
            u = np.asarray(np.clip(self.offset + pi, -U_LIMIT, U_LIMIT), dtype=np.float64)
            self.log.u.append(u)
            self.log.theta.append(th)
            self.log.guard.append(np.zeros(len(JOINT_NAMES), dtype=bool))
            self.k += 1
            if self.k == trim:
                self.offset = np.clip(self.offset + self.cfg.trim_ki * self.trim_integral, -U_LIMIT, U_LIMIT)
                self.trimmed_offset = self.offset.copy()
            return u
        # Anti-windup: integrate only while the bias is not at its limit in the same direction.
        bias_unclipped = self.kp * err + self.ki * self.integral
        grow = ~((np.abs(bias_unclipped) >= self.bias_limit) & (np.sign(err) == np.sign(bias_unclipped)))
        self.integral = np.where(grow, self.integral + err * dt, self.integral)
        loop = np.clip(self.kp * err + self.ki * self.integral, -self.bias_limit, self.bias_limit)
        bias = self.offset + loop
        p = self.prbs[self.k]
        u = bias + p
        pred = th + vel * self.cfg.lookahead
        high = pred > self.hi
        low = pred < self.lo
        u = np.where(high, np.minimum(u, -np.abs(p)), u)
        u = np.where(low, np.maximum(u, np.abs(p)), u)
        u = np.asarray(np.clip(u, -U_LIMIT, U_LIMIT), dtype=np.float64)
        self.log.u.append(u)
        self.log.theta.append(th)
        self.log.guard.append(high | low)
        self.k += 1
        return u

    def fit_start(self, settle: int = 10) -> int:
        """First sample from which every joint has entered its band, plus ``settle`` (module docstring).

        0 when no sample was logged; the number of logged samples when some joint never entered.
        """
        if not self.log.theta:
            return 0
        th = np.array(self.log.theta)
        trim = min(int(self.cfg.trim_samples), th.shape[0])
        inside = (th[trim:] >= self.lo) & (th[trim:] <= self.hi)
        entered = [trim + int(np.argmax(inside[:, j])) if inside[:, j].any() else th.shape[0]
                   for j in range(th.shape[1])]
        return min(max(entered) + int(settle), th.shape[0])

    def summary(self) -> dict[str, object]:
        """Per joint: angle range reached (deg), band, guard fraction, input range and levels used."""
        out: dict[str, object] = {}
        if not self.log.u:
            return out
        u = np.array(self.log.u)
        th = np.array(self.log.theta)
        g = np.array(self.log.guard)
        for j, name in enumerate(JOINT_NAMES):
            out[name] = {
                "theta_min_deg": float(th[:, j].min()), "theta_max_deg": float(th[:, j].max()),
                "band_deg": [float(self.lo[j]), float(self.hi[j])],
                "guard_fraction": float(g[:, j].mean()),
                "u_min": float(u[:, j].min()), "u_max": float(u[:, j].max()),
                "distinct_abs_u": int(np.unique(np.round(np.abs(u[:, j]), 6)).size),
            }
        return out
