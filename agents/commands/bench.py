"""``swarm-relnav bench``: measure the DESIGN.md section 6 targets on this machine."""

from __future__ import annotations

import argparse
import fnmatch
import json
import platform
import sys
import time

from agents.arguments import check_out_file
from agents.benchmarks import Row, discover
from swarm_relnav.errors import ConfigError

NAME = "bench"
HELP = "run the speed benchmarks and print one row each (name, median, unit, target)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", metavar="FILE", help="also write the rows to FILE as JSON")
    p.add_argument("--only", metavar="GLOB", action="append", default=[],
                   help="run only benchmarks whose name matches GLOB (repeatable)")
    p.add_argument("--list", action="store_true", help="print the benchmarks' names and exit")


def _fmt(row: Row) -> str:
    verdict = {True: "ok", False: "MISS", None: ""}[row.ok]
    return f"{row.name:<28} {row.value:>12.4g} {row.unit:<10} {row.target:<16} {verdict}"


def run(args: argparse.Namespace) -> int:
    if args.json:
        check_out_file(args.json, "--json")
    benches = discover()
    if args.list:
        print("\n".join(b.name for b in benches))
        return 0
    if args.only:
        names = [b.name for b in benches]
        benches = [b for b in benches if any(fnmatch.fnmatch(b.name, g) for g in args.only)]
        if not benches:
            raise ConfigError(f"--only {' '.join(args.only)}: no benchmark matches "
                              f"(benchmarks: {', '.join(names)})")
    rows: list[Row] = []
    print(f"{'name':<28} {'median':>12} {'unit':<10} {'target':<16}")
    for b in benches:
        for row in b.run():
            rows.append(row)
            print(_fmt(row), flush=True)
    if args.json:
        doc = {
            "schema": "swarm-relnav/bench/1",
            "time_unix_s": time.time(),
            "python": sys.version.split()[0],
            "machine": platform.machine(),
            "rows": [row.__dict__ for row in rows],
        }
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(doc, fh, indent=2)
    return 0
