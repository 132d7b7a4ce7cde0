"""The ``--mcap``, ``--rosbag2``, ``--foxglove``, ``--port`` and ``--speed`` options of
``sim`` and ``agent``.

`add_arguments` declares them; `open_outputs` opens what they ask for (an MCAP
file, a Foxglove WebSocket server: both read one `FoxgloveSink`; a ROS 2 bag) and
gives the observers to attach, and closes them at the end. Without any of the
options it imports nothing, so the default install runs without the ``viz`` extra.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

from swarm_relnav.errors import ConfigError

from . import require_sdk

__all__ = ["add_arguments", "check_arguments", "open_outputs", "start_server", "Outputs", "Pacer"]


def add_arguments(p: argparse.ArgumentParser, *, live: bool) -> None:
    """The recording options; with ``live`` (``sim``) also ``--foxglove``, ``--port`` and
    ``--speed``."""
    g = p.add_argument_group("recordings and live view (the viz extra)")
    g.add_argument("--mcap", metavar="FILE",
                   help="record the run's Foxglove channels into an MCAP file "
                        "(needs pip install 'swarm-relnav[viz]')")
    g.add_argument("--rosbag2", metavar="DIR",
                   help="record the run as a ROS 2 bag (a new folder) of standard messages")
    if live:
        g.add_argument("--foxglove", action="store_true",
                       help="stream the run to Foxglove over a WebSocket server")
        g.add_argument("--port", type=int, default=8765,
                       help="port of the --foxglove server (default 8765; 0: any free port)")
        g.add_argument("--speed", type=float, metavar="X",
                       help="pace the run at X times real time (default: 1 with --foxglove, "
                            "else full speed; 0: full speed)")


def start_server(name: str, host: str, port: int, context):
    """A Foxglove WebSocket server on ``host:port`` for ``context``; `ConfigError` naming the
    port when it cannot bind."""
    import foxglove

    try:
        return foxglove.start_server(name=name, host=host, port=port, context=context)
    except RuntimeError as exc:
        raise ConfigError(f"--port {port}: {exc}") from None


class Pacer:
    """Observer that holds each simulator step until the wall clock reaches it:
    swarm time ``t`` is stepped no earlier than ``t / speed`` wall seconds after the first."""

    def __init__(self, speed: float) -> None:
        self.speed = speed
        self._wall0: float | None = None

    def begin_step(self, t_s: float) -> None:
        now = time.perf_counter()
        if self._wall0 is None:
            self._wall0 = now
        wait = self._wall0 + t_s / self.speed - now
        if wait > 0.0:
            time.sleep(wait)

    def published(self, key, msg) -> None:
        pass

    def scanned(self, agent, scan, pose) -> None:
        pass

    def uav_sample(self, agent, t_s, p_true_n, nees) -> None:
        pass

    def fusions(self, agent) -> None:
        pass


class Outputs:
    """What the options opened: a sink with its MCAP writer and server, and a pacer."""

    def __init__(self, sc, *, mcap: Path | None, rosbag2: Path | None, port: int | None,
                 speed: float | None, clock=None) -> None:
        self.sc = sc
        self.clock = clock
        self.sink = self.writer = self.server = self.bag = None
        self.pacer = Pacer(speed) if speed else None
        if rosbag2 is not None:
            from .rosbag2 import Ros2BagObserver

            epoch = time.time() if clock is None else clock.epoch_unix_s
            self.bag = Ros2BagObserver(rosbag2, epoch, None if clock is None else clock.now)
        if mcap is not None or port is not None:
            from .observer import JSON_SCHEMAS
            from .sink import FoxgloveSink

            self.sink = FoxgloveSink(JSON_SCHEMAS)
        if port is not None:
            self.server = start_server(f"swarm-relnav {sc.name}", "127.0.0.1", port,
                                       self.sink.context)
            print(f"foxglove: ws://127.0.0.1:{self.server.port}", flush=True)
        if mcap is not None:
            import foxglove

            mcap.parent.mkdir(parents=True, exist_ok=True)
            self.writer = foxglove.open_mcap(mcap, allow_overwrite=True,
                                             context=self.sink.context)

    def observers(self, world=None) -> list:
        """Observers to attach to the runner (or the agent), truth from ``world``."""
        obs = []
        if self.sink is not None:
            from .observer import VizObserver

            obs.append(VizObserver(self.sink, self.sc, world,
                                   clock=None if self.clock is None else self.clock.now))
        if self.bag is not None:
            obs.append(self.bag)
        if self.pacer is not None:
            obs.append(self.pacer)
        return obs

    def __enter__(self) -> Outputs:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Finish the MCAP file, stop the server (idempotent)."""
        if self.writer is not None:
            self.writer.close()
            self.writer = None
        if self.server is not None:
            self.server.stop()
            self.server = None
        if self.sink is not None:
            self.sink.close()
        if self.bag is not None:
            self.bag.close()


def check_arguments(args: argparse.Namespace, *, live: bool) -> bool:
    """Raise `ConfigError` on a bad value, `VizUnavailableError` when an option needs the
    SDK and it is missing; return whether a live server is asked for."""
    if args.mcap is not None:
        require_sdk("--mcap")
    if args.rosbag2 is not None and Path(args.rosbag2).exists():
        raise ConfigError(f"--rosbag2 {args.rosbag2}: exists (a bag is written into a new "
                          "folder)")
    if not live:
        return False
    if args.speed is not None and not (math.isfinite(args.speed) and args.speed >= 0):
        raise ConfigError(f"--speed must be a finite number >= 0, got {args.speed}")
    if args.foxglove:
        require_sdk("--foxglove")
        if not 0 <= args.port <= 65535:
            raise ConfigError(f"--port must be 0..65535, got {args.port}")
    return bool(args.foxglove)


def open_outputs(args: argparse.Namespace, sc, clock=None) -> Outputs:
    """Open what ``args`` ask for (`add_arguments`); the caller closes the `Outputs` (or
    uses it as a context manager).

    ``clock``: an agent process's `agents.realtime.SwarmClock` (log times, the bag's epoch;
    its ``--speed`` is its own and it has no live options); None in the simulator, which
    sets the time per step and whose bag epoch is the UNIX time the run starts.
    """
    live = check_arguments(args, live=clock is None)
    speed = args.speed if clock is None else None
    if live and speed is None:
        speed = 1.0
    return Outputs(sc, mcap=None if args.mcap is None else Path(args.mcap),
                   rosbag2=None if args.rosbag2 is None else Path(args.rosbag2),
                   port=args.port if live else None, speed=speed, clock=clock)
