"""Thin adapter over a pymavlink ``mavutil`` connection: MAVLink 2, ``common`` dialect.

mavutil supplies the transport (``udpout:HOST:PORT``, ``udpin:HOST:PORT``,
``tcp:HOST:PORT``, ``tcpin:HOST:PORT`` or a serial device with a baud rate).
Framing is done by two ``pymavlink.dialects.v20.common.MAVLink`` objects of
our own, one packing and one parsing, so the wire format is MAVLink 2 with the
common dialect regardless of mavutil's process-wide dialect, and the sender
and the receiver thread share no parser state. ODOMETRY, the estimate sent after
every fusion, has its own packer (`MavlinkLink.send_odometry`, the same bytes).
Parsing is robust: garbage, bad CRCs, bad signatures and unknown message ids come
back as counted ``BAD_DATA``/``UNKNOWN_*`` messages, never as exceptions.
"""

from __future__ import annotations

import select
import struct
import threading
import time
from dataclasses import dataclass

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

from ..errors import ConfigError
from .signing import apply_signing

__all__ = ["LinkError", "LinkCounters", "MavlinkLink", "check_url"]

_NET_PREFIXES = ("udpout:", "udpin:", "tcp:", "tcpin:")
_READ_BYTES = 65535
_ODOMETRY = mavlink2.MAVLink_odometry_message
_HEADER_V2 = struct.Struct("<BBBBBBBHB")
_CRC_EXTRA_ODOMETRY = bytes([_ODOMETRY.crc_extra])


class LinkError(ConfigError):
    """A MAVLink connection URL is invalid or cannot be opened."""


@dataclass
class LinkCounters:
    """Receive statistics (mutable, updated by `MavlinkLink.receive`)."""

    frames: int = 0
    bad_data: int = 0
    unknown: int = 0
    bad_signature: int = 0


def check_url(url: str) -> str:
    """Validate a connection URL; returns it. Raises `LinkError` naming the URL."""
    if not isinstance(url, str) or not url:
        raise LinkError(f"mavlink url must be a non-empty string, got {url!r}")
    for prefix in _NET_PREFIXES:
        if url.startswith(prefix):
            host, sep, port = url[len(prefix):].rpartition(":")
            if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
                raise LinkError(f"mavlink url {url!r}: expected {prefix}HOST:PORT")
            return url
    if url.startswith("/dev/") or url.upper().startswith("COM"):
        return url
    raise LinkError(
        f"mavlink url {url!r}: expected udpout:HOST:PORT, udpin:HOST:PORT, tcp:HOST:PORT, "
        "tcpin:HOST:PORT or a serial device (/dev/..., COMn)"
    )


