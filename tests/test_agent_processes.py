"""`swarm-relnav agent`: agents as separate processes on loopback, the swarm epoch, the loop.

Process tests (marked ``processes`` and ``slow``): router + UGV + UAV at
``--speed 5`` on a 30 s paper_circle; SIGINT stops an agent cleanly and its
liveliness token goes; ``--mavlink`` sends HEARTBEAT and ODOMETRY. The epoch
agreement, the wall-clock loop and the argument errors are tested in-process.
"""

from __future__ import annotations

import json
import signal
import socket
import threading
import time

import numpy as np
import pytest

from agents.cli import main as cli_main
from agents.realtime import EpochService, RealtimeLoop, SwarmClock, agree_epoch, query_epochs
from agents.scenario import load_scenario
from agents.world import World
from swarm_relnav.bus import RelnavBus, zenoh_config
from swarm_relnav.wire import RelativeFix
from tests.conftest import (
    AGENT_START_RE,
    AGENTS,
    free_tcp_port,
    free_udp_port,
    mavlink_received,
    short_paper,
    wait_until,
)


# ------------------------------------------------------------------------- processes
class MavlinkSink:
    """A UDP socket on loopback collecting the MAVLink messages sent to it, by a thread."""

    def __init__(self) -> None:
        from pymavlink.dialects.v20 import common as mavlink2

        self.port = free_udp_port()
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", self.port))
        self.sock.settimeout(0.1)
        self.parser = mavlink2.MAVLink(None)
        self.messages: list = []
        self.t_first: float | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data = self.sock.recv(65535)
            except TimeoutError:
                continue
            for m in self.parser.parse_buffer(data) or []:
                if self.t_first is None:
                    self.t_first = time.monotonic()
                self.messages.append(m)

    def of(self, kind: str) -> list:
        return [m for m in self.messages if m.get_type() == kind]

    def close(self) -> float:
        """Stop collecting; returns the wall time since the first message, s."""
        self._stop.set()
        self._thread.join()
        self.sock.close()
        return time.monotonic() - (self.t_first or time.monotonic())


@pytest.mark.processes
@pytest.mark.slow
def test_router_ugv_uav_processes_fly_the_paper_scenario(tmp_path, spawn):
    """Given a router and a UGV and a UAV agent as three processes in client mode at 5x,
    when they run a 30 s paper_circle (seed 3) agreeing on the epoch over Zenoh,
    then the UAV fuses the UGV's laser fixes, its 3D error stays within 1 m,
    and its MAVLink ODOMETRY follows the true flight and counts the aiding jump."""
    sc_path = short_paper(tmp_path, 30.0, seed=3)
    port = free_tcp_port()
    ep = f"tcp/127.0.0.1:{port}"
    out = tmp_path / "out"
    sink = MavlinkSink()
    try:
        router = spawn([*AGENTS, "router", "--listen", ep])
        router.expect(r"^router \S+ listening on")
        common = ["--scenario", str(sc_path), "--speed", "5", "--mode", "client",
                  "--connect", ep, "--start-in", "3", "--out", str(out)]
        ugv = spawn([*AGENTS, "agent", "ugv", "--id", "ugv1", *common])
        uav = spawn([*AGENTS, "agent", "uav", "--id", "uav1", *common,
                     "--mavlink", f"udpout:127.0.0.1:{sink.port}"])
        starts = [ugv.expect(AGENT_START_RE.pattern), uav.expect(AGENT_START_RE.pattern)]
        assert starts[0].group(3) == starts[1].group(3), "agents on different epochs"
        assert sorted(m.group(4).split()[0] for m in starts) == ["adopted", "opened"]
        for pr in (ugv, uav):
            pr.expect(r"done at t=30\.000 s", timeout_s=40.0)
            assert pr.wait(10.0) == 0
    finally:
        sink.close()
    uav_doc = json.loads((out / "metrics-uav1.json").read_text())
    ugv_doc = json.loads((out / "metrics-ugv1.json").read_text())
    u = uav_doc["uavs"]["uav1"]
    published = ugv_doc["ugvs"]["ugv1"]["fixes_published"]
    assert published >= 80          # two plane crossings per circuit, ~5 scans each
    assert u["fixes_fused"]["laser"] >= 0.5 * published
    assert u["pos_err_max_m"] <= 1.0
    assert u["samples"] >= 190      # 10 Hz states over the 20 s of flight
    assert uav_doc["sim_duration_s"] == 30.0 and uav_doc["bus"]["decode_errors"] == 0

    odo = sink.of("ODOMETRY")
    assert len(odo) >= 30 * 5       # 30 Hz over the 6 s run, plus one per fused fix
    world = World(load_scenario(str(sc_path)), 3)
    flying = [m for m in odo if m.time_usec > 11e6]
    assert flying
    err = [float(np.linalg.norm(np.array([m.x, m.y, m.z]) -
                                world.uav_traj["uav1"].p_n(m.time_usec * 1e-6))) for m in flying]
    assert max(err) <= 1.0
    jumps = sum(1 for _, mode in u["aiding_timeline"][1:] if mode != "none")
    assert odo[0].reset_counter == 0 and odo[-1].reset_counter == u["resets"] + jumps >= 1
    assert max(m.quality for m in flying) >= 90 and odo[0].quality == -1


