"""`RelnavBus`: the swarm's typed publish/subscribe surface over one `zenoh.Session`.

Quality of service per message type (Zenoh priorities: REAL_TIME is the
highest data priority, BACKGROUND the lowest; each has its own transmission
queue, so a burst of scans never delays a fix):

========  ==================  ==========  =======  ===========================================
type      priority            congestion  express  why
========  ==================  ==========  =======  ===========================================
fix       REAL_TIME           BLOCK       yes      rare (a few Hz per source), small, and each
                                                   one is a scarce measurement for a drifting
                                                   INS: wait briefly rather than lose it
state     REAL_TIME           DROP        yes      10+ Hz and superseded by the next one: a
                                                   late state is worthless, never stall a loop
health    DATA_HIGH           BLOCK       no       1 Hz and on change; a change must arrive
scan      BACKGROUND          DROP        no       bulky (2 kB), optional logging data; may be
                                                   dropped under load, batching is welcome
========  ==================  ==========  =======  ===========================================

``express`` sends the message at once instead of batching it with others. A bus
opened with ``batch=True`` holds every put, in order, until `RelnavBus.flush`, and
then sends them with express off: for a process that publishes a burst and then
waits for all of it (the swarm simulator's delivery barrier), where sending each
message as it is made wakes Zenoh's transmit and routing tasks once per message
and gains nothing.

Sequence numbers. `RelnavBus.publish` numbers every message itself: ``seq`` is
0, 1, 2, ... per key (the key names the sender, so per sender and key, DESIGN
5.4). A message is built with any ``seq`` (`UNNUMBERED` by convention) and
`publish` returns it as sent, with its number.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import zenoh

from swarm_relnav.errors import RelnavError
from swarm_relnav.wire import Health, Message, NavState, RelativeFix, Scan, encode

from .config import zenoh_reason
from .keys import SWARM, alive_key, fix_subscription_keys, key_of, swarm_keyexpr
from .liveliness import LivelinessWatcher
from .probe import LinkProbe
from .subscription import Received, Subscription

__all__ = ["ENCODING", "QOS", "UNNUMBERED", "Qos", "BusError", "BusCounters", "RelnavBus"]

log = logging.getLogger(__name__)

ENCODING = "application/msgpack"

#: The ``seq`` to build a message with: `RelnavBus.publish` gives it its number.
UNNUMBERED = 0
_MATCH_POLL_S = 0.01


@dataclass(frozen=True)
class Qos:
    priority: zenoh.Priority
    congestion_control: zenoh.CongestionControl
    express: bool


QOS: dict[type, Qos] = {
    RelativeFix: Qos(zenoh.Priority.REAL_TIME, zenoh.CongestionControl.BLOCK, True),
    NavState: Qos(zenoh.Priority.REAL_TIME, zenoh.CongestionControl.DROP, True),
    Health: Qos(zenoh.Priority.DATA_HIGH, zenoh.CongestionControl.BLOCK, False),
    Scan: Qos(zenoh.Priority.BACKGROUND, zenoh.CongestionControl.DROP, False),
}


class BusError(RelnavError):
    """Zenoh refused to open a session or to publish; the message says which and why."""


@dataclass(frozen=True)
class BusCounters:
    """Totals over the bus's publishers and subscriptions.

    ``dropped`` counts messages that did not reach the consumer although the
    sender published them: sequence gaps (``lost``) plus queue overflow
    (``queue_dropped``). `metrics` gives the ``"bus"`` block of metrics.json.
    """

    published: int
    delivered: int
    decode_errors: int
    lost: int
    queue_dropped: int
    duplicates: int
    out_of_order: int

    @property
    def dropped(self) -> int:
        return self.lost + self.queue_dropped

    def metrics(self) -> dict[str, int]:
        return {"published": self.published, "delivered": self.delivered,
                "dropped": self.dropped, "decode_errors": self.decode_errors}


def _numbered(msg: Message, seq: int) -> Message:
    """``msg`` with ``seq``: a copy sharing its read-only fields, not validated again.

    The fields were validated when ``msg`` was built and ``seq`` is a count made
    by the bus, so rebuilding the message through its constructor would only
    repeat checks on the publish path.
    """
    if msg.seq == seq:
        return msg
    sent = object.__new__(type(msg))
    sent.__dict__.update(msg.__dict__, seq=seq)
    return sent


class RelnavBus:
    """Typed publishers, subscriptions and liveliness for one swarm over one session.

    Parameters
    ----------
    session : an open `zenoh.Session`.
    swarm : the SWARM key part.
    clock : receive-time source for `Received.t_rx` and `AliveEvent.t_rx`, s
        (pass the agent's swarm clock to measure latency against a message's ``t``).
    owns_session : close ``session`` in `close`.
    batch : hold every put until `flush`, then send with Zenoh's express off (see the
        module docstring).
    pull : make every `subscribe` a pull subscription (`Subscription`): decoded
        when drained, no Python on Zenoh's threads.
    """

    def __init__(self, session: zenoh.Session, swarm: str = SWARM, *,
                 clock: Callable[[], float] = time.time, owns_session: bool = False,
                 batch: bool = False, pull: bool = False) -> None:
        self._batch = batch
        self._pull = pull
        swarm_keyexpr(swarm)          # a bad SWARM fails here, not at the first publish
        self.session = session
        self.swarm = swarm
        self.clock = clock
        self._owns_session = owns_session
        self._lock = threading.Lock()
        self._encoding = zenoh.Encoding(ENCODING)
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._seq: dict[str, int] = {}
        self._subscriptions: list[Subscription] = []
        self._watchers: list[LivelinessWatcher] = []
        self._probes: list[LinkProbe] = []
        self._tokens: dict[str, zenoh.LivelinessToken] = {}
        self._held: list[tuple[str, zenoh.Publisher, bytes]] = []
        self.published = 0

    @classmethod
    def open(cls, config: zenoh.Config, swarm: str = SWARM, *,
             clock: Callable[[], float] = time.time, batch: bool = False,
             pull: bool = False) -> RelnavBus:
        """Open a session from ``config`` (see `zenoh_config`) and own it."""
        try:
            session = zenoh.open(config)
        except zenoh.ZError as exc:
            log.debug("zenoh.open: %s", exc)
            raise BusError(f"cannot open Zenoh session: {zenoh_reason(exc)}") from None
        return cls(session, swarm, clock=clock, owns_session=True, batch=batch, pull=pull)

    def __enter__(self) -> RelnavBus:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _publisher(self, key: str, qos: Qos) -> zenoh.Publisher:
        pub = self._publishers.get(key)  # one dict read: atomic, no lock on the hot path
        if pub is not None:
            return pub
        with self._lock:
            pub = self._publishers.get(key)
            if pub is None:
                pub = self.session.declare_publisher(
                    key, encoding=self._encoding, priority=qos.priority,
                    congestion_control=qos.congestion_control,
                    express=qos.express and not self._batch)
                self._publishers[key] = pub
            return pub

    def publish(self, msg: Message) -> Message:
        """Number ``msg``, encode it and put it on its key with its type's QoS.

        ``seq`` becomes this bus's next number on the key (0, 1, 2, ...), whatever
        ``msg`` was built with. Returns the message as sent; its key is
        ``key_of(sent, bus.swarm)``. A ``batch`` bus sends it at the next `flush`.
        """
        key = key_of(msg, self.swarm)
        with self._lock:
            seq = self._seq.get(key, -1) + 1
            self._seq[key] = seq
        sent = _numbered(msg, seq)
        payload = encode(sent)
        pub = self._publisher(key, QOS[type(msg)])
        if self._batch:
            with self._lock:
                self._held.append((key, pub, payload))
                self.published += 1
            return sent
        _put(key, pub, payload)
        with self._lock:
            self.published += 1
        return sent

    def flush(self) -> int:
        """Send the puts a ``batch`` bus holds, in the order they were published; returns
        how many."""
        with self._lock:
            held, self._held = self._held, []
        for key, pub, payload in held:
            _put(key, pub, payload)
        return len(held)

    def wait_matched(self, msg: Message, timeout_s: float) -> bool:
        """Wait until a subscriber matches the key ``msg`` is published on; False after
        ``timeout_s`` (s).

        Declares that key's publisher (as `publish` does), so the match is the one the
        next ``publish`` of such a message goes through.
        """
        pub = self._publisher(key_of(msg, self.swarm), QOS[type(msg)])
        deadline = time.monotonic() + timeout_s
        while not pub.matching_status.matching:
            if time.monotonic() >= deadline:
                return False
            time.sleep(_MATCH_POLL_S)
        return True

    def publish_fix(self, fix: RelativeFix) -> RelativeFix:
        return self.publish(_typed(fix, RelativeFix))

    def publish_state(self, state: NavState) -> NavState:
        return self.publish(_typed(state, NavState))

    def publish_scan(self, scan: Scan) -> Scan:
        return self.publish(_typed(scan, Scan))

    def publish_health(self, health: Health) -> Health:
        return self.publish(_typed(health, Health))

    def subscribe(self, *keyexprs: str, maxlen: int = 1024, expected: type | None = None,
                  check_keys: bool = True) -> Subscription:
        """Decoded samples of ``keyexprs`` in one bounded queue (see `Subscription`).

        With ``check_keys`` a message whose key does not match its type, src,
        kind or target is reported as a `KeyMismatchError` record.
        """
        sub = Subscription(self.session, keyexprs, maxlen=maxlen, expected=expected,
                           clock=self.clock, check_keys=check_keys, pull=self._pull)
        with self._lock:
            self._subscriptions.append(sub)
        return sub

    def subscribe_fixes(self, target: str, maxlen: int = 1024) -> Subscription:
        """Fixes of every kind and source for ``target`` and for ``unknown``."""
        return self.subscribe(*fix_subscription_keys(target, self.swarm), maxlen=maxlen,
                              expected=RelativeFix)

    def declare_alive(self, role: str, agent_id: str) -> str:
        """Declare this agent's liveliness token; kept until `close`. Returns its key."""
        key = alive_key(role, agent_id, self.swarm)
        with self._lock:
            if key not in self._tokens:
                self._tokens[key] = self.session.liveliness().declare_token(key)
        return key

    def watch_alive(self, role: str | None = None, maxlen: int = 1024) -> LivelinessWatcher:
        """Join/leave events of every agent (or of one role), including those already alive."""
        w = LivelinessWatcher(self.session, self.swarm, role, clock=self.clock, maxlen=maxlen)
        with self._lock:
            self._watchers.append(w)
        return w

    def drain_all(self) -> list[Received]:
        """Every sample queued in every subscription of this bus, without waiting."""
        with self._lock:
            subs = list(self._subscriptions)
        return [r for s in subs for r in s.drain()]

    def probe(self, name: str) -> LinkProbe:
        """A `LinkProbe` named ``name`` on this bus's session; closed with the bus at the latest."""
        p = LinkProbe(self.session, self.swarm, name)
        with self._lock:
            self._probes.append(p)
        return p

    def counters(self) -> BusCounters:
        with self._lock:
            subs = list(self._subscriptions)
            published = self.published
        return BusCounters(
            published=published,
            delivered=sum(s.delivered for s in subs),
            decode_errors=sum(s.decode_errors for s in subs),
            lost=sum(s.seq.lost for s in subs),
            queue_dropped=sum(s.dropped for s in subs),
            duplicates=sum(s.seq.duplicates for s in subs),
            out_of_order=sum(s.seq.out_of_order for s in subs),
        )

    def close(self) -> None:
        """Send what a ``batch`` bus holds, undeclare everything this bus declared, and
        close the session if it owns it."""
        if not self.session.is_closed():
            self.flush()
        with self._lock:
            subs, self._subscriptions = self._subscriptions, []
            watchers, self._watchers = self._watchers, []
            probes, self._probes = self._probes, []
            tokens, self._tokens = list(self._tokens.values()), {}
            pubs, self._publishers = list(self._publishers.values()), {}
        for s in subs:
            s.close()
        for w in watchers:
            w.close()
        for p in probes:
            p.close()
        for t in tokens:
            t.undeclare()
        for p in pubs:
            p.undeclare()
        if self._owns_session and not self.session.is_closed():
            self.session.close()


def _put(key: str, pub: zenoh.Publisher, payload: bytes) -> None:
    try:
        pub.put(payload)
    except zenoh.ZError as exc:
        raise BusError(f"put on {key}: {zenoh_reason(exc)}") from None


def _typed(msg: Message, cls: type) -> Message:
    if type(msg) is not cls:
        raise TypeError(f"msg: expected {cls.__name__}, got {type(msg).__name__}")
    return msg
