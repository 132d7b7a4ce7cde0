"""Segmentation of a scan into candidate objects (Borges & Aldon 2004) and the size test.

Consecutive returns ``i`` and ``j`` (``j − i`` ray steps apart, at most
``max_gap_rays`` missing rays between them) stay in one segment unless their
distance exceeds the adaptive breakpoint threshold of Borges & Aldon,
"Line extraction in 2D range images for mobile robotics", J. Intell. Robot.
Syst. 40 (2004), Eq. (8):

    D_max = r_i · sin Δφ / sin(λ − Δφ) + 3 σ_r,     Δφ = (j − i) θ_δ

(λ: the shallowest incidence angle on a surface still accepted as one surface).

A segment is kept only if it has at least as many rays as the target must
cover at its range (paper §3: "the shorter the distance, the more rays have
to detect the UAV"): the smallest edge ``w`` of the UAV subtends ``w / r``
radians, so ``n_min(r) = max(floor_rays, ⌊fraction · w / (r θ_δ)⌋)``; and
only if its end points lie no farther apart than the cuboid's diagonal
(plus the range noise), so walls and large clutter never pass.

The chord test (`section_width_m`) bounds the segment from below by the
UAV's own shape in this plane: a level UAV (any yaw) whose centre lies in
the scan plane at the segment's bearing is cut by the plane in a polygon
whose width across the line of sight is ``W(ψ)``; the visible chord of a
UAV is at least ``fraction · min_ψ W(ψ)`` (the fraction allows for cuts off
the centre, tilt and a missed ray at either end, which costs up to one ray
spacing each). In a horizontal plane a 0.6 × 0.6 × 0.25 m UAV cuts a
0.6 m square, so a 7–20 cm leg cannot pass; in a vertical plane seen at
low elevation the cut is only the UAV's 0.25 m height.

The chord is bounded from above too: no two points of the cut lie farther
apart than its diameter (`section_span_m`, the largest over the yaws: the
0.6 m square's 0.849 m diagonal in a level plane).

The convex test (`behind_chord`): the cut of a cuboid is convex, so the hits
on its near side bulge towards the scanner and none lies behind the straight
chord joining the end hits (beyond the range noise; one may: a random
reading). A leg seen behind another leg, joined to it as one segment, lies
behind that chord.

The free-standing test (`free_standing`): a flying UAV touches nothing, so
beyond each end of its segment the scene is farther (what is behind it),
nearer (what hides part of it) or absent; a return just outside an end at
about the end's range means the surface goes on and the segment is a piece
of something larger (a wall cut into pieces by the background mask, a
table top, a corner, the ground under a UAV that has not lifted off).

The solid test (`see_through_rays`): a UAV hides what is behind it, so no
two adjacent rays between a segment's ends return from farther than the
segment's farthest hit (one may: a random reading); two legs or the legs of
a chair, joined across the gap between them, show the room through it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from swarm_relnav.errors import InputError
from swarm_relnav.jit import kernel

__all__ = ["GROUP_OK", "GROUP_TOO_FEW_RAYS", "GROUP_TOO_LONG", "LIKE_ATTACHED", "LIKE_CHORD",
           "LIKE_CONCAVE", "LIKE_HEIGHT", "LIKE_HOLLOW", "LIKE_OK", "Segments", "candidate_groups",
           "behind_chord", "classify_groups", "free_standing", "min_rays", "section_span_m",
           "section_width_m", "see_through_rays", "segment"]

GROUP_OK = 0
"""Verdict of a group that passed the size tests."""
GROUP_TOO_FEW_RAYS = 1
"""Verdict of a group with fewer than `min_rays` rays."""
GROUP_TOO_LONG = 2
"""Verdict of a group whose end points lie farther apart than the cuboid's diagonal."""


_BOX_SIGNS = np.array([[sx, sy, sz] for sx in (-1.0, 1.0) for sy in (-1.0, 1.0)
                       for sz in (-1.0, 1.0)])
_BOX_EDGES = np.array([(i, j) for i in range(8) for j in range(i + 1, 8)
                       if bin(i ^ j).count("1") == 1], dtype=np.int64)


@dataclass(frozen=True)
class Segments:
    """Segments of one scan as ray-index arrays into the returns.

    ``idx`` (M,) are the ray indices of the foreground returns in scan order;
    segment ``k`` is ``idx[start[k]:stop[k]]``.
    """

    idx: np.ndarray
    start: np.ndarray
    stop: np.ndarray

    def rays(self, k: int) -> np.ndarray:
        return self.idx[self.start[k]:self.stop[k]]


