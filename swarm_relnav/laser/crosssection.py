"""The paper's construction of a cuboid's trace in the scan plane (paper §2).

The scan plane cuts the cuboid's faces along straight intersection lines
that form a convex polygon. Seen from the scanner, the nearest intersection
point P1 and its two neighbours P2, P3 on the polygon bound the visible
outline; the angles θ12 (P1 → P2) and θ23 (P2 → P3, across P1) decide which
rays hit, and each hit ray's range is its intersection with the nearest
line. With a five- or six-sided cut (the plane crossing the box obliquely)
the visible sector grows to the extreme vertices and the same line
intersection applies. This is kept as an independent reference for the
vectorised slab ray casting of `swarm_relnav.laser.raycast`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from swarm_relnav.jit import kernel

from .geometry import ScanGeometry
from .targets import CORNER_SIGNS, Cuboid

__all__ = ["CrossSection", "box_cut", "cross_section", "cross_section_ranges", "plane_cut"]

_EDGES = [(i, j) for i in range(8) for j in range(i + 1, 8)
          if bin(i ^ j).count("1") == 1]  # corner indices differing in one sign
_EDGE_I = np.array([i for i, _ in _EDGES])
_EDGE_J = np.array([j for _, j in _EDGES])


@dataclass(frozen=True)
class CrossSection:
    """Polygon of the scan plane through a cuboid, in scan-plane coordinates.

    ``vertices_s`` (V, 2) are (x_s, y_s) in m, counter-clockwise; the ray sector
    ``[theta_lo_rad, theta_hi_rad]`` holds the rays that hit (angles from x_s).
    """

    vertices_s: np.ndarray
    theta_lo_rad: float
    theta_hi_rad: float


@kernel
def _plane_cut_kernel(corners_s: np.ndarray, edge_i: np.ndarray,
                      edge_j: np.ndarray) -> np.ndarray:
    """Cut points of the plane z_s = 0 with the box edges, counter-clockwise, (V, 2).

    An edge crossing the plane contributes its crossing; an edge lying in the
    plane both corners; a corner touching it that corner. Repeated points are
    dropped after sorting by angle about their mean.
    """
    pts = np.empty((4 * edge_i.size, 2))
    n = 0
    for e in range(edge_i.size):
        a, b = corners_s[edge_i[e]], corners_s[edge_j[e]]
        za, zb = a[2], b[2]
        if (za <= 0.0) != (zb <= 0.0):
            w = za / (za - zb)
            pts[n, 0] = a[0] + w * (b[0] - a[0])
            pts[n, 1] = a[1] + w * (b[1] - a[1])
            n += 1
        elif za == 0.0 and zb == 0.0:
            pts[n, 0], pts[n, 1] = a[0], a[1]
            pts[n + 1, 0], pts[n + 1, 1] = b[0], b[1]
            n += 2
        elif za == 0.0:
            pts[n, 0], pts[n, 1] = a[0], a[1]
            n += 1
    if n < 3:
        return pts[:0]
    cx = pts[:n, 0].mean()
    cy = pts[:n, 1].mean()
    order = np.argsort(np.arctan2(pts[:n, 1] - cy, pts[:n, 0] - cx))
    ring = pts[order]
    keep = np.empty(n, dtype=np.bool_)
    for k in range(n):
        nxt = ring[(k + 1) % n]
        keep[k] = math.hypot(nxt[0] - ring[k, 0], nxt[1] - ring[k, 1]) > 1e-12
    return ring[keep]


@kernel
def _box_cut_kernel(C_sb: np.ndarray, half_m: np.ndarray, d_m: float, signs: np.ndarray,
                    edge_i: np.ndarray, edge_j: np.ndarray) -> np.ndarray:
    """`_plane_cut_kernel` of the box ``C_sb``, ``half_m`` centred ``d_m`` along z_s."""
    corners = np.empty((8, 3))
    for c in range(8):
        for a in range(3):
            corners[c, a] = (C_sb[a, 0] * signs[c, 0] * half_m[0]
                             + C_sb[a, 1] * signs[c, 1] * half_m[1]
                             + C_sb[a, 2] * signs[c, 2] * half_m[2])
        corners[c, 2] += d_m
    return _plane_cut_kernel(corners, edge_i, edge_j)


def box_cut(C_sb: np.ndarray, half_m: np.ndarray, d_m: float) -> np.ndarray | None:
    """Polygon (V, 2) where the plane z_s = 0 cuts a box centred at ``(0, 0, d_m)`` in s.

    ``C_sb`` (3, 3) rotates the box's body frame into s, ``half_m`` (3,) its half
    edges (m). None if the plane misses the box.
    """
    pts = _box_cut_kernel(np.asarray(C_sb, dtype=float), np.asarray(half_m, dtype=float),
                          float(d_m), CORNER_SIGNS, _EDGE_I, _EDGE_J)
    return pts if len(pts) >= 3 else None


def plane_cut(corners_s: np.ndarray) -> np.ndarray | None:
    """Polygon (V, 2) where the plane z_s = 0 cuts a box with corners ``corners_s`` (8, 3).

    Vertices are (x_s, y_s) in m, counter-clockwise; None if the plane misses.
    Corner order as `Cuboid.corners_n` (edges join corners differing in one sign).
    """
    pts = _plane_cut_kernel(np.ascontiguousarray(corners_s, dtype=float), _EDGE_I, _EDGE_J)
    return pts if len(pts) >= 3 else None


def cross_section(C_ns: np.ndarray, p_s_n: np.ndarray, box: Cuboid) -> CrossSection | None:
    """Cut of the scan plane z_s = 0 through ``box``; None if the plane misses it."""
    pts = plane_cut((box.corners_n() - p_s_n) @ C_ns)          # rows: C_sn (c - p)
    if pts is None:
        return None
    # Angles of the vertices relative to the direction of P1, the nearest point
    # (no wrap-around inside the sector as long as the scanner is outside).
    p1 = pts[np.argmin(np.linalg.norm(pts, axis=1))]
    ref = np.arctan2(p1[1], p1[0])
    rel = np.angle(np.exp(1j * (np.arctan2(pts[:, 1], pts[:, 0]) - ref)))
    return CrossSection(pts, ref + rel.min(), ref + rel.max())


def cross_section_ranges(geom: ScanGeometry, C_ns: np.ndarray, p_s_n: np.ndarray,
                         box: Cuboid) -> np.ndarray:
    """Range per ray (m) to ``box`` by the paper's construction, NaN if missed.

    No range window is applied. The scanner must be outside the box.
    """
    ranges = np.full(geom.n_rays, np.nan)
    cut = cross_section(np.asarray(C_ns, float), np.asarray(p_s_n, float), box)
    if cut is None:
        return ranges
    mid = 0.5 * (cut.theta_lo_rad + cut.theta_hi_rad)
    half = 0.5 * (cut.theta_hi_rad - cut.theta_lo_rad)
    rel = np.angle(np.exp(1j * (geom.theta_rad - mid)))
    inside = np.abs(rel) <= half
    a = cut.vertices_s
    b = np.roll(a, -1, axis=0)
    e = b - a                                               # (V, 2) the intersection lines
    for r in np.flatnonzero(inside):
        d = geom.dirs_s[r, :2]
        den = d[0] * e[:, 1] - d[1] * e[:, 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (a[:, 0] * e[:, 1] - a[:, 1] * e[:, 0]) / den
            u = (a[:, 0] * d[1] - a[:, 1] * d[0]) / den
        ok = (np.abs(den) > 1e-15) & (u >= -1e-9) & (u <= 1 + 1e-9) & (t > 0.0)
        if np.any(ok):
            ranges[r] = t[ok].min()
    return ranges
