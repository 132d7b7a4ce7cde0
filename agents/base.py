"""What every agent has: a bus, inboxes, liveliness tokens, Health and a step().

An agent is stepped with ``step(t_end_s)``: it consumes what arrived, runs its
role up to swarm time ``t_end_s`` and publishes. The same object runs inside
the in-process simulator (which steps it on a virtual clock and fills its
inboxes behind a delivery barrier) and alone in a process (stepped by the
wall clock, inboxes drained directly).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass

from swarm_relnav.bus import UNNUMBERED, Received, RelnavBus, Subscription, key_of
from swarm_relnav.wire import Health, Message

__all__ = ["Inbox", "Collected", "Agent", "delivery_order"]

log = logging.getLogger(__name__)


def delivery_order(r: Received) -> tuple:
    """Sort key of a batch: (t, src, seq, key); undecodable samples first."""
    m = r.msg
    if m is None:
        return (float("-inf"), "", -1, r.key)
    return (m.t, m.src, m.seq, r.key)


@dataclass(frozen=True)
class Collected:
    """What one `Inbox.collect` moved into the batch.

    Attributes
    ----------
    received : the samples it took, in the order they were drained.
    missing : the expected ``(key, seq)`` that had not come when it gave up.
    """

    received: list[Received]
    missing: set[tuple[str, int]]


class Inbox:
    """One subscription's deliveries, handed to the agent in a deterministic order.

    In the simulator the runner `collect`s exactly the samples published in a
    phase before the agent runs; standalone, `pull` drains whatever arrived.
    Either way the batch is sorted by (t, src, seq, key), so the agent's
    result does not depend on the order Zenoh's threads delivered it in.
    Standalone, `wait` lets a wall-clock loop sleep until something arrives.
    """

    def __init__(self, sub: Subscription) -> None:
        self.sub = sub
        self._pending: list[Received] = []
        self.managed = False        # True when a runner fills it

    def collect(self, expected: set[tuple[str, int]], timeout_s: float,
                clock: Callable[[], float]) -> Collected:
        """Move samples into the batch until every ``(key, seq)`` in ``expected`` came.

        Gives up after ``timeout_s`` (``missing`` then says what did not come). A
        sample that was missing in an earlier phase and arrives now joins this
        batch without counting for this phase's set.
        """
        missing = set(expected)
        start = len(self._pending)
        deadline = clock() + timeout_s
        polls = 0
        while True:
            for r in self.sub.drain():
                self._pending.append(r)
                if r.msg is not None:
                    missing.discard((r.key, r.msg.seq))
            if not missing or clock() > deadline:
                return Collected(self._pending[start:], missing)
            polls += 1
            # Yield to Zenoh's threads; after a few empty polls, sleep instead of spinning.
            time.sleep(0 if polls < 20 else 5e-5)

    def wait(self, timeout_s: float) -> bool:
        """Standalone: wait up to ``timeout_s`` for a sample (kept for `pull`); True if one came."""
        r = self.sub.get(timeout_s)
        if r is None:
            return False
        self._pending.append(r)
        return True

    def pull(self) -> list[Received]:
        batch = self._pending if self.managed else self._pending + self.sub.drain()
        self._pending = []
        batch.sort(key=delivery_order)
        return batch


class Agent:
    """Base of the UGV, UAV and beacon roles."""

    role = "agent"

    def __init__(self, agent_id: str, bus: RelnavBus, health_period_s: float = 1.0) -> None:
        self.id = agent_id
        self.bus = bus
        self.inboxes: list[Inbox] = []
        self.on_publish: Callable[[str, Message], None] | None = None
        self._health_period_s = health_period_s
        self._health_next_t = 0.0
        self._health_last: dict[str, str] | None = None
        self._bad_senders: set[str] = set()
        self.decode_errors = 0
        self.tokens: list[tuple[str, str]] = []   # (role, id) of every liveliness token held
        self.declare_alive(self.role, agent_id)

    def declare_alive(self, role: str, token_id: str) -> None:
        """Hold the liveliness token ``relnav/SWARM/alive/ROLE/ID`` until the bus closes."""
        self.bus.declare_alive(role, token_id)
        self.tokens.append((role, token_id))

    def inbox(self, *keyexprs: str, expected: type | None = None, maxlen: int = 4096) -> Inbox:
        box = Inbox(self.bus.subscribe(*keyexprs, expected=expected, maxlen=maxlen))
        self.inboxes.append(box)
        return box

    def publish(self, msg: Message) -> Message:
        """Publish ``msg`` (built with any ``seq``: the bus numbers it); returns it as sent."""
        sent = self.bus.publish(msg)
        if self.on_publish is not None:
            self.on_publish(key_of(sent, self.bus.swarm), sent)
        return sent

    def received(self, box: Inbox) -> list:
        """Decoded messages of a batch; decode errors counted and logged once per key."""
        out = []
        for r in box.pull():
            if r.msg is None:
                self.decode_errors += 1
                if r.key not in self._bad_senders:
                    self._bad_senders.add(r.key)
                    log.warning("%s: undecodable message on %s: %s", self.id, r.key, r.error)
                continue
            out.append(r)
        return out

    def health(self) -> dict[str, str]:
        """Subsystem states for the Health message (override)."""
        return {"agent": "ok"}

    def publish_health(self, t: float) -> None:
        """At 1 Hz and whenever a subsystem changes state."""
        h = self.health()
        if t + 1e-9 < self._health_next_t and h == self._health_last:
            return
        self._health_last = h
        self._health_next_t = t + self._health_period_s
        self.publish(Health(self.id, UNNUMBERED, t, dict(h)))

    def step(self, t_end_s: float) -> None:  # pragma: no cover - overridden
        raise TypeError(f"{type(self).__name__} must implement step()")

    def close(self) -> None:
        """Release the agent's own resources (the bus is closed by its owner)."""
