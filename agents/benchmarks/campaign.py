"""Campaign benchmarks: a 20-seed paper_circle campaign with 1 and with 2 local jobs.

Each campaign is a fresh ``swarm-relnav campaign`` process (``--no-plots``)
timed from start to exit. ``campaign_paper_20_ratio`` is the 2-job time over
the 1-job time (2 cores: target <= 0.6). ``campaign_paper_20_overhead`` is
the median over the 1-job campaign's runs of what the campaign added to a run
(``overhead_s`` in ``campaign.json``: starting its process, handing the task
over and the outcome back, writing its folder) as a share of the mean run
(``run_s``: loading, setting up and running the simulation), target < 2 %;
``campaign_paper_20_fixed`` is the rest of the 1-job wall time, paid once per
campaign (interpreter start, planning, the fork server's imports, runs.csv
and the summary).
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from . import Benchmark, Row

_SEEDS = "1-20"


def _campaign(jobs: int) -> tuple[float, dict]:
    """(wall time of the command in s, its campaign.json)."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "c"
        cmd = [sys.executable, "-m", "agents", "campaign", "paper_circle", "--seeds", _SEEDS,
               "--jobs", str(jobs), "--no-plots", "--out", str(out)]
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        wall = time.perf_counter() - t0
        if proc.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)} exited with {proc.returncode}: "
                               f"{proc.stderr.strip()[-300:]}")
        return wall, json.loads((out / "campaign.json").read_text())


def _paper_20() -> list[Row]:
    wall1, doc1 = _campaign(1)
    wall2, _ = _campaign(2)
    ratio = wall2 / wall1
    runs = doc1["runs"]
    run_s = [r["run_s"] for r in runs]
    slot_s = [r["run_s"] + r["overhead_s"] for r in runs]
    overhead = statistics.median(r["overhead_s"] for r in runs) / statistics.mean(run_s)
    return [Row("campaign_paper_20_jobs1", wall1, "s", "", None),
            Row("campaign_paper_20_jobs2", wall2, "s", "", None),
            Row("campaign_paper_20_ratio", ratio, "jobs2/jobs1", "<= 0.6", ratio <= 0.6),
            Row("campaign_paper_20_overhead", 100.0 * overhead, "% of a run", "< 2",
                overhead < 0.02),
            Row("campaign_paper_20_fixed", wall1 - sum(slot_s), "s", "", None)]


def benchmarks() -> list[Benchmark]:
    return [Benchmark("campaign_paper_20", _paper_20)]
