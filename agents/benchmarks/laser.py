"""Laser benchmarks (DESIGN §6).

``scan_simulate``: one 1080-ray scan (paper layout, vertical scan plane,
scanner 0.5 m above flat ground) of one UAV at 8 m and 10 clutter boxes of
0.5–2 m standing in the scan plane 3–25 m away, exact ranges.
``scip_decode``: decoding one 1081-step MD scan reply (3-character
encoding, 51 checksummed lines) into a `LaserScan`.
``detect``: one noisy scan of the same scene (beam model: 1 % short, 1 % max,
1 % random readings) through the whole detection chain with the background
learned and the UAV's track confirmed: background, ground, segmentation,
confirmation, association, ``model`` centre, covariance, `RelativeFix`.
``detect_empty``: the same without the UAV in view (the common case), cycling
through 64 differently noisy scans.
"""

from __future__ import annotations

import itertools

import numpy as np

from agents.benchmarks import Benchmark, Row, per_call_s
from swarm_relnav.fix import ObserverPose
from swarm_relnav.laser import (
    BeamModel,
    Cuboid,
    ScanGeometry,
    TurretMount,
    decode_scip,
    simulate_scan,
)
from swarm_relnav.laser.detect import DetectorConfig, LaserDetector
from swarm_relnav.laser.scip import encode_data_reply
from swarm_relnav.rotation import dcm_to_quat, euler_to_dcm
from swarm_relnav.wire import NavState

SIMULATE_TARGET_US = 200.0
DETECT_TARGET_US = 150.0
GROUND_D_M = 0.0
UGV_P_N = np.array([0.0, 0.0, -0.5])


def bench_scene(seed: int = 1) -> tuple[ScanGeometry, np.ndarray, np.ndarray, list[Cuboid]]:
    """Geometry, scanner pose and targets of the benchmark scene: UAV first, then clutter."""
    geom = ScanGeometry.paper()
    C_ns, p_s_n = TurretMount().scanner_pose(UGV_P_N, np.eye(3), 0.0)
    rng = np.random.default_rng(seed)
    targets = [Cuboid([8.0, 0.0, -3.0], euler_to_dcm(0.05, -0.1, 0.7))]
    for _ in range(10):
        dist, side = rng.uniform(3.0, 25.0), rng.choice([-1.0, 1.0])
        size = rng.uniform(0.5, 2.0, 3)
        targets.append(Cuboid([side * dist, rng.uniform(-0.2, 0.2), GROUND_D_M - size[2] / 2],
                              euler_to_dcm(0.0, 0.0, rng.uniform(0, np.pi)), size))
    return geom, C_ns, p_s_n, targets


def simulate_rows() -> list[Row]:
    geom, C_ns, p_s_n, targets = bench_scene()
    s = per_call_s(lambda: simulate_scan(geom, C_ns, p_s_n, targets, ground_d_m=GROUND_D_M), 300)
    us = s * 1e6
    return [Row("scan_simulate", us, "us", f"<= {SIMULATE_TARGET_US:g} us",
                us <= SIMULATE_TARGET_US)]


def _decode_rows() -> list[Row]:
    ranges = np.random.default_rng(2).integers(23, 30000, 1081)
    raw = encode_data_reply(b"MD0000108001000", 123456, ranges)
    s = per_call_s(lambda: decode_scip(raw), 300)
    return [Row("scip_decode", s * 1e6, "us", "", None)]


def detect_rows() -> list[Row]:
    geom, C_ns, p_s_n, targets = bench_scene()
    pose = ObserverPose(UGV_P_N, np.eye(3), 0.0, cov_pos_n=[0.05**2] * 3,
                        cov_att_n=[0.002**2] * 3, sigma_phi_rad=1e-3)
    det = LaserDetector(geom, DetectorConfig(ground_d_m=GROUND_D_M))
    beam, rng = BeamModel(), np.random.default_rng(3)
    for _ in range(det.config.learn_scans):
        det.process(simulate_scan(geom, C_ns, p_s_n, targets[1:], GROUND_D_M, beam, rng), pose)
    uav = targets[0]
    state = NavState("uav1", 0, 0.0, "uav", uav.p_n, np.zeros(3), dcm_to_quat(uav.C_nb),
                     np.full(3, 0.3), "laser")
    with_uav = simulate_scan(geom, C_ns, p_s_n, targets, GROUND_D_M, beam, rng)
    empties = [simulate_scan(geom, C_ns, p_s_n, targets[1:], GROUND_D_M, beam, rng)
               for _ in range(64)]
    for _ in range(det.config.confirm_n):
        det.process(with_uav, pose, [state])
    if not det.process(with_uav, pose, [state]):
        raise RuntimeError("detect benchmark: the UAV was not detected")
    us = per_call_s(lambda: det.process(with_uav, pose, [state]), 200) * 1e6
    cycle = itertools.cycle(empties)
    us_empty = per_call_s(lambda: det.process(next(cycle), pose, [state]), 256) * 1e6
    return [Row("detect", us, "us", f"<= {DETECT_TARGET_US:g} us", us <= DETECT_TARGET_US),
            Row("detect_empty", us_empty, "us", "", None)]


def benchmarks() -> list[Benchmark]:
    return [Benchmark("scan_simulate", simulate_rows), Benchmark("scip_decode", _decode_rows),
            Benchmark("detect", detect_rows)]
