"""Single-layer laser scanner: geometry, simulation, real data, detection (paper §2–3).

Frames follow DESIGN §3: the scan plane is x_s–y_s, ray ``r`` at
``θ_r = θ_1 + r·θ_δ`` from x_s towards y_s; the scanner sits on a turret
(t, encoder angle φs about the mount's z) on a mount (l) on the UGV body (b).
"""

from .beam import BeamModel
from .crossing import CrossingAggregator, CrossingConfig
from .detect import DetectorConfig, DetectorStats, LaserDetector
from .geometry import ScanGeometry
from .mount import TurretMotion, TurretMount
from .scan import LaserScan
from .scip import ScipError, ScipSensor, decode_scip
from .simulate import simulate_scan, simulate_sweep
from .targets import UAV_SIZE_M, Cuboid

__all__ = [
    "BeamModel",
    "CrossingAggregator",
    "CrossingConfig",
    "Cuboid",
    "DetectorConfig",
    "DetectorStats",
    "LaserDetector",
    "LaserScan",
    "ScanGeometry",
    "ScipError",
    "ScipSensor",
    "TurretMount",
    "TurretMotion",
    "UAV_SIZE_M",
    "decode_scip",
    "simulate_scan",
    "simulate_sweep",
]
