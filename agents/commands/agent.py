"""``swarm-relnav agent ROLE --scenario S --id ID``: one agent as its own process (DESIGN 5.1).

The process loads the scenario (every process of a run loads the same file),
builds the scenario's truth for ``--seed`` and the one agent, opens its own
Zenoh session, agrees on the swarm epoch (`agents.realtime`) and steps the
agent on the wall clock (``--speed`` times real time) until the scenario's
``duration_s`` or SIGINT/SIGTERM, then closes the bus (its liveliness token
goes) and the MAVLink port and exits 0.

It prints one line when it starts stepping,
``agent ID (ROLE) epoch UNIX_S (HOW) speed X``, and one when it ends,
``agent ID done at t=T s`` (or ``stopped at``). With ``--out DIR`` it writes
``DIR/metrics-ID.json`` (schema ``swarm-relnav/metrics/1``) holding this
agent's own block, errors against the scenario's truth: a UAV's ``uavs``
block, a UGV's ``ugvs`` block, and the bus counters of its session; and it
streams its own rows of the sim's trace (`swarm_relnav.sim.trace`) into
``DIR/trace-ID/``, flushed when the run ends, at ``duration_s`` or on
SIGINT/SIGTERM alike, and ``DIR/scenario.resolved.toml``, the scenario the run used.
Given ``--connect`` endpoints none of which it reaches within ``--connect-timeout``,
it says so and exits 2 instead of running the scenario alone.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import math
import signal
import threading
from pathlib import Path
from typing import TYPE_CHECKING

from agents.zenoh_args import add_zenoh_arguments, config_from_args, open_connected
from swarm_relnav.bus import RelnavBus
from swarm_relnav.ekf import EkfConfig
from swarm_relnav.errors import ConfigError
from swarm_relnav.sim.metrics import (
    NO_AIDING,
    UavMetrics,
    UgvMetrics,
    build_metrics,
    write_metrics,
)
from swarm_relnav.sim.trace import TraceWriter

from .. import arguments
from ..beacon import BeaconAgent
from ..overrides import overrides_from_args
from ..realtime import LoopStats, RealtimeLoop, SwarmClock, agree_epoch
from ..scenario import BUILTIN, Scenario, load_scenario, scenario_digest, write_resolved_scenario
from ..scoring import record_scan, record_state
from ..tracing import AgentTracer
from ..uav import UavAgent
from ..ugv import UgvAgent
from ..viz import outputs as viz
from ..world import World

if TYPE_CHECKING:
    from swarm_relnav.mavlink import BridgeConfig

NAME = "agent"
HELP = "run one agent (ugv, uav or beacon) of a scenario in wall-clock time"

ROLES = ("ugv", "uav", "beacon")

log = logging.getLogger(__name__)


class AgentSpecError(ConfigError):
    """The command line names an agent the scenario does not have, or in another role."""


class RunOverError(ConfigError):
    """The epoch given or adopted puts the end of the scenario in the past."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("role", choices=ROLES, help="the agent's role")
    p.add_argument("--scenario", default="paper_circle", metavar="SCENARIO",
                   help=f"scenario file or built-in name ({', '.join(BUILTIN)}); "
                        "every process of a run must load the same one")
    p.add_argument("--id", required=True, metavar="ID", help="the agent's id in the scenario")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario key (dotted path, TOML value); every process of "
                        "a run must give the same (checked when it joins); repeatable")
    p.add_argument("--speed", type=float, default=1.0, metavar="X",
                   help="swarm seconds per wall second (default 1: real time)")
    p.add_argument("--seed", type=arguments.seed, help="random seed (default: the scenario's); "
                   "the same in every process of a run")
    p.add_argument("--epoch", type=float, metavar="UNIX_S",
                   help="UNIX time of swarm t=0 (default: adopt the one announced on Zenoh, "
                        "or open the run now)")
    p.add_argument("--start-in", type=float, default=0.0, metavar="S",
                   help="if this agent opens the run: start the swarm clock S wall seconds "
                        "from now, giving the others time to join (default 0)")
    p.add_argument("--out", metavar="DIR", help="write DIR/metrics-ID.json at the end and "
                   "the agent's trace into DIR/trace-ID/")
    viz.add_arguments(p, live=False)
    add_zenoh_arguments(p, connect_timeout=True)
    g = p.add_argument_group("mavlink (uav only)")
    g.add_argument("--mavlink", metavar="URL",
                   help="send HEARTBEAT and ODOMETRY (30 Hz) to an autopilot, e.g. "
                        "udpin:0.0.0.0:14540 (where PX4's offboard link sends; ArduPilot SITL: "
                        "tcp:127.0.0.1:5760; see docs/mavlink.md); replaces the url of the "
                        "scenario's [uav.mavlink] table, whose other keys still apply")
    g.add_argument("--mavlink-system-id", type=int, metavar="N",
                   help="MAVLink system id: the vehicle's own (default: [uav.mavlink] "
                        "system_id, else 1)")
    g.add_argument("--pose", choices=("sim", "local_position_ned", "global_position_int"),
                   default="sim",
                   help="ugv: its own pose from the scenario (default) or from its autopilot's "
                        "LOCAL_POSITION_NED / GLOBAL_POSITION_INT with ATTITUDE over --mavlink")
    g.add_argument("--imu", choices=("sim", "mavlink"), default="sim",
                   help="IMU source: the scenario's simulated IMU (default) or the "
                        "autopilot's HIGHRES_IMU over --mavlink (use a udpin:/tcp: URL)")


