"""What a campaign reports from its run folders: ``runs.csv``, the summary table, the plots.

Everything is read back from the run folders (``metrics.json``,
``series.json``) one run at a time, so the coordinator holds per run only the
few figures it tabulates, never a run's documents.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from .plan import CampaignPlan

__all__ = ["write_runs_csv", "summary_table", "make_campaign_plots", "key_unit"]

_SUMMARY = (("pos_err_rms_m", "3D RMS m", 3), ("pos_err_max_m", "max m", 3),
            ("nees_pos_in95_frac", "NEES in95", 2), ("fixes_fused", "fixes fused", 0),
            ("resets", "resets", 0))
_UNITS = (("_m_s", "m/s"), ("_rad_s", "rad/s"), ("_deg_s", "deg/s"), ("_m", "m"), ("_s", "s"),
          ("_hz", "Hz"), ("_deg", "deg"), ("_rad", "rad"), ("_mg", "mg"))


def key_unit(key: str) -> str:
    """Unit of a scenario key from its suffix (``sigma_m`` -> m), ``-`` if it has none."""
    for suffix, unit in _UNITS:
        if key.endswith(suffix):
            return unit
    return "-"


def _read(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def _flat(block: Mapping, prefix: str = "") -> dict:
    out = {}
    for k, v in block.items():
        if isinstance(v, Mapping):
            out.update(_flat(v, f"{prefix}{k}."))
        elif isinstance(v, list):
            out[f"{prefix}{k}"] = json.dumps(v, separators=(",", ":"))
        else:
            out[f"{prefix}{k}"] = "" if v is None else v
    return out


def write_runs_csv(path: Path, plan: CampaignPlan, run_dir, status: Mapping[str, dict]) -> Path:
    """``runs.csv``: one row per run x UAV (a failed run: one row, no UAV), sweep values,
    seed, status, error, then every per-UAV metric (``fixes_fused.KIND`` flattened,
    lists as JSON). Two passes over the folders: the columns, then the rows."""
    sweep_keys = [k for k, _ in plan.sweeps]
    metric_cols: dict[str, None] = {}
    for task in plan.tasks:
        doc = _read(run_dir(task) / "metrics.json") if status[task.name]["status"] == "ok" \
            else None
        for block in (doc or {}).get("uavs", {}).values():
            metric_cols.update(dict.fromkeys(_flat(block)))
    cols = ["run", "point", *sweep_keys, "seed", "status", "error", "uav", *metric_cols]
    tmp = path.with_name(path.name + ".tmp")
    with tmp.open("w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, cols)
        w.writeheader()
        for task in plan.tasks:
            rec = status[task.name]
            base = {"run": task.name, "point": task.point, "seed": task.seed,
                    "status": rec["status"], "error": rec.get("error") or "",
                    **{k: json.dumps(v) if isinstance(v, list | dict) else v
                       for k, v in plan.points[task.point].values}}
            doc = _read(run_dir(task) / "metrics.json") if rec["status"] == "ok" else None
            uavs = (doc or {}).get("uavs", {})
            if not uavs:
                w.writerow(base)
            for uav, block in uavs.items():
                w.writerow({**base, "uav": uav, **_flat(block)})
    tmp.replace(path)
    return path


def _collect(plan: CampaignPlan, run_dir, status: Mapping[str, dict]):
    """Per (point, uav): {metric: [per-run values]}, and failed runs per point."""
    table: dict[tuple[int, str], dict[str, list]] = {}
    failed = [0] * len(plan.points)
    for task in plan.tasks:
        if status[task.name]["status"] != "ok":
            failed[task.point] += status[task.name]["status"] == "failed"
            continue
        doc = _read(run_dir(task) / "metrics.json") or {}
        for uav, b in doc.get("uavs", {}).items():
            row = table.setdefault((task.point, uav), {k: [] for k, _, _ in _SUMMARY})
            for k, _, _ in _SUMMARY:
                v = sum(b[k].values()) if k == "fixes_fused" else b.get(k)
                row[k].append(math.nan if v is None else float(v))
    return table, failed


def _stat(values: Sequence[float], digits: int) -> str:
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if not v.size:
        return "-"
    med, p5, p95 = np.percentile(v, [50, 5, 95])
    return f"{med:.{digits}f} [{p5:.{digits}f}, {p95:.{digits}f}]"


def summary_table(plan: CampaignPlan, run_dir, status: Mapping[str, dict]) -> str:
    """Per sweep point and UAV: median [5th, 95th percentile] over the finished runs of
    3D RMS, max, NEES in95, fixes fused (all kinds) and resets; runs and failed runs."""
    table, failed = _collect(plan, run_dir, status)
    head = ["point", "sweep", "uav", "runs", "failed", *(label for _, label, _ in _SUMMARY)]
    rows = []
    for p in plan.points:
        uavs = sorted(u for (i, u) in table if i == p.index) or ["-"]
        for uav in uavs:
            vals = table.get((p.index, uav))
            n = len(vals["pos_err_rms_m"]) if vals else 0
            rows.append([str(p.index), p.label(), uav, str(n), str(failed[p.index]),
                         *(_stat(vals[k], d) if vals else "-" for k, _, d in _SUMMARY)])
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip()
             for r in [head, *rows]]
    lines.append("values: median [5th, 95th percentile] over the runs")
    return "\n".join(lines)


def _series_by_point(plan: CampaignPlan, run_dir, status, point: int):
    """Per UAV: (errors of all runs, in95 per run, {t: [nees sum, count]})."""
    out: dict[str, tuple[list, list, dict]] = {}
    for task in plan.tasks:
        if task.point != point or status[task.name]["status"] != "ok":
            continue
        series = _read(run_dir(task) / "series.json") or {}
        doc = _read(run_dir(task) / "metrics.json") or {}
        for uav, s in series.get("uavs", {}).items():
            errs, in95, acc = out.setdefault(uav, ([], [], {}))
            errs.extend(s["pos_err_m"])
            f = doc.get("uavs", {}).get(uav, {}).get("nees_pos_in95_frac")
            in95.append(math.nan if f is None else f)
            for t, nees in zip(s["t_s"], s["nees_pos"], strict=True):
                a = acc.setdefault(t, [0.0, 0])
                a[0] += nees
                a[1] += 1
    return out


def make_campaign_plots(out: Path, plan: CampaignPlan, run_dir, status) -> list[Path]:
    """``consistency_PNT_UAV.png`` per sweep point and UAV; ``sweep_KEY_UAV.png`` per swept
    key and UAV (the other keys' points pooled)."""
    from swarm_relnav.sim.campaign_plots import consistency_figure, sweep_figure

    written = []
    for p in plan.points:
        for uav, (errs, in95, acc) in sorted(_series_by_point(plan, run_dir, status,
                                                              p.index).items()):
            t = np.array(sorted(acc))
            n = np.array([acc[k][1] for k in t], dtype=float)
            mean = np.array([acc[k][0] for k in t]) / np.maximum(n, 1)
            name = f"consistency_{uav}.png" if len(plan.points) == 1 \
                else f"consistency_p{p.index:02d}_{uav}.png"
            title = f"{plan.scenario_name} {uav}" + ("" if not p.values else f", {p.label()}")
            written.append(consistency_figure(out / name, title, np.array(errs), np.array(in95),
                                              t, mean, n))
    table, _ = _collect(plan, run_dir, status)
    uavs = sorted({u for _, u in table})
    for ki, (key, vals) in enumerate(plan.sweeps):
        numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in vals)
        for uav in uavs:
            per = {m: [[] for _ in vals] for m in ("pos_err_rms_m", "pos_err_max_m",
                                                   "nees_pos_in95_frac")}
            for p in plan.points:
                j = vals.index(p.values[ki][1])
                for m in per:
                    per[m][j].extend((table.get((p.index, uav)) or {}).get(m, []))
            path = out / f"sweep_{key.replace('.', '_')}_{uav}.png"
            written.append(sweep_figure(path, f"{plan.scenario_name} {uav}: {key}", key,
                                        [json.dumps(v) for v in vals],
                                        list(vals) if numeric else None,
                                        {m: [np.array(v) for v in per[m]] for m in per},
                                        key_unit(key)))
    return written
