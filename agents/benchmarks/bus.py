"""Bus benchmarks: wire codec speed, fix latency against raw zenoh, sustained fix rate.

The latency and throughput rows use two processes over loopback TCP: this one
publishes, ``agents/benchmarks/_bus_peer.py`` subscribes. Both run on one
machine, so their CLOCK_MONOTONIC (``time.monotonic``) agree and one-way
latency is receive time minus the send time carried in the message. Each
process opens one Zenoh session and runs a `RelnavBus` over it; the raw rows
and the control key use that same session directly, so raw and bus samples
share one link.
"""

from __future__ import annotations

import json
import socket
import statistics
import struct
import subprocess
import sys
import time

import numpy as np
import zenoh

from agents.benchmarks import Benchmark, Row, per_call_s
from swarm_relnav.bus import RelnavBus, fix_key, zenoh_config
from swarm_relnav.wire import RelativeFix, decode, encode

LATENCY_ROUNDS = 4        # alternate raw and bus blocks so both see the same machine load
LATENCY_BLOCK = 250       # messages per block
LATENCY_PERIOD_S = 0.002  # paced, so latency is measured without queueing
THROUGHPUT_S = 3.0


def _fix(seq: int, t: float) -> RelativeFix:
    return RelativeFix("ugv1", seq, t, "laser", "uav1", np.array([8.0, 0.1, -5.0]),
                       np.diag([0.01, 0.02, 0.03]), np.array([8.0, 0.1, -4.5]),
                       np.array([0.0, 0.0, -0.5]), 14, 3, 0.8, "centroid")


def _wire_encode_decode() -> list[Row]:
    fix = _fix(7, 12.5)
    s = per_call_s(lambda: decode(encode(fix), RelativeFix), calls=2000)
    return [Row("wire_encode_decode", s * 1e6, "µs", "< 100 µs", s < 100e-6)]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class _Peer:
    """The subscriber process; always stopped, even when the benchmark fails."""

    def __init__(self, mode: str, endpoint: str) -> None:
        self.p = subprocess.Popen([sys.executable, "-m", "agents.benchmarks._bus_peer", mode,
                                   endpoint], stdout=subprocess.PIPE, text=True)

    def __enter__(self) -> _Peer:
        if self.p.stdout.readline().strip() != "ready":
            self.__exit__()
            raise RuntimeError("bus benchmark peer did not start")
        return self

    def result(self, timeout_s: float = 60.0) -> dict:
        out, _ = self.p.communicate(timeout=timeout_s)
        lines = out.strip().splitlines()
        if self.p.returncode != 0 or not lines:
            raise RuntimeError(f"bus benchmark peer failed with status {self.p.returncode}")
        return json.loads(lines[-1])

    def __exit__(self, *exc) -> None:
        if self.p.poll() is None:
            self.p.kill()
        self.p.wait()


def _wait_matched(session: zenoh.Session, key: str, timeout_s: float = 10.0) -> None:
    pub = session.declare_publisher(key)
    deadline = time.monotonic() + timeout_s
    while not pub.matching_status.matching:
        if time.monotonic() > deadline:
            raise RuntimeError(f"no subscriber matched {key}")
        time.sleep(0.01)
    pub.undeclare()


def _done(session: zenoh.Session) -> None:
    # Same priority as fixes, so "done" cannot overtake the last fixes in another queue.
    time.sleep(0.2)
    session.put("bench/ctl", b"done", priority=zenoh.Priority.REAL_TIME)


def _pct(x: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(x), q))


def _latencies_ms(sent: dict[int, float], received: dict[str, float]) -> list[float]:
    return [(t - sent[int(i)]) * 1e3 for i, t in received.items()]


