"""``swarm-relnav echo``: print every decoded message on a key expression, one JSON object a line.

Each line is the message's wire map (docs/transport.md) with ``"key"`` first;
byte strings (a Scan's ``ranges_mm``) are base64 (RFC 4648, padded). A payload
that fails decoding or validation prints ``{"error": "ErrorType: detail",
"key": KEY}`` and echo goes on. Ctrl-C (or SIGTERM) ends it with status 0.
With ``--connect`` endpoints none of which answers within ``--connect-timeout``
it says so and exits 2.
"""

from __future__ import annotations

import argparse
import base64
import json
import os
import signal
import sys
import threading

from agents.zenoh_args import add_zenoh_arguments, open_connected
from swarm_relnav.bus import Received, root_keyexpr
from swarm_relnav.errors import ConfigError
from swarm_relnav.wire import to_dict

NAME = "echo"
HELP = "print decoded swarm messages as JSON lines (default key expression relnav/**)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("keyexpr", nargs="?", default=root_keyexpr(), metavar="KEYEXPR",
                   help="Zenoh key expression to subscribe to (default relnav/**)")
    p.add_argument("--count", type=int, metavar="N",
                   help="exit after N lines (default: run until Ctrl-C)")
    add_zenoh_arguments(p, connect_timeout=True)


def json_line(rec: Received) -> str:
    """The line echo prints for one received sample."""
    if rec.msg is None:
        return json.dumps({"error": f"{type(rec.error).__name__}: {rec.error}", "key": rec.key})
    d = {"key": rec.key}
    for k, v in to_dict(rec.msg).items():
        d[k] = base64.b64encode(v).decode("ascii") if isinstance(v, bytes) else v
    return json.dumps(d)


def run(args: argparse.Namespace) -> int:
    if args.count is not None and args.count < 1:
        raise ConfigError(f"--count: {args.count} must be >= 1")
    stop = threading.Event()
    previous = {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    printed = 0
    try:
        bus = open_connected(args, stop)
        if bus is None:
            return 0
        with bus:
            sub = bus.subscribe(args.keyexpr)
            while not stop.is_set():
                rec = sub.get(timeout=0.2)
                if rec is None:
                    continue
                print(json_line(rec), flush=True)
                printed += 1
                if args.count is not None and printed >= args.count:
                    break
    except BrokenPipeError:
        # The reader went away (echo | head): not an error; silence the final flush.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
    return 0
