"""Detection scenarios against simulated truth (seeded): crossings, false fixes, two UAVs."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_relnav.fix import ObserverPose
from swarm_relnav.laser import (
    BeamModel,
    Cuboid,
    LaserScan,
    ScanGeometry,
    simulate_scan,
    simulate_sweep,
)
from swarm_relnav.laser.detect import DetectorConfig, LaserDetector
from swarm_relnav.rotation import euler_to_dcm, euler_to_quat
from swarm_relnav.wire import NavState

GEOM = ScanGeometry.paper()
PERIOD_S = GEOM.scan_period_s
GROUND_D_M = 0.0
UGV_P_N = np.array([0.0, 0.0, -0.5])
POSE = ObserverPose(UGV_P_N, np.eye(3), 0.0, cov_pos_n=[0.05**2] * 3,
                    cov_att_n=[0.2e-2**2] * 3, sigma_phi_rad=1e-3)
C_NS, P_S_N = POSE.scanner_pose(LaserDetector(GEOM).mount)
BEAM = BeamModel(z_hit=0.97, z_short=0.01, z_max=0.01, z_rand=0.01)


class Uav:
    """A UAV flying a straight line at constant attitude: position at time t."""

    def __init__(self, name, p0_n, v_n, euler):
        self.name, self.p0_n, self.v_n = name, np.asarray(p0_n, float), np.asarray(v_n, float)
        self.C_nb = euler_to_dcm(*euler)
        self.q_nb = euler_to_quat(*euler)

    def p_n(self, t):
        return self.p0_n + self.v_n * t

    def box(self, t):
        return Cuboid(self.p_n(t), self.C_nb)

    def state(self, t, std_m=0.5):
        return NavState(self.name, 0, t, "uav", self.p_n(t), self.v_n, self.q_nb,
                        np.full(3, std_m), "radio")


def clutter(rng, n=10):
    """Boxes of 0.3–2 m in the scan plane, on the ground or on 'rocks' up to 3 m high."""
    boxes = []
    for _ in range(n):
        size = rng.uniform(0.3, 2.0, 3)
        along = rng.choice([-1.0, 1.0]) * rng.uniform(2.5, 25.0)
        lift = rng.choice([0.0, rng.uniform(0.5, 3.0)])
        boxes.append(Cuboid([along, rng.uniform(-0.3, 0.3), GROUND_D_M - size[2] / 2 - lift],
                            euler_to_dcm(0.0, 0.0, rng.uniform(0.0, np.pi)), size))
    return boxes


def learned_detector(scene, rng, **cfg):
    det = LaserDetector(GEOM, DetectorConfig(ground_d_m=GROUND_D_M, **cfg))
    for _ in range(det.config.learn_scans):
        det.process(simulate_scan(GEOM, C_NS, P_S_N, scene, ground_d_m=GROUND_D_M, beam=BEAM,
                                  rng=rng), POSE)
    return det


def random_crossing(rng, t_c):
    """A UAV that crosses the vertical scan plane (normal = east) at time t_c within 20 m."""
    while True:
        along, alt = rng.uniform(-20.0, 20.0), rng.uniform(1.0, 12.0)
        rng_m = np.hypot(along, alt + UGV_P_N[2])
        if 2.0 <= rng_m <= 20.0:
            break
    speed = rng.uniform(2.0, 6.0)
    a = rng.uniform(-np.pi / 3, np.pi / 3)                   # up to 60° off the plane normal
    v = speed * np.array([np.sin(a), np.cos(a) * rng.choice([-1, 1]), rng.uniform(-0.1, 0.1)])
    p_c = np.array([along, 0.0, -alt])
    euler = (rng.normal(0, 0.05), rng.normal(0, 0.05), rng.uniform(-np.pi, np.pi))
    return Uav("uav1", p_c - v * t_c, v, euler)


def run_scans(det, scene, uavs, t0, n_scans, rng, states_of=None):
    """Process n_scans swept scans from t0; return [(t_fix, fix)]."""
    out = []
    for k in range(n_scans):
        t = t0 + k * PERIOD_S
        scan = simulate_sweep(GEOM, t, lambda tt: (C_NS, P_S_N),
                              lambda tt: [u.box(tt) for u in uavs] + scene,
                              ground_d_m=GROUND_D_M, beam=BEAM, rng=rng)
        states = states_of(t) if states_of else [u.state(t) for u in uavs]
        out += [(f.t, f) for f in det.process(scan, POSE, states)]
    return out


def visible_scans(uav, scene, t0, n_scans):
    """Scans in which the UAV (noise-free) shows at least 2 rays, not hidden by clutter."""
    count = 0

    def pose(tt):
        return C_NS, P_S_N

    for k in range(n_scans):
        t = t0 + k * PERIOD_S
        both = simulate_sweep(GEOM, t, pose, lambda tt: [uav.box(tt)] + scene,
                              ground_d_m=GROUND_D_M).ranges_m
        alone = simulate_sweep(GEOM, t, pose, lambda tt: [uav.box(tt)]).ranges_m
        count += np.count_nonzero(both == alone) >= 2
    return count


@pytest.mark.slow
def test_crossings_within_20_m_are_detected():
    """Of the crossings in line of sight, >= 99 % give a fix.

    In line of sight: the noise-free UAV shows at least 2 unoccluded rays in at
    least M + 1 = 3 scans (2-of-3 confirmation needs two, one more for dropouts).
    """
    rng = np.random.default_rng(2024)
    scene = clutter(rng)
    det = learned_detector(scene, rng)
    n_cross, detected, wrong, hidden = 0, 0, 0, 0
    for i in range(200):
        t0 = 100.0 * i
        uav = random_crossing(rng, t_c=t0 + 0.35)
        if visible_scans(uav, scene, t0, 28) < 3:
            hidden += 1
            continue
        fixes = run_scans(det, scene, [uav], t0, 28, rng)
        near = [np.linalg.norm(f.p_n - uav.p_n(t)) < 1.0 for t, f in fixes]
        # Safe: an ambiguous detection may go out as "unknown", never as another UAV.
        wrong += sum(not ok or f.target not in ("uav1", "unknown")
                     for ok, (_, f) in zip(near, fixes, strict=True))
        detected += any(ok and f.target == "uav1" for ok, (_, f) in zip(near, fixes, strict=True))
        n_cross += 1
    print(f"crossings: {detected} of {n_cross} in line of sight detected, {hidden} hidden, "
          f"{wrong} wrong")
    assert n_cross >= 110, (n_cross, hidden)
    assert detected / n_cross >= 0.99, (detected, n_cross)
    assert wrong == 0


@pytest.mark.slow
def test_without_states_a_third_of_the_crossings_are_unknown_fixes():
    """The crossings above with no UAV state on the bus and ``publish_unassociated``: most
    fail the chord test as they enter, and the shape memory covers the rest of their
    crossing, so 50 of the 140 in line of sight give an ``unknown`` fix near the UAV
    (docs/laser.md, Limits); the relapse rule, which keeps walking people out, costs none."""
    rng = np.random.default_rng(2024)
    scene = clutter(rng)
    det = learned_detector(scene, rng, publish_unassociated=True, centre="centroid")
    n_cross, fixed = 0, 0
    for i in range(200):
        t0 = 100.0 * i
        uav = random_crossing(rng, t_c=t0 + 0.35)
        if visible_scans(uav, scene, t0, 28) < 3:
            continue
        fixes = run_scans(det, scene, [uav], t0, 28, rng, states_of=lambda t: [])
        n_cross += 1
        fixed += any(np.linalg.norm(f.p_n - uav.p_n(t)) < 1.0 for t, f in fixes)
    print(f"crossings without states: {fixed} of {n_cross} fixed")
    assert n_cross == 140 and fixed >= 45


@pytest.mark.slow
def test_no_false_fixes_over_10000_scans_with_clutter_ground_and_random_readings():
    rng = np.random.default_rng(77)
    scene = clutter(rng)
    det = learned_detector(scene, rng)
    true_m = simulate_scan(GEOM, C_NS, P_S_N, scene, ground_d_m=GROUND_D_M).ranges_m
    far_uav = Uav("uav1", [5.0, 40.0, -5.0], [0.0, 1.0, 0.0], (0, 0, 0))  # out of the plane
    fixes = 0
    for chunk in range(10):
        # 1000 noisy scans of the static scene drawn at once (beam model per ray).
        truth = np.broadcast_to(np.nan_to_num(true_m, nan=np.inf), (1000, GEOM.n_rays)).ravel()
        truth = np.where(truth > GEOM.range_max_m, np.nan, truth)
        noisy = BEAM.sample(truth, GEOM.range_max_m, rng).reshape(1000, GEOM.n_rays)
        noisy[~((noisy >= GEOM.range_min_m) & (noisy <= GEOM.range_max_m))] = np.nan
        for k in range(1000):
            t = (chunk * 1000 + k) * PERIOD_S
            scan = _scan(noisy[k], t)
            fixes += len(det.process(scan, POSE, [far_uav.state(t)]))
    print(f"false fixes: {fixes} in 10,000 scans ({det.stats.segments} segments, "
          f"{det.stats.candidates} candidates)")
    assert det.stats.scans == 10_000 + det.config.learn_scans
    assert fixes == 0
    assert det.stats.candidates > 50            # the noise did pass the size tests at times


def _scan(ranges, t):
    return LaserScan(ranges, GEOM, t_s=t)


def test_two_uavs_in_the_plane_are_both_associated():
    rng = np.random.default_rng(5)
    scene = clutter(rng, 4)
    det = learned_detector(scene, rng)
    a = Uav("uav1", [6.0, -1.5, -3.0], [0.0, 4.0, 0.0], (0.0, 0.0, 0.3))
    b = Uav("uav2", [-9.0, 1.5, -7.0], [0.0, -4.0, 0.1], (0.0, 0.0, -1.2))
    fixes = run_scans(det, scene, [a, b], 0.0, 30, rng)
    by_target = {"uav1": 0, "uav2": 0}
    for t, f in fixes:
        truth = {"uav1": a.p_n(t), "uav2": b.p_n(t)}[f.target]
        assert np.linalg.norm(f.p_n - truth) < 0.6
        by_target[f.target] += 1
    assert by_target["uav1"] >= 2 and by_target["uav2"] >= 2


def test_ambiguous_detection_goes_out_as_unknown_an_unexplained_one_not_at_all():
    rng = np.random.default_rng(6)
    det = learned_detector([], rng)
    a = Uav("uav1", [6.0, -1.5, -3.0], [0.0, 4.0, 0.0], (0.0, 0.0, 0.3))
    twin = Uav("uav2", [6.2, -1.5, -3.1], [0.0, 4.0, 0.0], (0.0, 0.0, 0.3))  # 0.22 m away
    fixes = run_scans(det, [], [a], 0.0, 30, rng,
                      states_of=lambda t: [a.state(t, 1.0), twin.state(t, 1.0)])
    assert fixes and all(f.target == "unknown" for _, f in fixes)
    far = Uav("uav2", [50.0, 0.0, -3.0], [0.0, 0.0, 0.0], (0, 0, 0))
    for states_of in (lambda t: [far.state(t)], lambda t: []):
        det2 = learned_detector([], rng)
        assert run_scans(det2, [], [a], 0.0, 30, rng, states_of=states_of) == []
        assert det2.stats.by_verdict["unassociated"] >= 5 and "fix" not in det2.stats.by_verdict
    det3 = learned_detector([], rng, publish_unassociated=True)
    fixes = run_scans(det3, [], [a], 0.0, 30, rng, states_of=lambda t: [])
    assert fixes and all(f.target == "unknown" and f.method == "centroid" for _, f in fixes)


def test_a_drifting_uav_stays_associable_as_its_sigma_grows():
    """Radio lost: the UAV's broadcast position is 2.5 m off, but its σ has grown to 1.5 m."""
    rng = np.random.default_rng(9)
    a = Uav("uav1", [6.0, -1.5, -3.0], [0.0, 4.0, 0.0], (0.0, 0.0, 0.3))
    drifted = Uav("uav1", [6.0, -1.5, -5.5], [0.0, 4.0, 0.0], (0.0, 0.0, 0.3))
    tight = run_scans(learned_detector([], rng), [], [a], 0.0, 30, rng,
                      states_of=lambda t: [drifted.state(t, 0.3)])
    loose = run_scans(learned_detector([], rng), [], [a], 0.0, 30, rng,
                      states_of=lambda t: [drifted.state(t, 1.5)])
    assert tight == []
    assert loose and all(f.target == "uav1" for _, f in loose)


