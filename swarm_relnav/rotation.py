"""Rotations: quaternions, direction cosine matrices, Euler angles, rotation vectors.

One convention throughout (see the package docstring):

- ``C_ab`` takes vectors resolved in frame b to frame a: ``x_a = C_ab @ x_b``.
- ``q_ab = [w, x, y, z]`` is the unit quaternion of the same rotation, Hamilton
  product, scalar first, so ``x_a = q_ab * x_b * conj(q_ab)`` and
  ``q_ac = quat_mul(q_ab, q_bc)`` matches ``C_ac = C_ab @ C_bc``.
- Euler angles are the aerospace z-y-x sequence (yaw psi, pitch theta, roll phi):
  ``C_nb = Rz(psi) @ Ry(theta) @ Rx(phi)`` (Groves 2013, eq. 2.22 transposed to C_nb).
- A rotation vector ``rv`` (axis times angle, rad) maps to a rotation by the
  exponential map ``C = exp(skew(rv))`` (Rodrigues, Groves eq. 2.39).

The array functions take and return numpy arrays and do not modify their inputs.
The ``*_tuple`` functions are the same equations on plain floats, for the
per-sample loops (`swarm_relnav.ins`, `swarm_relnav.ekf`); the array versions
call them, so each equation exists once.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "skew",
    "quat_mul",
    "quat_mul_tuple",
    "quat_conj",
    "quat_normalize",
    "quat_to_dcm",
    "quat_to_dcm_tuple",
    "dcm_to_quat",
    "rotvec_to_quat",
    "rotvec_to_quat_tuple",
    "quat_to_rotvec",
    "rotvec_to_dcm",
    "dcm_to_rotvec",
    "euler_to_dcm",
    "dcm_to_euler",
    "euler_to_quat",
    "quat_to_euler",
    "rot_x",
    "rot_y",
    "rot_z",
    "orthonormalize",
]

#: Rotation angle below which `rotvec_to_quat_tuple` uses its Taylor series, rad.
_SMALL_ANGLE_RAD = 1e-4
_SMALL_ANGLE2_RAD2 = 1e-8      # its square, as the series test compares squared angles


def skew(v: np.ndarray) -> np.ndarray:
    """Skew-symmetric (cross-product) matrix: ``skew(a) @ b == cross(a, b)``.

    Parameters
    ----------
    v : (3,) array
    """
    x, y, z = v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def quat_mul_tuple(p, q) -> tuple[float, float, float, float]:
    """Hamilton product ``p * q`` of quaternions ``[w, x, y, z]``, on floats.

    The one implementation of the product: the INS and the filter call it once per
    IMU sample, where a tuple of floats costs a fraction of a numpy array.
    """
    pw, px, py, pz = p
    qw, qx, qy, qz = q
    return (
        pw * qw - px * qx - py * qy - pz * qz,
        pw * qx + px * qw + py * qz - pz * qy,
        pw * qy - px * qz + py * qw + pz * qx,
        pw * qz + px * qy - py * qx + pz * qw,
    )


def quat_mul(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton product ``p * q`` of quaternions ``[w, x, y, z]`` (`quat_mul_tuple`), (4,)."""
    return np.array(quat_mul_tuple(p, q))


def quat_conj(q: np.ndarray) -> np.ndarray:
    """Conjugate (inverse of a unit quaternion)."""
    return np.array([q[0], -q[1], -q[2], -q[3]])


def quat_normalize(q: np.ndarray) -> np.ndarray:
    """Unit quaternion with non-negative scalar part (one canonical sign)."""
    q = np.asarray(q, dtype=float)
    n = np.linalg.norm(q)
    if not np.isfinite(n) or n == 0.0:
        raise ValueError("quaternion has zero or non-finite norm")
    q = q / n
    return -q if q[0] < 0.0 else q


def quat_rotate_tuple(q, x: float, y: float, z: float) -> tuple[float, float, float]:
    """``C_ab v`` for the unit quaternion ``q_ab`` and ``v = (x, y, z)``, without the DCM:
    ``v + 2w (u × v) + 2 u × (u × v)`` with ``q = [w, u]`` (the strapdown loop's scalar form)."""
    qw, qx, qy, qz = q
    ux = 2.0 * (qy * z - qz * y)
    uy = 2.0 * (qz * x - qx * z)
    uz = 2.0 * (qx * y - qy * x)
    return (x + qw * ux + (qy * uz - qz * uy),
            y + qw * uy + (qz * ux - qx * uz),
            z + qw * uz + (qx * uy - qy * ux))


def quat_to_dcm_tuple(q) -> tuple[float, ...]:
    """The DCM ``C_ab`` of the unit quaternion ``q_ab`` (Groves eq. 2.34), 9 floats row-major.

    The one implementation of the conversion (the filter's per-sample transition
    matrix needs its nine entries as floats).
    """
    w, x, y, z = q
    return (
        1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
    )


def quat_to_dcm(q: np.ndarray) -> np.ndarray:
    """DCM ``C_ab`` (3, 3) of the unit quaternion ``q_ab`` (`quat_to_dcm_tuple`)."""
    return np.array(quat_to_dcm_tuple(q)).reshape(3, 3)


