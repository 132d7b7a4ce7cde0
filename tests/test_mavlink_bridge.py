"""The MAVLink bridge across processes over UDP loopback (127.0.0.1 only).

A receiver process (plain pymavlink) records what the bridge sends and every
field is checked here against the estimate that was submitted; a fake
autopilot process streams HIGHRES_IMU at 200 Hz and the bridge must deliver
the samples in SI on the swarm clock; signing and garbage input are checked
with raw sockets. Tests with a peer process carry the ``processes`` marker; those on
raw sockets run in the default lane.
"""

from __future__ import annotations

import math
import socket
import threading
import time
from contextlib import contextmanager

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2
from scipy.spatial.transform import Rotation

from swarm_relnav.earth import C_ne_at, Origin
from swarm_relnav.mavlink import BridgeConfig, MavlinkBridge, MavlinkLink, NavEstimate
from swarm_relnav.mavlink import messages as mm
from swarm_relnav.mavlink.signing import apply_signing
from swarm_relnav.nav import ImuSpec, InsEkf
from swarm_relnav.rotation import euler_to_quat, quat_to_euler
from tests.conftest import (
    euler_jacobian_fd,
    free_udp_port,
    mavlink_peer,
    mavlink_received,
    peer_report,
    spd_matrix,
    wait_until,
)

ORIGIN = (52.2, 10.5, 80.0)
KEY = bytes(range(100, 132))


# -- the estimate the bridge is fed: a smooth function of time -----------------------------

P_POS, P_VEL, P_ATT, P_W = (spd_matrix(1, 0.3), spd_matrix(2, 0.02), spd_matrix(3, 2e-4),
                            spd_matrix(4, 1e-6))


def euler_at(t: float) -> tuple[float, float, float]:
    return 0.1, -0.2, 0.3 + 0.2 * t


def est_at(t: float) -> NavEstimate:
    return NavEstimate(
        t_s=t, p_n=[1 + 0.5 * t, -2 + 0.1 * t, -3 - 0.05 * t], v_n=[0.5, 0.1, -0.05],
        q_nb=euler_to_quat(*euler_at(t)), w_ib_b=[0.01, -0.02, 0.2], P_pos_n=P_POS,
        P_vel_n=P_VEL, P_att_n=P_ATT, P_w_b=P_W, reset_counter=300 + int(t), aiding="laser",
        since_fix_s=0.5)


@contextmanager
def bridge_feeding(config: BridgeConfig, epoch: float):
    """A running bridge fed est_at(now) at 200 Hz."""
    bridge = MavlinkBridge(config)
    stop = threading.Event()

    def feed() -> None:
        while not stop.is_set():
            bridge.submit(est_at(time.time() - epoch))
            stop.wait(0.005)

    feeder = threading.Thread(target=feed, daemon=True)
    bridge.start()
    feeder.start()
    try:
        yield bridge
    finally:
        stop.set()
        feeder.join()
        bridge.stop()


def record(config_kwargs: dict, duration_s: float, *receiver_args: str) -> tuple[dict, dict]:
    port = free_udp_port()
    epoch = time.time() - 100.0
    cfg = BridgeConfig(url=f"udpout:127.0.0.1:{port}", epoch_unix_s=epoch, **config_kwargs)
    with mavlink_peer("receiver.py", "--url", f"udpin:127.0.0.1:{port}", "--duration",
              str(duration_s), *receiver_args) as proc:
        with bridge_feeding(cfg, epoch) as bridge:
            res = peer_report(proc)
            stats = bridge.stats()
    return res, stats


# -- independent expectations --------------------------------------------------------------

def C_nb_at(t: float) -> np.ndarray:
    r, p, y = euler_at(t)
    return Rotation.from_euler("ZYX", [y, p, r]).as_matrix()


def euler_cov_fd(t: float) -> np.ndarray:
    """Euler-angle covariance by finite differences of scipy's z-y-x angles."""
    J = euler_jacobian_fd(C_nb_at(t))
    return J @ P_ATT @ J.T


