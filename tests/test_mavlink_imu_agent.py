"""The UAV agent on its autopilot's IMU (``imu = "mavlink"``): a fake autopilot process
streams HIGHRES_IMU at 200 Hz over UDP loopback and the agent's INS/EKF follows it."""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest

from agents.mavlink_imu import MavlinkImu
from agents.realtime import RealtimeLoop, SwarmClock
from agents.scenario import load_scenario
from agents.uav import UavAgent
from agents.world import World
from swarm_relnav.bus import RelnavBus, zenoh_config
from swarm_relnav.mavlink import BridgeConfig, MavlinkBridge
from tests.conftest import free_udp_port, mavlink_peer, peer_report, wait_until

pytestmark = pytest.mark.processes


def test_uav_agent_integrates_the_autopilots_imu():
    # paper_circle's UAV sits on the ground until 10 s: a stationary autopilot is its truth.
    sc = load_scenario("paper_circle")
    world = World(sc, 1)
    port = free_udp_port()
    offset_s = 37.5
    swarm_clock = SwarmClock(time.time())
    bridge = MavlinkBridge(BridgeConfig(url=f"udpin:127.0.0.1:{port}",
                                        epoch_unix_s=swarm_clock.epoch_unix_s),
                           clock_s=swarm_clock.now).start()
    bus = RelnavBus.open(zenoh_config(mode="peer"))
    try:
        imu = MavlinkImu(bridge)
        uav = UavAgent(sc.uavs[0], sc, world, bus, 1, clock=swarm_clock.now, mavlink=bridge,
                       imu_source=imu)
        p0 = uav.ekf.p_n
        with mavlink_peer("fake_autopilot.py", "--url", f"udpout:127.0.0.1:{port}",
                          "--scenario", "stationary", "--duration", "4.0", "--epoch",
                          repr(swarm_clock.epoch_unix_s), "--clock-offset-s",
                          repr(offset_s)) as proc:
            # The agent on its real-time loop (as `swarm-relnav agent` runs it) while the
            # autopilot streams.
            t_end_s = math.ceil((swarm_clock.now() + 4.0) / sc.step_s) * sc.step_s
            RealtimeLoop(uav.step, swarm_clock, sc.step_s, t_end_s, threading.Event()).run()
            sent = peer_report(proc)
        table = np.array(sent["sent"])
        t_last_s = table[-1, 0] - offset_s   # the last sample, on the swarm clock

        def integrated_all() -> bool:
            uav.step(swarm_clock.now())
            return uav.ekf.t >= t_last_s - 1e-3

        wait_until(integrated_all, 5.0, "the agent to integrate the autopilot's last sample")
        stats = bridge.stats()
    finally:
        bus.close()
        bridge.stop()
    print("integrated", imu.samples, "skipped", imu.skipped, "ekf.t", uav.ekf.t,
          "drift", np.linalg.norm(uav.ekf.p_n - p0), "stats", stats)
    # Every sample the bridge delivered is integrated once; it delivers all but those
    # before TIMESYNC synced (5 exchanges at 10 Hz: under 0.8 s, see test_mavlink_bridge).
    assert imu.samples == stats["rx_imu"] and imu.skipped == 0
    assert imu.samples >= len(table) - 0.8 * 200
    assert uav.ekf.t == pytest.approx(t_last_s, abs=1e-3)   # on the swarm clock
    # At rest with zero-velocity updates: the filter levels its 2-degree initial tilt error
    # (drawn from the scenario) within the 4 s and holds still.
    assert np.linalg.norm(uav.ekf.p_n - p0) < 0.5
    assert np.linalg.norm(uav.ekf.v_n) < 0.05


def test_ugv_agent_takes_its_pose_from_its_autopilot():
    """A rover's autopilot reports GLOBAL_POSITION_INT + ATTITUDE (a 5 m/s turn); the UGV
    agent uses that pose for its fixes' frame chain and in its NavState."""
    from agents.mavlink_imu import MavlinkPose
    from agents.ugv import UgvAgent
    from swarm_relnav.rotation import dcm_to_quat, quat_to_euler

    sc = load_scenario("paper_circle")
    world = World(sc, 1)
    port = free_udp_port()
    epoch = time.time()
    offset_s = 12.0

    def clock():
        return time.time() - epoch

    bridge = MavlinkBridge(BridgeConfig(url=f"udpin:127.0.0.1:{port}", epoch_unix_s=epoch,
                                        pose_source="global_position_int",
                                        origin_lla=sc.origin_lla), clock_s=clock).start()
    bus = RelnavBus.open(zenoh_config(mode="peer"))
    try:
        pose = MavlinkPose(bridge)
        ugv = UgvAgent(sc.ugvs[0], sc, world, bus, 1, pose_source=pose)
        with mavlink_peer("fake_autopilot.py", "--url", f"udpout:127.0.0.1:{port}",
                          "--scenario", "turn", "--duration", "2.5", "--epoch", repr(epoch),
                          "--clock-offset-s", repr(offset_s), "--position-rate", "10",
                          "--origin", *map(str, sc.origin_lla)) as proc:
            # 10 Hz GLOBAL_POSITION_INT over 2.5 s, the first ~0.5 s before TIMESYNC syncs:
            # 15 poses are 1.5 s of the turn.
            wait_until(lambda: bridge.stats().get("rx_pose", 0) >= 15, 10.0,
                       "15 rover poses from the autopilot")
            believed = ugv.believed_pose(clock(), 0.0)
            s = pose.latest      # the sample the rover believed
            sent = peer_report(proc)
    finally:
        bus.close()
        bridge.stop()
    assert pose.samples >= 15 and s is not None
    r, v = sent["r_rad_s"], sent["v_m_s"]
    psi = r * (s.t + offset_s - sent["t0_ap"])
    p_true = [v / r * math.sin(psi), v / r * (1 - math.cos(psi)), -2.0]
    np.testing.assert_allclose(believed.p_b_n, p_true, atol=0.05)
    yaw = quat_to_euler(dcm_to_quat(believed.C_nb))[2]
    assert abs(math.remainder(yaw - psi, 2 * math.pi)) < 5e-3