@kernel
def _min_rays_at(range_m: float, dtheta_rad: float, smallest_edge_m: float, fraction: float,
                 floor_rays: int) -> int:
    """`min_rays` of one range (m)."""
    return max(floor_rays, int(math.floor(fraction * smallest_edge_m / (range_m * dtheta_rad))))


def min_rays(range_m: np.ndarray, dtheta_rad: float, smallest_edge_m: float,
             fraction: float, floor_rays: int) -> np.ndarray:
    """Fewest rays a target of smallest edge ``smallest_edge_m`` must cover at ``range_m`` (m)."""
    r = np.asarray(range_m, dtype=float)
    return np.array([_min_rays_at(x, float(dtheta_rad), float(smallest_edge_m), float(fraction),
                                  int(floor_rays)) for x in r.ravel().tolist()],
                    dtype=int).reshape(r.shape)


@kernel
def _breaks(ranges_m: np.ndarray, idx: np.ndarray, dtheta_rad: float, sigma_r_m: np.ndarray,
            lambda_rad: float, max_gap_rays: int) -> tuple[np.ndarray, np.ndarray]:
    """``(start, stop)`` of the segments of the returns ``idx`` (the module's Eq. 8 rule)."""
    n = idx.size
    start = np.empty(n, dtype=np.int64)
    stop = np.empty(n, dtype=np.int64)
    if n == 0:
        return start, stop
    k = 0
    start[0] = 0
    for i in range(n - 1):
        a, b = idx[i], idx[i + 1]
        gap = b - a
        dphi = gap * dtheta_rad
        r0, r1 = ranges_m[a], ranges_m[b]
        dist2 = r0 * r0 + r1 * r1 - 2.0 * r0 * r1 * math.cos(dphi)
        d_max = r0 * math.sin(dphi) / math.sin(lambda_rad - dphi) + 3.0 * sigma_r_m[a]
        if gap > max_gap_rays + 1 or dphi >= lambda_rad or not dist2 <= d_max * d_max:
            stop[k] = i + 1
            k += 1
            start[k] = i + 1
    stop[k] = n
    return start[:k + 1], stop[:k + 1]


def segment(ranges_m: np.ndarray, mask: np.ndarray, dtheta_rad: float, sigma_r_m: np.ndarray,
            lambda_rad: float, max_gap_rays: int) -> Segments:
    """Split the returns selected by ``mask`` into segments (module docstring).

    Parameters
    ----------
    ranges_m : ndarray, shape (R,)
    mask : ndarray of bool, shape (R,)
        Returns to segment (finite ranges, foreground).
    dtheta_rad : float
    sigma_r_m : ndarray, shape (R,)
        Range σ per ray (m).
    lambda_rad : float
        Borges & Aldon λ (rad).
    max_gap_rays : int
        Missing rays tolerated inside one segment.
    """
    ranges_m = np.asarray(ranges_m, dtype=float)
    sigma_r_m = np.asarray(sigma_r_m, dtype=float)
    mask = np.asarray(mask, dtype=bool)
    if ranges_m.ndim != 1 or mask.shape != ranges_m.shape or sigma_r_m.shape != ranges_m.shape:
        raise InputError(f"segment: ranges_m, mask and sigma_r_m must be 1-D of one length, "
                         f"got {ranges_m.shape}, {mask.shape}, {sigma_r_m.shape}")
    idx = np.flatnonzero(mask)
    start, stop = _breaks(ranges_m, idx, float(dtheta_rad), sigma_r_m, float(lambda_rad),
                          int(max_gap_rays))
    return Segments(idx, start, stop)


@kernel
def _drop(idx: np.ndarray, start: np.ndarray, stop: np.ndarray, single: bool) -> np.ndarray:
    """The returns of ``idx`` outside the one-ray (``single``) or in the longer segments."""
    keep = np.zeros(idx.size, dtype=np.bool_)
    for k in range(start.size):
        if (stop[k] - start[k] == 1) != single:
            keep[start[k]:stop[k]] = True
    return idx[keep]