@pytest.mark.processes
@pytest.mark.slow
def test_sigint_stops_an_agent_with_exit_0_and_its_token_goes(spawn):
    """Given a UGV agent in peer mode and a watcher session connected to it,
    when the agent gets SIGINT, then it exits 0 within 5 s and the watcher sees it leave."""
    port = free_tcp_port()
    ep = f"tcp/127.0.0.1:{port}"
    agent = spawn([*AGENTS, "agent", "ugv", "--id", "ugv1", "--scenario", "paper_circle",
                   "--listen", ep, "--epoch", f"{time.time():.3f}"])
    agent.expect(AGENT_START_RE.pattern)
    with RelnavBus.open(zenoh_config("peer", connect=[ep])) as bus:
        watcher = bus.watch_alive()
        ev = watcher.get(timeout=10.0)
        assert ev is not None and (ev.event, ev.role, ev.agent_id) == ("join", "ugv", "ugv1")
        t0 = time.monotonic()
        assert agent.stop(signal.SIGINT, timeout_s=5.0) == 0
        ev = watcher.get(timeout=5.0)
        assert ev is not None and (ev.event, ev.agent_id) == ("leave", "ugv1")
        assert time.monotonic() - t0 < 5.0
    agent.expect(r"agent ugv1 stopped at t=")


@pytest.mark.processes
@pytest.mark.slow
def test_uav_agent_sends_heartbeat_and_odometry_over_mavlink(spawn):
    """Given a UAV agent with --mavlink udpout to a test socket, sitting on the ground
    (paper_circle, t < 10 s, real time), then the socket receives HEARTBEAT from component 197
    and ODOMETRY at about 30 Hz with the UAV's position, unaided quality and no reset."""
    from pymavlink.dialects.v20 import common as mavlink2

    udp = free_udp_port()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", udp))
    sock.settimeout(0.2)
    agent = spawn([*AGENTS, "agent", "uav", "--id", "uav1", "--scenario", "paper_circle",
                   "--listen", f"tcp/127.0.0.1:{free_tcp_port()}", "--epoch",
                   f"{time.time():.3f}", "--mavlink", f"udpout:127.0.0.1:{udp}"])
    try:
        agent.expect(AGENT_START_RE.pattern)
        received = mavlink_received(sock, mavlink2.MAVLink(None), 3.0)
        end = time.monotonic()
        assert agent.stop(signal.SIGINT, timeout_s=5.0) == 0
    finally:
        sock.close()
    hb = [m for _, m in received if m.get_type() == "HEARTBEAT"]
    odo = [m for _, m in received if m.get_type() == "ODOMETRY"]
    t_first = next(t for t, m in received if m.get_type() == "ODOMETRY")
    assert len(hb) >= 2
    assert hb[0].get_srcComponent() == mavlink2.MAV_COMP_ID_VISUAL_INERTIAL_ODOMETRY
    assert hb[0].type == mavlink2.MAV_TYPE_ONBOARD_CONTROLLER
    assert hb[0].autopilot == mavlink2.MAV_AUTOPILOT_INVALID
    rate_hz = (len(odo) - 1) / (end - t_first)
    assert 25.0 <= rate_hz <= 36.0, rate_hz
    times = [m.time_usec for m in odo]
    assert times == sorted(times) and 0 <= times[0] and times[-1] < 10_000_000
    last = odo[-1]
    # On the ground 2 m north of the UGV, 0.125 m up (D = -0.125), aligned to 5 cm.
    assert abs(last.x - 2.0) < 0.3 and abs(last.y) < 0.3 and abs(last.z + 0.125) < 0.3
    assert last.frame_id == mavlink2.MAV_FRAME_LOCAL_NED
    assert last.quality == -1 and last.reset_counter == 0   # no fix: never aided


