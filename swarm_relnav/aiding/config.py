"""Configuration of the aiding manager: fix kinds in priority order and per-kind limits.

TOML shape (one ``[aiding]`` table of the UAV's configuration)::

    [aiding]
    kinds = ["radio", "laser", "camera"]   # priority order, first is primary
    max_seq_gap = 20
    suspect_hold_s = 5.0
    max_senders = 16
    [aiding.laser]
    stale_after_s = 10.0

A kind listed in ``kinds`` without its own table takes the built-in defaults of
`DEFAULT_SOURCES` (``radio``, ``laser``) or `GENERIC_SOURCE` (any other kind).
Every key carries its unit; every error names the file, table and key.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from swarm_relnav.config import Where, read_config, to_table
from swarm_relnav.errors import ConfigError
from swarm_relnav.wire import valid_kind

__all__ = ["SourceConfig", "AidingConfig", "DEFAULT_SOURCES", "GENERIC_SOURCE"]


def _number(owner: str, name: str, x: object, *, lo: float, lo_open: bool) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        raise ConfigError(f"{owner}.{name}: expected a number, got {type(x).__name__}")
    x = float(x)
    if not math.isfinite(x) or x < lo or (lo_open and x == lo):
        raise ConfigError(f"{owner}.{name}: must be finite and {'>' if lo_open else '>='} {lo}, "
                          f"got {x}")
    return x


def _int(owner: str, name: str, x: object, *, lo: int) -> int:
    if isinstance(x, bool) or not isinstance(x, int):
        raise ConfigError(f"{owner}.{name}: expected an int, got {type(x).__name__}")
    if x < lo:
        raise ConfigError(f"{owner}.{name}: must be >= {lo}, got {x}")
    return x


def _bool(owner: str, name: str, x: object) -> bool:
    if not isinstance(x, bool):
        raise ConfigError(f"{owner}.{name}: expected true or false, got {type(x).__name__}")
    return x


@dataclass(frozen=True)
class SourceConfig:
    """Limits of one fix kind (all times swarm time, s; rates per sender, Hz).

    Attributes
    ----------
    stale_after_s : a sender with no fix for this long no longer counts; a kind without
        a fresh sender is unhealthy ("stale").
    max_rate_hz : physical fix rate of one sender (token-bucket refill); faster fixes are
        dropped, counted and make the sender suspect.
    rate_burst : fixes one sender may deliver back to back (bunching on the network).
    reject_window_s, max_rejects : ``max_rejects`` innovation-gate failures of one sender
        within ``reject_window_s`` make it unhealthy ("rejects").
    recover_accepts, recover_hold_s : hysteresis: a kind pre-empts a healthy lower-priority
        active kind only after this many consecutive gate passes and this long fault-free.
    trusted : its continuous rejection may reset the filter (see `swarm_relnav.aiding`).
    require_alive : only senders holding a liveliness token (agent id == fix ``src``) are used.
    """

    stale_after_s: float = 1.0
    max_rate_hz: float = 50.0
    rate_burst: int = 4
    reject_window_s: float = 2.0
    max_rejects: int = 5
    recover_accepts: int = 10
    recover_hold_s: float = 2.0
    trusted: bool = False
    require_alive: bool = False

    def __post_init__(self) -> None:
        o = "SourceConfig"
        s = object.__setattr__
        for name in ("stale_after_s", "max_rate_hz", "reject_window_s"):
            s(self, name, _number(o, name, getattr(self, name), lo=0.0, lo_open=True))
        s(self, "recover_hold_s", _number(o, "recover_hold_s", self.recover_hold_s, lo=0.0,
                                          lo_open=False))
        for name in ("rate_burst", "max_rejects"):
            _int(o, name, getattr(self, name), lo=1)
        _int(o, "recover_accepts", self.recover_accepts, lo=0)
        _bool(o, "trusted", self.trusted)
        _bool(o, "require_alive", self.require_alive)

    @classmethod
    def from_mapping(cls, table: Mapping[str, Any], where: Where | str,
                     base: SourceConfig | None = None) -> SourceConfig:
        """``base`` (default: the class defaults) with the keys of ``table`` replaced.

        Read by `swarm_relnav.config.read_config`: an unknown key or a bad value is a
        ConfigError naming ``where`` and the key.
        """
        return read_config(cls, table, where, defaults=base)


#: Radio: 10 Hz ranging rounds (`RangingConfig.rate_hz`); 0.5 s = 5 missed rounds, which
#: keeps the switch inside the 1 s target; 20 Hz leaves 2x for a faster radio. Its host
#: holds a liveliness token per anchor-set id it sends under (agents/beacon.py): an id
#: nobody announced (a rogue's new id per fix) is dropped before the sender table.
#: Laser: at most one fix per 25 ms scan (40 Hz); in the paper geometry a UGV sees the UAV
#: twice per ~10 s circuit, so a fix 10 s old is one missed crossing.
DEFAULT_SOURCES: Mapping[str, SourceConfig] = {
    "radio": SourceConfig(stale_after_s=0.5, max_rate_hz=20.0, rate_burst=4,
                          reject_window_s=1.0, max_rejects=5, recover_accepts=10,
                          recover_hold_s=2.0, trusted=True, require_alive=True),
    "laser": SourceConfig(stale_after_s=10.0, max_rate_hz=40.0, rate_burst=4,
                          reject_window_s=10.0, max_rejects=3, recover_accepts=3,
                          recover_hold_s=1.0, trusted=True, require_alive=True),
}
#: Any other kind (a camera, a total station): untrusted until configured otherwise.
GENERIC_SOURCE = SourceConfig()


@dataclass(frozen=True)
class AidingConfig:
    """Which fix kinds the UAV uses, in priority order, and how.

    Attributes
    ----------
    kinds : fix kinds, highest priority first, each ``[a-z0-9_]{1,16}``, no repeats.
    sources : kind -> `SourceConfig`; kinds left out take `DEFAULT_SOURCES` or `GENERIC_SOURCE`.
    max_seq_gap : a sequence gap larger than this is a jump (suspect), not loss.
    suspect_hold_s : how long a rate violation or sequence anomaly bars a sender from
        resetting the filter, s.
    max_senders : senders tracked per kind (bounded memory under rotating-id floods).
    max_bias_sources : source-bias states the filter carries (one per sender whose fixes
        declare a shared error, ``bias_cov_n``); a new one takes the state of the
        longest-silent sender when all are in use.
    bias_alpha : the bias test's limit, as a chi-square(3) tail probability: a sender whose
        estimated bias ``b`` has ``b^T B^-1 b`` above the ``1 - bias_alpha`` quantile (``B``
        its declared ``bias_cov_n``) disagrees with the others beyond what it declared. An
        upper bound of the false-alarm rate per test (the estimate's covariance is below B).
    bias_persist_s : it is flagged once the test has failed continuously for this long, s
        (the test runs after every fusion: one failed test is not a fault).
    """

    kinds: tuple[str, ...] = ("radio", "laser")
    sources: Mapping[str, SourceConfig] = field(default_factory=dict)
    max_seq_gap: int = 20
    suspect_hold_s: float = 5.0
    max_senders: int = 16
    max_bias_sources: int = 4
    bias_alpha: float = 1e-3
    bias_persist_s: float = 2.0

    def __post_init__(self) -> None:
        o = "AidingConfig"
        kinds = self.kinds
        if isinstance(kinds, str) or not isinstance(kinds, (list, tuple)) or not kinds:
            raise ConfigError(f"{o}.kinds: expected a non-empty list of kinds")
        for k in kinds:
            if not valid_kind(k):
                raise ConfigError(f"{o}.kinds: {k!r} does not match [a-z0-9_]{{1,16}}")
        if len(set(kinds)) != len(kinds):
            raise ConfigError(f"{o}.kinds: a kind is listed twice in {list(kinds)}")
        if "none" in kinds:
            raise ConfigError(f"{o}.kinds: 'none' is the coasting mode, not a kind")
        if not isinstance(self.sources, Mapping):
            raise ConfigError(f"{o}.sources: expected a table")
        for k, sc in self.sources.items():
            if k not in kinds:
                raise ConfigError(f"{o}.sources: {k!r} is not a listed kind")
            if not isinstance(sc, SourceConfig):
                raise ConfigError(f"{o}.sources[{k!r}]: expected a SourceConfig")
        full = {k: self.sources.get(k, DEFAULT_SOURCES.get(k, GENERIC_SOURCE)) for k in kinds}
        object.__setattr__(self, "kinds", tuple(kinds))
        object.__setattr__(self, "sources", full)
        _int(o, "max_seq_gap", self.max_seq_gap, lo=1)
        _int(o, "max_senders", self.max_senders, lo=1)
        _int(o, "max_bias_sources", self.max_bias_sources, lo=0)
        object.__setattr__(self, "bias_persist_s", _number(o, "bias_persist_s",
                                                           self.bias_persist_s, lo=0.0,
                                                           lo_open=False))
        alpha = _number(o, "bias_alpha", self.bias_alpha, lo=0.0, lo_open=True)
        if not alpha < 1.0:
            raise ConfigError(f"{o}.bias_alpha: must be < 1, got {alpha}")
        object.__setattr__(self, "suspect_hold_s", _number(o, "suspect_hold_s",
                                                           self.suspect_hold_s, lo=0.0,
                                                           lo_open=False))

    def source(self, kind: str) -> SourceConfig:
        """The `SourceConfig` of a listed ``kind``."""
        return self.sources[kind]

    @classmethod
    def from_mapping(cls, table: Mapping[str, Any], where: Where | str) -> AidingConfig:
        """Build from the ``[aiding]`` TOML table; ``where`` names file and table in errors.

        Keys: ``kinds``, ``max_seq_gap``, ``suspect_hold_s``, ``max_senders``,
        ``max_bias_sources``, ``bias_alpha``, ``bias_persist_s`` and one
        sub-table per listed kind (keys of `SourceConfig`), which overrides that kind's
        defaults key by key. Anything else is a ConfigError naming ``where`` and the key.
        """
        where = Where.of(where)
        if not isinstance(table, Mapping):
            raise ConfigError(f"{where}: expected a table, got {type(table).__name__}")
        kinds = table.get("kinds", cls.kinds)
        listed = set(kinds) if isinstance(kinds, list | tuple) else set()
        sources = {k: SourceConfig.from_mapping(v, where.sub(k),
                                                DEFAULT_SOURCES.get(k, GENERIC_SOURCE))
                   for k, v in table.items() if k in listed}
        scalars = {k: v for k, v in table.items() if k not in sources}
        return read_config(cls, scalars, where, given={"sources": sources})

    def to_mapping(self) -> dict[str, Any]:
        """The ``[aiding]`` table (`from_mapping`'s input) with every key of every kind."""
        out = to_table(self)
        sources = out.pop("sources")
        return {**out, **sources}
