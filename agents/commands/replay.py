"""``swarm-relnav replay FILE``: recorded laser scans through the detector.

FILE is a SCIP 2.0 byte capture of a Hokuyo sensor (MD/GD/ME replies) or a
ROS1/ROS2 bag with ``sensor_msgs/LaserScan`` messages. The format follows the
name (``.bag``, ``.db3``, ``.mcap`` or a bag folder = rosbag, anything else
SCIP) unless ``--format`` says otherwise.

Each scan is printed with its statistics and its counts of candidates and
fixes; the fixes follow (time, range and bearing in the scanner's plane,
rays, scans, target, method). Recordings carry no UGV pose. The scan plane is
taken as level, ``--height`` above a level ground if given (else the ground is
unknown and the detector's ground and height tests do not apply), and the
scanner as moving within it: its pose in the frame of the first scan comes from
matching each scan to the scene (``--pose scan-match``, the default;
`swarm_relnav.laser.scanmatch`), or it is taken as standing still at the origin
(``--pose still``). While it stands still the background model learns the
scene from the first ``learn_scans`` scans and keeps learning; while it moves
the model is reset and a candidate whose track stands still in that frame is
``static``. Returns in front of the background are segmented, size- and
likeness-tested and confirmed M of N (`swarm_relnav.laser.detect`). A
recording has no UAV states, so no candidate is explained by a UAV and none becomes a fix unless
``--publish-unassociated`` (then with the target ``unknown`` and a
``centroid`` centre, provided its track has not failed a shape test within the
detector's ``shape_memory_s``, nor failed the chord test after passing it within
``relapse_memory_s``: else its verdict is ``unsteady``). ``--out DIR``
writes ``DIR/scans.csv``, ``DIR/candidates.csv`` (every candidate the segmenter found and the test
that rejected it, or ``fix``) and ``DIR/fixes.csv`` as it goes, and at the end ``DIR/scene.png``
(the returns in the frame of the first scan, the scanner's path, the candidates by verdict): a bad
message deep in a file ends the run with one line naming it (message index
or SCIP line) and keeps everything before it. Every bad input (missing
file, garbled SCIP, bag without the topic, inconsistent LaserScan, a change
of ray layout mid-file: ray count, angles or range window, named) ends with one
line naming it. A scan's timing may vary (drivers that time each revolution):
each scan's rays are timed by its own ``scan_time``.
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

from swarm_relnav.config import read_config
from swarm_relnav.errors import ConfigError, InputError
from swarm_relnav.fix import ObserverPose
from swarm_relnav.laser import LaserScan, TurretMount, decode_scip
from swarm_relnav.laser.detect import VERDICTS, DetectorConfig, LaserDetector
from swarm_relnav.laser.rosbag import read_laserscans
from swarm_relnav.laser.scanmatch import PlanarPose, ScanMatcher
from swarm_relnav.rotation import rot_z

from ..overrides import overrides_from_args

NAME = "replay"
HELP = ("run recorded SCIP or ROS-bag laser scans through the detector; print scans, "
        "candidates and fixes")

_BAG_SUFFIXES = {".bag", ".db3", ".mcap"}
COLUMNS = ("scan", "t_s", "rays", "returns", "min_m", "median_m", "max_m", "candidates",
           "fixes", "pose_x_m", "pose_y_m", "pose_yaw_deg", "pose")
CANDIDATE_COLUMNS = ("scan", "t_s", "range_m", "bearing_deg", "size_m", "rays", "verdict")
FIX_COLUMNS = ("scan", "t_s", "range_m", "bearing_deg", "rays", "scans", "target", "method",
               "quality", "x_m", "y_m")
_SCANNER_AT_ORIGIN = ObserverPose(np.zeros(3), np.eye(3))
_HELD = PlanarPose(0.0, 0.0, 0.0, "still", 0, 0.0)
_PLANE_MOUNT = TurretMount(C_ts=np.eye(3))


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("file", metavar="FILE", help="SCIP capture or ROS1/ROS2 bag")
    p.add_argument("--format", choices=["scip", "rosbag"],
                   help="input format (default: from the file name)")
    p.add_argument("--topic", metavar="T", help="LaserScan topic of a bag (default: the only one)")
    p.add_argument("--out", metavar="DIR",
                   help="also write DIR/scans.csv, DIR/candidates.csv, DIR/fixes.csv and "
                        "DIR/scene.png")
    p.add_argument("--height", metavar="M", type=_height_m,
                   help="the scanner's height above a level ground (m): the detector then "
                        "knows the ground (default: unknown)")
    p.add_argument("--pose", choices=["scan-match", "still"], default="scan-match",
                   help="the scanner's pose: from matching its scans to the scene, for a "
                        "level scanner moving in its plane (default), or standing still at "
                        "the origin")
    p.add_argument("--set", metavar="KEY=VALUE", action="append", dest="detector_set",
                   help="a detector setting (a key of [ugv.scanner.detector], e.g. "
                        "moving_min_age_s=0.5); repeatable")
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


def detector_config(args: argparse.Namespace) -> DetectorConfig:
    """The detector's settings: centroid centres (a recording has no UAV states to model a
    cut from), ``--height`` and ``--publish-unassociated``, then each ``--set``."""
    table = {}
    for ov in overrides_from_args(args.detector_set):
        if len(ov.path) != 1:
            raise ConfigError(f"replay --set {ov.key}: a detector key has no dots (the keys "
                              f"of [ugv.scanner.detector])")
        table[ov.key] = ov.value
    return read_config(DetectorConfig, table, "replay --set",
                       defaults={"centre": "centroid", "ground_d_m": args.height,
                                 "publish_unassociated": args.publish_unassociated})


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


def scan_row(i: int, scan: LaserScan, n_candidates: int, n_fixes: int,
             pose: PlanarPose = _HELD) -> tuple:
    """The statistics of one scan and its pose, in COLUMNS order (NaN where there are no
    returns)."""
    r = scan.ranges_m[~np.isnan(scan.ranges_m)]
    stats = (r.min(), np.median(r), r.max()) if r.size else (np.nan,) * 3
    return (i, scan.t_s, scan.geometry.n_rays, r.size, *stats, n_candidates, n_fixes,
            pose.x_m, pose.y_m, math.degrees(pose.yaw_rad), pose.state)


def candidate_rows(i: int, det: LaserDetector) -> list[tuple]:
    """One row per candidate of the latest scan, in CANDIDATE_COLUMNS order."""
    return [(i, c.t_s, c.range_m, math.degrees(c.bearing_rad), c.size_m, c.n_rays, c.verdict)
            for c in det.last_candidates]


def fix_rows(i: int, fixes: list, pose: PlanarPose = _HELD) -> list[tuple]:
    """One row per fix, in FIX_COLUMNS order: range/bearing in the scan plane, x/y in the
    frame of the first scan."""
    return [(i, f.t, math.hypot(f.rel_g[0], f.rel_g[1]),
             math.degrees(math.remainder(math.atan2(f.rel_g[1], f.rel_g[0]) - pose.yaw_rad,
                                         math.tau)),
             f.n_rays, f.n_scans, f.target, f.method, f.quality, float(f.p_n[0]),
             float(f.p_n[1])) for f in fixes]


def _fmt(row: tuple) -> str:
    i, t, rays, ret, lo, med, hi, n_cand, n_fix = row[:9]
    return (f"{i:>6d} {t:>14.3f} {rays:>5d} {ret:>7d} {lo:>8.3f} {med:>9.3f} {hi:>8.3f} "
            f"{n_cand:>5d} {n_fix:>5d}")


def _fmt_fix(row: tuple) -> str:
    i, t, rng, brg, rays, scans, target, method, quality = row[:9]
    return (f"{i:>6d} {t:>14.3f} {rng:>8.3f} {brg:>9.2f} {rays:>5d} {scans:>5d} "
            f"{target:<10} {method:<9} {quality:.2f}")


class _Scene:
    """What a replay saw, drawn into ``DIR/scene.png``: the returns in the frame of the first
    scan (one dot per 5 cm cell they hit), the scanner's path and the candidates that passed
    the shape tests, by verdict."""

    CELL_M = 0.05
    MAX_DOTS = 200_000
    SHOWN = {"fix": ("tab:red", "x"), "unassociated": ("tab:olive", "+"),
             "sparse": ("tab:cyan", "."), "unsteady": ("tab:purple", "."),
             "young": ("tab:orange", "."), "static": ("tab:blue", ".")}

    def __init__(self) -> None:
        self.cells: set[tuple[int, int]] = set()
        self.path: list[tuple[float, float]] = []
        self.candidates: dict[str, list[tuple[float, float]]] = {v: [] for v in self.SHOWN}

    def add(self, scan: LaserScan, pose: PlanarPose, det: LaserDetector) -> None:
        g = scan.geometry
        r = scan.ranges_m
        ok = r < g.range_max_m - det.config.max_range_tol_m          # NaN compares False
        c, s = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
        xs, ys = r[ok] * g.cos_sin[0, ok], r[ok] * g.cos_sin[1, ok]
        xy = np.column_stack((pose.x_m + c * xs - s * ys, pose.y_m + s * xs + c * ys))
        self.cells.update(map(tuple, np.unique(np.floor(xy / self.CELL_M).astype(np.int64),
                                               axis=0).tolist()))
        self.path.append((pose.x_m, pose.y_m))
        for cand in det.last_candidates:
            if cand.verdict in self.candidates:
                a = pose.yaw_rad + cand.bearing_rad
                self.candidates[cand.verdict].append((pose.x_m + cand.range_m * math.cos(a),
                                                      pose.y_m + cand.range_m * math.sin(a)))

    def draw(self, out: Path, title: str) -> None:
        from matplotlib.figure import Figure

        fig = Figure(figsize=(8.0, 8.0))
        ax = fig.add_subplot()
        cells = np.array(sorted(self.cells), dtype=float).reshape(-1, 2)
        if len(cells) > self.MAX_DOTS:
            cells = cells[np.random.default_rng(0).choice(len(cells), self.MAX_DOTS,
                                                          replace=False)]
        ax.scatter((cells[:, 0] + 0.5) * self.CELL_M, (cells[:, 1] + 0.5) * self.CELL_M,
                   s=0.3, c="0.45", linewidths=0, label="returns")
        path = np.array(self.path).reshape(-1, 2)
        ax.plot(path[:, 0], path[:, 1], "k-", lw=1.0, label="scanner")
        for verdict, (colour, marker) in self.SHOWN.items():
            pts = np.array(self.candidates[verdict]).reshape(-1, 2)
            if len(pts):
                ax.scatter(pts[:, 0], pts[:, 1], s=12 if marker != "." else 6, c=colour,
                           marker=marker, label=f"{verdict} ({len(pts)})")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("x in the frame of the first scan (m)")
        ax.set_ylabel("y (m)")
        ax.set_title(title, fontsize=9)
        ax.legend(loc="upper right", fontsize=8, markerscale=2)
        ax.grid(True, lw=0.3)
        fig.tight_layout()
        fig.savefig(out / "scene.png", dpi=100)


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
    config = detector_config(args)
    scans = enumerate(read_scans(path, args.format, args.topic))
    first = next(scans, None)                 # a missing or unreadable file fails here
    det, matcher = None, None
    scene = _Scene() if args.out else None
    n_scans, verdicts, fixes_out, poses = 0, Counter(), [], Counter()
    with ExitStack() as stack:
        outputs = _Outputs(stack, Path(args.out) if args.out else None)
        print(f"{'scan':>6} {'t_s':>14} {'rays':>5} {'returns':>7} {'min_m':>8} "
              f"{'median_m':>9} {'max_m':>8} {'cands':>5} {'fixes':>5}")
        try:
            for i, scan in itertools.chain([first] if first else [], scans):
                g = scan.geometry
                if det is None:
                    det = LaserDetector(g, config, _PLANE_MOUNT, src="replay")
                    if args.pose == "scan-match":
                        matcher = ScanMatcher(g.theta_rad, g.range_min_m,
                                              g.range_max_m - config.max_range_tol_m)
                elif change := g.layout_change(det.geometry):
                    raise InputError(f"{path}: scan {i} changes the ray layout ({change})")
                pose = _HELD if matcher is None else matcher.update(scan.ranges_m, scan.t_s)
                poses[pose.state] += 1
                fixes = det.process(scan, _SCANNER_AT_ORIGIN if matcher is None else
                                    ObserverPose(np.array([pose.x_m, pose.y_m, 0.0]),
                                                 rot_z(pose.yaw_rad)))
                cands = candidate_rows(i, det)
                rows = fix_rows(i, fixes, pose)
                verdicts.update(c[-1] for c in cands)
                fixes_out += rows
                row = scan_row(i, scan, len(cands), len(rows), pose)
                if scene is not None:
                    scene.add(scan, pose, det)
                outputs.write("scans", [row])
                outputs.write("candidates", cands)
                outputs.write("fixes", rows)
                outputs.flush()
                n_scans += 1
                print(_fmt(row))
        finally:
            _summary(path, n_scans, verdicts, fixes_out, poses)
            if scene is not None and n_scans:
                scene.draw(Path(args.out), f"{path.name}: {n_scans} scans, {len(fixes_out)} "
                                           f"fixes (pose: {args.pose})")
    return 0


def _summary(path: Path, n_scans: int, verdicts: Counter, fixes: list,
             poses: Counter) -> None:
    """Counts of scans (by pose state), candidates (by verdict) and fixes, and the fixes
    themselves."""
    n_cand = sum(verdicts.values())
    per = (lambda n: f" ({n / n_scans:.3f} per scan)") if n_scans else (lambda n: "")
    by = ", ".join(f"{v} {verdicts[v]}" for v in VERDICTS if verdicts[v])
    moved = ", ".join(f"{k} {poses[k]}" for k in ("moving", "lost") if poses[k])
    print(f"{n_scans} scans from {path}{f' (scanner {moved})' if moved else ''}: "
          f"{n_cand} candidates{per(n_cand)}"
          f"{f' [{by}]' if by else ''}, {len(fixes)} fixes{per(len(fixes))}")
    if fixes:
        print(f"{'scan':>6} {'t_s':>14} {'range_m':>8} {'bearing':>9} {'rays':>5} {'scans':>5} "
              f"{'target':<10} {'method':<9} quality")
        for row in fixes:
            print(_fmt_fix(row))
