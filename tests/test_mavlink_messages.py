"""MAVLink encoders and decoders without sockets: layouts, units, frames, Jacobians."""

from __future__ import annotations

import datetime as dt
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink2
from scipy.spatial.transform import Rotation

from swarm_relnav.earth import Origin
from swarm_relnav.ekf import BG_ID, P_ID, PHI_ID, V_ID
from swarm_relnav.errors import ConfigError, InputError
from swarm_relnav.mavlink import messages as mm
from swarm_relnav.mavlink.bridge import MavlinkBridge, Ticker
from swarm_relnav.mavlink.config import BridgeConfig
from swarm_relnav.mavlink.estimate import (
    NavEstimate,
    body_velocity_covariance,
    euler_covariance,
    euler_jacobian_n,
    upper_triangle_21,
)
from swarm_relnav.mavlink.imu_in import RawImuScale, attitude_from_message, imu_from_message
from swarm_relnav.mavlink.link import LinkError, check_url
from swarm_relnav.mavlink.pose_in import PoseFromAutopilot
from swarm_relnav.mavlink.signing import SigningError, load_key
from swarm_relnav.mavlink.timesync import TimeSync
from swarm_relnav.nav import ImuSpec, InsEkf
from swarm_relnav.rotation import euler_to_quat, quat_to_dcm
from tests.conftest import euler_jacobian_fd, spd_matrix

G = 9.80665


def make_est(t_s=12.5, euler=(0.1, -0.2, 0.3), aiding="laser", since_fix_s=0.5, reset=3):
    return NavEstimate(
        t_s=t_s, p_n=[1.0, 2.0, -3.0], v_n=[1.0, 0.5, -0.2], q_nb=euler_to_quat(*euler),
        w_ib_b=[0.01, 0.02, 0.03], P_pos_n=spd_matrix(1, 0.5), P_vel_n=spd_matrix(2, 0.01),
        P_att_n=spd_matrix(3, 1e-4), P_w_b=spd_matrix(4, 1e-6), reset_counter=reset, aiding=aiding,
        since_fix_s=since_fix_s)


def euler_of(C_nb: np.ndarray) -> np.ndarray:
    yaw, pitch, roll = Rotation.from_matrix(C_nb).as_euler("ZYX")
    return np.array([roll, pitch, yaw])


# -- covariance layout and Jacobian ---------------------------------------------------------

def test_upper_triangle_is_row_major_21():
    P6 = np.arange(36.0).reshape(6, 6)
    tri = upper_triangle_21(P6)
    assert len(tri) == 21
    assert tri[:6] == [0, 1, 2, 3, 4, 5]          # first ROW
    assert tri[6:11] == [7, 8, 9, 10, 11]         # second ROW from the diagonal
    # the diagonal indices PX4's receiver reads: 0, 6, 11, 15, 18, 20
    assert [tri[k] for k in (0, 6, 11, 15, 18, 20)] == [P6[i, i] for i in range(6)]


@pytest.mark.parametrize("euler", [(0.1, -0.2, 0.3), (-1.2, 0.7, 2.9), (0.0, 1.3, -2.0)])
def test_euler_jacobian_matches_finite_differences_of_rotation_in_n(euler):
    q = euler_to_quat(*euler)
    C = Rotation.from_euler("ZYX", euler[::-1]).as_matrix()
    J = euler_jacobian_n(quat_to_dcm(q))
    np.testing.assert_allclose(J, euler_jacobian_fd(C), atol=1e-6)


def test_euler_covariance_matches_monte_carlo():
    q = euler_to_quat(0.3, -0.4, 1.0)
    P = spd_matrix(7, 1e-5)
    n = 40000
    d = np.random.default_rng(0).multivariate_normal(np.zeros(3), P, size=n)
    R0 = Rotation.from_quat(np.roll(q, -1))
    e = (Rotation.from_rotvec(d) * R0).as_euler("ZYX")[:, ::-1] - R0.as_euler("ZYX")[::-1]
    expected = euler_covariance(quat_to_dcm(q), P)
    sample = np.cov(e.T)
    d_ = np.diag(expected)
    sigma = np.sqrt((np.outer(d_, d_) + expected**2) / n)  # std of a sample covariance
    assert np.all(np.abs(sample - expected) < 4.0 * sigma)


