"""Link probes: which other sessions of the swarm this session hears.

A probe named NAME puts an empty sample on ``relnav/SWARM/probe/NAME`` when
told to `send`, and records the names of the probes it hears from other
sessions. A process that opens several sessions (the swarm simulator) probes
until every session heard every other: then the links are up and the
subscriptions declared before that are matched across them.
"""

from __future__ import annotations

import threading

import zenoh

from .keys import probe_key, probe_subscription_key

__all__ = ["LinkProbe"]


class LinkProbe:
    """One session's probe; `close` it when the links are up."""

    def __init__(self, session: zenoh.Session, swarm: str, name: str) -> None:
        self.name = name
        self._session = session
        self._key = probe_key(name, swarm)
        self._lock = threading.Lock()
        self._heard: set[str] = set()
        self._sub: zenoh.Subscriber | None = session.declare_subscriber(
            probe_subscription_key(swarm), self._on_sample)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        # On a Zenoh thread: bookkeeping only.
        name = str(sample.key_expr).rsplit("/", 1)[-1]
        if name != self.name:
            with self._lock:
                self._heard.add(name)

    def send(self) -> None:
        """Announce this session to every session that listens."""
        self._session.put(self._key, b"")

    def heard(self) -> set[str]:
        """Names of the other sessions' probes heard so far."""
        with self._lock:
            return set(self._heard)

    def close(self) -> None:
        """Undeclare the probe's subscriber (again: nothing)."""
        if self._sub is not None:
            self._sub.undeclare()
            self._sub = None
