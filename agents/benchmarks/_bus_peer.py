"""Second process of the bus benchmarks (agents/benchmarks/bus.py); not a benchmark module.

``python -m agents.benchmarks._bus_peer MODE ENDPOINT`` connects a peer session
to ENDPOINT, subscribes, prints ``ready``, and on the control key's ``done``
prints one JSON line with what it received and exits. Times are this
machine's CLOCK_MONOTONIC (``time.monotonic``), s, which the publishing
process shares.

- ``latency``: for raw zenoh samples on ``bench/raw`` (payload: uint64 index,
  then padding) the callback time per index; for RelnavBus fixes the time
  each was decoded (``Received.t_rx``) and the time the consumer thread took
  it from the queue, per seq.
- ``raw``: only the raw samples' callback times (a benchmark whose fixes go elsewhere).
- ``throughput``: counts of fixes, losses and queue drops, first/last times.
"""

from __future__ import annotations

import json
import struct
import sys
import threading
import time

import zenoh

from swarm_relnav.bus import RelnavBus, zenoh_config

RAW_KEY = "bench/raw"
CTL_KEY = "bench/ctl"
TARGET = "uav1"


def main(mode: str, endpoint: str) -> int:
    done = threading.Event()
    raw_rx: dict[int, float] = {}
    decoded: dict[int, float] = {}
    consumed: dict[int, float] = {}
    times: list[float] = []
    conf = zenoh_config("peer", connect=[endpoint], listen=["tcp/127.0.0.1:0"])
    with zenoh.open(conf) as session, RelnavBus(session, clock=time.monotonic) as bus:
        def on_raw(sample: zenoh.Sample) -> None:
            t = time.monotonic()
            raw_rx[struct.unpack_from("<Q", sample.payload.to_bytes())[0]] = t

        ctl = session.declare_subscriber(CTL_KEY, lambda s: done.set())
        raw = session.declare_subscriber(RAW_KEY, on_raw) if mode != "throughput" else None
        sub = bus.subscribe_fixes(TARGET, maxlen=1_000_000) if mode != "raw" else None
        print("ready", flush=True)
        if sub is None:
            done.wait()
        while sub is not None and (not done.is_set() or len(sub.queue)):
            rec = sub.get(timeout=0.05)
            if rec is None or rec.msg is None:
                continue
            now = time.monotonic()
            if mode == "latency":
                decoded[rec.msg.seq] = rec.t_rx
                consumed[rec.msg.seq] = now
            else:
                times.append(now)
        c = bus.counters()
        ctl.undeclare()
        if raw is not None:
            raw.undeclare()
    out = {"raw_rx": raw_rx, "decoded": decoded, "consumed": consumed,
           "delivered": c.delivered, "lost": c.lost, "queue_dropped": c.queue_dropped,
           "decode_errors": c.decode_errors,
           "first_s": times[0] if times else None, "last_s": times[-1] if times else None}
    print(json.dumps(out), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2]))
