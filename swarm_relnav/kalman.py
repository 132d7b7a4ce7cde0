"""Pure Kalman-filter building blocks, testable alone.

Nothing here knows about inertial navigation: vectors, matrices, a gate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.linalg import expm
from scipy.special import erf
from scipy.stats import chi2

from .errors import InputError

__all__ = [
    "Correction", "correct", "correct_blocks", "chol_inverse", "sym3_inverse", "gate_threshold",
    "van_loan",
    "check_covariance3",
]


@dataclass(frozen=True)
class Correction:
    """Result of one measurement update.

    Attributes
    ----------
    dx : (n,) error-state estimate (zero when rejected).
    P : (n, n) updated covariance (the prior when rejected).
    y : (m,) innovation ``z - h(x)``.
    S : (m, m) innovation covariance ``H P H^T + R``.
    nis : normalised innovation squared ``y^T S^-1 y``.
    accepted : whether the innovation passed the gate.
    singular : S was not positive definite (then nothing is fused).
    """

    dx: np.ndarray
    P: np.ndarray
    y: np.ndarray
    S: np.ndarray
    nis: float
    accepted: bool
    singular: bool = False


def correct(
    P: np.ndarray, y: np.ndarray, H: np.ndarray, R: np.ndarray, nis_gate: float = np.inf
) -> Correction:
    """Kalman update of an error state with prior mean zero.

    Gain ``K = P H^T S^-1`` with ``S^-1`` from the Cholesky factor of S
    (which also proves S positive definite); covariance in Joseph form
    ``P+ = (I - K H) P (I - K H)^T + K R K^T`` (Groves eq. 3.58), which stays
    symmetric positive semi-definite for any gain; the result is symmetrised
    to remove round-off. A measurement whose ``nis`` exceeds ``nis_gate`` is
    not fused.
    """
    PHt = P @ H.T
    S = H @ PHt + R
    S = 0.5 * (S + S.T)
    L_inv = chol_inverse(S)
    if L_inv is None:
        return Correction(np.zeros(P.shape[0]), P, y, S, float("inf"), False, singular=True)
    u = L_inv @ y
    nis = float(u @ u)
    if not nis <= nis_gate:
        return Correction(np.zeros(P.shape[0]), P, y, S, nis, False)
    K = PHt @ (L_inv.T @ L_inv)
    IKH = np.eye(P.shape[0]) - K @ H
    P_new = IKH @ P @ IKH.T + (K @ R) @ K.T
    return Correction(K @ y, 0.5 * (P_new + P_new.T), y, S, nis, True)


def correct_blocks(P: np.ndarray, y: np.ndarray, blocks, R: np.ndarray,
                   nis_gate: float = np.inf) -> Correction:
    """`correct` for ``H = sum_i c_i E_i``, each ``E_i`` selecting one block of 3 states.

    ``blocks`` is a sequence of ``(slice, c)``; e.g. a position fix taken ``dt``
    after the state is ``[(P_ID, 1.0), (V_ID, dt)]``. The same Joseph-form
    update as `correct`, with every product by H done by slicing:
    ``HP = sum c P[sl, :]``, ``P H^T = (HP)^T`` (P symmetric),
    ``P+ = A - (A H^T) K^T + K R K^T`` with ``A = P - K (HP)``; the 3x3
    innovation covariance is inverted in closed form (positive definite by
    Sylvester's criterion). Aiding updates are all of this shape, so this is
    the filter's hot path.
    """
    (sl0, c0), *rest = blocks
    HP = P[sl0, :] if c0 == 1.0 else c0 * P[sl0, :]
    for sl, c in rest:
        HP = HP + c * P[sl, :]
    S = HP[:, sl0] if c0 == 1.0 else c0 * HP[:, sl0]
    for sl, c in rest:
        S = S + c * HP[:, sl]
    S = S + R
    inv = _sym3_inverse(S.tolist())
    if inv is None:
        return Correction(np.zeros(P.shape[0]), P, y, S, float("inf"), False, singular=True)
    Si, nis = inv, _quad3(inv, y.tolist())
    if not nis <= nis_gate:
        return Correction(np.zeros(P.shape[0]), P, y, S, nis, False)
    K = HP.T @ np.array(Si)
    A = P - K @ HP
    AHt = A[:, sl0] if c0 == 1.0 else c0 * A[:, sl0]
    for sl, c in rest:
        AHt = AHt + c * A[:, sl]
    P_new = A - AHt @ K.T + (K @ R) @ K.T
    return Correction(K @ y, P_new, y, S, nis, True)


def sym3_inverse(n00: float, n01: float, n02: float, n11: float, n12: float, n22: float,
                 rank_rtol: float = 0.0) -> tuple[float, ...] | None:
    """Inverse (upper triangle, same order) of a symmetric 3x3 matrix, by cofactors.

    None unless the matrix is positive definite (Sylvester's criterion) with
    ``det > rank_rtol^2 (trace / 3)^3`` (a relative rank test). Plain floats:
    at this size numpy's per-call overhead costs several times the arithmetic.
    """
    c00, c01, c02 = n11 * n22 - n12 * n12, n02 * n12 - n01 * n22, n01 * n12 - n02 * n11
    det = n00 * c00 + n01 * c01 + n02 * c02
    scale = ((n00 + n11 + n22) / 3.0) ** 3
    if not (n00 > 0.0 and n00 * n11 - n01 * n01 > 0.0 and det > rank_rtol**2 * scale
            and det > 0.0 and math.isfinite(det)):
        return None
    c11, c12, c22 = n00 * n22 - n02 * n02, n01 * n02 - n00 * n12, n00 * n11 - n01 * n01
    return c00 / det, c01 / det, c02 / det, c11 / det, c12 / det, c22 / det


def _sym3_inverse(S: list) -> list | None:
    """Inverse of the symmetric part of a nested 3x3 list if positive definite, else None."""
    inv = sym3_inverse(S[0][0], 0.5 * (S[0][1] + S[1][0]), 0.5 * (S[0][2] + S[2][0]),
                       S[1][1], 0.5 * (S[1][2] + S[2][1]), S[2][2])
    if inv is None:
        return None
    i00, i01, i02, i11, i12, i22 = inv
    return [[i00, i01, i02], [i01, i11, i12], [i02, i12, i22]]


def _quad3(M: list, y: list) -> float:
    """``y^T M y`` for a 3x3 nested list and a 3-list."""
    return sum(y[i] * (M[i][0] * y[0] + M[i][1] * y[1] + M[i][2] * y[2]) for i in range(3))


def chol_inverse(S: np.ndarray) -> np.ndarray | None:
    """Inverse of the lower Cholesky factor of ``S``, or None if S is not positive definite.

    Sizes up to 3 (every aiding measurement here) are factorised on floats,
    which is several times faster than a LAPACK call for such small sizes.
    """
    m = S.shape[0]
    if m > 3:
        try:
            return np.linalg.inv(np.linalg.cholesky(S))
        except np.linalg.LinAlgError:
            return None
    L = _chol_small(S.tolist())
    if L is None:
        return None
    # Forward substitution for L^-1 (lower triangular).
    Li = [[0.0] * m for _ in range(m)]
    for i in range(m):
        Li[i][i] = 1.0 / L[i][i]
        for j in range(i):
            acc = 0.0
            for k in range(j, i):
                acc += L[i][k] * Li[k][j]
            Li[i][j] = -acc / L[i][i]
    return np.array(Li)


def _chol_small(A: list) -> list | None:
    m = len(A)
    L = [[0.0] * m for _ in range(m)]
    for i in range(m):
        for j in range(i + 1):
            acc = A[i][j]
            for k in range(j):
                acc -= L[i][k] * L[j][k]
            if i == j:
                if not acc > 0.0 or not math.isfinite(acc):
                    return None
                L[i][i] = math.sqrt(acc)
            else:
                L[i][j] = acc / L[j][j]
    return L


@lru_cache(maxsize=64)
def gate_threshold(gate_sigma: float, dof: int) -> float:
    """Chi-square NIS threshold with the tail probability of a ``gate_sigma`` Gaussian test.

    PX4 EKF2 and ArduPilot gate each innovation at a number of standard
    deviations (5 by default for external vision); for a ``dof``-dimensional
    innovation the equivalent NIS test keeps the same false-rejection
    probability ``1 - erf(gate_sigma / sqrt(2))``.
    """
    if gate_sigma <= 0 or dof < 1:
        raise InputError(f"gate_sigma must be > 0 and dof >= 1, got {gate_sigma}, {dof}")
    p_inside = float(erf(gate_sigma / np.sqrt(2.0)))
    return float(chi2.ppf(p_inside, dof))


def van_loan(F: np.ndarray, Qc: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact discretisation ``(Phi, Qd)`` of ``dx = F x dt + w``, ``E[w w^T] = Qc dt``.

    Van Loan (1978): ``expm([[-F, Qc], [0, F^T]] T) = [[., Phi^-1 Qd], [0, Phi^T]]``.
    Used to check the per-sample approximation of the navigation filter.
    """
    n = F.shape[0]
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -F
    M[:n, n:] = Qc
    M[n:, n:] = F.T
    E = expm(M * T)
    Phi = E[n:, n:].T
    Qd = Phi @ E[:n, n:]
    return Phi, 0.5 * (Qd + Qd.T)


def check_covariance3(cov, name: str, rel_tol: float = 1e-9) -> np.ndarray:
    """``cov`` as a (3, 3) float array if finite, symmetric and PSD; else `InputError`.

    Accepts a flat row-major sequence of 9 numbers too. Symmetric means to
    ``rel_tol`` of the largest entry; PSD is tested as "``cov + rel_tol * max|cov| * I``
    is positive definite" (Sylvester's criterion, `sym3_inverse`). Unrolled on
    floats: every fix passes here.
    """
    try:
        C = np.asarray(cov, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be a 3x3 matrix of numbers") from exc
    if C.size == 9:
        C = C.reshape(3, 3)
    if C.shape != (3, 3):
        raise InputError(f"{name} must be 3x3, got shape {C.shape}")
    (a, b, c), (d, e, f), (g, h, i) = C.tolist()
    if not math.isfinite(a + b + c + d + e + f + g + h + i):  # finite only if every term is
        raise InputError(f"{name} must be finite")
    tol = rel_tol * max(abs(a), abs(b), abs(c), abs(d), abs(e), abs(f), abs(g), abs(h),
                        abs(i), 1e-300)
    if abs(d - b) > tol or abs(g - c) > tol or abs(h - f) > tol:
        raise InputError(f"{name} must be symmetric")
    if sym3_inverse(a + tol, 0.5 * (b + d), 0.5 * (c + g), e + tol, 0.5 * (f + h),
                    i + tol) is None:
        raise InputError(f"{name} must be positive semi-definite")
    return C
