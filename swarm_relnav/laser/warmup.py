"""Load the laser chain's compiled kernels before a rover starts scanning.

Numba compiles each kernel on its first call (on a new machine) or loads it
from its cache (later runs): a few hundred milliseconds for the whole chain,
most of it on the very first call. Paid during the first scans, that would
stall a live rover by several scan periods and count against the
simulator's real-time factor. `warm_up` pays it up front: a synthetic
scene (ground, one box beside the plane as a known rover, one UAV in the
plane) goes through scan simulation and a throw-away detector, with the
same array types as the real calls, until the detector confirms a fix.
"""

from __future__ import annotations

import logging
import time

import numpy as np

from swarm_relnav.fix import ObserverPose
from swarm_relnav.rotation import dcm_to_quat, euler_to_dcm
from swarm_relnav.wire import NavState

from .beam import BeamModel
from .detect import DetectorConfig, LaserDetector
from .geometry import ScanGeometry
from .mount import TurretMount
from .simulate import simulate_scan, simulate_sweep
from .targets import Cuboid

__all__ = ["warm_up"]

log = logging.getLogger(__name__)


def warm_up(geometry: ScanGeometry, config: DetectorConfig | None = None,
            mount: TurretMount | None = None) -> None:
    """Run every kernel of simulation and detection once for ``geometry`` and ``config``.

    A configuration under which the synthetic UAV is not detected is logged, not raised:
    what the warm-up did not reach compiles on first use.
    """
    t0 = time.perf_counter()
    config = config or DetectorConfig()
    mount = mount or TurretMount()
    det = LaserDetector(geometry, config, mount, src="warmup")
    # The rover stands on the configured ground (or on D = 0) with its scanner 1 m above it.
    ground_d_m = 0.0 if config.ground_d_m is None else float(config.ground_d_m)
    _, p_s_b = mount.scanner_pose(np.zeros(3), np.eye(3), 0.0)
    pose = ObserverPose(np.array([0.0, 0.0, ground_d_m - 1.0 - float(p_s_b[2])]), np.eye(3),
                        0.0, cov_pos_n=np.full(3, 1e-4), cov_att_n=np.full(3, 1e-6),
                        sigma_phi_rad=1e-3)
    C_ns, p_s_n = pose.scanner_pose(mount)
    # A UAV in the plane, 6 m out along the middle ray.
    uav = Cuboid(p_s_n + C_ns @ (6.0 * geometry.dirs_s[geometry.n_rays // 2]),
                 euler_to_dcm(0.05, -0.05, 0.3))
    rover = Cuboid(p_s_n + C_ns @ np.array([0.0, 0.0, 3.0]), np.eye(3), (1.0, 0.8, 0.6))
    beam = BeamModel()
    rng = np.random.default_rng(0)
    for _ in range(config.learn_scans if config.background else 0):
        det.process(simulate_scan(geometry, C_ns, p_s_n, [rover], ground_d_m, beam, rng), pose)
    state = NavState("warmup-uav", 0, 0.0, "uav", uav.p_n, np.zeros(3), dcm_to_quat(uav.C_nb),
                     np.full(3, 0.3), "laser")
    fixes = []
    for k in range(config.confirm_n + 1):
        scan = simulate_sweep(geometry, 0.025 * k, lambda t: (C_ns, p_s_n),
                              lambda t: [uav, rover], ground_d_m, beam, rng, n_groups=2)
        fixes = det.process(scan, pose, [state], [rover])
    took_s = time.perf_counter() - t0
    if not fixes:
        # Not fatal: the kernels the detection stage missed compile on their first use.
        log.warning("laser warm-up: the synthetic UAV was not detected with this "
                    "configuration; some kernels will compile during the first detections")
    if took_s > 5.0:
        log.warning("laser kernels ready in %.0f s (compiled: the first run on a machine or "
                    "after a code change; later runs load them from the cache)", took_s)
