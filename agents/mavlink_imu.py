"""An agent's own sensors from its autopilot over MAVLink: the UAV's IMU
(``--imu mavlink``) and the rover's pose (``--pose local_position_ned|global_position_int``).

`MavlinkImu` offers the same ``until(t_end_s)`` as the simulated IMU, fed by the
bridge's HIGHRES_IMU (or SCALED_IMU / RAW_IMU) samples, already mapped onto
swarm time by TIMESYNC and converted to SI (`swarm_relnav.mavlink.imu_in`).
A sample stamped after ``t_end_s`` waits for the next call, so the filter
integrates every sample once, in order; one that is not newer than its
predecessor (a repeated or reordered datagram) is counted and skipped.

An autopilot that sends nothing in the first `FIRST_SAMPLE_S` of swarm time after
the first call ends the agent with `NoImuError` (the link or the autopilot's
stream rates are wrong: running on without an IMU would only produce nulls).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterator

import numpy as np

from swarm_relnav.errors import RelnavError

__all__ = ["FIRST_SAMPLE_S", "MavlinkImu", "MavlinkPose", "NoImuError"]

#: Swarm time after the first `MavlinkImu.until` call by which a first sample must have come, s.
FIRST_SAMPLE_S = 2.0


class NoImuError(RelnavError):
    """The autopilot sent no IMU sample in the first `FIRST_SAMPLE_S`."""


class MavlinkImu:
    """IMU samples of the autopilot, from a running `swarm_relnav.mavlink.MavlinkBridge`."""

    def __init__(self, bridge) -> None:
        self.bridge = bridge
        self._pending: deque = deque()
        self._t_last = -np.inf
        self._t_first_call: float | None = None
        self.samples = 0
        self.skipped = 0

    def until(self, t_end_s: float) -> Iterator[tuple[float, np.ndarray, np.ndarray]]:
        """Samples with time <= ``t_end_s`` not yet returned: (t, w_ib_b, f_b).

        Raises
        ------
        NoImuError
            No sample arrived within `FIRST_SAMPLE_S` of the first call.
        """
        self._pending.extend(self.bridge.drain_imu())
        self._watch(t_end_s)
        while self._pending and self._pending[0].t <= t_end_s:
            s = self._pending.popleft()
            if not s.t > self._t_last:
                self.skipped += 1
                continue
            self._t_last = s.t
            self.samples += 1
            yield s.t, np.asarray(s.w_ib_b), np.asarray(s.f_b)

    def wait(self, timeout_s: float) -> bool:
        """Wait up to ``timeout_s`` (s) for the bridge's next sample (kept for `until`); True
        if one came."""
        s = self.bridge.get_imu(timeout_s)
        if s is None:
            return False
        self._pending.append(s)
        return True

    def _watch(self, t_end_s: float) -> None:
        if self._t_first_call is None:
            self._t_first_call = t_end_s
        if (self.samples == 0 and not self._pending
                and t_end_s - self._t_first_call > FIRST_SAMPLE_S):
            raise NoImuError(
                f"--imu mavlink: no IMU sample from the autopilot in {FIRST_SAMPLE_S:g} s "
                f"on {self.bridge.config.url} (does it send HIGHRES_IMU on this link?)")


class MavlinkPose:
    """The rover's own pose from its autopilot (LOCAL_POSITION_NED or GLOBAL_POSITION_INT
    with ATTITUDE, `swarm_relnav.mavlink.pose_in`): the newest sample, on swarm time."""

    def __init__(self, bridge) -> None:
        self.bridge = bridge
        self.latest = None
        self.samples = 0

    def at(self, t_s: float):
        """The newest pose sample not after ``t_s`` (or the oldest one), None before any."""
        for s in self.bridge.drain_poses():
            self.samples += 1
            if self.latest is None or s.t >= self.latest.t:
                self.latest = s
        return self.latest