# ----------------------------------------------------------------- epoch and loop
@pytest.fixture
def two_sessions(peer_buses):
    return tuple(bus.session for bus in peer_buses)


def test_first_agent_opens_the_run_and_the_next_adopts_its_epoch(two_sessions):
    sa, sb = two_sessions
    before = time.time()
    first, svc_a = agree_epoch(sa, "t1", "ugv1", wait_s=0.3, start_in_s=2.0, settle_s=0.1)
    second, svc_b = agree_epoch(sb, "t1", "uav1", wait_s=0.3)
    try:
        assert first.source == "opened the run"
        assert before + 2.0 <= first.epoch_unix_s <= time.time() + 2.0
        assert second == type(first)(first.epoch_unix_s, "adopted from ugv1")
        assert sorted(src for _, src in query_epochs(sb, "t1")) == ["uav1", "ugv1"]
    finally:
        svc_b.close()
        svc_a.close()
    assert query_epochs(sb, "t1", timeout_s=0.3) == []


def test_agents_starting_together_agree_on_the_earlier_offer(two_sessions):
    """Given agent a offering an epoch (nobody answered it), when agent b, which also found
    nobody, offers an earlier one within a's settle window, then a adopts b's."""
    sa, sb = two_sessions
    result = []
    th = threading.Thread(target=lambda: result.append(agree_epoch(
        sa, "t2", "a", wait_s=0.2, start_in_s=5.0, settle_s=0.6)))
    th.start()
    wait_until(lambda: query_epochs(sb, "t2", timeout_s=0.2), 2.0, "agent a's offer on t2")
    offer_b = time.time() + 1.0
    svc_b = EpochService(sb, "t2", "b", offer_b)
    th.join()
    agreed, svc_a = result[0]
    try:
        assert agreed == type(agreed)(offer_b, "adopted from b")
        assert sorted(query_epochs(sb, "t2")) == [(offer_b, "a"), (offer_b, "b")]
    finally:
        svc_a.close()
        svc_b.close()


def test_given_epoch_is_used_and_answered(two_sessions):
    agreed, svc = agree_epoch(two_sessions[0], "t3", "beacon1", given=1797000000.5)
    try:
        assert agreed.source == "given"
        assert query_epochs(two_sessions[1], "t3") == [(1797000000.5, "beacon1")]
    finally:
        svc.close()


def test_late_loop_catches_up_in_chunks_then_runs_on_the_clock():
    """Started 10 s of swarm time late at 10x: chunks of <= 1 s up to now, then steps of
    step_s on time, ending exactly at duration_s."""
    clock = SwarmClock(time.time() - 1.0, speed=10.0)
    stepped = []
    loop = RealtimeLoop(stepped.append, clock, 0.025, 12.0, threading.Event())
    t0 = time.monotonic()
    st = loop.run()
    wall = time.monotonic() - t0
    assert stepped[-1] == pytest.approx(12.0) and st.t_end_s == pytest.approx(12.0)
    assert not st.stopped
    d = [b - a for a, b in zip([0.0, *stepped], stepped, strict=False)]
    assert max(d) <= 1.0 + 1e-9 and min(d) > 0
    assert stepped[9] == pytest.approx(10.0, abs=0.1)     # ten 1 s chunks of catch-up
    assert 0.15 < wall < 0.6                              # the last 2 s at 10x: 0.2 s
    assert st.catchups >= 10 and st.late_start_s >= 9.9


