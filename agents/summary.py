"""Printed summary of a metrics.json document, optionally compared with the paper's figures.

Paper figures (Krueger et al., "Single-layer laser scanner for detection and
localization of unmanned swarm members", flight test, 50 s): pure INS drifts to
about 54 m altitude and 139 m position error; the plain centroid of the hits is
offset 0.1-0.42 m from the true centre; the integrated solution stays bounded.
"""

from __future__ import annotations

from collections.abc import Mapping

__all__ = ["PAPER_INS_ALT_ERR_50S_M", "PAPER_INS_POS_ERR_50S_M", "PAPER_CENTROID_OFFSET_M",
           "summary_table"]

PAPER_INS_ALT_ERR_50S_M = 54.0
PAPER_INS_POS_ERR_50S_M = 139.0
PAPER_CENTROID_OFFSET_M = (0.1, 0.42)

_UAV_COLS = (("UAV", 10), ("3D RMS", 9), ("3D max", 9), ("3D final", 9), ("alt RMS", 9),
             ("INS pos", 9), ("INS alt", 9), ("NEES95", 8), ("rej", 6), ("resets", 8))
_UGV_COLS = (("UGV", 10), ("scans", 8), ("detect", 8), ("false", 7), ("fixes", 7),
             ("fix RMS", 9), ("fix bias", 10))


def _f(x, digits: int = 2) -> str:
    return "-" if x is None else f"{x:.{digits}f}"


def _row(cells, cols) -> str:
    widths = [w for _, w in cols]
    cells = list(cells)
    return cells[0].ljust(widths[0]) + "".join(
        c.rjust(w) for c, w in zip(cells[1:], widths[1:], strict=True)
    )


def _header(cols, units) -> list[str]:
    return [_row([name for name, _ in cols], cols), _row(units, cols)]


def _uav_rows(uavs: Mapping) -> list[str]:
    units = ["", "m", "m", "m", "m", "m", "m", "frac", "", ""]
    out = _header(_UAV_COLS, units)
    for uav_id, u in uavs.items():
        out.append(_row([
            uav_id, _f(u["pos_err_rms_m"]), _f(u["pos_err_max_m"]), _f(u["pos_err_final_m"]),
            _f(u["alt_err_rms_m"]), _f(u["ins_only_pos_err_final_m"], 1),
            _f(u["ins_only_alt_err_final_m"], 1), _f(u["nees_pos_in95_frac"]),
            str(u["fixes_rejected"]), str(u["resets"]),
        ], _UAV_COLS))
        fused = ", ".join(f"{k} {n}" for k, n in u["fixes_fused"].items())
        modes = " -> ".join(f"{m}@{t:.1f}s" for t, m in u["aiding_timeline"])
        out.append(f"{'':10}fused: {fused};  aiding: {modes}")
    return out


def _ugv_rows(ugvs: Mapping) -> list[str]:
    units = ["", "", "", "", "", "m", "m"]
    out = _header(_UGV_COLS, units)
    for ugv_id, g in ugvs.items():
        out.append(_row([
            ugv_id, str(g["scans"]), str(g["detections"]), str(g["false_detections"]),
            str(g["fixes_published"]), _f(g["fix_err_rms_m"], 3), _f(g["fix_bias_m"], 3),
        ], _UGV_COLS))
    return out


def _paper_rows(doc: Mapping) -> list[str]:
    dur = doc["sim_duration_s"]
    w = (34, 14)
    out = [f"Comparison with the paper (flight test, 50 s; this run {dur:.1f} s)",
           "quantity".ljust(w[0]) + "paper".ljust(w[1]) + "this run"]

    def line(name: str, paper: str, ours: str) -> None:
        out.append(name.ljust(w[0]) + paper.ljust(w[1]) + ours)

    for uav_id, u in doc["uavs"].items():
        line("pure INS altitude error, end", f"~{PAPER_INS_ALT_ERR_50S_M:.0f} m",
             f"{_f(u['ins_only_alt_err_final_m'], 1)} m ({uav_id})")
        line("pure INS position error, end", f"~{PAPER_INS_POS_ERR_50S_M:.0f} m",
             f"{_f(u['ins_only_pos_err_final_m'], 1)} m ({uav_id})")
        line("integrated solution", "bounded",
             f"max {_f(u['pos_err_max_m'])} m, RMS {_f(u['pos_err_rms_m'])} m ({uav_id})")
    lo, hi = PAPER_CENTROID_OFFSET_M
    for ugv_id, g in doc["ugvs"].items():
        line("fix offset from true centre", f"{lo}-{hi} m",
             f"bias {_f(g['fix_bias_m'], 3)} m, RMS {_f(g['fix_err_rms_m'], 3)} m ({ugv_id})")
    return out


def summary_table(doc: Mapping, paper: bool = False) -> str:
    """Fixed-width text summary of a metrics document (schema ``swarm-relnav/metrics/1``).

    One row per UAV (3D RMS/max/final error, altitude RMS, INS-only final
    position/altitude error, NEES in95 fraction, rejected fixes, resets, then a
    line with fixes fused by kind and the aiding timeline) and per UGV (scans,
    detections, false detections, fixes, fix error RMS and bias). Undefined
    values print as ``-``. With ``paper=True`` a block compares the run with the paper.
    """
    rt = doc["realtime_factor"]
    head = (f"scenario {doc['scenario']}  seed {doc['seed']}  sim {doc['sim_duration_s']:.1f} s"
            f"  wall {doc['wall_s']:.1f} s  ({_f(rt, 1)}x real time)")
    b = doc["bus"]
    bus = (f"bus: published {b['published']}  delivered {b['delivered']}  dropped {b['dropped']}"
           f"  decode errors {b['decode_errors']}  latency p50 {_f(b['latency_p50_ms'], 3)} ms"
           f"  p99 {_f(b['latency_p99_ms'], 3)} ms")
    lines = [head, bus, ""]
    if doc["uavs"]:
        lines += _uav_rows(doc["uavs"]) + [""]
    if doc["ugvs"]:
        lines += _ugv_rows(doc["ugvs"]) + [""]
    if paper:
        lines += _paper_rows(doc) + [""]
    return "\n".join(lines)
