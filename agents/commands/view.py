"""``swarm-relnav view``: the swarm's Zenoh key space live in Foxglove.

Opens a Zenoh session (``--connect`` a router or peer; peer mode by default),
bridges every message of ``relnav/SWARM/**`` to a Foxglove WebSocket server
(`agents.viz.bridge`; channels as in `agents.viz.observer`, built from what crosses
Zenoh: poses, paths, UAV cuboids and 3σ ellipsoids, fixes, scans, health, aiding
mode, σ series) and serves until Ctrl-C or SIGTERM. Prints
``view: ws://HOST:PORT swarm NAME`` when it serves and, at the end, what it forwarded.
Open Foxglove (or Lichtblick), "Open connection", Foxglove WebSocket, that URL.
Behind the router access control of ``swarm-relnav acl``, log in as the read-only
observer: ``--zenoh-config DIR/client-observer.json5`` (docs/viewing.md).
Needs the ``viz`` extra (the Foxglove SDK).
"""

from __future__ import annotations

import argparse
import signal
import threading
import time

from agents.zenoh_args import add_zenoh_arguments, config_from_args
from swarm_relnav.bus import SWARM, RelnavBus
from swarm_relnav.errors import ConfigError

from ..viz import require_sdk

NAME = "view"
HELP = "serve the swarm's Zenoh messages to Foxglove over a WebSocket (live view)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--swarm", default=SWARM, metavar="NAME",
                   help=f"swarm name (default {SWARM})")
    p.add_argument("--port", type=int, default=8765,
                   help="WebSocket port (default 8765; 0: any free port)")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to serve on (default 127.0.0.1; 0.0.0.0 for every interface)")
    add_zenoh_arguments(p)


def run(args: argparse.Namespace) -> int:
    require_sdk("view")
    if not 0 <= args.port <= 65535:
        raise ConfigError(f"--port must be 0..65535, got {args.port}")
    from ..viz.bridge import ZenohBridge
    from ..viz.observer import JSON_SCHEMAS, VizObserver
    from ..viz.outputs import start_server
    from ..viz.sink import FoxgloveSink

    conf = config_from_args(args)
    sink = FoxgloveSink(JSON_SCHEMAS)
    server = start_server(f"swarm-relnav view {args.swarm}", args.host, args.port, sink.context)
    stop = threading.Event()
    previous = {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    bridge = None
    try:
        with RelnavBus.open(conf, args.swarm, clock=time.perf_counter) as bus:
            bridge = ZenohBridge(bus, VizObserver(sink))
            print(f"view: ws://{args.host}:{server.port} swarm {args.swarm}", flush=True)
            stop.wait()
            bridge.close()
        print(f"view: forwarded {bridge.forwarded}, undecodable {bridge.errors}, "
              f"dropped {bridge.dropped}, lost {bridge.lost}, "
              f"latency p50 {bridge.latency.p50_ms() or 0:.3f} ms", flush=True)
        return 0
    finally:
        server.stop()
        sink.close()
        for s, h in previous.items():
            signal.signal(s, h)
