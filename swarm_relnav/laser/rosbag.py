"""ROS ``sensor_msgs/LaserScan`` from ROS1 and ROS2 bags, via the ``rosbags`` package.

The ROS laser frame (x forward, y left, angles counter-clockwise about z,
REP 103) is the scanner frame s: ray ``i`` lies at ``angle_min + i·angle_increment``
from x_s towards y_s. Each message maps onto a `ScanGeometry` built from its
``angle_min``, ``angle_increment``, ``range_min``/``range_max`` and
``scan_time``; a negative increment (clockwise drivers) is turned round so
the rays run in increasing angle. Ranges outside ``[range_min, range_max]``
or not finite become NaN (no return).

A full-circle driver may report the first ray's direction twice, as the first
and the last ray (angles −π..π, or 0..2π with ``angle_increment = 2π/(n−1)``):
a last ray whose direction lies within `FULL_CIRCLE_TOL` of a ray step of the
first ray's, one revolution on, is that ray again and is dropped. Each
message keeps its own timing (``scan_time``, else ``time_increment``), which
drivers that time each revolution vary from scan to scan.

The bytes of a bag are parsed by ``rosbags``; whatever it raises on a damaged
file (it asserts on some inconsistent records) becomes a `BagError` naming
the file and, once messages are read, the index of the last message read.
"""

from __future__ import annotations

import itertools
import struct
import traceback
from collections.abc import Iterator
from pathlib import Path

import numpy as np
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.typesys import Stores, get_typestore

from swarm_relnav.errors import InputError

from .geometry import ScanGeometry
from .scan import LaserScan

__all__ = ["BagError", "FULL_CIRCLE_TOL", "LASERSCAN_TYPE", "laserscan_topics",
           "read_laserscans", "scan_from_msg"]

LASERSCAN_TYPE = "sensor_msgs/msg/LaserScan"
FULL_CIRCLE_TOL = 0.01
"""Share of a ray step within which a last ray one revolution from the first repeats it:
float32 angles put −π..π off by ~3e-7 rad, a 2π written as 6.28319 by 5e-6 rad; a step is
1e-3..1e-2 rad."""
_DEFAULT_SCAN_TIME_S = 0.025


class BagError(InputError):
    """A bag that cannot be read, lacks the topic or holds an inconsistent LaserScan."""


def _geometry(msg: object, n: int, where: str) -> tuple[ScanGeometry, bool, bool]:
    """The scan's geometry, whether its rays run clockwise (to be turned round) and whether
    its last ray repeats the first (to be dropped)."""
    inc = float(msg.angle_increment)
    amin, amax = float(msg.angle_min), float(msg.angle_max)
    if n == 0:
        raise BagError(f"{where}: LaserScan has no ranges")
    if not (np.isfinite(inc) and inc != 0.0 and np.isfinite(amin) and np.isfinite(amax)):
        raise BagError(f"{where}: LaserScan angle_min/angle_max/angle_increment are not usable "
                       f"({amin}, {amax}, {inc})")
    expected = (amax - amin) / inc + 1.0
    if abs(expected - n) > 1.01:
        raise BagError(f"{where}: LaserScan has {n} ranges but angle_min..angle_max in steps of "
                       f"angle_increment gives {expected:.1f}")
    scan_time = float(msg.scan_time)
    if not scan_time > 0.0:
        t_inc = float(msg.time_increment)
        scan_time = t_inc * 2.0 * np.pi / abs(inc) if t_inc > 0.0 else _DEFAULT_SCAN_TIME_S
    span = (n - 1) * abs(inc)
    repeat = n > 1 and abs(span - 2.0 * np.pi) <= FULL_CIRCLE_TOL * abs(inc)
    if repeat:
        n -= 1
    elif span > 2.0 * np.pi:
        raise BagError(f"{where}: LaserScan rays span more than one revolution "
                       f"({n} rays of {inc} rad from {amin} rad)")
    reverse = inc < 0.0
    theta1 = amin + (n - 1) * inc if reverse else amin
    try:
        geom = ScanGeometry(theta1_rad=theta1, dtheta_rad=abs(inc), n_rays=n,
                            range_min_m=max(0.0, float(msg.range_min)),
                            range_max_m=float(msg.range_max), scan_period_s=scan_time)
    except InputError as exc:
        raise BagError(f"{where}: {exc}") from None
    return geom, reverse, repeat


