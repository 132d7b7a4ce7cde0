"""The channels of a run, fed by the simulator, an agent process or the Zenoh bridge.

`VizObserver` has the hooks `agents.runner.SwarmRunner` calls on its ``observers``
(``begin_step``, ``published``, ``scanned``, ``uav_sample``, ``fusions``); the
agent command calls the same ones for its one agent, and ``view`` only
``published`` (what crosses Zenoh). Everything it logs goes through
`agents.viz.channels` into a `agents.viz.sink.FoxgloveSink`.

Topics (ID an agent id; frames in `agents.viz.channels`):

=====================  ====================  ================================================
topic                  message               what
=====================  ====================  ================================================
``/tf``                FrameTransform        ``enu`` → ``n``; ``n`` → ID (published pose),
                                             ``ID/scanner``, ``ID/truth`` (sim)
``/ID/pose``, ``/path``  PoseInFrame, PosesInFrame  published pose; path, 1 Hz
``/ID/truth/...``,     same                  simulator truth and pure INS of a UAV
``/ID/ins/...``
``/scene``             SceneUpdate           anchors, clutter boxes, scan planes, turrets
``/uavs``              SceneUpdate           UAV cuboids and 3σ position ellipsoids
``/fixes``             SceneUpdate           fixes: point + 3σ ellipsoid, kind colour, status
``/ID/scan``           LaserScan             a rover's sweeps in ``ID/scanner``
``/ID/sigma``          JSON                  one-sigma position per n axis and 3D, m
``/ID/error``          JSON                  sim: error vs truth (3D, horizontal, down), NEES
``/ID/fusion``         JSON                  a UAV's decision per fix: status, NIS, test ratio
``/ID/aiding``         JSON                  a UAV's aiding mode, on change
``/ID/health``         JSON                  Health messages
``/log``               Log                   aiding mode changes and rejected fixes
=====================  ====================  ================================================
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable

import numpy as np

from swarm_relnav.rotation import dcm_to_quat
from swarm_relnav.wire import Health, NavState, RelativeFix, Scan

from . import channels as ch
from .sink import FoxgloveSink

__all__ = ["VizObserver", "JSON_SCHEMAS", "STATUS_OF_ACTION"]

#: Topic suffix → JSON schema of the structured channels.
JSON_SCHEMAS = {"sigma": ch.SERIES_SCHEMA, "error": ch.SERIES_SCHEMA,
                "fusion": ch.FUSION_SCHEMA, "aiding": ch.AIDING_SCHEMA,
                "health": ch.HEALTH_SCHEMA}
#: `swarm_relnav.aiding.FixOutcome.action` → fix status (`channels.FIX_STATUSES`).
STATUS_OF_ACTION = {"fused": "fused", "rejected": "rejected", "checked": "monitored",
                    "dropped": "dropped"}
_DEFAULT_UAV_SIZE_M = (0.6, 0.6, 0.25)


class VizObserver:
    """Turns a run's events into Foxglove channels.

    Parameters
    ----------
    sink : where the messages go.
    scenario : the run's `agents.scenario.Scenario`, for the static scene (anchors,
        clutter, scanner ranges) and UAV sizes; None in ``view``.
    world : the scenario's truth (`agents.world.World`), for the true attitude; None
        outside the simulator.
    clock : swarm time now, s, for log times; None: the time of the last
        ``begin_step``, or of the last message (``view``).
    path_period_s : one path point per agent per this much swarm time.
    path_points : points kept per path (the oldest go first).
    scene_period_s : the static scene is logged again this often (late live clients).
    """

    def __init__(self, sink: FoxgloveSink, scenario=None, world=None, *,
                 clock: Callable[[], float] | None = None, path_period_s: float = 1.0,
                 path_points: int = 1800, scene_period_s: float = 5.0) -> None:
        self.sink = sink
        self.sc = scenario
        self.world = world
        self.clock = clock
        self.path_period_s = path_period_s
        self.scene_period_s = scene_period_s
        self._path_points = path_points
        self._paths: dict[str, deque] = {}
        self._path_next: dict[str, float] = {}
        self._modes: dict[str, str] = {}
        self._scanned: dict[str, float] = {}     # rover id -> scanner range, m
        self._scene_next_s = 0.0
        self._now_s = 0.0
        self._last_ns = 0
        self._uav_size = {} if scenario is None else {u.id: u.size_m for u in scenario.uavs}

    # ------------------------------------------------------------ logging
    def _time(self) -> float:
        return self.clock() if self.clock is not None else self._now_s

    def _log(self, topic: str, msg) -> None:
        ns = ch.ns_of(self._time())
        self._last_ns = max(self._last_ns, ns)    # a wall clock stepped back keeps order
        self.sink.log(topic, msg, self._last_ns)

    def _path(self, topic: str, key: str, t: float, p_n) -> None:
        if t < self._path_next.get(key, -np.inf):
            return
        self._path_next[key] = t + self.path_period_s
        pts = self._paths.setdefault(key, deque(maxlen=self._path_points))
        pts.append(np.array(p_n, dtype=float))
        self._log(topic, ch.path(t, pts))

    def _tick(self) -> None:
        """The world frame and static scene at the start and every ``scene_period_s``."""
        t = self._time()
        if t < self._scene_next_s:
            return
        self._scene_next_s = t + self.scene_period_s
        self._log("/tf", ch.world_transform(t))
        if self.sc is None:
            return
        anchors = {b.id: b.position_n_m for b in self.sc.beacons}
        boxes = [(b.centre_n_m, b.size_m, b.yaw_rad) for b in self.sc.clutter]
        self._log("/scene", ch.static_scene(t, anchors, boxes))
        self._rovers(t)

    def _rovers(self, t: float) -> None:
        entities = [e for gid, r in self._scanned.items() for e in ch.rover_entities(t, gid, r)]
        if entities:
            self._log("/scene", ch.fm.SceneUpdate(entities=entities))

    # -------------------------------------------------------------- hooks
    def begin_step(self, t_s: float) -> None:
        """The simulator is about to step to ``t_s``: log times are ``t_s`` until the next."""
        self._now_s = t_s
        self._tick()

    def published(self, key: str, msg) -> None:
        """A message an agent published on ``key`` (or, in ``view``, received)."""
        if self.clock is None and msg.t > self._now_s:
            self._now_s = msg.t       # view: time runs with the messages
        self._tick()
        typ = type(msg)
        if typ is NavState:
            self._state(msg)
        elif typ is RelativeFix:
            self._log("/fixes", ch.fm.SceneUpdate(entities=[ch.fix_entity(msg, "published")]))
        elif typ is Scan:
            if msg.src not in self._scanned:
                self._log(f"/{msg.src}/scan", ch.laser_scan(msg.t, msg.src, msg.ranges_m,
                                                            msg.theta1_rad, msg.dtheta_rad))
        elif typ is Health:
            self._log(f"/{msg.src}/health", ch.health_record(msg))

    def _state(self, s: NavState) -> None:
        self._log("/tf", ch.state_transform(s))
        self._log(f"/{s.src}/pose", ch.pose_in_frame(s.t, s.p_n, s.q_nb))
        self._path(f"/{s.src}/path", s.src, s.t, s.p_n)
        if s.role != "uav":
            return
        size = self._uav_size.get(s.src, _DEFAULT_UAV_SIZE_M)
        self._log("/uavs", ch.fm.SceneUpdate(
            entities=ch.uav_entities(s.t, s.src, s.p_n, s.pos_std_m, size)))
        self._log(f"/{s.src}/sigma", ch.series_record(s.t, s.pos_std_m))
        old = self._modes.get(s.src)
        if old != s.aiding:
            self._modes[s.src] = s.aiding
            self._log(f"/{s.src}/aiding", ch.aiding_record(s.t, s.src, s.aiding))
            self._log("/log", ch.aiding_log(s.t, s.src, old, s.aiding))

    def scanned(self, agent, scan, pose) -> None:
        """A rover's sweep (`agents.ugv.UgvAgent` observer): scanner frame, plane, scan."""
        gid = agent.id
        C_ns, p_s_n = pose.scanner_pose(agent.mount)
        t = scan.t_s
        self._log("/tf", ch.frame_transform(t, ch.scanner_frame(gid), p_s_n, dcm_to_quat(C_ns)))
        g = scan.geometry
        if gid not in self._scanned:
            self._scanned[gid] = g.range_max_m
            self._rovers(t)
        self._log(f"/{gid}/scan", ch.laser_scan(t, gid, scan.ranges_m, g.theta1_rad,
                                                g.dtheta_rad))

    def uav_sample(self, agent, t_s: float, p_true_n: np.ndarray, nees: float) -> None:
        """A UAV's state output against the simulator's truth (and its pure INS)."""
        uid = agent.id
        q_true = dcm_to_quat(self.world.uav_traj[uid].C_nb(t_s))
        self._log("/tf", ch.frame_transform(t_s, f"{uid}/truth", p_true_n, q_true))
        self._log(f"/{uid}/truth/pose", ch.pose_in_frame(t_s, p_true_n, q_true))
        self._path(f"/{uid}/truth/path", f"{uid}/truth", t_s, p_true_n)
        p_ins = agent.p_ins_n
        if p_ins is not None:
            self._log(f"/{uid}/ins/pose", ch.pose_in_frame(t_s, p_ins))
            self._path(f"/{uid}/ins/path", f"{uid}/ins", t_s, p_ins)
        ekf = agent.ekf
        self._log(f"/{uid}/error", ch.series_record(t_s, ekf.pos_std_m, ekf.p_n - p_true_n,
                                                    nees))

    def fusions(self, agent) -> None:
        """The fixes a UAV's aiding manager handled in its last step."""
        if not agent.fix_outcomes:
            return
        entities = []
        for fx, out in agent.fix_outcomes:
            status = STATUS_OF_ACTION[out.action]
            r = out.result
            nis, ratio, reset = (np.nan, np.nan, False) if r is None else (
                r.nis, r.test_ratio, r.reset)
            entities.append(ch.fix_entity(fx, status))
            self._log(f"/{agent.id}/fusion",
                      ch.fusion_record(agent.id, fx, status, out.reason, nis, ratio, reset))
            if status == "rejected":
                self._log("/log", ch.fm.Log(
                    timestamp=ch.timestamp(fx.t), level=ch.fm.LogLevel.Warning, name=agent.id,
                    message=f"{agent.id}: {fx.kind} fix from {fx.src} rejected ({out.reason}, "
                            f"test ratio {ratio:.2f})"))
        self._log("/fixes", ch.fm.SceneUpdate(entities=entities))
