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

**Search.** The plane finds the UAV only where its NavState says it is. A UAV whose
estimate drifts off the dithered plane (its fixes gated out, or none for a while)
gets no more fixes, drifts further and is lost for good. So the sweep widens with the
state's own uncertainty: with ``pos_std_m`` given, the amplitude is at least
``atan2(k σ⊥, ρ)``, ``σ⊥`` the state's horizontal σ across the line of sight, ``ρ`` the
horizontal range and ``k`` = ``search_sigma`` (3), up to ±π/2 (a vertical plane at an
angle and at the angle + π is one plane: a half turn sees every azimuth). A wider sweep
at the dither's frequency would turn faster than ``search_rate_rad_s`` (default: half
the slew limit, so that the plane does not skip past a UAV between two scans): its
frequency is lowered to keep the peak rate ``2π f A`` at that limit, and its phase is
carried on from step to step. While the dither covers ``k σ⊥`` the sweep is the dither,
unchanged; with no dither (``dither_rad`` 0) and a σ given, the sweep is the search alone.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..wire import NavState

__all__ = ["TrackingConfig", "TurretTracker", "aim_rad", "nearest_predicted",
           "nearest_state", "search_sweep", "slew_rad", "wrap_rad"]


def wrap_rad(a_rad: float) -> float:
    """``a_rad`` wrapped to [-π, π], rad."""
    return math.atan2(math.sin(a_rad), math.cos(a_rad))


def nearest_state(states: Iterable[NavState], t_s: float,
                  p_n: np.ndarray) -> tuple[np.ndarray, NavState] | None:
    """The state nearest to ``p_n`` at ``t_s`` with its predicted position in n (m, (3,)),
    as ``(p, state)``; None if there is none.

    Each state is carried forward at constant velocity: ``p_n + v_n (t_s - t)``.
    """
    best, best_d = None, math.inf
    for st in states:
        p = st.p_n + st.v_n * (t_s - st.t)
        d = float(np.linalg.norm(p - p_n))
        if d < best_d:
            best, best_d = (p, st), d
    return best


def nearest_predicted(states: Iterable[NavState], t_s: float,
                      p_n: np.ndarray) -> np.ndarray | None:
    """Predicted position in n (m, (3,)) at ``t_s`` of the state nearest to ``p_n``; None if none.

    Each state is carried forward at constant velocity: ``p_n + v_n (t_s - t)``.
    """
    found = nearest_state(states, t_s, p_n)
    return None if found is None else found[0]


def search_sweep(d_n: np.ndarray, std_n: np.ndarray, dither_rad: float, dither_hz: float,
                 search_sigma: float, search_rate_rad_s: float) -> tuple[float, float]:
    """Sweep amplitude (rad) and frequency (Hz) for a target at ``d_n`` (n, m, from the
    rover) whose position has the per-axis σ ``std_n`` (n, m).

    The amplitude is ``max(dither_rad, atan2(k σ⊥, ρ))``, at most π/2, with
    ``σ⊥² = (e⊥,n σ_n)² + (e⊥,e σ_e)²`` across the horizontal line of sight and ``ρ`` the
    horizontal range; the frequency is the dither's while the dither covers that, else
    the highest whose peak rate ``2π f A`` is ``search_rate_rad_s``.
    """
    rho = math.hypot(d_n[0], d_n[1])
    if rho <= 0.0:
        return dither_rad, dither_hz
    ex, ey = -d_n[1] / rho, d_n[0] / rho
    sigma = math.hypot(ex * std_n[0], ey * std_n[1])
    need = min(math.atan2(search_sigma * sigma, rho), 0.5 * math.pi)
    if need <= dither_rad:
        return dither_rad, dither_hz
    return need, min(dither_hz, search_rate_rad_s / (2.0 * math.pi * need))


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
    dither_rad : amplitude of the sweep about the aim point, rad (>= 0).
    dither_hz : frequency of that sweep, Hz (> 0).
    search_sigma : a widened sweep covers this many of the target's σ across the line
        of sight (> 0; the module's "Search").
    search_rate_rad_s : peak turret rate of a widened sweep, rad/s (in (0, slew_rad_s]);
        None: half the slew limit.
    """

    slew_rad_s: float
    step_s: float
    dither_rad: float = 0.0
    dither_hz: float = 2.0
    search_sigma: float = 3.0
    search_rate_rad_s: float | None = None

    def __post_init__(self) -> None:
        for name in ("slew_rad_s", "step_s", "dither_hz", "search_sigma"):
            if not getattr(self, name) > 0.0:
                raise InputError(f"{name}: {getattr(self, name)} must be > 0")
        if not self.dither_rad >= 0.0:
            raise InputError(f"dither_rad: {self.dither_rad} must be >= 0")
        if self.search_rate_rad_s is not None and \
                not 0.0 < self.search_rate_rad_s <= self.slew_rad_s:
            raise InputError(f"search_rate_rad_s: {self.search_rate_rad_s} must be in "
                             f"(0, slew_rad_s = {self.slew_rad_s}]")

    @property
    def search_rate(self) -> float:
        """Peak turret rate of a widened sweep, rad/s (half the slew limit unless given)."""
        return 0.5 * self.slew_rad_s if self.search_rate_rad_s is None \
            else self.search_rate_rad_s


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
        self.searching = False          # the sweep is wider than the dither
        self._phase = 0.0               # the widened sweep's phase, rad
        self._t_s = 0.0

    def steer(self, t_s: float, target_n: np.ndarray, p_b_n: np.ndarray,
              C_nb: np.ndarray, target_std_n: np.ndarray | None = None) -> float:
        """Turn one step towards ``target_n`` (n, m) seen from the rover at ``p_b_n`` with
        attitude ``C_nb`` (b to n), sweeping over ``target_std_n`` (n, m, the target's
        per-axis σ; None: the dither alone); returns the new φs, rad."""
        c = self.config
        d_n = target_n - p_b_n
        d_b = C_nb.T @ d_n
        amp, hz = (c.dither_rad, c.dither_hz) if target_std_n is None else search_sweep(
            d_n, target_std_n, c.dither_rad, c.dither_hz, c.search_sigma, c.search_rate)
        if amp <= c.dither_rad:
            self.searching = False
            want = aim_rad(d_b, t_s, c.dither_rad, c.dither_hz)
        else:
            if not self.searching:      # carry the dither's phase on
                self.searching = True
                self._phase = 2.0 * math.pi * c.dither_hz * t_s
            else:
                self._phase += 2.0 * math.pi * hz * (t_s - self._t_s)
            want = aim_rad(d_b, 0.0) + amp * math.sin(self._phase)
        self._t_s = t_s
        self.phi_s_rad = slew_rad(self.phi_s_rad, want, c.slew_rad_s * c.step_s)
        return self.phi_s_rad
