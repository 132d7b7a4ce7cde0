"""Swarm-simulator benchmarks: real-time factor of the scenarios, memory over long runs.

Each run is a fresh ``swarm-relnav sim`` process (``--no-plots --no-trace``);
its real-time factor comes from its metrics.json and its peak RSS from
``wait4``. ``sim_swarm_large_rss_ratio`` runs swarm_large for 60 s and for
600 s simulated (about a minute and a half of wall time on two cores).
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from . import Benchmark, Row


def _sim(scenario: str, duration_s: float | None = None) -> tuple[float, float]:
    """(real-time factor, peak RSS in MiB) of one simulator process."""
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "agents", "sim", scenario, "--no-plots", "--no-trace",
               "--out", tmp]
        if duration_s is not None:
            cmd += ["--duration", str(duration_s)]
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        _, status, usage = os.wait4(proc.pid, 0)
        proc.returncode = os.waitstatus_to_exitcode(status)
        if proc.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)} exited with {proc.returncode}")
        doc = json.loads((Path(tmp) / "metrics.json").read_text())
    return float(doc["realtime_factor"]), usage.ru_maxrss / 1024.0


def _paper() -> list[Row]:
    rt = statistics.median(_sim("paper_circle")[0] for _ in range(3))
    return [Row("sim_paper_circle", rt, "x realtime", ">= 25", rt >= 25.0)]


def _swarm_large() -> list[Row]:
    rt60, rss60 = _sim("swarm_large", 60.0)
    rt600, rss600 = _sim("swarm_large", 600.0)
    ratio = rss600 / rss60
    rt = statistics.median([rt60, rt600])
    return [Row("sim_swarm_large", rt, "x realtime", ">= 5", rt >= 5.0),
            Row("sim_swarm_large_rss_60s", rss60, "MiB", "", None),
            Row("sim_swarm_large_rss_ratio", ratio, "600s/60s", "<= 1.10", ratio <= 1.10)]


def benchmarks() -> list[Benchmark]:
    return [Benchmark("sim_paper_circle", _paper), Benchmark("sim_swarm_large", _swarm_large)]