# -- encoders ------------------------------------------------------------------------------

def test_odometry_fields_frames_units_and_covariance():
    est = make_est()
    f = mm.odometry_fields(est)
    assert f["time_usec"] == 12_500_000
    assert (f["frame_id"], f["child_frame_id"]) == (1, 12)  # LOCAL_NED, BODY_FRD
    C_nb = Rotation.from_euler("ZYX", [0.3, -0.2, 0.1]).as_matrix()
    np.testing.assert_allclose([f["vx"], f["vy"], f["vz"]], C_nb.T @ est.v_n, atol=1e-12)
    np.testing.assert_allclose(f["q"], est.q_nb)
    tri = f["pose_covariance"]
    k = 0
    for i in range(6):
        for j in range(i, 6):
            if i < 3 and j < 3:
                assert tri[k] == pytest.approx(est.P_pos_n[i, j])
            elif i < 3 <= j:
                assert tri[k] == 0.0
            k += 1
    assert f["reset_counter"] == 3 and f["estimator_type"] == 3
    assert f["quality"] == 90  # 100 - 99 * 0.5 / 5
    mav = mavlink2.MAVLink(None, 1, 197)
    buf = mav.odometry_encode(**f).pack(mav)
    back = mavlink2.MAVLink(None).decode(bytearray(buf))
    assert back.get_type() == "ODOMETRY" and back.child_frame_id == 12


def test_the_covariance_triangles_are_those_of_the_6x6_matrices():
    """ODOMETRY and VISION_POSITION_ESTIMATE write their triangles without building the
    6x6 matrices; they are the same numbers, to the bit."""
    est = make_est()
    pose = upper_triangle_21(mm.pose_covariance_6(est))
    assert mm.odometry_fields(est)["pose_covariance"] == pose
    assert mm.vision_position_estimate_fields(est)["covariance"] == pose
    P6 = np.zeros((6, 6))
    P6[:3, :3] = body_velocity_covariance(est.C_nb, est.v_n, est.P_vel_n, est.P_att_n)
    P6[3:, 3:] = est.P_w_b
    assert mm.odometry_fields(est)["velocity_covariance"] == upper_triangle_21(P6)


def test_quality_and_gps_fix_follow_coasting():
    assert mm.quality_percent(make_est(since_fix_s=0.0), 5.0) == 100
    assert mm.quality_percent(make_est(since_fix_s=5.0), 5.0) == 1
    assert mm.quality_percent(make_est(since_fix_s=5.1), 5.0) == -1
    assert mm.quality_percent(make_est(aiding="none"), 5.0) == -1
    origin = Origin(52.0, 10.0, 100.0)
    assert mm.gps_input_fields(make_est(), origin, 1.7e9)["fix_type"] == 3
    assert mm.gps_input_fields(make_est(since_fix_s=9.0), origin, 1.7e9)["fix_type"] == 1


def test_reset_counter_wraps_modulo_256():
    assert mm.odometry_fields(make_est(reset=257))["reset_counter"] == 1


def test_vision_position_estimate_fields():
    est = make_est()
    f = mm.vision_position_estimate_fields(est)
    np.testing.assert_allclose([f["roll"], f["pitch"], f["yaw"]], [0.1, -0.2, 0.3], atol=1e-12)
    assert f["usec"] == 12_500_000 and len(f["covariance"]) == 21


def test_gps_week_time_against_calendar():
    unix = dt.datetime(2026, 12, 14, 5, 0, 0, tzinfo=dt.UTC).timestamp()
    week, ms = mm.gps_week_time(unix)
    gps_epoch = dt.datetime(1980, 1, 6, tzinfo=dt.UTC).timestamp()
    total_s = week * 604800 + ms / 1000.0
    assert total_s == pytest.approx(unix - gps_epoch + 18.0, abs=1e-3)
    assert 0 <= ms < 604_800_000


