"""Turret tracking controller: aim, slew limit, the plane's two orientations, target choice."""

import math

import numpy as np
import pytest

from swarm_relnav.errors import InputError
from swarm_relnav.laser.tracking import (
    TrackingConfig,
    TurretTracker,
    aim_rad,
    nearest_predicted,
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
               {"slew_rad_s": 1.0, "step_s": 0.025, "dither_hz": 0.0}):
        with pytest.raises(InputError, match=next(k for k in kw if kw[k] <= 0.0)):
            TrackingConfig(**kw)