def unpack21(tri: list[float]) -> np.ndarray:
    M = np.full((6, 6), np.nan)
    k = 0
    for i in range(6):
        for j in range(i, 6):
            M[i, j] = M[j, i] = tri[k]
            k += 1
    return M


def close32(a, b, scale: float = 1.0):
    np.testing.assert_allclose(np.asarray(a, float), np.asarray(b, float), rtol=2e-6,
                               atol=2e-6 * scale)


def check_heartbeats(hbs: list[dict], duration_s: float, sysid: int) -> None:
    # 1 Hz ticks from the bridge's start, which is less than 1 s into the recording.
    assert math.floor(duration_s - 1.0) + 1 <= len(hbs) <= math.floor(duration_s) + 1, len(hbs)
    for hb in hbs:
        assert (hb["type"], hb["autopilot"], hb["base_mode"], hb["custom_mode"]) == (18, 8, 0, 0)
        assert hb["system_status"] in (3, 4) and hb["mavlink_version"] == 3
        assert (hb["_src_system"], hb["_src_component"], hb["_protocol"]) == (sysid, 197, 2)
    assert hbs[-1]["system_status"] == 4  # MAV_STATE_ACTIVE while estimates flow


def rate_hz(msgs: list[dict]) -> float:
    """Mean arrival rate over the recording, Hz."""
    t = [m["_rx_s"] for m in msgs]
    return (len(t) - 1) / (t[-1] - t[0])


def median_rate_hz(msgs: list[dict]) -> float:
    """1 / median inter-arrival time, Hz (insensitive to a stall of the shared machine)."""
    return 1.0 / float(np.median(np.diff([m["_rx_s"] for m in msgs])))


# -- outgoing ------------------------------------------------------------------------------

@pytest.mark.processes
def test_odometry_fields_frames_covariance_and_rate():
    duration = 2.5
    res, stats = record({"system_id": 42}, duration)
    msgs = res["messages"]
    check_heartbeats(msgs["HEARTBEAT"], duration, 42)
    odo = msgs["ODOMETRY"]
    assert abs(median_rate_hz(odo) - 30.0) <= 3.0, median_rate_hz(odo)
    # An estimate tick sends, finds no newer estimate (stale: the 200 Hz feeder starved) or
    # is missed (the sender thread woke past the next deadline). Those two stay below a
    # tenth of the run's 30 Hz ticks, and every tick that sent reached the receiver
    # (loopback UDP drops nothing at 30 Hz): the span between the first and the last
    # arrival holds floor(30 span) ticks at least (less one for the arrival jitter at
    # either end), of which only the not-sent ones may be absent.
    not_sent = stats["estimate_missed_ticks"] + stats.get("tx_estimate_stale", 0)
    assert not_sent <= 0.1 * 30.0 * duration, stats
    span_s = odo[-1]["_rx_s"] - odo[0]["_rx_s"]
    assert len(odo) >= math.floor(30.0 * span_s) - not_sent, (len(odo), span_s, stats)
    assert rate_hz(odo) <= 33.0, rate_hz(odo)  # never faster than the schedule
    stamps = np.diff([m["time_usec"] for m in odo]) * 1e-6
    assert abs(np.median(stamps) - 1 / 30) < 0.1 / 30
    for m in odo:
        t = m["time_usec"] * 1e-6
        e = est_at(t)
        assert (m["frame_id"], m["child_frame_id"]) == (1, 12)  # LOCAL_NED, BODY_FRD
        assert (m["_src_system"], m["_src_component"], m["_protocol"]) == (42, 197, 2)
        close32([m["x"], m["y"], m["z"]], e.p_n, 10)
        q = np.array(m["q"])  # [w, x, y, z], body to NED
        C = Rotation.from_quat([q[1], q[2], q[3], q[0]]).as_matrix()
        close32(C, C_nb_at(t))
        close32([m["vx"], m["vy"], m["vz"]], C_nb_at(t).T @ e.v_n)  # child frame = body
        close32([m["rollspeed"], m["pitchspeed"], m["yawspeed"]], e.w_ib_b)
        pose = unpack21(m["pose_covariance"])
        close32(pose[:3, :3], P_POS)
        assert np.all(pose[:3, 3:] == 0.0)
        np.testing.assert_allclose(pose[3:, 3:], euler_cov_fd(t), rtol=1e-5, atol=1e-9)
        vel = unpack21(m["velocity_covariance"])
        S = np.array([[0, -e.v_n[2], e.v_n[1]], [e.v_n[2], 0, -e.v_n[0]],
                      [-e.v_n[1], e.v_n[0], 0]])
        C_bn = C_nb_at(t).T
        # The reference is rotated at the message's whole-microsecond stamp, the bridge's at
        # the estimate's exact time: at 0.2 rad/s of yaw that half microsecond turns the
        # matrix by 1e-7 rad, an absolute error that scales with its largest element (0.24),
        # as does float32 rounding. The off-diagonal terms (5e-4) are held to that scale.
        vel_ref = C_bn @ (P_VEL + S @ P_ATT @ S.T) @ C_bn.T
        close32(vel[:3, :3], vel_ref, np.abs(vel_ref).max())
        close32(vel[3:, 3:], P_W, 1e-6)
        assert m["reset_counter"] == (300 + int(t)) % 256
        assert m["estimator_type"] == 3 and m["quality"] == 90
    assert stats["tx_odometry"] >= len(odo)


