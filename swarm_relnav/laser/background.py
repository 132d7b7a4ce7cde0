"""Static-scene model per turret angle, for a UGV standing still (paper §3, extended).

The paper's scans saw only the UAV and the sky; real ones see the ground,
rocks and rovers. For each turret-angle bin (``n_bins`` over a revolution)
the model learns, per ray, the background range as the nearest of the first
``learn_scans`` scans in that bin, each first passed through a 3-ray median
(no return counted as +inf) so that lone short or random readings do not
enter it. The nearest, not a typical, value keeps the model conservative: a
background too near can only hide a UAV in front of it, never make a false
fix; and a turret that turns while it learns sees each static surface at
several angles within one bin. A return is foreground when it is closer than
the background of its bin and of the two neighbouring bins by more than
``margin(r) = max(margin_m, k σ_r)``. A UAV that sits in the plane while a bin
learns is learnt as background only if no NavState protects it by the bin's
last learning scan; then it stays background until it leaves (see the
re-seeding below).

After learning, the background keeps learning, on time rather than on scan
counts so that a turning turret (which visits a bin now and then) and a
fixed one behave alike:

- a return within the margin of the stored range pulls it by ``alpha``;
- a return in front of the background that stays within the margin of where
  it first appeared for ``absorb_s`` (readings that break the streak for no
  longer than ``absorb_s / 8`` are tolerated: beam noise; a dropout, no return
  at all, for up to ``absorb_s``: a coarse scanner's far surfaces return in
  only some of its scans) becomes background: a parked rover, a chair put
  down, a person standing still stop being foreground;
- a cell that keeps reporting farther (or no return) for ``absorb_s`` is
  re-seeded with the streak's latest return (no return if it had none):
  background that leaves (a door opens, a rover drives off) is forgotten in
  the same time. A return within the margin
  of the stored range ends such a streak at once: a surface that has gone does
  not return at its old range (but for a random reading), one that a coarse
  scanner sees only now and then (a far wall returning in 20-90 % of the
  scans) does, between its dropouts;
- rays flagged ``protect`` (returns near a UAV's broadcast position) are never
  absorbed, not even while learning (they enter the learning buffer as no
  return, and the rays protected in a bin's last learning scan are learnt as
  no return whatever the earlier scans saw: a UAV on the ground before its
  first NavState arrived): a UAV hovering in the plane, or held in it by the
  turret, stays foreground.

The model lives in the scanner frame, per turret-angle bin and ray: it is
valid only while the rover stands still (`swarm_relnav.laser.detect` resets
it when the rover moves; keeping a background in n would need a map of the
scene registered to centimetres by the rover's pose, which a single scan
plane sweeping a moving rover's surroundings does not give).
"""

from __future__ import annotations

import math

import numpy as np

from swarm_relnav.errors import InputError
from swarm_relnav.jit import kernel

__all__ = ["BackgroundModel"]

_GAP_SHARE = 0.125
"""A streak (still object, or gone background) survives readings that break it for up to
this share of ``absorb_s``: a short or random reading, a dropout, a leg swinging past."""


def _median3(r: np.ndarray) -> np.ndarray:
    """Median of each ray and its two neighbours (ends padded with +inf): drops lone readings."""
    left = np.concatenate([[np.inf], r[:-1]])
    right = np.concatenate([r[1:], [np.inf]])
    return np.maximum(np.minimum(left, r), np.minimum(np.maximum(left, r), right))


@kernel
def _classify_and_follow(ranges_m: np.ndarray, bg_m: np.ndarray, left_m: np.ndarray,
                         right_m: np.ndarray, margin_m: float, sigma_margin_m: np.ndarray,
                         alpha: float, t_s: float, absorb_s: float, gap_s: float,
                         protect: np.ndarray, near_m: np.ndarray, near_t_s: np.ndarray,
                         far_t_s: np.ndarray, far_m: np.ndarray) -> np.ndarray:
    """Foreground mask (R,) of a learned bin, and the bin's update (module docstring).

    ``bg_m`` (this bin's background) and the streaks are updated in place:
    ``near_m`` and ``near_t_s[:, 0:2]`` (where, since when and when last each
    ray saw a still object in front; NaN: none), ``far_t_s[:, 0:2]`` (since
    when and when last it read farther) and ``far_m`` (the streak's latest return,
    m; +inf: none yet). A streak survives readings that do
    not continue it for up to ``gap_s``, but a return within the margin of the
    background ends a far streak at once. ``left_m``/``right_m`` are the
    neighbouring bins' backgrounds. NaN ranges count as no return (+inf).
    ``protect`` rays are never absorbed.
    """
    fg = np.empty(ranges_m.size, dtype=np.bool_)
    for i in range(ranges_m.size):
        r = ranges_m[i]
        if math.isnan(r):
            r = math.inf
        margin = max(margin_m, sigma_margin_m[i])
        fg[i] = r < min(bg_m[i], left_m[i], right_m[i]) - margin
        d = r - bg_m[i]                                   # NaN where both are inf
        if abs(d) <= margin:
            bg_m[i] += alpha * d
            far_t_s[i, 0] = math.nan                      # the background is still there
        if d > margin:
            if math.isnan(far_t_s[i, 0]):
                far_t_s[i, 0] = t_s
                far_m[i] = math.inf
            far_t_s[i, 1] = t_s
            if r < math.inf:
                far_m[i] = r
            if t_s - far_t_s[i, 0] >= absorb_s:
                bg_m[i] = far_m[i]                        # what the ray sees there now
                far_t_s[i, 0] = math.nan
        elif t_s - far_t_s[i, 1] > gap_s:
            far_t_s[i, 0] = math.nan
        if d < -margin and not protect[i] and abs(r - near_m[i]) <= margin:
            near_t_s[i, 1] = t_s
            if t_s - near_t_s[i, 0] >= absorb_s:
                bg_m[i] = r
                near_t_s[i, 0] = math.nan
                near_m[i] = math.nan
                fg[i] = False
        elif d < -margin and not protect[i] and not t_s - near_t_s[i, 1] <= gap_s:
            near_m[i] = r                                 # none, or gone: a new streak
            near_t_s[i, 0] = t_s
            near_t_s[i, 1] = t_s
        elif protect[i] or t_s - near_t_s[i, 1] > (absorb_s if r == math.inf else gap_s):
            near_m[i] = math.nan                          # a dropout says nothing of a
            near_t_s[i, 0] = math.nan                     # still object for absorb_s
    return fg


