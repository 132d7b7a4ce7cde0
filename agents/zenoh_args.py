"""The Zenoh options every networked command shares: ``--mode/--connect/--listen/--zenoh-config``.

Usage in a command module::

    def add_arguments(p):
        add_zenoh_arguments(p, connect_timeout=True)
    def run(args):
        conf = config_from_args(args)
        with RelnavBus.open(conf) as bus:
            wait_connected(bus.session, args, stop)

A command given ``--connect`` endpoints that reaches none of them within
``--connect-timeout`` (default 10 s) ends with `NotConnectedError`: it does not
run alone while the user believes it is part of a swarm.
"""

from __future__ import annotations

import argparse
import threading
import time

import zenoh

from swarm_relnav.bus import BusError, zenoh_config

from . import arguments

__all__ = ["CONNECT_TIMEOUT_S", "NotConnectedError", "add_zenoh_arguments", "config_from_args",
           "wait_connected"]

#: Default ``--connect-timeout``, s.
CONNECT_TIMEOUT_S = 10.0
_POLL_S = 0.05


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
    while not (list(session.info.peers_zid()) or list(session.info.routers_zid())):
        if timeout and time.monotonic() >= deadline:
            raise NotConnectedError(
                f"--connect {', '.join(args.connect)}: none reached within {timeout:g} s "
                "(is the peer or router running? --connect-timeout 0 waits for ever)")
        if stop.wait(_POLL_S):
            return False
    return True
