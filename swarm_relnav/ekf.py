"""15-state error-state EKF around the strapdown INS (loosely coupled).

Error state (named slices, never bare numbers)::

    P_ID   0:3    dp_n   position error in n, m
    V_ID   3:6    dv_n   velocity error in n, m/s
    PHI_ID 6:9    phi_n  attitude error, rad, resolved in n: C_nb = exp([phi x]) C^_nb
    BA_ID  9:12   dba_b  accelerometer bias error, m/s^2
    BG_ID  12:15  dbg_b  gyro bias error, rad/s

Errors are "true minus estimated". Continuous error model in the
tangent-plane frame (Groves eqs. 14.63-14.66 with the transport rate zero
and w_in = w_ie)::

    d(dp)/dt  = dv
    d(dv)/dt  = G_nn dp - 2 [w_ie x] dv - [f_n x] phi - C_nb dba - C_nb n_a
    d(phi)/dt = -[w_ie x] phi - C_nb dbg - C_nb n_g
    d(dba)/dt = w_ba,  d(dbg)/dt = w_bg

``G_nn`` is the gravity gradient (`swarm_relnav.earth.LinearGravity`). The
biases are random constants (turn-on) plus random walks whose densities
``2 sigma^2 / tau`` match the sensor's Gauss-Markov in-run bias over times
short against tau; a Gauss-Markov model in the filter would pull the
estimated turn-on bias back to zero.

Discretisation per IMU interval T (first order, as in KF-GINS):
``Phi = I + F T``, ``Qd = Qc T + (F Qc + Qc F^T) T^2 / 2`` (constant blocks
of F in the second-order term). With ``||F T|| < 0.05`` at 200 Hz and above,
the neglected terms are ``O((F T)^2)``; tests check the propagated
covariance against Van Loan's exact discretisation.
The noise maps ``C_nb n`` have isotropic densities, so ``Qc`` is diagonal
and independent of the attitude.

Updates are Joseph-form (`swarm_relnav.kalman.correct`), closed-loop: the
estimate is injected into the nominal state and the error reset to zero,
with the reset Jacobian ``G = I + [phi x] / 2`` on the attitude block
(Sola 2017, "Quaternion kinematics for the error-state Kalman filter",
section 7.2, for a globally defined attitude error).

Levelling to second order. At rest the accelerometers measure
``f_b = -g u_b + b_a`` (``u_b``: the down axis of n in b), so stationary
updates can only fit the bias to the sphere ``|m_b - b_a| = g`` around the
mean output ``m_b``: a horizontal bias looks like a tilt (Groves section 5.6).
The filter holds the sphere's tangent at the levelled estimate,
``u_b . d_ba = 0``; on the sphere a bias change ``d`` from there obeys::

    u_b . d = -|d_perp|^2 / (2 g) + O(|d|^4 / g^3),    d_perp = d - (u_b . d) u_b

With the ADIS16488's 16 mg turn-on bias (per axis) the curvature term is
0.26 mg on average and over 1 mg in 2 % of turn-ons (|b_h| > 45 mg), which a
linear filter carries into the air as a confidently wrong vertical bias.
Two terms handle it, switched by ``EkfConfig.second_order_levelling``: a
variance floor of the kind a second-order filter adds (Gelb 1974, *Applied
Optimal Estimation*, ch. 6), and keeping the estimate on the constraint
surface by projection (Simon 2010, "Kalman filtering with state constraints",
IET Control Theory Appl. 4(8), section on nonlinear constraints):

* variance: after each zero-velocity update the down-axis variance of the
  bias is kept at least the mean square of the curvature term,
  ``E[(g |phi_h|^2 / 2)^2] = (g^2 / 2) tr(P_hh^2) + (g^2 / 4) (tr P_hh)^2``,
  ``P_hh`` the horizontal attitude block (``phi_h`` ~ horizontal bias / g;
  the mean square, not the variance, as the filter's mean leaves the term's
  mean out), and that update becomes the anchor: its bias estimate and ``u_b``;
* mean: after each accepted position update the bias estimate is kept on the
  anchor's sphere: ``-|d_perp|^2 / (2 g)`` is added along the anchor's
  ``u_b``, ``d`` the bias estimate minus the anchor's (in b). It is the
  curvature of the horizontal bias change that flight (a yaw turn) reveals;
  on the ground, where position fixes hardly move the horizontal bias, it
  stays near zero. The anchor stays until the next stationary period:
  in-run bias drift (0.1 mg) moves the term by under 0.01 mg.
"""

from __future__ import annotations

