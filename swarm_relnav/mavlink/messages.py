"""Pure encoders: a `NavEstimate` to the fields of a MAVLink message (no sockets).

Each function returns a dict of field name to value, named and scaled as in
the MAVLink ``common`` definitions (message_definitions/v1.0/common.xml of
mavlink/mavlink, the file pymavlink's ``dialects.v20.common`` is generated
from), so ``mav.<name>_encode(**fields)`` builds the message. Units in the
definitions: time_usec us; x, y, z m; q [w, x, y, z]; vx.. m/s; rollspeed..
rad/s; GPS_INPUT lat/lon degE7, alt m (MSL, positive up), accuracies m,
yaw cdeg (0 = not available, 36000 = north).
"""

from __future__ import annotations

import math

import numpy as np

from ..earth import Origin
from ..errors import InputError
from ..rotation import dcm_to_euler
from .estimate import (
    NavEstimate,
    _body_velocity_covariance,
    _euler_covariance,
    euler_covariance,
)

__all__ = [
    "MAV_TYPE_ONBOARD_CONTROLLER",
    "MAV_AUTOPILOT_INVALID",
    "MAV_COMP_ID_VISUAL_INERTIAL_ODOMETRY",
    "MAV_STATE_STANDBY",
    "MAV_STATE_ACTIVE",
    "MAV_FRAME_LOCAL_NED",
    "MAV_FRAME_LOCAL_FRD",
    "MAV_FRAME_BODY_FRD",
    "MAV_ESTIMATOR_TYPE_VIO",
    "GPS_INPUT_IGNORE_FLAG_HDOP",
    "GPS_INPUT_IGNORE_FLAG_VDOP",
    "GPS_FIX_NONE",
    "GPS_FIX_3D",
    "GPS_LEAP_SECONDS",
    "time_usec",
    "quality_percent",
    "pose_covariance_6",
    "heartbeat_fields",
    "odometry_fields",
    "vision_position_estimate_fields",
    "gps_week_time",
    "gps_input_fields",
]

# Enum values from minimal.xml / common.xml (checked against the XML shipped with pymavlink 2.4.50).
MAV_TYPE_ONBOARD_CONTROLLER = 18
MAV_AUTOPILOT_INVALID = 8
MAV_COMP_ID_VISUAL_INERTIAL_ODOMETRY = 197
MAV_STATE_STANDBY = 3
MAV_STATE_ACTIVE = 4
MAV_FRAME_LOCAL_NED = 1
MAV_FRAME_BODY_FRD = 12
MAV_FRAME_LOCAL_FRD = 20
MAV_ESTIMATOR_TYPE_VIO = 3
GPS_INPUT_IGNORE_FLAG_HDOP = 2
GPS_INPUT_IGNORE_FLAG_VDOP = 4
GPS_FIX_NONE = 1  # GPS_INPUT.fix_type "0-1: no fix"
GPS_FIX_3D = 3

UINT16_MAX = 65535
# GPS time runs ahead of UTC by the leap seconds inserted since 1980-01-06: 18 s
# since 2017-01-01 (IERS Bulletin C; no leap second has been added since).
GPS_LEAP_SECONDS = 18
_GPS_EPOCH_UNIX_S = 315964800.0  # 1980-01-06T00:00:00Z
_WEEK_S = 604800.0


def time_usec(t_s: float) -> int:
    """Microseconds (uint64) of a swarm time ``t_s`` >= 0 s."""
    if not math.isfinite(t_s) or t_s < 0.0:
        raise InputError(f"timestamp must be finite and >= 0 s, got {t_s!r}")
    return int(round(t_s * 1e6))


def quality_percent(est: NavEstimate, coast_limit_s: float) -> int:
    """ODOMETRY.quality: 100 just after a fix, falling linearly to 1 at ``coast_limit_s``.

    -1 ("odometry has failed", common.xml) once the solution has coasted
    longer than ``coast_limit_s`` without a fix, or when it has never had one.
    """
    if not est.aided or est.since_fix_s > coast_limit_s:
        return -1
    return max(1, min(100, int(round(100.0 - 99.0 * est.since_fix_s / coast_limit_s))))


