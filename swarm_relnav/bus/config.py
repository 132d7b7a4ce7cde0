"""Build a `zenoh.Config` from the command-line style options every agent takes.

Precedence: the JSON5 file (if any) is loaded first, then each option that is
given overrides it. Multicast scouting is switched off unless ``multicast`` is
true or the file sets ``scouting/multicast/enabled`` itself: swarm sessions
find each other by explicit ``connect`` endpoints (or a router), never by
accident on a shared network. A lost ``connect`` endpoint is retried every
0.25 s at first and at least once a second (`CONNECT_RETRY`; Zenoh's own default
backs off to 4 s), so an agent is back within a second of its router's restart,
unless the file sets ``connect/retry`` itself.
"""

from __future__ import annotations

import json
import logging
import re
from collections.abc import Sequence
from pathlib import Path

import zenoh

from swarm_relnav.errors import ConfigError, one_line

__all__ = ["MODES", "CONNECT_RETRY", "zenoh_config", "check_endpoint", "zenoh_reason"]

log = logging.getLogger(__name__)

MODES = ("peer", "client", "router")
#: Zenoh ``connect/retry`` unless the configuration file sets it (module docstring).
CONNECT_RETRY = {"period_init_ms": 250, "period_max_ms": 1000, "period_increase_factor": 2.0}
# Zenoh's serde error: JSON error: Message { msg: "...", location: Some(Location { line: 1, ...
_SERDE_ERROR = re.compile(r'msg: "((?:[^"\\]|\\.)*)", location: Some\(Location \{ line: (\d+), '
                          r'column: (\d+)')
# Zenoh's JSON5 parser dump: " --> 1:9 | ... = expected boolean or null at .../lib.rs:1486."
_JSON5_ERROR = re.compile(r"-->\s*(\d+):(\d+).*?=\s*(.+)", re.S)
# proto/address[?metadata][#config], e.g. tcp/127.0.0.1:7447, tls/host:7447, udp/[::1]:7447
_ENDPOINT_RE = re.compile(r"[a-z][a-z0-9-]*/[^\s/?#][^\s]*")


def check_endpoint(endpoint: str, option: str = "endpoint") -> str:
    """Return ``endpoint`` if it looks like a Zenoh locator ``proto/address``, else raise."""
    if not isinstance(endpoint, str) or _ENDPOINT_RE.fullmatch(endpoint) is None:
        raise ConfigError(f"{option}: {endpoint!r} is not a Zenoh endpoint like tcp/HOST:PORT")
    return endpoint


def zenoh_config(
    mode: str | None = None,
    connect: Sequence[str] = (),
    listen: Sequence[str] = (),
    config_file: str | Path | None = None,
    multicast: bool = False,
) -> zenoh.Config:
    """A `zenoh.Config` for one session.

    Parameters
    ----------
    mode : ``"peer"``, ``"client"``, ``"router"`` or None (file's or Zenoh's default, peer).
    connect : endpoints to connect to, e.g. ``["tcp/127.0.0.1:7447"]``.
    listen : endpoints to listen on.
    config_file : a Zenoh JSON5 configuration file, applied first.
    multicast : enable UDP multicast scouting.

    Raises
    ------
    ConfigError
        Naming the file, option or value that is wrong.
    """
    if config_file is not None:
        path = Path(config_file)
        if not path.is_file():
            raise ConfigError(f"--zenoh-config: no such file: {path}")
        try:
            conf = zenoh.Config.from_file(str(path))
        except zenoh.ZError as exc:
            log.debug("%s: Zenoh says: %s", path, exc)
            raise ConfigError(f"{path}: invalid Zenoh configuration: {zenoh_reason(exc)}"
                              ) from None
    else:
        conf = zenoh.Config()
    if mode is not None:
        if mode not in MODES:
            raise ConfigError(f"--mode: {mode!r} is not one of {', '.join(MODES)}")
        _insert(conf, "mode", mode, "--mode")
    if connect:
        _insert(conf, "connect/endpoints", [check_endpoint(e, "--connect") for e in connect],
                "--connect")
    if listen:
        _insert(conf, "listen/endpoints", [check_endpoint(e, "--listen") for e in listen],
                "--listen")
    if json.loads(conf.get_json("connect/retry")) is None:
        _insert(conf, "connect/retry", CONNECT_RETRY, "connect/retry")
    if multicast:
        _insert(conf, "scouting/multicast/enabled", True, "--multicast")
    elif json.loads(conf.get_json("scouting/multicast/enabled")) is None:
        _insert(conf, "scouting/multicast/enabled", False, "--multicast")
    return conf


def _insert(conf: zenoh.Config, key: str, value: object, option: str) -> None:
    try:
        conf.insert_json5(key, json.dumps(value))
    except zenoh.ZError as exc:
        log.debug("%s: Zenoh says: %s", option, exc)
        raise ConfigError(f"{option}: {value!r} rejected by Zenoh: {zenoh_reason(exc)}") from None


def zenoh_reason(exc: BaseException) -> str:
    """A Zenoh error's reason in one line: the parser's position and message, no Rust
    source paths (the full text goes to the DEBUG log where it is caught)."""
    text = str(exc)
    m = _SERDE_ERROR.search(text)
    if m is not None:
        return f"line {m[2]}, column {m[3]}: {m[1]}"
    m = _JSON5_ERROR.search(text)
    if m is not None:
        return f"line {m[1]}, column {m[2]}: {one_line(m[3])}"
    return one_line(text)
