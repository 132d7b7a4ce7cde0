"""A scanner that moves: its pose from its own scans, the static scene in n, and the
detector's tests for a moving rover (`laser.scanmatch`, `laser.scenemap`, `laser.detect`).

The scenes are boxes in a room, cast exactly (`simulate_scan`) in a level scan plane: a
horizontal scanner 0.3 m above the floor driving in that plane, as on the robot of the
real driving bag (`test_laser_replay`).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm_relnav.errors import InputError
from swarm_relnav.fix import ObserverPose
from swarm_relnav.laser import Cuboid, DetectorConfig, LaserDetector, ScanGeometry, TurretMount
from swarm_relnav.laser.scanmatch import ScanMatcher
from swarm_relnav.laser.scenemap import SceneMap
from swarm_relnav.laser.simulate import simulate_scan
from swarm_relnav.rotation import rot_z
from swarm_relnav.wire import NavState

GEOM = ScanGeometry(n_rays=768, theta1_rad=math.radians(-134.4), dtheta_rad=math.radians(0.35),
                    range_min_m=0.05, range_max_m=20.0, scan_period_s=0.1)
PLANE = TurretMount(C_ts=np.eye(3))          # the scan plane is the body's x–y plane


def _wall(x0, y0, x1, y1):
    """A 2 m high, 0.1 m thick wall from (x0, y0) to (x1, y1), centred on the scan plane."""
    mid = np.array([(x0 + x1) / 2, (y0 + y1) / 2, 0.0])
    return Cuboid(mid, rot_z(math.atan2(y1 - y0, x1 - x0)),
                  (math.hypot(x1 - x0, y1 - y0), 0.1, 2.0))


ROOM = [_wall(-4, -3, 8, -3), _wall(8, -3, 8, 4), _wall(8, 4, -4, 4), _wall(-4, 4, -4, -3),
        _wall(2, 1, 2, 4), Cuboid(np.array([5.0, -1.5, 0.0]), rot_z(0.4), (1.2, 0.5, 1.0)),
        Cuboid(np.array([-2.0, 2.0, 0.0]), rot_z(0.0), (0.4, 0.4, 1.0))]
UAV_BOX = Cuboid(np.array([4.0, 2.0, 0.0]), rot_z(0.3))        # UAV-sized, in the plane


def _scan(x, y, yaw, targets, rng, t_s=0.0, sigma_m=0.01):
    scan = simulate_scan(GEOM, rot_z(yaw), np.array([x, y, 0.0]), targets, t_s=t_s)
    r = scan.ranges_m + rng.normal(0.0, sigma_m, GEOM.n_rays)
    return type(scan)(np.where(r > GEOM.range_min_m, r, np.nan), GEOM, t_s)


def _path(n, dt=0.1):
    """A drive along x at 0.5 m/s that turns left at 20°/s half way: (t, x, y, yaw) per scan."""
    out, x, y, yaw = [], 0.0, 0.0, 0.0
    for k in range(n):
        out.append((k * dt, x, y, yaw))
        if k >= n // 2:
            yaw += math.radians(20.0) * dt
        x += 0.5 * dt * math.cos(yaw)
        y += 0.5 * dt * math.sin(yaw)
    return out


# -- scan matching ---------------------------------------------------------------------

def test_scan_matching_follows_a_drive_through_a_room():
    rng = np.random.default_rng(1)
    matcher = ScanMatcher(GEOM.theta_rad, GEOM.range_min_m, GEOM.range_max_m)
    errors = []
    for t, x, y, yaw in _path(60):
        pose = matcher.update(_scan(x, y, yaw, ROOM, rng, t).ranges_m, t)
        errors.append((math.hypot(pose.x_m - x, pose.y_m - y),
                       abs(math.remainder(pose.yaw_rad - yaw, math.tau)), pose.state))
    dist, dyaw, states = zip(*errors, strict=True)
    assert states[0] == "still" and states.count("moving") >= 55 and "lost" not in states
    # 3 m driven, 58° turned: the registration error stays at centimetres and tenths of a degree
    assert max(dist) < 0.03 and math.degrees(max(dyaw)) < 0.3


def test_a_still_scanner_is_held_exactly_at_the_origin_while_things_move_in_front():
    rng = np.random.default_rng(2)
    matcher = ScanMatcher(GEOM.theta_rad, GEOM.range_min_m, GEOM.range_max_m)
    for k in range(40):
        walker = Cuboid(np.array([1.0 + 0.1 * k, -1.0 + 0.05 * k, 0.0]), size_m=(0.3, 0.5, 1.0))
        pose = matcher.update(_scan(0.0, 0.0, 0.0, [*ROOM, walker], rng).ranges_m, 0.1 * k)
        assert (pose.x_m, pose.y_m, pose.yaw_rad) == (0.0, 0.0, 0.0)
        assert pose.state == "still"


def test_a_scan_without_returns_is_lost_and_a_still_scanner_stays_put():
    rng = np.random.default_rng(3)
    matcher = ScanMatcher(GEOM.theta_rad, GEOM.range_min_m, GEOM.range_max_m)
    matcher.update(_scan(0.0, 0.0, 0.0, ROOM, rng).ranges_m, 0.0)
    pose = matcher.update(np.full(GEOM.n_rays, np.nan), 0.1)
    assert pose.state == "lost" and (pose.x_m, pose.y_m, pose.yaw_rad) == (0.0, 0.0, 0.0)
    assert matcher.update(_scan(0.0, 0.0, 0.0, ROOM, rng).ranges_m, 0.2).state == "still"


def test_a_moving_scanner_that_loses_its_match_carries_its_motion_on():
    """Two scans without returns while driving at 0.05 m per scan: both lost, the pose
    carried on by the last motion, and the next real scan matched from there (the old
    keyframe kept: an empty scan cannot be one)."""
    rng = np.random.default_rng(4)
    matcher = ScanMatcher(GEOM.theta_rad, GEOM.range_min_m, GEOM.range_max_m)
    path = _path(30)[:15]                                # straight at 0.05 m per scan
    for t, x, y, yaw in path[:10]:
        pose = matcher.update(_scan(x, y, yaw, ROOM, rng, t).ranges_m, t)
    for k in (10, 11):
        lost = matcher.update(np.full(GEOM.n_rays, np.nan), path[k][0])
        assert lost.state == "lost"
        assert lost.x_m == pytest.approx(path[k][1], abs=0.01)
    for t, x, y, yaw in path[12:]:
        pose = matcher.update(_scan(x, y, yaw, ROOM, rng, t).ranges_m, t)
        assert pose.state == "moving" and pose.x_m == pytest.approx(x, abs=0.02)


def test_along_a_bare_corridor_the_pose_does_not_run_away():
    """Two long parallel walls: the shift along them is not pinned. Driving 1 m along them
    and stopping, the match keeps that direction at its guess without carrying a velocity
    into it: the reported position along the corridor never passes the true one, across
    it and in heading it follows, and the stopped scanner is still again within a second."""
    rng = np.random.default_rng(8)
    corridor = [_wall(-30.0, -1.5, 30.0, -1.5), _wall(-30.0, 1.5, 30.0, 1.5)]
    matcher = ScanMatcher(GEOM.theta_rad, GEOM.range_min_m, GEOM.range_max_m)
    states = []
    for k in range(60):                                  # 20 scans at 0.05 m, then stopped
        x = 0.05 * min(k, 20)
        pose = matcher.update(_scan(x, 0.0, 0.0, corridor, rng).ranges_m, 0.1 * k)
        states.append(pose.state)
        assert -0.05 <= pose.x_m <= x + 0.05
        assert abs(pose.y_m) < 0.02 and abs(math.degrees(pose.yaw_rad)) < 0.3
    assert set(states[30:]) == {"still"}


@pytest.mark.parametrize("kwargs", [dict(still_m_s=0.0), dict(key_m=0.02),
                                    dict(gate_min_m=0.0), dict(min_pairs_share=0.0),
                                    dict(stop_scans=0), dict(max_iterations=0),
                                    dict(min_constraint=0.0), dict(near_m=-1.0)])
def test_scan_matcher_rejects_bad_parameters(kwargs):
    with pytest.raises(InputError, match="ScanMatcher"):
        ScanMatcher(GEOM.theta_rad, GEOM.range_min_m, GEOM.range_max_m, **kwargs)


def test_scan_matcher_rejects_angles_that_are_not_one_finite_row():
    with pytest.raises(InputError, match="theta_rad"):
        ScanMatcher(np.zeros((2, 3)), 0.1, 30.0)


# -- the scene map ---------------------------------------------------------------------

_LEVEL = np.eye(3)


def test_a_voxel_is_static_after_static_s_of_hits_and_a_mover_never():
    scene = SceneMap(voxel_m=0.1, static_s=2.0)
    still, origin = np.array([[3.02, 1.01, 0.0]]), np.zeros(3)
    for k in range(30):                                  # 2.9 s, the scanner standing still
        t = 0.1 * k
        mover = np.array([[1.0 + 0.15 * k, -2.0, 0.0]])  # 1.5 m/s
        assert scene.static_share(mover, t) == 0.0
        # static from the hit 2 s after the first on (the hits of scans 0..20 make it so)
        assert scene.static_share(still, t) == (1.0 if k > 20 else 0.0)
        scene.add(np.vstack((still, mover)), t, _LEVEL, origin)


def test_hits_with_a_gap_longer_than_gap_s_start_a_new_run():
    """Two hits 2 s apart are not 2 s of something being there."""
    scene = SceneMap(voxel_m=0.1, static_s=2.0, gap_s=0.5)
    p, origin = np.array([[3.0, 1.0, 0.0]]), np.zeros(3)
    for t in (0.0, 1.0, 2.0, 3.0):
        scene.add(p, t, _LEVEL, origin)
    assert scene.static_share(p, 3.0) == 0.0
    for k in range(1, 21):                               # then 2 s of hits 0.1 s apart
        scene.add(p, 3.0 + 0.1 * k, _LEVEL, origin)
    assert scene.static_share(p, 5.0) == 1.0


def test_a_point_that_stays_in_n_while_the_rover_drives_past_is_static_sooner():
    scene = SceneMap(voxel_m=0.1, static_s=2.0, parallax_m=0.3, parallax_s=0.25, min_hits=3)
    wall = np.array([[2.0, 3.0, 0.0]])
    shares = []
    for k in range(12):                                  # 0.5 m/s along x
        t, rover = 0.1 * k, np.array([0.05 * k, 0.0, 0.0])
        shares.append(scene.static_share(wall, t))
        scene.add(wall, t, _LEVEL, rover)
    # static once hit 3 times over 0.25 s and 0.3 m from where it first lay in s: the hit
    # of scan 6 (0.6 s, 0.3 m driven) makes it so
    assert shares == [0.0] * 7 + [1.0] * 5


def test_a_point_that_moves_with_the_rover_is_not_static_by_parallax():
    """A follower 1 m ahead of a rover driving at 0.2 m/s stays in one voxel for several
    scans at a time, and in the scanner's frame it does not move: never static. A point
    standing still in n while the rover drives is static after 0.3 m of driving (1.5 s:
    before static_s)."""
    follow, stand = (SceneMap(voxel_m=0.1, static_s=2.0, parallax_m=0.3, parallax_s=0.25)
                     for _ in range(2))
    shares = {"follow": [], "stand": []}
    for k in range(18):                                  # 1.7 s at 0.02 m per scan
        t, rover = 0.1 * k, np.array([0.02 * k, 0.0, 0.0])
        for name, scene, p in (("follow", follow, rover + (1.0, 0.0, 0.0)),
                               ("stand", stand, np.array([1.0, 0.0, 0.0]))):
            shares[name].append(scene.static_share(p[None], t))
            scene.add(p[None], t, _LEVEL, rover)
    assert shares["follow"] == [0.0] * 18
    assert shares["stand"] == [0.0] * 16 + [1.0] * 2


def test_a_voxel_not_hit_for_forget_s_is_forgotten():
    scene = SceneMap(voxel_m=0.1, static_s=1.0, forget_s=5.0)
    p, origin = np.array([[1.0, 1.0, 0.0]]), np.zeros(3)
    for k in range(15):
        scene.add(p, 0.1 * k, _LEVEL, origin)
    assert scene.static_share(p, 1.5) == 1.0
    assert scene.static_share(p, 6.3) == 1.0              # the rover looked away: kept
    assert scene.static_share(p, 6.5) == 0.0
    scene.add(np.array([[5.0, 5.0, 0.0]]), 7.0, _LEVEL, origin)      # prunes the old one
    assert len(scene) == 1


@pytest.mark.parametrize("kwargs", [dict(voxel_m=0.0), dict(static_s=0.0),
                                    dict(parallax_m=-1.0), dict(parallax_s=-0.1),
                                    dict(min_hits=0), dict(gap_s=0.0), dict(forget_s=0.0)])
def test_scene_map_rejects_bad_parameters(kwargs):
    with pytest.raises(InputError, match="SceneMap"):
        SceneMap(**kwargs)


def test_scene_map_refuses_a_point_beyond_its_reach():
    with pytest.raises(InputError, match="beyond"):
        SceneMap(voxel_m=0.1).add(np.array([[2e5, 0.0, 0.0]]), 0.0, _LEVEL, np.zeros(3))


# -- the detector on a moving rover ----------------------------------------------------

def _drive(det, targets, rng, n=80, states_at=None):
    """Run ``det`` over a drive past ``targets``; return its verdicts and fixes."""
    verdicts, fixes = [], []
    for t, x, y, yaw in _path(n):
        scan = _scan(x, y, yaw, targets, rng, t)
        states = states_at(t) if states_at else ()
        fixes += det.process(scan, ObserverPose(np.array([x, y, 0.0]), rot_z(yaw)), states)
        verdicts += [c.verdict for c in det.last_candidates]
    return verdicts, fixes


def test_a_moving_rover_makes_no_unassociated_fix_of_a_still_uav_sized_box():
    """The box passes every shape test; driving past it, the rover has no background
    model, and only the scene map and the track's past (its age, or a shape failure as it
    came into view, kept by its partial views) keep it (and the room's furniture and wall
    pieces) from being a fix."""
    rng = np.random.default_rng(5)
    det = LaserDetector(GEOM, DetectorConfig(centre="centroid", publish_unassociated=True),
                        PLANE, src="ugv1")
    verdicts, fixes = _drive(det, [*ROOM, UAV_BOX], rng)
    assert fixes == []
    assert verdicts.count("young") + verdicts.count("unsteady") > 0
    assert verdicts.count("static") > 0
    # without the two tests the same drive gives fixes of it: the tests do the work
    never_static = dict(moving_min_age_s=0.0, absorb_s=1e6, scene_parallax_m=1e6)
    bare = LaserDetector(GEOM, DetectorConfig(centre="centroid", publish_unassociated=True,
                                              **never_static), PLANE, src="ugv1")
    _, bare_fixes = _drive(bare, [*ROOM, UAV_BOX], np.random.default_rng(5))
    at_box = [f for f in bare_fixes if np.linalg.norm(f.p_n[:2] - UAV_BOX.p_n[:2]) < 0.5]
    assert len(at_box) > 10


def test_a_moving_rover_fixes_a_hovering_uav_whose_state_explains_it():
    """Associated candidates are held to neither test: a UAV hovering in the plane of a
    rover that drives past it gives fixes from its first confirmed scan on."""
    rng = np.random.default_rng(6)
    def hovering(t):
        return [NavState(src="uav1", seq=1 + round(10 * t), t=t, role="uav", p_n=UAV_BOX.p_n,
                         v_n=np.zeros(3), q_nb=np.array([math.cos(0.15), 0.0, 0.0,
                                                         math.sin(0.15)]),
                         pos_std_m=np.full(3, 0.3), aiding="radio")]

    det = LaserDetector(GEOM, DetectorConfig(centre="centroid", publish_unassociated=True),
                        PLANE, src="ugv1")
    verdicts, fixes = _drive(det, [*ROOM, UAV_BOX], rng, states_at=hovering)
    assert len(fixes) > 60 and {f.target for f in fixes} == {"uav1"}
    assert verdicts.count("fix") == len(fixes)
    # centroid centres: the middle of the faces seen, within the box's half diagonal
    assert all(np.linalg.norm(f.p_n[:2] - UAV_BOX.p_n[:2]) < 0.43 for f in fixes)


@pytest.mark.parametrize("field, value", [("moving_min_age_s", -1.0), ("scene_voxel_m", 0.0),
                                          ("scene_parallax_m", 0.0), ("scene_parallax_s", -1.0),
                                          ("scene_forget_s", 0.0), ("scene_gap_s", 0.0),
                                          ("scene_min_hits", 0), ("static_min_share", 0.0),
                                          ("static_min_share", 1.5)])
def test_detector_config_rejects_bad_scene_parameters(field, value):
    with pytest.raises(InputError, match=field):
        DetectorConfig(**{field: value})


def test_a_still_scanner_before_one_straight_wall_stays_still_as_a_box_appears():
    """Along a lone wall the scene fixes no shift: the match leaves that direction alone
    instead of sliding along the wall with the noise (or with a box that appears)."""
    rng = np.random.default_rng(7)
    wall = [_wall(-6.0, 5.0, 6.0, 5.0)]
    matcher = ScanMatcher(GEOM.theta_rad, GEOM.range_min_m, GEOM.range_max_m)
    for k in range(40):
        scene = wall + ([Cuboid(np.array([3.0, -1.0, 0.0]))] if k >= 20 else [])
        pose = matcher.update(_scan(0.0, 0.0, 0.0, scene, rng).ranges_m, 0.1 * k)
        assert pose.state == "still" and (pose.x_m, pose.y_m, pose.yaw_rad) == (0.0, 0.0, 0.0)
