"""PNG plots of a run from its trace (`swarm_relnav.sim.trace.Trace`), drawn with matplotlib's Agg.

Figures are built on `matplotlib.figure.Figure` directly (no pyplot, no GUI,
no global backend switch), so plotting is safe inside any process. Long series
are decimated to at most `MAX_LINE_POINTS` points per line.

Files (``UAV``/``UGV`` are agent ids):

``flight_paths_UAV.png`` (paper Fig. 8)
    Truth, pure INS and integrated solution: top view (E vs N) and height
    (-D) over time; with a pure-INS run, a second column zoomed to the truth so
    both the drift and the integrated solution are readable.
``errors_UAV.png`` (paper Fig. 9)
    Altitude error with the ±3σ band, horizontal and 3D position error with
    their 3σ bound, and (with a pure-INS run) integrated vs pure-INS 3D error on
    a log scale; fix times as ticks at the top, aiding modes as background spans.
``laser_plane_UGV.png`` (paper Fig. 7/11)
    Detected hit points in the scan plane (x_s, y_s) coloured by time, the true
    target centres and the UGV at the origin; and a zoom on one plane crossing
    (the short detection with the most points): each scan's hits, plain centroid and true centre.
``aiding_UAV.png`` (only when a UAV used more than one mode)
    The aiding mode over time and the fixes fused by kind.
``overview.png`` (only for runs with more than one UAV)
    Every UAV's truth path in top view, with UGV and beacon positions from ``extras``.
``source_bias_UAV.png`` (`bias_plots`, from ``series.json``; UAVs whose sources declare a
    shared error)
    Per source and axis of n: the filter's estimate of the error the source's fixes
    share, its ±3σ band, and the simulated truth of it.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from swarm_relnav.sim.trace import Trace

__all__ = ["MAX_LINE_POINTS", "MAX_SCATTER_POINTS", "PAPER_FOV_RAD", "make_plots",
           "bias_plots"]

MAX_LINE_POINTS = 2000
MAX_SCATTER_POINTS = 20000
_DPI = 100
_C_TRUTH, _C_INS, _C_EST = "black", "tab:red", "tab:blue"
_MODE_COLOURS = {"none": "0.6", "laser": "tab:orange", "radio": "tab:green"}
_OTHER_COLOURS = ("tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan")
#: The paper's field of view: rays from -45 deg to 225 deg, measured from x_s towards y_s.
PAPER_FOV_RAD = (math.radians(-45.0), math.radians(225.0))
#: Detection rows closer in time than this belong to one plane crossing, s.
_EVENT_GAP_S = 0.1
#: Longest detection (in scans) shown in the zoom of the laser-plane plot.
_MAX_ZOOM_SCANS = 12
#: Fix times are drawn across the error panels only up to this many fixes (else only in the strip).
_MAX_FIX_LINES = 60


def _every(n: int, max_points: int) -> slice:
    return slice(None, None, max(1, math.ceil(n / max_points)))


def _mode_colour(mode: str, modes: list[str]) -> str:
    if mode in _MODE_COLOURS:
        return _MODE_COLOURS[mode]
    others = [m for m in modes if m not in _MODE_COLOURS]
    return _OTHER_COLOURS[others.index(mode) % len(_OTHER_COLOURS)]


def _mode_runs(t: np.ndarray, modes: np.ndarray) -> list[tuple[float, float, str]]:
    """Contiguous (t_start, t_end, mode) runs of the per-sample aiding column."""
    if len(t) == 0:
        return []
    change = np.flatnonzero(modes[1:] != modes[:-1]) + 1
    starts = np.concatenate(([0], change))
    ends = np.concatenate((change, [len(t) - 1]))
    return [(float(t[a]), float(t[b]), str(modes[a])) for a, b in zip(starts, ends, strict=True)]


def _save(fig: Figure, path: Path) -> Path:
    fig.savefig(path, dpi=_DPI)
    return path


def _has(a: np.ndarray) -> bool:
    return bool(np.any(np.isfinite(a)))


def _limits(values: list[np.ndarray], margin: float = 0.1, min_span: float = 1.0):
    v = np.concatenate([x[np.isfinite(x)] for x in values])
    lo, hi = float(v.min()), float(v.max())
    pad = max(hi - lo, min_span) * margin
    mid = 0.5 * (lo + hi)
    half = 0.5 * max(hi - lo, min_span) + pad
    return mid - half, mid + half


def _target_fixes(trace: Trace, uav: str) -> np.ndarray:
    f = trace.fixes
    return f[f["target"] == uav]


def _flight_paths(u: np.ndarray, uav: str, scenario: str, fixes: np.ndarray,
                  extras: dict, out: Path) -> Path:
    s = _every(len(u), MAX_LINE_POINTS)
    t = u["t_s"][s]
    tr = {a: u[f"p_true_{a}_m"][s] for a in "ned"}
    est = {a: u[f"p_est_{a}_m"][s] for a in "ned"}
    ins = {a: u[f"p_ins_{a}_m"][s] for a in "ned"}
    has_ins = _has(ins["n"])
    ncol = 2 if has_ins else 1
    fig = Figure(figsize=(6.5 * ncol, 10), layout="constrained")
    axes = fig.subplots(2, ncol, squeeze=False)
    fig.suptitle(f"{scenario}: {uav} flight path - truth, pure INS, integrated (INS/EKF)")
    ugvs = extras.get("ugvs", {})
    for col in range(ncol):
        zoom = col == 1 or not has_ins
        top, height = axes[0, col], axes[1, col]
        top.plot(tr["e"], tr["n"], color=_C_TRUTH, lw=2.0, label="truth")
        if has_ins:
            top.plot(ins["e"], ins["n"], color=_C_INS, lw=1.2, label="pure INS (no aiding)")
        top.plot(est["e"], est["n"], color=_C_EST, lw=1.0, ls="--", label="integrated")
        height.plot(t, -tr["d"], color=_C_TRUTH, lw=2.0, label="truth")
        if has_ins:
            height.plot(t, -ins["d"], color=_C_INS, lw=1.2, label="pure INS (no aiding)")
        height.plot(t, -est["d"], color=_C_EST, lw=1.0, ls="--", label="integrated")
        if len(fixes):
            top.plot(fixes["p_e_m"], fixes["p_n_m"], "o", ms=4, mfc="none", color="tab:green",
                     label=f"fixes ({len(fixes)})")
            height.plot(fixes["t_s"], -fixes["p_d_m"], "o", ms=4, mfc="none", color="tab:green",
                        label=f"fixes ({len(fixes)})")
        for ugv_id, p in ugvs.items():
            p = np.atleast_2d(np.asarray(p, dtype=float))
            if len(p) > 1:
                top.plot(p[:, 1], p[:, 0], color="tab:purple", lw=0.8, ls=":")
            top.plot(p[-1, 1], p[-1, 0], "^", color="tab:purple", ms=9)
            top.annotate(ugv_id, (p[-1, 1], p[-1, 0]), textcoords="offset points", xytext=(6, 4))
        if zoom:
            xlim, ylim = _square_limits(tr["e"], tr["n"], min_span=1.0, margin=0.1)
            top.set_xlim(*xlim)
            top.set_ylim(*ylim)
            top.set_aspect("equal", adjustable="box")
            height.set_ylim(*_limits([-tr["d"]]))
        else:
            top.set_aspect("equal", adjustable="datalim")
        which = "zoomed to truth" if zoom and has_ins else "full extent"
        top.set_title(f"top view, {which}")
        height.set_title(f"height over time, {which}")
        top.set_xlabel("east E (m)")
        top.set_ylabel("north N (m)")
        height.set_xlabel("time t (s)")
        height.set_ylabel("height -D (m)")
        top.grid(True, alpha=0.3)
        height.grid(True, alpha=0.3)
    handles, labels = axes[1, 0].get_legend_handles_labels()
    if ugvs:
        handles.append(Line2D([], [], ls="none", marker="^", color="tab:purple", ms=9))
        labels.append("UGV")
    fig.legend(handles, labels, loc="outside lower center", ncol=len(handles))
    return _save(fig, out / f"flight_paths_{uav}.png")


def _fix_classes(fusion: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Masks of the fusion trace: fused, monitored on a standby source, rejected or dropped."""
    acc = fusion["accepted"] == 1
    reasons = np.array([str(r) for r in fusion["reason"].tolist()])
    standby = ~acc & np.char.startswith(reasons, "standby")
    return acc, standby, ~acc & ~standby