def test_send_now_does_not_wait_for_the_tick():
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    sink.settimeout(0.5)
    parser = mavlink2.MAVLink(None)
    cfg = BridgeConfig(url=f"udpout:127.0.0.1:{sink.getsockname()[1]}", rate_hz=0.2)
    latencies = []
    with MavlinkBridge(cfg) as bridge:
        # The first estimate tick (at start, with no estimate yet) has passed; the next is
        # 5 s away, so every ODOMETRY below is one sent at once.
        wait_until(lambda: bridge.stats().get("tx_estimate_stale", 0) >= 1, 5.0,
                   "the bridge's first estimate tick")
        for k in range(20):
            t0 = time.perf_counter()
            bridge.submit(est_at(10.0 + k), send_now=True)
            odo = []
            while not odo:
                odo = [m for m in parser.parse_buffer(sink.recv(65535)) or []
                       if m.get_type() == "ODOMETRY"]
            latencies.append(time.perf_counter() - t0)
            assert odo[0].time_usec == (10 + k) * 1_000_000
        stats = bridge.stats()
    sink.close()
    assert stats["tx_odometry"] == 20
    assert np.median(latencies) < 0.005, latencies


@pytest.mark.processes
def test_vision_position_estimate_fields():
    res, _ = record({"message": "vision_position_estimate"}, 1.5)
    vpe = res["messages"]["VISION_POSITION_ESTIMATE"]
    assert len(vpe) > 30
    for m in vpe:
        t = m["usec"] * 1e-6
        e = est_at(t)
        close32([m["x"], m["y"], m["z"]], e.p_n, 10)
        roll, pitch, yaw = euler_at(t)
        close32([m["roll"], m["pitch"]], [roll, pitch])
        assert math.remainder(m["yaw"] - yaw, 2 * math.pi) == pytest.approx(0.0, abs=2e-6)
        cov = unpack21(m["covariance"])
        close32(cov[:3, :3], P_POS)
        np.testing.assert_allclose(cov[3:, 3:], euler_cov_fd(t), rtol=1e-5, atol=1e-9)
        assert m["reset_counter"] == (300 + int(t)) % 256


