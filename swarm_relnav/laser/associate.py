"""Which UAV a confirmed detection belongs to (global nearest neighbour with a gate).

Each UAV's broadcast NavState is carried to the scan time with its velocity;
the squared Mahalanobis distance ``d² = νᵀ (P_det + P_uav)⁻¹ ν`` of the
detection from it is the cost; pairs outside the χ²(3) gate are forbidden;
scipy's `linear_sum_assignment` picks the assignment of least total cost
(Blackman & Popoli 1999, §6.4: global nearest neighbour). The gate grows
with each UAV's covariance, so a UAV whose estimate drifts (radio lost)
stays associable. A detection whose runner-up UAV is also in the gate and
less than ``ambiguity_chi2`` worse is `AMBIGUOUS` (it goes out as
``unknown``: never to the wrong UAV); one that gets no UAV, or whose UAV has
a rival detection as close, is `NO_MATCH` (no fix without a UAV to explain it).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import linear_sum_assignment

from swarm_relnav.errors import InputError
from swarm_relnav.jit import kernel

__all__ = ["AMBIGUOUS", "NO_MATCH", "UNKNOWN", "associate"]

UNKNOWN = "unknown"
NO_MATCH = -1
"""`associate`'s index of a detection that no UAV explains."""
AMBIGUOUS = -2
"""`associate`'s index of a detection that two UAVs explain about equally well."""
_FORBIDDEN = 1e12


@kernel
def _mahalanobis2(det_p_n: np.ndarray, det_cov_n: np.ndarray, uav_p_n: np.ndarray,
                  uav_cov_n: np.ndarray) -> np.ndarray:
    """``d²[k, j] = νᵀ (P_det,k + P_uav,j)⁻¹ ν`` with ``ν = p_det,k − p_uav,j``, (D, U).

    Solved through the Cholesky factor of the 3×3 sum; inf where it is not
    positive definite.
    """
    d2 = np.empty((det_p_n.shape[0], uav_p_n.shape[0]))
    for k in range(det_p_n.shape[0]):
        for j in range(uav_p_n.shape[0]):
            S = det_cov_n[k] + uav_cov_n[j]
            nu = det_p_n[k] - uav_p_n[j]
            l00 = S[0, 0]
            if not l00 > 0.0:
                d2[k, j] = np.inf
                continue
            l00 = math.sqrt(l00)
            l10, l20 = S[1, 0] / l00, S[2, 0] / l00
            l11 = S[1, 1] - l10 * l10
            if not l11 > 0.0:
                d2[k, j] = np.inf
                continue
            l11 = math.sqrt(l11)
            l21 = (S[2, 1] - l20 * l10) / l11
            l22 = S[2, 2] - l20 * l20 - l21 * l21
            if not l22 > 0.0:
                d2[k, j] = np.inf
                continue
            l22 = math.sqrt(l22)
            w0 = nu[0] / l00                                  # w = L⁻¹ ν, d² = |w|²
            w1 = (nu[1] - l10 * w0) / l11
            w2 = (nu[2] - l20 * w0 - l21 * w1) / l22
            d = w0 * w0 + w1 * w1 + w2 * w2
            d2[k, j] = d if d == d else np.inf            # NaN (non-finite input): no match
    return d2


@kernel
def _unambiguous(d2: np.ndarray, rows: np.ndarray, cols: np.ndarray, gate_chi2: float,
                 ambiguity_chi2: float) -> np.ndarray:
    """UAV per detection from the assigned pairs ``(rows, cols)``; -1 none, -2 ambiguous.

    A pair counts if it is in the gate and no rival in the gate, for this
    detection or for this UAV, comes within ``ambiguity_chi2`` of it; a rival
    UAV makes the detection ambiguous (-2), a rival detection leaves it
    unexplained (-1).
    """
    out = np.full(d2.shape[0], -1, dtype=np.int64)
    for i in range(rows.size):
        k, j = rows[i], cols[i]
        d_kj = d2[k, j]
        if not d_kj <= gate_chi2:
            continue
        rival_uavs = 0
        for jj in range(d2.shape[1]):
            rival_uavs += (jj != j and d2[k, jj] <= gate_chi2
                           and d2[k, jj] - d_kj < ambiguity_chi2)
        rival_dets = 0
        for kk in range(d2.shape[0]):
            rival_dets += (kk != k and d2[kk, j] <= gate_chi2
                           and d2[kk, j] - d_kj < ambiguity_chi2)
        if rival_uavs > 0:
            out[k] = -2
        elif rival_dets == 0:
            out[k] = j
    return out


def associate(det_p_n: np.ndarray, det_cov_n: np.ndarray, uav_p_n: np.ndarray,
              uav_cov_n: np.ndarray, gate_chi2: float, ambiguity_chi2: float) -> list[int]:
    """Index of the UAV for each detection, `NO_MATCH` or `AMBIGUOUS`.

    Parameters
    ----------
    det_p_n : (D, 3), det_cov_n : (D, 3, 3)
        Detections and their covariances in n.
    uav_p_n : (U, 3), uav_cov_n : (U, 3, 3)
        UAV positions at the scan time and their covariances.
    gate_chi2 : float
        Gate on d² (e.g. 11.34, the 99 % point of χ²(3)).
    ambiguity_chi2 : float
        Minimum d² lead of the chosen UAV over any other in the gate.
    """
    dp, dc, up, uc = (np.asarray(a, dtype=float) for a in (det_p_n, det_cov_n, uav_p_n,
                                                           uav_cov_n))
    n_det, n_uav = len(dp), len(up)
    if (dp.shape != (n_det, 3) or dc.shape != (n_det, 3, 3) or up.shape != (n_uav, 3)
            or uc.shape != (n_uav, 3, 3)):
        raise InputError(f"associate: need (D, 3), (D, 3, 3), (U, 3), (U, 3, 3), got "
                         f"{dp.shape}, {dc.shape}, {up.shape}, {uc.shape}")
    if n_det == 0 or n_uav == 0:
        return [NO_MATCH] * n_det
    d2 = _mahalanobis2(dp, dc, up, uc)
    best = int(np.argmin(d2))
    if not d2.flat[best] <= gate_chi2:
        return [NO_MATCH] * n_det                 # nothing in the gate
    if n_det == 1 or n_uav == 1:
        # With one row (or column) the least-cost assignment is its minimum.
        rows, cols = np.array([best // n_uav]), np.array([best % n_uav])
    else:
        rows, cols = linear_sum_assignment(np.where(d2 <= gate_chi2, d2, _FORBIDDEN))
    return _unambiguous(d2, rows, cols, float(gate_chi2), float(ambiguity_chi2)).tolist()