def _spec(sc: Scenario, role: str, agent_id: str):
    groups = {"ugv": sc.ugvs, "uav": sc.uavs, "beacon": sc.beacons}
    for r, specs in groups.items():
        for s in specs:
            if s.id == agent_id:
                if r != role:
                    raise AgentSpecError(f"--id {agent_id!r} is a {r} in scenario {sc.name}, "
                                         f"not a {role}")
                return s
    have = ", ".join(f"{s.id} ({r})" for r, specs in groups.items() for s in specs)
    raise AgentSpecError(f"--id: scenario {sc.name} has no agent {agent_id!r} (agents: {have})")


def _check_args(args: argparse.Namespace) -> None:
    if not (math.isfinite(args.speed) and args.speed > 0):
        raise ConfigError(f"--speed must be a finite number > 0, got {args.speed}")
    if args.epoch is not None and not math.isfinite(args.epoch):
        raise ConfigError(f"--epoch must be a finite UNIX time in s, got {args.epoch}")
    if not (math.isfinite(args.start_in) and args.start_in >= 0):
        raise ConfigError(f"--start-in must be >= 0 s, got {args.start_in}")
    viz.check_arguments(args, live=False)
    if args.pose != "sim" and (args.role != "ugv" or args.mavlink is None):
        raise ConfigError("--pose from the autopilot is for the ugv role, with --mavlink URL")
    if args.mavlink is not None:
        if args.role == "beacon" or (args.role == "ugv" and args.pose == "sim"):
            raise ConfigError(f"--mavlink is for the uav role (or a ugv with --pose), "
                              f"not {args.role}")
        from swarm_relnav.mavlink import BridgeConfig

        BridgeConfig(**_cli_link(args))  # fail before Zenoh


def _cli_link(args: argparse.Namespace) -> dict:
    """The link settings given on the command line (``url``, ``system_id``)."""
    given = (("url", args.mavlink), ("system_id", args.mavlink_system_id))
    return {k: v for k, v in given if v is not None}


def uav_link(args: argparse.Namespace, spec) -> BridgeConfig | None:
    """The UAV's autopilot link: the scenario's ``[uav.mavlink]`` with the command line's
    ``--mavlink`` / ``--mavlink-system-id`` over it (docs/mavlink.md, "Precedence")."""
    from swarm_relnav.mavlink import BridgeConfig

    if spec.mavlink is None and args.mavlink is None:
        if args.imu == "mavlink":
            raise ConfigError("--imu mavlink needs --mavlink URL or a [uav.mavlink] table "
                              "(the autopilot's link)")
        return None
    if spec.mavlink is None:
        return BridgeConfig(**_cli_link(args))
    return dataclasses.replace(spec.mavlink, **_cli_link(args))