def _hover_scans(det, targets_of, states_of, n_scans, rng, t0=0.0):
    """Fixed-scene scans (UGV still): the fixes of each scan, in order."""
    out = []
    for k in range(n_scans):
        t = t0 + k * PERIOD_S
        scan = simulate_scan(GEOM, C_NS, P_S_N, targets_of(t), ground_d_m=GROUND_D_M,
                             beam=BEAM, rng=rng, t_s=t)
        out.append(det.process(scan, POSE, states_of(t)))
    return out


def test_a_static_object_is_absorbed_within_absorb_s_a_hovering_uav_never():
    """A box put down in the plane after learning stops being a candidate after absorb_s;
    a UAV hovering in the plane, with its NavState, keeps giving fixes for 10 s."""
    rng = np.random.default_rng(10)
    det = learned_detector([], rng, publish_unassociated=True)
    crate = Cuboid([-5.0, 0.0, GROUND_D_M - 1.5], size_m=[0.5, 0.5, 0.5])   # on a 1.25 m shelf
    hover = Uav("uav1", [6.0, 0.1, -3.0], [0.0, 0.0, 0.0], (0.02, -0.03, 0.4))
    per_scan = _hover_scans(det, lambda t: [crate, hover.box(t)],
                            lambda t: [hover.state(t, 0.3)], 400, rng)
    crate_fixes = [k for k, fs in enumerate(per_scan) for f in fs if f.target == "unknown"]
    uav_fixes = [k for k, fs in enumerate(per_scan) for f in fs if f.target == "uav1"]
    absorb_scans = round(det.config.absorb_s / PERIOD_S)
    assert crate_fixes and max(crate_fixes) <= absorb_scans + 1
    assert len(uav_fixes) >= 0.95 * 400 and max(uav_fixes) == 399
    assert [c.verdict for c in det.last_candidates] == ["fix"]      # the crate is background


