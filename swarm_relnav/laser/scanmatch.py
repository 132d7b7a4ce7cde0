"""The scanner's own planar motion from its scans (scan-to-keyframe matching).

A recording of a scanner on a moving robot often carries no pose (no odometry,
no tf). For a level scan plane that moves within itself (a horizontal scanner on
a robot driving on a floor), consecutive scans of the static scene give the
motion: each scan is registered to a keyframe scan by point-to-line ICP (Censi,
"An ICP variant using a point-to-line metric", ICRA 2008), minimising over the
planar pose ``(x, y, ψ)`` of the scan in the keyframe's frame

    Σ_i w_i (n_j · (R(ψ) p_i + t − q_j))²

where ``q_j`` is the keyframe point nearest the transformed ``p_i`` and ``n_j``
the unit normal of the keyframe's surface there (the line fitted to its
neighbours along the scan). Each iteration solves the 3×3 normal equations of
the linearised residual (Gauss–Newton); ``w_i`` are Huber weights, and pairs
farther apart than a gate that shrinks over the iterations are left out, so
moving objects (people, a UAV) and newly seen surfaces do not pull the pose.
Returns nearer than ``near_m`` are left out too: on a robot they are mostly its
own body, which moves with the scanner. A direction of the pose that the scene
does not constrain (along a straight wall or a bare corridor: an eigenvalue of
the normal equations below ``min_constraint``, in units that make a turn
comparable to a shift) is not updated but keeps its guess, as in the solution
remapping of Zhang, Kaess and Singh ("On degeneracy of optimization-based state
estimation problems", ICRA 2016), and no velocity is carried into the next guess
after such a match, so that direction cannot run away: a still scanner in front
of one wall stays still, and a scanner driving along a bare corridor is seen to
move only across it (as is its background, which looks the same along it).

The pose of a scan in the frame of the first one (``o``: the origin of the
recording) is the keyframe's pose composed with the match. A new keyframe is
taken when the scanner has moved ``key_m`` or turned ``key_rad`` from the last,
so the error grows with the distance driven, not with the number of scans.
Standing still is a state with hysteresis, so that the detector's static-scene
model (`swarm_relnav.laser.background`), which a step of a few millimetres
resets, applies to a still scanner as if its pose were known: a still scanner
is reported at its keyframe's pose, exactly, until a match leaves the band
``start_m``/``start_rad`` about it (people walking past pull a match by a few
millimetres); a moving one stops after ``stop_scans`` steps in a row slower than
``still_m_s``/``still_rad_s`` and is then held where it stopped. A match with too
few pairs (``min_pairs_share`` of the returns), or that does not settle, is
``lost``: a still scanner stays where it was, a moving one carries its last
motion on and restarts the keyframe at that scan (or, if the scan has too few
returns to be one, keeps the old keyframe).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from swarm_relnav.errors import InputError

__all__ = ["PlanarPose", "ScanMatcher"]

_MIN_KEY_POINTS = 10           # least returns (with a normal) of a keyframe, and pairs of a match
_SETTLE_M, _SETTLE_RAD = 1e-3, 5e-4   # an ICP increment below both has settled (1 mm, 0.03°)


@dataclass(frozen=True)
class PlanarPose:
    """The scanner's pose in the frame o of the first scan, and how the match went.

    ``x_m``, ``y_m`` (m) and ``yaw_rad`` (rad, from x_o towards y_o); ``state`` is
    ``"still"`` (the pose held while standing still), ``"moving"``, or ``"lost"`` (no
    usable match: held if still, the last motion carried on if moving);
    ``pairs`` the matched point pairs, ``rms_m`` their point-to-line RMS (m);
    ``unpinned``: the match left a direction the scene does not fix at its guess.
    """

    x_m: float
    y_m: float
    yaw_rad: float
    state: str
    pairs: int
    rms_m: float
    unpinned: bool = False


def _compose(a: tuple[float, float, float], b: tuple[float, float, float]
             ) -> tuple[float, float, float]:
    """Pose ``b`` (given in the frame of ``a``) in the frame ``a`` is given in."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return (a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1],
            math.remainder(a[2] + b[2], math.tau))