def candidate_groups(ranges_m: np.ndarray, idx: np.ndarray, cos_sin: np.ndarray,
                     sigma_r_m: np.ndarray, dtheta_rad: float, lambda_rad: float,
                     max_gap_rays: int, merge_gap_rays: int, limit_m: float,
                     smallest_edge_m: float, fraction: float,
                     floor_rays: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                               int]:
    """Groups of returns and their size verdicts: ``(idx, g_start, g_stop, verdict, n_segments)``.

    Parameters
    ----------
    ranges_m, sigma_r_m : ndarray, shape (R,)
        Range and range σ of every ray (m).
    idx : ndarray of int, shape (M,)
        Increasing ray indices of the foreground returns.
    cos_sin : ndarray, shape (2, R)
        Ray directions in s.
    dtheta_rad, lambda_rad, max_gap_rays : as in `segment`.
    merge_gap_rays : largest gap (rays) across which two pieces of one UAV are joined.
    limit_m : largest extent of a UAV's hits (m): the cuboid's diagonal with slack.
    smallest_edge_m, fraction, floor_rays : as in `min_rays`.

    Returns
    -------
    The returns kept ``idx`` (M',), and per group ``k`` the slice
    ``idx[g_start[k]:g_stop[k]]`` of its rays and its ``verdict[k]``
    (`GROUP_OK`, `GROUP_TOO_FEW_RAYS`, `GROUP_TOO_LONG`); ``n_segments`` counts the
    segments of step 2. The steps run in one compiled pass, `_candidate_groups`.
    """
    ranges_m = np.asarray(ranges_m, dtype=float)
    sigma_r_m = np.asarray(sigma_r_m, dtype=float)
    idx = np.asarray(idx, dtype=np.int64)
    n = ranges_m.shape[0] if ranges_m.ndim == 1 else -1
    # Shapes and index bounds keep the compiled pass inside its arrays (it does not check).
    if (n < 0 or sigma_r_m.shape != (n,) or np.shape(cos_sin) != (2, n) or idx.ndim != 1
            or (idx.size and not 0 <= int(idx.min()) <= int(idx.max()) < n)):
        raise InputError("candidate_groups: ranges_m and sigma_r_m (R,), cos_sin (2, R) and "
                         "ray indices idx in 0..R-1 needed")
    return _candidate_groups(ranges_m, idx, cos_sin, sigma_r_m, float(dtheta_rad),
                             float(lambda_rad), int(max_gap_rays), int(merge_gap_rays),
                             float(limit_m), float(smallest_edge_m), float(fraction),
                             int(floor_rays))


@kernel
def _candidate_groups(ranges_m: np.ndarray, idx: np.ndarray, cos_sin: np.ndarray,
                      sigma_r_m: np.ndarray, dtheta_rad: float, lambda_rad: float,
                      max_gap_rays: int, merge_gap_rays: int, limit_m: float,
                      smallest_edge_m: float, fraction: float,
                      floor_rays: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                                int]:
    """`candidate_groups`. From the returns ``idx`` (foreground, in scan order):

    1. a return with no other within ``merge_gap_rays + 1`` rays is noise: it
       can neither be part of a segment of two nor be joined to one (only
       when ``floor_rays >= 2`` and ``max_gap_rays <= merge_gap_rays``);
    2. segmentation (`segment`); ``n_segments`` counts these segments;
    3. a lone return inside a UAV (a short or random reading) would split it:
       one-ray segments are dropped and the rest segmented again, so that the
       gap rule bridges them;
    4. beam dropouts split one UAV into pieces: neighbours within
       ``merge_gap_rays`` whose outer end points lie within ``limit_m`` (the
       cuboid's diagonal with slack) are joined;
    5. a group passes (verdict 0) if it has at least `min_rays` rays at its mean
       range (else 1) and its end points lie within ``limit_m`` plus 3 σ_r (else 2).

    ``cos_sin`` (2, R) are the ray directions in s.
    """
    if floor_rays >= 2 and max_gap_rays <= merge_gap_rays and idx.size > 0:
        close = np.zeros(idx.size, dtype=np.bool_)
        for i in range(idx.size - 1):
            if idx[i + 1] - idx[i] <= merge_gap_rays + 1:
                close[i] = close[i + 1] = True
        idx = idx[close]
    start, stop = _breaks(ranges_m, idx, dtheta_rad, sigma_r_m, lambda_rad, max_gap_rays)
    n_segments = start.size
    n_single = 0
    for k in range(n_segments):
        n_single += stop[k] - start[k] == 1
    if 0 < n_single < n_segments:
        idx = _drop(idx, start, stop, True)
        start, stop = _breaks(ranges_m, idx, dtheta_rad, sigma_r_m, lambda_rad, max_gap_rays)
    x = cos_sin[0, idx] * ranges_m[idx]
    y = cos_sin[1, idx] * ranges_m[idx]
    g_start = np.empty(start.size, dtype=np.int64)
    g_stop = np.empty(start.size, dtype=np.int64)
    verdict = np.empty(start.size, dtype=np.int64)
    n_groups = 0
    k = 0
    while k < start.size:
        a = start[k]
        b = stop[k]
        while (k + 1 < start.size and idx[start[k + 1]] - idx[stop[k] - 1] <= merge_gap_rays + 1
               and math.hypot(x[stop[k + 1] - 1] - x[start[k]],
                              y[stop[k + 1] - 1] - y[start[k]]) <= limit_m):
            k += 1
            b = stop[k]
        k += 1
        count = b - a
        mean_r = ranges_m[idx[a:b]].sum() / count
        need = _min_rays_at(mean_r, dtheta_rad, smallest_edge_m, fraction, floor_rays)
        extent = math.hypot(x[b - 1] - x[a], y[b - 1] - y[a])
        g_start[n_groups] = a
        g_stop[n_groups] = b
        if count < need:
            verdict[n_groups] = 1
        elif extent > limit_m + 3.0 * sigma_r_m[idx[a]]:
            verdict[n_groups] = 2
        else:
            verdict[n_groups] = 0
        n_groups += 1
    return idx, g_start[:n_groups], g_stop[:n_groups], verdict[:n_groups], n_segments