def test_a_uav_hovering_in_the_plane_from_the_start_is_never_learnt():
    rng = np.random.default_rng(11)
    det = LaserDetector(GEOM, DetectorConfig(ground_d_m=GROUND_D_M))
    hover = Uav("uav1", [-7.0, 0.0, -4.0], [0.0, 0.0, 0.0], (0.0, 0.0, 1.0))
    per_scan = _hover_scans(det, lambda t: [hover.box(t)], lambda t: [hover.state(t, 0.2)],
                            200, rng)
    assert all(len(fs) == 1 and fs[0].target == "uav1" for fs in per_scan[-100:])


def test_moving_ugv_rejects_ground_and_a_known_rover():
    rng = np.random.default_rng(8)
    v_ugv = np.array([1.0, 0.0, 0.0])
    det = LaserDetector(GEOM, DetectorConfig(ground_d_m=GROUND_D_M))
    rover_size = np.array([1.2, 0.8, 0.7])
    uav = Uav("uav1", [8.0, -2.0, -4.0], [0.0, 4.0, 0.0], (0.0, 0.0, 0.5))
    fixes = []
    for k in range(400):
        t = k * PERIOD_S
        pose = ObserverPose(UGV_P_N + v_ugv * t, np.eye(3), 0.0, cov_pos_n=[0.05**2] * 3,
                            cov_att_n=[1e-6] * 3, sigma_phi_rad=1e-3)
        C_ns, p_s_n = pose.scanner_pose(det.mount)
        rover = Cuboid(np.array([-4.0, 0.0, GROUND_D_M - 0.35]) + v_ugv * t, size_m=rover_size)
        scan = simulate_scan(GEOM, C_ns, p_s_n, [uav.box(t), rover], ground_d_m=GROUND_D_M,
                             beam=BEAM, rng=rng, t_s=t)
        fixes += [(t, f) for f in det.process(scan, pose, [uav.state(t)], members=[rover])]
    assert det.stats.learning_scans == 1       # only the first scan, before motion shows
    # Every fix is the UAV (none from the ground or the rover); most are associated.
    assert all(np.linalg.norm(f.p_n - uav.p_n(t)) < 0.6 for t, f in fixes)
    assert sum(f.target == "uav1" for _, f in fixes) >= 5
    assert {f.target for _, f in fixes} <= {"uav1", "unknown"}