def _points(ranges_m: np.ndarray, cos_sin: np.ndarray, range_min_m: float,
            range_max_m: float) -> np.ndarray:
    """Returns (P, 2) in the scanner's plane, in ray order (no return and max-range left out)."""
    r = np.asarray(ranges_m, dtype=float)
    ok = np.isfinite(r) & (r > range_min_m) & (r < range_max_m)
    return (r[ok, None] * cos_sin[ok]).reshape(-1, 2)


def _normals(q: np.ndarray, radius_m: float, half_window: int = 6
             ) -> tuple[np.ndarray, np.ndarray]:
    """Unit normals (Q, 2) of the keyframe's points, and which points have one.

    Each point's normal is that of the line fitted (principal axes) to it and its
    neighbours along the scan, up to ``half_window`` rays either side, that lie within
    ``radius_m`` of it: two immediate neighbours alone, a centimetre apart at short range,
    would give a normal as noisy as the range. A point has a normal when at least 4 points
    (itself included) fit and they are line-like (the smaller spread at most a third of
    the larger, in σ), so normals are neither taken across a jump between surfaces nor at
    a corner.
    """
    n_pts = len(q)
    normals = np.zeros_like(q)
    if n_pts < 4:
        return normals, np.zeros(n_pts, dtype=bool)
    offsets = np.arange(-half_window, half_window + 1)
    idx = np.clip(np.arange(n_pts)[:, None] + offsets, 0, n_pts - 1)        # (Q, W)
    d = q[idx] - q[:, None, :]                                               # (Q, W, 2)
    near = (np.einsum("ijk,ijk->ij", d, d) <= radius_m * radius_m)
    near &= (np.arange(n_pts)[:, None] + offsets >= 0) & (
        np.arange(n_pts)[:, None] + offsets < n_pts)
    count = near.sum(axis=1)
    w = near / np.maximum(count, 1)[:, None]
    mean = np.einsum("ij,ijk->ik", w, d)
    dc = d - mean[:, None, :]
    cxx = np.einsum("ij,ij->i", w, dc[..., 0] ** 2)
    cyy = np.einsum("ij,ij->i", w, dc[..., 1] ** 2)
    cxy = np.einsum("ij,ij->i", w, dc[..., 0] * dc[..., 1])
    half_tr, det = 0.5 * (cxx + cyy), cxx * cyy - cxy * cxy
    disc = np.sqrt(np.maximum(half_tr * half_tr - det, 0.0))
    small, large = half_tr - disc, half_tr + disc
    along = 0.5 * np.arctan2(2.0 * cxy, cxx - cyy)                 # the line's direction
    normals[:] = np.column_stack((-np.sin(along), np.cos(along)))
    ok = (count >= 4) & (large > 0.0) & (small <= large / 9.0)
    return normals, ok