def test_input_between_steps_steps_at_once_off_the_grid():
    """Given a loop with an input wait, when input arrives between two grid steps, then the
    agent is stepped at once to the current swarm time, and the grid steps go on."""
    clock = SwarmClock(time.time(), speed=1.0)
    arrived = threading.Event()
    threading.Timer(0.25, arrived.set).start()

    def wait_for_input(timeout_s: float) -> bool:
        if arrived.wait(timeout_s):
            arrived.clear()
            return True
        return False

    stepped = []
    st = RealtimeLoop(stepped.append, clock, 0.1, 0.5, threading.Event(),
                      wait_for_input=wait_for_input).run()
    off = [t for t in stepped if abs(t / 0.1 - round(t / 0.1)) > 1e-6]
    assert st.input_steps == len(off) == 1
    assert 0.25 <= off[0] < 0.3                        # at the arrival, not at the next step
    assert stepped == sorted(stepped) and stepped[-1] == pytest.approx(0.5)
    assert len(stepped) == 5 + 1


class _LaggingImu:
    """The scenario's simulated IMU, delivered only up to ``limit_s`` (an autopilot's stream
    behind the swarm clock); `wait` reports a raised limit as an arrival."""

    def __init__(self, imu, limit_s: float) -> None:
        self.imu, self.limit_s, self.raised = imu, limit_s, threading.Event()

    def until(self, t_end_s: float):
        return self.imu.until(min(t_end_s, self.limit_s))

    def wait(self, timeout_s: float) -> bool:
        if self.raised.wait(timeout_s):
            self.raised.clear()
            return True
        return False


@pytest.fixture
def uav_on_a_clock(peer_buses):
    """paper_circle's uav1 on bus b with a settable swarm clock and a MAVLink link to a sink;
    bus a holds ugv1's liveliness token (the laser source wants it) and publishes fixes."""
    from pymavlink.dialects.v20 import common as mavlink2

    from agents.uav import UavAgent
    from swarm_relnav.mavlink import BridgeConfig, MavlinkBridge

    a, b = peer_buses
    sc = load_scenario("paper_circle")
    world = World(sc, 1)
    now = [2.0]
    b.clock = lambda: now[0]       # receive stamps in swarm time, as `agent` sets them
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    bridge = MavlinkBridge(BridgeConfig(url=f"udpout:127.0.0.1:{sock.getsockname()[1]}",
                                        rate_hz=1.0), clock_s=lambda: now[0]).start()
    a.declare_alive("ugv", "ugv1")

    def make(imu=None) -> UavAgent:
        uav = UavAgent(sc.uavs[0], sc, world, b, 1, clock=lambda: now[0], mavlink=bridge,
                       imu_source=imu)
        wait_until(lambda: ("ugv", "ugv1") in uav.alive.alive(), 10.0, "ugv1's token")
        return uav

    def fix_at(t: float):
        p = world.uav_traj["uav1"].p_n(t)
        fix = RelativeFix("ugv1", 0, t, "laser", "uav1", p, np.eye(3) * 1e-4, p, np.zeros(3),
                          10, 1, 0.9, "model")
        assert a.wait_matched(fix, 10.0)
        return a.publish_fix(fix)

    def laser_active(uav: UavAgent) -> None:
        """Fixes on the grid from 3.5 s on, until the manager has switched to laser."""
        for k in range(20):
            now[0] = 3.5 + 0.025 * k
            uav.step(now[0])
            fix_at(now[0])
            wait_until(lambda: uav.wait_input(0.1), 10.0, "a fix")
            uav.on_input(now[0])
            if uav.aiding.mode == "laser":
                return
        raise AssertionError("the UAV never took up its laser fixes")

    try:
        yield make, fix_at, laser_active, now, world, sock, mavlink2.MAVLink(None)
    finally:
        bridge.stop()
        sock.close()


