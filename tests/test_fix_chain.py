"""Frame chain s → t → l → b → g → n of a relative fix, and its covariance against Monte Carlo."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_relnav.errors import InputError
from swarm_relnav.fix import ObserverPose, propagate_fix
from swarm_relnav.laser import Cuboid, ScanGeometry, TurretMount, simulate_scan
from swarm_relnav.laser.centre import centroid_centre
from swarm_relnav.rotation import euler_to_dcm, rot_z, rotvec_to_dcm

MOUNT = TurretMount(r_l_b=[0.4, -0.1, -0.6], C_bl=rot_z(0.05))


def _pose(**kw) -> ObserverPose:
    base = dict(p_b_n=np.array([20.0, -5.0, -0.4]), C_nb=euler_to_dcm(0.03, -0.02, 0.8),
                phi_s_rad=0.4)
    base.update(kw)
    return ObserverPose(**base)


def test_noise_free_chain_is_the_mount_transform():
    pose = _pose()
    x_s = np.array([7.0, 3.0, 0.0])
    out = propagate_fix(x_s, np.zeros((3, 3)), MOUNT, pose)
    C_ns, p_s_n = MOUNT.scanner_pose(pose.p_b_n, pose.C_nb, pose.phi_s_rad)
    np.testing.assert_allclose(out.p_n, p_s_n + C_ns @ x_s, atol=1e-12)
    np.testing.assert_allclose(out.rel_g, out.p_n - pose.p_b_n, atol=1e-12)
    np.testing.assert_allclose(out.obs_p_n, pose.p_b_n)
    np.testing.assert_allclose(out.cov_n, 0.0, atol=1e-15)


def test_jacobians_match_finite_differences():
    x_s = np.array([6.0, 4.0, 0.1])
    eps = 1e-6
    base = propagate_fix(x_s, np.zeros((3, 3)), MOUNT, _pose()).p_n
    # Encoder: sigma_phi alone gives j_phi j_phiᵀ.
    sig = 1e-3
    cov_phi = propagate_fix(x_s, np.zeros((3, 3)), MOUNT, _pose(sigma_phi_rad=sig)).cov_n
    p_plus = propagate_fix(x_s, np.zeros((3, 3)), MOUNT, _pose(phi_s_rad=0.4 + eps)).p_n
    j_phi = (p_plus - base) / eps
    np.testing.assert_allclose(cov_phi, sig**2 * np.outer(j_phi, j_phi), rtol=1e-5, atol=1e-14)
    # Attitude about the n x axis: C_nb,true = (I + [ψ×]) C_nb.
    var = 1e-6
    cov_att = propagate_fix(x_s, np.zeros((3, 3)), MOUNT,
                            _pose(cov_att_n=np.diag([var, 0, 0]))).cov_n
    C_pert = rotvec_to_dcm(np.array([eps, 0, 0])) @ _pose().C_nb
    j_att = (propagate_fix(x_s, np.zeros((3, 3)), MOUNT, _pose(C_nb=C_pert)).p_n - base) / eps
    np.testing.assert_allclose(cov_att, var * np.outer(j_att, j_att), rtol=1e-4, atol=1e-14)


def test_propagated_covariance_matches_monte_carlo():
    """All chain error sources sampled together; each axis σ² within 20 %."""
    geom = ScanGeometry.paper()
    pose = _pose(cov_pos_n=np.diag([0.02**2, 0.03**2, 0.01**2]),
                 cov_att_n=np.diag([0.2e-2, 0.2e-2, 0.5e-2]) ** 2, sigma_phi_rad=0.3e-2)
    C_ns, p_s_n = pose.scanner_pose(MOUNT)
    uav = Cuboid(p_s_n + C_ns @ np.array([9.0, 5.0, 0.05]), euler_to_dcm(0.0, 0.0, 0.4))
    true_r = simulate_scan(geom, C_ns, p_s_n, [uav]).ranges_m
    rays = np.flatnonzero(~np.isnan(true_r))
    r0, th0 = true_r[rays], geom.theta_rad[rays]
    sigma_r = np.full(rays.size, 0.03)
    sigma_th = geom.dtheta_rad / np.sqrt(12.0)
    est = centroid_centre(r0, th0, sigma_r, sigma_th, spread_m=0.0, across_m=0.0)
    predicted = propagate_fix(est.x_s, est.cov_s, MOUNT, pose).cov_n

    rng = np.random.default_rng(11)
    n_mc = 4000
    samples = np.empty((n_mc, 3))
    for i in range(n_mc):
        r = r0 + rng.normal(0.0, 0.03, rays.size)
        th = th0 + rng.uniform(-0.5, 0.5, rays.size) * geom.dtheta_rad
        x_s = np.array([np.mean(r * np.cos(th)), np.mean(r * np.sin(th)), 0.0])
        pert = ObserverPose(
            p_b_n=pose.p_b_n + rng.multivariate_normal(np.zeros(3), pose.cov_pos_n),
            C_nb=rotvec_to_dcm(rng.multivariate_normal(np.zeros(3), pose.cov_att_n)) @ pose.C_nb,
            phi_s_rad=pose.phi_s_rad + rng.normal(0.0, pose.sigma_phi_rad))
        samples[i] = propagate_fix(x_s, np.zeros((3, 3)), MOUNT, pert).p_n
    mc = np.cov(samples.T)
    print("variance ratio MC/propagated (N, E, D):",
          " / ".join(f"{x:.2f}" for x in np.diag(mc) / np.diag(predicted)))
    np.testing.assert_allclose(np.diag(mc), np.diag(predicted), rtol=0.2)
    # The off-diagonal structure agrees too (correlation coefficients within 0.1).
    corr = lambda P: P / np.sqrt(np.outer(np.diag(P), np.diag(P)))  # noqa: E731
    np.testing.assert_allclose(corr(mc), corr(predicted), atol=0.1)


def test_observer_pose_rejects_bad_values():
    with pytest.raises(InputError, match="cov_pos_n"):
        _pose(cov_pos_n=np.array([[1.0, 2.0, 0], [0, 1, 0], [0, 0, 1]]))
    with pytest.raises(InputError, match="C_nb"):
        _pose(C_nb=np.ones((3, 3)))
    with pytest.raises(InputError, match="sigma_phi_rad"):
        _pose(sigma_phi_rad=-1.0)
