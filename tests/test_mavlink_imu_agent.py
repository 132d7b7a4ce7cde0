"""The UAV agent on its autopilot's IMU (``imu = "mavlink"``): a fake autopilot process
streams HIGHRES_IMU at 200 Hz over UDP loopback and the agent's INS/EKF follows it."""

from __future__ import annotations

import time

import numpy as np
import pytest

from agents.mavlink_imu import MavlinkImu
from agents.scenario import load_scenario
from agents.uav import UavAgent
from agents.world import World
from swarm_relnav.bus import RelnavBus, zenoh_config
from swarm_relnav.mavlink import BridgeConfig, MavlinkBridge
from tests.conftest import free_udp_port
from tests.test_mavlink_bridge import peer, result

pytestmark = pytest.mark.processes


def test_uav_agent_integrates_the_autopilots_imu():
    # paper_circle's UAV sits on the ground until 10 s: a stationary autopilot is its truth.
    sc = load_scenario("paper_circle")
    world = World(sc, 1)
    port = free_udp_port()
    epoch = time.time()

    def clock():
        return time.time() - epoch

    bridge = MavlinkBridge(BridgeConfig(url=f"udpin:127.0.0.1:{port}", epoch_unix_s=epoch),
                           clock_s=clock).start()
    bus = RelnavBus.open(zenoh_config(mode="peer"))
    try:
        imu = MavlinkImu(bridge)
        uav = UavAgent(sc.uavs[0], sc, world, bus, 1, clock=clock, mavlink=bridge,
                       imu_source=imu)
        p0 = uav.ekf.p_n
        with peer("fake_autopilot.py", "--url", f"udpout:127.0.0.1:{port}", "--scenario",
                  "stationary", "--duration", "4.0", "--epoch", repr(epoch),
                  "--clock-offset-s", "37.5") as proc:
            t_end = time.monotonic() + 4.0
            while time.monotonic() < t_end:
                uav.step(clock() - 0.05)
                time.sleep(0.025)
            sent = result(proc)
        uav.step(clock())
    finally:
        bus.close()
        bridge.stop()
    print("integrated", imu.samples, "skipped", imu.skipped, "ekf.t", uav.ekf.t,
          "drift", np.linalg.norm(uav.ekf.p_n - p0), "sent", sorted(sent)[:3])
    assert imu.samples >= 0.7 * 200 * 4.0      # most of the 200 Hz stream (TIMESYNC first)
    assert uav.ekf.t > 3.0                      # on the swarm clock, not the autopilot's
    # At rest with zero-velocity updates: the filter levels its 2-degree initial tilt error
    # (drawn from the scenario) within the 4 s and holds still.
    assert np.linalg.norm(uav.ekf.p_n - p0) < 0.5
    assert np.linalg.norm(uav.ekf.v_n) < 0.05


def test_ugv_agent_takes_its_pose_from_its_autopilot():
    """A rover's autopilot reports GLOBAL_POSITION_INT + ATTITUDE (a 5 m/s turn); the UGV
    agent uses that pose for its fixes' frame chain and in its NavState."""
    import math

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
        with peer("fake_autopilot.py", "--url", f"udpout:127.0.0.1:{port}", "--scenario",
                  "turn", "--duration", "2.5", "--epoch", repr(epoch), "--clock-offset-s",
                  repr(offset_s), "--position-rate", "10", "--origin",
                  *map(str, sc.origin_lla)) as proc:
            time.sleep(2.3)
            believed = ugv.believed_pose(clock(), 0.0)
            s = pose.latest      # the sample the rover believed
            sent = result(proc)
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