@kernel
def _section_bounds(C_ns: np.ndarray, bearing_rad: float, half_m: np.ndarray, n_yaw: int,
                    signs: np.ndarray, edges: np.ndarray) -> tuple[float, float]:
    """`section_width_m` and `section_span_m` (box corners ``signs`` (8, 3), ``edges`` (12, 2))."""
    ex, ey = -math.sin(bearing_rad), math.cos(bearing_rad)   # across the line of sight
    corners = np.empty((8, 3))
    cut = np.empty((12, 2))
    best = math.inf
    span2 = 0.0
    for k in range(n_yaw):
        psi = math.pi * k / n_yaw
        c, s = math.cos(psi), math.sin(psi)
        for m in range(8):
            b0, b1, b2 = signs[m, 0] * half_m[0], signs[m, 1] * half_m[1], signs[m, 2] * half_m[2]
            v0, v1, v2 = c * b0 - s * b1, s * b0 + c * b1, b2        # level UAV, yaw psi, in n
            for a in range(3):                                       # into s: C_sn = C_nsᵀ
                corners[m, a] = C_ns[0, a] * v0 + C_ns[1, a] * v1 + C_ns[2, a] * v2
        lo, hi = math.inf, -math.inf
        n_cut = 0
        for e in range(edges.shape[0]):
            pa, pb = corners[edges[e, 0]], corners[edges[e, 1]]
            za, zb = pa[2], pb[2]
            if (za <= 0.0) == (zb <= 0.0) and za != 0.0:
                continue
            w = 0.0 if za == zb else za / (za - zb)
            x = pa[0] + w * (pb[0] - pa[0])
            y = pa[1] + w * (pb[1] - pa[1])
            for q in range(n_cut):
                span2 = max(span2, (x - cut[q, 0]) ** 2 + (y - cut[q, 1]) ** 2)
            cut[n_cut, 0] = x
            cut[n_cut, 1] = y
            n_cut += 1
            d = x * ex + y * ey
            lo = min(lo, d)
            hi = max(hi, d)
        if hi > lo:
            best = min(best, hi - lo)
    return (best if best < math.inf else 0.0), math.sqrt(span2)


