"""Turret tracking: steer the vertical scan plane towards a UAV.

The scan plane contains the turret axis (z of the mount, l), so turning the
turret by φs turns the plane about that axis. To see a UAV the plane faces
it: the aim angle is the target's azimuth in the rover's body frame b,
``atan2(d_y, d_x)`` of ``d_b = C_nb^T (p_target_n - p_b_n)``. A vertical plane
through the target contains it at both the aim angle and the aim angle + π,
so the turret turns to whichever is nearer, at most ``slew_rad_s`` per control
step. An optional dither ``dither_rad · sin(2π dither_hz t)`` sweeps the plane
across the target: each pass is then a complete crossing, which also
measures the target across the plane (`swarm_relnav.laser.crossing`).

The target is the nearest UAV's position predicted from its own NavState
broadcast at constant velocity, ``p_n + v_n (t - t_state)``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..wire import NavState

__all__ = ["TrackingConfig", "TurretTracker", "aim_rad", "nearest_predicted", "slew_rad",
           "wrap_rad"]


def wrap_rad(a_rad: float) -> float:
    """``a_rad`` wrapped to [-π, π], rad."""
    return math.atan2(math.sin(a_rad), math.cos(a_rad))


def nearest_predicted(states: Iterable[NavState], t_s: float,
                      p_n: np.ndarray) -> np.ndarray | None:
    """Predicted position in n (m, (3,)) at ``t_s`` of the state nearest to ``p_n``; None if none.

    Each state is carried forward at constant velocity: ``p_n + v_n (t_s - t)``.
    """
    best, best_d = None, math.inf
    for st in states:
        p = st.p_n + st.v_n * (t_s - st.t)
        d = float(np.linalg.norm(p - p_n))
        if d < best_d:
            best, best_d = p, d
    return best


def aim_rad(d_b: np.ndarray, t_s: float, dither_rad: float = 0.0,
            dither_hz: float = 0.0) -> float:
    """Turret angle whose plane faces the target at ``d_b`` (b frame, m), dithered, rad.

    ``atan2(d_y, d_x) + dither_rad · sin(2π dither_hz t_s)``.
    """
    return math.atan2(d_b[1], d_b[0]) + dither_rad * math.sin(2.0 * math.pi * dither_hz * t_s)


def slew_rad(phi_s_rad: float, want_rad: float, max_step_rad: float) -> float:
    """The turret angle after one step from ``phi_s_rad`` towards ``want_rad`` or ``want_rad + π``.

    Whichever of the two plane orientations is nearer is taken; the turn is
    limited to ``max_step_rad``. Angles in rad, the result wrapped to [-π, π].
    """
    err = wrap_rad(want_rad - phi_s_rad)
    if abs(err) > math.pi / 2:
        err = wrap_rad(err - math.pi)
    return wrap_rad(phi_s_rad + max(-max_step_rad, min(max_step_rad, err)))


@dataclass(frozen=True)
class TrackingConfig:
    """Turret limits for tracking.

    Attributes
    ----------
    slew_rad_s : maximum turret rate, rad/s (> 0).
    step_s : control period (one scan), s (> 0).
    dither_rad : amplitude of the sweep about the aim angle, rad (>= 0).
    dither_hz : frequency of that sweep, Hz (> 0).
    """

    slew_rad_s: float
    step_s: float
    dither_rad: float = 0.0
    dither_hz: float = 2.0

    def __post_init__(self) -> None:
        for name in ("slew_rad_s", "step_s", "dither_hz"):
            if not getattr(self, name) > 0.0:
                raise InputError(f"{name}: {getattr(self, name)} must be > 0")
        if not self.dither_rad >= 0.0:
            raise InputError(f"dither_rad: {self.dither_rad} must be >= 0")


class TurretTracker:
    """The turret angle φs of a tracking turret, one `steer` per control step.

    Parameters
    ----------
    config : the turret's limits.
    phi0_rad : φs at start, rad.
    """

    def __init__(self, config: TrackingConfig, phi0_rad: float) -> None:
        self.config = config
        self.phi_s_rad = float(phi0_rad)

    def steer(self, t_s: float, target_n: np.ndarray, p_b_n: np.ndarray,
              C_nb: np.ndarray) -> float:
        """Turn one step towards ``target_n`` (n, m) seen from the rover at ``p_b_n`` with
        attitude ``C_nb`` (b to n); returns the new φs, rad."""
        c = self.config
        d_b = C_nb.T @ (target_n - p_b_n)
        want = aim_rad(d_b, t_s, c.dither_rad, c.dither_hz)
        self.phi_s_rad = slew_rad(self.phi_s_rad, want, c.slew_rad_s * c.step_s)
        return self.phi_s_rad
