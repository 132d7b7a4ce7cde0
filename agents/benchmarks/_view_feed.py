"""Traffic source of the live-view benchmark (agents/benchmarks/view.py); not a benchmark module.

``python -m agents.benchmarks._view_feed ENDPOINT DURATION_S WARMUP_S`` runs ``swarm_large``
in the simulator at full speed (no pacing, no trace) for DURATION_S simulated seconds and
puts every message an agent publishes, as it is published, on a peer session connected
to ENDPOINT: what a ``view`` linked to the swarm's Zenoh network receives from a swarm
running as fast as this machine runs it. Before the first put it waits until a
subscriber on ENDPOINT matches its keys. At simulated time WARMUP_S it prints
``warm N`` (N: messages put so far) and holds until a ``go`` line on standard input; at
the end it prints one JSON line: ``published`` (all), ``timed`` (after ``go``),
``timed_wall_s`` (wall time from ``go`` to the end) and ``put_s``: [key, seq, time] of
each put after ``go``, the time (CLOCK_MONOTONIC, ``time.perf_counter``, s, which the
processes of this machine share) taken just before the put.
"""

from __future__ import annotations

import json
import sys
import threading
import time

from agents.runner import SwarmRunner
from agents.scenario import load_scenario
from swarm_relnav.bus import RelnavBus, state_key, zenoh_config

SCENARIO = "swarm_large"
MATCH_TIMEOUT_S = 20.0
# A put with congestion control DROP (states, scans) waits this long for room in the
# session's send queue before it is dropped (Zenoh's default: 1 ms). The feed's session
# shares two cores with the simulator's sixteen: descheduled for a millisecond, it would
# drop states that `view` never had a chance to take.
WAIT_BEFORE_DROP = "transport/link/tx/queue/congestion_control/drop/wait_before_drop"
WAIT_BEFORE_DROP_US = 100_000


class Feed:
    """Runner observer: re-puts every published message on ``bus``; holds at ``warmup_s``."""

    def __init__(self, bus: RelnavBus, warmup_s: float) -> None:
        self.bus = bus
        self.warmup_s = warmup_s
        self.warm_count: int | None = None
        self.t_go: float | None = None
        self.put_s: list[tuple[str, int, float]] = []

    def begin_step(self, t_s: float) -> None:
        if self.warm_count is None and t_s >= self.warmup_s:
            self.warm_count = self.bus.published
            print(f"warm {self.warm_count}", flush=True)
            if sys.stdin.readline().strip() != "go":
                raise SystemExit("view feed: expected 'go' on standard input")
            self.t_go = time.perf_counter()

    def published(self, key, msg) -> None:
        t = time.perf_counter()
        sent = self.bus.publish(msg)
        if self.t_go is not None:
            self.put_s.append((key, sent.seq, t))

    def scanned(self, agent, scan, pose) -> None:
        pass

    def uav_sample(self, agent, t_s, p_true_n, nees) -> None:
        pass

    def fusions(self, agent) -> None:
        pass


def _wait_matched(bus: RelnavBus, key: str) -> None:
    pub = bus.session.declare_publisher(key)
    deadline = time.monotonic() + MATCH_TIMEOUT_S
    try:
        while not pub.matching_status.matching:
            if time.monotonic() > deadline:
                raise SystemExit(f"view feed: no subscriber matched {key} in "
                                 f"{MATCH_TIMEOUT_S:g} s")
            time.sleep(0.01)
    finally:
        pub.undeclare()


def main(endpoint: str, duration_s: float, warmup_s: float) -> int:
    sc = load_scenario(SCENARIO).with_duration(duration_s)
    conf = zenoh_config("peer", connect=[endpoint], listen=["tcp/127.0.0.1:0"])
    conf.insert_json5(WAIT_BEFORE_DROP, str(WAIT_BEFORE_DROP_US))
    with RelnavBus.open(conf, sc.swarm) as bus:
        _wait_matched(bus, state_key(sc.uavs[0].id, sc.swarm))
        feed = Feed(bus, warmup_s)
        runner = SwarmRunner(sc, trace=False)
        runner.observers.append(feed)
        runner.run(threading.Event())
        wall_s = time.perf_counter() - feed.t_go
        print(json.dumps({"published": bus.published, "timed": bus.published - feed.warm_count,
                          "timed_wall_s": wall_s, "put_s": feed.put_s}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], float(sys.argv[2]), float(sys.argv[3])))
