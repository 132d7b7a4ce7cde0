"""Swarm-simulator benchmarks: real-time factor, the plumbing's share, cost as the swarm grows.

Each run is a fresh ``swarm-relnav sim`` process (``--no-plots --no-trace``);
its wall time comes from its metrics.json (setup excluded) and its peak RSS
from ``wait4``.

- ``sim_swarm_large_rss_ratio`` runs swarm_large for 60 s and for 600 s simulated.
- ``sim_swarm_large_overhead`` is the sim's wall time over the physics it did,
  costed with this process's own ``ekf_propagate`` (with the default number of
  source-bias blocks, the filter a UAV runs), ``scan_simulate``,
  ``detect`` and ``radio_fix`` rows: one filter propagation per UAV and IMU
  sample, one simulated and detected scan per rover scan, one multilateration
  per radio fix due (the work a run without any bus would still do).
- ``sim_swarm_huge_*``: swarm_huge (64 UAVs) against swarm_large (8 UAVs),
  both for `SCALE_DURATION_S`: the wall per UAV per simulated second, their
  ratio, the peak-RSS slope over agents, its RSS at twice the duration over
  its RSS at `SCALE_DURATION_S` (memory flat over the run), and the smallest
  share of its due radio fixes any UAV fused.

`scaling_table` measures swarms made like swarm_huge with 2 UAVs per rover
(`grid_scenario`); ``python3 -m agents.benchmarks.sim`` prints it (docs/scaling.md).
"""

from __future__ import annotations

import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

from . import Benchmark, Row

#: Simulated seconds of the swarm_huge / swarm_large comparison.
SCALE_DURATION_S = 30.0


@dataclass(frozen=True)
class SimRun:
    """One simulator process: its metrics.json and its peak RSS (MiB)."""

    doc: dict
    rss_mb: float
    n_beacons: int

    @property
    def wall_per_sim_s(self) -> float:
        return self.doc["wall_s"] / self.doc["sim_duration_s"]

    @property
    def n_uavs(self) -> int:
        return len(self.doc["uavs"])

    @property
    def n_agents(self) -> int:
        return len(self.doc["uavs"]) + len(self.doc["ugvs"]) + self.n_beacons

    def worst_radio_share(self) -> float:
        """Smallest fused / due share of radio fixes over the UAVs (1.0 with nothing due)."""
        shares = [f["radio"]["fused"] / f["radio"]["due"]
                  for f in (m.get("fix_flow", {}) for m in self.doc["uavs"].values())
                  if f.get("radio", {}).get("due")]
        return min(shares, default=1.0)


def run_sim(scenario: str, duration_s: float | None = None) -> SimRun:
    """Run ``swarm-relnav sim`` on ``scenario`` (a name or a path) in a fresh process."""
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
        resolved = (Path(tmp) / "scenario.resolved.toml").read_text()
    return SimRun(doc, usage.ru_maxrss / 1024.0, resolved.count("[[beacon]]"))


def _paper() -> list[Row]:
    rt = statistics.median(run_sim("paper_circle").doc["realtime_factor"] for _ in range(3))
    return [Row("sim_paper_circle", rt, "x realtime", ">= 25", rt >= 25.0)]


def _swarm_large() -> list[Row]:
    r60, r600 = run_sim("swarm_large", 60.0), run_sim("swarm_large", 600.0)
    ratio = r600.rss_mb / r60.rss_mb
    rt = statistics.median([r60.doc["realtime_factor"], r600.doc["realtime_factor"]])
    return [Row("sim_swarm_large", rt, "x realtime", ">= 5", rt >= 5.0),
            Row("sim_swarm_large_rss_60s", r60.rss_mb, "MiB", "", None),
            Row("sim_swarm_large_rss_ratio", ratio, "600s/60s", "<= 1.10", ratio <= 1.10)]


def physics_s(doc: dict, imu_rate_hz: float, costs_s: dict[str, float]) -> float:
    """The physics (s) a run did, costed per unit: see the module docstring.

    ``costs_s``: seconds per ``ekf_propagate`` step, ``scan_simulate``, ``detect`` and
    ``radio_fix``.
    """
    propagations = len(doc["uavs"]) * imu_rate_hz * doc["sim_duration_s"]
    scans = sum(g["scans"] for g in doc["ugvs"].values())
    radio = sum(m.get("fix_flow", {}).get("radio", {}).get("due", 0)
                for m in doc["uavs"].values())
    return (propagations * costs_s["ekf_propagate"]
            + scans * (costs_s["scan_simulate"] + costs_s["detect"])
            + radio * costs_s["radio_fix"])


def physics_costs_s() -> dict[str, float]:
    """Seconds per unit of physics, from this process's nav, laser and radio rows."""
    from swarm_relnav.aiding import AidingConfig

    from . import laser, nav, radio

    # The filter a UAV of the simulator runs: the core states and its source-bias blocks.
    n_bias = AidingConfig().max_bias_sources
    rows = {r.name: r for r in [*nav.propagate_rows(n_bias, "ekf_propagate"),
                                *laser.simulate_rows(), *laser.detect_rows(),
                                *radio.fix_rows()]}
    return {"ekf_propagate": 1.0 / rows["ekf_propagate"].value,
            "scan_simulate": rows["scan_simulate"].value * 1e-6,
            "detect": rows["detect"].value * 1e-6,
            "radio_fix": rows["radio_fix"].value * 1e-6}