def _mode_strip(ax, runs, modes: list[str], fusion: np.ndarray | None, fixes: np.ndarray) -> None:
    """Aiding mode as coloured spans with their names, fix times as ticks.

    Fused fixes below, rejected or dropped ones above in red, fixes of a standby
    source (only monitored) above in grey.
    """
    t_end = runs[-1][1] if runs else 0.0
    for a, b, m in runs:
        ax.axvspan(a, b, color=_mode_colour(m, modes), alpha=0.45, lw=0)
        if b - a > 0.04 * max(t_end, 1e-9):
            ax.text(0.5 * (a + b), 0.5, m, ha="center", va="center", fontsize="small")
    if fusion is not None and len(fusion):
        acc, standby, rej = _fix_classes(fusion)
        if np.any(acc):
            ax.vlines(fusion["t_s"][acc], 0.0, 0.25, color="black", lw=1.2, label="fix fused")
        if np.any(standby):
            ax.vlines(fusion["t_s"][standby], 0.75, 1.0, color="tab:gray", lw=1.2,
                      label="fix monitored (standby)")
        if np.any(rej):
            ax.vlines(fusion["t_s"][rej], 0.75, 1.0, color="tab:red", lw=1.5,
                      label="fix rejected or dropped")
    elif len(fixes):
        ax.vlines(fixes["t_s"], 0.0, 0.25, color="black", lw=1.2, label="fix published")
    ax.set_ylim(0, 1)
    ax.set_yticks([])
    ax.set_ylabel("aiding", rotation=0, ha="right", va="center")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize="small")