import bisect
import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from .earth import Origin
from .errors import InputError
from .imu import ImuSpec
from .ins import check_imu_sample, gravity_tuples, rv_quat, strapdown_step, vec3
from .kalman import check_covariance, chol_inverse, correct, correct_blocks, gate_threshold
from .rotation import quat_to_dcm, skew

__all__ = [
    "P_ID", "V_ID", "PHI_ID", "BA_ID", "BG_ID", "N_STATES",
    "EkfConfig", "FusionResult", "InsEkf", "error_state_F",
]

P_ID = slice(0, 3)
V_ID = slice(3, 6)
PHI_ID = slice(6, 9)
BA_ID = slice(9, 12)
BG_ID = slice(12, 15)
N_STATES = 15

_I3 = np.eye(3)


@dataclass(frozen=True)
class EkfConfig:
    """Filter settings, SI units in the names.

    Attributes
    ----------
    gate_sigma : innovation gate in Gaussian-equivalent standard deviations (PX4/ArduPilot use 5).
    history_s : how far in the past a fix may lie and still be fused at its own time.
    future_tolerance_s : a fix up to this far after the newest IMU sample is extrapolated to.
    reset_after_s : a source whose fixes are all rejected this long resets the position (PX4: 1 s).
    reset_min_rejects : and at least this many consecutive rejections.
    reset_vel_std_m_s : lower bound of the velocity standard deviation after a reset.
    zupt_sigma_m_s : noise of a zero-velocity update.
    second_order_levelling : the levelling terms of the module docstring (off: first order only).
    """

    gate_sigma: float = 5.0
    history_s: float = 0.5
    future_tolerance_s: float = 0.02
    reset_after_s: float = 1.0
    reset_min_rejects: int = 3
    reset_vel_std_m_s: float = 1.0
    zupt_sigma_m_s: float = 0.02
    second_order_levelling: bool = True

    def __post_init__(self) -> None:
        for name in ("gate_sigma", "history_s", "reset_after_s", "reset_vel_std_m_s",
                     "zupt_sigma_m_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise InputError(f"EkfConfig.{name} must be finite and > 0, got {v}")
        if not self.future_tolerance_s >= 0:
            raise InputError("EkfConfig.future_tolerance_s must be >= 0")
        if self.reset_min_rejects < 1:
            raise InputError("EkfConfig.reset_min_rejects must be >= 1")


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
    reset : this fix reset the position after continuous rejection.
    """

    accepted: bool
    nis: float
    innovation: np.ndarray
    innovation_cov: np.ndarray
    test_ratio: float
    reason: str
    reset: bool = False


def error_state_F(C_nb: np.ndarray, f_n: np.ndarray, w_ie_n: np.ndarray,
                  G_nn: np.ndarray) -> np.ndarray:
    """Continuous error-state matrix F (15x15) of the model in the module docstring.

    Parameters
    ----------
    C_nb : (3, 3) attitude; f_n : (3,) specific force in n, m/s^2;
    w_ie_n : (3,) Earth rate in n, rad/s; G_nn : (3, 3) gravity gradient, 1/s^2.
    """
    F = np.zeros((N_STATES, N_STATES))
    F[P_ID, V_ID] = _I3                    # d(dp)/dt = dv
    F[V_ID, P_ID] = G_nn                   # gravity gradient
    F[V_ID, V_ID] = -2.0 * skew(w_ie_n)    # Coriolis
    F[V_ID, PHI_ID] = -skew(f_n)           # tilt error projects specific force
    F[V_ID, BA_ID] = -C_nb                 # accelerometer bias, resolved in n
    F[PHI_ID, PHI_ID] = -skew(w_ie_n)      # the frame n rotates with the Earth
    F[PHI_ID, BG_ID] = -C_nb               # gyro bias, resolved in n
    return F


class _Level:
    """The accelerometer bias sphere of the last stationary update (module docstring).

    ``ba_b``: the bias estimate then, m/s^2; ``down_b``: the down axis of n in b
    then (unit); ``applied_m_s2``: the curvature term added along it since.
    """

    __slots__ = ("ba_b", "down_b", "applied_m_s2")

    def __init__(self, ba_b: np.ndarray, down_b: np.ndarray, applied_m_s2: float) -> None:
        self.ba_b, self.down_b, self.applied_m_s2 = ba_b, down_b, applied_m_s2


class _Record:
    """One IMU step of the history: the state right after propagating to ``t``."""

    __slots__ = ("t", "nom", "ba", "bg", "P", "w", "f", "level", "meas")

    def __init__(self, t, nom, ba, bg, P, w, f, level):
        self.t, self.nom, self.ba, self.bg, self.P, self.w, self.f = t, nom, ba, bg, P, w, f
        self.level: _Level | None = level
        self.meas: list = []  # [(t, seq, kind, data)], sorted


class _RejectTracker:
    __slots__ = ("first_t", "count", "last_accept_t")

    def __init__(self) -> None:
        self.first_t: float | None = None
        self.count = 0
        self.last_accept_t: float | None = None


def _quat_dcm_tuple(q) -> np.ndarray:
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


class InsEkf:
    """Strapdown INS with a 15-state error-state EKF (DESIGN.md section 5.5).

    Parameters
    ----------
    imu : the sensor's `ImuSpec` (sets the process noise and default bias priors).
    origin_lla : ``(lat_deg, lon_deg, h_m)`` of the navigation frame, or an `Origin`.
    config : `EkfConfig`.

    Examples
    --------
    >>> ekf = InsEkf(imu=ImuSpec.adis16488(), origin_lla=(52.27, 10.53, 80.0))
    >>> ekf.initialize(0.0, [0, 0, 0], [0, 0, 0], [1, 0, 0, 0], pos_std_m=0.1,
    ...                vel_std_m_s=0.1, att_std_rad=0.01)
    >>> ekf.propagate(0.005, [0, 0, 0], [0, 0, -9.81])
    """

    def __init__(self, imu: ImuSpec, origin_lla, config: EkfConfig | None = None) -> None:
        if not isinstance(imu, ImuSpec):
            raise InputError(f"imu must be an ImuSpec, got {type(imu).__name__}")
        self.imu = imu
        self.config = config or EkfConfig()
        self.origin = Origin.from_tuple(origin_lla)
        self._gravity = gravity_tuples(self.origin.gravity_model())
        w_ie = self.origin.earth_rate_n()
        self._w_ie_n = tuple(w_ie.tolist())
        self._gate3 = gate_threshold(self.config.gate_sigma, 3)
        self._g_m_s2 = float(np.linalg.norm(self._gravity[0]))
        # Constant blocks of F; the attitude-dependent ones are written into Phi per step.
        self._F = error_state_F(np.zeros((3, 3)), np.zeros(3), w_ie,
                                self.origin.gravity_model().G_nn)
        idx = np.arange(N_STATES * N_STATES).reshape(N_STATES, N_STATES)
        self._phi_idx = np.concatenate(
            [idx[V_ID, PHI_ID].ravel(), idx[V_ID, BA_ID].ravel(), idx[PHI_ID, BG_ID].ravel()]
        )
        self._T_cached = math.nan
        self._n_steps = 0
        qc = np.zeros(N_STATES)
        qc[V_ID] = imu.accel_vrw_m_s_sqrt_s**2
        qc[PHI_ID] = imu.gyro_arw_rad_sqrt_s**2
        qc[BA_ID] = 2.0 * imu.accel_bias_instability_m_s2**2 / imu.accel_bias_corr_time_s
        qc[BG_ID] = 2.0 * imu.gyro_bias_instability_rad_s**2 / imu.gyro_bias_corr_time_s
        self._qc = qc
        self._Qc = np.diag(qc)
        self._I = np.eye(N_STATES)
        self._G = np.eye(N_STATES)
        r = PHI_ID.start
        self._g_idx = np.array([(r + i) * N_STATES + r + j
                                for i, j in ((0, 1), (0, 2), (1, 0), (1, 2), (2, 0), (2, 1))])
        self._H_pos = np.zeros((3, N_STATES))
        self._H_pos[:, P_ID] = _I3
        self._nom: tuple | None = None
        self.reset_count = 0
        self.rejected_count = 0
        self.fused_count = 0

    # ------------------------------------------------------------------ set-up
    def initialize(
        self,
        t: float,
        p_n,
        v_n,
        q_nb,
        pos_std_m=1.0,
        vel_std_m_s=0.1,
        att_std_rad=0.01,
        accel_bias_std_m_s2=None,
        gyro_bias_std_rad_s=None,
        accel_bias_m_s2=(0.0, 0.0, 0.0),
        gyro_bias_rad_s=(0.0, 0.0, 0.0),
    ) -> None:
        """Start the filter at time ``t`` (s).

        Each ``*_std`` is a scalar or a 3-vector (per axis of n, or of b for
        the biases). Bias priors default to the `ImuSpec`'s turn-on and
        in-run figures combined.
        """
        t = float(t)
        if not math.isfinite(t):
            raise InputError(f"t must be finite, got {t}")
        q = np.asarray(q_nb, dtype=float)
        if q.shape != (4,) or not np.all(np.isfinite(q)) or abs(np.linalg.norm(q) - 1.0) > 1e-6:
            raise InputError(f"q_nb must be a unit quaternion [w, x, y, z], got {q_nb!r}")
        q = q / np.linalg.norm(q)
        imu = self.imu
        if accel_bias_std_m_s2 is None:
            accel_bias_std_m_s2 = math.hypot(imu.accel_turn_on_bias_m_s2,
                                             imu.accel_bias_instability_m_s2)
        if gyro_bias_std_rad_s is None:
            gyro_bias_std_rad_s = math.hypot(imu.gyro_turn_on_bias_rad_s,
                                             imu.gyro_bias_instability_rad_s)
        stds = []
        for name, s in (("pos_std_m", pos_std_m), ("vel_std_m_s", vel_std_m_s),
                        ("att_std_rad", att_std_rad), ("accel_bias_std_m_s2", accel_bias_std_m_s2),
                        ("gyro_bias_std_rad_s", gyro_bias_std_rad_s)):
            a = np.broadcast_to(np.asarray(s, dtype=float), (3,)) if np.ndim(s) == 0 else \
                np.asarray(s, dtype=float)
            if a.shape != (3,) or not np.all(np.isfinite(a)) or np.any(a < 0):
                raise InputError(f"{name} must be a finite scalar or 3-vector >= 0, got {s!r}")
            stds.append(a)
        nom = vec3(p_n, "p_n") + vec3(v_n, "v_n") + tuple(q.tolist())
        ba = vec3(accel_bias_m_s2, "accel_bias_m_s2")
        bg = vec3(gyro_bias_rad_s, "gyro_bias_rad_s")
        self._nom, self._ba, self._bg = nom, ba, bg
        self._P = np.diag(np.concatenate(stds) ** 2)
        self._t = t
        self._t_imu = t
        self._last: tuple | None = None
        self._level: _Level | None = None
        self._hist: deque[_Record] = deque([_Record(t, nom, ba, bg, self._P, None, None, None)])
        self._hist_t: deque[float] = deque([t])
        self._meas_seq = 0
        self._rejects: dict[str, _RejectTracker] = {}
        self._zaru_sum = [0.0, 0.0, 0.0]
        self._zaru_n = 0
        self._zaru_t0 = t

    def _require_init(self) -> None:
        if self._nom is None:
            raise InputError("InsEkf used before initialize()")

    # ------------------------------------------------------------ propagation
    def propagate(self, t: float, w_ib_b, f_b) -> None:
        """Integrate the IMU sample at ``t``: ``w_ib_b`` (rad/s), ``f_b`` (m/s^2), in b.

        The interval since the previous sample is integrated with both
        samples (linear interpolation). A NaN/infinite sample or a time that
        does not increase raises `InputError` and leaves the filter unchanged.
        """
        self._require_init()
        if self._last is None and t == self._t_imu:
            _, w, f = check_imu_sample(t, -math.inf, w_ib_b, f_b)
            self._last = (w, f)
            rec = self._hist[-1]
            rec.w, rec.f = w, f
            return
        t, w, f = check_imu_sample(t, self._t_imu, w_ib_b, f_b)
        self._step(t, w, f)
        s = self._zaru_sum
        s[0] += w[0]
        s[1] += w[1]
        s[2] += w[2]
        self._zaru_n += 1
        rec = _Record(t, self._nom, self._ba, self._bg, self._P, w, f, self._level)
        hist, hist_t = self._hist, self._hist_t
        hist.append(rec)
        hist_t.append(t)
        horizon = t - self.config.history_s
        while len(hist_t) > 2 and hist_t[1] <= horizon:
            hist.popleft()
            hist_t.popleft()

    def _step(self, t: float, w: tuple, f: tuple) -> None:
        """One mechanisation and covariance step from the current state to ``t``."""
        T = t - self._t_imu
        ba, bg = self._ba, self._bg
        w0, f0 = self._last if self._last is not None else (w, f)
        w0c = (w0[0] - bg[0], w0[1] - bg[1], w0[2] - bg[2])
        f0c = (f0[0] - ba[0], f0[1] - ba[1], f0[2] - ba[2])
        w1c = (w[0] - bg[0], w[1] - bg[1], w[2] - bg[2])
        f1c = (f[0] - ba[0], f[1] - ba[1], f[2] - ba[2])
        if not abs(T - self._T_cached) <= 1e-6 * T:
            self._discretise(T)
        nom, f_n = strapdown_step(self._nom, w0c, f0c, w1c, f1c, T, self._w_ie_n, self._gravity,
                                  self._q_ie)
        # Attitude-dependent blocks of Phi = I + F T, written in one scatter:
        # Phi[V, PHI] = -[f_n x] T, Phi[V, BA] = Phi[PHI, BG] = -C_nb T.
        qw, qx, qy, qz = nom[6:10]
        m = -T
        fx, fy, fz = f_n[0] * m, f_n[1] * m, f_n[2] * m
        c00 = (1 - 2 * (qy * qy + qz * qz)) * m
        c01 = 2 * (qx * qy - qw * qz) * m
        c02 = 2 * (qx * qz + qw * qy) * m
        c10 = 2 * (qx * qy + qw * qz) * m
        c11 = (1 - 2 * (qx * qx + qz * qz)) * m
        c12 = 2 * (qy * qz - qw * qx) * m
        c20 = 2 * (qx * qz - qw * qy) * m
        c21 = 2 * (qy * qz + qw * qx) * m
        c22 = (1 - 2 * (qx * qx + qy * qy)) * m
        Phi = self._Phi
        Phi.put(self._phi_idx, (
            0.0, -fz, fy, fz, 0.0, -fx, -fy, fx, 0.0,
            c00, c01, c02, c10, c11, c12, c20, c21, c22,
            c00, c01, c02, c10, c11, c12, c20, c21, c22,
        ))
        P = np.dot(np.dot(Phi, self._P), self._PhiT)
        P += self._Qd
        self._n_steps += 1
        if self._n_steps & 63 == 0:
            P = 0.5 * (P + P.T)
        self._P = P
        self._nom = nom
        self._t = self._t_imu = t
        self._last = (w, f)

    def _discretise(self, T: float) -> None:
        """Constant parts of ``Phi`` and ``Qd`` for the interval ``T``.

        ``Qd = Qc T + (F Qc + Qc F^T) T^2 / 2`` with F's constant blocks; the
        attitude-dependent blocks contribute below 1e-12 of ``Qc T`` there
        and are left out of the second-order term. Intervals within 1e-6
        (relative) of the cached one reuse it: timestamps that are multiples
        of a float period differ in the last bits.
        """
        F = self._F
        self._Phi = self._I + F * T
        self._PhiT = self._Phi.T
        A = (F * self._qc) * (0.5 * T * T)
        self._Qd = self._Qc * T + A + A.T
        self._T_cached = T
        w = self._w_ie_n
        self._q_ie = rv_quat(-w[0] * T, -w[1] * T, -w[2] * T)

    # ---------------------------------------------------------------- aiding
    def fuse_position(
        self,
        t: float,
        p_n,
        cov_n,
        lever_arm_b=None,
        source: str = "default",
        allow_reset: bool = True,
    ) -> FusionResult:
        """Fuse a position fix ``p_n`` (m, in n) with covariance ``cov_n`` (m^2) taken at ``t``.

        ``lever_arm_b`` (m, body frame) is the aided point's offset from the
        IMU. ``t`` may lie up to ``config.history_s`` in the past: the fix is
        fused at its own time and the stored IMU samples (and later fixes)
        are replayed. Fixes of one ``source`` that are rejected continuously
        for ``config.reset_after_s`` reset the position to the fix when
        ``allow_reset`` (PX4 EKF2 behaviour); the aiding layer decides
        which sources are trusted enough for that.
        """
        self._require_init()
        t = float(t)
        z = np.array(vec3(p_n, "p_n"))
        R = check_covariance(cov_n, 3, "cov_n")
        lever = None if lever_arm_b is None else np.array(vec3(lever_arm_b, "lever_arm_b"))
        if not math.isfinite(t):
            raise InputError(f"fix time must be finite, got {t}")
        early = self._check_time(t, 3)
        if early is not None:
            return early
        corr = self._insert(t, "pos", (z, R, lever))
        accepted = corr.accepted
        reason = "ok" if accepted else ("singular" if corr.singular else "gate")
        res = FusionResult(accepted, corr.nis, corr.y, corr.S, corr.nis / self._gate3, reason)
        tracker = self._rejects.setdefault(source, _RejectTracker())
        if accepted:
            self.fused_count += 1
            tracker.first_t, tracker.count, tracker.last_accept_t = None, 0, t
            return res
        self.rejected_count += 1
        if corr.singular:
            return res
        if tracker.first_t is None:
            tracker.first_t = t
        tracker.count += 1
        cfg = self.config
        if (allow_reset and tracker.count >= cfg.reset_min_rejects
                and t - tracker.first_t >= cfg.reset_after_s):
            coast_s = t - (tracker.last_accept_t if tracker.last_accept_t is not None
                           else tracker.first_t)
            vel_std = max(cfg.reset_vel_std_m_s, float(np.linalg.norm(corr.y)) / max(coast_s, 1.0))
            self._insert(t, "reset", (z, R, lever, vel_std))
            self.reset_count += 1
            tracker.first_t, tracker.count, tracker.last_accept_t = None, 0, t
            return FusionResult(False, corr.nis, corr.y, corr.S, corr.nis / self._gate3,
                                "gate", reset=True)
        return res

    def check_position(self, t: float, p_n, cov_n, lever_arm_b=None) -> FusionResult:
        """Innovation test of a position fix without fusing it (the state is unchanged).

        For monitoring a standby aiding source: ``accepted`` says whether the
        fix would pass the gate against the state at its time (the stored
        state at the newest IMU sample not after ``t``, extrapolated).
        """
        self._require_init()
        t = float(t)
        z = np.array(vec3(p_n, "p_n"))
        R = check_covariance(cov_n, 3, "cov_n")
        lever = None if lever_arm_b is None else np.array(vec3(lever_arm_b, "lever_arm_b"))
        early = self._check_time(t, 3)
        if early is not None:
            return early
        rec = self._hist[bisect.bisect_right(self._hist_t, t) - 1]
        if rec is self._hist[-1]:
            nom, P, t_ref = self._nom, self._P, self._t
        else:
            nom, P, t_ref = rec.nom, rec.P, rec.t
        H, h = self._position_model(nom, t - t_ref, lever)
        y = z - h
        S = H @ P @ H.T + R
        L_inv = chol_inverse(0.5 * (S + S.T))
        if L_inv is None:
            return FusionResult(False, math.inf, y, S, math.inf, "singular")
        u = L_inv @ y
        nis = float(u @ u)
        ok = nis <= self._gate3
        return FusionResult(ok, nis, y, S, nis / self._gate3, "ok" if ok else "gate")

    def _position_model(self, nom: tuple, dt: float, lever) -> tuple[np.ndarray, np.ndarray]:
        """``(H, h(x))`` of a position fix ``dt`` after the nominal state ``nom``."""
        h = np.array((nom[0] + dt * nom[3], nom[1] + dt * nom[4], nom[2] + dt * nom[5]))
        H = self._H_pos
        if dt != 0.0 or lever is not None:
            H = H.copy()
            H[:, V_ID] = dt * _I3
        if lever is not None:
            Cl = _quat_dcm_tuple(nom[6:10]) @ lever
            h = h + Cl
            H[:, PHI_ID] = -skew(Cl)
        return H, h

    def fuse_zero_velocity(self, t: float, sigma_m_s: float | None = None) -> FusionResult:
        """Zero-velocity update: the body is known to be at rest at ``t``."""
        self._require_init()
        sigma = self.config.zupt_sigma_m_s if sigma_m_s is None else float(sigma_m_s)
        if not (math.isfinite(sigma) and sigma > 0):
            raise InputError(f"sigma_m_s must be finite and > 0, got {sigma_m_s}")
        early = self._check_time(float(t), 3)
        if early is not None:
            return early
        corr = self._insert(float(t), "zupt", sigma * sigma)
        return FusionResult(corr.accepted, corr.nis, corr.y, corr.S, 0.0,
                            "ok" if corr.accepted else "singular")

    def fuse_zero_rate(self, t: float) -> FusionResult | None:
        """Zero-angular-rate update from the mean gyro output since the previous call.

        At rest the gyros measure the Earth rate plus their bias, so the mean
        ``w_ib_b`` over a window of ``n`` samples observes the gyro bias with
        noise ``ARW^2 / window`` per axis. Returns None when no sample
        arrived since the last call.
        """
        self._require_init()
        n = self._zaru_n
        if n == 0:
            return None
        window = max(self._t_imu - self._zaru_t0, self.imu.dt_s)
        w_mean = np.array(self._zaru_sum) / n
        self._zaru_sum, self._zaru_n, self._zaru_t0 = [0.0, 0.0, 0.0], 0, self._t_imu
        var = self.imu.gyro_arw_rad_sqrt_s**2 / window + (1e-7) ** 2
        early = self._check_time(float(t), 3)
        if early is not None:
            return early
        corr = self._insert(float(t), "zaru", (w_mean, var))
        return FusionResult(corr.accepted, corr.nis, corr.y, corr.S, 0.0,
                            "ok" if corr.accepted else "singular")

    def fuse_stationary(self, t: float) -> None:
        """Both zero-velocity and zero-rate updates (ground alignment before take-off)."""
        self.fuse_zero_velocity(t)
        self.fuse_zero_rate(t)

    def _check_time(self, t: float, m: int) -> FusionResult | None:
        if t < self._hist_t[0]:
            return FusionResult(False, math.inf, np.zeros(m), np.zeros((m, m)), math.inf, "too_old")
        if t > self._t_imu + self.config.future_tolerance_s:
            return FusionResult(False, math.inf, np.zeros(m), np.zeros((m, m)), math.inf, "future")
        return None

    # -------------------------------------------------- history and replay
    def _insert(self, t: float, kind: str, data):
        """Apply a measurement at time ``t``, replaying later history if needed."""
        hist, hist_t = self._hist, self._hist_t
        i = bisect.bisect_right(hist_t, t) - 1
        self._meas_seq += 1
        entry = (t, self._meas_seq, kind, data)
        rec = hist[i]
        rec.meas.append(entry)
        late = any(m[0] > t for m in rec.meas[:-1])
        if i == len(hist) - 1 and not late:
            return self._apply(entry)
        rec.meas.sort(key=lambda m: (m[0], m[1]))
        # Replay from record i: restore, re-apply its measurements, re-propagate the rest.
        self._nom, self._ba, self._bg, self._P = rec.nom, rec.ba, rec.bg, rec.P
        self._level = rec.level
        self._t = self._t_imu = rec.t
        result = None
        for m in rec.meas:
            r = self._apply(m)
            if m is entry:
                result = r
        for j in range(i + 1, len(hist)):
            rj = hist[j]
            self._last = (hist[j - 1].w, hist[j - 1].f) if hist[j - 1].w is not None else None
            self._step(rj.t, rj.w, rj.f)
            rj.nom, rj.ba, rj.bg, rj.P = self._nom, self._ba, self._bg, self._P
            rj.level = self._level
            for m in rj.meas:
                self._apply(m)
        self._last = (hist[-1].w, hist[-1].f) if hist[-1].w is not None else None
        return result

    def _apply(self, entry):
        t, _, kind, data = entry
        dt = t - self._t
        nom = self._nom
        if kind == "pos":
            z, R, lever = data
            if lever is None:
                h = np.array((nom[0] + dt * nom[3], nom[1] + dt * nom[4], nom[2] + dt * nom[5]))
                blocks = [(P_ID, 1.0), (V_ID, dt)] if dt != 0.0 else [(P_ID, 1.0)]
                corr = correct_blocks(self._P, z - h, blocks, R, self._gate3)
            else:
                H, h = self._position_model(nom, dt, lever)
                corr = correct(self._P, z - h, H, R, self._gate3)
        elif kind == "zupt":
            corr = correct_blocks(self._P, -np.array(nom[3:6]), [(V_ID, 1.0)], data * _I3)
        elif kind == "zaru":
            w_mean, var = data
            w_ie_b = _quat_dcm_tuple(nom[6:10]).T @ np.array(self._w_ie_n)
            corr = correct_blocks(self._P, w_mean - w_ie_b - np.array(self._bg), [(BG_ID, 1.0)],
                                  var * _I3)
        else:  # "reset"
            self._apply_reset(dt, *data)
            return None
        if corr.accepted:
            self._inject(corr.dx, corr.P)
            if self.config.second_order_levelling:
                if kind == "zupt":
                    self._level_to_second_order()
                elif kind == "pos":
                    self._stay_on_level_sphere()
        return corr

    def _level_to_second_order(self) -> None:
        """After a zero-velocity update: the bias sphere's variance floor and a new anchor."""
        down_b = _quat_dcm_tuple(self._nom[6:10])[2]      # row 2 of C_nb: n's down axis in b
        P_hh = self._P[PHI_ID.start:PHI_ID.start + 2, PHI_ID.start:PHI_ID.start + 2]
        g = self._g_m_s2
        tr = P_hh[0, 0] + P_hh[1, 1]
        floor = 0.5 * g * g * float(np.sum(P_hh * P_hh.T)) + 0.25 * g * g * tr * tr  # E[(.)^2]
        var = float(down_b @ self._P[BA_ID, BA_ID] @ down_b)
        if var < floor:
            P = self._P.copy()      # history records share the array
            P[BA_ID, BA_ID] += (floor - var) * np.outer(down_b, down_b)
            self._P = P
        self._level = _Level(np.array(self._ba), down_b, 0.0)

    def _stay_on_level_sphere(self) -> None:
        """After a position update: the curvature term of the bias change since levelling."""
        lv = self._level
        if lv is None:
            return
        d = np.array(self._ba) - lv.ba_b
        d_perp = d - float(d @ lv.down_b) * lv.down_b
        curvature = -float(d_perp @ d_perp) / (2.0 * self._g_m_s2)
        ba = np.array(self._ba) + (curvature - lv.applied_m_s2) * lv.down_b
        self._ba = tuple(ba.tolist())
        self._level = _Level(lv.ba_b, lv.down_b, curvature)

    def _inject(self, dx: np.ndarray, P: np.ndarray) -> None:
        """Closed-loop correction and error reset."""
        d = dx.tolist()
        px, py, pz, vx, vy, vz, qw, qx, qy, qz = self._nom
        # q <- q(phi) * q: the attitude error is defined in n (left side).
        rw, rx, ry, rz = rv_quat(d[6], d[7], d[8])
        nw = rw * qw - rx * qx - ry * qy - rz * qz
        nx = rw * qx + rx * qw + ry * qz - rz * qy
        ny = rw * qy - rx * qz + ry * qw + rz * qx
        nz = rw * qz + rx * qy - ry * qx + rz * qw
        k = 1.0 / math.sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
        self._nom = (px + d[0], py + d[1], pz + d[2], vx + d[3], vy + d[4], vz + d[5],
                     nw * k, nx * k, ny * k, nz * k)
        ba, bg = self._ba, self._bg
        self._ba = (ba[0] + d[9], ba[1] + d[10], ba[2] + d[11])
        self._bg = (bg[0] + d[12], bg[1] + d[13], bg[2] + d[14])
        # Reset Jacobian G = I + [phi x] / 2 on the attitude block: G P G^T. Below
        # 1e-4 rad it changes P by less than 5e-5 (relative) and is skipped.
        if d[6] * d[6] + d[7] * d[7] + d[8] * d[8] < 1e-8:
            self._P = P
            return
        G = self._G
        h = 0.5
        G.put(self._g_idx, (-h * d[8], h * d[7], h * d[8], -h * d[6], -h * d[7], h * d[6]))
        self._P = G @ P @ G.T

    def _apply_reset(self, dt: float, z, R, lever, vel_std: float) -> None:
        """Set the position to the fix and its covariance; widen the velocity uncertainty."""
        nom = self._nom
        p = z - dt * np.array(nom[3:6])
        if lever is not None:
            p = p - _quat_dcm_tuple(nom[6:10]) @ lever
        self._nom = tuple(p.tolist()) + nom[3:]
        P = self._P.copy()
        P[P_ID, :] = 0.0
        P[:, P_ID] = 0.0
        P[P_ID, P_ID] = R
        vvar = max(float(np.max(np.diag(P)[V_ID])), vel_std * vel_std)
        P[V_ID, :] = 0.0
        P[:, V_ID] = 0.0
        P[V_ID, V_ID] = vvar * _I3
        self._P = P

    # ------------------------------------------------------------- outputs
    @property
    def t(self) -> float:
        """Time of the newest IMU sample, s."""
        return self._t_imu

    @property
    def p_n(self) -> np.ndarray:
        """Position in n, m."""
        return np.array(self._nom[0:3])

    @property
    def v_n(self) -> np.ndarray:
        """Velocity in n, m/s."""
        return np.array(self._nom[3:6])

    @property
    def q_nb(self) -> np.ndarray:
        """Attitude quaternion ``[w, x, y, z]`` (body to n)."""
        return np.array(self._nom[6:10])

    @property
    def C_nb(self) -> np.ndarray:
        """Attitude DCM (body to n)."""
        return quat_to_dcm(self.q_nb)

    @property
    def accel_bias_m_s2(self) -> np.ndarray:
        return np.array(self._ba)

    @property
    def gyro_bias_rad_s(self) -> np.ndarray:
        return np.array(self._bg)

    @property
    def P(self) -> np.ndarray:
        """15x15 error covariance (a copy), order P_ID, V_ID, PHI_ID, BA_ID, BG_ID."""
        return self._P.copy()

    @property
    def pos_std_m(self) -> np.ndarray:
        """Standard deviation of the position error per axis of n, m."""
        return np.sqrt(np.diag(self._P)[P_ID])

    @property
    def Phi_last(self) -> np.ndarray:
        """Transition matrix of the newest IMU interval (a copy), for checks."""
        return self._Phi.copy()

    @property
    def last_imu(self) -> tuple | None:
        """The newest raw IMU sample ``(w_ib_b, f_b)`` as float tuples, or None."""
        return self._last
