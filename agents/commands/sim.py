"""``swarm-relnav sim``: run a scenario in the in-process swarm simulator.

Outputs are checked before the run: the default folder
``./swarm-relnav-out/SCENARIO-seedN`` is cleared and rewritten, a folder named
with ``--out`` that holds anything is refused unless ``--force``. SIGINT
(Ctrl-C) or SIGTERM ends the run at the next step and keeps what ran: the
trace, metrics.json with ``"partial": true`` (``sim_duration_s`` the time
reached), the plots and the summary; the exit status is then 130 (SIGINT) or
143 (SIGTERM).
"""

from __future__ import annotations

import argparse
import signal
import threading
from dataclasses import replace
from pathlib import Path

from swarm_relnav.sim.metrics import build_series, write_metrics, write_series

from .. import arguments
from ..overrides import overrides_from_args
from ..progress import Progress
from ..runner import SwarmRunner
from ..scenario import BUILTIN, load_scenario, write_resolved_scenario
from ..summary import summary_table
from ..viz import outputs as viz

NAME = "sim"
HELP = "run a scenario (default paper_circle) in the in-process swarm simulator"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", nargs="?", default="paper_circle",
                   help=f"scenario file or built-in name ({', '.join(BUILTIN)})")
    p.add_argument("--out", metavar="DIR",
                   help="output folder (default: ./swarm-relnav-out/SCENARIO-seedN, cleared "
                        "and rewritten); a folder given here must be empty or new")
    p.add_argument("--force", action="store_true",
                   help="clear an --out folder that holds files of another run")
    p.add_argument("--seed", type=arguments.seed, help="random seed (default: the scenario's)")
    p.add_argument("--duration", type=arguments.duration_s, metavar="S",
                   help="simulated duration in s, at most a week (default: the scenario's)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario key (dotted path, TOML value), e.g. "
                        "radio.ranging.sigma_m=0.1; repeatable")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--no-trace", action="store_true",
                   help="write no trace CSV files (and so no plots)")
    viz.add_arguments(p, live=True)


def run(args: argparse.Namespace) -> int:
    sc = load_scenario(args.scenario, overrides_from_args(args.set))
    if args.duration is not None:
        sc = sc.with_duration(args.duration)
    seed = sc.seed if args.seed is None else args.seed
    if args.mcap is not None:
        arguments.check_out_file(args.mcap, "--mcap")
    if args.rosbag2 is not None:
        arguments.check_out_file(args.rosbag2, "--rosbag2")
    default = args.out is None
    out = Path("swarm-relnav-out") / f"{sc.name}-seed{seed}" if default else Path(args.out)
    arguments.prepare_out_dir(out, "--out", default=default, force=args.force)
    stop = threading.Event()
    got: list[int] = []

    def on_signal(signum, _frame) -> None:
        got.append(signum)
        stop.set()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        resolved = write_resolved_scenario(replace(sc, seed=seed), out)
        print(f"swarm-relnav sim: {sc.name} (seed {seed}, {sc.duration_s:g} s simulated) "
              f"-> {out}/", flush=True)
        with Progress(sc.duration_s) as progress, viz.open_outputs(args, sc) as views:
            runner = SwarmRunner(sc, seed, out, trace=not args.no_trace, progress=progress)
            runner.observers += views.observers(runner.world)
            result = runner.run(stop)
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
    metrics = result.metrics
    if metrics.get("partial"):
        print(f"swarm-relnav sim: stopped by {signal.Signals(got[0]).name} at "
              f"t={metrics['sim_duration_s']:g} s of {sc.duration_s:g} s; "
              "writing what ran (metrics.json marked partial)", flush=True)
    write_metrics(out / "metrics.json", metrics)
    write_series(out / "series.json", build_series(runner.uav_metrics))
    print(summary_table(metrics, paper=sc.paper_comparison))
    written = [out / "metrics.json", out / "series.json", resolved]
    if not args.no_plots and not args.no_trace:
        from swarm_relnav.sim.plots import bias_plots, make_plots
        from swarm_relnav.sim.trace import read_trace

        extras = {"ugvs": {g.id: g.position_n_m for g in sc.ugvs},
                  "beacons": {b.id: b.position_n_m for b in sc.beacons}}
        with Progress.activity("drawing the plots"):
            written += make_plots(read_trace(out), out, sc.name, extras)
            written += bias_plots(build_series(runner.uav_metrics), out, sc.name)
    print("wrote " + ", ".join(str(p.name) for p in written) + f" in {out}/")
    return 128 + got[0] if got else 0