def dcm_to_quat(C: np.ndarray) -> np.ndarray:
    """Unit quaternion ``q_ab`` of the DCM ``C_ab`` (Shepperd's method, robust for all angles)."""
    C = np.asarray(C, dtype=float)
    tr = C[0, 0] + C[1, 1] + C[2, 2]
    cands = np.array([tr, C[0, 0], C[1, 1], C[2, 2]])
    k = int(np.argmax(cands))
    if k == 0:
        w = 0.5 * np.sqrt(1.0 + tr)
        s = 0.25 / w
        q = [w, (C[2, 1] - C[1, 2]) * s, (C[0, 2] - C[2, 0]) * s, (C[1, 0] - C[0, 1]) * s]
    elif k == 1:
        x = 0.5 * np.sqrt(1.0 + 2 * C[0, 0] - tr)
        s = 0.25 / x
        q = [(C[2, 1] - C[1, 2]) * s, x, (C[0, 1] + C[1, 0]) * s, (C[0, 2] + C[2, 0]) * s]
    elif k == 2:
        y = 0.5 * np.sqrt(1.0 + 2 * C[1, 1] - tr)
        s = 0.25 / y
        q = [(C[0, 2] - C[2, 0]) * s, (C[0, 1] + C[1, 0]) * s, y, (C[1, 2] + C[2, 1]) * s]
    else:
        z = 0.5 * np.sqrt(1.0 + 2 * C[2, 2] - tr)
        s = 0.25 / z
        q = [(C[1, 0] - C[0, 1]) * s, (C[0, 2] + C[2, 0]) * s, (C[1, 2] + C[2, 1]) * s, z]
    return quat_normalize(np.array(q))


def rotvec_to_quat_tuple(x: float, y: float, z: float) -> tuple[float, float, float, float]:
    """Quaternion of the rotation vector ``(x, y, z)`` (rad), exact (Groves eq. 2.40), on floats.

    Below `_SMALL_ANGLE_RAD` the Taylor series of ``cos(a/2)`` and ``sin(a/2)/a``
    (error ``O(a^6)``) replaces the division by the angle. The one implementation:
    the INS calls it twice per IMU sample.
    """
    a2 = x * x + y * y + z * z
    if a2 < _SMALL_ANGLE2_RAD2:
        c = 1.0 - a2 / 8.0 + a2 * a2 / 384.0
        s = 0.5 - a2 / 48.0
    else:
        a = math.sqrt(a2)
        c = math.cos(0.5 * a)
        s = math.sin(0.5 * a) / a
    return (c, s * x, s * y, s * z)


def rotvec_to_quat(rv: np.ndarray) -> np.ndarray:
    """Quaternion (4,) of the rotation vector ``rv`` (3,), rad (`rotvec_to_quat_tuple`)."""
    x, y, z = np.asarray(rv, dtype=float).tolist()
    return np.array(rotvec_to_quat_tuple(x, y, z))


def quat_to_rotvec(q: np.ndarray) -> np.ndarray:
    """Rotation vector (rad, angle in [0, pi]) of a unit quaternion."""
    q = quat_normalize(q)
    s = np.sqrt(q[1:] @ q[1:])
    angle = 2.0 * np.arctan2(s, q[0])
    if s < 1e-12:
        return 2.0 * q[1:]
    return q[1:] * (angle / s)


def rotvec_to_dcm(rv: np.ndarray) -> np.ndarray:
    """DCM of the rotation vector ``rv`` (rad), Rodrigues' formula."""
    return quat_to_dcm(rotvec_to_quat(rv))


def dcm_to_rotvec(C: np.ndarray) -> np.ndarray:
    """Rotation vector (rad) of a DCM."""
    return quat_to_rotvec(dcm_to_quat(C))


def rot_x(a: float) -> np.ndarray:
    """Elementary rotation about x by ``a`` rad (``C @ e_y`` turns towards z)."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    """Elementary rotation about y by ``a`` rad (``C @ e_z`` turns towards x)."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    """Elementary rotation about z by ``a`` rad (``C @ e_x`` turns towards y)."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def euler_to_dcm(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """``C_nb`` from z-y-x Euler angles (rad): ``Rz(yaw) @ Ry(pitch) @ Rx(roll)``."""
    return rot_z(yaw) @ rot_y(pitch) @ rot_x(roll)


def dcm_to_euler(C_nb: np.ndarray) -> np.ndarray:
    """``[roll, pitch, yaw]`` (rad) of ``C_nb``; pitch in [-pi/2, pi/2], yaw in (-pi, pi]."""
    roll = np.arctan2(C_nb[2, 1], C_nb[2, 2])
    pitch = -np.arcsin(np.clip(C_nb[2, 0], -1.0, 1.0))
    yaw = np.arctan2(C_nb[1, 0], C_nb[0, 0])
    return np.array([roll, pitch, yaw])


def euler_to_quat(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """``q_nb`` from z-y-x Euler angles (rad)."""
    return dcm_to_quat(euler_to_dcm(roll, pitch, yaw))


def quat_to_euler(q_nb: np.ndarray) -> np.ndarray:
    """``[roll, pitch, yaw]`` (rad) of ``q_nb``."""
    return dcm_to_euler(quat_to_dcm(q_nb))


def orthonormalize(C: np.ndarray) -> np.ndarray:
    """Nearest proper rotation matrix to ``C`` (SVD projection)."""
    u, _, vt = np.linalg.svd(C)
    d = np.sign(np.linalg.det(u @ vt))
    return u @ np.diag([1.0, 1.0, d]) @ vt
