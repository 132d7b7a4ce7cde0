"""What a campaign runs: the grid of sweep points times the seeds, each run resolved up front.

Every sweep point's scenario (the file, then the ``--set`` overrides, then the
point's sweep values) is loaded and validated before anything runs, so a bad
key or value ends the command with one line naming it. Each run is a
`RunTask`: small, picklable, self-contained (a worker loads the scenario
itself and checks that its resolved digest is the coordinator's).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import re
from collections.abc import Sequence
from dataclasses import dataclass, field

from swarm_relnav.errors import ConfigError

from ..overrides import Override
from ..scenario import (
    BUILTIN,
    Scenario,
    load_scenario,
    resolve_scenario,
    scenario_digest,
    scenario_table,
)

__all__ = ["parse_seeds", "SweepPoint", "RunTask", "CampaignPlan", "build_plan", "load_task"]

_RANGE = re.compile(r"(\d+)-(\d+)")


def parse_seeds(text: str) -> tuple[int, ...]:
    """``1-50``, ``1,4,9`` or a mix (``1-3,10``) as distinct seeds in the order given."""
    seeds: list[int] = []
    for part in text.split(","):
        part = part.strip()
        m = _RANGE.fullmatch(part)
        if m:
            lo, hi = int(m.group(1)), int(m.group(2))
            if hi < lo:
                raise ConfigError(f"--seeds {text!r}: range {part} runs backwards")
            seeds.extend(range(lo, hi + 1))
        elif part.isdigit():
            seeds.append(int(part))
        else:
            raise ConfigError(f"--seeds {text!r}: expected N, N-M or a comma list of them")
    if len(set(seeds)) != len(seeds):
        raise ConfigError(f"--seeds {text!r}: a seed is given twice")
    return tuple(seeds)


@dataclass(frozen=True)
class SweepPoint:
    """One point of the sweep grid: its index, its values by key, its resolved scenario digest."""

    index: int
    values: tuple[tuple[str, object], ...]
    digest: str
    resolved: dict = field(default_factory=dict, compare=False, repr=False)  # scenario_table

    def label(self) -> str:
        """``key=value, ...`` (``-`` without a sweep)."""
        return ", ".join(f"{k}={json.dumps(v)}" for k, v in self.values) or "-"


@dataclass(frozen=True)
class RunTask:
    """One run: what a worker needs to load, check and run it."""

    name: str                       # folder name in the campaign's runs/
    point: int
    seed: int
    scenario: str                   # built-in name or absolute path
    overrides: tuple[Override, ...]
    duration_s: float | None
    digest: str                     # the resolved scenario's `scenario_digest`


@dataclass(frozen=True)
class CampaignPlan:
    scenario_name: str
    scenario: str
    sets: tuple[Override, ...]
    sweeps: tuple[tuple[str, tuple], ...]
    seeds: tuple[int, ...]
    duration_s: float | None
    points: tuple[SweepPoint, ...]
    tasks: tuple[RunTask, ...]

    @property
    def campaign_id(self) -> str:
        """SHA-256 over every run's name, seed and scenario digest: equal iff same campaign."""
        text = json.dumps([[t.name, t.seed, t.digest] for t in self.tasks])
        return hashlib.sha256(text.encode()).hexdigest()


def load_task(task: RunTask) -> Scenario:
    """The scenario a task runs, resolved as its plan resolved it (`ConfigError` otherwise)."""
    sc = load_scenario(task.scenario, task.overrides)
    if task.duration_s is not None:
        sc = sc.with_duration(task.duration_s)
    digest = scenario_digest(sc)
    if digest != task.digest:
        raise ConfigError(f"run {task.name}: the scenario resolves differently here "
                          f"(digest {digest[:12]}, campaign {task.digest[:12]}): another "
                          "scenario file or package version on this worker?")
    return sc


def _run_name(point: int, n_points: int, seed: int) -> str:
    return f"seed{seed:04d}" if n_points == 1 else f"p{point:02d}-seed{seed:04d}"


def build_plan(scenario: str, sets: Sequence[Override], sweeps: Sequence[tuple[str, list]],
               seeds: Sequence[int], duration_s: float | None = None) -> CampaignPlan:
    """Resolve and validate every sweep point; one `RunTask` per (point, seed)."""
    if not seeds:
        raise ConfigError("--seeds: no seeds")
    keys = [k for k, _ in sweeps]
    if len(set(keys)) != len(keys):
        raise ConfigError("--sweep: a key is swept twice")
    source = scenario if scenario in BUILTIN else str(resolve_scenario(scenario).resolve())
    combos = list(itertools.product(*(vals for _, vals in sweeps))) if sweeps else [()]
    points, tasks = [], []
    for i, combo in enumerate(combos):
        values = tuple(zip(keys, combo, strict=True))
        overrides = (*sets, *(Override(k, v) for k, v in values))
        sc = load_scenario(source, overrides)
        if duration_s is not None:
            sc = sc.with_duration(duration_s)
        digest = scenario_digest(sc)
        points.append(SweepPoint(i, values, digest, scenario_table(sc)))
        tasks.extend(RunTask(_run_name(i, len(combos), s), i, s, source, overrides, duration_s,
                             digest) for s in seeds)
    return CampaignPlan(sc.name, source, tuple(sets), tuple((k, tuple(v)) for k, v in sweeps),
                        tuple(seeds), duration_s, tuple(points), tuple(tasks))