@pytest.mark.processes
def test_gps_input_fields():
    res, _ = record({"message": "gps_input", "origin_lla": ORIGIN, "geoid_undulation_m": 47.0,
                     "rate_hz": 10.0}, 1.5)
    gps = res["messages"]["GPS_INPUT"]
    assert len(gps) >= 10
    origin = Origin(*ORIGIN)
    epoch = None
    for m in gps:
        t = m["time_usec"] * 1e-6
        e = est_at(t)
        lat, lon, h = origin.n_to_lla(e.p_n)
        assert abs(m["lat"] - math.degrees(lat) * 1e7) <= 1
        assert abs(m["lon"] - math.degrees(lon) * 1e7) <= 1
        assert m["alt"] == pytest.approx(h - 47.0, abs=1e-4)
        assert m["fix_type"] == 3 and m["ignore_flags"] == 6
        assert m["hdop"] == 65535.0 and m["vdop"] == 65535.0
        assert m["horiz_accuracy"] == pytest.approx(
            math.sqrt(np.linalg.eigvalsh(P_POS[:2, :2])[-1]), rel=1e-6)
        assert m["vert_accuracy"] == pytest.approx(math.sqrt(P_POS[2, 2]), rel=1e-6)
        C_local_n = C_ne_at(lat, lon) @ origin.C_ne.T  # n to the local NED at the vehicle
        close32([m["vn"], m["ve"], m["vd"]], C_local_n @ e.v_n, 1)
        assert m["yaw"] == round(math.degrees(euler_at(t)[2]) * 100) % 36000
        gps_s = m["time_week"] * 604800 + m["time_week_ms"] * 1e-3
        # GPS time minus the message's swarm time is the same constant (epoch + leap seconds)
        epoch = gps_s - t if epoch is None else epoch
        assert gps_s - t == pytest.approx(epoch, abs=2e-3)
    assert epoch + 315964800 - 18 == pytest.approx(time.time() - 100.0, abs=5.0)


# -- incoming: a fake autopilot's IMU stream -----------------------------------------------

def run_autopilot(scenario: str, duration_s: float, offset_s: float, *extra: str, **cfg_kw):
    port = free_udp_port()
    epoch = time.time() - 50.0
    cfg = BridgeConfig(url=f"udpin:127.0.0.1:{port}", epoch_unix_s=epoch, **cfg_kw)
    with MavlinkBridge(cfg) as bridge:
        with mavlink_peer("fake_autopilot.py", "--url", f"udpout:127.0.0.1:{port}", "--scenario",
                  scenario, "--duration", str(duration_s), "--epoch", repr(epoch),
                  "--clock-offset-s", repr(offset_s), *extra) as proc:
            sent = peer_report(proc)
        samples = []
        t_last_sent = sent["sent"][-1][0]

        def last_sample_in() -> bool:
            samples.extend(bridge.drain_imu())
            return bool(samples) and abs(samples[-1].t + offset_s - t_last_sent) < 1e-3

        # The autopilot's last message is its last IMU sample: with it, everything is in.
        wait_until(last_sample_in, 5.0, "the autopilot's last IMU sample at the bridge")
        stats = bridge.stats()
        att = bridge.latest_attitude
        poses = bridge.drain_poses()
    return sent, samples, stats, att, poses


def match_samples(sent: dict, samples, offset_s: float) -> np.ndarray:
    """Every received sample, mapped back to autopilot time, must be a sent one."""
    table = np.array(sent["sent"])
    for s in samples:
        k = int(np.argmin(np.abs(table[:, 0] - (s.t + offset_s))))
        assert abs(table[k, 0] - (s.t + offset_s)) < 1e-3  # time mapping error < 1 ms
        np.testing.assert_allclose(s.w_ib_b, table[k, 1:4], atol=1e-6)
        np.testing.assert_allclose(s.f_b, table[k, 4:7], rtol=1e-6)
    return table


@pytest.mark.processes
@pytest.mark.parametrize("offset_s", [1234.5678])
def test_stationary_imu_stream_is_si_on_swarm_clock(offset_s):
    sent, samples, stats, att, _ = run_autopilot("stationary", 2.0, offset_s)
    assert stats["timesync_synced"]
    assert stats["timesync_offset_s"] == pytest.approx(offset_s, abs=1e-3)
    table = match_samples(sent, samples, offset_s)
    # Samples are dropped only until TIMESYNC has synced: from the first one delivered on,
    # every sample sent arrives, once and in order.
    k = [int(np.argmin(np.abs(table[:, 0] - (s.t + offset_s)))) for s in samples]
    assert k == list(range(k[0], len(table)))
    # Sync takes 5 exchanges at the bridge's 10 Hz TIMESYNC rate from the autopilot's first
    # datagram (0.5 s, plus up to one 0.1 s tick of phase and 0.2 s of round trips kept).
    assert table[k[0], 0] - table[0, 0] <= 0.8, table[k[0], 0] - table[0, 0]
    assert stats["rx_imu"] == len(samples)
    f = np.array([s.f_b for s in samples])
    np.testing.assert_allclose(f.mean(axis=0), [0, 0, -9.80665], atol=1e-6)
    np.testing.assert_allclose(att.q_nb, [1, 0, 0, 0], atol=1e-7)
    dt = np.diff([s.t for s in samples])
    assert np.median(dt) == pytest.approx(1 / 200, rel=0.1)


