"""Error-state EKF: linearisation, discretisation, fusion, history, gating, bad input."""


import numpy as np
import pytest

from swarm_relnav.earth import Origin
from swarm_relnav.ekf import (
    BA_ID,
    BG_ID,
    CORE_LAYOUT,
    N_STATES,
    P_ID,
    PHI_ID,
    V_ID,
    EkfConfig,
    InsEkf,
    NominalState,
    StateLayout,
    error_state_F,
)
from swarm_relnav.errors import InputError
from swarm_relnav.imu import ImuErrorModel, ImuSpec, ideal_imu_batch, measured_imu
from swarm_relnav.ins import gravity_tuples, strapdown_step
from swarm_relnav.kalman import correct, correct_blocks, van_loan
from swarm_relnav.rotation import dcm_to_quat, quat_mul, quat_to_dcm, rotvec_to_quat
from swarm_relnav.sim.trajectory import CircleClimb, Stationary, log_so3, paper_flight

ORIGIN = Origin(52.27, 10.53, 80.0)


def _ekf(spec=None, **cfg):
    ekf = InsEkf(spec or ImuSpec.adis16488(), ORIGIN, EkfConfig(**cfg) if cfg else None)
    return ekf


def _start(ekf, traj, t=0.0, **stds):
    ekf.initialize(t, traj.p_n(t), traj.v_n(t), dcm_to_quat(traj.C_nb(t)),
                   pos_std_m=stds.get("pos", 0.1), vel_std_m_s=stds.get("vel", 0.05),
                   att_std_rad=stds.get("att", 0.005))


# ----------------------------------------------------------- linearisation
NAV_ID = slice(P_ID.start, PHI_ID.stop)   # position, velocity, attitude: the kinematic errors


def _propagate_true(nom, w, f, T):
    w_ie = tuple(ORIGIN.earth_rate_n().tolist())
    grav = gravity_tuples(ORIGIN.gravity_model())
    return strapdown_step(nom, w, f, w, f, T, w_ie, grav)


def _error(a, b):
    """True-minus-estimated kinematic error (dp, dv, phi) of nominal states a (true), b."""
    dphi = log_so3(quat_to_dcm(a.q_nb) @ quat_to_dcm(b.q_nb).T)
    return np.concatenate((np.subtract(a.p_n, b.p_n), np.subtract(a.v_n, b.v_n), dphi))


def test_F_matches_finite_differences_of_the_nonlinear_propagation():
    q = dcm_to_quat(quat_to_dcm(rotvec_to_quat([0.2, -0.3, 1.1])))
    nom = NominalState((5.0, -3.0, -10.0), (4.0, -2.0, 0.5), tuple(q.tolist()),
                       (0.01, -0.02, 0.03), (1e-3, -2e-3, 5e-4))
    w, f = (0.3, -0.2, 0.5), (1.0, -0.5, -9.6)
    T = 1e-3
    est, f_n = _propagate_true(nom, w, f, T)
    F = error_state_F(quat_to_dcm(nom.q_nb), np.array(f_n), ORIGIN.earth_rate_n(),
                      ORIGIN.gravity_model().G_nn)
    for j in range(N_STATES):
        step = 1e-3 if j < BA_ID.start else 1e-4
        cols = []
        for sgn in (1.0, -1.0):
            dx = np.zeros(N_STATES)
            dx[j] = sgn * step
            # The true state is the estimate corrected by the error dx (errors are true - est).
            true = NominalState(
                tuple(np.add(nom.p_n, dx[P_ID])), tuple(np.add(nom.v_n, dx[V_ID])),
                tuple(quat_mul(rotvec_to_quat(dx[PHI_ID]), nom.q_nb)),
                tuple(np.add(nom.ba_b, dx[BA_ID])), tuple(np.add(nom.bg_b, dx[BG_ID])))
            true_next, _ = _propagate_true(true, w, f, T)
            cols.append((_error(true_next, est) - dx[NAV_ID]) / T)
        fd = (cols[0] - cols[1]) / (2.0 * step)
        np.testing.assert_allclose(fd, F[NAV_ID, j],
                                   atol=2e-2 * max(1.0, np.abs(F[NAV_ID, j]).max()),
                                   err_msg=f"column {j}")