def scan_from_msg(msg: object, where: str = "LaserScan") -> LaserScan:
    """`LaserScan` of one deserialised ``sensor_msgs/LaserScan`` (``t_s`` = header stamp)."""
    ranges = np.asarray(msg.ranges, dtype=float)
    intensities = np.asarray(msg.intensities, dtype=float)
    if intensities.size not in (0, ranges.size):
        raise BagError(f"{where}: LaserScan has {ranges.size} ranges but "
                       f"{intensities.size} intensities")
    geom, reverse, repeat = _geometry(msg, ranges.size, where)
    if repeat:
        ranges, intensities = ranges[:-1], intensities[:-1]
    ranges = ranges.copy()
    with np.errstate(invalid="ignore"):
        bad = ~np.isfinite(ranges) | (ranges < geom.range_min_m) | (ranges > geom.range_max_m)
    ranges[bad] = np.nan
    inten = intensities if intensities.size else None
    if reverse:
        ranges = ranges[::-1]
        inten = None if inten is None else inten[::-1]
    stamp = msg.header.stamp
    sec = getattr(stamp, "sec", getattr(stamp, "secs", 0))
    nsec = getattr(stamp, "nanosec", getattr(stamp, "nsecs", 0))
    return LaserScan(ranges, geom, t_s=float(sec) + 1e-9 * float(nsec), intensity=inten)


def _open(path: Path) -> AnyReader:
    if not path.exists():
        raise BagError(f"{path}: no such bag")
    try:
        reader = AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
        reader.open()
    except Exception as exc:            # rosbags parsing a damaged file: see module docstring
        raise BagError(f"{path}: not a readable ROS1/ROS2 bag ({_what(exc)})") from None
    return reader


def _what(exc: Exception) -> str:
    """An exception of the bag reader in a few words: its own message, or its type, message
    and the reader's function that raised it."""
    text = str(exc).strip()
    if isinstance(exc, AnyReaderError) and text:
        return text
    frames = traceback.extract_tb(exc.__traceback__)
    return (f"{type(exc).__name__}{': ' + text if text else ''}"
            f"{' in ' + frames[-1].name if frames else ''}")


def laserscan_topics(path: str | Path) -> list[str]:
    """Topics of type ``sensor_msgs/LaserScan`` in the bag, sorted."""
    reader = _open(Path(path))
    try:
        return sorted({c.topic for c in reader.connections if c.msgtype == LASERSCAN_TYPE})
    finally:
        reader.close()


def read_laserscans(path: str | Path, topic: str | None = None) -> Iterator[LaserScan]:
    """Scans of one LaserScan topic of a ROS1 (``.bag``) or ROS2 (folder/.db3/.mcap) bag.

    Parameters
    ----------
    path : str or Path
    topic : str or None
        Topic to read; None picks the bag's only LaserScan topic.

    Yields
    ------
    LaserScan
        In bag order. A bad message raises `BagError` naming topic and index.
    """
    path = Path(path)
    reader = _open(path)
    try:
        scans = sorted({c.topic for c in reader.connections if c.msgtype == LASERSCAN_TYPE})
        if topic is None:
            if len(scans) != 1:
                listed = ", ".join(scans) or "none"
                raise BagError(f"{path}: {len(scans)} LaserScan topics ({listed}); "
                               f"choose one with --topic")
            topic = scans[0]
        elif topic not in scans:
            raise BagError(f"{path}: no LaserScan topic {topic!r} (LaserScan topics: "
                           f"{', '.join(scans) or 'none'})")
        conns = [c for c in reader.connections if c.topic == topic]
        messages = reader.messages(connections=conns)
        for i in itertools.count():
            where = f"{path} {topic} message {i}"
            try:
                conn, _, raw = next(messages)
            except StopIteration:
                return
            except Exception as exc:        # rosbags parsing a damaged file
                raise BagError(f"{where}: cannot read the bag ({_what(exc)})") from None
            try:
                msg = reader.deserialize(raw, conn.msgtype)
            except (struct.error, ValueError, IndexError, KeyError, UnicodeDecodeError) as exc:
                raise BagError(f"{where}: cannot deserialise ({type(exc).__name__})") from None
            yield scan_from_msg(msg, where)
    finally:
        reader.close()