@pytest.mark.processes
def test_turn_imu_stream_drives_an_ins():
    offset_s = -20.25
    sent, samples, stats, _, _ = run_autopilot("turn", 2.5, offset_s)
    match_samples(sent, samples, offset_s)
    assert len(samples) > 250
    r, v = sent["r_rad_s"], sent["v_m_s"]

    def yaw_true(t_swarm: float) -> float:
        return r * (t_swarm + offset_s - sent["t0_ap"])

    # the lead's INS/EKF, started on the truth at the first delivered sample
    s0 = samples[0]
    ekf = InsEkf(imu=ImuSpec.adis16488(), origin_lla=ORIGIN)
    psi0 = yaw_true(s0.t)
    ekf.initialize(s0.t, [0.0, 0.0, 0.0], [v * math.cos(psi0), v * math.sin(psi0), 0.0],
                   euler_to_quat(0.0, 0.0, psi0))
    for s in samples:
        ekf.propagate(s.t, s.w_ib_b, s.f_b)
    # The fake autopilot models a flat, non-rotating Earth with g = 9.80665 m/s^2; the
    # INS uses WGS84 gravity (9.813 at 52 deg) and the Earth rate: over 3 s that is
    # < 0.02 m/s, < 0.03 m and < 2e-4 rad of model difference.
    psi = yaw_true(samples[-1].t)
    yaw_err = math.remainder(quat_to_euler(ekf.q_nb)[2] - psi, 2 * math.pi)
    assert abs(yaw_err) < 2e-3
    np.testing.assert_allclose(ekf.v_n, [v * math.cos(psi), v * math.sin(psi), 0.0], atol=0.05)
    p_true = (v / r) * np.array([math.sin(psi) - math.sin(psi0), math.cos(psi0) - math.cos(psi),
                                 0.0])
    np.testing.assert_allclose(ekf.p_n, p_true, atol=0.05)


@pytest.mark.processes
def test_rover_pose_from_global_position_int_and_attitude():
    offset_s = 77.0
    sent, _, stats, _, poses = run_autopilot(
        "turn", 2.0, offset_s, "--position-rate", "10", "--origin", *map(str, ORIGIN),
        "--geoid-m", "47.0", origin_lla=ORIGIN, geoid_undulation_m=47.0,
        pose_source="global_position_int")
    assert len(poses) >= 8, stats
    r, v = sent["r_rad_s"], sent["v_m_s"]
    for p in poses:
        psi = r * (p.t + offset_s - sent["t0_ap"])
        p_true = [v / r * math.sin(psi), v / r * (1 - math.cos(psi)), -2.0]
        np.testing.assert_allclose(p.p_n, p_true, atol=0.02)  # degE7, mm, 1 ms stamps
        np.testing.assert_allclose(p.v_n, [v * math.cos(psi), v * math.sin(psi), 0.0], atol=0.01)
        yaw_err = math.remainder(quat_to_euler(p.q_nb)[2] - psi, 2 * math.pi)
        assert abs(yaw_err) < 2e-3


# -- signing and bad input -----------------------------------------------------------------

def signed_peer(port: int) -> tuple[socket.socket, mavlink2.MAVLink]:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(0.05)
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    return sock, mav


def replies(sock: socket.socket, parser: mavlink2.MAVLink, wait_s: float, kind: str) -> list:
    """Messages of ``kind`` received within ``wait_s`` (TIMESYNC: responses only)."""
    return [m for _, m in mavlink_received(sock, parser, wait_s)
            if m.get_type() == kind and not (kind == "TIMESYNC" and m.tc1 == 0)]


