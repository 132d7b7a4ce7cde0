"""Live-view benchmark: ``view`` fed by ``swarm_large`` at the simulator's full speed.

Three processes on loopback. This one is ``view``: the bridge
(`agents.viz.bridge.ZenohBridge` on a peer session listening on a free port), its
`agents.viz.sink.FoxgloveSink` and the Foxglove WebSocket server, as the command builds
them. ``_view_feed`` runs ``swarm_large`` in the simulator with no pacing and puts every
message its agents publish, as they publish it, on a session linked to the bridge.
``_view_client`` is a WebSocket client subscribed to every channel the server advertises.

The feed runs a warm-up (every agent's channels exist, the client has subscribed to all
of them) and holds; then the timed part runs. Rows:

- ``view_swarm_large_p50`` / ``_p99``: per message of the timed part, from its sample
  decoded on Zenoh's thread to the return of its last log call (then it is in the send
  queue of every subscribed client);
- ``view_swarm_large_put_p50`` / ``_p99``: the same end from the feed's put (before the
  sample is sent: Zenoh on both sides, the wait of Zenoh's receiving thread for the
  interpreter, the decoding, the bridge's queue and its log calls);
- ``view_swarm_large_dropped``: messages of the whole run the feed put that the bridge
  did not forward (lost on Zenoh, dropped from the bridge's queue, undecodable), plus
  the messages logged in the timed part that the client did not receive;
- ``view_swarm_large_rate``: the feed's messages per wall second in the timed part.

Skipped when the Foxglove SDK or the ``websockets`` package is not installed.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time

from agents.benchmarks import Benchmark, Row
from swarm_relnav.bus import RelnavBus, zenoh_config
from swarm_relnav.sim.metrics import LatencyStats

TARGET_MS = 2.0
WARMUP_S = 3.0            # simulated s before the timed part
DURATION_S = 63.0         # simulated s of the whole feed run
WAIT_S = 60.0             # deadline of each wait for a step of the run (reached only on a failure)
TAIL_S = 10.0             # after the feed's end: for what is still on its way


def _child(module: str, *args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", f"agents.benchmarks.{module}", *args],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)


def _line(p: subprocess.Popen, what: str) -> str:
    line = p.stdout.readline()
    if not line:
        raise RuntimeError(f"view benchmark: {what}: the child exited ({p.wait()})")
    return line.strip()


def _wait(predicate, what: str | None, timeout_s: float = WAIT_S) -> bool:
    """Poll ``predicate`` until it holds (True) or ``timeout_s`` passed: then raise naming
    ``what``, or return False when ``what`` is None."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            if what is None:
                return False
            raise RuntimeError(f"view benchmark: {what} not within {timeout_s:g} s")
        time.sleep(0.01)
    return True


def _ask(client: subprocess.Popen) -> dict:
    client.stdin.write("count\n")
    client.stdin.flush()
    return json.loads(_line(client, "client count"))


def _stop(p: subprocess.Popen) -> None:
    """End of input ends the client (it closes its WebSocket) and a held feed; then kill."""
    p.stdin.close()
    try:
        p.wait(5.0)
    except subprocess.TimeoutExpired:
        p.kill()
        p.wait()
    p.stdout.close()


def _sent_times(observer_cls):
    """A subclass of `VizObserver` that also keeps, per (key, seq), the time its
    ``published`` returned (``time.perf_counter``, s)."""

    class SentTimes(observer_cls):
        def __init__(self, *args, **kwargs) -> None:
            super().__init__(*args, **kwargs)
            self.sent_s: dict[tuple[str, int], float] = {}

        def published(self, key: str, msg) -> None:
            super().published(key, msg)
            self.sent_s[(key, msg.seq)] = time.perf_counter()

    return SentTimes


def _view_swarm_large() -> list[Row]:
    try:
        import foxglove  # noqa: F401
        import websockets  # noqa: F401
    except ImportError:
        return []
    from agents.runner import free_loopback_port
    from agents.viz.bridge import ZenohBridge
    from agents.viz.observer import JSON_SCHEMAS, VizObserver
    from agents.viz.outputs import start_server
    from agents.viz.sink import FoxgloveSink

    endpoint = f"tcp/127.0.0.1:{free_loopback_port()}"
    sink = FoxgloveSink(JSON_SCHEMAS)
    server = start_server("swarm-relnav view bench", "127.0.0.1", 0, sink.context)
    children: list[subprocess.Popen] = []
    try:
        with RelnavBus.open(zenoh_config(mode="peer", listen=[endpoint]),
                            clock=time.perf_counter) as bus:
            observer = _sent_times(VizObserver)(sink)
            bridge = ZenohBridge(bus, observer)

            def taken() -> int:
                return bridge.forwarded + bridge.errors + bridge.dropped

            feed = _child("_view_feed", endpoint, str(DURATION_S), str(WARMUP_S))
            children.append(feed)
            n_warm = int(_line(feed, "warm-up").removeprefix("warm "))
            _wait(lambda: taken() >= n_warm, "the warm-up's messages in the bridge")
            client = _child("_view_client", f"ws://127.0.0.1:{server.port}")
            children.append(client)
            _wait(lambda: _ask(client)["subscribed"] >= len(sink.topics()),
                  "the client's subscriptions")
            received0 = _ask(client)["received"]
            logged0 = sink.logged
            bridge.latency = LatencyStats()
            feed.stdin.write("go\n")
            feed.stdin.flush()
            done = json.loads(_line(feed, "the feed's end"))
            _wait(lambda: taken() >= done["published"], None, TAIL_S)
            bridge.close()
            logged = sink.logged - logged0
            _wait(lambda: _ask(client)["received"] - received0 >= logged, None, TAIL_S)
            unsent = logged - (_ask(client)["received"] - received0)
    finally:
        for p in children:
            _stop(p)
        server.stop()
        sink.close()
    unsent = max(unsent, 0)
    dropped = done["published"] - bridge.forwarded + unsent
    where = (f"0 (gaps {bridge.lost}, queue {bridge.dropped}, undecodable {bridge.errors}, "
             f"not to the client {unsent})")
    put_to_send = LatencyStats()
    for key, seq, t_put in done["put_s"]:
        t_sent = observer.sent_s.get((key, seq))
        if t_sent is not None:
            put_to_send.add(t_sent - t_put)
    p50 = bridge.latency.p50_ms()
    rate = done["timed"] / done["timed_wall_s"]
    return [Row("view_swarm_large_p50", p50, "ms", f"<= {TARGET_MS:g} ms, 0 dropped",
                p50 <= TARGET_MS and dropped == 0),
            Row("view_swarm_large_p99", bridge.latency.p99_ms(), "ms", "", None),
            Row("view_swarm_large_put_p50", put_to_send.p50_ms(), "ms", "", None),
            Row("view_swarm_large_put_p99", put_to_send.p99_ms(), "ms", "", None),
            Row("view_swarm_large_dropped", float(dropped), "messages", where, dropped == 0),
            Row("view_swarm_large_rate", rate, "msg/s", "the simulator's full speed", None)]


def benchmarks() -> list[Benchmark]:
    return [Benchmark("view_swarm_large", _view_swarm_large)]
