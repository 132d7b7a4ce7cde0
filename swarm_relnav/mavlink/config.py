"""Bridge configuration: a validated frozen dataclass, loadable from a TOML table.

In a scenario it is the ``[uav.mavlink]`` table (see docs/mavlink.md for its precedence
against ``agent --mavlink``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from ..config import Where, read_config
from ..earth import Origin
from ..errors import ConfigError, InputError
from . import messages as mm
from .imu_in import RawImuScale
from .link import check_url

__all__ = ["BridgeConfig", "OUT_MESSAGES", "IMU_SOURCES", "POSE_SOURCES", "ODOMETRY_FRAMES"]

OUT_MESSAGES = ("odometry", "vision_position_estimate", "gps_input")
IMU_SOURCES = {"highres_imu": "HIGHRES_IMU", "scaled_imu": "SCALED_IMU", "raw_imu": "RAW_IMU"}
POSE_SOURCES = {"local_position_ned": "LOCAL_POSITION_NED",
                "global_position_int": "GLOBAL_POSITION_INT"}
ODOMETRY_FRAMES = {"local_ned": mm.MAV_FRAME_LOCAL_NED, "local_frd": mm.MAV_FRAME_LOCAL_FRD}


def _positive(name: str, v) -> None:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
        raise ConfigError(f"mavlink {name} must be a positive number, got {v!r}")


@dataclass(frozen=True)
class BridgeConfig:
    """Bridge settings (SI; every key is validated, errors name it).

    Attributes
    ----------
    url : mavutil connection URL (`link.check_url`).
    baud : serial baud rate.
    system_id : our MAVLink system id (normally the vehicle's own).
    component_id : 197, MAV_COMP_ID_VISUAL_INERTIAL_ODOMETRY.
    autopilot_component_id : input is taken only from this component (1 = AUTOPILOT1).
    message : "odometry" (default), "vision_position_estimate" or "gps_input".
    rate_hz : estimate rate, Hz (PX4 wants 30-50, ArduPilot >= 4).
    heartbeat_rate_hz, timesync_rate_hz : Hz.
    odometry_frame : "local_ned" (PX4) or "local_frd" (ArduPilot accepts only this).
    estimator_type : ODOMETRY.estimator_type (MAV_ESTIMATOR_TYPE; default 3, VIO,
        which PX4 routes to EKF2's external vision input).
    coast_limit_s : after this long without a fix, quality = -1 and GPS fix_type = 1.
    key_file : MAVLink 2 signing key file (`signing.load_key`), or None.
    require_signed : with a key, reject unsigned input.
    imu_source : "highres_imu", "scaled_imu" or "raw_imu".
    imu_id : which IMU's HIGHRES_IMU / RAW_IMU to use (their ``id`` field; 0 = IMU1).
    raw_imu_scale : RAW_IMU counts to SI.
    pose_source : "local_position_ned" or "global_position_int" (needs origin_lla).
    origin_lla : swarm origin (lat_deg, lon_deg, h_m); needed for gps_input and pose input.
    local_origin_lla : the autopilot's EKF origin, if not the swarm origin.
    epoch_unix_s : UNIX time of swarm t = 0 (GPS time of GPS_INPUT, default clock).
    geoid_undulation_m : N at the site, m (MSL height = ellipsoidal - N).
    satellites_visible : GPS_INPUT.satellites_visible (there are none; the
        autopilot's GPS checks want a count).
    queue_len : samples buffered for the consumer before the oldest is dropped.
    """

    url: str
    baud: int = 115200
    system_id: int = 1
    component_id: int = mm.MAV_COMP_ID_VISUAL_INERTIAL_ODOMETRY
    autopilot_component_id: int = 1
    message: str = "odometry"
    rate_hz: float = 30.0
    heartbeat_rate_hz: float = 1.0
    timesync_rate_hz: float = 10.0
    odometry_frame: str = "local_ned"
    estimator_type: int = mm.MAV_ESTIMATOR_TYPE_VIO
    coast_limit_s: float = 5.0
    key_file: str | None = None
    require_signed: bool = True
    imu_source: str = "highres_imu"
    imu_id: int = 0
    raw_imu_scale: RawImuScale = field(default_factory=RawImuScale)
    pose_source: str = "local_position_ned"
    origin_lla: tuple[float, float, float] | None = None
    local_origin_lla: tuple[float, float, float] | None = None
    epoch_unix_s: float = 0.0
    geoid_undulation_m: float = 0.0
    satellites_visible: int = 10
    queue_len: int = 4096

    def __post_init__(self) -> None:
        check_url(self.url)
        for name, lo in (("system_id", 1), ("component_id", 0), ("autopilot_component_id", 0),
                         ("imu_id", 0), ("estimator_type", 0)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= 255:
                raise ConfigError(f"mavlink {name} must be an int in {lo}..255, got {v!r}")
        if not isinstance(self.require_signed, bool):
            raise ConfigError(f"mavlink require_signed must be true or false, "
                              f"got {self.require_signed!r}")
        if self.key_file is not None and not isinstance(self.key_file, str):
            raise ConfigError(f"mavlink key_file must be a path string, got {self.key_file!r}")
        if not isinstance(self.raw_imu_scale, RawImuScale):
            raise ConfigError("mavlink raw_imu_scale must be a RawImuScale")
        for name in ("rate_hz", "heartbeat_rate_hz", "timesync_rate_hz", "coast_limit_s",
                     "baud", "queue_len"):
            _positive(name, getattr(self, name))
        for name, choices in (("message", OUT_MESSAGES), ("odometry_frame", ODOMETRY_FRAMES),
                              ("imu_source", IMU_SOURCES), ("pose_source", POSE_SOURCES)):
            value = getattr(self, name)
            if value not in choices:
                raise ConfigError(f"mavlink {name} must be one of {tuple(choices)}, "
                                  f"got {value!r}")
        if self.message == "gps_input" and self.origin_lla is None:
            raise ConfigError("mavlink message 'gps_input' needs origin_lla")
        for name in ("epoch_unix_s", "geoid_undulation_m"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ConfigError(f"mavlink {name} must be a finite number, got {v!r}")
        for name in ("origin_lla", "local_origin_lla"):
            v = getattr(self, name)
            if v is not None:
                try:
                    Origin.from_tuple(v)
                except InputError as exc:
                    raise ConfigError(f"mavlink {name}: {exc}") from None

    @classmethod
    def from_mapping(cls, mapping: Mapping[str, Any], where: Where | str) -> BridgeConfig:
        """Build from a TOML table whose keys are the field names (`read_config`).

        ``raw_imu_scale`` is a sub-table ``{accel_m_s2_per_lsb, gyro_rad_s_per_lsb}``;
        ``origin_lla`` / ``local_origin_lla`` are ``[lat_deg, lon_deg, h_m]``.
        ``where`` (file and table, e.g. ``Where("s.toml", "uav[0].mavlink")``) prefixes
        every error; an unknown key is an error.
        """
        return read_config(cls, mapping, where)
