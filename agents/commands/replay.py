"""``swarm-relnav replay FILE``: recorded laser scans through the detector.

FILE is a SCIP 2.0 byte capture of a Hokuyo sensor (MD/GD/ME replies) or a
ROS1/ROS2 bag with ``sensor_msgs/LaserScan`` messages. The format follows the
name (``.bag``, ``.db3``, ``.mcap`` or a bag folder = rosbag, anything else
SCIP) unless ``--format`` says otherwise.

Each scan is printed with its statistics and its counts of candidates and
fixes; the fixes follow (time, range and bearing in the scanner's plane,
rays, scans, target, method). Recordings carry no UGV pose, so the scanner
is taken as standing still at the origin (scan plane = its own x–y plane,
level), ``--height`` above a level ground if given (else the ground is
unknown and the detector's ground and height tests do not apply): the
background model learns the scene from the first ``learn_scans`` scans
and keeps learning, then returns in front of it are segmented, size- and
likeness-tested and confirmed M of N (`swarm_relnav.laser.detect`). A
recording has no UAV states, so no candidate is explained by a UAV and none becomes a fix unless
``--publish-unassociated`` (then with the target ``unknown`` and a
``centroid`` centre, provided its track has not failed a shape test within the
detector's ``shape_memory_s``: else its verdict is ``unsteady``). ``--out DIR``
writes ``DIR/scans.csv``, ``DIR/candidates.csv`` (every candidate the segmenter found and the test
that rejected it, or ``fix``) and ``DIR/fixes.csv`` as it goes: a bad
message deep in a file ends the run with one line naming it (message index
or SCIP line) and keeps everything before it. Every bad input (missing
file, garbled SCIP, bag without the topic, inconsistent LaserScan, a change
of ray layout mid-file) ends with one line naming it.
"""

from __future__ import annotations

import argparse
import csv
import itertools
import math
from collections import Counter
from collections.abc import Iterator
from contextlib import ExitStack
from pathlib import Path

import numpy as np

from swarm_relnav.errors import InputError
from swarm_relnav.fix import ObserverPose
from swarm_relnav.laser import LaserScan, TurretMount, decode_scip
from swarm_relnav.laser.detect import VERDICTS, DetectorConfig, LaserDetector
from swarm_relnav.laser.rosbag import read_laserscans

NAME = "replay"
HELP = ("run recorded SCIP or ROS-bag laser scans through the detector; print scans, "
        "candidates and fixes")

_BAG_SUFFIXES = {".bag", ".db3", ".mcap"}
COLUMNS = ("scan", "t_s", "rays", "returns", "min_m", "median_m", "max_m", "candidates",
           "fixes")
CANDIDATE_COLUMNS = ("scan", "t_s", "range_m", "bearing_deg", "size_m", "rays", "verdict")
FIX_COLUMNS = ("scan", "t_s", "range_m", "bearing_deg", "rays", "scans", "target", "method",
               "quality")
_SCANNER_AT_ORIGIN = ObserverPose(np.zeros(3), np.eye(3))
_PLANE_MOUNT = TurretMount(C_ts=np.eye(3))


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("file", metavar="FILE", help="SCIP capture or ROS1/ROS2 bag")
    p.add_argument("--format", choices=["scip", "rosbag"],
                   help="input format (default: from the file name)")
    p.add_argument("--topic", metavar="T", help="LaserScan topic of a bag (default: the only one)")
    p.add_argument("--out", metavar="DIR",
                   help="also write DIR/scans.csv, DIR/candidates.csv and DIR/fixes.csv")
    p.add_argument("--height", metavar="M", type=_height_m,
                   help="the scanner's height above a level ground (m): the detector then "
                        "knows the ground (default: unknown)")
    p.add_argument("--publish-unassociated", action="store_true",
                   help="make fixes (target unknown) of confirmed candidates no UAV explains, "
                        "as detector.publish_unassociated = true does on a rover")


def _height_m(text: str) -> float:
    """``--height``: a finite height (m) of at most 100 m."""
    try:
        h = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not 0.0 <= h <= 100.0:
        raise argparse.ArgumentTypeError(f"must lie in 0..100 m, got {text}")
    return h


def detect_format(path: Path) -> str:
    """``rosbag`` for bag folders and bag suffixes, else ``scip``."""
    return "rosbag" if path.is_dir() or path.suffix.lower() in _BAG_SUFFIXES else "scip"


def read_scans(path: Path, fmt: str | None, topic: str | None) -> Iterator[LaserScan]:
    """Scans of FILE in its format (see the module docstring)."""
    if not path.exists():
        raise InputError(f"{path}: no such file")
    fmt = fmt or detect_format(path)
    if fmt == "scip":
        if path.is_dir():
            raise InputError(f"{path}: is a folder, not a SCIP capture")
        if topic is not None:
            raise InputError("--topic applies to bags only")
        yield from decode_scip(path.read_bytes())
    else:
        yield from read_laserscans(path, topic)


