"""Seeded Monte Carlo and scenario tests of the INS/EKF with the ADIS16488 model."""

import numpy as np
import pytest
from scipy.stats import chi2

from swarm_relnav.aiding import ResetOnRejection
from swarm_relnav.earth import Origin
from swarm_relnav.ekf import BA_ID, EkfConfig, InsEkf
from swarm_relnav.imu import ImuErrorModel, ImuSpec, ideal_imu_batch
from swarm_relnav.ins import Strapdown
from swarm_relnav.rotation import dcm_to_quat, quat_mul, rotvec_to_quat
from swarm_relnav.sim.trajectory import CircleClimb, paper_flight

pytestmark = pytest.mark.slow

ORIGIN = Origin(52.27, 10.53, 80.0)
SPEC = ImuSpec.adis16488(200.0)
CHI2_3_95 = chi2.ppf(0.95, 3)
FIX_SIGMA_M = 0.1


def _imu(traj, t1, seed):
    t = np.arange(1, int(round(t1 * SPEC.rate_hz)) + 1) / SPEC.rate_hz
    w, f = ideal_imu_batch(traj, ORIGIN, t)
    model = ImuErrorModel(SPEC, np.random.default_rng(seed))
    wm, fm = model.corrupt_batch(t, w, f)
    return t, wm, fm


def _run(traj, t1, seed, fix_every_s=5.0, align_until_s=0.0, no_fix=(np.inf, np.inf)):
    """Filter and free-inertial solution on one seeded IMU record; per-epoch errors."""
    rng = np.random.default_rng(1000 + seed)
    t, wm, fm = _imu(traj, t1, seed)
    pos_std, vel_std, att_std = 0.1, 0.05, 0.005
    p0 = traj.p_n(0.0) + rng.normal(0, pos_std, 3)
    v0 = traj.v_n(0.0) + rng.normal(0, vel_std, 3)
    q0 = quat_mul(rotvec_to_quat(rng.normal(0, att_std, 3)), dcm_to_quat(traj.C_nb(0.0)))
    ekf = InsEkf(SPEC, ORIGIN)
    ekf.initialize(0.0, p0, v0, q0, pos_std_m=pos_std, vel_std_m_s=vel_std, att_std_rad=att_std)
    ins = Strapdown(ORIGIN)
    ins.initialize(0.0, p0, v0, q0)
    fix_k = int(round(fix_every_s * SPEC.rate_hz))
    source = ResetOnRejection(ekf)    # a long coast may end in a reset, as in the aiding layer
    epochs, fused = [], []
    for k in range(t.size):
        tk = t[k]
        ekf.propagate(tk, wm[k], fm[k])
        ins.propagate(tk, wm[k], fm[k])
        if tk <= align_until_s:
            if k % 20 == 19:
                ekf.fuse_stationary(tk)
        elif (k + 1) % fix_k == 0 and not no_fix[0] <= tk < no_fix[1]:
            z = traj.p_n(tk) + rng.normal(0, FIX_SIGMA_M, 3)
            fused.append((tk, source.fuse(tk, z, np.eye(3) * FIX_SIGMA_M**2)))
        if (k + 1) % 100 == 0:
            e = ekf.p_n - traj.p_n(tk)
            epochs.append((tk, np.linalg.norm(e), float(e @ np.linalg.solve(ekf.pos_cov_n, e))))
    return np.array(epochs), fused, ins, ekf


def test_monte_carlo_position_nees_is_consistent():
    traj = CircleClimb(radius_m=8.0, speed_m_s=5.0, height0_m=2.0, climb_rate_m_s=0.2)
    inside = []
    for seed in range(30):
        epochs, _, _, _ = _run(traj, 50.0, seed)
        inside.append(epochs[:, 2] < CHI2_3_95)
    frac = float(np.mean(inside))
    print(f"NEES in95 over 30 runs: {frac:.3f}")
    assert frac >= 0.85


def test_free_inertial_drift_matches_the_filters_own_sigma_and_fixes_bound_it():
    # The paper's flight: 50 s, circles with rising height; its pure INS drifted to
    # ~139 m position and ~54 m altitude error. Without fixes the filter is the free-inertial
    # solution, and its covariance (grown from the initial errors and the ADIS16488's turn-on
    # biases and noise) predicts that drift: the final NEES over 8 seeds sums to chi^2(24).
    traj = CircleClimb(radius_m=8.0, speed_m_s=5.0, height0_m=2.0, climb_rate_m_s=0.2)
    nees, finals = [], []
    for seed in range(8):
        _, fused, ins, ekf = _run(traj, 50.0, seed, no_fix=(0.0, np.inf))
        assert not fused and np.linalg.norm(ekf.p_n - ins.p_n) < 1e-6
        e = ins.p_n - traj.p_n(50.0)
        nees.append(float(e @ np.linalg.solve(ekf.pos_cov_n, e)))
        finals.append(np.linalg.norm(e))
    print("free-inertial final error (m):", np.round(finals, 1), "NEES:", np.round(nees, 2))
    assert chi2.ppf(0.005, 24) < sum(nees) < chi2.ppf(0.995, 24)
    # Same sensor: 30 s on the ground (zero-velocity/zero-rate updates), then 50 s of
    # flight with a position fix every 5 s.
    flight = CircleClimb(radius_m=8.0, speed_m_s=5.0, height0_m=0.2, climb_rate_m_s=0.2,
                         t_start_s=30.0, ramp_s=2.0)
    for seed in range(3):
        epochs, fused, ins, _ = _run(flight, 80.0, seed, align_until_s=30.0)
        air = epochs[epochs[:, 0] > 30.0]
        rms = float(np.sqrt(np.mean(air[:, 1] ** 2)))
        ins_m = np.linalg.norm(ins.p_n - flight.p_n(80.0))
        print(f"seed {seed}: aligned + fixes RMS {rms:.3f} m, INS only {ins_m:.1f} m")
        assert rms < 1.0
        assert all(r.accepted for _, r in fused)


