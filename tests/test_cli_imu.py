"""An autopilot IMU that never speaks ends the UAV agent with one line and exit 2."""

from __future__ import annotations

import sys
import time
from types import SimpleNamespace

import numpy as np
import pytest
from conftest import ChildProcess, free_udp_port

from agents.mavlink_imu import FIRST_SAMPLE_S, MavlinkImu, NoImuError


class _Bridge:
    """Hands out the samples queued in ``pending`` (swarm s) once each, as the bridge does."""

    def __init__(self) -> None:
        self.config = SimpleNamespace(url="udpin:0.0.0.0:14540")
        self.pending: list = []

    def drain_imu(self) -> list:
        out, self.pending = self.pending, []
        return out

    def send(self, *t_s: float) -> None:
        self.pending += [SimpleNamespace(t=t, w_ib_b=np.zeros(3), f_b=np.array([0, 0, -9.8]))
                         for t in t_s]


def test_no_sample_in_the_first_seconds_is_an_error():
    imu = MavlinkImu(_Bridge())
    assert list(imu.until(10.0)) == []
    assert list(imu.until(10.0 + FIRST_SAMPLE_S)) == []
    with pytest.raises(NoImuError, match="no IMU sample from the autopilot in 2 s on udpin"):
        list(imu.until(10.0 + FIRST_SAMPLE_S + 0.1))


@pytest.mark.processes
def test_a_uav_agent_without_autopilot_imu_exits_2(tmp_path):
    """Given no autopilot on the link, when a UAV agent runs on --imu mavlink, then it
    says so in one line and exits 2 (it does not run to the end with null metrics)."""
    url = f"udpin:127.0.0.1:{free_udp_port()}"
    argv = [sys.executable, "-m", "agents", "agent", "uav", "--id", "uav1", "--imu", "mavlink",
            "--mavlink", url, "--epoch", f"{time.time():.3f}", "--speed", "1"]
    with ChildProcess(argv, cwd=tmp_path) as proc:
        assert proc.wait(60.0) == 2, proc.stderr_tail()
        err = proc.stderr_tail().splitlines()
        assert len(err) == 1 and "no IMU sample from the autopilot" in err[0] and url in err[0]
