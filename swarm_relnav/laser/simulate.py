"""Simulated scans: exact ray casting, optional beam model, sensor range window.

`simulate_scan` casts all rays from one scanner pose against fixed targets
(DESIGN §5.5). `simulate_sweep` samples a moving scanner and moving targets
at the time of each ray: the 25 ms sweep is cut into ``n_groups`` consecutive
groups of rays, poses are evaluated once per group at the group's mean ray
time, and all groups are cast in one vectorised call. With the default six
groups of the 18.8 ms UTM-30LX sweep a pose is at most 1.6 ms off the ray's
true instant: 8 mm at 5 m/s relative speed, well inside the range noise.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence

import numpy as np

from swarm_relnav.errors import InputError

from .beam import BeamModel
from .geometry import ScanGeometry
from .raycast import cast_groups
from .scan import LaserScan
from .targets import Cuboid

__all__ = ["simulate_scan", "simulate_sweep", "sweep_groups", "ScannerPoseAt", "TargetsAt"]

ScannerPoseAt = Callable[[float], tuple[np.ndarray, np.ndarray]]
"""``t_s -> (C_ns (3, 3), p_s_n (3,))``."""
TargetsAt = Callable[[float], Sequence[Cuboid]]
"""``t_s -> targets``; the number of targets must not change within a sweep."""


def _box_arrays(target_lists: list[Sequence[Cuboid]]) -> tuple[np.ndarray, ...]:
    """Centres (G, K, 3), rotations (G, K, 3, 3), half sizes (K, 3), radii (K,) of the targets."""
    k = len(target_lists[0])
    try:
        packed = np.array([[t.packed for t in ts] for ts in target_lists])
    except AttributeError:
        bad = next(t for ts in target_lists for t in ts if not isinstance(t, Cuboid))
        raise InputError(f"targets must be Cuboid objects, got {type(bad).__name__}") from None
    except ValueError:
        raise InputError("simulate_sweep: the number of targets changed within one sweep") from None
    packed = packed.reshape(len(target_lists), k, 16)
    g = len(target_lists)
    # Contiguous copies: the compiled caster is specialised on array layout, and one
    # layout for every call keeps it to one compiled variant (`laser.warmup`).
    return tuple(np.ascontiguousarray(a) for a in (
        packed[..., :3], packed[..., 3:12].reshape(g, k, 3, 3), packed[0, :, 12:15],
        packed[0, :, 15]))


def _finish(true_m: np.ndarray, geom: ScanGeometry, beam: BeamModel | None,
            rng: np.random.Generator | None) -> np.ndarray:
    """Beam model on the true ranges (inf = no object), then the sensor's range window."""
    if beam is not None:
        true_m[true_m > geom.range_max_m] = np.nan
        true_m = beam.sample(true_m, geom.range_max_m, rng or np.random.default_rng())
    true_m[~((true_m >= geom.range_min_m) & (true_m <= geom.range_max_m))] = np.nan
    return true_m


def _check_pose(C_ns: np.ndarray, p_s_n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    C = np.asarray(C_ns, dtype=float)
    p = np.asarray(p_s_n, dtype=float)
    # A sum is finite exactly when every term is (inf - inf gives NaN).
    if C.shape != (3, 3) or not math.isfinite(C.sum()):
        raise InputError("C_ns must be a finite 3x3 rotation matrix")
    if p.shape != (3,) or not math.isfinite(p.sum()):
        raise InputError(f"p_s_n must be 3 finite numbers, got {p_s_n!r}")
    return C, p


def simulate_scan(geom: ScanGeometry, C_ns: np.ndarray, p_s_n: np.ndarray,
                  targets: Sequence[Cuboid] = (), ground_d_m: float | None = None,
                  beam: BeamModel | None = None, rng: np.random.Generator | None = None,
                  t_s: float = 0.0, phi_s_rad: float = 0.0) -> LaserScan:
    """One scan from a fixed scanner pose against fixed targets (DESIGN §5.5).

    Parameters
    ----------
    geom : ScanGeometry
    C_ns : ndarray, shape (3, 3)
        Scanner-to-n rotation.
    p_s_n : ndarray, shape (3,)
        Scanner origin in n (m).
    targets : sequence of Cuboid
        UAVs and clutter boxes.
    ground_d_m : float or None
        Down coordinate (m) of a flat ground plane in n, or no ground.
    beam : BeamModel or None
        Noise model; None gives exact ranges.
    rng : numpy.random.Generator or None
        Randomness for the beam model (a fresh unseeded one when None).
    t_s, phi_s_rad : float
        Time of ray 0 (s) and turret angle (rad) stored in the scan.

    Returns
    -------
    LaserScan
        ``ranges_m`` (n_rays,), NaN where no return or outside the range window.
    """
    C, p = _check_pose(C_ns, p_s_n)
    box_p, box_C, half, radius = _box_arrays([targets])
    true_m = cast_groups(geom.theta1_rad, geom.dtheta_rad, geom.cos_sin, [0, geom.n_rays],
                         C[None], p[None], box_p, box_C, half, radius, ground_d_m)
    return LaserScan(_finish(true_m, geom, beam, rng), geom, t_s, phi_s_rad)


@functools.lru_cache(maxsize=64)
def sweep_groups(geom: ScanGeometry, n_groups: int) -> tuple[list[int], tuple[float, ...]]:
    """Ray bounds (n_groups + 1) of the sub-sweeps and each one's mean ray time after ray 0 (s)."""
    bounds = np.linspace(0, geom.n_rays, n_groups + 1).round().astype(int)
    off = geom.ray_offsets_s
    return bounds.tolist(), tuple(float(off[a:b].mean())
                                  for a, b in zip(bounds[:-1], bounds[1:], strict=True))


def simulate_sweep(geom: ScanGeometry, t0_s: float, scanner_pose_at: ScannerPoseAt,
                   targets_at: TargetsAt, ground_d_m: float | None = None,
                   beam: BeamModel | None = None, rng: np.random.Generator | None = None,
                   phi_s_rad: float = 0.0, n_groups: int = 6) -> LaserScan:
    """One scan of a moving scanner against moving targets, each ray near its own instant.

    Parameters
    ----------
    geom : ScanGeometry
    t0_s : float
        Time of ray 0 (s).
    scanner_pose_at : callable
        ``t_s -> (C_ns, p_s_n)``, e.g. built from `TurretMount.scanner_pose`.
    targets_at : callable
        ``t_s -> [Cuboid, ...]``.
    ground_d_m, beam, rng : as in `simulate_scan`.
    phi_s_rad : float
        Turret angle at ray 0 stored in the scan (rad).
    n_groups : int
        Sub-sweep instants (1 = one pose for the whole sweep).

    Returns
    -------
    LaserScan
    """
    if int(n_groups) != n_groups or not 1 <= n_groups <= geom.n_rays:
        raise InputError(f"n_groups must be an integer in 1..{geom.n_rays}, got {n_groups!r}")
    bounds, offsets = sweep_groups(geom, int(n_groups))
    t_groups = [t0_s + dt for dt in offsets]
    poses = [_check_pose(*scanner_pose_at(t)) for t in t_groups]
    box_p, box_C, half, radius = _box_arrays([targets_at(t) for t in t_groups])
    true_m = cast_groups(geom.theta1_rad, geom.dtheta_rad, geom.cos_sin, bounds,
                         np.array([c for c, _ in poses]), np.array([p for _, p in poses]),
                         box_p, box_C, half, radius, ground_d_m)
    return LaserScan(_finish(true_m, geom, beam, rng), geom, t0_s, phi_s_rad)
