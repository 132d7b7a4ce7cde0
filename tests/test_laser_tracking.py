"""Turret tracking controller: aim, slew limit, the plane's two orientations, target choice."""

import dataclasses
import math

import numpy as np
import pytest

from swarm_relnav.errors import InputError
from swarm_relnav.laser.tracking import (
    TrackingConfig,
    TurretTracker,
    aim_rad,
    nearest_predicted,
    nearest_state,
    search_sweep,
    slew_rad,
    wrap_rad,
)
from swarm_relnav.rotation import rotvec_to_dcm
from swarm_relnav.wire import NavState


def state(src: str, p_n, v_n) -> NavState:
    return NavState(src, 0, 1.0, "uav", np.array(p_n), np.array(v_n),
                    np.array([1.0, 0.0, 0.0, 0.0]), np.full(3, 0.1), "radio")


def test_wrap_rad():
    assert wrap_rad(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert wrap_rad(-0.25) == pytest.approx(-0.25)


def test_aim_faces_the_target_azimuth_in_b_and_dithers():
    assert aim_rad(np.array([5.0, 0.0, -2.0]), 0.0) == 0.0
    assert aim_rad(np.array([0.0, 3.0, 1.0]), 0.0) == pytest.approx(math.pi / 2)
    assert aim_rad(np.array([-1.0, -1.0, 0.0]), 0.0) == pytest.approx(-3 * math.pi / 4)
    # sin(2 pi 2 Hz * 0.125 s) = 1: the full dither amplitude
    assert aim_rad(np.array([5.0, 0.0, 0.0]), 0.125, 0.05, 2.0) == pytest.approx(0.05)


@pytest.mark.parametrize("phi, want, step, expected", [
    (0.0, 1.0, 0.2, 0.2),                    # limited to one step
    (0.0, -0.1, 0.2, -0.1),                  # reached within one step
    (0.0, math.pi - 0.1, 0.2, -0.1),         # the same plane as want - pi: nearer
    (3.0, -3.0, 0.5, -3.0),                  # across +-pi the short way
])
def test_slew_takes_the_nearer_plane_orientation_at_the_slew_limit(phi, want, step, expected):
    assert wrap_rad(slew_rad(phi, want, step) - expected) == pytest.approx(0.0, abs=1e-12)


def test_nearest_predicted_carries_each_state_forward():
    a = state("uav1", [10.0, 0.0, -5.0], [0.0, 0.0, 0.0])
    b = state("uav2", [20.0, 0.0, -5.0], [-6.0, 0.0, 0.0])
    assert nearest_predicted([], 1.0, np.zeros(3)) is None
    assert np.allclose(nearest_predicted([a, b], 1.0, np.zeros(3)), [10.0, 0.0, -5.0])
    # two seconds later uav2 is predicted at 8 m: nearer
    assert np.allclose(nearest_predicted([a, b], 3.0, np.zeros(3)), [8.0, 0.0, -5.0])
    p, st = nearest_state([a, b], 3.0, np.zeros(3))
    assert st is b and np.allclose(p, [8.0, 0.0, -5.0])
    assert nearest_state([], 1.0, np.zeros(3)) is None


def test_tracker_turns_its_plane_onto_the_target_within_the_slew_limit():
    cfg = TrackingConfig(slew_rad_s=math.pi, step_s=0.025)
    C_nb = rotvec_to_dcm(np.array([0.0, 0.0, math.radians(30.0)]))   # rover heading 30 deg
    p_b_n = np.array([1.0, 2.0, 0.0])
    target_n = p_b_n + np.array([0.0, 8.0, -4.0])                    # due east of the rover
    tracker = TurretTracker(cfg, phi0_rad=0.0)
    angles = [tracker.steer(0.025 * k, target_n, p_b_n, C_nb) for k in range(20)]
    steps = np.abs(np.diff([0.0, *angles]))
    assert np.all(steps <= math.pi * 0.025 + 1e-12) and steps[0] > 0.0
    # east is 90 deg in n, 60 deg from the rover's heading: reached after 14 steps
    assert angles[-1] == pytest.approx(math.radians(60.0))
    d_b = C_nb.T @ (target_n - p_b_n)
    normal_b = np.array([-math.sin(angles[-1]), math.cos(angles[-1]), 0.0])
    assert abs(normal_b @ d_b) < 1e-9           # the target lies in the scan plane


def test_tracking_config_rejects_bad_limits():
    for kw in ({"slew_rad_s": 0.0, "step_s": 0.025}, {"slew_rad_s": 1.0, "step_s": -1.0},
               {"slew_rad_s": 1.0, "step_s": 0.025, "dither_rad": -0.1},
               {"slew_rad_s": 1.0, "step_s": 0.025, "dither_hz": 0.0},
               {"slew_rad_s": 1.0, "step_s": 0.025, "search_sigma": 0.0},
               {"slew_rad_s": 1.0, "step_s": 0.025, "search_rate_rad_s": 0.0}):
        with pytest.raises(InputError, match=next(k for k in kw if kw[k] <= 0.0)):
            TrackingConfig(**kw)
    with pytest.raises(InputError, match="search_rate_rad_s"):
        TrackingConfig(slew_rad_s=1.0, step_s=0.025, search_rate_rad_s=1.5)
    # the search rate's default follows the slew limit, also through dataclasses.replace
    cfg = TrackingConfig(slew_rad_s=1.0, step_s=0.025)
    assert cfg.search_rate == 0.5
    assert dataclasses.replace(cfg, slew_rad_s=3.0).search_rate == 1.5


def test_search_sweep_widens_with_the_targets_uncertainty_across_the_line_of_sight():
    d_n = np.array([8.0, 0.0, -4.0])               # due north, 8 m away horizontally
    dither, hz, rate = math.radians(3.0), 3.0, math.radians(90.0)
    # 3 sigma across (east) within the dither: the dither itself
    assert search_sweep(d_n, np.array([5.0, 0.1, 5.0]), dither, hz, 3.0, rate) == (dither, hz)
    # 1 m east: +-atan(3/8), at the frequency whose peak rate is the search rate
    amp, f = search_sweep(d_n, np.array([0.1, 1.0, 0.1]), dither, hz, 3.0, rate)
    assert amp == pytest.approx(math.atan2(3.0, 8.0))
    assert 2.0 * math.pi * f * amp == pytest.approx(rate)
    # along the line of sight (north) an uncertainty needs no sweep; at most a half turn
    assert search_sweep(d_n, np.array([3.0, 0.0, 0.0]), dither, hz, 3.0, rate)[0] == dither
    assert search_sweep(d_n, np.array([0.0, 1e5, 0.0]), dither, hz, 3.0, rate)[0] == \
        pytest.approx(math.pi / 2, rel=1e-4)


def test_tracker_is_unchanged_while_the_dither_covers_the_target():
    cfg = TrackingConfig(slew_rad_s=math.pi, step_s=0.025, dither_rad=math.radians(3.0),
                         dither_hz=3.0)
    p_b_n, C_nb = np.zeros(3), np.eye(3)
    target_n = np.array([6.0, 5.0, -3.0])
    a, b = TurretTracker(cfg, 0.0), TurretTracker(cfg, 0.0)
    for k in range(80):
        t = 0.025 * k
        assert a.steer(t, target_n, p_b_n, C_nb) == b.steer(t, target_n, p_b_n, C_nb,
                                                             np.full(3, 0.05))
    assert not b.searching


def test_tracker_finds_a_uav_its_estimate_has_lost():
    """The UAV's estimate is 1.5 m east of the UAV, 8 m north of the rover, with the 0.6 m
    σ its filter reports: the dither (3 deg, 0.4 m at 8 m) never reaches the UAV, the
    widened sweep does within two seconds and at most at the search rate."""
    cfg = TrackingConfig(slew_rad_s=math.pi, step_s=0.025, dither_rad=math.radians(3.0),
                         dither_hz=3.0)
    p_b_n, C_nb = np.zeros(3), np.eye(3)
    truth_n, est_n = np.array([8.0, 0.0, -4.0]), np.array([8.0, 1.5, -4.0])

    def sides(std):
        tracker = TurretTracker(cfg, math.atan2(1.5, 8.0))
        out = []
        for k in range(80):
            phi = tracker.steer(0.025 * k, est_n, p_b_n, C_nb, std)
            normal = np.array([-math.sin(phi), math.cos(phi), 0.0])
            out.append(np.sign(normal @ (truth_n - p_b_n)))
        return np.array(out), tracker

    dither_only, _ = sides(None)
    assert np.all(dither_only == dither_only[0])      # the plane never crosses the UAV
    searched, tracker = sides(np.full(3, 0.6))
    assert tracker.searching and np.any(searched != searched[0])
