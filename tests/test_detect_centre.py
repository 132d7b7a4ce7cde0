"""Centre estimates on the paper's flight (UAV circling the UGV, 8 m radius, 5 m/s, climbing).

``centroid`` (the paper) sits on the near outline: its mean in-plane offset
from the true centre lies in the paper's 0.1–0.42 m; ``model`` (known
attitude) must stay within 0.05 m on average. Offsets are measured in the
scan plane: one plane cannot see where across it the UAV's centre was.
"""

from __future__ import annotations

import numpy as np
import pytest

from swarm_relnav.fix import ObserverPose
from swarm_relnav.laser import BeamModel, Cuboid, ScanGeometry, simulate_sweep
from swarm_relnav.laser.centre import centroid_centre, model_centre
from swarm_relnav.laser.detect import DetectorConfig, LaserDetector
from swarm_relnav.rotation import euler_to_dcm, euler_to_quat
from swarm_relnav.wire import NavState

GEOM = ScanGeometry.paper()
POSE = ObserverPose(np.array([0.0, 0.0, -0.5]), np.eye(3), 0.0, cov_pos_n=[0.02**2] * 3,
                    cov_att_n=[1e-6] * 3, sigma_phi_rad=1e-3)
RADIUS_M, SPEED_M_S = 8.0, 5.0


def _uav(t):
    """Position, velocity and attitude of the circling, climbing UAV at t (s)."""
    a = SPEED_M_S / RADIUS_M * t
    alt = 2.0 + 10.0 * t / 50.0
    p = np.array([RADIUS_M * np.cos(a), RADIUS_M * np.sin(a), -alt])
    v = SPEED_M_S * np.array([-np.sin(a), np.cos(a), 0.0]) + [0.0, 0.0, -0.2]
    euler = (0.04 * np.sin(3 * t), -0.08, a + np.pi / 2)          # banked, nose forward
    return p, v, euler


def _offsets(method: str, duration_s: float) -> np.ndarray:
    det = LaserDetector(GEOM, DetectorConfig(ground_d_m=0.0, centre=method))
    C_ns, p_s_n = POSE.scanner_pose(det.mount)
    normal_n = C_ns[:, 2]
    beam = BeamModel()
    rng = np.random.default_rng(3)
    out = []
    for k in range(int(duration_s / GEOM.scan_period_s)):
        t = k * GEOM.scan_period_s
        scan = simulate_sweep(GEOM, t, lambda tt: (C_ns, p_s_n),
                              lambda tt: [Cuboid(_uav(tt)[0], euler_to_dcm(*_uav(tt)[2]))],
                              ground_d_m=0.0, beam=beam, rng=rng)
        p, v, euler = _uav(t)
        state = NavState("uav1", k, t, "uav", p, v, euler_to_quat(*euler), np.full(3, 0.3),
                         "radio")
        for fix in det.process(scan, POSE, [state]):
            e = fix.p_n - _uav(fix.t)[0]
            out.append(np.linalg.norm(e - (e @ normal_n) * normal_n))
            assert fix.method == method
    return np.array(out)


@pytest.mark.slow
def test_centroid_offset_in_paper_range_and_model_within_5_cm():
    centroid = _offsets("centroid", 40.0)
    model = _offsets("model", 40.0)
    print(f"centre offset: centroid mean {centroid.mean():.3f} m ({centroid.min():.2f}-"
          f"{centroid.max():.2f}), model mean {model.mean():.3f} m (max {model.max():.3f})")
    assert centroid.size >= 20 and model.size >= 20          # 8 crossings, several fixes each
    assert 0.1 <= centroid.mean() <= 0.42
    assert model.mean() <= 0.05


def test_model_beats_centroid_on_random_poses_with_exact_geometry():
    """Without noise or timing: the model recovers the centre, the centroid does not."""
    from swarm_relnav.laser import simulate_scan
    rng = np.random.default_rng(9)
    C_ns, p_s_n = POSE.scanner_pose(LaserDetector(GEOM).mount)
    err_c, err_m = [], []
    for _ in range(60):
        C_nb = euler_to_dcm(rng.normal(0, 0.1), rng.normal(0, 0.1), rng.uniform(-np.pi, np.pi))
        c_s = np.array([rng.uniform(3, 15), rng.uniform(1, 10), rng.uniform(-0.1, 0.1)])
        box = Cuboid(p_s_n + C_ns @ c_s, C_nb)
        r = simulate_scan(GEOM, C_ns, p_s_n, [box]).ranges_m
        rays = np.flatnonzero(~np.isnan(r))
        if rays.size < 3:
            continue
        sig = np.full(rays.size, 0.03)
        th = GEOM.theta_rad[rays]
        cen = centroid_centre(r[rays], th, sig, 1e-3, 0.1, 0.2)
        mod = model_centre(r[rays], th, sig, 1e-3, C_ns.T @ C_nb, box.half_m, c_s[2], 0.03, 0.2)
        err_c.append(np.linalg.norm(cen.x_s[:2] - c_s[:2]))
        err_m.append(np.linalg.norm(mod.x_s[:2] - c_s[:2]))
    assert len(err_m) >= 50
    assert np.mean(err_m) < 0.03 < 0.1 < np.mean(err_c)