class RawLatency:
    """Raw zenoh-python put -> callback latency, in blocks a caller interleaves with its own.

    ``session`` puts samples on ``bench/raw`` (express, as long as a fix, a uint64 index
    first) every `LATENCY_PERIOD_S`; a `_bus_peer` process connected to ``endpoint``
    stamps its callback. The clock starts right before ``Publisher.put``. ``mode`` is the
    peer's: ``"latency"`` also takes `RelnavBus` fixes, ``"raw"`` only the raw samples.
    """

    def __init__(self, session: zenoh.Session, endpoint: str, mode: str = "raw") -> None:
        self.session = session
        self.sent: dict[int, float] = {}
        self._pad = bytes(len(encode(_fix(0, 0.0))) - 8)
        self._peer = _Peer(mode, endpoint)
        self._pub: zenoh.Publisher | None = None

    def __enter__(self) -> RawLatency:
        self._peer.__enter__()
        try:
            for k in ("bench/raw", "bench/ctl"):
                _wait_matched(self.session, k)
            self._pub = self.session.declare_publisher("bench/raw", express=True)
        except BaseException:
            self._peer.__exit__()
            raise
        return self

    def block(self, n: int) -> None:
        """Put ``n`` raw samples, paced."""
        for i in range(len(self.sent), len(self.sent) + n):
            payload = struct.pack("<Q", i) + self._pad
            self.sent[i] = time.monotonic()
            self._pub.put(payload)
            time.sleep(LATENCY_PERIOD_S)

    def finish(self) -> dict:
        """Stop the peer; its result (``raw_rx`` and, in ``latency`` mode, the fixes')."""
        _done(self.session)
        self.result = self._peer.result()
        return self.result

    def latencies_ms(self) -> list[float]:
        """Per raw sample received, put -> callback, ms (after `finish`)."""
        return _latencies_ms(self.sent, self.result["raw_rx"])

    def row(self) -> Row:
        """``zenoh_raw_latency_p50``, the reference of the latency targets of the same run."""
        return Row("zenoh_raw_latency_p50", statistics.median(self.latencies_ms()), "ms", "",
                   None)

    def __exit__(self, *exc) -> None:
        if self._pub is not None:
            self._pub.undeclare()
        self._peer.__exit__()


def _bus_latency() -> list[Row]:
    """One-way put -> decoded latency, fixes through RelnavBus vs raw zenoh puts, interleaved.

    The clock starts right before the put (``publish_fix``, ``Publisher.put``), after
    the message is built; it stops when the subscriber has the decoded fix (its
    ``Received.t_rx``), or for raw zenoh when the callback starts.
    """
    ep = f"tcp/127.0.0.1:{_free_port()}"
    conf = zenoh_config("peer", listen=[ep])
    key = fix_key("laser", "ugv1", "uav1")
    bus_sent: dict[int, float] = {}
    with zenoh.open(conf) as session, RelnavBus(session) as bus, \
            RawLatency(session, ep, "latency") as raw:
        _wait_matched(session, key)
        for r in range(LATENCY_ROUNDS):
            raw.block(LATENCY_BLOCK)
            for seq in range(r * LATENCY_BLOCK, (r + 1) * LATENCY_BLOCK):
                fix = _fix(seq, time.monotonic())
                bus_sent[seq] = time.monotonic()
                bus.publish_fix(fix)
                time.sleep(LATENCY_PERIOD_S)
        res = raw.finish()
    raw_row = raw.row()
    bus_ms = _latencies_ms(bus_sent, res["decoded"])
    p50, p99 = _pct(bus_ms, 50), _pct(bus_ms, 99)
    complete = len(bus_ms) == len(bus_sent) and res["lost"] == 0
    return [
        raw_row,
        Row("bus_latency_p50", p50, "ms", f"<= 2x raw ({2 * raw_row.value:.3f})",
            complete and p50 <= 2 * raw_row.value),
        Row("bus_latency_p99", p99, "ms", "", None),
        Row("bus_consumer_latency_p50", _pct(_latencies_ms(bus_sent, res["consumed"]), 50),
            "ms", "", None),
    ]


def _bus_throughput() -> list[Row]:
    ep = f"tcp/127.0.0.1:{_free_port()}"
    conf = zenoh_config("peer", listen=[ep])
    with zenoh.open(conf) as session, RelnavBus(session) as bus, \
            _Peer("throughput", ep) as peer:
        _wait_matched(session, fix_key("laser", "ugv1", "uav1"))
        _wait_matched(session, "bench/ctl")
        seq = 0
        deadline = time.monotonic() + THROUGHPUT_S
        while time.monotonic() < deadline:
            bus.publish_fix(_fix(seq, 0.0))
            seq += 1
        _done(session)
        res = peer.result()
    span_s = res["last_s"] - res["first_s"]
    rate = (res["delivered"] - 1) / span_s if span_s > 0 else 0.0
    lossless = res["delivered"] == seq and res["lost"] == 0 and res["queue_dropped"] == 0
    return [Row("bus_throughput", rate, "fix/s", "no loss", lossless)]


def benchmarks() -> list[Benchmark]:
    return [
        Benchmark("wire_encode_decode", _wire_encode_decode),
        Benchmark("bus_latency", _bus_latency),
        Benchmark("bus_throughput", _bus_throughput),
    ]