def pose_covariance_6(est: NavEstimate) -> np.ndarray:
    """6x6 covariance of (x, y, z, roll, pitch, yaw) in MAV_FRAME_LOCAL_NED.

    Position block: ``P_pos_n``. Angle block: `euler_covariance`. The
    position-attitude cross block is zero (the estimate does not carry it; the
    autopilots read only the diagonal).
    """
    P6 = np.zeros((6, 6))
    P6[:3, :3] = est.P_pos_n
    P6[3:, 3:] = euler_covariance(est.C_nb, est.P_att_n)
    return P6


def _block_triangle_21(A: tuple, B: tuple) -> list[float]:
    """`upper_triangle_21` of the block-diagonal 6x6 matrix ``diag(A, B)`` (A, B: 3x3 as 9
    floats row-major)."""
    a00, a01, a02, _, a11, a12, _, _, a22 = A
    b00, b01, b02, _, b11, b12, _, _, b22 = B
    return [a00, a01, a02, 0.0, 0.0, 0.0, a11, a12, 0.0, 0.0, 0.0, a22, 0.0, 0.0, 0.0,
            b00, b01, b02, b11, b12, b22]


def _pose_triangle_21(est: NavEstimate) -> list[float]:
    """`upper_triangle_21` of `pose_covariance_6`, without building the 6x6 matrix."""
    return _block_triangle_21(est._P[0], _euler_covariance(est._C, est._P[2]))


def heartbeat_fields(active: bool) -> dict:
    """HEARTBEAT of an onboard companion: MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID.

    ``system_status`` is MAV_STATE_ACTIVE while estimates are being sent, else
    MAV_STATE_STANDBY. base_mode and custom_mode are 0 (no flight modes).
    """
    return {
        "type": MAV_TYPE_ONBOARD_CONTROLLER,
        "autopilot": MAV_AUTOPILOT_INVALID,
        "base_mode": 0,
        "custom_mode": 0,
        "system_status": MAV_STATE_ACTIVE if active else MAV_STATE_STANDBY,
    }


def odometry_fields(est: NavEstimate, frame_id: int = MAV_FRAME_LOCAL_NED,
                    estimator_type: int = MAV_ESTIMATOR_TYPE_VIO,
                    coast_limit_s: float = 5.0) -> dict:
    """ODOMETRY (331) of an estimate.

    Pose in ``frame_id`` (MAV_FRAME_LOCAL_NED, or MAV_FRAME_LOCAL_FRD whose
    heading reference is then north), twist in MAV_FRAME_BODY_FRD: the
    definition puts the velocity in child_frame_id, so ``v_b = C_bn v_n``.
    ``q`` is q_nb (body to local frame, as PX4's receiver reads it).
    """
    if frame_id not in (MAV_FRAME_LOCAL_NED, MAV_FRAME_LOCAL_FRD):
        raise InputError(f"odometry frame_id must be LOCAL_NED (1) or LOCAL_FRD (20), "
                         f"got {frame_id}")
    C, (_, P_vel, P_att, P_w) = est._C, est._P
    v = est.v_n.tolist()
    x, y, z = est.p_n.tolist()
    rollspeed, pitchspeed, yawspeed = est.w_ib_b.tolist()
    c0, c1, c2, c3, c4, c5, c6, c7, c8 = C
    return {
        "time_usec": time_usec(est.t_s),
        "frame_id": frame_id,
        "child_frame_id": MAV_FRAME_BODY_FRD,
        "x": x, "y": y, "z": z,
        "q": est.q_nb.tolist(),
        # v_b = C_bn v_n
        "vx": c0 * v[0] + c3 * v[1] + c6 * v[2],
        "vy": c1 * v[0] + c4 * v[1] + c7 * v[2],
        "vz": c2 * v[0] + c5 * v[1] + c8 * v[2],
        "rollspeed": rollspeed, "pitchspeed": pitchspeed, "yawspeed": yawspeed,
        "pose_covariance": _pose_triangle_21(est),
        "velocity_covariance": _block_triangle_21(
            _body_velocity_covariance(C, v, P_vel, P_att), P_w),
        "reset_counter": est.reset_counter % 256,
        "estimator_type": estimator_type,
        "quality": quality_percent(est, coast_limit_s),
    }


