"""The Zenoh options every networked command shares: ``--mode/--connect/--listen/--zenoh-config``.

Usage in a command module::

    def add_arguments(p):
        add_zenoh_arguments(p, connect_timeout=True)
    def run(args):
        bus = open_connected(args, stop)      # None: stopped before it connected

A command given ``--connect`` endpoints that reaches none of them within
``--connect-timeout`` (default 10 s) ends with `NotConnectedError`: it does not
run alone while the user believes it is part of a swarm. A client session cannot open
without its router (Zenoh refuses), so `open_connected` tries again until the timeout;
a peer session opens at once and waits for its first peer or router.
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time

import zenoh

from swarm_relnav.bus import BusError, RelnavBus, zenoh_config

from . import arguments

__all__ = ["CONNECT_TIMEOUT_S", "NotConnectedError", "add_zenoh_arguments", "config_from_args",
           "open_connected", "wait_connected"]

#: Default ``--connect-timeout``, s.
CONNECT_TIMEOUT_S = 10.0
_POLL_S = 0.05
#: Pause between two attempts to open a client session whose router is not up, s.
_CLIENT_RETRY_S = 0.25


class NotConnectedError(BusError):
    """None of the ``--connect`` endpoints was reached within ``--connect-timeout``."""


def add_zenoh_arguments(parser: argparse.ArgumentParser, *, modes: tuple[str, ...] = ("peer",
                        "client"), default_mode: str | None = None,
                        connect_timeout: bool = False) -> None:
    """Add ``--mode``, ``--connect``, ``--listen``, ``--zenoh-config`` and ``--multicast``;
    with ``connect_timeout`` also ``--connect-timeout`` (see `wait_connected`)."""
    g = parser.add_argument_group("zenoh")
    if modes:
        g.add_argument("--mode", choices=modes, default=default_mode,
                       help="session mode (default: the config file's, else peer)")
    g.add_argument("--connect", metavar="EP", action="append", default=[],
                   help="endpoint to connect to, e.g. tcp/192.168.1.10:7447 (repeatable)")
    g.add_argument("--listen", metavar="EP", action="append", default=[],
                   help="endpoint to listen on, e.g. tcp/0.0.0.0:7447 (repeatable)")
    g.add_argument("--zenoh-config", metavar="FILE",
                   help="Zenoh JSON5 configuration file; the options above override it")
    g.add_argument("--multicast", action="store_true",
                   help="enable UDP multicast scouting (off by default)")
    if connect_timeout:
        g.add_argument("--connect-timeout", type=arguments.timeout_s, default=CONNECT_TIMEOUT_S,
                       metavar="S",
                       help="with --connect: fail if no endpoint is reached within S s "
                            f"(default {CONNECT_TIMEOUT_S:g}; 0: wait for ever)")


def config_from_args(args: argparse.Namespace, *, mode: str | None = None) -> zenoh.Config:
    """The `zenoh.Config` the options describe; ``mode`` forces a mode (the router's)."""
    return zenoh_config(
        mode=mode if mode is not None else getattr(args, "mode", None),
        connect=args.connect,
        listen=args.listen,
        config_file=args.zenoh_config,
        multicast=args.multicast,
    )


def _not_reached(args: argparse.Namespace) -> NotConnectedError:
    return NotConnectedError(
        f"--connect {', '.join(args.connect)}: none reached within {args.connect_timeout:g} s "
        "(is the peer or router running? --connect-timeout 0 waits for ever)")


def open_connected(args: argparse.Namespace, stop: threading.Event | None = None,
                   **bus_kwargs) -> RelnavBus | None:
    """A `RelnavBus` on the session the options describe, connected when ``--connect``
    names endpoints (see `wait_connected`); None if ``stop`` was set first.

    In client mode Zenoh refuses to open a session while none of its endpoints answers;
    this tries again every 0.25 s until ``args.connect_timeout`` (0: for ever).
    ``bus_kwargs`` go to `RelnavBus.open` (``swarm``, ``clock``, ...).

    Raises
    ------
    NotConnectedError
        When no endpoint was reached within ``args.connect_timeout`` s.
    BusError
        When the session cannot open for any other reason.
    """
    stop = stop or threading.Event()
    conf = config_from_args(args)
    client = args.connect and json.loads(conf.get_json("mode") or "null") == "client"
    timeout = getattr(args, "connect_timeout", CONNECT_TIMEOUT_S)
    deadline = time.monotonic() + timeout
    said = False
    while True:
        try:
            bus = RelnavBus.open(conf, **bus_kwargs)
            break
        except BusError as exc:
            if not client or "Unable to connect" not in str(exc):
                raise
            if timeout and time.monotonic() >= deadline:
                raise _not_reached(args) from None
            if not said:
                said = True
                _say_waiting(args)
            if stop.wait(_CLIENT_RETRY_S):
                return None
            conf = config_from_args(args)     # a Config is consumed by zenoh.open
    try:
        if wait_connected(bus.session, args, stop):
            return bus
    except BaseException:
        bus.close()
        raise
    bus.close()
    return None


def wait_connected(session: zenoh.Session, args: argparse.Namespace,
                   stop: threading.Event | None = None) -> bool:
    """Wait until ``session`` has a peer or router, if ``args.connect`` names endpoints.

    Returns False if ``stop`` was set first, True otherwise (also at once when
    nothing is to be connected). ``args.connect_timeout`` 0 waits for ever.

    Raises
    ------
    NotConnectedError
        Naming the endpoints, when none was reached within ``args.connect_timeout`` s.
    """
    if not args.connect:
        return True
    stop = stop or threading.Event()
    timeout = args.connect_timeout
    deadline = time.monotonic() + timeout
    said = False
    while not (list(session.info.peers_zid()) or list(session.info.routers_zid())):
        if timeout and time.monotonic() >= deadline:
            raise _not_reached(args)
        if not said:
            said = True
            _say_waiting(args)
        if stop.wait(_POLL_S):
            return False
    return True


def _say_waiting(args: argparse.Namespace) -> None:
    """With ``--connect-timeout 0`` (wait for ever), say on stderr what is awaited, so that
    a run waiting for its router is not silent (callers say it once)."""
    if not getattr(args, "connect_timeout", CONNECT_TIMEOUT_S):
        command = getattr(args, "command", None)
        print(f"swarm-relnav{' ' + command if command else ''}: waiting for "
              f"{', '.join(args.connect)} (--connect-timeout 0: until one answers)",
              file=sys.stderr, flush=True)
