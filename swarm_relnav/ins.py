"""Strapdown inertial navigation in the Earth-fixed tangent-plane frame n.

Mechanisation (Groves section 5.5, local tangent-plane equations; attitude and
velocity integration after Savage, "Strapdown Inertial Navigation Integration
Algorithm Design", JGCD 21(1), 1998):

- attitude  ``q_nb(k) = q(-w_ie_n T) * q_nb(k-1) * q(phi_b)``, with the
  rotation vector ``phi_b = alpha + (T^2 / 12) w0 x w1`` (the coning term of
  two rate samples under linear interpolation), ``alpha = (w0 + w1) T / 2``;
- velocity  ``v(k) = v(k-1) + C_nb(k-1) dv_b - 0.5 T w_ie_n x (C_nb dv_b)
  + (g_n(p) - 2 w_ie_n x v) T``, where ``dv_b`` is the specific-force
  integral resolved in b(k-1), including the rotation and sculling terms
  ``integral theta(tau) x f(tau) dtau`` evaluated exactly for linearly
  interpolated rate and specific-force samples;
- position  trapezoidal, ``p(k) = p(k-1) + (v(k-1) + v(k)) T / 2``.

The frame n rotates with the Earth (``w_in = w_ie``) and has no transport
rate. Gravity is `swarm_relnav.earth.LinearGravity`, exact to 3e-7 m/s^2
within 1 km of the origin.

The per-sample step works on plain Python floats: for 3-vectors that is
several times faster than numpy, and this loop runs at up to 2460 Hz per UAV.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .earth import LinearGravity, Origin
from .errors import InputError
from .rotation import quat_mul_tuple, quat_rotate_tuple, rotvec_to_quat_tuple

__all__ = [
    "NominalState", "InsState", "NavigationOutputs", "Strapdown", "strapdown_step",
    "gravity_tuples", "vec3", "check_imu_sample", "unit_quaternion",
]

class NominalState(NamedTuple):
    """The nominal (whole-state) navigation solution, as float tuples.

    ``p_n`` (3, m) and ``v_n`` (3, m/s) in n, ``q_nb`` (4, ``[w, x, y, z]``, body to
    n), and the sensor biases removed from every IMU sample before the
    mechanisation, ``ba_b`` (3, m/s^2) and ``bg_b`` (3, rad/s), in b. ``aux``: the
    nominal values of any error-state blocks after the 15 core ones, flat in layout
    order (`swarm_relnav.ekf.state.StateLayout`; empty for the core filter).

    An immutable record: a NamedTuple rather than a frozen dataclass because one is
    built per IMU sample, and a NamedTuple is made at well under half the cost.
    """

    p_n: tuple[float, float, float]
    v_n: tuple[float, float, float]
    q_nb: tuple[float, float, float, float]
    ba_b: tuple[float, float, float] = (0.0, 0.0, 0.0)
    bg_b: tuple[float, float, float] = (0.0, 0.0, 0.0)
    aux: tuple[float, ...] = ()


@dataclass(frozen=True)
class InsState:
    """Inertial navigation solution at time ``t`` (s): ``p_n`` (m), ``v_n`` (m/s), ``q_nb``."""

    t: float
    p_n: np.ndarray
    v_n: np.ndarray
    q_nb: np.ndarray


# Builds a NominalState from all six fields in order without the keyword handling of
# NominalState(...): the mechanisation makes one per IMU sample.
_tuple_new = tuple.__new__


def vec3(x, name: str) -> tuple[float, float, float]:
    """A finite 3-vector as a float tuple; `InputError` naming ``name`` otherwise."""
    try:
        a, b, c = x.tolist() if type(x) is np.ndarray else x
        a, b, c = float(a), float(b), float(c)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be a 3-vector of numbers, got {x!r}") from exc
    s = a + b + c
    # s - s is 0 unless s is NaN or infinite: one test per sample in the common case; the
    # three-way test tells an overflow of the sum from a component that is not finite.
    if s - s != 0.0 and not (math.isfinite(a) and math.isfinite(b) and math.isfinite(c)):
        raise InputError(f"{name} must be finite, got {(a, b, c)}")
    return a, b, c


def check_imu_sample(t: float, t_last: float, w_ib_b, f_b) -> tuple[float, tuple, tuple]:
    """Validate one IMU sample; returns ``(t, w, f)`` as floats or raises `InputError`."""
    t = float(t)
    if not math.isfinite(t):
        raise InputError(f"IMU time must be finite, got {t}")
    if t <= t_last:
        raise InputError(f"IMU time must increase: got t={t!r} after t={t_last!r}")
    return t, vec3(w_ib_b, "w_ib_b"), vec3(f_b, "f_b")


def strapdown_step(
    nom: NominalState,
    w0: tuple,
    f0: tuple,
    w1: tuple,
    f1: tuple,
    T: float,
    w_ie_n: tuple,
    gravity: tuple,
    q_ie: tuple | None = None,
) -> tuple[NominalState, tuple]:
    """Advance the nominal state over one interval of length ``T`` (s).

    Parameters
    ----------
    nom : the state at the start; its biases ``ba_b``, ``bg_b`` are removed from the
        samples and carried over unchanged.
    w0, f0, w1, f1 : measured ``w_ib_b`` (rad/s) and ``f_b`` (m/s^2), in b, at the
        start and end of the interval.
    w_ie_n : Earth rate in n.
    gravity : ``(g0_n, G_nn)`` of a `LinearGravity` as float tuples, 3 and 9 long
        (`gravity_tuples`).
    q_ie : the quaternion of the rotation vector ``-w_ie_n T`` (computed when None;
        callers with a steady rate pass it in).

    Returns
    -------
    the new `NominalState`, and the specific force in n at mid-interval (m/s^2),
    which the error-state propagation needs.
    """
    p_n, v_n, q_nb, ba_b, bg_b, aux = nom
    px, py, pz = p_n
    vx, vy, vz = v_n
    abx, aby, abz = ba_b
    gbx, gby, gbz = bg_b
    ax, ay, az = w0[0] - gbx, w0[1] - gby, w0[2] - gbz
    bx, by, bz = w1[0] - gbx, w1[1] - gby, w1[2] - gbz
    cx, cy, cz = f0[0] - abx, f0[1] - aby, f0[2] - abz
    ex, ey, ez = f1[0] - abx, f1[1] - aby, f1[2] - abz
    hT = 0.5 * T
    T2 = T * T
    # Attitude increment: alpha + coning (T^2/12) w0 x w1 (Savage eq. 36, two samples).
    k = T2 / 12.0
    phx = (ax + bx) * hT + k * (ay * bz - az * by)
    phy = (ay + by) * hT + k * (az * bx - ax * bz)
    phz = (az + bz) * hT + k * (ax * by - ay * bx)
    # Specific-force integral in b(k-1): trapezoid plus the exact rotation and
    # sculling integral of theta x f for linear w and f:
    # T^2 (w0 x f0 / 2 + w0 x df / 3 + dw x f0 / 6 + dw x df / 8).
    dwx, dwy, dwz = bx - ax, by - ay, bz - az
    dfx, dfy, dfz = ex - cx, ey - cy, ez - cz
    # cross products
    t1x, t1y, t1z = ay * cz - az * cy, az * cx - ax * cz, ax * cy - ay * cx
    t2x, t2y, t2z = ay * dfz - az * dfy, az * dfx - ax * dfz, ax * dfy - ay * dfx
    t3x, t3y, t3z = dwy * cz - dwz * cy, dwz * cx - dwx * cz, dwx * cy - dwy * cx
    t4x, t4y, t4z = dwy * dfz - dwz * dfy, dwz * dfx - dwx * dfz, dwx * dfy - dwy * dfx
    dbx = (cx + ex) * hT + T2 * (0.5 * t1x + t2x / 3.0 + t3x / 6.0 + t4x / 8.0)
    dby = (cy + ey) * hT + T2 * (0.5 * t1y + t2y / 3.0 + t3y / 6.0 + t4y / 8.0)
    dbz = (cz + ez) * hT + T2 * (0.5 * t1z + t2z / 3.0 + t3z / 6.0 + t4z / 8.0)
    # dv_n = C_nb(k-1) dv_b
    dnx, dny, dnz = quat_rotate_tuple(q_nb, dbx, dby, dbz)
    # Rotation of n (with the Earth) over the interval: -T/2 w_ie x dv_n.
    wx, wy, wz = w_ie_n
    dnx, dny, dnz = (
        dnx - hT * (wy * dnz - wz * dny),
        dny - hT * (wz * dnx - wx * dnz),
        dnz - hT * (wx * dny - wy * dnx),
    )
    # Gravity and Coriolis at mid-interval.
    mx, my, mz = px + vx * hT, py + vy * hT, pz + vz * hT
    g0, G = gravity
    gx = g0[0] + G[0] * mx + G[1] * my + G[2] * mz
    gy = g0[1] + G[3] * mx + G[4] * my + G[5] * mz
    gz = g0[2] + G[6] * mx + G[7] * my + G[8] * mz
    vmx, vmy, vmz = vx + 0.5 * dnx + gx * hT, vy + 0.5 * dny + gy * hT, vz + 0.5 * dnz + gz * hT
    nvx = vx + dnx + (gx - 2.0 * (wy * vmz - wz * vmy)) * T
    nvy = vy + dny + (gy - 2.0 * (wz * vmx - wx * vmz)) * T
    nvz = vz + dnz + (gz - 2.0 * (wx * vmy - wy * vmx)) * T
    # Attitude: q_nb(k) = q(-w_ie T) * q_nb(k-1) * q(phi).
    r = rotvec_to_quat_tuple(phx, phy, phz)
    if q_ie is None:
        q_ie = rotvec_to_quat_tuple(-wx * T, -wy * T, -wz * T)
    q1 = quat_mul_tuple(q_ie, quat_mul_tuple(q_nb, r))
    n = 1.0 / math.sqrt(q1[0] * q1[0] + q1[1] * q1[1] + q1[2] * q1[2] + q1[3] * q1[3])
    inv_T = 1.0 / T
    return _tuple_new(NominalState, (
        (px + (vx + nvx) * hT, py + (vy + nvy) * hT, pz + (vz + nvz) * hT),
        (nvx, nvy, nvz),
        (q1[0] * n, q1[1] * n, q1[2] * n, q1[3] * n),
        ba_b, bg_b, aux,
    )), (dnx * inv_T, dny * inv_T, dnz * inv_T)


def gravity_tuples(gravity: LinearGravity) -> tuple:
    """``(g0_n, G_nn)`` of ``gravity`` as flat float tuples for `strapdown_step`."""
    return tuple(gravity.g0_n.tolist()), tuple(gravity.G_nn.ravel().tolist())


def unit_quaternion(q_nb, name: str = "q_nb") -> tuple[float, float, float, float]:
    """A unit quaternion ``[w, x, y, z]`` (norm within 1e-6 of 1) normalised, as floats.

    `InputError` naming ``name`` otherwise.
    """
    q = np.asarray(q_nb, dtype=float)
    if q.shape != (4,) or not np.all(np.isfinite(q)) or abs(np.linalg.norm(q) - 1.0) > 1e-6:
        raise InputError(f"{name} must be a unit quaternion [w, x, y, z], got {q_nb!r}")
    return tuple((q / np.linalg.norm(q)).tolist())


class NavigationOutputs:
    """``t``, ``nominal`` and ``p_n``, ``v_n``, ``q_nb`` as arrays, for a navigator.

    The class using it keeps the time of its newest IMU sample in ``_t`` (s) and its
    solution in ``_nom`` (a `NominalState`).
    """

    __slots__ = ()
    _t: float
    _nom: NominalState

    @property
    def t(self) -> float:
        """Time of the newest IMU sample, s."""
        return self._t

    @property
    def nominal(self) -> NominalState:
        """The current nominal state (immutable); ``p_n``, ``v_n``, ``q_nb`` give it as arrays."""
        return self._nom

    @property
    def p_n(self) -> np.ndarray:
        """Position in n, m."""
        return np.array(self.nominal.p_n)

    @property
    def v_n(self) -> np.ndarray:
        """Velocity in n, m/s."""
        return np.array(self.nominal.v_n)

    @property
    def q_nb(self) -> np.ndarray:
        """Attitude quaternion ``[w, x, y, z]`` (body to n)."""
        return np.array(self.nominal.q_nb)


class Strapdown(NavigationOutputs):
    """Free-inertial navigation (no aiding): the "INS only" solution.

    Parameters
    ----------
    origin_lla : (lat_deg, lon_deg, h_m) of the navigation frame's origin, or an `Origin`.
    """

    def __init__(self, origin_lla) -> None:
        self.origin = Origin.from_tuple(origin_lla)
        self._gravity = gravity_tuples(self.origin.gravity_model())
        self._w_ie_n = tuple(self.origin.earth_rate_n().tolist())
        self._nom: NominalState | None = None
        self._t = -math.inf
        self._last: tuple | None = None
        self._ba = (0.0, 0.0, 0.0)
        self._bg = (0.0, 0.0, 0.0)

    def set_bias(self, accel_bias_m_s2, gyro_bias_rad_s) -> None:
        """Constant sensor biases to remove from every sample (e.g. from ground alignment)."""
        self._ba = vec3(accel_bias_m_s2, "accel_bias_m_s2")
        self._bg = vec3(gyro_bias_rad_s, "gyro_bias_rad_s")
        if self._nom is not None:
            self._nom = self._nom._replace(ba_b=self._ba, bg_b=self._bg)

    def initialize(self, t: float, p_n, v_n, q_nb) -> None:
        """Set the solution at time ``t`` (s)."""
        q = unit_quaternion(q_nb)
        self._nom = NominalState(vec3(p_n, "p_n"), vec3(v_n, "v_n"), q, self._ba, self._bg)
        self._t = float(t)
        self._last = None

    def propagate(self, t: float, w_ib_b, f_b) -> None:
        """Integrate to the IMU sample at ``t`` (rad/s, m/s^2)."""
        if self._nom is None:
            raise InputError("Strapdown.propagate called before initialize")
        if self._last is None and t == self._t:
            _, w, f = check_imu_sample(t, -math.inf, w_ib_b, f_b)
            self._last = (w, f)
            return
        t, w, f = check_imu_sample(t, self._t, w_ib_b, f_b)
        w0, f0 = self._last if self._last is not None else (w, f)
        self._nom, _ = strapdown_step(self._nom, w0, f0, w, f, t - self._t, self._w_ie_n,
                                      self._gravity)
        self._t = t
        self._last = (w, f)

    @property
    def state(self) -> InsState:
        return InsState(self._t, self.p_n, self.v_n, self.q_nb)