def test_uav_fuses_a_fix_on_arrival_and_sends_odometry_at_once(uav_on_a_clock):
    """Given a UAV on laser whose IMU ran to its last step (t = 4.0 s), when a fix measured
    10 ms later arrives at 4.012 s, then on_input fuses it at once without running the IMU
    to now (the filter extrapolates within its tolerance) and the ODOMETRY of that state
    goes out; a fix 30 ms ahead of the IMU runs the IMU only to the first sample within
    tolerance."""
    make, fix_at, laser_active, now, _, sock, parser = uav_on_a_clock
    uav = make()
    laser_active(uav)
    uav.step(4.0)
    mavlink_received(sock, parser, 0.1)
    now[0] = 4.012
    fix_at(4.010)
    wait_until(lambda: uav.wait_input(0.1), 10.0, "the fix")
    uav.on_input(now[0])
    assert [out.action for _, out in uav.fix_outcomes] == ["fused"]
    assert uav.ekf.t == pytest.approx(4.0)
    received = mavlink_received(sock, parser, 0.5)
    assert any(m.get_type() == "ODOMETRY" and m.time_usec == 4_000_000 for _, m in received)

    now[0] = 4.045
    fix_at(4.040)
    wait_until(lambda: uav.wait_input(0.1), 10.0, "the second fix")
    uav.on_input(now[0])
    assert [out.action for _, out in uav.fix_outcomes] == ["fused"]
    tol = uav.ekf.config.future_tolerance_s
    assert 4.040 - tol <= uav.ekf.t + 1e-9 and uav.ekf.t <= 4.040 - tol + 0.005 + 1e-9


def test_uav_waits_on_its_imu_while_a_fix_waits_for_it(uav_on_a_clock):
    """Given a UAV on laser whose IMU source lags the swarm clock (samples only up to 4.0 s
    at 4.1 s), when a fix measured at 4.05 s arrives, then it is held; the agent's wait then returns
    on the IMU's next samples, and the fix is fused once they reach its time."""
    make, fix_at, laser_active, now, world, _, _ = uav_on_a_clock
    imu = _LaggingImu(world.imu("uav1"), 4.0)
    uav = make(imu)
    laser_active(uav)
    uav.step(4.0)
    now[0] = 4.1
    fix_at(4.05)
    wait_until(lambda: uav.wait_input(0.1), 10.0, "the fix")
    uav.on_input(now[0])
    assert uav.fix_outcomes == [] and uav.held_fixes == 1
    assert not uav.wait_input(0.05)            # no IMU sample, no fix: nothing to act on
    imu.limit_s = 4.1
    imu.raised.set()
    assert uav.wait_input(5.0)
    uav.on_input(now[0])
    assert [out.action for _, out in uav.fix_outcomes] == ["fused"] and uav.held_fixes == 0


def test_stop_event_ends_the_loop_before_the_epoch():
    clock = SwarmClock(time.time() + 30.0)
    stop = threading.Event()
    threading.Timer(0.2, stop.set).start()
    stepped = []
    t0 = time.monotonic()
    st = RealtimeLoop(stepped.append, clock, 0.025, 60.0, stop).run()
    assert st.stopped and stepped == [] and time.monotonic() - t0 < 1.0


@pytest.mark.parametrize("argv, message", [
    (["agent", "uav", "--id", "uav9"], "has no agent 'uav9' (agents: ugv1 (ugv), uav1 (uav))"),
    (["agent", "uav", "--id", "ugv1"], "'ugv1' is a ugv in scenario paper_circle, not a uav"),
    (["agent", "ugv", "--id", "ugv1", "--mavlink", "udpout:127.0.0.1:14550"],
     "--mavlink is for the uav role (or a ugv with --pose), not ugv"),
    (["agent", "uav", "--id", "uav1", "--speed", "0"], "--speed must be a finite number > 0"),
    (["agent", "uav", "--id", "uav1", "--scenario", "nope.toml"], "no scenario named"),
    (["agent", "uav", "--id", "uav1", "--mavlink", "foo"], "mavlink url 'foo': expected"),
    (["agent", "beacon", "--id", "beacon1", "--scenario", "leapfrog_fallback", "--listen",
      "tcp/127.0.0.1:0", "--epoch", "1000"], "the 120 s run at speed 1 ended"),
])
def test_bad_command_lines_give_one_line_errors(capsys, argv, message):
    assert cli_main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