def resign_crc(frame: bytearray, crc_extra: int) -> bytearray:
    """Recompute the CRC of a (modified) v2 frame, leaving the signature as it was."""
    plen = frame[1]
    body_end = 10 + plen
    crc = mavlink2.x25crc(bytes(frame[1:body_end]))
    crc.accumulate(bytes([crc_extra]))
    frame[body_end:body_end + 2] = crc.crc.to_bytes(2, "little")
    return frame


@pytest.mark.processes
def test_signed_round_trip_with_receiver_process(tmp_path):
    key_file = tmp_path / "key.hex"
    key_file.write_text(KEY.hex() + "\n")
    res, _ = record({"key_file": str(key_file)}, 1.5, "--key-file", str(key_file),
                    "--require-signed")
    msgs = res["messages"]
    assert len(msgs["ODOMETRY"]) > 30 and msgs["HEARTBEAT"]
    assert all(m["_signed"] for kind in msgs.values() for m in kind)
    wrong = tmp_path / "wrong.bin"
    wrong.write_bytes(bytes(32))
    res, _ = record({"key_file": str(key_file)}, 1.0, "--key-file", str(wrong),
                    "--require-signed")
    assert res["messages"] == {} and res["counts"]["bad_data"] > 20


def test_unsigned_tampered_and_replayed_frames_are_rejected(tmp_path):
    key_file = tmp_path / "key.bin"
    key_file.write_bytes(KEY)
    port = free_udp_port()
    cfg = BridgeConfig(url=f"udpin:127.0.0.1:{port}", key_file=str(key_file))
    sock, mav = signed_peer(port)
    parser = mavlink2.MAVLink(None)
    apply_signing(parser, KEY, sign_outgoing=False, require_signed=True)
    with MavlinkBridge(cfg) as bridge:
        dest = ("127.0.0.1", port)
        # unsigned TIMESYNC request: must be ignored
        sock.sendto(mav.timesync_encode(0, 111).pack(mav), dest)
        # signed, then tampered (ts1 changed, CRC recomputed, signature kept)
        apply_signing(mav, KEY, sign_outgoing=True, require_signed=True)
        tampered = bytearray(mav.timesync_encode(0, 222).pack(mav))
        tampered[18] ^= 0x01  # inside ts1 (payload offset 8)
        sock.sendto(bytes(resign_crc(tampered, mavlink2.MAVLink_timesync_message.crc_extra)),
                    dest)
        assert replies(sock, parser, 0.5, "TIMESYNC") == []
        good = mav.timesync_encode(0, 333).pack(mav)
        sock.sendto(good, dest)
        got = replies(sock, parser, 0.5, "TIMESYNC")
        assert [m.ts1 for m in got] == [333] and got[0].get_signed()
        sock.sendto(good, dest)  # replay of an accepted frame
        assert replies(sock, parser, 0.5, "TIMESYNC") == []
        stats = bridge.stats()
    sock.close()
    assert stats["rx_bad_signature"] == 3
    assert stats["tx_timesync_reply"] == 1