def _overhead() -> list[Row]:
    from agents.scenario import load_scenario

    run = run_sim("swarm_large", SCALE_DURATION_S)
    costs = physics_costs_s()
    imu_rate_hz = load_scenario("swarm_large").uavs[0].imu_rate_hz
    ratio = run.doc["wall_s"] / physics_s(run.doc, imu_rate_hz, costs)
    return [Row("sim_swarm_large_overhead", ratio, "wall/physics", "<= 2", ratio <= 2.0),
            Row("sim_swarm_large_rt_30s", run.doc["realtime_factor"], "x realtime", "", None)]


def _huge() -> list[Row]:
    large = run_sim("swarm_large", SCALE_DURATION_S)
    huge = run_sim("swarm_huge", SCALE_DURATION_S)
    huge2 = run_sim("swarm_huge", 2 * SCALE_DURATION_S)
    per_uav_large = large.wall_per_sim_s / large.n_uavs
    per_uav_huge = huge.wall_per_sim_s / huge.n_uavs
    ratio = per_uav_huge / per_uav_large
    slope = (huge.rss_mb - large.rss_mb) / (huge.n_agents - large.n_agents)
    flat = huge2.rss_mb / huge.rss_mb
    share = min(huge.worst_radio_share(), huge2.worst_radio_share())
    return [Row("sim_swarm_huge", ratio, "per-UAV x", "<= 1.5", ratio <= 1.5),
            Row("sim_swarm_huge_ms_per_uav", per_uav_huge * 1e3, "ms/UAV/s", "", None),
            Row("sim_swarm_huge_rss_slope", slope, "MiB/agent", "", None),
            Row("sim_swarm_huge_rss_ratio", flat, f"{2 * SCALE_DURATION_S:g}s/"
                f"{SCALE_DURATION_S:g}s", "<= 1.10", flat <= 1.10),
            Row("sim_swarm_huge_radio_share", share, "fused/due", ">= 0.95", share >= 0.95)]


def benchmarks() -> list[Benchmark]:
    return [Benchmark("sim_paper_circle", _paper), Benchmark("sim_swarm_large", _swarm_large),
            Benchmark("sim_swarm_large_overhead", _overhead),
            Benchmark("sim_swarm_huge", _huge)]


def grid_scenario(n_rovers: int, duration_s: float, columns: int = 8) -> str:
    """A scenario made like swarm_huge (TOML text): ``n_rovers`` on a 40 m grid, two UAVs
    around each, one radio group.

    The anchors are a ground lattice 80 m apart around the grid plus a 10 m mast at the
    centre of each lattice cell, so every mover has four anchors in range.
    """
    from agents.scenario import read_scenario_file
    from swarm_relnav.config import dumps

    data, _ = read_scenario_file("swarm_huge")
    cols = min(columns, n_rovers)
    rows = math.ceil(n_rovers / cols)
    an = math.ceil(40.0 * cols / 80.0) + 1
    ae = math.ceil(40.0 * rows / 80.0) + 1
    rovers, ground, masts = data["ugv"][0], data["beacon"][0], data["beacon"][1]
    rovers["count"], rovers["layout"]["columns"] = n_rovers, cols
    ground["count"], ground["layout"]["columns"] = an * ae, an
    masts["count"], masts["layout"]["columns"] = (an - 1) * (ae - 1), an - 1
    for group in data["uav"]:
        group["count"] = n_rovers
    data["name"], data["duration_s"] = f"grid{2 * n_rovers}", float(duration_s)
    data["description"] = f"{2 * n_rovers} UAVs, {n_rovers} UGVs, made like swarm_huge"
    return dumps(data)


def scaling_table(n_rovers: tuple[int, ...] = (4, 8, 16, 32), duration_s: float = 30.0
                  ) -> list[str]:
    """Markdown rows: one `grid_scenario` run per size (docs/scaling.md's table)."""
    lines = ["| UAVs / rovers / anchors | agents | wall per simulated s | real-time factor "
             "| peak RSS | bus delivered / published | radio fused / due (worst UAV) "
             "| worst UAV 3D RMS |", "|---|---|---|---|---|---|---|---|"]
    with tempfile.TemporaryDirectory() as tmp:
        for n in n_rovers:
            path = Path(tmp) / f"grid{2 * n}.toml"
            path.write_text(grid_scenario(n, duration_s))
            r = run_sim(str(path))
            bus = r.doc["bus"]
            worst = max(m["pos_err_rms_m"] for m in r.doc["uavs"].values())
            lines.append(
                f"| {r.n_uavs} / {len(r.doc['ugvs'])} / {r.n_beacons} | {r.n_agents} "
                f"| {1e3 * r.wall_per_sim_s:.0f} ms | {r.doc['realtime_factor']:.1f}x "
                f"| {r.rss_mb:.0f} MiB | {bus['delivered'] / bus['published']:.1f} "
                f"| {r.worst_radio_share():.3f} | {worst:.2f} m |")
    return lines


if __name__ == "__main__":
    print("\n".join(scaling_table()))