def scan_row(i: int, scan: LaserScan, n_candidates: int, n_fixes: int) -> tuple:
    """The statistics of one scan, in COLUMNS order (NaN where there are no returns)."""
    r = scan.ranges_m[~np.isnan(scan.ranges_m)]
    stats = (r.min(), np.median(r), r.max()) if r.size else (np.nan,) * 3
    return (i, scan.t_s, scan.geometry.n_rays, r.size, *stats, n_candidates, n_fixes)


def candidate_rows(i: int, det: LaserDetector) -> list[tuple]:
    """One row per candidate of the latest scan, in CANDIDATE_COLUMNS order."""
    return [(i, c.t_s, c.range_m, math.degrees(c.bearing_rad), c.size_m, c.n_rays, c.verdict)
            for c in det.last_candidates]


def fix_rows(i: int, fixes: list) -> list[tuple]:
    """One row per fix, in FIX_COLUMNS order (range/bearing in the scan plane)."""
    return [(i, f.t, math.hypot(f.rel_g[0], f.rel_g[1]),
             math.degrees(math.atan2(f.rel_g[1], f.rel_g[0])), f.n_rays, f.n_scans, f.target,
             f.method, f.quality) for f in fixes]


def _fmt(row: tuple) -> str:
    i, t, rays, ret, lo, med, hi, n_cand, n_fix = row
    return (f"{i:>6d} {t:>14.3f} {rays:>5d} {ret:>7d} {lo:>8.3f} {med:>9.3f} {hi:>8.3f} "
            f"{n_cand:>5d} {n_fix:>5d}")


def _fmt_fix(row: tuple) -> str:
    i, t, rng, brg, rays, scans, target, method, quality = row
    return (f"{i:>6d} {t:>14.3f} {rng:>8.3f} {brg:>9.2f} {rays:>5d} {scans:>5d} "
            f"{target:<10} {method:<9} {quality:.2f}")


class _Outputs:
    """The CSV files of ``--out``, each row written (and flushed) as it is made."""

    def __init__(self, stack: ExitStack, out: Path | None) -> None:
        self._writers = {}
        self._files = []
        if out is None:
            return
        out.mkdir(parents=True, exist_ok=True)
        for name, cols in (("scans", COLUMNS), ("candidates", CANDIDATE_COLUMNS),
                           ("fixes", FIX_COLUMNS)):
            fh = stack.enter_context(open(out / f"{name}.csv", "w", newline="",
                                          encoding="utf-8"))
            self._files.append(fh)
            self._writers[name] = csv.writer(fh)
            self._writers[name].writerow(cols)

    def write(self, name: str, rows: list[tuple]) -> None:
        if name in self._writers:
            self._writers[name].writerows(rows)

    def flush(self) -> None:
        for fh in self._files:
            fh.flush()


def run(args: argparse.Namespace) -> int:
    path = Path(args.file)
    scans = enumerate(read_scans(path, args.format, args.topic))
    first = next(scans, None)                 # a missing or unreadable file fails here
    config = DetectorConfig(centre="centroid", publish_unassociated=args.publish_unassociated,
                            ground_d_m=args.height)
    det = None
    n_scans, verdicts, fixes_out = 0, Counter(), []
    with ExitStack() as stack:
        outputs = _Outputs(stack, Path(args.out) if args.out else None)
        print(f"{'scan':>6} {'t_s':>14} {'rays':>5} {'returns':>7} {'min_m':>8} "
              f"{'median_m':>9} {'max_m':>8} {'cands':>5} {'fixes':>5}")
        try:
            for i, scan in itertools.chain([first] if first else [], scans):
                if det is None:
                    det = LaserDetector(scan.geometry, config, _PLANE_MOUNT, src="replay")
                elif scan.geometry != det.geometry:
                    raise InputError(f"{path}: scan {i} changes the ray layout "
                                     f"({scan.geometry.n_rays} rays, was "
                                     f"{det.geometry.n_rays})")
                fixes = det.process(scan, _SCANNER_AT_ORIGIN)
                cands = candidate_rows(i, det)
                rows = fix_rows(i, fixes)
                verdicts.update(c[-1] for c in cands)
                fixes_out += rows
                row = scan_row(i, scan, len(cands), len(rows))
                outputs.write("scans", [row])
                outputs.write("candidates", cands)
                outputs.write("fixes", rows)
                outputs.flush()
                n_scans += 1
                print(_fmt(row))
        finally:
            _summary(path, n_scans, verdicts, fixes_out)
    return 0


def _summary(path: Path, n_scans: int, verdicts: Counter, fixes: list) -> None:
    """Counts of scans, candidates (by verdict) and fixes, and the fixes themselves."""
    n_cand = sum(verdicts.values())
    per = (lambda n: f" ({n / n_scans:.3f} per scan)") if n_scans else (lambda n: "")
    by = ", ".join(f"{v} {verdicts[v]}" for v in VERDICTS if verdicts[v])
    print(f"{n_scans} scans from {path}: {n_cand} candidates{per(n_cand)}"
          f"{f' [{by}]' if by else ''}, {len(fixes)} fixes{per(len(fixes))}")
    if fixes:
        print(f"{'scan':>6} {'t_s':>14} {'range_m':>8} {'bearing':>9} {'rays':>5} {'scans':>5} "
              f"{'target':<10} {'method':<9} quality")
        for row in fixes:
            print(_fmt_fix(row))
