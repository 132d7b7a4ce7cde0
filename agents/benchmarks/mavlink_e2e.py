"""End-to-end ``fix_to_mavlink``: a fix published on Zenoh by this process -> fused in a
real ``agent uav`` process -> its ODOMETRY received back here over UDP loopback.

The agent flies paper_circle's ``uav1`` on the wall clock (``--epoch`` given, so
no agreement wait) with its ``[uav.mavlink]`` link sending to a socket of this
process at 1 Hz, so nearly every ODOMETRY that comes back within a fix's window
is the one its fusion triggered. The fixes are the truth of the scenario at the
instant of the put (laser, from ``ugv1``, whose liveliness token this process
holds, as the laser source wants), paced under the source's rate limit.

Latency is the receive instant of the ODOMETRY minus the instant just before
the fix's put, both on this process's monotonic clock; it includes the
MAVLink send and the UDP hop back, so it slightly overstates the design's
"published -> sent". The raw Zenoh reference (`bus.RawLatency`, the
``zenoh_raw_latency_p50`` of the bus rows) is measured in blocks interleaved
with the fix blocks, so both see the same machine load, and the target is the
ratio of the two. ``fix_to_mavlink_agent_cpu_idle`` is the agent process's CPU
(user + system, % of one core) over `IDLE_S` of its loop with no fix coming.
"""

from __future__ import annotations

import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np
import zenoh
from pymavlink.dialects.v20 import common as mavlink2

from swarm_relnav.bus import RelnavBus, zenoh_config
from swarm_relnav.wire import RelativeFix

from . import Benchmark, Row
from .bus import LATENCY_BLOCK, RawLatency

SCENARIO = "paper_circle"
AGENT_ID = "uav1"
UGV_ID = "ugv1"
ROUNDS = 4
FIXES_PER_ROUND = 80
PERIOD_S = 0.03          # 33 Hz: under the laser source's 40 Hz rate limit
WINDOW_S = 0.05          # an ODOMETRY later than this after the put is not counted
WARMUP = 10              # first fixes: the aiding switch to laser, caches
IDLE_S = 5.0
START_TIMEOUT_S = 60.0


def _free_port(kind=socket.SOCK_STREAM) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _cpu_s(pid: int) -> float:
    """User + system CPU time of process ``pid`` so far, s (Linux /proc)."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class _Agent:
    """``agent uav`` as a child process, stopped by its pid (SIGTERM, then SIGKILL)."""

    def __init__(self, endpoint: str, udp_port: int, epoch: float) -> None:
        link = f'{{ url = "udpout:127.0.0.1:{udp_port}", rate_hz = 1.0 }}'
        self.stderr = tempfile.TemporaryFile(mode="w+")
        self.p = subprocess.Popen(
            [sys.executable, "-m", "agents", "agent", "uav", "--id", AGENT_ID, "--scenario",
             SCENARIO, "--epoch", f"{epoch:.6f}", "--mode", "peer", "--connect", endpoint,
             "--set", f"uav.{AGENT_ID}.mavlink={link}"],
            stdout=subprocess.DEVNULL, stderr=self.stderr)

    def failed(self, what: str) -> RuntimeError:
        self.stderr.seek(0)
        tail = self.stderr.read()[-1500:]
        return RuntimeError(f"fix_to_mavlink: {what}; agent status {self.p.poll()}, "
                            f"stderr: {tail}")

    def stop(self) -> None:
        if self.p.poll() is None:
            self.p.send_signal(signal.SIGTERM)
            try:
                self.p.wait(10.0)
            except subprocess.TimeoutExpired:
                self.p.kill()
                self.p.wait()
        self.stderr.close()


def _drain(udp: socket.socket) -> None:
    udp.settimeout(0.0)
    try:
        while True:
            udp.recv(65535)
    except BlockingIOError:
        pass


def _odometry_after(udp: socket.socket, mav, t_put: float) -> float | None:
    """Receive instant of the first ODOMETRY within `WINDOW_S` of ``t_put``, or None."""
    deadline = t_put + WINDOW_S
    while (left := deadline - time.monotonic()) > 0:
        udp.settimeout(left)
        try:
            data = udp.recv(65535)
        except TimeoutError:
            return None
        t_rx = time.monotonic()
        if any(m.get_type() == "ODOMETRY" for m in mav.parse_buffer(data) or []):
            return t_rx
    return None


def _run() -> list[Row]:
    from agents.scenario import load_scenario
    from agents.world import World

    sc = load_scenario(SCENARIO)
    traj = World(sc, sc.seed).uav_traj[AGENT_ID]
    ep = f"tcp/127.0.0.1:{_free_port()}"
    udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    udp.bind(("127.0.0.1", 0))
    mav = mavlink2.MAVLink(None)
    epoch = time.time()

    def fix(seq: int) -> RelativeFix:
        t = time.time() - epoch
        p_n = traj.p_n(t)
        return RelativeFix(UGV_ID, seq, t, "laser", AGENT_ID, p_n, np.eye(3) * 1e-4, p_n,
                           np.zeros(3), 10, 1, 0.9, "model")

    lat: list[float] = []
    sent = 0
    with zenoh.open(zenoh_config("peer", listen=[ep])) as session, RelnavBus(session) as bus:
        bus.declare_alive("ugv", UGV_ID)
        agent = _Agent(ep, udp.getsockname()[1], epoch)
        try:
            if not bus.wait_matched(fix(0), START_TIMEOUT_S):
                raise agent.failed("the agent's fix subscription never matched")
            cpu0, wall0 = _cpu_s(agent.p.pid), time.monotonic()
            time.sleep(IDLE_S)
            idle = (_cpu_s(agent.p.pid) - cpu0) / (time.monotonic() - wall0) * 100.0
            with RawLatency(session, ep, "raw") as raw:
                for _ in range(ROUNDS):
                    raw.block(LATENCY_BLOCK)
                    for _ in range(FIXES_PER_ROUND):
                        f = fix(sent)
                        _drain(udp)
                        t_put = time.monotonic()
                        bus.publish_fix(f)
                        t_rx = _odometry_after(udp, mav, t_put)
                        if t_rx is not None and sent >= WARMUP:
                            lat.append(t_rx - t_put)
                        sent += 1
                        time.sleep(max(0.0, t_put + PERIOD_S - time.monotonic()))
                raw.finish()
            if agent.p.poll() is not None:
                raise agent.failed("the agent ended during the benchmark")
        finally:
            agent.stop()
            udp.close()
    if not lat:
        raise RuntimeError("fix_to_mavlink: no ODOMETRY came back")
    raw_row = raw.row()
    p50 = statistics.median(lat) * 1e3
    p99 = float(np.percentile(lat, 99)) * 1e3
    ratio = p50 / raw_row.value
    return [raw_row,
            Row("fix_to_mavlink_p50", p50, "ms", f"<= 4x raw ({4 * raw_row.value:.3f})",
                ratio <= 4.0),
            Row("fix_to_mavlink_p99", p99, "ms", "<= 5 ms", p99 <= 5.0),
            Row("fix_to_mavlink_vs_raw", ratio, "x raw p50", "<= 4", ratio <= 4.0),
            Row("fix_to_mavlink_answered", len(lat) / (sent - WARMUP), "fraction", "", None),
            Row("fix_to_mavlink_agent_cpu_idle", idle, "% of a core", "", None)]


def benchmarks() -> list[Benchmark]:
    return [Benchmark("fix_to_mavlink", _run)]