def test_gps_input_fields_position_accuracy_and_flags():
    origin = Origin(52.0, 10.0, 100.0)
    est = make_est()
    f = mm.gps_input_fields(est, origin, 1.7e9, geoid_undulation_m=47.0)
    lat, lon, h = origin.n_to_lla(est.p_n)
    assert f["lat"] == round(math.degrees(lat) * 1e7)
    assert f["lon"] == round(math.degrees(lon) * 1e7)
    assert f["alt"] == pytest.approx(h - 47.0)
    assert f["ignore_flags"] == 2 | 4 and f["hdop"] == 65535.0
    h_acc = math.sqrt(np.linalg.eigvalsh(est.P_pos_n[:2, :2])[-1])
    assert f["horiz_accuracy"] == pytest.approx(h_acc)
    assert f["vert_accuracy"] == pytest.approx(math.sqrt(est.P_pos_n[2, 2]))
    assert f["yaw"] == round(math.degrees(0.3) * 100)
    north = make_est(euler=(0.0, 0.0, 0.0))
    assert mm.gps_input_fields(north, origin, 1.7e9)["yaw"] == 36000


def test_estimate_rejects_bad_input():
    with pytest.raises(InputError, match="q_nb"):
        NavEstimate(0.0, np.zeros(3), np.zeros(3), [1, 0, 0, 0.1], np.zeros(3), np.eye(3),
                    np.eye(3), np.eye(3), np.eye(3), 0, "laser", 0.0)
    with pytest.raises(InputError, match="P_pos_n"):
        NavEstimate(0.0, np.zeros(3), np.zeros(3), [1, 0, 0, 0], np.zeros(3), -np.eye(3),
                    np.eye(3), np.eye(3), np.eye(3), 0, "laser", 0.0)
    with pytest.raises(InputError, match="t_s"):
        make_est(t_s=-1.0)


def test_from_ekf_takes_named_blocks_of_insekf():
    ekf = InsEkf(imu=ImuSpec.adis16488(), origin_lla=(52.0, 10.0, 100.0))
    ekf.initialize(0.0, [1.0, 2.0, -3.0], [0.5, 0.0, 0.0], euler_to_quat(0.0, 0.0, 0.4),
                   pos_std_m=[1.0, 2.0, 3.0], vel_std_m_s=0.2, att_std_rad=0.01)
    for k in range(1, 21):
        ekf.propagate(k * 0.005, [0.0, 0.0, 0.1], [0.0, 0.0, -9.81])
    est = NavEstimate.from_ekf(ekf, aiding="radio", since_fix_s=0.2)
    P = ekf.P
    np.testing.assert_allclose(est.P_pos_n, P[P_ID, P_ID], atol=1e-15)
    np.testing.assert_allclose(est.P_vel_n, P[V_ID, V_ID], atol=1e-15)
    np.testing.assert_allclose(est.P_att_n, P[PHI_ID, PHI_ID], atol=1e-15)
    np.testing.assert_allclose(est.P_w_b, P[BG_ID, BG_ID], atol=1e-15)
    assert est.t_s == pytest.approx(0.1) and est.reset_counter == ekf.reset_count
    np.testing.assert_allclose(est.w_ib_b, np.array([0, 0, 0.1]) - ekf.gyro_bias_rad_s)
    np.testing.assert_allclose(est.p_n, ekf.p_n)


def test_ticker_deadlines_do_not_drift_and_late_ticks_are_skipped():
    t = Ticker(30.0, 100.0, lambda: None)
    for k in range(1, 301):
        t.advance(t.due + 0.004)  # every action runs 4 ms late
        assert t.due == pytest.approx(100.0 + k / 30.0, abs=1e-9)
    assert t.missed == 0
    t.advance(t.due + 0.25)       # a 250 ms stall: 7 deadlines passed, not made up
    assert t.missed == 7
    assert t.due == pytest.approx(100.0 + 308 / 30.0, abs=1e-9)