def test_filter_reacquires_after_a_60_s_coast():
    flight = CircleClimb(radius_m=8.0, speed_m_s=5.0, height0_m=0.2, climb_rate_m_s=0.05,
                         t_start_s=30.0, ramp_s=2.0)
    for seed in range(3):
        epochs, fused, _, ekf = _run(flight, 110.0, seed, fix_every_s=1.0, align_until_s=30.0,
                                     no_fix=(40.0, 100.0))
        after = [(t, r) for t, r in fused if t >= 100.0]
        first_ok = next(i for i, (_, r) in enumerate(after) if r.accepted or r.reset)
        assert first_ok <= 3, [r.reason for _, r in after[:5]]
        tail = epochs[epochs[:, 0] >= 105.0]
        print(f"seed {seed}: coast error {epochs[epochs[:, 0] < 100.0][-1, 1]:.1f} m, "
              f"after {len(after)} fixes {tail[-1, 1]:.3f} m, resets {ekf.reset_count}")
        assert tail[:, 1].max() < 1.0


def _levelled_then_spun(second_order: bool):
    """Ground alignment with a large horizontal turn-on bias, lift-off, a yaw turn under fixes.

    Returns the down-axis bias error (true minus estimated, m/s^2), its standard deviation, and the
    curvature term ``|b_h|^2 / (2 g)`` of the bias drawn.
    """
    traj = paper_flight(t_takeoff_s=10.0, climb_s=3.0, spin_s=4.0, flight_s=30.0)
    t = np.arange(1, 18 * 200 + 1) / 200.0
    w, f = ideal_imu_batch(traj, ORIGIN, t)
    model = ImuErrorModel(SPEC, np.random.default_rng(5))
    model.accel_turn_on_m_s2 = np.array([0.035, -0.030, 0.005]) * 9.80665  # a 2.9-sigma |b_h|
    wm, fm = model.corrupt_batch(t, w, f)
    ekf = InsEkf(SPEC, ORIGIN, EkfConfig(second_order_levelling=second_order))
    ekf.initialize(0.0, traj.p_n(0.0), [0, 0, 0], dcm_to_quat(traj.C_nb(0.0)), pos_std_m=0.05,
                   vel_std_m_s=0.05, att_std_rad=[0.035, 0.035, 0.01])
    rng = np.random.default_rng(6)
    for k in range(t.size):
        ekf.propagate(t[k], wm[k], fm[k])
        if t[k] < 10.0:
            if k % 20 == 19:
                ekf.fuse_stationary(t[k])
        elif k % 5 == 4:   # 40 Hz position fixes while it climbs and turns
            ekf.fuse_position(t[k], traj.p_n(t[k]) + rng.normal(0, 0.05, 3), np.eye(3) * 0.05**2)
    down_b = ekf.C_nb[2]
    b = model.accel_bias_m_s2
    err = float(down_b @ (b - ekf.accel_bias_m_s2))      # true minus estimated
    sd = float(np.sqrt(down_b @ ekf.P[BA_ID, BA_ID] @ down_b))
    g = np.linalg.norm(ORIGIN.gravity_model().g0_n)
    return err, sd, float(b[:2] @ b[:2]) / (2 * g)


def test_levelling_to_second_order_keeps_the_vertical_bias_honest():
    # First order, the filter carries the curvature term of levelling into the air as a
    # vertical bias error of several of its own sigmas (the fixes of the climb and turn
    # see part of it); second order removes it once the turn has separated the
    # horizontal bias from the tilt. The test prints the curvature and both errors in
    # sigmas; first order must be off by more than 3 sigma, second order within 2.
    err1, sd1, curvature = _levelled_then_spun(second_order=False)
    err2, sd2, _ = _levelled_then_spun(second_order=True)
    print(f"\ncurvature {curvature * 1e3 / 9.80665:.2f} mg; down-axis bias error "
          f"first order {err1 * 1e3 / 9.80665:+.2f} mg ({abs(err1) / sd1:.1f} sigma), "
          f"second order {err2 * 1e3 / 9.80665:+.2f} mg ({abs(err2) / sd2:.1f} sigma)")
    assert curvature > 0.9e-3 * 9.80665
    assert abs(err1) > 0.3 * curvature and abs(err1) > 3 * sd1
    assert abs(err2) < 0.25 * curvature and abs(err2) < 2 * sd2
