"""``swarm-relnav flightlog FILE``: a recorded flight through the filter, GNSS outages cut in.

FILE is a PX4 ULog (``.ulg``, needs the optional ``pyulog``), an ArduPilot
DataFlash log (``.bin``, needs the optional ``pymavlink``) or the ``.npz``
excerpt of `agents.flightlog`. Prints one line per outage (start, end,
largest horizontal error) and a summary (RMS over outages, step rate);
``--peer pyins`` also runs the peer filter (`agents.flightlog_peer`, needs the
optional ``python-ins``) on the same flight and outages, in the same process
right after ours, and prints its figures and the step-rate ratio;
``--out DIR`` also writes ``DIR/outages.csv`` and ``DIR/summary.json``.
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

from agents.flightlog import FlightResult, icm20602_spec, load_flightlog, mpu9250_spec, run_flight

NAME = "flightlog"
HELP = ("run a recorded flight (PX4 ULog, ArduPilot .bin or .npz) through the INS/EKF "
        "with GNSS outages")
_IMUS = {"icm20602": icm20602_spec, "mpu9250": mpu9250_spec}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("file", metavar="FILE", help="PX4 ULog (.ulg) or flightlog excerpt (.npz)")
    p.add_argument("--outage-s", type=float, default=30.0, help="outage length, s (default 30)")
    p.add_argument("--period-s", type=float, default=120.0,
                   help="one outage at the end of every period, s (default 120)")
    p.add_argument("--start-s", type=float, help="filter start, log time in s "
                   "(default: 10 s after the first GNSS fix)")
    p.add_argument("--imu", choices=sorted(_IMUS), default="icm20602",
                   help="IMU error figures for the filter (default icm20602)")
    p.add_argument("--peer", choices=["pyins"], help="also run this peer filter on the same "
                   "flight and outages (needs python-ins)")
    p.add_argument("--out", metavar="DIR", help="also write DIR/outages.csv and DIR/summary.json")


def _report(label: str, res: FlightResult) -> None:
    print(f"{label}: outage  start_s    end_s  max_h_err_m")
    for i, ((t0, t1), e) in enumerate(zip(res.outages_s, res.max_h_err_m, strict=True)):
        print(f"{label}: {i:6d} {t0:8.1f} {t1:8.1f} {e:12.2f}")
    print(f"{label}: drift (RMS over {len(res.max_h_err_m)} outages of the max horizontal "
          f"error): {res.drift_rms_m:.2f} m; fused fixes {res.fixes_fused}, rejected "
          f"{res.fixes_rejected}; {res.steps_per_s:,.0f} IMU steps/s")


def _summary(res: FlightResult) -> dict:
    return {"outages": len(res.max_h_err_m), "max_h_err_m": res.max_h_err_m.tolist(),
            "drift_rms_m": res.drift_rms_m, "fused_h_err_rms_m": res.fused_h_err_rms_m,
            "fixes_fused": res.fixes_fused, "fixes_rejected": res.fixes_rejected,
            "imu_samples": res.imu_samples, "wall_s": res.wall_s,
            "steps_per_s": res.steps_per_s}


def run(args: argparse.Namespace) -> int:
    log = load_flightlog(args.file)
    spec = _IMUS[args.imu](round(log.imu_rate_hz))
    res = run_flight(log, t_start_s=args.start_s, outage_s=args.outage_s, period_s=args.period_s,
                     imu=spec)
    print(f"{args.file}: {log.imu_name}, IMU {log.imu_rate_hz:.0f} Hz, "
          f"{len(log.t_gnss_s)} GNSS fixes, IMU figures {args.imu}")
    _report("ours", res)
    peer = None
    if args.peer == "pyins":
        from agents.flightlog_peer import run_pyins

        peer = run_pyins(log, spec, t_start_s=args.start_s, outage_s=args.outage_s,
                         period_s=args.period_s)
        _report("pyins", peer)
        print(f"step rate ours / pyins: {res.steps_per_s / peer.steps_per_s:.0f}x; "
              f"drift ours / pyins: {res.drift_rms_m / peer.drift_rms_m:.2f}")
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        with open(out / "outages.csv", "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(("filter", "outage", "start_s", "end_s", "max_h_err_m"))
            for label, r in (("ours", res), ("pyins", peer)):
                if r is None:
                    continue
                for i, ((t0, t1), e) in enumerate(zip(r.outages_s, r.max_h_err_m,
                                                      strict=True)):
                    w.writerow((label, i, f"{t0:.3f}", f"{t1:.3f}", f"{e:.4f}"))
        summary = {"file": str(args.file), "log": log.imu_name, "imu_figures": args.imu,
                   "outage_s": args.outage_s, "period_s": args.period_s,
                   "start_s": args.start_s, **_summary(res)}
        if peer is not None:
            summary["peer"] = {"name": "pyins", **_summary(peer)}
        (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return 0
