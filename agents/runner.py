"""In-process swarm simulator: every agent with its own Zenoh session, one virtual clock.

Determinism. Each simulator step has two phases: the observers (UGVs,
beacons and the radio) publish, then the UAVs. After each phase a delivery
barrier waits until every subscription has received exactly the samples
published in that phase that match it (the runner counts them from the
keys it saw published). Each agent then takes its batch sorted by
(t, src, seq, key). So what an agent sees, and when, is a function of the
scenario and the seed alone, never of thread timing: the same scenario and
seed give the same results bit for bit. Only the wall-clock fields of
metrics.json (``wall_s``, ``realtime_factor``, ``bus.latency_*``) differ.

Sessions. The runner opens one Zenoh router session listening on
``tcp/127.0.0.1:PORT`` (a free port) and every agent's session is a client of
it: one link per agent, so links, transport memory and the router's work
grow with the number of agents, not with its square (a full mesh of N peers
holds N(N-1)/2 links). The router forwards a sample only to the clients
whose subscriptions match it. Before the first step each session exchanges
probe samples with every other through the router until all have arrived
(links up, subscriptions declared). The buses hold their puts and pull
their subscriptions (`RelnavBus` ``batch``, ``pull``): each phase's messages
go out together when the barrier flushes the buses (one wake-up of Zenoh's
transmit and routing tasks per phase, not one per message), and they are
decoded on this thread when the barrier collects them, so Zenoh's threads
never wait for the GIL. The bus latency (``bus.latency_*``) therefore runs
from a publish to the barrier's collection.
"""

from __future__ import annotations

import logging
import socket
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import zenoh

from swarm_relnav.bus import RelnavBus, zenoh_config
from swarm_relnav.bus.config import zenoh_reason
from swarm_relnav.errors import RelnavError
from swarm_relnav.radio import RADIO_KIND
from swarm_relnav.sim.metrics import LatencyStats, UavMetrics, UgvMetrics, build_metrics
from swarm_relnav.sim.trace import TraceWriter
from swarm_relnav.wire import Message, RelativeFix

from .base import Agent, Inbox
from .beacon import BeaconAgent
from .scenario import Scenario
from .scoring import record_scan, record_state
from .tracing import AgentTracer
from .uav import UavAgent
from .ugv import UgvAgent
from .world import World

__all__ = ["SwarmRunner", "RunResult", "SimError", "free_loopback_port"]

log = logging.getLogger(__name__)

_BARRIER_TIMEOUT_S = 5.0
_PORT_ATTEMPTS = 5


class SimError(RelnavError):
    """The simulation could not be set up or run (the message says why)."""


@dataclass
class RunResult:
    metrics: dict
    out_dir: Path | None
    wall_s: float


