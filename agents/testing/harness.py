"""What the pytest fixtures hand out: an embedded router, a client session with helpers,
and a swarm of agents running in-process on the wall clock (docs/testing.md).

Everything talks real Zenoh over TCP on loopback, multicast scouting off: the router
listens on a free port, every session (the test's, each agent's) is its client.
"""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Callable, Sequence

import numpy as np
import zenoh

from swarm_relnav.bus import UNNUMBERED, RelnavBus, zenoh_config
from swarm_relnav.ekf import EkfConfig
from swarm_relnav.wire import RelativeFix

from ..beacon import BeaconAgent
from ..realtime import RealtimeLoop, SwarmClock
from ..scenario import Scenario, load_scenario
from ..uav import UavAgent
from ..ugv import UgvAgent
from ..world import World

__all__ = ["Router", "RelnavClient", "Swarm", "free_port"]


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Router:
    """A Zenoh router in this process on ``tcp/127.0.0.1:PORT`` (``endpoint``)."""

    def __init__(self) -> None:
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.session = zenoh.open(zenoh_config(mode="router", listen=[self.endpoint]))

    def client_config(self) -> zenoh.Config:
        """A client-mode config connected to this router."""
        return zenoh_config(mode="client", connect=[self.endpoint])

    def close(self) -> None:
        self.session.close()


class RelnavClient:
    """A test's session on the swarm (``bus``: its `RelnavBus`) and the helpers tests need."""

    def __init__(self, bus: RelnavBus) -> None:
        self.bus = bus

    def publish(self, msg):
        """Publish any wire message (the bus numbers it); returns it as sent."""
        return self.bus.publish(msg)

    def publish_fix(self, kind: str, src: str, target: str, t_s: float,
                    p_n: Sequence[float], cov_n: np.ndarray, *,
                    obs_p_n: Sequence[float] = (0.0, 0.0, 0.0), quality: float = 1.0,
                    n_rays: int = 0, n_scans: int = 1, method: str | None = None) -> RelativeFix:
        """Publish a `RelativeFix` of ``kind`` from ``src`` for ``target`` at swarm time
        ``t_s``: position ``p_n`` (m, n frame) with covariance ``cov_n`` (3, 3) m², seen from
        ``obs_p_n`` (m, n); the bus numbers it per key. Returns the fix as sent."""
        p = np.asarray(p_n, dtype=float)
        obs = np.asarray(obs_p_n, dtype=float)
        fix = RelativeFix(src, UNNUMBERED, float(t_s), kind, target, p,
                          np.asarray(cov_n, float), p - obs, obs, n_rays, n_scans, quality, method)
        return self.bus.publish(fix)

    def wait_for(self, keyexpr: str, predicate: Callable[[object], bool] = lambda m: True, *,
                 timeout_s: float = 10.0):
        """The first message on ``keyexpr`` for which ``predicate`` holds, received within
        ``timeout_s`` wall seconds; AssertionError naming the key and the last message seen
        otherwise."""
        sub = self.bus.subscribe(keyexpr)
        last = None
        try:
            deadline = time.monotonic() + timeout_s
            while (left := deadline - time.monotonic()) > 0:
                rec = sub.get(timeout=min(left, 0.1))
                if rec is None or rec.msg is None:
                    continue
                last = rec.msg
                if predicate(rec.msg):
                    return rec.msg
        finally:
            sub.close()
        raise AssertionError(f"no message on {keyexpr} met the condition within {timeout_s:g} s"
                             f" (last seen: {last!r})")

    def collect(self, keyexpr: str, *, duration_s: float | None = None,
                count: int | None = None, timeout_s: float = 30.0) -> list:
        """Messages on ``keyexpr``: for ``duration_s`` wall seconds, or until ``count``
        arrived (AssertionError if not within ``timeout_s``)."""
        if (duration_s is None) == (count is None):
            raise ValueError("collect: give exactly one of duration_s and count")
        sub = self.bus.subscribe(keyexpr)
        got: list = []
        try:
            deadline = time.monotonic() + (duration_s if duration_s is not None else timeout_s)
            while (left := deadline - time.monotonic()) > 0:
                rec = sub.get(timeout=min(left, 0.1))
                if rec is not None and rec.msg is not None:
                    got.append(rec.msg)
                    if count is not None and len(got) >= count:
                        return got
        finally:
            sub.close()
        if count is not None:
            raise AssertionError(f"{len(got)} of {count} messages on {keyexpr} within "
                                 f"{timeout_s:g} s")
        return got

    def close(self) -> None:
        self.bus.close()


class Swarm:
    """A scenario's agents, each with its own client session to ``router``, stepped on the
    wall clock by one thread each (as `swarm-relnav agent` processes would be).

    Parameters
    ----------
    scenario : a `Scenario`, a built-in name or a TOML path.
    ids : the agents to run (default all); leave out the ones the test plays itself.
    seed : random seed (default the scenario's).
    speed : swarm seconds per wall second.
    start_in_s : swarm t = 0 this many wall seconds from now (sessions connect meanwhile).

    Attributes: ``scenario``, ``world`` (its truth, e.g. ``world.uav_traj[id].p_n(t)``),
    ``clock`` (`SwarmClock`: ``clock.now()`` is swarm time), ``agents`` (id → agent).
    """

    def __init__(self, router: Router, scenario: Scenario | str, *,
                 ids: Sequence[str] | None = None, seed: int | None = None,
                 speed: float = 1.0, start_in_s: float = 1.0) -> None:
        sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
        self.scenario = sc
        self.seed = sc.seed if seed is None else seed
        self.world = World(sc, self.seed)
        self.clock = SwarmClock(time.time() + start_in_s, speed)
        self.agents: dict = {}
        self._buses: list[RelnavBus] = []
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        try:
            for spec in (*sc.ugvs, *sc.beacons, *sc.uavs):
                if ids is None or spec.id in ids:
                    self.agents[spec.id] = self._agent(router, spec)
        except BaseException:
            self.close()
            raise
        for agent in self.agents.values():
            wake = agent.fixes.wait if isinstance(agent, UavAgent) else None
            loop = RealtimeLoop(agent.step, self.clock, sc.step_s, sc.duration_s, self._stop,
                                name=agent.id, wait_for_input=wake)
            th = threading.Thread(target=loop.run, name=f"relnav-{agent.id}", daemon=True)
            th.start()
            self._threads.append(th)

    def _agent(self, router: Router, spec):
        sc, w = self.scenario, self.world
        bus = RelnavBus.open(router.client_config(), sc.swarm, clock=self.clock.now)
        self._buses.append(bus)
        if spec in sc.ugvs:
            return UgvAgent(spec, sc, w, bus, self.seed)
        if spec in sc.beacons:
            return BeaconAgent(spec, sc, w, bus, self.seed)
        history_s = EkfConfig().history_s * max(1.0, self.clock.speed)
        return UavAgent(spec, sc, w, bus, self.seed, clock=self.clock.now,
                        ekf_config=EkfConfig(history_s=history_s))

    def uav(self, uav_id: str) -> UavAgent:
        return self.agents[uav_id]

    def truth_p_n(self, uav_id: str, t_s: float) -> np.ndarray:
        """A UAV's true position at swarm time ``t_s``, m, n frame."""
        return self.world.uav_traj[uav_id].p_n(t_s)

    def close(self) -> None:
        """Stop the loops (after their current step), then the agents and sessions."""
        self._stop.set()
        for th in self._threads:
            th.join(timeout=10.0)
        for a in self.agents.values():
            a.close()
        for b in self._buses:
            b.close()
