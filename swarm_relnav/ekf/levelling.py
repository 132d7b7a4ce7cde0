"""Levelling to second order: the accelerometer bias sphere of stationary updates.

At rest the accelerometers measure ``f_b = -g u_b + b_a``, so zero-velocity
updates fit the bias only to the sphere ``|m_b - b_a| = g`` around the mean
output (Groves section 5.6); the filter holds its tangent. Two terms carry the
curvature: a variance floor after each zero-velocity update (Gelb 1974,
*Applied Optimal Estimation*, ch. 6) and keeping the bias estimate on the
sphere after each accepted position update (Simon 2010, "Kalman filtering with
state constraints", IET Control Theory Appl. 4(8)). The derivation and the
numbers are in docs/levelling.md.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..rotation import quat_to_dcm
from .state import BA_ID, PHI_ID

__all__ = ["LevelAnchor", "level_after_zero_velocity", "stay_on_level_sphere"]

_H = slice(PHI_ID.start, PHI_ID.start + 2)   # the horizontal attitude errors (north, east)


@dataclass(frozen=True, slots=True)
class LevelAnchor:
    """The bias sphere of the last stationary update.

    ``ba_b`` (3,) m/s^2: the bias estimate then; ``down_b`` (3,): the down axis of n in b
    then (unit); ``applied_m_s2``: the curvature term added along it since.
    """

    ba_b: np.ndarray
    down_b: np.ndarray
    applied_m_s2: float


def level_after_zero_velocity(P: np.ndarray, q_nb, ba_b, g_m_s2: float
                              ) -> tuple[np.ndarray, LevelAnchor]:
    """The variance floor of the down-axis bias and a new anchor, after a zero-velocity update.

    The floor is the mean square of the curvature term,
    ``E[(g |phi_h|^2 / 2)^2] = (g^2 / 2) tr(P_hh^2) + (g^2 / 4) (tr P_hh)^2``
    (docs/levelling.md). Returns ``P`` (a new array when raised: history records
    share the old one) and the anchor at ``ba_b`` with ``q_nb``'s down axis.
    """
    down_b = quat_to_dcm(q_nb)[2]      # row 2 of C_nb: n's down axis in b
    P_hh = P[_H, _H]
    g = g_m_s2
    tr = P_hh[0, 0] + P_hh[1, 1]
    floor = 0.5 * g * g * float(np.sum(P_hh * P_hh.T)) + 0.25 * g * g * tr * tr
    var = float(down_b @ P[BA_ID, BA_ID] @ down_b)
    if var < floor:
        P = P.copy()
        P[BA_ID, BA_ID] += (floor - var) * np.outer(down_b, down_b)
    return P, LevelAnchor(np.array(ba_b), down_b, 0.0)


def stay_on_level_sphere(ba_b, anchor: LevelAnchor, g_m_s2: float
                         ) -> tuple[tuple[float, float, float], LevelAnchor]:
    """The bias estimate ``ba_b`` moved onto the anchor's sphere, and the updated anchor.

    ``-|d_perp|^2 / (2 g)`` along the anchor's ``down_b``, ``d`` the bias change since
    the anchor (docs/levelling.md); the part applied before is taken back first.
    """
    d = np.array(ba_b) - anchor.ba_b
    d_perp = d - float(d @ anchor.down_b) * anchor.down_b
    curvature = -float(d_perp @ d_perp) / (2.0 * g_m_s2)
    ba = np.array(ba_b) + (curvature - anchor.applied_m_s2) * anchor.down_b
    return tuple(ba.tolist()), LevelAnchor(anchor.ba_b, anchor.down_b, curvature)