def section_width_m(C_ns: np.ndarray, bearing_rad: float, half_m: np.ndarray,
                    n_yaw: int = 12) -> float:
    """Least width (m) across the line of sight of a level UAV's cut by the scan plane.

    The UAV (half edges ``half_m`` (3,), body z down, level) is centred in the
    plane z_s = 0; its yaw takes ``n_yaw`` values over 180°; the plane cuts it
    along the crossings of its 12 edges, whose spread across the ray at
    ``bearing_rad`` (from x_s towards y_s) is the width. ``C_ns`` (3, 3)
    rotates s into n (z_n down). Module docstring: the chord test.
    """
    C = np.asarray(C_ns, dtype=float)
    half = np.asarray(half_m, dtype=float)
    if C.shape != (3, 3) or half.shape != (3,) or n_yaw < 1:
        raise InputError("section_width_m: need C_ns (3, 3), half_m (3,) and n_yaw >= 1")
    return float(_section_bounds(C, float(bearing_rad), half, int(n_yaw), _BOX_SIGNS,
                                 _BOX_EDGES)[0])


def section_span_m(C_ns: np.ndarray, half_m: np.ndarray, n_yaw: int = 12) -> float:
    """Largest distance (m) between two points of a level UAV's cut by the scan plane.

    Same UAV and yaws as `section_width_m`; the diameter of the cut polygon,
    the largest over the yaws, bounds a candidate's end-to-end size from above
    (module docstring: the chord test).
    """
    C = np.asarray(C_ns, dtype=float)
    half = np.asarray(half_m, dtype=float)
    if C.shape != (3, 3) or half.shape != (3,) or n_yaw < 1:
        raise InputError("section_span_m: need C_ns (3, 3), half_m (3,) and n_yaw >= 1")
    return float(_section_bounds(C, 0.0, half, int(n_yaw), _BOX_SIGNS, _BOX_EDGES)[1])


@kernel
def _free_standing(ranges_m: np.ndarray, first: int, last: int, reach_rays: int,
                   tol_m: float) -> bool:
    """`free_standing`."""
    for end, step in ((first, -1), (last, 1)):
        r_end = ranges_m[end]
        i = end + step
        while 0 <= i < ranges_m.size and abs(i - end) <= reach_rays:
            r = ranges_m[i]
            if r == r:                                   # the first return beyond the end
                if abs(r - r_end) <= tol_m:
                    return False
                break
            i += step
    return True


def free_standing(ranges_m: np.ndarray, first: int, last: int, reach_rays: int,
                  tol_m: float) -> bool:
    """True unless a return just beyond an end continues the segment (module docstring).

    Parameters
    ----------
    ranges_m : ndarray, shape (R,)
        The whole scan (m, NaN = no return), every ray, masked or not.
    first, last : int
        The segment's end rays.
    reach_rays : int
        How far beyond each end (rays) the first return is looked for.
    tol_m : float
        A return beyond an end within ``tol_m`` of the end's range continues it.
    """
    r = np.asarray(ranges_m, dtype=float)
    if r.ndim != 1 or not 0 <= first <= last < r.size:
        raise InputError("free_standing: need 1-D ranges_m and 0 <= first <= last < R")
    return bool(_free_standing(r, int(first), int(last), int(reach_rays), float(tol_m)))


@kernel
def _see_through(ranges_m: np.ndarray, first: int, last: int, far_m: float) -> int:
    """`see_through_rays`."""
    run = 0
    longest = 0
    for i in range(first + 1, last):
        if ranges_m[i] > far_m:                          # NaN (no return) compares False
            run += 1
            longest = max(longest, run)
        else:
            run = 0
    return longest


def see_through_rays(ranges_m: np.ndarray, first: int, last: int, far_m: float) -> int:
    """Longest run of adjacent rays strictly between ``first`` and ``last`` whose
    return lies beyond ``far_m`` (m).

    ``ranges_m`` (R,) is the whole scan (NaN = no return, which does not count:
    a dropout on the target itself). A lone random reading makes a run of one;
    the room seen between two legs, several. Module docstring: the solid test.
    """
    r = np.asarray(ranges_m, dtype=float)
    if r.ndim != 1 or not 0 <= first <= last < r.size:
        raise InputError("see_through_rays: need 1-D ranges_m and 0 <= first <= last < R")
    return int(_see_through(r, int(first), int(last), float(far_m)))


@kernel
def _behind_chord(ranges_m: np.ndarray, cos_sin: np.ndarray, rays: np.ndarray,
                  tol_m: float) -> int:
    """`behind_chord`."""
    f, la = rays[0], rays[-1]
    x0, y0 = cos_sin[0, f] * ranges_m[f], cos_sin[1, f] * ranges_m[f]
    dx, dy = cos_sin[0, la] * ranges_m[la] - x0, cos_sin[1, la] * ranges_m[la] - y0
    count = 0
    for q in range(1, rays.size - 1):
        i = rays[q]
        den = cos_sin[0, i] * dy - cos_sin[1, i] * dx
        if den == 0.0:
            continue
        if ranges_m[i] > (x0 * dy - y0 * dx) / den + tol_m:   # range of the chord on ray i
            count += 1
    return count