def _fused_times(fusion: np.ndarray | None, fixes: np.ndarray) -> np.ndarray:
    return fixes["t_s"] if fusion is None else fusion["t_s"][fusion["accepted"] == 1]


def _envelope(t: np.ndarray, y: np.ndarray, max_points: int):
    """Min/max per bucket, interleaved, so decimation keeps every spike of an error curve."""
    n = len(t)
    bucket = math.ceil(2 * n / max_points)
    if bucket <= 1:
        return t, y
    starts = np.arange(0, n, bucket)
    lo, hi = np.minimum.reduceat(y, starts), np.maximum.reduceat(y, starts)
    return np.repeat(t[starts], 2), np.column_stack((lo, hi)).ravel()


def _errors(u: np.ndarray, uav: str, scenario: str, fusion: np.ndarray | None,
            fixes: np.ndarray, out: Path) -> Path:
    t_all = u["t_s"]
    e = np.stack([u[f"p_est_{a}_m"] - u[f"p_true_{a}_m"] for a in "ned"], axis=1)
    e_ins = np.stack([u[f"p_ins_{a}_m"] - u[f"p_true_{a}_m"] for a in "ned"], axis=1)
    s = _every(len(u), MAX_LINE_POINTS)
    t = t_all[s]
    sd = np.stack([u[f"std_{a}_m"][s] for a in "ned"], axis=1)
    has_ins = _has(e_ins)
    runs = _mode_runs(t_all, u["aiding"])
    modes = sorted({m for _, _, m in runs})
    nrow = 4 if has_ins else 3
    fig = Figure(figsize=(12, 2.5 * nrow + 1.4), layout="constrained")
    axes = fig.subplots(nrow + 1, 1, sharex=True, height_ratios=(0.35,) + (1.0,) * nrow)
    fig.suptitle(f"{scenario}: {uav} position error of the integrated solution")
    _mode_strip(axes[0], runs, modes, fusion, fixes)
    alt, hor, d3 = axes[1], axes[2], axes[3]

    def curve(ax, y, **kw):
        ax.plot(*_envelope(t_all, y, MAX_LINE_POINTS), **kw)

    alt.fill_between(t, -3 * sd[:, 2], 3 * sd[:, 2], color=_C_EST, alpha=0.2, label="±3σ_D")
    curve(alt, -e[:, 2], color=_C_EST, lw=1.0, label="altitude error (est - true height)")
    alt.axhline(0.0, color="0.3", lw=0.6)
    alt.set_ylabel("altitude error (m)")
    sig_h = np.hypot(sd[:, 0], sd[:, 1])
    hor.fill_between(t, 0, 3 * sig_h, color=_C_EST, alpha=0.2, label="3σ_h, σ_h = √(σ_N²+σ_E²)")
    curve(hor, np.hypot(e[:, 0], e[:, 1]), color=_C_EST, lw=1.0, label="horizontal error")
    hor.set_ylabel("horizontal error (m)")
    sig_3 = np.sqrt(np.sum(sd * sd, axis=1))
    d3.fill_between(t, 0, 3 * sig_3, color=_C_EST, alpha=0.2,
                    label="3σ_3D, σ_3D = √(σ_N²+σ_E²+σ_D²)")
    err_3 = np.linalg.norm(e, axis=1)
    curve(d3, err_3, color=_C_EST, lw=1.0, label="3D error")
    d3.set_ylabel("3D error (m)")
    if has_ins:
        lg = axes[4]
        lg.set_yscale("log")
        curve(lg, np.linalg.norm(e_ins, axis=1), color=_C_INS, lw=1.2, label="pure INS 3D")
        curve(lg, np.abs(e_ins[:, 2]), color=_C_INS, lw=1.0, ls=":", label="pure INS altitude")
        curve(lg, err_3, color=_C_EST, lw=1.0, label="integrated 3D")
        floor = float(np.nanpercentile(err_3[err_3 > 0], 1)) if np.any(err_3 > 0) else 1e-3
        lg.set_ylim(bottom=max(floor / 3.0, 1e-4))
        lg.set_ylabel("error, log scale (m)")
    t_fused = _fused_times(fusion, fixes)
    sparse = len(t_fused) <= _MAX_FIX_LINES
    for ax in axes[1:]:
        if sparse:
            ax.vlines(t_fused, 0.0, 1.0, transform=ax.get_xaxis_transform(), color="0.4",
                      lw=0.6, alpha=0.35)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize="small")
    axes[-1].set_xlabel("time t (s)" + ("   (grey vertical lines: fixes fused)" if sparse else ""))
    return _save(fig, out / f"errors_{uav}.png")