def test_model_fit_is_exact_where_rays_graze_a_face():
    """Exact geometry, the scanner looking at the UAV's near face and at its top or
    bottom face at grazing incidence (a vertical plane, the UAV 1.5-4 m away and up to
    1 m above or below the scanner): the least-squares fit recovers the centre to the
    millimetre in most poses. Segments cut by the end of the field of view are left out (their
    hidden part is not in any fit)."""
    from swarm_relnav.laser import simulate_scan
    rng = np.random.default_rng(11)
    C_ns, p_s_n = POSE.scanner_pose(LaserDetector(GEOM).mount)
    edge = GEOM.theta_rad[[0, -1]]
    err = []
    for _ in range(200):
        C_nb = euler_to_dcm(rng.normal(0, 0.1), rng.normal(0, 0.1), rng.uniform(-np.pi, np.pi))
        c_s = np.array([rng.uniform(-1.0, 1.0), rng.uniform(1.5, 4.0), rng.uniform(-0.1, 0.1)])
        box = Cuboid(p_s_n + C_ns @ c_s, C_nb)
        r = simulate_scan(GEOM, C_ns, p_s_n, [box]).ranges_m
        rays = np.flatnonzero(~np.isnan(r))
        if rays.size < 3 or np.any(np.isin(GEOM.theta_rad[rays[[0, -1]]], edge)):
            continue
        mod = model_centre(r[rays], GEOM.theta_rad[rays], np.full(rays.size, 0.03), 1e-3,
                           C_ns.T @ C_nb, box.half_m, c_s[2], 0.03, 0.2)
        err.append(np.linalg.norm(mod.x_s[:2] - c_s[:2]))
    err = np.array(err)
    assert err.size >= 150
    print(f"model centre, exact geometry: median {np.median(err):.4f} m, "
          f"75th {np.percentile(err, 75):.4f} m, 95th {np.percentile(err, 95):.4f} m")
    # Where a face is seen end to end the fit is exact; where one face alone is seen,
    # its direction keeps the start and the error is of the order of the ray spacing.
    assert np.median(err) < 1e-3 and np.percentile(err, 75) < 0.02


def test_uav_on_the_ground_is_fitted_and_its_covariance_holds_the_error():
    """A UAV standing on the ground 2-4 m from a scanner 0.7 m up: the ground band takes
    its lower 20 cm, leaving a few rays on its near face's top and its top face. The
    first Gauss-Newton start then sits where those rays are cast at the wrong face (the
    fit stopped 0.17 m off, its covariance claiming 4 cm); the fit starts again from the
    cheapest point around it. The in-plane error is then within a few centimetres and
    its covariance, from the fit's information, holds it: the mean 2-dof NEES of the
    fixes is about or below its expected 2, not 20-100."""
    det_cfg = DetectorConfig(ground_d_m=0.0, centre="model", model_spread_m=0.01)
    pose = ObserverPose(np.array([0.0, 0.0, -0.7]), np.eye(3), 0.0, cov_pos_n=[1e-12] * 3,
                        cov_att_n=[1e-14] * 3, sigma_phi_rad=1e-7)
    half_d = Cuboid(np.zeros(3), np.eye(3)).half_m[2]
    C_ns, p_s_n = pose.scanner_pose(LaserDetector(GEOM, det_cfg).mount)
    A = C_ns[:, :2]                                   # the plane's in-plane axes in n
    errs, nees = [], []
    for dist in (2.0, 3.0, 4.0):
        for yaw in (0.0, 0.5, 1.0, 1.5):
            det = LaserDetector(GEOM, det_cfg)
            p = np.array([dist, 0.0, -half_d])
            boxes = [Cuboid(p, euler_to_dcm(0.0, 0.0, yaw))]
            rng = np.random.default_rng(5)
            for k in range(40):
                t = k * GEOM.scan_period_s
                scan = simulate_sweep(GEOM, t, lambda tt: (C_ns, p_s_n),
                                      lambda tt, b=boxes: b, ground_d_m=0.0, beam=BeamModel(),
                                      rng=rng)
                state = NavState("uav1", k, t, "uav", p, np.zeros(3),
                                 euler_to_quat(0.0, 0.0, yaw), np.full(3, 0.05), "laser")
                for fix in det.process(scan, pose, [state]):
                    e = A.T @ (fix.p_n - p)
                    errs.append(np.linalg.norm(e))
                    nees.append(e @ np.linalg.solve(A.T @ fix.cov_n @ A, e))
    errs, nees = np.array(errs), np.array(nees)
    print(f"on the ground: {errs.size} fixes, error median {np.median(errs):.3f} m, "
          f"max {errs.max():.3f} m, NEES mean {nees.mean():.2f}")
    assert errs.size >= 100
    assert np.median(errs) < 0.02 and errs.max() < 0.08
    assert nees.mean() < 3.0


