"""Ray casting against cuboids and the ground: analytic cases and the paper's construction."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_relnav.errors import InputError
from swarm_relnav.laser import Cuboid, ScanGeometry, TurretMount, simulate_scan, simulate_sweep
from swarm_relnav.laser.crosssection import cross_section_ranges
from swarm_relnav.rotation import rot_z, rotvec_to_dcm

HORIZONTAL = np.eye(3)          # scan plane = the n x–y (north–east) plane


def test_axis_aligned_box_matches_hand_computed_ranges():
    geom = ScanGeometry.paper()
    box = Cuboid([5.0, 0.0, 0.0])                         # near face x = 4.7, |y| <= 0.3
    scan = simulate_scan(geom, HORIZONTAL, np.zeros(3), [box])
    theta = geom.theta_rad
    hit = np.abs(4.7 * np.tan(theta)) <= 0.3
    hit &= np.cos(theta) > 0
    expected = np.where(hit, 4.7 / np.cos(theta), np.nan)
    assert np.count_nonzero(hit) == 29                    # 14 rays either side of θ = 0
    np.testing.assert_allclose(scan.ranges_m, expected, rtol=0, atol=1e-9, equal_nan=True)


def test_rotated_box_corner_first():
    geom = ScanGeometry(theta1_rad=0.0, dtheta_rad=np.deg2rad(0.25), n_rays=3)
    # A 1 m cube turned 45° about the plane normal shows its vertical edge at x = 10 - √2/2.
    box = Cuboid([10.0, 0.0, 0.0], rot_z(np.pi / 4), [1.0, 1.0, 1.0])
    scan = simulate_scan(geom, HORIZONTAL, np.zeros(3), [box])
    assert scan.ranges_m[0] == pytest.approx(10.0 - np.sqrt(0.5), abs=1e-9)
    # Ray 1 (towards +y) meets the face x - y = 10 - √2/2 at (10 - √2/2)/(cos θ - sin θ).
    t = geom.theta_rad[1]
    assert scan.ranges_m[1] == pytest.approx((10 - np.sqrt(0.5)) / (np.cos(t) - np.sin(t)),
                                             abs=1e-9)


def test_misses_are_nan_and_range_window_applies():
    geom = ScanGeometry.paper()
    far = Cuboid([40.0, 0.0, 0.0])                        # beyond 30 m
    off_plane = Cuboid([5.0, 0.0, 0.2])                   # box spans z 0.075..0.325
    scan = simulate_scan(geom, HORIZONTAL, np.zeros(3), [far, off_plane])
    assert np.all(np.isnan(scan.ranges_m))
    close = Cuboid([0.35, 0.0, 0.0])                      # near face at 0.05 m < 0.1 m
    assert np.isnan(simulate_scan(geom, HORIZONTAL, np.zeros(3), [close]).ranges_m[180])


def test_face_seen_edge_on_is_hit_at_its_edge():
    geom = ScanGeometry(theta1_rad=0.0, dtheta_rad=np.deg2rad(0.25), n_rays=1)
    # Ray 0 runs exactly along +x, in the plane of the box's y = 0 face.
    grazing = Cuboid([5.0, 0.3, 0.0])
    assert simulate_scan(geom, HORIZONTAL, np.zeros(3), [grazing]).ranges_m[0] == \
        pytest.approx(4.7, abs=1e-12)
    # ... and in the plane of the bottom face (scan plane level with it).
    level = Cuboid([5.0, 0.0, 0.125])
    assert simulate_scan(geom, HORIZONTAL, np.zeros(3), [level]).ranges_m[0] == \
        pytest.approx(4.7, abs=1e-12)
    beside = Cuboid([5.0, 0.3 + 1e-9, 0.0])
    assert np.isnan(simulate_scan(geom, HORIZONTAL, np.zeros(3), [beside]).ranges_m[0])


def test_ground_plane_and_nearest_hit_wins():
    geom = ScanGeometry.paper()
    C_ns, p_s_n = TurretMount().scanner_pose(np.array([0.0, 0.0, -1.0]), np.eye(3), 0.0)
    scan = simulate_scan(geom, C_ns, p_s_n, [], ground_d_m=0.0)
    # Ray 0 points 45° below the horizon: the ground 1 m below is √2 m away.
    assert scan.ranges_m[0] == pytest.approx(np.sqrt(2.0), abs=1e-9)
    up = int(round(np.deg2rad(135.0) / geom.dtheta_rad))  # θ = 90°
    assert np.isnan(scan.ranges_m[up])
    # A box standing on the ground in front shadows the ground behind it.
    box = Cuboid([3.0, 0.0, -0.5], size_m=[1.0, 1.0, 1.0])
    shadow = simulate_scan(geom, C_ns, p_s_n, [box], ground_d_m=0.0)
    ray_down_30 = int(round(np.deg2rad(45.0 - 10.0) / geom.dtheta_rad))  # θ = −10°
    assert shadow.ranges_m[ray_down_30] == pytest.approx(2.5 / np.cos(np.deg2rad(10.0)),
                                                         abs=1e-9)


def test_random_poses_agree_with_paper_construction():
    geom = ScanGeometry.paper()
    rng = np.random.default_rng(7)
    n_compared = 0
    for _ in range(200):
        C_ns = rotvec_to_dcm(rng.normal(size=3) * 2.0)
        p_s_n = rng.normal(size=3) * 5.0
        dist, ang = rng.uniform(1.0, 25.0), rng.uniform(-np.pi, np.pi)
        centre_s = [dist * np.cos(ang), dist * np.sin(ang), rng.uniform(-0.5, 0.5)]
        box = Cuboid(p_s_n + C_ns @ centre_s, rotvec_to_dcm(rng.normal(size=3) * 2.0),
                     rng.uniform(0.2, 2.0, 3))
        ours = simulate_scan(geom, C_ns, p_s_n, [box]).ranges_m
        paper = cross_section_ranges(geom, C_ns, p_s_n, box)
        paper[~((paper >= geom.range_min_m) & (paper <= geom.range_max_m))] = np.nan
        np.testing.assert_array_equal(np.isnan(ours), np.isnan(paper))
        np.testing.assert_allclose(ours, paper, rtol=0, atol=1e-9, equal_nan=True)
        n_compared += np.count_nonzero(~np.isnan(ours))
    assert n_compared > 2000


def test_sweep_of_static_scene_equals_single_pose_scan():
    geom = ScanGeometry.utm30lx()
    mount = TurretMount(r_l_b=[0.2, 0.0, -0.5])
    pose = mount.scanner_pose(np.zeros(3), rot_z(0.3), 0.7)
    boxes = [Cuboid([6.0, 2.0, -1.0]), Cuboid([-3.0, -1.0, -0.5], size_m=[1, 1, 1])]
    one = simulate_scan(geom, *pose, boxes, ground_d_m=0.0)
    swept = simulate_sweep(geom, 0.0, lambda t: pose, lambda t: boxes, ground_d_m=0.0,
                           n_groups=6)
    np.testing.assert_array_equal(one.ranges_m, swept.ranges_m)


def test_sweep_samples_moving_target_at_each_rays_time():
    geom = ScanGeometry.paper()
    v_n = np.array([0.0, 0.0, -20.0])                     # fast climb through a level plane
    def targets_at(t):
        return [Cuboid(np.array([0.0, 5.0, 0.11]) + v_n * t, size_m=[1.0, 1.0, 0.2])]
    groups = 1080
    swept = simulate_sweep(geom, 0.0, lambda t: (HORIZONTAL, np.zeros(3)), targets_at,
                           n_groups=groups)
    hit = np.flatnonzero(~np.isnan(swept.ranges_m))
    # Rays near θ = 90° (ray 540) see the box only once it has risen into the plane
    # (box bottom z = 0.01 - 20 t <= 0 after t = 0.5 ms; ray 540 fires at 9.4 ms).
    assert 540 in hit
    t_first = geom.ray_offsets_s[hit].min()
    assert t_first >= 0.0005
    static = simulate_scan(geom, HORIZONTAL, np.zeros(3), targets_at(0.0))
    assert np.all(np.isnan(static.ranges_m))


def test_bad_inputs_raise_input_error():
    geom = ScanGeometry.paper()
    with pytest.raises(InputError, match="p_s_n"):
        simulate_scan(geom, np.eye(3), [0.0, np.nan, 0.0])
    with pytest.raises(InputError, match="Cuboid"):
        simulate_scan(geom, np.eye(3), np.zeros(3), ["box"])
    with pytest.raises(InputError, match="size_m"):
        Cuboid([0, 0, 0], size_m=[1, 0, 1])
    with pytest.raises(InputError, match="C_nb"):
        Cuboid([0, 0, 0], C_nb=2 * np.eye(3))
    with pytest.raises(InputError, match="n_groups"):
        simulate_sweep(geom, 0.0, lambda t: (np.eye(3), np.zeros(3)), lambda t: [], n_groups=0)
    with pytest.raises(InputError, match="number of targets"):
        simulate_sweep(geom, 0.0, lambda t: (np.eye(3), np.zeros(3)),
                       lambda t: [Cuboid([5, 0, 0])] * (1 if t < 0.01 else 2))


def test_boxes_along_a_path_equal_boxes_built_one_by_one():
    rng = np.random.default_rng(4)
    p_n = rng.normal(0.0, 10.0, (6, 3))
    C_nb = np.array([rotvec_to_dcm(rng.normal(size=3)) for _ in range(6)])
    boxes = Cuboid.along(p_n, C_nb, [1.0, 0.7, 0.5])
    for box, p, C in zip(boxes, p_n, C_nb, strict=True):
        one = Cuboid(p, C, [1.0, 0.7, 0.5])
        assert box.packed.tobytes() == one.packed.tobytes()
        assert np.array_equal(box.p_n, one.p_n) and np.array_equal(box.C_nb, one.C_nb)
        assert not (box.packed.flags.writeable or box.p_n.flags.writeable
                    or box.size_m.flags.writeable)
    bad = C_nb.copy()
    bad[3] *= 2.0
    with pytest.raises(InputError, match="rotation"):
        Cuboid.along(p_n, bad, [1.0, 0.7, 0.5])
    with pytest.raises(InputError, match="shapes"):
        Cuboid.along(p_n, C_nb[:5], [1.0, 0.7, 0.5])
