"""The MAVLink bridge: estimates out at a fixed rate, autopilot IMU/attitude/pose in.

Two threads around one `MavlinkLink`:

- the sender runs a tick scheduler: task *k*-th deadlines are ``t0 + k/rate``
  on the monotonic clock, so the rate does not drift with processing time;
  a late tick is not made up (the next deadline after "now" is taken and the
  missed ones are counted). Tasks: HEARTBEAT (1 Hz), the latest estimate
  (default 30 Hz, only if newer than the one last sent), TIMESYNC requests.
- the receiver parses everything that arrives, answers TIMESYNC requests,
  feeds TIMESYNC responses to the offset filter and turns IMU, ATTITUDE and
  position messages into samples on the swarm clock. Bad input (garbage,
  CRC errors, bad signatures, unknown ids, values that do not decode) is
  counted and skipped; an exception in a handler is counted, never fatal.
"""

from __future__ import annotations

import logging
import math
import queue
import threading
import time
from collections import Counter
from collections.abc import Callable

from ..earth import Origin
from ..imu import ImuSample
from . import messages as mm
from .config import IMU_SOURCES, ODOMETRY_FRAMES, POSE_SOURCES, BridgeConfig
from .estimate import NavEstimate
from .imu_in import AttitudeSample, attitude_from_message, autopilot_time_s, imu_from_message
from .link import MavlinkLink
from .pose_in import PoseFromAutopilot, PoseSample
from .signing import load_key
from .timesync import TimeSync

__all__ = ["MavlinkBridge", "Ticker"]

log = logging.getLogger(__name__)


class Ticker:
    """Deadlines ``t0 + k * period`` of one periodic task."""

    def __init__(self, rate_hz: float, t0: float, action: Callable[[], None]) -> None:
        self.period = 1.0 / rate_hz
        self.t0 = t0
        self.k = 0
        self.action = action
        self.missed = 0

    @property
    def due(self) -> float:
        return self.t0 + self.k * self.period

    def advance(self, now: float) -> None:
        k_next = math.floor((now - self.t0) / self.period) + 1
        self.missed += max(0, k_next - self.k - 1)
        self.k = k_next


