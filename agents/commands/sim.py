"""``swarm-relnav sim``: run a scenario in the in-process swarm simulator."""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

from swarm_relnav.sim.metrics import build_series, write_metrics, write_series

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
                   help="output folder (default: ./swarm-relnav-out/SCENARIO-seedN)")
    p.add_argument("--seed", type=int, help="random seed (default: the scenario's)")
    p.add_argument("--duration", type=float, metavar="S",
                   help="simulated duration in s (default: the scenario's)")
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
    out = Path(args.out) if args.out else Path("swarm-relnav-out") / f"{sc.name}-seed{seed}"
    out.mkdir(parents=True, exist_ok=True)
    resolved = write_resolved_scenario(replace(sc, seed=seed), out)
    print(f"swarm-relnav sim: {sc.name} (seed {seed}, {sc.duration_s:g} s simulated) -> {out}/")
    with Progress(sc.duration_s) as progress, viz.open_outputs(args, sc) as views:
        runner = SwarmRunner(sc, seed, out, trace=not args.no_trace, progress=progress)
        runner.observers += views.observers(runner.world)
        result = runner.run()
    write_metrics(out / "metrics.json", result.metrics)
    write_series(out / "series.json", build_series(runner.uav_metrics))
    print(summary_table(result.metrics, paper=sc.paper_comparison))
    written = [out / "metrics.json", out / "series.json", resolved]
    if not args.no_plots and not args.no_trace:
        from swarm_relnav.sim.plots import make_plots
        from swarm_relnav.sim.trace import read_trace

        extras = {"ugvs": {g.id: g.position_n_m for g in sc.ugvs},
                  "beacons": {b.id: b.position_n_m for b in sc.beacons}}
        written += make_plots(read_trace(out), out, sc.name, extras)
    print("wrote " + ", ".join(str(p.name) for p in written) + f" in {out}/")
    return 0