def test_filter_transition_matrix_is_I_plus_F_T():
    ekf = _ekf()
    traj = CircleClimb()
    _start(ekf, traj)
    samples = list(measured_imu(traj, ORIGIN, ekf.imu, 0.0, 0.02))
    for s in samples:
        ekf.propagate(s.t, s.w_ib_b, s.f_b)
    T = samples[-1].t - samples[-2].t
    Phi = ekf.Phi_last
    F = (Phi - np.eye(N_STATES)) / T
    C = ekf.C_nb
    np.testing.assert_allclose(F[V_ID, BA_ID], -C, atol=1e-12)
    np.testing.assert_allclose(F[PHI_ID, BG_ID], -C, atol=1e-12)
    # -[f_n x]: antisymmetric with the specific force on its off-diagonal.
    S = F[V_ID, PHI_ID]
    np.testing.assert_allclose(S, -S.T, atol=1e-12)
    f_n = np.array([S[2, 1], S[0, 2], S[1, 0]]) * -1.0
    assert np.linalg.norm(f_n) == pytest.approx(np.linalg.norm(samples[-1].f_b), rel=0.01)


def test_covariance_propagation_matches_van_loan():
    spec = ImuSpec.adis16488(200.0)
    ekf = _ekf(spec)
    ekf.initialize(0.0, [0, 0, 0], [0, 0, 0], [1, 0, 0, 0], pos_std_m=0.1, vel_std_m_s=0.01,
                   att_std_rad=1e-3)
    P0 = ekf.P
    g = ORIGIN.gravity_n(np.zeros(3))
    f_b = -g  # at rest, level: constant F
    for k in range(1, 201):
        ekf.propagate(k / 200.0, ORIGIN.earth_rate_n(), f_b)
    F = error_state_F(np.eye(3), -g, ORIGIN.earth_rate_n(), ORIGIN.gravity_model().G_nn)
    Qc = np.diag(ekf.process_noise_density)
    Phi, Qd = van_loan(F, Qc, 1.0)
    P_exact = Phi @ P0 @ Phi.T + Qd
    d = np.sqrt(np.diag(P_exact))
    # First-order Phi = I + F T per step: the doubly integrated couplings (bias to position)
    # come out as (1 - T/t) of the exact value, 0.5 % after 1 s at 200 Hz, less later.
    np.testing.assert_allclose(ekf.P / np.outer(d, d), P_exact / np.outer(d, d), atol=6e-3)


# ------------------------------------------------------------------ fusion
def _fly(ekf, traj, t1, fixes, seed=0, deliver=None):
    """Propagate on the trajectory's measured IMU; fuse ``fixes`` {k: (t, z)} per sample index."""
    rng = np.random.default_rng(seed)
    samples = list(measured_imu(traj, ORIGIN, ekf.imu, 0.0, t1, rng))
    for k, s in enumerate(samples):
        ekf.propagate(s.t, s.w_ib_b, s.f_b)
        for t, z in (deliver or fixes).get(k, []):
            ekf.fuse_position(t, z, np.eye(3) * 0.01)
    return samples


def _flown(t1):
    """A default filter started on `CircleClimb` at 0 and flown to ``t1`` (s) without fixes."""
    traj = CircleClimb()
    ekf = _ekf()
    _start(ekf, traj)
    _fly(ekf, traj, t1, {})
    return traj, ekf


def test_delayed_fixes_give_the_same_estimate_as_on_time_fixes():
    traj = CircleClimb()
    rng = np.random.default_rng(4)
    rate = 200
    fixes = {}
    for k in range(100, 2000, 100):
        t = k / rate
        fixes[k] = [(t, traj.p_n(t) + rng.normal(0, 0.1, 3))]
    # The same fixes delivered 0.3 s late, one of them overtaken by the next.
    late = {}
    for k, v in fixes.items():
        late.setdefault(k + 60, []).extend(v)
    a, b = _ekf(), _ekf()
    _start(a, traj)
    _start(b, traj)
    _fly(a, traj, 10.0, fixes, seed=9)
    _fly(b, traj, 10.0, fixes, seed=9, deliver=late)
    assert np.linalg.norm(a.p_n - b.p_n) < 1e-3
    np.testing.assert_allclose(a.P, b.P, atol=1e-9)


