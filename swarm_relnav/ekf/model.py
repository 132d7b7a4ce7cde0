"""The continuous error model of the INS and its per-interval discretisation.

Continuous model in the tangent-plane frame (Groves eqs. 14.63-14.66 with the
transport rate zero and ``w_in = w_ie``)::

    d(dp)/dt  = dv
    d(dv)/dt  = G_nn dp - 2 [w_ie x] dv - [f_n x] phi - C_nb dba - C_nb n_a
    d(phi)/dt = -[w_ie x] phi - C_nb dbg - C_nb n_g
    d(dba)/dt = w_ba,  d(dbg)/dt = w_bg

``G_nn`` is the gravity gradient (`swarm_relnav.earth.LinearGravity`). The
biases are random constants (turn-on) plus random walks whose densities
``2 sigma^2 / tau`` match the sensor's Gauss-Markov in-run bias over times
short against tau; a Gauss-Markov model in the filter would pull the
estimated turn-on bias back to zero. Blocks of a layout after the core ones
are random constants (no dynamics, no process noise).

Discretisation per IMU interval T (first order, as in KF-GINS):
``Phi = I + F T``, ``Qd = Qc T + (F Qc + Qc F^T) T^2 / 2`` (constant blocks of
F in the second-order term). With ``||F T|| < 0.05`` at 200 Hz and above, the
neglected terms are ``O((F T)^2)``; tests check the propagated covariance
against Van Loan's exact discretisation. The noise maps ``C_nb n`` have
isotropic densities, so ``Qc`` is diagonal and independent of the attitude.
"""

from __future__ import annotations

import numpy as np

from ..imu import ImuSpec
from ..rotation import skew
from .state import BA_ID, BG_ID, CORE_LAYOUT, P_ID, PHI_ID, V_ID, StateLayout

__all__ = ["error_state_F", "process_noise_density", "discretise"]

_I3 = np.eye(3)


def error_state_F(C_nb: np.ndarray, f_n: np.ndarray, w_ie_n: np.ndarray,
                  G_nn: np.ndarray, layout: StateLayout = CORE_LAYOUT) -> np.ndarray:
    """Continuous error-state matrix F (n, n) of the model above, ``n = layout.size``.

    Parameters
    ----------
    C_nb : (3, 3) attitude; f_n : (3,) specific force in n, m/s^2;
    w_ie_n : (3,) Earth rate in n, rad/s; G_nn : (3, 3) gravity gradient, 1/s^2.
    layout : the error-state layout (its blocks after the core ones have no dynamics).
    """
    F = np.zeros((layout.size, layout.size))
    F[P_ID, V_ID] = _I3                    # d(dp)/dt = dv
    F[V_ID, P_ID] = G_nn                   # gravity gradient
    F[V_ID, V_ID] = -2.0 * skew(w_ie_n)    # Coriolis
    F[V_ID, PHI_ID] = -skew(f_n)           # tilt error projects specific force
    F[V_ID, BA_ID] = -C_nb                 # accelerometer bias, resolved in n
    F[PHI_ID, PHI_ID] = -skew(w_ie_n)      # the frame n rotates with the Earth
    F[PHI_ID, BG_ID] = -C_nb               # gyro bias, resolved in n
    return F


def process_noise_density(imu: ImuSpec, layout: StateLayout = CORE_LAYOUT) -> np.ndarray:
    """Diagonal of the continuous process noise ``Qc`` (n,), per state, from the IMU's spec.

    Velocity: ``VRW^2`` (m^2/s^3); attitude: ``ARW^2`` (rad^2/s); biases: the random-walk
    densities ``2 sigma^2 / tau`` of the in-run instabilities. Later blocks: zero.
    """
    qc = np.zeros(layout.size)
    qc[V_ID] = imu.accel_vrw_m_s_sqrt_s**2
    qc[PHI_ID] = imu.gyro_arw_rad_sqrt_s**2
    qc[BA_ID] = 2.0 * imu.accel_bias_instability_m_s2**2 / imu.accel_bias_corr_time_s
    qc[BG_ID] = 2.0 * imu.gyro_bias_instability_rad_s**2 / imu.gyro_bias_corr_time_s
    return qc


def discretise(F: np.ndarray, qc: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    """``(Phi, Qd)`` for the interval ``T`` (s): ``Phi = I + F T``,
    ``Qd = Qc T + (F Qc + Qc F^T) T^2 / 2`` with ``Qc = diag(qc)``."""
    Phi = np.eye(F.shape[0]) + F * T
    A = (F * qc) * (0.5 * T * T)
    return Phi, np.diag(qc) * T + A + A.T
