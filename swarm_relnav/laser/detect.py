"""UAV detection pipeline for one UGV's laser scans (paper §3, and beyond it).

`LaserDetector.process` takes one scan with the UGV pose at that scan and
the UAVs' broadcast NavStates, and returns the relative fixes it confirms:

1. validity: a scan of the wrong length is an error; rays at the maximum
   range count as no return; a scan without returns only ages the tracks;
2. background: while the UGV stands still, returns that belong to the
   learned static scene of the current turret-angle bin are dropped (no
   detection while a bin is still learning); an object still for
   ``absorb_s`` joins it, background gone for ``absorb_s`` leaves it, and
   returns near a UAV's broadcast position are never absorbed
   (`swarm_relnav.laser.background`); when the UGV moves the model resets
   and the detector relies on 3.–6. alone;
3. ground: returns within ``ground_tol_m`` of the known ground plane;
4. known swarm members (other rovers, given as cuboids): returns inside them;
5. segmentation (lone returns dropped, then segmented again so that a
   short reading inside a UAV does not split it) and the size tests
   (`swarm_relnav.laser.segment`);
6. UAV likeness (`swarm_relnav.laser.segment.classify_groups`): the solid
   test and, unless a UAV's state puts the candidate there, the chord test
   against the UAV's cut by the scan plane (bounded below by its least width,
   above by its span), the convex test and the contact tests: free-standing
   and height (no hit lower than ``min_height_m`` above the known ground);
7. M-of-N confirmation (`swarm_relnav.laser.confirm`);
8. association with the UAVs (`swarm_relnav.laser.associate`): a fix only
   for a detection a UAV explains (``unknown`` when two UAVs do); without
   one, the candidate is reported, not fixed, unless ``publish_unassociated``;
9. centre estimate, ``model`` when the associated UAV's attitude is known,
   else ``centroid`` (`swarm_relnav.laser.centre`);
10. frame chain and covariance (`swarm_relnav.fix`) into a `RelativeFix`.

Every group the segmenter finds is recorded in ``last_candidates`` with the
test that rejected it, or ``fix``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from swarm_relnav.errors import InputError
from swarm_relnav.fix import ObserverPose, propagate_fix
from swarm_relnav.jit import kernel
from swarm_relnav.rotation import quat_to_dcm
from swarm_relnav.wire import NavState, RelativeFix

from .associate import AMBIGUOUS, UNKNOWN, associate
from .background import BackgroundModel
from .centre import centroid_centre, model_centre, support_half_m
from .confirm import Confirmer
from .geometry import ScanGeometry
from .mount import TurretMount
from .scan import LaserScan
from .scenemap import SceneMap
from .segment import (
    GROUP_TOO_FEW_RAYS,
    GROUP_TOO_LONG,
    LIKE_ATTACHED,
    LIKE_CHORD,
    LIKE_CONCAVE,
    LIKE_HEIGHT,
    LIKE_HOLLOW,
    LIKE_OK,
    classify_groups,
)
from .targets import UAV_SIZE_M, Cuboid

__all__ = ["VERDICTS", "Candidate", "DetectorConfig", "DetectorStats", "LaserDetector"]

VERDICTS = ("rays", "extent", "hollow", "chord", "concave", "attached", "height",
            "unconfirmed", "unassociated", "sparse", "unsteady", "young", "static", "fix")
"""What became of a candidate: the test that rejected it (in pipeline order) or ``fix``."""

_QUAT_TOL = 1e-6
_AXES = np.arange(3)
_NO_MEMBERS = (np.empty((0, 3)), np.empty((0, 3, 3)), np.empty((0, 3)))
_NO_GATES = (np.empty((0, 3)), np.empty(0))
_NO_POINTS = np.empty((0, 3))
#: Shape verdicts that mark a track as unlike a UAV for ``shape_memory_s``. Not ``rays``:
#: a UAV entering or leaving the plane shows too few rays; not ``attached`` or ``height``,
#: which say where a group is, not what it looks like.
_UNLIKE = frozenset((GROUP_TOO_LONG, LIKE_HOLLOW, LIKE_CHORD, LIKE_CONCAVE))
#: Of those, the one that marks a track that had passed as unlike for ``relapse_memory_s``:
#: the chord test bounds the cut by the UAV's own least width and span, far beyond the range
#: noise, so a UAV's cut fails it only while partial, entering or leaving the plane; the
#: concave and solid tests can fail on a UAV's cut by a few noisy or random readings.
_RELAPSE = frozenset((LIKE_CHORD,))
#: Groups seen only in part: they keep a track that failed a shape test alive
#: (`Confirmer.update`'s ``keep_p_n``) without stamping it.
_PARTIAL = frozenset((GROUP_TOO_FEW_RAYS, LIKE_ATTACHED, LIKE_HEIGHT))
_VERDICT_OF = {GROUP_TOO_FEW_RAYS: "rays", GROUP_TOO_LONG: "extent", LIKE_HOLLOW: "hollow",
               LIKE_CHORD: "chord", LIKE_CONCAVE: "concave", LIKE_ATTACHED: "attached",
               LIKE_HEIGHT: "height"}


@dataclass(frozen=True)
class DetectorConfig:
    """Detector parameters (SI units; angles in rad).

    uav_size_m : UAV cuboid edges (m).
    sigma_near_m, sigma_far_m, sigma_switch_m : range σ model (UTM-30LX spec).
    max_range_tol_m : returns within this of range_max are max-range readings.
    lambda_rad, max_gap_rays : Borges & Aldon breakpoint λ and tolerated gaps.
    merge_gap_rays : largest gap across which two pieces of one UAV are joined.
    min_rays_fraction, min_rays_floor : the range-dependent minimum ray count.
    extent_margin_m : slack on the cuboid diagonal for a segment's extent.
    confirm_m, confirm_n, confirm_radius_m : M-of-N confirmation.
    shape_memory_s : with ``publish_unassociated``, a confirmed track that no UAV's state
        explains and that failed a shape test (extent, hollow, chord, concave) less than
        this long ago (s) is ``unsteady``, not a fix: the cut of a UAV crossing the plane
        looks like one in nearly every scan, a walking leg pair only now and then. A
        candidate associated with a UAV, or ambiguous between two, is never held to it (a
        UAV's cut can fail a test as it enters or leaves the plane); one that loses its
        gate's assignment to another candidate is. 0 turns the test off (with
        ``relapse_memory_s`` 0 too, shape failures then do not reach the confirmation).
    relapse_memory_s : the same, for this long (s), after a chord failure of a track that
        had passed the shape tests before (a relapse, `Track.relapse_t_s`). A UAV's cut
        fails the chord test only before its first pass (entering the plane) and after its
        last (leaving it); a walking leg pair passes and fails by turns, and far off passes
        for a few seconds in a row (docs/laser.md). 0 turns the test off.
    centre : "model" or "centroid".
    centroid_spread_m, model_spread_m : in-plane centre-estimate σ of each method (for
        ``model``, added to the fit's own covariance: the airframe's difference from the cuboid).
    gate_chi2, ambiguity_chi2 : association gate and ambiguity margin on d².
    state_min_std_m : floor on each UAV's broadcast position σ in the association (a
        UAV's own covariance may be optimistic; an unmatched fix goes out as "unknown").
    ground_d_m, ground_tol_m : ground plane (D in n) and its rejection band.
    member_margin_m : inflation of known members' boxes.
    background, background_bins, learn_scans, background_alpha, background_margin_m,
    background_sigma_k : the static-scene model (module `background`).
    absorb_s : time (s) after which a still object joins the background and gone
        background leaves it.
    chord_min_fraction : share of the UAV's least cut width a chord must reach (its span
        bounds it from above).
    see_through_max_rays : longest run of adjacent rays inside a candidate that may
        return from behind it (random readings); a longer run makes it hollow.
    min_height_m : least height (m) above the known ground of a UAV's hits.
    publish_unassociated : fix (as ``unknown``) detections no UAV explains.
    unassociated_min_rays : with ``publish_unassociated``, a confirmed candidate no UAV
        explains with fewer returns than this is ``sparse``, not a fix: of two hits the
        likeness tests judge only their distance (no hit between the ends for the concave
        and solid tests). A UAV's whole cut gives at least 3 rays within 12 m at 1° steps
        and within 30 m at 0.25°; a coarse scanner's flickering wall or a leg pair, 2.
    moving_min_age_s : with ``publish_unassociated``, on a moving UGV (the background model
        is then reset), a confirmed track no UAV explains is ``young``, not a fix, until it
        is this old (s): every surface that comes into view is new, and the scene map below
        needs to see it for a while to call it static. 0 turns the test off.
    scene_voxel_m, scene_parallax_m, scene_parallax_s, scene_min_hits, scene_gap_s,
    scene_forget_s, static_min_share :
        with ``publish_unassociated``, the static scene in n (module `scenemap`, learnt from
        every scan; a voxel is static after ``absorb_s`` of hits with no gap over
        ``scene_gap_s``, or after ``scene_parallax_s`` and ``scene_min_hits`` hits once its
        return has moved ``scene_parallax_m`` in the scanner's frame); on a moving
        UGV a confirmed track no UAV explains is ``static``, not a fix, when at least
        ``static_min_share`` of its returns lie in it.
    moved_m, moved_rad : drift from the background's pose that resets it.
    still_step_m, still_step_rad : largest step between scans of a UGV standing still.
    """

    uav_size_m: tuple[float, float, float] = UAV_SIZE_M
    sigma_near_m: float = 0.03
    sigma_far_m: float = 0.05
    sigma_switch_m: float = 10.0
    max_range_tol_m: float = 1e-3
    lambda_rad: float = math.radians(10.0)
    max_gap_rays: int = 1
    merge_gap_rays: int = 4
    min_rays_fraction: float = 0.5
    min_rays_floor: int = 2
    extent_margin_m: float = 0.15
    confirm_m: int = 2
    confirm_n: int = 3
    confirm_radius_m: float = 1.0
    shape_memory_s: float = 1.0
    relapse_memory_s: float = 10.0
    centre: str = "model"
    centroid_spread_m: float = 0.15
    model_spread_m: float = 0.03
    gate_chi2: float = 11.34
    ambiguity_chi2: float = 4.0
    state_min_std_m: float = 0.5
    ground_d_m: float | None = None
    ground_tol_m: float = 0.2
    member_margin_m: float = 0.2
    background: bool = True
    background_bins: int = 72
    learn_scans: int = 20
    background_alpha: float = 0.02
    background_margin_m: float = 0.15
    background_sigma_k: float = 4.0
    moved_m: float = 0.05
    moved_rad: float = math.radians(0.5)
    still_step_m: float = 0.005
    still_step_rad: float = math.radians(0.1)
    absorb_s: float = 2.0
    chord_min_fraction: float = 0.7
    see_through_max_rays: int = 3
    min_height_m: float = 0.5
    publish_unassociated: bool = False
    unassociated_min_rays: int = 3
    moving_min_age_s: float = 1.0
    scene_voxel_m: float = 0.1
    scene_parallax_m: float = 0.3
    scene_parallax_s: float = 0.25
    scene_min_hits: int = 3
    scene_gap_s: float = 0.5
    scene_forget_s: float = 30.0
    static_min_share: float = 0.3

    def __post_init__(self) -> None:
        if self.centre not in ("model", "centroid"):
            raise InputError(f"DetectorConfig.centre must be 'model' or 'centroid', "
                             f"got {self.centre!r}")
        for name in ("sigma_near_m", "sigma_far_m", "lambda_rad", "confirm_radius_m",
                     "gate_chi2", "min_rays_fraction", "absorb_s"):
            if not getattr(self, name) > 0.0:
                raise InputError(f"DetectorConfig.{name} must be > 0")
        if not (self.ambiguity_chi2 >= 0.0 and self.state_min_std_m >= 0.0
                and self.chord_min_fraction >= 0.0 and self.min_height_m >= 0.0
                and self.shape_memory_s >= 0.0 and self.relapse_memory_s >= 0.0
                and self.moving_min_age_s >= 0.0 and self.scene_parallax_s >= 0.0):
            raise InputError("DetectorConfig.ambiguity_chi2, state_min_std_m, "
                             "chord_min_fraction, min_height_m, shape_memory_s, "
                             "relapse_memory_s, moving_min_age_s and scene_parallax_s "
                             "must be >= 0")
        if not (self.scene_voxel_m > 0.0 and self.scene_parallax_m > 0.0
                and self.scene_gap_s > 0.0 and self.scene_forget_s > 0.0
                and self.scene_min_hits >= 1 and 0.0 < self.static_min_share <= 1.0):
            raise InputError("DetectorConfig.scene_voxel_m, scene_parallax_m, scene_gap_s "
                             "and scene_forget_s must be > 0, scene_min_hits >= 1, "
                             "static_min_share in (0, 1]")
        if self.unassociated_min_rays < 1:
            raise InputError("DetectorConfig.unassociated_min_rays must be >= 1")
        if len(self.uav_size_m) != 3 or min(self.uav_size_m) <= 0.0:
            raise InputError("DetectorConfig.uav_size_m must be 3 positive lengths")


@dataclass
class DetectorStats:
    """Counters of one detector (all since construction)."""

    scans: int = 0
    bad_scans: int = 0
    empty_scans: int = 0
    learning_scans: int = 0
    segments: int = 0
    candidates: int = 0
    fixes: int = 0
    unknown_fixes: int = 0
    rejected_states: int = 0
    by_method: dict[str, int] = field(default_factory=dict)
    by_verdict: dict[str, int] = field(default_factory=dict)


@dataclass(frozen=True)
class Candidate:
    """One group of returns the segmenter found in a scan, and what became of it.

    t_s : time of its middle ray (s).
    range_m, bearing_rad : mean range and mean ray angle in the scan plane (s frame).
    size_m : distance between its end points (m).
    n_rays : its returns.
    verdict : one of `VERDICTS`.
    """

    t_s: float
    range_m: float
    bearing_rad: float
    size_m: float
    n_rays: int
    verdict: str


@kernel
def _pose_change(p0_n: np.ndarray, C0: np.ndarray, p_n: np.ndarray,
                 C: np.ndarray) -> tuple[float, float]:
    """Distance (m) and small rotation angle (rad, ‖C − C0‖_F / √2) between two poses."""
    dist2 = 0.0
    for i in range(3):
        dist2 += (p_n[i] - p0_n[i]) ** 2
    rot2 = 0.0
    for i in range(3):
        for j in range(3):
            rot2 += (C[i, j] - C0[i, j]) ** 2
    return math.sqrt(dist2), math.sqrt(0.5 * rot2)


def _moved(ref: tuple[np.ndarray, np.ndarray], pose: ObserverPose) -> tuple[float, float]:
    """Distance (m) and small rotation angle (rad) from ``ref`` to ``pose``."""
    return _pose_change(ref[0], ref[1], pose.p_b_n, pose.C_nb)


@kernel
def _object_returns(ranges_m: np.ndarray, foreground: np.ndarray, range_lim_m: float,
                    dirs_s: np.ndarray, C_ns: np.ndarray, p_s_n: np.ndarray,
                    ground_d_m: float, ground_tol_m: float, member_p_n: np.ndarray,
                    member_C_nb: np.ndarray, member_half_m: np.ndarray) -> tuple[np.ndarray, int]:
    """Rays whose return may be a UAV, and the count of foreground returns before 3.–4.

    A return (range below ``range_lim_m``, NaN is none) in the ``foreground``
    is placed in n, ``p_s_n + C_ns (r d_s)``, and dropped if it lies within
    ``ground_tol_m`` of the ground (``ground_d_m``; NaN: no ground) or inside
    a known member's box (centre, rotation, half sizes already inflated).
    """
    idx = np.empty(ranges_m.size, dtype=np.int64)
    n_fg = 0
    n = 0
    for i in range(ranges_m.size):
        r = ranges_m[i]
        if not (r < range_lim_m and foreground[i]):
            continue
        n_fg += 1
        d0, d1, d2 = r * dirs_s[i, 0], r * dirs_s[i, 1], r * dirs_s[i, 2]
        x0 = p_s_n[0] + C_ns[0, 0] * d0 + C_ns[0, 1] * d1 + C_ns[0, 2] * d2
        x1 = p_s_n[1] + C_ns[1, 0] * d0 + C_ns[1, 1] * d1 + C_ns[1, 2] * d2
        x2 = p_s_n[2] + C_ns[2, 0] * d0 + C_ns[2, 1] * d1 + C_ns[2, 2] * d2
        if not math.isnan(ground_d_m) and x2 >= ground_d_m - ground_tol_m:
            continue
        inside = False
        for k in range(member_p_n.shape[0]):
            e0, e1, e2 = x0 - member_p_n[k, 0], x1 - member_p_n[k, 1], x2 - member_p_n[k, 2]
            C = member_C_nb[k]
            inside = True
            for b in range(3):                    # body-frame offset C_bn (x - p) per axis
                if abs(e0 * C[0, b] + e1 * C[1, b] + e2 * C[2, b]) > member_half_m[k, b]:
                    inside = False
                    break
            if inside:
                break
        if not inside:
            idx[n] = i
            n += 1
    return idx[:n], n_fg


@kernel
def _gates_and_rays(ranges_m: np.ndarray, dirs_s: np.ndarray, C_ns: np.ndarray,
                    p_s_n: np.ndarray, p0_n: np.ndarray, v_n: np.ndarray, t0_s: np.ndarray,
                    t_s: float, radius_m: np.ndarray,
                    with_rays: bool) -> tuple[np.ndarray, np.ndarray]:
    """Gate centres (U, 3) in n and, if ``with_rays``, the rays (R,) whose return lies in a gate.

    Centre ``j`` is UAV ``j``'s broadcast ``p0_n[j]`` carried to ``t_s`` with
    ``v_n[j]`` from ``t0_s[j]``; a return lies in gate ``j`` within
    ``radius_m[j]`` of it. Only a return whose range lies within the radius of
    the centre's distance from the scanner can; the others are not placed in n.
    """
    n_uav = p0_n.shape[0]
    centres = _carried(p0_n, v_n, t0_s, t_s)
    out = np.zeros(ranges_m.size if with_rays else 0, dtype=np.bool_)
    dist_m = np.empty(n_uav)
    for j in range(n_uav):
        dist_m[j] = math.sqrt((centres[j, 0] - p_s_n[0]) ** 2 + (centres[j, 1] - p_s_n[1]) ** 2
                              + (centres[j, 2] - p_s_n[2]) ** 2)
    for i in range(out.size):
        r = ranges_m[i]
        near = False
        for j in range(n_uav):
            if abs(r - dist_m[j]) <= radius_m[j]:             # NaN compares False
                near = True
        if not near:
            continue
        d0, d1, d2 = r * dirs_s[i, 0], r * dirs_s[i, 1], r * dirs_s[i, 2]
        x0 = p_s_n[0] + C_ns[0, 0] * d0 + C_ns[0, 1] * d1 + C_ns[0, 2] * d2
        x1 = p_s_n[1] + C_ns[1, 0] * d0 + C_ns[1, 1] * d1 + C_ns[1, 2] * d2
        x2 = p_s_n[2] + C_ns[2, 0] * d0 + C_ns[2, 1] * d1 + C_ns[2, 2] * d2
        for j in range(n_uav):
            e0, e1, e2 = x0 - centres[j, 0], x1 - centres[j, 1], x2 - centres[j, 2]
            if e0 * e0 + e1 * e1 + e2 * e2 <= radius_m[j] * radius_m[j]:
                out[i] = True
                break
    return centres, out


@kernel
def _range_sigma(ranges_m: np.ndarray, switch_m: float, near_m: float,
                 far_m: float) -> np.ndarray:
    """``near_m`` where ``ranges_m`` (R,) ≤ ``switch_m``, else ``far_m`` (NaN included)."""
    out = np.empty(ranges_m.size)
    for i in range(ranges_m.size):
        out[i] = near_m if ranges_m[i] <= switch_m else far_m
    return out


@kernel
def _carried(p_n: np.ndarray, v_n: np.ndarray, t_s: np.ndarray, to_t_s: float) -> np.ndarray:
    """Positions (U, 3) ``p_n + v_n (to_t_s − t_s)``: each UAV's broadcast carried in time."""
    out = np.empty_like(p_n)
    for j in range(p_n.shape[0]):
        for a in range(3):
            out[j, a] = p_n[j, a] + v_n[j, a] * (to_t_s - t_s[j])
    return out


def _both_within(moved: tuple[float, float], limits: tuple[float, float]) -> bool:
    return moved[0] <= limits[0] and moved[1] <= limits[1]


def _valid_state(state: object) -> bool:
    if isinstance(state, NavState):
        return True                      # its constructor checked finiteness and the norm
    try:
        q = np.asarray(state.q_nb, dtype=float)
        p = np.asarray(state.p_n, dtype=float)
        v = np.asarray(state.v_n, dtype=float)
        std = np.asarray(state.pos_std_m, dtype=float)
        float(state.t)
    except (AttributeError, TypeError, ValueError):
        return False
    return (q.shape == (4,) and p.shape == (3,) and v.shape == (3,) and std.shape == (3,)
            and bool(np.all(np.isfinite(q)) and np.all(np.isfinite(p)) and np.all(np.isfinite(v))
                     and np.all(std >= 0.0))
            and abs(float(np.linalg.norm(q)) - 1.0) <= _QUAT_TOL)


class LaserDetector:
    """Scan-by-scan detector of one UGV (see the module docstring).

    Parameters
    ----------
    geometry : ScanGeometry
        Layout every processed scan must have.
    config : DetectorConfig
    mount : TurretMount or None
        Scanner mount on this UGV (default: vertical scan plane, no lever arm).
    src : str
        The UGV's id, the ``src`` of its fixes.
    """

    def __init__(self, geometry: ScanGeometry, config: DetectorConfig = DetectorConfig(),
                 mount: TurretMount | None = None, src: str = "ugv1") -> None:
        self.geometry = geometry
        self.config = config
        self.mount = mount or TurretMount()
        self.src = src
        self.stats = DetectorStats()
        self._confirmer = Confirmer(config.confirm_m, config.confirm_n, config.confirm_radius_m)
        self._background = BackgroundModel(geometry.n_rays, config.background_bins,
                                           config.learn_scans, config.background_alpha,
                                           config.background_margin_m, config.absorb_s)
        self._scene = (SceneMap(config.scene_voxel_m, config.absorb_s, config.scene_parallax_m,
                                config.scene_parallax_s, config.scene_min_hits,
                                config.scene_gap_s, config.scene_forget_s)
                       if config.publish_unassociated else None)
        self._bg_pose: tuple[np.ndarray, np.ndarray] | None = None
        self._last_pose: tuple[np.ndarray, np.ndarray] | None = None
        self._half = 0.5 * np.array(config.uav_size_m)
        self._diag_m = float(np.linalg.norm(config.uav_size_m))
        self._across_m = self._diag_m / 2.0 / math.sqrt(3.0)
        self._all_rays = np.ones(geometry.n_rays, dtype=bool)
        self._stack_key: tuple[int, ...] | None = None
        self._stack_states: list[NavState] = []
        self._stack: tuple[np.ndarray, ...] = ()
        self._stack_C_nb: dict[int, np.ndarray] = {}
        self._seq = 0
        self._cand_rows: list[tuple] = []       # (t_s, range_m, bearing_rad, size_m, n_rays)
        self._verdicts: list[str] = []
        self._scan_no = 0
        self._moving = False
        self._sigma_theta = geometry.dtheta_rad / math.sqrt(12.0)

    # -- helpers -------------------------------------------------------------------
    def _stationary(self, pose: ObserverPose) -> bool:
        """True while the UGV stands still: the background model applies.

        Moving means a step since the previous scan above ``still_step_m`` /
        ``still_step_rad``, or a drift from where the background was started
        above ``moved_m`` / ``moved_rad``; either resets the background.
        """
        cfg = self.config
        still = self._last_pose is None          # the first scan starts the model
        if self._last_pose is not None and self._bg_pose is not None:
            step = _moved(self._last_pose, pose)
            drift = _moved(self._bg_pose, pose)
            still = (_both_within(step, (cfg.still_step_m, cfg.still_step_rad))
                     and _both_within(drift, (cfg.moved_m, cfg.moved_rad)))
        self._last_pose = (pose.p_b_n, pose.C_nb)
        if not still or self._bg_pose is None:
            self._background.reset()
            self._bg_pose = self._last_pose
        return still

    def _stacked(self, states: list[NavState]) -> tuple[np.ndarray, ...]:
        """Positions (U, 3), velocities (U, 3), times (U,), floored covariances (U, 3, 3)
        and gate radii (U,) m of the UAV states; kept while the same state objects come
        back (they change at their 10 Hz broadcast rate, scans come at 40 Hz). A UAV's gate,
        where its returns may lie, is the ball about its broadcast position carried to the
        scan time (`_gates_and_rays`) whose radius is the cuboid's half diagonal plus
        √gate_chi2 times the largest (floored) σ of the UAV's position."""
        # Only NavStates are immutable (read-only arrays); anything else is restacked.
        key = tuple(map(id, states)) if all(type(s) is NavState for s in states) else None
        if key is None or self._stack_key != key:
            std = np.array([s.pos_std_m for s in states]).reshape(-1, 3)
            cov = np.zeros((len(states), 3, 3))
            cov[:, _AXES, _AXES] = np.maximum(std, self.config.state_min_std_m) ** 2
            radius = (0.5 * self._diag_m + math.sqrt(self.config.gate_chi2)
                      * np.sqrt(cov[:, _AXES, _AXES].max(axis=1)))
            self._stack = (np.array([s.p_n for s in states]).reshape(-1, 3),
                           np.array([s.v_n for s in states]).reshape(-1, 3),
                           np.array([s.t for s in states], dtype=float), cov, radius)
            # The states themselves are kept too: an id is unique only while its object lives.
            self._stack_key, self._stack_states = key, list(states)
            self._stack_C_nb = {}
        return self._stack

    def _attitude(self, state: NavState) -> np.ndarray:
        """C_nb (3, 3) of a UAV state, kept with the stacked states (`_stacked`)."""
        key = id(state)
        C_nb = self._stack_C_nb.get(key)
        if C_nb is None:
            C_nb = self._stack_C_nb[key] = quat_to_dcm(np.asarray(state.q_nb, float))
        return C_nb

    def _states(self, uav_states: Sequence[NavState]) -> list[NavState]:
        good = []
        for s in uav_states:
            if _valid_state(s):
                good.append(s)
            else:
                self.stats.rejected_states += 1
        return good

    # -- the pipeline ------------------------------------------------------------------
    def process(self, scan: LaserScan, pose: ObserverPose,
                uav_states: Sequence[NavState] = (),
                members: Sequence[Cuboid] = ()) -> list[RelativeFix]:
        """Fixes confirmed by this scan (possibly none).

        Parameters
        ----------
        scan : LaserScan
            Same ray layout as ``geometry``; its rays are timed by its own geometry (a
            driver may time each revolution).
        pose : ObserverPose
            UGV pose, encoder angle and their uncertainties at the scan.
        uav_states : sequence of NavState
            Latest broadcast state of each UAV (invalid ones are counted and skipped).
        members : sequence of Cuboid
            Other swarm members that are not targets (rovers), to reject.
        """
        C_ns, p_s_n = pose.scanner_pose(self.mount)
        fixes = self._process(scan, pose, C_ns, p_s_n, uav_states, members)
        if self._scene is not None:                  # every return, after this scan's tests
            r = scan.ranges_m
            ok = np.flatnonzero(r < self.geometry.range_max_m - self.config.max_range_tol_m)
            self._scene.add(p_s_n + (r[ok, None] * self.geometry.dirs_s[ok]) @ C_ns.T,
                            float(scan.t_s), C_ns, p_s_n)
        return fixes

    def _process(self, scan: LaserScan, pose: ObserverPose, C_ns: np.ndarray,
                 p_s_n: np.ndarray, uav_states: Sequence[NavState],
                 members: Sequence[Cuboid]) -> list[RelativeFix]:
        """`process` for the scanner at ``p_s_n`` with attitude ``C_ns`` (its pose in n)."""
        cfg = self.config
        geom = self.geometry
        self.stats.scans += 1
        if scan.geometry.n_rays != geom.n_rays:
            self.stats.bad_scans += 1
            raise InputError(f"scan has {scan.geometry.n_rays} rays, the detector's geometry "
                             f"{geom.n_rays}")
        self._scan_no += 1
        self._cand_rows: list[tuple] = []
        self._verdicts: list[str] = []
        states = self._states(uav_states)
        r = scan.ranges_m
        sigma_r = _range_sigma(r, cfg.sigma_switch_m, cfg.sigma_near_m, cfg.sigma_far_m)
        fg = self._all_rays
        self._moving = not self._stationary(pose)
        still = cfg.background and not self._moving
        gates, protect = None, None
        if states:
            p0, v, t0, _, radius = self._stacked(states)
            centres, rays_in = _gates_and_rays(r, geom.dirs_s, C_ns, p_s_n, p0, v, t0,
                                               float(scan.t_s), radius, still)
            gates, protect = (centres, radius), (rays_in if still else None)
        if still:
            fg = self._background.foreground(r, pose.phi_s_rad, cfg.background_sigma_k * sigma_r,
                                             scan.t_s, protect)
            if fg is None:
                self.stats.learning_scans += 1
                return []
        if members:
            m_p = np.array([b.p_n for b in members])
            m_C = np.array([b.C_nb for b in members])
            m_half = np.array([b.half_m for b in members]) + cfg.member_margin_m
        else:
            m_p, m_C, m_half = _NO_MEMBERS
        idx, n_fg = _object_returns(
            r, fg, geom.range_max_m - cfg.max_range_tol_m, geom.dirs_s, C_ns, p_s_n,
            math.nan if cfg.ground_d_m is None else cfg.ground_d_m, cfg.ground_tol_m,
            m_p, m_C, m_half)
        if n_fg == 0:
            self.stats.empty_scans += 1
        if idx.size < max(cfg.min_rays_floor, 1):
            self._confirmer.update(self._scan_no, np.empty((0, 3)))
            return []
        cands, unlike_s, relapse, partial_s = self._candidates(scan, idx, sigma_r, C_ns, p_s_n,
                                                               gates)
        cand_p_n = np.array([p_s_n + C_ns @ c.x_s for _, c, _ in cands]).reshape(-1, 3)
        memory = cfg.shape_memory_s > 0.0 or cfg.relapse_memory_s > 0.0
        unlike_p_n = p_s_n + unlike_s @ C_ns.T if len(unlike_s) and memory else None
        keep_p_n = p_s_n + partial_s @ C_ns.T if len(partial_s) and memory else None
        confirmed = []
        for (rays, cen, k), (track, ok) in zip(
                cands, self._confirmer.update(self._scan_no, cand_p_n, unlike_p_n,
                                              float(scan.t_s), relapse, keep_p_n),
                strict=True):
            if ok:
                confirmed.append((rays, cen, track, k))
            else:
                self._set_verdict(k, "unconfirmed")
        if not confirmed:
            return []
        return self._fixes(scan, pose, C_ns, p_s_n, confirmed, states, r, sigma_r)

    def _set_verdict(self, k: int, verdict: str) -> None:
        """Record ``verdict`` for candidate ``k`` of this scan."""
        self._verdicts[k] = verdict
        self.stats.by_verdict[verdict] = self.stats.by_verdict.get(verdict, 0) + 1

    @property
    def last_candidates(self) -> list[Candidate]:
        """Every group the segmenter found in the latest `process` call, with its verdict."""
        return [Candidate(t, rng, brg, size, n, v) for (t, rng, brg, size, n), v
                in zip(self._cand_rows, self._verdicts, strict=True)]

    def _candidates(self, scan: LaserScan, idx: np.ndarray, sigma_r: np.ndarray,
                    C_ns: np.ndarray, p_s_n: np.ndarray,
                    gates: tuple[np.ndarray, ...] | None
                    ) -> tuple[list, np.ndarray, list[bool], np.ndarray]:
        """Groups of the returns ``idx`` that pass the size and likeness tests, with their
        centroid centres and their index in ``last_candidates``; the mean-range points
        (U, 3) in frame s of the groups that failed a shape test (`_UNLIKE`), and per such
        group whether its failure can be a relapse (`_RELAPSE`); the same points of the
        groups seen only in part (`_PARTIAL`).

        Lone returns, segmentation, joining of split pieces, the size tests and the
        likeness tests (step 6): `swarm_relnav.laser.segment.classify_groups`.
        """
        geom, cfg = self.geometry, self.config
        r = scan.ranges_m
        gate_p, gate_r = _NO_GATES if gates is None else gates
        idx, g_start, g_stop, verdicts, stats, n_segments = classify_groups(
            r, idx, geom.cos_sin, sigma_r, geom.dtheta_rad, cfg.lambda_rad, cfg.max_gap_rays,
            cfg.merge_gap_rays, self._diag_m + cfg.extent_margin_m, min(cfg.uav_size_m),
            cfg.min_rays_fraction, cfg.min_rays_floor, geom.theta_rad, geom.dirs_s, C_ns,
            p_s_n, gate_p, gate_r, self._half, cfg.chord_min_fraction,
            cfg.see_through_max_rays, cfg.background_margin_m,
            math.nan if cfg.ground_d_m is None else cfg.ground_d_m, cfg.min_height_m)
        self.stats.segments += n_segments
        out, unlike, relapse, partial = [], [], [], []
        for a, b, code, (mean_r, bearing, size) in zip(g_start.tolist(), g_stop.tolist(),
                                                       verdicts.tolist(), stats.tolist(),
                                                       strict=True):
            rays = idx[a:b]
            k = len(self._cand_rows)
            t_mid = scan.t_s + float(scan.geometry.ray_offsets_s[rays[rays.size // 2]])
            self._cand_rows.append((t_mid, mean_r, bearing, size, rays.size))
            self._verdicts.append("fix")
            if code not in (GROUP_TOO_FEW_RAYS, GROUP_TOO_LONG):
                self.stats.candidates += 1
            if code != LIKE_OK:
                self._set_verdict(k, _VERDICT_OF[code])
                at_s = (mean_r * math.cos(bearing), mean_r * math.sin(bearing), 0.0)
                if code in _UNLIKE:
                    unlike.append(at_s)
                    relapse.append(code in _RELAPSE)
                elif code in _PARTIAL:
                    partial.append(at_s)
                continue
            cen = centroid_centre(r[rays], geom.theta_rad[rays], sigma_r[rays],
                                  self._sigma_theta, cfg.centroid_spread_m, self._across_m)
            out.append((rays, cen, k))
        return (out, (np.array(unlike) if unlike else _NO_POINTS), relapse,
                np.array(partial) if partial else _NO_POINTS)

    def _fixes(self, scan: LaserScan, pose: ObserverPose, C_ns: np.ndarray, p_s_n: np.ndarray,
               confirmed: list, states: list[NavState], r: np.ndarray,
               sigma_r: np.ndarray) -> list[RelativeFix]:
        geom, cfg = self.geometry, self.config
        times = [scan.t_s + scan.geometry.ray_offsets_s[rays[rays.size // 2]]
                 for rays, _, _, _ in confirmed]
        chain = [propagate_fix(cen.x_s, cen.cov_s, self.mount, pose) for _, cen, _, _ in confirmed]
        det_p = np.array([c.p_n for c in chain])
        det_cov = np.array([c.cov_n for c in chain])
        t_mid = sum(times) / len(times)               # all hits of one scan: within 25 ms
        p0, v, t0, uav_cov, _ = self._stacked(states)
        uav_p = _carried(p0, v, t0, float(t_mid))
        match = associate(det_p, det_cov, uav_p, uav_cov, cfg.gate_chi2, cfg.ambiguity_chi2)
        fixes = []
        for (rays, cen, track, k), t_fix, geo, j in zip(confirmed, times, chain, match,
                                                         strict=True):
            if j < 0 and j != AMBIGUOUS:
                if not cfg.publish_unassociated:
                    self._set_verdict(k, "unassociated")
                    continue
                if rays.size < cfg.unassociated_min_rays:
                    self._set_verdict(k, "sparse")
                    continue
                if (float(scan.t_s) - track.unlike_t_s < cfg.shape_memory_s
                        or float(scan.t_s) - track.relapse_t_s < cfg.relapse_memory_s):
                    self._set_verdict(k, "unsteady")
                    continue
                if (self._moving and cfg.moving_min_age_s > 0.0
                        and float(scan.t_s) - track.first_t_s < cfg.moving_min_age_s):
                    self._set_verdict(k, "young")
                    continue
                if self._scene is not None and self._moving and self._scene.static_share(
                        p_s_n + (r[rays, None] * geom.dirs_s[rays]) @ C_ns.T,
                        float(scan.t_s)) >= cfg.static_min_share:
                    self._set_verdict(k, "static")
                    continue
            self._set_verdict(k, "fix")
            target = UNKNOWN if j < 0 else states[j].src
            if j >= 0 and cfg.centre == "model":
                C_sb = C_ns.T @ self._attitude(states[j])
                d_m = float(C_ns[:, 2] @ (uav_p[j] - p_s_n))
                d_std = float(np.hypot.reduce(C_ns[:, 2] * states[j].pos_std_m))
                across = support_half_m(C_sb, self._half) / math.sqrt(3.0)
                est = model_centre(r[rays], geom.theta_rad[rays], sigma_r[rays],
                                   self._sigma_theta, C_sb, self._half, d_m, cfg.model_spread_m,
                                   across, d_std_m=d_std)
                if est is not None:
                    cen = est
                    geo = propagate_fix(cen.x_s, cen.cov_s, self.mount, pose)
            expected = min(cfg.uav_size_m) * rays.size / (float(r[rays].sum()) * geom.dtheta_rad)
            seen = sum(1 for s in track.seen if self._scan_no - s < cfg.confirm_n)
            quality = float(min(1.0, rays.size / max(expected, 1.0)) * seen / cfg.confirm_n)
            self._seq += 1
            fixes.append(RelativeFix(
                src=self.src, seq=self._seq, t=float(t_fix), kind="laser", target=target,
                p_n=geo.p_n, cov_n=geo.cov_n, rel_g=geo.rel_g, obs_p_n=geo.obs_p_n,
                n_rays=int(rays.size), n_scans=len(track.seen), quality=quality,
                method=cen.method))
            self.stats.fixes += 1
            self.stats.unknown_fixes += target == UNKNOWN
            self.stats.by_method[cen.method] = self.stats.by_method.get(cen.method, 0) + 1
        return fixes
