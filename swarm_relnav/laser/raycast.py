"""Exact ray casting of scan rays against cuboids and a flat ground (paper §2).

Every candidate (ray, box) pair is intersected by the slab method
(Kay & Kajiya 1986; Williams et al. 2005): in the box's body frame a ray
``o_b + t·d_b`` lies inside the box for ``t`` in the intersection of the three
intervals ``[(-h_i - o_i)/d_i, (h_i - o_i)/d_i]``. Boxes are closed: a ray
that grazes a face lying edge-on to it (``d_i = 0``, ``|o_i| = h_i``) hits.
The nearest positive intersection over all boxes and the ground wins.

Candidate pairs come from a bounding-sphere cull: a box can only be hit by
rays whose direction lies within the angle its bounding sphere's cut by the
scan plane subtends, and not at all if the sphere misses the plane. The cull
is conservative, so the result equals casting every ray against every box.

Rays come in groups that share one scanner pose and one set of box poses
(the sub-sweep instants of `swarm_relnav.laser.simulate.simulate_sweep`);
the static case is a single group.
"""

from __future__ import annotations

import math

import numpy as np

from swarm_relnav.errors import InputError
from swarm_relnav.jit import kernel

__all__ = ["cast_groups"]

# Replaces an exactly-zero direction component: keeps the slab arithmetic
# finite (no 0·inf) while ordering the slab bounds as the limit d → 0+ does.
_TINY = 1e-300


@kernel
def _slab_span(best: np.ndarray, cos_sin: np.ndarray, i0: int, i1: int, ex_b: np.ndarray,
               ey_b: np.ndarray, lo_num: np.ndarray, hi_num: np.ndarray) -> None:
    """Nearest entry into one box of rays ``i0..i1``, folded into ``best`` in place.

    In the box frame the ray direction is ``d_b = x_s,b cos θ + y_s,b sin θ``;
    ``lo_num = -h - o_b`` and ``hi_num = h - o_b`` with the scanner origin
    ``o_b``. Adding ``_TINY`` leaves every non-zero component unchanged and
    turns an exact zero into the limit d → 0+. A box around the scanner
    itself is not seen (its entry lies behind the ray).
    """
    for i in range(i0, i1 + 1):
        c, s = cos_sin[0, i], cos_sin[1, i]
        t_near, t_far = -math.inf, math.inf
        for a in range(3):
            inv = 1.0 / (ex_b[a] * c + ey_b[a] * s + _TINY)
            lo, hi = lo_num[a] * inv, hi_num[a] * inv
            t_near = max(t_near, min(lo, hi))
            t_far = min(t_far, max(lo, hi))
        if t_near <= t_far and t_near > 0.0 and t_near < best[i]:
            best[i] = t_near


