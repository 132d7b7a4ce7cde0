"""Scenario overrides from the command line (``--set KEY=VALUE``, ``--sweep KEY=[V1, V2]``).

A KEY is a dotted path into the scenario's TOML mapping; an entry of an array
of tables (``[[uav]]``, ``[[ugv]]``, ``[[beacon]]``) is addressed by its ``id``
(``uav.uav1.aiding.laser.stale_after_s``), an array entry without ids by its
index (``radio.faults.0.start_s``). Missing tables on the way are created, so
a key the file leaves at its default can be set too. A VALUE is a TOML literal
(``8.0``, ``[]``, ``"track"``, ``{ sigma_m = 0.1 }``); a bare word that is no
TOML literal (``track``) is taken as a string. The overrides are applied to
the raw mapping before the scenario reader checks it, so a misspelt key or a
wrong type is the reader's one-line error naming that key.
"""

from __future__ import annotations

import copy
import json
import re
import tomllib
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

from swarm_relnav.errors import ConfigError

__all__ = ["Override", "parse_set", "parse_sweep", "apply_overrides", "overrides_from_args"]

_KEY_PART = re.compile(r"[A-Za-z0-9_-]+")
_BARE_WORD = re.compile(r"[A-Za-z_][A-Za-z0-9_.-]*")


@dataclass(frozen=True)
class Override:
    """One ``KEY=VALUE``: the dotted key and the TOML value (Python types as `tomllib` gives)."""

    key: str
    value: Any

    @property
    def path(self) -> tuple[str, ...]:
        return tuple(self.key.split("."))

    def text(self) -> str:
        """``KEY=VALUE`` with the value as JSON (for messages and records)."""
        return f"{self.key}={json.dumps(self.value)}"


def _split(text: str, flag: str) -> tuple[str, str]:
    key, sep, value = text.partition("=")
    key = key.strip()
    if not sep or not value.strip():
        raise ConfigError(f"{flag} {text!r}: expected KEY=VALUE")
    if not all(_KEY_PART.fullmatch(p) for p in key.split(".")):
        raise ConfigError(f"{flag} {text!r}: {key!r} is not a dotted key (a.b.c)")
    return key, value.strip()


def _literal(text: str, flag: str, key: str) -> Any:
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        if _BARE_WORD.fullmatch(text):
            return text
        raise ConfigError(f"{flag} {key}={text}: {text!r} is not a TOML value "
                          "(quote strings that are not one word)") from None


def parse_set(text: str) -> Override:
    """``KEY=VALUE`` (a ``--set`` argument) as an `Override`; `ConfigError` if malformed."""
    key, value = _split(text, "--set")
    return Override(key, _literal(value, "--set", key))


def parse_sweep(text: str) -> tuple[str, list]:
    """``KEY=[V1, V2]`` (a TOML array) or ``KEY=V1,V2`` as (key, values).

    Values must be distinct (each names one point of the grid).
    """
    key, value = _split(text, "--sweep")
    if value.startswith("["):
        values = _literal(value, "--sweep", key)
        if not isinstance(values, list):
            raise ConfigError(f"--sweep {text!r}: expected a TOML array [V1, V2, ...]")
    else:
        values = [_literal(v.strip(), "--sweep", key) for v in value.split(",")]
    if not values:
        raise ConfigError(f"--sweep {key}: no values")
    seen = [json.dumps(v, sort_keys=True, default=str) for v in values]
    if len(set(seen)) != len(seen):
        raise ConfigError(f"--sweep {key}: a value is given twice ({value})")
    return key, values


def _entry(entries: list, part: str, where: str) -> int:
    """Index of the array entry named ``part``: by ``id``, else by decimal index."""
    for i, e in enumerate(entries):
        if isinstance(e, dict) and e.get("id") == part:
            return i
    if part.isdigit() and int(part) < len(entries):
        return int(part)
    ids = [e["id"] for e in entries if isinstance(e, dict) and "id" in e]
    have = f"ids: {', '.join(ids)}" if ids else f"{len(entries)} entries"
    raise ConfigError(f"--set {where}: no entry {part!r} ({have})")


def _apply(raw: dict, ov: Override) -> None:
    node: Any = raw
    path = ov.path
    for depth, part in enumerate(path):
        last = depth == len(path) - 1
        here = ".".join(path[:depth + 1])
        if isinstance(node, list):
            i = _entry(node, part, here)
            if last:
                if not isinstance(ov.value, dict):
                    raise ConfigError(f"--set {ov.key}: an array entry is replaced by a table, "
                                      f"got {ov.value!r}")
                node[i] = copy.deepcopy(ov.value)
                return
            node = node[i]
        elif isinstance(node, dict):
            if last:
                node[part] = copy.deepcopy(ov.value)
                return
            if part not in node:
                node[part] = {}
            node = node[part]
        else:
            raise ConfigError(f"--set {ov.key}: {'.'.join(path[:depth])} is a value, not a table")


def apply_overrides(raw: dict, overrides: Iterable[Override]) -> dict:
    """A deep copy of the scenario mapping ``raw`` with ``overrides`` applied in order."""
    out = copy.deepcopy(raw)
    for ov in overrides:
        _apply(out, ov)
    return out


def overrides_from_args(texts: Sequence[str] | None) -> tuple[Override, ...]:
    """The `Override` of each ``--set`` argument, in order."""
    return tuple(parse_set(t) for t in texts or ())
