"""Zenoh key space → Foxglove channels: the ``view`` command's bridge.

A `RelnavBus` subscription on ``relnav/SWARM/**`` decodes each sample on the Zenoh
thread and puts it in its queue (nothing else happens there: STYLE rule 5); the
bridge's own thread takes the records and hands each message to a `VizObserver`,
which logs it to the WebSocket server. ``latency`` holds, per message, the time from
the sample's arrival (decoded, in the queue) to the return of its last log call
(the message is in the server's send queue of every subscribed client).
"""

from __future__ import annotations

import threading
import time

from swarm_relnav.bus import RelnavBus, swarm_keyexpr
from swarm_relnav.sim.metrics import LatencyStats

from .observer import VizObserver

__all__ = ["ZenohBridge", "QUEUE_LEN"]

#: Samples the subscription holds before it drops the oldest (a full-speed swarm_large
#: delivers a few thousand per second).
QUEUE_LEN = 65536


class ZenohBridge:
    """Forward every decodable swarm message on ``bus`` to ``observer`` on a thread.

    ``bus`` must stamp receive times with ``time.perf_counter`` (its ``clock``).
    Counters: ``forwarded``, ``errors`` (undecodable or on the wrong key, e.g. the
    simulator's handshake probes), ``dropped`` (queue overflow), ``lost`` (gaps in the
    senders' sequence numbers: samples that never arrived).
    """

    def __init__(self, bus: RelnavBus, observer: VizObserver) -> None:
        self.observer = observer
        self.sub = bus.subscribe(swarm_keyexpr(bus.swarm), maxlen=QUEUE_LEN)
        self.latency = LatencyStats()
        self.forwarded = 0
        self.errors = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="relnav-view", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            rec = self.sub.get(timeout=0.1)
            if rec is None:
                continue
            if rec.msg is None:
                self.errors += 1
                continue
            self.observer.published(rec.key, rec.msg)
            self.latency.add(time.perf_counter() - rec.t_rx)
            self.forwarded += 1

    @property
    def dropped(self) -> int:
        return self.sub.dropped

    @property
    def lost(self) -> int:
        return self.sub.seq.lost

    def close(self) -> None:
        """Stop the thread (what is still queued is not forwarded) and the subscription."""
        self._stop.set()
        self._thread.join()
        self.sub.close()