def test_delayed_fixes_after_levelling_replay_the_second_order_terms_exactly():
    # The bias sphere of the last stationary update is part of the replayed history.
    traj = paper_flight(t_takeoff_s=2.0, climb_s=3.0, spin_s=4.0, flight_s=20.0)
    rng = np.random.default_rng(8)
    fixes = {k: [(k / 200, traj.p_n(k / 200) + rng.normal(0, 0.05, 3))]
             for k in range(420, 1560, 10)}
    late = {}   # 0.15 s late; every fifth one overtaken by the next
    for k, v in fixes.items():
        late.setdefault(k + (45 if k % 50 == 0 else 30), []).extend(v)
    out = []
    for deliver in (None, late):
        ekf = _ekf()
        _start(ekf, traj, att=0.03)
        samples = list(measured_imu(traj, ORIGIN, ekf.imu, 0.0, 8.0, np.random.default_rng(2)))
        for k, smp in enumerate(samples):
            ekf.propagate(smp.t, smp.w_ib_b, smp.f_b)
            if smp.t < 2.0 and k % 20 == 19:
                ekf.fuse_stationary(smp.t)
            for t, z in (deliver or fixes).get(k, []):
                ekf.fuse_position(t, z, np.eye(3) * 0.05**2)
        out.append(ekf)
    a, b = out
    assert a.fused_count == b.fused_count > 100
    np.testing.assert_allclose(a.accel_bias_m_s2, b.accel_bias_m_s2, atol=1e-9)
    assert np.linalg.norm(a.p_n - b.p_n) < 1e-6
    np.testing.assert_allclose(a.P, b.P, atol=1e-9)


def test_out_of_order_fixes_are_fused_in_time_order():
    traj = CircleClimb()
    a, b = _ekf(), _ekf()
    _start(a, traj)
    _start(b, traj)
    z1, z2 = traj.p_n(1.0) + 0.05, traj.p_n(1.2) - 0.05
    _fly(a, traj, 1.4, {200: [(1.0, z1)], 240: [(1.2, z2)]})
    _fly(b, traj, 1.4, {270: [(1.2, z2), (1.0, z1)]})
    assert np.linalg.norm(a.p_n - b.p_n) < 1e-6


def test_fix_older_than_the_history_is_rejected_and_changes_nothing():
    traj, ekf = _flown(2.0)
    p, P = ekf.p_n, ekf.P
    res = ekf.fuse_position(2.0 - 0.6, traj.p_n(1.4), np.eye(3) * 0.01)
    assert not res.accepted and res.reason == "too_old"
    res = ekf.fuse_position(2.5, traj.p_n(2.5), np.eye(3) * 0.01)
    assert not res.accepted and res.reason == "future"
    np.testing.assert_array_equal(ekf.p_n, p)
    np.testing.assert_array_equal(ekf.P, P)


@pytest.mark.parametrize(
    "cov, match",
    [
        (np.array([[0.01, 0.001, 0], [0, 0.01, 0], [0, 0, 0.01]]), "symmetric"),
        (-np.eye(3) * 0.01, "positive semi-definite"),
        (np.eye(3) * np.nan, "finite"),
        (np.eye(2), "3x3"),
    ],
)
def test_bad_fix_covariance_is_an_error_and_changes_nothing(cov, match):
    traj, ekf = _flown(0.5)
    p, P = ekf.p_n, ekf.P
    with pytest.raises(InputError, match=match):
        ekf.fuse_position(0.5, traj.p_n(0.5), cov)
    np.testing.assert_array_equal(ekf.p_n, p)
    np.testing.assert_array_equal(ekf.P, P)


def test_bad_imu_samples_are_errors_and_change_nothing():
    ekf = _ekf()
    ekf.initialize(0.0, [0, 0, 0], [0, 0, 0], [1, 0, 0, 0])
    ekf.propagate(0.005, [0, 0, 0], [0, 0, -9.81])
    p, P = ekf.p_n, ekf.P
    for w, f, t in (([np.inf, 0, 0], [0, 0, -9.81], 0.01), ([0, 0, 0], [0, np.nan, 0], 0.01),
                    ([0, 0, 0], [0, 0, -9.81], 0.005), ([0, 0], [0, 0, -9.81], 0.01)):
        with pytest.raises(InputError):
            ekf.propagate(t, w, f)
    np.testing.assert_array_equal(ekf.p_n, p)
    np.testing.assert_array_equal(ekf.P, P)
    with pytest.raises(InputError, match="before initialize"):
        InsEkf(ImuSpec.adis16488(), ORIGIN).propagate(0.0, [0, 0, 0], [0, 0, 0])


def test_the_filter_alone_gates_a_persistent_offset_and_never_resets():
    # Whether to reset is the aiding layer's decision (swarm_relnav.aiding.reset).
    traj = CircleClimb()
    ekf = _ekf()
    _start(ekf, traj)
    samples = list(measured_imu(traj, ORIGIN, ekf.imu, 0.0, 4.0, np.random.default_rng(2)))
    n_fixes = 0
    for k, s in enumerate(samples):
        ekf.propagate(s.t, s.w_ib_b, s.f_b)
        if k % 20 == 0 and k > 0:
            r = ekf.fuse_position(s.t, traj.p_n(s.t) + [30.0, 0, 0], np.eye(3) * 0.01)
            n_fixes += 1
            assert not r.accepted and r.reason == "gate" and not r.reset
    assert ekf.reset_count == 0 and ekf.fused_count == 0 and ekf.rejected_count == n_fixes
    # It coasted (a few metres of drift) instead of jumping onto the 30 m offset.
    assert np.linalg.norm(ekf.p_n - traj.p_n(4.0)) < 10.0