@kernel
def _cast(theta1_rad: float, dtheta_rad: float, cos_sin: np.ndarray, bounds: np.ndarray,
          C_ns: np.ndarray, p_s_n: np.ndarray, box_p_n: np.ndarray, box_C_nb: np.ndarray,
          box_half_m: np.ndarray, box_radius_m: np.ndarray, ground_d_m: float) -> np.ndarray:
    """`cast_groups` (NaN ``ground_d_m``: no ground)."""
    n_rays = cos_sin.shape[1]
    best = np.full(n_rays, np.inf)
    two_pi = 2.0 * math.pi
    inv_step = 1.0 / dtheta_rad
    for g in range(bounds.size - 1):
        first, last = bounds[g], bounds[g + 1] - 1
        C = C_ns[g]
        for k in range(box_p_n.shape[1]):
            rel = box_p_n[g, k] - p_s_n[g]
            # Box centre in s, C_sn rel.
            x = C[0, 0] * rel[0] + C[1, 0] * rel[1] + C[2, 0] * rel[2]
            y = C[0, 1] * rel[0] + C[1, 1] * rel[1] + C[2, 1] * rel[2]
            z = C[0, 2] * rel[0] + C[1, 2] * rel[1] + C[2, 2] * rel[2]
            r_cut2 = box_radius_m[k] ** 2 - z * z
            if r_cut2 < 0.0:
                continue                                   # sphere misses the plane
            # The scan-plane axes and the box centre seen from the scanner, in b.
            B = box_C_nb[g, k]
            ex_b, ey_b, lo_num, hi_num = np.empty(3), np.empty(3), np.empty(3), np.empty(3)
            for a in range(3):
                ex_b[a] = B[0, a] * C[0, 0] + B[1, a] * C[1, 0] + B[2, a] * C[2, 0]
                ey_b[a] = B[0, a] * C[0, 1] + B[1, a] * C[1, 1] + B[2, a] * C[2, 1]
                c_b = B[0, a] * rel[0] + B[1, a] * rel[1] + B[2, a] * rel[2]
                lo_num[a] = c_b - box_half_m[k, a]
                hi_num[a] = c_b + box_half_m[k, a]
            q2 = x * x + y * y
            if q2 <= r_cut2:                               # scanner inside the sphere
                _slab_span(best, cos_sin, first, last, ex_b, ey_b, lo_num, hi_num)
                continue
            width = 2.0 * math.asin(math.sqrt(r_cut2 / q2))
            lo = (math.atan2(y, x) - 0.5 * width - theta1_rad) % two_pi
            # Floor and +1 give one step of slack: the cull stays conservative.
            i0 = max(int(lo * inv_step), first)
            i1 = min(int((lo + width) * inv_step) + 1, last)
            if i1 >= i0:
                _slab_span(best, cos_sin, i0, i1, ex_b, ey_b, lo_num, hi_num)
            if lo + width > two_pi - dtheta_rad:           # the sector wraps past θ_1
                i1 = min(int((lo + width - two_pi) * inv_step) + 1, last)
                if i1 >= first:
                    _slab_span(best, cos_sin, first, i1, ex_b, ey_b, lo_num, hi_num)
        if not math.isnan(ground_d_m):
            h = ground_d_m - p_s_n[g, 2]
            for i in range(first, last + 1):
                dz = C[2, 0] * cos_sin[0, i] + C[2, 1] * cos_sin[1, i]
                if dz * h > 0.0 and h / dz < best[i]:
                    best[i] = h / dz
    return best


def cast_groups(theta1_rad: float, dtheta_rad: float, dirs_s: np.ndarray,
                group_bounds: list[int], C_ns: np.ndarray, p_s_n: np.ndarray,
                box_p_n: np.ndarray, box_C_nb: np.ndarray, box_half_m: np.ndarray,
                box_radius_m: np.ndarray, ground_d_m: float | None) -> np.ndarray:
    """Distance along each ray to the nearest box or ground hit.

    Parameters
    ----------
    theta1_rad, dtheta_rad : float
        Ray layout ``θ_r = θ_1 + r·θ_δ`` (used by the cull).
    dirs_s : ndarray, shape (2, R)
        ``cos θ_r`` and ``sin θ_r``: the ray directions ``[cos θ_r, sin θ_r, 0]`` in s.
    group_bounds : list of int, length G + 1
        Group ``g`` holds rays ``group_bounds[g] .. group_bounds[g+1] - 1``.
    C_ns : ndarray, shape (G, 3, 3)
        Scanner-to-n rotation per group.
    p_s_n : ndarray, shape (G, 3)
        Scanner origin in n per group (m).
    box_p_n : ndarray, shape (G, K, 3)
        Box centres in n per group (m); K may be 0.
    box_C_nb : ndarray, shape (G, K, 3, 3)
        Box body-to-n rotations per group.
    box_half_m : ndarray, shape (K, 3)
        Half edge lengths (m).
    box_radius_m : ndarray, shape (K,)
        Bounding-sphere radii ``|box_half_m|`` (m).
    ground_d_m : float or None
        Down coordinate of the flat ground plane in n (m), or None.

    Returns
    -------
    ndarray, shape (R,)
        Range (m) to the nearest hit at ``t > 0``; inf where nothing is hit.
        No sensor range limits are applied here.
    """
    n_rays = dirs_s.shape[1]
    if (len(group_bounds) < 2 or group_bounds[0] != 0 or group_bounds[-1] != n_rays
            or any(b > a for a, b in zip(group_bounds[1:], group_bounds[:-1], strict=True))):
        raise InputError(f"cast_groups: group_bounds must rise from 0 to {n_rays}, "
                         f"got {group_bounds!r}")
    return _cast(float(theta1_rad), float(dtheta_rad), dirs_s,
                 np.asarray(group_bounds, dtype=np.int64), C_ns, p_s_n, box_p_n, box_C_nb,
                 box_half_m, box_radius_m, math.nan if ground_d_m is None else float(ground_d_m))