class _Bin:
    __slots__ = ("buffer", "count", "range_m", "near_m", "near_t_s", "far_t_s", "far_m")

    def __init__(self, learn_scans: int, n_rays: int) -> None:
        self.buffer: np.ndarray | None = np.empty((learn_scans, n_rays))
        self.count = 0
        self.range_m: np.ndarray | None = None
        self.near_m = np.full(n_rays, np.nan)
        self.near_t_s = np.full((n_rays, 2), np.nan)
        self.far_t_s = np.full((n_rays, 2), np.nan)
        self.far_m = np.full(n_rays, np.inf)


class BackgroundModel:
    """Background ranges per turret-angle bin and ray.

    Parameters
    ----------
    n_rays : int
    n_bins : int
        Turret-angle bins per revolution (1 for a fixed turret).
    learn_scans : int
        Scans per bin before the bin is used.
    alpha : float
        Slow-update gain (0..1).
    margin_m : float
        Minimum margin (m) by which a return must be in front of the background.
    absorb_s : float
        Time (s) after which a still object in front becomes background, and
        background that has gone is forgotten.
    """

    def __init__(self, n_rays: int, n_bins: int = 72, learn_scans: int = 20,
                 alpha: float = 0.02, margin_m: float = 0.15, absorb_s: float = 2.0) -> None:
        if (n_bins < 1 or learn_scans < 1 or not 0.0 <= alpha <= 1.0 or margin_m < 0.0
                or not absorb_s > 0.0):
            raise InputError("BackgroundModel: need n_bins >= 1, learn_scans >= 1, "
                             "0 <= alpha <= 1, margin_m >= 0, absorb_s > 0")
        self.n_rays = n_rays
        self.n_bins = n_bins
        self.learn_scans = learn_scans
        self.alpha = alpha
        self.margin_m = margin_m
        self.absorb_s = absorb_s
        self._bins: dict[int, _Bin] = {}

    def reset(self) -> None:
        """Forget everything (the UGV moved)."""
        self._bins.clear()

    def bin_of(self, phi_s_rad: float) -> int:
        return int(math.floor(phi_s_rad % math.tau / math.tau * self.n_bins)) % self.n_bins

    def ready(self, phi_s_rad: float) -> bool:
        b = self._bins.get(self.bin_of(phi_s_rad))
        return b is not None and b.range_m is not None

    def foreground(self, ranges_m: np.ndarray, phi_s_rad: float, sigma_margin_m: np.ndarray,
                   t_s: float = 0.0, protect: np.ndarray | None = None) -> np.ndarray | None:
        """Mask (R,) of returns in front of the background, and learn from the scan.

        ``sigma_margin_m`` (R,) is k·σ_r per ray; ``t_s`` the scan time (s);
        ``protect`` (R,) bool, rays never to absorb (default none). Returns
        None while the bin is still learning.
        """
        ranges_m = np.asarray(ranges_m, dtype=float)
        sigma_margin_m = np.asarray(sigma_margin_m, dtype=float)
        protect = (np.zeros(self.n_rays, dtype=bool) if protect is None
                   else np.asarray(protect, dtype=bool))
        if (ranges_m.shape != (self.n_rays,) or sigma_margin_m.shape != (self.n_rays,)
                or protect.shape != (self.n_rays,)):
            raise InputError(f"BackgroundModel.foreground: ranges_m, sigma_margin_m and protect "
                             f"must have shape ({self.n_rays},), got {ranges_m.shape}, "
                             f"{sigma_margin_m.shape} and {protect.shape}")
        key = self.bin_of(phi_s_rad)
        b = self._bins.get(key)
        if b is None:
            b = self._bins[key] = _Bin(self.learn_scans, self.n_rays)
        if b.range_m is None:
            free = np.where(np.isnan(ranges_m) | protect, np.inf, ranges_m)
            b.buffer[b.count] = _median3(free)
            b.count += 1
            if b.count == self.learn_scans:
                # Scans before a UAV's first NavState could not protect it: the rays
                # protected when learning ends are learnt as no return.
                b.range_m = np.where(protect, np.inf, b.buffer.min(axis=0))
                b.buffer = None
            return None
        # A turning turret sweeps each bin: compare with the nearest static surface of
        # the neighbouring learned bins too (a missing neighbour stands in as this bin).
        near_bins = [self._bins.get((key + k) % self.n_bins) for k in (-1, 1)]
        refs = [nb.range_m if nb is not None and nb.range_m is not None else b.range_m
                for nb in near_bins]
        return _classify_and_follow(ranges_m, b.range_m, refs[0], refs[1], self.margin_m,
                                    sigma_margin_m, self.alpha, float(t_s), self.absorb_s,
                                    _GAP_SHARE * self.absorb_s, protect, b.near_m, b.near_t_s,
                                    b.far_t_s, b.far_m)