def test_model_covariance_holds_the_error_of_an_offset_prior_across_the_plane():
    """The cut of a box turned against the plane changes with its offset d across it, and
    d comes from the UAV's NavState. With that state 0.15 m off across the plane the
    centre moves up to 0.11 m in the plane. Declaring the state's σ (0.15 m), the fix's
    covariance holds that error (``d_std_m``, the fit at the two sigma points); a state
    that claims 1 mm gets the covariance of the fit alone, which does not."""
    pose = ObserverPose(np.array([0.0, 0.0, -0.7]), np.eye(3), 0.0, cov_pos_n=[1e-12] * 3,
                        cov_att_n=[1e-14] * 3, sigma_phi_rad=1e-7)
    C_ns, p_s_n = pose.scanner_pose(LaserDetector(GEOM).mount)
    A = C_ns[:, :2]
    nees = {0.15: [], 0.001: []}
    for yaw in (0.4, 0.8):
        for d_err in (-0.15, 0.15):
            for std, out in nees.items():
                det = LaserDetector(GEOM, DetectorConfig(ground_d_m=0.0, centre="model"))
                boxes = [Cuboid(np.array([8.0, 0.0, -8.0]), euler_to_dcm(0.1, 0.1, yaw))]
                p = boxes[0].p_n
                rng = np.random.default_rng(3)
                for k in range(40):
                    t = k * GEOM.scan_period_s
                    scan = simulate_sweep(GEOM, t, lambda tt: (C_ns, p_s_n),
                                          lambda tt, b=boxes: b, ground_d_m=0.0,
                                          beam=BeamModel(), rng=rng)
                    state = NavState("uav1", k, t, "uav", p + d_err * C_ns[:, 2], np.zeros(3),
                                     euler_to_quat(0.1, 0.1, yaw), np.full(3, std), "laser")
                    for fix in det.process(scan, pose, [state]):
                        e = A.T @ (fix.p_n - p)
                        out.append(e @ np.linalg.solve(A.T @ fix.cov_n @ A, e))
    with_d, without_d = np.mean(nees[0.15]), np.mean(nees[0.001])
    print(f"offset prior: {len(nees[0.15])} fixes, in-plane NEES with the state's σ "
          f"{with_d:.2f}, with 1 mm {without_d:.2f}")
    assert len(nees[0.15]) >= 40
    assert with_d < 2.0 < 3.0 < without_d


def test_offset_term_survives_a_prior_clipped_into_the_reach():
    """A state whose offset across the plane lies beyond the box's reach is clipped to
    90 % of it for the cut; its outer sigma point clips onto that cut and says nothing,
    and the inner one's shift counts whole (not half, as one of two)."""
    from swarm_relnav.laser import simulate_scan
    from swarm_relnav.laser.centre import support_half_m
    C_ns, p_s_n = POSE.scanner_pose(LaserDetector(GEOM).mount)
    C_nb = euler_to_dcm(0.1, 0.1, 0.6)
    c_s = np.array([0.0, 3.0, 0.0])
    box = Cuboid(p_s_n + C_ns @ c_s, C_nb)
    r = simulate_scan(GEOM, C_ns, p_s_n, [box]).ranges_m
    rays = np.flatnonzero(~np.isnan(r))
    reach = support_half_m(C_ns.T @ C_nb, box.half_m)
    args = (r[rays], GEOM.theta_rad[rays], np.full(rays.size, 0.03), 1e-3, C_ns.T @ C_nb,
            box.half_m, 1.2 * reach, 0.01, 0.2)
    nominal = model_centre(*args)
    inner = model_centre(*args[:6], 0.4 * reach, *args[7:])
    with_d = model_centre(*args, d_std_m=0.5 * reach).cov_s[:2, :2]
    shift = inner.x_s[:2] - nominal.x_s[:2]
    assert np.linalg.norm(shift) > 1e-3
    np.testing.assert_allclose(with_d - nominal.cov_s[:2, :2], np.outer(shift, shift),
                               atol=1e-12)
