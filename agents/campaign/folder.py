"""A campaign's folder: one run folder per (sweep point, seed), ``campaign.json`` beside them.

Layout::

    OUT/campaign.json              schema swarm-relnav/campaign/1 (docs/outputs.md)
    OUT/runs.csv                   one row per run x UAV
    OUT/runs/NAME/metrics.json     the run's metrics (schema swarm-relnav/metrics/1)
    OUT/runs/NAME/series.json      NEES and 3D error per UAV on a 1 s grid
    OUT/runs/NAME/scenario.resolved.toml   the scenario exactly as it ran
    OUT/runs/NAME/run.json         seed, sweep values, scenario digest, version, commit,
                                   status, error, and the equivalent ``sim`` command
    OUT/runs/NAME/error.txt        the traceback of a run that raised

A run counts as done (and is skipped when the campaign resumes) only if its
``run.json`` says ``ok`` for the same scenario digest, package version and
source commit and its ``metrics.json`` is complete (not ``partial``).
``run.json`` is written last, each file under a temporary name then renamed,
so a run stopped halfway is never taken for a finished one.
"""

from __future__ import annotations

import importlib.metadata
import json
import os
import subprocess
from collections.abc import Mapping
from pathlib import Path

from swarm_relnav.config import dumps, toml_value
from swarm_relnav.errors import ConfigError
from swarm_relnav.sim.metrics import write_metrics, write_series

from ..scenario import RESOLVED_NAME
from .plan import CampaignPlan, RunTask

__all__ = ["CAMPAIGN_SCHEMA", "RUN_SCHEMA", "source_identity", "CampaignFolder", "write_json"]

CAMPAIGN_SCHEMA = "swarm-relnav/campaign/1"
RUN_SCHEMA = "swarm-relnav/campaign-run/1"


def source_identity() -> tuple[str, str | None]:
    """(package version, source commit): ``git rev-parse HEAD`` of the checkout the code runs
    from, ``+dirty`` if tracked files differ from it; None outside a git checkout."""
    try:
        version = importlib.metadata.version("swarm-relnav")
    except importlib.metadata.PackageNotFoundError:
        version = "unknown"
    root = Path(__file__).resolve().parents[2]
    try:
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True,
                              text=True, timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain",
                                "--untracked-files=no"], capture_output=True, text=True,
                               timeout=10, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return version, None
    return version, head + ("+dirty" if dirty else "")


def write_json(path: Path, doc) -> None:
    """``doc`` as indented JSON, written to a temporary name and renamed."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(doc, indent=2, allow_nan=False) + "\n", encoding="utf-8")
    os.replace(tmp, path)


class CampaignFolder:
    """The output folder of one campaign (module docstring)."""

    def __init__(self, out: Path, plan: CampaignPlan, version: str, commit: str | None) -> None:
        self.out = Path(out)
        self.plan = plan
        self.version = version
        self.commit = commit

    @property
    def campaign_json(self) -> Path:
        return self.out / "campaign.json"

    def run_dir(self, task: RunTask) -> Path:
        return self.out / "runs" / task.name

    def claim(self) -> bool:
        """Make the folder ours; True if it holds this campaign already (a resume).

        Raises `ConfigError` for a non-empty folder of another campaign or of none.
        """
        if not self.out.exists() or not any(self.out.iterdir()):
            self.out.mkdir(parents=True, exist_ok=True)
            return False
        try:
            doc = json.loads(self.campaign_json.read_text(encoding="utf-8"))
            theirs = doc["campaign_id"]
        except (OSError, ValueError, KeyError, TypeError):
            raise ConfigError(f"--out {self.out}: the folder is not empty and holds no "
                              "campaign; choose another") from None
        if theirs != self.plan.campaign_id:
            raise ConfigError(f"--out {self.out}: holds another campaign "
                              f"({doc.get('command', '?')!s:.120}); choose another folder")
        return True

    def completed(self, task: RunTask) -> bool:
        """True if the run's folder holds its finished result (module docstring)."""
        d = self.run_dir(task)
        try:
            rec = json.loads((d / "run.json").read_text(encoding="utf-8"))
            metrics = json.loads((d / "metrics.json").read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return False
        return (rec.get("status") == "ok" and rec.get("scenario_sha256") == task.digest
                and rec.get("version") == self.version and rec.get("commit") == self.commit
                and rec.get("seed") == task.seed and not metrics.get("partial", False))

    def sim_command(self, task: RunTask) -> list[str]:
        """The ``swarm-relnav sim`` command line that reproduces the run."""
        cmd = ["swarm-relnav", "sim", task.scenario, "--seed", str(task.seed), "--no-trace"]
        if task.duration_s is not None:
            cmd += ["--duration", repr(task.duration_s)]
        for ov in task.overrides:
            cmd += ["--set", f"{ov.key}={toml_value(ov.value)}"]
        return cmd

    def record(self, task: RunTask, outcome: Mapping, resolved: Mapping) -> str:
        """Write the run's folder from its outcome; returns ``"ok"`` or ``"failed"``."""
        d = self.run_dir(task)
        d.mkdir(parents=True, exist_ok=True)
        (d / "run.json").unlink(missing_ok=True)
        status = "ok" if outcome.get("metrics") is not None else "failed"
        (d / RESOLVED_NAME).write_text(dumps({**resolved, "seed": task.seed}), encoding="utf-8")
        if status == "ok":
            write_metrics(d / "metrics.json", outcome["metrics"])
            write_series(d / "series.json", outcome["series"])
            (d / "error.txt").unlink(missing_ok=True)
        else:
            for stale in ("metrics.json", "series.json", "error.txt"):
                (d / stale).unlink(missing_ok=True)
            if outcome.get("traceback"):
                (d / "error.txt").write_text(outcome["traceback"], encoding="utf-8")
        point = self.plan.points[task.point]
        write_json(d / "run.json", {
            "schema": RUN_SCHEMA, "run": task.name, "point": task.point, "seed": task.seed,
            "sweep": dict(point.values), "scenario_sha256": task.digest,
            "version": self.version, "commit": self.commit, "status": status,
            "error": outcome.get("error"), "run_s": outcome.get("run_s"),
            "host": outcome.get("host"), "sim_command": self.sim_command(task)})
        return status