def _events(t: np.ndarray, gap_s: float) -> list[np.ndarray]:
    """Index groups of consecutive detection rows whose times are within ``gap_s``."""
    order = np.argsort(t, kind="stable")
    breaks = np.flatnonzero(np.diff(t[order]) > gap_s) + 1
    return np.split(order, breaks)


def _crossing(d: np.ndarray) -> tuple[np.ndarray, int]:
    """Rows of one detection to zoom on, and that detection's number of scans.

    The short detection (at most `_MAX_ZOOM_SCANS` scans: a plane crossing) with
    the most hits; if every detection is longer (the UAV flew along the plane),
    the first `_MAX_ZOOM_SCANS` scans of the first one.
    """
    events = [d[i] for i in _events(d["t_s"], _EVENT_GAP_S)]
    short = [e for e in events if len(np.unique(e["t_s"])) <= _MAX_ZOOM_SCANS]
    if short:
        best = max(short, key=len)
        return best, len(np.unique(best["t_s"]))
    first = events[0]
    scans = np.unique(first["t_s"])
    return first[np.isin(first["t_s"], scans[:_MAX_ZOOM_SCANS])], len(scans)


def _square_limits(xs: np.ndarray, ys: np.ndarray, min_span: float, margin: float = 0.15):
    """x and y limits of one common span around the points, so an equal aspect keeps them."""
    (x0, x1), (y0, y1) = _limits([xs], 0.0, 0.0), _limits([ys], 0.0, 0.0)
    half = 0.5 * max(x1 - x0, y1 - y0, min_span) * (1.0 + 2.0 * margin)
    cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
    return (cx - half, cx + half), (cy - half, cy + half)


