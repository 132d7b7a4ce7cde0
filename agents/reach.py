"""Where the scenario's agents can be: bounds of their paths, for who can see or serve whom.

Every process of a run loads the same scenario, so each can tell from the
planned paths alone which members can ever come within a sensor's or a
radio's range of which: a rover takes the NavStates of the UAVs that can reach
its scan plane (`uavs_in_view`), and the scenario load checks that every radio
mover has enough anchors in range (`orbit_max_distance_m`). The bounds are
conservative (a box around the whole path), never an estimate: a UAV whose
estimate drifts is still on its planned path, so it stays in the set of every
rover it can pass.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

__all__ = ["orbit_max_distance_m", "orbit_min_distance_m", "uavs_in_view"]


def _orbit_bounds(path: Mapping) -> tuple[float, float, float, float, float]:
    """(centre north, centre east, horizontal radius, down min, down max) of an orbit, m.

    ``path``: `agents.scenario.OrbitPath` fields (SI) by name. The UAV stays within
    ``max(takeoff_radius_m, circle_radius_m)`` of the centre horizontally, and between
    ``ground_height_m`` and ``max(height0_m, height1_m)`` above the centre's down.
    """
    c = path["centre_n_m"]
    radius_m = max(path["takeoff_radius_m"], path["circle_radius_m"])
    d_lo = c[2] - max(path["height0_m"], path["height1_m"], path["ground_height_m"])
    d_hi = c[2] - path["ground_height_m"]
    return c[0], c[1], radius_m, d_lo, d_hi


def orbit_max_distance_m(path: Mapping, p_n: Sequence[float]) -> float:
    """Largest distance (m) from the point ``p_n`` (n, m) to any point of an orbit."""
    n, e, radius_m, d_lo, d_hi = _orbit_bounds(path)
    horizontal_m = math.hypot(n - p_n[0], e - p_n[1]) + radius_m
    vertical_m = max(abs(d_lo - p_n[2]), abs(d_hi - p_n[2]))
    return math.hypot(horizontal_m, vertical_m)


def orbit_min_distance_m(path: Mapping, p_n: Sequence[float]) -> float:
    """A lower bound (m) on the distance from the point ``p_n`` (n, m) to the orbit."""
    n, e, radius_m, d_lo, d_hi = _orbit_bounds(path)
    horizontal_m = max(0.0, math.hypot(n - p_n[0], e - p_n[1]) - radius_m)
    vertical_m = max(0.0, d_lo - p_n[2], p_n[2] - d_hi)
    return math.hypot(horizontal_m, vertical_m)


def uavs_in_view(ugv, uavs: Sequence, range_m: float, margin_m: float) -> tuple[str, ...]:
    """Ids of the UAVs whose orbit comes within ``range_m + margin_m`` of the rover ``ugv``.

    Parameters
    ----------
    ugv : `agents.scenario.UgvSpec`; a rover driving its circle stays within twice the
        circle's radius of ``position_n_m``.
    uavs : `agents.scenario.UavSpec` of the swarm.
    range_m : the scanner's largest range, m.
    margin_m : added reach (UAV box, lever arm), m.
    """
    roam_m = 0.0 if ugv.motion == "fixed" or ugv.speed_m_s == 0.0 else 2.0 * ugv.circle_radius_m
    limit_m = range_m + margin_m + roam_m
    return tuple(u.id for u in uavs
                 if orbit_min_distance_m(u.path, ugv.position_n_m) <= limit_m)