class MavlinkBridge:
    """Runs the link; `submit` estimates, read samples with `get_imu` / `drain_imu`.

    Parameters
    ----------
    config : `BridgeConfig`.
    clock_s : swarm time now, s. Default ``time.time() - config.epoch_unix_s``.
    """

    def __init__(self, config: BridgeConfig, clock_s: Callable[[], float] | None = None) -> None:
        self.config = config
        self.clock_s = clock_s or (lambda: time.time() - config.epoch_unix_s)
        self._key = load_key(config.key_file) if config.key_file is not None else None
        self.origin = Origin.from_tuple(config.origin_lla) if config.origin_lla else None
        self.timesync = TimeSync()
        self.pose = None
        if self.origin is not None:
            local = Origin.from_tuple(config.local_origin_lla) if config.local_origin_lla else None
            self.pose = PoseFromAutopilot(self.origin, local, config.geoid_undulation_m)
        self.counters: Counter[str] = Counter()
        self._imu_type = IMU_SOURCES[config.imu_source]
        self._pose_type = POSE_SOURCES[config.pose_source]
        self._imu: queue.Queue[ImuSample] = queue.Queue(maxsize=config.queue_len)
        self._poses: queue.Queue[PoseSample] = queue.Queue(maxsize=config.queue_len)
        self.latest_attitude: AttitudeSample | None = None
        self._latest: NavEstimate | None = None
        self._last_sent: NavEstimate | None = None
        self._last_sent_mono = -math.inf
        self._est_lock = threading.Lock()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self.link: MavlinkLink | None = None
        self.tickers: dict[str, Ticker] = {}

    # -- lifecycle ---------------------------------------------------------------------------

    def start(self) -> MavlinkBridge:
        c = self.config
        self.link = MavlinkLink(c.url, c.system_id, c.component_id, c.baud, self._key,
                                c.require_signed)
        t0 = time.monotonic()
        self.tickers = {
            "heartbeat": Ticker(c.heartbeat_rate_hz, t0, self._send_heartbeat),
            "estimate": Ticker(c.rate_hz, t0, self._send_estimate),
            "timesync": Ticker(c.timesync_rate_hz, t0, self._send_timesync),
        }
        self._threads = [threading.Thread(target=self._tx_loop, name="mavlink-tx", daemon=True),
                         threading.Thread(target=self._rx_loop, name="mavlink-rx", daemon=True)]
        for th in self._threads:
            th.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        for th in self._threads:
            th.join(timeout=2.0)
        if self.link is not None:
            self.link.close()

    def __enter__(self) -> MavlinkBridge:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    # -- consumer API ------------------------------------------------------------------------

    def submit(self, est: NavEstimate, send_now: bool = False) -> None:
        """Make ``est`` the estimate sent at the next estimate tick.

        With ``send_now`` it is also sent at once from the caller's thread (e.g.
        right after a fix was fused, so the autopilot gets it without waiting up
        to one tick period); the following tick then sends only a newer one.
        """
        self._latest = est
        if send_now and self.link is not None:
            self._send_estimate()

    def get_imu(self, timeout_s: float | None = None) -> ImuSample | None:
        """Next autopilot IMU sample (swarm time, SI), or None after ``timeout_s``."""
        try:
            return self._imu.get(timeout=timeout_s)
        except queue.Empty:
            return None

    def drain_imu(self) -> list[ImuSample]:
        """All buffered IMU samples, oldest first."""
        return _drain(self._imu)

    def drain_poses(self) -> list[PoseSample]:
        """All buffered rover poses, oldest first."""
        return _drain(self._poses)

    def stats(self) -> dict:
        """Counters of both directions, link receive counters and the time offset."""
        out = dict(self.counters)
        if self.link is not None:
            lc = self.link.counters
            out.update(rx_frames=lc.frames, rx_bad_data=lc.bad_data, rx_unknown=lc.unknown,
                       rx_bad_signature=lc.bad_signature)
        for name, t in self.tickers.items():
            out[f"{name}_missed_ticks"] = t.missed
        out["timesync_offset_s"] = self.timesync.offset_s
        out["timesync_rtt_s"] = self.timesync.rtt_s
        out["timesync_synced"] = self.timesync.synced
        return out

    # -- sender ------------------------------------------------------------------------------

    def _tx_loop(self) -> None:
        while not self._stop.is_set():
            tick = min(self.tickers.values(), key=lambda t: t.due)
            wait = tick.due - time.monotonic()
            if wait > 0 and self._stop.wait(wait):
                return
            now = time.monotonic()
            for t in self.tickers.values():
                if t.due <= now:
                    try:
                        t.action()
                    except Exception:  # a failed send must not stop the schedule
                        self.counters["tx_errors"] += 1
                        log.exception("mavlink send failed")
                    t.advance(now)

    def _send_heartbeat(self) -> None:
        active = time.monotonic() - self._last_sent_mono < 2.0 / self.config.heartbeat_rate_hz
        self.link.send(self.link.tx.heartbeat_encode(**mm.heartbeat_fields(active)))
        self.counters["tx_heartbeat"] += 1

    def _send_timesync(self) -> None:
        tc1, ts1 = self.timesync.request(self._now_ns())
        self.link.send(self.link.tx.timesync_encode(tc1, ts1))
        self.counters["tx_timesync"] += 1

    def _send_estimate(self) -> None:
        with self._est_lock:
            self._send_latest()

    def _send_latest(self) -> None:
        est = self._latest
        if est is None or est is self._last_sent:
            self.counters["tx_estimate_stale"] += 1
            return
        c, tx = self.config, self.link.tx
        if c.message == "odometry":
            self.link.send_odometry(mm.odometry_fields(
                est, ODOMETRY_FRAMES[c.odometry_frame], c.estimator_type, c.coast_limit_s))
        elif c.message == "vision_position_estimate":
            self.link.send(tx.vision_position_estimate_encode(
                **mm.vision_position_estimate_fields(est)))
        else:
            self.link.send(tx.gps_input_encode(**mm.gps_input_fields(
                est, self.origin, c.epoch_unix_s + est.t_s, c.geoid_undulation_m,
                c.coast_limit_s, c.satellites_visible)))
        self._last_sent = est
        self._last_sent_mono = time.monotonic()
        self.counters[f"tx_{c.message}"] += 1

    # -- receiver ----------------------------------------------------------------------------

    def _now_ns(self) -> int:
        return int(round(self.clock_s() * 1e9))

    def _rx_loop(self) -> None:
        while not self._stop.is_set():
            try:
                msgs = self.link.receive(0.05)
            except Exception:  # the transport hiccuped; keep listening
                self.counters["rx_errors"] += 1
                log.exception("mavlink receive failed")
                continue
            for m in msgs:
                try:
                    self.handle(m)
                except Exception:
                    self.counters["rx_errors"] += 1
                    log.debug("mavlink message %s not handled", m.get_type(), exc_info=True)

    def handle(self, m) -> None:
        """Dispatch one received MAVLink message: filter, count, queue its sample.

        The receive loop calls it for every message the link returns; a program
        that reads the link itself hands its messages in here.
        """
        kind = m.get_type()
        if kind == "BAD_DATA" or kind.startswith("UNKNOWN_"):
            return
        if m.get_srcComponent() != self.config.autopilot_component_id:
            self.counters["rx_foreign"] += 1
            return
        if kind == "TIMESYNC":
            now = self._now_ns()
            if m.tc1 == 0:
                self.link.send(self.link.tx.timesync_encode(now, m.ts1))
                self.counters["tx_timesync_reply"] += 1
            elif self.timesync.on_response(m.tc1, m.ts1, now):
                self.counters["rx_timesync"] += 1
            return
        if kind not in (self._imu_type, "ATTITUDE", self._pose_type):
            self.counters["rx_ignored"] += 1
            return
        t_ap = autopilot_time_s(m)
        t = None if t_ap is None else self.timesync.to_swarm_s(t_ap)
        if t is None:
            self.counters["rx_unsynced"] += 1
            return
        if kind == self._imu_type:
            if getattr(m, "id", 0) != self.config.imu_id:  # another IMU of the autopilot
                self.counters["rx_imu_other_id"] += 1
                return
            s = imu_from_message(m, t, self.config.raw_imu_scale)
            if s is None:
                self.counters["rx_imu_rejected"] += 1
                return
            _put_latest(self._imu, s, self.counters, "rx_imu_dropped")
            self.counters["rx_imu"] += 1
        elif kind == "ATTITUDE":
            att = attitude_from_message(m, t)
            if att is None:
                self.counters["rx_attitude_rejected"] += 1
                return
            self.latest_attitude = att
            if self.pose is not None:
                self.pose.on_attitude(att)
            self.counters["rx_attitude"] += 1
        elif self.pose is not None:
            p = self.pose.on_position(m, t)
            if p is not None:
                _put_latest(self._poses, p, self.counters, "rx_pose_dropped")
                self.counters["rx_pose"] += 1


def _put_latest(q: queue.Queue, item, counters: Counter, drop_key: str) -> None:
    """Enqueue, discarding the oldest item when the consumer has fallen behind."""
    while True:
        try:
            q.put_nowait(item)
            return
        except queue.Full:
            try:
                q.get_nowait()
                counters[drop_key] += 1
            except queue.Empty:
                pass


def _drain(q: queue.Queue) -> list:
    out = []
    while True:
        try:
            out.append(q.get_nowait())
        except queue.Empty:
            return out