class ScanMatcher:
    """Planar scanner poses from consecutive scans (module docstring); `update` per scan.

    Parameters
    ----------
    theta_rad : (R,) each ray's angle in the scan plane (rad, from x_s towards y_s).
    range_min_m, range_max_m : the sensor's usable range (m); returns outside are left out.
    key_m, key_rad : motion from the keyframe (m, rad) after which a scan becomes the new one.
    start_m, start_rad : a still scanner starts moving when a match leaves this band about
        its keyframe (m, rad); within it, it is reported at the keyframe's pose.
    still_m_s, still_rad_s, stop_scans : a moving scanner stops after ``stop_scans`` steps in
        a row (scan to scan) slower than this (m/s, rad/s); its pose is then held.
    near_m : returns nearer than this (m) are left out of the match: the robot's own body,
        which moves with the scanner and would pull every match towards no motion.
    gate_m : initial pair gate (m); it halves over the iterations down to ``gate_min_m``.
    huber_m : Huber threshold of the point-to-line residual (m).
    min_pairs_share : least share of a scan's returns that must pair for a usable match.
    max_iterations : Gauss–Newton iterations per match.
    min_constraint : least eigenvalue of the normalised normal equations (per pair, the turn
        as an arc at the RMS range) of a direction the match may move; weaker directions keep
        their guess (module docstring).
    """

    def __init__(self, theta_rad: np.ndarray, range_min_m: float, range_max_m: float,
                 key_m: float = 0.25, key_rad: float = math.radians(5.0),
                 start_m: float = 0.03, start_rad: float = math.radians(1.0),
                 still_m_s: float = 0.04, still_rad_s: float = math.radians(1.5),
                 stop_scans: int = 5, near_m: float = 0.5,
                 gate_m: float = 0.5, gate_min_m: float = 0.1, huber_m: float = 0.03,
                 min_pairs_share: float = 0.3, max_iterations: int = 30,
                 min_constraint: float = 0.05) -> None:
        theta = np.asarray(theta_rad, dtype=float)
        if theta.ndim != 1 or not np.all(np.isfinite(theta)):
            raise InputError(f"ScanMatcher: theta_rad must be (R,) finite angles, "
                             f"got shape {theta.shape}")
        if not (0.0 < start_m < key_m and 0.0 < start_rad < key_rad and still_m_s > 0.0
                and still_rad_s > 0.0 and stop_scans >= 1 and near_m >= 0.0 and 0.0 < gate_min_m
                <= gate_m and huber_m > 0.0 and 0.0 < min_pairs_share <= 1.0
                and max_iterations >= 1 and 0.0 < min_constraint < 1.0):
            raise InputError("ScanMatcher: need 0 < start < key (m and rad), still_m_s and "
                             "still_rad_s > 0, stop_scans >= 1, near_m >= 0, "
                             "0 < gate_min_m <= gate_m, huber_m > 0, "
                             "0 < min_pairs_share <= 1, max_iterations >= 1, "
                             "0 < min_constraint < 1")
        self.cos_sin = np.column_stack((np.cos(theta), np.sin(theta)))
        self.range_min_m, self.range_max_m = float(range_min_m), float(range_max_m)
        self.key_m, self.key_rad = key_m, key_rad
        self.start_m, self.start_rad = start_m, start_rad
        self.still_m_s, self.still_rad_s = still_m_s, still_rad_s
        self.stop_scans, self.near_m = stop_scans, near_m
        self.gate_m, self.gate_min_m, self.huber_m = gate_m, gate_min_m, huber_m
        self.min_pairs_share = min_pairs_share
        self.max_iterations = max_iterations
        self.min_constraint = min_constraint
        self._t_s: float | None = None             # time of the latest scan
        self._key_pose = (0.0, 0.0, 0.0)          # keyframe in o
        self._key: tuple[np.ndarray, np.ndarray, cKDTree] | None = None   # points, normals
        self._rel = (0.0, 0.0, 0.0)                # latest scan in the keyframe
        self._step = (0.0, 0.0, 0.0)               # latest motion, scan to scan
        self._moving = False
        self._steps_still = 0                      # steps within the still band in a row

    def update(self, ranges_m: np.ndarray, t_s: float) -> PlanarPose:
        """The pose in o of the scan ``ranges_m`` (R,), NaN = no return, taken at ``t_s`` (s)."""
        p = _points(ranges_m, self.cos_sin, max(self.range_min_m, self.near_m),
                    self.range_max_m)
        dt_s = max(t_s - self._t_s, 1e-3) if self._t_s is not None else math.inf
        self._t_s = t_s
        if dt_s == math.inf:                              # the first scan: the origin of o
            self._set_key(p, self._key_pose)
            return PlanarPose(*self._key_pose, "still", len(p), 0.0)
        guess = _compose(self._rel, self._step) if self._moving else self._rel
        rel, pairs, rms, unpinned = (self._match(p, guess) if self._key is not None
                                     else (None, 0, math.nan, False))
        if rel is None:
            if not self._moving:                          # a still scanner stays where it was
                if self._key is None:
                    self._set_key(p, self._key_pose)
                return PlanarPose(*self._key_pose, "lost", pairs, rms)
            pose = _compose(self._key_pose, guess)        # a moving one carries its motion on
            if not self._set_key(p, pose):                # from this scan, if it can hold one
                self._rel = guess                         # else from the old keyframe
            return PlanarPose(*pose, "lost", pairs, rms)
        step = _compose(_inverse(self._rel), rel)
        self._rel = rel
        # Along a direction the scene does not pin the match keeps its guess: no velocity is
        # carried into the next guess then, so such a direction cannot run away.
        self._step = (0.0, 0.0, 0.0) if unpinned else step
        if not self._moving:
            if _within(rel, self.start_m, self.start_rad):
                return PlanarPose(*self._key_pose, "still", pairs, rms, unpinned)
            self._moving, self._steps_still = True, 0
        pose = _compose(self._key_pose, rel)
        slow = _within(step, self.still_m_s * dt_s, self.still_rad_s * dt_s)
        self._steps_still = self._steps_still + 1 if slow else 0
        if self._steps_still >= self.stop_scans:          # stopped: hold this pose from now on
            self._set_key(p, pose)
            self._moving, self._step = False, (0.0, 0.0, 0.0)
            return PlanarPose(*pose, "still", pairs, rms, unpinned)
        if not _within(rel, self.key_m, self.key_rad):
            self._set_key(p, pose)
        return PlanarPose(*pose, "moving", pairs, rms, unpinned)

    def _set_key(self, p: np.ndarray, pose: tuple[float, float, float]) -> bool:
        """Make the scan ``p`` the keyframe at ``pose``, if it has the points to be one."""
        normals, ok = _normals(p, 2.5 * self.gate_min_m)
        if ok.sum() < _MIN_KEY_POINTS:
            return False
        q = p[ok]
        self._key = (q, normals[ok], cKDTree(q))
        self._key_pose = pose
        self._rel = (0.0, 0.0, 0.0)
        return True

    def _match(self, p: np.ndarray, guess: tuple[float, float, float]
               ) -> tuple[tuple[float, float, float] | None, int, float, bool]:
        """Point-to-line ICP of ``p`` to the keyframe from ``guess`` (module docstring): the
        pose in the keyframe (None if there is no usable match), the pairs, their RMS (m),
        and whether a direction was left at its guess."""
        q, nq, tree = self._key
        need = max(_MIN_KEY_POINTS, int(self.min_pairs_share * len(p)))
        x, y, yaw = guess
        gate = self.gate_m
        pairs, rms = 0, math.nan
        keep: np.ndarray | None = None
        for _ in range(self.max_iterations):
            c, s = math.cos(yaw), math.sin(yaw)
            pt = p @ np.array([[c, s], [-s, c]]) + (x, y)
            dist, j = tree.query(pt, distance_upper_bound=gate)
            use = np.isfinite(dist)
            pairs = int(use.sum())
            if pairs < need:
                return None, pairs, rms, False
            pt, n = pt[use], nq[j[use]]
            e = np.einsum("ij,ij->i", n, pt - q[j[use]])
            w = np.minimum(1.0, self.huber_m / np.maximum(np.abs(e), 1e-12))
            # d e / d(dx, dy, dψ) at the transformed point (rotation about o of the keyframe)
            jac = np.column_stack((n[:, 0], n[:, 1], n[:, 1] * pt[:, 0] - n[:, 0] * pt[:, 1]))
            # The normal equations in units that make the three directions comparable (the
            # turn as the arc at the points' RMS range), per unit weight; a direction with
            # an eigenvalue below ``min_constraint`` is one the scene does not fix (along a
            # straight wall): the increment leaves it alone, so it keeps its guess.
            arm_m = max(float(np.sqrt(np.mean(np.einsum("ij,ij->i", pt, pt)))), 1e-6)
            jac[:, 2] /= arm_m
            h = jac.T @ (w[:, None] * jac) / w.sum()
            g = jac.T @ (w * e) / w.sum()
            lam, vec = np.linalg.eigh(h)
            if keep is None:           # which directions the scene pins: decided once per
                keep = lam >= self.min_constraint     # match, so that it cannot flip-flop
                if not keep.any():
                    return None, pairs, rms, False
            dx, dy, dpsi = vec[:, keep] @ (-(vec[:, keep].T @ g) / lam[keep])
            dpsi /= arm_m
            # apply the increment on the left: points move by (dx, dy) and turn by dψ
            cd, sd = math.cos(dpsi), math.sin(dpsi)
            x, y = cd * x - sd * y + dx, sd * x + cd * y + dy
            yaw = math.remainder(yaw + dpsi, math.tau)
            rms = float(np.sqrt(np.mean(e * e)))
            if math.hypot(dx, dy) < _SETTLE_M and abs(dpsi) < _SETTLE_RAD:
                if gate <= self.gate_min_m:
                    return (x, y, yaw), pairs, rms, not keep.all()
                gate = max(self.gate_min_m, 0.5 * gate)
        return None, pairs, rms, False


def _within(a: tuple[float, float, float], m: float, rad: float) -> bool:
    return math.hypot(a[0], a[1]) <= m and abs(a[2]) <= rad


def _inverse(a: tuple[float, float, float]) -> tuple[float, float, float]:
    c, s = math.cos(a[2]), math.sin(a[2])
    return (-c * a[0] - s * a[1], s * a[0] - c * a[1], -a[2])
