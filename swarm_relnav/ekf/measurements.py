"""Typed measurement records the filter applies (and keeps in its history for replay),
and the status record every aiding update returns.

All times are the measurement's own time ``t`` (s, the IMU's clock); vectors
are float arrays in the frame their name gives.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["PositionFix", "ZeroVelocity", "ZeroRate", "PositionReset", "BiasStart",
           "FusionResult"]


@dataclass(frozen=True, slots=True)
class PositionFix:
    """A position fix of the aided point: ``p_n`` (3,) m in n, ``cov_n`` (3, 3) m^2.

    ``lever_arm_b`` (3,) m in b: the aided point's offset from the IMU (None: at the IMU).
    ``bias``: the name of the layout block (3 states, m in n) of the error its source shares
    between fixes, ``z = p + b + v`` with ``cov_n`` the covariance of ``v`` (None: no
    shared part).
    """

    t: float
    p_n: np.ndarray
    cov_n: np.ndarray
    lever_arm_b: np.ndarray | None = None
    bias: str | None = None


@dataclass(frozen=True, slots=True)
class ZeroVelocity:
    """The body is at rest at ``t``: ``v_n = 0`` with noise variance ``var_m2_s2`` per axis."""

    t: float
    var_m2_s2: float


@dataclass(frozen=True, slots=True)
class ZeroRate:
    """At rest: ``w_ib_b`` (3,) rad/s, the mean gyro output over a window, measures the Earth
    rate plus the gyro bias, with noise variance ``var_rad2_s2`` per axis."""

    t: float
    w_ib_b: np.ndarray
    var_rad2_s2: float


@dataclass(frozen=True, slots=True)
class PositionReset:
    """Set the position to a fix (`PositionFix` fields) and its covariance; the velocity
    standard deviation becomes at least ``vel_std_m_s`` (m/s), uncorrelated."""

    t: float
    p_n: np.ndarray
    cov_n: np.ndarray
    lever_arm_b: np.ndarray | None
    vel_std_m_s: float


@dataclass(frozen=True, slots=True)
class BiasStart:
    """Give the bias block ``slot`` to a new source at ``t``: its estimate becomes zero,
    uncorrelated with every other state, with covariance ``cov_n`` (3, 3) m^2; from then
    on it is a first-order Gauss-Markov process with correlation time ``tau_s`` (s) and
    that stationary covariance."""

    t: float
    slot: str
    cov_n: np.ndarray
    tau_s: float


@dataclass(frozen=True)
class FusionResult:
    """Status of one aiding measurement (the PX4 EKF2 status record).

    Attributes
    ----------
    accepted : fused into the estimate.
    nis : normalised innovation squared (inf when not computed).
    innovation : (m,) ``z - h(x)``; innovation_cov : (m, m) its covariance.
    test_ratio : ``nis / gate``; above 1 means rejected by the gate.
    reason : "ok", "gate", "too_old", "future", "singular".
    reset : the position was reset to this fix after it was rejected
        (`InsEkf.reset_position`, called by the aiding layer's reset policy).
    """

    accepted: bool
    nis: float
    innovation: np.ndarray
    innovation_cov: np.ndarray
    test_ratio: float
    reason: str
    reset: bool = False