def _laser_plane(d: np.ndarray, ugv: str, scenario: str, fov_rad, out: Path) -> Path:
    fig = Figure(figsize=(14, 6.5), layout="constrained")
    full, zoom = fig.subplots(1, 2, width_ratios=(1.35, 1.0))
    fig.suptitle(f"{scenario}: {ugv} detected hit points in the scan plane (frame s)")
    has_c = np.isfinite(d["target_x_s_m"])
    tc = np.unique(np.stack([d["t_s"], d["target_x_s_m"], d["target_y_s_m"]], axis=1)[has_c],
                   axis=0)
    full.plot(tc[:, 1], tc[:, 2], "o", ms=9, mfc="none", color="tab:red", mew=1.2,
              label="true target centres")
    s = _every(len(d), MAX_SCATTER_POINTS)
    sc = full.scatter(d["x_s_m"][s], d["y_s_m"][s], c=d["t_s"][s], s=5, cmap="viridis",
                      zorder=3, label="hit points of detected targets")
    fig.colorbar(sc, ax=full, label="time t (s)")
    r = 1.1 * float(np.max(np.hypot(d["x_s_m"], d["y_s_m"])))
    for a in fov_rad:
        full.plot([0, r * math.cos(a)], [0, r * math.sin(a)], color="0.5", ls="--", lw=0.8)
    lo, hi = (math.degrees(a) for a in fov_rad)
    full.plot([], [], color="0.5", ls="--", lw=0.8,
              label=f"field of view {lo:.0f}° to {hi:.0f}° from x_s")
    full.plot(0, 0, "^", color="tab:purple", ms=11, label=f"{ugv} (scanner origin)")
    full.set_aspect("equal", adjustable="datalim")
    full.set_title("all detections")
    ev, n_scans = _crossing(d)
    scans = np.unique(ev["t_s"])
    offsets = []
    for k, ts in enumerate(scans):
        rows = ev[ev["t_s"] == ts]
        colour = f"C{k % 10}"
        cx, cy = float(np.mean(rows["x_s_m"])), float(np.mean(rows["y_s_m"]))
        zoom.plot(rows["x_s_m"], rows["y_s_m"], ".", ms=6, color=colour,
                  label=f"hits, scan t = {ts:.3f} s" if len(scans) <= 8 else None)
        zoom.plot(cx, cy, "+", ms=14, mew=2, color=colour)
        if np.isfinite(rows["target_x_s_m"][0]):
            tx, ty = float(rows["target_x_s_m"][0]), float(rows["target_y_s_m"][0])
            zoom.plot(tx, ty, "x", ms=10, mew=2, color=colour)
            offsets.append(math.hypot(cx - tx, cy - ty))
    zoom.plot([], [], "+", ms=12, mew=2, color="0.3", label="plain centroid of a scan's hits")
    zoom.plot([], [], "x", ms=10, mew=2, color="0.3", label="true target centre")
    if n_scans > len(scans):
        title = f"first {len(scans)} of {n_scans} scans of one detection, t = {scans[0]:.2f} s"
    else:
        title = f"one plane crossing: {len(scans)} scans, {len(ev)} hits, t = {scans[0]:.2f} s"
    if offsets:
        title += f"\ncentroid offset from true centre: mean {np.mean(offsets):.3f} m"
    xs = np.concatenate([ev["x_s_m"], ev["target_x_s_m"][np.isfinite(ev["target_x_s_m"])]])
    ys = np.concatenate([ev["y_s_m"], ev["target_y_s_m"][np.isfinite(ev["target_y_s_m"])]])
    xlim, ylim = _square_limits(xs, ys, min_span=0.8)
    zoom.set_xlim(*xlim)
    zoom.set_ylim(*ylim)
    zoom.set_aspect("equal", adjustable="box")
    zoom.set_title(title)
    for ax in (full, zoom):
        ax.set_xlabel("x_s (m)")
        ax.set_ylabel("y_s (m)")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="small")
    return _save(fig, out / f"laser_plane_{ugv}.png")


