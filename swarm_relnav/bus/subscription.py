"""Typed subscriptions: decode, track sequence numbers, queue the result.

By default a sample is decoded in Zenoh's callback, on Zenoh's thread, so it
is ready the moment it arrives. A ``pull`` subscription leaves the samples in
a Zenoh ring channel and decodes them when the consumer drains: no Python
runs on Zenoh's threads, so a process that hosts many sessions and collects
its samples in batches (the swarm simulator) does not pass the GIL back and
forth once per sample.
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import zenoh

from swarm_relnav.wire import DecodeError, Message, decode, valid_id

from .keys import ROOT, KeySpaceError, parse_key, topic_of
from .queue import DropOldestQueue

__all__ = ["KeyMismatchError", "Received", "SeqTracker", "Subscription", "check_key"]


class KeyMismatchError(DecodeError):
    """A valid message arrived on a key that does not match its type, src, kind or target."""


_PUT = zenoh.SampleKind.PUT
_PULL_POLL_S = 0.001


class _DecodeMemo:
    """Recently decoded payloads, shared by every subscription of the process.

    Messages are immutable (frozen, read-only arrays), so one decoded object
    can serve every subscriber. A process hosting several sessions (the
    swarm simulator: one per agent) receives each payload once per
    subscribing session and would otherwise decode and validate it that many
    times. Only successful decodes are kept; the memo is bounded (LRU).
    """

    def __init__(self, size: int = 512) -> None:
        self._size = size
        self._items: OrderedDict[tuple[bytes, type | None], Message] = OrderedDict()
        self._lock = threading.Lock()

    def decode(self, data: bytes, expected: type | None) -> Message:
        key = (data, expected)
        with self._lock:
            msg = self._items.get(key)
            if msg is not None:
                self._items.move_to_end(key)
                return msg
        msg = decode(data, expected)
        with self._lock:
            self._items[key] = msg
            if len(self._items) > self._size:
                self._items.popitem(last=False)
        return msg


_MEMO = _DecodeMemo()


def check_key(key: str, msg: Message) -> None:
    """Raise `KeyMismatchError` unless ``key`` is the key ``msg`` must be published on.

    That is ``relnav/SWARM/`` + `topic_of` the message (type, src, and for a fix
    kind and target), with SWARM any valid id.
    """
    topic = topic_of(msg)
    root = ROOT + "/"
    if key.startswith(root) and key.endswith("/" + topic):
        if valid_id(key[len(root):len(key) - len(topic) - 1]):
            return
    try:
        parse_key(key)
    except KeySpaceError as exc:
        raise KeyMismatchError(str(exc)) from None
    raise KeyMismatchError(f"key {key!r}: does not match its {type(msg).__name__} "
                           f"(expected {root}SWARM/{topic})")


@dataclass(frozen=True)
class Received:
    """One delivered sample: a message, or the error that stopped its decoding.

    Attributes
    ----------
    key : the sample's key.
    msg : the decoded message, or None if decoding failed.
    error : the `DecodeError` (None if decoded).
    t_rx : bus clock when the sample had been decoded (or failed to), s.
    lost : sequence numbers skipped just before this one (0 if none).
    seq_status : ``"first"``, ``"ok"``, ``"gap"``, ``"duplicate"``, ``"out_of_order"``,
        ``"restart"`` (seq back to 0), or ``"error"``.
    """

    key: str
    msg: Message | None
    error: DecodeError | None
    t_rx: float
    lost: int = 0
    seq_status: str = "ok"


class SeqTracker:
    """Per (sender, key) sequence bookkeeping; not thread-safe (the caller locks).

    At most ``max_streams`` (sender, key) pairs are remembered, the least recently
    seen forgotten first, so a rogue rotating sender ids cannot grow a subscriber's
    memory; a forgotten stream's next message counts as its ``first``.
    """

    def __init__(self, max_streams: int = 512) -> None:
        self._last: OrderedDict[tuple[str, str], int] = OrderedDict()
        self.max_streams = max_streams
        self.lost = 0
        self.duplicates = 0
        self.out_of_order = 0
        self.restarts = 0

    @property
    def streams(self) -> int:
        """Number of (sender, key) pairs remembered (at most ``max_streams``)."""
        return len(self._last)

    def update(self, src: str, key: str, seq: int) -> tuple[str, int]:
        """Record ``seq``; returns (status, number lost before it)."""
        last = self._last.get((src, key))
        if last is None:
            if len(self._last) >= self.max_streams:
                self._last.popitem(last=False)
        else:
            self._last.move_to_end((src, key))
        if last is None:
            self._last[(src, key)] = seq
            return "first", 0
        if seq == last + 1:
            self._last[(src, key)] = seq
            return "ok", 0
        if seq > last + 1:
            self._last[(src, key)] = seq
            gap = seq - last - 1
            self.lost += gap
            return "gap", gap
        if seq == last:
            self.duplicates += 1
            return "duplicate", 0
        if seq == 0:
            self._last[(src, key)] = seq
            self.restarts += 1
            return "restart", 0
        self.out_of_order += 1
        return "out_of_order", 0


class Subscription:
    """Samples on one or more key expressions, decoded into a bounded drop-oldest queue.

    Use `get`/`drain` from the consumer thread. Counters: ``delivered`` (decoded
    and queued), ``decode_errors``, ``dropped`` (queue overflow) and the
    `SeqTracker` fields ``lost``, ``duplicates``, ``out_of_order``, ``restarts``.

    With ``pull`` the samples wait undecoded in one Zenoh ring channel of
    ``maxlen`` per key expression and are decoded by `get`/`drain` (``t_rx``
    is then the time they were drained). The ring channel also drops the
    oldest when full, but that drop is not in ``dropped``: it shows as a
    sequence gap (``lost``) once a later sample of the same sender and key
    arrives.
    """

    def __init__(self, session: zenoh.Session, keyexprs: Sequence[str], *,
                 maxlen: int = 1024, expected: type | None = None,
                 clock: Callable[[], float], check_keys: bool = True,
                 pull: bool = False) -> None:
        self._expected = expected
        self._clock = clock
        self._check_keys = check_keys
        self._lock = threading.Lock()
        self.queue: DropOldestQueue[Received] = DropOldestQueue(maxlen)
        self.seq = SeqTracker()
        self.delivered = 0
        self.decode_errors = 0
        self.keyexprs = tuple(keyexprs)
        self._subs: list[zenoh.Subscriber] = []
        self._pull = pull
        try:
            for k in self.keyexprs:
                handler = zenoh.handlers.RingChannel(maxlen) if pull else self._on_sample
                self._subs.append(session.declare_subscriber(k, handler))
        except zenoh.ZError as exc:
            self.close()
            raise KeySpaceError(f"keyexpr: cannot subscribe to {k!r}: {exc}") from None

    def _on_sample(self, sample: zenoh.Sample) -> None:
        # Runs on a Zenoh thread (or, pulled, the consumer's): decode, bookkeeping,
        # enqueue; never call Zenoh here.
        if sample.kind != _PUT:
            return
        key = str(sample.key_expr)
        try:
            msg = _MEMO.decode(sample.payload.to_bytes(), self._expected)
            if self._check_keys:
                check_key(key, msg)
        except DecodeError as exc:
            with self._lock:
                self.decode_errors += 1
            self.queue.put(Received(key, None, exc, self._clock(), 0, "error"))
            return
        t_rx = self._clock()
        with self._lock:
            status, lost = self.seq.update(msg.src, key, msg.seq)
            self.delivered += 1
        self.queue.put(Received(key, msg, None, t_rx, lost, status))

    def matches(self, key: str) -> bool:
        """True if a sample on the concrete ``key`` reaches this subscription."""
        ke = zenoh.KeyExpr(key)
        return any(zenoh.KeyExpr(e).intersects(ke) for e in self.keyexprs)

    @property
    def dropped(self) -> int:
        return self.queue.dropped

    def _take_pulled(self) -> None:
        """Decode what waits in the ring channels into the queue (pull mode)."""
        for sub in self._subs:
            while (sample := sub.try_recv()) is not None:
                self._on_sample(sample)

    def get(self, timeout: float | None = None) -> Received | None:
        """Next sample, waiting at most ``timeout`` s; None on timeout.

        A pull subscription looks at its channels every millisecond while it waits.
        """
        if not self._pull:
            return self.queue.get(timeout)
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            self._take_pulled()
            item = self.queue.get(0)
            if item is not None or (deadline is not None and time.monotonic() >= deadline):
                return item
            time.sleep(_PULL_POLL_S)

    def drain(self) -> list[Received]:
        """Every queued sample, oldest first, without waiting."""
        if self._pull:
            self._take_pulled()
        return self.queue.drain()

    def close(self) -> None:
        """Undeclare the Zenoh subscribers (not from inside a Zenoh callback)."""
        for sub in self._subs:
            sub.undeclare()
        self._subs = []