finite = st.floats(-1e3, 1e3, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(p=st.lists(finite, min_size=3, max_size=3), v=st.lists(finite, min_size=3, max_size=3),
       e=st.tuples(st.floats(-3.1, 3.1), st.floats(-1.5, 1.5), st.floats(-3.1, 3.1)),
       t=st.floats(0.0, 1e6), reset=st.integers(0, 10_000), since=st.floats(0.0, 100.0),
       scale=st.floats(1e-6, 1e3))
def test_encoders_always_pack_and_round_trip(p, v, e, t, reset, since, scale):
    est = NavEstimate(t, p, v, euler_to_quat(*e), [0.1, 0.2, 0.3], scale * spd_matrix(1, 1.0),
                      scale * spd_matrix(2, 1.0), 1e-4 * spd_matrix(3, 1.0),
                      1e-6 * spd_matrix(4, 1.0), reset, "laser", since)
    mav = mavlink2.MAVLink(None, 1, 197)
    parser = mavlink2.MAVLink(None)
    origin = Origin(52.0, 10.0, 100.0)
    for msg in (mav.odometry_encode(**mm.odometry_fields(est)),
                mav.vision_position_estimate_encode(**mm.vision_position_estimate_fields(est)),
                mav.gps_input_encode(**mm.gps_input_fields(est, origin, 1.7e9 + t))):
        back = parser.decode(bytearray(msg.pack(mav)))
        assert back.get_type() == msg.get_type()
    assert back.lat == mm.gps_input_fields(est, origin, 1.7e9 + t)["lat"]


@settings(max_examples=200, deadline=None)
@given(vals=st.lists(st.floats(allow_nan=True, allow_infinity=True, width=32), min_size=6,
                     max_size=6), flags=st.integers(0, 0xFFFF))
def test_highres_imu_decoder_returns_finite_sample_or_none(vals, flags):
    m = mavlink2.MAVLink_highres_imu_message(1, *vals, 0, 0, 0, 0, 0, 0, 0, flags)
    s = imu_from_message(m, 1.0, RawImuScale())
    complete = flags & 0x3F == 0x3F and all(math.isfinite(x) for x in vals)
    assert (s is not None) == complete
    if s is not None:
        assert np.all(np.isfinite(s.f_b)) and np.all(np.isfinite(s.w_ib_b))


# -- decoders ------------------------------------------------------------------------------

def test_highres_imu_is_si_frd_and_needs_all_update_flags():
    m = mavlink2.MAVLink_highres_imu_message(1, 0.1, -0.2, -9.8, 0.01, 0.02, -0.03,
                                             0, 0, 0, 0, 0, 0, 0, 0x3F)
    s = imu_from_message(m, 5.0, RawImuScale())
    assert s.t == 5.0
    np.testing.assert_allclose(s.f_b, [0.1, -0.2, -9.8])
    np.testing.assert_allclose(s.w_ib_b, [0.01, 0.02, -0.03])
    partial = mavlink2.MAVLink_highres_imu_message(1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0x07)
    assert imu_from_message(partial, 5.0, RawImuScale()) is None


def test_scaled_and_raw_imu_units():
    m = mavlink2.MAVLink_scaled_imu_message(1000, 0, 0, -1000, 10, -20, 500, 0, 0, 0, 0)
    s = imu_from_message(m, 1.0, RawImuScale())
    np.testing.assert_allclose(s.f_b, [0, 0, -G])
    np.testing.assert_allclose(s.w_ib_b, [0.01, -0.02, 0.5])
    raw = mavlink2.MAVLink_raw_imu_message(1, 0, 0, -2048, 100, 0, 0, 0, 0, 0, 0, 0)
    scale = RawImuScale(accel_m_s2_per_lsb=G / 2048, gyro_rad_s_per_lsb=1e-4)
    s = imu_from_message(raw, 1.0, scale)
    np.testing.assert_allclose(s.f_b, [0, 0, -G])
    np.testing.assert_allclose(s.w_ib_b, [0.01, 0, 0])
    with pytest.raises(ConfigError, match="gyro_rad_s_per_lsb"):
        RawImuScale(gyro_rad_s_per_lsb=0.0)


def test_attitude_message_to_quaternion():
    m = mavlink2.MAVLink_attitude_message(10, 0.1, -0.2, 3.0, 0.0, 0.0, 0.5)
    a = attitude_from_message(m, 2.0)
    np.testing.assert_allclose(a.q_nb, euler_to_quat(0.1, -0.2, 3.0), atol=1e-7)


def test_pose_from_global_position_int_and_attitude():
    origin = Origin(52.0, 10.0, 100.0)
    pose = PoseFromAutopilot(origin, geoid_undulation_m=47.0)
    lat, lon, h = origin.n_to_lla(np.array([30.0, -40.0, -2.0]))
    gpi = mavlink2.MAVLink_global_position_int_message(
        1000, round(math.degrees(lat) * 1e7), round(math.degrees(lon) * 1e7),
        round((h - 47.0) * 1e3), 0, 100, -200, 0, 0)
    assert pose.on_position(gpi, 1.0) is None  # no attitude yet
    pose.on_attitude(attitude_from_message(
        mavlink2.MAVLink_attitude_message(1000, 0, 0, 0.5, 0, 0, 0), 1.0))
    p = pose.on_position(gpi, 1.0)
    np.testing.assert_allclose(p.p_n, [30.0, -40.0, -2.0], atol=0.02)  # degE7 ~ 1 cm
    np.testing.assert_allclose(p.v_n, [1.0, -2.0, 0.0], atol=1e-4)
    np.testing.assert_allclose(p.q_nb, euler_to_quat(0, 0, 0.5), atol=1e-5)


def test_pose_from_local_position_with_other_local_origin():
    origin = Origin(52.0, 10.0, 100.0)
    local = Origin(52.0001, 10.0, 100.0)
    pose = PoseFromAutopilot(origin, local)
    pose.on_attitude(attitude_from_message(
        mavlink2.MAVLink_attitude_message(0, 0, 0, 0, 0, 0, 0), 0.0))
    m = mavlink2.MAVLink_local_position_ned_message(0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0)
    p = pose.on_position(m, 0.0)
    np.testing.assert_allclose(p.p_n, origin.ecef_to_n(local.r_e0), atol=1e-6)
    assert p.p_n[0] == pytest.approx(11.13, abs=0.02)  # 1e-4 deg of latitude


# -- time sync -----------------------------------------------------------------------------

def test_timesync_offset_is_robust_to_queueing_delays():
    ts = TimeSync(window=32, min_samples=5)
    offset_ns = 1_234_567_890_123
    rng = np.random.default_rng(1)
    t = 10_000_000_000
    for k in range(40):
        _, ts1 = ts.request(t)
        up, down = 100_000, 100_000
        if k % 4 == 0:
            down += int(rng.uniform(5e6, 50e6))  # a congested response path
        tc1 = ts1 + up + offset_ns
        assert ts.on_response(tc1, ts1, ts1 + up + down)
        t += 100_000_000
    assert ts.synced
    assert ts.offset_s == pytest.approx(offset_ns * 1e-9, abs=1e-6)
    assert ts.to_swarm_s(offset_ns * 1e-9 + 3.0) == pytest.approx(3.0, abs=1e-6)


def test_timesync_ignores_unknown_and_slow_responses():
    ts = TimeSync(max_rtt_s=0.1)
    assert not ts.on_response(5, 12345, 20000)            # never requested
    _, ts1 = ts.request(0)
    assert not ts.on_response(5, ts1, int(0.5e9))         # 0.5 s round trip
    assert ts.rejected == 2 and ts.to_swarm_s(1.0) is None


# -- signing keys and configuration --------------------------------------------------------

def test_load_key_binary_and_hex(tmp_path):
    key = bytes(range(32))
    (tmp_path / "k.bin").write_bytes(key)
    (tmp_path / "k.hex").write_text(key.hex() + "\n")
    assert load_key(tmp_path / "k.bin") == key
    assert load_key(tmp_path / "k.hex") == key
    (tmp_path / "short").write_bytes(b"x" * 31)
    with pytest.raises(SigningError, match="short"):
        load_key(tmp_path / "short")
    with pytest.raises(SigningError, match="missing"):
        load_key(tmp_path / "missing")


def test_urls_and_config_are_validated():
    for url in ("udpout:127.0.0.1:14550", "udpin:0.0.0.0:14540", "tcp:127.0.0.1:5760",
                "/dev/ttyACM0"):
        assert check_url(url) == url
    for url in ("udp:127.0.0.1", "udpout:127.0.0.1:99999", "http://x", ""):
        with pytest.raises(LinkError):
            check_url(url)
    with pytest.raises(ConfigError, match="rate_hz"):
        BridgeConfig(url="udpout:127.0.0.1:14550", rate_hz=0.0)
    with pytest.raises(ConfigError, match="origin_lla"):
        BridgeConfig(url="udpout:127.0.0.1:14550", message="gps_input")
    with pytest.raises(ConfigError, match="imu_source"):
        BridgeConfig(url="udpout:127.0.0.1:14550", imu_source="imu")


# -- bridge dispatch (no sockets: messages handed to MavlinkBridge.handle) --------------------

def _from(msg, src_component: int = 1):
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=src_component)
    return mavlink2.MAVLink(None).decode(bytearray(msg.pack(mav)))


