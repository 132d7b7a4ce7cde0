"""The navigation estimate handed to the MAVLink bridge, and its covariance conversions.

`NavEstimate` is a frozen snapshot of the filter (SI, frames as in the
package docstring). The functions here turn its error covariances into the
forms the MAVLink messages carry: Euler-angle covariance, body-frame velocity
covariance and the 21-element upper triangle of a 6x6 matrix.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..ekf import BG_ID, N_STATES, P_ID, PHI_ID, V_ID
from ..errors import InputError
from ..rotation import quat_to_dcm_tuple

__all__ = [
    "NavEstimate",
    "euler_jacobian_n",
    "euler_covariance",
    "body_velocity_covariance",
    "upper_triangle_21",
]

_NO_FIX = "none"


def _vec(x, name: str, n: int = 3) -> list[float]:
    """The ``n`` finite floats of a vector (array-like), or `InputError` naming ``name``."""
    a = np.asarray(x, dtype=float)
    if a.shape != (n,):
        raise InputError(f"{name} must be a finite ({n},) array, got {x!r}")
    v = a.tolist()
    if not math.isfinite(sum(v)):  # a NaN or inf makes the sum non-finite
        raise InputError(f"{name} must be a finite ({n},) array, got {x!r}")
    return v


def _cov(x, name: str) -> tuple[float, ...]:
    """Validated symmetric PSD 3x3 covariance: its symmetric part ``(A + A^T) / 2``, 9 floats
    row-major.

    Checked on plain floats (this runs four times per estimate): positive
    semi-definite iff every principal minor is >= 0 (here within a relative
    round-off tolerance).
    """
    a = np.asarray(x, dtype=float)
    if a.shape != (3, 3):
        raise InputError(f"{name} must be a (3, 3) array, got shape {a.shape}")
    c = a.ravel().tolist()
    c00, c01, c02, c10, c11, c12, c20, c21, c22 = c
    if not math.isfinite(sum(c)):
        raise InputError(f"{name} must be finite")  # a NaN or inf makes the sum non-finite
    scale = max(1e-300, max(c), -min(c))      # the largest magnitude
    tol = 1e-9 * scale
    if max(abs(c01 - c10), abs(c02 - c20), abs(c12 - c21)) > tol:
        raise InputError(f"{name} must be symmetric")
    m01, m02, m12 = c00 * c11 - c01 * c10, c00 * c22 - c02 * c20, c11 * c22 - c12 * c21
    det = c00 * m12 - c01 * (c10 * c22 - c12 * c20) + c02 * (c10 * c21 - c11 * c20)
    if min(c00, c11, c22) < -tol or min(m01, m02, m12) < -tol * scale \
            or det < -tol * scale * scale:
        raise InputError(f"{name} must be positive semi-definite")
    s01, s02, s12 = 0.5 * (c01 + c10), 0.5 * (c02 + c20), 0.5 * (c12 + c21)
    return (c00, s01, s02, s01, c11, s12, s02, s12, c22)


def _matmul(a: tuple, b: tuple) -> tuple[float, ...]:
    """``A B`` of two 3x3 matrices given as 9 floats row-major (plain floats: these run on
    every estimate sent, where numpy's per-call overhead is most of the cost)."""
    a0, a1, a2, a3, a4, a5, a6, a7, a8 = a
    b0, b1, b2, b3, b4, b5, b6, b7, b8 = b
    return (a0 * b0 + a1 * b3 + a2 * b6, a0 * b1 + a1 * b4 + a2 * b7, a0 * b2 + a1 * b5 + a2 * b8,
            a3 * b0 + a4 * b3 + a5 * b6, a3 * b1 + a4 * b4 + a5 * b7, a3 * b2 + a4 * b5 + a5 * b8,
            a6 * b0 + a7 * b3 + a8 * b6, a6 * b1 + a7 * b4 + a8 * b7, a6 * b2 + a7 * b5 + a8 * b8)


def _congruence(a: tuple, p: tuple) -> tuple[float, ...]:
    """``A P A^T`` (9 floats row-major), evaluated as ``(A P) A^T``."""
    b0, b1, b2, b3, b4, b5, b6, b7, b8 = _matmul(a, p)
    a0, a1, a2, a3, a4, a5, a6, a7, a8 = a
    return (b0 * a0 + b1 * a1 + b2 * a2, b0 * a3 + b1 * a4 + b2 * a5, b0 * a6 + b1 * a7 + b2 * a8,
            b3 * a0 + b4 * a1 + b5 * a2, b3 * a3 + b4 * a4 + b5 * a5, b3 * a6 + b4 * a7 + b5 * a8,
            b6 * a0 + b7 * a1 + b8 * a2, b6 * a3 + b7 * a4 + b8 * a5, b6 * a6 + b7 * a7 + b8 * a8)


def _transpose(a: tuple) -> tuple[float, ...]:
    return (a[0], a[3], a[6], a[1], a[4], a[7], a[2], a[5], a[8])


def _mat(flat: tuple) -> np.ndarray:
    return np.array(flat).reshape(3, 3)


@dataclass(frozen=True)
class NavEstimate:
    """One navigation solution to send to the autopilot.

    Attributes
    ----------
    t_s : swarm time of the solution, s (>= 0: MAVLink timestamps are unsigned).
    p_n : (3,) position in n (NED at the swarm origin), m.
    v_n : (3,) velocity relative to the Earth, resolved in n, m/s.
    q_nb : (4,) attitude quaternion [w, x, y, z] (b to n).
    w_ib_b : (3,) bias-corrected body angular rate, rad/s. MAVLink's angular
        speeds are sent from it; it differs from the rate relative to n by the
        Earth rate (<= 7.3e-5 rad/s), far below a MEMS gyro's bias, which is
        also what the autopilots' own rate estimates contain.
    P_pos_n : (3, 3) position error covariance in n, m^2.
    P_vel_n : (3, 3) velocity error covariance in n, (m/s)^2.
    P_att_n : (3, 3) covariance of the small attitude error dtheta resolved in n, rad^2.
    P_w_b : (3, 3) angular-rate error covariance in b, (rad/s)^2 (the gyro-bias covariance).
    reset_counter : filter resets and aiding-source jumps so far (sent modulo 256).
    aiding : active aiding kind ("laser", "radio", ...) or "none".
    since_fix_s : time since the last fused fix, s (``inf`` if none yet).
    C_nb : (3, 3) DCM of ``q_nb`` (derived).
    """

    t_s: float
    p_n: np.ndarray
    v_n: np.ndarray
    q_nb: np.ndarray
    w_ib_b: np.ndarray
    P_pos_n: np.ndarray
    P_vel_n: np.ndarray
    P_att_n: np.ndarray
    P_w_b: np.ndarray
    reset_counter: int
    aiding: str
    since_fix_s: float
    C_nb: np.ndarray = field(init=False, repr=False, compare=False)
    # Row-major floats of C_nb and of the four covariances, for the message encoders.
    _C: tuple = field(init=False, repr=False, compare=False)
    _P: tuple = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        t = float(self.t_s)
        if not math.isfinite(t) or t < 0.0:
            raise InputError(f"t_s must be finite and >= 0, got {self.t_s!r}")
        p, v, w_b = _vec(self.p_n, "p_n"), _vec(self.v_n, "v_n"), _vec(self.w_ib_b, "w_ib_b")
        qw, qx, qy, qz = _vec(self.q_nb, "q_nb", 4)
        norm = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        if abs(norm - 1.0) > 1e-6:
            raise InputError(f"q_nb must be a unit quaternion, got norm {norm}")
        if qw < 0.0:       # one canonical sign: non-negative scalar part
            norm = -norm
        q = (qw / norm, qx / norm, qy / norm, qz / norm)
        P = (_cov(self.P_pos_n, "P_pos_n"), _cov(self.P_vel_n, "P_vel_n"),
             _cov(self.P_att_n, "P_att_n"), _cov(self.P_w_b, "P_w_b"))
        if isinstance(self.reset_counter, bool) or int(self.reset_counter) != self.reset_counter \
                or self.reset_counter < 0:
            raise InputError(f"reset_counter must be an int >= 0, got {self.reset_counter!r}")
        if not isinstance(self.aiding, str) or not self.aiding:
            raise InputError(f"aiding must be a non-empty str, got {self.aiding!r}")
        s = float(self.since_fix_s)
        if math.isnan(s) or s < 0.0:
            raise InputError(f"since_fix_s must be >= 0 (inf if never), got {self.since_fix_s!r}")
        C = quat_to_dcm_tuple(q)
        # Frozen: the fields are written once, here, straight into the instance dict.
        self.__dict__.update(
            t_s=t, p_n=np.array(p), v_n=np.array(v), q_nb=np.array(q), w_ib_b=np.array(w_b),
            P_pos_n=_mat(P[0]), P_vel_n=_mat(P[1]), P_att_n=_mat(P[2]), P_w_b=_mat(P[3]),
            reset_counter=int(self.reset_counter), since_fix_s=s, C_nb=_mat(C), _C=C, _P=P)

    @property
    def aided(self) -> bool:
        """True while an aiding source is active."""
        return self.aiding != _NO_FIX

    @classmethod
    def from_ekf(cls, ekf, t_s: float | None = None, w_ib_b=None, aiding: str = "none",
                 since_fix_s: float = math.inf, reset_counter: int | None = None) -> NavEstimate:
        """Snapshot an `InsEkf` (``p_n, v_n, q_nb``, ``P`` with the 15 core states first,
        ``reset_count``).

        The covariance blocks are taken by the EKF's named error-state slices
        (P_ID, V_ID, PHI_ID, BG_ID; PHI_ID is the attitude error resolved in n,
        ``C_nb = exp([phi x]) C^_nb``). ``t_s`` defaults to ``ekf.t``;
        ``w_ib_b`` (rad/s) defaults to the newest gyro sample minus the EKF's
        gyro bias estimate; ``reset_counter`` to ``ekf.reset_count``.
        """
        P = np.asarray(ekf.P, dtype=float)
        if P.ndim != 2 or P.shape[0] != P.shape[1] or P.shape[0] < N_STATES:
            raise InputError(f"ekf.P must be square with at least {N_STATES} states, "
                             f"got {P.shape}")
        if w_ib_b is None:
            if ekf.last_imu is None:
                raise InputError("w_ib_b not given and the EKF has no IMU sample yet")
            (wx, wy, wz), (bx, by, bz) = ekf.last_imu[0], ekf.gyro_bias_rad_s.tolist()
            w_ib_b = [wx - bx, wy - by, wz - bz]
        return cls(
            t_s=ekf.t if t_s is None else t_s, p_n=ekf.p_n, v_n=ekf.v_n, q_nb=ekf.q_nb,
            w_ib_b=w_ib_b, P_pos_n=P[P_ID, P_ID], P_vel_n=P[V_ID, V_ID],
            P_att_n=P[PHI_ID, PHI_ID], P_w_b=P[BG_ID, BG_ID],
            reset_counter=ekf.reset_count if reset_counter is None else reset_counter,
            aiding=aiding, since_fix_s=since_fix_s,
        )


def euler_jacobian_n(C_nb: np.ndarray) -> np.ndarray:
    """Jacobian (3, 3) of [roll, pitch, yaw] with respect to a small rotation resolved in n.

    With the true attitude ``C_nb' = (I + [dtheta_n x]) C_nb``, the same
    rotation resolved in b is ``dtheta_b = C_bn dtheta_n`` and the z-y-x Euler
    angles change by ``E^-1 dtheta_b``, where ``E`` maps Euler-angle rates to
    body rates, ``w_b = E [roll', pitch', yaw']`` (the standard Euler-rate
    kinematics), so

        J = E^-1 C_bn,  E^-1 = [[1, sin(r) tan(p), cos(r) tan(p)],
                                [0, cos(r),        -sin(r)      ],
                                [0, sin(r)/cos(p),  cos(r)/cos(p)]].

    The sign convention of dtheta does not matter for a covariance
    ``J P J^T``. Singular at pitch = +-90 deg (the Euler angles are).
    """
    return _mat(_euler_jacobian(tuple(np.asarray(C_nb, dtype=float).ravel().tolist())))


def _euler_jacobian(C: tuple) -> tuple[float, ...]:
    """`euler_jacobian_n` of ``C_nb`` given as 9 floats row-major; 9 floats row-major."""
    r = math.atan2(C[7], C[8])
    p = -math.asin(min(1.0, max(-1.0, C[6])))
    sr, cr, tp, cp = math.sin(r), math.cos(r), math.tan(p), math.cos(p)
    return _matmul((1.0, sr * tp, cr * tp, 0.0, cr, -sr, 0.0, sr / cp, cr / cp), _transpose(C))


def euler_covariance(C_nb: np.ndarray, P_att_n: np.ndarray) -> np.ndarray:
    """Covariance (3, 3) of [roll, pitch, yaw], rad^2, from that of dtheta_n: ``J P J^T``."""
    return _mat(_euler_covariance(_flat9(C_nb), _flat9(P_att_n)))


def _euler_covariance(C: tuple, P_att: tuple) -> tuple[float, ...]:
    return _congruence(_euler_jacobian(C), P_att)


def body_velocity_covariance(C_nb: np.ndarray, v_n: np.ndarray, P_vel_n: np.ndarray,
                             P_att_n: np.ndarray) -> np.ndarray:
    """Covariance (3, 3) of ``v_b = C_bn v_n``, (m/s)^2.

    To first order ``dv_b = C_bn (dv_n + [v_n x] dtheta_n)``; the velocity and
    attitude errors are taken as uncorrelated (the estimate carries no cross
    block), so ``P_vb = C_bn (P_vn + [v_n x] P_att [v_n x]^T) C_nb``.
    """
    return _mat(_body_velocity_covariance(_flat9(C_nb), np.asarray(v_n, dtype=float).tolist(),
                                          _flat9(P_vel_n), _flat9(P_att_n)))


def _body_velocity_covariance(C: tuple, v_n, P_vel: tuple, P_att: tuple) -> tuple[float, ...]:
    x, y, z = v_n
    S = (0.0, -z, y, z, 0.0, -x, -y, x, 0.0)     # [v_n x]
    inner = tuple(map(float.__add__, P_vel, _congruence(S, P_att)))
    return _congruence(_transpose(C), inner)


def _flat9(A) -> tuple[float, ...]:
    return tuple(np.asarray(A, dtype=float).ravel().tolist())


_TRIU_6 = np.triu_indices(6)


def upper_triangle_21(P6: np.ndarray) -> list[float]:
    """Row-major upper triangle (21,) of a 6x6 matrix, as ODOMETRY/VISION_POSITION_ESTIMATE want.

    "first six entries are the first ROW, next five entries are the second
    ROW, etc." (MAVLink common.xml, ODOMETRY.pose_covariance).
    """
    P6 = np.asarray(P6, dtype=float)
    if P6.shape != (6, 6):
        raise InputError(f"covariance must be (6, 6), got {P6.shape}")
    return P6[_TRIU_6].tolist()