def behind_chord(ranges_m: np.ndarray, cos_sin: np.ndarray, rays: np.ndarray,
                 tol_m: float) -> int:
    """Hits of ``rays`` (increasing, ≥ 2) between the first and last lying farther than
    ``tol_m`` (m) behind the straight chord joining those two (module docstring: the
    convex test). ``ranges_m`` (R,), ``cos_sin`` (2, R) the ray directions in s."""
    r = np.asarray(ranges_m, dtype=float)
    rays = np.asarray(rays, dtype=np.int64)
    if (r.ndim != 1 or np.shape(cos_sin) != (2, r.size) or rays.ndim != 1 or rays.size < 2
            or not 0 <= int(rays.min()) <= int(rays.max()) < r.size):
        raise InputError("behind_chord: need ranges_m (R,), cos_sin (2, R) and >= 2 rays "
                         "in 0..R-1")
    return int(_behind_chord(r, np.asarray(cos_sin, dtype=float), rays, float(tol_m)))


LIKE_OK, LIKE_HOLLOW, LIKE_CHORD, LIKE_CONCAVE, LIKE_ATTACHED, LIKE_HEIGHT = 0, 3, 4, 5, 6, 7
"""Verdicts of `classify_groups` beyond the size verdicts (`GROUP_OK` = `LIKE_OK`, 1, 2)."""