def test_bridge_dispatch_filters_and_counts():
    bridge = MavlinkBridge(BridgeConfig(url="udpout:127.0.0.1:9", imu_id=1))
    imu = mavlink2.MAVLink_highres_imu_message(2_000_000, 0, 0, -9.8, 0, 0, 0.1,
                                               0, 0, 0, 0, 0, 0, 0, 0x3F, 1)
    bridge.handle(_from(imu))
    assert bridge.counters["rx_unsynced"] == 1 and bridge.drain_imu() == []
    for k in range(5):  # five exchanges: the autopilot clock is 1.5 s ahead
        _, ts1 = bridge.timesync.request(k * 10**8)
        bridge.timesync.on_response(ts1 + 1_500_000_000 + 1000, ts1, ts1 + 2000)
    bridge.handle(_from(imu))
    bridge.handle(_from(imu, src_component=191))        # not the autopilot
    other = mavlink2.MAVLink_highres_imu_message(2_000_000, 0, 0, -9.8, 0, 0, 0.1,
                                                 0, 0, 0, 0, 0, 0, 0, 0x3F, 0)
    bridge.handle(_from(other))                           # IMU1, but imu_id = 1 (IMU2)
    bridge.handle(_from(mavlink2.MAVLink_scaled_imu_message(0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0)))
    (s,) = bridge.drain_imu()
    assert s.t == pytest.approx(0.5, abs=1e-9)
    np.testing.assert_allclose(s.w_ib_b, [0, 0, 0.1], rtol=1e-6)
    c = bridge.counters
    assert (c["rx_imu"], c["rx_foreign"], c["rx_imu_other_id"], c["rx_ignored"]) == (1, 1, 1, 1)


