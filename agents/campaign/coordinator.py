"""Run a campaign plan on an engine into its folder, resuming what is already there.

`run_campaign` claims the folder (`CampaignFolder.claim`), skips every run
whose folder holds its finished result, hands the others to the engine,
writes each run's folder as its outcome arrives, and rewrites
``campaign.json`` (at most every 2 s while running, and at the end).
SIGINT and SIGTERM set a stop flag: no run starts after it, the runs in
flight are ended and left to the next resume, and every finished run stays.
"""

from __future__ import annotations

import json
import resource
import signal
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from swarm_relnav.errors import RelnavError

from .engines import LocalEngine
from .folder import CAMPAIGN_SCHEMA, CampaignFolder, source_identity, write_json
from .plan import CampaignPlan, build_plan
from .progress import CampaignProgress

__all__ = ["CampaignResult", "run_campaign", "run_seeds"]

_WRITE_EVERY_S = 2.0


@dataclass
class CampaignResult:
    """How the campaign ended: ``status`` per run name (a `campaign.json` run record)."""

    folder: CampaignFolder
    status: dict[str, dict]
    interrupted: bool
    wall_s: float

    @property
    def failed(self) -> int:
        return sum(r["status"] == "failed" for r in self.status.values())

    @property
    def ok(self) -> int:
        return sum(r["status"] == "ok" for r in self.status.values())


def _overhead_s(outcome: dict, t_record: float) -> float | None:
    """What the campaign added to a run, s: the engine's slot beyond the run, and writing
    its folder; None if the engine does not time slots or the run has no time."""
    slot_s, run_s = outcome.get("slot_s"), outcome.get("run_s")
    if slot_s is None or run_s is None:
        return None
    return round(slot_s - run_s + time.perf_counter() - t_record, 4)


def _document(folder: CampaignFolder, plan: CampaignPlan, command: Sequence[str], engine: dict,
              status: dict[str, dict], state: str, wall_s: float) -> dict:
    runs = list(status.values())
    return {
        "schema": CAMPAIGN_SCHEMA, "campaign_id": plan.campaign_id, "command": list(command),
        "scenario": plan.scenario_name, "scenario_source": plan.scenario,
        "version": folder.version, "commit": folder.commit, **engine,
        "seeds": list(plan.seeds), "duration_s": plan.duration_s,
        "sets": {o.key: o.value for o in plan.sets},
        "sweeps": {k: list(v) for k, v in plan.sweeps},
        "points": [{"point": p.index, "sweep": dict(p.values), "scenario_sha256": p.digest}
                   for p in plan.points],
        "status": state, "wall_s": round(wall_s, 3),
        "coordinator_peak_rss_mib": round(
            resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, 1),
        "runs_total": len(runs), "runs_ok": sum(r["status"] == "ok" for r in runs),
        "runs_failed": sum(r["status"] == "failed" for r in runs),
        "runs_reused": sum(r["reused"] for r in runs),
        "runs": runs,
    }


def run_campaign(plan: CampaignPlan, out: str | Path, engine, command: Sequence[str] = (),
                 progress: bool | None = None) -> CampaignResult:
    """Run every run of ``plan`` not yet done in ``out`` on ``engine`` (module docstring)."""
    version, commit = source_identity()
    folder = CampaignFolder(Path(out), plan, version, commit)
    resumed = folder.claim()
    status: dict[str, dict] = {}
    todo = []
    for t in plan.tasks:
        done = resumed and folder.completed(t)
        status[t.name] = {"run": t.name, "point": t.point, "seed": t.seed,
                          "status": "ok" if done else "pending", "reused": done,
                          "error": None, "run_s": None, "overhead_s": None, "host": None}
        if not done:
            todo.append(t)
    desc = engine.describe()
    t0 = time.monotonic()
    write_json(folder.campaign_json,
               _document(folder, plan, command, desc, status, "running", 0.0))
    stop = threading.Event()
    main = threading.current_thread() is threading.main_thread()
    previous = {s: signal.signal(s, lambda *_: stop.set())
                for s in (signal.SIGINT, signal.SIGTERM)} if main else {}
    bar = CampaignProgress(len(todo), progress)
    last_write = time.monotonic()
    try:
        for task, outcome in engine.results(todo, stop):
            t_record = time.perf_counter()
            state = folder.record(task, outcome, plan.points[task.point].resolved)
            status[task.name].update(status=state, error=outcome.get("error"),
                                     run_s=outcome.get("run_s"), host=outcome.get("host"),
                                     overhead_s=_overhead_s(outcome, t_record))
            bar.update(state == "ok")
            if time.monotonic() - last_write >= _WRITE_EVERY_S:
                write_json(folder.campaign_json, _document(
                    folder, plan, command, desc, status, "running", time.monotonic() - t0))
                last_write = time.monotonic()
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
        bar.close()
        engine.close()
        interrupted = stop.is_set() or any(r["status"] == "pending" for r in status.values())
        wall = time.monotonic() - t0
        write_json(folder.campaign_json, _document(
            folder, plan, command, desc, status, "interrupted" if interrupted else "complete",
            wall))
    return CampaignResult(folder, status, interrupted, wall)


def run_seeds(scenario: str, seeds: Sequence[int], out: str | Path, *,
              duration_s: float | None = None, sets=(), jobs: int = 2) -> list[dict]:
    """The metrics.json documents of ``scenario`` run once per seed (in seed order) by a
    local campaign in ``out``; raises `RelnavError` if a run failed."""
    plan = build_plan(scenario, tuple(sets), (), tuple(seeds), duration_s)
    result = run_campaign(plan, out, LocalEngine(jobs), progress=False)
    bad = [f"{r['run']}: {r['error']}" for r in result.status.values() if r["status"] != "ok"]
    if bad:
        raise RelnavError("campaign runs did not finish: " + "; ".join(bad))
    return [json.loads((result.folder.run_dir(t) / "metrics.json").read_text(encoding="utf-8"))
            for t in plan.tasks]