class MavlinkLink:
    """One MAVLink 2 connection.

    Parameters
    ----------
    url : see `check_url`.
    system_id, component_id : our MAVLink address (1..255, 0..255).
    baud : serial baud rate (serial devices only).
    key : 32-byte signing key, or None for no signing.
    require_signed : with a key, reject unsigned incoming frames.
    """

    def __init__(self, url: str, system_id: int, component_id: int, baud: int = 115200,
                 key: bytes | None = None, require_signed: bool = True) -> None:
        check_url(url)
        if not 1 <= system_id <= 255:
            raise LinkError(f"system_id must be 1..255, got {system_id}")
        if not 0 <= component_id <= 255:
            raise LinkError(f"component_id must be 0..255, got {component_id}")
        self.url = url
        try:
            self._conn = mavutil.mavlink_connection(
                url, baud=baud, source_system=system_id, source_component=component_id,
                retries=1, reconnect_delay=0.1, autoreconnect=url.startswith("tcp:"))
        except ModuleNotFoundError as exc:
            raise LinkError(f"mavlink url {url!r}: serial devices need pyserial ({exc})") from exc
        except (OSError, ValueError) as exc:
            raise LinkError(f"mavlink url {url!r}: cannot open ({exc})") from exc
        # Keep mavutil from swapping its own parser in when it sees a v2 magic byte.
        self._conn.first_byte = False
        self.tx = mavlink2.MAVLink(self._conn, srcSystem=system_id, srcComponent=component_id)
        self._rx = mavlink2.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self._rx.robust_parsing = True
        if key is not None:
            apply_signing(self.tx, key, sign_outgoing=True, require_signed=require_signed)
            apply_signing(self._rx, key, sign_outgoing=False, require_signed=require_signed)
        self._datagrams = url.startswith(("udpin:", "udpout:"))
        self.counters = LinkCounters()
        self._tx_lock = threading.Lock()

    def send(self, msg) -> None:
        """Pack (sign, if keyed) and write one message; safe from several threads."""
        with self._tx_lock:
            self.tx.send(msg)

    def send_odometry(self, f: dict) -> None:
        """Send ODOMETRY from its fields (`messages.odometry_fields`); safe from several threads.

        The frame is the one ``send(tx.odometry_encode(**f))`` writes, byte for byte
        (MAVLink 2: trailing zero bytes of the payload cut, CRC-16/MCRF4XX with the
        message's CRC extra), packed here in a few struct calls: the per-message
        objects pymavlink builds cost more than the packing itself. A signing link
        takes pymavlink's path.
        """
        tx = self.tx
        if tx.signing.sign_outgoing or tx.send_callback is not None:
            self.send(tx.odometry_encode(**f))
            return
        q, pc, vc = f["q"], f["pose_covariance"], f["velocity_covariance"]
        payload = _ODOMETRY.unpacker.pack(
            f["time_usec"], f["x"], f["y"], f["z"], q[0], q[1], q[2], q[3], f["vx"], f["vy"],
            f["vz"], f["rollspeed"], f["pitchspeed"], f["yawspeed"], *pc[:21], *vc[:21],
            f["frame_id"], f["child_frame_id"], f["reset_counter"], f["estimator_type"],
            f["quality"]).rstrip(b"\0") or b"\0"
        with self._tx_lock:
            frame = _HEADER_V2.pack(253, len(payload), 0, 0, tx.seq, tx.srcSystem,
                                    tx.srcComponent, _ODOMETRY.id & 0xFFFF,
                                    _ODOMETRY.id >> 16) + payload
            crc = mavlink2.x25crc(frame[1:])
            crc.accumulate(_CRC_EXTRA_ODOMETRY)
            frame += struct.pack("<H", crc.crc)
            tx.file.write(frame)
            tx.seq = (tx.seq + 1) % 256
            tx.total_packets_sent += 1
            tx.total_bytes_sent += len(frame)

    def receive(self, timeout_s: float) -> list:
        """Wait up to ``timeout_s`` for input and return every message it completes.

        The list includes ``BAD_DATA`` and ``UNKNOWN_<id>`` pseudo-messages
        (pymavlink's robust parsing); they are counted in `counters`.
        """
        fd = self._conn.fd
        if fd is not None:
            try:
                ready, _, _ = select.select([fd], [], [], timeout_s)
            except (OSError, ValueError):
                return []
            if not ready:
                return []
        try:
            data = self._conn.recv(_READ_BYTES)
        except OSError:
            return []
        if not data:
            if fd is None:  # a port without a selectable descriptor: do not spin
                time.sleep(min(timeout_s, 0.01))
            return []
        msgs = self._rx.parse_buffer(bytes(data)) or []
        if self._datagrams and self._rx.buf_len() > 0:
            # A datagram holds whole frames: a partial one at its end is garbage and
            # must not swallow the start of the next datagram.
            self.counters.bad_data += 1
            self._reset_parser()
        for m in msgs:
            t = m.get_type()
            if t == "BAD_DATA":
                self.counters.bad_data += 1
                if "signature" in str(getattr(m, "reason", "")):
                    self.counters.bad_signature += 1
            elif t.startswith("UNKNOWN_"):
                self.counters.unknown += 1
            else:
                self.counters.frames += 1
        return msgs

    def _reset_parser(self) -> None:
        rx = self._rx
        rx.buf = bytearray()
        rx.buf_index = 0
        rx.expected_length = mavlink2.HEADER_LEN_V1 + 2
        rx.have_prefix_error = False

    def close(self) -> None:
        self._conn.close()

    def __enter__(self) -> MavlinkLink:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