class _Recorder:
    """This agent's metrics block and, with a ``tracer``, its trace rows, against the
    scenario's truth (as `sim` computes them)."""

    def __init__(self, world: World, tracer: AgentTracer | None = None) -> None:
        self.world = world
        self.tracer = tracer
        self.uavs: dict[str, UavMetrics] = {}
        self.ugvs: dict[str, UgvMetrics] = {}
        self.observers: list = []     # `agents.runner.SwarmRunner.observers`' hooks

    def on_state(self, agent: UavAgent, t: float) -> None:
        m = self.uavs.get(agent.id)
        if m is None:
            m = self.uavs[agent.id] = UavMetrics(agent.aiding.config.kinds, NO_AIDING)
        record_state(self.world, m, self.tracer, self.observers, agent, t)

    def on_scan(self, agent: UgvAgent, scan, pose, fixes, per_scan) -> None:
        """UgvAgent observer: ``fixes`` published after this scan (``per_scan``: its detections)."""
        record_scan(self.world, self.ugvs.setdefault(agent.id, UgvMetrics()), self.tracer,
                    self.observers, agent, scan, pose, fixes, per_scan)

    def on_publish(self, key: str, msg) -> None:
        """Agent hook: every message it published (fixes go into the trace)."""
        if self.tracer is not None:
            self.tracer.published(msg)
        for o in self.observers:
            o.published(key, msg)

    def stepper(self, agent, act=None):
        """``act`` (default ``agent.step``), followed for a UAV by the trace rows and observer
        calls of the fixes it handled."""
        act = agent.step if act is None else act
        if (self.tracer is None and not self.observers) or not isinstance(agent, UavAgent):
            return act

        def step(t_s: float) -> None:
            act(t_s)
            if self.tracer is not None:
                self.tracer.fusions(agent)
            for o in self.observers:
                o.fusions(agent)
        return step

    def finish(self, agent) -> None:
        if isinstance(agent, UavAgent) and agent.id in self.uavs:
            agent.count_into(self.uavs[agent.id])


def _make_agent(args, spec, sc: Scenario, world: World, bus: RelnavBus, seed: int,
                clock: SwarmClock, rec: _Recorder):
    if args.role == "ugv":
        if args.pose == "sim":
            return UgvAgent(spec, sc, world, bus, seed, observer=rec.on_scan), None
        from swarm_relnav.mavlink import BridgeConfig, MavlinkBridge

        from ..mavlink_imu import MavlinkPose

        bridge = MavlinkBridge(BridgeConfig(**_cli_link(args),
                                            epoch_unix_s=clock.epoch_unix_s,
                                            pose_source=args.pose, origin_lla=sc.origin_lla),
                               clock_s=clock.now).start()
        return UgvAgent(spec, sc, world, bus, seed, observer=rec.on_scan,
                        pose_source=MavlinkPose(bridge)), bridge
    if args.role == "beacon":
        return BeaconAgent(spec, sc, world, bus, seed), None
    bridge = None
    link = uav_link(args, spec)
    if link is not None:
        from swarm_relnav.mavlink import MavlinkBridge

        cfg = dataclasses.replace(link, epoch_unix_s=clock.epoch_unix_s)
        bridge = MavlinkBridge(cfg, clock_s=clock.now).start()
    try:
        # The delayed-fusion window covers the fix pipeline's latency, which is wall time:
        # at --speed X the same 0.5 s of it spans X times as much swarm time.
        history_s = EkfConfig().history_s * max(1.0, clock.speed)
        imu = None
        if args.imu == "mavlink":
            from ..mavlink_imu import MavlinkImu

            imu = MavlinkImu(bridge)
        agent = UavAgent(spec, sc, world, bus, seed, observer=rec.on_state, clock=clock.now,
                         mavlink=bridge, ekf_config=EkfConfig(history_s=history_s),
                         imu_source=imu)
    except BaseException:
        if bridge is not None:
            bridge.stop()
        raise
    return agent, bridge


