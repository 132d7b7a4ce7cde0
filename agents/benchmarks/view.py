"""Live-view benchmark: Zenoh sample to the Foxglove WebSocket server (``view``'s bridge).

One process: a publishing session and the bridge's session, peers on loopback. The
publisher sends swarm_large-like traffic (a UAV state and a laser fix per tick, paced) and
the bridge (`agents.viz.bridge.ZenohBridge`) forwards each message to a WebSocket server
and an MCAP writer on one sink, so every log call encodes and hands the message on. The
row is the bridge's own figure: from the sample's arrival (decoded, queued) to the return
of its last log call. Skipped when the Foxglove SDK is not installed.
"""

from __future__ import annotations

import socket
import tempfile
import time
from pathlib import Path

import numpy as np

from agents.benchmarks import Benchmark, Row
from swarm_relnav.bus import RelnavBus, zenoh_config
from swarm_relnav.sim.metrics import LatencyStats
from swarm_relnav.wire import NavState, RelativeFix

TICKS = 1000
PERIOD_S = 0.002          # 1000 messages/s, paced by sleeping so the bridge thread gets the GIL
TARGET_MS = 2.0


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _view_latency() -> list[Row]:
    try:
        import foxglove
    except ImportError:
        return []
    from agents.viz.bridge import ZenohBridge
    from agents.viz.observer import JSON_SCHEMAS, VizObserver
    from agents.viz.sink import FoxgloveSink

    port = _free_port()
    sink = FoxgloveSink(JSON_SCHEMAS)
    server = foxglove.start_server(port=0, context=sink.context)
    with tempfile.TemporaryDirectory() as tmp, \
            RelnavBus.open(zenoh_config(mode="peer", listen=[f"tcp/127.0.0.1:{port}"]),
                           clock=time.perf_counter) as view_bus, \
            RelnavBus.open(zenoh_config(mode="peer",
                                        connect=[f"tcp/127.0.0.1:{port}"])) as pub:
        writer = foxglove.open_mcap(Path(tmp) / "bench.mcap", context=sink.context)
        bridge = ZenohBridge(view_bus, VizObserver(sink))
        deadline = time.monotonic() + 10.0
        while bridge.forwarded == 0:              # links up: the first sample got through
            if time.monotonic() > deadline:
                raise RuntimeError("view benchmark: no sample reached the bridge in 10 s")
            pub.publish(_state(0, 0.0))
            time.sleep(0.01)
        bridge.latency = LatencyStats()
        n0 = bridge.forwarded
        t_next = time.perf_counter()
        for k in range(1, TICKS + 1):
            t = k * 0.01
            pub.publish(_state(k, t))
            pub.publish(_fix(k, t))
            t_next += PERIOD_S
            time.sleep(max(0.0, t_next - time.perf_counter()))
        deadline = time.monotonic() + 10.0
        while bridge.forwarded - n0 < 2 * TICKS and time.monotonic() < deadline:
            time.sleep(0.01)
        bridge.close()
        writer.close()
    server.stop()
    sink.close()
    p50 = bridge.latency.p50_ms()
    lost = 2 * TICKS - (bridge.forwarded - n0)
    return [Row("view_latency_p50", p50, "ms", f"<= {TARGET_MS:g} ms, {lost} lost",
                p50 <= TARGET_MS and lost == 0),
            Row("view_latency_p99", bridge.latency.p99_ms(), "ms", "", None)]


def _state(seq: int, t: float) -> NavState:
    return NavState("uav1", seq, t, "uav", np.array([t, 1.0, -10.0]), np.array([1.0, 0, 0]),
                    np.array([1.0, 0.0, 0.0, 0.0]), np.array([0.1, 0.1, 0.2]), "radio")


def _fix(seq: int, t: float) -> RelativeFix:
    return RelativeFix("ugv1", seq, t, "laser", "uav1", np.array([t, 1.0, -10.0]),
                       np.diag([0.01, 0.02, 0.03]), np.array([8.0, 0.1, -4.5]),
                       np.array([0.0, 0.0, -0.5]), 14, 3, 0.8, "centroid")


def benchmarks() -> list[Benchmark]:
    return [Benchmark("view_latency", _view_latency)]