def vision_position_estimate_fields(est: NavEstimate) -> dict:
    """VISION_POSITION_ESTIMATE (102): local NED position, z-y-x Euler angles, pose covariance."""
    roll, pitch, yaw = dcm_to_euler(est.C_nb)
    return {
        "usec": time_usec(est.t_s),
        "x": float(est.p_n[0]), "y": float(est.p_n[1]), "z": float(est.p_n[2]),
        "roll": float(roll), "pitch": float(pitch), "yaw": float(yaw),
        "covariance": _pose_triangle_21(est),
        "reset_counter": est.reset_counter % 256,
    }


def gps_week_time(unix_s: float) -> tuple[int, int]:
    """GPS ``(week, ms of week)`` of a UNIX time (s), with `GPS_LEAP_SECONDS`."""
    gps_s = unix_s - _GPS_EPOCH_UNIX_S + GPS_LEAP_SECONDS
    if gps_s < 0.0:
        raise InputError(f"UNIX time {unix_s} s is before the GPS epoch")
    week = int(gps_s // _WEEK_S)
    return week, int(round((gps_s - week * _WEEK_S) * 1000.0)) % int(_WEEK_S * 1000)


def gps_input_fields(est: NavEstimate, origin: Origin, unix_s: float,
                     geoid_undulation_m: float = 0.0, coast_limit_s: float = 5.0,
                     satellites_visible: int = 10) -> dict:
    """GPS_INPUT (232): the estimate as a GNSS receiver would report it.

    - lat/lon (degE7) and height from ``origin.n_to_lla(p_n)``; ``alt`` is MSL,
      ``h - geoid_undulation_m`` (N of the site, a configured constant).
    - vn/ve/vd: ``v_n`` rotated into the local NED at the vehicle.
    - horiz_accuracy: sqrt of the largest eigenvalue of the N-E position block
      (1 sigma along the worst horizontal axis); vert_accuracy: sqrt(P_DD);
      speed_accuracy: sqrt of the largest eigenvalue of ``P_vel_n``.
    - fix_type: 3 (3D) while aided or coasting for at most ``coast_limit_s``,
      else 1 (no fix).
    - hdop/vdop are not known: set to UINT16_MAX as the definition asks and
      flagged in ignore_flags (GPS_INPUT_IGNORE_FLAG_HDOP | _VDOP).
    - yaw: heading in cdeg, 36000 for north (0 means "not available").
    - time_week, time_week_ms: GPS time of ``unix_s``.
    """
    lat, lon, h = origin.n_to_lla(est.p_n)
    v_local = origin.C_n_local(est.p_n).T @ est.v_n
    week, week_ms = gps_week_time(unix_s)
    fresh = est.aided and est.since_fix_s <= coast_limit_s
    yaw_cdeg = int(round(math.degrees(dcm_to_euler(est.C_nb)[2]) * 100.0)) % 36000
    return {
        "time_usec": time_usec(est.t_s),
        "gps_id": 0,
        "ignore_flags": GPS_INPUT_IGNORE_FLAG_HDOP | GPS_INPUT_IGNORE_FLAG_VDOP,
        "time_week_ms": week_ms,
        "time_week": week,
        "fix_type": GPS_FIX_3D if fresh else GPS_FIX_NONE,
        "lat": int(round(math.degrees(lat) * 1e7)),
        "lon": int(round(math.degrees(lon) * 1e7)),
        "alt": float(h - geoid_undulation_m),
        "hdop": float(UINT16_MAX),
        "vdop": float(UINT16_MAX),
        "vn": float(v_local[0]), "ve": float(v_local[1]), "vd": float(v_local[2]),
        "speed_accuracy": float(math.sqrt(max(np.linalg.eigvalsh(est.P_vel_n).max(), 0.0))),
        "horiz_accuracy": float(math.sqrt(max(np.linalg.eigvalsh(est.P_pos_n[:2, :2]).max(), 0.0))),
        "vert_accuracy": float(math.sqrt(max(est.P_pos_n[2, 2], 0.0))),
        "satellites_visible": int(satellites_visible),
        "yaw": yaw_cdeg if yaw_cdeg != 0 else 36000,
    }