def _aiding(u: np.ndarray, uav: str, scenario: str, fusion: np.ndarray | None,
            out: Path) -> Path:
    runs = _mode_runs(u["t_s"], u["aiding"])
    kinds = [] if fusion is None else sorted(set(fusion["kind"].tolist()))
    rows = sorted({m for _, _, m in runs} | set(kinds))
    fig = Figure(figsize=(11, 1.2 + 0.7 * len(rows)), layout="constrained")
    ax = fig.subplots()
    fig.suptitle(f"{scenario}: {uav} aiding mode over time")
    for i, m in enumerate(rows):
        spans = [(a, b - a) for a, b, mm in runs if mm == m]
        ax.broken_barh(spans, (i - 0.3, 0.6), color=_mode_colour(m, rows), alpha=0.6)
    if fusion is not None and len(fusion):
        acc, standby, rej = _fix_classes(fusion)
        y = np.array([rows.index(k) for k in fusion["kind"].tolist()], dtype=float)
        if np.any(acc):
            ax.plot(fusion["t_s"][acc], y[acc], "|", color="black", ms=14, label="fix fused")
        if np.any(standby):
            ax.plot(fusion["t_s"][standby], y[standby], ".", color="tab:gray", ms=6,
                    label="fix monitored (standby)")
        if np.any(rej):
            ax.plot(fusion["t_s"][rej], y[rej], "x", color="tab:red", ms=9, mew=2,
                    label="fix rejected or dropped")
        ax.legend(loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize="small")
    ax.set_yticks(range(len(rows)), rows)
    ax.set_ylim(-0.6, len(rows) - 0.4)
    ax.set_xlabel("time t (s)")
    ax.set_ylabel("aiding mode / fix kind")
    ax.grid(True, axis="x", alpha=0.3)
    return _save(fig, out / f"aiding_{uav}.png")


def _overview(trace: Trace, scenario: str, extras: dict, out: Path) -> Path:
    fig = Figure(figsize=(9, 8), layout="constrained")
    ax = fig.subplots()
    fig.suptitle(f"{scenario}: swarm overview, top view (truth paths)")
    for uav, u in trace.uavs.items():
        s = _every(len(u), MAX_LINE_POINTS)
        line, = ax.plot(u["p_true_e_m"][s], u["p_true_n_m"][s], lw=1.2, label=uav)
        ax.plot(u["p_true_e_m"][0], u["p_true_n_m"][0], "o", color=line.get_color(), ms=5)
    groups = (("ugvs", "^", "tab:purple", "UGV"),
              ("beacons", "s", "tab:gray", "radio beacon (anchor)"))
    for group, marker, colour, name in groups:
        items = extras.get(group, {})
        for i, (agent_id, p) in enumerate(items.items()):
            p = np.atleast_2d(np.asarray(p, dtype=float))
            if len(p) > 1:
                ax.plot(p[:, 1], p[:, 0], color=colour, lw=0.8, ls=":")
            ax.plot(p[-1, 1], p[-1, 0], marker, color=colour, ms=9,
                    label=name if i == 0 else None)
            ax.annotate(agent_id, (p[-1, 1], p[-1, 0]), textcoords="offset points", xytext=(6, 4))
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east E (m)")
    ax.set_ylabel("north N (m)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small", title="o = start")
    return _save(fig, out / "overview.png")


