"""A run as a ROS 2 bag of standard messages (``sim --rosbag2 DIR``, ``agent --rosbag2 DIR``).

Written with ``rosbags`` (no ROS installation), storage sqlite3, bag version 8,
message definitions of ROS 2 Humble (the standard messages used here are the same
in later distributions).

Conventions (REP 103 and REP 105). The world frame ``map`` is ENU at the swarm
origin; each agent's body frame ``ID/base_link`` is forward-left-up (FLU). Our n
(NED) and body (FRD) quantities are converted on the way in:
``p_map = C_ENU_NED p_n``, ``C_map_base = C_ENU_NED C_nb C_FRD_FLU``, covariances
``C Σ Cᵀ``. A rover's scanner frame ``ID/laser`` is its scanner frame s itself (the
scan plane x_s–y_s, rays counter-clockwise about z_s from x_s, as `sensor_msgs/LaserScan`
expects). Ids are turned into ROS names by replacing ``-`` with ``_``.

Header stamps are UNIX time in ns: the run's epoch plus swarm time (``agent``: the agreed
swarm epoch; ``sim``: the UNIX time at which the run started). Bag receive times are the
same clock at the moment the message was produced (the step time in ``sim``).

===========================  ==========================================  ==============
topic                        type                                        when
===========================  ==========================================  ==============
``/ID/odom``                 nav_msgs/Odometry (pose and twist with      each UAV state
                             covariance from the UAV's filter; angular   output
                             rate not estimated: 0, variance 1e6)
``/fix/KIND/SRC``            geometry_msgs/PoseWithCovarianceStamped     each fix
                             (position and its covariance; orientation
                             unknown: identity with variance -1)
``/ID/scan``                 sensor_msgs/LaserScan (no return: +inf)     each sweep
``/tf``                      tf2_msgs/TFMessage: map → ID/base_link      each NavState,
                             (published pose), map → ID/laser            each sweep
===========================  ==========================================  ==============
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from rosbags.rosbag2 import Writer
from rosbags.typesys import Stores, get_typestore

from swarm_relnav.ekf import P_ID, PHI_ID, V_ID
from swarm_relnav.rotation import dcm_to_quat, quat_to_dcm
from swarm_relnav.wire import NavState, RelativeFix

__all__ = ["Ros2BagObserver", "C_ENU_NED", "C_FRD_FLU", "ros_name", "enu_pose",
           "MAP_FRAME", "BAG_VERSION"]

MAP_FRAME = "map"
BAG_VERSION = 8
#: n (NED) vectors to ENU.
C_ENU_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
#: FLU vectors to FRD (its own inverse).
C_FRD_FLU = np.diag([1.0, -1.0, -1.0])
#: Variance written for what is not estimated (REP: a large value, or -1 for unknown).
_UNKNOWN_VAR = -1.0
_ANGULAR_RATE_VAR = 1e6

_ODOM = "nav_msgs/msg/Odometry"
_POSE_COV = "geometry_msgs/msg/PoseWithCovarianceStamped"
_SCAN = "sensor_msgs/msg/LaserScan"
_TF = "tf2_msgs/msg/TFMessage"


def ros_name(agent_id: str) -> str:
    """An id (``[A-Za-z0-9_-]``) as a ROS name part (``-`` → ``_``)."""
    return agent_id.replace("-", "_")


def enu_pose(p_n: np.ndarray, C_nb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(p_map, q_map_base)``: an n position (m) and a body(FRD)-to-n rotation as the ENU
    position and the FLU-to-ENU quaternion ``[w, x, y, z]`` (REP 103)."""
    return C_ENU_NED @ np.asarray(p_n, float), dcm_to_quat(C_ENU_NED @ C_nb @ C_FRD_FLU)


def _stamp_parts(unix_ns: int) -> tuple[int, int]:
    return divmod(unix_ns, 1_000_000_000)


