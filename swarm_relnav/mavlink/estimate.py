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
from ..rotation import quat_normalize, quat_to_dcm, skew

__all__ = [
    "NavEstimate",
    "euler_jacobian_n",
    "euler_covariance",
    "body_velocity_covariance",
    "upper_triangle_21",
]

_NO_FIX = "none"


def _vec(x, name: str, n: int = 3) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.shape != (n,) or not math.isfinite(sum(a.tolist())):  # a NaN or inf makes the sum one
        raise InputError(f"{name} must be a finite ({n},) array, got {x!r}")
    return a


def _cov(x, name: str) -> np.ndarray:
    """Validated symmetric PSD 3x3 covariance, returned as its symmetric part ``(A + A^T) / 2``.

    Checked on plain floats (this runs four times per estimate): positive
    semi-definite iff every principal minor is >= 0 (here within a relative
    round-off tolerance).
    """
    a = np.asarray(x, dtype=float)
    if a.shape != (3, 3):
        raise InputError(f"{name} must be a (3, 3) array, got shape {a.shape}")
    (c00, c01, c02), (c10, c11, c12), (c20, c21, c22) = a.tolist()
    if not math.isfinite(c00 + c01 + c02 + c10 + c11 + c12 + c20 + c21 + c22):
        raise InputError(f"{name} must be finite")  # a NaN or inf makes the sum non-finite
    scale = max(1e-300, abs(c00), abs(c01), abs(c02), abs(c10), abs(c11), abs(c12), abs(c20),
                abs(c21), abs(c22))
    tol = 1e-9 * scale
    if max(abs(c01 - c10), abs(c02 - c20), abs(c12 - c21)) > tol:
        raise InputError(f"{name} must be symmetric")
    m01, m02, m12 = c00 * c11 - c01 * c10, c00 * c22 - c02 * c20, c11 * c22 - c12 * c21
    det = c00 * m12 - c01 * (c10 * c22 - c12 * c20) + c02 * (c10 * c21 - c11 * c20)
    if min(c00, c11, c22) < -tol or min(m01, m02, m12) < -tol * scale \
            or det < -tol * scale * scale:
        raise InputError(f"{name} must be positive semi-definite")
    s01, s02, s12 = 0.5 * (c01 + c10), 0.5 * (c02 + c20), 0.5 * (c12 + c21)
    return np.array([[c00, s01, s02], [s01, c11, s12], [s02, s12, c22]])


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

    def __post_init__(self) -> None:
        t = float(self.t_s)
        if not math.isfinite(t) or t < 0.0:
            raise InputError(f"t_s must be finite and >= 0, got {self.t_s!r}")
        object.__setattr__(self, "t_s", t)
        for name in ("p_n", "v_n", "w_ib_b"):
            object.__setattr__(self, name, _vec(getattr(self, name), name))
        q = _vec(self.q_nb, "q_nb", 4)
        w, x, y, z = q.tolist()
        norm = math.sqrt(w * w + x * x + y * y + z * z)
        if abs(norm - 1.0) > 1e-6:
            raise InputError(f"q_nb must be a unit quaternion, got norm {norm}")
        object.__setattr__(self, "q_nb", quat_normalize(q))
        object.__setattr__(self, "C_nb", quat_to_dcm(self.q_nb))
        for name in ("P_pos_n", "P_vel_n", "P_att_n", "P_w_b"):
            object.__setattr__(self, name, _cov(getattr(self, name), name))
        if isinstance(self.reset_counter, bool) or int(self.reset_counter) != self.reset_counter \
                or self.reset_counter < 0:
            raise InputError(f"reset_counter must be an int >= 0, got {self.reset_counter!r}")
        object.__setattr__(self, "reset_counter", int(self.reset_counter))
        if not isinstance(self.aiding, str) or not self.aiding:
            raise InputError(f"aiding must be a non-empty str, got {self.aiding!r}")
        s = float(self.since_fix_s)
        if math.isnan(s) or s < 0.0:
            raise InputError(f"since_fix_s must be >= 0 (inf if never), got {self.since_fix_s!r}")
        object.__setattr__(self, "since_fix_s", s)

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
            w_ib_b = np.asarray(ekf.last_imu[0], dtype=float) - ekf.gyro_bias_rad_s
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
    c = C_nb.tolist()  # plain floats: this runs on every ODOMETRY tick
    r = math.atan2(c[2][1], c[2][2])
    p = -math.asin(min(1.0, max(-1.0, c[2][0])))
    sr, cr, tp, cp = math.sin(r), math.cos(r), math.tan(p), math.cos(p)
    E_inv = np.array([[1.0, sr * tp, cr * tp], [0.0, cr, -sr], [0.0, sr / cp, cr / cp]])
    return E_inv @ C_nb.T


def euler_covariance(C_nb: np.ndarray, P_att_n: np.ndarray) -> np.ndarray:
    """Covariance (3, 3) of [roll, pitch, yaw], rad^2, from that of dtheta_n: ``J P J^T``."""
    J = euler_jacobian_n(C_nb)
    return J @ P_att_n @ J.T


def body_velocity_covariance(C_nb: np.ndarray, v_n: np.ndarray, P_vel_n: np.ndarray,
                             P_att_n: np.ndarray) -> np.ndarray:
    """Covariance (3, 3) of ``v_b = C_bn v_n``, (m/s)^2.

    To first order ``dv_b = C_bn (dv_n + [v_n x] dtheta_n)``; the velocity and
    attitude errors are taken as uncorrelated (the estimate carries no cross
    block), so ``P_vb = C_bn (P_vn + [v_n x] P_att [v_n x]^T) C_nb``.
    """
    S = skew(v_n)
    return C_nb.T @ (P_vel_n + S @ P_att_n @ S.T) @ C_nb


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