def test_random_bytes_never_stop_the_bridge():
    port = free_udp_port()
    cfg = BridgeConfig(url=f"udpin:127.0.0.1:{port}")
    sock, mav = signed_peer(port)
    rng = np.random.default_rng(7)
    parser = mavlink2.MAVLink(None)
    with MavlinkBridge(cfg) as bridge:
        dest = ("127.0.0.1", port)
        for k in range(600):
            n = int(rng.integers(1, 300))
            data = bytearray(rng.integers(0, 256, size=n, dtype=np.uint8).tobytes())
            if k % 3 == 0:
                data[0] = 0xFD  # looks like a MAVLink 2 frame start
            if k % 5 == 0:
                data[0:10] = bytes([0xFD, 9, 0, 0, 0, 1, 1, 0x10, 0x27, 0])  # msgid 10000
            sock.sendto(bytes(data), dest)
        # a real frame of an id the common dialect does not know (unknown, skipped)
        sock.sendto(bytes([0xFD, 1, 0, 0, 0, 1, 1, 0x60, 0xEA, 0, 0, 0, 0]), dest)
        # Let the bridge work through the burst first (on a loaded machine the socket's
        # receive buffer overflows and the kernel drops datagrams, the request among them):
        # until its bad-input counters have stood still for 0.2 s. The kernel may drop some
        # of the burst, so no count of them is known to wait for.
        seen = {"counts": None, "since": time.monotonic()}

        def burst_handled() -> bool:
            now = (bridge.stats()["rx_bad_data"], bridge.stats()["rx_unknown"])
            if now != seen["counts"]:
                seen.update(counts=now, since=time.monotonic())
            return time.monotonic() - seen["since"] >= 0.2

        wait_until(burst_handled, 10.0, "the bridge to work through 600 random datagrams")
        # truncated frame, then a valid request: must still be answered
        sock.sendto(mav.timesync_encode(0, 1).pack(mav)[:7], dest)
        sock.sendto(mav.timesync_encode(0, 4242).pack(mav), dest)
        got = replies(sock, parser, 1.0, "TIMESYNC")
        hb = replies(sock, parser, 1.5, "HEARTBEAT")
        stats = bridge.stats()
    sock.close()
    # Both threads live on: the receiver answers the request, the sender heartbeats.
    assert 4242 in [m.ts1 for m in got]
    assert hb, "heartbeats stopped"
    assert stats["rx_bad_data"] > 100 and stats["rx_unknown"] >= 1


def _odometry_cases():
    rng = np.random.default_rng(11)
    for k in range(300):
        e = rng.uniform([-3.1, -1.5, -3.1], [3.1, 1.5, 3.1])
        a = rng.normal(size=(3, 3))
        P = a @ a.T + 0.1 * np.eye(3)
        est = NavEstimate(float(rng.uniform(0.0, 1e5)), rng.normal(size=3) * 100.0,
                          rng.normal(size=3) * 10.0, euler_to_quat(*e), rng.normal(size=3),
                          10.0 ** rng.uniform(-4, 2) * P, 10.0 ** rng.uniform(-4, 0) * P,
                          1e-5 * P, 1e-8 * P, int(rng.integers(0, 1000)),
                          "laser" if k % 5 else "none", float(rng.uniform(0.0, 8.0)))
        yield mm.odometry_fields(est, frame_id=(1, 20)[k % 2], estimator_type=k % 3,
                                 coast_limit_s=5.0)
    # Payloads ending in zero bytes (quality, estimator, reset, frames 0 ... all 0), which
    # MAVLink 2 cuts; all-zero keeps one byte.
    f = mm.odometry_fields(est_at(1.0), estimator_type=0)
    yield {**f, "quality": 0}
    yield {**f, "quality": 0, "reset_counter": 0, "velocity_covariance": [0.0] * 21}
    yield {k: ([0.0] * len(v) if isinstance(v, list) else 0) for k, v in f.items()}


def test_send_odometry_writes_the_bytes_pymavlink_packs():
    """`MavlinkLink.send_odometry` = ``send(tx.odometry_encode(**f))``, byte for byte."""
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    sink.settimeout(2.0)
    with MavlinkLink(f"udpout:127.0.0.1:{sink.getsockname()[1]}", 42, 197) as link:
        for i, f in enumerate(_odometry_cases()):
            link.tx.seq = seq = (i * 37) % 256
            link.send_odometry(f)
            ours = sink.recv(65535)
            assert link.tx.seq == (seq + 1) % 256
            link.tx.seq = seq
            link.send(link.tx.odometry_encode(**f))
            assert ours == sink.recv(65535), f"case {i}"
        assert link.tx.total_packets_sent == 2 * (i + 1)
    sink.close()


def test_send_odometry_on_a_signed_link_is_signed():
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    sink.settimeout(2.0)
    rx = mavlink2.MAVLink(None)
    apply_signing(rx, KEY, sign_outgoing=False, require_signed=True)
    with MavlinkLink(f"udpout:127.0.0.1:{sink.getsockname()[1]}", 1, 197, key=KEY) as link:
        link.send_odometry(mm.odometry_fields(est_at(1.0)))
        msgs = rx.parse_buffer(sink.recv(65535))
    sink.close()
    assert [m.get_type() for m in msgs] == ["ODOMETRY"] and msgs[0]._signed
