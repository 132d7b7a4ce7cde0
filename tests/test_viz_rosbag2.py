"""`sim --rosbag2 DIR`: a ROS 2 bag of standard messages, read back with rosbags' AnyReader,
every message deserialised; REP 103 (ENU / FLU) and UNIX stamps (epoch + swarm time)."""

from __future__ import annotations

import time
from collections import defaultdict

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from agents.cli import main as cli_main
from swarm_relnav.laser import ScanGeometry
from swarm_relnav.sim.trace import read_trace

TYPES = {"/tf": "tf2_msgs/msg/TFMessage", "/uav1/odom": "nav_msgs/msg/Odometry",
         "/ugv1/scan": "sensor_msgs/msg/LaserScan",
         "/fix/laser/ugv1": "geometry_msgs/msg/PoseWithCovarianceStamped"}


@pytest.fixture(scope="module")
def bag_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim_bag")
    t0 = time.time()
    assert cli_main(["sim", "paper_circle", "--out", str(out), "--no-plots",
                     "--rosbag2", str(out / "bag")]) == 0
    t1 = time.time()
    msgs, log_ns = defaultdict(list), []
    with AnyReader([out / "bag"], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as r:
        types = {c.topic: c.msgtype for c in r.connections}
        for conn, t_ns, raw in r.messages():
            msgs[conn.topic].append(r.deserialize(raw, conn.msgtype))
            log_ns.append(t_ns)
    return out, (t0, t1), types, msgs, np.array(log_ns)


def stamp_s(h) -> float:
    return h.stamp.sec + h.stamp.nanosec * 1e-9


def test_bag_has_standard_topics_and_every_message_deserialises(bag_run):
    out, _, types, msgs, log_ns = bag_run
    assert types == TYPES
    tr = read_trace(out)
    assert len(msgs["/uav1/odom"]) == len(tr.uavs["uav1"])
    assert len(msgs["/fix/laser/ugv1"]) == len(tr.fixes)
    assert len(msgs["/ugv1/scan"]) > 0 and np.all(np.diff(log_ns) >= 0)


def test_odometry_is_enu_flu_with_the_filters_covariance(bag_run):
    """Position x = east, y = north, z = up of the trace's estimate; variances of x and z
    are the east and down variances; standing level before take-off, body up is map up."""
    out, _, _, msgs, _ = bag_run
    u = read_trace(out).uavs["uav1"]
    odom = msgs["/uav1/odom"]
    for k in (0, len(odom) // 2, len(odom) - 1):
        o = odom[k]
        p = o.pose.pose.position
        assert (o.header.frame_id, o.child_frame_id) == ("map", "uav1/base_link")
        np.testing.assert_allclose([p.x, p.y, p.z],
                                   [u["p_est_e_m"][k], u["p_est_n_m"][k], -u["p_est_d_m"][k]],
                                   rtol=1e-8, atol=1e-8)
        cov = np.asarray(o.pose.covariance).reshape(6, 6)
        assert cov[0, 0] == pytest.approx(u["std_e_m"][k] ** 2, rel=1e-6)
        assert cov[2, 2] == pytest.approx(u["std_d_m"][k] ** 2, rel=1e-6)
        assert np.all(np.linalg.eigvalsh(cov) > 0)
    q = odom[0].pose.pose.orientation
    up_body_in_map = 2 * np.array([q.x * q.z + q.w * q.y, q.y * q.z - q.w * q.x,
                                   0.5 - q.x**2 - q.y**2])       # R(q) @ (0, 0, 1)
    assert up_body_in_map[2] > np.cos(np.radians(5))


def test_stamps_are_unix_ns_of_the_run_epoch_plus_swarm_time(bag_run):
    out, (t0, t1), _, msgs, _ = bag_run
    u = read_trace(out).uavs["uav1"]
    st = np.array([stamp_s(o.header) for o in msgs["/uav1/odom"]])
    epoch = st - u["t_s"]
    assert np.ptp(epoch) < 1e-6 and t0 <= epoch[0] <= t1


def test_fixes_and_scans(bag_run):
    out, _, _, msgs, _ = bag_run
    tr = read_trace(out)
    f = msgs["/fix/laser/ugv1"][0]
    p = f.pose.pose.position
    fx = tr.fixes[0]
    np.testing.assert_allclose([p.x, p.y, p.z], [fx["p_e_m"], fx["p_n_m"], -fx["p_d_m"]],
                               rtol=1e-9)
    cov = np.asarray(f.pose.covariance).reshape(6, 6)
    assert cov[1, 1] == pytest.approx(fx["var_n_m2"], rel=1e-9) and cov[3, 3] == -1.0
    g = ScanGeometry.paper()
    s = msgs["/ugv1/scan"][0]
    assert s.header.frame_id == "ugv1/laser" and len(s.ranges) == g.n_rays
    assert s.angle_min == pytest.approx(g.theta1_rad) and s.range_max == g.range_max_m
    assert np.all(np.isinf(s.ranges) | ((s.ranges > 0) & (s.ranges <= g.range_max_m + 1e-3)))
    frames = {t.child_frame_id for m in msgs["/tf"] for t in m.transforms}
    assert {"uav1/base_link", "ugv1/base_link", "ugv1/laser"} <= frames


def test_existing_bag_folder_is_a_one_line_error(tmp_path, capsys):
    (tmp_path / "bag").mkdir()
    assert cli_main(["sim", "--out", str(tmp_path), "--rosbag2", str(tmp_path / "bag")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--rosbag2" in err[0]