def make_plots(trace: Trace, out_dir: str | Path, scenario_name: str,
               extras: dict | None = None) -> list[Path]:
    """Draw every plot the trace supports into ``out_dir``; return the PNG paths written.

    Parameters
    ----------
    trace : a run's trace (`swarm_relnav.sim.trace.read_trace`).
    out_dir : folder for the PNG files (created if missing).
    scenario_name : named in every title.
    extras : optional ``{"ugvs": {id: p_n}, "beacons": {id: p_n}, "fov_rad": (lo, hi)}``:
        each ``p_n`` a (3,) position or (k, 3) path in n, m, drawn in the flight-path and
        overview plots; ``fov_rad`` the scanner's first and last ray angle from x_s towards
        y_s, rad (default `PAPER_FOV_RAD`), drawn in the laser-plane plots.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    extras = extras or {}
    paths = []
    for uav, u in trace.uavs.items():
        fusion = trace.fusion.get(uav)
        fixes = _target_fixes(trace, uav)
        paths.append(_flight_paths(u, uav, scenario_name, fixes, extras, out))
        paths.append(_errors(u, uav, scenario_name, fusion, fixes, out))
        if len(set(u["aiding"].tolist())) > 1:
            paths.append(_aiding(u, uav, scenario_name, fusion, out))
    for ugv, d in trace.detections.items():
        fov = extras.get("fov_rad", PAPER_FOV_RAD)
        paths.append(_laser_plane(d, ugv, scenario_name, fov, out))
    if len(trace.uavs) > 1:
        paths.append(_overview(trace, scenario_name, extras, out))
    return paths


def bias_plots(series: dict, out_dir: str | Path, scenario_name: str) -> list[Path]:
    """``source_bias_UAV.png`` for every UAV of a ``series.json`` document with sources.

    Rows: the UAV's sources (``KIND/SRC``); columns: the n, e, d components of the
    estimated shared error with its ±3σ band and the simulated truth, m.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for uav, s in series.get("uavs", {}).items():
        sources = s.get("sources") or {}
        if not sources:
            continue
        fig = Figure(figsize=(12.0, 2.4 * len(sources) + 0.8))
        axes = fig.subplots(len(sources), 3, squeeze=False, sharex=True)
        for row, (name, d) in enumerate(sorted(sources.items())):
            t = np.asarray(d["t_s"], float)
            est, std = np.asarray(d["bias_n"], float), np.asarray(d["bias_std_n"], float)
            true = np.asarray(d["bias_true_n"], float)
            for col, axis in enumerate("ned"):
                ax = axes[row][col]
                if len(t):
                    ax.fill_between(t, est[:, col] - 3 * std[:, col], est[:, col] + 3 * std[:, col],
                                    color=_C_EST, alpha=0.2, lw=0, label="estimate ±3σ")
                    ax.plot(t, est[:, col], color=_C_EST, lw=1.0, label="estimate")
                    ax.plot(t, true[:, col], color=_C_TRUTH, lw=1.0, ls="--", label="truth")
                ax.set_ylabel(f"{name}\nb_{axis} [m]" if col == 0 else f"b_{axis} [m]")
                ax.grid(True, alpha=0.3)
        for ax in axes[-1]:
            ax.set_xlabel("t [s]")
        axes[0][0].legend(loc="upper right", fontsize="small")
        fig.suptitle(f"{scenario_name}: {uav}, the error each source's fixes share")
        fig.tight_layout()
        paths.append(_save(fig, out / f"source_bias_{uav}.png"))
    return paths
