"""`InsEkf`: the strapdown INS with its error-state EKF (loosely coupled).

Propagation runs the mechanisation (`swarm_relnav.ins.strapdown_step`) and the
covariance step of `swarm_relnav.ekf.model`. Updates are Joseph-form
(`swarm_relnav.kalman`), closed-loop: the estimate is injected into the
nominal state and the error reset to zero, with the reset Jacobian
``G = I + [phi x] / 2`` on the attitude block (Sola 2017, "Quaternion
kinematics for the error-state Kalman filter", section 7.2, for a globally
defined attitude error). Every measurement is a typed record
(`swarm_relnav.ekf.measurements`) applied at its own time through the
`History`. The filter offers operations (fuse, check, reset); when to reset
is the aiding layer's decision (`swarm_relnav.aiding.reset`).

Source biases. Layout blocks named ``bias0``, ``bias1``, ... (`bias_layout`) each hold
the error one source shares between its fixes (an anchor survey error, a rover's own
position error), 3 states in n, m. A fix of that source is ``z = p + b + v`` (H has
the identity on the block as well as on the position). Each block is a first-order
Gauss-Markov process, ``db/dt = -b / tau + w``, discretised exactly per IMU interval
T (Maybeck, *Stochastic Models, Estimation and Control*, vol. 1, 1979, section 4.9;
Groves 2013, section 3.4.4)::

    b_k+1 = a b_k + w_k,    a = exp(-T / tau),    cov(w_k) = (1 - a^2) B,

which keeps the block's stationary covariance at the source's declared ``B``.
`start_bias` gives a block to a source (estimate zero, covariance ``B``, uncorrelated);
which source holds which block is the aiding layer's business.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from operator import mul

import numpy as np

from ..earth import Origin
from ..errors import InputError
from ..imu import ImuSpec
from ..ins import (
    NavigationOutputs,
    NominalState,
    check_imu_sample,
    gravity_tuples,
    strapdown_step,
    unit_quaternion,
    vec3,
)
from ..kalman import check_covariance3, chol_inverse, correct, correct_blocks, gate_threshold
from ..rotation import quat_mul_tuple, quat_to_dcm, quat_to_dcm_tuple, rotvec_to_quat_tuple, skew
from .history import History, Record
from .levelling import LevelAnchor, level_after_zero_velocity, stay_on_level_sphere
from .measurements import (
    BiasStart,
    FusionResult,
    PositionFix,
    PositionReset,
    ZeroRate,
    ZeroVelocity,
)
from .model import discretise, error_state_F, process_noise_density
from .state import (
    BA_ID,
    BG_ID,
    CORE_LAYOUT,
    N_STATES,
    P_ID,
    PHI_ID,
    V_ID,
    StateLayout,
    bias_slots,
)

__all__ = ["EkfConfig", "InsEkf"]

_I3 = np.eye(3)


@dataclass(frozen=True)
class EkfConfig:
    """Filter settings, SI units in the names.

    Attributes
    ----------
    gate_sigma : innovation gate in Gaussian-equivalent standard deviations (PX4/ArduPilot use 5).
    history_s : how far in the past a fix may lie and still be fused at its own time.
    future_tolerance_s : a fix up to this far after the newest IMU sample is extrapolated to.
    zupt_sigma_m_s : noise of a zero-velocity update.
    second_order_levelling : the levelling terms of `swarm_relnav.ekf.levelling`
        (off: first order only).
    """

    gate_sigma: float = 5.0
    history_s: float = 0.5
    future_tolerance_s: float = 0.02
    zupt_sigma_m_s: float = 0.02
    second_order_levelling: bool = True

    def __post_init__(self) -> None:
        for name in ("gate_sigma", "history_s", "zupt_sigma_m_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise InputError(f"EkfConfig.{name} must be finite and > 0, got {v}")
        if not self.future_tolerance_s >= 0:
            raise InputError("EkfConfig.future_tolerance_s must be >= 0")


def _std3(name: str, s) -> np.ndarray:
    a = np.broadcast_to(np.asarray(s, dtype=float), (3,)) if np.ndim(s) == 0 else \
        np.asarray(s, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)) or np.any(a < 0):
        raise InputError(f"{name} must be a finite scalar or 3-vector >= 0, got {s!r}")
    return a


class InsEkf(NavigationOutputs):
    """Strapdown INS with an error-state EKF (DESIGN.md section 5.5).

    Parameters
    ----------
    imu : the sensor's `ImuSpec` (sets the process noise and default bias priors).
    origin_lla : ``(lat_deg, lon_deg, h_m)`` of the navigation frame, or an `Origin`.
    config : `EkfConfig`.
    layout : the error-state `StateLayout`; it starts with the 15 core blocks
        (`CORE_LAYOUT`, the default). Later blocks are random constants whose
        nominal values travel in `NominalState.aux`, except the source-bias blocks
        ``bias0``, ``bias1``, ... (`bias_layout`; Gauss-Markov, see the module docstring).

    Examples
    --------
    >>> ekf = InsEkf(imu=ImuSpec.adis16488(), origin_lla=(52.27, 10.53, 80.0))
    >>> ekf.initialize(0.0, [0, 0, 0], [0, 0, 0], [1, 0, 0, 0], pos_std_m=0.1,
    ...                vel_std_m_s=0.1, att_std_rad=0.01)
    >>> ekf.propagate(0.005, [0, 0, 0], [0, 0, -9.81])
    """

    def __init__(self, imu: ImuSpec, origin_lla, config: EkfConfig | None = None,
                 layout: StateLayout = CORE_LAYOUT) -> None:
        if not isinstance(imu, ImuSpec):
            raise InputError(f"imu must be an ImuSpec, got {type(imu).__name__}")
        if not isinstance(layout, StateLayout) or layout.names[:5] != CORE_LAYOUT.names:
            raise InputError(f"layout must be a StateLayout starting with {CORE_LAYOUT!r}")
        self.imu = imu
        self.config = config or EkfConfig()
        self.layout = layout
        n = layout.size
        self.origin = Origin.from_tuple(origin_lla)
        self._gravity = gravity_tuples(self.origin.gravity_model())
        w_ie = self.origin.earth_rate_n()
        self._w_ie_n = tuple(w_ie.tolist())
        self._gate3 = gate_threshold(self.config.gate_sigma, 3)
        self._g_m_s2 = float(np.linalg.norm(self._gravity[0]))
        # Constant blocks of F; the attitude-dependent ones are written into Phi per step.
        self._F = error_state_F(np.zeros((3, 3)), np.zeros(3), w_ie,
                                self.origin.gravity_model().G_nn, layout)
        idx = np.arange(n * n).reshape(n, n)
        self._phi_idx = np.concatenate(
            [idx[V_ID, PHI_ID].ravel(), idx[V_ID, BA_ID].ravel(), idx[PHI_ID, BG_ID].ravel()]
        )
        self._T_cached = math.nan
        self._n_steps = 0
        self._qc = process_noise_density(imu, layout)
        self._G = np.eye(n)
        r = PHI_ID.start
        self._g_idx = np.array([(r + i) * n + r + j
                                for i, j in ((0, 1), (0, 2), (1, 0), (1, 2), (2, 0), (2, 1))])
        self._H_pos = np.zeros((3, n))
        self._H_pos[:, P_ID] = _I3
        # Source-bias blocks: name -> (slice, B (3, 3) m^2, tau s); B = 0 until started.
        self._bias = {name: (layout[name], np.zeros((3, 3)), math.inf)
                      for name in bias_slots(layout)}
        self._aux_decay: tuple[float, ...] | None = None
        self._nom: NominalState | None = None
        self.reset_count = 0
        self.rejected_count = 0
        self.fused_count = 0
        self._apply_by_type = {
            PositionFix: self._apply_position,
            ZeroVelocity: self._apply_zero_velocity,
            ZeroRate: self._apply_zero_rate,
            PositionReset: self._apply_reset,
            BiasStart: self._apply_bias_start,
        }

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
        extra_std: Mapping[str, object] | None = None,
    ) -> None:
        """Start the filter at time ``t`` (s).

        Each ``*_std`` is a scalar or a 3-vector (per axis of n, or of b for
        the biases). Bias priors default to the `ImuSpec`'s turn-on and
        in-run figures combined. ``extra_std``: block name -> standard deviation
        (scalar or one per state) of every layout block after the core ones;
        their nominal values start at zero.
        """
        t = float(t)
        if not math.isfinite(t):
            raise InputError(f"t must be finite, got {t}")
        q = unit_quaternion(q_nb)
        imu = self.imu
        if accel_bias_std_m_s2 is None:
            accel_bias_std_m_s2 = math.hypot(imu.accel_turn_on_bias_m_s2,
                                             imu.accel_bias_instability_m_s2)
        if gyro_bias_std_rad_s is None:
            gyro_bias_std_rad_s = math.hypot(imu.gyro_turn_on_bias_rad_s,
                                             imu.gyro_bias_instability_rad_s)
        stds = [_std3(name, s) for name, s in (
            ("pos_std_m", pos_std_m), ("vel_std_m_s", vel_std_m_s), ("att_std_rad", att_std_rad),
            ("accel_bias_std_m_s2", accel_bias_std_m_s2),
            ("gyro_bias_std_rad_s", gyro_bias_std_rad_s))]
        extra = dict(extra_std or {})
        for name in self.layout.names[len(CORE_LAYOUT.names):]:
            sl = self.layout[name]
            if name not in extra:
                raise InputError(f"extra_std needs the prior of layout block {name!r}")
            s = extra.pop(name)
            a = np.broadcast_to(np.asarray(s, dtype=float), (sl.stop - sl.start,))
            if not np.all(np.isfinite(a)) or np.any(a < 0):
                raise InputError(f"extra_std[{name!r}] must be finite and >= 0, got {s!r}")
            stds.append(a)
        if extra:
            raise InputError(f"extra_std names blocks not in the layout: {sorted(extra)}")
        self._nom = NominalState(vec3(p_n, "p_n"), vec3(v_n, "v_n"), q,
                                 vec3(accel_bias_m_s2, "accel_bias_m_s2"),
                                 vec3(gyro_bias_rad_s, "gyro_bias_rad_s"),
                                 (0.0,) * (self.layout.size - N_STATES))
        self._P = np.diag(np.concatenate(stds) ** 2)
        self._t = t
        self._last: tuple | None = None
        self._level: LevelAnchor | None = None
        self._hist = History(Record(t, self._nom, self._P, None, None, None),
                             self.config.history_s)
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
        if self._nom is None:
            self._require_init()
        if self._last is None and t == self._t:
            _, w, f = check_imu_sample(t, -math.inf, w_ib_b, f_b)
            self._last = (w, f)
            rec = self._hist.newest
            rec.w, rec.f = w, f
            return
        t, w, f = check_imu_sample(t, self._t, w_ib_b, f_b)
        self._step(t, w, f)
        s = self._zaru_sum
        s[0] += w[0]
        s[1] += w[1]
        s[2] += w[2]
        self._zaru_n += 1
        self._hist.push(Record(t, self._nom, self._P, self._level, w, f))

    def _step(self, t: float, w: tuple, f: tuple) -> None:
        """One mechanisation and covariance step from the current state to ``t``."""
        T = t - self._t
        w0, f0 = self._last if self._last is not None else (w, f)
        if not abs(T - self._T_cached) <= 1e-6 * T:
            self._discretise(T)
        nom, f_n = strapdown_step(self._nom, w0, f0, w, f, T, self._w_ie_n, self._gravity,
                                  self._q_ie)
        if self._aux_decay is not None:
            nom = nom._replace(aux=tuple(map(mul, nom.aux, self._aux_decay)))
        # Attitude-dependent blocks of Phi = I + F T, written in one scatter:
        # Phi[V, PHI] = -[f_n x] T, Phi[V, BA] = Phi[PHI, BG] = -C_nb T.
        m = -T
        fx, fy, fz = f_n[0] * m, f_n[1] * m, f_n[2] * m
        c00, c01, c02, c10, c11, c12, c20, c21, c22 = quat_to_dcm_tuple(nom.q_nb)
        c00, c01, c02 = c00 * m, c01 * m, c02 * m
        c10, c11, c12 = c10 * m, c11 * m, c12 * m
        c20, c21, c22 = c20 * m, c21 * m, c22 * m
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
        self._t = t
        self._last = (w, f)

    def _discretise(self, T: float) -> None:
        """Constant parts of ``Phi`` and ``Qd`` for the interval ``T`` (`model.discretise`).

        F's attitude-dependent blocks contribute below 1e-12 of ``Qc T`` to ``Qd``
        and are left out of its second-order term. Intervals within 1e-6
        (relative) of the cached one reuse it: timestamps that are multiples
        of a float period differ in the last bits.
        """
        self._Phi, self._Qd = discretise(self._F, self._qc, T)
        decay = [1.0] * (self.layout.size - N_STATES)
        for sl, B, tau in self._bias.values():
            if math.isfinite(tau):
                a = math.exp(-T / tau)
                self._Phi[sl, sl] = a * _I3
                self._Qd[sl, sl] = (1.0 - a * a) * B
                decay[sl.start - N_STATES:sl.stop - N_STATES] = (a, a, a)
        self._aux_decay = tuple(decay) if any(d != 1.0 for d in decay) else None
        self._PhiT = self._Phi.T
        self._T_cached = T
        w = self._w_ie_n
        self._q_ie = rotvec_to_quat_tuple(-w[0] * T, -w[1] * T, -w[2] * T)

    # ---------------------------------------------------------------- aiding
    def _position_fix(self, t: float, p_n, cov_n, lever_arm_b, bias=None) -> PositionFix:
        """The validated record of a position fix (`InputError` naming the bad argument)."""
        t = float(t)
        z = np.array(vec3(p_n, "p_n"))
        R = check_covariance3(cov_n, "cov_n")
        lever = None if lever_arm_b is None else np.array(vec3(lever_arm_b, "lever_arm_b"))
        if not math.isfinite(t):
            raise InputError(f"fix time must be finite, got {t}")
        if bias is not None and bias not in self._bias:
            raise InputError(f"bias: {bias!r} is not a source-bias block of the layout "
                             f"(has {sorted(self._bias)})")
        return PositionFix(t, z, R, lever, bias)

    def fuse_position(self, t: float, p_n, cov_n, lever_arm_b=None, bias: str | None = None
                      ) -> FusionResult:
        """Fuse a position fix ``p_n`` (m, in n) with covariance ``cov_n`` (m^2) taken at ``t``.

        ``lever_arm_b`` (m, body frame) is the aided point's offset from the
        IMU. ``bias`` names the source-bias block the fix shares with its source's other
        fixes (`start_bias`): then ``z = p + b + v`` and ``cov_n`` is the covariance of
        ``v``, the fix's own error. ``t`` may lie up to ``config.history_s`` in the past: the fix is
        fused at its own time and the stored IMU samples (and later fixes)
        are replayed. A fix that fails the gate changes nothing; whether a run
        of them should reset the position (`reset_position`) is the caller's
        decision (`swarm_relnav.aiding.reset.ResetOnRejection`).
        """
        self._require_init()
        fix = self._position_fix(t, p_n, cov_n, lever_arm_b, bias)
        early = self._check_time(fix.t, 3)
        if early is not None:
            return early
        corr = self._insert(fix)
        accepted = corr.accepted
        if accepted:
            self.fused_count += 1
        else:
            self.rejected_count += 1
        reason = "ok" if accepted else ("singular" if corr.singular else "gate")
        return FusionResult(accepted, corr.nis, corr.y, corr.S, corr.nis / self._gate3, reason)

    def reset_position(self, t: float, p_n, cov_n, lever_arm_b=None, *,
                       vel_std_m_s: float) -> bool:
        """Set the position at ``t`` to the fix ``p_n`` (m, in n) and its covariance ``cov_n``.

        The position's correlations with the other states are dropped, and the
        velocity becomes uncorrelated with a standard deviation of at least
        ``vel_std_m_s`` (m/s) per axis (the reset of PX4 EKF2 after continuous
        rejection). Applied at its own time like a fix (later history replayed)
        and counted in ``reset_count``. Returns False (and changes nothing)
        when ``t`` lies outside the history or the future tolerance.
        """
        self._require_init()
        fix = self._position_fix(t, p_n, cov_n, lever_arm_b)
        vel_std = float(vel_std_m_s)
        if not (math.isfinite(vel_std) and vel_std >= 0.0):
            raise InputError(f"vel_std_m_s must be finite and >= 0, got {vel_std_m_s!r}")
        if self._check_time(fix.t, 3) is not None:
            return False
        self._insert(PositionReset(fix.t, fix.p_n, fix.cov_n, fix.lever_arm_b, vel_std))
        self.reset_count += 1
        return True

    def check_position(self, t: float, p_n, cov_n, lever_arm_b=None, bias: str | None = None
                       ) -> FusionResult:
        """Innovation test of a position fix without fusing it (the state is unchanged).

        For monitoring a standby aiding source: ``accepted`` says whether the
        fix would pass the gate against the state at its time (the stored
        state at the newest IMU sample not after ``t``, extrapolated). ``bias`` as in
        `fuse_position`.
        """
        self._require_init()
        fix = self._position_fix(t, p_n, cov_n, lever_arm_b, bias)
        t = fix.t
        early = self._check_time(t, 3)
        if early is not None:
            return early
        rec = self._hist.at(t)
        if rec is self._hist.newest:
            nom, P, t_ref = self._nom, self._P, self._t
        else:
            nom, P, t_ref = rec.nominal, rec.P, rec.t
        H, h = self._position_model(nom, t - t_ref, fix.lever_arm_b, fix.bias)
        y = fix.p_n - h
        S = H @ P @ H.T + fix.cov_n
        L_inv = chol_inverse(0.5 * (S + S.T))
        if L_inv is None:
            return FusionResult(False, math.inf, y, S, math.inf, "singular")
        u = L_inv @ y
        nis = float(u @ u)
        ok = nis <= self._gate3
        return FusionResult(ok, nis, y, S, nis / self._gate3, "ok" if ok else "gate")

    @staticmethod
    def _predicted_position(nom: NominalState, dt: float) -> np.ndarray:
        """The IMU's position ``dt`` (s) after the nominal state ``nom``, m in n."""
        (px, py, pz), (vx, vy, vz) = nom.p_n, nom.v_n
        return np.array((px + dt * vx, py + dt * vy, pz + dt * vz))

    def _position_model(self, nom: NominalState, dt: float, lever, bias: str | None = None
                        ) -> tuple[np.ndarray, np.ndarray]:
        """``(H, h(x))`` of a position fix ``dt`` after the nominal state ``nom``."""
        h = self._predicted_position(nom, dt)
        H = self._H_pos
        if dt != 0.0 or lever is not None or bias is not None:
            H = H.copy()
            H[:, V_ID] = dt * _I3
        if bias is not None:
            sl = self._bias[bias][0]
            H[:, sl] = _I3
            h = h + np.array(nom.aux[sl.start - N_STATES:sl.stop - N_STATES])
        if lever is not None:
            Cl = quat_to_dcm(nom.q_nb) @ lever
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
        corr = self._insert(ZeroVelocity(float(t), sigma * sigma))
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
        window = max(self._t - self._zaru_t0, self.imu.dt_s)
        w_mean = np.array(self._zaru_sum) / n
        self._zaru_sum, self._zaru_n, self._zaru_t0 = [0.0, 0.0, 0.0], 0, self._t
        var = self.imu.gyro_arw_rad_sqrt_s**2 / window + (1e-7) ** 2
        early = self._check_time(float(t), 3)
        if early is not None:
            return early
        corr = self._insert(ZeroRate(float(t), w_mean, var))
        return FusionResult(corr.accepted, corr.nis, corr.y, corr.S, 0.0,
                            "ok" if corr.accepted else "singular")

    def fuse_stationary(self, t: float) -> None:
        """Both zero-velocity and zero-rate updates (ground alignment before take-off)."""
        self.fuse_zero_velocity(t)
        self.fuse_zero_rate(t)

    def _check_time(self, t: float, m: int) -> FusionResult | None:
        if t < self._hist.oldest_t:
            return FusionResult(False, math.inf, np.zeros(m), np.zeros((m, m)), math.inf, "too_old")
        if t > self._t + self.config.future_tolerance_s:
            return FusionResult(False, math.inf, np.zeros(m), np.zeros((m, m)), math.inf, "future")
        return None

    # -------------------------------------------------- history and replay
    def _insert(self, meas):
        """Apply a measurement record at its own time, replaying later history if needed."""
        return self._hist.insert(meas, self._apply, self._restore, self._replay_step)

    def _restore(self, rec: Record) -> None:
        self._nom, self._P, self._level, self._t = rec.nominal, rec.P, rec.level, rec.t
        self._last = (rec.w, rec.f) if rec.w is not None else None

    def _replay_step(self, prev: Record, rec: Record) -> None:
        self._last = (prev.w, prev.f) if prev.w is not None else None
        self._step(rec.t, rec.w, rec.f)
        rec.nominal, rec.P, rec.level = self._nom, self._P, self._level

    def _apply(self, meas):
        return self._apply_by_type[type(meas)](meas)

    def _apply_position(self, fix: PositionFix):
        dt = fix.t - self._t
        nom = self._nom
        if fix.lever_arm_b is None:
            h = self._predicted_position(nom, dt)
            blocks = [(P_ID, 1.0), (V_ID, dt)] if dt != 0.0 else [(P_ID, 1.0)]
            if fix.bias is not None:
                sl = self._bias[fix.bias][0]
                blocks.append((sl, 1.0))
                h = h + np.array(nom.aux[sl.start - N_STATES:sl.stop - N_STATES])
            corr = correct_blocks(self._P, fix.p_n - h, blocks, fix.cov_n, self._gate3)
        else:
            H, h = self._position_model(nom, dt, fix.lever_arm_b, fix.bias)
            corr = correct(self._P, fix.p_n - h, H, fix.cov_n, self._gate3)
        if corr.accepted:
            self._inject(corr.dx, corr.P)
            if self.config.second_order_levelling and self._level is not None:
                ba, self._level = stay_on_level_sphere(self._nom.ba_b, self._level, self._g_m_s2)
                self._nom = self._nom._replace(ba_b=ba)
        return corr

    def _apply_zero_velocity(self, zv: ZeroVelocity):
        corr = correct_blocks(self._P, -np.array(self._nom.v_n), [(V_ID, 1.0)],
                              zv.var_m2_s2 * _I3)
        if corr.accepted:
            self._inject(corr.dx, corr.P)
            if self.config.second_order_levelling:
                self._P, self._level = level_after_zero_velocity(
                    self._P, self._nom.q_nb, self._nom.ba_b, self._g_m_s2)
        return corr

    def _apply_zero_rate(self, zr: ZeroRate):
        nom = self._nom
        w_ie_b = quat_to_dcm(nom.q_nb).T @ np.array(self._w_ie_n)
        corr = correct_blocks(self._P, zr.w_ib_b - w_ie_b - np.array(nom.bg_b), [(BG_ID, 1.0)],
                              zr.var_rad2_s2 * _I3)
        if corr.accepted:
            self._inject(corr.dx, corr.P)
        return corr

    def _apply_reset(self, reset: PositionReset) -> None:
        """Set the position to the fix and its covariance; widen the velocity uncertainty."""
        nom = self._nom
        p = reset.p_n - (reset.t - self._t) * np.array(nom.v_n)
        if reset.lever_arm_b is not None:
            p = p - quat_to_dcm(nom.q_nb) @ reset.lever_arm_b
        self._nom = nom._replace(p_n=tuple(p.tolist()))
        P = self._P.copy()
        P[P_ID, :] = 0.0
        P[:, P_ID] = 0.0
        P[P_ID, P_ID] = reset.cov_n
        vvar = max(float(np.max(np.diag(P)[V_ID])), reset.vel_std_m_s * reset.vel_std_m_s)
        P[V_ID, :] = 0.0
        P[:, V_ID] = 0.0
        P[V_ID, V_ID] = vvar * _I3
        self._P = P

    def start_bias(self, t: float, slot: str, cov_n, tau_s: float) -> bool:
        """Give the source-bias block ``slot`` to a new source at ``t`` (s) (`BiasStart`):
        estimate zero, covariance ``cov_n`` (3, 3, m^2, the source's declared shared part),
        uncorrelated; then Gauss-Markov with ``tau_s`` (s). Applied at its own time like a
        fix; returns False (and changes nothing) outside the history or the future
        tolerance."""
        self._require_init()
        if slot not in self._bias:
            raise InputError(f"slot: {slot!r} is not a source-bias block of the layout "
                             f"(has {sorted(self._bias)})")
        B = check_covariance3(cov_n, "cov_n")
        tau = float(tau_s)
        if not (math.isfinite(tau) and tau > 0.0):
            raise InputError(f"tau_s must be finite and > 0, got {tau_s!r}")
        t = float(t)
        if self._check_time(t, 3) is not None:
            return False
        self._insert(BiasStart(t, slot, B, tau))
        return True

    def _apply_bias_start(self, start: BiasStart) -> None:
        sl = self._bias[start.slot][0]
        self._bias[start.slot] = (sl, start.cov_n, start.tau_s)
        self._T_cached = math.nan
        nom = self._nom
        aux = list(nom.aux)
        aux[sl.start - N_STATES:sl.stop - N_STATES] = (0.0, 0.0, 0.0)
        self._nom = nom._replace(aux=tuple(aux))
        P = self._P.copy()
        P[sl, :] = 0.0
        P[:, sl] = 0.0
        P[sl, sl] = start.cov_n
        self._P = P

    def bias(self, slot: str) -> tuple[np.ndarray, np.ndarray]:
        """``(b_n (3,) m, cov (3, 3) m^2)``: the estimate of source-bias block ``slot``."""
        if slot not in self._bias:
            raise InputError(f"slot: {slot!r} is not a source-bias block of the layout "
                             f"(has {sorted(self._bias)})")
        sl = self._bias[slot][0]
        return self.block(slot), self._P[sl, sl].copy()

    def _inject(self, dx: np.ndarray, P: np.ndarray) -> None:
        """Closed-loop correction and error reset."""
        d = dx.tolist()
        nom = self._nom
        (px, py, pz), (vx, vy, vz), ba, bg = nom.p_n, nom.v_n, nom.ba_b, nom.bg_b
        dpx, dpy, dpz = d[P_ID]
        dvx, dvy, dvz = d[V_ID]
        ex, ey, ez = d[PHI_ID]
        dba, dbg = d[BA_ID], d[BG_ID]
        # q <- q(phi) * q: the attitude error is defined in n (left side).
        nw, nx, ny, nz = quat_mul_tuple(rotvec_to_quat_tuple(ex, ey, ez), nom.q_nb)
        k = 1.0 / math.sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
        aux = nom.aux
        if aux:
            aux = tuple(a + b for a, b in zip(aux, d[N_STATES:], strict=True))
        self._nom = NominalState(
            (px + dpx, py + dpy, pz + dpz), (vx + dvx, vy + dvy, vz + dvz),
            (nw * k, nx * k, ny * k, nz * k),
            (ba[0] + dba[0], ba[1] + dba[1], ba[2] + dba[2]),
            (bg[0] + dbg[0], bg[1] + dbg[1], bg[2] + dbg[2]), aux)
        # Reset Jacobian G = I + [phi x] / 2 on the attitude block: G P G^T. Below
        # 1e-4 rad it changes P by less than 5e-5 (relative) and is skipped.
        if ex * ex + ey * ey + ez * ez < 1e-8:
            self._P = P
            return
        G = self._G
        h = 0.5
        G.put(self._g_idx, (-h * ez, h * ey, h * ez, -h * ex, -h * ey, h * ex))
        self._P = G @ P @ G.T

    # ------------------------------------------------------------- outputs
    @property
    def C_nb(self) -> np.ndarray:
        """Attitude DCM (body to n)."""
        return quat_to_dcm(self._nom.q_nb)

    @property
    def accel_bias_m_s2(self) -> np.ndarray:
        return np.array(self._nom.ba_b)

    @property
    def gyro_bias_rad_s(self) -> np.ndarray:
        return np.array(self._nom.bg_b)

    def block(self, name: str) -> np.ndarray:
        """Nominal value of a layout block after the core ones (its states in order)."""
        sl = self.layout[name]
        if sl.start < N_STATES:
            raise InputError(f"block {name!r} is a core block: use p_n, v_n, q_nb or the biases")
        return np.array(self._nom.aux[sl.start - N_STATES:sl.stop - N_STATES])

    @property
    def P(self) -> np.ndarray:
        """Error covariance (a copy), ``layout.size`` square, the 15 core states first."""
        return self._P.copy()

    @property
    def pos_cov_n(self) -> np.ndarray:
        """Covariance (3, 3) of the position error in n (a copy), m^2: ``P[P_ID, P_ID]``."""
        return self._P[P_ID, P_ID].copy()

    @property
    def pos_std_m(self) -> np.ndarray:
        """Standard deviation of the position error per axis of n, m."""
        return np.sqrt(np.diag(self._P)[P_ID])

    @property
    def Phi_last(self) -> np.ndarray:
        """Transition matrix of the newest IMU interval (a copy), for checks."""
        return self._Phi.copy()

    @property
    def process_noise_density(self) -> np.ndarray:
        """Diagonal of the continuous process noise ``Qc`` (a copy), for checks."""
        return self._qc.copy()

    @property
    def last_imu(self) -> tuple | None:
        """The newest raw IMU sample ``(w_ib_b, f_b)`` as float tuples, or None."""
        return self._last