def test_reset_position_sets_the_fix_and_widens_the_velocity_and_is_replayed():
    traj, ekf = _flown(2.0)
    z = traj.p_n(1.8) + [30.0, 0.0, 0.0]
    R = np.diag([0.01, 0.02, 0.03])
    assert ekf.reset_position(1.8, z, R, vel_std_m_s=2.0)      # 0.2 s in the past
    assert ekf.reset_count == 1
    P = ekf.P
    # 0.2 s of propagation after the reset: the position sits on the fix plus v dt.
    assert np.linalg.norm(ekf.p_n - traj.p_n(2.0) - [30.0, 0, 0]) < 0.1
    assert np.all(np.diag(P)[V_ID] >= 4.0) and np.all(np.diag(P)[P_ID] < 4.0 * 0.2**2 + 0.1)
    assert not ekf.reset_position(0.5, z, R, vel_std_m_s=2.0)  # before the history
    assert ekf.reset_count == 1
    np.testing.assert_array_equal(ekf.P, P)


def test_a_layout_with_an_extra_block_gives_the_same_core_estimate():
    # A later state (a per-source bias, say) is one more block of the layout; uncorrelated,
    # without dynamics and unobserved it leaves the 15 core states as they were.
    traj = CircleClimb()
    grown = CORE_LAYOUT.extended(("b_src", 3))
    assert grown.size == N_STATES + 3 and grown["b_src"] == slice(15, 18)
    assert grown["p"] == P_ID and grown["bg"] == BG_ID
    rng = np.random.default_rng(4)
    fixes = {k: [((k - 30) / 200, traj.p_n((k - 30) / 200) + rng.normal(0, 0.1, 3))]
             for k in range(100, 1000, 40)}           # 0.15 s late, as from a radio
    out = []
    for layout, extra in ((CORE_LAYOUT, None), (grown, {"b_src": 0.5})):
        ekf = InsEkf(ImuSpec.adis16488(), ORIGIN, layout=layout)
        ekf.initialize(0.0, traj.p_n(0.0), traj.v_n(0.0), dcm_to_quat(traj.C_nb(0.0)),
                       pos_std_m=0.1, vel_std_m_s=0.05, att_std_rad=0.005, extra_std=extra)
        _fly(ekf, traj, 5.0, {}, seed=3, deliver=fixes)
        out.append(ekf)
    core, big = out
    assert big.P.shape == (18, 18) and big.fused_count == core.fused_count > 20
    np.testing.assert_allclose(big.P[:N_STATES, :N_STATES], core.P, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(big.p_n, core.p_n, rtol=0, atol=1e-9)
    np.testing.assert_allclose(big.q_nb, core.q_nb, rtol=0, atol=1e-12)
    np.testing.assert_allclose(big.P[grown["b_src"], grown["b_src"]], np.eye(3) * 0.25)
    assert np.all(big.P[grown["b_src"], :N_STATES] == 0.0)
    np.testing.assert_array_equal(big.block("b_src"), np.zeros(3))
    with pytest.raises(InputError, match="b_src"):
        InsEkf(ImuSpec.adis16488(), ORIGIN, layout=grown).initialize(
            0.0, [0, 0, 0], [0, 0, 0], [1, 0, 0, 0])
    with pytest.raises(InputError, match="layout"):
        InsEkf(ImuSpec.adis16488(), ORIGIN, layout=StateLayout([("p", 3), ("v", 3)]))


def test_zero_velocity_and_rate_updates_level_and_find_the_gyro_bias():
    spec = ImuSpec.adis16488()
    traj = Stationary((0.0, 0.0, -0.3), yaw_rad=0.4)
    ekf = _ekf(spec)
    q0 = dcm_to_quat(traj.C_nb(0.0))
    q_err = quat_mul(rotvec_to_quat([0.01, -0.01, 0.0]), q0)  # 0.57 deg tilt error
    ekf.initialize(0.0, traj.p_n(0.0), [0, 0, 0], q_err, pos_std_m=0.05, vel_std_m_s=0.05,
                   att_std_rad=[0.02, 0.02, 0.05])
    rng = np.random.default_rng(3)
    t = np.arange(1, 30 * 200 + 1) / 200.0
    w, f = ideal_imu_batch(traj, ORIGIN, t)
    model = ImuErrorModel(spec, rng)
    wm, fm = model.corrupt_batch(t, w, f)
    for k in range(t.size):
        ekf.propagate(t[k], wm[k], fm[k])
        if k % 20 == 19:
            ekf.fuse_stationary(t[k])
    tilt = log_so3(traj.C_nb(0.0) @ ekf.C_nb.T)
    # Levelling: tilt error limited by the uncalibrated horizontal accel bias (16 mg ~ 0.016 rad).
    assert np.linalg.norm(tilt[:2]) < 0.03
    np.testing.assert_allclose(ekf.gyro_bias_rad_s, model.gyro_bias_rad_s, atol=2e-4)
    assert np.linalg.norm(ekf.v_n) < 0.01
    assert ekf.pos_std_m.max() < 0.1


PHI_H_ID = slice(PHI_ID.start, PHI_ID.start + 2)   # horizontal attitude errors (north, east)


@pytest.mark.parametrize("second_order", [False, True])
def test_levelling_keeps_the_down_axis_bias_variance_above_the_curvature_term(second_order):
    # E[(g |phi_h|^2 / 2)^2] = (g^2 / 2) tr(P_hh^2) + (g^2 / 4) (tr P_hh)^2: with 16 mg of
    # horizontal bias uncertainty the levelled tilt stays uncertain to ~12 mrad: 0.22 mg.
    spec = ImuSpec.adis16488()
    traj = Stationary((0.0, 0.0, -0.3), yaw_rad=0.4)
    ekf = _ekf(spec, second_order_levelling=second_order)
    ekf.initialize(0.0, traj.p_n(0.0), [0, 0, 0], dcm_to_quat(traj.C_nb(0.0)),
                   pos_std_m=0.05, vel_std_m_s=0.05, att_std_rad=[0.02, 0.02, 0.05])
    samples = list(measured_imu(traj, ORIGIN, spec, 0.0, 10.0, np.random.default_rng(1)))
    for k, smp in enumerate(samples):
        ekf.propagate(smp.t, smp.w_ib_b, smp.f_b)
        if k % 20 == 19:
            ekf.fuse_stationary(smp.t)
    P = ekf.P
    g = np.linalg.norm(ORIGIN.gravity_model().g0_n)
    P_hh = P[PHI_H_ID, PHI_H_ID]
    floor = 0.5 * g * g * np.trace(P_hh @ P_hh) + 0.25 * g * g * np.trace(P_hh) ** 2
    down_b = ekf.C_nb[2]
    var = down_b @ P[BA_ID, BA_ID] @ down_b
    assert np.sqrt(floor) > 0.2e-3 * g
    if second_order:
        assert var >= floor * (1 - 1e-9)
    else:
        assert var < 0.5 * floor      # first order the stationary updates beat the curvature
    assert np.all(np.linalg.eigvalsh(P) > -1e-15)


def test_check_position_tests_without_changing_the_state():
    traj, ekf = _flown(1.0)
    p, P = ekf.p_n, ekf.P
    good = ekf.check_position(1.0, traj.p_n(1.0), np.eye(3) * 0.01)
    bad = ekf.check_position(1.0, traj.p_n(1.0) + [20.0, 0, 0], np.eye(3) * 0.01)
    assert good.accepted and not bad.accepted and bad.test_ratio > 1.0
    np.testing.assert_array_equal(ekf.p_n, p)
    np.testing.assert_array_equal(ekf.P, P)
    fused = ekf.fuse_position(1.0, traj.p_n(1.0), np.eye(3) * 0.01)
    assert fused.nis == pytest.approx(good.nis)


def test_block_update_equals_the_generic_joseph_update():
    rng = np.random.default_rng(8)
    A = rng.normal(size=(N_STATES, N_STATES))
    P = A @ A.T + np.eye(N_STATES)
    R = np.diag([0.04, 0.09, 0.01])
    y = rng.normal(size=3)
    for dt in (0.0, 0.004):
        H = np.zeros((3, N_STATES))
        H[:, P_ID] = np.eye(3)
        H[:, V_ID] = dt * np.eye(3)
        blocks = [(P_ID, 1.0), (V_ID, dt)]
        a, b = correct(P, y, H, R), correct_blocks(P, y, blocks, R)
        np.testing.assert_allclose(b.P, a.P, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(b.dx, a.dx, rtol=1e-10, atol=1e-12)
        assert b.nis == pytest.approx(a.nis, rel=1e-12)