@kernel
def _likeness(ranges_m: np.ndarray, idx: np.ndarray, g_start: np.ndarray, g_stop: np.ndarray,
              size_verdict: np.ndarray, cos_sin: np.ndarray, theta_rad: np.ndarray,
              dirs_s: np.ndarray, C_ns: np.ndarray, p_s_n: np.ndarray, sigma_r_m: np.ndarray,
              dtheta_rad: float, gate_p_n: np.ndarray, gate_r_m: np.ndarray, half_m: np.ndarray,
              chord_min_fraction: float, see_through_max: int, reach_rays: int,
              margin_m: float, ground_d_m: float, min_height_m: float, signs: np.ndarray,
              edges: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Verdicts (G,) and ``(mean range, mean ray angle, size)`` (G, 3) of the groups
    ``idx[g_start[k]:g_stop[k]]`` (`classify_groups`): a group that passed the size tests
    (``size_verdict`` 0) gets the solid test and, outside the gates, the chord, convex,
    free-standing and height tests, in that order (module docstring)."""
    n_g = g_start.size
    verdict = np.empty(n_g, dtype=np.int64)
    stats = np.empty((n_g, 3))
    span_m = -1.0
    for k in range(n_g):
        rays = idx[g_start[k]:g_stop[k]]
        first, last = rays[0], rays[-1]
        r_sum, th_sum, r_max, s_max = 0.0, 0.0, 0.0, 0.0
        c0, c1, c2, z_max = 0.0, 0.0, 0.0, -math.inf
        for i in rays:
            r = ranges_m[i]
            r_sum += r
            th_sum += theta_rad[i]
            r_max = max(r_max, r)
            s_max = max(s_max, sigma_r_m[i])
            d0, d1, d2 = r * dirs_s[i, 0], r * dirs_s[i, 1], r * dirs_s[i, 2]
            z = p_s_n[2] + C_ns[2, 0] * d0 + C_ns[2, 1] * d1 + C_ns[2, 2] * d2
            c0 += p_s_n[0] + C_ns[0, 0] * d0 + C_ns[0, 1] * d1 + C_ns[0, 2] * d2
            c1 += p_s_n[1] + C_ns[1, 0] * d0 + C_ns[1, 1] * d1 + C_ns[1, 2] * d2
            c2 += z
            z_max = max(z_max, z)
        n = rays.size
        mean_r, bearing = r_sum / n, th_sum / n
        size = math.hypot(cos_sin[0, last] * ranges_m[last] - cos_sin[0, first] * ranges_m[first],
                          cos_sin[1, last] * ranges_m[last] - cos_sin[1, first] * ranges_m[first])
        stats[k, 0], stats[k, 1], stats[k, 2] = mean_r, bearing, size
        verdict[k] = size_verdict[k]
        if size_verdict[k] != LIKE_OK:
            continue
        tol = max(margin_m, 3.0 * s_max)
        if _see_through(ranges_m, first, last, r_max + tol) > see_through_max:
            verdict[k] = LIKE_HOLLOW
            continue
        c0, c1, c2 = c0 / n, c1 / n, c2 / n
        gated = False
        for j in range(gate_p_n.shape[0]):
            e0, e1, e2 = c0 - gate_p_n[j, 0], c1 - gate_p_n[j, 1], c2 - gate_p_n[j, 2]
            if e0 * e0 + e1 * e1 + e2 * e2 <= gate_r_m[j] * gate_r_m[j]:
                gated = True
                break
        if gated:
            continue
        width_m, span = _section_bounds(C_ns, bearing, half_m, 12, signs, edges)
        if span_m < 0.0:
            span_m = span                                 # one plane: the same for all
        if (size + 2.0 * mean_r * dtheta_rad < chord_min_fraction * width_m
                or size > span_m + 3.0 * s_max):
            verdict[k] = LIKE_CHORD
        elif _behind_chord(ranges_m, cos_sin, rays, 3.0 * s_max) > 1:
            verdict[k] = LIKE_CONCAVE
        elif not _free_standing(ranges_m, first, last, reach_rays, tol):
            verdict[k] = LIKE_ATTACHED
        elif not math.isnan(ground_d_m) and z_max > ground_d_m - min_height_m:
            verdict[k] = LIKE_HEIGHT
    return verdict, stats


_CLASSIFY_NDIMS = (1, 1, 2, 1, 1, 2, 2, 1, 2, 1, 1)
_CLASSIFY_NEEDS = ("classify_groups: ndarrays ranges_m, sigma_r_m, theta_rad (R,), cos_sin "
                   "(2, R), dirs_s (R, 3), increasing int64 ray indices idx in 0..R-1, C_ns "
                   "(3, 3), p_s_n (3,), half_m (3,) and gates (U, 3), (U,) needed")


@kernel
def _fits(ranges_m: np.ndarray, idx: np.ndarray, cos_sin: np.ndarray, sigma_r_m: np.ndarray,
          theta_rad: np.ndarray, dirs_s: np.ndarray, C_ns: np.ndarray, p_s_n: np.ndarray,
          gate_p_n: np.ndarray, gate_r_m: np.ndarray, half_m: np.ndarray) -> bool:
    """True if the arrays of `classify_groups` have its shapes and ``idx`` increases in 0..R-1."""
    n = ranges_m.size
    if not (sigma_r_m.size == n and theta_rad.size == n and cos_sin.shape[0] == 2
            and cos_sin.shape[1] == n and dirs_s.shape[0] == n and dirs_s.shape[1] == 3
            and C_ns.shape[0] == 3 and C_ns.shape[1] == 3 and p_s_n.size == 3
            and half_m.size == 3 and gate_p_n.shape[0] == gate_r_m.size
            and gate_p_n.shape[1] == 3):
        return False
    last = -1
    for i in idx:
        if i <= last or i >= n:
            return False
        last = i
    return True


@kernel
def _classify_groups(ranges_m: np.ndarray, idx: np.ndarray, cos_sin: np.ndarray,
                     sigma_r_m: np.ndarray, dtheta_rad: float, lambda_rad: float,
                     max_gap_rays: int, merge_gap_rays: int, limit_m: float,
                     smallest_edge_m: float, fraction: float, floor_rays: int,
                     theta_rad: np.ndarray, dirs_s: np.ndarray, C_ns: np.ndarray,
                     p_s_n: np.ndarray, gate_p_n: np.ndarray, gate_r_m: np.ndarray,
                     half_m: np.ndarray, chord_min_fraction: float, see_through_max: int,
                     margin_m: float, ground_d_m: float, min_height_m: float,
                     signs: np.ndarray, edges: np.ndarray) -> tuple:
    """`classify_groups`: `_candidate_groups`, then `_likeness` on its groups."""
    if not _fits(ranges_m, idx, cos_sin, sigma_r_m, theta_rad, dirs_s, C_ns, p_s_n, gate_p_n,
                 gate_r_m, half_m):
        none = np.empty(0, dtype=np.int64)
        return idx, none, none, none, np.empty((0, 3)), -1
    idx, g_start, g_stop, size_verdict, n_segments = _candidate_groups(
        ranges_m, idx, cos_sin, sigma_r_m, dtheta_rad, lambda_rad, max_gap_rays, merge_gap_rays,
        limit_m, smallest_edge_m, fraction, floor_rays)
    verdict, stats = _likeness(ranges_m, idx, g_start, g_stop, size_verdict, cos_sin, theta_rad,
                               dirs_s, C_ns, p_s_n, sigma_r_m, dtheta_rad, gate_p_n, gate_r_m,
                               half_m, chord_min_fraction, see_through_max, merge_gap_rays + 1,
                               margin_m, ground_d_m, min_height_m, signs, edges)
    return idx, g_start, g_stop, verdict, stats, n_segments


def classify_groups(ranges_m: np.ndarray, idx: np.ndarray, cos_sin: np.ndarray,
                    sigma_r_m: np.ndarray, dtheta_rad: float, lambda_rad: float,
                    max_gap_rays: int, merge_gap_rays: int, limit_m: float,
                    smallest_edge_m: float, fraction: float, floor_rays: int,
                    theta_rad: np.ndarray, dirs_s: np.ndarray, C_ns: np.ndarray,
                    p_s_n: np.ndarray, gate_p_n: np.ndarray, gate_r_m: np.ndarray,
                    half_m: np.ndarray, chord_min_fraction: float, see_through_max: int,
                    margin_m: float, ground_d_m: float, min_height_m: float) -> tuple:
    """`candidate_groups` and the UAV-likeness tests of its groups, in one compiled pass.

    Parameters
    ----------
    ranges_m ... floor_rays : as in `candidate_groups` (``ranges_m`` the whole scan, NaN =
        no return).
    theta_rad (R,), dirs_s (R, 3) : ray angles and directions in s.
    C_ns (3, 3), p_s_n (3,) : scanner attitude and position in n.
    gate_p_n (U, 3), gate_r_m (U,) : the UAVs' gates (centre in n, radius m); a group whose
        centroid lies in one gets the solid test only.
    half_m (3,), chord_min_fraction : the UAV's half edges and the chord's lower share.
    see_through_max : longest run of see-through rays allowed (solid test).
    margin_m : least tolerance (m) of the solid and free-standing tests (reach:
        ``merge_gap_rays + 1`` rays).
    ground_d_m, min_height_m : ground D in n (NaN: unknown) and least height of a hit (m).

    Returns
    -------
    ``(idx, g_start, g_stop, verdict, stats, n_segments)``: as `candidate_groups`, with
    ``verdict`` (G,) one of `GROUP_OK` (= `LIKE_OK`), `GROUP_TOO_FEW_RAYS`,
    `GROUP_TOO_LONG`, `LIKE_HOLLOW`, `LIKE_CHORD`, `LIKE_CONCAVE`, `LIKE_ATTACHED`,
    `LIKE_HEIGHT` (module docstring), and ``stats`` (G, 3) each group's mean range (m),
    mean ray angle (rad) and end-to-end size (m).
    """
    # Shapes and index bounds keep the compiled pass inside its arrays: the pass checks them
    # first (`_fits`) and returns no groups and n_segments = -1 when they do not fit.
    try:
        ndims = (ranges_m.ndim, idx.ndim, cos_sin.ndim, sigma_r_m.ndim, theta_rad.ndim,
                 dirs_s.ndim, C_ns.ndim, p_s_n.ndim, gate_p_n.ndim, gate_r_m.ndim, half_m.ndim)
    except AttributeError:
        raise InputError(_CLASSIFY_NEEDS) from None
    if ndims != _CLASSIFY_NDIMS or idx.dtype != np.int64:
        raise InputError(_CLASSIFY_NEEDS)
    out = _classify_groups(ranges_m, idx, cos_sin, sigma_r_m, float(dtheta_rad),
                           float(lambda_rad), int(max_gap_rays), int(merge_gap_rays),
                           float(limit_m), float(smallest_edge_m), float(fraction),
                           int(floor_rays), theta_rad, dirs_s, C_ns, p_s_n, gate_p_n, gate_r_m,
                           half_m, float(chord_min_fraction), int(see_through_max),
                           float(margin_m), float(ground_d_m), float(min_height_m), _BOX_SIGNS,
                           _BOX_EDGES)
    if out[-1] < 0:
        raise InputError(_CLASSIFY_NEEDS)
    return out
