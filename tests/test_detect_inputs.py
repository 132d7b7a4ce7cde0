"""Detector bad input: empty and max-range scans, wrong length, bad NavStates, bad config."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from swarm_relnav.errors import InputError
from swarm_relnav.fix import ObserverPose
from swarm_relnav.laser import Cuboid, LaserScan, ScanGeometry, simulate_scan
from swarm_relnav.laser.detect import DetectorConfig, LaserDetector

GEOM = ScanGeometry.paper()
POSE = ObserverPose(np.array([0.0, 0.0, -0.5]), np.eye(3))


def _detector(**kw) -> LaserDetector:
    return LaserDetector(GEOM, DetectorConfig(ground_d_m=0.0, background=False, **kw))


def test_all_nan_and_all_max_range_scans_are_skipped_and_counted():
    det = _detector()
    assert det.process(LaserScan(np.full(GEOM.n_rays, np.nan), GEOM), POSE) == []
    assert det.process(LaserScan(np.full(GEOM.n_rays, GEOM.range_max_m), GEOM), POSE) == []
    assert det.stats.empty_scans == 2 and det.stats.scans == 2


def test_wrong_length_is_a_clear_error():
    det = _detector()
    with pytest.raises(InputError, match="1081 rays, the detector's geometry 1080"):
        det.process(LaserScan(np.full(1081, 5.0), ScanGeometry.utm30lx()), POSE)
    assert det.stats.bad_scans == 1


def test_non_unit_quaternion_state_is_rejected_and_counted():
    det = _detector()
    C_ns, p_s_n = POSE.scanner_pose(det.mount)
    uav = Cuboid(p_s_n + C_ns @ np.array([6.0, 3.0, 0.0]))
    bad = SimpleNamespace(src="uav1", t=0.0, p_n=uav.p_n, v_n=np.zeros(3),
                          q_nb=np.array([1.0, 0.1, 0.0, 0.0]), pos_std_m=np.full(3, 0.3))
    fixes = []
    for k in range(3):
        scan = simulate_scan(GEOM, C_ns, p_s_n, [uav], ground_d_m=0.0, t_s=0.025 * k)
        fixes += det.process(scan, POSE, [bad])
    assert det.stats.rejected_states == 3
    # No valid UAV state explains the detection: reported as a candidate, not a fix.
    assert fixes == [] and [c.verdict for c in det.last_candidates] == ["unassociated"]
    det = _detector(publish_unassociated=True)
    for k in range(3):
        scan = simulate_scan(GEOM, C_ns, p_s_n, [uav], ground_d_m=0.0, t_s=0.025 * k)
        fixes += det.process(scan, POSE, [bad])
    assert fixes and all(f.target == "unknown" and f.method == "centroid" for f in fixes)


def test_config_values_are_checked():
    with pytest.raises(InputError, match="centre"):
        DetectorConfig(centre="median")
    with pytest.raises(InputError, match="gate_chi2"):
        DetectorConfig(gate_chi2=0.0)


def test_a_scan_whose_returns_are_all_ground_or_members_gives_no_fix():
    """A scan whose every return the ground or member test rejects leaves an empty index
    array: no candidate, no fix, no error."""
    import numpy as np

    from swarm_relnav.fix import ObserverPose
    from swarm_relnav.laser import LaserScan, ScanGeometry
    from swarm_relnav.laser.detect import DetectorConfig, LaserDetector

    geom = ScanGeometry.paper()
    det = LaserDetector(geom, DetectorConfig(ground_d_m=0.0, background=False))
    r = np.full(geom.n_rays, np.nan)
    r[10] = 1.0          # one ray straight down to the ground below a 0.7 m high scanner
    pose = ObserverPose(np.array([0.0, 0.0, -0.7]), np.eye(3))
    assert det.process(LaserScan(r, geom, 0.0, 0.0), pose) == []


def test_public_kernels_refuse_mismatched_arrays_instead_of_reading_past_them():
    # The compiled loops do not bounds-check: each public function checks its inputs.
    from swarm_relnav.laser.associate import associate
    from swarm_relnav.laser.background import BackgroundModel
    from swarm_relnav.laser.centre import centroid_centre, model_centre
    from swarm_relnav.laser.segment import candidate_groups, classify_groups, segment

    r = np.full(100, 5.0)
    bg = BackgroundModel(100, learn_scans=1)
    assert bg.foreground(r, 0.0, np.full(100, 0.1)) is None          # learns
    with pytest.raises(InputError, match="shape"):
        bg.foreground(np.full(130, 5.0), 0.0, np.full(130, 0.1))
    with pytest.raises(InputError, match="one length"):
        segment(r, np.ones(100, bool), 0.01, np.full(40, 0.03), 0.17, 1)
    with pytest.raises(InputError, match="one length"):
        centroid_centre(r[:5], np.zeros(4), np.full(5, 0.03), 1e-3, 0.1, 0.1)
    with pytest.raises(InputError, match="one length"):
        model_centre(r[:5], np.zeros(5), np.full(6, 0.03), 1e-3, np.eye(3),
                     np.array([0.3, 0.3, 0.1]), 0.0, 0.03, 0.1)
    with pytest.raises(InputError, match="associate"):
        associate(np.zeros((2, 3)), np.zeros((1, 3, 3)), np.zeros((1, 3)), np.zeros((1, 3, 3)),
                  11.34, 4.0)
    with pytest.raises(InputError, match="0..R-1"):
        candidate_groups(r, np.array([5, 100]), np.zeros((2, 100)), np.full(100, 0.03), 0.01,
                         0.17, 1, 4, 1.0, 0.25, 0.5, 2)
    theta = np.linspace(0.0, 1.0, 100)
    dirs = np.stack([np.cos(theta), np.sin(theta), np.zeros(100)], axis=1)
    cos_sin = dirs[:, :2].T.copy()
    rest = (0.01, 0.17, 1, 4, 1.0, 0.25, 0.5, 2)
    like = (np.eye(3), np.zeros(3), np.empty((0, 3)), np.empty(0), np.array([0.3, 0.3, 0.125]),
            0.7, 3, 0.15, np.nan, 0.5)
    ok = classify_groups(r, np.arange(100), cos_sin, np.full(100, 0.03), *rest, theta, dirs,
                         *like)
    assert ok[-1] >= 1 and ok[3].tolist() == [2]                       # one wall, too long
    for bad_idx, bad_theta in ((np.array([5, 100]), theta), (np.array([7, 5]), theta),
                               (np.arange(100), theta[:40]), ([1, 2], theta)):
        with pytest.raises(InputError, match="classify_groups"):
            classify_groups(r, bad_idx, cos_sin, np.full(100, 0.03), *rest, bad_theta, dirs,
                            *like)
    with pytest.raises(InputError, match="ambiguity_chi2"):
        DetectorConfig(ambiguity_chi2=-1.0)


def test_non_finite_uav_state_matches_nothing_and_the_others_still_do():
    from swarm_relnav.laser.associate import associate

    det = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0]])
    cov = np.tile(np.eye(3) * 0.01, (2, 1, 1))
    uav = np.array([[np.nan, 0.0, 0.0], [10.1, 0.0, 0.0]])
    assert associate(det, cov, uav, cov, 11.34, 4.0) == [-1, 1]


def test_warm_up_with_the_ground_above_the_origin(caplog):
    from swarm_relnav.laser.warmup import warm_up

    with caplog.at_level("WARNING"):
        warm_up(GEOM, DetectorConfig(ground_d_m=-2.0))
        warm_up(GEOM, DetectorConfig(ground_d_m=5.0))
    assert "not detected" not in caplog.text


def test_the_new_detector_keys_are_checked_and_set_from_a_scenario():
    from agents.overrides import parse_set
    from agents.scenario import load_scenario, resolve_scenario
    from swarm_relnav.errors import ConfigError

    for bad in ({"absorb_s": 0.0}, {"chord_min_fraction": -0.1}, {"min_height_m": -1.0}):
        with pytest.raises(InputError, match=next(iter(bad))):
            DetectorConfig(**bad)
    key = "ugv.ugv1.scanner.detector"
    sc = load_scenario(resolve_scenario("paper_circle"),
                       [parse_set(f"{key}.publish_unassociated=true"),
                        parse_set(f"{key}.absorb_s=3.5")])
    assert sc.ugvs[0].scanner.detector.publish_unassociated
    assert sc.ugvs[0].scanner.detector.absorb_s == 3.5
    with pytest.raises(ConfigError, match="absorb_s must be > 0"):
        load_scenario(resolve_scenario("paper_circle"), [parse_set(f"{key}.absorb_s=0")])