def test_rotating_turret_learns_per_angle_bin_and_still_detects():
    """Turret at 30°/s: each 5° bin learns on the first revolution, then no false fix
    from the clutter, and a UAV the plane sweeps past is found on both revolutions."""
    rng = np.random.default_rng(12)
    scene = clutter(rng)
    det = LaserDetector(GEOM, DetectorConfig(ground_d_m=GROUND_D_M, learn_scans=6))
    rate = np.deg2rad(30.0)
    uav = Uav("uav1", [5.5, 3.0, -4.0], [0.1, 0.0, 0.0], (0.0, 0.0, 0.3))
    seen_by_rev = {1: 0, 2: 0}
    for k in range(3 * 480):
        t = k * PERIOD_S
        phi = (rate * t + np.pi) % (2 * np.pi) - np.pi
        pose = ObserverPose(UGV_P_N, np.eye(3), phi, cov_pos_n=[0.05**2] * 3,
                            cov_att_n=[0.2e-2**2] * 3, sigma_phi_rad=1e-3)
        C_ns, p_s_n = pose.scanner_pose(det.mount)
        targets = scene + ([uav.box(t)] if k >= 480 else [])
        scan = simulate_scan(GEOM, C_ns, p_s_n, targets, ground_d_m=GROUND_D_M, beam=BEAM,
                             rng=rng, t_s=t, phi_s_rad=phi)
        for f in det.process(scan, pose, [uav.state(t)] if k >= 480 else []):
            assert k >= 480 and f.target == "uav1", (k, f.p_n, uav.p_n(t), phi)
            assert np.linalg.norm(f.p_n - uav.p_n(t)) < 0.6
            seen_by_rev[k // 480] += 1
    assert det.stats.learning_scans >= 400                # the first revolution learns
    assert seen_by_rev[1] >= 2 and seen_by_rev[2] >= 2


def test_in_a_level_plane_legs_fail_the_chord_test_and_a_uav_passes():
    """Level scanner (the replay's frame) at the origin, the background a wall: two 12 cm
    legs walking past side by side give no fix, a UAV crossing the plane does. (Two legs
    one behind the other in adjacent rays can still pass: docs/laser.md, "Real scans".)"""
    from swarm_relnav.laser.mount import TurretMount

    geom = ScanGeometry.utm30lx()
    mount = TurretMount(C_ts=np.eye(3))
    pose = ObserverPose(np.zeros(3), np.eye(3))
    rng = np.random.default_rng(13)
    wall = Cuboid([0.0, 8.0, 0.0], size_m=[16.0, 0.3, 3.0])

    def run(targets_of, n=60):
        det = LaserDetector(geom, DetectorConfig(centre="centroid", publish_unassociated=True),
                            mount)
        fixes, verdicts = [], []
        for k in range(n):
            t = k * geom.scan_period_s
            scan = simulate_scan(geom, np.eye(3), np.zeros(3), [wall] + targets_of(t),
                                 beam=BEAM, rng=rng, t_s=t)
            fixes += det.process(scan, pose)
            verdicts += [c.verdict for c in det.last_candidates]
        return fixes, verdicts

    def legs(t):
        x = -1.0 + 1.2 * t
        swing = 0.3 * np.sin(2 * np.pi * t)
        return [Cuboid([x + swing, 3.0, 0.0], size_m=[0.12, 0.12, 0.8]),
                Cuboid([x - swing, 3.0, 0.0], size_m=[0.12, 0.12, 0.8])]

    fixes, verdicts = run(legs)
    assert fixes == [] and verdicts.count("chord") >= 40
    fixes, verdicts = run(lambda t: [Cuboid([-1.0 + 1.2 * t, 3.0, 0.0],
                                            euler_to_dcm(0.0, 0.0, 0.4))] if t > 0.6 else [])
    assert len(fixes) >= 10 and "chord" not in verdicts


def test_a_track_that_looked_unlike_a_uav_a_moment_ago_is_no_fix_unless_a_uav_explains_it():
    """Level scanner, wall behind (learnt in the first second): at one place a leg pair
    (two 12 cm legs, 0.3 m apart: chord fails) from 1.0 to 1.3 s, then a UAV-sized box.
    Unexplained, the box's track is `unsteady` until shape_memory_s (1 s) after the last
    failure, and fixed after that; the same legs 1.5 m away leave it alone; without the
    memory it is fixed at once; with a UAV's state on it, it is fixed too."""
    from swarm_relnav.laser.mount import TurretMount

    geom = ScanGeometry.utm30lx()
    mount = TurretMount(C_ts=np.eye(3))
    pose = ObserverPose(np.zeros(3), np.eye(3))
    wall = Cuboid([0.0, 8.0, 0.0], size_m=[16.0, 0.3, 3.0])
    box = Uav("uav1", [0.2, 3.0, 0.0], [0.0, 0.0, 0.0], (0.0, 0.0, 0.4))

    def run(states=False, legs_x=0.05, **cfg):
        def targets(t):                # the first second: the wall alone, learnt
            if t < 1.0:
                return []
            if t < 1.3:
                return [Cuboid([legs_x, 3.0, 0.0], size_m=[0.12, 0.12, 0.8]),
                        Cuboid([legs_x + 0.3, 3.0, 0.0], size_m=[0.12, 0.12, 0.8])]
            return [box.box(t)]

        rng = np.random.default_rng(21)
        det = LaserDetector(geom, DetectorConfig(centre="centroid", publish_unassociated=True,
                                                 **cfg), mount)
        fixes, verdicts = [], []
        for k in range(int(2.8 / geom.scan_period_s)):
            t = k * geom.scan_period_s
            scan = simulate_scan(geom, np.eye(3), np.zeros(3), [wall] + targets(t),
                                 beam=BEAM, rng=rng, t_s=t)
            fixes += det.process(scan, pose, [box.state(t, 0.3)] if states and t >= 1.3 else [])
            verdicts += [c.verdict for c in det.last_candidates]
        return [f.t for f in fixes], [f.target for f in fixes], verdicts

    t_fix, _, verdicts = run()
    t_last_chord = 1.3
    assert verdicts.count("chord") >= 10 and verdicts.count("unsteady") >= 30
    assert t_fix and min(t_fix) >= t_last_chord - 0.05 + 1.0 and len(t_fix) >= 10
    t_fix, _, verdicts = run(legs_x=-1.6)      # legs 1.5 m off: another track
    assert verdicts.count("chord") >= 10 and "unsteady" not in verdicts
    assert min(t_fix) < 1.45 and len(t_fix) >= 40
    t_fix, _, verdicts = run(shape_memory_s=0.0)
    assert min(t_fix) < 1.45 and "unsteady" not in verdicts
    t_fix, targets, verdicts = run(states=True)  # the UAV's state arrives with the box
    assert min(t_fix) < 1.45 and set(targets) == {"uav1"}
    assert verdicts.count("chord") >= 10 and "unsteady" not in verdicts


def test_a_track_that_fails_again_after_passing_is_no_fix_for_relapse_memory_s():
    """Level scanner, nothing else in view; from 1 s a target 3 m out moves away at 1.2 m/s,
    by turns every 0.25 s until 2 s a UAV-sized piece (passes) and two 12 cm legs (chord
    fails), then the piece alone. Its chord failures after a pass are relapses: unexplained,
    it stays `unsteady` (relapse_memory_s = 10 s); without the relapse rule it is fixed from
    1 s after its last failure, like a target that failed only before it first passed (legs
    until 1.5 s, then the piece), which the rule leaves alone."""
    from swarm_relnav.laser.mount import TurretMount

    geom = ScanGeometry.utm30lx()
    mount = TurretMount(C_ts=np.eye(3))
    pose = ObserverPose(np.zeros(3), np.eye(3))

    def run(apart, **cfg):
        def targets(t):
            if t < 1.0:
                return []
            x = 3.0 + 1.2 * (t - 1.0)
            if apart(t):
                return [Cuboid([x, y, 0.0], size_m=[0.12, 0.12, 0.8]) for y in (-0.2, 0.2)]
            return [Cuboid([x, 0.0, 0.0], size_m=[0.25, 0.6, 0.8])]

        rng = np.random.default_rng(5)
        det = LaserDetector(geom, DetectorConfig(centre="centroid", publish_unassociated=True,
                                                 **cfg), mount)
        fixes, verdicts = [], []
        for k in range(int(4.5 / geom.scan_period_s)):
            t = k * geom.scan_period_s
            scan = simulate_scan(geom, np.eye(3), np.zeros(3), targets(t), beam=BEAM, rng=rng,
                                 t_s=t)
            fixes += det.process(scan, pose, [])
            verdicts += [c.verdict for c in det.last_candidates]
        return [f.t for f in fixes], verdicts

    def by_turns(t):
        return 1.0 <= t < 2.0 and int((t - 1.0) / 0.25) % 2 == 1

    def first_apart(t):
        return 1.0 <= t < 1.5

    t_fix, verdicts = run(by_turns)
    assert max(t_fix) < 1.25 and verdicts.count("chord") >= 30       # fixed until it relapses
    assert verdicts.count("unsteady") >= 80
    t_fix, _ = run(by_turns, relapse_memory_s=0.0)
    assert len([t for t in t_fix if t >= 2.0 - 0.05 + 1.0]) >= 10
    assert not [t for t in t_fix if 1.3 < t < 2.0 - 0.05 + 1.0]
    t_fix, _ = run(first_apart)
    assert min(t_fix) >= 1.5 - 0.05 + 1.0 and len(t_fix) >= 10


def test_a_uav_standing_on_the_ground_is_fixed_only_through_its_own_state():
    """The contact tests reject a UAV-sized box on the ground 2 m from a scanner 1 m up,
    unless a UAV's NavState puts it there (a UAV before take-off)."""
    pose = ObserverPose(np.array([0.0, 0.0, GROUND_D_M - 1.0]), np.eye(3))
    C_ns, p_s_n = pose.scanner_pose(LaserDetector(GEOM).mount)
    parked = Uav("uav1", [2.0, 0.0, GROUND_D_M - 0.125], [0.0, 0.0, 0.0], (0.0, 0.0, 0.3))
    rng = np.random.default_rng(14)
    for states_of, publish in ((lambda t: [], True), (lambda t: [parked.state(t, 0.1)], False)):
        det = LaserDetector(GEOM, DetectorConfig(ground_d_m=GROUND_D_M,
                                                 publish_unassociated=publish))
        fixes = []
        for k in range(det.config.learn_scans + 10):
            t = k * PERIOD_S
            scene = [parked.box(t)] if k >= det.config.learn_scans else []
            scan = simulate_scan(GEOM, C_ns, p_s_n, scene, ground_d_m=GROUND_D_M, beam=BEAM,
                                 rng=rng, t_s=t)
            fixes += det.process(scan, pose, states_of(t))
        if publish:
            assert fixes == [] and det.stats.by_verdict.get("attached", 0) >= 5
        else:
            assert len(fixes) >= 5 and all(f.target == "uav1" for f in fixes)


def test_an_unexplained_candidate_of_two_hits_is_sparse_not_a_fix():
    """A coarse scanner (360 rays of 1°, level): two hits with a missed ray between at
    6.5 m, in front of a wall, pass the size and chord tests (0.23 m apart + a missed ray at
    either end ≥ 0.42 m), but of two hits only their distance is tested: `sparse`. The
    same object hit by 4 rays is a fix."""
    from swarm_relnav.laser import TurretMount

    geom = ScanGeometry(theta1_rad=-np.pi + np.radians(1.0), dtheta_rad=np.radians(1.0),
                        n_rays=360, range_min_m=0.15, range_max_m=12.0, scan_period_s=0.075)
    pose = ObserverPose(np.zeros(3), np.eye(3))

    def run(rays, **cfg):
        det = LaserDetector(geom, DetectorConfig(centre="centroid", publish_unassociated=True,
                                                 **cfg), TurretMount(C_ts=np.eye(3)), "ugv")
        wall = np.full(360, 9.0)
        verdicts = []
        for k in range(26):
            r = wall.copy()
            if k >= 20:
                r[rays] = 6.5
            det.process(LaserScan(r, geom, t_s=0.075 * k), pose)
            verdicts += [c.verdict for c in det.last_candidates]
        return verdicts

    assert run([100, 102]) == ["unconfirmed"] + ["sparse"] * 5
    assert run([100, 102], unassociated_min_rays=2) == ["unconfirmed"] + ["fix"] * 5
    assert run([100, 101, 102, 103]) == ["unconfirmed"] + ["fix"] * 5