def free_loopback_port() -> int:
    """A TCP port on 127.0.0.1 that was free when asked (another socket may take it first)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class SwarmRunner:
    """Run one scenario with one seed; see the module docstring."""

    def __init__(self, sc: Scenario, seed: int | None = None, out_dir: str | Path | None = None,
                 *, trace: bool = True, progress=None) -> None:
        self.sc = sc
        self.seed = sc.seed if seed is None else int(seed)
        self.out_dir = Path(out_dir) if out_dir is not None else None
        self.world = World(sc, self.seed)
        self.progress = progress
        # Appended to before run(), e.g. `agents.viz.observer.VizObserver`: told each step's
        # events, begin_step(t), published(key, msg), scanned(ugv, scan, pose),
        # uav_sample(uav, t, p_true_n, nees), fusions(uav).
        self.observers: list = []
        self.router: zenoh.Session | None = None
        self.buses: list[RelnavBus] = []
        self.phase_a: list[Agent] = []
        self.phase_b: list[UavAgent] = []
        self._published: list[tuple[str, int]] = []
        self._pub_time: dict[tuple[str, int], float] = {}
        self._match: dict[str, list[Inbox]] = {}
        self.latency = LatencyStats()
        # (uav id, kind) -> fixes published for it / taken from its fix inbox
        self._fixes_published: dict[tuple[str, str], int] = {}
        self._fixes_received: dict[tuple[str, str], int] = {}
        self._fix_boxes: dict[int, str] = {}
        self.barrier_misses = 0
        self.uav_metrics: dict[str, UavMetrics] = {}
        self.ugv_metrics: dict[str, UgvMetrics] = {}
        self.trace: TraceWriter | None = None
        self.tracer: AgentTracer | None = None
        self.setup_s = 0.0
        if trace and self.out_dir is not None:
            self.out_dir.mkdir(parents=True, exist_ok=True)
            self.trace = TraceWriter(self.out_dir)
            self.tracer = AgentTracer(self.world, self.trace)

    # ------------------------------------------------------------ set-up
    def _open_router(self) -> str:
        """Open the run's router session on a free loopback port; return its endpoint."""
        for attempt in range(1, _PORT_ATTEMPTS + 1):
            # A port found free can be taken before Zenoh binds it: then draw another.
            endpoint = f"tcp/127.0.0.1:{free_loopback_port()}"
            try:
                self.router = zenoh.open(zenoh_config(mode="router", listen=[endpoint]))
                return endpoint
            except zenoh.ZError as exc:
                reason = zenoh_reason(exc)
                if "in use" not in reason or attempt == _PORT_ATTEMPTS:
                    raise SimError(f"cannot open the simulator's Zenoh router on {endpoint}: "
                                   f"{reason}") from None
                log.info("port of %s was taken before Zenoh bound it; drawing another",
                         endpoint)

    def _open_buses(self, n: int) -> None:
        endpoint = self._open_router()
        for _ in range(n):
            self.buses.append(RelnavBus.open(zenoh_config(mode="client", connect=[endpoint]),
                                             self.sc.swarm, clock=time.perf_counter,
                                             batch=True, pull=True))

    def _make_agents(self) -> None:
        sc, w, seed = self.sc, self.world, self.seed
        specs = [*sc.ugvs, *sc.beacons, *sc.uavs]
        self._open_buses(len(specs))
        buses = iter(self.buses)
        for g in sc.ugvs:
            self.phase_a.append(UgvAgent(g, sc, w, next(buses), seed, observer=self.on_scan))
            self.ugv_metrics[g.id] = UgvMetrics()
        for b in sc.beacons:
            self.phase_a.append(BeaconAgent(b, sc, w, next(buses), seed))
        for u in sc.uavs:
            agent = UavAgent(u, sc, w, next(buses), seed, observer=self.on_state)
            self.phase_b.append(agent)
            self.uav_metrics[u.id] = UavMetrics(agent.aiding.config.kinds, agent.aiding.mode)
        self._fix_boxes = {id(u.fixes): u.id for u in self.phase_b}
        for a in self.agents:
            a.on_publish = self._on_publish
            for box in a.inboxes:
                box.managed = True

    def start(self) -> None:
        """Open the router and every agent's session, build the agents, and return once
        every session has heard every other and every UAV has seen every liveliness token
        (what `run` does before its first step)."""
        self._make_agents()
        self._handshake()

    @property
    def agents(self) -> list[Agent]:
        return [*self.phase_a, *self.phase_b]

    def _handshake(self, timeout_s: float = 15.0) -> None:
        """Probe every link both ways; return when each session heard every other."""
        n = len(self.buses)
        if n == 1:
            return
        probes = [bus.probe(f"s{i}") for i, bus in enumerate(self.buses)]
        deadline = time.monotonic() + timeout_s
        while (links := sum(len(p.heard()) for p in probes)) < n * (n - 1):
            if time.monotonic() > deadline:
                raise SimError(f"Zenoh peers on loopback did not all connect within "
                               f"{timeout_s:.0f} s ({links} of {n * (n - 1)} links)")
            for p in probes:
                p.send()
            time.sleep(0.05)
        for p in probes:
            p.close()
        # Every UAV's liveliness watcher has seen every token (each agent's, the radio
        # host's anchor sets) before the first step.
        tokens = {tok for a in self.agents for tok in a.tokens}
        for u in self.phase_b:
            while not tokens <= u.alive.alive():
                if time.monotonic() > deadline:
                    raise SimError(f"{u.id}: liveliness tokens of every agent not seen in time")
                time.sleep(0.01)
        time.sleep(0.05)
        for bus in self.buses:
            bus.drain_all()

    # --------------------------------------------------------- barrier
    def _on_publish(self, key: str, msg: Message) -> None:
        self._published.append((key, msg.seq))
        self._pub_time[(key, msg.seq)] = time.perf_counter()
        if isinstance(msg, RelativeFix):
            k = (msg.target, msg.kind)
            self._fixes_published[k] = self._fixes_published.get(k, 0) + 1
        if self.tracer is not None:
            self.tracer.published(msg)
        for o in self.observers:
            o.published(key, msg)

    def _subscribers(self, key: str) -> list[Inbox]:
        """The inboxes whose subscription matches ``key`` (computed once per key)."""
        boxes = self._match.get(key)
        if boxes is None:
            boxes = self._match[key] = [b for a in self.agents for b in a.inboxes
                                        if b.sub.matches(key)]
        return boxes

    def _barrier(self) -> None:
        for bus in self.buses:
            bus.flush()
        if not self._published:
            return
        expected: dict[int, set[tuple[str, int]]] = {}
        boxes: dict[int, Inbox] = {}
        for key, seq in self._published:
            for box in self._subscribers(key):
                bid = id(box)
                want = expected.get(bid)
                if want is None:
                    want = expected[bid] = set()
                    boxes[bid] = box
                want.add((key, seq))
        for bid, want in expected.items():
            box = boxes[bid]
            got = box.collect(want, _BARRIER_TIMEOUT_S, time.perf_counter)
            if got.missing:
                self.barrier_misses += len(got.missing)
                log.warning("delivery barrier: %d of %d samples missing on %s",
                            len(got.missing), len(want), box.sub.keyexprs)
            uav_id = self._fix_boxes.get(bid)
            for r in got.received:
                if uav_id is not None and r.msg is not None and r.msg.target == uav_id:
                    k = (uav_id, r.msg.kind)
                    self._fixes_received[k] = self._fixes_received.get(k, 0) + 1
                if r.msg is not None:
                    t_pub = self._pub_time.get((r.key, r.msg.seq))
                    if t_pub is not None:
                        self.latency.add(r.t_rx - t_pub)
        self._published.clear()
        self._pub_time.clear()

    # -------------------------------------------------------- observers
    # The agents' observers, bound when `run` builds them: a caller may wrap either one
    # (assign a callable with the same arguments before `run`) to look at a run as it goes.
    def on_scan(self, agent: UgvAgent, scan, pose, fixes: list[RelativeFix],
                per_scan: list[RelativeFix]) -> None:
        """Metrics of the published fixes; hit points of this scan's detections (trace)."""
        record_scan(self.world, self.ugv_metrics[agent.id], self.tracer, self.observers, agent,
                    scan, pose, fixes, per_scan)

    def on_state(self, agent: UavAgent, t: float) -> None:
        """A UAV's state output at ``t``: its errors against truth into metrics and trace."""
        record_state(self.world, self.uav_metrics[agent.id], self.tracer, self.observers, agent, t)

    # ------------------------------------------------------------- run
    def run(self, stop: threading.Event | None = None) -> RunResult:
        """Set up, step to the end (or until ``stop`` is set), and return the metrics.

        ``wall_s`` counts the stepping only; opening the sessions and the
        handshake (``setup_s``, also reported) do not grow with the run. A run
        that ``stop`` ended early has ``sim_duration_s`` the time it reached,
        ``"partial": true`` and ``planned_duration_s``.
        """
        setup0 = time.perf_counter()
        try:
            self.start()
            self.setup_s = time.perf_counter() - setup0
            wall0 = time.perf_counter()
            steps = int(round(self.sc.duration_s / self.sc.step_s))
            t_reached = 0.0
            for k in range(1, steps + 1):
                if stop is not None and stop.is_set():
                    break
                t = k * self.sc.step_s
                for o in self.observers:
                    o.begin_step(t)
                for a in self.phase_a:
                    a.step(t)
                self._barrier()
                for u in self.phase_b:
                    u.step(t)
                    if self.tracer is not None:
                        self.tracer.fusions(u)
                    for o in self.observers:
                        o.fusions(u)
                self._barrier()
                t_reached = t
                if self.progress is not None:
                    self.progress.update(t)
            else:
                t_reached = self.sc.duration_s
            wall = time.perf_counter() - wall0
            doc = self._metrics(wall, t_reached)
        finally:
            self.close()
        return RunResult(doc, self.out_dir, wall)

    def _metrics(self, wall_s: float, t_reached_s: float) -> dict:
        for u in self.phase_b:
            u.count_into(self.uav_metrics[u.id])
        published = sum(b.counters().published for b in self.buses)
        c = [b.counters() for b in self.buses]
        bus = {"published": published, "delivered": sum(x.delivered for x in c),
               "dropped": sum(x.dropped for x in c) + self.barrier_misses,
               "decode_errors": sum(x.decode_errors for x in c),
               "latency_p50_ms": self.latency.p50_ms(), "latency_p99_ms": self.latency.p99_ms()}
        doc = build_metrics(self.sc.name, self.seed, t_reached_s, wall_s,
                            self.uav_metrics, self.ugv_metrics, bus)
        self._add_fix_flow(doc)
        doc["setup_s"] = round(self.setup_s, 3)
        if t_reached_s < self.sc.duration_s:
            doc["partial"] = True
            doc["planned_duration_s"] = self.sc.duration_s
        return doc

    def _add_fix_flow(self, doc: dict) -> None:
        """Per UAV and kind, ``fix_flow``: the fixes due, published, received and fused.

        ``due`` (radio only: the ranging rounds the UAV was a mover of the current leg)
        counts what the radio owed it; ``published`` the fixes any agent sent for it,
        ``received`` those its fix inbox took, ``fused`` those its filter fused. A UAV
        that fused under 95 % of its due radio fixes is logged as a warning.
        """
        due = next((a.radio.due for a in self.phase_a
                    if isinstance(a, BeaconAgent) and a.radio is not None), {})
        for uid, m in doc["uavs"].items():
            kinds = dict.fromkeys([*m["fixes_fused"], *(k for u, k in self._fixes_published
                                                        if u == uid)])
            flow = {}
            for kind in kinds:
                row = {"published": self._fixes_published.get((uid, kind), 0),
                       "received": self._fixes_received.get((uid, kind), 0),
                       "fused": m["fixes_fused"].get(kind, 0)}
                if kind == RADIO_KIND:
                    row = {"due": due.get(uid, 0), **row}
                    if row["fused"] < 0.95 * row["due"]:
                        log.warning("%s: %d of its %d due radio fixes fused (%d published, "
                                    "%d received)", uid, row["fused"], row["due"],
                                    row["published"], row["received"])
                flow[kind] = row
            m["fix_flow"] = flow

    def close(self) -> None:
        for a in self.agents:
            a.close()
        for b in self.buses:
            b.close()
        self.buses = []
        if self.router is not None:
            self.router.close()
            self.router = None
        if self.trace is not None:
            self.trace.close()

