"""``swarm-relnav campaign SCENARIO``: a Monte-Carlo campaign over seeds and sweeps.

Exit status: 0 if every run finished, 1 if a run failed (the others still
ran), 2 on bad input (before any run), 130 when stopped by SIGINT/SIGTERM
(finished runs are kept; the same command resumes).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from ..campaign import DaskEngine, LocalEngine, build_plan, parse_seeds, run_campaign
from ..campaign.report import make_campaign_plots, summary_table, write_runs_csv
from ..overrides import overrides_from_args, parse_sweep
from ..scenario import BUILTIN

NAME = "campaign"
HELP = "run a scenario over many seeds and parameter sweeps (Monte Carlo), locally or on Dask"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help=f"scenario file or built-in name ({', '.join(BUILTIN)})")
    p.add_argument("--seeds", default="1-10", metavar="SEEDS",
                   help="seeds: 1-50, 1,4,9 or a mix (default 1-10)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario key (dotted path, TOML value), e.g. "
                        "uav.uav1.aiding.laser.stale_after_s=8.0; repeatable")
    p.add_argument("--sweep", action="append", default=[], metavar="KEY=V1,V2",
                   help="sweep a key over values (KEY=[V1, V2] or KEY=V1,V2); several sweeps "
                        "make their cross product; repeatable")
    p.add_argument("--duration", type=float, metavar="S",
                   help="simulated duration of every run in s (default: the scenario's)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--jobs", type=int, metavar="N",
                   help="runs in parallel on this machine (default: its cores)")
    g.add_argument("--cluster", metavar="ADDRESS",
                   help="a Dask scheduler, e.g. tcp://HOST:8786 "
                        "(needs pip install 'swarm-relnav[cluster]')")
    p.add_argument("--out", metavar="DIR",
                   help="campaign folder (default: ./swarm-relnav-out/SCENARIO-campaign)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")


def _command(args: argparse.Namespace) -> list[str]:
    cmd = ["swarm-relnav", "campaign", args.scenario, "--seeds", args.seeds]
    for s in args.set:
        cmd += ["--set", s]
    for s in args.sweep:
        cmd += ["--sweep", s]
    if args.duration is not None:
        cmd += ["--duration", repr(args.duration)]
    cmd += ["--cluster", args.cluster] if args.cluster else ["--jobs", str(args.jobs)]
    return [*cmd, "--out", str(args.out)]


def run(args: argparse.Namespace) -> int:
    sets = overrides_from_args(args.set)
    sweeps = [parse_sweep(s) for s in args.sweep]
    plan = build_plan(args.scenario, sets, sweeps, parse_seeds(args.seeds), args.duration)
    if args.jobs is None and not args.cluster:
        args.jobs = len(os.sched_getaffinity(0))
    out = Path(args.out or Path("swarm-relnav-out") / f"{plan.scenario_name}-campaign")
    args.out = out
    engine = DaskEngine(args.cluster) if args.cluster else LocalEngine(args.jobs)
    where = f"cluster {args.cluster}" if args.cluster else f"{args.jobs} local jobs"
    print(f"swarm-relnav campaign: {plan.scenario_name}, {len(plan.points)} point(s) x "
          f"{len(plan.seeds)} seed(s) = {len(plan.tasks)} runs on {where} -> {out}/", flush=True)
    result = run_campaign(plan, out, engine, _command(args))
    reused = sum(r["reused"] for r in result.status.values())
    if reused:
        print(f"resumed: {reused} finished runs kept")
    run_dir = result.folder.run_dir
    written = [write_runs_csv(out / "runs.csv", plan, run_dir, result.status)]
    print(summary_table(plan, run_dir, result.status))
    for r in result.status.values():
        if r["status"] == "failed":
            print(f"failed: {r['run']} (seed {r['seed']}): {r['error']}", file=sys.stderr)
    if result.interrupted:
        pending = sum(r["status"] == "pending" for r in result.status.values())
        print(f"stopped: {pending} runs not done; the same command resumes", file=sys.stderr)
        return 130
    if not args.no_plots:
        written += make_campaign_plots(out, plan, run_dir, result.status)
    print(f"{result.ok} ok, {result.failed} failed in {result.wall_s:.1f} s; wrote "
          f"campaign.json, {', '.join(p.name for p in written)} in {out}/")
    return 1 if result.failed else 0