def test_config_from_toml_table():
    import tomllib

    doc = tomllib.loads("""
[uav.mavlink]
url = "udpout:127.0.0.1:14540"
message = "odometry"
odometry_frame = "local_frd"
rate_hz = 40.0
origin_lla = [52.2, 10.5, 80.0]
raw_imu_scale = { accel_m_s2_per_lsb = 0.0047884, gyro_rad_s_per_lsb = 0.0010653 }
""")
    cfg = BridgeConfig.from_mapping(doc["uav"]["mavlink"], "s.toml [uav.mavlink]")
    assert cfg.rate_hz == 40.0 and cfg.origin_lla == (52.2, 10.5, 80.0)
    assert cfg.raw_imu_scale.gyro_rad_s_per_lsb == 0.0010653
    with pytest.raises(ConfigError, match=r"s.toml \[uav.mavlink\]: rate: unknown key"):
        BridgeConfig.from_mapping({"url": "udpout:127.0.0.1:1", "rate": 3}, "s.toml [uav.mavlink]")
    with pytest.raises(ConfigError, match=r"s.toml \[m\]: .*system_id"):
        BridgeConfig.from_mapping({"url": "udpout:127.0.0.1:1", "system_id": 0}, "s.toml [m]")
    with pytest.raises(ConfigError, match=r"s.toml \[m\]: .*origin_lla"):
        BridgeConfig.from_mapping({"url": "udpout:127.0.0.1:1", "origin_lla": [91, 0, 0]},
                                  "s.toml [m]")
    with pytest.raises(ConfigError, match=r"s.toml \[m\]: .*raw_imu_scale"):
        BridgeConfig.from_mapping({"url": "udpout:127.0.0.1:1", "raw_imu_scale": {"a": 1}},
                                  "s.toml [m]")