class Ros2BagObserver:
    """Writes the run into a ROS 2 bag in ``path`` (a new folder).

    Parameters
    ----------
    path : bag folder; must not exist.
    epoch_unix_s : UNIX time of swarm t = 0, s.
    clock : swarm time now, s; None: the time of the last ``begin_step`` (simulator).
    """

    def __init__(self, path: str | Path, epoch_unix_s: float, clock=None) -> None:
        self.ts = get_typestore(Stores.ROS2_HUMBLE)
        self.T = self.ts.types
        self.epoch_ns = int(round(epoch_unix_s * 1e9))
        self.clock = clock
        self._now_s = 0.0
        self._last_ns = 0
        self.writer = Writer(Path(path), version=BAG_VERSION)
        self.writer.open()
        self._conns: dict[str, object] = {}
        self.written = 0

    # ------------------------------------------------------------ writing
    def _unix_ns(self, t_s: float) -> int:
        return self.epoch_ns + int(round(t_s * 1e9))

    def _write(self, topic: str, msgtype: str, msg) -> None:
        conn = self._conns.get(topic)
        if conn is None:
            conn = self._conns[topic] = self.writer.add_connection(topic, msgtype,
                                                                   typestore=self.ts)
        now = self._unix_ns(self.clock() if self.clock is not None else self._now_s)
        self._last_ns = max(self._last_ns, now)
        self.writer.write(conn, self._last_ns, self.ts.serialize_cdr(msg, msgtype))
        self.written += 1

    def _header(self, t_s: float, frame_id: str):
        sec, nsec = _stamp_parts(self._unix_ns(t_s))
        return self.T["std_msgs/msg/Header"](
            stamp=self.T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame_id=frame_id)

    def _v3(self, v, name="geometry_msgs/msg/Vector3"):
        return self.T[name](x=float(v[0]), y=float(v[1]), z=float(v[2]))

    def _quat(self, q):
        return self.T["geometry_msgs/msg/Quaternion"](x=float(q[1]), y=float(q[2]),
                                                      z=float(q[3]), w=float(q[0]))

    def _pose(self, p, q):
        return self.T["geometry_msgs/msg/Pose"](position=self._v3(p, "geometry_msgs/msg/Point"),
                                                orientation=self._quat(q))

    def _tf(self, t_s: float, child: str, p, q) -> None:
        T = self.T
        tr = T["geometry_msgs/msg/TransformStamped"](
            header=self._header(t_s, MAP_FRAME), child_frame_id=child,
            transform=T["geometry_msgs/msg/Transform"](translation=self._v3(p),
                                                       rotation=self._quat(q)))
        self._write("/tf", _TF, T[_TF](transforms=[tr]))

    # -------------------------------------------------------------- hooks
    def begin_step(self, t_s: float) -> None:
        self._now_s = t_s

    def published(self, key: str, msg) -> None:
        typ = type(msg)
        if typ is NavState:
            p, q = enu_pose(msg.p_n, quat_to_dcm(msg.q_nb))
            self._tf(msg.t, f"{ros_name(msg.src)}/base_link", p, q)
        elif typ is RelativeFix:
            self._fix(msg)

    def _fix(self, fx: RelativeFix) -> None:
        cov = np.zeros((6, 6))
        cov[:3, :3] = C_ENU_NED @ fx.cov_n @ C_ENU_NED.T
        cov[3, 3] = cov[4, 4] = cov[5, 5] = _UNKNOWN_VAR
        T = self.T
        msg = T[_POSE_COV](header=self._header(fx.t, MAP_FRAME),
                           pose=T["geometry_msgs/msg/PoseWithCovariance"](
                               pose=self._pose(C_ENU_NED @ fx.p_n, (1.0, 0.0, 0.0, 0.0)),
                               covariance=cov.ravel()))
        self._write(f"/fix/{fx.kind}/{ros_name(fx.src)}", _POSE_COV, msg)

    def scanned(self, agent, scan, pose) -> None:
        C_ns, p_s_n = pose.scanner_pose(agent.mount)
        frame = f"{ros_name(agent.id)}/laser"
        self._tf(scan.t_s, frame, C_ENU_NED @ p_s_n, dcm_to_quat(C_ENU_NED @ C_ns))
        g = scan.geometry
        n = len(scan.ranges_m)
        ranges = np.where(np.isnan(scan.ranges_m), np.inf, scan.ranges_m).astype(np.float32)
        msg = self.T[_SCAN](
            header=self._header(scan.t_s, frame), angle_min=float(g.theta1_rad),
            angle_max=float(g.theta1_rad + (n - 1) * g.dtheta_rad),
            angle_increment=float(g.dtheta_rad), time_increment=float(g.scan_period_s) / n,
            scan_time=float(g.scan_period_s), range_min=float(g.range_min_m),
            range_max=float(g.range_max_m), ranges=ranges,
            intensities=np.zeros(0, dtype=np.float32))
        self._write(f"/{ros_name(agent.id)}/scan", _SCAN, msg)

    def uav_sample(self, agent, t_s: float, p_true_n, nees) -> None:
        """The UAV's filter state as Odometry: pose in ``map`` and twist in
        ``ID/base_link`` (FLU), covariances from the filter's P."""
        ekf = agent.ekf
        C_nb = quat_to_dcm(ekf.q_nb)
        p, q = enu_pose(ekf.p_n, C_nb)
        P = ekf.P
        pose_cov = np.zeros((6, 6))
        pose_cov[:3, :3] = C_ENU_NED @ P[P_ID, P_ID] @ C_ENU_NED.T
        pose_cov[:3, 3:] = C_ENU_NED @ P[P_ID, PHI_ID] @ C_ENU_NED.T
        pose_cov[3:, :3] = pose_cov[:3, 3:].T
        pose_cov[3:, 3:] = C_ENU_NED @ P[PHI_ID, PHI_ID] @ C_ENU_NED.T
        C_flu_n = C_FRD_FLU @ C_nb.T            # n vectors to FLU body axes
        twist_cov = np.zeros((6, 6))
        twist_cov[:3, :3] = C_flu_n @ P[V_ID, V_ID] @ C_flu_n.T
        twist_cov[3, 3] = twist_cov[4, 4] = twist_cov[5, 5] = _ANGULAR_RATE_VAR
        T = self.T
        name = ros_name(agent.id)
        msg = T[_ODOM](
            header=self._header(t_s, MAP_FRAME), child_frame_id=f"{name}/base_link",
            pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=self._pose(p, q),
                                                           covariance=pose_cov.ravel()),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](
                twist=T["geometry_msgs/msg/Twist"](linear=self._v3(C_flu_n @ ekf.v_n),
                                                   angular=self._v3((0.0, 0.0, 0.0))),
                covariance=twist_cov.ravel()))
        self._write(f"/{name}/odom", _ODOM, msg)

    def fusions(self, agent) -> None:
        pass

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
            self.writer = None