def _write_metrics(out: Path, sc: Scenario, seed: int, st: LoopStats, rec: _Recorder, agent,
                   bus: RelnavBus) -> Path:
    """``out/metrics-ID.json``: this agent's block, its bus counters, the loop's figures."""
    out.mkdir(parents=True, exist_ok=True)
    doc = build_metrics(sc.name, seed, st.t_end_s, st.wall_s, rec.uavs, rec.ugvs,
                        {**bus.counters().metrics(), "latency_p50_ms": None,
                         "latency_p99_ms": None})
    if isinstance(agent, UavAgent) and agent.id in doc["uavs"]:
        doc["uavs"][agent.id]["fixes_dropped"] = {
            k: n for k, n in agent.aiding.dropped.items() if n}
    doc["loop"] = {"steps": st.steps, "catchup_steps": st.catchups,
                   "late_start_s": st.late_start_s, "max_lag_s": st.max_lag_s,
                   "input_steps": st.input_steps}
    return write_metrics(out / f"metrics-{agent.id}.json", doc)


def run(args: argparse.Namespace) -> int:
    _check_args(args)
    sc = load_scenario(args.scenario, overrides_from_args(args.set))
    spec = _spec(sc, args.role, args.id)
    if args.role == "uav":
        uav_link(args, spec)      # a bad link fails before Zenoh
    seed = sc.seed if args.seed is None else args.seed
    config_from_args(args)        # a bad Zenoh option fails before the world is built
    stop = threading.Event()
    previous = {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    bus = service = agent = bridge = trace = views = None
    try:
        world = World(sc, seed)
        bus = open_connected(args, stop, swarm=sc.swarm)
        if bus is None:
            print(f"agent {args.id} stopped before it reached a peer", flush=True)
            return 0
        agreed = agree_epoch(bus.session, sc.swarm, args.id, given=args.epoch,
                             start_in_s=args.start_in, stop=stop,
                             scenario_sha256=scenario_digest(sc))
        if agreed is None:
            print(f"agent {args.id} stopped before the swarm started", flush=True)
            return 0
        agreement, service = agreed
        clock = SwarmClock(agreement.epoch_unix_s, args.speed)
        if clock.now() >= sc.duration_s:
            raise RunOverError(f"epoch {agreement.epoch_unix_s:.3f} ({agreement.source}): "
                               f"the {sc.duration_s:g} s run at speed {args.speed:g} ended "
                               f"{(clock.now() - sc.duration_s) / args.speed:.1f} s ago")
        bus.clock = clock.now     # receive stamps in swarm time, before anything subscribes
        if args.out:
            trace = TraceWriter(Path(args.out) / f"trace-{args.id}")
        rec = _Recorder(world, None if trace is None else AgentTracer(world, trace))
        views = viz.open_outputs(args, sc, clock=clock)
        rec.observers += views.observers(world)
        agent, bridge = _make_agent(args, spec, sc, world, bus, seed, clock, rec)
        if trace is not None or rec.observers:
            agent.on_publish = rec.on_publish
        print(f"agent {args.id} ({args.role}) epoch {agreement.epoch_unix_s:.3f} "
              f"({agreement.source}) speed {args.speed:g}", flush=True)
        if clock.now() > 0.0 and hasattr(agent, "skip_to"):
            agent.skip_to(clock.now())      # a late rover scans from now on
        uav = isinstance(agent, UavAgent)
        loop = RealtimeLoop(rec.stepper(agent), clock, sc.step_s, sc.duration_s, stop,
                            name=args.id, wait_for_input=agent.wait_input if uav else None,
                            on_input=rec.stepper(agent, agent.on_input) if uav else None)
        st = loop.run()
        rec.finish(agent)
        log.info("%s: %d steps, %d catch-up steps, started %.3f s late, then largest lag "
                 "%.3f s", args.id, st.steps, st.catchups, st.late_start_s, st.max_lag_s)
        if args.out:
            path = _write_metrics(Path(args.out), sc, seed, st, rec, agent, bus)
            write_resolved_scenario(dataclasses.replace(sc, seed=seed), args.out)
            trace.close()
            log.info("%s: wrote %s and %s", args.id, path, trace.out_dir)
        print(f"agent {args.id} {'stopped' if st.stopped else 'done'} at t={st.t_end_s:.3f} s",
              flush=True)
        return 0
    finally:
        if trace is not None:
            trace.close()     # the rows so far, whatever ended the run (closing is idempotent)
        if views is not None:
            views.close()     # the MCAP file's summary, whatever ended the run
        if bridge is not None:
            bridge.stop()
        if agent is not None:
            agent.close()
        if service is not None:
            service.close()
        if bus is not None:
            bus.close()
        for s, h in previous.items():
            signal.signal(s, h)
