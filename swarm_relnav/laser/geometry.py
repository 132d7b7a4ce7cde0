"""Scan geometry of a single-layer laser scanner (paper §2, Eq. 1; DESIGN §3).

Scanner frame s: the scan plane is the x_s–y_s plane and ray ``r`` points at
angle ``θ_r = θ_1 + r·θ_δ`` from x_s towards y_s, so its unit direction is
``d_s = [cos θ_r, sin θ_r, 0]``. The mirror turns at a constant rate, one
revolution per ``scan_period_s``; ray ``r`` is measured
``r·θ_δ / (2π) · scan_period_s`` after ray 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from swarm_relnav.errors import InputError

__all__ = ["ScanGeometry"]

# UTM-30LX-EW: 1440 steps per revolution, step 540 on the front axis, 0.1–30 m,
# 25 ms per scan (Hokuyo UTM-30LX-EW specification; PP reply ARES/AFRT).
_UTM_STEPS_PER_REV = 1440
_UTM_FRONT_STEP = 540


@dataclass(frozen=True)
class ScanGeometry:
    """Ray layout, range limits and timing of one scan.

    Parameters
    ----------
    theta1_rad : float
        Angle of ray 0 from x_s towards y_s (rad).
    dtheta_rad : float
        Angular step between consecutive rays (rad), > 0.
    n_rays : int
        Number of rays per scan.
    range_min_m, range_max_m : float
        Shortest and longest range the sensor reports (m); outside → no return.
    scan_period_s : float
        Time of one mirror revolution (s); the 40 Hz UTM-30LX: 0.025 s.

    Derived (read-only) arrays: ``theta_rad`` (n_rays,), ray directions
    ``dirs_s`` (n_rays, 3) in s, their ``cos_sin`` (2, n_rays) and
    ``ray_offsets_s`` (n_rays,), each ray's time after ray 0 (s).
    """

    theta1_rad: float
    dtheta_rad: float
    n_rays: int
    range_min_m: float = 0.1
    range_max_m: float = 30.0
    scan_period_s: float = 0.025
    theta_rad: np.ndarray = field(init=False, repr=False, compare=False)
    dirs_s: np.ndarray = field(init=False, repr=False, compare=False)
    cos_sin: np.ndarray = field(init=False, repr=False, compare=False)
    ray_offsets_s: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in ("theta1_rad", "dtheta_rad", "range_min_m", "range_max_m", "scan_period_s"):
            if not np.isfinite(getattr(self, name)):
                raise InputError(f"ScanGeometry.{name} must be finite, got {getattr(self, name)!r}")
        if int(self.n_rays) != self.n_rays or self.n_rays < 1:
            raise InputError(f"ScanGeometry.n_rays must be a positive integer, got {self.n_rays!r}")
        if self.dtheta_rad <= 0.0:
            raise InputError(f"ScanGeometry.dtheta_rad must be > 0, got {self.dtheta_rad!r}")
        if (self.n_rays - 1) * self.dtheta_rad >= 2.0 * np.pi:
            raise InputError("ScanGeometry: n_rays * dtheta_rad must stay below one revolution")
        if not 0.0 <= self.range_min_m < self.range_max_m:
            raise InputError(
                f"ScanGeometry: need 0 <= range_min_m < range_max_m, got "
                f"{self.range_min_m!r}, {self.range_max_m!r}")
        if self.scan_period_s <= 0.0:
            raise InputError(f"ScanGeometry.scan_period_s must be > 0, got {self.scan_period_s!r}")
        theta = self.theta1_rad + np.arange(self.n_rays) * self.dtheta_rad
        dirs = np.stack([np.cos(theta), np.sin(theta), np.zeros_like(theta)], axis=1)
        offsets = (theta - self.theta1_rad) / (2.0 * np.pi) * self.scan_period_s
        cos_sin = np.ascontiguousarray(dirs[:, :2].T)
        for name, arr in (("theta_rad", theta), ("dirs_s", dirs), ("cos_sin", cos_sin),
                          ("ray_offsets_s", offsets)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @classmethod
    def paper(cls) -> ScanGeometry:
        """The paper's layout (Eq. 1): 1080 rays, θ_1 = −45°, θ_δ = 0.25°."""
        return cls(theta1_rad=np.deg2rad(-45.0), dtheta_rad=np.deg2rad(0.25), n_rays=1080)

    @classmethod
    def utm30lx(cls) -> ScanGeometry:
        """The real UTM-30LX: steps 0..1080, step 540 on x_s, 0.25° apart."""
        step = 2.0 * np.pi / _UTM_STEPS_PER_REV
        return cls(theta1_rad=-_UTM_FRONT_STEP * step, dtheta_rad=step, n_rays=1081)

    def layout_change(self, before: ScanGeometry) -> str:
        """What changed in the ray layout since ``before``, '' if nothing.

        The layout is the ray count, the first ray's angle, the step and the range window;
        the timing (``scan_period_s``) is not part of it: drivers that time each revolution
        (rplidar_ros, ``scan_time`` measured per scan) vary it from scan to scan. Angles
        agree within 1e-9 rad, ranges within 1e-9 m.
        """
        changes = []
        if self.n_rays != before.n_rays:
            changes.append(f"{self.n_rays} rays, was {before.n_rays}")
        for name, now, was in (("first ray", self.theta1_rad, before.theta1_rad),
                               ("ray step", self.dtheta_rad, before.dtheta_rad)):
            if not math.isclose(now, was, rel_tol=0.0, abs_tol=1e-9):
                changes.append(f"{name} {math.degrees(now):.4f} deg, was "
                               f"{math.degrees(was):.4f}")
        if not (math.isclose(self.range_min_m, before.range_min_m, rel_tol=0.0, abs_tol=1e-9)
                and math.isclose(self.range_max_m, before.range_max_m, rel_tol=0.0,
                                 abs_tol=1e-9)):
            changes.append(f"range window {self.range_min_m:g}-{self.range_max_m:g} m, was "
                           f"{before.range_min_m:g}-{before.range_max_m:g}")
        return "; ".join(changes)

    def ray_times_s(self, t0_s: float) -> np.ndarray:
        """Time of each ray (s), shape (n_rays,), for a sweep whose ray 0 is at ``t0_s``."""
        return t0_s + self.ray_offsets_s

    def points_s(self, ranges_m: np.ndarray) -> np.ndarray:
        """Hit points in s (m), shape (n_rays, 3); NaN where ``ranges_m`` is NaN."""
        return self.dirs_s * np.asarray(ranges_m, dtype=float)[:, None]
