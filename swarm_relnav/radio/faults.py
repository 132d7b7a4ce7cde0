"""Scheduled radio faults: a member's radio, an anchor, or the whole subsystem.

A fault is active on the half-open interval ``[t_start_s, t_end_s)`` (``t_end_s``
None = until the end of the run) and applies to every range that involves the
faulted member, whether it is moving or serving as an anchor at that time; the
member ``"*"`` means every radio of the swarm. Modes:

``silent``
    the radio produces no ranges (NaN).
``stuck``
    the radio repeats the last ranges it delivered before the fault (per mover,
    anchor pair); a pair with no earlier range gives NaN.
``biased``
    the radio adds a constant step ``bias_m`` (m) to its ranges (a cable or
    antenna-delay fault); biases of several active faults add.

If several faults hit one range, ``silent`` wins over ``stuck`` over ``biased``.
The schedule is pure data: what is active at t depends on t only.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

from swarm_relnav.errors import InputError
from swarm_relnav.wire import valid_id

__all__ = ["FAULT_MODES", "ALL_MEMBERS", "RadioFault", "RadioFaults", "FaultEffect"]

FAULT_MODES = ("silent", "stuck", "biased")
#: Member wildcard: the fault hits the whole radio subsystem.
ALL_MEMBERS = "*"


@dataclass(frozen=True)
class RadioFault:
    """One scheduled fault.

    Attributes
    ----------
    t_start_s : swarm time the fault starts, s.
    t_end_s : swarm time it ends (exclusive), s; None = never.
    member : the faulted member id, or ``"*"`` for every member.
    mode : ``"silent"``, ``"stuck"`` or ``"biased"``.
    bias_m : range step added in ``"biased"`` mode, m (must be 0 for other modes).
    """

    t_start_s: float
    t_end_s: float | None
    member: str
    mode: str
    bias_m: float = 0.0

    def __post_init__(self) -> None:
        if not math.isfinite(self.t_start_s):
            raise InputError(f"RadioFault.t_start_s: must be finite, got {self.t_start_s}")
        if self.t_end_s is not None and not (self.t_end_s > self.t_start_s):
            raise InputError(
                f"RadioFault.t_end_s: must be > t_start_s ({self.t_start_s}), got {self.t_end_s}")
        if self.member != ALL_MEMBERS and not valid_id(self.member):
            raise InputError(f"RadioFault.member: {self.member!r} is neither '*' nor a valid id")
        if self.mode not in FAULT_MODES:
            raise InputError(
                f"RadioFault.mode: must be one of {', '.join(FAULT_MODES)}, got {self.mode!r}")
        if not math.isfinite(self.bias_m):
            raise InputError(f"RadioFault.bias_m: must be finite, got {self.bias_m}")
        if self.mode != "biased" and self.bias_m != 0.0:
            raise InputError(
                f"RadioFault.bias_m: only allowed with mode 'biased', not {self.mode!r}")

    def active(self, t: float) -> bool:
        """True if the fault is active at swarm time ``t`` (s)."""
        return self.t_start_s <= t and (self.t_end_s is None or t < self.t_end_s)


@dataclass(frozen=True)
class FaultEffect:
    """What the active faults do to one range at one time (see module docstring)."""

    silent: bool
    stuck: bool
    bias_m: float


_NO_EFFECT = FaultEffect(silent=False, stuck=False, bias_m=0.0)


class RadioFaults:
    """An immutable schedule of `RadioFault` entries.

    Parameters
    ----------
    faults : the entries, in any order.
    """

    def __init__(self, faults: Iterable[RadioFault] = ()) -> None:
        self._faults = tuple(faults)
        for f in self._faults:
            if not isinstance(f, RadioFault):
                raise InputError(
                    f"RadioFaults: expected RadioFault entries, got {type(f).__name__}")

    @classmethod
    def from_entries(cls, entries: Iterable[Sequence[Any]]) -> RadioFaults:
        """Build from ``(t_start_s, t_end_s | None, member | "*", mode, params)`` tuples.

        ``params`` is a mapping; the only key is ``bias_m`` (m), required for
        ``"biased"`` and not allowed otherwise. An unknown key is an InputError.
        """
        out = []
        for i, entry in enumerate(entries):
            if len(entry) != 5:
                raise InputError(
                    f"RadioFaults entry {i}: expected (t_start_s, t_end_s, member, mode, params), "
                    f"got {len(entry)} items")
            t0, t1, member, mode, params = entry
            params = dict(params or {})
            unknown = set(params) - {"bias_m"}
            if unknown:
                raise InputError(f"RadioFaults entry {i}: unknown params {sorted(unknown)}")
            if mode == "biased" and "bias_m" not in params:
                raise InputError(f"RadioFaults entry {i}: mode 'biased' needs params.bias_m")
            out.append(RadioFault(float(t0), None if t1 is None else float(t1), member, mode,
                                  float(params.get("bias_m", 0.0))))
        return cls(out)

    def __len__(self) -> int:
        return len(self._faults)

    def __iter__(self):
        return iter(self._faults)

    def any_active(self, t: float) -> bool:
        """True if some fault is active at ``t`` (a cheap pre-test for the ranging loop)."""
        return any(f.active(t) for f in self._faults)

    def effect(self, t: float, member_a: str, member_b: str) -> FaultEffect:
        """The combined effect at ``t`` on the range between ``member_a`` and ``member_b``."""
        silent = stuck = False
        bias_m = 0.0
        for f in self._faults:
            if not f.active(t):
                continue
            if f.member != ALL_MEMBERS and f.member != member_a and f.member != member_b:
                continue
            if f.mode == "silent":
                silent = True
            elif f.mode == "stuck":
                stuck = True
            else:
                bias_m += f.bias_m
        if not (silent or stuck or bias_m):
            return _NO_EFFECT
        return FaultEffect(silent=silent, stuck=stuck, bias_m=bias_m)

    def subsystem_failed(self, t: float) -> bool:
        """True if a ``"*"`` silent fault is active: the whole radio subsystem is down."""
        return any(f.active(t) and f.member == ALL_MEMBERS and f.mode == "silent"
                   for f in self._faults)
